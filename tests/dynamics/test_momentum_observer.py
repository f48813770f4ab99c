"""The safety monitor's momentum residual observer (``safety_law.momentum_observer``) against
closed forms: a constant unmodelled torque d on one arm gives r = K_o^2 / (s + K_o)^2 d, so
r(t) = d (1 - (1 + K_o t) exp(-K_o t)); a trajectory the model explains gives r = 0; the flex
springs' torque comes from this tick's theta, the base's acceleration is modelled, and the
velocity unit's theta' does not enter (one encoder count bounds the residual). The arm motion
is the closed-form solution of M theta'' = tau + J^T F - D_F theta' - tau_g + d (constant M,
diagonal; no flex spring, tau_g = -J^T M_T g the gravity torque, constant at constant J), so
each arm is a first-order system in theta'."""

import numpy as np
import pytest

from mm_drake.dynamics.micro_dynamics import MicroDynamics
from mm_drake.dynamics.safety_law import POSITION_AGE_ANGLE, momentum_observer
from mm_drake.layouts import (
    MACRO_STATE,
    MICRO_SENSORS,
    POSITION_GROUP,
    SAFETY_CONFIG,
    SAFETY_MEMORY,
)

H = 5.0e-4
GAIN = 150.0
INERTIA = np.array([0.03, 0.025, 0.04])  # kg*m^2, M(theta) diagonal
DAMPING = np.array([2e-3, 2e-3, 2e-3])
J = np.array([[0.1, 0.01, 0.0], [0.0, 0.09, 0.02], [0.01, 0.0, 0.11]])
F_TIP = np.array([1.0, -0.5, -10.0])
STAGES = np.array([0.3, 0.2, 0.1, 0.4])  # kg: x stage, y stage, tip carriage, spindle
TIP_MASS = np.array([1.0, 0.7, 0.5])  # kg: the stages each axis carries (x: all, y: 3, z: 2)
GRAVITY = np.array([0.0, 0.0, -9.81])
TAU_G = -J.T @ (TIP_MASS * GRAVITY)  # the motors' torque against gravity (R_WM = I)
COUNT = 2.0 * np.pi / 40000.0  # rad: one count of a 10000-line quadrature encoder


def model(stiffness=0.0):
    return MicroDynamics(
        stage_masses=STAGES,
        arm_inertia=np.full(3, 1e-3),
        arm_axes=np.eye(3),
        stiffness=np.full(3, stiffness),
        damping=DAMPING,
        gravity_W=GRAVITY,
    )


def config(threshold=0.03, time=0.005, stiffness=0.0):
    return SAFETY_CONFIG.pack(
        period=H,
        needed=[0.0, 0.0, 1.0],
        stuck_torque=threshold,
        stuck_time=time,
        observer_gain=GAIN,
        model=model(stiffness).vector,
    )


def position(theta=(0.0, 0.0, 0.0), tau_static=(0.0, 0.0, 0.0)):
    return POSITION_GROUP.pack(
        theta=theta, J=J, mass_matrix=np.diag(INERTIA), tau_static=tau_static
    )


def run(theta, theta_dot, tau, *, threshold=0.03, time=0.005, stiffness=0.0, a_o=None, pos=None):
    """The observer over the samples theta[k], theta_dot[k], tau[k] (the torque sent at tick k,
    held to the next), the base at rest (or accelerating at a_o in W), the position group's
    message ``pos`` (default: computed at each tick's theta); returns the residuals (N, 3) and
    the first (arm, channel) reported."""
    memory = SAFETY_MEMORY.pack(source=-1.0)
    cfg = config(threshold, time, stiffness)
    fresh = pos is None
    pos = position() if fresh else pos
    macro = MACRO_STATE.pack(R_WM=np.eye(3), xdd_a=np.zeros(3) if a_o is None else a_o)
    x_i = np.array([0.0, 0.0, 0.05])
    residuals, first = [], None
    for k in range(len(tau)):
        if fresh:
            pos[POSITION_GROUP.slice("theta")] = theta[k]
        sensors = MICRO_SENSORS.pack(theta=theta[k], theta_dot=theta_dot[k])
        found = momentum_observer(cfg, sensors, pos, macro, x_i, F_TIP, True, tau[k], memory)
        residuals.append(memory[SAFETY_MEMORY.slice("residual")].copy())
        if first is None and found[0] >= 0:
            first = found
    return np.array(residuals), first


def first_order(t, d, tau):
    """theta(t), theta'(t) of M theta'' = a - D theta' from rest at 0, a = tau + J^T F - tau_g
    + d."""
    a = tau + J.T @ F_TIP - TAU_G + d
    rate = DAMPING / INERTIA
    decay = 1.0 - np.exp(-np.outer(t, rate))
    theta = (a / DAMPING) * (t[:, None] - decay / rate)
    return theta, (a / DAMPING) * decay


def at_rest_first(n0, theta, theta_dot, tau, balanced):
    """n0 ticks of the arms at rest under the balanced command before the motion."""
    return (
        np.vstack([np.zeros((n0, 3)), theta]),
        np.vstack([np.zeros((n0, 3)), theta_dot]),
        np.vstack([np.tile(balanced, (n0, 1)), np.tile(tau, (len(theta), 1))]),
    )


def test_a_constant_unmodelled_torque_is_estimated_with_the_second_order_step_response():
    t = np.arange(600) * H
    balanced = TAU_G - J.T @ F_TIP
    tau = balanced + np.array([0.2, -0.1, 0.05])  # from t = 0 the arms accelerate
    d = np.array([-0.04, 0.0, 0.0])  # arm 1 gets 0.04 N*m less than sent (a dead amplifier)
    n0 = 200
    r, first = run(*at_rest_first(n0, *first_order(t, d, tau), tau, balanced))
    assert np.abs(r[:n0]).max() < 1e-9
    expected = d[0] * (1.0 - (1.0 + GAIN * t) * np.exp(-GAIN * t))
    # Euler at K_o h = 0.075 on two stages: within 4 % of d.
    np.testing.assert_allclose(r[n0:, 0], expected, atol=0.04 * abs(d[0]))
    assert r[-1, 0] == pytest.approx(d[0], rel=2e-3)
    np.testing.assert_allclose(r[:, 1:], 0.0, atol=2e-3 * abs(d[0]))
    assert first == (0, -1)  # arm 1 alone, not in the pattern J^T e_z of the needed f_z


def test_a_trajectory_the_model_explains_leaves_no_residual():
    t = np.arange(2000) * H
    omega, amplitude = 2.0 * np.pi * 3.0, np.array([0.2, -0.1, 0.15])  # rad/s
    # From rest with no acceleration (the observer starts as at rest under the torque sent).
    theta = np.outer(t - np.sin(omega * t) / omega, amplitude)
    theta_dot = np.outer(1.0 - np.cos(omega * t), amplitude)
    theta_ddot = omega * np.outer(np.sin(omega * t), amplitude)
    # The torque that makes theta' exactly this (at the middle of each hold interval).
    middle = np.outer(np.sin(omega * (t + H / 2)), amplitude) * omega
    tau = middle * INERTIA + DAMPING * theta_dot + TAU_G - J.T @ F_TIP
    r, first = run(theta, theta_dot, tau)
    assert np.abs(theta_ddot * INERTIA).max() > 0.1  # N*m: the command does work
    assert np.abs(r).max() < 2e-3
    assert first is None


def test_the_flex_springs_torque_is_read_from_this_ticks_theta():
    """The arms at rest at theta (K_F = 2 N*m/rad), the command K_F theta + tau_g: no residual,
    although the position group's message is from a theta 8 mrad away (its unit slow)."""
    theta = np.array([0.02, -0.01, 0.015])
    tau = 2.0 * theta + TAU_G - J.T @ F_TIP
    old = theta - 0.008
    stale = position(theta=old, tau_static=2.0 * old + TAU_G)
    n = 400
    r, first = run(
        np.tile(theta, (n, 1)), np.zeros((n, 3)), np.tile(tau, (n, 1)), stiffness=2.0, pos=stale
    )
    assert np.abs(r).max() < 1e-9
    assert first is None


def test_a_position_message_left_behind_the_motion_is_not_judged_on():
    """0.1 N*m unexplained on arm 1 (the arms at rest): reported, unless the position group's
    message is more than POSITION_AGE_ANGLE behind one arm's theta (then r = 0, nothing)."""
    n = 400
    still = (np.zeros((n, 3)), np.zeros((n, 3)))
    tau = np.tile(TAU_G - J.T @ F_TIP + np.array([0.1, 0.0, 0.0]), (n, 1))
    _, first = run(*still, tau)
    assert first == (0, -1)
    for offset in (POSITION_AGE_ANGLE * 1.01, -POSITION_AGE_ANGLE * 1.01):
        behind = position(theta=[0.0, 0.0, offset])
        r, first = run(*still, tau, pos=behind)
        assert first is None and np.abs(r).max() == 0.0


def test_the_bases_acceleration_is_modelled():
    """The base accelerating at a_o = (1, -2, 3) m/s^2 (M = W) with the arms at rest: the
    motors must give J^T M_T a_o besides gravity and the force; sent so, there is no residual;
    sent without it while the arms still stay at rest, something unmodelled gave J^T M_T a_o:
    the residual."""
    a_o = np.array([1.0, -2.0, 3.0])
    inertial = J.T @ (TIP_MASS * a_o)
    n = 600
    still = (np.zeros((n, 3)), np.zeros((n, 3)))
    tau = TAU_G - J.T @ F_TIP
    r, _ = run(*still, np.tile(tau + inertial, (n, 1)), threshold=1.0, a_o=a_o)
    assert np.abs(r).max() < 1e-9
    r, _ = run(*still, np.tile(tau, (n, 1)), threshold=1.0, a_o=a_o)
    np.testing.assert_allclose(r[-1], inertial, rtol=1e-3)


def test_the_velocity_units_reading_does_not_enter_and_one_count_is_bounded():
    """At rest, the velocity unit reading 2 rad/s for 1 ms (its timer mode after a long
    period) leaves no residual; one encoder count on arm 3 gives at most
    (K_o^2 M_33 + K_o D_F) count."""
    n = 400
    theta, theta_dot = np.zeros((n, 3)), np.zeros((n, 3))
    theta_dot[250:252, 2] = 2.0
    tau = np.tile(TAU_G - J.T @ F_TIP, (n, 1))
    r, _ = run(theta, theta_dot, tau)
    assert np.abs(r).max() < 1e-9
    theta[250:, 2] = COUNT
    r, _ = run(theta, theta_dot, tau)
    bound = (GAIN**2 * INERTIA[2] + GAIN * DAMPING[2]) * COUNT
    assert 0.5 * bound < np.abs(r[:, 2]).max() <= bound


def test_a_force_reading_error_on_the_needed_channel_is_named_a_force_residual():
    """A reading 2 N above the true f_z: r = -J^T e settles at -J^T (0, 0, 2) N; with this J
    mostly on arm 3, so it looks like arm 3's actuator and is reported with channel 2."""
    t = np.arange(600) * H
    tau = TAU_G - J.T @ F_TIP
    error = np.array([0.0, 0.0, 2.0])
    d = -J.T @ error
    r, first = run(*at_rest_first(200, *first_order(t, d, tau), tau, tau), threshold=0.1)
    np.testing.assert_allclose(r[-1], d, rtol=2e-3, atol=1e-6)
    assert first == (2, 2)
