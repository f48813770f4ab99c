"""What a compute partition implies: loads, response times, latencies (paper §2.0, §4.0).

Tasks and rates. Every task's period is read from the parameter dataclass its system uses
(:func:`tasks_from_params`), so the partition and the simulation share one set of rates.

Execution time of task i on unit u (s):

    C_i = W_i / (peak_u * efficiency_u) + IO_i + sum over its messages to other units of
          (t_msg + w t_word),

with W_i the flop-equivalents of one update (``mm_drake.compute.costs``), IO_i the register
accesses and A/D conversion waits, t_msg = 3 us and t_word = 0.18 us the mailbox costs (§2.0).
A message to another unit interrupts the receiver, which reads it (again t_msg + w t_word): each
received message is an interrupt job on the receiving unit at the sender's period, above every
task. Messages between tasks on one unit cost nothing (shared memory).

Scheduling: each unit runs its jobs preemptively by fixed priority, rate-monotonic (shorter
period first; ties in data-flow order, TASK_NAMES), interrupts first. Utilisation U_u =
sum C_j / T_j. Worst-case response time by response-time analysis (Joseph & Pandya 1986):
R_i = C_i + sum over higher priority j of ceil(R_i / T_j) C_j, iterated to a fixed point; a task
meets its rate if R_i <= T_i. A partition with U_u > 1 or a task with R_i > T_i is refused.

Latency of a connection sender -> receiver (the age of the data when the receiver can use it,
measured from the sender's release, which is when it sampled its inputs):

    L = R_sender + R_read   (other unit; R_read the response time of the mailbox interrupt)
    L = R_sender            (same unit),

plus ``ComputeConfig.extra_latency`` on every connection between units (a transport delay that
loads no unit; 0 by default, the knob of the latency study ``mm_drake.studies.partition``).

These are the delays the diagram builder applies (``PartitionReport.delays``).
"""

import dataclasses
import math

from mm_drake.compute import costs
from mm_drake.compute.costs import TaskCost
from mm_drake.params.base import validate
from mm_drake.params.compute import ComputeConfig

TASK_NAMES = (
    "micro_sensor_read",
    "adc_read",
    "macro_sensor_read",
    "planner",
    "macro_state",
    "impedance_force",
    "impedance_position",
    "macro_trajectory",
    "macro_ik",
    "joint_servos",
    "micro_dac_write",
    "macro_dac_write",
)
"""All tasks, in data-flow order (used to break rate-monotonic priority ties)."""

_NS = 1e-9


@dataclasses.dataclass(frozen=True)
class Task:
    """One periodic task: its period (s, from the system's parameters) and update cost."""

    name: str
    period: float
    cost: TaskCost


def tasks_from_params(
    impedance,
    servo,
    macro_trajectory,
    macro_ik,
    planner,
    hardware,
    robot=None,
    scenario=None,
) -> list[Task]:
    """The tasks with their periods from the systems' own parameters and their measured costs.

    Args:
      impedance: ImpedanceParams (force_period, position_period);
      servo: JointServoParams (period); macro_trajectory: MacroTrajectoryParams (period);
      macro_ik: MacroIkParams (period); planner: PlannerParams (period);
      hardware: HardwareParams (encoder/velocity/gauge/DAC sample periods);
      robot: RobotParams of the controllers' models (default RobotParams());
      scenario: the Scenario the planner runs (default the bundled approach_slide_leave).
    """
    from mm_drake.kinematics.macro import MacroKinematics
    from mm_drake.models import home_configuration
    from mm_drake.params import RobotParams
    from mm_drake.scenario import load_scenario
    from mm_drake.systems.impedance import ImpedanceController
    from mm_drake.systems.joint_servo import JointServos
    from mm_drake.systems.macro_trajectory import MacroTrajectoryGenerator
    from mm_drake.systems.planner import TrajectoryPlanner

    robot = RobotParams() if robot is None else robot
    scenario = load_scenario("approach_slide_leave") if scenario is None else scenario
    for prefix, params in (
        ("impedance.", impedance),
        ("servo.", servo),
        ("trajectory.", macro_trajectory),
        ("ik.", macro_ik),
        ("planner.", planner),
        ("hardware.", hardware),
    ):
        validate(params, prefix=prefix)
    config = ComputeConfig()
    io_word = config.io_word_time
    controller = ImpedanceController(robot, impedance)
    generator = MacroTrajectoryGenerator(
        TrajectoryPlanner(scenario, planner).plan.evaluate(0.0).x, macro_trajectory
    )
    sensor_period = min(hardware.encoder.sample_period, hardware.velocity.sample_period)
    entries = {
        "micro_sensor_read": (sensor_period, costs.encoder_read_cost(3, io_word)),
        "adc_read": (hardware.gauges.sample_period, costs.adc_read_cost(5, io_word)),
        "macro_sensor_read": (sensor_period, costs.encoder_read_cost(5, io_word)),
        "planner": (
            planner.period,
            costs.planner_cost(TrajectoryPlanner(scenario, planner), planner.period),
        ),
        # The diagram runs the macro state estimator at the position group's period.
        "macro_state": (impedance.position_period, costs.macro_state_cost()),
        "impedance_force": (impedance.force_period, costs.impedance_force_cost(controller)),
        "impedance_position": (
            impedance.position_period,
            costs.impedance_position_cost(controller),
        ),
        "macro_trajectory": (macro_trajectory.period, costs.macro_trajectory_cost(generator)),
        "macro_ik": (
            macro_ik.period,
            costs.macro_ik_cost(
                macro_ik,
                macro_trajectory.period,
                MacroKinematics.from_params(robot),
                home_configuration(robot),
            ),
        ),
        "joint_servos": (servo.period, costs.joint_servo_cost(JointServos(servo, robot.macro))),
        "micro_dac_write": (hardware.dac.sample_period, costs.dac_write_cost(3, io_word)),
        "macro_dac_write": (hardware.dac.sample_period, costs.dac_write_cost(6, io_word)),
    }
    return [Task(name, *entries[name]) for name in TASK_NAMES]


def default_tasks(scenario=None) -> list[Task]:
    """:func:`tasks_from_params` with the parameters of ``scenario`` where it carries them
    (fields ``impedance_params``/``controller`` ... once the lead nests them) else defaults."""
    from mm_drake.params import (
        HardwareParams,
        ImpedanceParams,
        JointServoParams,
        MacroIkParams,
        MacroTrajectoryParams,
    )
    from mm_drake.params.planner import PlannerParams

    def pick(name, cls):
        value = getattr(scenario, name, None) if scenario is not None else None
        return value if isinstance(value, cls) else cls()

    robot = scenario.robot if scenario is not None else None
    macro_control = getattr(scenario, "macro_control", None)
    servo = getattr(macro_control, "servo", None) or pick("servo", JointServoParams)
    trajectory = getattr(macro_control, "trajectory", None) or pick(
        "macro_trajectory", MacroTrajectoryParams
    )
    ik = getattr(macro_control, "ik", None) or pick("macro_ik", MacroIkParams)
    impedance = _first_instance(scenario, ImpedanceParams)
    return tasks_from_params(
        impedance,
        servo,
        trajectory,
        ik,
        pick("planner", PlannerParams),
        pick("hardware", HardwareParams),
        robot=robot,
        scenario=scenario,
    )


def _first_instance(scenario, cls):
    if scenario is not None:
        for field in dataclasses.fields(scenario):
            value = getattr(scenario, field.name)
            if isinstance(value, cls):
                return value
    return cls()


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
    words: int
    sender_unit: str
    receiver_unit: str
    sender_response: float
    read_response: float
    extra: float = 0.0  # ComputeConfig.extra_latency on a connection between units, s

    @property
    def crosses_units(self) -> bool:
        return self.sender_unit != self.receiver_unit

    @property
    def latency(self) -> float:
        return self.sender_response + self.read_response + self.extra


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
        """(sender, receiver) -> latency, s, for every message of the configuration."""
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
    for k, message in enumerate(config.messages):
        for role in ("sender", "receiver"):
            if getattr(message, role) not in names:
                raise ValueError(
                    f"compute.messages[{k}].{role} = {getattr(message, role)!r}: not a task"
                )
    return assignment


def evaluate(tasks: list[Task], config: ComputeConfig) -> PartitionReport:
    """The report of a partition, feasible or not (see :func:`analyse`, which refuses)."""
    assignment = _check_assignment(tasks, config)
    units = {u.name: u for u in config.units}
    by_name = {t.name: t for t in tasks}
    order = {name: k for k, name in enumerate(TASK_NAMES)}
    execution = {
        t.name: flop_time(t, units[assignment[t.name]], config) + t.cost.io_time for t in tasks
    }
    interrupts: dict[str, list[tuple[str, float, float]]] = {u: [] for u in units}
    for message in config.messages:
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
    connections = []
    for message in config.messages:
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
                message.words,
                sender_unit,
                receiver_unit,
                responses[message.sender],
                read,
                config.extra_latency if sender_unit != receiver_unit else 0.0,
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


def analyse(tasks: list[Task], config: ComputeConfig) -> PartitionReport:
    """The report of a partition that meets its rates.

    Raises:
      ValueError: naming each unit that is over (and by how much) or task that misses its
        period, or a bad configuration (unknown task or unit, a task not assigned).
    """
    report = evaluate(tasks, config)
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
