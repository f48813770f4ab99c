"""Running a scenario: simulate the Figure 9 diagram, then write the log, the summary, the plots
and the animation (``mm-drake run``), or redraw the animation from a saved log (``replay``).

The log (``log.npz``, SI units, W frame unless the name says otherwise, one row per sample at
``diagram.LOG_PERIOD``):

    t (N,)                 time, s
    contact_force_W (N,3)  the force of the work piece on the tool (plant contact results), N
    desired_force_W (N,3)  the planner's nominal force of the surface on the tool, N
    p_WTool (N,3)          true tool tip: the pad's point on the tool axis, m
    X0_W (N,3)             equilibrium point X_0, m
    X_R_W (N,3)            true micro tip X_R, m
    x_i (N,3)              true micro tip offset from its workspace centre, micro frame M, m
    x_a_W (N,3)            true macro tip (origin of M), m
    link_length_error (N,3)  |X_R - P_k| - L_k of the micro's closed chain in the plant, m
    theta (N,3), q (N,5)   true micro arm and macro joint angles, rad
    f_measured (N,5)       the strain-gauge readings the controller saw (force in M, moment), N
                           and N*m
    f_measured_W (N,3)     their force part turned into W with the true R_WM, N
    tau_micro (N,3), tau_macro (N,5), tau_spindle (N,)   torques applied after the D/A, N*m
    tau_command_micro (N,3), tau_command_macro (N,5)   the commands of the D/A's last write
                           (after the safety gate; the D/A's input latch, so row by row the
                           command that gave tau_*), N*m: a stuck D/A or a dead amplifier is
                           where tau_* stops following them
    phase (N,)             the planner's phase index (into plan.PHASE_NAMES)
    o_d (N,3)              the planner's desired tool axis (unit vector)
    positions (N,nq)       the plant's generalized positions (for replay)
    f_disturbance_W (N,3)  the disturbance force pushed onto the pad, N
    x_ad, xd_ad, xdd_ad (N,3)  the macro trajectory generator's desired macro tip, m, m/s, m/s^2
    limit_active (N,2)     its [acceleration, velocity] limit flags
    impedance_fault (N,4)  the impedance law's fault flags
    safety_mode (N,)       the safety monitor's mode code (dynamics.safety_law.MODE_NAMES)
    safety_reason (N,)     its reason code (dynamics.safety_law.REASON_NAMES)
    safety_source (N,)     the channel the reason concerns (-1: none)
    brake (N,5)            1 while a macro joint's holding brake is engaged (the safety
                           monitor commands it; docs/safety.md)
    tau_brake (N,5)        the torque of the holding brakes on the macro joints, N*m

A run folder holds scenario.yaml (the resolved scenario, after ``--set``), log.npz (compressed,
with its metadata under ``_meta``), summary.json (the figures, the units of the log keys, the
versions and git commit that produced it), plots.png and animation.html. The folder is written
as a temporary sibling and renamed into place as a whole, so no file of an earlier run
survives and a failed run leaves no half-written file.
"""

from __future__ import annotations

import importlib.metadata
import json
import os
import platform
import shutil
import subprocess
import tempfile
import time
import uuid
import zipfile
from pathlib import Path

import numpy as np
import yaml
from pydrake.systems.analysis import Simulator
from tqdm import tqdm

from mm_drake import PACKAGE_DIR, __version__
from mm_drake.diagram import MacroMicroDiagram, build_diagram
from mm_drake.dynamics.safety_law import (
    MACRO_CHANNELS,
    MODE_NAMES,
    MODE_RUN,
    REASON_CONTACT_LOST,
    REASON_FORCE_LIMIT,
    REASON_FORCE_RELATIVE,
    REASON_FORCE_RESIDUAL,
    REASON_GAUGE_DEGRADED,
    REASON_GAUGE_NEEDED,
    REASON_MACRO_ENCODER,
    REASON_MACRO_VELOCITY,
    REASON_MICRO_ENCODER,
    REASON_MICRO_STUCK,
    REASON_MICRO_VELOCITY,
    REASON_NAMES,
    REASON_NONE,
)
from mm_drake.folders import check_output_folder
from mm_drake.layouts import (
    ACTUATION,
    BRAKE_STATE,
    FORCE_READING,
    GAUGE_READING,
    MACRO_TARGET,
    PLANNER_TARGETS,
)
from mm_drake.limits import run_limits
from mm_drake.plan import APPROACH, PHASE_NAMES, SLIDE
from mm_drake.scenario import (
    Scenario,
    check_flags,
    check_scenario,
    dump_scenario,
    load_scenario,
    scenario_from_dict,
)

SAFETY_LOG_KEYS = ("safety_mode", "safety_reason", "safety_source")
"""The safety monitor's log keys (one code per sample)."""
GAUGE_CHANNEL_NAMES = ("f_x", "f_y", "f_z", "m_x", "m_y")
"""The strain-gauge channels by index."""
SETTLE_S = 0.2
"""Time after the slide starts before the force-tracking figures are taken, s."""
PROGRESS_STEP_S = 0.05
"""Simulated time between progress-bar updates, s."""


def simulate(scenario: Scenario, *, progress: bool = True, **build_options) -> tuple[dict, float]:
    """Simulates ``scenario`` for its duration; returns (log arrays, wall time in s).

    ``build_options`` go to ``diagram.build_diagram`` (centring, micro_controller, ...)."""
    robot = build_diagram(scenario, **build_options)
    simulator = Simulator(robot.diagram)
    context = simulator.get_mutable_context()
    robot.initialize(context)
    start = time.perf_counter()
    simulator.Initialize()
    steps = int(np.ceil(scenario.duration_s / PROGRESS_STEP_S))
    bar = tqdm(
        total=steps,
        disable=not progress,
        desc=scenario.name,
        unit="step",
        leave=False,
        bar_format="{desc}: {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} [{elapsed}<{remaining}]",
    )
    for k in range(1, steps + 1):
        simulator.AdvanceTo(min(k * PROGRESS_STEP_S, scenario.duration_s))
        bar.update()
    bar.close()
    wall = time.perf_counter() - start
    return collect_log(robot, context), wall


def collect_log(robot: MacroMicroDiagram, context) -> dict[str, np.ndarray]:
    """The log arrays of a simulated diagram (see the module docstring)."""
    t, data = robot.log_arrays(context)
    handles = robot.station.robot
    plant = handles.plant
    nq = plant.num_positions()
    positions = data["state"][:, :nq]
    truth = _truth(robot, positions)
    tau = data["tau"]
    f_measured = data["force_reading"][:, FORCE_READING.slice("f")]
    macro_target = data["macro_target"]
    return dict(
        t=t,
        contact_force_W=data["contact_force_W"],
        desired_force_W=data["desired_force_W"],
        p_WTool=truth["p_WTool"],
        X0_W=data["targets"][:, PLANNER_TARGETS.slice("x_eq")],
        X_R_W=truth["X_R_W"],
        x_i=positions[:, handles.stage_q],
        x_a_W=truth["x_a_W"],
        link_length_error=truth["link_length_error"],
        theta=positions[:, handles.theta_q],
        q=positions[:, handles.macro_q],
        f_measured=f_measured,
        f_measured_W=np.einsum(
            "nij,nj->ni", truth["R_WM"], f_measured[:, GAUGE_READING.slice("force")]
        ),
        tau_micro=tau[:, ACTUATION.slice("micro")],
        tau_macro=tau[:, ACTUATION.slice("macro")],
        tau_spindle=tau[:, ACTUATION.offset("spindle")],
        tau_command_micro=data["tau_register"][:, ACTUATION.slice("micro")],
        tau_command_macro=data["tau_register"][:, ACTUATION.slice("macro")],
        phase=data["phase"][:, 0],
        o_d=data["o_d"],
        positions=positions,
        f_disturbance_W=data["f_disturbance_W"],
        x_ad=macro_target[:, MACRO_TARGET.slice("x_ad")],
        **(
            dict(xd_ad=macro_target[:, MACRO_TARGET.slice("xd_ad")], xdd_ad=data["xdd_ad"])
            if "xdd_ad" in data
            else {}
        ),
        **{name: data[name] for name in ("limit_active", "impedance_fault") if name in data},
        **{name: data[name][:, 0] for name in SAFETY_LOG_KEYS if name in data},
        brake=data["brake_state"][:, BRAKE_STATE.slice("engaged")],
        tau_brake=data["brake_state"][:, BRAKE_STATE.slice("torque")],
    )


def _truth(robot: MacroMicroDiagram, positions: np.ndarray) -> dict[str, np.ndarray]:
    """Ground-truth points from logged positions, with a context of the station's plant."""
    handles = robot.station.robot
    plant = handles.plant
    context = plant.CreateDefaultContext()
    tool = handles.params.tool
    p_TipToolTip = np.array([0.0, 0.0, tool.tool_length + tool.pad_radius])
    micro = handles.micro_handles
    lengths = np.asarray(handles.params.micro.link_length)
    names = ("p_WTool", "X_R_W", "x_a_W", "link_length_error", "R_WM")
    out = {name: np.zeros((len(positions), 3)) for name in names}
    out["R_WM"] = np.zeros((len(positions), 3, 3))
    for row, q in enumerate(positions):
        plant.SetPositions(context, q)
        X_WT = handles.tip_carriage.EvalPoseInWorld(context)
        p_WTip = X_WT.translation()
        out["X_R_W"][row] = p_WTip
        out["p_WTool"][row] = X_WT.multiply(p_TipToolTip)
        X_WM = micro.housing.EvalPoseInWorld(context)
        out["x_a_W"][row] = X_WM.translation()
        out["R_WM"][row] = X_WM.rotation().matrix()
        for k, arm in enumerate(micro.arm_bodies):
            p_WP = arm.EvalPoseInWorld(context).multiply(micro.p_ArmEnd[k])
            out["link_length_error"][row, k] = np.linalg.norm(p_WTip - p_WP) - lengths[k]
    return out


def task_figures(scenario: Scenario, log: dict[str, np.ndarray]) -> dict:
    """The task's figures of merit: force tracking in the slide, first-touch peak,
    micro offset, largest force; for a disturbance, the deflection against F / K_s."""
    t, phase = log["t"], log["phase"]
    force = log["contact_force_W"]
    micro = scenario.robot.micro
    offset = np.abs(log["x_i"]).max(axis=0) if len(t) else np.zeros(3)
    figures = dict(
        max_micro_offset_m=offset.tolist(),
        half_workspace_m=0.5 * micro.workspace_half_width,
        micro_offset_inside_half_workspace=bool(np.all(offset <= 0.5 * micro.workspace_half_width)),
        max_force_N=float(np.linalg.norm(force, axis=1).max()) if len(t) else 0.0,
        max_link_length_error_m=float(np.abs(log["link_length_error"]).max()) if len(t) else 0.0,
        force_capacity_N=micro.force_capacity,
    )
    figures["force_within_capacity"] = figures["max_force_N"] <= micro.force_capacity
    desired = scenario.task.desired_force_N
    sliding = np.flatnonzero(phase == SLIDE)
    if scenario.task.kind != "hold" and desired > 0.0 and sliding.size:
        slide_start = t[sliding[0]]
        window = (phase == SLIDE) & (t >= slide_start + SETTLE_S)
        normal = -log["o_d"]
        f_normal = np.einsum("ij,ij->i", force, normal)
        error = f_normal[window] - desired
        approach = np.flatnonzero(phase == APPROACH)
        touch = (t >= t[approach[0]]) & (t < slide_start) if approach.size else t < slide_start
        figures.update(
            slide_samples=int(window.sum()),
            normal_force_rms_error_N=float(np.sqrt(np.mean(error**2))) if error.size else None,
            normal_force_max_error_N=float(np.abs(error).max()) if error.size else None,
            mean_normal_force_N=float(f_normal[window].mean()) if error.size else None,
            first_touch_peak_N=float(f_normal[touch].max()) if touch.any() else 0.0,
            first_touch_peak_ratio=float(f_normal[touch].max() / desired) if touch.any() else 0.0,
            slide_length_m=float(
                np.linalg.norm(log["p_WTool"][sliding[-1]] - log["p_WTool"][sliding[0]])
            ),
        )
        if scenario.task.kind == "deburr":
            edge = -force[window, 0]
            figures.update(
                edge_force_mean_N=float(edge.mean()) if edge.size else None,
                edge_force_rms_error_N=float(
                    np.sqrt(np.mean((edge - scenario.task.edge_force_N) ** 2))
                )
                if edge.size
                else None,
            )
    disturbance = scenario.disturbance
    end = disturbance.start_s + disturbance.duration_s
    late = (t >= end - 0.2 * disturbance.duration_s) & (t < end)
    if disturbance.duration_s > 0.0 and np.any(disturbance.force_W) and late.any():
        error = log["X_R_W"] - log["X0_W"]
        expected = np.asarray(disturbance.force_W) / np.asarray(scenario.impedance.stiffness)
        figures.update(
            deflection_m=error[late].mean(axis=0).tolist(),
            expected_deflection_m=expected.tolist(),
        )
        after = t >= end + 0.5
        if after.any():
            figures["return_error_m"] = float(np.abs(error[after]).max())
    return figures


def _source_name(reason: int, source: int) -> str:
    """What a reason's channel is: "gauge f_z", "encoder 1 (macro joint 2)", "micro arm 1"."""
    if source < 0:
        return (
            "force"
            if reason in (REASON_FORCE_LIMIT, REASON_FORCE_RELATIVE, REASON_CONTACT_LOST)
            else "none"
        )
    if reason in (REASON_GAUGE_NEEDED, REASON_GAUGE_DEGRADED, REASON_FORCE_RESIDUAL):
        return f"gauge {GAUGE_CHANNEL_NAMES[source]}"
    kind = {
        REASON_MACRO_ENCODER: "encoder",
        REASON_MICRO_ENCODER: "encoder",
        REASON_MACRO_VELOCITY: "velocity",
        REASON_MICRO_VELOCITY: "velocity",
        REASON_MICRO_STUCK: "dac",
    }.get(reason, "channel")
    joint = (
        f"macro joint {source + 1}"
        if source < MACRO_CHANNELS
        else f"micro arm {source - MACRO_CHANNELS + 1}"
    )
    return f"{kind} {source} ({joint})"


def safety_summary(log: dict[str, np.ndarray]) -> dict:
    """The summary's ``safety`` block from the log's safety keys: every change of the monitor's
    (mode, reason, source) as an event {"t": s, "kind": the reason's name ("cleared" when the
    fault is gone), "source": the channel, "reaction": the new mode's name, or
    "degraded_axis" for a gauge channel the task does without}, and the mode at the end."""
    if "safety_mode" not in log or not len(log["t"]):
        return dict(events=[], final_mode=MODE_NAMES[MODE_RUN])
    t = log["t"]
    codes = np.stack(
        [log["safety_mode"], log["safety_reason"], log["safety_source"]], axis=1
    ).astype(int)
    previous = np.array([MODE_RUN, REASON_NONE, -1])
    events = []
    for row in np.flatnonzero(np.any(np.diff(codes, axis=0, prepend=[previous]) != 0, axis=1)):
        mode, reason, source = (int(x) for x in codes[row])
        if reason == REASON_NONE:
            kind, origin = "cleared", "none"
        else:
            kind, origin = REASON_NAMES[reason], _source_name(reason, source)
        reaction = "degraded_axis" if reason == REASON_GAUGE_DEGRADED else MODE_NAMES[mode]
        events.append(dict(t=float(t[row]), kind=kind, source=origin, reaction=reaction))
    return dict(events=events, final_mode=MODE_NAMES[int(codes[-1, 0])])


LOG_UNITS = {
    "t": "s",
    "contact_force_W": "N",
    "desired_force_W": "N",
    "p_WTool": "m",
    "X0_W": "m",
    "X_R_W": "m",
    "x_i": "m",
    "x_a_W": "m",
    "link_length_error": "m",
    "theta": "rad",
    "q": "rad",
    "f_measured": "N (0-2), N*m (3-4)",
    "f_measured_W": "N",
    "tau_micro": "N*m",
    "tau_macro": "N*m",
    "tau_spindle": "N*m",
    "tau_command_micro": "N*m",
    "tau_command_macro": "N*m",
    "phase": "index into phases",
    "o_d": "1 (unit vector)",
    "positions": "m or rad (the plant's generalized positions)",
    "f_disturbance_W": "N",
    "x_ad": "m",
    "xd_ad": "m/s",
    "xdd_ad": "m/s^2",
    "limit_active": "1 (flag)",
    "impedance_fault": "1 (flag)",
    "safety_mode": "code (run 0, hold 1, retreat 2, stop 3)",
    "safety_reason": "code (see docs/safety.md)",
    "safety_source": "channel index (-1: none)",
    "brake": "1 (flag)",
    "tau_brake": "N*m",
}
"""The unit of every log key (written into summary.json and log.npz)."""
SCHEMA_VERSION = 2
"""Version of the run folder's layout (summary.json, log.npz, scenario.yaml); 2 adds the
provenance, the units and scenario.yaml."""
META_KEY = "_meta"
"""The entry of log.npz holding its metadata as a JSON string (schema, units, versions)."""
DEPENDENCIES = ("drake", "pin", "numpy", "scipy", "numba", "osqp", "matplotlib", "PyYAML")
"""The distributions whose versions a run records."""


def _git_commit() -> str | None:
    """The commit of the source checkout mm_drake runs from (with "-dirty" for local changes),
    or None outside a git checkout."""
    source = PACKAGE_DIR.parent
    if not (source / ".git").exists():
        return None
    try:
        commit = subprocess.run(
            ["git", "-C", str(source), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
            timeout=10,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(source), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            check=True,
            timeout=10,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return commit + ("-dirty" if dirty else "")


def provenance() -> dict:
    """What produced a run: mm_drake's version, Python's, the dependencies' and the git commit."""
    versions = {}
    for name in DEPENDENCIES:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            versions[name] = None
    return dict(
        mm_drake=__version__,
        python=platform.python_version(),
        dependencies=versions,
        git_commit=_git_commit(),
    )


def log_units(log: dict[str, np.ndarray]) -> dict[str, str]:
    """The unit of every key of ``log``."""
    return {key: LOG_UNITS.get(key, "unknown") for key in log}


def _write_npz(path: Path, log: dict[str, np.ndarray], meta: dict) -> None:
    with open(path, "wb") as stream:
        np.savez_compressed(stream, **log, **{META_KEY: np.array(json.dumps(meta))})


def load_log(run_dir: Path) -> tuple[dict[str, np.ndarray], dict]:
    """The log arrays of a run folder and the log's metadata (empty for an old log).

    Raises:
      ValueError: naming ``run_dir/log.npz`` if it does not exist, is truncated or corrupt,
        or its arrays do not have one row per sample of ``t``.
    """
    path = Path(run_dir) / "log.npz"
    if not path.is_file():
        raise ValueError(f"{path}: does not exist (run the scenario first)")
    try:
        with np.load(path, allow_pickle=False) as data:
            log = {name: data[name] for name in data.files if name != META_KEY}
            meta = json.loads(str(data[META_KEY])) if META_KEY in data.files else {}
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as error:
        raise ValueError(f"{path}: not a readable log (truncated or corrupt: {error})") from None
    if not isinstance(meta, dict):
        raise ValueError(f"{path}: its {META_KEY} entry is not a JSON object")
    if "t" not in log or log["t"].ndim != 1:
        raise ValueError(f"{path}: has no time column t of shape (N,)")
    for name, value in log.items():
        if value.ndim == 0 or len(value) != len(log["t"]):
            raise ValueError(
                f"{path}: {name} has shape {value.shape}, not one row per sample of t "
                f"({len(log['t'])})"
            )
    return log, meta


def scenario_dict(scenario: Scenario) -> dict:
    """The scenario as plain data (round-trips through ``scenario_from_dict``)."""
    return yaml.safe_load(dump_scenario(scenario))


def _is_run_folder(directory: Path) -> bool:
    entries = {path.name for path in directory.iterdir()}
    return not entries or bool(entries & {"summary.json", "log.npz"})


def _check_out_dir(out_dir: Path) -> None:
    """Raises ValueError if ``out_dir`` is no usable folder (``check_output_folder``) or
    exists and is neither empty nor a run folder (so a mistyped ``--out`` never removes
    unrelated files)."""
    check_output_folder(out_dir)
    if out_dir.exists() and not _is_run_folder(out_dir):
        raise ValueError(
            f"out {out_dir}: exists and is not a run folder (no summary.json or log.npz); "
            "choose a new or empty folder"
        )


def _replace_folder(out_dir: Path, write) -> None:
    """Calls ``write(folder)`` on a new temporary sibling of ``out_dir``, then puts that folder
    in the place of ``out_dir`` as a whole: nothing of an earlier run survives, and a failed
    run leaves the earlier one as it was.

    Raises:
      ValueError: if ``out_dir`` exists and is neither empty nor a run folder.
    """
    _check_out_dir(out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.", dir=out_dir.parent))
    umask = os.umask(0)
    os.umask(umask)
    staging.chmod(0o777 & ~umask)
    try:
        write(staging)
        if out_dir.exists():
            retired = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.old.", dir=out_dir.parent))
            os.replace(out_dir, retired / out_dir.name)
            try:
                os.replace(staging, out_dir)
            except BaseException:
                os.replace(retired / out_dir.name, out_dir)
                retired.rmdir()
                raise
            shutil.rmtree(retired)
        else:
            os.replace(staging, out_dir)
    finally:
        if staging.exists():
            shutil.rmtree(staging)


def _write_file(path: Path, write) -> None:
    """Writes one file under a temporary name and renames it into place."""
    temporary = path.with_name(f".{path.name}.partial")
    try:
        write(temporary)
        os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)


def run_scenario(
    scenario: Scenario,
    out_dir: Path,
    *,
    html: bool = True,
    progress: bool = True,
    **build_options,
) -> dict:
    """Simulates ``scenario`` and writes the run folder ``out_dir``: scenario.yaml (the resolved
    scenario, loadable with ``load_scenario``), log.npz, summary.json, plots.png and (unless
    ``html`` is false) animation.html, replacing any earlier run there as a whole; returns the
    summary. ``build_options`` go to ``diagram.build_diagram``.

    Raises:
      ValueError: for a bad scenario, or an ``out_dir`` that is not a run folder.
    """
    from mm_drake.plots import plot_run

    check_scenario(scenario)
    check_flags(html=html, progress=progress)
    out_dir = check_output_folder(out_dir, "out_dir")
    _check_out_dir(out_dir)
    log, wall = simulate(scenario, progress=progress, **build_options)
    origin = provenance()
    units = log_units(log)
    run_id = uuid.uuid4().hex
    summary = dict(
        schema_version=SCHEMA_VERSION,
        run_id=run_id,
        provenance=origin,
        scenario=scenario_dict(scenario),
        build_options={
            key: value for key, value in build_options.items() if isinstance(value, bool)
        },
        sim_time_s=scenario.duration_s,
        wall_time_s=wall,
        realtime_factor=scenario.duration_s / wall,
        phases=list(PHASE_NAMES),
        log_units=units,
        figures=task_figures(scenario, log),
        safety=safety_summary(log),
        limits=run_limits(scenario, log),
    )
    meta = dict(schema_version=SCHEMA_VERSION, run_id=run_id, provenance=origin, units=units)

    def write(folder: Path) -> None:
        (folder / "scenario.yaml").write_text(f"{RUN_ID_LINE}{run_id}\n" + dump_scenario(scenario))
        _write_npz(folder / "log.npz", log, meta)
        plot_run(scenario, log, folder / "plots.png")
        if html:
            (folder / "animation.html").write_text(_animation(scenario, log))
        (folder / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")

    _replace_folder(out_dir, write)
    return summary


def _animation(scenario: Scenario, log: dict[str, np.ndarray]) -> str:
    from mm_drake.animation import animation_html

    return animation_html(
        scenario, log["t"], log["positions"], log["contact_force_W"], log["p_WTool"]
    )


def write_animation(scenario: Scenario, log: dict[str, np.ndarray], path: Path) -> None:
    """Writes the MeshCat animation of a log to ``path`` (atomically)."""
    _write_file(Path(path), lambda p: p.write_text(_animation(scenario, log)))


RUN_ID_LINE = "# run_id: "
"""The first line of a run folder's scenario.yaml starts with this, then the run id."""


def load_summary(run_dir: Path) -> dict:
    """A run folder's summary.json.

    Raises:
      ValueError: naming the file if it is missing, not JSON, or has no ``scenario`` mapping.
    """
    path = Path(run_dir) / "summary.json"
    if not path.is_file():
        raise ValueError(f"{path}: does not exist (not a run folder; run the scenario first)")
    try:
        summary = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ValueError(f"{path}: not readable JSON ({error})") from None
    if not isinstance(summary, dict) or not isinstance(summary.get("scenario"), dict):
        raise ValueError(f"{path}: has no 'scenario' mapping (not written by mm-drake run)")
    return summary


def _scenario_run_id(path: Path) -> str | None:
    with open(path, encoding="utf-8", errors="replace") as stream:
        first = stream.readline()
    return first[len(RUN_ID_LINE) :].strip() if first.startswith(RUN_ID_LINE) else None


def load_run(run_dir: Path) -> tuple[Scenario, dict, dict[str, np.ndarray], dict]:
    """(scenario, summary, log, log metadata) of a run folder whose files belong to one run:
    summary.json, log.npz and scenario.yaml carry the same run id.

    Raises:
      ValueError: naming the folder's file that is missing, corrupt, or of another run.
    """
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise ValueError(f"{run_dir}: is not a folder (a run folder written by mm-drake run)")
    summary = load_summary(run_dir)
    log, meta = load_log(run_dir)
    run_id = summary.get("run_id")
    if meta.get("run_id") != run_id:
        raise ValueError(
            f"{run_dir / 'log.npz'}: belongs to run {meta.get('run_id')}, not to summary.json's "
            f"run {run_id} (the folder mixes two runs)"
        )
    yaml_path = run_dir / "scenario.yaml"
    if yaml_path.is_file():
        if _scenario_run_id(yaml_path) != run_id:
            raise ValueError(
                f"{yaml_path}: belongs to run {_scenario_run_id(yaml_path)}, not to "
                f"summary.json's run {run_id} (the folder mixes two runs)"
            )
        scenario = load_scenario(str(yaml_path))
    else:
        try:
            scenario = scenario_from_dict(summary["scenario"])
        except ValueError as error:
            raise ValueError(f"{run_dir / 'summary.json'}: scenario: {error}") from None
    return scenario, summary, log, meta


def load_run_scenario(run_dir: Path) -> Scenario:
    """The scenario of a run folder (its scenario.yaml, or the summary of an older run),
    checked to belong to the folder's run (``load_run``).

    Raises:
      ValueError: naming the file that is missing, corrupt or of another run.
    """
    return load_run(run_dir)[0]


def replay(out_dir: Path) -> Path:
    """Redraws ``out_dir/animation.html`` from ``out_dir/log.npz`` and ``summary.json``
    without simulating again; returns the HTML's path.

    Raises:
      ValueError: naming the file of the folder that is missing, corrupt, of another run, or
        whose log the plant cannot draw (wrong width, NaN positions).
    """
    out_dir = Path(out_dir)
    scenario, _, log, _ = load_run(out_dir)
    missing = [key for key in ("positions", "contact_force_W", "p_WTool") if key not in log]
    if missing:
        raise ValueError(f"{out_dir / 'log.npz'}: has no {', '.join(missing)}")
    path = out_dir / "animation.html"
    try:
        html = _animation(scenario, log)
    except ValueError as error:
        raise ValueError(f"{out_dir / 'log.npz'}: {error}") from None
    _write_file(path, lambda p: p.write_text(html))
    return path
