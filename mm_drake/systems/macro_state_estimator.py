"""The controller's estimate of the macro's tip motion, from the macro encoders (Figure 9's
x_a feedback into the impedance law and the macro trajectory generator)."""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from mm_drake.jit import kernel
from mm_drake.kinematics.macro import MacroKinematics
from mm_drake.layouts import (
    MACRO_SENSORS,
    MACRO_SENSORS_Q,
    MACRO_SENSORS_Q_DOT,
    MACRO_SENSORS_SIZE,
    MACRO_STATE_OMEGA_WM,
    MACRO_STATE_OMEGADOT_WM,
    MACRO_STATE_R_WM,
    MACRO_STATE_SIZE,
    MACRO_STATE_X_A,
    MACRO_STATE_XD_A,
    MACRO_STATE_XDD_A,
)

NUM_JOINTS = 5
ACCELERATION_DAMPING = 1.0e-4
"""lambda of the damped least squares (A^T A + lambda^2 I) q'' = A^T b of
:func:`base_acceleration`, in the units of A (m/rad, 1/rad; the macro's reach is ~1 m): it
changes q'' by a relative (lambda / sigma_min)^2, below 1e-6 where the task's smallest singular
value sigma_min is above 0.1, and bounds q'' at the wrist and elbow singularities."""


@kernel
def base_acceleration(jacobian, bias, tool_axis, xdd_ad, task, normal, rhs, macro_state):
    """The base acceleration of M from one estimate of q'' (the law of
    :class:`MacroStateEstimator`).

    q'' is the joint acceleration of the commanded tool motion: the tip accelerates at xdd_ad
    and the tool axis z_M is not turned,
      J_v q'' + a_v = xdd_ad,   (J_w q'' + a_w) x z_M = 0,
    that is A q'' = b with A = [J_v; -[z_M]x J_w] (6x5, rank 5 away from singularities),
    b = [xdd_ad - a_v; [z_M]x a_w], solved by damped least squares
    (A^T A + lambda^2 I) q'' = A^T b (Cholesky, lambda = ACCELERATION_DAMPING). Then
      xdd_a = J_v q'' + a_v,   omegadot = J_w q'' + a_w,
    both from the same q'', with (a_v, a_w) = J' q' the velocity-product acceleration.

    Args (flat float64 arrays):
      jacobian (30): J = [J_v; J_w] of M in W, 6x5 row-major [m/rad, 1/rad];
      bias (6): a_v [m/s^2], a_w [rad/s^2];  tool_axis (3): z_M in W;  xdd_ad (3) [m/s^2];
      task (30), normal (25), rhs (5): scratch (A, the normal matrix, then q'');
      macro_state (MACRO_STATE): xdd_a and omegadot_WM written.
    """
    z0, z1, z2 = tool_axis[0], tool_axis[1], tool_axis[2]
    for j in range(NUM_JOINTS):
        for r in range(3):
            task[r * NUM_JOINTS + j] = jacobian[r * NUM_JOINTS + j]
        w0 = jacobian[3 * NUM_JOINTS + j]
        w1 = jacobian[4 * NUM_JOINTS + j]
        w2 = jacobian[5 * NUM_JOINTS + j]
        task[3 * NUM_JOINTS + j] = w1 * z2 - w2 * z1
        task[4 * NUM_JOINTS + j] = w2 * z0 - w0 * z2
        task[5 * NUM_JOINTS + j] = w0 * z1 - w1 * z0
    b3 = z1 * bias[5] - z2 * bias[4]
    b4 = z2 * bias[3] - z0 * bias[5]
    b5 = z0 * bias[4] - z1 * bias[3]
    b0 = xdd_ad[0] - bias[0]
    b1 = xdd_ad[1] - bias[1]
    b2 = xdd_ad[2] - bias[2]
    damping = ACCELERATION_DAMPING * ACCELERATION_DAMPING
    for j in range(NUM_JOINTS):
        rhs[j] = (
            task[j] * b0
            + task[NUM_JOINTS + j] * b1
            + task[2 * NUM_JOINTS + j] * b2
            + task[3 * NUM_JOINTS + j] * b3
            + task[4 * NUM_JOINTS + j] * b4
            + task[5 * NUM_JOINTS + j] * b5
        )
        for k in range(j + 1):
            total = task[j] * task[k]
            for r in range(1, 6):
                total = total + task[r * NUM_JOINTS + j] * task[r * NUM_JOINTS + k]
            if k == j:
                total = total + damping
            normal[j * NUM_JOINTS + k] = total
    # Cholesky A^T A + lambda^2 I = L L^T in the lower triangle, then L y = rhs, L^T q'' = y.
    for j in range(NUM_JOINTS):
        diagonal = normal[j * NUM_JOINTS + j]
        for k in range(j):
            diagonal = diagonal - normal[j * NUM_JOINTS + k] * normal[j * NUM_JOINTS + k]
        pivot = np.sqrt(diagonal)
        normal[j * NUM_JOINTS + j] = pivot
        for i in range(j + 1, NUM_JOINTS):
            entry = normal[i * NUM_JOINTS + j]
            for k in range(j):
                entry = entry - normal[i * NUM_JOINTS + k] * normal[j * NUM_JOINTS + k]
            normal[i * NUM_JOINTS + j] = entry / pivot
    for i in range(NUM_JOINTS):
        value = rhs[i]
        for k in range(i):
            value = value - normal[i * NUM_JOINTS + k] * rhs[k]
        rhs[i] = value / normal[i * NUM_JOINTS + i]
    for i in range(NUM_JOINTS - 1, -1, -1):
        value = rhs[i]
        for k in range(i + 1, NUM_JOINTS):
            value = value - normal[k * NUM_JOINTS + i] * rhs[k]
        rhs[i] = value / normal[i * NUM_JOINTS + i]
    for r in range(3):
        linear = bias[r]
        angular = bias[3 + r]
        for j in range(NUM_JOINTS):
            linear = linear + jacobian[r * NUM_JOINTS + j] * rhs[j]
            angular = angular + jacobian[(3 + r) * NUM_JOINTS + j] * rhs[j]
        macro_state[MACRO_STATE_XDD_A + r] = linear
        macro_state[MACRO_STATE_OMEGADOT_WM + r] = angular


ESTIMATE_WORK_SIZE = 30 + 25 + 5 + 3 + 30
"""Scratch of :func:`estimate_state`: base_acceleration's task, normal and rhs, z_M, J."""


@kernel
def estimate_state(
    macro_sensors, xdd_ad, translation, rotation, velocity, bias, jacobian, work, macro_state
):
    """The MACRO_STATE vector from one Pinocchio pass at the measured (q, q')
    (``MacroKinematics.velocity_terms``): x_a = ``translation`` (3), R_WM = ``rotation`` (3x3),
    (xd_a, omega) = ``velocity`` (6), then xdd_a and omegadot from :func:`base_acceleration`
    with ``bias`` (6) and ``jacobian`` (6x5); all written into ``macro_state`` (24).

    Returns False, writing nothing, when ``macro_sensors`` (MACRO_SENSORS) or ``xdd_ad`` (3)
    holds a non-finite value (the pass was then made on bad data and is not used).
    """
    for k in range(MACRO_SENSORS_SIZE):
        if not np.isfinite(macro_sensors[k]):
            return False
    for k in range(3):
        if not np.isfinite(xdd_ad[k]):
            return False
    task, normal, rhs = work[:30], work[30:55], work[55:60]
    tool_axis, flat = work[60:63], work[63:]
    for r in range(6):
        for j in range(NUM_JOINTS):
            flat[r * NUM_JOINTS + j] = jacobian[r, j]
    for i in range(3):
        macro_state[MACRO_STATE_X_A + i] = translation[i]
        macro_state[MACRO_STATE_XD_A + i] = velocity[i]
        macro_state[MACRO_STATE_OMEGA_WM + i] = velocity[3 + i]
        tool_axis[i] = rotation[i, 2]
        for j in range(3):
            macro_state[MACRO_STATE_R_WM + 3 * i + j] = rotation[i, j]
    base_acceleration(flat, bias, tool_axis, xdd_ad, task, normal, rhs, macro_state)
    return True


class MacroStateEstimator(LeafSystem):
    """x_a, R_WM and their rates from the measured macro joints, with Pinocchio's model.

    Every ``period`` seconds, with q and q_dot from the encoders and velocity estimators and
    the macro trajectory generator's desired tip acceleration xdd_ad as feed-forward:

        x_a, R_WM   = FK_M(q)                    (origin and rotation of the micro frame M)
        xd_a        = J_v(q) q_dot,   omega = J_w(q) q_dot
        xdd_a       = J_v q'' + J_v' q_dot,  omegadot = J_w q'' + J_w' q_dot,

    with ONE estimate of q'' for both (:func:`base_acceleration`): the joint acceleration of the
    commanded motion, which accelerates the tip at xdd_ad without turning the tool axis (the
    macro IK holds z_M on o_d, and the servos track it). Away from singularities xdd_a =
    xdd_ad; omegadot then holds both the velocity-product part and the J_w q'' part that the
    tool's acceleration needs. The encoders give no acceleration, and differencing the 10-bit
    velocity estimates twice is noise; the paper's Figure 9 feeds the generator's x_ad''
    forward for this reason.

    Input ports: macro_sensors (10, MACRO_SENSORS: q rad, q_dot rad/s), xdd_ad (3) m/s^2.
    Output ports (from discrete state): macro_state (24, MACRO_STATE); valid (1): 0 when an
      input was not finite (the last valid estimate is held).
    """

    def __init__(self, kinematics: MacroKinematics, q0: np.ndarray, period: float):
        super().__init__()
        if not (math.isfinite(period) and period > 0.0):
            raise ValueError(f"estimator.period = {period!r}: must be a finite number > 0 s")
        q0 = np.asarray(q0, dtype=float)
        if q0.shape != (5,) or not np.all(np.isfinite(q0)):
            raise ValueError(f"q0: expected 5 finite joint angles (rad), got {q0!r}")
        self._kinematics = kinematics
        self.period = period
        self._work = np.empty(ESTIMATE_WORK_SIZE)
        self._macro_sensors = self.DeclareVectorInputPort("macro_sensors", MACRO_SENSORS_SIZE)
        self._xdd_ad = self.DeclareVectorInputPort("xdd_ad", 3)
        initial = np.empty(MACRO_STATE_SIZE)
        self.estimate(MACRO_SENSORS.pack(q=q0), np.zeros(3), initial)
        self._state = self.DeclareDiscreteState(BasicVector(initial))
        self._valid = self.DeclareDiscreteState(BasicVector([1.0]))
        self.DeclareStateOutputPort("macro_state", self._state)
        self.DeclareStateOutputPort("valid", self._valid)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)

    def estimate(self, macro_sensors: np.ndarray, xdd_ad: np.ndarray, macro_state: np.ndarray):
        """Writes the MACRO_STATE vector for the readings (MACRO_SENSORS) and xdd_ad (3) into
        ``macro_state`` (24) by :func:`estimate_state`; returns False (nothing written) if an
        input is not finite."""
        placement, velocity, bias, jacobian = self._kinematics.velocity_terms(
            macro_sensors[MACRO_SENSORS_Q : MACRO_SENSORS_Q + NUM_JOINTS],
            macro_sensors[MACRO_SENSORS_Q_DOT : MACRO_SENSORS_Q_DOT + NUM_JOINTS],
        )
        return estimate_state(
            macro_sensors,
            xdd_ad,
            placement.translation,
            placement.rotation,
            velocity.vector,
            bias.vector,
            jacobian,
            self._work,
            macro_state,
        )

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        valid = self.estimate(
            self._macro_sensors.Eval(context),
            self._xdd_ad.Eval(context),
            discrete_state.get_mutable_value(self._state),
        )
        discrete_state.get_mutable_value(self._valid)[0] = 1.0 if valid else 0.0
