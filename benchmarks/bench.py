"""``make bench``: wall time of the whole Figure 9 diagram against the plant alone, and where the
time goes.

In one process, pinned to one CPU (1, 2 and 2c built side by side and advanced in turn, CHUNK
simulated seconds each, so that a burst of load on the machine falls on all of them alike;
built afresh for each of ``--rounds`` rounds, each chunk's time the minimum over the rounds):

1. the full diagram of the default scenario (``build_diagram``), simulated for ``--duration``
   seconds from the scenario's start: wall seconds per simulated second;
2. the same MultibodyPlant alone (``mm_drake.plant.add_robot`` with the scenario's robot and time
   step), from the same initial state, with constant actuation holding the actuated joints
   against gravity at that state (u = -B^T tau_g), no controllers and no hardware (the pad is
   off the plate there: no contact);
2b. the plant alone again from the state the full run ended in (sliding on the plate, pressed)
   with the torques the D/A applied then held constant: the plant's cost in contact, which the
   full run pays for most of its span (``ratio_to_plant_in_contact``);
2c. the layers of Drake's share, stripped: the full diagram with every
   Python system's body emptied (every method taking ``context`` a no-op: events keep their
   state, outputs keep the value they were allocated with) and the D/A's actuation state set
   to the holding torque of 2, so its plant does what the plant alone does (its state after
   0.5 s simulated is bitwise the plant alone's); and the same with
   the logger's period made longer than the run. Their differences split the diagram's time
   into: the plant's step (2), Drake's per-step work for the other leaf systems with the
   dispatch of every Python event and the pybind11 calls around it (emptied, no logger,
   minus 2), the logger (emptied minus emptied without logger: its sampling and Multiplexer,
   not the Python outputs it makes other systems compute), and the Python bodies with
   everything they make Drake do (full minus emptied: the pydrake calls, the outputs they
   evaluate, the plant's extra work in contact);
3. a second run of the full diagram for ``--profile-duration`` seconds with every Python
   system's callbacks wrapped by a timer (how: below), giving each system's share.

Shares: before the diagram is built, every method of the project's Python ``LeafSystem``
classes whose first argument is ``context`` (the event, output and helper callbacks) is wrapped
by a timer that keeps a stack of the systems being run, so each system is charged its
exclusive time: time in a callback minus the time of other systems' callbacks it triggers
(e.g. the A/D sampler evaluating ToolWrench through its input port). What is left of the wall
time is Drake's own work: the plant's step (SAP, contact), the simulator's event handling, the
C++ primitives and loggers. The timers add about a microsecond per call, so the profiled run is
slightly slower than the timed one; its shares are reported against its own wall time.

Before these, two fresh processes time the start (import, build, initialize, 10 ms simulated):
one with an empty numba cache, which compiles every kernel, one with the cache that filled; the
difference is the compile (JIT) time a first run pays, reported apart from the timings above,
which run warm.

Writes ``--out`` (JSON): full_wall_s_per_sim_s, plant_wall_s_per_sim_s, ratio,
realtime_factor, simulator_counts (steps and updates per simulated second), start (cold, warm,
compile seconds), layers (2c: the stripped runs and the split of the full diagram's time),
shares (per system: seconds per simulated second, share of the profiled wall time, calls into
the system per simulated second, microseconds per call), and the machine with the packages'
versions.
"""

from __future__ import annotations

import argparse
import functools
import importlib.metadata
import inspect
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource

from mm_drake import diagram as diagram_module
from mm_drake.diagram import build_diagram
from mm_drake.plant import add_robot
from mm_drake.scenario import Scenario, load_scenario

DEFAULT_SCENARIO = "approach_slide_leave"
PROGRESS_STEP = 0.25  # s of simulated time between progress lines
CHUNK = 0.05  # s of simulated time each interleaved simulator advances in turn


def advance_with_progress(simulator: Simulator, duration: float, label: str) -> float:
    """Advances ``simulator`` by ``duration`` from its current time, printing progress; returns
    the wall time, s."""
    start_time = simulator.get_context().get_time()
    wall = 0.0
    steps = max(1, int(round(duration / PROGRESS_STEP)))
    for k in range(1, steps + 1):
        target = start_time + duration * k / steps
        tic = time.perf_counter()
        simulator.AdvanceTo(target)
        wall += time.perf_counter() - tic
        done = target - start_time
        end = "\n" if k == steps or not sys.stdout.isatty() else ""
        print(
            f"\r  {label}: {done:5.2f} / {duration:.2f} sim s, {wall:6.2f} wall s",
            end=end,
            flush=True,
        )
    return wall


def advance_interleaved(
    simulators: dict[str, Simulator], duration: float, step: float, label: str
) -> dict[str, np.ndarray]:
    """Advances every simulator by ``duration`` in chunks of about CHUNK simulated seconds
    (each chunk's end on the grid of the plant's ``step``, bitwise as the plant computes its
    own event times, so the chunk ends add no simulator steps), taking them in turn (the first
    one first in odd chunks, last in even ones), so a burst of load on the machine falls on
    all alike; prints progress. Returns each one's wall time per chunk, s."""
    names = list(simulators)
    per_chunk = max(1, int(round(CHUNK / step)))
    chunks = max(1, int(round(duration / step)) // per_chunk)
    walls = {name: np.zeros(chunks) for name in names}
    starts = {name: round(sim.get_context().get_time() / step) for name, sim in simulators.items()}
    report_every = max(1, int(round(PROGRESS_STEP / CHUNK)))
    for k in range(chunks):
        for name in names if k % 2 == 0 else names[::-1]:
            simulator = simulators[name]
            target = (starts[name] + (k + 1) * per_chunk) * step
            tic = time.perf_counter()
            simulator.AdvanceTo(target)
            walls[name][k] = time.perf_counter() - tic
        if (k + 1) % report_every == 0 or k + 1 == chunks:
            end = "\n" if k + 1 == chunks or not sys.stdout.isatty() else ""
            done = (k + 1) * per_chunk * step
            spent = sum(float(w[: k + 1].sum()) for w in walls.values())
            print(
                f"\r  {label}: {done:5.2f} / {chunks * per_chunk * step:.2f} sim s, "
                f"{spent:6.2f} wall s",
                end=end,
                flush=True,
            )
    return walls


def full_diagram_simulator(scenario: Scenario):
    """The Figure 9 diagram at the scenario's start, initialized."""
    built = build_diagram(scenario)
    simulator = Simulator(built.diagram)
    built.initialize(simulator.get_mutable_context())
    simulator.Initialize()
    return built, simulator


def holding_torque(plant, x: np.ndarray) -> np.ndarray:
    """u = -B^T tau_g(x): the actuation holding the actuated joints against gravity at x."""
    scratch = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(scratch, x)
    return -plant.MakeActuationMatrix().T @ plant.CalcGravityGeneralizedForces(scratch)


def plant_alone_simulator(
    scenario: Scenario, x0: np.ndarray, actuation: np.ndarray | None = None
) -> tuple[Simulator, object]:
    """The plant alone from x0 with constant ``actuation`` (default: the holding torque at
    x0), initialized, and the plant."""
    builder = DiagramBuilder()
    robot = add_robot(builder, scenario.robot, time_step=scenario.time_step)
    plant = robot.plant
    if actuation is None:
        actuation = holding_torque(plant, x0)
    source = builder.AddNamedSystem("holding_torque", ConstantVectorSource(actuation))
    builder.Connect(source.get_output_port(), plant.get_actuation_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    plant.SetPositionsAndVelocities(
        plant.GetMyMutableContextFromRoot(simulator.get_mutable_context()), x0
    )
    simulator.Initialize()
    return simulator, plant


def time_plant_alone(
    scenario: Scenario, x0: np.ndarray, duration: float, actuation: np.ndarray | None = None
) -> tuple[float, int]:
    """Wall s per simulated s of the plant alone from x0 with constant ``actuation``, and the
    number of point contacts at the end."""
    simulator, plant = plant_alone_simulator(scenario, x0, actuation)
    wall = advance_with_progress(simulator, duration, "plant alone ")
    context = plant.GetMyContextFromRoot(simulator.get_context())
    contacts = plant.get_contact_results_output_port().Eval(context).num_point_pair_contacts()
    return wall / duration, contacts


# --- layers: the diagram with its Python bodies emptied ------------------------------------------


def context_methods(cls: type) -> dict[str, object]:
    """The methods of ``cls`` (its own, not inherited) whose first argument after ``self`` is
    ``context``: the event, output and helper callbacks."""
    found = {}
    for attribute, function in vars(cls).items():
        if inspect.isfunction(function):
            parameters = list(inspect.signature(function).parameters)
            if len(parameters) >= 2 and parameters[1] == "context":
                found[attribute] = function
    return found


def _do_nothing(*args, **kwargs) -> None:
    return None


def _state_group_of_output(system: LeafSystem, context, port_name: str) -> int:
    """The discrete state group a state output port of ``system`` shows (found by writing a
    marker into each group of matching size in turn and reading the port)."""
    port = system.GetOutputPort(port_name)
    for group in range(context.num_discrete_state_groups()):
        value = context.get_discrete_state(group).value()
        if value.size != port.size():
            continue
        saved = value.copy()
        marker = np.arange(1.0, port.size() + 1.0) * np.pi
        context.SetDiscreteState(group, marker)
        found = np.array_equal(port.Eval(context), marker)
        context.SetDiscreteState(group, saved)
        if found:
            return group
    raise LookupError(f"{system.get_name()}.{port_name}: not a state output port")


def emptied_diagram_simulator(
    scenario: Scenario, classes: dict[type, str], actuation: np.ndarray, *, logger: bool
) -> Simulator:
    """The full diagram built with every method taking ``context`` of ``classes`` a no-op
    (restored afterwards: the diagram keeps the no-ops it was built with), the state behind
    the plant's actuation input (the D/A's ``actuation`` state output) set to ``actuation``;
    without ``logger``, the logger samples once in a million simulated seconds.

    Raises:
      LookupError: if the plant's actuation does not come from a state output port."""
    saved = {(cls, name): f for cls in classes for name, f in context_methods(cls).items()}
    log_sink = diagram_module.VectorLogSink
    if not logger:
        diagram_module.VectorLogSink = lambda size, period: log_sink(size, 1e6)
    try:
        for cls, name in saved:
            setattr(cls, name, _do_nothing)
        built = build_diagram(scenario)
    finally:
        for (cls, name), function in saved.items():
            setattr(cls, name, function)
        diagram_module.VectorLogSink = log_sink
    simulator = Simulator(built.diagram)
    root = simulator.get_mutable_context()
    built.initialize(root)
    source, port_name = _actuation_source(built.station)
    source_context = source.GetMyMutableContextFromRoot(root)
    group = _state_group_of_output(source, source_context, port_name)
    source_context.SetDiscreteState(group, actuation)
    simulator.Initialize()
    return simulator


def _actuation_source(station) -> tuple[LeafSystem, str]:
    """The leaf system and output port name feeding the plant's actuation input in the
    station (the D/A's ``actuation`` state output)."""
    plant = station.robot.plant
    actuation = plant.get_actuation_input_port().get_index()
    for (receiver, index), (sender, output) in station.diagram.connection_map().items():
        if receiver is plant and index == actuation:
            return sender, sender.get_output_port(output).get_name()
    raise LookupError("the station's plant actuation input is not connected to a leaf system")


def time_stripped(scenario: Scenario, duration: float, rounds: int) -> tuple[dict, dict, dict]:
    """The full diagram, the plant alone (1. and 2. of the module docstring) and the emptied
    diagram with and without its logger (2c), built afresh in each of ``rounds`` rounds and
    advanced interleaved; each chunk's time is its minimum over the rounds (the run least
    disturbed by the machine's other load).

    Returns wall s per simulated s of each ("full", "plant", "emptied", "emptied_no_logger"),
    the full run's simulator counts per simulated second (steps, discrete and unrestricted
    updates, publishes; the last round), and its end state {"x", "u"} (plant state and
    actuation)."""
    step = scenario.time_step
    best: dict[str, np.ndarray] = {}
    for r in range(rounds):
        built, full = full_diagram_simulator(scenario)
        plant = built.station.robot.plant
        x0 = plant.GetPositionsAndVelocities(plant.GetMyContextFromRoot(full.get_context())).copy()
        holding = holding_torque(plant, x0)
        classes = python_system_classes(built.diagram)
        simulators = {
            "full": full,
            "plant": plant_alone_simulator(scenario, x0, holding)[0],
            "emptied": emptied_diagram_simulator(scenario, classes, holding, logger=True),
            "emptied_no_logger": emptied_diagram_simulator(
                scenario, classes, holding, logger=False
            ),
        }
        full.ResetStatistics()
        walls = advance_interleaved(simulators, duration, step, f"round {r + 1}/{rounds}")
        for name, chunk_walls in walls.items():
            best[name] = np.minimum(best[name], chunk_walls) if name in best else chunk_walls
    simulated = full.get_context().get_time()
    counts = {
        "steps_per_sim_s": full.get_num_steps_taken() / simulated,
        "discrete_updates_per_sim_s": full.get_num_discrete_updates() / simulated,
        "unrestricted_updates_per_sim_s": full.get_num_unrestricted_updates() / simulated,
        "publishes_per_sim_s": full.get_num_publishes() / simulated,
    }
    end_context = plant.GetMyContextFromRoot(full.get_context())
    contact = {
        "x": plant.GetPositionsAndVelocities(end_context).copy(),
        "u": plant.get_actuation_input_port().Eval(end_context).copy(),
    }
    return {name: float(w.sum()) / simulated for name, w in best.items()}, counts, contact


def layer_split(walls: dict[str, float]) -> dict[str, float]:
    """The full diagram's wall s per simulated s split by the stripped runs (2c)."""
    return {
        "plant step (the plant alone)": walls["plant"],
        "Drake's per-step work and the Python events' dispatch": walls["emptied_no_logger"]
        - walls["plant"],
        "logger (sampling, Multiplexer)": walls["emptied"] - walls["emptied_no_logger"],
        "Python bodies and what they make Drake do": walls["full"] - walls["emptied"],
    }


# --- per-system exclusive time -------------------------------------------------------------------


class SystemTimer:
    """Exclusive wall time and call count per Python system (see the module docstring)."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}
        self.calls: dict[str, int] = {}
        self._stack: list[list] = []  # [name, start, time of nested other systems]

    def wrap(self, name: str, function):
        timer = self

        @functools.wraps(function)
        def timed(*args, **kwargs):
            stack = timer._stack
            if stack and stack[-1][0] == name:
                return function(*args, **kwargs)
            timer.calls[name] = timer.calls.get(name, 0) + 1  # one call in from outside
            frame = [name, time.perf_counter(), 0.0]
            stack.append(frame)
            try:
                return function(*args, **kwargs)
            finally:
                stack.pop()
                elapsed = time.perf_counter() - frame[1]
                timer.seconds[name] = timer.seconds.get(name, 0.0) + elapsed - frame[2]
                if stack:
                    stack[-1][2] += elapsed

        return timed


def python_system_classes(diagram: Diagram) -> dict[type, str]:
    """The project's Python LeafSystem classes in ``diagram`` (recursively), with a name."""
    found: dict[type, str] = {}

    def visit(system) -> None:
        if isinstance(system, Diagram):
            for child in system.GetSystems():
                visit(child)
        elif isinstance(system, LeafSystem) and type(system).__module__.startswith("mm_drake"):
            found.setdefault(type(system), type(system).__name__)

    visit(diagram)
    return found


def instrument(classes: dict[type, str], timer: SystemTimer) -> None:
    """Wraps the methods taking ``context`` first of each class (before any is constructed)."""
    for cls, name in classes.items():
        for attribute, function in context_methods(cls).items():
            setattr(cls, attribute, timer.wrap(name, function))


def profile_shares(scenario: Scenario, duration: float) -> tuple[dict, float]:
    """Per-system exclusive seconds per simulated second etc., and the profiled run's wall
    s per sim s."""
    probe = build_diagram(scenario)
    classes = python_system_classes(probe.diagram)
    del probe
    timer = SystemTimer()
    instrument(classes, timer)
    _, simulator = full_diagram_simulator(scenario)
    timer.seconds.clear()
    timer.calls.clear()
    wall = advance_with_progress(simulator, duration, "profiled run")
    shares = {}
    for name in sorted(timer.seconds, key=timer.seconds.get, reverse=True):
        seconds, calls = timer.seconds[name], timer.calls[name]
        shares[name] = {
            "wall_s_per_sim_s": seconds / duration,
            "share": seconds / wall,
            "callbacks_per_sim_s": calls / duration,
            "us_per_callback": 1e6 * seconds / calls if calls else None,
        }
    python_total = sum(timer.seconds.values())
    shares["Drake (plant step, simulator, C++ primitives, loggers)"] = {
        "wall_s_per_sim_s": (wall - python_total) / duration,
        "share": (wall - python_total) / wall,
        "callbacks_per_sim_s": None,
        "us_per_callback": None,
    }
    return shares, wall / duration


# --- machine -------------------------------------------------------------------------------------


def pin_to_one_cpu() -> int | None:
    """Pins the process to the first CPU it may use; returns it (None where unsupported)."""
    if not hasattr(os, "sched_setaffinity"):
        return None
    cpu = min(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cpu})
    return cpu


def machine_info(cpu: int | None) -> dict:
    model = platform.processor()
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.exists():
        for line in cpuinfo.read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    return {
        "cpu_model": model,
        "cpus_online": os.cpu_count(),
        "pinned_cpu": cpu,
        "load_average_1_5_15": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
        "platform": platform.platform(),
        "python": sys.version.split()[0],
        "versions": package_versions(),
    }


VERSIONED_PACKAGES = {
    "mm_drake": "mm_drake",
    "drake": "pydrake",
    "pin": "pinocchio",
    "osqp": "osqp",
    "numba": "numba",
    "numpy": "numpy",
    "scipy": "scipy",
}
"""Distribution name -> the module it installs (whose ``__version__`` is the fallback when the
distribution has no metadata, e.g. mm_drake run from a source tree on PYTHONPATH)."""


def package_versions() -> dict[str, str | None]:
    """Versions of the packages the timings depend on: the installed distribution's, else the
    imported module's ``__version__`` (None: neither)."""
    versions = {}
    for name, module in VERSIONED_PACKAGES.items():
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            imported = sys.modules.get(module)
            versions[name] = getattr(imported, "__version__", None) if imported else None
    return versions


# --- cold start: compiling the kernels -------------------------------------------------------

_START_SCRIPT = """
import sys, time
tic = time.perf_counter()
from mm_drake.diagram import build_diagram
from mm_drake.scenario import load_scenario
from pydrake.systems.analysis import Simulator
built = build_diagram(load_scenario(sys.argv[1]))
simulator = Simulator(built.diagram)
built.initialize(simulator.get_mutable_context())
simulator.Initialize()
simulator.AdvanceTo(0.01)
print(time.perf_counter() - tic)
"""


def start_times(scenario_name: str) -> dict[str, float]:
    """Wall seconds from import to 10 ms simulated, in fresh processes: with an empty numba
    cache (every kernel compiled), then again with the cache that run filled. Their difference
    is the kernels' compile time, which a first run pays once per machine and source version."""
    with tempfile.TemporaryDirectory() as cache:
        environment = dict(os.environ, NUMBA_CACHE_DIR=cache)
        times = []
        for _ in range(2):
            done = subprocess.run(
                [sys.executable, "-c", _START_SCRIPT, scenario_name],
                env=environment,
                check=True,
                capture_output=True,
                text=True,
            )
            times.append(float(done.stdout.strip().splitlines()[-1]))
    cold, warm = times
    return {"cold_start_s": cold, "warm_start_s": warm, "compile_s": cold - warm}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results.json"))
    parser.add_argument("--scenario", default=DEFAULT_SCENARIO)
    parser.add_argument("--duration", type=float, default=3.0, help="simulated s per timing")
    parser.add_argument(
        "--profile-duration", type=float, default=1.0, help="simulated s of the profiled run"
    )
    parser.add_argument(
        "--rounds",
        type=int,
        default=2,
        help="rounds of the interleaved timings (each chunk's minimum over them is kept)",
    )
    args = parser.parse_args(argv)
    if not (args.duration > 0.0 and args.profile_duration > 0.0):
        parser.error("--duration and --profile-duration must be > 0")
    if args.rounds < 1:
        parser.error("--rounds must be >= 1")
    cpu = pin_to_one_cpu()
    scenario = load_scenario(args.scenario)
    duration = min(args.duration, scenario.duration_s)
    print(f"{args.scenario}: plant step {scenario.time_step * 1e3:.2f} ms, {duration} sim s")

    starts = start_times(args.scenario)
    print(
        f"  start to 10 ms simulated: cold cache {starts['cold_start_s']:.1f} s, warm "
        f"{starts['warm_start_s']:.1f} s (kernel compile {starts['compile_s']:.1f} s)"
    )
    walls, counts, contact = time_stripped(scenario, duration, args.rounds)
    full, plant_only = walls["full"], walls["plant"]
    plant_contact, contacts = time_plant_alone(scenario, contact["x"], duration, contact["u"])
    layers = {
        "emptied_wall_s_per_sim_s": walls["emptied"],
        "emptied_no_logger_wall_s_per_sim_s": walls["emptied_no_logger"],
        "split_wall_s_per_sim_s": layer_split(walls),
    }
    shares, profiled = profile_shares(scenario, min(args.profile_duration, duration))
    results = {
        "scenario": args.scenario,
        "time_step_s": scenario.time_step,
        "simulated_s": duration,
        "rounds": args.rounds,
        "full_wall_s_per_sim_s": full,
        "plant_wall_s_per_sim_s": plant_only,
        "ratio": full / plant_only,
        "plant_in_contact_wall_s_per_sim_s": plant_contact,
        "plant_in_contact_point_contacts_at_end": contacts,
        "ratio_to_plant_in_contact": full / plant_contact,
        "realtime_factor": 1.0 / full,
        "simulator_counts": counts,
        "layers": layers,
        "start": starts,
        "profiled_wall_s_per_sim_s": profiled,
        "shares": shares,
        "share_method": "exclusive wall time of each Python system's callbacks (timer wrappers "
        "on the methods taking context); the rest is Drake's",
        "machine": machine_info(cpu),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    temporary = args.out.with_suffix(".json.tmp")
    temporary.write_text(json.dumps(results, indent=2) + "\n")
    temporary.replace(args.out)

    print(f"\n{'':50s} {'wall s/sim s':>12s}")
    print(f"{'full diagram':50s} {full:12.3f}   real-time factor {1.0 / full:.2f}")
    print(f"{'plant alone':50s} {plant_only:12.3f}   ratio full/plant {full / plant_only:.1f}")
    print(
        f"{'plant alone, in contact (the run end state and torques)':50s} {plant_contact:12.3f}"
        f"   ratio {full / plant_contact:.1f} ({contacts} contact(s) at the end)"
    )
    print(
        f"simulator steps per sim s {counts['steps_per_sim_s']:.0f}, discrete updates "
        f"{counts['discrete_updates_per_sim_s']:.0f}, unrestricted "
        f"{counts['unrestricted_updates_per_sim_s']:.0f}"
    )
    emptied, bare = (
        layers["emptied_wall_s_per_sim_s"],
        layers["emptied_no_logger_wall_s_per_sim_s"],
    )
    print(
        f"\nlayers (the diagram with its Python bodies emptied: {emptied:.3f} wall s/sim s, "
        f"without its logger {bare:.3f}):"
    )
    for name, seconds in layers["split_wall_s_per_sim_s"].items():
        print(f"  {name:56s} {seconds:7.3f} {100 * seconds / full:5.1f}%")
    print(f"\nwhere the time goes (profiled run, {profiled:.3f} wall s/sim s):")
    print(f"{'system':50s} {'s/sim s':>8s} {'share':>6s} {'calls/s':>8s} {'us/call':>8s}")
    for name, row in shares.items():
        calls = row["callbacks_per_sim_s"]
        per_call = row["us_per_callback"]
        print(
            f"{name:50s} {row['wall_s_per_sim_s']:8.3f} {100 * row['share']:5.1f}% "
            f"{'' if calls is None else f'{calls:8.0f}':>8s} "
            f"{'' if per_call is None else f'{per_call:8.1f}':>8s}"
        )
    print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
