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

All functions broadcast over leading dimensions like ``micro_exact``. One configuration (theta
of shape (3,), float) takes a scalar path (``_evaluate_one``: Python floats and the math module,
no numpy call per operation) that does the same operations in the same order as the batched
one, so the results agree to the last bit in practice (tested to 1e-12); object arrays (the
operation counter of ``mm_drake.compute.flops``) and batches take the batched numpy path.
"""

from __future__ import annotations

import dataclasses
import functools
import math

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
_OTHERS = ((1, 2), (0, 2), (0, 1))  # the axes j != k of link k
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
    if _is_one_float_configuration(theta):
        return np.array(_evaluate_one(_constants(geometry), theta.tolist(), None, passes)[0])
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
    if _is_one_float_configuration(theta) and _is_one_float_configuration(theta_dot):
        tip, tip_dot, J, J_dot = _evaluate_one(
            _constants(geometry), theta.tolist(), theta_dot.tolist(), passes
        )
        return MicroKinematicState(
            tip=np.array(tip), tip_dot=np.array(tip_dot), J=np.array(J), J_dot=np.array(J_dot)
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


def _is_one_float_configuration(array: np.ndarray) -> bool:
    return array.shape == (3,) and array.dtype == np.float64


_CONSTANTS: dict[int, tuple] = {}


def _constants(geometry: MicroGeometry) -> tuple:
    """(A, L, 1/L, r) of ``geometry`` as tuples of floats (r as rows), remembered per geometry
    object (MicroGeometry is frozen)."""
    held = _CONSTANTS.get(id(geometry))
    if held is not None and held[0] is geometry:
        return held[1]
    constants = (
        tuple(geometry.A.tolist()),
        tuple(geometry.L.tolist()),
        tuple(1.0 / length for length in geometry.L.tolist()),
        tuple(map(tuple, geometry.r.tolist())),
    )
    _CONSTANTS[id(geometry)] = (geometry, constants)
    return constants


def _evaluate_one(
    constants: tuple, theta: list[float], theta_dot: list[float] | None, passes: int
) -> tuple[list, list, list, list]:
    """``evaluate`` for one configuration in Python floats: (tip, tip_dot, J, J_dot) as lists
    (J, J_dot as lists of rows); theta_dot None gives only the tip (the others are None).

    The same operations in the same order as the batched path (each sum runs over j = 0, 1, 2
    from the left; terms that are exactly zero there, the diagonal of sigma and of q, are left
    out, which changes no bit of a sum)."""
    A, L, inverse_L, r = constants
    K = range(3)
    s = [math.sin(x) for x in theta]
    c = [math.cos(x) for x in theta]
    As = [A[k] * s[k] for k in K]
    arm_drop = [[A[k] * (1.0 - c[k]) * r[k][j] for j in K] for k in K]
    tip = As
    if theta_dot is None:
        for _ in range(passes):
            sigmas = [[(tip[j] + arm_drop[k][j]) * inverse_L[k] for j in _OTHERS[k]] for k in K]
            tip = [
                As[k] - L[k] * ((1.0 - math.sqrt(1.0 - a * a)) + (1.0 - math.sqrt(1.0 - b * b)))
                for k, (a, b) in enumerate(sigmas)
            ]
        return tip, None, None, None
    Ac = [A[k] * c[k] for k in K]
    Ac_rate = [Ac[k] * theta_dot[k] for k in K]
    As_rate = [As[k] * theta_dot[k] for k in K]
    t0, t1, t2 = theta_dot
    J = [[Ac[k] if m == k else 0.0 for m in K] for k in K]
    if not (t0 or t1 or t2):
        # At rest tip_dot and J_dot are zero in every pass: only the tip and J.
        for _ in range(passes):
            new_tip, new_J = [], []
            for k, (a, b) in enumerate(_OTHERS):
                sigma_a = (tip[a] + arm_drop[k][a]) * inverse_L[k]
                sigma_b = (tip[b] + arm_drop[k][b]) * inverse_L[k]
                root_a = math.sqrt(1.0 - sigma_a * sigma_a)
                root_b = math.sqrt(1.0 - sigma_b * sigma_b)
                q_a, q_b = sigma_a * (1.0 / root_a), sigma_b * (1.0 / root_b)
                D = Ac[k] - As[k] * (q_a * r[k][a] + q_b * r[k][b])
                J_a, J_b = J[a], J[b]
                row = [-(q_a * J_a[m] + q_b * J_b[m]) for m in K]
                row[k] = D - (q_a * J_a[k] + q_b * J_b[k])
                new_J.append(row)
                new_tip.append(As[k] - L[k] * ((1.0 - root_a) + (1.0 - root_b)))
            tip, J = new_tip, new_J
        zeros = [0.0, 0.0, 0.0]
        return tip, zeros, J, [zeros[:], zeros[:], zeros[:]]
    J_dot = [[-As_rate[k] if m == k else 0.0 for m in K] for k in K]
    for _ in range(passes):
        tip_dot = [row[0] * t0 + row[1] * t1 + row[2] * t2 for row in J]
        new_tip, new_J, new_J_dot = [], [], []
        for k in K:
            a, b = _OTHERS[k]
            r_k, drop_k, inverse_L_k, As_rate_k = r[k], arm_drop[k], inverse_L[k], As_rate[k]
            sigma_a = (tip[a] + drop_k[a]) * inverse_L_k
            sigma_b = (tip[b] + drop_k[b]) * inverse_L_k
            root_a = math.sqrt(1.0 - sigma_a * sigma_a)
            root_b = math.sqrt(1.0 - sigma_b * sigma_b)
            inverse_a, inverse_b = 1.0 / root_a, 1.0 / root_b
            q_a, q_b = sigma_a * inverse_a, sigma_b * inverse_b
            q_dot_a = (tip_dot[a] + As_rate_k * r_k[a]) * inverse_L_k * inverse_a**3
            q_dot_b = (tip_dot[b] + As_rate_k * r_k[b]) * inverse_L_k * inverse_b**3
            qr = q_a * r_k[a] + q_b * r_k[b]
            q_dot_r = q_dot_a * r_k[a] + q_dot_b * r_k[b]
            D = Ac[k] - As[k] * qr
            D_dot = -As_rate_k - Ac_rate[k] * qr - As[k] * q_dot_r
            J_a, J_b, J_dot_a, J_dot_b = J[a], J[b], J_dot[a], J_dot[b]
            row, row_dot = [], []
            for m in K:
                qJ = q_a * J_a[m] + q_b * J_b[m]
                q_dot_J = q_dot_a * J_a[m] + q_dot_b * J_b[m]
                qJ_dot = q_a * J_dot_a[m] + q_b * J_dot_b[m]
                if m == k:
                    row.append(D - qJ)
                    row_dot.append(D_dot - q_dot_J - qJ_dot)
                else:
                    row.append(-qJ)
                    row_dot.append(-q_dot_J - qJ_dot)
            new_J.append(row)
            new_J_dot.append(row_dot)
            new_tip.append(As[k] - L[k] * ((1.0 - root_a) + (1.0 - root_b)))
        tip, J, J_dot = new_tip, new_J, new_J_dot
    tip_dot = [row[0] * t0 + row[1] * t1 + row[2] * t2 for row in J]
    return tip, tip_dot, J, J_dot


def tip_rates(
    constants: tuple, theta: list[float], theta_dot: list[float], passes: int
) -> tuple[list[float], list[float], list[float]]:
    """(tip, tip_dot = J theta_dot, J_dot theta_dot) of one configuration in Python floats,
    without forming J or J_dot: the recursions of the module docstring applied to theta_dot,

        J^i theta_dot     = D^i * theta_dot - Q^i (J^(i-1) theta_dot),
        J_dot^i theta_dot = D_dot^i * theta_dot - Q_dot^i (J^(i-1) theta_dot)
                            - Q^i (J_dot^(i-1) theta_dot),

    a third of the work of ``evaluate`` for what an impedance law needs at its force rate.
    ``constants`` is ``_constants(geometry)``; agrees with ``evaluate`` to rounding."""
    A, L, inverse_L, r = constants
    rows, tip, tip_dot, bias = [], [], [], []
    for k, (a, b) in enumerate(_OTHERS):
        s, c = math.sin(theta[k]), math.cos(theta[k])
        A_k, w = A[k], theta_dot[k]
        As, Ac = A_k * s, A_k * c
        As_rate, Ac_rate = As * w, Ac * w
        drop = A_k * (1.0 - c)
        r_a, r_b = r[k][a], r[k][b]
        rows.append(
            (
                a,
                b,
                L[k],
                inverse_L[k],
                r_a,
                r_b,
                drop * r_a,
                drop * r_b,
                As,
                Ac,
                As_rate,
                Ac_rate,
                w,
            )
        )
        tip.append(As)
        tip_dot.append(Ac * w)
        bias.append(-As_rate * w)
    for _ in range(passes):
        new_tip, new_tip_dot, new_bias = [], [], []
        for a, b, L_k, inverse_L_k, r_a, r_b, drop_a, drop_b, As, Ac, As_rate, Ac_rate, w in rows:
            sigma_a = (tip[a] + drop_a) * inverse_L_k
            sigma_b = (tip[b] + drop_b) * inverse_L_k
            root_a = math.sqrt(1.0 - sigma_a * sigma_a)
            root_b = math.sqrt(1.0 - sigma_b * sigma_b)
            inverse_a, inverse_b = 1.0 / root_a, 1.0 / root_b
            q_a, q_b = sigma_a * inverse_a, sigma_b * inverse_b
            v_a, v_b = tip_dot[a], tip_dot[b]
            q_dot_a = (v_a + As_rate * r_a) * inverse_L_k * (inverse_a * inverse_a * inverse_a)
            q_dot_b = (v_b + As_rate * r_b) * inverse_L_k * (inverse_b * inverse_b * inverse_b)
            qr = q_a * r_a + q_b * r_b
            D = Ac - As * qr
            D_dot = -As_rate - Ac_rate * qr - As * (q_dot_a * r_a + q_dot_b * r_b)
            new_tip_dot.append(D * w - (q_a * v_a + q_b * v_b))
            new_bias.append(
                D_dot * w - (q_dot_a * v_a + q_dot_b * v_b) - (q_a * bias[a] + q_b * bias[b])
            )
            new_tip.append(As - L_k * ((1.0 - root_a) + (1.0 - root_b)))
        tip, tip_dot, bias = new_tip, new_tip_dot, new_bias
    return tip, tip_dot, bias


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

    def tip_rates(
        self, theta: list[float], theta_dot: list[float]
    ) -> tuple[list[float], list[float], list[float]]:
        """(tip, J theta_dot, J_dot theta_dot) of one finite configuration given as 3 floats
        each (module function ``tip_rates``; no validation: the caller checks finiteness)."""
        return tip_rates(self._float_constants, theta, theta_dot, self.passes)

    @functools.cached_property
    def _float_constants(self) -> tuple:
        return _constants(self.geometry)
