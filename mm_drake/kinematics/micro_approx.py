"""Approximate forward kinematics of the micro manipulator, as in the paper §1.1 (Figure 4).

The paper's equations, one per axis k (x, y, z of M):

    Tip_k = A_k sin(theta_k) - L_k [(1 - cos alpha_k) + (1 - cos beta_k)]

with alpha_k, beta_k the two angles of link k away from its centre direction e_k. (The paper
prints L1 in all three lines; that is a typo, each branch uses its own link length L_k.)
The link angles are computed from the joint angles alone, in one pass, the way a 1990s DSP
servo loop could (two sines, two cosines... one square root per link angle, no iteration):

  1. s_k = sin(theta_k), c_k = cos(theta_k);
  2. first-order tip: T_j = A_j s_j (the paper's equation without the link terms);
  3. the transverse components of link k along the other two axes j != k, i.e. the sines of
     its link angles, from that tip and the known arm end P_k (P_k . e_j = A_k r_kj (c_k - 1)):

         sigma_kj = sin(angle of link k towards e_j) = (T_j - P_k . e_j) / L_k
                  = (A_j s_j + A_k r_kj (1 - c_k)) / L_k;

  4. 1 - cos(angle) = 1 - sqrt(1 - sigma_kj^2), and
     Tip_k = A_k s_k - L_k sum_{j != k} (1 - sqrt(1 - sigma_kj^2)).

Step 4 also uses the paper's separable form cos alpha + cos beta - 1 in place of the exact
sqrt(1 - sin^2 alpha - sin^2 beta) (they differ by about sin^2 alpha sin^2 beta / 4). The error
is zero at the centre and grows towards the edge, mostly from the first-order tip of step 2.

The approximate Jacobian is the analytic derivative of that recipe. With
q_kj = sigma_kj / sqrt(1 - sigma_kj^2) (zero for j = k):

    J_km = A_k c_k delta_km - q_km A_m c_m - delta_km A_k s_k sum_j q_kj r_kj,

and its time derivative (with q_dot_kj = sigma_dot_kj / (1 - sigma_kj^2)^(3/2),
sigma_dot_kj = (A_j c_j theta_dot_j + A_k r_kj s_k theta_dot_k) / L_k):

    J_dot_km = -A_k s_k theta_dot_k delta_km - q_dot_km A_m c_m + q_km A_m s_m theta_dot_m
               - delta_km A_k (c_k theta_dot_k sum_j q_kj r_kj + s_k sum_j q_dot_kj r_kj).

All functions broadcast over leading dimensions like ``micro_exact``.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from mm_drake.kinematics.micro_exact import MicroKinematicState, _as_joint_array
from mm_drake.kinematics.micro_geometry import MicroGeometry

_OFF_DIAGONAL = 1.0 - np.eye(3)


def _link_sines(geometry: MicroGeometry, s: np.ndarray, c: np.ndarray) -> np.ndarray:
    """sigma_kj, shape (..., 3, 3), zero on the diagonal."""
    A, L = geometry.A, geometry.L
    first_order_tip = A * s
    arm_drop = (A * (1.0 - c))[..., :, None] * geometry.r
    return _OFF_DIAGONAL * (first_order_tip[..., None, :] + arm_drop) / L[:, None]


def forward_kinematics(geometry: MicroGeometry, theta: np.ndarray) -> np.ndarray:
    """Approximate tip position in M, shape (..., 3), m."""
    theta = _as_joint_array(theta)
    s, c = np.sin(theta), np.cos(theta)
    sigma = _link_sines(geometry, s, c)
    one_minus_cos = 1.0 - np.sqrt(1.0 - sigma**2)
    return geometry.A * s - geometry.L * one_minus_cos.sum(axis=-1)


def evaluate(
    geometry: MicroGeometry, theta: np.ndarray, theta_dot: np.ndarray | None = None
) -> MicroKinematicState:
    """Approximate tip, tip velocity (J theta_dot), Jacobian and its time derivative."""
    theta = _as_joint_array(theta)
    theta_dot = (
        np.zeros_like(theta) if theta_dot is None else _as_joint_array(theta_dot, "theta_dot")
    )
    theta, theta_dot = np.broadcast_arrays(theta, theta_dot)
    A, L, r = geometry.A, geometry.L, geometry.r
    s, c = np.sin(theta), np.cos(theta)
    sigma = _link_sines(geometry, s, c)
    root = np.sqrt(1.0 - sigma**2)
    tip = A * s - L * (1.0 - root).sum(axis=-1)
    q = sigma / root
    eye = np.eye(3)
    Ac = A * c
    As = A * s
    J = (
        eye * Ac[..., None]
        - q * Ac[..., None, :]
        - eye * (As * np.einsum("...kj,kj->...k", q, r))[..., None]
    )
    sigma_dot = (
        _OFF_DIAGONAL
        * ((Ac * theta_dot)[..., None, :] + (As * theta_dot)[..., :, None] * r)
        / L[:, None]
    )
    q_dot = sigma_dot / root**3
    J_dot = (
        -eye * (As * theta_dot)[..., None]
        - q_dot * Ac[..., None, :]
        + q * (As * theta_dot)[..., None, :]
        - eye
        * (
            Ac * theta_dot * np.einsum("...kj,kj->...k", q, r)
            + As * np.einsum("...kj,kj->...k", q_dot, r)
        )[..., None]
    )
    tip_dot = np.einsum("...ij,...j->...i", J, theta_dot)
    return MicroKinematicState(tip=tip, tip_dot=tip_dot, J=J, J_dot=J_dot)


def jacobian(geometry: MicroGeometry, theta: np.ndarray) -> np.ndarray:
    """Approximate J = d(Tip)/d(theta), shape (..., 3, 3), m/rad."""
    return evaluate(geometry, theta).J


@dataclasses.dataclass(frozen=True)
class ApproxMicroKinematics:
    """The paper's approximate kinematics as an object, interchangeable with
    ExactMicroKinematics."""

    geometry: MicroGeometry

    def tip(self, theta: np.ndarray) -> np.ndarray:
        """Approximate X(theta), m."""
        return forward_kinematics(self.geometry, theta)

    def jacobian(self, theta: np.ndarray) -> np.ndarray:
        """Approximate dX/dtheta, m/rad."""
        return jacobian(self.geometry, theta)

    def evaluate(
        self, theta: np.ndarray, theta_dot: np.ndarray | None = None
    ) -> MicroKinematicState:
        """Approximate tip, tip velocity, J and J_dot."""
        return evaluate(self.geometry, theta, theta_dot)
