"""The force-task acceptance figures of the whole robot, full-length runs: slow."""

import numpy as np
import pytest

from mm_drake.plan import TRANSFER
from mm_drake.run import simulate, task_figures
from mm_drake.scenario import load_scenario
from mm_drake.systems.planner import TrajectoryPlanner

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def runs():
    return {}


def _figures(runs, name):
    if name not in runs:
        scenario = load_scenario(name)
        log, _ = simulate(scenario, progress=False)
        runs[name] = (scenario, log, task_figures(scenario, log))
    return runs[name]


@pytest.mark.parametrize("name", ["approach_slide_leave", "polish_incline", "polish_curved"])
def test_force_tracking_along_the_surface_normal(runs, name):
    scenario, log, figures = _figures(runs, name)
    desired = scenario.task.desired_force_N
    assert figures["normal_force_rms_error_N"] <= 0.2
    assert figures["normal_force_max_error_N"] <= 1.0
    assert figures["first_touch_peak_N"] <= 1.5 * desired
    assert figures["micro_offset_inside_half_workspace"]
    assert figures["max_force_N"] <= 29.4


def test_figure_8_slide_length_and_speed(runs):
    scenario, log, figures = _figures(runs, "approach_slide_leave")
    assert scenario.task.desired_force_N == 10.0
    assert figures["slide_length_m"] >= 0.15
    sliding = log["phase"] == 3
    speed = np.linalg.norm(np.diff(log["p_WTool"][sliding], axis=0), axis=1) / np.diff(
        log["t"][sliding]
    )
    assert np.percentile(speed, 50) >= 0.049


def test_deburr_presses_into_the_edge(runs):
    scenario, _, figures = _figures(runs, "deburr_edge")
    assert figures["normal_force_rms_error_N"] <= 0.2
    assert figures["edge_force_mean_N"] == pytest.approx(scenario.task.edge_force_N, rel=0.1)


def test_disturbance_deflection_is_f_over_k_and_returns(runs):
    scenario, _, figures = _figures(runs, "disturbance")
    deflection = np.asarray(figures["deflection_m"])
    expected = np.asarray(figures["expected_deflection_m"])
    pushed = np.abs(expected) > 0
    np.testing.assert_allclose(deflection[pushed], expected[pushed], rtol=0.03)
    assert np.all(np.abs(deflection[~pushed]) < 0.03 * np.abs(expected).max())
    assert figures["return_error_m"] < 0.03 * np.abs(expected).max()


def test_centring_keeps_the_micro_inside_half_its_workspace(runs):
    """Centring: X_0 moves 0.3 m at 0.2 m/s; the micro's offset stays inside half its
    workspace and is back within 1 mm of the centre in under 1 s after X_0 stops; the QP's
    limits hold."""
    scenario, log, figures = _figures(runs, "transfer")
    t = log["t"]
    assert figures["micro_offset_inside_half_workspace"]
    _, end = TrajectoryPlanner(scenario).plan.phase_times(TRANSFER)
    travel = np.linalg.norm(log["X0_W"][-1] - log["X0_W"][0])
    assert travel == pytest.approx(0.3, abs=1e-6)
    settled = t >= end + 1.0
    assert np.abs(log["x_i"][settled]).max() <= 1e-3
    limits = scenario.macro_control.trajectory
    assert np.abs(log["xd_ad"]).max() <= limits.velocity_limit + 1e-9
    assert np.abs(log["xdd_ad"]).max() <= limits.acceleration_limit + 1e-9
