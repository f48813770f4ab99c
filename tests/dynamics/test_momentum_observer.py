"""The safety monitor's momentum residual observer (``safety_law.momentum_observer``) against
closed forms: a constant unmodelled torque d on one arm gives r' = K_o (d - r), so
r(t) = d (1 - exp(-K_o t)); a trajectory the model explains gives r = 0. The arm motion is the
closed-form solution of M theta'' = tau + J^T F - D_F theta' - tau_static + d (constant M,
diagonal, so each arm is a first-order system in theta')."""

import numpy as np
import pytest

from mm_drake.dynamics.safety_law import momentum_observer
from mm_drake.layouts import MICRO_SENSORS, POSITION_GROUP, SAFETY_CONFIG, SAFETY_MEMORY

H = 5.0e-4
GAIN = 100.0
INERTIA = np.array([0.03, 0.025, 0.04])  # kg*m^2, M(theta) diagonal
DAMPING = np.array([2e-3, 2e-3, 2e-3])
J = np.array([[0.1, 0.01, 0.0], [0.0, 0.09, 0.02], [0.01, 0.0, 0.11]])
TAU_STATIC = np.array([0.05, -0.02, 0.3])
F_TIP = np.array([1.0, -0.5, -10.0])


def config(threshold=0.03, time=0.005):
    return SAFETY_CONFIG.pack(
        period=H,
        needed=[0.0, 0.0, 1.0],
        stuck_torque=threshold,
        stuck_time=time,
        observer_gain=GAIN,
        damping=DAMPING,
    )


def position():
    return POSITION_GROUP.pack(J=J, mass_matrix=np.diag(INERTIA), tau_static=TAU_STATIC)


def run(theta_dot, tau, *, threshold=0.03, time=0.005):
    """The observer over the samples theta_dot[k], tau[k] (the torque sent at tick k, held to
    the next); returns the residuals (N, 3) and the first (arm, channel) reported."""
    memory = SAFETY_MEMORY.pack(source=-1.0)
    cfg, pos = config(threshold, time), position()
    residuals, first = [], None
    for k in range(len(tau)):
        sensors = MICRO_SENSORS.pack(theta_dot=theta_dot[k])
        found = momentum_observer(cfg, sensors, pos, F_TIP, True, tau[k], memory)
        residuals.append(memory[SAFETY_MEMORY.slice("residual")].copy())
        if first is None and found[0] >= 0:
            first = found
    return np.array(residuals), first


def first_order(t, d, tau):
    """theta'(t) of M theta'' = a - D theta' from rest, a = tau + J^T F - tau_static + d."""
    a = tau + J.T @ F_TIP - TAU_STATIC + d
    return (a / DAMPING) * (1.0 - np.exp(-np.outer(t, DAMPING / INERTIA)))


def test_a_constant_unmodelled_torque_is_estimated_with_the_observer_time_constant():
    t = np.arange(400) * H
    tau = TAU_STATIC - J.T @ F_TIP + np.array([0.2, -0.1, 0.05])  # the arms accelerate
    d = np.array([-0.04, 0.0, 0.0])  # arm 1 gets 0.04 N*m less than sent (a dead amplifier)
    r, first = run(first_order(t, d, tau), np.tile(tau, (len(t), 1)))
    expected = d[0] * (1.0 - np.exp(-GAIN * t))
    # Euler at K_o h = 0.05: (1 - K_o h)^k against exp(-K_o k h), within 2 % of d.
    np.testing.assert_allclose(r[:, 0], expected, atol=0.02 * abs(d[0]))
    assert r[-1, 0] == pytest.approx(d[0], rel=1e-3)
    np.testing.assert_allclose(r[:, 1:], 0.0, atol=1e-4 * abs(d[0]))
    assert first == (0, -1)  # arm 1 alone, not in the pattern J^T e_z of the needed f_z


def test_a_trajectory_the_model_explains_leaves_no_residual():
    t = np.arange(2000) * H
    omega, amplitude = 2.0 * np.pi * 3.0, np.array([0.2, -0.1, 0.15])  # rad/s
    theta_dot = np.outer(np.sin(omega * t), amplitude)
    theta_ddot = omega * np.outer(np.cos(omega * t), amplitude)
    # The torque that makes theta' exactly this (at the middle of each hold interval).
    middle = np.outer(np.cos(omega * (t + H / 2)), amplitude) * omega
    tau = middle * INERTIA + DAMPING * theta_dot + TAU_STATIC - J.T @ F_TIP
    r, first = run(theta_dot, tau)
    assert np.abs(theta_ddot * INERTIA).max() > 0.1  # N*m: the command does work
    assert np.abs(r).max() < 1e-3
    assert first is None


def test_a_force_reading_error_on_the_needed_channel_is_named_a_force_residual():
    """A reading 2 N above the true f_z: r = -J^T e settles at -J^T (0, 0, 2) N; with this J
    mostly on arm 3, so it looks like arm 3's actuator and is reported with channel 2."""
    t = np.arange(400) * H
    tau = TAU_STATIC - J.T @ F_TIP
    error = np.array([0.0, 0.0, 2.0])
    d = -J.T @ error
    r, first = run(first_order(t, d, tau), np.tile(tau, (len(t), 1)), threshold=0.1)
    np.testing.assert_allclose(r[-1], d, rtol=1e-3, atol=1e-6)
    assert first == (2, 2)
