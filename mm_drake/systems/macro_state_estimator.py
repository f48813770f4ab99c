"""The controller's estimate of the macro's tip motion, from the macro encoders (Figure 9's
x_a feedback into the impedance law and the macro trajectory generator)."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from mm_drake.kinematics.macro import MacroKinematics
from mm_drake.systems.impedance import MACRO_STATE_LAYOUT, MACRO_STATE_SIZE

_WORLD_ALIGNED = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_NO_QDD = np.zeros(5)  # q'' unknown: the classical acceleration is the velocity-product part
_X_A, _XD_A, _XDD_A, _R_WM, _OMEGA, _OMEGA_DOT = (
    MACRO_STATE_LAYOUT[name] for name in ("x_a", "xd_a", "xdd_a", "R_WM", "omega_WM", "omegadot_WM")
)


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
        """The macro_state vector (24) for the given measurements (q, q_dot: 5 finite values,
        xdd_ad: 3; ValueError otherwise)."""
        checked = []
        for name, value, size in (("q", q, 5), ("q_dot", q_dot, 5), ("xdd_ad", xdd_ad, 3)):
            value = np.asarray(value, dtype=float)
            if value.shape != (size,) or not np.all(np.isfinite(value)):
                raise ValueError(f"{name} = {value!r}: must be {size} finite values")
            checked.append(value)
        return self._estimate(*checked)

    def _estimate(self, q: np.ndarray, q_dot: np.ndarray, xdd_ad: np.ndarray) -> np.ndarray:
        """``estimate`` for checked float arrays: the pose, velocity and velocity-product
        acceleration of M from the same Pinocchio pass as ``MacroKinematics.motion(q, q_dot,
        0)``, without the terms the macro state does not hold."""
        kinematics = self._kinematics
        model, data, frame = kinematics.model, kinematics.data, kinematics.frame_id
        pin.forwardKinematics(model, data, q, q_dot, _NO_QDD)
        pin.updateFramePlacements(model, data)
        placement = data.oMf[frame]
        velocity = pin.getFrameVelocity(model, data, frame, _WORLD_ALIGNED)
        accel = pin.getFrameClassicalAcceleration(model, data, frame, _WORLD_ALIGNED)
        vector = np.empty(MACRO_STATE_SIZE)
        vector[_X_A] = placement.translation
        vector[_XD_A] = velocity.linear
        vector[_XDD_A] = xdd_ad
        vector[_R_WM] = placement.rotation.reshape(-1)
        vector[_OMEGA] = velocity.angular
        vector[_OMEGA_DOT] = accel.angular
        return vector

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        q, q_dot, xdd_ad = (
            self._q.Eval(context),
            self._q_dot.Eval(context),
            self._xdd_ad.Eval(context),
        )
        if not (np.isfinite(q).all() and np.isfinite(q_dot).all() and np.isfinite(xdd_ad).all()):
            discrete_state.set_value(self._valid, [0.0])
            return
        state = self._estimate(q, q_dot, xdd_ad)
        discrete_state.set_value(self._state, state)
        discrete_state.set_value(self._x_a, state[_X_A])
        discrete_state.set_value(self._R, state[_R_WM])
        discrete_state.set_value(self._valid, [1.0])
