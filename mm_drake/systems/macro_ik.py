"""The macro inverse kinematics block of Figure 9: x_ad, o_d -> q_d."""

from __future__ import annotations

import copy

import numpy as np
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from mm_drake.jit import kernel
from mm_drake.kinematics.macro import (
    NUM_BRANCHES,
    NUM_JOINTS,
    MacroKinematics,
    closed_form_branches,
    closed_form_rates,
    nearest_branch,
    skew,
)
from mm_drake.layouts import (
    JOINT_TARGET,
    JOINT_TARGET_Q_D,
    JOINT_TARGET_QD_D,
    MACRO_TARGET,
    MACRO_TARGET_SIZE,
    MACRO_TARGET_X_AD,
    MACRO_TARGET_XD_AD,
)
from mm_drake.params.base import validate
from mm_drake.params.macro_control import MacroIkParams

IK_GEOMETRY, IK_LOWER, IK_UPPER, IK_REACH_TOLERANCE = 0, 4, 4 + NUM_JOINTS, 4 + 2 * NUM_JOINTS
IK_CONSTANTS_SIZE = IK_REACH_TOLERANCE + 1
"""Offsets in the closed-form constant vector: the PUMA geometry (h, l_1, l_2, reach; m), the
joint limits lower, upper (5 each; rad) and the reach tolerance (m)."""
IK_WORK_SIZE = NUM_BRANCHES * NUM_JOINTS + NUM_JOINTS + 3
MINIMUM_AXIS_NORM = 1e-9
"""|o_d| below this is refused (no direction)."""


@kernel
def closed_form_update(constants, macro_target, o_d, joint_target, work, fault):
    """One closed-form tick of :class:`MacroInverseKinematics`: q_d = IK(x_ad, o_d / |o_d|;
    q_d) (:func:`~mm_drake.kinematics.macro.closed_form_branches`, then the branch inside the
    limits nearest to the previous q_d, :func:`~mm_drake.kinematics.macro.nearest_branch`,
    clipped into the limits) and qd_d = the joint rates of xd_ad with z_M held
    (:func:`~mm_drake.kinematics.macro.closed_form_rates`), written into ``joint_target``
    (JOINT_TARGET, in place; it holds the previous q_d on entry).

    A non-finite input, |o_d| < MINIMUM_AXIS_NORM, no branch inside the limits or a wrist
    centre more than the reach tolerance outside the reach sets fault[0] = 1, keeps q_d and
    sets qd_d = 0; otherwise fault[0] = 0.

    Args: ``constants`` (IK_CONSTANTS_SIZE, offsets IK_*); macro_target (MACRO_TARGET: x_ad
    m, xd_ad m/s); o_d (3); ``work`` (IK_WORK_SIZE) scratch.
    """
    branches = work[: NUM_BRANCHES * NUM_JOINTS]
    q = work[NUM_BRANCHES * NUM_JOINTS : NUM_BRANCHES * NUM_JOINTS + NUM_JOINTS]
    axis = work[NUM_BRANCHES * NUM_JOINTS + NUM_JOINTS :]
    geometry = constants[IK_GEOMETRY:IK_LOWER]
    lower, upper = constants[IK_LOWER:IK_UPPER], constants[IK_UPPER:IK_REACH_TOLERANCE]
    q_near = joint_target[JOINT_TARGET_Q_D : JOINT_TARGET_Q_D + NUM_JOINTS]
    x_ad = macro_target[MACRO_TARGET_X_AD : MACRO_TARGET_X_AD + 3]
    ok = True
    for k in range(3):
        if not (
            np.isfinite(macro_target[MACRO_TARGET_X_AD + k])
            and np.isfinite(macro_target[MACRO_TARGET_XD_AD + k])
            and np.isfinite(o_d[k])
        ):
            ok = False
    if ok:
        norm = np.sqrt(np.dot(o_d, o_d))
        ok = np.isfinite(norm) and norm >= MINIMUM_AXIS_NORM
    if ok:
        for k in range(3):
            axis[k] = o_d[k] / norm
        outside = closed_form_branches(geometry, x_ad, axis, q_near, branches)
        row, _ = nearest_branch(branches, q_near, lower, upper, q)
        ok = row >= 0 and not outside > constants[IK_REACH_TOLERANCE]
    if not ok:
        for k in range(NUM_JOINTS):
            joint_target[JOINT_TARGET_QD_D + k] = 0.0
        fault[0] = 1.0
        return
    for k in range(NUM_JOINTS):
        joint_target[JOINT_TARGET_Q_D + k] = min(max(q[k], lower[k]), upper[k])
    closed_form_rates(
        geometry,
        joint_target[JOINT_TARGET_Q_D : JOINT_TARGET_Q_D + NUM_JOINTS],
        macro_target[MACRO_TARGET_XD_AD : MACRO_TARGET_XD_AD + 3],
        joint_target[JOINT_TARGET_QD_D : JOINT_TARGET_QD_D + NUM_JOINTS],
    )
    fault[0] = 0.0


class MacroInverseKinematics(LeafSystem):
    """Joint targets for the macro's desired tip motion and the desired tool axis.

    At each tick (period ``params.period``), with the previous solution q_d,k as the reference:
      q_d,k+1 = IK(x_ad, o_d; q_d,k):  x_a(q_d) = x_ad,  z_M(q_d) = o_d / |o_d|,
      qd_d,k+1 = the joint rates that move the tip at xd_ad with the tool axis held, i.e. the
        solution of [J_v; -[z_M]x J_w] qd_d = [xd_ad; 0] (J = [J_v; J_w] the 6x5 Jacobian of M
        in W at q_d,k+1; the tool-axis rate is -[z_M]x omega).
    With ``params.method = "closed_form"`` (default) both are the PUMA-like closed forms, in
    one kernel per tick (:func:`closed_form_update`: the kernels of
    ``MacroKinematics.ik_closed_form``, the branch inside the joint limits nearest to q_d,k,
    and of ``joint_rates_closed_form``); with ``"numeric"`` the bounded least squares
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
        if kin.puma is not None:
            self.constants = np.concatenate(
                [kin.puma.vector(), kin.lower, kin.upper, [self._params.position_tolerance]]
            )
        self._work = np.empty(IK_WORK_SIZE)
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
        if self._params.method == "closed_form":
            closed_form_update(
                self.constants,
                self._macro_target.Eval(context),
                self._o_d.Eval(context),
                discrete_state.get_mutable_value(self._target_state),
                self._work,
                discrete_state.get_mutable_value(self._fault_state),
            )
            return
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
