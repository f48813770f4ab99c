"""Unit tests of ImpedanceController: structure, each rate group's update by hand, the law as a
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

from mm_drake.dynamics.micro_dynamics import BaseMotion
from mm_drake.kinematics import micro_approx, micro_exact
from mm_drake.kinematics.micro_geometry import MicroGeometry
from mm_drake.params import ImpedanceParams, RobotParams
from mm_drake.systems.impedance import (
    FAULT_NAMES,
    MACRO_STATE_LAYOUT,
    POSITION_GROUP_LAYOUT,
    POSITION_GROUP_SIZE,
    ImpedanceController,
    macro_state_vector,
)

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

INPUT_SIZES = dict(
    x_eq=3,
    xd_eq=3,
    xdd_eq=3,
    Ms=3,
    Cs=3,
    Ks=3,
    theta=3,
    theta_dot=3,
    f=5,
    f_valid=5,
    macro_state=24,
)
OUTPUT_SIZES = dict(tau=3, x_i=3, X_R=3, gains=9, fault=4)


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
        macro_state=macro_state_vector(x_a=[0.6, 0.001, 0.5], R_WM=R_DOWN),
    )
    inputs.update({k: np.asarray(v, dtype=float) for k, v in overrides.items()})
    return inputs


def fixed_context(dut: ImpedanceController, inputs: dict[str, np.ndarray]):
    context = dut.CreateDefaultContext()
    for name, value in inputs.items():
        dut.GetInputPort(name).FixValue(context, value)
    return context


def set_gains_state(dut, context, gains: np.ndarray) -> None:
    """Puts the filter at ``gains`` (as after a long time at constant inputs)."""
    context.SetDiscreteState(2, gains)
    context.SetDiscreteState(3, gains)


def requested_gains(inputs) -> np.ndarray:
    return np.concatenate([inputs["Ms"], inputs["Cs"], inputs["Ks"]])


# ---------------------------------------------------------------------------------------------
# Structure.


def test_ports_state_groups_and_rates():
    dut = ImpedanceController(ROBOT)
    assert dut.num_input_ports() == len(INPUT_SIZES)
    for name, size in INPUT_SIZES.items():
        assert dut.GetInputPort(name).size() == size
    assert dut.num_output_ports() == len(OUTPUT_SIZES)
    for name, size in OUTPUT_SIZES.items():
        assert dut.GetOutputPort(name).size() == size
    assert not dut.HasAnyDirectFeedthrough()
    context = dut.CreateDefaultContext()
    sizes = [
        context.get_discrete_state(i).size() for i in range(context.num_discrete_state_groups())
    ]
    assert sizes == [POSITION_GROUP_SIZE, 3, 9, 9, 6, len(FAULT_NAMES)]
    params = ImpedanceParams()
    assert dut.params.force_period == pytest.approx(1.0 / params.force_rate)
    assert dut.params.position_period == pytest.approx(1.0 / params.position_rate)
    # Two periodic timings, so there is no unique one (DESIGN §8); the rates are checked
    # through the events in test_groups_update_at_their_own_rates.
    assert dut.GetUniquePeriodicDiscreteUpdateAttribute() is None
    assert isinstance(dut.kinematics, micro_approx.ApproxMicroKinematics)
    exact = ImpedanceController(ROBOT, ImpedanceParams(kinematics="exact"))
    assert isinstance(exact.kinematics, micro_exact.ExactMicroKinematics)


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
    with pytest.raises(ValueError, match=match):
        ImpedanceController(ROBOT, params)


def test_bad_flag_rejected():
    with pytest.raises(ValueError, match="base_motion_terms"):
        ImpedanceController(ROBOT, base_motion_terms=1)


# ---------------------------------------------------------------------------------------------
# The position group by hand.


def finite_difference_jacobian(kinematics, theta, step=1e-6):
    columns = [
        (kinematics.tip(theta + step * e) - kinematics.tip(theta - step * e)) / (2 * step)
        for e in np.eye(3)
    ]
    return np.array(columns).T


def test_position_group_at_centre_by_hand():
    """At theta = 0 both kinematics have J = diag(A); M = diag(A^2 M_T + I); the static torque
    is -A M_T (R^T g) (springs relaxed)."""
    for choice in ("approx", "exact"):
        dut = ImpedanceController(ROBOT, ImpedanceParams(kinematics=choice))
        terms = dut.position_update(fixed_context(dut, make_inputs()))
        L = POSITION_GROUP_LAYOUT
        np.testing.assert_allclose(terms[L["J"]].reshape(3, 3), np.diag(A), atol=1e-12)
        np.testing.assert_allclose(terms[L["J_inv"]].reshape(3, 3), np.diag(1 / A), atol=1e-9)
        np.testing.assert_allclose(
            terms[L["mass_matrix"]].reshape(3, 3), np.diag(A**2 * M_T + I_ARM), atol=1e-12
        )
        np.testing.assert_allclose(terms[L["tau_static"]], -A * M_T * (R_DOWN.T @ G_W), atol=1e-12)
        assert terms[L["fault"]][0] == 0.0


@settings(max_examples=25, deadline=None)
@given(
    theta=st.lists(st.floats(-0.12, 0.12), min_size=3, max_size=3),
    rpy=st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3),
    choice=st.sampled_from(["approx", "exact"]),
)
def test_position_group_matches_finite_differences(theta, rpy, choice):
    theta = np.array(theta)
    R = RollPitchYaw(rpy).ToRotationMatrix().matrix()
    dut = ImpedanceController(ROBOT, ImpedanceParams(kinematics=choice))
    context = fixed_context(dut, make_inputs(theta=theta, macro_state=macro_state_vector(R_WM=R)))
    terms = dut.position_update(context)
    L = POSITION_GROUP_LAYOUT
    J = finite_difference_jacobian(dut.kinematics, theta)
    np.testing.assert_allclose(terms[L["J"]].reshape(3, 3), J, atol=1e-7)
    np.testing.assert_allclose(
        terms[L["mass_matrix"]].reshape(3, 3), J.T @ np.diag(M_T) @ J + np.diag(I_ARM), atol=1e-7
    )
    np.testing.assert_allclose(
        terms[L["tau_static"]], K_F * theta - J.T @ (M_T * (R.T @ G_W)), atol=1e-7
    )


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
        macro_state=macro_state_vector(x_a=x_a, xd_a=xd_a, xdd_a=xdd_a, R_WM=R_DOWN),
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
        dut = ImpedanceController(ROBOT, base_motion_terms=terms_on)
        context = fixed_context(dut, inputs)
        set_gains_state(dut, context, requested_gains(inputs))
        update = dut.force_update(context, dut.position_update(context))
        np.testing.assert_allclose(update.tau, expected + (base if terms_on else 0.0), atol=1e-9)
        np.testing.assert_array_equal(update.fault, np.zeros(4))
        np.testing.assert_allclose(update.estimate, np.concatenate([np.zeros(3), x_a]), atol=1e-15)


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
    """Forward dynamics of §1.2 under the commanded tau, with the true base motion: the world
    tip acceleration X_R'' = x_a'' + R'' x_i + 2 R' x_i' + R x_i'' satisfies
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
        macro_state=macro_state_vector(x_a, xd_a, xdd_a, R, omega, alpha),
    )  # fmt: skip
    dut = ImpedanceController(ROBOT, ImpedanceParams(kinematics="exact"))
    context = fixed_context(dut, inputs)
    set_gains_state(dut, context, requested_gains(inputs))
    tau = dut.force_update(context, dut.position_update(context)).tau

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
    for choice, module in (("approx", micro_approx), ("exact", micro_exact)):
        dut = ImpedanceController(ROBOT, ImpedanceParams(kinematics=choice))
        context = fixed_context(dut, make_inputs(theta=theta))
        update = dut.force_update(context, dut.position_update(context))
        x_i = module.forward_kinematics(GEOMETRY, theta)
        np.testing.assert_allclose(update.estimate[:3], x_i, atol=1e-15)
        np.testing.assert_allclose(update.estimate[3:], [0.6, 0.001, 0.5] + R_DOWN @ x_i)
    # The two choices give different estimates, far beyond the 1e-15 matched above.
    approx_tip = micro_approx.forward_kinematics(GEOMETRY, theta)
    assert np.abs(approx_tip - micro_exact.forward_kinematics(GEOMETRY, theta)).max() > 1e-9


# ---------------------------------------------------------------------------------------------
# Rates and latency through the events.


def test_groups_update_at_their_own_rates():
    """Force group every h_f, position group every h_p (ImpedanceParams); a change of theta
    after t = 0 reaches the x_i estimate at the next force instant and the position group only
    at h_p."""
    dut = ImpedanceController(ROBOT)
    h_f, h_p = dut.params.force_period, dut.params.position_period
    assert h_p >= 2 * h_f  # otherwise there is no force instant strictly between
    theta_b = np.array([0.05, 0.0, 0.0])
    context = fixed_context(dut, make_inputs())
    simulator = Simulator(dut, context)
    simulator.Initialize()
    simulator.AdvanceTo(0.4 * h_f)  # the t = 0 events ran with theta = 0
    dut.GetInputPort("theta").FixValue(context, theta_b)
    simulator.AdvanceTo(h_p - 0.4 * h_f)
    x_i_b = micro_approx.forward_kinematics(GEOMETRY, theta_b)
    np.testing.assert_allclose(dut.GetOutputPort("x_i").Eval(context), x_i_b)
    sampled = context.get_discrete_state(0).get_value()[POSITION_GROUP_LAYOUT["theta"]]
    np.testing.assert_array_equal(sampled, np.zeros(3))
    simulator.AdvanceTo(h_p + 0.4 * h_f)
    sampled = context.get_discrete_state(0).get_value()[POSITION_GROUP_LAYOUT["theta"]]
    np.testing.assert_array_equal(sampled, theta_b)


def test_initialization_starts_from_the_inputs():
    """After Initialize the gains are the input gains (no start-up filter transient) and tau is
    the law's value with the position group of the initial theta."""
    inputs = make_inputs(theta=[0.02, -0.01, 0.03])
    dut = ImpedanceController(ROBOT)
    context = fixed_context(dut, inputs)
    Simulator(dut, context).Initialize()
    np.testing.assert_allclose(dut.GetOutputPort("gains").Eval(context), requested_gains(inputs))
    expected = fixed_context(dut, inputs)
    set_gains_state(dut, expected, requested_gains(inputs))
    tau = dut.force_update(expected, dut.position_update(expected)).tau
    np.testing.assert_allclose(dut.GetOutputPort("tau").Eval(context), tau, rtol=1e-12)


# ---------------------------------------------------------------------------------------------
# Gains: filtered, validated at run time, no torque jump.


def test_gain_filter_step_by_hand():
    params = ImpedanceParams()
    dut = ImpedanceController(ROBOT, params)
    inputs = make_inputs()
    context = fixed_context(dut, inputs)
    before = np.concatenate([params.mass, params.damping, params.stiffness])
    update = dut.force_update(context)
    alpha = 1.0 - np.exp(-params.force_period / params.gain_time_constant)
    np.testing.assert_allclose(update.gains, before + alpha * (requested_gains(inputs) - before))
    np.testing.assert_allclose(update.gains_target, requested_gains(inputs))
    assert update.fault[0] == 0.0


@pytest.mark.parametrize(
    "port, value",
    [("Ms", [0.5, 0.0, 0.3]), ("Cs", [40.0, -1.0, 20.0]), ("Ks", [np.nan, 1.0, 1.0])],
)
def test_invalid_gains_hold_the_last_valid_ones(port, value):
    dut = ImpedanceController(ROBOT)
    good = make_inputs()
    context = fixed_context(dut, make_inputs(**{port: value}))
    last_valid = requested_gains(good) * 1.1
    set_gains_state(dut, context, requested_gains(good))
    context.SetDiscreteState(3, last_valid)
    update = dut.force_update(context)
    assert update.fault[FAULT_NAMES.index("gains")] == 1.0
    np.testing.assert_allclose(update.gains_target, last_valid)
    assert np.all(np.isfinite(update.tau))
    assert np.all(update.gains > 0.0)


def test_gain_step_gives_bounded_per_step_torque_change():
    """K_s doubles on the input while the tip is deflected: the torque moves by at most
    alpha = 1 - exp(-h/T) of the instantaneous jump per force step (the law is affine in the
    filtered gains), never by the whole jump."""
    inputs = make_inputs(theta=[0.02, -0.03, 0.01], theta_dot=[0.1, 0.0, -0.1])
    stepped = dict(inputs, Ks=2.0 * inputs["Ks"])
    dut = ImpedanceController(ROBOT)
    context = fixed_context(dut, inputs)
    simulator = Simulator(dut, context)
    simulator.Initialize()
    simulator.AdvanceTo(0.5e-3 + 1e-6)
    jump_context = fixed_context(dut, stepped)
    jump_context.SetDiscreteState(0, context.get_discrete_state(0).get_value())
    set_gains_state(dut, jump_context, requested_gains(stepped))
    tau_before = dut.GetOutputPort("tau").Eval(context).copy()
    instantaneous = np.abs(dut.force_update(jump_context).tau - tau_before).max()
    dut.GetInputPort("Ks").FixValue(context, stepped["Ks"])
    h = dut.params.force_period
    alpha = 1.0 - np.exp(-h / dut.params.gain_time_constant)
    taus = [tau_before]
    for k in range(1, 200):
        simulator.AdvanceTo(0.5e-3 + k * h + 1e-6)
        taus.append(dut.GetOutputPort("tau").Eval(context).copy())
    steps = np.abs(np.diff(np.array(taus), axis=0)).max(axis=1)
    assert instantaneous > 0.2  # N*m: the jump an unfiltered gain step would make
    assert steps.max() <= 1.001 * alpha * instantaneous
    final = dut.force_update(jump_context).tau
    assert np.abs(taus[-1] - final).max() < 0.01 * instantaneous


# ---------------------------------------------------------------------------------------------
# Bad readings never become a torque.


@pytest.mark.parametrize(
    "overrides, fault",
    [
        (dict(f=[np.nan, 0.0, 0.0, 0.0, 0.0]), "force"),
        (dict(f_valid=[1.0, 0.0, 1.0, 1.0, 1.0]), "force"),
        (dict(theta_dot=[0.0, np.inf, 0.0]), "sensor"),
        (dict(theta=[np.nan, 0.0, 0.0]), "sensor"),
        (dict(x_eq=[np.nan, 0.0, 0.0]), "sensor"),
        (dict(macro_state=macro_state_vector(R_WM=2.0 * np.eye(3))), "sensor"),
    ],
)
def test_bad_readings_give_the_safe_torque(overrides, fault):
    dut = ImpedanceController(ROBOT)
    good = make_inputs(theta=[0.02, 0.01, -0.02])
    context = fixed_context(dut, good)
    held = dut.position_update(context)
    context.SetDiscreteState(0, held)
    for name, value in overrides.items():
        dut.GetInputPort(name).FixValue(context, np.asarray(value, dtype=float))
    update = dut.force_update(context)
    assert update.fault[FAULT_NAMES.index(fault)] == 1.0
    np.testing.assert_array_equal(update.tau, held[POSITION_GROUP_LAYOUT["tau_static"]])
    if "theta" in overrides or "macro_state" in overrides:
        refused = dut.position_update(context)
        assert refused[POSITION_GROUP_LAYOUT["fault"]][0] == 1.0
        np.testing.assert_array_equal(refused[:-1], held[:-1])


def test_moment_channels_do_not_gate_the_force_law():
    """The law uses only f[0:3]: an invalid moment channel is not a force fault."""
    dut = ImpedanceController(ROBOT)
    context = fixed_context(
        dut, make_inputs(f=[1.0, 2.0, 3.0, np.nan, 0.0], f_valid=[1, 1, 1, 0, 0])
    )
    assert dut.force_update(context).fault[FAULT_NAMES.index("force")] == 0.0


def test_macro_state_layout_round_trip():
    R = RollPitchYaw(0.1, -0.2, 0.3).ToRotationMatrix().matrix()
    vector = macro_state_vector([1, 2, 3], [4, 5, 6], [7, 8, 9], R, [10, 11, 12], [13, 14, 15])
    np.testing.assert_array_equal(vector[MACRO_STATE_LAYOUT["xdd_a"]], [7, 8, 9])
    np.testing.assert_array_equal(vector[MACRO_STATE_LAYOUT["R_WM"]].reshape(3, 3), R)
    np.testing.assert_array_equal(vector[MACRO_STATE_LAYOUT["omegadot_WM"]], [13, 14, 15])
    assert vector.shape == (24,)


@settings(max_examples=20, deadline=None)
@given(
    st.sampled_from(["approx", "exact"]),
    st.integers(0, 2**32 - 1),
)
def test_float_paths_match_the_counted_reference(kinematics, seed):
    """_impedance_torque and _position_terms on floats (the per-tick path) against the numpy
    reference form they take on the operation counter's object arrays."""
    from mm_drake.compute.flops import Counted, count, counted

    def values(array):
        return np.vectorize(lambda x: x.value if isinstance(x, Counted) else x, otypes=[float])(
            array
        )

    rng = np.random.default_rng(seed)
    dut = ImpedanceController(ROBOT, ImpedanceParams(kinematics=kinematics))
    R_WM = RollPitchYaw(*rng.uniform(-3.0, 3.0, 3)).ToRotationMatrix().matrix()
    theta = rng.uniform(-0.1, 0.1, 3)
    signals = dict(
        x_eq=rng.normal(size=3),
        xd_eq=rng.normal(size=3),
        xdd_eq=rng.normal(size=3),
        theta=theta,
        theta_dot=rng.normal(size=3),
        macro_state=macro_state_vector(*(rng.normal(size=3) for _ in range(3)), R_WM,
                                       rng.normal(size=3), rng.normal(size=3)),
    )  # fmt: skip
    f_tip = 5.0 * rng.normal(size=3)
    gains = np.concatenate(
        [rng.uniform(0.1, 1.0, 3), rng.uniform(5.0, 50.0, 3), rng.uniform(300.0, 3000.0, 3)]
    )
    position = dut._position_terms(theta, R_WM)
    _, reference = count(dut._position_terms, counted(theta), counted(R_WM))
    np.testing.assert_allclose(position, values(reference), rtol=1e-12, atol=1e-12)
    tau, estimate = dut._impedance_torque(signals, R_WM, f_tip, gains, position)
    _, (tau_ref, estimate_ref) = count(
        dut._impedance_torque,
        {name: counted(value) for name, value in signals.items()},
        counted(R_WM),
        counted(f_tip),
        counted(gains),
        counted(position),
    )
    np.testing.assert_allclose(tau, values(tau_ref), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(estimate, values(estimate_ref), rtol=1e-12, atol=1e-12)
