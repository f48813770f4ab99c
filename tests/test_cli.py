"""The command line: version, help with examples, logging levels, run's build options, the
scenario schema, the parameter listing and the rate study's name."""

import json
import logging
import subprocess
import sys

import jsonschema
import pytest
import yaml
from pydrake.geometry import Meshcat

import mm_drake
from mm_drake import cli
from mm_drake.params import provenance
from mm_drake.scenario import Scenario, bundled_scenarios


@pytest.fixture(autouse=True)
def _restore_logger_levels():
    """main() sets the mm_drake and drake loggers' levels; other tests get theirs back."""
    loggers = [logging.getLogger(name) for name in ("mm_drake", "drake")]
    levels = [logger.level for logger in loggers]
    yield
    for logger, level in zip(loggers, levels, strict=True):
        logger.setLevel(level)


def test_version(capsys):
    with pytest.raises(SystemExit) as exit_:
        cli.main(["--version"])
    assert exit_.value.code == 0
    assert capsys.readouterr().out.startswith(f"mm-drake {mm_drake.__version__} (drake 1.51.1")


@pytest.mark.parametrize(
    "command",
    ["run", "export", "compare", "params", "replay", "partition", "schema", "show", "sweep"],
)
def test_help_has_a_description_and_examples(capsys, command):
    with pytest.raises(SystemExit):
        cli.main([command, "--help"])
    text = capsys.readouterr().out
    assert "example" in text and f"mm-drake {command}" in text


def test_help_shows_meaningful_defaults_only(capsys):
    with pytest.raises(SystemExit):
        cli.main(["export", "--help"])
    text = capsys.readouterr().out
    assert "(default: csv)" in text and "(default: None)" not in text


@pytest.mark.parametrize(
    "flags, mm_level, drake_level",
    [
        ([], logging.INFO, logging.WARNING),
        (["--quiet"], logging.WARNING, logging.WARNING),
        (["--verbose"], logging.DEBUG, logging.INFO),
    ],
)
def test_logging_levels(capsys, flags, mm_level, drake_level):
    assert cli.main([*flags, "scenarios"]) == 0
    assert logging.getLogger("mm_drake").getEffectiveLevel() == mm_level
    assert logging.getLogger("drake").getEffectiveLevel() == drake_level


def test_run_maps_its_flags_to_the_build_options(monkeypatch, tmp_path, capsys):
    seen = {}

    def fake_run_scenario(scenario, out, *, html, progress, **options):
        seen.update(options, html=html, progress=progress, out=out)
        return dict(sim_time_s=0.1, wall_time_s=1.0, realtime_factor=0.1, figures={})

    monkeypatch.setattr("mm_drake.run.run_scenario", fake_run_scenario)
    argv = ["run", "disturbance", "--out", str(tmp_path), "--no-html", "--quiet"]
    assert cli.main(argv) == 0
    assert seen["apply_partition"] and seen["centring"] and seen["base_motion_terms"]
    assert seen["progress"] is False and seen["html"] is False
    argv += ["--ideal-compute", "--no-centring", "--no-base-motion-terms"]
    assert cli.main(argv) == 0
    assert not (seen["apply_partition"] or seen["centring"] or seen["base_motion_terms"])
    assert "meshcat" not in seen
    assert cli.main([*argv, "--meshcat"]) == 0
    assert isinstance(seen["meshcat"], Meshcat)


def test_schema_validates_every_bundled_scenario(capsys):
    assert cli.main(["schema"]) == 0
    schema = json.loads(capsys.readouterr().out)
    jsonschema.Draft202012Validator.check_schema(schema)
    validator = jsonschema.Draft202012Validator(schema)
    for name, path in bundled_scenarios().items():
        errors = [
            error.message for error in validator.iter_errors(yaml.safe_load(path.read_text()))
        ]
        assert not errors, (name, errors)
    # ...and refuses what the loader refuses: an unknown key, a value out of range.
    assert not validator.is_valid({"no_such_key": 1})
    assert not validator.is_valid({"task": {"desired_force_N": 40.0}})
    assert not validator.is_valid({"impedance": {"stiffness": [1.0, 2.0]}})
    assert not validator.is_valid({"task": {"kind": "juggle"}})
    stiffness = schema["properties"]["impedance"]["properties"]["stiffness"]
    assert "N/m" in stiffness["description"] and stiffness["minItems"] == 3


def test_params_lists_every_parameter_with_unit_and_source(capsys):
    assert cli.main(["params", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    expected = provenance(Scenario())
    assert [row["name"] for row in rows] == [name for name, *_ in expected]
    assert all(row["unit"] and row["source"] for row in rows)
    assert cli.main(["params", "approach_slide_leave", "--set", "task.desired_force_N=5"]) == 0
    line = next(
        line for line in capsys.readouterr().out.splitlines() if line.startswith("task.desired")
    )
    assert " 5.0 N " in line


def test_the_rate_study_is_named_rates():
    args = cli.build_parser().parse_args(["study", "rates", "--quick"])
    assert args.study == "rates"


def test_drake_info_is_quiet_by_default_in_a_fresh_process():
    # pydrake sets its logger's level when first imported: the CLI's setting must survive it.
    code = (
        "import logging; from mm_drake.cli import configure_logging; configure_logging(0); "
        "from pydrake.geometry import Meshcat; "
        "print(logging.getLogger('drake').getEffectiveLevel())"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    )
    assert result.stdout.strip() == str(logging.WARNING)
