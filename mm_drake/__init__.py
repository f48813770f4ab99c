"""mm_drake: a Drake systems-framework model of the Wang et al. macro-micro robot."""

from pathlib import Path

__version__ = "0.1.0"

PACKAGE_DIR = Path(__file__).resolve().parent
"""The installed (or source) folder of the mm_drake package."""
URDF_DIR = PACKAGE_DIR / "urdf" if (PACKAGE_DIR / "urdf").is_dir() else PACKAGE_DIR.parent / "urdf"
"""The model files: ``mm_drake/urdf`` inside an installed wheel, ``urdf/`` at the top of a
source checkout (the one copy, generated from the parameters by ``python -m mm_drake.models``)."""
