"""Tests of the Figure 10 reproduction (mm_drake.figures.fig10)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.optimize

from mm_drake.dynamics.micro_dynamics import BaseMotion, impedance_torque
from mm_drake.figures.fig10 import (
    FIGURE10_R_WM,
    NEWTONS_PER_LBF,
    PAPER_DIRECTION_BOUND_DEG,
    PAPER_MAGNITUDE_BOUND_PCT,
    RELATIVE_ERROR_FLOOR,
    Figure10Params,
    ForceErrorStudy,
    write_fig10,
)
from mm_drake.kinematics import micro_approx, micro_exact
from mm_drake.kinematics.micro_geometry import MicroGeometry
from mm_drake.kinematics.micro_ik import MicroWorkspace
from mm_drake.layouts import FORCE_READING, MACRO_STATE, MICRO_SENSORS, PLANNER_TARGETS
from mm_drake.params import ImpedanceParams, RobotParams
from mm_drake.systems.impedance_force import ImpedanceForceGroup

SMALL = Figure10Params(offsets=21, grid=9, timing_calls=200)


@pytest.fixture(scope="module")
def fig10(tmp_path_factory):
    out = tmp_path_factory.mktemp("fig10")
    summary = write_fig10(out, SMALL)
    return out, summary


def test_writes_the_json_and_both_plots(fig10):
    out, summary = fig10
    data = json.loads((out / "fig10.json").read_text())
    assert data == json.loads(json.dumps(summary))
    for key in (
        "offsets_m",
        "fig10a",
        "fig10b",
        "max_magnitude_error_pct",
        "max_direction_error_deg",
        "workspace_grid",
    ):
        assert key in data
    assert len(data["offsets_m"]) == 21 and len(data["fig10b"]) == 3
    for name in ("fig10a.png", "fig10b.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    np.testing.assert_allclose(data["force_N"], 17.7929, rtol=1e-4)
    expected_max = max(max(s["magnitude_error_pct"]) for s in [data["fig10a"], *data["fig10b"]])
    assert data["max_magnitude_error_pct"] == expected_max


def test_error_vanishes_at_the_centre_and_grows_towards_the_edge(fig10):
    _, data = fig10
    offsets = np.array(data["offsets_m"])
    magnitude = np.array(data["fig10a"]["magnitude_error_pct"])
    direction = np.array(data["fig10a"]["direction_error_deg"])
    centre = int(np.argmin(np.abs(offsets)))
    # the approximate kinematics are exact at the centre (micro_approx)
    assert magnitude[centre] < 1e-9 and direction[centre] < 1e-6
    assert np.all(np.diff(direction[centre:]) > 0) and np.all(np.diff(direction[: centre + 1]) < 0)
    assert np.all(np.diff(magnitude[centre:]) > 0)


def test_paper_bounds_hold_on_the_figure_and_over_the_10_degree_workspace(fig10):
    # paper §3.0: "never exceeds 2 percent in magnitude and 1 degree in orientation"; the
    # workspace grid covers every point of the cube where the links stay within 10 deg, at rest
    # and at each Figure 10b velocity
    _, data = fig10
    assert data["approximation_passes"] == micro_approx.APPROXIMATION_PASSES
    assert data["max_magnitude_error_pct"] <= PAPER_MAGNITUDE_BOUND_PCT
    assert data["max_direction_error_deg"] <= PAPER_DIRECTION_BOUND_DEG
    grid = data["workspace_grid"]
    assert grid["points"] > 300 and 9.0 < grid["max_link_angle_deg"] <= 10.0
    assert len(grid["sets"]) == 1 + len(SMALL.speeds)
    assert grid["max_magnitude_error_pct"] <= PAPER_MAGNITUDE_BOUND_PCT
    assert grid["max_direction_error_deg"] <= PAPER_DIRECTION_BOUND_DEG
    assert grid["met_paper_bounds"] and data["paper_bounds"]["met_by_figure"]
    # where |F_exact| is below the relative-error floor the absolute error is still small
    assert grid["max_force_error_pct_of_external"] <= PAPER_MAGNITUDE_BOUND_PCT
    np.testing.assert_allclose(
        grid["relative_error_floor_N"], RELATIVE_ERROR_FLOOR * np.linalg.norm(data["force_N"])
    )


def test_one_pass_of_the_link_angle_recipe_misses_the_paper_bound_at_the_edge():
    # why micro_approx.APPROXIMATION_PASSES > 1: the link angles taken from the first-order tip
    # A sin(theta) give 2.9 % / 1.15 deg at the +25 mm edge along x (links at 9.6 deg)
    edge = np.array([0.025, 0.0, 0.0])
    magnitude, direction, _ = ForceErrorStudy.nominal(passes=1).errors(edge, np.zeros(3))
    assert magnitude > PAPER_MAGNITUDE_BOUND_PCT and direction > PAPER_DIRECTION_BOUND_DEG
    magnitude, direction, _ = ForceErrorStudy.nominal().errors(edge, np.zeros(3))
    assert magnitude < 0.1 * PAPER_MAGNITUDE_BOUND_PCT
    assert direction < 0.1 * PAPER_DIRECTION_BOUND_DEG


def test_the_commanded_force_vanishes_inside_the_workspace():
    # the reason for RELATIVE_ERROR_FLOOR: at this configuration any error is infinite in %
    study = ForceErrorStudy.nominal()
    solution = scipy.optimize.root(
        lambda tip: study.forces(tip, np.zeros(3))[0], np.array([-0.01, -0.01, -0.015])
    )
    assert solution.success
    assert np.abs(study.forces(solution.x, np.zeros(3))[0]).max() < 1e-9
    workspace = MicroWorkspace.from_params(study.robot.micro)
    assert workspace.in_workspace(solution.x[None])[0]


def test_the_two_laws_agree_exactly_at_the_centre_for_any_velocity():
    study = ForceErrorStudy.nominal()
    f_exact, f_approx = study.forces(np.zeros(3), np.array([0.3, -0.2, 0.1]))
    np.testing.assert_allclose(f_approx, f_exact, rtol=1e-12, atol=1e-12)
    # at rest at the centre J = A I, so F = Lambda M_s^-1 F_ext - F_ext - M_T R^T g with
    # Lambda = M_T + I_arm / A^2 (micro_dynamics), R = diag(1, -1, -1) (tool pointing down)
    f_rest, _ = study.forces(np.zeros(3), np.zeros(3))
    robot = study.robot
    m_t = np.array(robot.micro.tip_mass_per_axis(robot.tool.spindle_mass))
    lam = m_t + np.array(robot.micro.arm_inertia) / np.array(robot.micro.arm_length) ** 2
    f_ext = np.full(3, 4 * NEWTONS_PER_LBF)
    expected = lam / np.array(study.impedance.mass) * f_ext - f_ext - m_t * [0.0, 0.0, 9.81]
    np.testing.assert_allclose(f_rest, expected, rtol=1e-12)


def test_bad_sampling_is_rejected(tmp_path):
    with pytest.raises(ValueError, match="offsets"):
        write_fig10(tmp_path, Figure10Params(offsets=0))
    for passes in (0, 2.5):
        with pytest.raises(ValueError, match="approximation_passes"):
            write_fig10(tmp_path, Figure10Params(approximation_passes=passes))


@pytest.mark.parametrize("kinematics", ["approx", "exact"])
def test_figure_10_law_is_the_law_the_controller_runs(kinematics):
    # The impedance force group (world frame, its own kinematics at the force rate, the position
    # group's terms) and micro_dynamics.impedance_torque (Figure 10, a given kinematic state)
    # give the same torque for the same inputs: base at rest at the Figure 10 pose, X_0 = 0,
    # nominal gains
    robot, params = RobotParams(), ImpedanceParams(kinematics=kinematics)
    controller = ImpedanceForceGroup(robot, params)
    module = {"approx": micro_approx, "exact": micro_exact}[kinematics]
    geometry = MicroGeometry.from_params(robot.micro)
    workspace = MicroWorkspace.from_params(robot.micro)
    f_tip = np.array([17.8, -9.0, 12.5])
    rng = np.random.default_rng(10)
    tips = [np.zeros(3), np.array([0.024, 0.0, 0.0]), np.array([-0.012, 0.015, 0.009])]
    tips += list(rng.uniform(-0.014, 0.014, (3, 3)))
    macro_state = MACRO_STATE.pack(R_WM=FIGURE10_R_WM)
    targets = PLANNER_TARGETS.pack(Ms=params.mass, Cs=params.damping, Ks=params.stiffness)
    for tip in tips:
        theta = workspace.inverse_kinematics(tip)
        theta_dot = rng.uniform(-2.0, 2.0, 3)
        sensors = MICRO_SENSORS.pack(theta=theta, theta_dot=theta_dot)
        context = controller.CreateDefaultContext()
        ports = dict(
            targets=targets,
            micro_sensors=sensors,
            force_reading=FORCE_READING.pack(f=np.concatenate([f_tip, [0.0, 0.0]]), f_valid=1),
            macro_state=macro_state,
            position_group=controller.position_group_system.terms(sensors, macro_state),
        )
        for name, value in ports.items():
            controller.GetInputPort(name).FixValue(context, value)
        update = controller.EvalUniquePeriodicDiscreteUpdate(context)
        assert not np.any(update.get_vector(5).CopyToVector())
        kinematic_state = (
            module.evaluate(geometry, theta, theta_dot, controller.passes)
            if kinematics == "approx"
            else module.evaluate(geometry, theta, theta_dot)
        )
        expected = impedance_torque(
            controller.dynamics,
            theta,
            theta_dot,
            kinematic_state,
            np.zeros(3),
            np.zeros(3),
            np.zeros(3),
            f_tip,
            np.asarray(params.mass),
            np.asarray(params.damping),
            np.asarray(params.stiffness),
            BaseMotion(R_WM=FIGURE10_R_WM),
        )
        np.testing.assert_allclose(update.get_vector(0).CopyToVector(), expected, rtol=1e-10,
                                   atol=1e-12)  # fmt: skip
    if kinematics == "approx":
        assert controller.passes == Figure10Params().approximation_passes


def test_one_pass_and_refined_side_by_side(fig10):
    out, data = fig10
    comparison = data["one_pass_and_refined"]
    methods = comparison["methods"]
    assert list(methods) == ["approx_1_pass", "approx_2_pass", "approx_3_pass", "approx_4_pass"]
    # the paper's one-pass formula misses the bound at the +25 mm edge on x (2.9 % / 1.15 deg),
    # as the per-point law says; four passes meet it everywhere on the grid
    edge = np.array([0.025, 0.0, 0.0])
    magnitude, direction, _ = ForceErrorStudy.nominal(passes=1).errors(edge, np.zeros(3))
    one = methods["approx_1_pass"]
    assert one["x_edge_magnitude_error_pct"] == pytest.approx(magnitude, rel=1e-12)
    assert one["x_edge_direction_error_deg"] == pytest.approx(direction, rel=1e-12)
    assert magnitude > PAPER_MAGNITUDE_BOUND_PCT and not one["met_paper_bounds_everywhere"]
    assert one["bound_holds_along_x_within_m"] < 0.025
    assert methods["approx_4_pass"]["met_paper_bounds_everywhere"]
    fractions = [m["grid_fraction_within_bound"] for m in methods.values()]
    assert fractions == sorted(fractions) and fractions[-1] == 1.0
    assert (out / "fig10_passes.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_kinematics_costs_grow_by_one_recipe_per_pass(fig10):
    costs = fig10[1]["one_pass_and_refined"]["costs"]
    for kind in ("tip_rates", "jacobian", "evaluate"):
        # one square root per link angle: 2 per link, 3 links, per pass (micro_approx)
        for n in (1, 2, 3, 4):
            assert costs[f"approx_{n}_pass"]["counts"][kind]["sqrt"] == 6 * n
        # the trilateration takes one square root (micro_exact)
        assert costs["exact"]["counts"][kind]["sqrt"] == 1
        # every pass runs the same recipe: a constant increment
        steps = np.diff([costs[f"approx_{n}_pass"]["flop_equivalents"][kind] for n in (1, 2, 3, 4)])
        assert np.all(steps == steps[0]) and steps[0] > 0
    for entry in costs.values():
        assert all(t > 0.0 for t in entry["wall_us"].values())


def test_the_default_is_the_cheapest_method_that_meets_the_bound():
    from mm_drake.figures.fig10 import choose_default

    def method(meets):
        return dict(met_paper_bounds_everywhere=meets)

    comparison = dict(methods=dict(approx_1_pass=method(True), approx_4_pass=method(True)))
    costs = dict(
        approx_1_pass=dict(controller_kflop_eq_per_s=500.0),
        approx_4_pass=dict(controller_kflop_eq_per_s=3000.0),
        exact=dict(controller_kflop_eq_per_s=900.0),
    )
    choice = choose_default(comparison, costs)
    assert choice["recommended_default"] == "approx_1_pass" and choice["change_recommended"]
    comparison["methods"]["approx_1_pass"] = method(False)
    choice = choose_default(comparison, costs)
    assert choice["recommended_default"] == "exact" and not choice["change_recommended"]
    assert choice["current_default"] == "exact"  # the default follows the study
