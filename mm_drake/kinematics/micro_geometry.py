"""The micro manipulator's branch geometry (paper §1.1, Figures 3 and 4), in the micro frame M.

Branch k (k = 0, 1, 2 for x_M, y_M, z_M) moves the tip mainly along e_k:

    P_k(theta_k) = C_k + A_k (sin(theta_k) e_k + cos(theta_k) r_k)      [m]
    C_k          = -L_k e_k - A_k r_k                                     [m]

so P_k(0) = -L_k e_k and the tip sits at the origin of M when theta = 0. The arm turns about
the unit axis a_k = r_k x e_k through C_k (a positive theta_k moves P_k along +e_k).
The arm directions r_k are a design choice: the x and y arms hang from the flange side
(r = +z_M), the z arm lies along +x_M.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from mm_drake.params import MicroParams

AXES = np.eye(3)
ARM_DIRECTIONS = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])


@dataclasses.dataclass(frozen=True)
class MicroGeometry:
    """Vectors of the three branches, each array (3, 3) with row k for branch k, in M [m]."""

    A: np.ndarray  # (3,) arm lengths
    L: np.ndarray  # (3,) link lengths
    e: np.ndarray  # e_k, direction each branch moves the tip
    r: np.ndarray  # r_k, arm direction at theta_k = 0
    axis: np.ndarray  # a_k = r_k x e_k, arm rotation axis
    pivot: np.ndarray  # C_k

    @classmethod
    def from_params(cls, micro: MicroParams) -> MicroGeometry:
        A = np.asarray(micro.arm_length, dtype=float)
        L = np.asarray(micro.link_length, dtype=float)
        e, r = AXES.copy(), ARM_DIRECTIONS.copy()
        axis = np.cross(r, e)
        pivot = -L[:, None] * e - A[:, None] * r
        return cls(A=A, L=L, e=e, r=r, axis=axis, pivot=pivot)

    def arm_ends(self, theta: np.ndarray) -> np.ndarray:
        """P_k(theta_k) for k = 0..2 as rows of a (3, 3) array, m."""
        s, c = np.sin(theta), np.cos(theta)
        return self.pivot + self.A[:, None] * (s[:, None] * self.e + c[:, None] * self.r)

    def arm_end_derivatives(self, theta: np.ndarray) -> np.ndarray:
        """dP_k/dtheta_k as rows of a (3, 3) array, m/rad."""
        s, c = np.sin(theta), np.cos(theta)
        return self.A[:, None] * (c[:, None] * self.e - s[:, None] * self.r)
