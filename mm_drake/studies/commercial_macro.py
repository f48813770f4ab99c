"""What a commercial robot must deliver to serve as the macro (the paper's open question, §3.0):
the approach-slide-leave task of Figure 8 with the macro IK and joint servos replaced by a
commercial controller's streaming joint-position interface
(``mm_drake.systems.commercial_macro.CommercialMacroInterface``: a command period, a latency and
a first-order position loop on the same arm).

Two sets of closed-loop runs:

* **cases**: the paper's own macro (the 200 Hz IK and the 8 Hz PID servos of Figure 9) and the
  interface cases on the nominal task (10 N, 50 mm/s): the named products' settings and
  one-factor sweeps of the command period (1 to 12 ms), the latency (0 to 50 ms) and the
  position-loop bandwidth (5 to 50 Hz) about a 4 ms / 0 ms / 20 Hz interface.
* **boundary**: the named interfaces and the extreme ones on a grid of tasks, slide speed x
  F_d; a task is *served* when the run tracks the force (slide RMS error at most
  ``SERVED_RMS_FRACTION`` F_d), touches softly (first-touch peak at most ``SERVED_PEAK_RATIO``
  F_d), keeps the micro inside its half workspace (the macro trajectory generator's aim) and
  raises no fault.

The products' latencies are assumptions (typical published round-trip figures, not measured
here): the model answers for the settings, not for the vendors. Each case is plain data (a dict);
``run_case`` is pure and module-level, so a process pool (at most ``MAX_WORKERS``) or a sweep
engine can run it.
"""

from __future__ import annotations

import concurrent.futures
import json
from pathlib import Path

import numpy as np

BASE_SCENARIO = "approach_slide_leave"
SERVED_RMS_FRACTION = 0.1
"""A served task's slide RMS normal-force error is at most this fraction of F_d (ten times the
nominal run's 1.2 %)."""
SERVED_PEAK_RATIO = 1.5
"""A served task's first-touch peak is at most this multiple of F_d (the planner's design aim)."""
MAX_WORKERS = 2
QUICK_DURATION = 2.0
"""Simulated time of a quick case, s: the approach, the press and 0.4 s of slide."""

PRODUCTS = {
    "franka_fci": dict(command_period=1e-3, latency=1e-3, bandwidth_hz=20.0),
    "ur_rtde_500hz": dict(command_period=2e-3, latency=4e-3, bandwidth_hz=20.0),
    "kuka_rsi_4ms": dict(command_period=4e-3, latency=8e-3, bandwidth_hz=20.0),
    "abb_egm": dict(command_period=4e-3, latency=12e-3, bandwidth_hz=20.0),
    "kuka_rsi_12ms": dict(command_period=12e-3, latency=24e-3, bandwidth_hz=20.0),
}
"""Named interfaces: the command period of each product's real-time interface and an assumed
latency (about two command periods for the industrial arms, more for EGM's UDP path) and
position-loop bandwidth (20 Hz)."""
REFERENCE = dict(command_period=4e-3, latency=0.0, bandwidth_hz=20.0)
"""The centre of the one-factor sweeps."""
PERIODS = (1e-3, 2e-3, 8e-3, 12e-3)
LATENCIES = (10e-3, 20e-3, 50e-3)
BANDWIDTHS = (5.0, 10.0, 50.0)
TASK_SPEEDS = (0.05, 0.2)
TASK_FORCES = (5.0, 20.0)
BOUNDARY_INTERFACES = ("paper_macro", *PRODUCTS, "latency_50ms", "bandwidth_5hz")


def interface_cases() -> dict[str, dict | None]:
    """Label -> interface settings (None: the paper's own macro) of every case."""
    cases: dict[str, dict | None] = {"paper_macro": None, **PRODUCTS, "reference": REFERENCE}
    for period in PERIODS:
        cases[f"period_{period * 1e3:g}ms"] = dict(REFERENCE, command_period=period)
    for latency in LATENCIES:
        cases[f"latency_{latency * 1e3:g}ms"] = dict(REFERENCE, latency=latency)
    for bandwidth in BANDWIDTHS:
        cases[f"bandwidth_{bandwidth:g}hz"] = dict(REFERENCE, bandwidth_hz=bandwidth)
    return cases


def make_case(label: str, interface: dict | None, speed: float, force: float, duration=None):
    """One run as plain data."""
    return dict(
        label=label, interface=interface, speed_m_s=speed, desired_force_N=force, duration=duration
    )


def run_case(case: dict) -> dict:
    """Simulates one case (it builds its own diagram) and returns its record: the case, the
    figures (force RMS error, touch peak, micro excursion), ``served`` and the reasons not."""
    from mm_drake.params.commercial_macro import CommercialMacroParams
    from mm_drake.run import simulate, task_figures
    from mm_drake.scenario import load_scenario

    overrides = [
        f"task.speed_m_s={case['speed_m_s']!r}",
        f"task.desired_force_N={case['desired_force_N']!r}",
    ]
    if case["duration"] is not None:
        overrides.append(f"duration_s={case['duration']!r}")
    scenario = load_scenario(BASE_SCENARIO, overrides)
    interface = None if case["interface"] is None else CommercialMacroParams(**case["interface"])
    record = dict(case)
    try:
        log, wall = simulate(scenario, progress=False, macro_interface=interface)
    except (RuntimeError, ValueError) as error:
        return dict(record, figures={}, served=False, reasons=[f"failed: {error}"], wall_s=None)
    figures = task_figures(scenario, log)
    desired = scenario.task.desired_force_N
    offset = float(np.max(figures["max_micro_offset_m"]))
    out = dict(
        normal_force_rms_error_N=figures.get("normal_force_rms_error_N"),
        first_touch_peak_N=figures.get("first_touch_peak_N"),
        max_micro_offset_m=offset,
        half_workspace_m=figures["half_workspace_m"],
        max_force_N=figures["max_force_N"],
    )
    reasons = []
    if not np.all(np.isfinite(log["positions"])):
        reasons.append("state not finite")
    rms, peak = out["normal_force_rms_error_N"], out["first_touch_peak_N"]
    if rms is None or not rms <= SERVED_RMS_FRACTION * desired:
        reasons.append(f"slide RMS error {rms} N > {SERVED_RMS_FRACTION:g} F_d")
    if peak is None or not peak <= SERVED_PEAK_RATIO * desired:
        reasons.append(f"touch peak {peak} N > {SERVED_PEAK_RATIO:g} F_d")
    if not offset <= out["half_workspace_m"]:
        reasons.append(f"micro excursion {offset * 1e3:.1f} mm beyond the half workspace")
    if "impedance_fault" in log and np.any(log["impedance_fault"][log["t"] > 0.05]):
        reasons.append("impedance fault")
    return dict(record, figures=out, served=not reasons, reasons=reasons, wall_s=wall)


def run_all(cases: list[dict], workers: int = MAX_WORKERS) -> list[dict]:
    """Runs ``cases`` (a process pool of at most MAX_WORKERS); records in the cases' order."""
    workers = max(1, min(int(workers), MAX_WORKERS))
    if workers == 1 or len(cases) == 1:
        return [run_case(case) for case in cases]
    with concurrent.futures.ProcessPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(run_case, cases))


def study_cases(quick: bool) -> tuple[list[dict], list[dict]]:
    """The nominal-task cases and the boundary grid (quick: the fastest and the slowest named
    interface, short runs, which are also the grid)."""
    everything = interface_cases()
    if quick:
        labels = ("franka_fci", "kuka_rsi_12ms")
        return [make_case(k, everything[k], 0.05, 10.0, QUICK_DURATION) for k in labels], []
    nominal = [make_case(k, v, 0.05, 10.0) for k, v in everything.items()]
    grid = [
        make_case(k, everything[k], speed, force)
        for k in BOUNDARY_INTERFACES
        for speed in TASK_SPEEDS
        for force in TASK_FORCES
    ]
    return nominal, grid


def boundary(grid_records: list[dict]) -> dict:
    """Interface label -> {"serves": [task...], "fails": [{task, reasons}...]}, a task named
    "v=<m/s>,F_d=<N>"."""
    out: dict[str, dict] = {}
    for record in grid_records:
        entry = out.setdefault(record["label"], dict(serves=[], fails=[]))
        task = f"v={record['speed_m_s']:g} m/s, F_d={record['desired_force_N']:g} N"
        if record["served"]:
            entry["serves"].append(task)
        else:
            entry["fails"].append(dict(task=task, reasons=record["reasons"]))
    return out


def run_study(out_dir: Path, *, quick: bool = False, workers: int = MAX_WORKERS) -> dict:
    """Runs the study, writes commercial_macro.json and commercial_macro.png in ``out_dir``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    nominal, grid = study_cases(quick)
    records = run_all(nominal + grid, workers)
    cases, grid_records = records[: len(nominal)], records[len(nominal) :] or records
    result = dict(
        quick=quick,
        base_scenario=BASE_SCENARIO,
        criteria=dict(
            rms_fraction_of_F_d=SERVED_RMS_FRACTION,
            touch_peak_ratio=SERVED_PEAK_RATIO,
            micro_excursion="within the half workspace",
        ),
        command="joint positions (the client solves the macro IK; see CommercialMacroInterface)",
        cases=cases,
        grid=grid_records,
        boundary=boundary(grid_records),
    )
    (out_dir / "commercial_macro.json").write_text(json.dumps(result, indent=2) + "\n")
    plot_study(result, out_dir / "commercial_macro.png")
    return result


def plot_study(result: dict, path: Path) -> Path:
    """Left: force RMS error, touch peak and micro excursion of every nominal case; right: the
    boundary map, interfaces x tasks, served in green."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cases = result["cases"]
    labels = [c["label"] for c in cases]
    fig, axes = plt.subplots(1, 4, figsize=(20, 6), gridspec_kw=dict(width_ratios=[1, 1, 1, 1.4]))
    columns = (
        ("normal_force_rms_error_N", "slide RMS force error, N", 1.0),
        ("first_touch_peak_N", "first-touch peak, N", 1.0),
        ("max_micro_offset_m", "micro excursion, mm", 1e3),
    )
    y = np.arange(len(labels))
    for ax, (key, title, scale) in zip(axes[:3], columns, strict=True):
        values = [np.nan if c["figures"].get(key) is None else c["figures"][key] for c in cases]
        colours = ["tab:green" if c["served"] else "tab:red" for c in cases]
        ax.barh(y, np.asarray(values, dtype=float) * scale, color=colours)
        ax.set_yticks(y, labels if ax is axes[0] else [""] * len(labels))
        ax.invert_yaxis()
        ax.set_title(title)
        ax.grid(True, axis="x", alpha=0.3)
    half = cases[0]["figures"].get("half_workspace_m") if cases and cases[0]["figures"] else None
    if half:
        axes[2].axvline(half * 1e3, color="k", ls=":", label="half workspace")
        axes[2].legend(loc="lower right")
    grid = result["grid"]
    rows = list(dict.fromkeys(r["label"] for r in grid))
    tasks = list(dict.fromkeys((r["speed_m_s"], r["desired_force_N"]) for r in grid))
    ax = axes[3]
    for record in grid:
        i = rows.index(record["label"])
        j = tasks.index((record["speed_m_s"], record["desired_force_N"]))
        ax.add_patch(
            plt.Rectangle(
                (j - 0.45, i - 0.45),
                0.9,
                0.9,
                color="tab:green" if record["served"] else "tab:red",
                alpha=0.8,
            )
        )
        rms = record["figures"].get("normal_force_rms_error_N")
        off = record["figures"].get("max_micro_offset_m")
        text = "failed" if rms is None else f"{rms:.2f} N\n{off * 1e3:.1f} mm"
        ax.text(j, i, text, ha="center", va="center", fontsize=7)
    ax.set_xlim(-0.5, len(tasks) - 0.5)
    ax.set_ylim(len(rows) - 0.5, -0.5)
    ax.set_xticks(range(len(tasks)), [f"{v:g} m/s\n{f:g} N" for v, f in tasks])
    ax.set_yticks(range(len(rows)), rows)
    ax.set_title("boundary: served (green) / not (red); RMS error, excursion")
    fig.suptitle("A commercial robot as the macro: joint-position interface on the same arm")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def summary_text(result: dict) -> str:
    """One line per case and per interface of the boundary."""
    lines = []
    for record in result["cases"]:
        f = record["figures"]
        numbers = (
            "failed"
            if not f
            else f"rms {f['normal_force_rms_error_N']:.3f} N  peak {f['first_touch_peak_N']:.2f} N"
            f"  excursion {f['max_micro_offset_m'] * 1e3:.2f} mm"
        )
        lines.append(f"{record['label']:18} {numbers}  {'served' if record['served'] else 'NOT'}")
    for label, entry in result["boundary"].items():
        lines.append(f"boundary {label}: serves {entry['serves']}")
    return "\n".join(lines)
