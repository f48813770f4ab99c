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

Each piece is a separate method so a controller can update them at different rates (paper
Figure 11): the Jacobian-dependent mass matrices and gravity/spring torques at the position
rate, the velocity and base-motion terms and the force term at the faster rates.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from mm_drake.kinematics.micro_exact import MicroKinematicState
from mm_drake.kinematics.micro_geometry import MicroGeometry
from mm_drake.params import RobotParams, validate
from mm_drake.vec import cross3_floats, mat_t_vec3

STANDARD_GRAVITY_W = np.array([0.0, 0.0, -9.81])
_SELECTIONS = np.array([[1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [1.0, 1.0, 1.0], [1.0, 1.0, 1.0]])
_EYE3 = np.eye(3)
_BASE_VECTORS = ("w_WM_W", "alpha_WM_W", "a_WMo_W")


def _vector3(value: np.ndarray, name: str) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if array.shape != (3,):
        raise ValueError(f"{name}: expected 3 values, got shape {array.shape}")
    if not np.isfinite(array).all():
        raise ValueError(f"{name} = {array.tolist()}: must be finite")
    return array


def _determinant3(R: np.ndarray) -> float:
    """det(R) of a 3x3 matrix by cofactors (np.linalg.det costs ~3 us a call here)."""
    return float(
        R[0, 0] * (R[1, 1] * R[2, 2] - R[1, 2] * R[2, 1])
        - R[0, 1] * (R[1, 0] * R[2, 2] - R[1, 2] * R[2, 0])
        + R[0, 2] * (R[1, 0] * R[2, 1] - R[1, 1] * R[2, 0])
    )


_SELECTION_ROWS = tuple(tuple(row) for row in _SELECTIONS.tolist())


def _skew_transpose(w: np.ndarray) -> np.ndarray:
    """[w]x^T, so that P @ [w]x^T has the rows w x p_i for the rows p_i of P."""
    return np.array([[0.0, w[2], -w[1]], [-w[2], 0.0, w[0]], [w[1], -w[0], 0.0]])


@dataclasses.dataclass(frozen=True)
class BaseMotion:
    """Motion of the micro frame M in the world W at one instant.

    R_WM: (3, 3) rotation of M in W; w_WM_W: angular velocity [rad/s] and alpha_WM_W: angular
    acceleration [rad/s^2] of M in W, expressed in W; a_WMo_W: acceleration of M's origin in W
    [m/s^2] (the macro's tip acceleration X_A'' of §1.2). The default is a base at rest with
    M aligned with W.
    """

    R_WM: np.ndarray = dataclasses.field(default_factory=lambda: np.eye(3))
    w_WM_W: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))
    alpha_WM_W: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))
    a_WMo_W: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        R = np.asarray(self.R_WM, dtype=float)
        vectors = [np.asarray(getattr(self, name), dtype=float) for name in _BASE_VECTORS]
        shapes_ok = R.shape == (3, 3) and all(v.shape == (3,) for v in vectors)
        if not (shapes_ok and np.isfinite(np.concatenate([R.reshape(-1), *vectors])).all()):
            if R.shape != (3, 3) or not np.isfinite(R).all():
                raise ValueError(f"R_WM: expected a finite (3, 3) rotation, got {R!r}")
            for name in _BASE_VECTORS:
                _vector3(getattr(self, name), name)
        if np.abs(R.T @ R - _EYE3).max() > 1e-9 or _determinant3(R) < 0.0:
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
    arm_axes (3, 3) rows a_k;
    stiffness (3,) N*m/rad; damping (3,) N*m*s/rad; gravity_W (3,) m/s^2.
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
        """The diagonal of M_T, kg (computed once: the per-tick terms multiply by it)."""
        return self.stage_masses @ _SELECTIONS

    @property
    def tip_mass(self) -> np.ndarray:
        """M_T, the diagonal translational mass matrix of the tip in M, kg."""
        return np.diag(self.tip_mass_diagonal)

    def mass_matrix(self, J: np.ndarray) -> np.ndarray:
        """M(theta) = J^T M_T J + I, kg*m^2."""
        return J.T @ self.tip_mass @ J + np.diag(self.arm_inertia)

    def task_space_mass_matrix(self, J: np.ndarray) -> np.ndarray:
        """Lambda(theta) = M_T + J^-T I J^-1, the tip mass matrix in M, kg."""
        J_inv = np.linalg.inv(J)
        return self.tip_mass + J_inv.T @ np.diag(self.arm_inertia) @ J_inv

    def velocity_torque(
        self, J: np.ndarray, J_dot: np.ndarray, theta_dot: np.ndarray
    ) -> np.ndarray:
        """J^T M_T J_dot theta_dot, N*m."""
        return J.T @ (self.tip_mass_diagonal * (J_dot @ theta_dot))

    def spring_torque(self, theta: np.ndarray, theta_dot: np.ndarray) -> np.ndarray:
        """K_F theta + D_F theta_dot, the torque the motors must supply against the flex
        bearings, N*m."""
        return self.stiffness * theta + self.damping * theta_dot

    def gravity_torque(self, J: np.ndarray, R_WM: np.ndarray) -> np.ndarray:
        """-J^T M_T R^T g_W, the torque the motors must supply against gravity, N*m."""
        return -J.T @ (self.tip_mass_diagonal * (R_WM.T @ self.gravity_W))

    def base_motion_torque(
        self, tip: np.ndarray, tip_dot: np.ndarray, J: np.ndarray, base: BaseMotion
    ) -> np.ndarray:
        """Torque due to the base's acceleration and rotation (zero for a base at rest), N*m.

        All four stages at once: with P and V the (4, 3) arrays of rows S_i X and S_i X_dot,
        the rows of A = a_o + 2 V [omega]x^T + P [omega_dot]x^T + P [omega]x^T [omega]x^T are
        the stages' accelerations in M, and the force is sum_i m_i S_i A_i.
        """
        omega, omega_dot = base.omega_M, base.omega_dot_M
        a_o = base.R_WM.T @ base.a_WMo_W
        W_t = _skew_transpose(omega)
        positions = _SELECTIONS * tip
        accelerations = (
            a_o
            + 2.0 * ((_SELECTIONS * tip_dot) @ W_t)
            + positions @ _skew_transpose(omega_dot)
            + (positions @ W_t) @ W_t
        )
        force = self.stage_masses @ (_SELECTIONS * accelerations)
        return J.T @ force + self.arm_inertia * (self.arm_axes @ omega_dot)

    def base_motion_torque_floats(
        self, tip, tip_dot, J_rows, R_rows, w_WM_W, alpha_WM_W, a_WMo_W
    ) -> list[float]:
        """``base_motion_torque`` in Python floats for one instant: tip, tip_dot (3 floats, M),
        J and R_WM as 3 rows of 3 floats, and the base motion's three 3-vectors in W (no
        validation: for per-tick callers that check finiteness themselves), N*m.

        Per stage i: A_i = a_o + 2 omega x (S_i X_dot) + omega_dot x (S_i X)
        + omega x (omega x S_i X), force = sum_i m_i S_i A_i (the docstring's form)."""
        constants = self._float_constants
        masses, axes, inertia = constants
        omega = mat_t_vec3(R_rows, w_WM_W)
        omega_dot = mat_t_vec3(R_rows, alpha_WM_W)
        a_o = mat_t_vec3(R_rows, a_WMo_W)
        force = [0.0, 0.0, 0.0]
        for mass, selection in zip(masses, _SELECTION_ROWS, strict=True):
            p = [selection[k] * tip[k] for k in range(3)]
            v = [selection[k] * tip_dot[k] for k in range(3)]
            coriolis = cross3_floats(omega, v)
            tangential = cross3_floats(omega_dot, p)
            centripetal = cross3_floats(omega, cross3_floats(omega, p))
            for k in range(3):
                if selection[k]:
                    force[k] += mass * (a_o[k] + 2.0 * coriolis[k] + tangential[k] + centripetal[k])
        J_t_force = mat_t_vec3(J_rows, force)
        return [
            J_t_force[k]
            + inertia[k]
            * (axes[k][0] * omega_dot[0] + axes[k][1] * omega_dot[1] + axes[k][2] * omega_dot[2])
            for k in range(3)
        ]

    @functools.cached_property
    def _float_constants(self) -> tuple:
        """(stage masses, arm axes as rows, arm inertia) as Python floats."""
        return (
            self.stage_masses.tolist(),
            self.arm_axes.tolist(),
            self.arm_inertia.tolist(),
        )

    def bias_torque(
        self,
        theta: np.ndarray,
        theta_dot: np.ndarray,
        kinematics: MicroKinematicState,
        base: BaseMotion,
    ) -> np.ndarray:
        """All terms but M theta_ddot and the tip force: velocity, springs, gravity, base, N*m."""
        J = kinematics.J
        return (
            self.velocity_torque(J, kinematics.J_dot, theta_dot)
            + self.spring_torque(theta, theta_dot)
            + self.gravity_torque(J, base.R_WM)
            + self.base_motion_torque(kinematics.tip, kinematics.tip_dot, J, base)
        )

    def inverse_dynamics(
        self,
        theta: np.ndarray,
        theta_dot: np.ndarray,
        theta_ddot: np.ndarray,
        kinematics: MicroKinematicState,
        f_tip: np.ndarray | None = None,
        base: BaseMotion | None = None,
    ) -> np.ndarray:
        """tau = M theta_ddot + bias - J^T F_tip, N*m.

        ``kinematics`` is the (exact or approximate) kinematic state at (theta, theta_dot);
        ``f_tip`` the force ON the tip in M (default zero); ``base`` the base motion (default
        at rest).
        """
        theta, theta_dot = _vector3(theta, "theta"), _vector3(theta_dot, "theta_dot")
        theta_ddot = _vector3(theta_ddot, "theta_ddot")
        f_tip = np.zeros(3) if f_tip is None else _vector3(f_tip, "f_tip")
        base = BaseMotion() if base is None else base
        J = kinematics.J
        return (
            self.mass_matrix(J) @ theta_ddot
            + self.bias_torque(theta, theta_dot, kinematics, base)
            - J.T @ f_tip
        )

    def forward_dynamics(
        self,
        theta: np.ndarray,
        theta_dot: np.ndarray,
        tau: np.ndarray,
        kinematics: MicroKinematicState,
        f_tip: np.ndarray | None = None,
        base: BaseMotion | None = None,
    ) -> np.ndarray:
        """theta_ddot = M^-1 (tau + J^T F_tip - bias), rad/s^2."""
        theta, theta_dot = _vector3(theta, "theta"), _vector3(theta_dot, "theta_dot")
        tau = _vector3(tau, "tau")
        f_tip = np.zeros(3) if f_tip is None else _vector3(f_tip, "f_tip")
        base = BaseMotion() if base is None else base
        J = kinematics.J
        rhs = tau + J.T @ f_tip - self.bias_torque(theta, theta_dot, kinematics, base)
        return np.linalg.solve(self.mass_matrix(J), rhs)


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
    """The impedance control law of §3.0 in the micro frame M, N*m.

    Target: F_tip = M_s (X'' - X_eq'') + C_s (X' - X_eq') + K_s (X - X_eq) with diagonal
    M_s [kg], C_s [N*s/m], K_s [N/m] (given as 3-vectors). The desired tip acceleration
    X''_d = X_eq'' + M_s^-1 (F_tip - C_s (X' - X_eq') - K_s (X - X_eq)) is turned into torque
    with the micro's equations of motion:

        tau = J^T Lambda (X''_d - J_dot theta_dot) + bias(theta, theta_dot, base) - J^T F_tip.

    Everything kinematic (X, X' = J theta_dot, J, J_dot) comes from ``kinematics``, so the
    same law runs with the exact or with the paper's approximate kinematics.
    """
    mass = _vector3(mass, "mass")
    damping = _vector3(damping, "damping")
    stiffness = _vector3(stiffness, "stiffness")
    for name, value in (("mass", mass), ("damping", damping), ("stiffness", stiffness)):
        if np.any(value <= 0.0):
            raise ValueError(f"{name} = {value.tolist()}: must be > 0")
    f_tip = _vector3(f_tip, "f_tip")
    base = BaseMotion() if base is None else base
    X, X_dot, J = kinematics.tip, kinematics.tip_dot, kinematics.J
    x_ddot_desired = (
        _vector3(x_eq_ddot, "x_eq_ddot")
        + (
            f_tip
            - damping * (X_dot - _vector3(x_eq_dot, "x_eq_dot"))
            - stiffness * (X - _vector3(x_eq, "x_eq"))
        )
        / mass
    )
    Lambda = dynamics.task_space_mass_matrix(J)
    return (
        J.T @ (Lambda @ (x_ddot_desired - kinematics.J_dot @ theta_dot))
        + dynamics.bias_torque(theta, theta_dot, kinematics, base)
        - J.T @ f_tip
    )
