"""Before/after of a change: the whole Figure 9 diagram of this tree against another git
revision's, built in one process and advanced alternately (``docs/speed.md``, "How to measure a
change").

The other revision's package is exported with ``git archive`` into a temporary folder and
renamed ``mm_drake_base`` (its internal imports renamed with it), so both import side by side;
its kernels compile into a cache of their own (the cache is keyed by the package's source),
before any timing. In one process pinned to one CPU, for each of ``--rounds`` rounds both
diagrams and the plant alone are built afresh and advanced in turn, ``--chunk`` simulated
seconds each, the order reversed at every chunk (the system run first in a chunk measures 1 to
2 % differently); each chunk's time is the minimum over the rounds. A burst of load on the
machine then falls on all three alike, and the ratio this / base is stable to about 1 to 2 %
(the noise: this tree against its own HEAD).

Prints the wall seconds per simulated second of each, the ratio this / base (sum of the
chunks' minima, and the median of the per-chunk ratios), full/plant for both, the simulator's
steps, and whether the two logs are bitwise equal (every log field the two diagrams share, by
name).

  python benchmarks/ab.py --base HEAD~1 [--duration 3] [--rounds 3] [--json out.json]
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import re
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator

REPOSITORY = Path(__file__).resolve().parent.parent
BASE_PACKAGE = "mm_drake_base"
_IMPORTS = re.compile(r"\bmm_drake(?=[.\s])")


def export_base(revision: str, folder: Path) -> Path:
    """The tree of ``revision`` under ``folder`` with its package renamed BASE_PACKAGE; returns
    the folder to put on ``sys.path``.

    Raises:
      ValueError: if ``revision`` names no commit of the repository (git's message with it).
    """
    result = subprocess.run(
        ["git", "-C", str(REPOSITORY), "archive", "--format=tar", revision],
        capture_output=True,
        check=False,
    )
    if result.returncode != 0:
        message = result.stderr.decode(errors="replace").strip()
        raise ValueError(f"--base {revision!r}: not a revision of {REPOSITORY} ({message})")
    archive = folder / "base.tar"
    archive.write_bytes(result.stdout)
    with tarfile.open(archive) as tar:
        tar.extractall(folder, filter="data")
    archive.unlink()
    package = folder / "mm_drake"
    for path in package.rglob("*.py"):
        text = path.read_text()
        path.write_text(_IMPORTS.sub(BASE_PACKAGE, text))
    package.rename(folder / BASE_PACKAGE)
    return folder


def build(package: str, scenario_name: str):
    """The full diagram of ``package`` for the scenario, initialized: (built, simulator)."""
    diagram = importlib.import_module(f"{package}.diagram")
    scenarios = importlib.import_module(f"{package}.scenario")
    built = diagram.build_diagram(scenarios.load_scenario(scenario_name))
    simulator = Simulator(built.diagram)
    built.initialize(simulator.get_mutable_context())
    simulator.Initialize()
    return built, simulator


def logs_equal(base, this) -> bool:
    """Whether every log field the two diagrams share (by name) is bitwise equal."""
    (t_base, base_fields), (t_this, this_fields) = (
        built.log_arrays(simulator.get_context()) for built, simulator in (base, this)
    )
    if not np.array_equal(t_base, t_this):
        return False
    shared = set(base_fields) & set(this_fields)
    return bool(shared) and all(np.array_equal(base_fields[k], this_fields[k]) for k in shared)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", required=True, help="git revision to compare with (e.g. HEAD)")
    parser.add_argument("--scenario", default="approach_slide_leave")
    parser.add_argument("--duration", type=float, default=3.0, help="simulated s per round")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--chunk", type=float, default=0.05, help="simulated s per turn")
    parser.add_argument("--json", type=Path, help="also write the figures here")
    args = parser.parse_args(argv)
    for name in ("duration", "chunk"):
        if not getattr(args, name) > 0.0:
            parser.error(f"--{name} = {getattr(args, name)}: must be > 0 s")
    if args.rounds < 1:
        parser.error(f"--rounds = {args.rounds}: must be >= 1")
    chunks = int(round(args.duration / args.chunk))
    if chunks < 1:
        parser.error(f"--duration {args.duration} is shorter than one --chunk {args.chunk}")
    os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    sys.path.insert(0, str(REPOSITORY / "benchmarks"))
    from bench import plant_alone_simulator

    from mm_drake.scenario import load_scenario

    with tempfile.TemporaryDirectory(prefix="mm_drake_ab_") as folder:
        try:
            sys.path.insert(0, str(export_base(args.base, Path(folder))))
        except ValueError as error:
            parser.error(str(error))
        scenario = load_scenario(args.scenario)
        for package in (BASE_PACKAGE, "mm_drake"):  # compiles (or loads) both trees' kernels
            build(package, args.scenario)[1].AdvanceTo(args.chunk)
        best: dict[str, np.ndarray] = {}
        for round_ in range(args.rounds):
            runs = {
                "base": build(BASE_PACKAGE, args.scenario),
                "this": build("mm_drake", args.scenario),
            }
            plant = runs["this"][0].station.robot.plant
            x0 = plant.GetPositionsAndVelocities(
                plant.GetMyContextFromRoot(runs["this"][1].get_context())
            ).copy()
            runs["plant"] = (None, plant_alone_simulator(scenario, x0)[0])
            walls = {name: np.zeros(chunks) for name in runs}
            names = list(runs)
            for k in range(chunks):
                for name in names if (k + round_) % 2 == 0 else names[::-1]:
                    simulator = runs[name][1]
                    start = time.perf_counter()
                    simulator.AdvanceTo((k + 1) * args.chunk)
                    walls[name][k] = time.perf_counter() - start
            for name, wall in walls.items():
                best[name] = np.minimum(best[name], wall) if name in best else wall
            print(
                f"round {round_ + 1}/{args.rounds}: "
                + ", ".join(f"{n} {w.sum() / args.duration:.4f}" for n, w in walls.items())
                + " wall s/sim s",
                flush=True,
            )
        per = {name: best[name].sum() / args.duration for name in best}
        figures = dict(
            base=args.base,
            scenario=args.scenario,
            simulated_s=args.duration,
            rounds=args.rounds,
            wall_s_per_sim_s=per,
            this_over_base=per["this"] / per["base"],
            median_chunk_ratio=float(np.median(best["this"] / best["base"])),
            full_over_plant={k: per[k] / per["plant"] for k in ("base", "this")},
            steps_per_sim_s={
                k: runs[k][1].get_num_steps_taken() / args.duration for k in ("base", "this")
            },
            logs_bitwise_equal=logs_equal(runs["base"], runs["this"]),
        )
    print(
        f"wall s per simulated s: base {per['base']:.4f}, this {per['this']:.4f}, "
        f"plant alone {per['plant']:.4f}"
    )
    ratios = figures["full_over_plant"]
    print(
        f"this / base {figures['this_over_base']:.4f} "
        f"(median of the chunks' ratios {figures['median_chunk_ratio']:.4f}); full/plant: "
        f"base {ratios['base']:.2f}, this {ratios['this']:.2f}"
    )
    print(f"steps per simulated s: {figures['steps_per_sim_s']}")
    print(f"logs bitwise equal: {figures['logs_bitwise_equal']}")
    if args.json is not None:
        args.json.write_text(json.dumps(figures, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
