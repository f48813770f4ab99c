"""Closed-form dynamics of the micro manipulator on a moving base (paper §1.2).

Mass model (the same as the Drake plant's micro, ``mm_drake.plant.add_micro``):
  * stacked prismatic stages in M (``mm_drake.models.micro``): the x stage (mass m_x) with
    its centre of mass at S_x X = (x, 0, 0), the y stage (m_y) at S_y X = (x, y, 0), the tip
    carriage (m_z) and the spindle (m_s, spinning about z_M) both at X = (x, y, z); every stage
    translates at the orientation of M, so only its mass enters (the spindle's spin does not
    couple to theta);
  * three arms turning about the axes a_k through the fixed pivots C_k, centre of mass at the
    pivot, isotropic rotational inertia I_k about it (so the base rotation couples only through
    I_k (theta_ddot_k + a_k . omega_dot));
  * flex-bearing springs and dampers, tau_spring = -K_F theta - D_F theta_dot;
  * massless links (the three distance constraints |X - P_k| = L_k).

Base motion: M's origin o accelerates at a_o (in W); R = R_WM; omega, omega_dot the angular
velocity and acceleration of M in W, expressed in M (omega = R^T w_WM_W). With X, X_dot = J
theta_dot from the micro kinematics and p_i = S_i X the centre of mass of stage i in M,
Lagrange's equation (virtual work with dp_i/dtheta = S_i J) gives

    tau + J^T F_tip = M(theta) theta_ddot + J^T M_T J_dot theta_dot              (velocity)
                      + K_F theta + D_F theta_dot                                 (flex bearings)
                      - J^T M_T R^T g_W                                           (gravity)
                      + J^T M_T R^T a_o + I A omega_dot                           (base accel.)
                      + sum_i m_i J^T S_i [2 omega x S_i X_dot + omega_dot x p_i
                                           + omega x (omega x p_i)]               (base rotation)

    M(theta) = J^T M_T J + I,     M_T = sum_i m_i S_i = diag(m_x + m_y + m_z + m_s,
                                                           m_y + m_z + m_s, m_z + m_s),

with I = diag(I_k) and A the matrix of rows a_k. F_tip is the force the environment applies ON
the tip, in M [N]; tau the motor torques [N*m]. The task-space (tip) mass matrix in M is

    Lambda(theta) = J^-T M(theta) J^-1 = M_T + J^-T I J^-1.

Relation to the paper's lumped form: the paper's M_T "with different mass along each axis" is
the diagonal M_T above, produced by the stage stacking; its "added mass M_z felt by the z-axis
motor" under gravity is the same stacking seen in J^T M_T R^T g. This model goes beyond the
paper's equation in keeping each stage's own rotation terms (2 omega x S_i X_dot,
omega_dot x S_i X and omega x (omega x S_i X) with the stage's own selection S_i), the arms'
coupling to the base rotation (I A omega_dot) and the bearing damping D_F.

Each equation is one kernel (``mm_drake.jit``) on the flat MICRO_MODEL vector of
``mm_drake.layouts``, so that the impedance groups can evaluate them at different rates (paper
Figure 11: the Jacobian-dependent mass matrix and static torque at the position rate, the
velocity, base-motion and force terms at the force rate); :class:`MicroDynamics` is the model's
object form, its methods thin wrappers on the same kernels.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from mm_drake.dynamics.linalg3 import cross3, mat_t_vec3, mat_vec3
from mm_drake.dynamics.rotation import rotation_check
from mm_drake.jit import kernel
from mm_drake.kinematics.micro_exact import MicroKinematicState
from mm_drake.kinematics.micro_geometry import MicroGeometry
from mm_drake.layouts import (
    MACRO_STATE,
    MICRO_MODEL,
    MICRO_MODEL_ARM_AXES,
    MICRO_MODEL_ARM_INERTIA,
    MICRO_MODEL_DAMPING,
    MICRO_MODEL_GRAVITY_W,
    MICRO_MODEL_STAGE_MASSES,
    MICRO_MODEL_STIFFNESS,
    MICRO_MODEL_TIP_MASS,
    PLANNER_TARGETS,
    POSITION_GROUP,
)
from mm_drake.params import RobotParams, validate

STANDARD_GRAVITY_W = np.array([0.0, 0.0, -9.81])
STAGE_SELECTIONS = np.array([[1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [1.0, 1.0, 1.0], [1.0, 1.0, 1.0]])
"""Rows S_i: the axes of M along which stage i (x stage, y stage, tip carriage, spindle) moves
with the tip."""
_BASE_VECTORS = ("w_WM_W", "alpha_WM_W", "a_WMo_W")
BASE_ROTATION_TOLERANCE = 1e-9
"""max |R^T R - I| accepted for a BaseMotion's R_WM (a caller's exact rotation; the controllers'
run-time check, ``rotation.ROTATION_TOLERANCE``, lets a drifted estimate through)."""


# ---------------------------------------------------------------------------------------------
# The kernels (model = the MICRO_MODEL vector; J, R row-major; vectors in M unless named _W).


@kernel
def mass_matrix(model, J, out) -> None:
    """out = M(theta) = J^T M_T J + I [kg*m^2], row-major."""
    weighted = np.empty_like(out)  # M_T J
    for k in range(3):
        for m in range(3):
            weighted[3 * k + m] = model[MICRO_MODEL_TIP_MASS + k] * J[3 * k + m]
    for n in range(3):
        for m in range(3):
            out[3 * n + m] = (
                J[n] * weighted[m] + J[3 + n] * weighted[3 + m] + J[6 + n] * weighted[6 + m]
            )
        out[4 * n] = out[4 * n] + model[MICRO_MODEL_ARM_INERTIA + n]


@kernel
def gravity_torque(model, J, R, out) -> None:
    """out = -J^T M_T R^T g_W [N*m], the torque the motors supply against gravity."""
    load = np.empty_like(out)
    mat_t_vec3(R, model[MICRO_MODEL_GRAVITY_W : MICRO_MODEL_GRAVITY_W + 3], load)
    for k in range(3):
        load[k] = model[MICRO_MODEL_TIP_MASS + k] * load[k]
    mat_t_vec3(J, load, out)
    for k in range(3):
        out[k] = -out[k]


@kernel
def static_torque(model, theta, J, R, out) -> None:
    """out = K_F theta - J^T M_T R^T g_W [N*m]: the flex springs' and gravity's torque, the
    position-only part of the dynamics (and the safe torque of the impedance law)."""
    gravity_torque(model, J, R, out)
    for k in range(3):
        out[k] = model[MICRO_MODEL_STIFFNESS + k] * theta[k] + out[k]


@kernel
def joint_torque(model, mass, J, theta_dot, theta_ddot, jdot_theta_dot, static, f_tip, out):
    """out = M theta_ddot + J^T (M_T J_dot theta_dot - F_tip) + D_F theta_dot + static [N*m]:
    the dynamics of a base at rest given M(theta) (``mass``) and the static torque."""
    inertial = np.empty_like(out)
    mat_vec3(mass, theta_ddot, inertial)
    lever = np.empty_like(out)
    for k in range(3):
        lever[k] = model[MICRO_MODEL_TIP_MASS + k] * jdot_theta_dot[k] - f_tip[k]
    mat_t_vec3(J, lever, out)
    for k in range(3):
        out[k] = inertial[k] + out[k] + model[MICRO_MODEL_DAMPING + k] * theta_dot[k] + static[k]


@kernel
def base_motion_torque(model, tip, tip_dot, J, R, w_WM_W, alpha_WM_W, a_WMo_W, out) -> None:
    """out = J^T sum_i m_i S_i A_i + I A omega_dot [N*m], the torque due to the base's motion
    (zero for a base at rest), with per stage i the acceleration in M

        A_i = R^T a_o + 2 omega x (S_i X_dot) + omega_dot x (S_i X) + omega x (omega x S_i X)

    (omega = R^T w_WM_W, omega_dot = R^T alpha_WM_W; see the module docstring)."""
    omega = np.empty_like(out)
    omega_dot = np.empty_like(out)
    a_o = np.empty_like(out)
    mat_t_vec3(R, w_WM_W, omega)
    mat_t_vec3(R, alpha_WM_W, omega_dot)
    mat_t_vec3(R, a_WMo_W, a_o)
    p = np.empty_like(out)
    v = np.empty_like(out)
    coriolis = np.empty_like(out)
    tangential = np.empty_like(out)
    whirl = np.empty_like(out)
    centripetal = np.empty_like(out)
    force = np.empty_like(out)
    for k in range(3):
        force[k] = 0.0
    for i in range(4):
        mass = model[MICRO_MODEL_STAGE_MASSES + i]
        for k in range(3):
            p[k] = STAGE_SELECTIONS[i, k] * tip[k]
            v[k] = STAGE_SELECTIONS[i, k] * tip_dot[k]
        cross3(omega, v, coriolis)
        cross3(omega_dot, p, tangential)
        cross3(omega, p, whirl)
        cross3(omega, whirl, centripetal)
        for k in range(3):
            if STAGE_SELECTIONS[i, k] != 0.0:
                force[k] = force[k] + mass * (
                    a_o[k] + 2.0 * coriolis[k] + tangential[k] + centripetal[k]
                )
    mat_t_vec3(J, force, out)
    for k in range(3):
        axis = MICRO_MODEL_ARM_AXES + 3 * k
        out[k] = out[k] + model[MICRO_MODEL_ARM_INERTIA + k] * (
            model[axis] * omega_dot[0]
            + model[axis + 1] * omega_dot[1]
            + model[axis + 2] * omega_dot[2]
        )


@kernel
def inverse_dynamics(
    model,
    theta,
    theta_dot,
    theta_ddot,
    tip,
    tip_dot,
    J,
    jdot_theta_dot,
    R,
    w_WM_W,
    alpha_WM_W,
    a_WMo_W,
    f_tip,
    out,
) -> None:
    """out = tau [N*m] of the module docstring's equation of motion, from the kinematic state
    (tip, tip_dot = J theta_dot, J, J_dot theta_dot), the base motion and the tip force."""
    mass = np.empty_like(J)
    mass_matrix(model, J, mass)
    static = np.empty_like(out)
    static_torque(model, theta, J, R, static)
    joint_torque(model, mass, J, theta_dot, theta_ddot, jdot_theta_dot, static, f_tip, out)
    base = np.empty_like(out)
    base_motion_torque(model, tip, tip_dot, J, R, w_WM_W, alpha_WM_W, a_WMo_W, base)
    for k in range(3):
        out[k] = out[k] + base[k]


# ---------------------------------------------------------------------------------------------
# The model as an object.


def _vector3(value: np.ndarray, name: str) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if array.shape != (3,):
        raise ValueError(f"{name}: expected 3 values, got shape {array.shape}")
    if not np.isfinite(array).all():
        raise ValueError(f"{name} = {array.tolist()}: must be finite")
    return array


@dataclasses.dataclass(frozen=True)
class BaseMotion:
    """Motion of the micro frame M in the world W at one instant.

    R_WM: (3, 3) rotation of M in W; w_WM_W: angular velocity [rad/s] and alpha_WM_W: angular
    acceleration [rad/s^2] of M in W, expressed in W; a_WMo_W: acceleration of M's origin in W
    [m/s^2] (the macro's tip acceleration X_A'' of §1.2). The default is a base at rest with
    M aligned with W.

    Raises:
      ValueError: naming the field, for a non-finite value, a wrong shape or an R_WM that is
        not a rotation (``rotation_check`` with max |R^T R - I| <= BASE_ROTATION_TOLERANCE).
    """

    R_WM: np.ndarray = dataclasses.field(default_factory=lambda: np.eye(3))
    w_WM_W: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))
    alpha_WM_W: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))
    a_WMo_W: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        R = np.asarray(self.R_WM, dtype=float)
        if R.shape != (3, 3) or not np.isfinite(R).all():
            raise ValueError(f"R_WM: expected a finite (3, 3) rotation, got {R!r}")
        vectors = [_vector3(getattr(self, name), name) for name in _BASE_VECTORS]
        if not rotation_check(R.ravel(), BASE_ROTATION_TOLERANCE, np.empty(9)):
            raise ValueError(f"R_WM = {R.tolist()}: must be a rotation matrix")
        object.__setattr__(self, "R_WM", R)
        for name, value in zip(_BASE_VECTORS, vectors, strict=True):
            object.__setattr__(self, name, value)

    @property
    def omega_M(self) -> np.ndarray:
        """Angular velocity of M in W, expressed in M, rad/s."""
        return self.R_WM.T @ self.w_WM_W

    @property
    def omega_dot_M(self) -> np.ndarray:
        """Angular acceleration of M in W, expressed in M, rad/s^2."""
        return self.R_WM.T @ self.alpha_WM_W


@dataclasses.dataclass(frozen=True)
class MicroDynamics:
    """The micro's closed-form equations of motion (see the module docstring).

    stage_masses (4,) kg: x stage, y stage, tip carriage, spindle; arm_inertia (3,) kg*m^2;
    arm_axes (3, 3) rows a_k; stiffness (3,) N*m/rad; damping (3,) N*m*s/rad; gravity_W (3,)
    m/s^2. The methods wrap the module's kernels (``vector`` is their MICRO_MODEL argument).
    """

    stage_masses: np.ndarray
    arm_inertia: np.ndarray
    arm_axes: np.ndarray
    stiffness: np.ndarray
    damping: np.ndarray
    gravity_W: np.ndarray = dataclasses.field(default_factory=lambda: STANDARD_GRAVITY_W.copy())

    @classmethod
    def from_params(
        cls, robot: RobotParams, gravity_W: np.ndarray = STANDARD_GRAVITY_W
    ) -> MicroDynamics:
        """The model of ``robot.micro`` and ``robot.tool`` (validated first)."""
        validate(robot)
        micro, tool = robot.micro, robot.tool
        return cls(
            stage_masses=np.array([*micro.stage_mass, tool.spindle_mass], dtype=float),
            arm_inertia=np.asarray(micro.arm_inertia, dtype=float),
            arm_axes=MicroGeometry.from_params(micro).axis,
            stiffness=np.asarray(micro.flex_bearing_stiffness, dtype=float),
            damping=np.asarray(micro.flex_bearing_damping, dtype=float),
            gravity_W=_vector3(gravity_W, "gravity_W"),
        )

    @functools.cached_property
    def tip_mass_diagonal(self) -> np.ndarray:
        """The diagonal of M_T = sum_i m_i S_i, kg."""
        return self.stage_masses @ STAGE_SELECTIONS

    @property
    def tip_mass(self) -> np.ndarray:
        """M_T, the diagonal translational mass matrix of the tip in M, kg."""
        return np.diag(self.tip_mass_diagonal)

    @functools.cached_property
    def vector(self) -> np.ndarray:
        """The model as the kernels' MICRO_MODEL vector (read-only)."""
        vector = MICRO_MODEL.pack(
            tip_mass=self.tip_mass_diagonal,
            stage_masses=self.stage_masses,
            arm_inertia=self.arm_inertia,
            arm_axes=self.arm_axes,
            stiffness=self.stiffness,
            damping=self.damping,
            gravity_W=self.gravity_W,
        )
        vector.flags.writeable = False
        return vector

    def mass_matrix(self, J: np.ndarray) -> np.ndarray:
        """M(theta) = J^T M_T J + I, kg*m^2 (kernel ``mass_matrix``)."""
        out = np.empty(9)
        mass_matrix(self.vector, _flat(J), out)
        return out.reshape(3, 3)

    def task_space_mass_matrix(self, J: np.ndarray) -> np.ndarray:
        """Lambda(theta) = J^-T M(theta) J^-1 = M_T + J^-T I J^-1, the tip mass matrix in M, kg."""
        J_inv = np.linalg.inv(J)
        return J_inv.T @ self.mass_matrix(J) @ J_inv

    def gravity_torque(self, J: np.ndarray, R_WM: np.ndarray) -> np.ndarray:
        """-J^T M_T R^T g_W, the torque the motors must supply against gravity, N*m."""
        out = np.empty(3)
        gravity_torque(self.vector, _flat(J), _flat(R_WM), out)
        return out

    def static_torque(self, theta: np.ndarray, J: np.ndarray, R_WM: np.ndarray) -> np.ndarray:
        """K_F theta - J^T M_T R^T g_W, the torque against the flex springs and gravity, N*m."""
        out = np.empty(3)
        static_torque(self.vector, _vector3(theta, "theta"), _flat(J), _flat(R_WM), out)
        return out

    def base_motion_torque(
        self, tip: np.ndarray, tip_dot: np.ndarray, J: np.ndarray, base: BaseMotion
    ) -> np.ndarray:
        """Torque due to the base's acceleration and rotation (zero for a base at rest), N*m
        (kernel ``base_motion_torque``)."""
        out = np.empty(3)
        base_motion_torque(
            self.vector,
            _vector3(tip, "tip"),
            _vector3(tip_dot, "tip_dot"),
            _flat(J),
            _flat(base.R_WM),
            base.w_WM_W,
            base.alpha_WM_W,
            base.a_WMo_W,
            out,
        )
        return out

    def inverse_dynamics(
        self,
        theta: np.ndarray,
        theta_dot: np.ndarray,
        theta_ddot: np.ndarray,
        kinematics: MicroKinematicState,
        f_tip: np.ndarray | None = None,
        base: BaseMotion | None = None,
    ) -> np.ndarray:
        """tau = M theta_ddot + bias - J^T F_tip, N*m (kernel ``inverse_dynamics``).

        ``kinematics`` is the (exact or approximate) kinematic state at (theta, theta_dot);
        ``f_tip`` the force ON the tip in M (default zero); ``base`` the base motion (default
        at rest).
        """
        theta, theta_dot = _vector3(theta, "theta"), _vector3(theta_dot, "theta_dot")
        theta_ddot = _vector3(theta_ddot, "theta_ddot")
        f_tip = np.zeros(3) if f_tip is None else _vector3(f_tip, "f_tip")
        base = BaseMotion() if base is None else base
        out = np.empty(3)
        inverse_dynamics(
            self.vector,
            theta,
            theta_dot,
            theta_ddot,
            np.asarray(kinematics.tip, dtype=float),
            np.asarray(kinematics.tip_dot, dtype=float),
            _flat(kinematics.J),
            np.asarray(kinematics.J_dot @ theta_dot, dtype=float),
            _flat(base.R_WM),
            base.w_WM_W,
            base.alpha_WM_W,
            base.a_WMo_W,
            f_tip,
            out,
        )
        return out

    def forward_dynamics(
        self,
        theta: np.ndarray,
        theta_dot: np.ndarray,
        tau: np.ndarray,
        kinematics: MicroKinematicState,
        f_tip: np.ndarray | None = None,
        base: BaseMotion | None = None,
    ) -> np.ndarray:
        """theta_ddot = M^-1 (tau + J^T F_tip - bias), rad/s^2, with the bias (every term but
        M theta_ddot and the tip force) from ``inverse_dynamics`` at theta_ddot = 0."""
        tau = _vector3(tau, "tau")
        f_tip = np.zeros(3) if f_tip is None else _vector3(f_tip, "f_tip")
        bias = self.inverse_dynamics(theta, theta_dot, np.zeros(3), kinematics, None, base)
        J = np.asarray(kinematics.J, dtype=float)
        return np.linalg.solve(self.mass_matrix(J), tau + J.T @ f_tip - bias)


def _flat(matrix: np.ndarray) -> np.ndarray:
    """A 3x3 matrix as the kernels' 9 row-major float64 entries."""
    array = np.ascontiguousarray(matrix, dtype=float)
    if array.size != 9:
        raise ValueError(f"expected a 3x3 matrix, got shape {array.shape}")
    return array.reshape(9)


def impedance_torque(
    dynamics: MicroDynamics,
    theta: np.ndarray,
    theta_dot: np.ndarray,
    kinematics: MicroKinematicState,
    x_eq: np.ndarray,
    x_eq_dot: np.ndarray,
    x_eq_ddot: np.ndarray,
    f_tip: np.ndarray,
    mass: np.ndarray,
    damping: np.ndarray,
    stiffness: np.ndarray,
    base: BaseMotion | None = None,
) -> np.ndarray:
    """The impedance force group's law (``mm_drake.dynamics.impedance_law.impedance_law``) for
    one kinematic state, N*m.

    The micro frame M is at W's origin at this instant, at rest (x_a = x_a' = 0), turned by
    ``base.R_WM`` and accelerating and rotating as ``base`` says (default: at rest, M = W).
    Target of the tool tip X_R = R x_i in W, with diagonal (per world axis) M_s = ``mass`` [kg],
    C_s = ``damping`` [N*s/m], K_s = ``stiffness`` [N/m] and X_0 = ``x_eq`` (W, m):

        F_ext = M_s (X_R'' - X_0'') + C_s (X_R' - X_0') + K_s (X_R - X_0),   F_ext = R F_tip.

    Everything kinematic (x_i, J, J_dot theta_dot) comes from ``kinematics`` (exact or the
    paper's approximation), the position group's terms from J by its own kernel
    (``position_terms``). F_tip is the force ON the tip in M [N]; base-motion terms included.

    Raises:
      ValueError: for gains that are not finite and > 0, non-finite vectors or a singular J.
    """
    from mm_drake.dynamics.impedance_law import impedance_law, position_terms

    gains = {}
    for name, value in (("mass", mass), ("damping", damping), ("stiffness", stiffness)):
        gains[name] = _vector3(value, name)
        if np.any(gains[name] <= 0.0):
            raise ValueError(f"{name} = {gains[name].tolist()}: must be > 0")
    base = BaseMotion() if base is None else base
    theta, theta_dot = _vector3(theta, "theta"), _vector3(theta_dot, "theta_dot")
    R = _flat(base.R_WM)
    position = np.empty(POSITION_GROUP.size)
    if not position_terms(dynamics.vector, theta, _flat(kinematics.J), R, position):
        raise ValueError(f"theta = {theta.tolist()}: the Jacobian is singular")
    targets = PLANNER_TARGETS.pack(
        x_eq=_vector3(x_eq, "x_eq"),
        xd_eq=_vector3(x_eq_dot, "x_eq_dot"),
        xdd_eq=_vector3(x_eq_ddot, "x_eq_ddot"),
    )
    macro_state = MACRO_STATE.pack(
        xdd_a=base.a_WMo_W, R_WM=base.R_WM, omega_WM=base.w_WM_W, omegadot_WM=base.alpha_WM_W
    )
    tau, X_R = np.empty(3), np.empty(3)
    impedance_law(
        dynamics.vector,
        True,
        targets,
        np.concatenate([gains["mass"], gains["damping"], gains["stiffness"]]),
        macro_state,
        R,
        _vector3(f_tip, "f_tip"),
        np.asarray(kinematics.tip, dtype=float),
        np.asarray(kinematics.J_dot @ theta_dot, dtype=float),
        theta_dot,
        position,
        tau,
        X_R,
    )
    return tau
