"""The controller's estimate of the macro's tip motion, from the macro encoders (Figure 9's
x_a feedback into the impedance law and the macro trajectory generator)."""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from mm_drake.kinematics.macro import MacroKinematics
from mm_drake.systems.impedance import macro_state_vector


class MacroStateEstimator(LeafSystem):
    """x_a, R_WM and their rates from the measured macro joints, with Pinocchio's model.

    Every ``period`` seconds, with q and q_dot from the encoders and velocity estimators and
    the macro trajectory generator's desired tip acceleration xdd_ad as feed-forward:

        x_a, R_WM  = FK_M(q)                       (origin and rotation of the micro frame M)
        xd_a       = J_v(q) q_dot,   omega = J_w(q) q_dot
        xdd_a      = xdd_ad                        (the servos track the generator's motion)
        omegadot   = Jdot_w(q, q_dot) q_dot        (the velocity-product part; q'' unknown)

    The encoders give no acceleration, and differencing the 10-bit velocity estimates twice
    is noise; the paper's Figure 9 feeds the generator's x_ad'' forward for this reason.

    Input ports: q (5) rad, q_dot (5) rad/s, xdd_ad (3) m/s^2.
    Output ports (from discrete state): macro_state (24, ``impedance.MACRO_STATE_LAYOUT``);
      x_a (3) m; R_WM (9) row-major; valid (1): 0 when an input was not finite (the last
      valid estimate is held).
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
        self._q = self.DeclareVectorInputPort("q", 5)
        self._q_dot = self.DeclareVectorInputPort("q_dot", 5)
        self._xdd_ad = self.DeclareVectorInputPort("xdd_ad", 3)
        initial = self.estimate(q0, np.zeros(5), np.zeros(3))
        self._state = self.DeclareDiscreteState(BasicVector(initial))
        self._x_a = self.DeclareDiscreteState(BasicVector(initial[0:3]))
        self._R = self.DeclareDiscreteState(BasicVector(initial[9:18]))
        self._valid = self.DeclareDiscreteState(BasicVector([1.0]))
        self.DeclareStateOutputPort("macro_state", self._state)
        self.DeclareStateOutputPort("x_a", self._x_a)
        self.DeclareStateOutputPort("R_WM", self._R)
        self.DeclareStateOutputPort("valid", self._valid)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)

    def estimate(self, q: np.ndarray, q_dot: np.ndarray, xdd_ad: np.ndarray) -> np.ndarray:
        """The macro_state vector (24) for the given measurements."""
        motion = self._kinematics.motion(q, q_dot, np.zeros(5))
        return macro_state_vector(
            x_a=motion.x_a,
            xd_a=motion.xd_a,
            xdd_a=xdd_ad,
            R_WM=motion.R_WM,
            omega_WM=motion.omega,
            omegadot_WM=motion.omega_dot,
        )

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        q, q_dot, xdd_ad = (port.Eval(context) for port in (self._q, self._q_dot, self._xdd_ad))
        if not all(np.all(np.isfinite(v)) for v in (q, q_dot, xdd_ad)):
            discrete_state.set_value(self._valid, [0.0])
            return
        state = self.estimate(q, q_dot, xdd_ad)
        discrete_state.set_value(self._state, state)
        discrete_state.set_value(self._x_a, state[0:3])
        discrete_state.set_value(self._R, state[9:18])
        discrete_state.set_value(self._valid, [1.0])
