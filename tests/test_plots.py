"""The run's plots: the surface geometry they use against closed forms, the title from the
run's parameters, and a picture drawn from a short contact run."""

import matplotlib.image
import numpy as np
import pytest

from mm_drake.params import WorkpieceParams
from mm_drake.plan import SLIDE
from mm_drake.plots import (
    force_window,
    height_above_surface,
    plot_run,
    run_title,
    surface_axes,
)
from mm_drake.run import SETTLE_S, simulate, task_figures
from mm_drake.scenario import QUICK_TASK_OVERRIDES, load_scenario


def test_surface_axes_are_right_handed_and_u_runs_downhill_on_the_incline():
    angle = np.radians(20.0)
    normal = np.array([[0.0, 0.0, 1.0], [np.sin(angle), 0.0, np.cos(angle)]])
    e_u, e_v = surface_axes(normal)
    for k in range(2):
        frame = np.column_stack([e_u[k], e_v[k], normal[k]])
        np.testing.assert_allclose(frame.T @ frame, np.eye(3), atol=1e-15)
        assert np.linalg.det(frame) == pytest.approx(1.0)
    np.testing.assert_allclose(e_u[0], [1.0, 0.0, 0.0])
    # The turned x axis of the inclined plate: R_y(angle) x_W.
    np.testing.assert_allclose(e_u[1], [np.cos(angle), 0.0, -np.sin(angle)], atol=1e-15)


def test_height_above_each_surface():
    plate = WorkpieceParams(kind="flat_plate")
    p0 = np.asarray(plate.position)
    assert height_above_surface(plate, np.array([p0 + [0.1, 0.2, 0.03]]))[0] == pytest.approx(0.03)
    curved = WorkpieceParams(kind="curved_surface")
    r = curved.curvature_radius
    axis = np.asarray(curved.position) - [0.0, 0.0, r]
    phi = 0.3
    point = axis + (r + 0.01) * np.array([np.sin(phi), 0.0, np.cos(phi)]) + [0.0, 0.05, 0.0]
    assert height_above_surface(curved, point[None])[0] == pytest.approx(0.01)
    incline = WorkpieceParams(kind="inclined_plate", incline_deg=30.0)
    angle = np.radians(30.0)
    normal = np.array([np.sin(angle), 0.0, np.cos(angle)])
    point = np.asarray(incline.position) + 0.02 * normal
    assert height_above_surface(incline, point[None])[0] == pytest.approx(0.02)


def test_title_comes_from_the_run_parameters():
    scenario = load_scenario(
        "approach_slide_leave",
        ["task.desired_force_N=7.5", "impedance.stiffness=[800,800,1500]", "duration_s=1"],
    )
    title = run_title(scenario)
    assert "F_d = 7.5 N" in title and "K_s = [800, 800, 1500] N/m" in title
    assert scenario.description not in title


def test_plot_of_a_contact_run(tmp_path):
    slide = ["task.path_uv=[[0.0, 0.0], [0.02, 0.0]]", "duration_s=0.9"]
    scenario = load_scenario("approach_slide_leave", [*QUICK_TASK_OVERRIDES, *slide])
    log, _ = simulate(scenario, progress=False)
    window = force_window(log)
    slide = np.flatnonzero(log["phase"] == SLIDE)
    assert window.any() and log["t"][window][0] >= log["t"][slide[0]] + SETTLE_S - 1e-12
    assert int(window.sum()) == task_figures(scenario, log)["slide_samples"]
    path = tmp_path / "plots.png"
    plot_run(scenario, log, path)
    image = matplotlib.image.imread(path)
    assert image.shape[0] > image.shape[1] > 600


def test_title_names_what_the_task_commands():
    hold = run_title(load_scenario("disturbance"))
    assert "F_d" not in hold and "push [5, 0, 0] N from 0.5 s for 0.8 s" in hold
    assert "edge 4 N" in run_title(load_scenario("deburr_edge", ["task.edge_force_N=4"]))
