"""Parameters of the micro's impedance control law (paper §3.0, Figures 9 and 11).

The target behaviour of the tool tip in world coordinates is the mass-spring-damper

    F_ext = M_s (X_R'' - X_0'') + C_s (X_R' - X_0') + K_s (X_R - X_0)          [N]

with diagonal (per world axis) M_s [kg], C_s [N*s/m], K_s [N/m]. The paper gives no numbers for
the gains or the update rates (Figure 11 gives only the hierarchy: force-dependent terms fastest,
position-only terms slower); every value below is an assumption with its reason.
"""

import dataclasses

from mm_drake.params.base import param

_ASSUMED = "assumption: "

KINEMATICS_CHOICES = ("approx", "exact")


@dataclasses.dataclass
class ImpedanceParams:
    """Nominal target impedance, the two update rates of Figure 11, the gain-smoothing filter and
    the kinematics the law uses (see ``mm_drake.dynamics.impedance_law``)."""

    mass: list[float] = param(
        [0.5, 0.5, 0.5],
        unit="kg",
        size=3,
        source=_ASSUMED + "nominal M_s of §3.0 per world axis, twice the micro's 0.25 kg tip "
        "inertia (§1) so the force feedback gain M_T/M_s stays below 1 at the nominal set; "
        "§3.0 says smaller is better for precise force, so lower values are allowed",
    )
    damping: list[float] = param(
        [44.0, 44.0, 44.0],
        unit="N*s/m",
        size=3,
        source=_ASSUMED + "nominal C_s of §3.0: damping ratio 0.7 with the nominal M_s and K_s "
        "(2 * 0.7 * sqrt(0.5 * 2000) = 44.3 N*s/m), a well-damped contact",
    )
    stiffness: list[float] = param(
        [2000.0, 2000.0, 2000.0],
        unit="N/m",
        size=3,
        source=_ASSUMED + "nominal K_s of §3.0: the 4 lb (17.8 N) force of Figure 10 then "
        "needs an 8.9 mm offset of X_0, a third of the micro's 25 mm half-workspace; "
        "natural frequency sqrt(K_s/M_s) = 63 rad/s (10 Hz)",
    )
    force_rate: float = param(
        2000.0,
        unit="Hz",
        upper=1.0e5,
        source=_ASSUMED + "rate of the force-dependent group (Figure 11's fastest level); "
        "2 kHz is 30 times the nominal 10 Hz impedance bandwidth, the rate of the plant step "
        "and of the sensor reads, and well within the A/D unit's budget of §2 "
        "(5 channels x 3 us = 15 us per scan)",
    )
    position_rate: float = param(
        500.0,
        unit="Hz",
        upper=1.0e5,
        source=_ASSUMED + "rate of the position-only group (Jacobian, inertia, gravity, flex "
        "springs; Figure 11's slower level), a quarter of the force rate: these terms change "
        "with the configuration, which moves at most 0.2 mm per 2 ms",
    )
    gain_time_constant: float = param(
        0.01,
        unit="s",
        upper=10.0,
        source=_ASSUMED + "first-order filter on M_s, C_s, K_s so a gain step on the input "
        "never makes the torque jump (§3.0: the gains 'can continuously change during a "
        "trajectory'); 10 ms is faster than the 100 ms impedance time scale at 10 Hz",
    )
    kinematics: str = "exact"
    """Kinematics the law uses: "exact" (the three-sphere solution, the default) or "approx"
    (paper §1.1's approximate solution, as on the robot, refined by
    ``micro_approx.APPROXIMATION_PASSES`` passes). The default follows ``mm-drake fig10``'s
    study (docs/studies.md): the exact solution has no kinematic error and is also the cheaper
    on the C31 (902 against 3090 kflop-eq/s for the four passes that meet the paper's 2 % /
    1 deg bound over the whole workspace; the paper's one pass meets it only near the x axis)."""
    refuse_unstable_gains: bool = dataclasses.field(
        default=True,
        metadata=dict(
            unit="-",
            source="assumption: gains the force group cannot run stably at its rate "
            "(mm_drake.limits.check_impedance_gains, docs/limits.md) are refused; a study that "
            "looks for the stability boundary by simulation turns this off",
        ),
    )

    @property
    def force_period(self) -> float:
        """Period of the force-dependent group, s."""
        return 1.0 / self.force_rate

    @property
    def position_period(self) -> float:
        """Period of the position-only group, s."""
        return 1.0 / self.position_rate

    def _validate_extra(self, prefix: str) -> None:
        if self.kinematics not in KINEMATICS_CHOICES:
            raise ValueError(
                f"{prefix}kinematics = {self.kinematics!r}: must be one of {KINEMATICS_CHOICES}"
            )
        if self.position_rate > self.force_rate:
            raise ValueError(
                f"{prefix}position_rate = {self.position_rate} Hz must be <= "
                f"force_rate = {self.force_rate} Hz (Figure 11: force terms are fastest)"
            )
        ratio = self.force_rate / self.position_rate
        if abs(ratio - round(ratio)) > 1e-9 * ratio:
            raise ValueError(
                f"{prefix}force_rate / position_rate = {ratio}: must be a whole number so the "
                "position group updates on force-group instants"
            )
