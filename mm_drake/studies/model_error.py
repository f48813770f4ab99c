"""How much model error the controllers tolerate: a seeded Monte-Carlo over the controllers' model.

The plant keeps the scenario's robot; the controllers get a perturbed copy
(``build_diagram(..., controller_robot=...)``). Each sample draws, independently and uniformly
in [1 - spread, 1 + spread] (default +-20 %), one factor per element of these groups:

* ``tip_mass``: the stage masses (3) and the spindle mass, hence the tip mass M_T per axis and
  the stage masses of the impedance law's dynamics (§1.2);
* ``flex_bearing_stiffness``: K_F of the three flex bearings (§1.2), compensated by the law;
* ``micro_arm_length`` and ``micro_link_length``: A_k and L_k of the micro kinematics (§1.1),
  hence the tip position, the Jacobian and the tip offset the macro centres;
* ``macro_link_length``: the macro's upper arm and forearm, hence the macro kinematics of the
  state estimator, the inverse kinematics and the start pose;
* ``contact_stiffness``: the planner's contact stiffness k_e (the pad's and the work piece's
  together, one factor), hence how far inside the surface it puts X_0 (Figure 8).

Not sampled: the macro link masses, which no controller uses (the joint servos are PID loops
with an integral for gravity, no model of the arm's dynamics), so an error in them changes
nothing (``tests/studies/test_model_error.py`` checks it).

Per sample: the approach-slide-leave run's slide normal-force RMS error, its first-touch peak,
the largest force and the stability verdict of the partition study (``assess``). The summary
gives the statistics, the worst sample and a least-squares sensitivity of the RMS error to each
group's mean factor; then each group alone at -spread and +spread shows which error the loop
tolerates (a 20 % error in the macro's link lengths misplaces the tool by centimetres). The
per-sample function :func:`run_sample` is module-level and pure (a case dict in, a record dict
out) so that it can run on any case runner.
"""

from __future__ import annotations

import concurrent.futures
import copy
import dataclasses
import json
import math
from pathlib import Path

import numpy as np

from mm_drake.params import RobotParams

BASE_SCENARIO = "approach_slide_leave"
DEFAULT_SPREAD = 0.2
DEFAULT_SAMPLES = 16
DEFAULT_SEED = 13
QUICK_SAMPLES = 2
MAX_WORKERS = 2
GROUPS = (
    "tip_mass",
    "flex_bearing_stiffness",
    "micro_arm_length",
    "micro_link_length",
    "macro_link_length",
    "contact_stiffness",
)
"""The perturbed groups of the controllers' model (module docstring)."""
GROUP_SIZES = dict(
    tip_mass=4,
    flex_bearing_stiffness=3,
    micro_arm_length=3,
    micro_link_length=3,
    macro_link_length=2,
    contact_stiffness=1,
)


def draw_factors(rng: np.random.Generator, spread: float) -> dict[str, list[float]]:
    """One sample: a factor per element of each group, uniform in [1 - spread, 1 + spread]."""
    return {
        group: rng.uniform(1.0 - spread, 1.0 + spread, GROUP_SIZES[group]).tolist()
        for group in GROUPS
    }


def perturbed_robot(robot: RobotParams, factors: dict[str, list[float]]) -> RobotParams:
    """A copy of ``robot`` with each group of ``factors`` (group -> factors, module docstring)
    multiplied in; groups left out stay as they are.

    The controllers do not use ``micro.workspace_half_width``; it is lowered, where needed, to
    L sin(max_link_angle) of the perturbed links so that the model passes its own validation.

    Raises:
      ValueError: for an unknown group or a wrong number of factors.
    """
    model = copy.deepcopy(robot)
    micro, macro, tool, workpiece = model.micro, model.macro, model.tool, model.workpiece
    for group, values in factors.items():
        if group not in GROUP_SIZES:
            raise ValueError(f"model error group {group!r}: must be one of {GROUPS}")
        if len(values) != GROUP_SIZES[group]:
            raise ValueError(f"model error {group}: needs {GROUP_SIZES[group]} factors")
    f = {group: np.asarray(values, dtype=float) for group, values in factors.items()}
    if "tip_mass" in f:
        micro.stage_mass = (np.asarray(micro.stage_mass) * f["tip_mass"][:3]).tolist()
        tool.spindle_mass = float(tool.spindle_mass * f["tip_mass"][3])
    if "flex_bearing_stiffness" in f:
        scaled = np.asarray(micro.flex_bearing_stiffness) * f["flex_bearing_stiffness"]
        micro.flex_bearing_stiffness = scaled.tolist()
    if "micro_arm_length" in f:
        micro.arm_length = (np.asarray(micro.arm_length) * f["micro_arm_length"]).tolist()
    if "micro_link_length" in f:
        micro.link_length = (np.asarray(micro.link_length) * f["micro_link_length"]).tolist()
        reach = min(micro.link_length) * math.sin(math.radians(micro.max_link_angle_deg))
        micro.workspace_half_width = min(micro.workspace_half_width, math.floor(reach * 1e4) / 1e4)
    if "macro_link_length" in f:
        macro.upper_arm_length = float(macro.upper_arm_length * f["macro_link_length"][0])
        macro.forearm_length = float(macro.forearm_length * f["macro_link_length"][1])
    if "contact_stiffness" in f:
        tool.pad_stiffness = float(tool.pad_stiffness * f["contact_stiffness"][0])
        workpiece.contact_stiffness = float(workpiece.contact_stiffness * f["contact_stiffness"][0])
    return model


def make_cases(
    samples: int,
    *,
    spread: float = DEFAULT_SPREAD,
    seed: int = DEFAULT_SEED,
    quick: bool = False,
    one_at_a_time: bool = False,
) -> list[dict]:
    """Plain case dicts for :func:`run_sample`: the nominal case (no model error, ``kind``
    "nominal", sample -1), ``samples`` seeded random ones ("random", sample 0, 1, ...) and, with
    ``one_at_a_time``, each group alone at 1 - spread and 1 + spread ("one_at_a_time")."""
    from mm_drake.scenario import QUICK_TASK_OVERRIDES

    rng = np.random.default_rng(seed)
    overrides = list(QUICK_TASK_OVERRIDES) if quick else []
    base = dict(overrides=overrides, base=BASE_SCENARIO)

    def unit() -> dict[str, list[float]]:
        return {group: [1.0] * GROUP_SIZES[group] for group in GROUPS}

    cases = [dict(kind="nominal", sample=-1, factors=unit(), **base)]
    for k in range(samples):
        cases.append(dict(kind="random", sample=k, factors=draw_factors(rng, spread), **base))
    if one_at_a_time:
        for group in GROUPS:
            for sign in (-1.0, 1.0):
                factors = unit()
                factors[group] = [1.0 + sign * spread] * GROUP_SIZES[group]
                cases.append(
                    dict(kind="one_at_a_time", sample=-1, group=group, factors=factors, **base)
                )
    return cases


def run_sample(case: dict) -> dict:
    """Simulates one case (plant: the scenario's robot; controllers: the perturbed model) and
    returns its record: the case, the figures, ``stable`` and ``reasons``."""
    from mm_drake.run import simulate
    from mm_drake.scenario import load_scenario
    from mm_drake.studies.partition import StabilityCriteria, assess

    record = dict(case)
    try:
        scenario = load_scenario(case["base"], case["overrides"])
        model = perturbed_robot(scenario.robot, case["factors"])
        log, wall = simulate(scenario, progress=False, controller_robot=model)
        figures, reasons = assess(scenario, log, StabilityCriteria())
    except (RuntimeError, ValueError) as error:
        record.update(stable=False, reasons=[f"failed: {error}"], figures={}, wall_s=None)
        return record
    keep = (
        "normal_force_rms_error_N",
        "normal_force_max_error_N",
        "mean_normal_force_N",
        "first_touch_peak_N",
        "first_touch_peak_ratio",
        "max_force_N",
        "max_micro_offset_m",
    )
    record.update(
        stable=not reasons,
        reasons=reasons,
        figures={key: figures.get(key) for key in keep},
        wall_s=wall,
    )
    return record


def _statistics(values: list[float]) -> dict:
    x = np.asarray(values, dtype=float)
    if not x.size:
        return {}
    return dict(
        mean=float(x.mean()),
        std=float(x.std()),
        min=float(x.min()),
        p50=float(np.percentile(x, 50)),
        p90=float(np.percentile(x, 90)),
        max=float(x.max()),
    )


def sensitivity(records: list[dict], key: str = "normal_force_rms_error_N") -> dict:
    """Least-squares slope of ``key`` against each group's mean factor (per unit of relative
    error, e.g. N per 100 %), over the stable random samples; empty with too few samples."""
    rows = [r for r in records if r["kind"] == "random" and r["stable"]]
    if len(rows) <= len(GROUPS) + 1:
        return {}
    x = np.array([[np.mean(r["factors"][g]) - 1.0 for g in GROUPS] for r in rows])
    y = np.array([r["figures"][key] for r in rows])
    design = np.hstack([np.ones((len(rows), 1)), x])
    coefficients, *_ = np.linalg.lstsq(design, y, rcond=None)
    return dict(
        intercept=float(coefficients[0]),
        **{group: float(c) for group, c in zip(GROUPS, coefficients[1:], strict=True)},
    )


def summarise(records: list[dict], spread: float, seed: int) -> dict:
    """The JSON content: every record, statistics of the random samples, the worst one."""
    nominal = next(r for r in records if r["kind"] == "nominal")
    random = [r for r in records if r["kind"] == "random"]
    ok = [r for r in random if r["figures"].get("normal_force_rms_error_N") is not None]
    worst = max(ok, key=lambda r: r["figures"]["normal_force_rms_error_N"]) if ok else None
    return dict(
        scenario=BASE_SCENARIO,
        spread=spread,
        seed=seed,
        groups=list(GROUPS),
        not_sampled=dict(
            macro_link_mass="no controller uses it (PID joint servos, no arm dynamics model)"
        ),
        nominal=nominal,
        samples=len(random),
        stable_fraction=float(np.mean([r["stable"] for r in random])) if random else None,
        statistics=dict(
            normal_force_rms_error_N=_statistics(
                [r["figures"]["normal_force_rms_error_N"] for r in ok]
            ),
            first_touch_peak_N=_statistics([r["figures"]["first_touch_peak_N"] for r in ok]),
            max_force_N=_statistics([r["figures"]["max_force_N"] for r in ok]),
        ),
        worst=worst,
        sensitivity_rms_N_per_unit=sensitivity(records),
        one_at_a_time=[
            dict(
                group=r["group"],
                factor=r["factors"][r["group"]][0],
                stable=r["stable"],
                reasons=r["reasons"],
                **{
                    k: r["figures"].get(k)
                    for k in ("normal_force_rms_error_N", "first_touch_peak_N")
                },
            )
            for r in records
            if r["kind"] == "one_at_a_time"
        ],
        cases=records,
    )


def plot(result: dict, path: Path) -> Path:
    """RMS error and touch peak of each sample against each group's mean factor, the nominal
    run as a dashed line, unstable samples in red."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    random = [r for r in result["cases"] if r["kind"] == "random" and r["figures"]]
    fig, axes = plt.subplots(2, len(GROUPS), figsize=(3.0 * len(GROUPS), 6.0), sharey="row")
    nominal = result["nominal"]["figures"]
    for col, group in enumerate(GROUPS):
        for row, key in enumerate(("normal_force_rms_error_N", "first_touch_peak_N")):
            ax = axes[row, col]
            x = [100.0 * (np.mean(r["factors"][group]) - 1.0) for r in random]
            y = [r["figures"][key] for r in random]
            colours = ["tab:blue" if r["stable"] else "red" for r in random]
            ax.scatter(x, y, c=colours, s=18)
            if nominal.get(key) is not None:
                ax.axhline(nominal[key], color="k", linestyle="--", linewidth=1)
            ax.grid(True, alpha=0.3)
            if row == 1:
                ax.set_xlabel(f"{group}\nmean error, %", fontsize=8)
        axes[0, 0].set_ylabel("slide normal-force RMS error, N")
        axes[1, 0].set_ylabel("first-touch peak, N")
    fig.suptitle(
        f"{result['scenario']}: controllers' model perturbed +-{100 * result['spread']:g} % "
        f"({result['samples']} samples, seed {result['seed']}); dashed: no model error; "
        "red: unstable"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


@dataclasses.dataclass
class ModelErrorConfig:
    """What the study runs."""

    samples: int = DEFAULT_SAMPLES
    spread: float = DEFAULT_SPREAD
    seed: int = DEFAULT_SEED
    quick: bool = False
    one_at_a_time: bool = True
    workers: int = MAX_WORKERS

    @classmethod
    def quick_config(cls) -> ModelErrorConfig:
        return cls(samples=QUICK_SAMPLES, quick=True, one_at_a_time=False)


def run_study(config: ModelErrorConfig, out_dir: Path) -> dict:
    """Runs the samples (a pool of at most ``config.workers`` processes), writes
    ``model_error.json`` and ``model_error.png`` into ``out_dir`` and returns the JSON's
    content."""
    cases = make_cases(
        config.samples,
        spread=config.spread,
        seed=config.seed,
        quick=config.quick,
        one_at_a_time=config.one_at_a_time,
    )
    workers = max(1, min(config.workers, MAX_WORKERS))
    if workers == 1:
        records = [run_sample(case) for case in cases]
    else:
        with concurrent.futures.ProcessPoolExecutor(max_workers=workers) as pool:
            records = list(pool.map(run_sample, cases))
    result = summarise(records, config.spread, config.seed)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "model_error.json").write_text(json.dumps(result, indent=2) + "\n")
    plot(result, out_dir / "model_error.png")
    return result
