"""The ``mm-drake`` command line: run the macro-micro robot's scenarios and look at the results.

Each sub-command lives in the module that does the work; ``mm-drake COMMAND --help`` describes
it with its defaults and examples. The exit status (``main``'s return value): 0 ran and every
limit held, 2 bad input (one line naming the field or file), 3 a limit broke (named on the last
line), 4 the safety monitor stopped the task (docs/limits.md). Messages go through Python's
``logging`` (Drake's own messages too, through the "drake" logger): ``--quiet`` shows warnings
and errors only, ``--verbose`` adds debugging detail and Drake's informational messages.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import shlex
import sys
from pathlib import Path

from mm_drake import __version__
from mm_drake.compute.cli import add_partition_parser
from mm_drake.faults import add_faults_parser
from mm_drake.studies.cli import add_study_parser

logger = logging.getLogger("mm_drake")

EXAMPLES = """\
examples:
  mm-drake scenarios                                  list the bundled scenarios
  mm-drake run approach_slide_leave                   Figure 8: approach, slide, leave
  mm-drake run polish_incline --duration 2 --out out/incline
  mm-drake run approach_slide_leave --set 'impedance.stiffness=[800,800,1500]'
  mm-drake run approach_slide_leave --ideal-compute --out out/ideal
  mm-drake compare out/approach_slide_leave out/ideal --out out/compare
  mm-drake export out/approach_slide_leave --format csv
  mm-drake replay out/incline                         the animation again from the log
  mm-drake schema > scenario.schema.json              JSON Schema of a scenario file
  mm-drake params                                     every parameter, unit, provenance
  mm-drake study rates --quick                        force tracking vs rate and latency
  mm-drake sweep approach_slide_leave --grid 'task.desired_force_N=[6.0, 12.0]' --out out/sw
  mm-drake faults --out out/faults                    the fault table (faults mid-slide)

exit status:
  0  ran, and every limit held (summary.json "limits")
  2  bad input: one line "mm-drake: error: <field or file>: <what is allowed>"
  3  ran, but a limit broke (force above the micro's capacity, micro out of its workspace,
     a NaN): the last line of the output names it
  4  the safety monitor stopped the task (summary.json "safety", final_mode "stop")
  mm-drake partition exits 2 when the partition cannot meet its rates; mm-drake sweep exits 1
  when a case failed (its status in results.csv) and 130 when interrupted.
"""


DESCRIPTION = """\
Runs the Wang et al. macro-micro robot model (Drake) on its scenarios and shows the results.
'mm-drake COMMAND --help' describes each command with its defaults and examples. Messages go
through Python's logging, Drake's own too: --quiet shows warnings and errors only, --verbose
adds debugging detail and Drake's informational messages."""


class ArgumentParser(argparse.ArgumentParser):
    """argparse's parser whose usage errors are one line, "mm-drake: error: ...", exit 2."""

    def error(self, message: str):
        self.exit(EXIT_BAD_INPUT, f"mm-drake: error: {self.prog}: {message}\n")


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Keeps the descriptions' and examples' line breaks and appends each option's default
    where it has one worth showing (not None, False or empty)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        if (
            "default" in text
            or default in (None, False, [], argparse.SUPPRESS)
            or action.nargs == 0
            or not action.option_strings
        ):
            return text
        return text + " (default: %(default)s)"


def _versions() -> str:
    import importlib.metadata
    import platform

    try:
        drake = importlib.metadata.version("drake")
    except importlib.metadata.PackageNotFoundError:
        drake = "not installed"
    return f"mm-drake {__version__} (drake {drake}, Python {platform.python_version()})"


def configure_logging(verbosity: int) -> None:
    """Routes mm_drake's and Drake's messages to stderr: -1 warnings only, 0 mm_drake's
    information and Drake's warnings, 1 debugging detail and Drake's information."""
    import pydrake.common  # noqa: F401 (pydrake sets the "drake" logger's level on import)

    level = {-1: logging.WARNING, 0: logging.INFO}.get(verbosity, logging.DEBUG)
    logging.basicConfig(format="%(levelname)s %(name)s: %(message)s")
    logging.getLogger("mm_drake").setLevel(level)
    logging.getLogger("drake").setLevel(logging.INFO if verbosity > 0 else logging.WARNING)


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
    comparison = summary["one_pass_and_refined"]
    for name, entry in comparison["methods"].items():
        cost = comparison["costs"][name]
        print(
            f"  {name}: +x edge {entry['x_edge_magnitude_error_pct']:.3f} % / "
            f"{entry['x_edge_direction_error_deg']:.3f} deg, workspace worst "
            f"{entry['grid_max_magnitude_error_pct']:.2f} % / "
            f"{entry['grid_max_direction_error_deg']:.2f} deg, bound met on "
            f"{100 * entry['grid_fraction_within_bound']:.1f} % of the grid; "
            f"{cost['flop_equivalents']['evaluate']:.0f} flop-eq per evaluation"
        )
    exact = comparison["costs"]["exact"]
    print(f"  exact: error 0; {exact['flop_equivalents']['evaluate']:.0f} flop-eq per evaluation")
    default = comparison["default"]
    print(
        f"  default: {default['current_default']}; "
        f"the study recommends {default['recommended_default']}"
    )


def _scenarios(args: argparse.Namespace) -> None:
    from mm_drake.scenario import bundled_scenarios, load_scenario

    names = bundled_scenarios()
    width = max(len(name) for name in names)
    for name in names:
        scenario = load_scenario(name)
        print(f"{name:<{width}}  {scenario.duration_s:5.1f} s  {scenario.description}")


RUN_FIGURES = (
    "normal_force_rms_error_N",
    "normal_force_max_error_N",
    "first_touch_peak_ratio",
    "max_force_N",
    "max_micro_offset_m",
    "deflection_m",
    "expected_deflection_m",
)
"""The figures of merit ``mm-drake run`` prints (all are in summary.json)."""


EXIT_OK = 0
"""Ran, and every limit held."""
EXIT_BAD_INPUT = 2
"""Bad input (a field, a file, an option): nothing ran."""
EXIT_LIMIT_BROKE = 3
"""Ran, but a limit of summary.json's ``limits`` broke."""
EXIT_SAFETY_STOP = 4
"""The safety monitor stopped the task (summary.json ``safety.final_mode`` == "stop")."""


def run_exit_code(summary: dict) -> tuple[int, str | None]:
    """The exit status of a finished run and the line that explains it (None for 0): a
    broken limit (3) wins over a safety stop (4)."""
    from mm_drake.limits import broken_limits, describe_limit

    limits = summary.get("limits", {})
    broken = broken_limits(limits)
    if broken:
        return EXIT_LIMIT_BROKE, "mm-drake: " + "; ".join(
            describe_limit(name, limits[name]) for name in broken
        )
    safety = summary.get("safety") or {}
    if safety.get("final_mode") == "stop":
        events = safety.get("events") or [{}]
        last = events[-1]
        cause = ", ".join(
            f"{key} {last[key]}" for key in ("t", "kind", "source") if last.get(key) is not None
        )
        return EXIT_SAFETY_STOP, "mm-drake: the safety monitor stopped the task" + (
            f" ({cause})" if cause else ""
        )
    return EXIT_OK, None


def _run(args: argparse.Namespace) -> int:
    from mm_drake.run import run_scenario
    from mm_drake.scenario import load_scenario

    overrides = list(args.set)
    if args.duration is not None:
        overrides.append(f"duration_s={args.duration}")
    scenario = load_scenario(args.scenario, overrides)
    out = Path(args.out or f"out/{scenario.name}")
    options = dict(
        apply_partition=not args.ideal_compute,
        centring=not args.no_centring,
        base_motion_terms=not args.no_base_motion_terms,
    )
    if args.meshcat:
        from pydrake.geometry import Meshcat

        meshcat = Meshcat()
        logger.info("MeshCat is live at %s", meshcat.web_url())
        options["meshcat"] = meshcat
    logger.debug("build options: %s", options)
    try:
        summary = run_scenario(
            scenario, out, html=not args.no_html, progress=args.verbosity >= 0, **options
        )
    except RecursionError:
        raise
    except RuntimeError as error:
        # The simulation itself failed (Drake refuses a NaN or a diverging state): the run
        # started, so this is a broken limit, not bad input; nothing was written.
        message = " ".join(str(error).split())
        print(f"mm-drake: limit finite broke: the simulation failed ({message[:300]})")
        return EXIT_LIMIT_BROKE
    figures = summary["figures"]
    print(
        f"{scenario.name}: {summary['sim_time_s']:.2f} s simulated in "
        f"{summary['wall_time_s']:.1f} s (real-time factor {summary['realtime_factor']:.2f})"
    )
    for key in RUN_FIGURES:
        if key in figures:
            print(f"  {key}: {figures[key]}")
    print(
        f"wrote {out}/scenario.yaml, log.npz, summary.json, plots.png"
        + ("" if args.no_html else ", animation.html")
    )
    code, line = run_exit_code(summary)
    if line:
        sys.stdout.flush()
        print(line)
    return code


def _sweep(args: argparse.Namespace) -> int:
    from mm_drake.sweep import sweep_command

    return sweep_command(args)


def _replay(args: argparse.Namespace) -> None:
    from mm_drake.run import replay

    print(f"wrote {replay(Path(args.dir))}")


def _export(args: argparse.Namespace) -> None:
    from mm_drake.export import export_run

    print(f"wrote {export_run(Path(args.dir), args.format)}")


def _compare(args: argparse.Namespace) -> None:
    from mm_drake.compare import compare_runs

    data = compare_runs([Path(d) for d in args.dirs], Path(args.out))
    print(data["table"])
    print(f"wrote {args.out}/compare.json, compare.png")


def _schema(args: argparse.Namespace) -> None:
    from mm_drake.scenario import scenario_json_schema

    print(json.dumps(scenario_json_schema(), indent=2))


def _params(args: argparse.Namespace) -> None:
    from mm_drake.params import provenance
    from mm_drake.scenario import default_scenario, load_scenario

    if args.scenario:
        scenario = load_scenario(args.scenario, args.set)
    else:
        scenario = default_scenario(args.set)
    rows = provenance(scenario)
    if args.json:
        data = [dict(name=n, value=v, unit=u, source=s) for n, v, u, s in rows]
        print(json.dumps(data, indent=2))
        return
    width = max(len(name) for name, *_ in rows)
    for name, value, unit, source in rows:
        print(f"{name:<{width}}  {value!s:>18} {unit:<10} {source}")


def _subcommand(parser: argparse.ArgumentParser, name: str) -> argparse.ArgumentParser:
    """The parser of the sub-command ``name`` of ``parser``."""
    (action,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return action.choices[name]


def _describe(parser: argparse.ArgumentParser, description: str, epilog: str | None) -> None:
    """Gives a sub-command registered by another module this CLI's description and help."""
    parser.description = description
    parser.epilog = epilog
    parser.formatter_class = HelpFormatter


def _add_quiet(parser: argparse.ArgumentParser) -> None:
    """A sub-command's own --quiet, the same as mm-drake --quiet (left unset when not given)."""
    parser.add_argument(
        "--quiet",
        dest="verbosity",
        action="store_const",
        const=-1,
        default=argparse.SUPPRESS,
        help="as mm-drake --quiet: no progress bar, warnings only",
    )


def _add(sub, name: str, *, help: str, description: str, epilog: str | None = None):
    return sub.add_parser(
        name, help=help, description=description, epilog=epilog, formatter_class=HelpFormatter
    )


def build_parser() -> argparse.ArgumentParser:
    """The ``mm-drake`` argument parser and its sub-commands."""
    parser = ArgumentParser(
        prog="mm-drake", description=DESCRIPTION, epilog=EXAMPLES, formatter_class=HelpFormatter
    )
    parser.add_argument("--version", action="version", version=_versions())
    noise = parser.add_mutually_exclusive_group()
    noise.add_argument(
        "-q",
        "--quiet",
        dest="verbosity",
        action="store_const",
        const=-1,
        default=0,
        help="warnings and errors only, no progress bar",
    )
    noise.add_argument(
        "-v",
        "--verbose",
        dest="verbosity",
        action="store_const",
        const=1,
        help="debugging detail, and Drake's informational messages",
    )
    sub = parser.add_subparsers(
        dest="command", required=True, metavar="COMMAND", parser_class=ArgumentParser
    )

    show = _add(
        sub,
        "show",
        help="write a MeshCat HTML of the robot over a work piece",
        description="Simulates 1 s of the robot holding its home pose over a work piece and "
        "writes OUT/robot.html\n(a self-contained MeshCat recording).",
        epilog="example:\n  mm-drake show --workpiece curved_surface --out out/curved",
    )
    show.add_argument("--out", default="out/demo", help="output directory")
    show.add_argument(
        "--workpiece",
        default="flat_plate",
        choices=["flat_plate", "inclined_plate", "curved_surface", "burr_plate"],
        help="the work piece under the tool",
    )
    show.set_defaults(func=_show)

    fig10 = _add(
        sub,
        "fig10",
        help="reproduce the paper's Figure 10 (approximate vs exact micro kinematics)",
        description="The force error of the micro's approximate kinematics over its workspace "
        "(paper Figure 10):\nOUT/fig10.png and OUT/fig10.json.",
    )
    fig10.add_argument("--out", default="out/fig10", help="output directory")
    fig10.set_defaults(func=_fig10)
    add_partition_parser(sub)
    add_study_parser(sub)
    add_faults_parser(sub)
    _describe(
        sub.choices["partition"],
        "Loads, response times and latencies of the four-processor compute partition "
        "(Figure 11, section 4.0)\nfor a scenario's rates and costs; writes the timeline of "
        "one major cycle to OUT/partition_timeline.png.",
        "examples:\n  mm-drake partition\n  mm-drake partition polish_incline --json\n"
        "  mm-drake partition --balance",
    )
    study = sub.choices["study"]
    _describe(study, "Parameter studies over whole closed-loop runs.", None)
    _describe(
        _subcommand(study, "rates"),
        "Force tracking against the impedance force group's rate and the inter-unit latency, "
        "ideal and\npartitioned, and the stability boundary: OUT/partition_study.json and "
        "OUT/partition_study.png.",
        "examples:\n  mm-drake study rates --quick\n  mm-drake study rates --out out/rates",
    )

    scenarios = _add(
        sub,
        "scenarios",
        help="list the bundled scenarios",
        description="One line per bundled scenario: name, duration and description.",
    )
    scenarios.set_defaults(func=_scenarios)

    run = _add(
        sub,
        "run",
        help="run a scenario headless: log, summary, plots, animation",
        description="Simulates the Figure 9 diagram on a scenario and writes the run folder "
        "OUT:\n  scenario.yaml   the resolved scenario (after --set), loadable again\n"
        "  log.npz         the log (SI units; units and versions in summary.json)\n"
        "  summary.json    figures of merit, versions, git commit, units of the log keys\n"
        "  plots.png       forces, errors, micro offset and torques against time\n"
        "  animation.html  a self-contained MeshCat recording (unless --no-html)\n"
        "An earlier run in OUT is replaced as a whole.",
        epilog="examples:\n"
        "  mm-drake run approach_slide_leave\n"
        "  mm-drake run polish_plate --duration 2 --out out/polish\n"
        "  mm-drake run approach_slide_leave --set 'impedance.stiffness=[800,800,1500]'\n"
        "  mm-drake run my_task.yaml --ideal-compute --no-html",
    )
    run.add_argument("scenario", help="a bundled scenario name (mm-drake scenarios) or a .yaml")
    run.add_argument(
        "--duration", type=float, help="simulated time, s (overrides the scenario's duration_s)"
    )
    run.add_argument("--out", help="output directory (default: out/<scenario name>)")
    run.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY.PATH=VALUE",
        help="override a scenario field (repeatable; VALUE is YAML), "
        "e.g. 'impedance.stiffness=[800,800,1500]'",
    )
    run.add_argument("--no-html", action="store_true", help="skip the MeshCat animation")
    run.add_argument(
        "--ideal-compute",
        action="store_true",
        help="connect the control tasks directly, without the compute partition's latencies",
    )
    run.add_argument(
        "--no-centring",
        action="store_true",
        help="hold the macro's desired tip at its start (the redundancy unused)",
    )
    run.add_argument(
        "--no-base-motion-terms",
        action="store_true",
        help="drop the impedance law's base-motion terms (section 1.2)",
    )
    run.add_argument(
        "--meshcat",
        action="store_true",
        help="also show the run live in a MeshCat browser window",
    )
    _add_quiet(run)
    run.set_defaults(func=_run)

    sweep = _add(
        sub,
        "sweep",
        help="run a scenario over a grid of overrides (local processes or Ray)",
        description="Runs SCENARIO once per case, each case's folder DIR/cases/<case>/ as "
        "'mm-drake run --no-html'\nwrites it; the cases are the product of the --grid "
        "flags, or the list in --cases FILE.yaml\n(mappings of KEY.PATH: VALUE). DIR also "
        "gets:\n  results.csv   one row per case: case, the values, status (ok or the "
        "error's kind, crash\n                for a dead worker), error, wall_s, and "
        "summary.json's scalar figures\n  results.json  the same in full\n"
        "  sweep.json    the grid or cases, the base scenario, the commands\n"
        "A failing case is recorded and the others go on; results.csv is rewritten after "
        "every case, so\na stopped sweep loses only its running cases and --resume "
        "finishes it. Exit code 1 when\na case failed.",
        epilog="examples:\n"
        "  mm-drake sweep approach_slide_leave --grid 'task.desired_force_N=[6.0, 12.0]' \\\n"
        "      --grid 'impedance.stiffness=[[800,800,1000],[1000,1000,1500]]' --out out/sw\n"
        "  mm-drake sweep polish_plate --cases cases.yaml --duration 2 --workers 4 --out out/p\n"
        "  mm-drake sweep approach_slide_leave --grid 'task.speed_m_s=[0.02,0.05]' "
        "--out out/sw --resume\n"
        "  mm-drake sweep approach_slide_leave --grid 'task.desired_force_N=[5,10,15]' \\\n"
        "      --backend ray --address auto --out out/ray",
    )
    sweep.add_argument("scenario", help="a bundled scenario name (mm-drake scenarios) or a .yaml")
    sweep.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="KEY.PATH=VALUES",
        help="a scenario field and its values, a YAML list, e.g. "
        "'task.desired_force_N=[6.0, 12.0]' (repeatable: the grids combine as a product)",
    )
    sweep.add_argument(
        "--cases", metavar="FILE.yaml", help="the cases instead: a YAML list of KEY.PATH: VALUE"
    )
    sweep.add_argument("--out", help="the sweep folder (default: out/sweep_<scenario name>)")
    sweep.add_argument(
        "--duration", type=float, help="simulated time of every case, s (sets duration_s)"
    )
    sweep.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY.PATH=VALUE",
        help="override a field in every case (repeatable; VALUE is YAML)",
    )
    sweep.add_argument(
        "--workers", type=int, help="cases at once (default: every core, os.cpu_count())"
    )
    sweep.add_argument(
        "--backend", default="local", choices=["local", "ray"], help="where the cases run"
    )
    sweep.add_argument(
        "--address",
        help="an existing Ray cluster (e.g. auto, HOST:6379) for --backend ray; "
        "default: start a local Ray of --workers CPUs",
    )
    sweep.add_argument(
        "--resume", action="store_true", help="keep the finished cases in --out, run the rest"
    )
    sweep.add_argument("--html", action="store_true", help="write each case's animation.html")
    _add_quiet(sweep)
    sweep.set_defaults(func=_sweep)

    replay = _add(
        sub,
        "replay",
        help="redraw DIR/animation.html from DIR/log.npz",
        description="Draws a run's animation again from its saved log, without simulating.",
        epilog="example:\n  mm-drake replay out/approach_slide_leave",
    )
    replay.add_argument("dir", help="a run folder (written by mm-drake run)")
    replay.set_defaults(func=_replay)

    export = _add(
        sub,
        "export",
        help="write a run's log as CSV, Parquet or MAT",
        description="Writes DIR/log.<format> from DIR/log.npz. CSV and Parquet have one "
        "column per scalar,\nnamed key (for a key of shape (N,)) or key[i] (shape (N, k)); "
        "MAT keeps the arrays and a units struct.\nParquet needs pyarrow "
        "(pip install 'mm_drake[parquet]').",
        epilog="examples:\n  mm-drake export out/approach_slide_leave\n"
        "  mm-drake export out/approach_slide_leave --format mat",
    )
    export.add_argument("dir", help="a run folder (written by mm-drake run)")
    export.add_argument(
        "--format", default="csv", choices=["csv", "parquet", "mat"], help="file format"
    )
    export.set_defaults(func=_export)

    compare = _add(
        sub,
        "compare",
        help="overlay several runs and tabulate their figures' differences",
        description="Overlays the runs' normal force, normal-force error and micro offset in "
        "OUT/compare.png and\nwrites each figure of merit, per run and as the difference from "
        "the first run, to OUT/compare.json.",
        epilog="example:\n  mm-drake run approach_slide_leave --out out/a\n"
        "  mm-drake run approach_slide_leave --ideal-compute --out out/b\n"
        "  mm-drake compare out/a out/b --out out/a_vs_b",
    )
    compare.add_argument("dirs", nargs="+", metavar="DIR", help="two or more run folders")
    compare.add_argument("--out", default="out/compare", help="output directory")
    compare.set_defaults(func=_compare)

    schema = _add(
        sub,
        "schema",
        help="print the JSON Schema of a scenario file",
        description="The JSON Schema (draft 2020-12) of a scenario YAML file, made from the "
        "Scenario dataclasses:\nevery key with its type, range, unit, default and provenance.",
        epilog="example:\n  mm-drake schema > scenario.schema.json",
    )
    schema.set_defaults(func=_schema)

    params = _add(
        sub,
        "params",
        help="list every parameter with its value, unit and provenance",
        description="Lists every parameter of a scenario (default: the defaults) with its "
        "value, unit and source\n(the paper's section, or the assumption and its reason).",
        epilog="examples:\n  mm-drake params\n  mm-drake params polish_incline --json\n"
        "  mm-drake params approach_slide_leave --set task.desired_force_N=5",
    )
    params.add_argument("scenario", nargs="?", help="a bundled scenario name or a .yaml path")
    params.add_argument(
        "--set", action="append", default=[], metavar="KEY.PATH=VALUE", help="as for run"
    )
    params.add_argument("--json", action="store_true", help="print JSON instead of a table")
    params.set_defaults(func=_params)
    return parser


def _error(message: str) -> int:
    """Prints one error line (the first line of ``message``) and gives the bad-input status."""
    line = " ".join(str(message).split()) or "bad input"
    print(f"mm-drake: error: {line}", file=sys.stderr)
    return EXIT_BAD_INPUT


def main(argv: list[str] | None = None) -> int:
    """Runs ``mm-drake`` with ``argv`` (default: the command line); returns the exit code
    (EXIT_OK, EXIT_BAD_INPUT, EXIT_LIMIT_BROKE, EXIT_SAFETY_STOP; see the --help epilog)."""
    from mm_drake.folders import check_output_folder

    try:
        args = build_parser().parse_args(argv)
    except SystemExit as stop:
        if stop.code in (0, None):
            raise  # --help, --version
        return stop.code if isinstance(stop.code, int) else EXIT_BAD_INPUT
    args.command_line = shlex.join(["mm-drake", *(sys.argv[1:] if argv is None else argv)])
    configure_logging(args.verbosity)
    try:
        if getattr(args, "out", None) is not None:
            check_output_folder(args.out, "--out")
        code = args.func(args)
    except (ValueError, TypeError) as error:
        return _error(str(error))
    except RecursionError:
        return _error("input nested too deeply")
    except BrokenPipeError:
        # The reader went away (``mm-drake params | head``): stop quietly.
        sys.stdout = open(os.devnull, "w")
        return EXIT_OK
    except OSError as error:
        where = error.filename or "output"
        return _error(f"{where}: {error.strerror or error}")
    return EXIT_OK if code is None else code


if __name__ == "__main__":
    sys.exit(main())
