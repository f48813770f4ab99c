"""Parameters of the compute partition (paper §2.0, §4.0, Figure 11).

The controller runs on four TMS320C31 compute units (33 MFLOPS peak each, §2.0) that talk
through a mailbox in the global memory unit (about 3 us per message plus 180 ns per 32-bit word,
§2.0). One unit runs the trajectory planner, the other three the control law, partitioned
by hand (§4.0). This file holds that description as data; ``mm_drake.compute.partition`` turns
it into loads, response times and the delays between tasks. The tasks and the messages between
them are the task graph's (``mm_drake.compute.task_graph``): a configuration places the tasks
on units and sets the units' and the mailbox's costs.

The multiplexed A/D converts continuously and asynchronously to the CPUs (§2.0: 3 us per
channel): its conversion time is no CPU time but the age of the force reading, which the
station's converter models (``StrainGaugeParams.conversion_time``) and the partition report
shows as the reading's sample age.
"""

import dataclasses

from mm_drake.params.base import NONNEGATIVE, param, validate

_ASSUMED = "assumption: "


@dataclasses.dataclass
class ComputeUnitConfig:
    """One TMS320C31 compute unit."""

    name: str = "unit1"
    peak_mflops: float = param(
        33.0,
        unit="MFLOPS",
        source="paper §2.0: 'At a crystal speed of 33Mhz the TMS320C31 offers 33 MFLOPS of "
        "peak power'",
    )
    efficiency: float = param(
        0.3,
        unit="-",
        upper=1.0,
        source=_ASSUMED + "compiled C reaches 0.3 of the C31's peak: the peak counts a "
        "multiply and an add in parallel every 60 ns cycle, which the C compiler seldom pairs on "
        "3x3 kernels, and loads, stores, branches and loop overhead take the other cycles "
        "(the paper's code was C/C++, §2.0)",
    )


@dataclasses.dataclass
class TaskAssignment:
    """Which unit (by name) runs a task (by name)."""

    task: str = "planner"
    unit: str = "unit1"


@dataclasses.dataclass
class UnitOverrun:
    """One compute unit overrunning on [start, end): a task stuck in a loop, a bus lock-up or a
    missed interrupt, so none of the unit's tasks completes and none of its outgoing messages
    (mailbox posts, D/A writes) changes meanwhile: every receiver, on this unit or another,
    keeps reading the last value the unit posted before ``start`` (the D/A channels it writes
    hold their last command). The unit's tasks are the ones ``assignment`` places on it."""

    unit: str = "unit2"
    start: float = param(
        0.5, unit="s", check=NONNEGATIVE, source="scenario input (fault injection): unit stalls at"
    )
    end: float = param(
        1.0e9,
        unit="s",
        source="scenario input (fault injection): unit runs again at (default: never)",
    )


@dataclasses.dataclass
class FlopWeights:
    """Cost of the operations the C31 has no single-cycle instruction for, in flop-equivalents
    (one add or multiply = 1). Compares count 1."""

    divide: float = param(
        10.0,
        unit="flop",
        source=_ASSUMED + "the C3x has no divide instruction; the run-time library divides by "
        "a Newton-Raphson reciprocal, about ten instruction cycles",
    )
    sqrt: float = param(
        15.0,
        unit="flop",
        source=_ASSUMED + "square root by a Newton-Raphson inverse square root (no hardware "
        "sqrt on the C3x), about fifteen cycles",
    )
    trig: float = param(
        20.0,
        unit="flop",
        source=_ASSUMED + "sin, cos, atan by range reduction and a polynomial of degree 7-9, "
        "about twenty cycles in the run-time library",
    )
    compare: float = param(
        1.0, unit="flop", source=_ASSUMED + "a compare and a conditional load, one cycle each"
    )


def _default_units() -> list[ComputeUnitConfig]:
    return [ComputeUnitConfig(name=f"unit{k}") for k in (1, 2, 3, 4)]


_PAPER_ASSIGNMENT = (
    # §4.0: "One of the compute units is used for a trajectory planner."
    ("planner", "unit1"),
    # The micro's force loop with its own sensors and D/A (the fastest loop, read and written
    # on the unit that computes it: no mailbox latency inside the 2 kHz loop).
    ("impedance_force", "unit2"),
    ("adc_read", "unit2"),
    ("micro_sensor_read", "unit2"),
    ("micro_dac_write", "unit2"),
    # The safety monitor beside the force loop it guards (beyond the paper).
    ("safety_monitor", "unit2"),
    # Everything at the position rates (Figure 11's slower level): the micro's position-only
    # terms, the macro's state from its encoders, its closed-form IK and joint servos.
    ("impedance_position", "unit3"),
    ("macro_state", "unit3"),
    ("macro_ik", "unit3"),
    ("joint_servos", "unit3"),
    ("macro_sensor_read", "unit3"),
    ("macro_dac_write", "unit3"),
    # The macro trajectory generator's QP (OSQP at its iteration cap) alone.
    ("macro_trajectory", "unit4"),
)


def _default_assignment() -> list[TaskAssignment]:
    return [TaskAssignment(task=task, unit=unit) for task, unit in _PAPER_ASSIGNMENT]


@dataclasses.dataclass
class ComputeConfig:
    """The compute units, the task-to-unit assignment and the mailbox and I/O costs. The
    default follows the paper's manual partition (§4.0): the planner alone on unit 1, the
    control law on units 2-4, by hand for balanced loads and short latencies: the micro force
    loop and its I/O on unit 2; the position-rate work (impedance position group, macro state,
    macro IK, joint servos and the macro's I/O) on unit 3; the macro trajectory QP alone on
    unit 4. Measured loads: ``mm-drake partition``; every unit at most ``max_utilisation``."""

    units: list[ComputeUnitConfig] = dataclasses.field(default_factory=_default_units)
    assignment: list[TaskAssignment] = dataclasses.field(default_factory=_default_assignment)
    mailbox_message_time: float = param(
        3.0e-6,
        unit="s",
        source="paper §2.0: 'Reading or writing a message requires ~3 us overhead'",
    )
    mailbox_word_time: float = param(
        0.18e-6,
        unit="s",
        source="paper §2.0: '... and another 180ns for each 32-bit word'",
    )
    io_word_time: float = param(
        0.18e-6,
        unit="s",
        check=NONNEGATIVE,
        source=_ASSUMED + "reading an encoder/velocity register or writing a DAC channel is "
        "one 32-bit access on the same I/O bus as the mailbox, 180 ns (§2.0)",
    )
    extra_latency: float = param(
        0.0,
        unit="s",
        check=NONNEGATIVE,
        upper=1.0,
        source="study knob (mm_drake.studies.partition): a transport delay "
        "added to every message between two units on top of the mailbox's R_sender + R_read, "
        "loading no unit (a DMA or networked link, or messages posted once per communication "
        "frame); 0 is the paper's global-memory mailbox (§2.0), whose costs are the fields above",
    )
    max_utilisation: float = param(
        0.7,
        unit="-",
        upper=1.0,
        source="project requirement: the partition leaves every unit at most 70 % loaded; a "
        "partition that loads a unit beyond this is refused, naming the unit",
    )
    flop_weights: FlopWeights = dataclasses.field(default_factory=FlopWeights)
    overruns: list[UnitOverrun] = dataclasses.field(default_factory=list)

    def _validate_extra(self, prefix: str) -> None:
        names = [unit.name for unit in self.units]
        if not names:
            raise ValueError(f"{prefix}units: needs at least one compute unit")
        if len(set(names)) != len(names):
            raise ValueError(f"{prefix}units: unit names {names} must be distinct")
        for k, unit in enumerate(self.units):
            validate(unit, prefix=f"{prefix}units[{k}].")
        for k, entry in enumerate(self.assignment):
            if entry.unit not in names:
                raise ValueError(
                    f"{prefix}assignment[{k}].unit = {entry.unit!r}: not one of the units {names}"
                )
        for k, overrun in enumerate(self.overruns):
            where = f"{prefix}overruns[{k}]."
            validate(overrun, prefix=where)
            if overrun.unit not in names:
                raise ValueError(f"{where}unit = {overrun.unit!r}: not one of the units {names}")
            if not overrun.end > overrun.start:
                raise ValueError(
                    f"{where}end = {overrun.end} s must be > start = {overrun.start} s"
                )
