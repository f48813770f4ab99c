"""Model files generated from the typed parameters (so every number has one typed place).

``python -m mm_drake.models`` rewrites the committed files under ``urdf/`` from the default
``RobotParams``; tests/test_models.py checks they agree. ``mm_drake.plant`` parses the text
generated from the caller's parameters, so non-default parameters never drift from the files.
"""

from __future__ import annotations

from pathlib import Path

from mm_drake import URDF_DIR
from mm_drake.models.macro import home_configuration, macro_urdf
from mm_drake.models.micro import micro_urdf
from mm_drake.models.workpieces import workpiece_urdf
from mm_drake.params import RobotParams, WorkpieceParams

PACKAGE_NAME = "mm_drake"
PACKAGE_XML = URDF_DIR / "package.xml"


def model_files(params: RobotParams) -> dict[str, str]:
    """Relative path under urdf/ -> file text for every model of ``params``."""
    files = {
        "macro/macro.urdf": macro_urdf(params.macro),
        "micro/micro.urdf": micro_urdf(params.micro, params.tool),
    }
    for kind in WorkpieceParams.KINDS:
        files[f"workpieces/{kind}.urdf"] = workpiece_urdf(params.workpiece, kind)
    return files


def package_url(relative_path: str) -> str:
    """package://mm_drake/<relative_path>, resolvable after adding PACKAGE_XML to a package map."""
    return f"package://{PACKAGE_NAME}/{relative_path}"


def write_model_files(params: RobotParams, directory: Path = URDF_DIR) -> list[Path]:
    """Writes ``model_files(params)`` under ``directory``; returns the paths written."""
    written = []
    for relative, text in model_files(params).items():
        path = directory / relative
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
        written.append(path)
    return written


__all__ = [
    "PACKAGE_NAME",
    "PACKAGE_XML",
    "home_configuration",
    "macro_urdf",
    "micro_urdf",
    "model_files",
    "package_url",
    "workpiece_urdf",
    "write_model_files",
]
