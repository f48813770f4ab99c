"""``mm-drake compare DIR1 DIR2 [...] --out DIR``: several runs overlaid, and their figures.

Writes ``DIR/compare.png`` (the normal force against the desired force, the normal-force error
and the micro offset |x_i| of every run against time) and ``DIR/compare.json``: for every
figure of merit of the runs' summary.json, each run's value and its difference from the first
run's (numbers and lists of numbers; other values are listed as they are).
"""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from mm_drake.plots import surface_normal  # noqa: E402
from mm_drake.run import load_run  # noqa: E402


def _difference(value, reference):
    """value - reference for numbers and equal-length lists of numbers, else None."""
    if isinstance(value, bool) or isinstance(reference, bool):
        return None
    if isinstance(value, int | float) and isinstance(reference, int | float):
        return float(value) - float(reference)
    if (
        isinstance(value, list)
        and isinstance(reference, list)
        and len(value) == len(reference)
        and all(isinstance(x, int | float) for x in value + reference)
    ):
        return [float(a) - float(b) for a, b in zip(value, reference, strict=True)]
    return None


def figure_table(summaries: list[dict]) -> dict[str, dict]:
    """figure name -> {"values": [one per run], "difference_from_first": [one per run]}; a
    figure missing from a run is None there."""
    names: list[str] = []
    for summary in summaries:
        names += [name for name in summary.get("figures", {}) if name not in names]
    table = {}
    for name in names:
        values = [summary.get("figures", {}).get(name) for summary in summaries]
        table[name] = dict(
            values=values, difference_from_first=[_difference(v, values[0]) for v in values]
        )
    return table


def _format(value) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, list):
        return "[" + ", ".join(_format(x) for x in value) + "]"
    return str(value)


def format_table(labels: list[str], table: dict[str, dict]) -> str:
    """The figure table as aligned text: one row per figure, one column per run (the second
    and later runs as their difference from the first where one is defined)."""
    header = ["figure", labels[0]] + [f"{label} - {labels[0]}" for label in labels[1:]]
    rows = [header]
    for name, entry in table.items():
        cells = [name, _format(entry["values"][0])]
        for value, delta in zip(
            entry["values"][1:], entry["difference_from_first"][1:], strict=True
        ):
            cells.append(_format(delta) if delta is not None else _format(value))
        rows.append(cells)
    widths = [max(len(row[k]) for row in rows) for k in range(len(header))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)) for row in rows]
    return "\n".join(line.rstrip() for line in lines)


def _labels(run_dirs: list[Path]) -> list[str]:
    names = [path.name for path in run_dirs]
    if len(set(names)) == len(names):
        return names
    return [str(path) for path in run_dirs]


def compare_runs(run_dirs: list[Path], out_dir: Path) -> dict:
    """Overlays the runs in ``out_dir/compare.png`` and writes ``out_dir/compare.json``;
    returns the JSON data.

    Raises:
      ValueError: for fewer than two runs or a folder that is not one run's
        (``run.load_run``: a missing, corrupt or mixed file named).
    """
    run_dirs = [Path(path) for path in run_dirs]
    if len(run_dirs) < 2:
        raise ValueError(f"runs: got {len(run_dirs)}, need at least 2 run folders to compare")
    runs = [load_run(path) for path in run_dirs]
    summaries = [summary for _, summary, _, _ in runs]
    labels = _labels(run_dirs)
    fig, axes = plt.subplots(3, 1, figsize=(11, 9), sharex=True, layout="constrained")
    errors = []
    for label, (scenario, _, log, _) in zip(labels, runs, strict=True):
        normal = surface_normal(log)
        f_normal = np.einsum("ij,ij->i", log["contact_force_W"], normal)
        f_desired = np.einsum("ij,ij->i", log["desired_force_W"], normal)
        (line,) = axes[0].plot(log["t"], f_normal, lw=1.0, label=label)
        axes[0].plot(log["t"], f_desired, "--", lw=0.8, color=line.get_color())
        error = np.where(f_desired > 0.0, f_normal - f_desired, np.nan)
        axes[1].plot(log["t"], error, lw=0.8, color=line.get_color(), label=label)
        errors.append(np.abs(error[np.isfinite(error)]))
        offset = np.linalg.norm(log["x_i"], axis=1) * 1e3
        axes[2].plot(log["t"], offset, lw=1.0, color=line.get_color(), label=label)
        limit = scenario.robot.micro.workspace_half_width * 1e3
    axes[0].set_ylabel("normal force, N\n(dashed: desired)")
    axes[1].set_ylabel("normal-force error, N")
    axes[1].axhline(0.0, color="k", lw=0.6)
    spread = np.concatenate(errors)
    if spread.size:
        bound = max(0.1, 1.5 * float(np.percentile(spread, 98)))
        axes[1].set_ylim(-bound, bound)
    axes[2].set_ylabel("|x_i|, mm")
    axes[2].axhline(limit, color="r", ls="--", lw=0.8, label=f"workspace limit {limit:g} mm")
    axes[2].set_xlabel("t, s")
    axes[0].set_title("compare: " + ", ".join(labels), fontsize=10)
    for ax in axes:
        ax.grid(True, lw=0.3)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, borderaxespad=0)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_dir / "compare.png", dpi=80)
    plt.close(fig)
    data = dict(
        runs=[str(path) for path in run_dirs],
        labels=labels,
        figures=figure_table(summaries),
        table=format_table(labels, figure_table(summaries)),
    )
    (out_dir / "compare.json").write_text(json.dumps(data, indent=2) + "\n")
    return data
