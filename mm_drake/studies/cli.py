"""``mm-drake study rates [--out DIR] [--quick] [--workers N]``: force tracking against the
force group's rate and the inter-unit latency (``mm_drake.studies.partition``);
``mm-drake study deviation|model-error|commercial-macro|bandwidth [--out DIR] [--quick]``:
``mm_drake.studies.deviation``, ``mm_drake.studies.model_error``,
``mm_drake.studies.commercial_macro`` and ``mm_drake.studies.bandwidth``."""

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
    for name, help_text in (
        ("deviation", "micro deviation from centre under a force pulse: closed-form bound vs runs"),
        (
            "model-error",
            "controllers' robot model perturbed +-20 % against the plant (Monte-Carlo)",
        ),
    ):
        parser = studies.add_parser(name, help=help_text)
        parser.add_argument("--out", default=f"out/study_{name.replace('-', '_')}")
        parser.add_argument("--quick", action="store_true", help="a few short cases (for tests)")
        if name == "deviation":
            parser.add_argument(
                "--reuse", help="an earlier deviation.json: take its runs, recompute the bounds"
            )
        parser.set_defaults(func=run_studya)
    for name, text in (
        ("commercial-macro", "a commercial robot's position interface as the macro: which serve"),
        ("bandwidth", "force bandwidth, disturbance rejection, tip inertia: macro-micro vs macro"),
    ):
        sub = studies.add_parser(name, help=text)
        sub.add_argument("--out", default=f"out/study_{name.replace('-', '_')}")
        sub.add_argument("--quick", action="store_true", help="a short form (for tests)")
        sub.set_defaults(func=run_studyb)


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


def run_studya(args: argparse.Namespace) -> None:
    """Runs the ``deviation`` or ``model-error`` study and prints its headline figures."""
    out = Path(args.out)
    if args.study == "deviation":
        from mm_drake.studies.deviation import run_study

        result = run_study(out, quick=args.quick, reuse=args.reuse)
        print(
            f"bound_max_rel_error {result['bound_max_rel_error']:.3f}; wrote {out}/deviation.json"
        )
        return
    from mm_drake.studies.model_error import ModelErrorConfig, run_study

    config = ModelErrorConfig.quick_config() if args.quick else ModelErrorConfig()
    result = run_study(config, out)
    print(f"stable fraction {result['stable_fraction']}; wrote {out}/model_error.json")


def run_studyb(args: argparse.Namespace) -> None:
    """Runs ``commercial-macro`` or ``bandwidth``; writes DIR/<name>.json and its PNGs."""
    import importlib

    name = args.study.replace("-", "_")
    module = importlib.import_module(f"mm_drake.studies.{name}")
    result = module.run_study(Path(args.out), quick=args.quick)
    print(module.summary_text(result))
    print(f"wrote {args.out}/{name}.json")
