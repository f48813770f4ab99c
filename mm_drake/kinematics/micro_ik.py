"""Exact inverse kinematics of the micro manipulator and its workspace (paper §1.1).

Inverse kinematics, one branch at a time. With w_k = X - C_k, the sphere equation
|X - P_k(theta_k)| = L_k becomes a single-angle equation

    a_k cos(theta_k) + b_k sin(theta_k) = c_k,
    a_k = w_k . r_k,   b_k = w_k . e_k,   c_k = (|w_k|^2 + A_k^2 - L_k^2) / (2 A_k),

whose root near theta_k = 0 (the mechanism's branch) is

    theta_k = atan2(b_k, a_k) - acos(c_k / sqrt(a_k^2 + b_k^2)).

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
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from mm_drake.kinematics.micro_exact import (
    arm_end_derivatives,
    arm_ends,
    forward_kinematics,
)
from mm_drake.kinematics.micro_geometry import MicroGeometry
from mm_drake.params import MicroParams

_CLOSEST_POINT_ITERATIONS = 6
_CLOSEST_POINT_STARTS = 8


def _as_tip_array(tip: np.ndarray) -> np.ndarray:
    array = np.asarray(tip, dtype=float)
    if array.ndim == 0 or array.shape[-1] != 3:
        raise ValueError(f"tip: expected shape (..., 3), got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"tip = {array!r}: must be finite")
    return array


def _ik_unchecked(geometry: MicroGeometry, tip: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """theta(tip) and the reach ratio |c_k| / rho_k (> 1 where a branch cannot reach)."""
    w = tip[..., None, :] - geometry.pivot
    a = np.einsum("...ki,ki->...k", w, geometry.r)
    b = np.einsum("...ki,ki->...k", w, geometry.e)
    c = (np.einsum("...ki,...ki->...k", w, w) + geometry.A**2 - geometry.L**2) / (2 * geometry.A)
    rho = np.hypot(a, b)
    ratio = np.abs(c) / rho
    theta = np.arctan2(b, a) - np.arccos(np.clip(c / rho, -1.0, 1.0))
    return theta, ratio


def inverse_kinematics_unchecked(geometry: MicroGeometry, tip: np.ndarray) -> np.ndarray:
    """theta(tip), shape (..., 3), rad, without the workspace check.

    Raises:
      ValueError: if some branch cannot reach the tip at all.
    """
    tip = _as_tip_array(tip)
    theta, ratio = _ik_unchecked(geometry, tip)
    if np.any(ratio > 1.0):
        raise ValueError(
            f"tip {tip.tolist()} m: out of reach of branch(es) "
            f"{sorted(set(np.argwhere(ratio > 1.0)[:, -1].tolist()))}"
        )
    return theta


def _link_cosines(geometry: MicroGeometry, tip: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """d_k . e_k / L_k and its gradient with respect to the tip, (..., 3) and (..., 3, 3)."""
    theta, _ = _ik_unchecked(geometry, tip)
    P = arm_ends(geometry, theta)
    dP = arm_end_derivatives(geometry, theta)
    d = tip[..., None, :] - P
    cosine = np.einsum("...ki,ki->...k", d, geometry.e) / geometry.L
    along = np.einsum("...ki,ki->...k", dP, geometry.e)
    denominator = np.einsum("...ki,...ki->...k", d, dP)
    gradient = (geometry.e - (along / denominator)[..., None] * d) / geometry.L[:, None]
    return cosine, gradient


@dataclasses.dataclass(frozen=True)
class MicroWorkspace:
    """The micro's workspace in M: the cube of half width ``half_width`` [m] intersected with
    the set where every link is within ``max_link_angle`` [rad] of its centre direction."""

    geometry: MicroGeometry
    half_width: float
    max_link_angle: float

    @classmethod
    def from_params(cls, micro: MicroParams) -> MicroWorkspace:
        return cls(
            geometry=MicroGeometry.from_params(micro),
            half_width=float(micro.workspace_half_width),
            max_link_angle=math.radians(micro.max_link_angle_deg),
        )

    def link_angles(self, tip: np.ndarray) -> np.ndarray:
        """phi_k(X), the angle of each link from e_k, shape (..., 3), rad."""
        tip = _as_tip_array(tip)
        inverse_kinematics_unchecked(self.geometry, tip)
        cosine, _ = _link_cosines(self.geometry, tip)
        return np.arccos(np.clip(cosine, -1.0, 1.0))

    def _cone_distances(self, tip: np.ndarray) -> np.ndarray:
        geometry, limit = self.geometry, math.cos(self.max_link_angle)
        theta, _ = _ik_unchecked(geometry, tip)
        d = tip[..., None, :] - arm_ends(geometry, theta)
        along = np.einsum("...ki,ki->...k", d, geometry.e)
        transverse = d - along[..., None] * geometry.e
        angles = np.linspace(0.0, 2.0 * np.pi, _CLOSEST_POINT_STARTS, endpoint=False)
        normal = np.cross(geometry.e, geometry.r)
        directions = (
            np.cos(angles)[:, None, None] * geometry.r + np.sin(angles)[:, None, None] * normal
        )
        axis_point = tip[..., None, :] - transverse
        radius = (geometry.L * math.sin(self.max_link_angle))[:, None]
        # (..., start, link, 3): starting points on the approximate cone surface around each link
        closest = axis_point[..., None, :, :] + radius * directions
        target = np.broadcast_to(tip[..., None, None, :], closest.shape)
        rows = np.arange(3)
        for _ in range(_CLOSEST_POINT_ITERATIONS):
            cosine, gradient = _link_cosines(geometry, closest)
            g = limit - cosine[..., rows, rows]
            grad = -gradient[..., rows, rows, :]
            step = g + np.einsum("...ki,...ki->...k", grad, target - closest)
            scale = step / np.einsum("...ki,...ki->...k", grad, grad)
            closest = target - scale[..., None] * grad
        distance = np.linalg.norm(target - closest, axis=-1).min(axis=-2)
        sign = np.where(along / geometry.L >= limit, 1.0, -1.0)
        return sign * distance

    def distance_to_boundary(self, tip: np.ndarray) -> np.ndarray:
        """Signed distance of the tip to the workspace boundary, m: > 0 inside, < 0 outside
        (outside: the largest single violation, a lower bound of the true distance).

        Raises:
          ValueError: if some branch cannot reach the tip at all.
        """
        tip = _as_tip_array(tip)
        inverse_kinematics_unchecked(self.geometry, tip)
        cube = self.half_width - np.abs(tip)
        cones = self._cone_distances(tip)
        return np.minimum(cube.min(axis=-1), cones.min(axis=-1))

    def in_workspace(self, tip: np.ndarray) -> np.ndarray:
        """True where the tip is inside the workspace (boundary included)."""
        tip = _as_tip_array(tip)
        _, ratio = _ik_unchecked(self.geometry, tip)
        reachable = np.all(ratio <= 1.0, axis=-1)
        cosine, _ = _link_cosines(self.geometry, np.where(reachable[..., None], tip, 0.0))
        inside = np.all(np.abs(tip) <= self.half_width, axis=-1) & np.all(
            cosine >= math.cos(self.max_link_angle), axis=-1
        )
        return reachable & inside

    def in_joint_workspace(self, theta: np.ndarray) -> np.ndarray:
        """True where the joint angles put the tip inside the workspace."""
        try:
            tip = forward_kinematics(self.geometry, theta)
        except ValueError:
            return np.zeros(np.shape(theta)[:-1], dtype=bool)
        return self.in_workspace(tip)

    def inverse_kinematics(self, tip: np.ndarray) -> np.ndarray:
        """theta(tip), shape (..., 3), rad, for tips inside the workspace.

        Raises:
          ValueError: if a tip is outside the workspace, saying by how much.
        """
        tip = _as_tip_array(tip)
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
