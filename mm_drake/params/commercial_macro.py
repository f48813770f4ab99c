"""Parameters of a commercial robot used as the macro (``mm_drake.systems.commercial_macro``):
what its real-time interface offers (the command period, the latency, the position loop's
bandwidth) and the stiff internal servo that realizes that position loop on the model's arm."""

import dataclasses

from mm_drake.params.base import NONNEGATIVE, param

_ASSUMED = "assumption: "


@dataclasses.dataclass
class CommercialMacroParams:
    """A commercial controller's streaming joint-position interface (see
    ``CommercialMacroInterface``)."""

    command_period: float = param(
        4.0e-3,
        unit="s",
        upper=0.1,
        source="interface setting: 1 ms (Franka FCI, 1 kHz), 2 ms (the 500 Hz real-time "
        "interface of current UR arms), 4 ms (KUKA RSI, ABB EGM), 12 ms (RSI's slower mode); "
        "a whole number of servo periods",
    )
    latency: float = param(
        0.0,
        unit="s",
        check=NONNEGATIVE,
        upper=0.05,
        source="interface setting: the time from the command's sampling to the robot's servo "
        "acting on it (network, the vendor's interpolator), 0 to 50 ms; rounded to whole servo "
        "periods",
    )
    bandwidth_hz: float = param(
        20.0,
        unit="Hz",
        upper=200.0,
        source="interface setting: the -3 dB bandwidth of the robot's position loop, modelled "
        "as a first-order lag on the command (5 to 50 Hz for industrial arms)",
    )
    servo_bandwidth_hz: float = param(
        40.0,
        unit="Hz",
        upper=200.0,
        source=_ASSUMED + "PD bandwidth of the robot's own joint servo that follows the lagged "
        "command: the model's joint servo gains (8 Hz, JointServoParams) scaled by "
        "(servo_bandwidth_hz / 8 Hz)^2 (stiffness, integral) and by servo_bandwidth_hz / 8 Hz "
        "(damping) on the same joint inertias; 40 Hz is the stiffest that stays quiet on the "
        "model's encoders and velocity unit at the 2 kHz servo rate",
    )
    servo_period: float = param(
        5.0e-4,
        unit="s",
        upper=0.01,
        source=_ASSUMED + "the robot's internal servo rate, 2 kHz (the plant's step: a faster "
        "servo would not be seen by the discrete plant); commercial arms close their joint "
        "loops at 1 to 8 kHz",
    )

    def _validate_extra(self, prefix: str) -> None:
        ratio = self.command_period / self.servo_period
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ValueError(
                f"{prefix}command_period = {self.command_period} s: must be a whole number "
                f"(>= 1) of servo_period = {self.servo_period} s"
            )
