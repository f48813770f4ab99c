"""End to end: every bundled scenario runs, logs every documented key, and is deterministic."""

import json

import numpy as np
import pytest

from mm_drake.cli import main
from mm_drake.run import simulate, task_figures
from mm_drake.scenario import bundled_scenarios, load_scenario

LOG_KEYS = {
    "t": None,
    "contact_force_W": 3,
    "desired_force_W": 3,
    "p_WTool": 3,
    "X0_W": 3,
    "x_i": 3,
    "x_a_W": 3,
    "theta": 3,
    "q": 5,
    "f_measured": 5,
    "f_measured_W": 3,
    "tau_micro": 3,
    "tau_macro": 5,
    "phase": None,
}


@pytest.mark.parametrize("name", sorted(bundled_scenarios()))
def test_every_scenario_runs_a_short_horizon(name):
    # An event must start inside the run: the disturbance's push is moved to 0.1 s.
    early = ["disturbance.start_s=0.1"] if name == "disturbance" else []
    scenario = load_scenario(name, ["duration_s=0.25", *early])
    log, wall = simulate(scenario, progress=False)
    n = len(log["t"])
    assert n == 251 and wall > 0
    for key, width in LOG_KEYS.items():
        assert log[key].shape == ((n,) if width is None else (n, width)), key
        assert np.all(np.isfinite(log[key])), key
    # Ground truth and the controller's view agree at the start: the micro is centred, the
    # macro tip is at X_0 (the plan's start point) and the tool tip is l below it.
    np.testing.assert_allclose(log["x_i"][0], 0.0, atol=1e-9)
    np.testing.assert_allclose(log["x_a_W"][0], log["X0_W"][0], atol=1e-6)
    reach = scenario.robot.tool.tool_length + scenario.robot.tool.pad_radius
    assert np.linalg.norm(log["p_WTool"][0] - log["X_R_W"][0]) == pytest.approx(reach)
    # The micro holds the tool near X_0 while the servos settle (well inside its workspace).
    assert np.abs(log["x_i"]).max() < 0.5 * scenario.robot.micro.workspace_half_width
    figures = task_figures(scenario, log)
    assert figures["force_within_capacity"]
    assert figures["max_link_length_error_m"] < 1e-5


def test_two_runs_give_bitwise_identical_logs():
    scenario = load_scenario("approach_slide_leave", ["duration_s=0.2"])
    first, _ = simulate(scenario, progress=False)
    second, _ = simulate(scenario, progress=False)
    assert first.keys() == second.keys()
    for key in first:
        assert np.array_equal(first[key], second[key]), key


def test_cli_run_writes_the_outputs_and_replay_redraws(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(
        [
            "run",
            "disturbance",
            "--duration",
            "0.3",
            "--out",
            str(out),
            "--quiet",
            "--set",
            "disturbance.start_s=0.1",
        ]
    )
    assert code == 0
    assert {p.name for p in out.iterdir()} == {
        "scenario.yaml",
        "log.npz",
        "summary.json",
        "plots.png",
        "animation.html",
    }
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scenario"]["disturbance"]["start_s"] == 0.1
    assert summary["realtime_factor"] > 0
    with np.load(out / "log.npz", allow_pickle=False) as log:
        assert log["t"].shape == (301,)
        assert np.any(log["f_disturbance_W"][:, 0] == 5.0)
    (out / "animation.html").unlink()
    assert main(["replay", str(out)]) == 0
    html = (out / "animation.html").read_text()
    assert "<html" in html.lower() and len(html) > 100_000
    assert "replay" not in capsys.readouterr().err


@pytest.mark.parametrize(
    "arguments, field",
    [
        (["--set", "impedance.stiffness=[800,800]"], "impedance.stiffness"),
        (["--set", "impedance.mass=[0.1,-1,0.1]"], "impedance.mass"),
        (["--set", "no_such.key=3"], "no_such"),
        (["--duration", "-1"], "duration_s"),
    ],
)
def test_cli_bad_override_fails_cleanly(tmp_path, capsys, arguments, field):
    out = tmp_path / "bad"
    code = main(["run", "approach_slide_leave", "--out", str(out), "--quiet", *arguments])
    assert code != 0
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and field in error[0]
    assert not out.exists() or not any(out.iterdir())


def test_cli_unknown_scenario_fails_cleanly(capsys):
    assert main(["run", "no_such_scenario", "--quiet"]) != 0
    assert "unknown scenario" in capsys.readouterr().err


def test_cli_lists_the_scenarios(capsys):
    assert main(["scenarios"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == len(bundled_scenarios())
    assert any(line.startswith("approach_slide_leave") for line in lines)
