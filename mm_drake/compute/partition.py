"""What a compute partition implies: loads, response times, latencies (paper §2.0, §4.0).

Tasks, rates and messages are the task graph's (``mm_drake.compute.task_graph``): every task's
period is read from the scenario field its system uses (:func:`tasks_from_scenario`), so the
partition and the simulation share one set of rates, and every message is one diagram port.

Execution time of task i on unit u (s):

    C_i = W_i / (peak_u * efficiency_u) + IO_i + sum over its messages to other units of
          (t_msg + w t_word),

with W_i the flop-equivalents of one update (``mm_drake.compute.costs``), IO_i its register
accesses (``ComputeConfig.io_word_time`` each), t_msg = 3 us and t_word = 0.18 us the mailbox
costs (§2.0). A message to another unit interrupts the receiver, which reads it (again
t_msg + w t_word): each received message is an interrupt job on the receiving unit at the
sender's period, above every task. Messages between tasks on one unit cost nothing (shared
memory). The A/D's conversions run on their own, asynchronously to the CPUs (§2.0), and cost no
CPU time: they make the force reading older (the task's ``sample_age``, n x 3 us).

Scheduling: each unit runs its jobs preemptively by fixed priority, rate-monotonic (shorter
period first; ties in data-flow order, TASK_NAMES), interrupts first. Utilisation U_u =
sum C_j / T_j. Worst-case response time by response-time analysis (Joseph & Pandya 1986):
R_i = C_i + sum over higher priority j of ceil(R_i / T_j) C_j, iterated to a fixed point; a task
meets its rate if R_i <= T_i. A partition is refused when a unit's U_u exceeds
``ComputeConfig.max_utilisation`` or a task has R_i > T_i.

Latency of a connection sender -> receiver (the age of the data when the receiver can use it,
measured from the sender's release, which is when it sampled its inputs):

    L = R_sender + R_read   (other unit; R_read the response time of the mailbox interrupt)
    L = R_sender            (same unit),

plus ``ComputeConfig.extra_latency`` on every connection between units (a transport delay that
loads no unit; 0 by default, the knob of the latency study ``mm_drake.studies.partition``).
The age of the data at use adds the sender's ``sample_age`` (``Connection.age``), which the
station's hardware already simulates.

These are the delays the diagram builder applies (``PartitionReport.delays``,
``mm_drake.compute.apply``).
"""

import dataclasses
import math

from mm_drake.compute import costs
from mm_drake.compute.costs import TaskCost
from mm_drake.compute.task_graph import MESSAGES, TASK_NAMES, Message, periods
from mm_drake.params.base import validate
from mm_drake.params.compute import ComputeConfig

_NS = 1e-9


@dataclasses.dataclass(frozen=True)
class Task:
    """One periodic task: its period (s, from the system's parameters), its update cost and
    the age of the sensor data it reads at its release (s; the A/D's scan, else 0)."""

    name: str
    period: float
    cost: TaskCost
    sample_age: float = 0.0


def tasks_from_scenario(scenario) -> list[Task]:
    """The tasks of the task graph with their periods from ``scenario`` (the fields named in
    ``task_graph.TASKS``), their costs measured on the systems ``scenario`` configures, and
    their I/O at ``scenario.compute.io_word_time`` per register access."""
    from mm_drake.kinematics.macro import MacroKinematics
    from mm_drake.models import home_configuration
    from mm_drake.params.hardware import GAUGE_CHANNELS
    from mm_drake.systems.impedance_force import ImpedanceForceGroup
    from mm_drake.systems.impedance_position import ImpedancePositionGroup
    from mm_drake.systems.joint_servo import JointServos
    from mm_drake.systems.macro_trajectory import MacroTrajectoryGenerator
    from mm_drake.systems.planner import TrajectoryPlanner
    from mm_drake.systems.safety_monitor import SafetyMonitor

    validate(scenario)
    period = periods(scenario)
    robot, control = scenario.robot, scenario.macro_control
    io_word = scenario.compute.io_word_time
    position = ImpedancePositionGroup(robot, scenario.impedance)
    force = ImpedanceForceGroup(robot, scenario.impedance)
    planner = TrajectoryPlanner(scenario, scenario.planner)
    generator = MacroTrajectoryGenerator(planner.plan.evaluate(0.0).x, control.trajectory)
    gauges = scenario.hardware.gauges
    entries = {
        "micro_sensor_read": (costs.encoder_read_cost(3, io_word), 0.0),
        "adc_read": (
            costs.adc_read_cost(GAUGE_CHANNELS, io_word),
            GAUGE_CHANNELS * gauges.conversion_time,
        ),
        "macro_sensor_read": (costs.encoder_read_cost(5, io_word), 0.0),
        "planner": (costs.planner_cost(planner, period["planner"]), 0.0),
        "macro_state": (costs.macro_state_cost(), 0.0),
        "impedance_force": (costs.impedance_force_cost(force), 0.0),
        "impedance_position": (costs.impedance_position_cost(position), 0.0),
        "macro_trajectory": (costs.macro_trajectory_cost(generator), 0.0),
        "macro_ik": (
            costs.macro_ik_cost(
                control.ik,
                period["macro_trajectory"],
                MacroKinematics.from_params(robot),
                home_configuration(robot),
            ),
            0.0,
        ),
        "joint_servos": (costs.joint_servo_cost(JointServos(control.servo, robot.macro)), 0.0),
        "safety_monitor": (
            costs.safety_monitor_cost(SafetyMonitor.from_scenario(scenario)),
            0.0,
        ),
        "micro_dac_write": (costs.dac_write_cost(3, io_word), 0.0),
        "macro_dac_write": (costs.dac_write_cost(6, io_word), 0.0),
    }
    return [Task(name, period[name], *entries[name]) for name in TASK_NAMES]


def default_tasks(scenario=None) -> list[Task]:
    """:func:`tasks_from_scenario` of ``scenario`` (default the bundled approach_slide_leave)."""
    from mm_drake.scenario import load_scenario

    return tasks_from_scenario(
        load_scenario("approach_slide_leave") if scenario is None else scenario
    )


# --- analysis --------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Job:
    """A periodic job on a unit: a task, or the mailbox interrupt reading one message."""

    name: str
    period: float
    execution: float  # s
    priority: int  # 0 = highest
    is_interrupt: bool
    response: float = math.nan  # worst-case response time, s


@dataclasses.dataclass(frozen=True)
class UnitReport:
    """Load of one unit: its jobs (with response times), utilisation, slack = 1 - U."""

    name: str
    jobs: tuple[Job, ...]
    utilisation: float

    @property
    def slack(self) -> float:
        return 1.0 - self.utilisation


@dataclasses.dataclass(frozen=True)
class Connection:
    """A message sender -> receiver: words, units, latency (s) and the formula's parts."""

    sender: str
    receiver: str
    port: str
    words: int
    sender_unit: str
    receiver_unit: str
    sender_response: float
    read_response: float
    extra: float = 0.0  # ComputeConfig.extra_latency on a connection between units, s
    sample_age: float = 0.0  # the sender's data age at its release (the A/D's scan), s

    @property
    def crosses_units(self) -> bool:
        return self.sender_unit != self.receiver_unit

    @property
    def latency(self) -> float:
        """L = R_sender + R_read + extra, s: what the diagram puts on the wire."""
        return self.sender_response + self.read_response + self.extra

    @property
    def age(self) -> float:
        """Age of the data when the receiver can use it, s: L + the sender's sample age."""
        return self.latency + self.sample_age


@dataclasses.dataclass(frozen=True)
class PartitionReport:
    """Everything a partition implies (see the module docstring)."""

    units: tuple[UnitReport, ...]
    connections: tuple[Connection, ...]
    tasks: tuple[Task, ...]
    assignment: dict
    execution: dict  # task -> C_i on its unit, s
    violations: tuple[str, ...]
    max_utilisation: float

    @property
    def feasible(self) -> bool:
        return not self.violations

    @property
    def periods(self) -> dict[str, float]:
        """Task name -> period, s (the rates the diagram uses)."""
        return {task.name: task.period for task in self.tasks}

    @property
    def delays(self) -> dict[tuple[str, str], float]:
        """(sender, receiver) -> latency, s, for every message of the task graph."""
        return {(c.sender, c.receiver): c.latency for c in self.connections}

    def unit_of(self, task: str) -> str:
        return self.assignment[task]


def message_time(config: ComputeConfig, words: int) -> float:
    """Mailbox write (or read) time of one message of ``words`` 32-bit words, s (§2.0)."""
    return config.mailbox_message_time + words * config.mailbox_word_time


def flop_time(task: Task, unit, config: ComputeConfig) -> float:
    """Arithmetic time of one update of ``task`` on ``unit``, s."""
    w = config.flop_weights
    flops = task.cost.ops.weighted(w.divide, w.sqrt, w.trig, w.compare)
    return flops / (unit.peak_mflops * 1e6 * unit.efficiency)


def response_times(jobs: list[Job]) -> list[float]:
    """Worst-case response time of each job under preemptive fixed priorities (``priority``,
    0 highest): the fixed point of R = C + sum over higher j of ceil(R / T_j) C_j. Where the
    iteration passes the job's period (a miss) the first iterate beyond it is returned, a lower
    bound of the true response time."""
    out = []
    for job in jobs:
        higher = [j for j in jobs if j.priority < job.priority]
        r = job.execution
        while True:
            nxt = job.execution + sum(math.ceil(r / j.period - 1e-9) * j.execution for j in higher)
            if nxt <= r * (1.0 + 1e-12) or nxt > job.period:
                r = max(r, nxt)
                break
            r = nxt
        out.append(r)
    return out


def _check_assignment(tasks: list[Task], config: ComputeConfig) -> dict[str, str]:
    validate(config, prefix="compute.")
    names = {t.name for t in tasks}
    assignment = {}
    for k, entry in enumerate(config.assignment):
        if entry.task not in names:
            raise ValueError(
                f"compute.assignment[{k}].task = {entry.task!r}: not a task ({sorted(names)})"
            )
        if entry.task in assignment:
            raise ValueError(f"compute.assignment[{k}]: task {entry.task!r} assigned twice")
        assignment[entry.task] = entry.unit
    missing = sorted(names - set(assignment))
    if missing:
        raise ValueError(f"compute.assignment: tasks {missing} are not assigned to a unit")
    return assignment


def messages_of(tasks: list[Task], messages=None) -> list[Message]:
    """The messages (default the task graph's) between the given tasks."""
    names = {t.name for t in tasks}
    messages = MESSAGES if messages is None else messages
    return [m for m in messages if m.sender in names and m.receiver in names]


def evaluate(tasks: list[Task], config: ComputeConfig, messages=None) -> PartitionReport:
    """The report of a partition, feasible or not (see :func:`analyse`, which refuses), with
    the task graph's messages between ``tasks`` (or the given ``messages``, for studies of
    other graphs)."""
    assignment = _check_assignment(tasks, config)
    units = {u.name: u for u in config.units}
    by_name = {t.name: t for t in tasks}
    order = {name: k for k, name in enumerate(TASK_NAMES)}
    execution = {
        t.name: flop_time(t, units[assignment[t.name]], config) + t.cost.io_time for t in tasks
    }
    messages = messages_of(tasks, messages)
    interrupts: dict[str, list[tuple[str, float, float]]] = {u: [] for u in units}
    for message in messages:
        sender_unit = assignment[message.sender]
        receiver_unit = assignment[message.receiver]
        if sender_unit != receiver_unit:
            cost = message_time(config, message.words)
            execution[message.sender] += cost
            interrupts[receiver_unit].append(
                (f"read {message.sender}->{message.receiver}", by_name[message.sender].period, cost)
            )
    unit_reports, violations, responses = [], [], {}
    for unit_name in units:
        raw = [(f"{n} (isr)", p, c, True) for n, p, c in interrupts[unit_name]]
        raw += [
            (t.name, t.period, execution[t.name], False)
            for t in tasks
            if assignment[t.name] == unit_name
        ]
        raw.sort(key=lambda j: (not j[3], j[1], order.get(j[0], -1), j[0]))
        jobs = [Job(n, p, c, k, isr) for k, (n, p, c, isr) in enumerate(raw)]
        utilisation = sum(j.execution / j.period for j in jobs)
        if utilisation > 1.0:
            violations.append(
                f"{unit_name} is over by {100.0 * (utilisation - 1.0):.1f} % of its capacity "
                f"(utilisation {100.0 * utilisation:.1f} %)"
            )
            rts = [math.inf] * len(jobs)
        elif utilisation > config.max_utilisation:
            violations.append(
                f"{unit_name} is loaded {100.0 * utilisation:.1f} %, "
                f"{100.0 * (utilisation - config.max_utilisation):.1f} % above "
                f"compute.max_utilisation = {100.0 * config.max_utilisation:.1f} %"
            )
            rts = response_times(jobs)
        else:
            rts = response_times(jobs)
        jobs = [dataclasses.replace(j, response=r) for j, r in zip(jobs, rts, strict=True)]
        for job in jobs:
            responses[job.name] = job.response
            if utilisation <= 1.0 and not job.response <= job.period:
                late = job.response - job.period
                violations.append(
                    f"{unit_name}: {job.name} misses its period {job.period * 1e6:.1f} us"
                    + f" by at least {late * 1e6:.1f} us"
                )
        unit_reports.append(UnitReport(unit_name, tuple(jobs), utilisation))
    ages = {t.name: t.sample_age for t in tasks}
    connections = []
    for message in messages:
        sender_unit, receiver_unit = assignment[message.sender], assignment[message.receiver]
        read = (
            responses[f"read {message.sender}->{message.receiver} (isr)"]
            if sender_unit != receiver_unit
            else 0.0
        )
        connections.append(
            Connection(
                message.sender,
                message.receiver,
                message.port,
                message.words,
                sender_unit,
                receiver_unit,
                responses[message.sender],
                read,
                config.extra_latency if sender_unit != receiver_unit else 0.0,
                ages[message.sender],
            )
        )
    return PartitionReport(
        units=tuple(unit_reports),
        connections=tuple(connections),
        tasks=tuple(tasks),
        assignment=assignment,
        execution=execution,
        violations=tuple(violations),
        max_utilisation=max(u.utilisation for u in unit_reports),
    )


def analyse(tasks: list[Task], config: ComputeConfig, messages=None) -> PartitionReport:
    """The report of a partition that meets its rates.

    Raises:
      ValueError: naming each unit that is over ``max_utilisation`` or its capacity (and by
        how much) or task that misses its period, or a bad configuration (unknown task or
        unit, a task not assigned).
    """
    report = evaluate(tasks, config, messages)
    if not report.feasible:
        raise ValueError("partition refused: " + "; ".join(report.violations))
    return report


def hyperperiod(periods: list[float]) -> float:
    """Least common multiple of the periods (on a 1 ns grid), s."""
    ticks = []
    for period in periods:
        n = round(period / _NS)
        if abs(n * _NS - period) > 1e-6 * period:
            raise ValueError(f"period {period} s is not a whole number of nanoseconds")
        ticks.append(n)
    return math.lcm(*ticks) * _NS


def simulate_schedule(jobs: list[Job], horizon: float) -> list[tuple[str, float, float]]:
    """Preemptive fixed-priority schedule of ``jobs`` (all released at 0) over [0, horizon]:
    the list of (job name, start, end) segments (an independent check of the response times)."""
    step = _NS
    period_ticks = [round(j.period / step) for j in jobs]
    work = [round(j.execution / step) for j in jobs]
    end_tick = round(horizon / step)
    remaining = [0] * len(jobs)
    releases = sorted({k * p for p in period_ticks for k in range(end_tick // p + 1)})
    segments: list[tuple[str, float, float]] = []
    order = sorted(range(len(jobs)), key=lambda i: jobs[i].priority)
    t = 0
    release_index = 0
    while t < end_tick:
        while release_index < len(releases) and releases[release_index] <= t:
            r = releases[release_index]
            for i, p in enumerate(period_ticks):
                if r % p == 0:
                    remaining[i] += work[i]
            release_index += 1
        next_release = releases[release_index] if release_index < len(releases) else end_tick
        ready = [i for i in order if remaining[i] > 0]
        if not ready:
            t = min(next_release, end_tick)
            continue
        i = ready[0]
        run = min(remaining[i], next_release - t, end_tick - t)
        segments.append((jobs[i].name, t * step, (t + run) * step))
        remaining[i] -= run
        t += run
    return segments
