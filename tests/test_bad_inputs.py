"""Bad input is refused everywhere with one line naming the field or the file, before anything
is simulated: the CLI (options, --set, scenario files), output folders, run folders given to
replay/export/compare, and the Python API (ValueError/TypeError naming the argument)."""

import json
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest

from mm_drake.cli import main
from mm_drake.diagram import MakeMacroMicroStation, build_diagram
from mm_drake.kinematics.macro import MacroKinematics
from mm_drake.kinematics.micro_approx import ApproxMicroKinematics
from mm_drake.kinematics.micro_exact import ExactMicroKinematics
from mm_drake.kinematics.micro_geometry import MicroGeometry
from mm_drake.kinematics.micro_ik import MicroWorkspace
from mm_drake.params import ImpedanceParams, MicroParams, RobotParams, validate
from mm_drake.run import RUN_ID_LINE, run_scenario
from mm_drake.scenario import Scenario, load_scenario


@pytest.fixture
def no_simulation(monkeypatch):
    """Fails the test if anything is simulated: bad input must be refused before."""

    def refuse(*args, **kwargs):
        raise AssertionError("simulated although the input is bad")

    monkeypatch.setattr("mm_drake.run.simulate", refuse)


def refused(argv: list[str], capsys, needle: str) -> str:
    """Runs the CLI; checks exit 2 and one stderr line holding ``needle``; returns the line."""
    code = main(argv)
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert code == 2, (code, captured.err)
    assert len(lines) == 1, captured.err
    assert "Traceback" not in captured.err and "Traceback" not in captured.out
    assert lines[0].startswith("mm-drake: error: "), lines[0]
    assert needle in lines[0], lines[0]
    return lines[0]


SET_CASES = [
    ("impedance.stiffness=[1,2", "--set impedance.stiffness"),
    ("impedance=5", "impedance: must be a mapping"),
    ("impedance.stifness=[1,1,1]", "impedance.stifness: unknown key; did you mean 'stiffness'"),
    ("duration_s=a", "duration_s: must be a number"),
    ("task.desired_force_N=40", "task.desired_force_N"),
    ("name=../../escaped", "name = '../../escaped'"),
    ("name=a/b", "name = 'a/b'"),
    ("name=.hidden", "name = '.hidden'"),
    ("name=7", "name: must be a string"),
    ("disturbance.force_W=[1e300,0,0]", "disturbance.force_W"),
    ("disturbance.start_s=100", "disturbance.start_s = 100.0 s: must be < duration_s"),
    ("impedance_schedule=[{start_s: 100}]", "impedance_schedule[0].start_s"),
    ("task.path_uv=[[0.5,0.0]]", "task.path_uv[0]"),
    ("task.path_uv=5", "task.path_uv: must be a list"),
    ("task.path_uv=[[0.0]]", "task.path_uv[0]"),
    ("robot.tool.spindle_inertia=20", "robot.tool.spindle_inertia"),
    ("robot.micro.total_mass=1e30", "robot.micro.total_mass"),
    ("robot.micro.arm_inertia=[1,1e-4,1e-4]", "robot.micro.arm_inertia[0]"),
    ("robot.macro.link_mass=[1e6,10,6,1.5,1]", "robot.macro.link_mass[0]"),
    ("impedance.mass=[1e-6,1e-6,1e-6]", "impedance.mass/damping/stiffness[0]"),
    ("impedance.stiffness=[1e12,1e12,1e12]", "impedance.mass/damping/stiffness[0]"),
    ("impedance.stiffness=[100,100,100]", "impedance.stiffness[0]"),
    ("impedance.damping=[1,.nan,1]", "impedance.damping"),
    ("impedance.kinematics=fast", "impedance.kinematics"),
    ("impedance.force_rate=2100", "impedance.force_rate"),
    ("impedance.stiffness.x=1", "impedance.stiffness: is not a mapping"),
    ("robot.micro=[1]", "robot.micro: must be a mapping"),
    ("robot.workpiece.kind=table", "robot.workpiece.kind"),
    ("hardware.encoder.decoding=3", "hardware.encoder.decoding"),
    ("hardware.encoder.dropouts=[{channel: 9}]", "hardware.encoder.dropouts[0].channel"),
    ("hardware.encoder.dropouts=[{chanel: 1}]", "did you mean 'channel'"),
    ("hardware.encoder.glitches=[{counts: 2.5}]", "hardware.encoder.glitches[0].counts"),
    ("hardware.encoder.glitches=[{time: 7}]", "hardware.encoder.glitches[0].time = 7.0 s"),
    ("hardware.gauges.faults=[{kind: melted}]", "hardware.gauges.faults[0].kind"),
    ("time_step=0.5", "time_step"),
    ("task.speed_m_s=true", "task.speed_m_s: must be a number"),
    ("no_such_key=1", "no_such_key: unknown key"),
    ("noequals", "expected key.path=value"),
    ("=5", "empty key"),
    ("a..b=1", "empty key"),
    ("x=!!python/object/apply:os.system ['true']", "YAML tags are not allowed"),
    ("x=" + "[" * 100 + "]" * 100, "nested deeper"),
    ("duration_s=[1, 2]", "duration_s: must be a number"),
]


@pytest.mark.parametrize("override, needle", SET_CASES, ids=[c[0][:40] for c in SET_CASES])
def test_a_bad_set_is_refused_naming_the_field(override, needle, tmp_path, capsys, no_simulation):
    out = tmp_path / "out"
    refused(
        ["run", "approach_slide_leave", "--quiet", "--set", override, "--out", str(out)],
        capsys,
        needle,
    )
    assert not out.exists()


YAML_CASES = [
    ("duration_s: 1\nduration_s: 2\n", "duplicate key 'duration_s'"),
    ("task:\n  kind: hold\n  kind: polish\n", "duplicate key 'kind'"),
    ("task:\n\tkind: hold\n", "tab"),
    ("duration_s: !!float 1\n", "YAML tags are not allowed"),
    ("duration_s: !custom 1\n", "YAML tags are not allowed"),
    ("a: &x [1, 2]\nb: *x\n", "YAML anchors and aliases are not allowed"),
    ("a: " + "[" * 5000 + "]" * 5000 + "\n", "nested deeper"),
    ("task:\n  colour: red\n", "task.colour: unknown key"),
    ("durations: 3\n", "did you mean 'duration_s'"),
    ("impedance:\n  mass: [a, 1, 1]\n", "impedance.mass[0]: must be a number"),
    ("- 1\n- 2\n", "the top level must be a mapping"),
    ("duration_s: 1\n---\nname: b\n", "but found another document"),
    ("1: 2\n", "key 1 is not a string"),
    ("duration_s: [1\n", "line"),
    (
        "hardware:\n  encoder:\n    dropouts:\n      - {channel: 1, start: 9}\nduration_s: 2\n",
        "hardware.encoder.dropouts[0].start = 9.0 s: must be < duration_s",
    ),
    ("robot:\n  micro:\n    envelope: [0.1, 0.1]\n", "robot.micro.envelope"),
]


@pytest.mark.parametrize("text, needle", YAML_CASES, ids=[c[1][:30] for c in YAML_CASES])
def test_a_bad_scenario_file_is_refused_naming_the_field(
    text, needle, tmp_path, capsys, no_simulation
):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    refused(["run", str(path), "--quiet", "--out", str(tmp_path / "out")], capsys, needle)


def test_files_that_are_no_scenario_text_are_refused(tmp_path, capsys, no_simulation):
    binary = tmp_path / "binary.yaml"
    binary.write_bytes(b"\xff\xfe\x00name")
    refused(["run", str(binary), "--quiet"], capsys, "binary.yaml: not UTF-8")
    folder = tmp_path / "folder.yaml"
    folder.mkdir()
    refused(["run", str(folder), "--quiet"], capsys, "folder.yaml: scenario file does not exist")
    refused(["run", str(tmp_path / "missing.yaml"), "--quiet"], capsys, "missing.yaml")


OPTION_CASES = [
    (["run", "approach_slide_leave", "--duration", "a"], "--duration"),
    (["run", "approach_slide_leave", "--duration", "-1"], "duration_s"),
    (["run", "approach_slide_leave", "--duration", "1e9"], "duration_s"),
    (["run", "approach_slide_leave", "--bogus"], "unrecognized arguments: --bogus"),
    (["run", "no_such_scenario"], "unknown scenario 'no_such_scenario'"),
    (["run"], "scenario"),
    (["frobnicate"], "invalid choice: 'frobnicate'"),
    (["show", "--workpiece", "table"], "invalid choice: 'table'"),
    (["export", "out/x", "--format", "xlsx"], "invalid choice: 'xlsx'"),
    (["params", "approach_slide_leave", "--set", "impedance=5"], "impedance"),
    (["params", "--set", "task.kind=fly"], "task.kind"),
    (["partition", "no_such_scenario", "--json"], "unknown scenario"),
    (["partition", "--json", "--set", "compute.max_utilisation=2"], "compute.max_utilisation"),
    (["compare", "out/only_one", "--out", "out/cmp"], "at least 2"),
]


@pytest.mark.parametrize(
    "argv, needle", OPTION_CASES, ids=[" ".join(c[0])[:40] for c in OPTION_CASES]
)
def test_a_bad_option_is_refused_in_one_line(argv, needle, capsys, no_simulation):
    refused([*argv], capsys, needle)


def _out_cases(tmp_path: Path) -> list[tuple[str, str]]:
    a_file = tmp_path / "a_file"
    a_file.write_text("mine")
    notes = tmp_path / "notes"
    notes.mkdir()
    (notes / "notes.txt").write_text("mine")
    return [
        ("", "--out: must be a folder name"),
        ("   ", "--out: must be a folder name"),
        (str(a_file), "exists and is not a folder"),
        (str(a_file / "sub"), "is a file, not a folder"),
        ("/proc/mm_drake_out", "cannot write in /proc"),
        (str(tmp_path / ("x" * 300)), "bytes, at most"),
        (str(notes), "exists and is not a run folder"),
    ]


# fig10 writes its files into any folder, so only run refuses one that is not a run folder.
OUT_CASES = [("run", case) for case in range(7)] + [("fig10", case) for case in range(6)]


@pytest.mark.parametrize("command, case", OUT_CASES)
def test_an_unusable_out_folder_is_refused(case, command, tmp_path, capsys, no_simulation):
    out, needle = _out_cases(tmp_path)[case]
    argv = ["run", "approach_slide_leave", "--quiet"] if command == "run" else ["fig10"]
    refused([*argv, "--out", out], capsys, needle)
    assert (tmp_path / "notes" / "notes.txt").read_text() == "mine"


def test_a_scenario_name_cannot_escape_the_out_folder(tmp_path, capsys, no_simulation, monkeypatch):
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "escape.yaml"
    path.write_text("name: ../../escaped\n")
    refused(["run", str(path), "--quiet"], capsys, "name = '../../escaped'")
    assert not list(tmp_path.parent.parent.glob("escaped*"))


# --- run folders given to replay, export and compare ---------------------------------------


@pytest.fixture
def run_folder(short_run):
    """The nominal short run's folder (conftest.short_run)."""
    code, out = short_run
    assert code == 0
    return out


def _log(folder: Path) -> tuple[dict, dict]:
    with np.load(folder / "log.npz", allow_pickle=False) as data:
        log = {name: data[name] for name in data.files}
    return log, json.loads(str(log.pop("_meta")))


def _write_log(folder: Path, log: dict, meta: dict) -> None:
    np.savez_compressed(folder / "log.npz", **log, _meta=np.array(json.dumps(meta)))


def _nan_positions(folder):
    log, meta = _log(folder)
    log["positions"][3, 0] = np.nan
    _write_log(folder, log, meta)


def _wide_positions(folder):
    log, meta = _log(folder)
    log["positions"] = np.hstack([log["positions"], log["positions"][:, :1]])
    _write_log(folder, log, meta)


def _short_t(folder):
    log, meta = _log(folder)
    log["t"] = log["t"][:-5]
    _write_log(folder, log, meta)


def _other_run_log(folder):
    log, meta = _log(folder)
    meta["run_id"] = "0" * 32
    _write_log(folder, log, meta)


def _truncate_log(folder):
    data = (folder / "log.npz").read_bytes()
    (folder / "log.npz").write_bytes(data[: len(data) // 2])


def _garbage_log(folder):
    (folder / "log.npz").write_bytes(b"not a zip file at all")


def _pickled_log(folder):
    with zipfile.ZipFile(folder / "log.npz", "w") as archive:
        archive.writestr("t.npy", b"\x93NUMPY garbage")


def _no_scenario(folder):
    summary = json.loads((folder / "summary.json").read_text())
    del summary["scenario"]
    (folder / "summary.json").write_text(json.dumps(summary))


def _summary_not_json(folder):
    (folder / "summary.json").write_text("{not json")


def _other_run_yaml(folder):
    text = (folder / "scenario.yaml").read_text().splitlines(keepends=True)
    (folder / "scenario.yaml").write_text(f"{RUN_ID_LINE}{'1' * 32}\n" + "".join(text[1:]))


FOLDER_CASES = {
    "nan_positions": (_nan_positions, "log.npz: positions: row 3 is not finite"),
    "wide_positions": (_wide_positions, "log.npz: positions: must have shape"),
    "short_t": (_short_t, "not one row per sample of t"),
    "other_run_log": (_other_run_log, "log.npz: belongs to run 000"),
    "truncated_log": (_truncate_log, "log.npz: not a readable log"),
    "garbage_log": (_garbage_log, "log.npz: not a readable log"),
    "bad_npy": (_pickled_log, "log.npz: not a readable log"),
    "no_log": (lambda f: (f / "log.npz").unlink(), "log.npz: does not exist"),
    "no_scenario": (_no_scenario, "summary.json: has no 'scenario'"),
    "summary_not_json": (_summary_not_json, "summary.json: not readable JSON"),
    "no_summary": (lambda f: (f / "summary.json").unlink(), "summary.json: does not exist"),
    "other_run_yaml": (_other_run_yaml, "scenario.yaml: belongs to run 111"),
}


@pytest.mark.parametrize("case", sorted(FOLDER_CASES))
def test_replay_refuses_a_folder_that_is_not_one_good_run(case, run_folder, tmp_path, capsys):
    folder = tmp_path / "copy"
    shutil.copytree(run_folder, folder)
    spoil, needle = FOLDER_CASES[case]
    spoil(folder)
    refused(["replay", str(folder)], capsys, needle)
    assert not (folder / "animation.html").exists()


@pytest.mark.parametrize("case", ["other_run_log", "truncated_log", "no_scenario"])
def test_export_and_compare_refuse_a_spoilt_folder(case, run_folder, tmp_path, capsys):
    folder = tmp_path / "copy"
    shutil.copytree(run_folder, folder)
    spoil, needle = FOLDER_CASES[case]
    spoil(folder)
    refused(["export", str(folder)], capsys, needle)
    refused(["compare", str(run_folder), str(folder), "--out", str(tmp_path / "c")], capsys, needle)


def test_replay_of_something_that_is_not_a_folder(tmp_path, capsys):
    refused(["replay", str(tmp_path / "nowhere")], capsys, "is not a folder")


# --- the Python API ------------------------------------------------------------------------


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("disturbance", ["duration_s=0.1", "disturbance.start_s=0.01"])


API_CASES = {
    "build_diagram(name)": (lambda s: build_diagram("approach_slide_leave"), TypeError, "scenario"),
    "build_diagram(centring)": (lambda s: build_diagram(s, centring="yes"), TypeError, "centring"),
    "build_diagram(micro_controller)": (
        lambda s: build_diagram(s, micro_controller=5),
        TypeError,
        "micro_controller",
    ),
    "station(robot)": (lambda s: MakeMacroMicroStation(RobotParams()), TypeError, "scenario"),
    "station(meshcat)": (lambda s: MakeMacroMicroStation(s, meshcat="x"), TypeError, "meshcat"),
    "run_scenario(out_dir)": (lambda s: run_scenario(s, 5), TypeError, "out_dir"),
    "run_scenario(empty out_dir)": (lambda s: run_scenario(s, ""), ValueError, "out_dir"),
    "run_scenario(html)": (lambda s: run_scenario(s, "out/x", html="no"), TypeError, "html"),
    "run_scenario(scenario)": (lambda s: run_scenario({}, "out/x"), TypeError, "scenario"),
    "Scenario(duration_s)": (lambda s: Scenario(duration_s="a"), TypeError, "duration_s"),
    "Scenario(robot)": (lambda s: Scenario(robot=5), TypeError, "robot"),
    "Scenario(impedance.mass)": (
        lambda s: validate(Scenario(impedance=ImpedanceParams(mass="abc"))),
        ValueError,
        "impedance.mass",
    ),
    "MacroKinematics(flange)": (
        lambda s: MacroKinematics(flange_to_centre="a"),
        TypeError,
        "flange_to_centre",
    ),
    "MacroKinematics(urdf)": (lambda s: MacroKinematics("nofile.urdf"), ValueError, "urdf"),
    "MacroKinematics(urdf text)": (
        lambda s: MacroKinematics("<robot", urdf_is_text=True),
        ValueError,
        "urdf",
    ),
    "MacroKinematics.from_params": (lambda s: MacroKinematics.from_params(5), TypeError, "params"),
    "MicroGeometry.from_params": (
        lambda s: MicroGeometry.from_params(RobotParams()),
        TypeError,
        "micro",
    ),
    "MicroGeometry.from_params(bad)": (
        lambda s: MicroGeometry.from_params(MicroParams(arm_length=[0.1, -0.1, 0.1])),
        ValueError,
        "micro.arm_length",
    ),
    "ApproxMicroKinematics(geometry)": (
        lambda s: ApproxMicroKinematics(geometry=5),
        TypeError,
        "geometry",
    ),
    "ApproxMicroKinematics(passes)": (
        lambda s: ApproxMicroKinematics(MicroGeometry.from_params(MicroParams()), passes=0),
        ValueError,
        "passes",
    ),
    "ExactMicroKinematics(geometry)": (
        lambda s: ExactMicroKinematics(geometry=None),
        TypeError,
        "geometry",
    ),
    "MicroWorkspace(half_width)": (
        lambda s: MicroWorkspace(MicroGeometry.from_params(MicroParams()), "a", 0.17),
        TypeError,
        "half_width",
    ),
    "load_scenario(5)": (lambda s: load_scenario(5), TypeError, "scenario"),
    "load_scenario(overrides str)": (
        lambda s: load_scenario("approach_slide_leave", "duration_s=1"),
        TypeError,
        "overrides",
    ),
}


@pytest.mark.parametrize("case", sorted(API_CASES))
def test_the_python_api_names_the_bad_argument(case, scenario, no_simulation):
    call, error, name = API_CASES[case]
    with pytest.raises(error, match=name.replace(".", r"\.")):
        call(scenario)
