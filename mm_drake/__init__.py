"""mm_drake: a Drake systems-framework model of the Wang et al. macro-micro robot."""

from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent
URDF_DIR = PACKAGE_DIR.parent / "urdf"
