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
  f_measured (N,5)       the strain-gauge readings the controller saw, N and N*m
  tau_micro (N,3), tau_macro (N,5), tau_spindle (N,)   torques applied after the D/A, N*m
  phase (N,)             the planner's phase index (``plan.PHASE_NAMES``)
  o_d (N,3)              desired tool axis; positions (N,nq) the plant's positions (replay)
  f_disturbance_W (N,3), x_ad, xd_ad, xdd_ad (N,3) the macro trajectory generator's output,
  limit_active (N,2) its [acceleration, velocity] limit flags, impedance_fault (N,4)

Outputs are written under temporary names and renamed into place, so a failed run leaves no
half-written file in the output directory.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np
import yaml
from pydrake.common.yaml import yaml_dump_typed
from pydrake.systems.analysis import Simulator
from tqdm import tqdm

from mm_drake.diagram import MacroMicroDiagram, build_diagram
from mm_drake.plan import APPROACH, PHASE_NAMES, SLIDE
from mm_drake.scenario import Scenario, scenario_from_dict

SETTLE_S = 0.2
"""Time after the slide starts before the force-tracking figures are taken, s (issue 6)."""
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
    logs = {name: sink.FindLog(context) for name, sink in robot.loggers.items()}
    t = logs["state"].sample_times().copy()
    data = {name: log.data().T.copy() for name, log in logs.items()}
    handles = robot.station.robot
    plant = handles.plant
    nq = plant.num_positions()
    positions = data["state"][:, :nq]
    truth = _truth(robot, positions)
    tau = data["tau"]
    return dict(
        t=t,
        contact_force_W=data["contact_force_W"],
        desired_force_W=data["desired_force_W"],
        p_WTool=truth["p_WTool"],
        X0_W=data["X0_W"],
        X_R_W=truth["X_R_W"],
        x_i=positions[:, handles.stage_q],
        x_a_W=truth["x_a_W"],
        link_length_error=truth["link_length_error"],
        theta=positions[:, handles.theta_q],
        q=positions[:, handles.macro_q],
        f_measured=data["f_measured"],
        tau_micro=tau[:, 5:8],
        tau_macro=tau[:, 0:5],
        tau_spindle=tau[:, 8],
        phase=data["phase"][:, 0],
        o_d=data["o_d"],
        positions=positions,
        f_disturbance_W=data["f_disturbance_W"],
        x_ad=data["x_ad"],
        **{
            name: data[name]
            for name in ("xd_ad", "xdd_ad", "limit_active", "impedance_fault")
            if name in data
        },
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
    names = ("p_WTool", "X_R_W", "x_a_W", "link_length_error")
    out = {name: np.zeros((len(positions), 3)) for name in names}
    for row, q in enumerate(positions):
        plant.SetPositions(context, q)
        X_WT = handles.tip_carriage.EvalPoseInWorld(context)
        p_WTip = X_WT.translation()
        out["X_R_W"][row] = p_WTip
        out["p_WTool"][row] = X_WT.multiply(p_TipToolTip)
        out["x_a_W"][row] = micro.housing.EvalPoseInWorld(context).translation()
        for k, arm in enumerate(micro.arm_bodies):
            p_WP = arm.EvalPoseInWorld(context).multiply(micro.p_ArmEnd[k])
            out["link_length_error"][row, k] = np.linalg.norm(p_WTip - p_WP) - lengths[k]
    return out


def task_figures(scenario: Scenario, log: dict[str, np.ndarray]) -> dict:
    """The task's figures of merit (issue 6): force tracking in the slide, first-touch peak,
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


class _Outputs:
    """Files written under temporary names and renamed into place together at ``commit``;
    on failure ``discard`` removes them, so no half-written output is left behind."""

    def __init__(self, directory: Path):
        self._directory = directory
        self._pending: list[tuple[Path, Path]] = []

    def write(self, name: str, write) -> None:
        path = self._directory / name
        temporary = path.with_name(f".{name}.partial")
        self._pending.append((temporary, path))
        write(temporary)

    def commit(self) -> None:
        for temporary, path in self._pending:
            os.replace(temporary, path)
        self._pending.clear()

    def discard(self) -> None:
        for temporary, _ in self._pending:
            temporary.unlink(missing_ok=True)
        self._pending.clear()


def _write_npz(path: Path, log: dict[str, np.ndarray]) -> None:
    with open(path, "wb") as stream:
        np.savez(stream, **log)


def scenario_dict(scenario: Scenario) -> dict:
    """The scenario as plain data (round-trips through ``scenario_from_dict``)."""
    return yaml.safe_load(yaml_dump_typed(scenario))


def run_scenario(
    scenario: Scenario, out_dir: Path, *, html: bool = True, progress: bool = True
) -> dict:
    """Simulates ``scenario`` and writes log.npz, summary.json, plots.png and (unless
    ``html`` is false) animation.html into ``out_dir``; returns the summary."""
    from mm_drake.plots import plot_run

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    log, wall = simulate(scenario, progress=progress)
    summary = dict(
        scenario=scenario_dict(scenario),
        sim_time_s=scenario.duration_s,
        wall_time_s=wall,
        realtime_factor=scenario.duration_s / wall,
        phases=list(PHASE_NAMES),
        figures=task_figures(scenario, log),
    )
    outputs = _Outputs(out_dir)
    try:
        outputs.write("log.npz", lambda p: _write_npz(p, log))
        outputs.write("plots.png", lambda p: plot_run(scenario, log, p))
        if html:
            outputs.write("animation.html", lambda p: p.write_text(_animation(scenario, log)))
        outputs.write("summary.json", lambda p: p.write_text(json.dumps(summary, indent=2) + "\n"))
        outputs.commit()
    finally:
        outputs.discard()
    return summary


def _animation(scenario: Scenario, log: dict[str, np.ndarray]) -> str:
    from mm_drake.animation import animation_html

    return animation_html(
        scenario, log["t"], log["positions"], log["contact_force_W"], log["p_WTool"]
    )


def write_animation(scenario: Scenario, log: dict[str, np.ndarray], path: Path) -> None:
    """Writes the MeshCat animation of a log to ``path`` (atomically)."""
    path = Path(path)
    outputs = _Outputs(path.parent)
    try:
        outputs.write(path.name, lambda p: p.write_text(_animation(scenario, log)))
        outputs.commit()
    finally:
        outputs.discard()


def replay(out_dir: Path) -> Path:
    """Redraws ``out_dir/animation.html`` from ``out_dir/log.npz`` and ``summary.json``
    without simulating again; returns the HTML's path."""
    out_dir = Path(out_dir)
    for name in ("log.npz", "summary.json"):
        if not (out_dir / name).is_file():
            raise ValueError(f"replay: {out_dir / name} does not exist (run the scenario first)")
    summary = json.loads((out_dir / "summary.json").read_text())
    scenario = scenario_from_dict(summary["scenario"])
    with np.load(out_dir / "log.npz") as data:
        log = {name: data[name] for name in data.files}
    path = out_dir / "animation.html"
    write_animation(scenario, log, path)
    return path
