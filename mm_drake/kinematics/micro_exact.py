"""Exact forward kinematics of the micro manipulator (paper §1.1, Figure 3): three spheres.

The tip X (in the micro frame M, m) is where the spheres of radius L_k around the arm ends
P_k(theta_k) = C_k + A_k (sin(theta_k) e_k + cos(theta_k) r_k) meet:

    |X - P_k(theta_k)| = L_k,   k = 0, 1, 2.

Closed-form trilateration. With u = P_1 - P_0, v = P_2 - P_0, n = u x v and w = X - P_0,
subtracting sphere 0 from spheres 1 and 2 gives two linear equations

    u.w = (|u|^2 + L_0^2 - L_1^2) / 2,   v.w = (|v|^2 + L_0^2 - L_2^2) / 2,

solved for the in-plane part w_p = a u + b v (2 x 2 Gram system); then w = w_p + t n with
t = +sqrt((L_0^2 - |w_p|^2) / |n|^2). Of the two mirror solutions the real mechanism is the one
on the +n side of the plane through P_0, P_1, P_2 (n points along +(1, 1, 1) at the centre,
where the links point along +e_k and the tip sits at the origin).

Jacobian J = dX/dtheta by implicit differentiation of the three sphere equations. With the rows
d_k = X - P_k (matrix D) and P'_k = dP_k/dtheta_k:

    d_k . (dX - P'_k dtheta_k) = 0   =>   J = D^-1 B,   B = diag(d_k . P'_k).

Its time derivative along theta_dot, with d_k_dot = X_dot - P'_k theta_dot_k and
P''_k = -(P_k - C_k):

    J_dot = D^-1 (B_dot - D_dot J),   B_dot_kk = d_k_dot . P'_k + d_k . P''_k theta_dot_k.

Every function broadcasts over leading dimensions: theta of shape (..., 3) gives tips of shape
(..., 3) and Jacobians of shape (..., 3, 3), float64.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from mm_drake.kinematics.micro_geometry import MicroGeometry


def _as_joint_array(theta: np.ndarray, name: str = "theta") -> np.ndarray:
    array = np.asarray(theta, dtype=float)
    if array.ndim == 0 or array.shape[-1] != 3:
        raise ValueError(f"{name}: expected shape (..., 3), got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} = {array!r}: must be finite")
    return array


def arm_ends(geometry: MicroGeometry, theta: np.ndarray) -> np.ndarray:
    """P_k(theta_k) as rows, shape (..., 3, 3), m (batched MicroGeometry.arm_ends)."""
    s, c = np.sin(theta)[..., None], np.cos(theta)[..., None]
    return geometry.pivot + geometry.A[:, None] * (s * geometry.e + c * geometry.r)


def arm_end_derivatives(geometry: MicroGeometry, theta: np.ndarray) -> np.ndarray:
    """dP_k/dtheta_k as rows, shape (..., 3, 3), m/rad."""
    s, c = np.sin(theta)[..., None], np.cos(theta)[..., None]
    return geometry.A[:, None] * (c * geometry.e - s * geometry.r)


def _trilaterate(P: np.ndarray, L: np.ndarray) -> np.ndarray:
    u = P[..., 1, :] - P[..., 0, :]
    v = P[..., 2, :] - P[..., 0, :]
    uu = (u * u).sum(axis=-1, keepdims=True)
    vv = (v * v).sum(axis=-1, keepdims=True)
    uv = (u * v).sum(axis=-1, keepdims=True)
    d1 = 0.5 * (uu + L[0] ** 2 - L[1] ** 2)
    d2 = 0.5 * (vv + L[0] ** 2 - L[2] ** 2)
    gram = uu * vv - uv**2
    a = (vv * d1 - uv * d2) / gram
    b = (uu * d2 - uv * d1) / gram
    w_p = a * u + b * v
    n = np.cross(u, v)
    t_squared = (L[0] ** 2 - (w_p * w_p).sum(axis=-1, keepdims=True)) / gram
    if np.any(t_squared < 0.0):
        raise ValueError("theta: the three link spheres do not meet (joint angles unreachable)")
    return P[..., 0, :] + w_p + np.sqrt(t_squared) * n


def forward_kinematics(geometry: MicroGeometry, theta: np.ndarray) -> np.ndarray:
    """Exact tip position X(theta) in M, shape (..., 3), m.

    Raises:
      ValueError: if theta is not finite of shape (..., 3), or the spheres do not meet.
    """
    theta = _as_joint_array(theta)
    return _trilaterate(arm_ends(geometry, theta), geometry.L)


def jacobian(geometry: MicroGeometry, theta: np.ndarray) -> np.ndarray:
    """Exact J = dX/dtheta, shape (..., 3, 3), m/rad."""
    return evaluate(geometry, theta).J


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
    """Exact tip, tip velocity, Jacobian and its time derivative at (theta, theta_dot).

    theta_dot defaults to zero (then tip_dot and J_dot are zero).
    """
    theta = _as_joint_array(theta)
    theta_dot = (
        np.zeros_like(theta) if theta_dot is None else _as_joint_array(theta_dot, "theta_dot")
    )
    theta, theta_dot = np.broadcast_arrays(theta, theta_dot)
    P = arm_ends(geometry, theta)
    dP = arm_end_derivatives(geometry, theta)
    X = _trilaterate(P, geometry.L)
    D = X[..., None, :] - P
    b = np.einsum("...ki,...ki->...k", D, dP)
    D_inv = np.linalg.inv(D)
    J = D_inv * b[..., None, :]
    X_dot = np.einsum("...ij,...j->...i", J, theta_dot)
    D_dot = X_dot[..., None, :] - dP * theta_dot[..., None]
    ddP = -(P - geometry.pivot)
    b_dot = (
        np.einsum("...ki,...ki->...k", D_dot, dP)
        + np.einsum("...ki,...ki->...k", D, ddP) * theta_dot
    )
    rhs = b_dot[..., None] * np.eye(3) - D_dot @ J
    J_dot = D_inv @ rhs
    return MicroKinematicState(tip=X, tip_dot=X_dot, J=J, J_dot=J_dot)


def _solve3(D: list, b: list) -> list[float]:
    """x with D x = b for D as 3 rows of floats, by Cramer's rule (cofactors)."""
    (a, b_, c), (d, e, f), (g, h, i) = D
    co_a, co_b, co_c = e * i - f * h, f * g - d * i, d * h - e * g
    inverse_det = 1.0 / (a * co_a + b_ * co_b + c * co_c)
    y0, y1, y2 = b
    return [
        (co_a * y0 + (c * h - b_ * i) * y1 + (b_ * f - c * e) * y2) * inverse_det,
        (co_b * y0 + (a * i - c * g) * y1 + (c * d - a * f) * y2) * inverse_det,
        (co_c * y0 + (b_ * g - a * h) * y1 + (a * e - b_ * d) * y2) * inverse_det,
    ]


def _dot(u, v) -> float:
    return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]


def tip_rates(
    geometry: MicroGeometry, theta: list[float], theta_dot: list[float]
) -> tuple[list[float], list[float], list[float]]:
    """(X, X_dot = J theta_dot, J_dot theta_dot) of one configuration in Python floats, from the
    module docstring's equations applied to theta_dot without forming J:

        D X_dot = b * theta_dot,   D (J_dot theta_dot) = b_dot * theta_dot - D_dot X_dot.

    No validation (the caller checks finiteness); raises ValueError if the spheres do not
    meet. Agrees with ``evaluate`` to rounding."""
    pivot, e, r, A, L = _float_geometry(geometry)
    P, dP, ddP = [], [], []
    for k in range(3):
        s, c = math.sin(theta[k]), math.cos(theta[k])
        arm = [A[k] * (s * e[k][m] + c * r[k][m]) for m in range(3)]
        P.append([pivot[k][m] + arm[m] for m in range(3)])
        dP.append([A[k] * (c * e[k][m] - s * r[k][m]) for m in range(3)])
        ddP.append([-value for value in arm])
    u = [P[1][m] - P[0][m] for m in range(3)]
    v = [P[2][m] - P[0][m] for m in range(3)]
    uu, vv, uv = _dot(u, u), _dot(v, v), _dot(u, v)
    d1 = 0.5 * (uu + L[0] ** 2 - L[1] ** 2)
    d2 = 0.5 * (vv + L[0] ** 2 - L[2] ** 2)
    gram = uu * vv - uv**2
    a = (vv * d1 - uv * d2) / gram
    b = (uu * d2 - uv * d1) / gram
    w_p = [a * u[m] + b * v[m] for m in range(3)]
    n = [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]]
    t_squared = (L[0] ** 2 - _dot(w_p, w_p)) / gram
    if t_squared < 0.0:
        raise ValueError("theta: the three link spheres do not meet (joint angles unreachable)")
    t = math.sqrt(t_squared)
    X = [P[0][m] + w_p[m] + t * n[m] for m in range(3)]
    D = [[X[m] - P[k][m] for m in range(3)] for k in range(3)]
    X_dot = _solve3(D, [_dot(D[k], dP[k]) * theta_dot[k] for k in range(3)])
    D_dot = [[X_dot[m] - dP[k][m] * theta_dot[k] for m in range(3)] for k in range(3)]
    rhs = [
        (_dot(D_dot[k], dP[k]) + _dot(D[k], ddP[k]) * theta_dot[k]) * theta_dot[k]
        - _dot(D_dot[k], X_dot)
        for k in range(3)
    ]
    return X, X_dot, _solve3(D, rhs)


_FLOAT_GEOMETRY: dict[int, tuple] = {}


def _float_geometry(geometry: MicroGeometry) -> tuple:
    """(pivot, e, r as rows, A, L) of ``geometry`` as tuples of floats, remembered per geometry
    object (MicroGeometry is frozen)."""
    held = _FLOAT_GEOMETRY.get(id(geometry))
    if held is not None and held[0] is geometry:
        return held[1]
    rows = (geometry.pivot, geometry.e, geometry.r)
    constants = (
        *(tuple(map(tuple, value.tolist())) for value in rows),
        tuple(geometry.A.tolist()),
        tuple(geometry.L.tolist()),
    )
    _FLOAT_GEOMETRY[id(geometry)] = (geometry, constants)
    return constants


@dataclasses.dataclass(frozen=True)
class ExactMicroKinematics:
    """The exact kinematics as an object, interchangeable with ApproxMicroKinematics."""

    geometry: MicroGeometry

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
        self, theta: list[float], theta_dot: list[float]
    ) -> tuple[list[float], list[float], list[float]]:
        """(X, J theta_dot, J_dot theta_dot) of one finite configuration given as 3 floats each
        (module function ``tip_rates``)."""
        return tip_rates(self.geometry, theta, theta_dot)
