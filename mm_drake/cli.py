"""The ``mm-drake`` command line. Each sub-command lives in the module that does the work."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from mm_drake.compute.cli import add_partition_parser
from mm_drake.studies.cli import add_study_parser


def _show(args: argparse.Namespace) -> None:
    from mm_drake.scene import write_scene_html

    path = write_scene_html(Path(args.out), workpiece=args.workpiece)
    print(f"wrote {path}")


def _fig10(args: argparse.Namespace) -> None:
    from mm_drake.figures.fig10 import write_fig10

    summary = write_fig10(Path(args.out))
    print(
        f"fig10: max magnitude error {summary['max_magnitude_error_pct']:.3f} %, "
        f"max direction error {summary['max_direction_error_deg']:.3f} deg -> {args.out}"
    )


def _scenarios(args: argparse.Namespace) -> None:
    from mm_drake.scenario import bundled_scenarios, load_scenario

    names = bundled_scenarios()
    width = max(len(name) for name in names)
    for name in names:
        scenario = load_scenario(name)
        print(f"{name:<{width}}  {scenario.duration_s:5.1f} s  {scenario.description}")


def _run(args: argparse.Namespace) -> None:
    from mm_drake.run import run_scenario
    from mm_drake.scenario import load_scenario

    overrides = list(args.set)
    if args.duration is not None:
        overrides.append(f"duration_s={args.duration}")
    scenario = load_scenario(args.scenario, overrides)
    out = Path(args.out or f"out/{scenario.name}")
    summary = run_scenario(scenario, out, html=not args.no_html, progress=not args.quiet)
    figures = summary["figures"]
    print(
        f"{scenario.name}: {summary['sim_time_s']:.2f} s simulated in "
        f"{summary['wall_time_s']:.1f} s (real-time factor {summary['realtime_factor']:.2f})"
    )
    for key in (
        "normal_force_rms_error_N",
        "normal_force_max_error_N",
        "first_touch_peak_ratio",
        "max_force_N",
        "max_micro_offset_m",
        "deflection_m",
        "expected_deflection_m",
    ):
        if key in figures:
            print(f"  {key}: {figures[key]}")
    print(
        f"wrote {out}/log.npz, summary.json, plots.png"
        + ("" if args.no_html else ", animation.html")
    )


def _replay(args: argparse.Namespace) -> None:
    from mm_drake.run import replay

    print(f"wrote {replay(Path(args.dir))}")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="mm-drake", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    show = sub.add_parser("show", help="write a MeshCat HTML of the robot over a work piece")
    show.add_argument("--out", default="out/demo", help="output directory")
    show.add_argument(
        "--workpiece",
        default="flat_plate",
        choices=["flat_plate", "inclined_plate", "curved_surface", "burr_plate"],
    )
    show.set_defaults(func=_show)

    fig10 = sub.add_parser("fig10", help="reproduce the paper's Figure 10 (approx. vs exact)")
    fig10.add_argument("--out", default="out/fig10", help="output directory")
    fig10.set_defaults(func=_fig10)
    add_partition_parser(sub)
    add_study_parser(sub)

    scenarios = sub.add_parser("scenarios", help="list the bundled scenarios")
    scenarios.set_defaults(func=_scenarios)

    run = sub.add_parser("run", help="run a scenario headless: log, summary, plots, animation")
    run.add_argument("scenario", help="a bundled scenario name or a .yaml path")
    run.add_argument("--duration", type=float, help="simulated time, s (overrides duration_s)")
    run.add_argument("--out", help="output directory (default out/<scenario>)")
    run.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY.PATH=VALUE",
        help="override a scenario field, e.g. impedance.stiffness=[800,800,1500]",
    )
    run.add_argument("--no-html", action="store_true", help="skip the MeshCat animation")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.set_defaults(func=_run)

    replay = sub.add_parser("replay", help="redraw DIR/animation.html from DIR/log.npz")
    replay.add_argument("dir", help="a run's output directory")
    replay.set_defaults(func=_replay)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        args.func(args)
    except ValueError as error:
        print(f"mm-drake: error: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
