"""Parameters of the safety monitor (``mm_drake.systems.safety_monitor``): the thresholds at which
it changes the robot's mode and how the diagram recovers. The paper gives the payload only
(§1); every other value is an assumption with its physical reason. See docs/safety.md."""

import dataclasses

from mm_drake.params.base import param
from mm_drake.params.hardware import GAUGE_CHANNELS

_ASSUMED = "assumption: "


@dataclasses.dataclass
class SafetyParams:
    """Thresholds and recovery of the safety monitor (scenario section ``safety``)."""

    force_limit: float = param(
        29.4,
        unit="N",
        source="paper §1: the micro's force capacity, 3 kg (29.4 N); a measured tool force "
        "above it makes the tool retreat",
    )
    force_ratio: float = param(
        2.0,
        unit="-",
        source=_ASSUMED + "a measured force above 2 |F_des| (the task's nominal force) also "
        "makes the tool retreat: the approach keeps the first-touch peak below 1.5 F_d, so a "
        "nominal task never reaches 2 F_d, while a force the task did not ask for is caught "
        "below the payload at F_d < 14.7 N; 0 < ratio, ignored when the task asks for no force",
    )
    clear_time: float = param(
        0.05,
        unit="s",
        source=_ASSUMED + "a fault must stay absent 50 ms (100 force ticks) before force control "
        "resumes: longer than a contact bounce (the impedance's 100 rad/s settles in ~30 ms), "
        "short against the task",
    )
    retreat_clearance: float = param(
        0.005,
        unit="m",
        source=_ASSUMED + "on retreat X_0 steps out along the surface normal by F_des / K_s "
        "(where the force is zero) plus 5 mm, so the pad rests 5 mm above the surface: more "
        "than the micro's tracking error and the plate's flatness",
    )
    reapproach_speed: float = param(
        0.01,
        unit="m/s",
        source=_ASSUMED + "after a fault clears X_0 returns into the surface at 10 mm/s, a ramp "
        "of the force from zero at K_s v (10 N/s at 1000 N/m): the pad touches at 10 mm/s, "
        "slower than the nominal approach's few cm/s, so the touch peak stays below 1.5 F_d",
    )
    contact_lost_fraction: float = param(
        0.2,
        unit="-",
        upper=1.0,
        source=_ASSUMED + "contact is lost when, once made in this run mode, the measured force "
        "falls below 0.2 |F_des| while the plan asks for at least half of |F_des|: far below "
        "the slide's 0.1 N RMS force error, well above the gauges' 12 mN LSB",
    )
    contact_lost_time: float = param(
        0.01,
        unit="s",
        source=_ASSUMED + "the force must stay that low for 10 ms (20 force ticks): a slide "
        "never dips that long, and 10 ms at the 50 mm/s slide is 0.5 mm",
    )
    needed_gauge_channels: list[int] = dataclasses.field(
        default_factory=lambda: [2],
        metadata=dict(
            unit="-",
            source=_ASSUMED + "the gauge channels that carry the task's normal force: f_z of the "
            "micro frame, along the tool axis, which the macro IK keeps on the surface normal; an "
            "invalid one makes the tool retreat, any other invalid channel only degrades its axis",
        ),
    )
    stuck_torque: float = param(
        0.02,
        unit="N*m",
        source=_ASSUMED + "an arm's unexplained torque above it for stuck_time (the other arms "
        "below half of it) is a stuck D/A, a dead amplifier or a wrong force reading. The "
        "nominal residual's floor is the encoders' count: one count (2 pi / 40000 rad) of an arm "
        "gives at most K_o^2 M_ii count = 0.0081 N*m at K_o = 150 1/s (M_ii ~ 2.3e-3 kg*m^2), "
        "measured peaks 0.0088-0.0105 N*m on the bundled tasks and 0.012 N*m over the 600 s "
        "soak; 2.5 x that floor. Held for 5 ms the nominal residual stays below 0.0057 N*m "
        "(0.011 N*m at the touch of the shortened 0.3 s approach), for 10 ms below 0.0032 N*m "
        "(0.0092 N*m there, 0.014 N*m at the touch with the A/D read on another unit): margin "
        "1.4-6 (docs/safety.md, docs/faults.md)",
    )
    stuck_time: float = param(
        0.01,
        unit="s",
        source=_ASSUMED + "the residual must stay above stuck_torque 10 ms (20 force ticks): "
        "a count's response K_o^2 M count (1 - K_o t) exp(-K_o t) is above half its peak for "
        "less than 2.5 ms; the touch's transient (the gauges' reading and the encoders' not "
        "sampled at one instant) is 5 ms above it when the force loop runs at 500 Hz or the "
        "A/D is read on another unit (0.030 and 0.038 N*m held 5 ms), 0.012-0.014 N*m held "
        "10 ms; a torque error is persistent",
    )
    observer_gain: float = param(
        150.0,
        unit="1/s",
        source=_ASSUMED + "bandwidth K_o of the second-order momentum residual "
        "K_o^2 / (s + K_o)^2 d: a torque step is seen at 63 % in 2.15 / K_o = 14 ms, a ramp "
        "2 / K_o = 13 ms late; the floor from one encoder count grows as K_o^2 (0.0036 N*m at "
        "100, 0.0081 at 150, 0.0144 at 200 1/s): 150 keeps a stuck D/A within ~50 ms in the "
        "quick table at 2.5 x the floor",
    )

    def _validate_extra(self, prefix: str) -> None:
        channels = self.needed_gauge_channels
        if len(set(channels)) != len(channels) or not all(
            isinstance(c, int) and not isinstance(c, bool) and 0 <= c < 3 for c in channels
        ):
            raise ValueError(
                f"{prefix}needed_gauge_channels = {channels!r}: distinct force channels in "
                f"[0, 2] (of the {GAUGE_CHANNELS} gauge channels only f_x, f_y, f_z are forces)"
            )
