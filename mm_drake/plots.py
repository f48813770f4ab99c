"""The run's picture (``plots.png``): forces, micro offset and torques against time."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from mm_drake.plan import PHASE_NAMES  # noqa: E402
from mm_drake.scenario import Scenario  # noqa: E402

_PHASE_COLOURS = ("#ffffff", "#e8f0fe", "#fdf2e0", "#e6f4ea", "#fce8e6", "#f1f3f4", "#f3e8fd")


def _shade_phases(ax, t: np.ndarray, phase: np.ndarray) -> None:
    changes = np.flatnonzero(np.diff(phase)) + 1
    starts = np.concatenate([[0], changes])
    ends = np.concatenate([changes, [len(t) - 1]])
    for start, end in zip(starts, ends, strict=True):
        index = int(phase[start])
        ax.axvspan(t[start], t[end], color=_PHASE_COLOURS[index], zorder=0, lw=0)


def plot_run(scenario: Scenario, log: dict[str, np.ndarray], path: Path) -> None:
    """Four panels: normal contact force and its desired value, contact force components,
    micro offset x_i with half the workspace marked, and the applied torques."""
    t, phase = log["t"], log["phase"]
    normal = -log["o_d"]
    f_normal = np.einsum("ij,ij->i", log["contact_force_W"], normal)
    f_desired = np.einsum("ij,ij->i", log["desired_force_W"], normal)
    fig, axes = plt.subplots(5, 1, figsize=(10, 13), sharex=True)
    ax = axes[0]
    _shade_phases(ax, t, phase)
    ax.plot(t, f_normal, label="contact force along the surface normal")
    ax.plot(t, f_desired, "--", label="desired (nominal) force")
    ax.set_ylabel("N")
    ax.set_title(f"{scenario.name}: {scenario.description}", fontsize=10)
    ax.legend(loc="upper left", fontsize=8)
    ax = axes[1]
    _shade_phases(ax, t, phase)
    for k, axis in enumerate("xyz"):
        ax.plot(t, log["contact_force_W"][:, k], label=f"contact F_{axis} (W)")
    if np.any(log["f_disturbance_W"]):
        for k, axis in enumerate("xyz"):
            ax.plot(t, log["f_disturbance_W"][:, k], ":", label=f"disturbance F_{axis}")
    ax.set_ylabel("N")
    ax.legend(loc="upper left", fontsize=8, ncol=2)
    ax = axes[2]
    _shade_phases(ax, t, phase)
    half = 0.5 * scenario.robot.micro.workspace_half_width * 1e3
    for k, axis in enumerate("xyz"):
        ax.plot(t, log["x_i"][:, k] * 1e3, label=f"x_i {axis} (M)")
    ax.axhline(half, color="k", lw=0.8, ls="--", label="half the workspace")
    ax.axhline(-half, color="k", lw=0.8, ls="--")
    ax.set_ylabel("micro offset, mm")
    ax.legend(loc="upper left", fontsize=8, ncol=2)
    ax = axes[3]
    _shade_phases(ax, t, phase)
    for k in range(3):
        ax.plot(t, log["tau_micro"][:, k], label=f"micro tau_{k + 1}")
    ax.set_ylabel("N*m")
    ax.legend(loc="upper left", fontsize=8, ncol=3)
    ax = axes[4]
    _shade_phases(ax, t, phase)
    for k in range(5):
        ax.plot(t, log["tau_macro"][:, k], label=f"macro tau_{k + 1}")
    ax.set_ylabel("N*m (joint side)")
    ax.set_xlabel("t, s")
    ax.legend(loc="upper left", fontsize=8, ncol=5)
    phases = sorted({int(p) for p in phase})
    handles = [plt.Rectangle((0, 0), 1, 1, color=_PHASE_COLOURS[p]) for p in phases]
    fig.legend(
        handles,
        [PHASE_NAMES[p] for p in phases],
        loc="lower center",
        ncol=len(phases),
        title="phase",
        fontsize=8,
    )
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    fig.savefig(path, dpi=90, format="png")
    plt.close(fig)
