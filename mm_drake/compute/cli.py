"""``mm-drake partition [SCENARIO] [--json] [--out DIR]``: the compute-partition report."""

import argparse
import json
from pathlib import Path


def add_partition_parser(subparsers) -> None:
    """Registers the ``partition`` sub-command."""
    parser = subparsers.add_parser(
        "partition", help="loads, response times and latencies of the compute partition"
    )
    parser.add_argument("scenario", nargs="?", default=None, help="scenario name or .yaml path")
    parser.add_argument("--json", action="store_true", help="print the report as JSON")
    parser.add_argument("--out", default="out/partition", help="directory of the timeline plot")
    parser.add_argument(
        "--balance", action="store_true", help="also run the balancing helper (a few seconds)"
    )
    parser.set_defaults(func=run_partition)


def run_partition(args: argparse.Namespace) -> None:
    """Prints the table (or JSON) and writes DIR/partition_timeline.png."""
    from mm_drake.compute.balance import balance
    from mm_drake.compute.partition import default_tasks, evaluate
    from mm_drake.compute.report import plot_timeline, summary, table
    from mm_drake.params.compute import ComputeConfig
    from mm_drake.scenario import load_scenario

    scenario = load_scenario(args.scenario) if args.scenario else None
    config = getattr(scenario, "compute", None) or ComputeConfig()
    tasks = default_tasks(scenario)
    report = evaluate(tasks, config)
    balanced = balance(tasks, config) if args.balance else None
    plot = plot_timeline(report, Path(args.out) / "partition_timeline.png")
    if args.json:
        data = summary(report, config, balanced)
        data["timeline"] = str(plot)
        print(json.dumps(data, indent=2))
        return
    print(table(report, config))
    if balanced is not None:
        print(
            f"\nbalanced: max utilisation {100 * balanced.max_utilisation:.1f} %, "
            f"{balanced.words_crossing} words cross units"
        )
        for entry in balanced.assignment:
            print(f"  {entry.task:20} {entry.unit}")
    print(f"\nwrote {plot}")
