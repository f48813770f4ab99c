"""``mm-drake study rates [--out DIR] [--quick] [--workers N]``: force tracking against the
force group's rate and the inter-unit latency (``mm_drake.studies.partition``)."""

import argparse
from pathlib import Path


def add_study_parser(subparsers) -> None:
    """Registers the ``study`` sub-command and its studies."""
    study = subparsers.add_parser("study", help="parameter studies over closed-loop runs")
    studies = study.add_subparsers(dest="study", required=True)
    partition = studies.add_parser(
        "rates",
        help="force tracking vs force-group rate and inter-unit latency; stability boundary",
    )
    partition.add_argument("--out", default="out/study_partition", help="output directory")
    partition.add_argument(
        "--quick", action="store_true", help="two short cases per sweep (for tests, ~30 s)"
    )
    partition.add_argument(
        "--workers", type=int, help="simulations at once (default: every core, os.cpu_count())"
    )
    partition.add_argument(
        "--resume", action="store_true", help="keep the cases an interrupted run had finished"
    )
    partition.add_argument("--quiet", action="store_true", help="no progress bar")
    partition.set_defaults(func=run_partition_study)


def run_partition_study(args: argparse.Namespace) -> None:
    """Runs the study, prints each case's figures and the boundaries, writes JSON and PNG."""
    import dataclasses

    from mm_drake.studies.partition import StudyConfig, run_study

    config = StudyConfig.quick() if args.quick else StudyConfig()
    config = dataclasses.replace(config, workers=args.workers)
    result = run_study(config, Path(args.out), progress=not args.quiet, resume=args.resume)
    for record in result["cases"] + result["control_runs"]:
        figures = record["figures"]
        rms, peak = (
            figures.get("normal_force_rms_error_N"),
            figures.get("normal_force_max_error_N"),
        )
        numbers = "-" if rms is None else f"rms {rms:7.3f} N  max {peak:7.3f} N"
        state = "stable" if record["stable"] else "UNSTABLE: " + "; ".join(record["reasons"])
        print(f"{record['label']:58} {numbers:30} {state}")
    for name, bound in result["boundaries"].items():
        print(
            f"boundary {name}: last stable {bound['last_stable']}, "
            f"first unstable {bound['first_unstable']}"
        )
    print(f"wrote {args.out}/partition_study.json, partition_study.png")
