"""Macro arm kinematics on the controller side, with Pinocchio (paper §1, Figure 9).

The controller keeps its own model of the macro, built from the same URDF the plant loads:
forward kinematics of the micro frame M, its velocity and acceleration, the
Jacobian, and inverse kinematics for a position plus a tool-axis direction (5 DOF).

Frames: W world; F the macro flange (``flange`` in the URDF, z_F the approach axis); M the micro
frame, origin at the micro's workspace centre, rigidly at ``flange_to_centre`` along +z_F with
the axes of F (R_FM = I, MicroParams). Symbols: x_a = p_WM (the macro tip),
R = R_WM, the tool axis z_M = R_WM[:, 2].
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pinocchio as pin
import scipy.optimize

from mm_drake import URDF_DIR
from mm_drake.jit import kernel
from mm_drake.params.robot import MicroParams, RobotParams

MACRO_URDF = URDF_DIR / "macro" / "macro.urdf"
JOINT_NAMES = ("waist", "shoulder", "elbow", "wrist_roll", "wrist_pitch")
FLANGE_FRAME = "flange"
MICRO_FRAME = "micro_centre"
_WORLD_ALIGNED = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_NO_QDD = np.zeros(5)


def skew(w: np.ndarray) -> np.ndarray:
    """The matrix [w]x with [w]x v = w x v."""
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


@dataclasses.dataclass(frozen=True)
class MacroMotion:
    """Pose and motion of the micro frame M in W (all expressed in W, SI units).

    x_a (3) m, R_WM (3x3); xd_a (3) m/s, xdd_a (3) m/s^2 (classical acceleration of the
    origin of M); omega (3) rad/s, omega_dot (3) rad/s^2 (angular velocity and acceleration of
    M); R_dot = [omega]x R_WM, R_ddot = ([omega_dot]x + [omega]x^2) R_WM — the base-motion
    terms R', R'' of the micro dynamics (§1.2).
    """

    x_a: np.ndarray
    R_WM: np.ndarray
    xd_a: np.ndarray
    xdd_a: np.ndarray
    omega: np.ndarray
    omega_dot: np.ndarray
    R_dot: np.ndarray
    R_ddot: np.ndarray


_PUMA_JOINTS = ("JointModelRZ", "JointModelRY", "JointModelRY", "JointModelRX", "JointModelRY")
_STRUCTURE_TOLERANCE = 1e-9  # m or -, how exactly the URDF must match the closed form's layout
SINGULAR_RADIUS = 1e-9
"""Below this (m for the wrist centre's distance from the waist axis, - for sin q5) the closed
form is at a singularity: the free joint (waist, wrist roll) keeps its reference value."""
RATE_DAMPING = 1e-4
"""Damping eps of the closed-form joint rates' divisions, x / (x^2 + eps^2) for 1 / x, relative
to each divisor's scale (reach, l_1 l_2, 1): an error below 1e-6 relative where the divisor is
above a tenth of its scale, a finite gain of at most 1 / (2 eps) at the singularity."""


@dataclasses.dataclass(frozen=True)
class PumaGeometry:
    """The lengths of the closed-form IK (models/macro.py's layout), m: shoulder height h,
    upper arm l_1, forearm l_2 (elbow to wrist centre) and the wrist centre to M distance
    ``reach`` = wrist_to_flange + flange_to_centre along the hand's x axis (= z_M)."""

    h: float
    l1: float
    l2: float
    reach: float

    def vector(self) -> np.ndarray:
        """(h, l_1, l_2, reach) as the closed-form kernels take it (PUMA_H, ... offsets)."""
        return np.array([self.h, self.l1, self.l2, self.reach])


def _puma_geometry(model: pin.Model, frame_id: int) -> PumaGeometry | None:
    """The lengths if the model has the PUMA-like layout of models/macro.py (joint axes z, y, y,
    x, y, parallel joint frames, shoulder offset cancelled at the elbow, the wrist axes meeting,
    z_M along the hand's x axis through the wrist centre), else None."""
    kinds = tuple(joint.shortname() for joint in model.joints[1:])
    if kinds != _PUMA_JOINTS:
        return None
    p = [np.array(model.jointPlacements[k].translation) for k in range(1, 6)]
    rotations = [np.array(model.jointPlacements[k].rotation) for k in range(1, 6)]
    frame = model.frames[frame_id]
    tol = _STRUCTURE_TOLERANCE
    checks = [
        all(np.max(np.abs(r - np.eye(3))) <= tol for r in rotations),
        np.max(np.abs(p[0])) <= tol,
        abs(p[1][0]) <= tol and abs(p[2][0]) <= tol and abs(p[1][1] + p[2][1]) <= tol,
        np.max(np.abs(p[3][1:])) <= tol and np.max(np.abs(p[4][1:])) <= tol,
        frame.parentJoint == 5,
        np.max(np.abs(frame.placement.translation[1:])) <= tol,
        np.max(np.abs(frame.placement.rotation[:, 2] - [1.0, 0.0, 0.0])) <= tol,
    ]
    if not all(checks):
        return None
    return PumaGeometry(
        h=float(p[1][2]),
        l1=float(p[2][2]),
        l2=float(p[3][0] + p[4][0]),
        reach=float(frame.placement.translation[0]),
    )


PUMA_H, PUMA_L1, PUMA_L2, PUMA_REACH = range(4)
"""Offsets of h, l_1, l_2, reach in the geometry vector the closed-form kernels take
(:meth:`PumaGeometry.vector`)."""
NUM_BRANCHES = 8
NUM_JOINTS = 5


@kernel
def wrap_angle(angle, lower):
    """angle + 2 pi k in [lower, lower + 2 pi)."""
    while angle < lower:
        angle = angle + 2.0 * np.pi
    while angle >= lower + 2.0 * np.pi:
        angle = angle - 2.0 * np.pi
    return angle


@kernel
def closed_form_branches(geometry, x_a, o_d, q_near, branches):
    """The eight IK branches (waist front/back x elbow up/down x wrist flip) of the PUMA-like
    macro for the origin x_a of M and its z axis o_d (unit), written into ``branches`` (40: 8
    rows of 5 joint angles, rad); returns how far (m) the wrist centre is outside the arm's
    reach (0 when reachable; the branches then stretch or fold the arm fully).

    ``geometry`` is :meth:`PumaGeometry.vector` (h, l_1, l_2, reach; m).

    Equations (models/macro.py's frames; c, s = cos, sin; q_23 = q_2 + q_3):
      wrist centre    p = x_a - reach o_d
      waist           q_1 = atan2(p_y, p_x), r = rho  or  q_1 = atan2(-p_y, -p_x), r = -rho
                      (rho = |p_xy|; at rho = 0 the waist keeps q_near_1)
      arm plane       r = l_1 s_2 + l_2 c_23,   z = p_z - h = l_1 c_2 - l_2 s_23
      elbow           c_g = (r^2 + z^2 - l_1^2 - l_2^2) / (2 l_1 l_2),  g = -/+ atan2(s_g, c_g)
                      q_3 = -g - pi/2,  q_2 = pi/2 - atan2(z, r) + atan2(l_2 s_g, l_1 + l_2 c_g)
      wrist           u = R_y(q_23)^T R_z(q_1)^T o_d = (c_5, s_4 s_5, -c_4 s_5):
                      q_5 = +/- atan2(|u_yz|, u_x),  q_4 = atan2(+/-u_y, -/+u_z)
                      (at |u_yz| = 0 the roll keeps q_near_4)
    Rows in the order back (no, yes) x elbow sign (-1, +1) x wrist flip (no, yes). Angles are
    wrapped into the joint limits by :func:`nearest_branch`.
    """
    h, l1, l2, reach = geometry[PUMA_H], geometry[PUMA_L1], geometry[PUMA_L2], geometry[PUMA_REACH]
    px = x_a[0] - reach * o_d[0]
    py = x_a[1] - reach * o_d[1]
    pz = x_a[2] - reach * o_d[2]
    rho = np.sqrt(px * px + py * py)
    if rho > SINGULAR_RADIUS:
        waist = np.arctan2(py, px)
        c1, s1 = px / rho, py / rho
    else:
        waist = q_near[0]
        c1, s1 = np.cos(waist), np.sin(waist)
    z = pz - h
    distance = np.sqrt(rho * rho + z * z)
    outside = max(max(distance - (l1 + l2), abs(l1 - l2) - distance), 0.0)
    c_g = (rho * rho + z * z - (l1 * l1 + l2 * l2)) / (2.0 * l1 * l2)
    c_g = min(max(c_g, -1.0), 1.0)
    s_g = np.sqrt(1.0 - c_g * c_g)
    # Waist-frame direction of o_d (front branch); the back branch negates its x and y.
    a_front = c1 * o_d[0] + s1 * o_d[1]
    b_front = c1 * o_d[1] - s1 * o_d[0]
    elevation = np.arctan2(z, rho)
    gamma = np.arctan2(s_g, c_g)
    lean = np.arctan2(l2 * s_g, l1 + l2 * c_g)
    row = 0
    for back in range(2):
        if back:
            q1, a, b = waist + np.pi, -a_front, -b_front
            # atan2(z, -rho) = pi - atan2(z, rho).
            plane = np.pi - elevation
        else:
            q1, a, b = waist, a_front, b_front
            plane = elevation
        for elbow in range(2):
            sign = 2.0 * elbow - 1.0
            q3 = sign * -gamma - 0.5 * np.pi
            q2 = 0.5 * np.pi - plane + sign * lean
            q23 = q2 + q3
            c23, s23 = np.cos(q23), np.sin(q23)
            ux = c23 * a - s23 * o_d[2]
            uy = b
            uz = s23 * a + c23 * o_d[2]
            s5 = np.sqrt(uy * uy + uz * uz)
            pitch = np.arctan2(s5, ux)
            roll = np.arctan2(uy, -uz) if s5 > SINGULAR_RADIUS else q_near[3]
            for flip in range(2):
                branches[row * NUM_JOINTS + 0] = q1
                branches[row * NUM_JOINTS + 1] = q2
                branches[row * NUM_JOINTS + 2] = q3
                branches[row * NUM_JOINTS + 3] = roll + np.pi if flip else roll
                branches[row * NUM_JOINTS + 4] = -pitch if flip else pitch
                row += 1
    return outside


@kernel
def nearest_branch(branches, q_near, lower, upper, q):
    """Wraps every angle of ``branches`` (40, from :func:`closed_form_branches`) into
    [lower, lower + 2 pi) in place and writes into ``q`` (5) the branch inside [lower, upper]
    nearest to q_near in the sum of squared joint differences.

    Returns:
      (row of that branch, or -1 when none fits; the smallest amount, rad, by which a branch
      exceeds the limits, 0 if one fits).
    """
    best, best_distance, least_excess = -1, np.inf, np.inf
    for row in range(NUM_BRANCHES):
        excess = 0.0
        for k in range(NUM_JOINTS):
            angle = wrap_angle(branches[row * NUM_JOINTS + k], lower[k])
            branches[row * NUM_JOINTS + k] = angle
            excess = max(excess, angle - upper[k])
        least_excess = min(least_excess, excess)
        if excess > 0.0:
            continue
        distance = 0.0
        for k in range(NUM_JOINTS):
            delta = branches[row * NUM_JOINTS + k] - q_near[k]
            distance = distance + delta * delta
        if distance < best_distance:
            best, best_distance = row, distance
    if best >= 0:
        for k in range(NUM_JOINTS):
            q[k] = branches[best * NUM_JOINTS + k]
    return best, least_excess


@kernel
def damped_inverse(x, scale):
    """1 / x, damped near 0: x / (x^2 + (RATE_DAMPING scale)^2)."""
    return x / (x * x + (RATE_DAMPING * scale) * (RATE_DAMPING * scale))


@kernel
def closed_form_rates(geometry, q, xd_a, rates):
    """Joint rates (5, written into ``rates``, rad/s) that move the origin of M at xd_a
    (3, m/s) with z_M held fixed (5 DOF, exact); ``geometry`` as :func:`closed_form_branches`.

    With z_M fixed the wrist centre moves with M: R_z(q_1)^T xd_a = (v_x, v_y, v_z) with
      v_y = r q1',  [v_x; v_z] = [[l_1 c_2 - l_2 s_23, -l_2 s_23], [-l_1 s_2 - l_2 c_23,
      -l_2 c_23]] [q2'; q3']  (determinant -l_1 l_2 c_3),
    and the hand holds z_M: u = (c_5, s_4 s_5, -c_4 s_5) changes as u' = u x w with
      w = R_03^T omega_03 = (-q1' s_23, q23', q1' c_23), so q5' = -u_x' / s_5 and
      q4' = (c_4 u_y' + s_4 u_z') / s_5.
    The three divisions (by r, c_3, s_5: the waist, elbow and wrist singularities) are damped
    (RATE_DAMPING).
    """
    l1, l2 = geometry[PUMA_L1], geometry[PUMA_L2]
    c1, s1 = np.cos(q[0]), np.sin(q[0])
    c2, s2 = np.cos(q[1]), np.sin(q[1])
    q23 = q[1] + q[2]
    c23, s23 = np.cos(q23), np.sin(q23)
    c4, s4 = np.cos(q[3]), np.sin(q[3])
    c5, s5 = np.cos(q[4]), np.sin(q[4])
    vx = c1 * xd_a[0] + s1 * xd_a[1]
    vy = c1 * xd_a[1] - s1 * xd_a[0]
    vz = xd_a[2]
    r = l1 * s2 + l2 * c23
    q1d = vy * damped_inverse(r, l1 + l2)
    inverse_det = -damped_inverse(l1 * l2 * (c2 * c23 + s2 * s23), l1 * l2)
    q2d = inverse_det * (-l2 * c23 * vx + l2 * s23 * vz)
    q3d = inverse_det * ((l1 * s2 + l2 * c23) * vx + (l1 * c2 - l2 * s23) * vz)
    w0, w1, w2 = -q1d * s23, q2d + q3d, q1d * c23
    ux, uy, uz = c5, s4 * s5, -c4 * s5
    ux_dot = uy * w2 - uz * w1
    uy_dot = uz * w0 - ux * w2
    uz_dot = ux * w1 - uy * w0
    inverse_s5 = damped_inverse(s5, 1.0)
    rates[0] = q1d
    rates[1] = q2d
    rates[2] = q3d
    rates[3] = (c4 * uy_dot + s4 * uz_dot) * inverse_s5
    rates[4] = -ux_dot * inverse_s5


class MacroKinematics:
    """Pinocchio model of the macro with the micro frame M added at the workspace centre.

    Args:
      urdf: path of the macro URDF (default: the committed ``urdf/macro/macro.urdf``), or its
        text when ``urdf_is_text`` is true.
      flange_to_centre: distance from the flange to the workspace centre along +z_F, m
        (MicroParams.flange_to_centre).

    Joint order (5): waist, shoulder, elbow, wrist roll, wrist pitch. Joint limits are read
    from the URDF.
    """

    def __init__(
        self,
        urdf: str | Path = MACRO_URDF,
        flange_to_centre: float = MicroParams().flange_to_centre,
        *,
        urdf_is_text: bool = False,
    ) -> None:
        if not isinstance(urdf, str | Path):
            raise TypeError(f"urdf: must be a path or URDF text (str), got {urdf!r}")
        if isinstance(flange_to_centre, bool) or not isinstance(
            flange_to_centre, int | float | np.integer | np.floating
        ):
            raise TypeError(f"flange_to_centre: must be a number (m), got {flange_to_centre!r}")
        if not np.isfinite(flange_to_centre) or not flange_to_centre > 0.0:
            raise ValueError(f"flange_to_centre = {flange_to_centre!r}: must be in (0, inf) m")
        if not urdf_is_text and not Path(urdf).is_file():
            raise ValueError(f"urdf {urdf}: no such file")
        try:
            if urdf_is_text:
                self.model = pin.buildModelFromXML(str(urdf))
            else:
                self.model = pin.buildModelFromUrdf(str(urdf))
        except (RuntimeError, ValueError) as error:
            what = "the URDF text" if urdf_is_text else str(urdf)
            raise ValueError(f"urdf: {what} is not a valid URDF ({error})") from None
        names = tuple(self.model.names)[1:]
        if names != JOINT_NAMES or self.model.nq != 5 or self.model.nv != 5:
            raise ValueError(f"macro URDF joints {names}: expected the 5 revolute {JOINT_NAMES}")
        flange = self.model.getFrameId(FLANGE_FRAME)
        if flange >= len(self.model.frames):
            raise ValueError(f"macro URDF has no frame {FLANGE_FRAME!r}")
        parent = self.model.frames[flange]
        X_FM = pin.SE3(np.eye(3), np.array([0.0, 0.0, flange_to_centre]))
        self.frame_id = self.model.addFrame(
            pin.Frame(
                MICRO_FRAME,
                parent.parentJoint,
                flange,
                parent.placement * X_FM,
                pin.FrameType.OP_FRAME,
            )
        )
        self.data = self.model.createData()
        self.lower = np.array(self.model.lowerPositionLimit)
        self.upper = np.array(self.model.upperPositionLimit)
        self.flange_to_centre = flange_to_centre
        self.puma = _puma_geometry(self.model, self.frame_id)

    @classmethod
    def from_params(cls, params: RobotParams) -> MacroKinematics:
        """The model generated from ``params`` (same text the plant parses).

        Raises:
          TypeError: if ``params`` is not a RobotParams.
          ValueError: naming its first bad field."""
        from mm_drake.models.macro import macro_urdf
        from mm_drake.params import validate

        if not isinstance(params, RobotParams):
            raise TypeError(f"params: must be a RobotParams, got {type(params).__name__}")
        validate(params, prefix="robot.")

        return cls(macro_urdf(params.macro), params.micro.flange_to_centre, urdf_is_text=True)

    def _check_q(self, q: np.ndarray, name: str = "q") -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.shape != (5,) or not np.all(np.isfinite(q)):
            raise ValueError(f"{name} = {q!r}: must be 5 finite joint values")
        return q

    def fk(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(x_a, R_WM): position (3) m of the workspace centre in W and rotation M -> W."""
        q = self._check_q(q)
        pin.framesForwardKinematics(self.model, self.data, q)
        placement = self.data.oMf[self.frame_id]
        return placement.translation.copy(), placement.rotation.copy()

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """6x5 Jacobian of M: [xd_a; omega] = J q_dot, both expressed in W (Pinocchio order,
        linear rows first)."""
        q = self._check_q(q)
        return pin.computeFrameJacobian(self.model, self.data, q, self.frame_id, _WORLD_ALIGNED)

    def velocity_terms(
        self, q: np.ndarray, q_dot: np.ndarray
    ) -> tuple[pin.SE3, pin.Motion, pin.Motion, np.ndarray]:
        """One Pinocchio pass at (q, q'), for checked float arrays: the pose of M in W, its
        spatial velocity (linear: xd_a, angular: omega), its classical acceleration with
        q'' = 0 (the velocity-product part J' q'), all expressed in W, and the 6x5 Jacobian J
        (linear rows first, LOCAL_WORLD_ALIGNED) from the same placements; the acceleration for
        any q'' is then J q'' + J' q'."""
        model, data, frame = self.model, self.data, self.frame_id
        pin.forwardKinematics(model, data, q, q_dot, _NO_QDD)
        # The one frame's placement (oMi[parent] * placement, returned): the other frames'
        # are not read, and the velocity, acceleration and Jacobian below take M's pose from
        # oMi and the frame's placement themselves.
        placement = pin.updateFramePlacement(model, data, frame)
        pin.computeJointJacobians(model, data)
        return (
            placement,
            pin.getFrameVelocity(model, data, frame, _WORLD_ALIGNED),
            pin.getFrameClassicalAcceleration(model, data, frame, _WORLD_ALIGNED),
            pin.getFrameJacobian(model, data, frame, _WORLD_ALIGNED),
        )

    def motion(self, q: np.ndarray, q_dot: np.ndarray, q_ddot: np.ndarray) -> MacroMotion:
        """Pose, velocity and acceleration of M from the joint motion (q, q', q''):
        the classical acceleration J q'' + J' q' from :meth:`velocity_terms`."""
        q = self._check_q(q)
        q_dot = self._check_q(q_dot, "q_dot")
        q_ddot = self._check_q(q_ddot, "q_ddot")
        placement, velocity, bias, jacobian = self.velocity_terms(q, q_dot)
        rotation = placement.rotation.copy()
        acceleration = jacobian @ q_ddot
        omega, omega_dot = velocity.angular.copy(), bias.angular + acceleration[3:]
        return MacroMotion(
            x_a=placement.translation.copy(),
            R_WM=rotation,
            xd_a=velocity.linear.copy(),
            xdd_a=bias.linear + acceleration[:3],
            omega=omega,
            omega_dot=omega_dot,
            R_dot=skew(omega) @ rotation,
            R_ddot=(skew(omega_dot) + skew(omega) @ skew(omega)) @ rotation,
        )

    def pose_error(
        self, q: np.ndarray, x_a_target: np.ndarray, o_d: np.ndarray
    ) -> tuple[float, float]:
        """(|x_a(q) - x_a_target| in m, angle between z_M(q) and o_d in rad)."""
        x_a, rotation = self.fk(q)
        z = rotation[:, 2]
        angle = float(np.arctan2(np.linalg.norm(np.cross(z, o_d)), z @ o_d))
        return float(np.linalg.norm(x_a - x_a_target)), angle

    def _residual(self, q: np.ndarray, x_a_target: np.ndarray, o_d: np.ndarray) -> np.ndarray:
        x_a, rotation = self.fk(q)
        return np.concatenate([x_a - x_a_target, rotation[:, 2] - o_d])

    def _residual_jacobian(self, q: np.ndarray, *_: np.ndarray) -> np.ndarray:
        jac = self.jacobian(q)
        z = self.data.oMf[self.frame_id].rotation[:, 2]
        # d z_M / dt = omega x z_M = -[z_M]x omega.
        return np.vstack([jac[:3], -skew(z) @ jac[3:]])

    def _check_target(self, x_a_target: np.ndarray, o_d: np.ndarray) -> tuple:
        x_a_target = np.asarray(x_a_target, dtype=float)
        o_d = np.asarray(o_d, dtype=float)
        if x_a_target.shape != (3,) or not np.all(np.isfinite(x_a_target)):
            raise ValueError(f"x_a_target = {x_a_target!r}: must be 3 finite numbers, m")
        norm = np.linalg.norm(o_d) if o_d.shape == (3,) else np.nan
        if not np.isfinite(norm) or norm < 1e-9:
            raise ValueError(f"o_d = {o_d!r}: must be a finite non-zero 3-vector")
        return x_a_target, o_d / norm

    def _require_puma(self) -> PumaGeometry:
        if self.puma is None:
            raise ValueError(
                "closed-form macro IK: the URDF does not have the PUMA-like layout of "
                "mm_drake/models/macro.py; use MacroKinematics.ik"
            )
        return self.puma

    def ik_closed_form(
        self,
        x_a_target: np.ndarray,
        o_d: np.ndarray,
        q_near: np.ndarray,
        *,
        reach_tolerance: float = 1e-9,
    ) -> np.ndarray:
        """Joints q (5) inside the URDF's limits with x_a(q) = x_a_target and z_M(q) = o_d, in
        closed form (paper §1: "very similar to that of the PUMA robot" [4]).

        All eight branches (:func:`closed_form_branches`: waist front/back, elbow up/down,
        wrist flipped or not), the one inside the joint limits nearest to ``q_near`` (the
        previous solution) is returned (:func:`nearest_branch`). At the waist singularity
        (wrist centre on the waist axis) and the wrist singularity (z_M along the forearm) the
        free joint keeps its value in q_near.

        Args:
          x_a_target: desired origin of M in W, m.
          o_d: desired z_M (tool axis) in W, normalised here.
          q_near: reference joints, rad (the branch choice; any finite values).
          reach_tolerance: how far (m) outside the reach a target is still accepted (then on
            the boundary).

        Raises:
          ValueError: on bad inputs, a model without the PUMA-like layout, or an unreachable
            target, saying how far the wrist centre is outside the reach (m) and how far the
            nearest branch is beyond the joint limits (rad).
        """
        geometry = self._require_puma()
        x_a_target, o_d = self._check_target(x_a_target, o_d)
        q_near = self._check_q(q_near, "q_near")
        branches = np.empty(NUM_BRANCHES * NUM_JOINTS)
        q = np.empty(NUM_JOINTS)
        outside = closed_form_branches(geometry.vector(), x_a_target, o_d, q_near, branches)
        row, excess = nearest_branch(branches, q_near, self.lower, self.upper, q)
        if row < 0 or outside > reach_tolerance:
            raise ValueError(
                f"macro closed-form IK: target x_a = {x_a_target.tolist()} m, o_d = "
                f"{o_d.tolist()} is unreachable: {outside:.3g} m and {excess:.3g} rad away "
                f"(wrist centre outside the reach by {outside:.3g} m; the nearest branch "
                f"beyond the joint limits by {excess:.3g} rad)"
            )
        return np.clip(q, self.lower, self.upper)

    def joint_rates_closed_form(self, q: np.ndarray, xd_a: np.ndarray) -> np.ndarray:
        """q_dot (5) rad/s that moves the origin of M at xd_a (3, m/s) with z_M held
        (:func:`closed_form_rates`; the exact solution of [J_v; -[z_M]x J_w] q_dot =
        [xd_a; 0] away from singularities, damped near them)."""
        geometry = self._require_puma()
        q = self._check_q(q)
        xd_a = np.asarray(xd_a, dtype=float)
        if xd_a.shape != (3,) or not np.all(np.isfinite(xd_a)):
            raise ValueError(f"xd_a = {xd_a!r}: must be 3 finite numbers, m/s")
        rates = np.empty(NUM_JOINTS)
        closed_form_rates(geometry.vector(), q, xd_a, rates)
        return rates

    def ik(
        self,
        x_a_target: np.ndarray,
        o_d: np.ndarray,
        q_guess: np.ndarray,
        *,
        position_tolerance: float = 1e-7,
        angle_tolerance: float = 1e-7,
        max_restarts: int = 8,
    ) -> np.ndarray:
        """Joints q (5) inside the URDF's limits with x_a(q) = x_a_target and z_M(q) = o_d.

        Bounded least squares (trust-region reflective) on r(q) = [x_a(q) - x_a_target,
        z_M(q) - o_d] with the Pinocchio Jacobian, started at q_guess, then (if that fails)
        from up to ``max_restarts`` fixed pseudo-random joint vectors inside the limits.

        Args:
          x_a_target: desired position of the workspace centre in W, m.
          o_d: desired tool-axis direction in W (normalised here).
          q_guess: starting joints, rad (clipped into the limits).

        Raises:
          ValueError: on a non-finite input or a zero o_d, and when the target is unreachable,
            saying how far the closest pose found is (m and rad).
        """
        x_a_target, o_d = self._check_target(x_a_target, o_d)
        q_guess = np.clip(self._check_q(q_guess, "q_guess"), self.lower, self.upper)
        rng = np.random.default_rng(0)
        starts = [q_guess] + [rng.uniform(self.lower, self.upper) for _ in range(max_restarts)]
        best, best_error = q_guess, (np.inf, np.inf)
        for start in starts:
            solution = scipy.optimize.least_squares(
                self._residual,
                start,
                jac=self._residual_jacobian,
                bounds=(self.lower, self.upper),
                method="trf",
                args=(x_a_target, o_d),
                xtol=1e-15,
                ftol=1e-15,
                gtol=1e-15,
                max_nfev=100,
            )
            q = np.clip(solution.x, self.lower, self.upper)
            error = self.pose_error(q, x_a_target, o_d)
            if error[0] <= position_tolerance and error[1] <= angle_tolerance:
                return q
            if error[0] + error[1] < best_error[0] + best_error[1]:
                best, best_error = q, error
        raise ValueError(
            f"macro IK: target x_a = {x_a_target.tolist()} m, o_d = {o_d.tolist()} is "
            f"unreachable within the joint limits: the closest pose found is "
            f"{best_error[0]:.3g} m and {best_error[1]:.3g} rad away (q = {best.tolist()})"
        )
