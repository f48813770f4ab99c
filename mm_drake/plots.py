"""The run's picture (``plots.png``), read from the log keys ``mm_drake.run`` writes.

Seven panels against time, every planner phase shaded and named in the legend:

1. the force along the surface normal n = -o_d: true (plant contact), measured (the strain
   gauges, turned into W), desired, and the micro's force capacity;
2. the normal-force error F_n - F_d (true and measured) while a force is commanded, with the
   slide window the figures of merit are taken over and their RMS and maximum written on it;
3. along the normal, the heights above the surface of the pad and of X_0 carried to the pad
   (X_0 + l o_d, l the tool reach): in contact X_0 sits F_d / K_s inside the surface;
4. the tangential contact force in surface coordinates (u, v; see ``mm_drake.surfaces``);
5. the micro offset x_i with the micro's workspace limit;
6. and 7. the micro and macro torques after the D/A.

The title is built from the run's own parameters (after any ``--set``).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from mm_drake.params import WorkpieceParams  # noqa: E402
from mm_drake.plan import PHASE_NAMES, SLIDE  # noqa: E402
from mm_drake.run import SETTLE_S  # noqa: E402
from mm_drake.scenario import Scenario  # noqa: E402

PHASE_COLOURS = ("#ececec", "#c6dbef", "#fdd0a2", "#c7e9c0", "#fcbba1", "#efedf5", "#dadaeb")
"""Background colour of each planner phase (``plan.PHASE_NAMES`` order)."""
_Y_W = np.array([0.0, 1.0, 0.0])


def surface_normal(log: dict[str, np.ndarray]) -> np.ndarray:
    """The planner's surface normal n = -o_d at every sample, (N, 3)."""
    return -log["o_d"]


def surface_axes(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The surface-coordinate directions (e_u, e_v) at every sample (N, 3) each: v runs along
    y_W on every work piece, so e_u = y_W x n and e_v = n x e_u."""
    e_u = np.cross(_Y_W, normal)
    e_u /= np.linalg.norm(e_u, axis=1, keepdims=True)
    return e_u, np.cross(normal, e_u)


def height_above_surface(workpiece: WorkpieceParams, p_W: np.ndarray) -> np.ndarray:
    """Signed distance of the points p_W (N, 3) above the work piece's top surface, m."""
    p0 = np.asarray(workpiece.position, dtype=float)
    if workpiece.kind == "curved_surface":
        axis = p0 - np.array([0.0, 0.0, workpiece.curvature_radius])
        radial = (p_W - axis)[:, [0, 2]]
        return np.linalg.norm(radial, axis=1) - workpiece.curvature_radius
    if workpiece.kind == "inclined_plate":
        angle = np.radians(workpiece.incline_deg)
        normal = np.array([np.sin(angle), 0.0, np.cos(angle)])
    else:
        normal = np.array([0.0, 0.0, 1.0])
    return (p_W - p0) @ normal


def force_window(log: dict[str, np.ndarray]) -> np.ndarray:
    """The samples the force-tracking figures are taken over: the slide, from SETTLE_S after
    its start (boolean, (N,))."""
    t, phase = log["t"], log["phase"]
    sliding = np.flatnonzero(phase == SLIDE)
    if not sliding.size:
        return np.zeros(len(t), dtype=bool)
    return (phase == SLIDE) & (t >= t[sliding[0]] + SETTLE_S)


def run_title(scenario: Scenario) -> str:
    """A title from the run's own parameters: task, force, impedance, work piece, duration."""
    impedance = scenario.impedance

    def triple(values) -> str:
        return "[" + ", ".join(f"{v:g}" for v in values) + "]"

    task = scenario.task
    force = "" if task.kind in ("hold", "transfer") else f", F_d = {task.desired_force_N:g} N"
    if task.kind == "deburr":
        force += f", edge {task.edge_force_N:g} N"
    disturbance = scenario.disturbance
    if disturbance.duration_s > 0.0 and any(disturbance.force_W):
        force += (
            f", push {triple(disturbance.force_W)} N from {disturbance.start_s:g} s "
            f"for {disturbance.duration_s:g} s"
        )
    kind = "" if task.kind == scenario.name else f": {task.kind}"
    return (
        f"{scenario.name}{kind} on {scenario.robot.workpiece.kind}{force}, "
        f"{scenario.duration_s:g} s\n"
        f"M_s = {triple(impedance.mass)} kg, C_s = {triple(impedance.damping)} N*s/m, "
        f"K_s = {triple(impedance.stiffness)} N/m"
    )


def _shade_phases(ax, t: np.ndarray, phase: np.ndarray) -> None:
    changes = np.flatnonzero(np.diff(phase)) + 1
    starts = np.concatenate([[0], changes])
    ends = np.concatenate([changes, [len(t) - 1]])
    for start, end in zip(starts, ends, strict=True):
        ax.axvspan(t[start], t[end], color=PHASE_COLOURS[int(phase[start])], zorder=0, lw=0)


def _legend(ax, **kwargs) -> None:
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, borderaxespad=0, **kwargs)


def plot_run(scenario: Scenario, log: dict[str, np.ndarray], path: Path) -> None:
    """Writes the seven panels of the module docstring to ``path`` (PNG)."""
    t, phase = log["t"], log["phase"]
    micro = scenario.robot.micro
    normal = surface_normal(log)
    force = log["contact_force_W"]
    f_normal = np.einsum("ij,ij->i", force, normal)
    f_desired = np.einsum("ij,ij->i", log["desired_force_W"], normal)
    if "f_measured_W" in log:
        f_measured = np.einsum("ij,ij->i", log["f_measured_W"], normal)
    fig, axes = plt.subplots(7, 1, figsize=(12, 17), sharex=True, layout="constrained")
    for ax in axes:
        _shade_phases(ax, t, phase)
        ax.grid(True, lw=0.3)

    ax = axes[0]
    ax.plot(t, f_normal, lw=1.2, label="true (plant contact)")
    if "f_measured_W" in log:
        ax.plot(t, f_measured, lw=0.8, alpha=0.8, label="measured (strain gauges)")
    ax.plot(t, f_desired, "k--", lw=1.0, label="desired F_d")
    ax.axhline(micro.force_capacity, color="r", lw=0.8, ls=":")
    ax.annotate(
        f"capacity {micro.force_capacity:.1f} N",
        (t[0], micro.force_capacity),
        xytext=(2, -10),
        textcoords="offset points",
        color="r",
        fontsize=8,
    )
    top = max(1.1 * micro.force_capacity, float(np.nanmax(f_normal, initial=0.0)) * 1.05)
    ax.set_ylim(min(-1.0, float(np.nanmin(f_normal, initial=0.0)) * 1.05), top)
    ax.set_ylabel("normal force, N")
    ax.set_title(run_title(scenario), fontsize=10)
    _legend(ax)

    ax = axes[1]
    commanded = f_desired > 0.0
    error = np.where(commanded, f_normal - f_desired, np.nan)
    window = force_window(log)
    ax.plot(t, error, lw=0.9, label="true F_n - F_d (force commanded)")
    if "f_measured_W" in log:
        measured_error = np.where(commanded, f_measured - f_desired, np.nan)
        ax.plot(t, measured_error, lw=0.6, alpha=0.7, label="measured F_n - F_d")
    ax.axhline(0.0, color="k", lw=0.6)
    if window.any():
        ax.axvspan(t[window][0], t[window][-1], fc="none", ec="0.45", hatch="//", lw=0.0)
        in_window = error[window]
        rms = float(np.sqrt(np.mean(in_window**2)))
        peak = float(np.abs(in_window).max())
        text = f"true force, slide window (hatched): RMS {rms:.3f} N, max |error| {peak:.3f} N"
        bound = max(3.0 * peak, 0.1)
        finite = error[np.isfinite(error)]
        ax.set_ylim(-bound, bound)
        if finite.size and np.abs(finite).max() > bound:
            text += f" (axis clipped at +-{bound:.2f} N)"
    else:
        text = "no slide in this run: no force-tracking figures"
    ax.set_title(text, loc="left", fontsize=9)
    ax.set_ylabel("normal-force error, N")
    _legend(ax)

    ax = axes[2]
    workpiece = scenario.robot.workpiece
    reach = scenario.robot.tool.tool_length + scenario.robot.tool.pad_radius
    pad = height_above_surface(workpiece, log["p_WTool"]) * 1e3
    x0_at_pad = height_above_surface(workpiece, log["X0_W"] + reach * log["o_d"]) * 1e3
    ax.plot(t, pad, label="pad")
    ax.plot(t, x0_at_pad, "--", label="X_0 + l o_d (equilibrium, at the pad)")
    ax.axhline(0.0, color="k", lw=0.8, label="surface")
    ax.set_ylabel("height along n, mm")
    _legend(ax)

    ax = axes[3]
    e_u, e_v = surface_axes(normal)
    ax.plot(t, np.einsum("ij,ij->i", force, e_u), label="F_u (along u)")
    ax.plot(t, np.einsum("ij,ij->i", force, e_v), label="F_v (along v)")
    if np.any(log["f_disturbance_W"]):
        for k, axis in enumerate("xyz"):
            ax.plot(t, log["f_disturbance_W"][:, k], ":", label=f"disturbance F_{axis} (W)")
    ax.set_ylabel("tangential force, N")
    _legend(ax)

    ax = axes[4]
    limit = micro.workspace_half_width * 1e3
    for k, axis in enumerate("xyz"):
        ax.plot(t, log["x_i"][:, k] * 1e3, label=f"x_i {axis} (M)")
    ax.axhline(limit, color="r", lw=0.8, ls="--", label=f"workspace limit +-{limit:g} mm")
    ax.axhline(-limit, color="r", lw=0.8, ls="--")
    ax.set_ylim(-1.15 * limit, 1.15 * limit)
    ax.set_ylabel("micro offset, mm")
    _legend(ax)

    ax = axes[5]
    for k in range(3):
        ax.plot(t, log["tau_micro"][:, k], label=f"micro tau_{k + 1}")
    ax.set_ylabel("micro torque, N*m")
    _legend(ax)

    ax = axes[6]
    for k in range(5):
        ax.plot(t, log["tau_macro"][:, k], label=f"macro tau_{k + 1}")
    ax.set_ylabel("macro torque, N*m\n(joint side)")
    ax.set_xlabel("t, s")
    ax.set_xlim(t[0], t[-1])
    _legend(ax)

    present = sorted({int(p) for p in phase})
    handles = [plt.Rectangle((0, 0), 1, 1, color=PHASE_COLOURS[p]) for p in present]
    fig.legend(
        handles,
        [PHASE_NAMES[p] for p in present],
        loc="outside lower center",
        ncol=len(present),
        title="planner phase (background)",
        fontsize=8,
    )
    fig.savefig(path, dpi=80, format="png")
    plt.close(fig)
