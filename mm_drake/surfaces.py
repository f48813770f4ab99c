"""The work pieces' surfaces as the task planner knows them (paper §3.0: "by using the spring
constant and surface location information, it is simple to calculate the equilibrium point's
trajectory").

A tool path is a curve on the surface parametrised by arc length s [m], given by its start
point (surface coordinates u, v [m]) and a direction in the surface's tangent plane. Each
surface gives, along a straight leg in (u, v), the surface point c(s), its outward unit normal
n(s), and their first and second derivatives with respect to s, all in the world frame W.

Surface coordinates (consistent with ``mm_drake.models``' work pieces):
  flat_plate, burr_plate: plane z = z0 through ``position``; u along x_W, v along y_W.
  inclined_plate: the flat plane turned by ``incline_deg`` about the y_W axis through
    ``position``; u along the turned x axis, v along y_W.
  curved_surface: a cylinder of radius ``curvature_radius`` with its axis along y_W, its top
    line through ``position``; u is arc length around the axis (towards +x_W at the top),
    v along y_W.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from mm_drake.params import RobotParams, WorkpieceParams, validate


@dataclasses.dataclass(frozen=True)
class SurfaceSample:
    """Surface point, normal and their s-derivatives along a leg, W frame (m, -, 1/m ...)."""

    c: np.ndarray
    dc: np.ndarray
    ddc: np.ndarray
    n: np.ndarray
    dn: np.ndarray
    ddn: np.ndarray


def _rot_y(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


class Surface:
    """The top surface of one work piece, built from :class:`WorkpieceParams`."""

    def __init__(self, workpiece: WorkpieceParams):
        validate(workpiece, prefix="workpiece.")
        self.kind = workpiece.kind
        self._p0 = np.asarray(workpiece.position, dtype=float)
        self._radius = workpiece.curvature_radius
        if self.kind == "inclined_plate":
            self._R = _rot_y(math.radians(workpiece.incline_deg))
        else:
            self._R = np.eye(3)
        self._normal = self._R[:, 2].copy()
        self.flat = self.kind != "curved_surface"
        """True for the plates: along a leg only the point c moves (n, dc are constant)."""
        self._uv0 = np.zeros(3)  # (u, v, 0): the plane point's argument, rewritten each call

    def _plane_point(self, u: float, v: float) -> np.ndarray:
        # R.dot: the same BLAS product as R @ (bitwise), without the matmul ufunc's dispatch,
        # which costs some 15 us a planner tick inside the running diagram.
        uv0 = self._uv0
        uv0[0] = u
        uv0[1] = v
        return self._p0 + self._R.dot(uv0)

    def plate_point(self, uv0: np.ndarray, direction: np.ndarray, s: float) -> np.ndarray:
        """The point c of :meth:`sample` on a plate (``flat``), without its derivatives."""
        return self._plane_point(uv0[0] + s * float(direction[0]), uv0[1] + s * float(direction[1]))

    def sample(self, uv0: np.ndarray, direction: np.ndarray, s: float) -> SurfaceSample:
        """The surface along the leg (u, v) = uv0 + s * direction (direction a unit 2-vector)."""
        d0, d1 = float(direction[0]), float(direction[1])
        u, v = uv0[0] + s * d0, uv0[1] + s * d1
        zero = np.zeros(3)
        if self.flat:
            dc = self._R @ np.array([d0, d1, 0.0])
            c = self._plane_point(u, v)
            return SurfaceSample(c=c, dc=dc, ddc=zero, n=self._normal.copy(), dn=zero, ddn=zero)
        radius = self._radius
        phi = u / radius
        dphi = d0 / radius
        centre = self._p0 - np.array([0.0, 0.0, radius])
        n = np.array([math.sin(phi), 0.0, math.cos(phi)])
        dn = dphi * np.array([math.cos(phi), 0.0, -math.sin(phi)])
        ddn = -(dphi**2) * n
        c = centre + radius * n + np.array([0.0, v, 0.0])
        dc = radius * dn + np.array([0.0, d1, 0.0])
        ddc = radius * ddn
        return SurfaceSample(c=c, dc=dc, ddc=ddc, n=n, dn=dn, ddn=ddn)

    def point_and_normal(self, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Surface point and outward normal at surface coordinates uv, W frame."""
        sample = self.sample(np.asarray(uv, dtype=float), np.array([1.0, 0.0]), 0.0)
        return sample.c, sample.n


def uv_extent(workpiece: WorkpieceParams) -> tuple[float, float]:
    """(u_max, v_max), m: the top surface spans |u| <= u_max, |v| <= v_max in surface
    coordinates. The plates span plate_size about ``position``; the curved surface is
    plate_size[1] long and reachable from above over a quarter turn each side of its crest
    (u = radius * pi / 2, where its normal turns horizontal)."""
    size_u, size_v = workpiece.plate_size
    if workpiece.kind == "curved_surface":
        return 0.5 * math.pi * workpiece.curvature_radius, 0.5 * size_v
    return 0.5 * size_u, 0.5 * size_v


def contact_stiffness(robot: RobotParams) -> float:
    """k_e = (1/k_pad + 1/k_workpiece)^-1, N/m: the tool pad and the work piece in series, as
    Drake combines two point-contact stiffnesses."""
    return 1.0 / (1.0 / robot.tool.pad_stiffness + 1.0 / robot.workpiece.contact_stiffness)
