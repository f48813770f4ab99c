"""Per-call time of chosen Python callbacks inside the running diagram (median and 10th
percentile, us), optionally against another tree of the package, interleaved in one process.

Each callback (by default ToolWrench's output and the periodic updates of the planner, the
macro state estimator and the macro trajectory generator) is wrapped by a timer before the
diagram is built; approach_slide_leave runs to ``--start`` untimed, then for ``--duration``
simulated seconds timed. Medians, not means: on a loaded machine a preemption lands inside some
calls and moves the mean by tens of microseconds. A kernel call or a pybind11 call costs several
times more here than in a loop (the plant's step evicts the caches between two calls), so these
figures, not a ``timeit`` loop, say what a change to a callback buys.

With ``--base REV``, the git revision REV is exported and its package renamed as
``benchmarks/ab.py`` does (``ab.export_base``); both diagrams are built and advanced
alternately in 50 ms chunks, and the ratio this tree / base is printed with whether the two
logs are bitwise equal (``ab.logs_equal``). The ratios of callbacks that did not change show
the noise (a few percent).

  python benchmarks/callback_times.py --duration 4 [--base REV]
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from ab import BASE_PACKAGE, build, export_base, logs_equal  # noqa: E402

CALLBACKS = (
    ("physics.tool_wrench", "ToolWrench", "_calc_tool_wrench"),
    ("systems.planner", "TrajectoryPlanner", "_update"),
    ("systems.macro_state_estimator", "MacroStateEstimator", "_update"),
    ("systems.macro_trajectory", "MacroTrajectoryGenerator", "_update"),
)
CHUNK = 0.05  # s simulated between switches of the two diagrams


def wrap(package: str, tag: str, times: dict, timing: list) -> None:
    """Wraps the CALLBACKS of ``package`` so that each call's wall time goes to times[tag, class]
    while timing[0] is true."""
    clock = time.perf_counter
    for module, name, method in CALLBACKS:
        cls = getattr(importlib.import_module(f"{package}.{module}"), name)
        function = getattr(cls, method)
        key = (tag, name)

        def timed(self, *args, _function=function, _key=key):
            if not timing[0]:
                return _function(self, *args)
            start = clock()
            result = _function(self, *args)
            times.setdefault(_key, []).append(clock() - start)
            return result

        setattr(cls, method, timed)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=4.0, help="timed simulated seconds")
    parser.add_argument("--start", type=float, default=0.5, help="untimed simulated seconds")
    parser.add_argument("--base", help="git revision to compare with (e.g. HEAD)")
    args = parser.parse_args()
    if not args.duration > 0.0:
        parser.error(f"--duration = {args.duration}: must be > 0 s")
    if not args.start >= 0.0:
        parser.error(f"--start = {args.start}: must be >= 0 s")
    os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    with tempfile.TemporaryDirectory(prefix="mm_drake_callbacks_") as folder:
        packages = {"this": "mm_drake"}
        if args.base:
            try:
                sys.path.insert(0, str(export_base(args.base, Path(folder))))
            except ValueError as error:
                parser.error(str(error))
            packages = {"base": BASE_PACKAGE, "this": "mm_drake"}
        run(packages, args.start, args.duration)


def run(packages: dict[str, str], start: float, duration: float) -> None:
    """Times the CALLBACKS of each package (tag -> package name) over ``duration`` simulated
    seconds after ``start``, the diagrams advanced in turn, and prints the figures."""
    times: dict = {}
    timing = [False]
    simulators = {}
    for tag, package in packages.items():
        wrap(package, tag, times, timing)
        built, simulator = build(package, "approach_slide_leave")
        simulator.AdvanceTo(start)
        simulators[tag] = (built, simulator)
    timing[0] = True
    tags = list(simulators)
    for k in range(int(round(duration / CHUNK))):
        for tag in tags if k % 2 == 0 else tags[::-1]:
            simulators[tag][1].AdvanceTo(start + (k + 1) * CHUNK)
    for _, name, method in CALLBACKS:
        line = f"{name}.{method}"
        figures = {}
        for tag in tags:
            us = np.array(times.get((tag, name), [np.nan])) * 1e6
            figures[tag] = (np.median(us), np.percentile(us, 10))
            line += (
                f"  {tag}: {len(us)} calls, median {figures[tag][0]:.1f} p10 {figures[tag][1]:.1f}"
            )
        if "base" in figures:
            (m_new, p_new), (m_old, p_old) = figures["this"], figures["base"]
            line += f"  this/base median {m_new / m_old:.3f} p10 {p_new / p_old:.3f}"
        print(line)
    if "base" in simulators:
        print("logs bitwise equal", logs_equal(simulators["base"], simulators["this"]))


if __name__ == "__main__":
    main()
