"""Exact inverse kinematics of the micro manipulator and its workspace (paper §1.1).

Inverse kinematics, one branch at a time. With w_k = X - C_k, the sphere equation
|X - P_k(theta_k)| = L_k becomes a single-angle equation

    a_k cos(theta_k) + b_k sin(theta_k) = c_k,
    a_k = w_k . r_k,   b_k = w_k . e_k,   c_k = (|w_k|^2 + A_k^2 - L_k^2) / (2 A_k),

whose root near theta_k = 0 (the mechanism's branch) is

    theta_k = atan2(b_k, a_k) - acos(c_k / sqrt(a_k^2 + b_k^2))
            = atan2(b_k, a_k) - atan2(sqrt(a_k^2 + b_k^2 - c_k^2), c_k),

real where c_k^2 <= a_k^2 + b_k^2 (the branch reaches the tip).

Workspace. A tip X is inside when it lies in the cube |X_i| <= workspace_half_width and every
link k stays within max_link_angle of its centre direction e_k:

    phi_k(X) = acos(d_k . e_k / L_k) <= max_link_angle,   d_k = X - P_k(theta_k(X)).

``distance_to_boundary`` is the signed Euclidean distance to the boundary of that set (positive
inside). For each link cone it finds the closest point of the surface phi_k = max_link_angle by
the closest-point iteration on the linearised constraint
Y <- X - (g(Y) + grad g(Y) . (X - Y)) grad g(Y) / |grad g(Y)|^2, with
g = cos(max_link_angle) - d_k . e_k / L_k and
grad (d_k . e_k) = e_k - (P'_k . e_k) d_k / (d_k . P'_k), started from eight points around each
link's axis;
for the cube faces the distance is exact by construction. Inside, the distance to the boundary of
an intersection is the smallest of the distances to each set's boundary, so the result is exact;
outside it is the largest single violation, a lower bound of the true distance.

The laws are kernels on the MICRO_GEOMETRY vector and one tip (``micro_ik``, ``link_angles``,
``workspace_contains``, ``workspace_distance``); :class:`MicroWorkspace` validates its
arguments, accepts one tip (3,) or a batch (..., 3) and loops over them.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from mm_drake.jit import kernel
from mm_drake.kinematics.micro_exact import exact_tip
from mm_drake.kinematics.micro_geometry import MicroGeometry, arm_end, check_geometry, joint_vectors
from mm_drake.layouts import (
    MICRO_GEOMETRY_A,
    MICRO_GEOMETRY_E,
    MICRO_GEOMETRY_L,
    MICRO_GEOMETRY_PIVOT,
    MICRO_GEOMETRY_R,
)
from mm_drake.params import MicroParams

CLOSEST_POINT_ITERATIONS = 6
"""Passes of the closest-point iteration (module docstring). Assumption: with
CLOSEST_POINT_STARTS starts, the distance agrees with a brute-force search to 0.2 mm
(tests/kinematics/test_micro_ik.py)."""
CLOSEST_POINT_STARTS = 8
"""Starting points around each link's axis (module docstring); assumption, as
CLOSEST_POINT_ITERATIONS."""


@kernel
def branch_angle(geometry, k, tip):
    """(reachable, theta_k): the angle [rad] of branch k that puts its link end at the tip
    (module docstring); reachable is False (and theta_k NaN) if the branch cannot reach it."""
    A = geometry[MICRO_GEOMETRY_A + k]
    L = geometry[MICRO_GEOMETRY_L + k]
    a = b = ww = 0.0
    for i in range(3):
        w = tip[i] - geometry[MICRO_GEOMETRY_PIVOT + 3 * k + i]
        a += w * geometry[MICRO_GEOMETRY_R + 3 * k + i]
        b += w * geometry[MICRO_GEOMETRY_E + 3 * k + i]
        ww += w * w
    c = (ww + (A * A - L * L)) * (0.5 / A)
    slack = a * a + b * b - c * c
    if not slack >= 0.0:
        return False, np.nan
    return True, np.arctan2(b, a) - np.arctan2(np.sqrt(slack), c)


@kernel
def micro_ik(geometry, tip, theta):
    """Exact inverse kinematics: the joint angles theta (3) [rad] of the tip (3) [m] in M, on
    the mechanism's branch; returns False if a branch cannot reach the tip (its theta_k is
    then NaN)."""
    reachable = True
    for k in range(3):
        ok, angle = branch_angle(geometry, k, tip)
        theta[k] = angle
        reachable = reachable and ok
    return reachable


@kernel
def link_cosine(geometry, k, tip, gradient):
    """(ok, d_k . e_k / L_k) with d_k = tip - P_k(theta_k(tip)), the cosine of link k's angle
    from e_k, and its gradient with respect to the tip (3) [1/m] (module docstring); ok is False
    if branch k cannot reach the tip."""
    reachable, theta_k = branch_angle(geometry, k, tip)
    if not reachable:
        return False, 0.0
    P, dP, ddP = np.empty(9, tip.dtype), np.empty(9, tip.dtype), np.empty(9, tip.dtype)
    arm_end(geometry, k, theta_k, P, dP, ddP)
    L = geometry[MICRO_GEOMETRY_L + k]
    d = np.empty(3, tip.dtype)
    along = 0.0
    d_e = 0.0
    d_dP = 0.0
    for i in range(3):
        e = geometry[MICRO_GEOMETRY_E + 3 * k + i]
        d[i] = tip[i] - P[3 * k + i]
        d_e += d[i] * e
        along += dP[3 * k + i] * e
        d_dP += d[i] * dP[3 * k + i]
    if d_dP == 0.0:
        return False, 0.0
    ratio = along / d_dP
    for i in range(3):
        gradient[i] = (geometry[MICRO_GEOMETRY_E + 3 * k + i] - ratio * d[i]) / L
    return True, d_e / L


@kernel
def link_angles(geometry, tip, angles):
    """phi_k, the angle [rad] of each link from its centre direction e_k, at the tip (3) [m];
    returns False if a branch cannot reach the tip."""
    gradient = np.empty(3, tip.dtype)
    for k in range(3):
        ok, cosine = link_cosine(geometry, k, tip, gradient)
        if not ok:
            return False
        angles[k] = np.arccos(min(1.0, max(-1.0, cosine)))
    return True


@kernel
def workspace_contains(geometry, half_width, max_link_angle, tip):
    """Whether the tip (3) [m] is in the workspace: every branch reaches it, |tip_i| <=
    half_width [m] and every link is within max_link_angle [rad] of e_k (boundary included)."""
    limit = np.cos(max_link_angle)
    gradient = np.empty(3, tip.dtype)
    for k in range(3):
        if abs(tip[k]) > half_width:
            return False
        ok, cosine = link_cosine(geometry, k, tip, gradient)
        if not (ok and cosine >= limit):
            return False
    return True


@kernel
def _cone_distance(geometry, k, max_link_angle, tip):
    """(ok, distance [m]) of the tip to the surface phi_k = max_link_angle, signed (> 0 inside
    the cone), by the closest-point iteration of the module docstring from
    CLOSEST_POINT_STARTS points around link k's axis; ok is False if branch k cannot reach the
    tip or no start converges within reach."""
    reachable, theta_k = branch_angle(geometry, k, tip)
    if not reachable:
        return False, 0.0
    limit = np.cos(max_link_angle)
    gradient = np.empty(3, tip.dtype)
    P, dP, ddP = np.empty(9, tip.dtype), np.empty(9, tip.dtype), np.empty(9, tip.dtype)
    arm_end(geometry, k, theta_k, P, dP, ddP)
    e, r = np.empty(3, tip.dtype), np.empty(3, tip.dtype)
    for i in range(3):
        e[i] = geometry[MICRO_GEOMETRY_E + 3 * k + i]
        r[i] = geometry[MICRO_GEOMETRY_R + 3 * k + i]
    normal = np.array(
        [e[1] * r[2] - e[2] * r[1], e[2] * r[0] - e[0] * r[2], e[0] * r[1] - e[1] * r[0]]
    )
    along = 0.0
    for i in range(3):
        along += (tip[i] - P[3 * k + i]) * e[i]
    radius = geometry[MICRO_GEOMETRY_L + k] * np.sin(max_link_angle)
    closest = np.empty(3, tip.dtype)
    best = -1.0
    for start in range(CLOSEST_POINT_STARTS):
        angle = start * (2.0 * np.pi / CLOSEST_POINT_STARTS)
        for i in range(3):
            transverse = (tip[i] - P[3 * k + i]) - along * e[i]
            direction = np.cos(angle) * r[i] + np.sin(angle) * normal[i]
            closest[i] = tip[i] - transverse + radius * direction
        converged = True
        for _ in range(CLOSEST_POINT_ITERATIONS):
            ok, cosine = link_cosine(geometry, k, closest, gradient)
            if not ok:
                converged = False
                break
            step = limit - cosine
            norm_squared = 0.0
            for i in range(3):
                step -= gradient[i] * (tip[i] - closest[i])
                norm_squared += gradient[i] * gradient[i]
            scale = step / norm_squared
            for i in range(3):
                closest[i] = tip[i] + scale * gradient[i]
        if converged:
            distance = np.sqrt(
                (tip[0] - closest[0]) ** 2 + (tip[1] - closest[1]) ** 2 + (tip[2] - closest[2]) ** 2
            )
            if best < 0.0 or distance < best:
                best = distance
    if best < 0.0:
        return False, 0.0
    sign = 1.0 if along / geometry[MICRO_GEOMETRY_L + k] >= limit else -1.0
    return True, sign * best


@kernel
def workspace_distance(geometry, half_width, max_link_angle, tip):
    """(ok, distance [m]): the signed distance of the tip (3) to the workspace boundary,
    > 0 inside (module docstring); ok is False if a branch cannot reach the tip."""
    distance = half_width - abs(tip[0])
    for i in range(1, 3):
        distance = min(distance, half_width - abs(tip[i]))
    for k in range(3):
        ok, cone = _cone_distance(geometry, k, max_link_angle, tip)
        if not ok:
            return False, 0.0
        distance = min(distance, cone)
    return True, distance


def inverse_kinematics_unchecked(geometry: MicroGeometry, tip: np.ndarray) -> np.ndarray:
    """theta(tip), shape (..., 3), rad, without the workspace check (:func:`micro_ik`).

    Raises:
      ValueError: if the tip is not finite of shape (..., 3), or some branch cannot reach it.
    """
    tip = joint_vectors(tip, "tip")
    rows = tip.reshape(-1, 3)
    theta = np.empty(rows.shape)
    vector = geometry.vector
    for i in range(len(rows)):
        if not micro_ik(vector, rows[i], theta[i]):
            raise _out_of_reach(rows[i], theta[i])
    return theta.reshape(tip.shape)


def _out_of_reach(tip: np.ndarray, theta: np.ndarray) -> ValueError:
    branches = np.flatnonzero(np.isnan(theta)).tolist()
    return ValueError(f"tip {tip.tolist()} m: out of reach of branch(es) {branches}")


@dataclasses.dataclass(frozen=True)
class MicroWorkspace:
    """The micro's workspace in M: the cube of half width ``half_width`` [m] intersected with
    the set where every link is within ``max_link_angle`` [rad] of its centre direction."""

    geometry: MicroGeometry
    half_width: float
    max_link_angle: float

    def __post_init__(self) -> None:
        check_geometry(self.geometry)
        for name in ("half_width", "max_link_angle"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float | np.floating):
                raise TypeError(f"{name}: must be a number, got {value!r}")
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} = {value!r}: must be finite and > 0")

    @classmethod
    def from_params(cls, micro: MicroParams) -> MicroWorkspace:
        return cls(
            geometry=MicroGeometry.from_params(micro),
            half_width=float(micro.workspace_half_width),
            max_link_angle=math.radians(micro.max_link_angle_deg),
        )

    def link_angles(self, tip: np.ndarray) -> np.ndarray:
        """phi_k(X), the angle of each link from e_k, shape (..., 3), rad (:func:`link_angles`).

        Raises:
          ValueError: if the tip is not finite of shape (..., 3), or some branch cannot reach it.
        """
        tip = joint_vectors(tip, "tip")
        rows = tip.reshape(-1, 3)
        angles = np.empty(rows.shape)
        vector = self.geometry.vector
        for i in range(len(rows)):
            if not link_angles(vector, rows[i], angles[i]):
                raise self._out_of_reach(rows[i])
        return angles.reshape(tip.shape)

    def distance_to_boundary(self, tip: np.ndarray) -> np.ndarray | float:
        """Signed distance of the tip to the workspace boundary, m: > 0 inside, < 0 outside
        (outside: the largest single violation, a lower bound of the true distance), shape
        (...) (:func:`workspace_distance`).

        Raises:
          ValueError: if the tip is not finite of shape (..., 3), or some branch cannot reach it.
        """
        tip = joint_vectors(tip, "tip")
        rows = tip.reshape(-1, 3)
        distance = np.empty(len(rows))
        vector = self.geometry.vector
        for i in range(len(rows)):
            ok, distance[i] = workspace_distance(
                vector, self.half_width, self.max_link_angle, rows[i]
            )
            if not ok:
                raise self._out_of_reach(rows[i])
        return distance.reshape(tip.shape[:-1])[()]

    def in_workspace(self, tip: np.ndarray) -> np.ndarray | bool:
        """True where the tip is inside the workspace (boundary included), shape (...)
        (:func:`workspace_contains`).

        Raises:
          ValueError: if the tip is not finite of shape (..., 3).
        """
        tip = joint_vectors(tip, "tip")
        rows = tip.reshape(-1, 3)
        inside = np.empty(len(rows), dtype=bool)
        vector = self.geometry.vector
        for i in range(len(rows)):
            inside[i] = workspace_contains(vector, self.half_width, self.max_link_angle, rows[i])
        return inside.reshape(tip.shape[:-1])[()]

    def in_joint_workspace(self, theta: np.ndarray) -> np.ndarray | bool:
        """True where the joint angles put the tip inside the workspace, shape (...)
        (:func:`mm_drake.kinematics.micro_exact.exact_tip`, then :func:`workspace_contains`).

        Raises:
          ValueError: if theta is not finite of shape (..., 3).
        """
        theta = joint_vectors(theta, "theta")
        rows = theta.reshape(-1, 3)
        inside = np.empty(len(rows), dtype=bool)
        vector, tip = self.geometry.vector, np.empty(3)
        for i in range(len(rows)):
            inside[i] = exact_tip(vector, rows[i], tip) and workspace_contains(
                vector, self.half_width, self.max_link_angle, tip
            )
        return inside.reshape(theta.shape[:-1])[()]

    def inverse_kinematics(self, tip: np.ndarray) -> np.ndarray:
        """theta(tip), shape (..., 3), rad, for tips inside the workspace.

        Raises:
          ValueError: if a tip is not finite of shape (..., 3), or outside the workspace,
            saying by how much.
        """
        theta = inverse_kinematics_unchecked(self.geometry, tip)
        distance = np.atleast_1d(self.distance_to_boundary(tip))
        if np.any(distance < 0.0):
            worst = int(np.argmin(distance))
            raise ValueError(
                f"tip {np.atleast_2d(tip)[worst].tolist()} m is outside the micro workspace "
                f"by at least {-distance[worst] * 1e3:.3f} mm (cube half width "
                f"{self.half_width} m, links within {math.degrees(self.max_link_angle):.1f} deg)"
            )
        return theta

    def _out_of_reach(self, tip: np.ndarray) -> ValueError:
        theta = np.empty(3)
        micro_ik(self.geometry.vector, tip, theta)
        return _out_of_reach(tip, theta)
