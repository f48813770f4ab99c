"""The micro kinematics a control law can run, chosen at run time by an integer ``kind``.

APPROX (0) is the paper's approximation of §1.1 (``micro_approx``, ``passes`` passes of the
link-angle recipe), EXACT (1) the trilateration of ``micro_exact`` (``passes`` unused). The
kernels here dispatch to the kernels of those modules with the same arguments, so a caller
kernel takes ``kind`` as data; an unknown kind returns False like any other failure.
"""

from __future__ import annotations

from mm_drake.jit import kernel
from mm_drake.kinematics.micro_approx import approx_jacobian, approx_tip_rates
from mm_drake.kinematics.micro_exact import exact_jacobian, exact_tip_rates

APPROX = 0
EXACT = 1
KINDS = {"approx": APPROX, "exact": EXACT}
"""The kind of each name of ``ImpedanceParams.kinematics``."""


def kind_of(name: str) -> int:
    """The kind named ``name`` ("approx" or "exact").

    Raises:
      ValueError: if the name is not one of KINDS.
    """
    if name not in KINDS:
        raise ValueError(f"kinematics = {name!r}: must be one of {tuple(KINDS)}")
    return KINDS[name]


@kernel
def tip_rates(kind, geometry, theta, theta_dot, passes, tip, tip_dot, jdot_theta_dot):
    """Tip [m], J theta_dot [m/s] and J_dot theta_dot [m/s^2] (3 each) by the kinematics
    ``kind`` (``approx_tip_rates`` or ``exact_tip_rates``); returns False where they fail."""
    if kind == APPROX:
        return approx_tip_rates(geometry, theta, theta_dot, passes, tip, tip_dot, jdot_theta_dot)
    if kind == EXACT:
        return exact_tip_rates(geometry, theta, theta_dot, tip, tip_dot, jdot_theta_dot)
    return False


@kernel
def jacobian(kind, geometry, theta, passes, tip, J):
    """Tip (3) [m] and J (9, row-major) [m/rad] by the kinematics ``kind`` (``approx_jacobian``
    or ``exact_jacobian``); returns False where they fail."""
    if kind == APPROX:
        return approx_jacobian(geometry, theta, passes, tip, J)
    if kind == EXACT:
        return exact_jacobian(geometry, theta, tip, J)
    return False
