"""A run folder describes itself (scenario.yaml, schema version, versions, git commit, units),
is replaced as a whole, and exports to CSV, Parquet and MAT; ``compare`` tabulates runs."""

import csv
import importlib.util
import json
import shutil
import zipfile

import numpy as np
import pytest
import scipy.io

import mm_drake
from mm_drake.cli import main
from mm_drake.compare import compare_runs, figure_table
from mm_drake.export import columns, export_run
from mm_drake.run import LOG_UNITS, SCHEMA_VERSION, load_log, run_scenario
from mm_drake.scenario import QUICK_TASK_OVERRIDES, dump_scenario, load_scenario

QUICK = [*QUICK_TASK_OVERRIDES, "duration_s=0.45", "task.desired_force_N=6"]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """One short contact run (a hurried approach and a 5 mm slide), written without HTML."""
    out = tmp_path_factory.mktemp("runs") / "quick"
    scenario = load_scenario("approach_slide_leave", QUICK)
    run_scenario(scenario, out, html=False, progress=False)
    return out


def test_the_folder_describes_itself(run_dir):
    assert {p.name for p in run_dir.iterdir()} == {
        "scenario.yaml",
        "log.npz",
        "summary.json",
        "plots.png",
    }
    scenario = load_scenario("approach_slide_leave", QUICK)
    # The resolved scenario (after the overrides) loads back to the same scenario.
    again = load_scenario(str(run_dir / "scenario.yaml"))
    assert dump_scenario(again) == dump_scenario(scenario)
    assert again.task.desired_force_N == 6.0
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["schema_version"] == SCHEMA_VERSION
    origin = summary["provenance"]
    assert origin["mm_drake"] == mm_drake.__version__
    assert origin["dependencies"]["drake"] == "1.51.1"
    assert set(origin["dependencies"]) >= {"numpy", "numba", "scipy", "pin", "osqp"}
    commit = origin["git_commit"]
    assert commit is None or len(commit.removesuffix("-dirty")) == 40
    log, meta = load_log(run_dir)
    assert meta["schema_version"] == SCHEMA_VERSION and meta["provenance"] == origin
    assert set(meta["units"]) == set(log) == set(summary["log_units"])
    assert all(meta["units"][key] == LOG_UNITS[key] for key in log)
    with zipfile.ZipFile(run_dir / "log.npz") as archive:
        assert all(info.compress_type == zipfile.ZIP_DEFLATED for info in archive.infolist())


def test_an_earlier_run_leaves_nothing_behind(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "summary.json").write_text("{}")
    (out / "animation.html").write_text("stale")
    scenario = load_scenario("disturbance", ["duration_s=0.05", "disturbance.start_s=0.01"])
    run_scenario(scenario, out, html=False, progress=False)
    names = {p.name for p in out.iterdir()}
    assert "animation.html" not in names and "summary.json" in names
    assert [p.name for p in tmp_path.iterdir()] == ["run"]


def test_a_folder_that_is_not_a_run_is_refused_untouched(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    scenario = load_scenario("disturbance", ["duration_s=0.05", "disturbance.start_s=0.01"])
    with pytest.raises(ValueError, match="not a run folder"):
        run_scenario(scenario, tmp_path, html=False, progress=False)
    assert [p.name for p in tmp_path.iterdir()] == ["notes.txt"]


def test_csv_has_one_column_per_scalar(run_dir, tmp_path):
    folder = tmp_path / "copy"
    shutil.copytree(run_dir, folder)
    assert main(["export", str(folder), "--format", "csv"]) == 0
    log, _ = load_log(folder)
    with open(folder / "log.csv", newline="") as stream:
        rows = list(csv.reader(stream))
    header, data = rows[0], np.array(rows[1:], dtype=float)
    widths = {key: 1 if value.ndim == 1 else value.shape[1] for key, value in log.items()}
    assert len(header) == sum(widths.values()) and len(data) == len(log["t"])
    assert header[0] == "t" and "contact_force_W[2]" in header and "q[4]" in header
    column = header.index("contact_force_W[2]")
    np.testing.assert_array_equal(data[:, column], log["contact_force_W"][:, 2])
    np.testing.assert_array_equal(data[:, header.index("phase")], log["phase"])


def test_mat_keeps_the_arrays_and_units(run_dir, tmp_path):
    folder = tmp_path / "copy"
    shutil.copytree(run_dir, folder)
    path = export_run(folder, "mat")
    assert path.name == "log.mat" and not list(folder.glob(".*partial*"))
    mat = scipy.io.loadmat(path)
    log, _ = load_log(folder)
    np.testing.assert_array_equal(mat["x_i"], log["x_i"])
    assert str(mat["units"]["x_i"][0, 0][0]) == "m"


@pytest.mark.skipif(importlib.util.find_spec("pyarrow") is None, reason="needs pyarrow")
def test_parquet_has_the_columns_and_their_units(run_dir, tmp_path):
    import pyarrow.parquet as pq

    folder = tmp_path / "copy"
    shutil.copytree(run_dir, folder)
    table = pq.read_table(export_run(folder, "parquet"))
    log, _ = load_log(folder)
    assert table.column_names == list(columns(log))
    assert table.schema.field("x_i[0]").metadata[b"unit"] == b"m"
    np.testing.assert_array_equal(table.column("q[4]").to_numpy(), log["q"][:, 4])


def test_parquet_without_pyarrow_is_a_clear_error(run_dir, monkeypatch):
    real = importlib.util.find_spec
    monkeypatch.setattr(
        "importlib.util.find_spec", lambda name, *a: None if name == "pyarrow" else real(name, *a)
    )
    with pytest.raises(ValueError, match=r"pip install 'mm_drake\[parquet\]'"):
        export_run(run_dir, "parquet")


def test_export_refuses_an_unknown_format(run_dir):
    with pytest.raises(ValueError, match="format"):
        export_run(run_dir, "xlsx")


def test_compare_tabulates_differences(run_dir, tmp_path, capsys):
    other = tmp_path / "other"
    shutil.copytree(run_dir, other)
    summary = json.loads((other / "summary.json").read_text())
    summary["figures"]["max_force_N"] += 1.5
    (other / "summary.json").write_text(json.dumps(summary))
    out = tmp_path / "cmp"
    assert main(["compare", str(run_dir), str(other), "--out", str(out)]) == 0
    data = json.loads((out / "compare.json").read_text())
    entry = data["figures"]["max_force_N"]
    assert entry["difference_from_first"][0] == 0.0
    assert entry["difference_from_first"][1] == pytest.approx(1.5)
    assert (out / "compare.png").stat().st_size > 10_000
    assert "max_force_N" in capsys.readouterr().out


def test_figure_table_differences():
    table = figure_table(
        [
            {"figures": {"a": 1.0, "b": [1.0, 2.0], "c": True, "d": None}},
            {"figures": {"a": 3.0, "b": [0.0, 2.5], "c": False, "e": 2.0}},
        ]
    )
    assert table["a"]["difference_from_first"] == [0.0, 2.0]
    assert table["b"]["difference_from_first"] == [[0.0, 0.0], [-1.0, 0.5]]
    assert table["c"]["difference_from_first"] == [None, None]
    assert table["e"]["values"] == [None, 2.0]


def test_compare_needs_two_runs(run_dir, tmp_path):
    with pytest.raises(ValueError, match="at least 2"):
        compare_runs([run_dir], tmp_path)
