"""``python -m mm_drake.models``: rewrite the committed model files in urdf/ from RobotParams()."""

from mm_drake.models import write_model_files
from mm_drake.params import RobotParams, validate

params = RobotParams()
validate(params)
for path in write_model_files(params):
    print(f"wrote {path}")
