"""A run's limits and exit status, the impedance gain bound on each side of its boundary, and
the run folder committed as a set (a failure mid-write leaves the earlier run intact)."""

import functools
import json
import os
import shutil

import numpy as np
import pytest
import scipy.linalg

from mm_drake.cli import main, run_exit_code
from mm_drake.limits import force_group_spectral_radius, run_limits, tip_masses
from mm_drake.params import RobotParams
from mm_drake.run import RUN_ID_LINE, load_log, load_run, run_scenario
from mm_drake.scenario import load_scenario
from mm_drake.surfaces import contact_stiffness

SHORT = ["--duration", "0.15", "--set", "disturbance.start_s=0.01", "--no-html", "--quiet"]
"""The options of conftest's short_run: a 0.15 s free-space hold pushed from 0.01 s."""


@pytest.fixture
def nominal(short_run):
    return short_run


def test_a_nominal_run_exits_0_with_every_limit_held(nominal):
    code, out = nominal
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    limits = summary["limits"]
    assert {"force_within_capacity", "micro_within_workspace", "finite"} <= set(limits)
    for entry in limits.values():
        assert entry["ok"] is True and {"value", "limit", "unit", "what"} <= set(entry)
    log, meta = load_log(out)
    offset = float(np.abs(log["x_i"]).max())
    assert limits["micro_within_workspace"]["value"] == pytest.approx(offset)
    assert limits["force_within_capacity"]["ok"] == summary["figures"]["force_within_capacity"]
    # One run id on every file of the set.
    assert meta["run_id"] == summary["run_id"] and len(summary["run_id"]) == 32
    first = (out / "scenario.yaml").read_text().splitlines()[0]
    assert first == f"{RUN_ID_LINE}{summary['run_id']}"


def test_a_run_whose_limit_breaks_exits_3_naming_it_last(tmp_path, capsys):
    # The push moves the tip about 4 mm; a 1 mm workspace is left at once.
    narrow = ["--set", "robot.micro.workspace_half_width=0.001", "--set", "task.desired_force_N=0"]
    code = main(["run", "disturbance", *SHORT, *narrow, "--out", str(tmp_path / "narrow")])
    out = capsys.readouterr().out.strip().splitlines()
    assert code == 3
    assert out[-1].startswith("mm-drake: limit micro_within_workspace broke: ")
    assert "> 0.001 m" in out[-1]
    summary = json.loads((tmp_path / "narrow" / "summary.json").read_text())
    assert summary["limits"]["micro_within_workspace"]["ok"] is False


def _log(n=5, force=1.0):
    return dict(
        t=np.arange(n) * 1e-3,
        contact_force_W=np.tile([0.0, 0.0, force], (n, 1)),
        x_i=np.zeros((n, 3)),
    )


def test_run_limits_against_the_micro_s_capacity_and_nan():
    scenario = load_scenario("approach_slide_leave")
    capacity = scenario.robot.micro.force_capacity
    assert run_limits(scenario, _log(force=capacity))["force_within_capacity"]["ok"]
    above = run_limits(scenario, _log(force=capacity + 0.01))["force_within_capacity"]
    assert not above["ok"] and above["value"] == pytest.approx(capacity + 0.01)
    log = _log()
    log["x_i"][2, 1] = np.nan
    limits = run_limits(scenario, log)
    assert not limits["finite"]["ok"] and limits["force_within_capacity"]["ok"]
    assert not limits["micro_within_workspace"]["ok"]
    assert limits["micro_within_workspace"]["value"] is None


def test_exit_status_3_wins_over_a_safety_stop():
    held = dict(ok=True, value=1.0, limit=2.0, unit="N", what="x")
    broke = dict(ok=False, value=3.0, limit=2.0, unit="N", what="x")
    stop = dict(
        events=[dict(t=0.5, kind="force", source="gauge", reaction="stop")], final_mode="stop"
    )
    assert run_exit_code(dict(limits=dict(a=held))) == (0, None)
    code, line = run_exit_code(dict(limits=dict(a=held), safety=stop))
    assert code == 4 and "stopped" in line and "0.5" in line
    code, line = run_exit_code(dict(limits=dict(a=broke), safety=stop))
    assert code == 3 and line.startswith("mm-drake: limit a broke")
    run = dict(final_mode="run", events=[])
    assert run_exit_code(dict(limits=dict(a=held), safety=run))[0] == 0


def test_the_cli_exits_4_when_the_safety_monitor_stopped_the_task(monkeypatch, tmp_path, capsys):
    def stopped(scenario, out, **options):
        return dict(
            sim_time_s=0.1,
            wall_time_s=1.0,
            realtime_factor=0.1,
            figures={},
            limits={},
            safety=dict(
                events=[dict(t=0.2, kind="k", source="s", reaction="stop")], final_mode="stop"
            ),
        )

    monkeypatch.setattr("mm_drake.run.run_scenario", stopped)
    assert main(["run", "approach_slide_leave", "--quiet", "--out", str(tmp_path / "o")]) == 4
    assert "safety monitor stopped" in capsys.readouterr().out.strip().splitlines()[-1]


def test_a_simulation_that_fails_numerically_exits_3(monkeypatch, tmp_path, capsys):
    def diverge(scenario, **options):
        raise RuntimeError("MultibodyPlant's discrete update: the Hessian has NaN entries")

    monkeypatch.setattr("mm_drake.run.simulate", diverge)
    out = tmp_path / "o"
    assert main(["run", "approach_slide_leave", "--quiet", "--out", str(out)]) == 3
    captured = capsys.readouterr()
    assert captured.out.strip().splitlines()[-1].startswith("mm-drake: limit finite broke")
    assert "Traceback" not in captured.err and not out.exists()


def test_the_help_lists_the_exit_status(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    text = capsys.readouterr().out
    assert "exit status:" in text
    for code in ("0  ran", "2  bad input", "3  ran, but a limit broke", "4  the safety monitor"):
        assert code in text


# --- the impedance gain bound ---------------------------------------------------------------

T = 5.0e-4
"""The force group's period, s."""


def test_without_contact_the_bound_is_jurys_test_of_the_sampled_double_integrator():
    # Jury: C T / M < 2 and K T / 2 < C (independent closed form, see docs/limits.md).
    m, mass, damping = 0.25, 0.2, 12.0
    k_edge = 2.0 * damping / T
    radius = lambda M, C, K: force_group_spectral_radius(  # noqa: E731
        M, C, K, tip_mass=m, contact_stiffness=0.0, period=T
    )
    assert radius(mass, damping, 0.999 * k_edge) < 1.0 < radius(mass, damping, 1.001 * k_edge)
    m_edge = damping * T / 2.0
    assert radius(1.001 * m_edge, damping, 1.0) < 1.0 < radius(0.999 * m_edge, damping, 1.0)


@functools.cache
def _zero_order_hold(m, k_e, period):
    """(Phi, Gamma) of the spring-mass m x'' = -k_e x + u over one period, by the matrix
    exponential of the augmented continuous system (independent of the closed form)."""
    augmented = np.zeros((3, 3))
    augmented[:2, :2] = [[0.0, 1.0], [-k_e / m, 0.0]]
    augmented[1, 2] = 1.0 / m
    step = scipy.linalg.expm(augmented * period)
    return step[:2, :2], step[:2, 2:]


def _expm_radius(mass, damping, stiffness, m, k_e, period):
    """The force group's closed loop discretised independently (``_zero_order_hold``)."""
    ratio = m / mass
    gains = np.array([[ratio * stiffness + (ratio - 1.0) * k_e, ratio * damping]])
    phi, gamma = _zero_order_hold(m, k_e, period)
    return float(np.abs(np.linalg.eigvals(phi - gamma @ gains)).max())


@pytest.mark.parametrize("gains", [(0.2, 12.0, 1000.0), (0.5, 44.0, 2000.0), (1.0, 5.0, 40000.0)])
def test_the_bound_matches_an_independent_discretisation(gains):
    robot = RobotParams()
    k_e = contact_stiffness(robot)
    for m in tip_masses(robot):
        ours = force_group_spectral_radius(*gains, tip_mass=m, contact_stiffness=k_e, period=T)
        assert ours == pytest.approx(_expm_radius(*gains, m, k_e, T), rel=1e-9)


def _edge(f, low, high):
    """The x in [low, high] where f(x) crosses 1 (bisection on f(low) < 1 < f(high))."""
    for _ in range(40):
        mid = 0.5 * (low + high)
        low, high = (mid, high) if f(mid) < 1.0 else (low, mid)
    return 0.5 * (low + high)


def test_a_scenario_s_gains_are_refused_just_beyond_the_boundary_and_accepted_inside():
    scenario = load_scenario("approach_slide_leave")
    mass, damping = scenario.impedance.mass[0], scenario.impedance.damping[0]
    robot = scenario.robot
    k_e = contact_stiffness(robot)
    masses = tip_masses(robot)

    def worst(stiffness):
        return max(_expm_radius(mass, damping, stiffness, m, k_e, T) for m in masses)

    k_edge = _edge(worst, 1000.0, 1.0e6)
    inside = load_scenario("approach_slide_leave", [f"impedance.stiffness={[0.99 * k_edge] * 3}"])
    assert inside.impedance.stiffness[0] == pytest.approx(0.99 * k_edge)
    with pytest.raises(ValueError, match=r"impedance\.mass/damping/stiffness\[0\]: .* unstable"):
        load_scenario("approach_slide_leave", [f"impedance.stiffness={[1.01 * k_edge] * 3}"])

    def worst_mass(inverse_mass):
        return max(_expm_radius(1.0 / inverse_mass, damping, 1000.0, m, k_e, T) for m in masses)

    m_edge = 1.0 / _edge(worst_mass, 1.0, 1.0e6)
    load_scenario("approach_slide_leave", [f"impedance.mass={[1.01 * m_edge] * 3}"])
    with pytest.raises(ValueError, match=r"impedance\.mass/damping/stiffness\[0\]"):
        load_scenario("approach_slide_leave", [f"impedance.mass={[0.99 * m_edge] * 3}"])


def test_a_boundary_study_may_turn_the_stability_bound_off():
    stiff = ["impedance.stiffness=[1e12,1e12,1e12]"]
    with pytest.raises(ValueError, match="unstable"):
        load_scenario("approach_slide_leave", stiff)
    off = load_scenario("approach_slide_leave", [*stiff, "impedance.refuse_unstable_gains=false"])
    assert off.impedance.stiffness == [1e12] * 3
    with pytest.raises(ValueError, match="cannot reach"):
        load_scenario(
            "approach_slide_leave",
            ["impedance.stiffness=[10,10,10]", "impedance.refuse_unstable_gains=false"],
        )


def test_the_stiffness_must_reach_the_task_force_inside_the_workspace():
    reach = RobotParams().micro.workspace_half_width
    edge = 10.0 / reach  # approach_slide_leave presses 10 N
    load_scenario("approach_slide_leave", [f"impedance.stiffness={[1.01 * edge] * 3}"])
    with pytest.raises(ValueError, match=r"impedance\.stiffness\[0\]: .* cannot reach"):
        load_scenario("approach_slide_leave", [f"impedance.stiffness={[0.99 * edge] * 3}"])


# --- the run folder committed as a set ------------------------------------------------------


def _snapshot(folder):
    return {p.name: p.read_bytes() for p in folder.iterdir()}


@pytest.fixture
def earlier_run(nominal, tmp_path, monkeypatch):
    """A copy of the nominal run folder, and run_scenario made to reuse its log (no
    simulation)."""
    _, out = nominal
    folder = tmp_path / "run"
    shutil.copytree(out, folder)
    log, _ = load_log(out)
    monkeypatch.setattr("mm_drake.run.simulate", lambda scenario, **options: (log, 1.0))
    return folder


def _scenario():
    return load_scenario("disturbance", ["duration_s=0.15", "disturbance.start_s=0.01"])


def test_a_failure_mid_write_leaves_the_earlier_set_intact(earlier_run, monkeypatch):
    before = _snapshot(earlier_run)

    def fail(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr("mm_drake.plots.plot_run", fail)
    with pytest.raises(OSError, match="No space"):
        run_scenario(_scenario(), earlier_run, html=False, progress=False)
    assert _snapshot(earlier_run) == before
    assert [p.name for p in earlier_run.parent.iterdir()] == ["run"]


def test_a_failure_while_renaming_the_set_into_place_restores_the_earlier_set(
    earlier_run, monkeypatch
):
    before = _snapshot(earlier_run)
    real = os.replace

    def replace(source, target):
        if os.path.basename(str(source)).startswith(".run.") and str(target) == str(earlier_run):
            raise OSError(5, "Input/output error")
        real(source, target)

    monkeypatch.setattr("mm_drake.run.os.replace", replace)
    with pytest.raises(OSError, match="Input/output"):
        run_scenario(_scenario(), earlier_run, html=False, progress=False)
    assert _snapshot(earlier_run) == before
    assert [p.name for p in earlier_run.parent.iterdir()] == ["run"]


def test_a_new_run_replaces_the_whole_set_with_a_new_run_id(earlier_run):
    old = json.loads((earlier_run / "summary.json").read_text())["run_id"]
    summary = run_scenario(_scenario(), earlier_run, html=False, progress=False)
    assert summary["run_id"] != old
    _, loaded, _, meta = load_run(earlier_run)
    assert loaded["run_id"] == meta["run_id"] == summary["run_id"]
