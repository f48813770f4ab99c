"""Exact forward kinematics of the micro manipulator (paper §1.1, Figure 3): three spheres.

The tip X (in the micro frame M, m) is where the spheres of radius L_k around the arm ends
P_k(theta_k) = C_k + A_k (sin(theta_k) e_k + cos(theta_k) r_k) meet:

    |X - P_k(theta_k)| = L_k,   k = 0, 1, 2.

Closed-form trilateration. With u = P_1 - P_0, v = P_2 - P_0, n = u x v and w = X - P_0,
subtracting sphere 0 from spheres 1 and 2 gives two linear equations

    u.w = (|u|^2 + L_0^2 - L_1^2) / 2,   v.w = (|v|^2 + L_0^2 - L_2^2) / 2,

solved for the in-plane part w_p = a u + b v (2 x 2 Gram system, determinant |n|^2); then
w = w_p + t n with t = +sqrt((L_0^2 - |w_p|^2) / |n|^2). Of the two mirror solutions the real
mechanism is the one on the +n side of the plane through P_0, P_1, P_2 (n points along
+(1, 1, 1) at the centre, where the links point along +e_k and the tip sits at the origin).

Jacobian J = dX/dtheta by implicit differentiation of the three sphere equations. With the rows
d_k = X - P_k (matrix D, det D = t |n|^2 > 0 on the real branch) and P'_k = dP_k/dtheta_k:

    d_k . (dX - P'_k dtheta_k) = 0   =>   J = D^-1 B,   B = diag(d_k . P'_k).

Its time derivative along theta_dot, with d_k_dot = X_dot - P'_k theta_dot_k and
P''_k = -(P_k - C_k):

    J_dot = D^-1 (B_dot - D_dot J),   B_dot_kk = d_k_dot . P'_k + d_k . P''_k theta_dot_k,

and applied to theta_dot without forming J or J_dot (what the impedance law needs):

    D X_dot = B theta_dot,   D (J_dot theta_dot) = B_dot theta_dot - D_dot X_dot.

The kernels (``exact_tip``, ``exact_tip_rates``, ``exact_jacobian``, ``exact_evaluate``) take
the MICRO_GEOMETRY vector and one configuration, write their results into the arrays passed in
(3x3 matrices row-major, 9 entries; an output must not be an input array) and return False
where the spheres do not meet (or D is singular, or theta is not finite). The functions below
them validate their arguments, accept one configuration (..., 3) or a batch, and loop over
the kernels.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from mm_drake.dynamics.linalg3 import inverse3, mat_vec3
from mm_drake.jit import kernel
from mm_drake.kinematics.micro_geometry import (
    MicroGeometry,
    arm_ends,
    check_geometry,
    joint_states,
    joint_vectors,
    one_configuration,
)
from mm_drake.layouts import MICRO_GEOMETRY_L


@kernel
def _row_dot(a, k, b, m):
    """Row k of the 3x3 row-major a dotted with row m of b."""
    return a[3 * k] * b[3 * m] + a[3 * k + 1] * b[3 * m + 1] + a[3 * k + 2] * b[3 * m + 2]


@kernel
def trilaterate(geometry, P, tip):
    """The tip on the three spheres |tip - P_k| = L_k (module docstring), P the arm ends as rows
    of a 3x3 row-major array [m]; returns False if the spheres do not meet."""
    L0 = geometry[MICRO_GEOMETRY_L]
    L1 = geometry[MICRO_GEOMETRY_L + 1]
    L2 = geometry[MICRO_GEOMETRY_L + 2]
    u0, u1, u2 = P[3] - P[0], P[4] - P[1], P[5] - P[2]
    v0, v1, v2 = P[6] - P[0], P[7] - P[1], P[8] - P[2]
    uu = u0 * u0 + u1 * u1 + u2 * u2
    vv = v0 * v0 + v1 * v1 + v2 * v2
    uv = u0 * v0 + u1 * v1 + u2 * v2
    d1 = 0.5 * (uu + (L0 * L0 - L1 * L1))
    d2 = 0.5 * (vv + (L0 * L0 - L2 * L2))
    gram = uu * vv - uv * uv
    if not gram > 0.0:
        return False
    inverse_gram = 1.0 / gram
    a = (vv * d1 - uv * d2) * inverse_gram
    b = (uu * d2 - uv * d1) * inverse_gram
    w0, w1, w2 = a * u0 + b * v0, a * u1 + b * v1, a * u2 + b * v2
    t_squared = (L0 * L0 - (w0 * w0 + w1 * w1 + w2 * w2)) * inverse_gram
    if not t_squared >= 0.0:
        return False
    t = np.sqrt(t_squared)
    tip[0] = P[0] + w0 + t * (u1 * v2 - u2 * v1)
    tip[1] = P[1] + w1 + t * (u2 * v0 - u0 * v2)
    tip[2] = P[2] + w2 + t * (u0 * v1 - u1 * v0)
    return True


@kernel
def exact_tip(geometry, theta, tip):
    """Exact tip X(theta) in M [m] (3); returns False if the spheres do not meet."""
    P = np.empty(9, theta.dtype)
    dP = np.empty(9, theta.dtype)
    ddP = np.empty(9, theta.dtype)
    arm_ends(geometry, theta, P, dP, ddP)
    return trilaterate(geometry, P, tip)


@kernel
def _sphere_rows(geometry, theta, tip, P, dP, ddP, D, D_inverse, b):
    """The tip, the arm ends P, P', P'', the rows d_k = X - P_k (D), D^-1 and
    b_k = d_k . P'_k (all 3x3 row-major); returns False if the spheres do not meet or D is
    singular."""
    arm_ends(geometry, theta, P, dP, ddP)
    if not trilaterate(geometry, P, tip):
        return False
    for k in range(3):
        for i in range(3):
            D[3 * k + i] = tip[i] - P[3 * k + i]
        b[k] = _row_dot(D, k, dP, k)
    return inverse3(D, 0.0, D_inverse)


@kernel
def exact_jacobian(geometry, theta, tip, J):
    """Exact tip (3) [m] and J = D^-1 diag(b) (9, row-major) [m/rad]; returns False if the
    spheres do not meet or D is singular."""
    P, dP, ddP = np.empty(9, theta.dtype), np.empty(9, theta.dtype), np.empty(9, theta.dtype)
    D, D_inverse, b = np.empty(9, theta.dtype), np.empty(9, theta.dtype), np.empty(3, theta.dtype)
    if not _sphere_rows(geometry, theta, tip, P, dP, ddP, D, D_inverse, b):
        return False
    for k in range(3):
        for m in range(3):
            J[3 * k + m] = D_inverse[3 * k + m] * b[m]
    return True


@kernel
def exact_tip_rates(geometry, theta, theta_dot, tip, tip_dot, jdot_theta_dot):
    """Exact tip X [m], X_dot = J theta_dot [m/s] and J_dot theta_dot [m/s^2] (3 each) without
    forming J or J_dot (module docstring); returns False if the spheres do not meet or D is
    singular."""
    P, dP, ddP = np.empty(9, theta.dtype), np.empty(9, theta.dtype), np.empty(9, theta.dtype)
    D, D_inverse, b = np.empty(9, theta.dtype), np.empty(9, theta.dtype), np.empty(3, theta.dtype)
    if not _sphere_rows(geometry, theta, tip, P, dP, ddP, D, D_inverse, b):
        return False
    rhs = np.empty(3, theta.dtype)
    for k in range(3):
        rhs[k] = b[k] * theta_dot[k]
    mat_vec3(D_inverse, rhs, tip_dot)
    D_dot = D  # d_k_dot = X_dot - P'_k theta_dot_k, written over d_k once d_k . P''_k is used
    for k in range(3):
        d_ddP = _row_dot(D, k, ddP, k)
        for i in range(3):
            D_dot[3 * k + i] = tip_dot[i] - dP[3 * k + i] * theta_dot[k]
        b_dot = _row_dot(D_dot, k, dP, k) + d_ddP * theta_dot[k]
        rhs[k] = b_dot * theta_dot[k] - (
            D_dot[3 * k] * tip_dot[0]
            + D_dot[3 * k + 1] * tip_dot[1]
            + D_dot[3 * k + 2] * tip_dot[2]
        )
    mat_vec3(D_inverse, rhs, jdot_theta_dot)
    return True


@kernel
def exact_evaluate(geometry, theta, theta_dot, tip, tip_dot, J, J_dot):
    """Exact tip [m], tip_dot = J theta_dot [m/s] (3 each), J [m/rad] and
    J_dot = D^-1 (B_dot - D_dot J) [m/(rad*s)] (9 each, row-major); returns False if the
    spheres do not meet or D is singular."""
    P, dP, ddP = np.empty(9, theta.dtype), np.empty(9, theta.dtype), np.empty(9, theta.dtype)
    D, D_inverse, b = np.empty(9, theta.dtype), np.empty(9, theta.dtype), np.empty(3, theta.dtype)
    if not _sphere_rows(geometry, theta, tip, P, dP, ddP, D, D_inverse, b):
        return False
    for k in range(3):
        for m in range(3):
            J[3 * k + m] = D_inverse[3 * k + m] * b[m]
    mat_vec3(J, theta_dot, tip_dot)
    rhs = np.empty(9, theta.dtype)
    D_dot = D  # d_k_dot = X_dot - P'_k theta_dot_k, written over d_k once d_k . P''_k is used
    for k in range(3):
        d_ddP = _row_dot(D, k, ddP, k)
        for i in range(3):
            D_dot[3 * k + i] = tip_dot[i] - dP[3 * k + i] * theta_dot[k]
        b_dot = _row_dot(D_dot, k, dP, k) + d_ddP * theta_dot[k]
        for m in range(3):
            D_dot_J = (
                D_dot[3 * k] * J[m] + D_dot[3 * k + 1] * J[3 + m] + D_dot[3 * k + 2] * J[6 + m]
            )
            rhs[3 * k + m] = b_dot - D_dot_J if m == k else -D_dot_J
    for k in range(3):
        for m in range(3):
            J_dot[3 * k + m] = (
                D_inverse[3 * k] * rhs[m]
                + D_inverse[3 * k + 1] * rhs[3 + m]
                + D_inverse[3 * k + 2] * rhs[6 + m]
            )
    return True


_UNREACHABLE = "theta = {}: the three link spheres do not meet (joint angles unreachable)"


def forward_kinematics(geometry: MicroGeometry, theta: np.ndarray) -> np.ndarray:
    """Exact tip position X(theta) in M, shape (..., 3), m (:func:`exact_tip`).

    Raises:
      ValueError: if theta is not finite of shape (..., 3), or the spheres do not meet.
    """
    theta = joint_vectors(theta, "theta")
    rows = theta.reshape(-1, 3)
    tip = np.empty(rows.shape)
    vector = geometry.vector
    for i in range(len(rows)):
        if not exact_tip(vector, rows[i], tip[i]):
            raise ValueError(_UNREACHABLE.format(rows[i].tolist()))
    return tip.reshape(theta.shape)


def jacobian(geometry: MicroGeometry, theta: np.ndarray) -> np.ndarray:
    """Exact J = dX/dtheta, shape (..., 3, 3), m/rad (:func:`exact_jacobian`).

    Raises:
      ValueError: if theta is not finite of shape (..., 3), or the spheres do not meet.
    """
    theta = joint_vectors(theta, "theta")
    rows = theta.reshape(-1, 3)
    tip, J = np.empty(rows.shape), np.empty((len(rows), 9))
    vector = geometry.vector
    for i in range(len(rows)):
        if not exact_jacobian(vector, rows[i], tip[i], J[i]):
            raise ValueError(_UNREACHABLE.format(rows[i].tolist()))
    return J.reshape(theta.shape + (3,))


@dataclasses.dataclass(frozen=True)
class MicroKinematicState:
    """Tip kinematics at one (or a batch of) joint state(s), all in M.

    tip (..., 3) m; tip_dot (..., 3) m/s; J (..., 3, 3) m/rad; J_dot (..., 3, 3) m/(rad*s).
    """

    tip: np.ndarray
    tip_dot: np.ndarray
    J: np.ndarray
    J_dot: np.ndarray


def evaluate(
    geometry: MicroGeometry, theta: np.ndarray, theta_dot: np.ndarray | None = None
) -> MicroKinematicState:
    """Exact tip, tip velocity, Jacobian and its time derivative at (theta, theta_dot)
    (:func:`exact_evaluate`); theta_dot defaults to zero (then tip_dot and J_dot are zero).

    Raises:
      ValueError: if theta or theta_dot is not finite of shape (..., 3), or the spheres do not
        meet.
    """
    theta, theta_dot = joint_states(theta, theta_dot)
    rows, rates = theta.reshape(-1, 3), theta_dot.reshape(-1, 3)
    tip, tip_dot = np.empty(rows.shape), np.empty(rows.shape)
    J, J_dot = np.empty((len(rows), 9)), np.empty((len(rows), 9))
    vector = geometry.vector
    for i in range(len(rows)):
        if not exact_evaluate(vector, rows[i], rates[i], tip[i], tip_dot[i], J[i], J_dot[i]):
            raise ValueError(_UNREACHABLE.format(rows[i].tolist()))
    matrix = theta.shape + (3,)
    return MicroKinematicState(
        tip=tip.reshape(theta.shape),
        tip_dot=tip_dot.reshape(theta.shape),
        J=J.reshape(matrix),
        J_dot=J_dot.reshape(matrix),
    )


@dataclasses.dataclass(frozen=True)
class ExactMicroKinematics:
    """The exact kinematics as an object, interchangeable with ApproxMicroKinematics."""

    geometry: MicroGeometry

    def __post_init__(self) -> None:
        check_geometry(self.geometry)

    def tip(self, theta: np.ndarray) -> np.ndarray:
        """X(theta), m."""
        return forward_kinematics(self.geometry, theta)

    def jacobian(self, theta: np.ndarray) -> np.ndarray:
        """dX/dtheta, m/rad."""
        return jacobian(self.geometry, theta)

    def evaluate(
        self, theta: np.ndarray, theta_dot: np.ndarray | None = None
    ) -> MicroKinematicState:
        """Tip, tip velocity, J and J_dot."""
        return evaluate(self.geometry, theta, theta_dot)

    def tip_rates(
        self, theta: np.ndarray, theta_dot: np.ndarray
    ) -> tuple[list[float], list[float], list[float]]:
        """(X, J theta_dot, J_dot theta_dot) of one configuration as three lists of 3
        floats (:func:`exact_tip_rates`).

        Raises:
          ValueError: if theta or theta_dot is not 3 finite values, or the spheres do not meet.
        """
        theta, theta_dot = one_configuration(theta, theta_dot)
        out = np.empty((3, 3))
        if not exact_tip_rates(self.geometry.vector, theta, theta_dot, out[0], out[1], out[2]):
            raise ValueError(_UNREACHABLE.format(theta.tolist()))
        tip, tip_dot, jdot_theta_dot = out.tolist()
        return tip, tip_dot, jdot_theta_dot
