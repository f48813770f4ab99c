"""Macro arm kinematics on the controller side, with Pinocchio (paper §1, Figure 9).

The controller keeps its own model of the macro, built from the same URDF the plant loads
(DESIGN §2): forward kinematics of the micro frame M, its velocity and acceleration, the
Jacobian, and inverse kinematics for a position plus a tool-axis direction (5 DOF).

Frames: W world; F the macro flange (``flange`` in the URDF, z_F the approach axis); M the micro
frame, origin at the micro's workspace centre, rigidly at ``flange_to_centre`` along +z_F with
the axes of F (R_FM = I, MicroParams). Symbols (DESIGN.md): x_a = p_WM (the macro tip),
R = R_WM, the tool axis z_M = R_WM[:, 2].
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pinocchio as pin
import scipy.optimize

from mm_drake import URDF_DIR
from mm_drake.params.robot import MicroParams, RobotParams

MACRO_URDF = URDF_DIR / "macro" / "macro.urdf"
JOINT_NAMES = ("waist", "shoulder", "elbow", "wrist_roll", "wrist_pitch")
FLANGE_FRAME = "flange"
MICRO_FRAME = "micro_centre"
_WORLD_ALIGNED = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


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
        if not np.isfinite(flange_to_centre) or not flange_to_centre > 0.0:
            raise ValueError(f"flange_to_centre = {flange_to_centre!r}: must be in (0, inf) m")
        if urdf_is_text:
            self.model = pin.buildModelFromXML(str(urdf))
        else:
            self.model = pin.buildModelFromUrdf(str(urdf))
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

    @classmethod
    def from_params(cls, params: RobotParams) -> MacroKinematics:
        """The model generated from ``params`` (same text the plant parses)."""
        from mm_drake.models.macro import macro_urdf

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

    def motion(self, q: np.ndarray, q_dot: np.ndarray, q_ddot: np.ndarray) -> MacroMotion:
        """Pose, velocity and acceleration of M from the joint motion (q, q', q'')."""
        q = self._check_q(q)
        q_dot = self._check_q(q_dot, "q_dot")
        q_ddot = self._check_q(q_ddot, "q_ddot")
        pin.forwardKinematics(self.model, self.data, q, q_dot, q_ddot)
        pin.updateFramePlacements(self.model, self.data)
        placement = self.data.oMf[self.frame_id]
        velocity = pin.getFrameVelocity(self.model, self.data, self.frame_id, _WORLD_ALIGNED)
        accel = pin.getFrameClassicalAcceleration(
            self.model, self.data, self.frame_id, _WORLD_ALIGNED
        )
        rotation = placement.rotation.copy()
        omega, omega_dot = velocity.angular.copy(), accel.angular.copy()
        return MacroMotion(
            x_a=placement.translation.copy(),
            R_WM=rotation,
            xd_a=velocity.linear.copy(),
            xdd_a=accel.linear.copy(),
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
        x_a_target = np.asarray(x_a_target, dtype=float)
        o_d = np.asarray(o_d, dtype=float)
        if x_a_target.shape != (3,) or not np.all(np.isfinite(x_a_target)):
            raise ValueError(f"x_a_target = {x_a_target!r}: must be 3 finite numbers, m")
        norm = np.linalg.norm(o_d) if o_d.shape == (3,) else np.nan
        if not np.isfinite(norm) or norm < 1e-9:
            raise ValueError(f"o_d = {o_d!r}: must be a finite non-zero 3-vector")
        o_d = o_d / norm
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
