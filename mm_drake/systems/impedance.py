"""The impedance control law of the micro manipulator (paper §3.0 with the §1.2 dynamics,
Figure 9 "impedance control law", multirate as Figure 11)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from mm_drake.dynamics.micro_dynamics import STANDARD_GRAVITY_W, BaseMotion, MicroDynamics
from mm_drake.kinematics.micro_approx import ApproxMicroKinematics
from mm_drake.kinematics.micro_exact import ExactMicroKinematics
from mm_drake.kinematics.micro_geometry import MicroGeometry
from mm_drake.params import ImpedanceParams, RobotParams, validate
from mm_drake.vec import cross3, cross3_floats, mat_t_vec3, mat_vec3

MACRO_STATE_LAYOUT = {
    "x_a": slice(0, 3),
    "xd_a": slice(3, 6),
    "xdd_a": slice(6, 9),
    "R_WM": slice(9, 18),
    "omega_WM": slice(18, 21),
    "omegadot_WM": slice(21, 24),
}
"""Slices of the ``macro_state`` input: p_WM, v_WM, a_WM of M's origin [m, m/s, m/s^2], R_WM
row-major, and the angular velocity and acceleration of M in W, expressed in W [rad/s, rad/s^2]."""
MACRO_STATE_SIZE = 24

POSITION_GROUP_LAYOUT = {
    "theta": slice(0, 3),
    "J": slice(3, 12),
    "J_inv": slice(12, 21),
    "mass_matrix": slice(21, 30),
    "tau_static": slice(30, 33),
    "fault": slice(33, 34),
}
"""Slices of the position-group state: the sampled theta [rad], J and J^-1 row-major [m/rad,
rad/m], the joint-space mass matrix M(theta) [kg*m^2], the static torque
K_F theta - J^T M_T R^T g [N*m], and 1.0 when the last position update was refused."""
POSITION_GROUP_SIZE = 34

FAULT_NAMES = ("gains", "force", "sensor", "model")
"""Entries of the ``fault`` output (1.0 = active): invalid gains on Ms/Cs/Ks (last valid gains
held); force readings NaN or flagged invalid; theta, theta_dot, macro_state or the x_eq signals
not finite (or R_WM not a rotation); the Jacobian singular or the position group refused. With
any but the gain fault, tau is the safe torque (gravity and flex-spring compensation only)."""

_ROTATION_TOLERANCE = 1e-6
_ROTATION_EXACT = 1e-12
_SINGULAR_DETERMINANT = 1e-12
_EYE3 = np.eye(3)
_ZEROS3 = np.zeros(3)
_R_WM = MACRO_STATE_LAYOUT["R_WM"]
_TAU_STATIC = POSITION_GROUP_LAYOUT["tau_static"]
_POSITION_FAULT = POSITION_GROUP_SIZE - 1


def macro_state_vector(
    x_a: np.ndarray | None = None,
    xd_a: np.ndarray | None = None,
    xdd_a: np.ndarray | None = None,
    R_WM: np.ndarray | None = None,
    omega_WM: np.ndarray | None = None,
    omegadot_WM: np.ndarray | None = None,
) -> np.ndarray:
    """Packs the macro motion estimate into the 24-vector of the ``macro_state`` input; a
    missing entry is zero (R_WM: identity)."""
    vector = np.zeros(MACRO_STATE_SIZE)
    vector[MACRO_STATE_LAYOUT["R_WM"]] = np.eye(3).reshape(-1)
    parts = dict(
        x_a=x_a, xd_a=xd_a, xdd_a=xdd_a, R_WM=R_WM, omega_WM=omega_WM, omegadot_WM=omegadot_WM
    )
    for name, value in parts.items():
        if value is not None:
            vector[MACRO_STATE_LAYOUT[name]] = np.asarray(value, dtype=float).reshape(-1)
    return vector


@dataclasses.dataclass(frozen=True)
class ForceUpdate:
    """One update of the force group: tau [N*m], gains and gains_target (9: M_s, C_s, K_s),
    estimate (6: x_i in M and X_R in W, m), fault (4, see FAULT_NAMES)."""

    tau: np.ndarray
    gains: np.ndarray
    gains_target: np.ndarray
    estimate: np.ndarray
    fault: np.ndarray


class ImpedanceController(LeafSystem):
    """The micro's impedance control law (paper §3.0), combined with its §1.2 dynamics.

    Target behaviour of the tool tip X_R = x_a + R x_i in the world W (R = R_WM, x_a the origin
    of the micro frame M, x_i the micro tip in M):

        F_ext = M_s (X_R'' - X_0'') + C_s (X_R' - X_0') + K_s (X_R - X_0)          [N]

    with per-axis (diagonal) M_s [kg], C_s [N*s/m], K_s [N/m]. The law solves for the desired
    tool acceleration and maps it into the micro's joints:

        X_R''* = X_0'' + M_s^-1 (F_ext - C_s (X_R' - X_0') - K_s (X_R - X_0))
        x_i''* = R^T (X_R''* - x_a'' - R'' x_i - 2 R' x_i')
        theta''* = J^-1 (x_i''* - J' theta')
        tau = M(theta) theta''* + J^T M_T J' theta' + K_F theta + D_F theta'
              - J^T M_T R^T g + tau_base - J^T F_tip                                [N*m]

    (``MicroDynamics`` gives M, M_T, K_F, D_F and the base-motion torque tau_base; F_tip =
    R^T F_ext is the force the environment applies ON the tip, in M). F_tip is the force part
    f[0:3] of the strain-gauge readings (tool frame, axes of M). X_R' = x_a' + omega x (R x_i)
    + R J theta'. The kinematics (x_i, J, J') are the paper's approximation of §1.1 or the exact
    solution (``ImpedanceParams.kinematics``). With ``base_motion_terms=False`` tau_base is
    dropped (the controller's dynamics then treats the base as at rest; the kinematic relation
    between X_R and x_i above is kept), for the study of §1.2's base terms.

    Rates (Figure 11), two periodic discrete updates:
      * position group, every ``position_period``: theta, J, J^-1, M(theta) and the static
        torque K_F theta - J^T M_T R^T g, from theta and R_WM (layout POSITION_GROUP_LAYOUT);
      * force group, every ``force_period``: everything that depends on the force readings,
        the velocities, the gains and the targets, using the held position group; it writes
        tau, the gain filter and the estimates. The forward kinematics x_i(theta) and J' are
        evaluated at this rate (the §1.1 approximation exists to make that cheap).
    Both fire at t = 0 and on common instants read the state from before the update, so the
    force group uses the position terms of the previous position sample. An initialization
    event computes both groups from the inputs at the start.

    Gains: the input gains go through a first-order filter g <- g + (1 - exp(-h/T)) (g_in - g)
    (T = ``gain_time_constant``, h = ``force_period``), so a gain step changes tau gradually.
    Gains that are not all finite and positive are ignored: the filter keeps heading for the
    last valid gains and the "gains" fault is raised.

    Faults (``fault`` output, FAULT_NAMES): invalid force readings or sensor/motion inputs, or a
    singular Jacobian, are never turned into a torque: tau is then the safe torque K_F theta -
    J^T M_T R^T g of the held position group (gravity and flex-spring compensation only).

    Input ports: x_eq, xd_eq, xdd_eq (3 each, W, m, m/s, m/s^2); Ms, Cs, Ks (3 each); theta (3,
    rad); theta_dot (3, rad/s); f (5: f_x, f_y, f_z [N], m_x, m_y [N*m] in M); f_valid (5,
    1.0 = valid); macro_state (24, MACRO_STATE_LAYOUT).
    Output ports: tau (3, N*m); x_i (3, controller's estimate of the micro tip in M, m); X_R (3,
    estimate of the tool tip in W, m); gains (9, filtered M_s, C_s, K_s in use); fault (4).
    Discrete state groups: position (34), tau (3), gains (9), gains_target (9), estimate (6),
    fault (4). All outputs are state outputs (no direct feedthrough).
    """

    def __init__(
        self,
        robot: RobotParams,
        params: ImpedanceParams | None = None,
        *,
        base_motion_terms: bool = True,
        gravity_W: np.ndarray = STANDARD_GRAVITY_W,
    ) -> None:
        """Args:
          robot: the mechanism; the controller's model of the micro comes from robot.micro and
            robot.tool (``MicroDynamics.from_params``).
          params: gains, rates, gain filter and kinematics choice (default ImpedanceParams()).
          base_motion_terms: include the §1.2 base-motion torque (default True).
          gravity_W: gravity in W assumed by the controller, m/s^2.

        Raises:
          ValueError: naming the field and its range for any invalid parameter.
        """
        super().__init__()
        params = ImpedanceParams() if params is None else params
        validate(params, prefix="impedance.")
        validate(robot, prefix="robot.")
        if not isinstance(base_motion_terms, bool):
            raise ValueError(f"base_motion_terms = {base_motion_terms!r}: must be True or False")
        self._params = params
        self._base_motion_terms = base_motion_terms
        self._dynamics = MicroDynamics.from_params(robot, gravity_W=gravity_W)
        geometry = MicroGeometry.from_params(robot.micro)
        kinematics_class = {"approx": ApproxMicroKinematics, "exact": ExactMicroKinematics}
        self._kinematics = kinematics_class[params.kinematics](geometry)
        self._tip_mass_floats = self._dynamics.tip_mass_diagonal.tolist()
        self._damping_floats = self._dynamics.damping.tolist()
        self._stiffness_floats = self._dynamics.stiffness.tolist()
        self._inertia_floats = self._dynamics.arm_inertia.tolist()
        self._gravity_floats = self._dynamics.gravity_W.tolist()
        self._gain_alpha = 1.0 - np.exp(-params.force_period / params.gain_time_constant)
        nominal_gains = np.concatenate([params.mass, params.damping, params.stiffness])

        self._x_eq = self.DeclareVectorInputPort("x_eq", 3)
        self._xd_eq = self.DeclareVectorInputPort("xd_eq", 3)
        self._xdd_eq = self.DeclareVectorInputPort("xdd_eq", 3)
        self._Ms = self.DeclareVectorInputPort("Ms", 3)
        self._Cs = self.DeclareVectorInputPort("Cs", 3)
        self._Ks = self.DeclareVectorInputPort("Ks", 3)
        self._theta = self.DeclareVectorInputPort("theta", 3)
        self._theta_dot = self.DeclareVectorInputPort("theta_dot", 3)
        self._f = self.DeclareVectorInputPort("f", 5)
        self._f_valid = self.DeclareVectorInputPort("f_valid", 5)
        self._macro_state = self.DeclareVectorInputPort("macro_state", MACRO_STATE_SIZE)

        self._last_rotation: tuple[bytes | None, np.ndarray | None] = (None, None)
        initial_position = self._position_terms(np.zeros(3), np.eye(3))
        self._position_group = self.DeclareDiscreteState(initial_position)
        self._tau_group = self.DeclareDiscreteState(
            initial_position[POSITION_GROUP_LAYOUT["tau_static"]]
        )
        self._gains_group = self.DeclareDiscreteState(nominal_gains)
        self._gains_target_group = self.DeclareDiscreteState(nominal_gains)
        self._estimate_group = self.DeclareDiscreteState(6)
        self._fault_group = self.DeclareDiscreteState(len(FAULT_NAMES))

        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=params.position_period, offset_sec=0.0, update=self._on_position_event
        )
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=params.force_period, offset_sec=0.0, update=self._on_force_event
        )
        self.DeclareInitializationDiscreteUpdateEvent(self._on_initialization)

        self.DeclareStateOutputPort("tau", self._tau_group)
        self.DeclareVectorOutputPort(
            "x_i", 3, self._calc_x_i, prerequisites_of_calc={self.xd_ticket()}
        )
        self.DeclareVectorOutputPort(
            "X_R", 3, self._calc_X_R, prerequisites_of_calc={self.xd_ticket()}
        )
        self.DeclareStateOutputPort("gains", self._gains_group)
        self.DeclareStateOutputPort("fault", self._fault_group)

    # ----------------------------------------------------------------------------------------
    # Accessors.

    @property
    def params(self) -> ImpedanceParams:
        """The parameters the controller was built with."""
        return self._params

    @property
    def dynamics(self) -> MicroDynamics:
        """The controller's closed-form model of the micro (§1.2)."""
        return self._dynamics

    @property
    def kinematics(self) -> ApproxMicroKinematics | ExactMicroKinematics:
        """The kinematics the law uses (approximate §1.1 by default)."""
        return self._kinematics

    @property
    def base_motion_terms(self) -> bool:
        """Whether the §1.2 base-motion torque is included."""
        return self._base_motion_terms

    # ----------------------------------------------------------------------------------------
    # The two rate groups, as pure functions of the context (used by the events and the tests).

    def position_update(self, context: Context) -> np.ndarray:
        """The position group's next value (POSITION_GROUP_LAYOUT) from theta and R_WM.

        A non-finite theta, an R_WM that is not a rotation, or a singular Jacobian leaves the
        held terms unchanged and sets the group's fault entry.
        """
        held = context.get_discrete_state(self._position_group).get_value().copy()
        theta = np.asarray(self._theta.Eval(context), dtype=float)
        R_WM = self._rotation(self._macro_state.Eval(context)[_R_WM])
        if R_WM is None or not np.isfinite(theta).all():
            held[POSITION_GROUP_LAYOUT["fault"]] = 1.0
            return held
        terms = self._position_terms(theta, R_WM)
        if terms[POSITION_GROUP_LAYOUT["fault"]][0] > 0.0:
            held[POSITION_GROUP_LAYOUT["fault"]] = 1.0
            return held
        return terms

    def force_update(
        self,
        context: Context,
        position: np.ndarray | None = None,
        gains_before: np.ndarray | None = None,
    ) -> ForceUpdate:
        """The force group's next value, using the position group ``position`` and the filtered
        gains ``gains_before`` (defaults: the values held in ``context``)."""
        if position is None:
            position = context.get_discrete_state(self._position_group).get_value()
        if gains_before is None:
            gains_before = context.get_discrete_state(self._gains_group).get_value()
        gains, gains_target, gain_fault = self._filtered_gains(context, gains_before)
        fault = np.zeros(len(FAULT_NAMES))
        fault[0] = gain_fault
        signals = {
            "x_eq": self._x_eq.Eval(context),
            "xd_eq": self._xd_eq.Eval(context),
            "xdd_eq": self._xdd_eq.Eval(context),
            "theta": self._theta.Eval(context),
            "theta_dot": self._theta_dot.Eval(context),
            "macro_state": self._macro_state.Eval(context),
        }
        R_WM = self._rotation(signals["macro_state"][_R_WM])
        f = self._f.Eval(context)
        f_valid = self._f_valid.Eval(context)
        if R_WM is None or not np.isfinite(np.concatenate(list(signals.values()))).all():
            fault[2] = 1.0
        f_tip = f[:3]
        if not (np.isfinite(f_tip).all() and f_valid[:3].min() > 0.5):
            fault[1] = 1.0
        if position[_POSITION_FAULT] > 0.0:
            fault[3] = 1.0
        if fault[1] or fault[2] or fault[3]:
            return self._safe_update(context, position, gains, gains_target, fault)

        tau, estimate = self._impedance_torque(signals, R_WM, f_tip, gains, position)
        if not np.isfinite(tau).all():
            fault[3] = 1.0
            return self._safe_update(context, position, gains, gains_target, fault)
        return ForceUpdate(tau, gains, gains_target, estimate, fault)

    def _safe_update(
        self,
        context: Context,
        position: np.ndarray,
        gains: np.ndarray,
        gains_target: np.ndarray,
        fault: np.ndarray,
    ) -> ForceUpdate:
        """The update under a fault: the safe torque of the held position group, the estimate
        held."""
        estimate = context.get_discrete_state(self._estimate_group).get_value().copy()
        tau_safe = np.array(position[_TAU_STATIC])
        return ForceUpdate(tau_safe, gains, gains_target, estimate, fault)

    def _rotation(self, row_major: np.ndarray) -> np.ndarray | None:
        """``_rotation_or_none`` of the 9 row-major entries, remembered for the last input: the
        macro_state input changes only at the estimator's rate, so both rate groups reuse one
        check (and projection) per estimator sample."""
        key = row_major.tobytes()
        last_key, last_value = self._last_rotation
        if key == last_key:
            return last_value
        value = _rotation_or_none(row_major)
        self._last_rotation = (key, value)  # one assignment: a consistent pair for any reader
        return value

    # ----------------------------------------------------------------------------------------
    # The law.

    def _position_terms(self, theta: np.ndarray, R_WM: np.ndarray) -> np.ndarray:
        """The position group (POSITION_GROUP_LAYOUT) at theta and R_WM; float inputs take
        ``_position_terms_floats`` (same equations, Python floats), others (the operation
        counter) the numpy form below."""
        if theta.dtype != object and R_WM.dtype != object:
            return self._position_terms_floats(theta, R_WM)
        terms = np.zeros(POSITION_GROUP_SIZE)
        J = self._kinematics.jacobian(theta)
        terms[POSITION_GROUP_LAYOUT["theta"]] = theta
        if abs(np.linalg.det(J)) < _SINGULAR_DETERMINANT:
            terms[POSITION_GROUP_LAYOUT["fault"]] = 1.0
            return terms
        dynamics = self._dynamics
        terms[POSITION_GROUP_LAYOUT["J"]] = J.reshape(-1)
        terms[POSITION_GROUP_LAYOUT["J_inv"]] = np.linalg.inv(J).reshape(-1)
        terms[POSITION_GROUP_LAYOUT["mass_matrix"]] = dynamics.mass_matrix(J).reshape(-1)
        terms[POSITION_GROUP_LAYOUT["tau_static"]] = dynamics.spring_torque(
            theta, np.zeros(3)
        ) + dynamics.gravity_torque(J, R_WM)
        return terms

    def _position_terms_floats(self, theta: np.ndarray, R_WM: np.ndarray) -> np.ndarray:
        """``_position_terms`` in Python floats: J^-1 by cofactors, M(theta) = J^T M_T J + I
        and the static torque written out."""
        terms = [0.0] * POSITION_GROUP_SIZE
        theta_list = theta.tolist()
        terms[0:3] = theta_list
        J = self._kinematics.jacobian(theta).tolist()
        (a, b, c), (d, e, f), (g, h, i) = J
        co_a, co_b, co_c = e * i - f * h, f * g - d * i, d * h - e * g
        determinant = a * co_a + b * co_b + c * co_c
        if abs(determinant) < _SINGULAR_DETERMINANT:
            terms[_POSITION_FAULT] = 1.0
            return np.array(terms)
        s = 1.0 / determinant
        J_inv = [
            co_a * s, (c * h - b * i) * s, (b * f - c * e) * s,
            co_b * s, (a * i - c * g) * s, (c * d - a * f) * s,
            co_c * s, (b * g - a * h) * s, (a * e - b * d) * s,
        ]  # fmt: skip
        m_T, inertia = self._tip_mass_floats, self._inertia_floats
        weighted = [[m_T[k] * J[k][m] for m in range(3)] for k in range(3)]  # M_T J
        mass_matrix = [
            J[0][n] * weighted[0][m] + J[1][n] * weighted[1][m] + J[2][n] * weighted[2][m]
            for n in range(3)
            for m in range(3)
        ]
        for k in range(3):
            mass_matrix[4 * k] += inertia[k]
        load = [
            m_T[k] * gravity_k
            for k, gravity_k in enumerate(mat_t_vec3(R_WM.tolist(), self._gravity_floats))
        ]
        lift = mat_t_vec3(J, load)
        stiffness = self._stiffness_floats
        terms[3:12] = J[0] + J[1] + J[2]
        terms[12:21] = J_inv
        terms[21:30] = mass_matrix
        terms[30:33] = [stiffness[k] * theta_list[k] - lift[k] for k in range(3)]
        return np.array(terms)

    def _requested_gains(self, context: Context) -> np.ndarray | None:
        requested = np.concatenate(
            [self._Ms.Eval(context), self._Cs.Eval(context), self._Ks.Eval(context)]
        )
        # min > 0 rejects NaN (every comparison with NaN is false) and max < inf rejects inf.
        if requested.min() > 0.0 and requested.max() < math.inf:
            return requested
        return None

    def _filtered_gains(
        self, context: Context, gains: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, float]:
        requested = self._requested_gains(context)
        if requested is None:
            target = context.get_discrete_state(self._gains_target_group).get_value().copy()
            fault = 1.0
        else:
            target, fault = requested, 0.0
        return gains + self._gain_alpha * (target - gains), target, fault

    def _impedance_torque(
        self,
        signals: dict[str, np.ndarray],
        R_WM: np.ndarray,
        f_tip: np.ndarray,
        gains: np.ndarray,
        position: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """tau and the estimate [x_i, X_R] of the law (class docstring) from the force group's
        signals, the held position group and the filtered gains.

        Float inputs take ``_impedance_torque_floats`` (the same equations in Python floats,
        about ten times faster per tick); other element types (the operation counter's
        ``Counted``, see mm_drake.compute.costs) take the numpy form below, the reference the
        float path is tested against."""
        if signals["theta"].dtype != object:
            return self._impedance_torque_floats(signals, R_WM, f_tip, gains, position)
        macro = signals["macro_state"]
        x_a = macro[MACRO_STATE_LAYOUT["x_a"]]
        xd_a = macro[MACRO_STATE_LAYOUT["xd_a"]]
        xdd_a = macro[MACRO_STATE_LAYOUT["xdd_a"]]
        w_WM_W = macro[MACRO_STATE_LAYOUT["omega_WM"]]
        alpha_WM_W = macro[MACRO_STATE_LAYOUT["omegadot_WM"]]
        theta, theta_dot = signals["theta"], signals["theta_dot"]
        J = position[POSITION_GROUP_LAYOUT["J"]].reshape(3, 3)
        J_inv = position[POSITION_GROUP_LAYOUT["J_inv"]].reshape(3, 3)
        mass_matrix = position[POSITION_GROUP_LAYOUT["mass_matrix"]].reshape(3, 3)
        tau_static = position[POSITION_GROUP_LAYOUT["tau_static"]]
        M_s, C_s, K_s = gains[0:3], gains[3:6], gains[6:9]

        state = self._kinematics.evaluate(theta, theta_dot)
        x_i = state.tip
        xd_i = J @ theta_dot
        p_WR = R_WM @ x_i
        X_R = x_a + p_WR
        X_R_dot = xd_a + cross3(w_WM_W, p_WR) + R_WM @ xd_i
        F_ext = R_WM @ f_tip
        X_R_ddot_desired = (
            signals["xdd_eq"]
            + (F_ext - C_s * (X_R_dot - signals["xd_eq"]) - K_s * (X_R - signals["x_eq"])) / M_s
        )
        R_MW = R_WM.T
        omega = R_MW @ w_WM_W
        omega_dot = R_MW @ alpha_WM_W
        xdd_i_desired = (
            R_MW @ (X_R_ddot_desired - xdd_a)
            - cross3(omega_dot, x_i)
            - cross3(omega, cross3(omega, x_i))
            - 2.0 * cross3(omega, xd_i)
        )
        theta_ddot = J_inv @ (xdd_i_desired - state.J_dot @ theta_dot)

        dynamics = self._dynamics
        tau = (
            mass_matrix @ theta_ddot
            + dynamics.velocity_torque(J, state.J_dot, theta_dot)
            + dynamics.spring_torque(_ZEROS3, theta_dot)
            + tau_static
            - J.T @ f_tip
        )
        if self._base_motion_terms and _any_nonzero(xdd_a, w_WM_W, alpha_WM_W):
            base = BaseMotion(R_WM=R_WM, w_WM_W=w_WM_W, alpha_WM_W=alpha_WM_W, a_WMo_W=xdd_a)
            tau = tau + dynamics.base_motion_torque(x_i, xd_i, J, base)
        return tau, np.concatenate([x_i, X_R])

    def _impedance_torque_floats(
        self,
        signals: dict[str, np.ndarray],
        R_WM: np.ndarray,
        f_tip: np.ndarray,
        gains: np.ndarray,
        position: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """``_impedance_torque`` for float inputs, in Python floats: J_dot appears only as
        J_dot theta_dot (``tip_rates`` of the kinematics), the 3x3 products are written out."""
        macro = signals["macro_state"].tolist()
        x_a, xd_a, xdd_a = macro[0:3], macro[3:6], macro[6:9]
        w_WM_W, alpha_WM_W = macro[18:21], macro[21:24]
        theta_dot = signals["theta_dot"].tolist()
        x_eq, xd_eq, xdd_eq = (signals[n].tolist() for n in ("x_eq", "xd_eq", "xdd_eq"))
        R = R_WM.tolist()
        f = f_tip.tolist()
        g = gains.tolist()
        held = position.tolist()
        J = (held[3:6], held[6:9], held[9:12])
        J_inv = (held[12:15], held[15:18], held[18:21])
        mass_matrix = (held[21:24], held[24:27], held[27:30])
        tau_static = held[30:33]

        x_i, _, J_dot_theta_dot = self._kinematics.tip_rates(signals["theta"].tolist(), theta_dot)
        xd_i = mat_vec3(J, theta_dot)
        p_WR = mat_vec3(R, x_i)
        X_R = [x_a[k] + p_WR[k] for k in range(3)]
        w_x_p = cross3_floats(w_WM_W, p_WR)
        R_xd_i = mat_vec3(R, xd_i)
        F_ext = mat_vec3(R, f)
        relative_ddot = [  # X_R''* - x_a''
            xdd_eq[k]
            + (
                F_ext[k]
                - g[3 + k] * (xd_a[k] + w_x_p[k] + R_xd_i[k] - xd_eq[k])
                - g[6 + k] * (X_R[k] - x_eq[k])
            )
            / g[k]
            - xdd_a[k]
            for k in range(3)
        ]
        omega = mat_t_vec3(R, w_WM_W)
        omega_dot = mat_t_vec3(R, alpha_WM_W)
        a_rel = mat_t_vec3(R, relative_ddot)
        a_rot = cross3_floats(omega_dot, x_i)
        a_cen = cross3_floats(omega, cross3_floats(omega, x_i))
        a_cor = cross3_floats(omega, xd_i)
        theta_ddot = mat_vec3(
            J_inv,
            [
                a_rel[k] - a_rot[k] - a_cen[k] - 2.0 * a_cor[k] - J_dot_theta_dot[k]
                for k in range(3)
            ],
        )
        m_T, d_F = self._tip_mass_floats, self._damping_floats
        inertial = mat_vec3(mass_matrix, theta_ddot)
        J_t_force = mat_t_vec3(J, [m_T[k] * J_dot_theta_dot[k] - f[k] for k in range(3)])
        tau = [inertial[k] + J_t_force[k] + d_F[k] * theta_dot[k] + tau_static[k] for k in range(3)]
        if self._base_motion_terms and any(v != 0.0 for v in (*xdd_a, *w_WM_W, *alpha_WM_W)):
            base = self._dynamics.base_motion_torque_floats(
                x_i, xd_i, J, R, w_WM_W, alpha_WM_W, xdd_a
            )
            tau = [tau[k] + base[k] for k in range(3)]
        return np.array(tau), np.array(x_i + X_R)

    # ----------------------------------------------------------------------------------------
    # Events and outputs.

    def _write_force_group(self, update: ForceUpdate, discrete_state: DiscreteValues) -> None:
        discrete_state.set_value(self._tau_group, update.tau)
        discrete_state.set_value(self._gains_group, update.gains)
        discrete_state.set_value(self._gains_target_group, update.gains_target)
        discrete_state.set_value(self._estimate_group, update.estimate)
        discrete_state.set_value(self._fault_group, update.fault)

    def _on_position_event(self, context: Context, discrete_state: DiscreteValues) -> None:
        discrete_state.set_value(self._position_group, self.position_update(context))

    def _on_force_event(self, context: Context, discrete_state: DiscreteValues) -> None:
        self._write_force_group(self.force_update(context), discrete_state)

    def _on_initialization(self, context: Context, discrete_state: DiscreteValues) -> None:
        position = self.position_update(context)
        discrete_state.set_value(self._position_group, position)
        requested = self._requested_gains(context)
        update = self.force_update(context, position, gains_before=requested)
        self._write_force_group(update, discrete_state)

    def _calc_x_i(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(context.get_discrete_state(self._estimate_group).get_value()[0:3])

    def _calc_X_R(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(context.get_discrete_state(self._estimate_group).get_value()[3:6])


def _rotation_or_none(row_major: np.ndarray) -> np.ndarray | None:
    """R from 9 row-major entries, projected onto SO(3); None if not finite or not a rotation
    within 1e-6. The SVD projection runs only when R^T R is off the identity by 1e-12 or more."""
    R = np.asarray(row_major, dtype=float).reshape(3, 3)
    if not np.isfinite(R).all():
        return None
    error = np.abs(R.T @ R - _EYE3).max()
    if error > _ROTATION_TOLERANCE or _determinant3(R) <= 0.0:
        return None
    if error < _ROTATION_EXACT:
        return R
    U, _, Vt = np.linalg.svd(R)
    return U @ Vt


def _determinant3(R: np.ndarray) -> float:
    """det(R) of a 3x3 matrix by cofactors (np.linalg.det costs ~3 us a call here)."""
    return (
        R[0, 0] * (R[1, 1] * R[2, 2] - R[1, 2] * R[2, 1])
        - R[0, 1] * (R[1, 0] * R[2, 2] - R[1, 2] * R[2, 0])
        + R[0, 2] * (R[1, 0] * R[2, 1] - R[1, 1] * R[2, 0])
    )


def _any_nonzero(*vectors: np.ndarray) -> bool:
    """Whether any entry of the 3-vectors is non-zero (works on counted scalars too)."""
    return any(bool(value != 0.0) for vector in vectors for value in vector)
