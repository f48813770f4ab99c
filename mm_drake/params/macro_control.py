"""Parameters of the macro arm's controllers (the macro-side blocks of the paper's Figure 9):
the macro trajectory generator, the macro inverse kinematics and the independent-joint servos.

The paper gives no numbers for these blocks: it says only that the macro servo is "a simple
position controller without feedback from the micro robot" (§3.0) and that the trajectory
generator keeps the micro "centered in its workspace" (§3.0); every value below is an
assumption with its reason.
Joint order: waist, shoulder, elbow, wrist roll, wrist pitch (as ``MacroParams``).
"""

import dataclasses

from mm_drake.params.base import NONNEGATIVE, param

_ASSUMED = "assumption: "


@dataclasses.dataclass
class JointServoParams:
    """Independent-joint PID servos of the macro (paper §1: "because of the high reduction ratios
    of the transmissions, independent joint control is adequate").

    Gains are motor-side, on the motor angle theta_m = N q, and act on the motor torque
    tau_m = tau / N, so the joint-side gain is K_joint = N^2 K_motor (see ``JointServos``).
    The values give a joint-side PD bandwidth near 8 Hz with a reflected inertia N^2 I_rotor of
    7.5 kg*m^2 (joints 1-3) and 0.3 kg*m^2 (joints 4-5) plus the link inertia.
    """

    period: float = param(
        1.0e-3,
        unit="s",
        upper=0.1,
        source=_ASSUMED + "1 kHz servo rate, typical for harmonic-drive arms and well above the "
        "8 Hz servo bandwidth; the paper gives no macro servo rate",
    )
    kp_motor: list[float] = param(
        [0.4, 0.4, 0.4, 0.12, 0.12],
        unit="N*m/rad",
        size=5,
        source=_ASSUMED + "motor-side stiffness; N^2 kp = 25 kN*m/rad on joints 1-3 "
        "(~8 Hz on ~10 kg*m^2) and 1.2 kN*m/rad on joints 4-5 (~8 Hz on ~0.45 kg*m^2)",
    )
    kd_motor: list[float] = param(
        [0.02, 0.02, 0.02, 0.006, 0.006],
        unit="N*m*s/rad",
        size=5,
        source=_ASSUMED + "motor-side damping; N^2 kd = 1250 / 60 N*m*s/rad, a PD damping "
        "ratio near 1 on the same inertias, tuned on the Drake plant so that the PID step "
        "overshoots less than 25 % (tests/systems/test_joint_servo.py)",
    )
    ki_motor: list[float] = param(
        [1.2, 1.2, 1.2, 0.36, 0.36],
        unit="N*m/(rad*s)",
        size=5,
        check=NONNEGATIVE,
        source=_ASSUMED + "integral gain ki = kp * 3 rad/s, a zero a decade below the PD "
        "bandwidth, to remove the static gravity error; 0 disables the integral action",
    )
    velocity_filter_hz: float = param(
        100.0,
        unit="Hz",
        check=NONNEGATIVE,
        source=_ASSUMED + "first-order low-pass on the velocity estimate in the D term: a "
        "decade above the 8 Hz servo bandwidth (4.6 deg of phase at 8 Hz); it removes the "
        "count-per-sample quantisation chatter at speed (0 disables the filter)",
    )
    integral_torque_limit: list[float] = param(
        [170.0, 200.0, 100.0, 20.0, 20.0],
        unit="N*m",
        size=5,
        check=NONNEGATIVE,
        source=_ASSUMED + "anti-windup bound on the integral torque K_i z, set by hand near "
        "the static gravity torque the integral supplies: 0.57, 0.44, 0.48, 0.31, 0.31 x "
        "MacroParams.effort_limit (which is the gravity torque at 2 g, so 1 g is 0.5 x); "
        "not derived from a formula",
    )


@dataclasses.dataclass
class MacroTrajectoryParams:
    """The macro trajectory generator: a receding-horizon QP over the macro's tool-space
    acceleration that keeps the micro at its workspace centre (paper §3.0, Figure 9).

    Cost per axis over the horizon k = 1..N (step = period):
      w_offset |X_R,k - x_ad,k|^2 + w_velocity |Xd_R,k - xd_ad,k|^2
        + w_effort |xdd_ad,k-1 - Xdd_0|^2,
    where X_R,k is the tool position extrapolated with the equilibrium point's velocity and
    acceleration (the feed-forward), so X_R,k - x_ad,k is the predicted micro offset; the last
    step is weighted by the infinite-horizon LQ cost-to-go instead (see
    ``mm_drake.systems.macro_trajectory``), which makes the short horizon act like an infinite
    one while no limit is active. With the defaults the LQ law is critically damped near
    10 rad/s (K = [95 1/s^2, 19 1/s]).
    """

    period: float = param(
        5.0e-3,
        unit="s",
        upper=0.1,
        source=_ASSUMED + "200 Hz: the macro's tool motion has a bandwidth of a few Hz, the "
        "micro takes the faster motion in between (§3.0: 'the quick reaction of the micro "
        "robot'); the paper gives no rate for this block",
    )
    horizon: int = param(
        5,
        unit="-",
        upper=200,
        source=_ASSUMED + "5 steps of 5 ms = 25 ms look-ahead, a 15-variable QP (5 per axis): "
        "the terminal LQ cost-to-go makes the first move that of the infinite horizon while "
        "no limit is active (the scenarios' case), and the applied move is projected onto the "
        "limits, so a longer look-ahead only refines the moves under saturation; it cost "
        "~12x more flops at 20 steps (the KKT factor grows as N^2), which a C31 cannot "
        "afford at 200 Hz (mm-drake partition)",
    )
    velocity_limit: float = param(
        0.5,
        unit="m/s",
        source=_ASSUMED + "per-axis tool-space speed limit of the macro; the paper gives no "
        "macro speed; 0.5 m/s keeps every joint below its velocity_limit "
        "(1.25 rad/s x 1 m reach, §1) with a margin for the Jacobian's spread",
    )
    acceleration_limit: float = param(
        2.0,
        unit="m/s^2",
        source=_ASSUMED + "per-axis tool-space acceleration limit; the macro is designed for "
        "'1g acceleration' with its payload (§1), 2 m/s^2 per axis stays below 1 g overall "
        "(2 sqrt(3) = 3.5 m/s^2) while leaving torque for gravity",
    )
    weight_offset: float = param(
        1.0e4,
        unit="1/m^2",
        source=_ASSUMED + "cost of the predicted micro offset; 1 mm costs as much as "
        "0.1 m/s^2 of extra effort at weight_effort",
    )
    weight_velocity: float = param(
        2.0e2,
        unit="s^2/m^2",
        source=_ASSUMED + "cost of the velocity mismatch with the tool; damps the centring",
    )
    weight_effort: float = param(
        1.0,
        unit="s^4/m^2",
        source=_ASSUMED + "cost of acceleration beyond the equilibrium point's feed-forward",
    )
    solver_tolerance: float = param(
        1.0e-8,
        unit="m/s^2",
        upper=1.0e-3,
        source=_ASSUMED + "OSQP absolute and relative tolerance; the applied move is then "
        "projected onto the limits, so they hold exactly",
    )
    max_iterations: int = param(
        25,
        unit="-",
        upper=100000,
        source=_ASSUMED + "cap on OSQP's ADMM iterations, a fixed real-time budget (early "
        "termination with warm start, Wang & Boyd 2010), equal to OSQP's default termination "
        "check interval so that one residual check is paid: with no limit active the warm "
        "start is exact; with limits active the projected first move is within 3.2e-3 m/s^2 "
        "of the converged one in a one-off study of 300 random saturated cases and within "
        "0.014 m/s^2 (0.7 % of the acceleration limit) in the worst case found; "
        "tests/systems/test_macro_trajectory.py checks 40 random cases against a 0.02 m/s^2 "
        "bound; 10 iterations gave 0.09 m/s^2 and missed an active velocity limit by "
        "0.01 m/s^2 in that study",
    )

    def _validate_extra(self, prefix: str) -> None:
        for name, top in (("horizon", 200), ("max_iterations", 100000)):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool):
                raise ValueError(f"{prefix}{name} = {value!r}: must be an int in [1, {top}]")


@dataclasses.dataclass
class MacroIkParams:
    """Inverse kinematics of the macro for a tool position and a tool-axis direction (5 DOF).

    ``method``: "closed_form" (default; paper §1: the macro's IK "is very similar to that of
    the PUMA robot" [4], i.e. closed form, ``MacroKinematics.ik_closed_form``) or "numeric"
    (bounded least squares, ``MacroKinematics.ik``: the general method, for a macro URDF
    without the PUMA-like layout; uses ``angle_tolerance`` and ``max_restarts``).
    """

    method: str = "closed_form"

    period: float = param(
        5.0e-3,
        unit="s",
        upper=0.1,
        source=_ASSUMED + "same rate as the trajectory generator that feeds it",
    )
    position_tolerance: float = param(
        1.0e-7,
        unit="m",
        upper=1.0e-3,
        source=_ASSUMED + "a tenth of the 1e-6 m that tests/kinematics/test_macro.py asks of "
        "IK then FK; for the closed form, how far outside the arm's reach a target is still "
        "accepted",
    )
    angle_tolerance: float = param(
        1.0e-7,
        unit="rad",
        upper=1.0e-2,
        source=_ASSUMED + "a tenth of the 1e-6 rad that tests/kinematics/test_macro.py asks of "
        "IK then FK",
    )
    max_restarts: int = param(
        8,
        unit="-",
        check=NONNEGATIVE,
        upper=100,
        source=_ASSUMED + "numeric method: extra starting points tried after the warm start "
        "fails, so a reachable target far from the guess is still found",
    )

    def _validate_extra(self, prefix: str) -> None:
        if self.method not in ("closed_form", "numeric"):
            raise ValueError(
                f"{prefix}method = {self.method!r}: must be 'closed_form' or 'numeric'"
            )
        if not isinstance(self.max_restarts, int) or isinstance(self.max_restarts, bool):
            raise ValueError(
                f"{prefix}max_restarts = {self.max_restarts!r}: must be an int in [0, 100]"
            )


@dataclasses.dataclass
class MacroControlParams:
    """Everything the macro's controllers need (the macro-side blocks of Figure 9)."""

    servo: JointServoParams = dataclasses.field(default_factory=JointServoParams)
    trajectory: MacroTrajectoryParams = dataclasses.field(default_factory=MacroTrajectoryParams)
    ik: MacroIkParams = dataclasses.field(default_factory=MacroIkParams)
