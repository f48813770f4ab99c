"""Unit tests of the impedance law's two groups (ImpedancePositionGroup, ImpedanceForceGroup):
structure, each rate group's update by hand, the law as a
property (the commanded torque makes the §1.2 dynamics follow the target impedance), gain
filtering, and bad inputs never becoming a torque."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydrake.math import RollPitchYaw
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from mm_drake.dynamics.micro_dynamics import BaseMotion
from mm_drake.dynamics.rotation import ROTATION_TOLERANCE, rotation_check
from mm_drake.kinematics import micro_approx, micro_exact
from mm_drake.kinematics.micro_geometry import MicroGeometry
from mm_drake.layouts import (
    FORCE_READING,
    MACRO_STATE,
    MICRO_SENSORS,
    PLANNER_TARGETS,
    POSITION_GROUP,
)
from mm_drake.params import ImpedanceParams, RobotParams
from mm_drake.systems.impedance_force import (
    FAULT_NAMES,
    ImpedanceForceGroup,
    add_impedance_controller,
)
from mm_drake.systems.impedance_position import ImpedancePositionGroup

ROBOT = RobotParams()
GEOMETRY = MicroGeometry.from_params(ROBOT.micro)
A = np.asarray(ROBOT.micro.arm_length)
I_ARM = np.asarray(ROBOT.micro.arm_inertia)
K_F = np.asarray(ROBOT.micro.flex_bearing_stiffness)
D_F = np.asarray(ROBOT.micro.flex_bearing_damping)
# Tip mass per axis from the stage stacking (MicroParams.tip_mass_per_axis), kg.
M_T = np.asarray(ROBOT.micro.tip_mass_per_axis(ROBOT.tool.spindle_mass))
G_W = np.array([0.0, 0.0, -9.81])
R_DOWN = RollPitchYaw(np.pi, 0.0, 0.0).ToRotationMatrix().matrix()
L = POSITION_GROUP

FORCE_INPUTS = dict(
    targets=PLANNER_TARGETS.size,
    micro_sensors=MICRO_SENSORS.size,
    force_reading=FORCE_READING.size,
    macro_state=MACRO_STATE.size,
    position_group=POSITION_GROUP.size,
)
FORCE_OUTPUTS = dict(tau=3, x_i=3, X_R=3, gains=9, fault=4)


def macro_state(x_a=(0, 0, 0), xd_a=(0, 0, 0), xdd_a=(0, 0, 0), R_WM=None, omega=(0, 0, 0),
                alpha=(0, 0, 0)) -> np.ndarray:  # fmt: skip
    R_WM = np.eye(3) if R_WM is None else R_WM
    return MACRO_STATE.pack(
        x_a=x_a, xd_a=xd_a, xdd_a=xdd_a, R_WM=R_WM, omega_WM=omega, omegadot_WM=alpha
    )


def make_inputs(**overrides) -> dict[str, np.ndarray]:
    inputs = dict(
        x_eq=np.array([0.6, 0.0, 0.5]),
        xd_eq=np.zeros(3),
        xdd_eq=np.zeros(3),
        Ms=np.array([0.5, 0.4, 0.3]),
        Cs=np.array([40.0, 30.0, 20.0]),
        Ks=np.array([2000.0, 1500.0, 1000.0]),
        theta=np.zeros(3),
        theta_dot=np.zeros(3),
        f=np.array([1.0, -2.0, 3.0, 0.1, 0.2]),
        f_valid=np.ones(5),
        macro_state=macro_state(x_a=[0.6, 0.001, 0.5], R_WM=R_DOWN),
    )
    inputs.update({k: np.asarray(v, dtype=float) for k, v in overrides.items()})
    return inputs


def messages(inputs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The port vectors of the two groups from the named signals."""
    return dict(
        targets=PLANNER_TARGETS.pack(**{n: inputs[n] for n in PLANNER_TARGETS.names}),
        micro_sensors=MICRO_SENSORS.pack(theta=inputs["theta"], theta_dot=inputs["theta_dot"]),
        force_reading=FORCE_READING.pack(f=inputs["f"], f_valid=inputs["f_valid"]),
        macro_state=inputs["macro_state"],
    )


def position_terms(inputs, kinematics=None, held=None) -> np.ndarray:
    """One position-group update (its periodic event) at the inputs (default kinematics:
    ImpedanceParams')."""
    kinematics = ImpedanceParams().kinematics if kinematics is None else kinematics
    dut = ImpedancePositionGroup(ROBOT, ImpedanceParams(kinematics=kinematics))
    context = dut.CreateDefaultContext()
    if held is not None:
        context.SetDiscreteState(0, held)
    ports = messages(inputs)
    for name in ("micro_sensors", "macro_state"):
        dut.GetInputPort(name).FixValue(context, ports[name])
    return dut.EvalUniquePeriodicDiscreteUpdate(context).get_vector(0).CopyToVector()


def force_context(dut: ImpedanceForceGroup, inputs, position=None, gains=None):
    """A context of the force group at the inputs, its position_group input fixed to
    ``position`` (default: the position group of the same inputs) and its gain filter at
    ``gains`` (default: the requested gains, as after a long time at constant inputs)."""
    context = dut.CreateDefaultContext()
    for name, value in messages(inputs).items():
        dut.GetInputPort(name).FixValue(context, value)
    if position is None:
        position = position_terms(inputs, dut.kinematics)
    dut.GetInputPort("position_group").FixValue(context, position)
    gains = requested_gains(inputs) if gains is None else gains
    context.SetDiscreteState(3, gains)
    context.SetDiscreteState(4, gains)
    return context


def force_update(dut, context) -> dict[str, np.ndarray]:
    """One force-group update (its periodic event): {tau, x_i, X_R, gains, gains_target,
    fault}."""
    values = dut.EvalUniquePeriodicDiscreteUpdate(context)
    names = ("tau", "x_i", "X_R", "gains", "gains_target", "fault")
    return {name: values.get_vector(i).CopyToVector() for i, name in enumerate(names)}


def requested_gains(inputs) -> np.ndarray:
    return np.concatenate([inputs["Ms"], inputs["Cs"], inputs["Ks"]])


def controller_diagram(params=None, base_motion_terms=True):
    """Both groups (add_impedance_controller) with their inputs exported under the message
    names; returns (diagram, position, force)."""
    builder = DiagramBuilder()
    position, force = add_impedance_controller(builder, ROBOT, params, base_motion_terms)
    for name in ("micro_sensors", "macro_state"):
        builder.ExportInput(position.GetInputPort(name), name)
        builder.ConnectInput(name, force.GetInputPort(name))
    for name in ("targets", "force_reading"):
        builder.ExportInput(force.GetInputPort(name), name)
    for name in FORCE_OUTPUTS:
        builder.ExportOutput(force.GetOutputPort(name), name)
    builder.ExportOutput(position.GetOutputPort("position_group"), "position_group")
    return builder.Build(), position, force


def fixed_diagram_context(diagram, inputs):
    context = diagram.CreateDefaultContext()
    for name, value in messages(inputs).items():
        diagram.GetInputPort(name).FixValue(context, value)
    return context


# ---------------------------------------------------------------------------------------------
# Structure.


def test_ports_state_groups_and_rates():
    position = ImpedancePositionGroup(ROBOT)
    assert [position.get_input_port(i).get_name() for i in range(2)] == [
        "micro_sensors",
        "macro_state",
    ]
    assert position.GetInputPort("micro_sensors").size() == 6
    assert position.GetInputPort("macro_state").size() == 24
    assert position.GetOutputPort("position_group").size() == POSITION_GROUP.size
    dut = ImpedanceForceGroup(ROBOT)
    assert dut.num_input_ports() == len(FORCE_INPUTS)
    for name, size in FORCE_INPUTS.items():
        assert dut.GetInputPort(name).size() == size
    assert dut.num_output_ports() == len(FORCE_OUTPUTS)
    for name, size in FORCE_OUTPUTS.items():
        assert dut.GetOutputPort(name).size() == size
    for system in (position, dut):
        assert not system.HasAnyDirectFeedthrough()
    context = dut.CreateDefaultContext()
    sizes = [
        context.get_discrete_state(i).size() for i in range(context.num_discrete_state_groups())
    ]
    assert sizes == [3, 3, 3, 9, 9, len(FAULT_NAMES)]
    params = ImpedanceParams()
    force_timing = dut.GetUniquePeriodicDiscreteUpdateAttribute()
    position_timing = position.GetUniquePeriodicDiscreteUpdateAttribute()
    assert force_timing.period_sec() == pytest.approx(1.0 / params.force_rate)
    assert position_timing.period_sec() == pytest.approx(1.0 / params.position_rate)
    assert force_timing.offset_sec() == position_timing.offset_sec() == 0.0
    assert dut.kinematics == position.kinematics == "exact"
    approx = ImpedanceForceGroup(ROBOT, ImpedanceParams(kinematics="approx"))
    assert approx.kinematics == "approx"
    assert approx.passes == micro_approx.APPROXIMATION_PASSES


@pytest.mark.parametrize(
    "field, value, match",
    [
        ("mass", [0.5, 0.0, 0.5], r"impedance\.mass"),
        ("damping", [44.0, -1.0, 44.0], r"impedance\.damping"),
        ("stiffness", [2000.0, float("nan"), 2000.0], r"impedance\.stiffness"),
        ("stiffness", [2000.0, 2000.0], r"impedance\.stiffness"),
        ("force_rate", 0.0, r"impedance\.force_rate"),
        ("position_rate", 8000.0, r"impedance\.position_rate"),
        ("position_rate", 1500.0, r"impedance\.force_rate / position_rate"),
        ("gain_time_constant", -0.01, r"impedance\.gain_time_constant"),
        ("kinematics", "fast", r"impedance\.kinematics"),
    ],
)
def test_bad_parameters_rejected_at_construction(field, value, match):
    params = dataclasses.replace(ImpedanceParams(), **{field: value})
    for system in (ImpedancePositionGroup, ImpedanceForceGroup):
        with pytest.raises(ValueError, match=match):
            system(ROBOT, params)


def test_bad_flag_rejected():
    with pytest.raises(ValueError, match="base_motion_terms"):
        ImpedanceForceGroup(ROBOT, base_motion_terms=1)


# ---------------------------------------------------------------------------------------------
# The position group by hand.


def finite_difference_jacobian(module, theta, step=1e-6):
    columns = [
        (module.forward_kinematics(GEOMETRY, theta + step * e)
         - module.forward_kinematics(GEOMETRY, theta - step * e)) / (2 * step)
        for e in np.eye(3)
    ]  # fmt: skip
    return np.array(columns).T


MODULES = {"approx": micro_approx, "exact": micro_exact}


def test_position_group_at_centre_by_hand():
    """At theta = 0 both kinematics have J = diag(A); M = diag(A^2 M_T + I); the static torque
    is -A M_T (R^T g) (springs relaxed)."""
    for choice in ("approx", "exact"):
        terms = position_terms(make_inputs(), choice)
        np.testing.assert_allclose(terms[L.slice("J")].reshape(3, 3), np.diag(A), atol=1e-12)
        np.testing.assert_allclose(terms[L.slice("J_inv")].reshape(3, 3), np.diag(1 / A), atol=1e-9)
        np.testing.assert_allclose(
            terms[L.slice("mass_matrix")].reshape(3, 3), np.diag(A**2 * M_T + I_ARM), atol=1e-12
        )
        np.testing.assert_allclose(
            terms[L.slice("tau_static")], -A * M_T * (R_DOWN.T @ G_W), atol=1e-12
        )
        assert terms[L.slice("fault")][0] == 0.0


@settings(max_examples=25, deadline=None)
@given(
    theta=st.lists(st.floats(-0.12, 0.12), min_size=3, max_size=3),
    rpy=st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3),
    choice=st.sampled_from(["approx", "exact"]),
)
def test_position_group_matches_finite_differences(theta, rpy, choice):
    theta = np.array(theta)
    R = RollPitchYaw(rpy).ToRotationMatrix().matrix()
    terms = position_terms(make_inputs(theta=theta, macro_state=macro_state(R_WM=R)), choice)
    J = finite_difference_jacobian(MODULES[choice], theta)
    np.testing.assert_allclose(terms[L.slice("J")].reshape(3, 3), J, atol=1e-7)
    np.testing.assert_allclose(terms[L.slice("J_inv")].reshape(3, 3) @ J, np.eye(3), atol=1e-6)
    np.testing.assert_allclose(
        terms[L.slice("mass_matrix")].reshape(3, 3),
        J.T @ np.diag(M_T) @ J + np.diag(I_ARM),
        atol=1e-7,
    )
    np.testing.assert_allclose(
        terms[L.slice("tau_static")], K_F * theta - J.T @ (M_T * (R.T @ G_W)), atol=1e-7
    )


def test_singular_or_unsolvable_configurations_are_refused():
    """theta far outside the workspace: the exact kinematics has no solution (the link spheres
    do not meet); the group holds its last terms with the fault entry set."""
    held = position_terms(make_inputs(theta=[0.02, 0.01, -0.02]), "exact")
    refused = position_terms(make_inputs(theta=[-1.5, -1.5, -1.5]), "exact", held=held)
    assert refused[L.slice("fault")][0] == 1.0
    np.testing.assert_array_equal(refused[:-1], held[:-1])


# ---------------------------------------------------------------------------------------------
# The rotation check.


def test_rotation_check_projects_onto_the_nearest_rotation():
    """A drifted rotation is replaced by its orthogonal polar factor U V^T (numpy's SVD)."""
    rng = np.random.default_rng(3)
    R = RollPitchYaw(0.3, -1.2, 2.0).ToRotationMatrix().matrix()
    drifted = R + 2e-7 * rng.normal(size=(3, 3))
    U, _, Vt = np.linalg.svd(drifted)
    out = np.empty(9)
    assert rotation_check(drifted.reshape(-1), ROTATION_TOLERANCE, out)
    np.testing.assert_allclose(out.reshape(3, 3), U @ Vt, atol=1e-15)
    np.testing.assert_allclose(out.reshape(3, 3).T @ out.reshape(3, 3), np.eye(3), atol=1e-15)
    assert rotation_check(R.reshape(-1), ROTATION_TOLERANCE, out)
    np.testing.assert_array_equal(out, R.reshape(-1))


@pytest.mark.parametrize(
    "matrix",
    [2.0 * np.eye(3), np.diag([1.0, 1.0, -1.0]), np.full((3, 3), np.nan), np.eye(3) + 1e-5],
)
def test_rotation_check_refuses_non_rotations(matrix):
    out = np.zeros(9)
    assert not rotation_check(np.asarray(matrix, dtype=float).reshape(-1), 1e-6, out)
    np.testing.assert_array_equal(out, np.zeros(9))


# ---------------------------------------------------------------------------------------------
# The force group by hand.


def test_force_group_at_centre_by_hand():
    """theta = 0, theta_dot = 0, base translating without rotation: J = diag(A), J_dot = 0, so
    x_i'' = R^T (X_R''* - x_a''), theta'' = x_i'' / A and
    tau = (A^2 M_T + I) theta'' + static + A M_T R^T x_a'' - A f."""
    xd_a = np.array([0.01, -0.02, 0.03])
    xdd_a = np.array([1.0, -0.5, 2.0])
    x_a = np.array([0.601, -0.002, 0.499])
    inputs = make_inputs(
        xd_eq=[0.0, 0.01, 0.0],
        xdd_eq=[0.2, 0.0, -0.1],
        macro_state=macro_state(x_a=x_a, xd_a=xd_a, xdd_a=xdd_a, R_WM=R_DOWN),
    )
    M_s, C_s, K_s = inputs["Ms"], inputs["Cs"], inputs["Ks"]
    F_W = R_DOWN @ inputs["f"][:3]
    a_star = (
        inputs["xdd_eq"]
        + (F_W - C_s * (xd_a - inputs["xd_eq"]) - K_s * (x_a - inputs["x_eq"])) / M_s
    )
    theta_ddot = R_DOWN.T @ (a_star - xdd_a) / A
    static = -A * M_T * (R_DOWN.T @ G_W)
    base = A * M_T * (R_DOWN.T @ xdd_a)
    expected = (A**2 * M_T + I_ARM) * theta_ddot + static - A * inputs["f"][:3]

    for terms_on in (True, False):
        dut = ImpedanceForceGroup(ROBOT, base_motion_terms=terms_on)
        update = force_update(dut, force_context(dut, inputs))
        np.testing.assert_allclose(update["tau"], expected + (base if terms_on else 0.0), atol=1e-9)
        np.testing.assert_array_equal(update["fault"], np.zeros(4))
        np.testing.assert_allclose(update["x_i"], np.zeros(3), atol=1e-15)
        np.testing.assert_allclose(update["X_R"], x_a, atol=1e-15)


@settings(max_examples=30, deadline=None)
@given(
    theta=st.lists(st.floats(-0.1, 0.1), min_size=3, max_size=3),
    theta_dot=st.lists(st.floats(-2.0, 2.0), min_size=3, max_size=3),
    rpy=st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3),
    omega=st.lists(st.floats(-2.0, 2.0), min_size=3, max_size=3),
    alpha=st.lists(st.floats(-10.0, 10.0), min_size=3, max_size=3),
    xdd_a=st.lists(st.floats(-10.0, 10.0), min_size=3, max_size=3),
    force=st.lists(st.floats(-20.0, 20.0), min_size=3, max_size=3),
    mass=st.lists(st.floats(0.05, 2.0), min_size=3, max_size=3),
    damping=st.lists(st.floats(1.0, 100.0), min_size=3, max_size=3),
    stiffness=st.lists(st.floats(100.0, 5000.0), min_size=3, max_size=3),
)
def test_torque_makes_the_dynamics_follow_the_target_impedance(
    theta, theta_dot, rpy, omega, alpha, xdd_a, force, mass, damping, stiffness
):
    """Forward dynamics of §1.2 (MicroDynamics, checked against Lagrange's equations and the
    Drake plant in tests/dynamics) under the commanded tau, with the true base motion: the
    world tip acceleration X_R'' = x_a'' + R'' x_i + 2 R' x_i' + R x_i'' satisfies
    M_s (X_R'' - X_0'') + C_s (X_R' - X_0') + K_s (X_R - X_0) = F_ext."""
    theta, theta_dot = np.array(theta), np.array(theta_dot)
    R = RollPitchYaw(rpy).ToRotationMatrix().matrix()
    omega, alpha, xdd_a = np.array(omega), np.array(alpha), np.array(xdd_a)
    x_a, xd_a = np.array([0.6, 0.1, 0.4]), np.array([0.1, -0.2, 0.05])
    x_eq, xd_eq, xdd_eq = np.array([0.61, 0.09, 0.41]), np.array([0.0, 0.1, 0.0]), np.ones(3)
    f_tip = np.array(force)
    inputs = make_inputs(
        x_eq=x_eq, xd_eq=xd_eq, xdd_eq=xdd_eq, Ms=mass, Cs=damping, Ks=stiffness,
        theta=theta, theta_dot=theta_dot, f=np.concatenate([f_tip, [0.0, 0.0]]),
        macro_state=macro_state(x_a, xd_a, xdd_a, R, omega, alpha),
    )  # fmt: skip
    dut = ImpedanceForceGroup(ROBOT, ImpedanceParams(kinematics="exact"))
    tau = force_update(dut, force_context(dut, inputs))["tau"]

    state = micro_exact.evaluate(GEOMETRY, theta, theta_dot)
    base = BaseMotion(R_WM=R, w_WM_W=omega, alpha_WM_W=alpha, a_WMo_W=xdd_a)
    theta_ddot = dut.dynamics.forward_dynamics(theta, theta_dot, tau, state, f_tip, base)
    x_i, xd_i = state.tip, state.tip_dot
    xdd_i = state.J @ theta_ddot + state.J_dot @ theta_dot
    W = np.array([[0, -omega[2], omega[1]], [omega[2], 0, -omega[0]], [-omega[1], omega[0], 0]])
    Wdot = np.array([[0, -alpha[2], alpha[1]], [alpha[2], 0, -alpha[0]], [-alpha[1], alpha[0], 0]])
    R_dot, R_ddot = W @ R, (Wdot + W @ W) @ R
    X_R = x_a + R @ x_i
    X_R_dot = xd_a + R_dot @ x_i + R @ xd_i
    X_R_ddot = xdd_a + R_ddot @ x_i + 2 * R_dot @ xd_i + R @ xdd_i
    lhs = (
        np.array(mass) * (X_R_ddot - xdd_eq)
        + np.array(damping) * (X_R_dot - xd_eq)
        + np.array(stiffness) * (X_R - x_eq)
    )
    np.testing.assert_allclose(lhs, R @ f_tip, atol=1e-6 * (1 + np.abs(R @ f_tip).max()))


def test_estimates_use_the_chosen_kinematics():
    theta = np.array([0.08, -0.05, 0.1])
    for choice, module in MODULES.items():
        dut = ImpedanceForceGroup(ROBOT, ImpedanceParams(kinematics=choice))
        update = force_update(dut, force_context(dut, make_inputs(theta=theta)))
        x_i = module.forward_kinematics(GEOMETRY, theta)
        np.testing.assert_allclose(update["x_i"], x_i, atol=1e-15)
        np.testing.assert_allclose(update["X_R"], [0.6, 0.001, 0.5] + R_DOWN @ x_i)
    # The two choices give different estimates, far beyond the 1e-15 matched above.
    approx_tip = micro_approx.forward_kinematics(GEOMETRY, theta)
    assert np.abs(approx_tip - micro_exact.forward_kinematics(GEOMETRY, theta)).max() > 1e-9


# ---------------------------------------------------------------------------------------------
# Rates and latency through the events.


def test_groups_update_at_their_own_rates():
    """Force group every h_f, position group every h_p (ImpedanceParams); a change of theta
    after t = 0 reaches the x_i estimate at the next force instant and the position group only
    at h_p."""
    diagram, _, force = controller_diagram()
    h_f, h_p = force.params.force_period, force.params.position_period
    assert h_p >= 2 * h_f  # otherwise there is no force instant strictly between
    theta_b = np.array([0.05, 0.0, 0.0])
    context = fixed_diagram_context(diagram, make_inputs())
    simulator = Simulator(diagram, context)
    simulator.Initialize()
    simulator.AdvanceTo(0.4 * h_f)  # the t = 0 events ran with theta = 0
    diagram.GetInputPort("micro_sensors").FixValue(
        context, MICRO_SENSORS.pack(theta=theta_b, theta_dot=np.zeros(3))
    )
    simulator.AdvanceTo(h_p - 0.4 * h_f)
    x_i_b = {"exact": micro_exact, "approx": micro_approx}[force.kinematics].forward_kinematics(
        GEOMETRY, theta_b
    )
    np.testing.assert_allclose(diagram.GetOutputPort("x_i").Eval(context), x_i_b)
    sampled = diagram.GetOutputPort("position_group").Eval(context)[L.slice("theta")]
    np.testing.assert_array_equal(sampled, np.zeros(3))
    simulator.AdvanceTo(h_p + 0.4 * h_f)
    sampled = diagram.GetOutputPort("position_group").Eval(context)[L.slice("theta")]
    np.testing.assert_array_equal(sampled, theta_b)


def test_initialization_starts_from_the_inputs():
    """After Initialize the gains are the input gains (no start-up filter transient) and tau is
    the law's value with the position group of the initial theta."""
    inputs = make_inputs(theta=[0.02, -0.01, 0.03])
    diagram, _, force = controller_diagram()
    context = fixed_diagram_context(diagram, inputs)
    Simulator(diagram, context).Initialize()
    np.testing.assert_allclose(
        diagram.GetOutputPort("gains").Eval(context), requested_gains(inputs)
    )
    tau = force_update(force, force_context(force, inputs))["tau"]
    np.testing.assert_allclose(diagram.GetOutputPort("tau").Eval(context), tau, rtol=1e-12)
    np.testing.assert_allclose(
        diagram.GetOutputPort("position_group").Eval(context), position_terms(inputs)
    )


# ---------------------------------------------------------------------------------------------
# Gains: filtered, validated at run time, no torque jump.


def test_gain_filter_step_by_hand():
    params = ImpedanceParams()
    dut = ImpedanceForceGroup(ROBOT, params)
    inputs = make_inputs()
    before = np.concatenate([params.mass, params.damping, params.stiffness])
    update = force_update(dut, force_context(dut, inputs, gains=before))
    alpha = 1.0 - np.exp(-params.force_period / params.gain_time_constant)
    np.testing.assert_allclose(update["gains"], before + alpha * (requested_gains(inputs) - before))
    np.testing.assert_allclose(update["gains_target"], requested_gains(inputs))
    assert update["fault"][0] == 0.0


@pytest.mark.parametrize(
    "port, value",
    [("Ms", [0.5, 0.0, 0.3]), ("Cs", [40.0, -1.0, 20.0]), ("Ks", [np.nan, 1.0, 1.0])],
)
def test_invalid_gains_hold_the_last_valid_ones(port, value):
    dut = ImpedanceForceGroup(ROBOT)
    good = make_inputs()
    context = force_context(dut, make_inputs(**{port: value}), position_terms(good))
    last_valid = requested_gains(good) * 1.1
    context.SetDiscreteState(3, requested_gains(good))
    context.SetDiscreteState(4, last_valid)
    update = force_update(dut, context)
    assert update["fault"][FAULT_NAMES.index("gains")] == 1.0
    np.testing.assert_allclose(update["gains_target"], last_valid)
    assert np.all(np.isfinite(update["tau"]))
    assert np.all(update["gains"] > 0.0)


def test_gain_step_gives_bounded_per_step_torque_change():
    """K_s doubles on the input while the tip is deflected: the torque moves by at most
    alpha = 1 - exp(-h/T) of the instantaneous jump per force step (the law is affine in the
    filtered gains), never by the whole jump."""
    inputs = make_inputs(theta=[0.02, -0.03, 0.01], theta_dot=[0.1, 0.0, -0.1])
    stepped = dict(inputs, Ks=2.0 * inputs["Ks"])
    diagram, _, force = controller_diagram()
    context = fixed_diagram_context(diagram, inputs)
    simulator = Simulator(diagram, context)
    simulator.Initialize()
    simulator.AdvanceTo(0.5e-3 + 1e-6)
    held = diagram.GetOutputPort("position_group").Eval(context).copy()
    jump_context = force_context(force, stepped, held)
    tau_before = diagram.GetOutputPort("tau").Eval(context).copy()
    instantaneous = np.abs(force_update(force, jump_context)["tau"] - tau_before).max()
    diagram.GetInputPort("targets").FixValue(context, messages(stepped)["targets"])
    h = force.params.force_period
    alpha = 1.0 - np.exp(-h / force.params.gain_time_constant)
    taus = [tau_before]
    for k in range(1, 200):
        simulator.AdvanceTo(0.5e-3 + k * h + 1e-6)
        taus.append(diagram.GetOutputPort("tau").Eval(context).copy())
    steps = np.abs(np.diff(np.array(taus), axis=0)).max(axis=1)
    assert instantaneous > 0.2  # N*m: the jump an unfiltered gain step would make
    assert steps.max() <= 1.001 * alpha * instantaneous
    final = force_update(force, jump_context)["tau"]
    assert np.abs(taus[-1] - final).max() < 0.01 * instantaneous


# ---------------------------------------------------------------------------------------------
# Bad readings never become a torque.


@pytest.mark.parametrize(
    "overrides, fault",
    [
        (dict(theta_dot=[0.0, np.inf, 0.0]), "sensor"),
        (dict(theta=[np.nan, 0.0, 0.0]), "sensor"),
        (dict(x_eq=[np.nan, 0.0, 0.0]), "sensor"),
        (dict(macro_state=macro_state(R_WM=2.0 * np.eye(3))), "sensor"),
    ],
)
def test_bad_readings_give_the_safe_torque(overrides, fault):
    good = make_inputs(theta=[0.02, 0.01, -0.02])
    held = position_terms(good)
    bad = dict(good, **{k: np.asarray(v, dtype=float) for k, v in overrides.items()})
    dut = ImpedanceForceGroup(ROBOT)
    context = force_context(dut, bad, held)
    estimates = np.array([0.001, 0.002, 0.003])
    context.SetDiscreteState(1, estimates)
    context.SetDiscreteState(2, -estimates)
    update = force_update(dut, context)
    assert update["fault"][FAULT_NAMES.index(fault)] == 1.0
    np.testing.assert_array_equal(update["tau"], held[L.slice("tau_static")])
    np.testing.assert_array_equal(update["x_i"], estimates)
    np.testing.assert_array_equal(update["X_R"], -estimates)
    if "theta" in overrides or "macro_state" in overrides:
        refused = position_terms(bad, held=held)
        assert refused[L.slice("fault")][0] == 1.0
        np.testing.assert_array_equal(refused[:-1], held[:-1])


@pytest.mark.parametrize(
    "overrides",
    [dict(f=[1.0, np.nan, 3.0, 0.1, 0.2]), dict(f_valid=[1.0, 0.0, 1.0, 1.0, 1.0])],
)
def test_a_bad_force_channel_degrades_its_axis_only(overrides):
    """An invalid or non-finite f_y is a force fault that degrades the y axis alone: the law
    runs as if f_y were zero (no force feedback there) and keeps f_x, f_z, instead of
    dropping to the safe torque."""
    good = make_inputs(theta=[0.02, 0.01, -0.02])
    held = position_terms(good)
    dut = ImpedanceForceGroup(ROBOT)
    bad = dict(good, **{k: np.asarray(v, dtype=float) for k, v in overrides.items()})
    update = force_update(dut, force_context(dut, bad, held))
    zero_y = dict(good, f=np.array([1.0, 0.0, 3.0, 0.1, 0.2]))
    expected = force_update(dut, force_context(dut, zero_y, held))
    assert update["fault"][FAULT_NAMES.index("force")] == 1.0
    np.testing.assert_array_equal(update["tau"], expected["tau"])
    assert np.abs(update["tau"] - held[L.slice("tau_static")]).max() > 1e-3
    with_y = force_update(dut, force_context(dut, good, held))
    assert np.abs(with_y["tau"] - expected["tau"]).max() > 1e-6


def test_a_refused_position_group_gives_the_safe_torque():
    good = make_inputs(theta=[0.02, 0.01, -0.02])
    held = position_terms(good)
    held[L.slice("fault")] = 1.0
    dut = ImpedanceForceGroup(ROBOT)
    update = force_update(dut, force_context(dut, good, held))
    assert update["fault"][FAULT_NAMES.index("model")] == 1.0
    np.testing.assert_array_equal(update["tau"], held[L.slice("tau_static")])


def test_moment_channels_do_not_gate_the_force_law():
    """The law uses only f[0:3]: an invalid moment channel is not a force fault."""
    dut = ImpedanceForceGroup(ROBOT)
    inputs = make_inputs(f=[1.0, 2.0, 3.0, np.nan, 0.0], f_valid=[1, 1, 1, 0, 0])
    assert force_update(dut, force_context(dut, inputs))["fault"][FAULT_NAMES.index("force")] == 0.0
