"""Parameters of the control system's sensor and actuator hardware (paper §2.0, Figure 5).

Channel order used throughout ``mm_drake.hardware``:
  encoders / velocity (8): macro joints 1..5 (waist, shoulder, elbow, wrist roll, wrist pitch),
      then the micro's actuator arms theta_1..theta_3. The paper's two position/velocity units
      have 6 channels each (12), of which these 8 are used.
  strain gauges (5): [f_x, f_y, f_z, m_x, m_y] of the tool wrench in the micro frame M (no moment
      about the tool axis z_M, paper §1), on multiplexer inputs 0..4 of the 8-input A/D unit.
  DAC (9): macro joints 1..5, micro arms 1..3, the spindle.

Faults are scenario inputs: every fault list is empty by default (no fault injected).
"""

import dataclasses
import math

import numpy as np

from mm_drake.params.base import FINITE, NONNEGATIVE, param, validate

_ASSUMED = "assumption: "
_FAULT = "scenario input (fault injection): "
_NEVER = 1.0e9  # s; a fault end time that no run reaches

ENCODER_CHANNELS = 8
GAUGE_CHANNELS = 5
DAC_CHANNELS = 9
GAUGE_FAULT_KINDS = ("stuck", "saturated", "nan")


def _check_bits(prefix: str, name: str, value: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= 32:
        raise ValueError(f"{prefix}{name} = {value!r}: must be an integer in [1, 32] bits")


def _check_channel(prefix: str, value: int, channels: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < channels:
        raise ValueError(f"{prefix}channel = {value!r}: must be an integer in [0, {channels - 1}]")


def _common_period(a: float, b: float) -> float | None:
    """gcd(a, b) in seconds when both are whole numbers of nanoseconds (within 1e-6 ns),
    else None: the spacing of the instants where a grid of period a meets one of period b."""
    a_ns, b_ns = a * 1e9, b * 1e9
    if abs(a_ns - round(a_ns)) > 1e-6 or abs(b_ns - round(b_ns)) > 1e-6:
        return None
    return math.gcd(round(a_ns), round(b_ns)) * 1e-9


def _check_window(prefix: str, start: float, end: float) -> None:
    if not end > start:
        raise ValueError(f"{prefix}end = {end} s must be > start = {start} s")


@dataclasses.dataclass
class EncoderGlitch:
    """Spurious counts on one encoder channel at one instant (noise on the quadrature lines).

    The decoder sees an illegal quadrature transition, so the channel is flagged invalid from
    the glitch until the joint passes the index again (which re-homes it)."""

    channel: int = param(0, unit="-", check=NONNEGATIVE, source=_FAULT + "encoder channel")
    time: float = param(0.5, unit="s", source=_FAULT + "instant of the glitch (> 0)")
    counts: int = param(
        5, unit="count", check=FINITE, source=_FAULT + "spurious counts added (signed)"
    )


@dataclasses.dataclass
class EncoderDropout:
    """Loss of one encoder channel's signal on [start, end): no counts are seen meanwhile.

    The register freezes; the channel is flagged invalid from ``start`` until re-homed, because
    the counts missed during the dropout leave the register wrong."""

    channel: int = param(0, unit="-", check=NONNEGATIVE, source=_FAULT + "encoder channel")
    start: float = param(0.5, unit="s", check=NONNEGATIVE, source=_FAULT + "signal lost at")
    end: float = param(_NEVER, unit="s", source=_FAULT + "signal back at (default: never)")


@dataclasses.dataclass
class EncoderParams:
    """Quadrature encoders read by the position, velocity and digital I/O unit (paper §2.0).

    Counts per joint revolution = line_count * decoding * gear_ratio: the macro encoders sit on
    the motor shafts, before the gear train (gear ratios from ``MacroParams.gear_ratio``); the
    micro's direct-drive arms carry their own high-resolution encoders (gear ratio 1)."""

    line_count: list[float] = param(
        [1000.0] * 5 + [10000.0] * 3,
        unit="lines/rev",
        size=ENCODER_CHANNELS,
        source=_ASSUMED + "1000-line motor encoders on the macro (a common servo-motor encoder; "
        "with 4x decoding and the 250:1 or 100:1 gear train, 6.3 or 15.7 urad per count at the "
        "joint); 10000-line encoders on the micro's direct-drive arms (157 urad per count, "
        "16 um at the tip through the 0.10 m arm)",
    )
    decoding: int = param(
        4,
        unit="counts/line",
        upper=4,
        source=_ASSUMED + "4x decoding of the '2 channel quadrature encoder input' of §2.0: "
        "every edge of both channels is counted",
    )
    position_bits: int = param(
        24, unit="bit", upper=32, source="paper §2.0: 'Position is stored to 24-bit accuracy'"
    )
    sample_period: float = param(
        5.0e-4,
        unit="s",
        source=_ASSUMED + "the position registers are read at the 2 kHz rate of the impedance "
        "law's force group (the macro servos use every other read)",
    )
    index_angle: list[float] = param(
        [0.0] * ENCODER_CHANNELS,
        unit="rad",
        size=ENCODER_CHANNELS,
        check=FINITE,
        source=_ASSUMED + "§2.0 'index pulse detection ... used for position homing': the "
        "homing index of each joint (motor index next to the home switch) at the joint's zero",
    )
    already_homed: bool = dataclasses.field(
        default=True,
        metadata=dict(unit="-", source=_ASSUMED + "scenarios start after the homing routine"),
    )
    glitches: list[EncoderGlitch] = dataclasses.field(default_factory=list)
    dropouts: list[EncoderDropout] = dataclasses.field(default_factory=list)

    def _validate_extra(self, prefix: str) -> None:
        _check_bits(prefix, "position_bits", self.position_bits)
        if self.decoding not in (1, 2, 4):
            raise ValueError(f"{prefix}decoding = {self.decoding!r}: must be 1, 2 or 4")
        if not isinstance(self.already_homed, bool):
            raise ValueError(f"{prefix}already_homed = {self.already_homed!r}: must be a bool")
        for k, glitch in enumerate(self.glitches):
            where = f"{prefix}glitches[{k}]."
            validate(glitch, where)
            _check_channel(where, glitch.channel, ENCODER_CHANNELS)
            if isinstance(glitch.counts, bool) or not isinstance(glitch.counts, int):
                raise ValueError(f"{where}counts = {glitch.counts!r}: must be an integer")
        for k, dropout in enumerate(self.dropouts):
            where = f"{prefix}dropouts[{k}]."
            validate(dropout, where)
            _check_channel(where, dropout.channel, ENCODER_CHANNELS)
            _check_window(where, dropout.start, dropout.end)


@dataclasses.dataclass
class VelocityDropout:
    """Loss of one channel of the velocity unit on [start, end): its period latch and count
    difference stop (a failed timer or latch), while the encoder's position register still
    counts. The channel's theta_dot holds its last value and ``velocity_valid`` is 0 meanwhile;
    the edge timing restarts when it returns."""

    channel: int = param(0, unit="-", check=NONNEGATIVE, source=_FAULT + "velocity channel")
    start: float = param(0.5, unit="s", check=NONNEGATIVE, source=_FAULT + "reading lost at")
    end: float = param(_NEVER, unit="s", source=_FAULT + "reading back at (default: never)")


@dataclasses.dataclass
class VelocityParams:
    """Dual-mode velocity measurement of the position/velocity unit (paper §2.0).

    A free-running counter clocked at ``timer_clock`` latches the number of ticks between the
    last two encoder counts into a ``velocity_bits`` register (saturating at 2^bits - 1 ticks,
    which also means "no count for that long"). Each read (every ``sample_period``) compares
    that period with ``threshold``: at or above it (slow) velocity = 1 count / period; below it
    (fast) velocity = counts during the last sample period / sample period."""

    timer_clock: float = param(
        1.0e5,
        unit="Hz",
        source=_ASSUMED + "the 33 MHz clock prescaled to 100 kHz, so the 10-bit period spans "
        "10 us .. 10.23 ms: from 100 counts per 1 ms sample down to 0.1",
    )
    velocity_bits: int = param(
        10, unit="bit", upper=32, source="paper §2.0: 'velocity is stored to 10-bit accuracy'"
    )
    threshold: float = param(
        7.5,
        unit="tick",
        source="derived: at P ticks per count a read sees n = timer_clock * sample_period / P "
        "counts, so the timer's relative quantisation 1/P beats the count difference's 1/n "
        "for P > sqrt(timer_clock * sample_period) = sqrt(1e5 Hz * 0.5 ms) = 7.07 ticks; P is "
        "a whole number, so every threshold in (7, 8] picks the timer exactly for P >= 8, and "
        "7.5, the middle of that interval, keeps the choice when the clock or the period is "
        "rounded (at the former 1 ms read it was sqrt(100) = 10)",
    )
    sample_period: float = param(
        5.0e-4, unit="s", source=_ASSUMED + "velocity read with the position, at 2 kHz"
    )
    dropouts: list[VelocityDropout] = dataclasses.field(default_factory=list)

    def _validate_extra(self, prefix: str) -> None:
        _check_bits(prefix, "velocity_bits", self.velocity_bits)
        for k, dropout in enumerate(self.dropouts):
            where = f"{prefix}dropouts[{k}]."
            validate(dropout, where)
            _check_channel(where, dropout.channel, ENCODER_CHANNELS)
            _check_window(where, dropout.start, dropout.end)
        top = 2**self.velocity_bits - 1
        if self.threshold > top:
            raise ValueError(
                f"{prefix}threshold = {self.threshold} ticks must be <= 2^velocity_bits - 1 = {top}"
            )


@dataclasses.dataclass
class GaugeFault:
    """One strain-gauge channel failing on [start, end): ``kind`` is "stuck" (the converter
    repeats the code it had at ``start``), "saturated" (the bridge output pinned beyond full
    scale) or "nan" (open bridge: no number). The channel is flagged invalid meanwhile."""

    channel: int = param(0, unit="-", check=NONNEGATIVE, source=_FAULT + "gauge channel")
    kind: str = dataclasses.field(default="stuck")
    start: float = param(0.5, unit="s", check=NONNEGATIVE, source=_FAULT + "fault begins at")
    end: float = param(_NEVER, unit="s", source=_FAULT + "fault clears at (default: never)")


@dataclasses.dataclass
class GaugeDrift:
    """A bias drifting into one strain-gauge channel from ``start`` on (a bridge warming up, a
    gauge creeping off its bond): the reading of axis ``channel`` ([f_x, f_y, f_z, m_x, m_y])
    grows by ``rate`` (t - start), as if that much force (N) or moment (N*m) were added on the
    axis: the bridge voltages are offset by G (rate (t - start) e_channel). The converter sees
    an ordinary voltage, so the channel stays valid: a drift is not visible to the channel
    check, only to a comparison with something else (a model, another sensor)."""

    channel: int = param(2, unit="-", check=NONNEGATIVE, source=_FAULT + "gauge channel")
    rate: float = param(
        1.0,
        unit="N/s or N*m/s",
        check=FINITE,
        source=_FAULT + "drift of the reading per second (N/s on f_x..f_z, N*m/s on m_x, m_y)",
    )
    start: float = param(0.5, unit="s", check=NONNEGATIVE, source=_FAULT + "drift begins at")


@dataclasses.dataclass
class StrainGaugeParams:
    """Strain gauges on the micro's links read through the multiplexed 12-bit A/D (paper §1,
    §2.0). Channel voltage v = G w, with G = V_fs (I + c (1 - I)) diag(1 / w_fs) over
    [f_x, f_y, f_z, m_x, m_y] (c = cross_coupling) and a zero column for m_z."""

    adc_bits: int = param(
        12, unit="bit", upper=32, source="paper §2.0: '8 channels of 12-bit analog-to-digital'"
    )
    full_scale: float = param(
        10.0,
        unit="V",
        source=_ASSUMED + "bipolar +/-10 V converter input, the usual range of a 12-bit A/D",
    )
    conversion_time: float = param(
        3.0e-6, unit="s", source="paper §2.0: 'Each channel requires 3 us of conversion time'"
    )
    mux_inputs: int = param(
        8,
        unit="-",
        upper=8,
        source="paper §2.0: 'A single analog-to-digital converter is multiplexed between the 8 "
        "input channels'",
    )
    scan_order: list[int] = param(
        [0, 1, 2, 3, 4],
        unit="-",
        size=GAUGE_CHANNELS,
        check=NONNEGATIVE,
        source="paper §2.0: only the channels in use are sampled; assumption: the five gauge "
        "bridges are scanned in channel order",
    )
    sample_period: float = param(
        5.0e-4, unit="s", source=_ASSUMED + "the force readings are taken at the 2 kHz force rate"
    )
    force_full_scale: float = param(
        50.0,
        unit="N",
        source=_ASSUMED + "gauge amplifier gain puts 50 N at full scale: the 3 kg (29.4 N) "
        "capacity of §1 with 70 % headroom",
    )
    moment_full_scale: float = param(
        5.0,
        unit="N*m",
        source=_ASSUMED + "50 N at the 0.06 m tool length (3 N*m) with headroom",
    )
    cross_coupling: float = param(
        0.02,
        unit="-",
        check=NONNEGATIVE,
        upper=0.2,
        source=_ASSUMED + "2 % cross-talk between gauge channels (link gauges sense a linear "
        "combination); removed by the calibration",
    )
    noise_std: float = param(
        2.5e-3,
        unit="V",
        check=NONNEGATIVE,
        source=_ASSUMED + "bridge amplifier noise of about half an LSB (LSB = 4.9 mV)",
    )
    noise_seed: int = param(0, unit="-", check=NONNEGATIVE, source=_ASSUMED + "any fixed seed")
    input_period: float = param(
        5.0e-4,
        unit="s",
        check=NONNEGATIVE,
        source=_ASSUMED + "the wrench input changes only at multiples of this period: 0.5 ms is "
        "the step of the diagram's discrete MultibodyPlant, whose contact results and body "
        "poses (ToolWrench's inputs) change only at its steps. Every channel is then "
        "converted in the read's event from the plant's post-step state (as the encoders see "
        "it), the plant state nearest to each channel's sample instant because no step falls "
        "inside a scan (checked: gcd(sample_period, input_period) >= one scan); the scan "
        "ages stay a latency below the step. 0 = unknown: every channel is "
        "sampled at its own instant (exact for any input, one more event per channel)",
    )
    faults: list[GaugeFault] = dataclasses.field(default_factory=list)
    drifts: list[GaugeDrift] = dataclasses.field(default_factory=list)

    def _validate_extra(self, prefix: str) -> None:
        _check_bits(prefix, "adc_bits", self.adc_bits)
        for k, drift in enumerate(self.drifts):
            where = f"{prefix}drifts[{k}]."
            validate(drift, where)
            _check_channel(where, drift.channel, GAUGE_CHANNELS)
        order = self.scan_order
        if sorted(order) != list(range(GAUGE_CHANNELS)) or not all(
            isinstance(c, int) for c in order
        ):
            raise ValueError(f"{prefix}scan_order = {order!r}: must be a permutation of 0..4")
        if isinstance(self.noise_seed, bool) or not isinstance(self.noise_seed, int):
            raise ValueError(f"{prefix}noise_seed = {self.noise_seed!r}: must be an integer")
        if GAUGE_CHANNELS > self.mux_inputs:
            raise ValueError(f"{prefix}mux_inputs = {self.mux_inputs}: must be >= 5 gauges")
        scan = GAUGE_CHANNELS * self.conversion_time
        if not scan < self.sample_period:
            raise ValueError(
                f"{prefix}conversion_time = {self.conversion_time} s: one scan "
                f"({scan} s) must be shorter than sample_period = {self.sample_period} s"
            )
        if self.input_period > 0.0:
            grid = _common_period(self.sample_period, self.input_period)
            if grid is None or grid < scan * (1.0 - 1e-9):
                raise ValueError(
                    f"{prefix}input_period = {self.input_period} s: with sample_period = "
                    f"{self.sample_period} s the input may change inside a scan ({scan} s); "
                    "use 0 (sample every channel at its own instant) or a period whose "
                    "common grid with sample_period (gcd, whole nanoseconds) is >= one scan"
                )
        for k, fault in enumerate(self.faults):
            where = f"{prefix}faults[{k}]."
            validate(fault, where)
            _check_channel(where, fault.channel, GAUGE_CHANNELS)
            _check_window(where, fault.start, fault.end)
            if fault.kind not in GAUGE_FAULT_KINDS:
                raise ValueError(f"{where}kind = {fault.kind!r}: must be in {GAUGE_FAULT_KINDS}")


@dataclasses.dataclass
class DacFault:
    """One DAC channel stuck on [start, end): its output holds the value it had at ``start``
    whatever the command; the channel is flagged invalid meanwhile."""

    channel: int = param(0, unit="-", check=NONNEGATIVE, source=_FAULT + "DAC channel")
    start: float = param(0.5, unit="s", check=NONNEGATIVE, source=_FAULT + "stuck from")
    end: float = param(_NEVER, unit="s", source=_FAULT + "released at (default: never)")


@dataclasses.dataclass
class AmplifierOff:
    """One servo amplifier not driving its motor on [start, end) (its enable line dropped, a
    tripped fuse, a broken motor lead): the torque reaching the joint is zero whatever the
    command. The D/A itself still converts the command, so nothing flags it (``valid`` stays
    1): it can only be told from motion that does not follow the command."""

    channel: int = param(0, unit="-", check=NONNEGATIVE, source=_FAULT + "D/A channel")
    start: float = param(0.5, unit="s", check=NONNEGATIVE, source=_FAULT + "amplifier off at")
    end: float = param(_NEVER, unit="s", source=_FAULT + "amplifier back at (default: never)")


@dataclasses.dataclass
class DacParams:
    """The 9 D/A outputs of the A-to-D D-to-A unit and the servo amplifiers (paper §2.0).

    Joint-side torque per volt = gear_ratio * amplifier_gain * torque_constant; the gear ratios
    are the plant's (``MacroParams.gear_ratio`` for the macro, 1 for the micro and spindle)."""

    bits: int = param(
        12, unit="bit", upper=32, source="paper §2.0: '9 channels of 12-bit digital-to-analog'"
    )
    full_scale: float = param(
        10.0, unit="V", source=_ASSUMED + "bipolar +/-10 V output, the usual amplifier command"
    )
    sample_period: float = param(
        5.0e-4, unit="s", source=_ASSUMED + "outputs written at the 2 kHz force rate"
    )
    torque_constant: list[float] = param(
        [0.1] * 5 + [0.5] * 3 + [0.05],
        unit="N*m/A",
        size=DAC_CHANNELS,
        source=_ASSUMED + "servo motors on the macro (0.1 N*m/A), large direct-drive motors on "
        "the micro arms (0.5 N*m/A), a small spindle motor (0.05 N*m/A)",
    )
    amplifier_gain: list[float] = param(
        [1.2, 1.8, 0.84, 0.65, 0.65, 1.0, 1.0, 1.0, 0.4],
        unit="A/V",
        size=DAC_CHANNELS,
        source="derived: current-mode amplifiers sized so that full scale (10 V) gives the "
        "effort limit: macro MacroParams.effort_limit / gear_ratio / torque_constant / 10 V, "
        "micro MicroParams.torque_limit (5 N*m), spindle ToolParams.torque_limit (0.2 N*m)",
    )
    faults: list[DacFault] = dataclasses.field(default_factory=list)
    amplifier_off: list[AmplifierOff] = dataclasses.field(default_factory=list)

    def _validate_extra(self, prefix: str) -> None:
        _check_bits(prefix, "bits", self.bits)
        for k, fault in enumerate(self.amplifier_off):
            where = f"{prefix}amplifier_off[{k}]."
            validate(fault, where)
            _check_channel(where, fault.channel, DAC_CHANNELS)
            _check_window(where, fault.start, fault.end)
        for k, fault in enumerate(self.faults):
            where = f"{prefix}faults[{k}]."
            validate(fault, where)
            _check_channel(where, fault.channel, DAC_CHANNELS)
            _check_window(where, fault.start, fault.end)


MACRO_JOINTS = 5
BRAKE_STABILITY_MARGIN = 1.0 - 1.0e-6
"""The largest spectral radius ``check_brake_stability`` accepts for one brake's explicit
update (below 1: every mode decays)."""


@dataclasses.dataclass
class BrakeParams:
    """Spring-applied (fail-safe) electromagnetic holding brakes on the macro's five motors
    (beyond the paper, which does not describe brakes; industrial arms of the PUMA class carry
    them). Per joint, joint side (through the gear train): once engaged, the brake is a stiff
    torsional spring-damper to the angle it engaged at, saturated at its holding torque,
    beyond which it slips (``mm_drake.hardware.dac_amplifier.brake_update``)."""

    holding_torque: list[float] = param(
        [300.0, 450.0, 210.0, 65.0, 65.0],
        unit="N*m",
        size=MACRO_JOINTS,
        source=_ASSUMED + "each joint's brake holds its effort limit (MacroParams.effort_limit, "
        "the static gravity torque at 2 g plus 20 %) at the joint: a holding brake is sized to "
        "hold the arm with the payload in every pose, so it holds the worst-case 1 g gravity "
        "torque (372 N*m on the shoulder) with margin",
    )
    engage_time: float = param(
        0.02,
        unit="s",
        source=_ASSUMED + "20 ms from the coil's switch-off to the armature clamping the "
        "friction disc: spring-applied servo-motor brakes engage in 10-30 ms",
    )
    release_time: float = param(
        0.04,
        unit="s",
        source=_ASSUMED + "40 ms from the coil's switch-on to the disc running free: the coil "
        "must pull the armature in against the springs, typically twice the engage time",
    )
    stiffness: list[float] = param(
        [1.0e5, 1.0e5, 1.0e5, 2.0e4, 2.0e4],
        unit="N*m/rad",
        size=MACRO_JOINTS,
        source=_ASSUMED + "a brake on the motor shaft holds the joint through the gear train, "
        "so its joint-side stiffness is the harmonic drive's torsional stiffness, 1e4-1e5 "
        "N*m/rad for drives of this size (the brake disc itself is much stiffer); within the "
        "explicit-update limit of the 0.5 ms plant step (check_brake_stability, docs/safety.md)",
    )
    damping: list[float] = param(
        [1000.0, 1000.0, 1000.0, 100.0, 100.0],
        unit="N*m*s/rad",
        size=MACRO_JOINTS,
        source=_ASSUMED + "damping ratio about 0.6 (joints 1-3) and 0.65 (4-5) on the reflected "
        "rotor inertia N^2 I_r alone, b = 2 zeta sqrt(k N^2 I_r): the gear train's hysteresis "
        "losses; within the explicit-update limit (check_brake_stability)",
    )


def brake_spectral_radius(inertia: float, stiffness: float, damping: float, step: float) -> float:
    """Spectral radius of one braked joint's explicit update [-]: a rigid joint of inertia J
    [kg*m^2] stepped by the plant's semi-implicit Euler with step h [s] under the brake torque
    -k (q - q_lock) - b q' of the state one step old (the D/A reads the shaft at the step
    before the plant applies it):

        (J/h^2) (q[n+1] - 2 q[n] + q[n-1]) = -k q[n-1] - (b/h) (q[n-1] - q[n-2])

    whose characteristic polynomial is z^3 - 2 z^2 + (1 + a + c) z - c with a = k h^2 / J
    and c = b h / J (docs/safety.md); stable below 1."""
    a = stiffness * step * step / inertia
    c = damping * step / inertia
    return float(max(abs(np.roots([1.0, -2.0, 1.0 + a + c, -c]))))


def check_brake_stability(
    brakes: BrakeParams,
    gear_ratio: list[float],
    rotor_inertia: list[float],
    step: float,
    prefix: str = "hardware.brakes.",
) -> None:
    """Refuses a brake whose explicit update is unstable on the plant's step: per joint the
    spectral radius of ``brake_spectral_radius`` on the reflected rotor inertia J = N^2 I_r
    (the joint's inertia is at least that: the links only add to the mass matrix) and on
    2^j J (j = 1..7, up to 128 J: the links add at most a few times N^2 I_r) must stay below
    BRAKE_STABILITY_MARGIN.

    Raises:
      ValueError: naming ``stiffness[i]`` (or ``damping[i]`` when the stiffness alone is
        stable with the damping at its critical value on J).
    """
    for i in range(MACRO_JOINTS):
        inertia = float(gear_ratio[i]) ** 2 * float(rotor_inertia[i])
        k, b = brakes.stiffness[i], brakes.damping[i]
        worst = max(brake_spectral_radius(inertia * 2.0**j, k, b, step) for j in range(8))
        if worst >= BRAKE_STABILITY_MARGIN:
            critical = 2.0 * math.sqrt(k * inertia)
            name = (
                "damping"
                if brake_spectral_radius(inertia, k, critical, step) < 1.0
                else "stiffness"
            )
            value = b if name == "damping" else k
            raise ValueError(
                f"{prefix}{name}[{i}] = {value}: the brake's explicit update on the "
                f"{step} s plant step is unstable on the joint's reflected inertia "
                f"{inertia:.3g} kg*m^2 (spectral radius {worst:.6f}, must be < "
                f"{BRAKE_STABILITY_MARGIN}); lower the stiffness or bring the damping near "
                f"2 sqrt(k J) = {critical:.3g} N*m*s/rad"
            )


@dataclasses.dataclass
class HardwareParams:
    """All sensor and actuator hardware of §2.0, and the macro's holding brakes."""

    encoder: EncoderParams = dataclasses.field(default_factory=EncoderParams)
    velocity: VelocityParams = dataclasses.field(default_factory=VelocityParams)
    gauges: StrainGaugeParams = dataclasses.field(default_factory=StrainGaugeParams)
    dac: DacParams = dataclasses.field(default_factory=DacParams)
    brakes: BrakeParams = dataclasses.field(default_factory=BrakeParams)


def encoder_gear_ratios(macro_gear_ratio: list[float]) -> list[float]:
    """Motor-to-joint gear ratio of each encoder channel: the macro's five, then 1 for the
    micro's direct-drive arms."""
    return [float(n) for n in macro_gear_ratio] + [1.0] * 3


def dac_gear_ratios(macro_gear_ratio: list[float]) -> list[float]:
    """Gear ratio of each DAC channel: the macro's five, then 1 for the micro arms and spindle."""
    return [float(n) for n in macro_gear_ratio] + [1.0] * 4


def counts_per_radian(encoder: EncoderParams, gear_ratio: list[float]) -> list[float]:
    """Encoder counts per radian of joint motion, per channel."""
    return [
        lines * encoder.decoding * n / (2.0 * math.pi)
        for lines, n in zip(encoder.line_count, gear_ratio, strict=True)
    ]
