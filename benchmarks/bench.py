"""``make bench``: wall time of the whole Figure 9 diagram against the plant alone, and where the
time goes.

In one process, pinned to one CPU:

1. the full diagram of the default scenario (``build_diagram``), simulated for ``--duration``
   seconds from the scenario's start: wall seconds per simulated second;
2. the same MultibodyPlant alone (``mm_drake.plant.add_robot`` with the scenario's robot and time
   step), from the same initial state, with constant actuation holding the actuated joints
   against gravity at that state (u = -B^T tau_g), no controllers and no hardware (the pad is
   off the plate there: no contact);
2b. the plant alone again from the state the full run ended in (sliding on the plate, pressed)
   with the torques the D/A applied then held constant: the plant's cost in contact, which the
   full run pays for most of its span (``ratio_to_plant_in_contact``);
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
compile seconds), shares (per system: seconds per simulated second, share of the profiled wall
time, calls into the system per simulated second, microseconds per call), and the machine
with the packages' versions.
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

from mm_drake.diagram import build_diagram
from mm_drake.plant import add_robot
from mm_drake.scenario import Scenario, load_scenario

DEFAULT_SCENARIO = "approach_slide_leave"
PROGRESS_STEP = 0.25  # s of simulated time between progress lines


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


def full_diagram_simulator(scenario: Scenario):
    """The Figure 9 diagram at the scenario's start, initialized."""
    built = build_diagram(scenario)
    simulator = Simulator(built.diagram)
    built.initialize(simulator.get_mutable_context())
    simulator.Initialize()
    return built, simulator


def time_full(scenario: Scenario, duration: float) -> tuple[float, np.ndarray, dict]:
    """Wall s per simulated s of the full diagram, the plant's initial state, and the
    simulator's counts per simulated second (steps, discrete and unrestricted updates)."""
    built, simulator = full_diagram_simulator(scenario)
    plant = built.station.robot.plant
    context = plant.GetMyContextFromRoot(simulator.get_context())
    x0 = plant.GetPositionsAndVelocities(context).copy()
    simulator.ResetStatistics()
    wall = advance_with_progress(simulator, duration, "full diagram")
    counts = {
        "steps_per_sim_s": simulator.get_num_steps_taken() / duration,
        "discrete_updates_per_sim_s": simulator.get_num_discrete_updates() / duration,
        "unrestricted_updates_per_sim_s": simulator.get_num_unrestricted_updates() / duration,
        "publishes_per_sim_s": simulator.get_num_publishes() / duration,
    }
    end_context = plant.GetMyContextFromRoot(simulator.get_context())
    contact = {
        "x": plant.GetPositionsAndVelocities(end_context).copy(),
        "u": plant.get_actuation_input_port().Eval(end_context).copy(),
    }
    return wall / duration, x0, counts, contact


def time_plant_alone(
    scenario: Scenario, x0: np.ndarray, duration: float, actuation: np.ndarray | None = None
) -> tuple[float, float]:
    """Wall s per simulated s of the plant alone from x0, with constant ``actuation`` (default:
    holding the actuated joints against gravity at x0), and the largest number of point
    contacts seen at the progress instants."""
    builder = DiagramBuilder()
    robot = add_robot(builder, scenario.robot, time_step=scenario.time_step)
    plant = robot.plant
    if actuation is None:
        scratch = plant.CreateDefaultContext()
        plant.SetPositionsAndVelocities(scratch, x0)
        tau_g = plant.CalcGravityGeneralizedForces(scratch)
        actuation = -plant.MakeActuationMatrix().T @ tau_g
    source = builder.AddNamedSystem("holding_torque", ConstantVectorSource(actuation))
    builder.Connect(source.get_output_port(), plant.get_actuation_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    plant.SetPositionsAndVelocities(
        plant.GetMyMutableContextFromRoot(simulator.get_mutable_context()), x0
    )
    simulator.Initialize()
    wall = advance_with_progress(simulator, duration, "plant alone ")
    context = plant.GetMyContextFromRoot(simulator.get_context())
    contacts = plant.get_contact_results_output_port().Eval(context).num_point_pair_contacts()
    return wall / duration, contacts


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
        for attribute, function in list(vars(cls).items()):
            if not inspect.isfunction(function):
                continue
            parameters = list(inspect.signature(function).parameters)
            if len(parameters) >= 2 and parameters[1] == "context":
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


VERSIONED_PACKAGES = ("mm_drake", "drake", "pin", "osqp", "numba", "numpy", "scipy")


def package_versions() -> dict[str, str | None]:
    """Installed versions of the packages the timings depend on (None: not installed)."""
    versions = {}
    for name in VERSIONED_PACKAGES:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            versions[name] = None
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
    args = parser.parse_args(argv)
    if not (args.duration > 0.0 and args.profile_duration > 0.0):
        parser.error("--duration and --profile-duration must be > 0")
    cpu = pin_to_one_cpu()
    scenario = load_scenario(args.scenario)
    duration = min(args.duration, scenario.duration_s)
    print(f"{args.scenario}: plant step {scenario.time_step * 1e3:.2f} ms, {duration} sim s")

    starts = start_times(args.scenario)
    print(
        f"  start to 10 ms simulated: cold cache {starts['cold_start_s']:.1f} s, warm "
        f"{starts['warm_start_s']:.1f} s (kernel compile {starts['compile_s']:.1f} s)"
    )
    full, x0, counts, contact = time_full(scenario, duration)
    plant_only, _ = time_plant_alone(scenario, x0, duration)
    plant_contact, contacts = time_plant_alone(scenario, contact["x"], duration, contact["u"])
    shares, profiled = profile_shares(scenario, min(args.profile_duration, duration))
    results = {
        "scenario": args.scenario,
        "time_step_s": scenario.time_step,
        "simulated_s": duration,
        "full_wall_s_per_sim_s": full,
        "plant_wall_s_per_sim_s": plant_only,
        "ratio": full / plant_only,
        "plant_in_contact_wall_s_per_sim_s": plant_contact,
        "plant_in_contact_point_contacts_at_end": contacts,
        "ratio_to_plant_in_contact": full / plant_contact,
        "realtime_factor": 1.0 / full,
        "simulator_counts": counts,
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
