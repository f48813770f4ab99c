"""The ``mm-drake`` command line. Each sub-command lives in the module that does the work."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from mm_drake.compute.cli import add_partition_parser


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
