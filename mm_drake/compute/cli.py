"""``mm-drake partition [SCENARIO] [--set KEY=VALUE ...] [--json] [--out DIR] [--balance]``: the
compute-partition report. When the partition cannot meet its rates or
``compute.max_utilisation`` the report is printed all the same and the command fails (``mm-drake``
exits with status 2) with one line naming the unit or task."""

import argparse
import json
from pathlib import Path


def add_partition_parser(subparsers) -> None:
    """Registers the ``partition`` sub-command."""
    parser = subparsers.add_parser(
        "partition", help="loads, response times and latencies of the compute partition"
    )
    parser.add_argument(
        "scenario",
        nargs="?",
        default="approach_slide_leave",
        help="scenario name or .yaml path (default approach_slide_leave)",
    )
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY.PATH=VALUE",
        help="override a scenario field, e.g. compute.io_word_time=2e-7",
    )
    parser.add_argument(
        "--json", action="store_true", help="print the report as JSON (no timeline plot)"
    )
    parser.add_argument("--out", default="out/partition", help="directory of the timeline plot")
    parser.add_argument(
        "--balance", action="store_true", help="also run the balancing helper (a few seconds)"
    )
    parser.set_defaults(func=run_partition)


def run_partition(args: argparse.Namespace) -> None:
    """Prints the table (or JSON); without ``--json`` writes DIR/partition_timeline.png.

    Raises:
      ValueError: after the report, when the partition is refused (naming the unit or task).
    """
    from mm_drake.compute.balance import balance
    from mm_drake.compute.partition import default_tasks, evaluate
    from mm_drake.compute.report import plot_timeline, summary, table
    from mm_drake.scenario import load_scenario

    scenario = load_scenario(args.scenario, list(args.set))
    config = scenario.compute
    tasks = default_tasks(scenario)
    report = evaluate(tasks, config)
    balanced = balance(tasks, config) if args.balance else None
    if args.json:
        print(json.dumps(summary(report, config, balanced), indent=2))
    else:
        print(table(report, config))
        if balanced is not None:
            print(
                f"\nbalanced: max utilisation {100 * balanced.max_utilisation:.1f} %, "
                f"{balanced.words_crossing} words cross units"
            )
            for entry in balanced.assignment:
                print(f"  {entry.task:20} {entry.unit}")
        plot = plot_timeline(report, Path(args.out) / "partition_timeline.png")
        print(f"\nwrote {plot}")
    if not report.feasible:
        raise ValueError("partition infeasible: " + "; ".join(report.violations))
