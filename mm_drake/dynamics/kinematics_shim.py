"""Temporary bridge from the impedance kernels to the micro kinematics of today's Python
modules, under the kernel signatures the kinematics modules are taking:

    tip_rates(kind, geometry, theta, theta_dot, passes, tip, tip_dot, jdot_theta_dot) -> bool
    jacobian(kind, geometry, theta, passes, tip, J) -> bool

(kind KIND_APPROX or KIND_EXACT, geometry the flat MICRO_GEOMETRY vector, J row-major, False
when the configuration cannot be solved). Compiled, each leaves numba for the Python
kinematics (``numba.objmode``); interpreted (the operation counter), it runs them on the
counting scalars. To be replaced by the kinematics kernels themselves.
"""

from __future__ import annotations

import numba
import numpy as np

from mm_drake.jit import kernel
from mm_drake.kinematics import micro_approx, micro_exact
from mm_drake.kinematics.micro_geometry import MicroGeometry
from mm_drake.layouts import MICRO_GEOMETRY

KIND_APPROX = 0
KIND_EXACT = 1
KINDS = {"approx": KIND_APPROX, "exact": KIND_EXACT}
"""ImpedanceParams.kinematics -> kind."""


def geometry_vector(geometry: MicroGeometry) -> np.ndarray:
    """``geometry`` as the flat MICRO_GEOMETRY vector."""
    return MICRO_GEOMETRY.pack(
        A=geometry.A,
        L=geometry.L,
        e=geometry.e,
        r=geometry.r,
        axis=geometry.axis,
        pivot=geometry.pivot,
    )


_GEOMETRIES: dict[bytes, tuple[MicroGeometry, tuple]] = {}


def _geometry(vector: np.ndarray) -> tuple[MicroGeometry, tuple]:
    key = np.asarray(vector, dtype=float).tobytes()
    if key not in _GEOMETRIES:
        fields = MICRO_GEOMETRY.unpack(np.asarray(vector, dtype=float))
        geometry = MicroGeometry(
            **{name: np.array(value).reshape(3, -1).squeeze() for name, value in fields.items()}
        )
        _GEOMETRIES[key] = (geometry, micro_approx._constants(geometry))
    return _GEOMETRIES[key]


def _python_kinematics(kind, geometry, theta, theta_dot, passes, tip, tip_dot, rates, J) -> bool:
    shape, constants = _geometry(geometry)
    try:
        if theta.dtype == object or J is not None:
            module = micro_exact if kind == KIND_EXACT else micro_approx
            extra = () if kind == KIND_EXACT else (int(passes),)
            state = module.evaluate(shape, theta, theta_dot, *extra)
            tip[:] = state.tip
            if J is not None:
                J[:] = state.J.reshape(-1)
                return bool(np.isfinite(state.J).all())
            tip_dot[:] = state.tip_dot
            rates[:] = state.J_dot @ theta_dot
            return True
        if kind == KIND_EXACT:
            values = micro_exact.tip_rates(shape, theta.tolist(), theta_dot.tolist())
        else:
            values = micro_approx.tip_rates(
                constants, theta.tolist(), theta_dot.tolist(), int(passes)
            )
    except ValueError:
        return False
    tip[:], tip_dot[:], rates[:] = values
    return bool(np.isfinite(tip).all() and np.isfinite(rates).all())


@kernel
def tip_rates(kind, geometry, theta, theta_dot, passes, tip, tip_dot, jdot_theta_dot) -> bool:
    """tip X(theta) [m], tip_dot = J theta_dot [m/s] and J_dot theta_dot [m/s^2] in M."""
    with numba.objmode(ok="boolean"):
        ok = _python_kinematics(
            kind, geometry, theta, theta_dot, passes, tip, tip_dot, jdot_theta_dot, None
        )
    return ok


@kernel
def jacobian(kind, geometry, theta, passes, tip, J) -> bool:
    """tip X(theta) [m] and J = dX/dtheta [m/rad], row-major."""
    with numba.objmode(ok="boolean"):
        ok = _python_kinematics(kind, geometry, theta, None, passes, tip, None, None, J)
    return ok
