"""Approximate forward kinematics of the micro manipulator, as in the paper §1.1 (Figure 4).

The paper's equations, one per axis k (x, y, z of M):

    Tip_k = A_k sin(theta_k) - L_k [(1 - cos alpha_k) + (1 - cos beta_k)]

with alpha_k, beta_k the two angles of link k away from its centre direction e_k. (The paper
prints L1 in all three lines; that is a typo, each branch uses its own link length L_k.)
The paper says only that alpha and beta "can be used to approximate the manipulator's tip
position", not how they are obtained. Here they come from the joint angles alone, by a fixed
number of passes n >= 1 of a cheap recipe, the way a 1990s DSP servo loop could (per pass: one
square root per link angle, no division, no iteration to convergence; one compare per square
root guards its domain):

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

The recursions apply to any set of columns X: J^i X = D^i * X - Q^i (J^(i-1) X) and likewise
J_dot^i X (row k of D^i * X is D^i_k times row k of X). With X = theta_dot they give the tip
velocity and J_dot theta_dot without forming J or J_dot (``approx_tip_rates``, a third of the
work, what the impedance law needs at its force rate); with X = I, J and J_dot
(``approx_jacobian``, ``approx_evaluate``). One kernel, ``approx_passes``, runs the recipe for
all of them.

The kernels take the MICRO_GEOMETRY vector and one configuration, write their results into the
arrays passed in (3x3 matrices row-major, 9 entries; an output must not be an input array)
and return False where theta is outside
the recipe's domain (a link sine of magnitude 1 or more, or theta not finite). The functions
below them validate their arguments, accept one configuration (..., 3) or a batch, and loop
over the kernels.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from mm_drake.jit import kernel
from mm_drake.kinematics.micro_exact import MicroKinematicState
from mm_drake.kinematics.micro_geometry import (
    MicroGeometry,
    check_geometry,
    joint_states,
    joint_vectors,
    one_configuration,
)
from mm_drake.layouts import MICRO_GEOMETRY_A, MICRO_GEOMETRY_L, MICRO_GEOMETRY_R

APPROXIMATION_PASSES = 4
"""Default number of passes of the link-angle recipe. Provenance: a design choice of this
project (the paper, §1.1, leaves open how alpha and beta are obtained): the fewest passes with
which the impedance-law force error (mm_drake.figures.fig10) stays within the paper's §3.0
bound, 2 % in magnitude and 1 deg in direction, over the whole workspace where the links stay
within 10 deg, at rest and at Figure 10b's tip speeds up to 0.5 m/s. One pass gives
2.9 % / 1.15 deg at the +25 mm edge on x and 11 % / 2.8 deg at the workspace corners; two
passes meet the bound on Figure 10a/b (0.5 % / 0.16 deg) but not at the corners (3.3 %);
three reach 3.0 % / 1.05 deg at 0.5 m/s; four give 1.35 % / 0.59 deg. Cost per pass
(benchmarks/kinematics_cost.py): 6 square roots, each behind a compare, and 36 flops for the
tip alone; with 6 divides, 135 flops for tip, J theta_dot and J_dot theta_dot
(approx_tip_rates), 84 for tip and J (approx_jacobian)."""


def check_passes(passes: int, name: str = "passes") -> int:
    """``passes`` as an int.

    Raises:
      ValueError: naming ``name`` if passes is not an integer >= 1.
    """
    if isinstance(passes, bool) or not isinstance(passes, int | np.integer) or passes < 1:
        raise ValueError(f"{name} = {passes!r}: must be an integer >= 1")
    return int(passes)


@kernel
def approx_passes(geometry, theta, theta_dot, passes, X, n, rate, tip, JX, JdX):
    """The recipe of the module docstring at theta (3) [rad]: the tip (3) [m] after ``passes``
    passes and, for the n columns of X (3 x n, row-major), JX = J X and, if rate >= 0, also
    JdX = J_dot X, where column ``rate`` of X is theta_dot [rad/s] (the tip velocity J theta_dot
    feeds the link-sine rates). n = 0 gives the tip alone, rate < 0 no rates (theta_dot unused).
    Returns False if passes < 1 or a link sine reaches magnitude 1 (or theta is not finite)."""
    if passes < 1:
        return False
    As, Ac, drop = np.empty(3, theta.dtype), np.empty(3, theta.dtype), np.empty(3, theta.dtype)
    As_rate, Ac_rate = np.empty(3, theta.dtype), np.empty(3, theta.dtype)
    for k in range(3):
        A = geometry[MICRO_GEOMETRY_A + k]
        s, c = np.sin(theta[k]), np.cos(theta[k])
        As[k], Ac[k] = A * s, A * c
        drop[k] = A * (1.0 - c)
        tip[k] = As[k]
        for m in range(n):
            JX[k * n + m] = Ac[k] * X[k * n + m]
        if rate >= 0:
            As_rate[k], Ac_rate[k] = As[k] * theta_dot[k], Ac[k] * theta_dot[k]
            for m in range(n):
                JdX[k * n + m] = -As_rate[k] * X[k * n + m]
    last_tip, last_JX, last_JdX = np.empty_like(tip), np.empty_like(JX), np.empty_like(JdX)
    for _ in range(passes):
        last_tip[:] = tip
        last_JX[:] = JX
        if rate >= 0:
            last_JdX[:] = JdX
        for k in range(3):
            a = 1 if k == 0 else 0  # the axes j != k of link k, in increasing order
            b = 1 if k == 2 else 2
            L = geometry[MICRO_GEOMETRY_L + k]
            inverse_L = 1.0 / L
            r_a = geometry[MICRO_GEOMETRY_R + 3 * k + a]
            r_b = geometry[MICRO_GEOMETRY_R + 3 * k + b]
            sigma_a = (last_tip[a] + drop[k] * r_a) * inverse_L
            sigma_b = (last_tip[b] + drop[k] * r_b) * inverse_L
            cos_squared_a = 1.0 - sigma_a * sigma_a
            cos_squared_b = 1.0 - sigma_b * sigma_b
            if not (cos_squared_a > 0.0 and cos_squared_b > 0.0):
                return False
            root_a, root_b = np.sqrt(cos_squared_a), np.sqrt(cos_squared_b)
            tip[k] = As[k] - L * ((1.0 - root_a) + (1.0 - root_b))
            if n == 0:
                continue
            inverse_a, inverse_b = 1.0 / root_a, 1.0 / root_b
            q_a, q_b = sigma_a * inverse_a, sigma_b * inverse_b
            qr = q_a * r_a + q_b * r_b
            D = Ac[k] - As[k] * qr
            q_dot_a = q_dot_b = D_dot = 0.0
            if rate >= 0:
                v_a, v_b = last_JX[a * n + rate], last_JX[b * n + rate]
                q_dot_a = (v_a + As_rate[k] * r_a) * inverse_L * (inverse_a * inverse_a * inverse_a)
                q_dot_b = (v_b + As_rate[k] * r_b) * inverse_L * (inverse_b * inverse_b * inverse_b)
                D_dot = -As_rate[k] - Ac_rate[k] * qr - As[k] * (q_dot_a * r_a + q_dot_b * r_b)
            for m in range(n):
                x, J_a, J_b = X[k * n + m], last_JX[a * n + m], last_JX[b * n + m]
                JX[k * n + m] = D * x - (q_a * J_a + q_b * J_b)
                if rate >= 0:
                    JdX[k * n + m] = (
                        D_dot * x
                        - (q_dot_a * J_a + q_dot_b * J_b)
                        - (q_a * last_JdX[a * n + m] + q_b * last_JdX[b * n + m])
                    )
    return True


@kernel
def approx_tip(geometry, theta, passes, tip):
    """Approximate tip (3) [m] after ``passes`` passes; returns False outside the domain."""
    none = tip[:0]
    return approx_passes(geometry, theta, theta, passes, none, 0, -1, tip, none, none)


@kernel
def approx_tip_rates(geometry, theta, theta_dot, passes, tip, tip_dot, jdot_theta_dot):
    """Approximate tip [m], tip_dot = J theta_dot [m/s] and J_dot theta_dot [m/s^2] (3 each),
    without forming J or J_dot (the recursions with X = theta_dot); returns False outside the
    domain."""
    return approx_passes(
        geometry, theta, theta_dot, passes, theta_dot, 1, 0, tip, tip_dot, jdot_theta_dot
    )


@kernel
def approx_jacobian(geometry, theta, passes, tip, J):
    """Approximate tip (3) [m] and J (9, row-major) [m/rad] (the recursion with X = I);
    returns False outside the domain."""
    identity = np.empty(9, theta.dtype)
    for i in range(9):
        identity[i] = 1.0 if i % 4 == 0 else 0.0
    return approx_passes(geometry, theta, theta, passes, identity, 3, -1, tip, J, J[:0])


@kernel
def approx_evaluate(geometry, theta, theta_dot, passes, tip, tip_dot, J, J_dot):
    """Approximate tip [m], tip_dot = J theta_dot [m/s] (3 each), J [m/rad] and
    J_dot [m/(rad*s)] (9 each, row-major): the recursions on the columns X = [I | theta_dot];
    returns False outside the domain."""
    X = np.empty(12, theta.dtype)
    for k in range(3):
        for m in range(3):
            X[4 * k + m] = 1.0 if m == k else 0.0
        X[4 * k + 3] = theta_dot[k]
    JX, JdX = np.empty(12, theta.dtype), np.empty(12, theta.dtype)
    if not approx_passes(geometry, theta, theta_dot, passes, X, 4, 3, tip, JX, JdX):
        return False
    for k in range(3):
        tip_dot[k] = JX[4 * k + 3]
        for m in range(3):
            J[3 * k + m] = JX[4 * k + m]
            J_dot[3 * k + m] = JdX[4 * k + m]
    return True


def _outside(theta: np.ndarray, passes: int) -> ValueError:
    return ValueError(
        f"theta = {theta.tolist()}: outside the domain of the approximation with {passes} "
        "pass(es) (a link sine reaches magnitude 1)"
    )


def forward_kinematics(
    geometry: MicroGeometry, theta: np.ndarray, passes: int = APPROXIMATION_PASSES
) -> np.ndarray:
    """Approximate tip position in M after ``passes`` passes, shape (..., 3), m
    (:func:`approx_tip`).

    Raises:
      ValueError: if passes is not an integer >= 1, theta is not finite of shape (..., 3), or
        theta is outside the domain.
    """
    passes = check_passes(passes)
    theta = joint_vectors(theta, "theta")
    rows = theta.reshape(-1, 3)
    tip = np.empty(rows.shape)
    vector = geometry.vector
    for i in range(len(rows)):
        if not approx_tip(vector, rows[i], passes, tip[i]):
            raise _outside(rows[i], passes)
    return tip.reshape(theta.shape)


def jacobian(
    geometry: MicroGeometry, theta: np.ndarray, passes: int = APPROXIMATION_PASSES
) -> np.ndarray:
    """Approximate J = d(Tip)/d(theta), shape (..., 3, 3), m/rad (:func:`approx_jacobian`).

    Raises:
      ValueError: as :func:`forward_kinematics`.
    """
    passes = check_passes(passes)
    theta = joint_vectors(theta, "theta")
    rows = theta.reshape(-1, 3)
    tip, J = np.empty(rows.shape), np.empty((len(rows), 9))
    vector = geometry.vector
    for i in range(len(rows)):
        if not approx_jacobian(vector, rows[i], passes, tip[i], J[i]):
            raise _outside(rows[i], passes)
    return J.reshape(theta.shape + (3,))


def evaluate(
    geometry: MicroGeometry,
    theta: np.ndarray,
    theta_dot: np.ndarray | None = None,
    passes: int = APPROXIMATION_PASSES,
) -> MicroKinematicState:
    """Approximate tip, tip velocity (J theta_dot), Jacobian and its time derivative
    (:func:`approx_evaluate`); theta_dot defaults to zero.

    Raises:
      ValueError: if passes is not an integer >= 1, theta or theta_dot is not finite of shape
        (..., 3), or theta is outside the domain.
    """
    passes = check_passes(passes)
    theta, theta_dot = joint_states(theta, theta_dot)
    rows, rates = theta.reshape(-1, 3), theta_dot.reshape(-1, 3)
    tip, tip_dot = np.empty(rows.shape), np.empty(rows.shape)
    J, J_dot = np.empty((len(rows), 9)), np.empty((len(rows), 9))
    vector = geometry.vector
    for i in range(len(rows)):
        if not approx_evaluate(
            vector, rows[i], rates[i], passes, tip[i], tip_dot[i], J[i], J_dot[i]
        ):
            raise _outside(rows[i], passes)
    matrix = theta.shape + (3,)
    return MicroKinematicState(
        tip=tip.reshape(theta.shape),
        tip_dot=tip_dot.reshape(theta.shape),
        J=J.reshape(matrix),
        J_dot=J_dot.reshape(matrix),
    )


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
        check_geometry(self.geometry)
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
        self, theta: np.ndarray, theta_dot: np.ndarray
    ) -> tuple[list[float], list[float], list[float]]:
        """(tip, J theta_dot, J_dot theta_dot) of one configuration as three lists of 3
        floats (:func:`approx_tip_rates`).

        Raises:
          ValueError: if theta or theta_dot is not 3 finite values, or theta is outside the
            domain.
        """
        theta, theta_dot = one_configuration(theta, theta_dot)
        out = np.empty((3, 3))
        vector = self.geometry.vector
        if not approx_tip_rates(vector, theta, theta_dot, self.passes, out[0], out[1], out[2]):
            raise _outside(theta, self.passes)
        tip, tip_dot, jdot_theta_dot = out.tolist()
        return tip, tip_dot, jdot_theta_dot
