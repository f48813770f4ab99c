"""The tutorials are tests: each runs headless with the short-horizon flag and must write its
figures, and each must still run top to bottom once jupytext has turned it into a notebook.

No Jupyter kernel is installed here, so the notebook check converts each tutorial with
jupytext's Python API (``jupytext.reads(..., fmt="py:percent")``, what ``jupytext --to
notebook`` does) and then executes the notebook's code cells in order, in one fresh namespace,
in a subprocess with ``MM_DRAKE_TUTORIAL_SHORT=1``: what "Restart and run all" does in Jupyter,
without the kernel's display machinery.
"""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import jupytext
import pytest

TUTORIAL_DIR = Path(__file__).resolve().parents[1] / "tutorials"

EXPECTED_FIGURES = {
    "01_station_and_log": ["station_zero_torque.png", "log_overview.png"],
    "02_impedance_law": [
        "per_axis_response.png",
        "mass_damper_force_error.png",
        "push_response.html",
    ],
    "03_contact_equilibrium": [
        "figure8_paths.png",
        "contact_force.png",
        "approach_slide_leave.html",
    ],
    "04_approx_vs_exact": ["fig10a_by_passes.png", "fig10b.png", "cost_vs_error.png"],
    "05_redundancy": ["centring_on_off.png"],
    "06_hardware_realism": [
        "encoder_quantisation.png",
        "dual_mode_velocity.png",
        "adc_quantisation.png",
        "transport_delay.png",
    ],
    "07_replace_a_block": ["impedance_vs_hybrid.png"],
}
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"

_CELL_RUNNER = """
import json, sys
cells = json.load(open(sys.argv[1]))
namespace = {"__name__": "__main__"}
for index, source in enumerate(cells):
    exec(compile(source, f"<cell {index}>", "exec"), namespace)
"""


def _load_runner():
    spec = importlib.util.spec_from_file_location(
        "run_tutorials", TUTORIAL_DIR / "run_tutorials.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


run_tutorials = _load_runner()
SCRIPTS = {path.stem: path for path in run_tutorials.tutorials()}


def _check_figures(name: str, out_dir: Path) -> None:
    for figure in EXPECTED_FIGURES[name]:
        path = out_dir / figure
        assert path.is_file(), f"{name} did not write {figure}"
        data = path.read_bytes()
        if figure.endswith(".png"):
            assert data.startswith(PNG_SIGNATURE) and len(data) > 5000, f"{figure} is no figure"
        else:
            assert b"<html" in data[:2000].lower() and len(data) > 100_000, f"{figure} is empty"


def test_every_tutorial_is_listed():
    """The runner finds exactly the seven tutorials, and each has its expected figures."""
    assert sorted(SCRIPTS) == sorted(EXPECTED_FIGURES)


@pytest.mark.parametrize("name", sorted(EXPECTED_FIGURES))
def test_tutorial_runs_as_script(name, tmp_path):
    """Run as a plain script (short horizon), as ``make tutorials`` does; figures written."""
    passed, _, output = run_tutorials.run_one(SCRIPTS[name], tmp_path, short=True)
    assert passed, output[-3000:]
    _check_figures(name, tmp_path / name)


@pytest.mark.parametrize("name", sorted(EXPECTED_FIGURES))
def test_tutorial_runs_as_notebook(name, tmp_path):
    """jupytext turns the tutorial into a notebook with prose and code cells, whose code cells
    run top to bottom in one fresh namespace (short horizon)."""
    notebook = jupytext.reads(SCRIPTS[name].read_text(), fmt="py:percent")
    kinds = [cell.cell_type for cell in notebook.cells]
    assert kinds[0] == "markdown", "a tutorial opens with its explanation"
    assert kinds.count("markdown") >= 3 and kinds.count("code") >= 3
    cells = [cell.source for cell in notebook.cells if cell.cell_type == "code"]
    cells_file = tmp_path / "cells.json"
    cells_file.write_text(json.dumps(cells))
    out_dir = tmp_path / name
    result = subprocess.run(
        [sys.executable, "-c", _CELL_RUNNER, str(cells_file)],
        env=run_tutorials.tutorial_env(out_dir, short=True),
        capture_output=True,
        text=True,
        check=False,
    )
    assert result.returncode == 0, (result.stdout + result.stderr)[-3000:]
    _check_figures(name, out_dir)


def test_runner_reports_a_failing_tutorial(tmp_path, monkeypatch, capsys):
    """The runner exits non-zero and names the tutorial when one raises."""
    broken = tmp_path / "tutorials"
    broken.mkdir()
    (broken / "01_ok.py").write_text("print('fine')\n")
    (broken / "02_broken.py").write_text("raise RuntimeError('broken tutorial')\n")
    monkeypatch.setattr(run_tutorials, "TUTORIAL_DIR", broken)
    assert run_tutorials.main(["--out", str(tmp_path / "out"), "--short"]) == 1
    captured = capsys.readouterr()
    assert "PASS  01_ok" in captured.out and "FAIL  02_broken" in captured.out
    assert "broken tutorial" in captured.err
    assert run_tutorials.main(["--out", str(tmp_path / "out"), "01_ok"]) == 0
