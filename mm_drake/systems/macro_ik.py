"""The macro inverse kinematics block of Figure 9: x_ad, o_d -> q_d."""

from __future__ import annotations

import copy

import numpy as np
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from mm_drake.kinematics.macro import MacroKinematics, skew
from mm_drake.layouts import JOINT_TARGET, MACRO_TARGET, MACRO_TARGET_SIZE
from mm_drake.params.base import validate
from mm_drake.params.macro_control import MacroIkParams


class MacroInverseKinematics(LeafSystem):
    """Joint targets for the macro's desired tip motion and the desired tool axis.

    At each tick (period ``params.period``), with the previous solution q_d,k as the reference:
      q_d,k+1 = IK(x_ad, o_d; q_d,k):  x_a(q_d) = x_ad,  z_M(q_d) = o_d / |o_d|,
      qd_d,k+1 = the joint rates that move the tip at xd_ad with the tool axis held, i.e. the
        solution of [J_v; -[z_M]x J_w] qd_d = [xd_ad; 0] (J = [J_v; J_w] the 6x5 Jacobian of M
        in W at q_d,k+1; the tool-axis rate is -[z_M]x omega).
    With ``params.method = "closed_form"`` (default) both are the PUMA-like closed forms
    (``MacroKinematics.ik_closed_form``: the branch inside the joint limits nearest to q_d,k;
    ``joint_rates_closed_form``); with ``"numeric"`` the bounded least squares
    ``MacroKinematics.ik`` started at q_d,k and the pseudo-inverse of the Jacobian above (for a
    macro URDF without the PUMA-like layout).

    When the target is unreachable (IK error) or an input is not finite, fault = 1, q_d keeps
    its last good value and qd_d = 0: the servos hold the last reachable pose.

    Input ports:
      macro_target (6, MACRO_TARGET): x_ad, the desired macro tip (origin of M) in W, m, and
        xd_ad, its velocity, m/s;
      o_d (3) desired tool-axis direction in W (any non-zero length).
    Output ports (sampled, from discrete state):
      joint_target (10, JOINT_TARGET): q_d rad, qd_d rad/s;  fault (1).
    Discrete state groups (one periodic update): joint_target (q_d initially q0), fault.
    """

    def __init__(
        self,
        q0: np.ndarray,
        params: MacroIkParams | None = None,
        kinematics: MacroKinematics | None = None,
    ) -> None:
        super().__init__()
        self._params = copy.deepcopy(params if params is not None else MacroIkParams())
        validate(self._params, prefix="ik.")
        self._kinematics = kinematics if kinematics is not None else MacroKinematics()
        q0 = np.asarray(q0, dtype=float)
        kin = self._kinematics
        if q0.shape != (5,) or not np.all(np.isfinite(q0)):
            raise ValueError(f"q0 = {q0!r}: must be 5 finite joint angles, rad")
        if np.any(q0 < kin.lower) or np.any(q0 > kin.upper):
            raise ValueError(
                f"q0 = {q0.tolist()} rad: must lie within the joint limits "
                f"[{kin.lower.tolist()}, {kin.upper.tolist()}]"
            )
        if self._params.method == "closed_form" and kin.puma is None:
            raise ValueError(
                "ik.method = 'closed_form': the macro URDF does not have the PUMA-like layout "
                "of mm_drake/models/macro.py; use method 'numeric'"
            )
        self.period = self._params.period
        self._macro_target = self.DeclareVectorInputPort("macro_target", MACRO_TARGET_SIZE)
        self._o_d = self.DeclareVectorInputPort("o_d", 3)
        self._target_state = self.DeclareDiscreteState(BasicVector(JOINT_TARGET.pack(q_d=q0)))
        self._fault_state = self.DeclareDiscreteState(1)
        self.DeclareStateOutputPort("joint_target", self._target_state)
        self.DeclareStateOutputPort("fault", self._fault_state)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)

    @property
    def kinematics(self) -> MacroKinematics:
        """The Pinocchio model used (the controller's own model of the macro)."""
        return self._kinematics

    def joint_rates(self, q: np.ndarray, xd_ad: np.ndarray) -> np.ndarray:
        """qd_d (5) rad/s: joint rates for tip velocity xd_ad with the tool axis held (closed
        form, or least squares by the Jacobian's pseudo-inverse for ``method = "numeric"``)."""
        kin = self._kinematics
        if self._params.method == "closed_form":
            return kin.joint_rates_closed_form(q, xd_ad)
        jac = kin.jacobian(q)
        z = kin.fk(q)[1][:, 2]
        task = np.vstack([jac[:3], -skew(z) @ jac[3:]])
        return np.linalg.pinv(task) @ np.concatenate([xd_ad, np.zeros(3)])

    def solve(self, x_ad: np.ndarray, o_d: np.ndarray, q_prev: np.ndarray) -> np.ndarray:
        """q_d for the target with q_prev as reference (raises ValueError if unreachable)."""
        p = self._params
        if p.method == "closed_form":
            return self._kinematics.ik_closed_form(
                x_ad, o_d, q_prev, reach_tolerance=p.position_tolerance
            )
        return self._kinematics.ik(
            x_ad,
            o_d,
            q_prev,
            position_tolerance=p.position_tolerance,
            angle_tolerance=p.angle_tolerance,
            max_restarts=p.max_restarts,
        )

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        target = discrete_state.get_mutable_value(self._target_state)
        q_prev = target[JOINT_TARGET.slice("q_d")].copy()
        macro_target = self._macro_target.Eval(context)
        o_d = self._o_d.Eval(context)
        fault = True
        if np.all(np.isfinite(macro_target)) and np.all(np.isfinite(o_d)):
            try:
                q_d = self.solve(macro_target[MACRO_TARGET.slice("x_ad")], o_d, q_prev)
                qd_d = self.joint_rates(q_d, macro_target[MACRO_TARGET.slice("xd_ad")])
                fault = False
            except ValueError:
                pass
        if fault:
            target[JOINT_TARGET.slice("qd_d")] = 0.0
        else:
            target[JOINT_TARGET.slice("q_d")] = q_d
            target[JOINT_TARGET.slice("qd_d")] = qd_d
        discrete_state.get_mutable_value(self._fault_state)[0] = float(fault)
