"""``mm-drake faults --out DIR [--quick]``: the fault table, each fault injected mid-slide on
approach_slide_leave, against the fault-free reference (see docs/faults.md).

Every fault is a scenario input (``--set`` overrides of the fault fields, all off by default):
the encoders' dropouts and glitches, the velocity unit's dropouts, the strain gauges' faults
and drifts, the D/A's stuck channels and the amplifiers that are off, a compute unit's overrun,
a push on the tool (``disturbance``) and a hole or a step in the plate. ``FAULTS`` is the
table, with the outcome each fault is expected to have and the time within which the safety
monitor must see it. Each row runs once (a run folder DIR/runs/NAME) and gives:

    peak_force_N      the largest |contact force| after the onset, N
    limit_N           the micro's capacity (29.4 N) plus any push the fault itself presses
                      into the surface (its own size), N
    within_limit      peak_force_N <= limit_N
    detection_s       the first safety event at or after the onset, less the onset, s (None:
                      no event)
    outcome           "stopped" if the run ends in the monitor's stop mode, else "retreated" if
                      an event after the onset retreated the tool or held the macro, else
                      "carried on"
    finite            no NaN or infinity in any logged array

and for a D/A or amplifier row (``FaultCase.actuator``) also

    missing_torque_peak_Nm  the largest torque the channel failed to apply after the onset
    observable_s      when that missing torque first reached OBSERVABLE_FACTOR x the
                      monitor's stuck_torque, less the onset, s (None: never)
    detection_after_observable_s  detection_s - observable_s, s; the row's bound counts from
                      observability; ``detected_in_time_from_onset`` is the bound counted
                      from the onset (the literal verdict, reported beside)

and DIR/faults.json holds the table, DIR/faults.png the contact force against time per fault.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from mm_drake.scenario import Scenario, load_scenario

SCENARIO = "approach_slide_leave"
"""The task every fault is injected into (Figure 8: approach, slide 0.16 m, leave)."""
CARRIED_ON, RETREATED, STOPPED = "carried on", "retreated", "stopped"
OUTCOMES = (CARRIED_ON, RETREATED, STOPPED)
RETREAT_REACTIONS = ("retreat", "hold")
"""Reactions of a safety event that count as the tool retreating (or the macro held)."""
SENSOR_DETECTION_S = 0.002
"""Detection bound of a fault a validity flag shows (an encoder, velocity or gauge channel),
s: the flag is set at the next read (0.5 ms) and the monitor sees it at its next force tick
(0.5 ms) plus a latency hold; 2 ms is four force ticks."""
MOTION_DETECTION_S = 0.025
"""Detection bound of a fault only the motion shows (a stuck D/A, a dead amplifier), s, from
the instant the fault becomes observable (``OBSERVABLE_FACTOR``): the arm's momentum residual
r = K_o^2 / (s + K_o)^2 d answers a step of d = 2 x stuck_torque by reaching stuck_torque when
(1 + K_o t) e^(-K_o t) = 1/2, t = 1.68 / K_o = 11.2 ms at K_o = 150 1/s (sooner for a larger
d), then must stay above it for the monitor's stuck time (10 ms); 2 ms more for the encoder
read, the force tick and the log's 1 ms grid: 23.2 ms, rounded up to 25 ms."""
OBSERVABLE_FACTOR = 2.0
"""A D/A or amplifier fault is observable from the first instant its missing torque (what a
healthy channel makes of the command, ``dac_write`` of the D/A's input latch, less the torque
applied) reaches OBSERVABLE_FACTOR x ``safety.stuck_torque``: from there the residual reaches
the threshold in a bounded time (``MOTION_DETECTION_S``); below the threshold the motion the
hardware sees cannot tell the fault from the encoders' one-count noise (docs/safety.md), so
a fault that never gets there need not be detected (its run may carry on or stop)."""
RESIDUAL_DETECTION_S = 0.2
"""Detection bound of a drifting gauge on the normal-force axis, s: the momentum residual is
J^T times the drift, on the f_z channel's arm (0.1 m * 4 N/s = 0.4 N*m/s at the row's rate),
past the 0.02 N*m threshold in about 50 ms plus the residual's 13 ms lag and the 10 ms hold
(79-82 ms measured); named a force residual (the f_z reading or that arm's actuator), not a
stuck arm."""
CONTACT_DETECTION_S = 0.05
"""Detection bound of a push off the surface, s: the monitor's contact-lost time (10 ms) after
the force has fallen (a few ms at the impedance's 100 rad/s); a pull beyond the gauges' 50 N
full scale is seen at once (the f_z channel at its rail)."""
EDGE_DETECTION_S = 0.21
"""Detection bound of a hole or a step, s, from the instant the pad's centre passes the edge:
the spherical pad (10 mm radius) rests on the edge's corner until its centre has moved about
one radius past it, 0.2 s at the 50 mm/s slide, while the force falls; then the monitor's
contact-lost time (10 ms)."""


@dataclasses.dataclass(frozen=True)
class Timing:
    """Where a fault is injected: ``onset`` s into the run, the tool then at surface coordinate
    ``u_onset`` m (along x_W from the plate's centre) and moving at ``speed`` m/s along +u."""

    onset: float
    u_onset: float
    speed: float


@dataclasses.dataclass(frozen=True)
class FaultCase:
    """One row of the fault table.

    ``overrides`` gives the ``--set`` overrides of the fault fields for a ``Timing``;
    ``expected`` is the outcome the safety layer must reach; ``detect_within_s`` the time
    after the onset within which the monitor must report an event (None: the fault is
    expected to stay invisible, e.g. a drift the channel check cannot see); ``push_N`` the
    force the fault itself presses into the surface (excepted from the force limit);
    ``edge_u`` for a hole or a step, the surface coordinate u of its edge, m: its onset is the
    instant the pad's centre passes over that edge (from the run's own log, which until then
    is the reference's), not the nominal onset; ``actuator`` for a D/A or amplifier fault,
    the D/A channel that fails: its bound counts from the instant the fault is observable
    (``OBSERVABLE_FACTOR``), and a fault that never is need not be detected."""

    name: str
    what: str
    overrides: Callable[[Timing], list[str]]
    expected: str
    detect_within_s: float | None
    push_N: float = 0.0
    edge_u: Callable[[Timing], float] | None = None
    actuator: int | None = None


def _window(t: Timing, length: float) -> str:
    return f"start: {t.onset}, end: {t.onset + length}"


FAULTS: tuple[FaultCase, ...] = (
    FaultCase(
        "macro_encoder_dropout",
        "shoulder encoder (channel 1) loses its signal for good",
        lambda t: [f"hardware.encoder.dropouts=[{{channel: 1, start: {t.onset}}}]"],
        RETREATED,
        SENSOR_DETECTION_S,
    ),
    FaultCase(
        "macro_encoder_glitch",
        "5 spurious counts on the shoulder encoder (channel 1)",
        lambda t: [f"hardware.encoder.glitches=[{{channel: 1, time: {t.onset}, counts: 5}}]"],
        RETREATED,
        SENSOR_DETECTION_S,
    ),
    FaultCase(
        "micro_encoder_dropout",
        "micro arm 1 encoder (channel 5) loses its signal for good",
        lambda t: [f"hardware.encoder.dropouts=[{{channel: 5, start: {t.onset}}}]"],
        STOPPED,
        SENSOR_DETECTION_S,
    ),
    FaultCase(
        "micro_encoder_glitch",
        "5 spurious counts on micro arm 1's encoder (channel 5)",
        lambda t: [f"hardware.encoder.glitches=[{{channel: 5, time: {t.onset}, counts: 5}}]"],
        STOPPED,
        SENSOR_DETECTION_S,
    ),
    FaultCase(
        "macro_velocity_dropout",
        "the velocity unit's shoulder channel (1) stops reading for good",
        lambda t: [f"hardware.velocity.dropouts=[{{channel: 1, start: {t.onset}}}]"],
        RETREATED,
        SENSOR_DETECTION_S,
    ),
    FaultCase(
        "micro_velocity_dropout",
        "the velocity unit's micro arm 1 channel (5) stops reading for good",
        lambda t: [f"hardware.velocity.dropouts=[{{channel: 5, start: {t.onset}}}]"],
        STOPPED,
        SENSOR_DETECTION_S,
    ),
    FaultCase(
        "gauge_fz_stuck",
        "the f_z gauge channel (the normal force) repeats its code for good",
        lambda t: [f"hardware.gauges.faults=[{{channel: 2, kind: stuck, start: {t.onset}}}]"],
        RETREATED,
        SENSOR_DETECTION_S,
    ),
    FaultCase(
        "gauge_fz_stuck_clears",
        "the f_z gauge channel stuck for 0.2 s, then back (force control resumes by a ramp)",
        lambda t: [f"hardware.gauges.faults=[{{channel: 2, kind: stuck, {_window(t, 0.2)}}}]"],
        RETREATED,
        SENSOR_DETECTION_S,
    ),
    FaultCase(
        "gauge_fx_nan",
        "the f_x gauge bridge opens (NaN) for good: an axis the normal force does not need",
        lambda t: [f"hardware.gauges.faults=[{{channel: 0, kind: nan, start: {t.onset}}}]"],
        CARRIED_ON,
        SENSOR_DETECTION_S,
    ),
    FaultCase(
        "gauge_fz_saturated",
        "the f_z gauge bridge pinned beyond full scale for good",
        lambda t: [f"hardware.gauges.faults=[{{channel: 2, kind: saturated, start: {t.onset}}}]"],
        RETREATED,
        SENSOR_DETECTION_S,
    ),
    FaultCase(
        "gauge_fz_drift",
        "the f_z reading drifts up by 4 N/s (the true force falls as the law tracks F_d)",
        lambda t: [f"hardware.gauges.drifts=[{{channel: 2, rate: 4.0, start: {t.onset}}}]"],
        STOPPED,
        RESIDUAL_DETECTION_S,
    ),
    FaultCase(
        "dac_stuck",
        "the D/A channel of micro arm 1 (5) holds its output for good",
        lambda t: [f"hardware.dac.faults=[{{channel: 5, start: {t.onset}}}]"],
        STOPPED,
        MOTION_DETECTION_S,
        actuator=5,
    ),
    FaultCase(
        "amplifier_off",
        "the amplifier of micro arm 2 (D/A channel 6) stops driving its motor for good",
        lambda t: [f"hardware.dac.amplifier_off=[{{channel: 6, start: {t.onset}}}]"],
        STOPPED,
        MOTION_DETECTION_S,
        actuator=6,
    ),
    FaultCase(
        "amplifier_off_arm1",
        "the amplifier of micro arm 1 (D/A channel 5, ~0.3 N*m in the slide) stops driving "
        "its motor for good",
        lambda t: [f"hardware.dac.amplifier_off=[{{channel: 5, start: {t.onset}}}]"],
        STOPPED,
        MOTION_DETECTION_S,
        actuator=5,
    ),
    FaultCase(
        "amplifier_off_arm3",
        "the amplifier of micro arm 3 (D/A channel 7, ~0.9 N*m in the slide: the normal "
        "force's arm) stops driving its motor for good",
        lambda t: [f"hardware.dac.amplifier_off=[{{channel: 7, start: {t.onset}}}]"],
        STOPPED,
        MOTION_DETECTION_S,
        actuator=7,
    ),
    FaultCase(
        "overrun_force_unit",
        "unit2 (the force loop, its sensors and D/A) completes no task for 0.1 s",
        lambda t: [f"compute.overruns=[{{unit: unit2, {_window(t, 0.1)}}}]"],
        CARRIED_ON,
        None,
    ),
    FaultCase(
        "overrun_macro_unit",
        "unit3 (the macro's state, IK, servos and I/O) completes no task for 0.1 s",
        lambda t: [f"compute.overruns=[{{unit: unit3, {_window(t, 0.1)}}}]"],
        CARRIED_ON,
        None,
    ),
    FaultCase(
        "push_off",
        "a 60 N pull off the surface (+z_W) for 50 ms: contact lost, then regained",
        lambda t: [
            "disturbance.force_W=[0.0, 0.0, 60.0]",
            f"disturbance.start_s={t.onset}",
            "disturbance.duration_s=0.05",
        ],
        RETREATED,
        CONTACT_DETECTION_S,
    ),
    FaultCase(
        "surface_hole",
        "a 40 mm square pocket 12 mm deep across the path (wider than the 20 mm pad, deeper "
        "than X_0's 10 mm inside the surface: contact lost; the planner does not know)",
        lambda t: [
            f"robot.workpiece.hole={{u: {t.u_onset + HOLE_HALF_WIDTH_M}, v: 0.0, "
            f"half_width: {HOLE_HALF_WIDTH_M}, depth: 0.012}}"
        ],
        RETREATED,
        EDGE_DETECTION_S,
        edge_u=lambda t: t.u_onset,
    ),
    FaultCase(
        "surface_step",
        "the surface steps down 15 mm across the path (contact lost; the planner does not know)",
        lambda t: [f"robot.workpiece.step={{u: {t.u_onset}, height: 0.015}}"],
        RETREATED,
        EDGE_DETECTION_S,
        edge_u=lambda t: t.u_onset,
    ),
)
"""The fault table (name, physical meaning, fault fields, expected outcome, detection bound)."""

HOLE_HALF_WIDTH_M = 0.02
"""Half the side of the hole row's square pocket, m (40 mm, twice the pad's diameter: 0.8 s
of the 50 mm/s slide)."""
FULL_ONSET_S = 2.5
"""Onset of every fault in the full table, s: 0.9 s into the 3.4 s slide (which starts at
1.6 s), the tool 4 cm past the path's start and the force settled."""
QUICK_TASK = ("task.start_hold_s=0.1", "task.press_s=0.2")
"""The --quick table's task: a shorter settling hold and dwell (the slide starts at 1.1 s)."""
QUICK_ONSET_S = 1.45
"""Onset in the --quick table, s: 0.35 s into the slide, past its speed ramp."""
QUICK_AFTER_S = 0.55
"""Simulated time after the onset in the --quick table, s."""


def fault_names() -> list[str]:
    """The names of the table's rows, in order."""
    return [case.name for case in FAULTS]


def case(name: str) -> FaultCase:
    """The row called ``name``.

    Raises:
      ValueError: if there is no such row.
    """
    for row in FAULTS:
        if row.name == name:
            return row
    raise ValueError(f"fault {name!r}: not one of {fault_names()}")


def base_overrides(quick: bool) -> tuple[list[str], float]:
    """The reference run's overrides and the onset, s."""
    if quick:
        return [*QUICK_TASK, f"duration_s={QUICK_ONSET_S + QUICK_AFTER_S}"], QUICK_ONSET_S
    return [], FULL_ONSET_S


def timing(scenario: Scenario, onset: float) -> Timing:
    """Where the planner puts the tool at ``onset`` on ``scenario``'s plate."""
    from mm_drake.plan import EquilibriumPlan

    plan = EquilibriumPlan(scenario)
    sample = plan.evaluate(onset)
    u = float(sample.x[0] - scenario.robot.workpiece.position[0])
    return Timing(onset=onset, u_onset=u, speed=float(np.linalg.norm(sample.xd)))


def fault_scenario(row: FaultCase | None, quick: bool) -> tuple[Scenario, list[str], float]:
    """The scenario of a row (None: the fault-free reference), its fault overrides, the onset."""
    overrides, onset = base_overrides(quick)
    reference = load_scenario(SCENARIO, overrides)
    if row is None:
        return reference, [], onset
    fields = row.overrides(timing(reference, onset))
    scenario = load_scenario(SCENARIO, overrides + fields)
    scenario.name = row.name
    return scenario, fields, onset


def outcome_of(safety: dict | None, onset: float) -> tuple[str | None, float | None, list]:
    """(outcome, detection time after the onset in s, the events at or after the onset) from
    a summary's ``safety`` block; (None, None, []) without one."""
    if not safety:
        return None, None, []
    events = [e for e in safety.get("events", []) if e["t"] >= onset - 1e-9]
    detection = events[0]["t"] - onset if events else None
    if safety.get("final_mode") == "stop":
        return STOPPED, detection, events
    if any(e.get("reaction") in RETREAT_REACTIONS for e in events):
        return RETREATED, detection, events
    return CARRIED_ON, detection, events


def edge_onset(scenario: Scenario, log: dict, u_edge: float) -> float | None:
    """The first logged instant the pad's centre (``p_WTool``) is at or past surface
    coordinate ``u_edge`` (along x_W), s; None if it never gets there."""
    u = log["p_WTool"][:, 0] - scenario.robot.workpiece.position[0]
    past = np.flatnonzero(u >= u_edge)
    return float(log["t"][past[0]]) if past.size else None


def missing_torque(scenario: Scenario, log: dict, channel: int) -> np.ndarray:
    """|tau_healthy - tau_applied| of D/A ``channel`` per log row, N*m: tau_healthy is what a
    healthy channel makes of the command of its last write (``dac_write`` of the logged
    ``tau_command_*``, the D/A's input latch), tau_applied the logged ``tau_*``. Zero on a
    healthy channel; the command's lost part once the channel is stuck or its amplifier off."""
    from mm_drake.hardware.dac_amplifier import DacAmplifier, dac_write
    from mm_drake.params.hardware import dac_gear_ratios

    dac = DacAmplifier(scenario.hardware.dac, dac_gear_ratios(scenario.robot.macro.gear_ratio))
    command = np.concatenate([log["tau_command_macro"], log["tau_command_micro"]], axis=1)
    applied = np.concatenate([log["tau_macro"], log["tau_micro"]], axis=1)
    # One dac_write over the log's rows: each row is one "channel" of the kernel's loop, with
    # this channel's LSB and none stuck.
    rows = len(command)
    healthy = np.zeros(rows)
    dac_write(
        np.ascontiguousarray(command[:, channel]),
        np.zeros(rows),
        np.full(rows, dac.lsb[channel]),
        dac.code_min,
        dac.code_max,
        healthy,
        np.zeros(rows),  # valid: not used
        np.zeros(rows),  # saturated: not used
    )
    return np.abs(healthy - applied[:, channel])


def evaluate(
    row: FaultCase | None, scenario: Scenario, log: dict, summary: dict, onset: float
) -> dict:
    """The table's entry for one run (see the module docstring); for a row with an edge the
    onset is where the pad passes it (``edge_onset``)."""
    if row is not None and row.edge_u is not None:
        crossing = edge_onset(scenario, log, row.edge_u(timing(scenario, onset)))
        onset = crossing if crossing is not None else onset
    t = log["t"]
    force = np.linalg.norm(log["contact_force_W"], axis=1)
    after = t >= onset
    peak = float(force[after].max()) if after.any() else 0.0
    capacity = scenario.robot.micro.force_capacity
    push = row.push_N if row is not None else 0.0
    outcome, detection, events = outcome_of(summary.get("safety"), onset)
    finite = all(
        bool(np.all(np.isfinite(value)))
        for value in log.values()
        if np.issubdtype(np.asarray(value).dtype, np.number)
    )
    entry = dict(
        name=row.name if row is not None else "reference",
        what=row.what if row is not None else "no fault",
        onset_s=onset,
        peak_force_N=peak,
        limit_N=capacity + push,
        within_limit=peak <= capacity + push,
        detection_s=detection,
        detect_within_s=row.detect_within_s if row is not None else None,
        outcome=outcome,
        expected=row.expected if row is not None else CARRIED_ON,
        final_mode=(summary.get("safety") or {}).get("final_mode"),
        events=events,
        finite=finite,
    )
    bound = entry["detect_within_s"]
    entry["detected_in_time"] = (
        detection is None
        if bound is None
        else (detection is not None and detection <= bound + 1e-9)
    )
    entry["outcome_as_expected"] = outcome == entry["expected"]
    if row is not None and row.actuator is not None:
        _judge_actuator(entry, scenario, log, row.actuator)
    return entry


def _judge_actuator(entry: dict, scenario: Scenario, log: dict, channel: int) -> None:
    """The verdicts of a D/A or amplifier row (``OBSERVABLE_FACTOR``), in place: the bound
    counts from the instant the fault is observable; a fault never observable need not be
    detected (the run carries on or reaches the row's outcome). The literal verdict, the bound
    counted from the onset, is kept as ``detected_in_time_from_onset``."""
    onset, detection = entry["onset_s"], entry["detection_s"]
    missing = missing_torque(scenario, log, channel)
    after = log["t"] >= onset - 1e-9
    level = OBSERVABLE_FACTOR * scenario.safety.stuck_torque
    seen = np.flatnonzero(after & (missing >= level))
    observable = float(log["t"][seen[0]]) - onset if seen.size else None
    entry["detected_in_time_from_onset"] = entry["detected_in_time"]
    entry.update(
        observable_torque_Nm=level,
        missing_torque_peak_Nm=float(missing[after].max()) if after.any() else 0.0,
        observable_s=observable,
        detection_after_observable_s=(
            None if observable is None or detection is None else detection - observable
        ),
    )
    if observable is None:
        entry["detected_in_time"] = True
        entry["outcome_as_expected"] = entry["outcome"] in (CARRIED_ON, entry["expected"])
    else:
        entry["detected_in_time"] = (
            detection is not None and detection - observable <= entry["detect_within_s"] + 1e-9
        )


def run_fault(
    row: FaultCase | None, out_dir: Path | None = None, *, quick: bool
) -> tuple[dict, dict]:
    """Runs one row (None: the reference); returns (entry, log) with the entry's fault
    fields. With ``out_dir`` the run is also written there as a run folder
    (``run.run_scenario``: scenario, log, summary, plots); without, it is only simulated and
    its safety block taken from the log (``run.safety_summary``)."""
    from mm_drake.run import load_log, run_scenario, safety_summary, simulate

    scenario, fields, onset = fault_scenario(row, quick)
    if out_dir is None:
        log, _ = simulate(scenario, progress=False)
        summary = dict(safety=safety_summary(log))
    else:
        summary = run_scenario(scenario, out_dir, html=False, progress=False)
        log, _ = load_log(out_dir)
    entry = evaluate(row, scenario, log, summary, onset)
    entry["fields"] = fields
    entry["run"] = None if out_dir is None else str(out_dir)
    return entry, log


def run_table(
    out_dir: Path,
    *,
    quick: bool = False,
    names: list[str] | None = None,
    progress: Callable[[str], None] | None = print,
) -> dict:
    """Runs the reference and the rows ``names`` (default all) and writes
    ``out_dir/faults.json`` and ``out_dir/faults.png``; returns the table's data.

    Raises:
      ValueError: for an unknown fault name.
    """
    rows = [case(name) for name in names] if names is not None else list(FAULTS)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    entries, traces = [], []
    for row in [None, *rows]:
        name = row.name if row is not None else "reference"
        start = time.perf_counter()
        entry, log = run_fault(row, out_dir / "runs" / name, quick=quick)
        entry["wall_time_s"] = time.perf_counter() - start
        entries.append(entry)
        traces.append((log["t"], np.linalg.norm(log["contact_force_W"], axis=1)))
        if progress is not None:
            progress(_line(entry))
    data = dict(
        scenario=SCENARIO,
        quick=quick,
        force_capacity_N=entries[0]["limit_N"],
        outcomes=list(OUTCOMES),
        faults=entries,
    )
    (out_dir / "faults.json").write_text(json.dumps(data, indent=2) + "\n")
    plot_table(entries, traces, out_dir / "faults.png")
    return data


def _line(entry: dict) -> str:
    detection = entry["detection_s"]
    seen = "-" if detection is None else f"{1e3 * detection:6.1f} ms"
    verdict = "ok" if entry["within_limit"] and entry["finite"] else "LIMIT BROKEN"
    expected = "" if entry["outcome_as_expected"] else f" (expected {entry['expected']})"
    late = "" if entry["detected_in_time"] else " (late)"
    observable = ""
    if "observable_s" in entry:
        at = entry["observable_s"]
        observable = (
            f"  observable {'never' if at is None else f'+{1e3 * at:.0f} ms'}"
            f" (missing torque peak {entry['missing_torque_peak_Nm']:.3f} N*m)"
        )
    return (
        f"{entry['name']:24} peak {entry['peak_force_N']:7.2f} N / {entry['limit_N']:5.1f} N "
        f"{verdict:12} detected {seen:>9}{late}  {entry['outcome']}{expected}{observable}"
        f"  [{entry['wall_time_s']:.0f} s]"
    )


def plot_table(entries: list[dict], traces: list, path: Path) -> None:
    """Small multiples of |contact force| against time, one panel per run, the onset, the
    first event, the force limit and, for a D/A or amplifier row, the instant its fault is
    observable drawn."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    columns = 4
    rows = math.ceil(len(entries) / columns)
    figure, axes = plt.subplots(
        rows, columns, figsize=(4.0 * columns, 2.4 * rows), sharex=True, squeeze=False
    )
    for ax in axes.flat[len(entries) :]:
        ax.set_visible(False)
    for ax, entry, (t, force) in zip(axes.flat, entries, traces, strict=False):
        ax.plot(t, force, lw=0.8, color="C0")
        ax.axhline(entry["limit_N"], color="C3", lw=0.8, ls="--", label="limit")
        ax.axvline(entry["onset_s"], color="0.4", lw=0.8, ls=":", label="onset")
        if entry["detection_s"] is not None:
            ax.axvline(entry["onset_s"] + entry["detection_s"], color="C1", lw=0.8, label="event")
        if entry.get("observable_s") is not None:
            ax.axvline(
                entry["onset_s"] + entry["observable_s"],
                color="C2",
                lw=0.8,
                ls="-.",
                label="observable",
            )
        ax.set_ylim(0.0, max(1.15 * entry["limit_N"], 1.05 * entry["peak_force_N"]))
        colour = "black" if entry["within_limit"] and entry["outcome_as_expected"] else "C3"
        ax.set_title(
            f"{entry['name']}: {entry['peak_force_N']:.1f} N, {entry['outcome']}",
            fontsize=8,
            color=colour,
        )
        ax.tick_params(labelsize=7)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]", fontsize=8)
    for ax in axes[:, 0]:
        ax.set_ylabel("|contact force| [N]", fontsize=8)
    axes.flat[0].legend(fontsize=6, loc="upper left")
    figure.suptitle(
        f"{SCENARIO}: faults injected mid-slide (dashed red: force limit; dotted: onset; "
        "orange: first safety event; dash-dot green: a D/A or amplifier fault observable)",
        fontsize=10,
    )
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)


def add_faults_parser(subparsers) -> None:
    """Registers the ``faults`` sub-command."""
    parser = subparsers.add_parser(
        "faults",
        help="run the fault table (faults injected mid-slide) and tabulate the outcomes",
        description="Runs approach_slide_leave once without a fault and once per fault of the "
        f"table ({len(FAULTS)} faults),\neach injected mid-slide, and writes OUT/faults.json "
        "(per fault: the fault fields, onset,\npeak contact force after it, the limit, "
        "detection time, outcome and expected outcome, NaN check),\nOUT/faults.png (force "
        "against time per fault) and one run folder per fault under OUT/runs/.",
        epilog="examples:\n  mm-drake faults --out out/faults\n"
        "  mm-drake faults --out out/faults_quick --quick\n"
        "  mm-drake faults --only gauge_fz_stuck --only push_off",
    )
    parser.add_argument("--out", default="out/faults", help="output directory")
    parser.add_argument(
        "--quick",
        action="store_true",
        help=f"short runs: the fault {QUICK_AFTER_S} s after an onset {QUICK_ONSET_S} s in",
    )
    parser.add_argument(
        "--only",
        action="append",
        choices=fault_names(),
        metavar="FAULT",
        help="run only this fault (repeatable; one of: " + ", ".join(fault_names()) + ")",
    )
    parser.set_defaults(func=_faults_command)


def _faults_command(args: argparse.Namespace) -> None:
    data = run_table(Path(args.out), quick=args.quick, names=args.only)
    bad = [
        e["name"]
        for e in data["faults"]
        if not (e["within_limit"] and e["finite"] and e["outcome_as_expected"])
    ]
    print(f"wrote {args.out}/faults.json, faults.png")
    if bad:
        print(f"not as expected: {', '.join(bad)}")
