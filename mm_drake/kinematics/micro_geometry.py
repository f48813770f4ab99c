"""The micro manipulator's branch geometry (paper §1.1, Figures 3 and 4), in the micro frame M.

Branch k (k = 0, 1, 2 for x_M, y_M, z_M) moves the tip mainly along e_k:

    P_k(theta_k) = C_k + A_k (sin(theta_k) e_k + cos(theta_k) r_k)      [m]
    C_k          = -L_k e_k - A_k r_k                                     [m]

so P_k(0) = -L_k e_k and the tip sits at the origin of M when theta = 0. The arm turns about
the unit axis a_k = r_k x e_k through C_k (a positive theta_k moves P_k along +e_k).
The arm directions r_k are a design choice: the x and y arms hang from the flange side
(r = +z_M), the z arm lies along +x_M.

The kernels of ``micro_approx``, ``micro_exact`` and ``micro_ik`` take the geometry as the flat
MICRO_GEOMETRY vector (``mm_drake.layouts``), :attr:`MicroGeometry.vector`; vectors of a
branch are the rows of 3x3 row-major blocks. :func:`arm_end` is the arm-end law above, the one
every kernel uses.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from mm_drake.jit import kernel
from mm_drake.layouts import (
    MICRO_GEOMETRY,
    MICRO_GEOMETRY_A,
    MICRO_GEOMETRY_E,
    MICRO_GEOMETRY_PIVOT,
    MICRO_GEOMETRY_R,
)
from mm_drake.params import MicroParams

AXES = np.eye(3)
ARM_DIRECTIONS = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])


@kernel
def arm_end(geometry, k, theta_k, P, dP, ddP):
    """Arm end of branch k and its derivatives, written into row k of the 3x3 row-major P, dP,
    ddP (entries 3k..3k+2):

        P_k   = C_k + A_k (sin(theta_k) e_k + cos(theta_k) r_k)     [m]
        P'_k  = A_k (cos(theta_k) e_k - sin(theta_k) r_k)           [m/rad]
        P''_k = -(P_k - C_k)                                        [m/rad^2]
    """
    s, c = np.sin(theta_k), np.cos(theta_k)
    A = geometry[MICRO_GEOMETRY_A + k]
    for i in range(3):
        e = geometry[MICRO_GEOMETRY_E + 3 * k + i]
        r = geometry[MICRO_GEOMETRY_R + 3 * k + i]
        arm = A * (s * e + c * r)
        P[3 * k + i] = geometry[MICRO_GEOMETRY_PIVOT + 3 * k + i] + arm
        dP[3 * k + i] = A * (c * e - s * r)
        ddP[3 * k + i] = -arm


@kernel
def arm_ends(geometry, theta, P, dP, ddP):
    """:func:`arm_end` of the three branches at the joint angles theta (3) [rad]."""
    for k in range(3):
        arm_end(geometry, k, theta[k], P, dP, ddP)


def joint_vectors(value, name: str) -> np.ndarray:
    """``value`` as a new float array of shape (..., 3) (one or a batch of joint or tip
    vectors), C-contiguous and writable (the kernels' argument type).

    Raises:
      ValueError: naming ``name`` if the last dimension is not 3 or an entry is not finite.
    """
    array = np.array(value, dtype=float)
    if array.ndim == 0 or array.shape[-1] != 3:
        raise ValueError(f"{name}: expected shape (..., 3), got {array.shape}")
    if not np.isfinite(array).all():
        raise ValueError(f"{name} = {array.tolist()!r}: must be finite")
    return array


def joint_states(theta, theta_dot) -> tuple[np.ndarray, np.ndarray]:
    """(theta, theta_dot) validated (:func:`joint_vectors`) and broadcast to one shape
    (..., 3); theta_dot None is zero."""
    theta = joint_vectors(theta, "theta")
    if theta_dot is None:
        return theta, np.zeros_like(theta)
    theta_dot = joint_vectors(theta_dot, "theta_dot")
    if theta_dot.shape != theta.shape:
        shape = np.broadcast_shapes(theta.shape, theta_dot.shape)
        theta = np.array(np.broadcast_to(theta, shape))
        theta_dot = np.array(np.broadcast_to(theta_dot, shape))
    return theta, theta_dot


def one_configuration(theta, theta_dot) -> tuple[np.ndarray, np.ndarray]:
    """(theta, theta_dot) as two arrays of 3 finite floats.

    Raises:
      ValueError: naming the argument that is not 3 finite values.
    """
    pair = []
    for name, value in (("theta", theta), ("theta_dot", theta_dot)):
        array = joint_vectors(value, name)
        if array.shape != (3,):
            raise ValueError(f"{name}: expected shape (3,), got {array.shape}")
        pair.append(array)
    return pair[0], pair[1]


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
        """The geometry of ``micro``.

        Raises:
          TypeError: if ``micro`` is not a MicroParams.
          ValueError: naming its first bad field."""
        from mm_drake.params import validate

        if not isinstance(micro, MicroParams):
            raise TypeError(f"micro: must be a MicroParams, got {type(micro).__name__}")
        validate(micro, prefix="micro.")
        A = np.asarray(micro.arm_length, dtype=float)
        L = np.asarray(micro.link_length, dtype=float)
        e, r = AXES.copy(), ARM_DIRECTIONS.copy()
        axis = np.cross(r, e)
        pivot = -L[:, None] * e - A[:, None] * r
        return cls(A=A, L=L, e=e, r=r, axis=axis, pivot=pivot)

    @functools.cached_property
    def vector(self) -> np.ndarray:
        """The geometry as the kernels take it: the MICRO_GEOMETRY vector (A, L, e, r, axis,
        pivot; 42 entries)."""
        # concatenated, not MICRO_GEOMETRY.pack: pack starts from np.zeros, which the operation
        # counter replaces while it counts, and this property may first be read then
        fields = [np.asarray(getattr(self, name), dtype=float) for name in MICRO_GEOMETRY.names]
        vector = np.concatenate([field.reshape(-1) for field in fields])
        if vector.shape != (MICRO_GEOMETRY.size,):
            raise ValueError(
                f"MicroGeometry: {vector.size} entries, {MICRO_GEOMETRY.size} expected "
                f"({MICRO_GEOMETRY!r})"
            )
        return vector

    def arm_ends(self, theta: np.ndarray) -> np.ndarray:
        """P_k(theta_k) for k = 0..2 as rows of a (3, 3) array, m (:func:`arm_ends`).

        Raises:
          ValueError: if theta is not 3 finite angles.
        """
        return self._arm_ends(theta)[0]

    def arm_end_derivatives(self, theta: np.ndarray) -> np.ndarray:
        """dP_k/dtheta_k as rows of a (3, 3) array, m/rad (:func:`arm_ends`)."""
        return self._arm_ends(theta)[1]

    def _arm_ends(self, theta: np.ndarray) -> np.ndarray:
        theta = joint_vectors(theta, "theta")
        if theta.shape != (3,):
            raise ValueError(f"theta: expected shape (3,), got {theta.shape}")
        out = np.empty((3, 9))
        arm_ends(self.vector, theta, out[0], out[1], out[2])
        return out.reshape(3, 3, 3)


def check_geometry(geometry) -> None:
    """Refuses a ``geometry`` that is not a MicroGeometry.

    Raises:
      TypeError: naming the argument.
    """
    if not isinstance(geometry, MicroGeometry):
        raise TypeError(
            f"geometry: must be a MicroGeometry (MicroGeometry.from_params), got "
            f"{type(geometry).__name__}"
        )
