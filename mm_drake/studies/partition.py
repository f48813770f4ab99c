"""How force tracking degrades with the force-group rate and with inter-unit latency: where the
approach-slide-leave loop of Figure 8 goes unstable.

Two sweeps of whole closed-loop runs of ``approach_slide_leave`` (the paper's Figure 8 task):

* **Rate.** The force-dependent group of Figure 11 at ``force_rate`` F (4, 2, 1, 0.5 kHz ...),
  with everything it reads and writes moved with it: T = 1/F is the period of the encoders,
  the velocity unit, the gauge A/D and the D/A; the position-only group runs at F / 4 (the
  default 2000 / 500 Hz ratio); the velocity unit's timer/count threshold follows its
  derivation, floor(sqrt(timer_clock T)) + 1/2 ticks (``VelocityParams.threshold``); the macro
  servos never run faster than their encoders and D/A, period max(servo period, T) (the model
  has one encoder and one D/A description for all eight joints). The plant's discrete step h
  stays 0.5 ms unless T is shorter: a discrete MultibodyPlant reads its actuation input once
  per step, so a D/A faster than the plant would be invisible; at 4 kHz h = T = 0.25 ms, and a
  control run at 2 kHz with h = 0.25 ms separates the effect of the step from that of the rate.
  The gauges' ``input_period`` is h (the wrench changes only at plant steps). T must be a whole
  number of plant steps. Each rate is run twice: with the compute partition's latencies on the
  wires (when the partition of four C31s can meet the rate; else it is reported infeasible with
  the unit that is over) and with ideal compute (direct wires), which isolates the sampling.

* **Latency.** At the nominal rate, ``ComputeConfig.extra_latency`` d is added to every message
  between two units (a transport delay that loads no unit, see its provenance). Scaling the
  mailbox costs instead would overload the units long before the latency reached a millisecond
  (the refused partition says so), so it could not show where the loop itself fails. Two
  partitions: the paper's (the force loop and its sensors and D/A on one unit, so d reaches the
  position group, the macro state and the macro centring loop only) and one with the gauge A/D
  read on unit 3 (the force feedback f itself crosses units and arrives d late).

A run is **unstable** when it fails (an exception or a non-finite state), diverges (|f| beyond
``divergence_factor`` times the force capacity: the run is stopped there), loses contact in the
slide (normal force below ``contact_fraction`` F_d after the settling time), exceeds the force
capacity, drives the micro to its workspace limit, sets an impedance fault after the start hold
(the law's initialization may flag the force readings at t = 0, before the A/D's first
read), or tracks with an RMS error above ``rms_fraction`` F_d. The boundary is bracketed
between the last stable and the first unstable value of each sweep and narrowed by ``refine``
rounds of two more runs each.

Every case is plain data (the base scenario name and its overrides), run through the sweep
engine (``mm_drake.sweep.run_cases``): each worker builds its own diagram from it; each case's
record is saved as it finishes, in ``OUT/cases/<case>/record.json`` and a row of
``OUT/results.csv``; a case whose worker dies is recorded as unstable (``crash``) and the study
goes on; ``resume`` keeps the cases an interrupted study had finished. The latencies are the
partition's, on the task graph's messages (``mm_drake.compute.task_graph``).
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from pathlib import Path

import numpy as np

from mm_drake import sweep
from mm_drake.params.base import param, validate

BASE_SCENARIO = "approach_slide_leave"
POSITION_RATIO = 4
"""force_rate / position_rate in every case (the default 2000 Hz / 500 Hz)."""
DEFAULT_WORKERS = None
"""Simulations at once by default: None, one per core (``os.cpu_count()``)."""
PARTITIONS = ("paper", "gauges_remote")
"""``paper``: the default assignment (ComputeConfig); ``gauges_remote``: adc_read on unit 3, so
the force readings reach the force group on unit 2 through the mailbox."""
REMOTE_GAUGE_UNIT = "unit3"

DEFAULT_RATES = (4000.0, 2000.0, 1000.0, 500.0, 250.0, 125.0)
DEFAULT_LATENCIES = (0.0, 1e-3, 2e-3, 5e-3, 10e-3, 20e-3, 50e-3, 100e-3, 200e-3)
QUICK_RATES = (2000.0, 500.0)
QUICK_LATENCIES = (0.0, 5e-3)
QUICK_DURATION = 2.0
"""Simulated time of a quick case, s: the approach, the press and 0.4 s of slide (the figures
are taken from 0.2 s into the slide)."""
REFINE_STEP = 5e-4
"""Periods of the refined rates are whole multiples of this plant step, s."""
PROGRESS_STEP = 0.05
"""Simulated time between the divergence checks, s."""


@dataclasses.dataclass(frozen=True)
class StabilityCriteria:
    """When a run counts as unstable (module docstring)."""

    contact_fraction: float = param(
        0.1,
        unit="-",
        upper=1.0,
        source="study threshold: a normal force below 10 % of F_d during the slide is contact "
        "lost (the nominal run stays within 5 % of F_d)",
    )
    rms_fraction: float = param(
        0.25,
        unit="-",
        source="study threshold: an RMS normal-force error above 25 % of F_d (2.5 N at 10 N, "
        "twenty times the nominal run's) is no longer force control",
    )
    divergence_factor: float = param(
        3.0,
        unit="-",
        source="study threshold: a contact force three times the micro's 3 kg capacity (§1) "
        "is a diverged loop; the run is stopped there to save time",
    )


@dataclasses.dataclass(frozen=True)
class StudyCase:
    """One closed-loop run: a base scenario and the overrides of this case.

    ``sweep`` is "rate" or "latency"; ``compute`` "partition" (the partition's latencies on the
    wires) or "ideal" (direct wires); ``partition`` one of PARTITIONS."""

    sweep: str
    force_rate: float
    extra_latency: float
    compute: str
    partition: str
    plant_step: float
    overrides: tuple[str, ...]
    base: str = BASE_SCENARIO

    @property
    def label(self) -> str:
        return (
            f"{self.sweep}: {self.force_rate:g} Hz, h {self.plant_step * 1e3:g} ms, "
            f"+{self.extra_latency * 1e3:g} ms, {self.compute}/{self.partition}"
        )

    @property
    def name(self) -> str:
        """The case's folder name in the study's output."""
        return (
            f"{self.sweep}-{self.force_rate:g}Hz-h{self.plant_step * 1e3:g}ms-"
            f"{self.extra_latency * 1e3:g}ms-{self.compute}-{self.partition}"
        )


def velocity_threshold(timer_clock: float, sample_period: float) -> float:
    """The velocity unit's timer/count switch for a read every ``sample_period``, ticks: the
    timer's quantisation 1/P beats the count difference's 1/n, n = timer_clock T / P, for
    P > sqrt(timer_clock T); P is whole, so the middle of (floor, floor + 1] picks it
    (``VelocityParams.threshold``: 7.5 ticks at 0.5 ms and 100 kHz)."""
    return math.floor(math.sqrt(timer_clock * sample_period)) + 0.5


def rate_overrides(
    force_rate: float, *, plant_step: float | None = None, base: str = BASE_SCENARIO
) -> tuple[tuple[str, ...], float]:
    """The overrides that run the force group at ``force_rate`` Hz with its sensors, D/A and
    position group moved with it (module docstring), and the plant step they use.

    Args:
      force_rate: F, Hz, > 0.
      plant_step: h, s; default min(base step, 1 / F).

    Raises:
      ValueError: if F is not positive and finite, or 1 / F is not a whole number of plant steps.
    """
    from mm_drake.scenario import load_scenario

    if not (isinstance(force_rate, int | float) and math.isfinite(force_rate) and force_rate > 0):
        raise ValueError(f"force_rate = {force_rate!r}: must be a finite number > 0 Hz")
    scenario = load_scenario(base)
    period = 1.0 / force_rate
    step = min(scenario.time_step, period) if plant_step is None else plant_step
    if not (isinstance(step, int | float) and math.isfinite(step) and step > 0):
        raise ValueError(f"plant_step = {step!r}: must be a finite number > 0 s")
    ratio = period / step
    if abs(ratio - round(ratio)) > 1e-9 * ratio:
        raise ValueError(
            f"force_rate = {force_rate} Hz: its period {period} s must be a whole number of "
            f"plant steps ({step} s)"
        )
    hardware = "hardware"
    threshold = velocity_threshold(scenario.hardware.velocity.timer_clock, period)
    servo = max(scenario.macro_control.servo.period, period)
    overrides = (
        f"time_step={step!r}",
        f"impedance.force_rate={force_rate!r}",
        f"impedance.position_rate={force_rate / POSITION_RATIO!r}",
        f"{hardware}.encoder.sample_period={period!r}",
        f"{hardware}.velocity.sample_period={period!r}",
        f"{hardware}.velocity.threshold={threshold!r}",
        f"{hardware}.gauges.sample_period={period!r}",
        f"{hardware}.gauges.input_period={step!r}",
        f"{hardware}.dac.sample_period={period!r}",
        f"macro_control.servo.period={servo!r}",
    )
    return overrides, step


def make_case(
    sweep: str,
    force_rate: float,
    *,
    extra_latency: float = 0.0,
    compute: str = "partition",
    partition: str = "paper",
    plant_step: float | None = None,
    duration: float | None = None,
    base: str = BASE_SCENARIO,
) -> StudyCase:
    """A case at ``force_rate`` Hz with ``extra_latency`` s on every inter-unit message.

    Raises:
      ValueError: for an unknown sweep, compute or partition, a negative latency or a bad rate.
    """
    if sweep not in ("rate", "latency"):
        raise ValueError(f"sweep = {sweep!r}: must be 'rate' or 'latency'")
    if compute not in ("partition", "ideal"):
        raise ValueError(f"compute = {compute!r}: must be 'partition' or 'ideal'")
    if partition not in PARTITIONS:
        raise ValueError(f"partition = {partition!r}: must be one of {PARTITIONS}")
    if not (math.isfinite(extra_latency) and extra_latency >= 0.0):
        raise ValueError(f"extra_latency = {extra_latency!r}: must be a finite number >= 0 s")
    overrides, step = rate_overrides(force_rate, plant_step=plant_step, base=base)
    overrides += (f"compute.extra_latency={extra_latency!r}",)
    if duration is not None:
        overrides += (f"duration_s={duration!r}",)
    return StudyCase(sweep, force_rate, extra_latency, compute, partition, step, overrides, base)


def case_scenario(case: StudyCase):
    """The validated Scenario of ``case`` (its overrides and, for ``gauges_remote``, adc_read
    assigned to unit 3)."""
    from mm_drake.scenario import load_scenario

    scenario = load_scenario(case.base, list(case.overrides))
    if case.partition == "gauges_remote":
        compute = scenario.compute
        assignment = [
            dataclasses.replace(a, unit=REMOTE_GAUGE_UNIT) if a.task == "adc_read" else a
            for a in compute.assignment
        ]
        scenario = dataclasses.replace(
            scenario, compute=dataclasses.replace(compute, assignment=assignment)
        )
        validate(scenario)
    return scenario


def partition_summary(case: StudyCase) -> dict:
    """Whether the case's partition meets its rates, its largest load and the latencies of the
    messages into the force group, s."""
    from mm_drake.compute.partition import default_tasks, evaluate

    scenario = case_scenario(case)
    report = evaluate(default_tasks(scenario), scenario.compute)
    return dict(
        feasible=report.feasible,
        violations=list(report.violations),
        max_utilisation=report.max_utilisation,
        latency_into_force_group_s={
            c.sender: c.latency if math.isfinite(c.latency) else None
            for c in report.connections
            if c.receiver == "impedance_force"
        },
    )


def _normal_force_in_slide(scenario, log: dict) -> np.ndarray:
    """The normal force in the slide's tracking window (as ``run.task_figures``), N."""
    from mm_drake.plan import SLIDE
    from mm_drake.run import SETTLE_S

    t, phase = log["t"], log["phase"]
    sliding = np.flatnonzero(phase == SLIDE)
    if not sliding.size:
        return np.zeros(0)
    window = (phase == SLIDE) & (t >= t[sliding[0]] + SETTLE_S)
    return np.einsum("ij,ij->i", log["contact_force_W"][window], -log["o_d"][window])


def _simulate(scenario, apply_partition: bool, criteria: StabilityCriteria):
    """Runs the diagram, stopping early on divergence; returns (log or None, note, wall s)."""
    from pydrake.systems.analysis import Simulator

    from mm_drake.diagram import build_diagram
    from mm_drake.run import collect_log

    robot = build_diagram(scenario, apply_partition=apply_partition)
    simulator = Simulator(robot.diagram)
    context = simulator.get_mutable_context()
    robot.initialize(context)
    station = robot.station.diagram
    station_context = station.GetMyContextFromRoot(context)
    force_port = station.GetOutputPort("contact_force_W")
    limit = criteria.divergence_factor * scenario.robot.micro.force_capacity
    start = time.perf_counter()
    simulator.Initialize()
    note = None
    steps = int(np.ceil(scenario.duration_s / PROGRESS_STEP))
    for k in range(1, steps + 1):
        simulator.AdvanceTo(min(k * PROGRESS_STEP, scenario.duration_s))
        force = force_port.Eval(station_context)
        if not np.all(np.isfinite(force)) or np.linalg.norm(force) > limit:
            note = (
                f"diverged: |f| = {np.linalg.norm(force):.3g} N at t = {context.get_time():.2f} s"
            )
            break
    wall = time.perf_counter() - start
    _, logged = robot.log_arrays(context)
    state = logged["state"]
    if not np.all(np.isfinite(state)):
        return None, "non-finite plant state", wall
    return collect_log(robot, context), note, wall


def assess(scenario, log: dict, criteria: StabilityCriteria) -> tuple[dict, list[str]]:
    """The figures of a run and the reasons (empty when stable) it counts as unstable."""
    from mm_drake.run import task_figures

    figures = task_figures(scenario, log)
    desired = scenario.task.desired_force_N
    normal = _normal_force_in_slide(scenario, log)
    figures["min_slide_normal_force_N"] = float(normal.min()) if normal.size else None
    micro = scenario.robot.micro
    reasons = []
    if normal.size and normal.min() < criteria.contact_fraction * desired:
        reasons.append(f"contact lost in the slide (min normal force {normal.min():.2f} N)")
    if not figures["force_within_capacity"]:
        reasons.append(f"force {figures['max_force_N']:.1f} N over capacity")
    if max(figures["max_micro_offset_m"]) >= micro.workspace_half_width:
        reasons.append("micro at its workspace limit")
    fault = log.get("impedance_fault")
    moving = log["t"] >= scenario.task.start_hold_s
    if fault is not None and np.any(fault[moving] != 0.0):
        first = log["t"][moving][np.flatnonzero(np.any(fault[moving] != 0.0, axis=1))[0]]
        reasons.append(f"impedance fault at t = {first:.3f} s")
    rms = figures.get("normal_force_rms_error_N")
    if rms is None:
        reasons.append("no slide samples")
    elif rms > criteria.rms_fraction * desired:
        reasons.append(f"RMS error {rms:.2f} N > {criteria.rms_fraction * desired:.2f} N")
    return figures, reasons


_FIGURE_KEYS = (
    "normal_force_rms_error_N",
    "normal_force_max_error_N",
    "mean_normal_force_N",
    "min_slide_normal_force_N",
    "max_force_N",
    "first_touch_peak_ratio",
    "max_micro_offset_m",
)


def _record(case: StudyCase, **fields) -> dict:
    """A case's record: the case as plain data, its label and ``fields``."""
    record = dict(case=dataclasses.asdict(case), label=case.label)
    record["case"]["overrides"] = list(case.overrides)
    record.update(fields)
    return record


def _failed_record(case: StudyCase, reason: str) -> dict:
    """The record of a case that produced no figures: unstable for ``reason``."""
    return _record(case, stable=False, reasons=[reason], figures={}, wall_s=None)


def run_case(case: StudyCase, criteria: StabilityCriteria | None = None) -> dict:
    """Simulates one case (in a worker: it builds its own diagram) and returns its record:
    the case, ``stable``, ``reasons``, the figures (None where the run produced none) and the
    wall time."""
    criteria = StabilityCriteria() if criteria is None else criteria
    try:
        scenario = case_scenario(case)
        log, note, wall = _simulate(scenario, case.compute == "partition", criteria)
    except (RuntimeError, ValueError, SystemExit) as error:
        return _failed_record(case, f"failed: {error}")
    figures, reasons = ({}, []) if log is None else assess(scenario, log, criteria)
    if note is not None:
        reasons.insert(0, note)
    return _record(
        case,
        stable=not reasons,
        reasons=reasons,
        figures={key: figures.get(key) for key in _FIGURE_KEYS},
        wall_s=wall,
    )


def _run_into(case: sweep.Case, folder: Path) -> dict:
    """The sweep engine's ``run_one``: the case's record, also written to ``folder``."""
    record = run_case(case.data)
    folder.mkdir(parents=True)
    (folder / "record.json").write_text(json.dumps(record, indent=2) + "\n")
    return record


def run_cases(
    cases: list[StudyCase],
    *,
    out_dir: Path,
    workers: int | None = DEFAULT_WORKERS,
    progress: bool = True,
    resume: bool = False,
    spec: dict | None = None,
) -> list[dict]:
    """Runs ``cases`` on ``workers`` processes through the sweep engine into ``out_dir``
    (``mm_drake.sweep.run_cases``, with ``spec`` and ``resume``); their records in the cases'
    order, a case that did not finish (its worker died, an unexpected error) as unstable.

    Raises:
      ValueError: if ``workers`` is not None or an integer >= 1.
    """
    results = sweep.run_cases(
        [sweep.Case(case.name, _case_params(case), data=case) for case in cases],
        _run_into,
        out_dir=out_dir,
        workers=workers,
        progress=progress,
        resume=resume,
        spec=spec,
    )
    return [
        result.result if result.ok else _failed_record(case, f"{result.status}: {result.error}")
        for case, result in zip(cases, results, strict=True)
    ]


def _case_params(case: StudyCase) -> dict:
    """The values of a case that results.csv shows."""
    names = ("sweep", "force_rate", "extra_latency", "compute", "partition", "plant_step")
    return {name: getattr(case, name) for name in names}


def bracket(values: list[float], stable: list[bool], *, unstable_above: bool) -> dict:
    """The stability boundary of a sweep: the last stable value before the first unstable one,
    walking from the benign end (low latency, or high rate when ``unstable_above`` is False)."""
    order = sorted(range(len(values)), key=lambda k: values[k], reverse=not unstable_above)
    last_stable = first_unstable = None
    for k in order:
        if stable[k]:
            last_stable = values[k]
        else:
            first_unstable = values[k]
            break
    return dict(last_stable=last_stable, first_unstable=first_unstable)


def _refine_rates(lo: float, hi: float, step: float) -> list[float]:
    """Two rates between a stable ``hi`` and an unstable ``lo`` Hz, on periods that are whole
    numbers of plant steps (geometric thirds); empty when the grid has nothing between."""
    k_hi, k_lo = 1.0 / (hi * step), 1.0 / (lo * step)
    ks = sorted(
        {round(k_hi ** (2 / 3) * k_lo ** (1 / 3)), round(k_hi ** (1 / 3) * k_lo ** (2 / 3))}
    )
    return [1.0 / (k * step) for k in ks if k_hi < k < k_lo]


def _refine_latencies(lo: float, hi: float, grid: float = 1e-4) -> list[float]:
    """Two latencies between a stable ``lo`` and an unstable ``hi`` s (thirds, on a 0.1 ms
    grid; geometric when lo > 0); empty when the grid has nothing between."""
    if lo > 0.0:
        points = [lo ** (2 / 3) * hi ** (1 / 3), lo ** (1 / 3) * hi ** (2 / 3)]
    else:
        points = [hi / 3.0, 2.0 * hi / 3.0]
    snapped = sorted({round(p / grid) * grid for p in points})
    return [p for p in snapped if lo < p < hi]


@dataclasses.dataclass
class StudyConfig:
    """What the study runs (module docstring)."""

    rates: tuple[float, ...] = DEFAULT_RATES
    latencies: tuple[float, ...] = DEFAULT_LATENCIES
    nominal_rate: float = 2000.0
    duration: float | None = None
    refine: int = 1
    control_run: bool = True
    workers: int = DEFAULT_WORKERS

    @classmethod
    def quick(cls) -> StudyConfig:
        return cls(
            rates=QUICK_RATES,
            latencies=QUICK_LATENCIES,
            duration=QUICK_DURATION,
            refine=0,
            control_run=False,
        )


class _Summaries(dict):
    """partition_summary per (overrides, partition): the ideal and the partitioned run of one
    rate share it."""

    def of(self, case: StudyCase) -> dict:
        key = (case.overrides, case.partition)
        if key not in self:
            self[key] = partition_summary(case)
        return self[key]


def _rate_cases(config: StudyConfig, rates, summaries: _Summaries) -> list[StudyCase]:
    """Per rate the ideal-compute case and, when its partition is feasible, the partitioned."""
    cases = []
    for rate in rates:
        ideal = make_case("rate", rate, compute="ideal", duration=config.duration)
        cases.append(ideal)
        if summaries.of(ideal)["feasible"]:
            cases.append(make_case("rate", rate, duration=config.duration))
    return cases


def _latency_cases(config: StudyConfig, latencies, partitions=PARTITIONS) -> list[StudyCase]:
    return [
        make_case(
            "latency",
            config.nominal_rate,
            extra_latency=latency,
            partition=partition,
            duration=config.duration,
        )
        for partition in partitions
        for latency in latencies
    ]


def _series(records: list[dict], **match) -> list[dict]:
    chosen = [r for r in records if all(r["case"][k] == v for k, v in match.items())]
    key = "force_rate" if match.get("sweep") == "rate" else "extra_latency"
    return sorted(chosen, key=lambda r: r["case"][key])


def _boundaries(records: list[dict]) -> dict:
    out = {}
    for compute in ("ideal", "partition"):
        series = _series(records, sweep="rate", compute=compute)
        out[f"rate_{compute}"] = bracket(
            [r["case"]["force_rate"] for r in series],
            [r["stable"] for r in series],
            unstable_above=False,
        )
    for partition in PARTITIONS:
        series = _series(records, sweep="latency", partition=partition)
        out[f"latency_{partition}"] = bracket(
            [r["case"]["extra_latency"] for r in series],
            [r["stable"] for r in series],
            unstable_above=True,
        )
    return out


def _is_control(record: dict) -> bool:
    case = record["case"]
    return case["sweep"] == "rate" and case["plant_step"] < min(5e-4, 1.0 / case["force_rate"])


def run_study(
    config: StudyConfig, out_dir: Path, *, progress: bool = True, resume: bool = False
) -> dict:
    """Runs both sweeps (and the refinement rounds), writes ``partition_study.json`` and
    ``partition_study.png`` into ``out_dir`` and returns the JSON's content; each case's
    record is kept under ``out_dir`` as it finishes (module docstring), and with ``resume``
    the cases an interrupted study of the same config had finished are not run again."""
    out_dir = Path(out_dir)
    settings = dataclasses.asdict(config)
    del settings["workers"]
    spec = dict(study="rates", scenario=BASE_SCENARIO, config=settings)
    engine = dict(out_dir=out_dir, workers=config.workers, progress=progress, spec=spec)
    summaries = _Summaries()
    cases = _rate_cases(config, config.rates, summaries) + _latency_cases(config, config.latencies)
    if config.control_run:
        cases.append(
            make_case(
                "rate",
                config.nominal_rate,
                plant_step=2.5e-4,
                compute="ideal",
                duration=config.duration,
            )
        )
    records = run_cases(cases, resume=resume, **engine)
    for _ in range(config.refine):
        main = [r for r in records if not _is_control(r)]
        bounds = _boundaries(main)
        extra = []
        for compute in ("ideal", "partition"):
            b = bounds[f"rate_{compute}"]
            if b["last_stable"] is not None and b["first_unstable"] is not None:
                for rate in _refine_rates(b["first_unstable"], b["last_stable"], REFINE_STEP):
                    case = make_case("rate", rate, compute=compute, duration=config.duration)
                    if compute == "ideal" or summaries.of(case)["feasible"]:
                        extra.append(case)
        for partition in PARTITIONS:
            b = bounds[f"latency_{partition}"]
            if b["last_stable"] is not None and b["first_unstable"] is not None:
                refined = _refine_latencies(b["last_stable"], b["first_unstable"])
                extra += _latency_cases(config, refined, partitions=(partition,))
        if not extra:
            break
        cases += extra
        records += run_cases(extra, resume=True, **engine)
    for case, record in zip(cases, records, strict=True):
        record["partition"] = summaries.of(case)
    main = [r for r in records if not _is_control(r)]
    result = dict(
        scenario=BASE_SCENARIO,
        position_ratio=POSITION_RATIO,
        nominal_rate_hz=config.nominal_rate,
        duration_s=config.duration,
        criteria=dataclasses.asdict(StabilityCriteria()),
        boundaries=_boundaries(main),
        control_runs=[r for r in records if _is_control(r)],
        cases=main,
    )
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "partition_study.json").write_text(json.dumps(result, indent=2) + "\n")
    plot_study(result, out_dir / "partition_study.png")
    return result


def _error_axes(ax, xs, records, label, colour, scale):
    """RMS and max error of ``records`` against ``xs`` (times ``scale``); unstable runs crossed
    in red at the top of the axes (their figures, where any, are drawn too)."""
    x = np.asarray(xs, dtype=float) * scale
    for key, style, name in (
        ("normal_force_rms_error_N", "-o", "RMS"),
        ("normal_force_max_error_N", "--s", "max"),
    ):
        values = [r["figures"].get(key) for r in records]
        y = np.array([np.nan if v is None else v for v in values], dtype=float)
        ax.plot(x, y, style, color=colour, label=f"{name} error, {label}", markersize=5)
    bad = [k for k, r in enumerate(records) if not r["stable"]]
    if bad:
        ax.plot(
            x[bad],
            np.full(len(bad), 0.95),
            "x",
            color="red",
            markersize=11,
            mew=2,
            transform=ax.get_xaxis_transform(),
        )


def _mark_boundary(ax, bound: dict, scale: float, unstable_above: bool, colour: str) -> str:
    """Dotted line between the last stable and the first unstable value, the unstable side
    shaded; returns the boundary's description."""
    stable, unstable = bound["last_stable"], bound["first_unstable"]
    if unstable is None:
        return f"stable up to {stable * scale:g}" if stable is not None else "no runs"
    if stable is None:
        edge = unstable
    else:
        edge = math.sqrt(stable * unstable) if stable > 0 else 0.5 * unstable
    ax.axvline(edge * scale, color=colour, linestyle=":", linewidth=2)
    lo, hi = ax.get_xlim()
    if unstable_above:
        ax.axvspan(edge * scale, hi, color=colour, alpha=0.08)
    else:
        ax.axvspan(lo, edge * scale, color=colour, alpha=0.08)
    ax.set_xlim(lo, hi)
    if stable is None:
        return f"unstable from {unstable * scale:g}"
    return f"boundary between {stable * scale:.4g} (stable) and {unstable * scale:.4g} (unstable)"


def plot_study(result: dict, path: Path) -> Path:
    """Force RMS and max error against the force-group rate and against the added latency,
    unstable runs crossed in red, the stability boundaries dotted with the unstable side
    shaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    cases, bounds = result["cases"], result["boundaries"]
    fig, (left, right) = plt.subplots(1, 2, figsize=(14, 5.5))
    rates = sorted({r["case"]["force_rate"] for r in cases if r["case"]["sweep"] == "rate"})
    notes = []
    for compute, colour in (("ideal", "tab:blue"), ("partition", "tab:orange")):
        series = _series(cases, sweep="rate", compute=compute)
        if series:
            _error_axes(
                left, [r["case"]["force_rate"] for r in series], series, compute, colour, 1.0
            )
    left.set_xscale("log")
    left.set_yscale("log")
    left.xaxis.set_major_locator(matplotlib.ticker.FixedLocator(rates))
    left.xaxis.set_major_formatter(matplotlib.ticker.FormatStrFormatter("%.0f"))
    left.xaxis.set_minor_locator(matplotlib.ticker.NullLocator())
    left.tick_params(axis="x", labelrotation=45)
    for compute, colour in (("ideal", "tab:blue"), ("partition", "tab:orange")):
        notes.append(
            f"{compute}: " + _mark_boundary(left, bounds[f"rate_{compute}"], 1.0, False, colour)
        )
    left.set_xlabel("force-group rate F, Hz (sensors and D/A at F, position group at F/4)")
    left.set_ylabel("normal-force error in the slide, N")
    left.set_title("Force tracking vs force-group rate (Hz)")
    left.legend(fontsize=7, loc="center right")
    left.text(0.02, 0.02, "\n".join(notes), transform=left.transAxes, fontsize=7)
    notes = []
    for partition, colour in (("paper", "tab:green"), ("gauges_remote", "tab:purple")):
        series = _series(cases, sweep="latency", partition=partition)
        if series:
            _error_axes(
                right, [r["case"]["extra_latency"] for r in series], series, partition, colour, 1e3
            )
    right.set_xscale("symlog", linthresh=1.0)
    right.set_yscale("log")
    for partition, colour in (("paper", "tab:green"), ("gauges_remote", "tab:purple")):
        text = _mark_boundary(right, bounds[f"latency_{partition}"], 1e3, True, colour)
        notes.append(f"{partition}: {text} ms")
    right.set_xlabel(
        f"extra latency on every inter-unit message, ms (at {result['nominal_rate_hz']:g} Hz)"
    )
    right.set_title("Force tracking vs inter-unit latency")
    right.legend(fontsize=7, loc="center right")
    right.text(0.02, 0.02, "\n".join(notes), transform=right.transAxes, fontsize=7)
    for ax in (left, right):
        ax.grid(True, which="both", alpha=0.3)
    fig.suptitle(f"{result['scenario']}: red x = unstable run; dotted = stability boundary")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
