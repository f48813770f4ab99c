"""Approximate forward kinematics of the micro manipulator, as in the paper §1.1 (Figure 4).

The paper's equations, one per axis k (x, y, z of M):

    Tip_k = A_k sin(theta_k) - L_k [(1 - cos alpha_k) + (1 - cos beta_k)]

with alpha_k, beta_k the two angles of link k away from its centre direction e_k. (The paper
prints L1 in all three lines; that is a typo, each branch uses its own link length L_k.)
The paper says only that alpha and beta "can be used to approximate the manipulator's tip
position", not how they are obtained. Here they come from the joint angles alone, by a fixed
number of passes n >= 1 of a cheap recipe, the way a 1990s DSP servo loop could (per pass: one
square root per link angle, no division, no test, no iteration to convergence):

  1. s_k = sin(theta_k), c_k = cos(theta_k) (once);
  2. tip estimate before the first pass: T^0_j = A_j s_j (the paper's equation without the
     link terms);
  3. pass i: the transverse components of link k along the other two axes j != k, i.e. the
     sines of its link angles, from the previous tip estimate and the known arm end P_k
     (P_k . e_j = A_k r_kj (c_k - 1)):

         sigma^i_kj = sin(angle of link k towards e_j) = (T^(i-1)_j - P_k . e_j) / L_k
                    = (T^(i-1)_j + A_k r_kj (1 - c_k)) / L_k,

     then the paper's formula with 1 - cos(angle) = 1 - sqrt(1 - sigma^2):

         T^i_k = A_k s_k - L_k sum_{j != k} (1 - sqrt(1 - sigma^i_kj^2));

  4. Tip = T^n.

One pass (n = 1) takes the link angles from the first-order tip A_j s_j, which is off by the
link terms L(1 - cos) (about 2 mm at the workspace edge); that offset enters the other links'
sines, and mostly the Jacobian. A second pass takes them from the first pass's tip and removes
most of that error (APPROXIMATION_PASSES). The passes converge to the tip that satisfies the
paper's formula exactly; that tip still differs from the exact one because the formula uses
the separable cos alpha + cos beta - 1 in place of sqrt(1 - sin^2 alpha - sin^2 beta) (they
differ by about sin^2 alpha sin^2 beta / 4, zero on the axes).

The approximate Jacobian is the analytic derivative of that recipe, by the chain rule through
the passes. With q^i_kj = sigma^i_kj / sqrt(1 - sigma^i_kj^2) (zero for j = k, matrix Q^i),
J^0 = diag(A_k c_k) and

    D^i_k = A_k c_k - A_k s_k sum_j q^i_kj r_kj,
    J^i   = diag(D^i) - Q^i J^(i-1)                                                 [m/rad]

(for n = 1: J_km = A_k c_k delta_km - q_km A_m c_m - delta_km A_k s_k sum_j q_kj r_kj). Its
time derivative along theta_dot, with J_dot^0 = diag(-A_k s_k theta_dot_k),
sigma_dot^i_kj = ((J^(i-1) theta_dot)_j + A_k r_kj s_k theta_dot_k) / L_k and
q_dot^i_kj = sigma_dot^i_kj / (1 - sigma^i_kj^2)^(3/2):

    D_dot^i_k = -A_k s_k theta_dot_k - A_k c_k theta_dot_k sum_j q^i_kj r_kj
                - A_k s_k sum_j q_dot^i_kj r_kj,
    J_dot^i   = diag(D_dot^i) - Q_dot^i J^(i-1) - Q^i J_dot^(i-1)                   [m/(rad*s)]

All functions broadcast over leading dimensions like ``micro_exact``.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from mm_drake.kinematics.micro_exact import MicroKinematicState, _as_joint_array
from mm_drake.kinematics.micro_geometry import MicroGeometry

APPROXIMATION_PASSES = 4
"""Default number of passes of the link-angle recipe. Provenance: a design choice of this
project (the paper, §1.1, leaves open how alpha and beta are obtained): the fewest passes with
which the impedance-law force error (mm_drake.figures.fig10) stays within the paper's §3.0
bound, 2 % in magnitude and 1 deg in direction, over the whole workspace where the links stay
within 10 deg, at rest and at Figure 10b's tip speeds up to 0.5 m/s. One pass gives
2.9 % / 1.15 deg at the +25 mm edge on x and 11 % / 2.8 deg at the workspace corners; two
passes meet the bound on Figure 10a/b (0.5 % / 0.16 deg) but not at the corners (3.3 %);
three reach 3.0 % / 1.05 deg at 0.5 m/s; four give 1.35 % / 0.59 deg. Cost per pass: 6 square
roots and 39 flops for the tip, 6 square roots, 6 divides and about 210 flops for tip, J and
J_dot (benchmarks/kinematics_cost.py)."""

_OFF_DIAGONAL = 1.0 - np.eye(3)
_EYE = np.eye(3)


def check_passes(passes: int, name: str = "passes") -> int:
    """``passes`` as an int.

    Raises:
      ValueError: naming ``name`` if passes is not an integer >= 1.
    """
    if isinstance(passes, bool) or not isinstance(passes, int | np.integer) or passes < 1:
        raise ValueError(f"{name} = {passes!r}: must be an integer >= 1")
    return int(passes)


def _link_sines(geometry: MicroGeometry, tip: np.ndarray, c: np.ndarray) -> np.ndarray:
    """sigma_kj from a tip estimate (..., 3) and cos(theta), shape (..., 3, 3), zero on the
    diagonal."""
    arm_drop = (geometry.A * (1.0 - c))[..., :, None] * geometry.r
    return _OFF_DIAGONAL * (tip[..., None, :] + arm_drop) * (1.0 / geometry.L[:, None])


def _paper_tip(geometry: MicroGeometry, As: np.ndarray, root: np.ndarray) -> np.ndarray:
    """The paper's Tip_k = A_k s_k - L_k sum_j (1 - cos(link angle)), with cos = root."""
    return As - geometry.L * (1.0 - root).sum(axis=-1)


def forward_kinematics(
    geometry: MicroGeometry, theta: np.ndarray, passes: int = APPROXIMATION_PASSES
) -> np.ndarray:
    """Approximate tip position in M after ``passes`` passes, shape (..., 3), m."""
    passes = check_passes(passes)
    theta = _as_joint_array(theta)
    c = np.cos(theta)
    As = geometry.A * np.sin(theta)
    tip = As
    for _ in range(passes):
        sigma = _link_sines(geometry, tip, c)
        tip = _paper_tip(geometry, As, np.sqrt(1.0 - sigma**2))
    return tip


def _times(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Batched 3x3 matrix product a @ b over leading dimensions."""
    return np.einsum("...kj,...jm->...km", a, b)


def evaluate(
    geometry: MicroGeometry,
    theta: np.ndarray,
    theta_dot: np.ndarray | None = None,
    passes: int = APPROXIMATION_PASSES,
) -> MicroKinematicState:
    """Approximate tip, tip velocity (J theta_dot), Jacobian and its time derivative."""
    passes = check_passes(passes)
    theta = _as_joint_array(theta)
    theta_dot = (
        np.zeros_like(theta) if theta_dot is None else _as_joint_array(theta_dot, "theta_dot")
    )
    theta, theta_dot = np.broadcast_arrays(theta, theta_dot)
    r, inverse_L = geometry.r, 1.0 / geometry.L[:, None]
    s, c = np.sin(theta), np.cos(theta)
    Ac, As = geometry.A * c, geometry.A * s
    Ac_rate, As_rate = Ac * theta_dot, As * theta_dot
    tip = As
    J = _EYE * Ac[..., None]
    J_dot = -_EYE * As_rate[..., None]
    for _ in range(passes):
        tip_dot = np.einsum("...ij,...j->...i", J, theta_dot)
        sigma = _link_sines(geometry, tip, c)
        root = np.sqrt(1.0 - sigma**2)
        inverse_root = 1.0 / root
        q = sigma * inverse_root
        sigma_dot = _OFF_DIAGONAL * (tip_dot[..., None, :] + As_rate[..., :, None] * r) * inverse_L
        q_dot = sigma_dot * inverse_root**3
        qr = np.einsum("...kj,kj->...k", q, r)
        q_dot_r = np.einsum("...kj,kj->...k", q_dot, r)
        D = Ac - As * qr
        D_dot = -As_rate - Ac_rate * qr - As * q_dot_r
        J, J_dot = (
            _EYE * D[..., None] - _times(q, J),
            _EYE * D_dot[..., None] - _times(q_dot, J) - _times(q, J_dot),
        )
        tip = _paper_tip(geometry, As, root)
    tip_dot = np.einsum("...ij,...j->...i", J, theta_dot)
    return MicroKinematicState(tip=tip, tip_dot=tip_dot, J=J, J_dot=J_dot)


def jacobian(
    geometry: MicroGeometry, theta: np.ndarray, passes: int = APPROXIMATION_PASSES
) -> np.ndarray:
    """Approximate J = d(Tip)/d(theta), shape (..., 3, 3), m/rad."""
    return evaluate(geometry, theta, passes=passes).J


@dataclasses.dataclass(frozen=True)
class ApproxMicroKinematics:
    """The paper's approximate kinematics as an object, interchangeable with
    ExactMicroKinematics; ``passes`` is the number of passes of the link-angle recipe (module
    docstring, default APPROXIMATION_PASSES).

    Raises:
      ValueError: if passes is not an integer >= 1.
    """

    geometry: MicroGeometry
    passes: int = APPROXIMATION_PASSES

    def __post_init__(self) -> None:
        check_passes(self.passes)

    def tip(self, theta: np.ndarray) -> np.ndarray:
        """Approximate X(theta), m."""
        return forward_kinematics(self.geometry, theta, self.passes)

    def jacobian(self, theta: np.ndarray) -> np.ndarray:
        """Approximate dX/dtheta, m/rad."""
        return jacobian(self.geometry, theta, self.passes)

    def evaluate(
        self, theta: np.ndarray, theta_dot: np.ndarray | None = None
    ) -> MicroKinematicState:
        """Approximate tip, tip velocity, J and J_dot."""
        return evaluate(self.geometry, theta, theta_dot, self.passes)
