"""The sweep engine and ``mm-drake sweep``: the grid, failing and crashing cases, a sweep
stopped midway and resumed, the local and the Ray backends on the same 2x2 grid."""

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from mm_drake.cli import main
from mm_drake.scenario import QUICK_TASK_OVERRIDES, load_scenario
from mm_drake.sweep import Case, grid_cases, load_results, parse_grid, run_cases

REPO = Path(__file__).resolve().parents[1]
QUICK = [o for o in QUICK_TASK_OVERRIDES if not o.startswith(("duration_s", "task.path_uv"))]
SLIDE = "task.path_uv=[[0.0, 0.0], [0.015, 0.0]]"
"""A 15 mm slide: 0.6 s covers the approach, the press and 0.15 s of tracking."""
DURATION = "0.6"
FORCES = "task.desired_force_N=[6.0, 12.0]"
STIFFNESS = "impedance.stiffness=[[800, 800, 1000], [1000, 1000, 1500]]"


def _sets(overrides):
    return [arg for override in overrides for arg in ("--set", override)]


def _csv(path):
    with open(path, newline="") as stream:
        return list(csv.DictReader(stream))


# --- the grid and its syntax -------------------------------------------------------------------


def test_grid_is_the_product_last_key_fastest():
    grid = parse_grid(["a.b=[1, 2]", "c=[x, y, z]"])
    assert grid == {"a.b": [1, 2], "c": ["x", "y", "z"]}
    cases = grid_cases(grid)
    assert len(cases) == 6
    assert cases[:4] == [
        {"a.b": 1, "c": "x"},
        {"a.b": 1, "c": "y"},
        {"a.b": 1, "c": "z"},
        {"a.b": 2, "c": "x"},
    ]
    # Values that are lists themselves (a stiffness per axis).
    assert parse_grid([STIFFNESS])["impedance.stiffness"][1] == [1000, 1000, 1500]


@pytest.mark.parametrize(
    "flags",
    [
        ["--grid", "task.desired_force_N"],
        ["--grid", "task.desired_force_N=6.0"],
        ["--grid", "task.desired_force_N=[6.0, 12.0"],
        ["--grid", "=[1, 2]"],
        ["--grid", "task..desired_force_N=[1, 2]"],
        ["--grid", "task.desired_force_N=[]"],
        ["--grid", "a=[1]", "--grid", "a=[2]"],
    ],
)
def test_bad_grid_is_exit_2_with_one_line_naming_the_flag(tmp_path, capsys, flags):
    out = tmp_path / "sweep"
    assert main(["sweep", "approach_slide_leave", *flags, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("mm-drake: error: --grid "), err
    assert not out.exists()


def test_bad_cases_file_and_flags_are_exit_2(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("task.desired_force_N: 6.0\n")  # a mapping, not a list of mappings
    for flags, start in (
        (["--cases", str(bad)], f"--cases {bad}"),
        (["--cases", str(tmp_path / "none.yaml")], "--cases"),
        ([], "--grid or --cases"),
        (["--grid", "a=[1]", "--cases", str(bad)], "--grid or --cases"),
        (["--grid", "a=[1]", "--address", "auto"], "--address"),
        (["--grid", "a=[1]", "--workers", "0"], "--workers 0"),
    ):
        argv = ["sweep", "approach_slide_leave", *flags, "--out", str(tmp_path / "o")]
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith(f"mm-drake: error: {start}"), (flags, err)


# --- the engine with a cheap run_one -------------------------------------------------------


def _square(case, folder):
    """A case that writes x^2 to its folder, fails for x = 3 and kills its worker for x = 5."""
    x = case.params["x"]
    if x == 3:
        raise ValueError(f"x = {x}: not allowed")
    if x == 5:
        os._exit(7)
    if x == 6:
        os.kill(os.getpid(), signal.SIGKILL)
    folder.mkdir()
    (folder / "square.txt").write_text(str(x * x))
    return {"square": x * x, "nested": {"half": x / 2}, "list": [x, x]}


def test_failing_and_crashing_cases_are_recorded_and_the_others_go_on(tmp_path):
    cases = [Case(f"c{x}", {"x": x}) for x in range(8)]
    records = run_cases(cases, _square, out_dir=tmp_path, workers=2, progress=False)
    status = {r.name: r.status for r in records}
    assert status == {
        **{f"c{x}": "ok" for x in (0, 1, 2, 4, 7)},
        "c3": "ValueError",
        "c5": "crash",
        "c6": "crash",
    }
    by_name = {r.name: r for r in records}
    assert by_name["c3"].error == "x = 3: not allowed"
    assert "exit code 7" in by_name["c5"].error
    assert "SIGKILL" in by_name["c6"].error
    rows = _csv(tmp_path / "results.csv")
    assert [row["case"] for row in rows] == [f"c{x}" for x in range(8)]
    assert list(rows[0])[:5] == ["case", "x", "status", "error", "wall_s"]
    for row in rows:
        x = int(row["x"])
        ok = row["status"] == "ok"
        assert row["square"] == (str(x * x) if ok else "")
        assert row["nested.half"] == (repr(x / 2) if ok else "")
        assert "list" not in row
        assert (tmp_path / "cases" / row["case"] / "square.txt").is_file() == ok
    assert (tmp_path / "cases" / "c7" / "square.txt").read_text() == "49"
    assert load_results(tmp_path) == records


SCRIPT = """\
import sys
import time
from pathlib import Path

from mm_drake.sweep import Case, run_cases

LOG = Path(sys.argv[2]) if __name__ == "__main__" else None
STOPPED = __name__ == "__main__"  # the run that is stopped: cases 4 on outlast the stop


def run_one(case, folder):
    with open(LOG, "a") as stream:
        stream.write(case.name + "\\n")
    time.sleep(60.0 if STOPPED and case.params["k"] >= 4 else 0.4)
    folder.mkdir()
    (folder / "value.txt").write_text(str(3 * case.params["k"]))
    return {"triple": 3 * case.params["k"]}


CASES = [Case(f"case{k}", {"k": k}) for k in range(10)]
if __name__ == "__main__":
    run_cases(CASES, run_one, out_dir=Path(sys.argv[1]), workers=2, progress=False,
              spec={"what": "triple"})
"""


def test_a_stop_signal_between_the_two_results_files_waits_until_both_are_written(
    tmp_path, monkeypatch
):
    """A SIGTERM arriving after results.json is written and before results.csv is held: both
    files are written and list the same case before the sweep's KeyboardInterrupt (before the
    hold, the stop could land between them and a resume reran a case the CSV showed as ok)."""
    import mm_drake.sweep as sweep

    written = []
    write = sweep._write_atomic

    def write_then_stop(path, text):
        write(path, text)
        written.append(path.name)
        if len(written) == 1:
            os.kill(os.getpid(), signal.SIGTERM)

    monkeypatch.setattr(sweep, "_write_atomic", write_then_stop)
    record = sweep.CaseResult("case0", {"k": 0}, "ok", None, {"triple": 0}, 0.1, {})
    previous = signal.getsignal(signal.SIGTERM)
    with pytest.raises(KeyboardInterrupt, match="SIGTERM"):
        with sweep._INTERRUPTS.installed():
            sweep._save(tmp_path, [record])
    assert written == ["results.json", "results.csv"]
    assert [r.name for r in load_results(tmp_path)] == ["case0"]
    assert [row["case"] for row in _csv(tmp_path / "results.csv")] == ["case0"]
    assert signal.getsignal(signal.SIGTERM) == previous


def test_stopped_sweep_resumes_without_rerunning_finished_cases(tmp_path):
    script = tmp_path / "triple.py"
    script.write_text(SCRIPT)
    out, log = tmp_path / "sweep", tmp_path / "started.txt"
    env = dict(os.environ, PYTHONPATH=str(REPO))
    process = subprocess.Popen(
        [sys.executable, str(script), str(out), str(log)], env=env, stderr=subprocess.PIPE
    )
    deadline = time.monotonic() + 60.0
    try:
        while time.monotonic() < deadline:
            if (out / "results.csv").is_file() and sum(
                row["status"] == "ok" for row in _csv(out / "results.csv")
            ) >= 3:
                break
            time.sleep(0.05)
        process.send_signal(signal.SIGTERM)
        process.wait(timeout=30)
    finally:
        process.kill()
    rows = _csv(out / "results.csv")
    finished = {row["case"] for row in rows if row["status"] == "ok"}
    assert 3 <= len(finished) < 10, "stopped midway"
    stamps = {name: (out / "cases" / name / "value.txt").stat().st_mtime_ns for name in finished}
    time.sleep(1.0)
    started_before = log.read_text().split()
    assert len(started_before) < 10, "the workers stopped with the sweep"
    # Resume in this process with the same cases and run_one.
    namespace = {}
    exec(compile(SCRIPT, str(script), "exec"), namespace)
    log.write_text("")
    namespace["LOG"] = log
    records = run_cases(
        namespace["CASES"],
        namespace["run_one"],
        out_dir=out,
        workers=2,
        resume=True,
        progress=False,
        spec={"what": "triple"},
    )
    rerun = log.read_text().split()
    assert not finished & set(rerun)
    assert sorted(rerun) == sorted(f"case{k}" for k in range(10) if f"case{k}" not in finished)
    assert all(r.ok for r in records)
    assert [r.result["triple"] for r in records] == [3 * k for k in range(10)]
    for name, stamp in stamps.items():
        assert (out / "cases" / name / "value.txt").stat().st_mtime_ns == stamp
    rows = _csv(out / "results.csv")
    assert [row["triple"] for row in rows] == [str(3 * k) for k in range(10)]
    sweep = json.loads((out / "sweep.json").read_text())
    assert len(sweep["commands"]) == 2 and sweep["spec"] == {"what": "triple"}
    # A finished case whose folder lost a file is run again; a different sweep is refused.
    (out / "cases" / "case4" / "value.txt").unlink()
    log.write_text("")
    run_cases(
        namespace["CASES"],
        namespace["run_one"],
        out_dir=out,
        workers=1,
        resume=True,
        progress=False,
        spec={"what": "triple"},
    )
    assert log.read_text().split() == ["case4"]
    with pytest.raises(ValueError, match="different sweep .*what differ"):
        run_cases(
            namespace["CASES"],
            namespace["run_one"],
            out_dir=out,
            resume=True,
            spec={"what": "quadruple"},
        )


# --- mm-drake sweep on real runs -------------------------------------------------------------


def _sweep_argv(out, *extra):
    return [
        "--quiet",
        "sweep",
        "approach_slide_leave",
        *_sets([*QUICK, SLIDE]),
        "--duration",
        DURATION,
        *extra,
        "--out",
        str(out),
    ]


def test_a_bad_grid_value_fails_its_case_only(tmp_path, capsys):
    out = tmp_path / "sweep"
    argv = _sweep_argv(out, "--grid", "task.desired_force_N=[-1.0, 8.0]", "--workers", "2")
    assert main(argv) == 1
    captured = capsys.readouterr()
    assert "1 of 2 cases failed: case000" in captured.err
    rows = _csv(out / "results.csv")
    assert [row["status"] for row in rows] == ["ValueError", "ok"]
    assert rows[0]["error"].startswith("task.desired_force_N")
    assert float(rows[1]["task.desired_force_N"]) == 8.0
    # The good case is a run folder as `mm-drake run` writes it, its figures in the row.
    folder = out / "cases" / "case001"
    assert sorted(p.name for p in folder.iterdir()) == [
        "log.npz",
        "plots.png",
        "scenario.yaml",
        "summary.json",
    ]
    assert load_scenario(str(folder / "scenario.yaml")).task.desired_force_N == 8.0
    figures = json.loads((folder / "summary.json").read_text())["figures"]
    assert float(rows[1]["normal_force_rms_error_N"]) == figures["normal_force_rms_error_N"]
    assert float(rows[1]["first_touch_peak_N"]) == figures["first_touch_peak_N"]
    sweep = json.loads((out / "sweep.json").read_text())
    assert sweep["spec"]["grid"] == {"task.desired_force_N": [-1.0, 8.0]}
    assert sweep["spec"]["base_scenario"]["name"] == "approach_slide_leave"
    assert sweep["commands"][0].startswith("mm-drake --quiet sweep approach_slide_leave")
    # Resuming with another grid is refused with one line.
    other = _sweep_argv(out, "--grid", "task.desired_force_N=[8.0]", "--resume")
    assert main(other) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "different sweep (cases, grid differ)" in err[0], err


@pytest.mark.slow
def test_the_2x2_grid_is_identical_on_ray_and_locally(tmp_path):
    pytest.importorskip("ray")
    local, ray = tmp_path / "local", tmp_path / "ray"
    grid = ("--grid", FORCES, "--grid", STIFFNESS)
    assert main(_sweep_argv(local, *grid, "--workers", "2")) == 0
    assert main(_sweep_argv(ray, *grid, "--workers", "2", "--backend", "ray")) == 0
    runs = {name: load_results(path) for name, path in (("local", local), ("ray", ray))}
    assert [r.params for r in runs["local"]] == [
        {"task.desired_force_N": f, "impedance.stiffness": k}
        for f in (6.0, 12.0)
        for k in ([800, 800, 1000], [1000, 1000, 1500])
    ]
    for here, there in zip(runs["local"], runs["ray"], strict=True):
        assert here.ok and there.ok
        assert here.params == there.params
        assert here.result == there.result
        assert set(here.files) == set(there.files)
        assert here.result["normal_force_rms_error_N"] is not None
        summaries = [
            json.loads((path / "cases" / here.name / "summary.json").read_text())
            for path in (local, ray)
        ]
        for summary in summaries:
            del summary["wall_time_s"], summary["realtime_factor"], summary["run_id"]
        assert summaries[0] == summaries[1]
        with (
            np.load(local / "cases" / here.name / "log.npz") as a,
            np.load(ray / "cases" / there.name / "log.npz") as b,
        ):
            for key in a.files:
                if key != "_meta":
                    np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    # The last case's figures are those of the same run made directly (mm-drake run).
    direct = tmp_path / "direct"
    run = [
        "--quiet",
        "run",
        "approach_slide_leave",
        *_sets([*QUICK, SLIDE, "impedance.stiffness=[1000, 1000, 1500]"]),
        "--set",
        "task.desired_force_N=12.0",
        "--duration",
        DURATION,
        "--no-html",
        "--out",
        str(direct),
    ]
    code = main(run)
    summary = json.loads((direct / "summary.json").read_text())
    # The hurried quick approach at 12 N may touch above the payload: then the run exits 3.
    broke = not all(check["ok"] for check in summary["limits"].values())
    assert code == (3 if broke else 0)
    figures = summary["figures"]
    assert runs["ray"][3].result == figures
    # Each case ran with its grid values (its run folder's scenario.yaml). The slide's mean
    # force is no check here: the hurried quick approach may touch above 2 F_d, and the safety
    # monitor then retreats the tool for the rest of this short run.
    for record in runs["ray"]:
        ran = yaml.safe_load((ray / "cases" / record.name / "scenario.yaml").read_text())
        assert ran["task"]["desired_force_N"] == record.params["task.desired_force_N"]
        assert ran["impedance"]["stiffness"] == record.params["impedance.stiffness"]


def test_cases_file_over_a_scenario_file(tmp_path, capsys):
    """--cases gives the cases one by one; a scenario .yaml is read once, by the sweep (no
    simulation here: both values are refused by the scenario's checks, each in its own case)."""
    scenario = tmp_path / "my_task.yaml"
    scenario.write_text("description: a plate task\nrobot:\n  workpiece: {kind: flat_plate}\n")
    cases = tmp_path / "cases.yaml"
    cases.write_text(
        "- {task.desired_force_N: 40.0}\n"
        "- {task.desired_force_N: 5.0, impedance.stiffness: [1, 2]}\n"
    )
    out = tmp_path / "sweep"
    assert main(["--quiet", "sweep", str(scenario), "--cases", str(cases), "--out", str(out)]) == 1
    rows = _csv(out / "results.csv")
    assert [row["case"] for row in rows] == ["case000", "case001"]
    assert list(rows[0])[:4] == ["case", "task.desired_force_N", "impedance.stiffness", "status"]
    assert [row["status"] for row in rows] == ["ValueError", "ValueError"]
    assert rows[0]["error"].startswith("task.desired_force_N")
    assert rows[1]["error"].startswith("impedance.stiffness")
    assert rows[1]["impedance.stiffness"] == "[1, 2]" and rows[0]["impedance.stiffness"] == ""
    sweep = json.loads((out / "sweep.json").read_text())
    assert sweep["spec"]["grid"] is None
    assert sweep["spec"]["base_scenario"]["name"] == "my_task"
    assert "case000, case001" in capsys.readouterr().err
