"""How far the micro leaves its centre under a disturbance (the paper's first open question, §3.0).

The paper: "The maximum distance which the micro will deviate from its center position is a
relationship which includes the ratio of the maximum accelerations of the macro and micro, the
magnitude and time of the maximum disturbance, and the reaction time of the servoing system."
This module gives that relationship in closed form (:func:`deviation_bound`; the derivation is
in docs/studies.md) and measures it on the closed-loop model: the ``disturbance`` scenario (the
tool held in free space at a fixed X_0) with a force pulse F along x_W of duration T, for a grid
of the macro trajectory generator's acceleration limit a_M, F, T and the generator's reaction
(its period h and an extra latency d on every message between compute units).

The bound, per axis of the pulse (docs/studies.md, section "deviation"):

* the tool under the impedance law is the mass-spring-damper M_s, C_s, K_s pushed by F for T:
  y(t) = D [s(t) - s(t - T)], D = F / K_s, s the unit step response (omega_s, zeta_s);
* the macro follows the tool through the generator's LQ law (gains k_p, k_d of
  ``macro_trajectory.lq_gain``; x_ad'' = k_p (X_R - x_ad) - k_d x_ad' in a hold, the velocity
  target being the equilibrium point's), the joint servos and the push the micro passes on to
  the arm, after the reaction time tau = 3 h / 2 + the compute partition's
  latencies on the path impedance_force -> macro_trajectory -> macro_ik -> joint_servos; while
  its acceleration stays below a_M the micro's offset is e(t) = y(t) - (G_LQ y)(t - tau), a sum
  of exponentials (residues of the two second-order systems in series), and
  e_max = max_t |e(t)|;
* when the LQ law asks for more than a_M (the ratio rho = a_M / a_mu, a_mu = F / M_s the
  micro's acceleration under the push, is small), the macro accelerates at a_M until it meets
  the law's switching line v = (k_p / k_d)(D - x), slides along it, and after the release at T
  brakes at a_M: e_max = max(max_t<T [y(t) - x(t - tau)], x(T) + v(T)^2 / (2 a_M)).

The measured deviation is max_t |x_i(t) - x_i(t_0)| after the pulse's start t_0 (x_i the
micro's true tip offset in M from the plant), the bound's relative error
(bound - simulated) / simulated. The per-case function :func:`run_case` is module-level and pure
(a case dict in, a record dict out) so that it can run on any case runner.
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import itertools
import json
from pathlib import Path

import numpy as np

BASE_SCENARIO = "disturbance"
PULSE_START_S = 1.0
"""The pulse starts here, s: the start transient of the hold (the servos' integral taking the
arm's weight) has decayed to a few hundredths of a mm by then."""
AFTER_S = 1.5
"""Simulated time after the pulse's end, s."""
MAX_WORKERS = 2
ACCEPTANCE = 0.2
"""The bound is accepted when it is within 20 % of every simulated maximum."""

FULL_GRID = dict(
    acceleration_limit=[0.1, 0.5, 2.0],
    force_N=[3.0, 9.0],
    duration_s=[0.05, 0.2, 0.8],
    reaction=[[0.005, 0.0], [0.02, 0.0], [0.005, 0.02]],
)
"""The swept values: a_M [m/s^2], F [N], T [s], (generator period h [s], extra latency d [s])."""
QUICK_GRID = dict(
    acceleration_limit=[0.1, 2.0],
    force_N=[5.0],
    duration_s=[0.1],
    reaction=[[0.005, 0.0]],
)
QUICK_AFTER_S = 0.6

BOUND_SAMPLES = 6001
"""Instants at which the closed-form offset is evaluated for its maximum (0.2 ms apart over
the 1.2 s after a 0.05 s pulse)."""
REGION_FORCES = 16
"""Forces, up to the micro's capacity, at which the half-workspace region is evaluated."""

REACTION_PATH = (
    ("impedance_force", "macro_trajectory"),
    ("macro_trajectory", "macro_ik"),
    ("macro_ik", "joint_servos"),
)
"""The messages from the micro's offset to the macro's torques."""


@dataclasses.dataclass(frozen=True)
class LoopConstants:
    """What the bound needs of one case: the impedance along the pulse, the LQ gains, the
    acceleration limit and the reaction time."""

    mass: float  # M_s, kg
    damping: float  # C_s, N*s/m
    stiffness: float  # K_s, N/m
    k_p: float  # 1/s^2
    k_d: float  # 1/s
    acceleration_limit: float  # a_M, m/s^2
    reaction_time: float  # tau, s
    servo_inertia: float  # lambda_x, kg: the macro's inertia along x_W at the joints
    servo_stiffness: float  # k_x, N/m: the joint servos' P gains seen along x_W
    servo_damping: float  # c_x, N*s/m: their D gains seen along x_W
    servo_integral: float  # k_i,x, N/(m*s): their I gains seen along x_W


def servo_constants(scenario) -> tuple[float, float, float, float]:
    """The joint servos seen along x_W at the start pose: lambda_x = (J M^-1 J^T)^-1,
    k_x = (J K_p^-1 J^T)^-1, c_x = (J K_d^-1 J^T)^-1, k_i,x = (J K_i^-1 J^T)^-1 [kg, N/m,
    N*s/m, N/(m*s)], J the x row of the macro tip's translational Jacobian, M the macro block
    of the plant's mass matrix (reflected rotor inertia included), K_p, K_d, K_i the joint-side
    servo gains (N^2 times the motor-side)."""
    from pydrake.multibody.tree import JacobianWrtVariable

    from mm_drake.diagram import build_diagram

    robot = build_diagram(scenario, apply_partition=False)
    handles = robot.station.robot
    plant = handles.plant
    context = plant.CreateDefaultContext()
    handles.set_macro_positions(context, robot.q0)
    frame = handles.micro_handles.housing.body_frame()
    world = plant.world_frame()
    jacobian = plant.CalcJacobianTranslationalVelocity(
        context, JacobianWrtVariable.kV, frame, np.zeros(3), world, world
    )
    rows = np.array([j.velocity_start() for j in handles.macro_joints])
    j_x = jacobian[0, rows]
    mass = plant.CalcMassMatrix(context)[np.ix_(rows, rows)]
    servo = robot.servos
    return (
        float(1.0 / (j_x @ np.linalg.solve(mass, j_x))),
        float(1.0 / (j_x @ (j_x / servo.kp))),
        float(1.0 / (j_x @ (j_x / servo.kd))),
        float(1.0 / (j_x @ (j_x / servo.ki))),
    )


def case_overrides(case: dict) -> list[str]:
    """The ``--set`` overrides of a case dict (keys as FULL_GRID, plus ``after_s``)."""
    period, latency = case["reaction"]
    return [
        f"duration_s={PULSE_START_S + case['duration_s'] + case['after_s']!r}",
        f"disturbance.force_W=[{case['force_N']!r}, 0.0, 0.0]",
        f"disturbance.start_s={PULSE_START_S!r}",
        f"disturbance.duration_s={case['duration_s']!r}",
        f"macro_control.trajectory.acceleration_limit={case['acceleration_limit']!r}",
        f"macro_control.trajectory.period={period!r}",
        f"compute.extra_latency={latency!r}",
    ]


def loop_constants(
    scenario, servo: tuple[float, float, float, float] | None = None
) -> LoopConstants:
    """The bound's constants of a scenario (x axis of the impedance; the partition's
    latencies; ``servo`` as :func:`servo_constants`, computed when None)."""
    from mm_drake.diagram import partition_report
    from mm_drake.systems.macro_trajectory import lq_gain

    trajectory = scenario.macro_control.trajectory
    gain = lq_gain(trajectory)[0]
    delays = partition_report(scenario).delays
    latency = sum(delays.get(path, 0.0) for path in REACTION_PATH)
    impedance = scenario.impedance
    return LoopConstants(
        mass=float(impedance.mass[0]),
        damping=float(impedance.damping[0]),
        stiffness=float(impedance.stiffness[0]),
        k_p=float(gain[0]),
        k_d=float(gain[1]),
        acceleration_limit=float(trajectory.acceleration_limit),
        reaction_time=1.5 * trajectory.period + latency,
        **dict(
            zip(
                ("servo_inertia", "servo_stiffness", "servo_damping", "servo_integral"),
                servo_constants(scenario) if servo is None else servo,
                strict=True,
            )
        ),
    )


def _step_response(numerator, denominator, t: np.ndarray, derivative: int = 0) -> np.ndarray:
    """The ``derivative``-th time derivative of the unit step response of num/den at t >= 0
    (zero before), by residues: L^-1[num / (den s)] = sum_i r_i p_i^d e^(p_i t) over the
    (distinct) poles p_i of num / (den s), r_i = num(p_i) / (den s)'(p_i)."""
    full = np.polymul(denominator, [1.0, 0.0])
    poles = np.roots(full)
    residues = np.polyval(numerator, poles) / np.polyval(np.polyder(full), poles)
    tt = np.clip(t, 0.0, None)[:, None]
    out = np.real(np.sum(residues * poles**derivative * np.exp(poles * tt), axis=1))
    return np.where(t >= 0.0, out, 0.0)


def _tool(c: LoopConstants) -> tuple[list[float], list[float]]:
    """The tool's transfer function from F / K_s to position: omega^2 / (s^2 + 2 zeta omega s +
    omega^2) = K_s / (M_s s^2 + C_s s + K_s)."""
    return [c.stiffness], [c.mass, c.damping, c.stiffness]


def _servo_denominator(c: LoopConstants) -> list[float]:
    """lambda_x s^3 + c_x s^2 + k_x s + k_i,x: the PID-servoed arm along x_W."""
    return [c.servo_inertia, c.servo_damping, c.servo_stiffness, c.servo_integral]


def _macro(c: LoopConstants) -> tuple[list[float], list[float]]:
    """The generator's LQ law closed on the tool, k_p / (s^2 + k_d s + k_p) (its velocity
    target is the equilibrium point's, zero in a hold, not the tool's), then the joint servos
    (PID with velocity feed-forward), (c_x s^2 + k_x s + k_i,x) / (lambda_x s^3 + c_x s^2 +
    k_x s + k_i,x)."""
    return (
        np.polymul([c.k_p], [c.servo_damping, c.servo_stiffness, c.servo_integral]),
        np.polymul([1.0, c.k_d, c.k_p], _servo_denominator(c)),
    )


def passive_deflection(c: LoopConstants, force: float, duration: float, t: np.ndarray):
    """The macro pushed by the micro: the push F reaches the housing through the micro's
    actuators (the impedance holds the tool against it) and deflects the servoed arm until the
    servos' integral takes it back, X(s) = s F(s) / (lambda_x s^3 + c_x s^2 + k_x s + k_i,x), m.
    """
    num, den = [1.0, 0.0], _servo_denominator(c)
    return abs(force) * (_step_response(num, den, t) - _step_response(num, den, t - duration))


def linear_deviation(c: LoopConstants, force: float, duration: float, t: np.ndarray) -> dict:
    """The unsaturated tool y(t), macro x_a(t) and offset e(t) = y(t) - x_a(t) [m] and the
    generator's acceleration xdd_ad(t) [m/s^2] (the one a_M limits) for a pulse ``force`` N
    for ``duration`` s (module docstring)."""
    d = abs(force) / c.stiffness
    tool_num, tool_den = _tool(c)
    macro_num, macro_den = _macro(c)
    both_num, both_den = np.polymul(tool_num, macro_num), np.polymul(tool_den, macro_den)
    tau = c.reaction_time

    def pulse(num, den, shift, derivative=0):
        return d * (
            _step_response(num, den, t - shift, derivative)
            - _step_response(num, den, t - shift - duration, derivative)
        )

    lq_num, lq_den = np.polymul(tool_num, [c.k_p]), np.polymul(tool_den, [1.0, c.k_d, c.k_p])
    tool = pulse(tool_num, tool_den, 0.0)
    macro = pulse(both_num, both_den, tau) + passive_deflection(c, force, duration, t)
    return dict(
        tool=tool, macro=macro, offset=tool - macro, acceleration=pulse(lq_num, lq_den, tau, 2)
    )


def _saturated_macro(c: LoopConstants, d: float, run: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position and speed of the macro held to a_M chasing a tool displaced by d, ``run`` s
    after it starts: a_M until the LQ law's switching line v = (k_p / k_d)(d - x), then along
    it (docs/studies.md)."""
    a, slope = c.acceleration_limit, c.k_p / c.k_d
    run = np.clip(run, 0.0, None)
    t_switch = (np.sqrt(1.0 + 2.0 * slope**2 * d / a) - 1.0) / slope
    x_switch = 0.5 * a * t_switch**2
    gap = (d - x_switch) * np.exp(-slope * np.clip(run - t_switch, 0.0, None))
    accelerating = run <= t_switch
    x = np.where(accelerating, 0.5 * a * run**2, d - gap)
    v = np.where(accelerating, a * run, slope * gap)
    return x, v


def saturated_deviation(
    c: LoopConstants, force: float, duration: float
) -> tuple[float, float | None]:
    """The offset's maximum when the macro is held to a_M (module docstring), m, and when it
    happens after the pulse's start, s (None for the run-out after the release): during the
    pulse the tool's lead over the macro, after it the macro's run-out x(T) + v(T)^2 / (2 a_M)
    (it notices the release tau after it, having chased the tool for T)."""
    d = abs(force) / c.stiffness
    tool_num, tool_den = _tool(c)
    t = np.linspace(0.0, max(duration, 1e-6), 2001)
    tool = d * _step_response(tool_num, tool_den, t)
    chased, _ = _saturated_macro(c, d, t - c.reaction_time)
    lead = tool - chased - passive_deflection(c, force, duration, t)
    x, v = _saturated_macro(c, d, np.array([duration]))
    after = float(x[0] + v[0] ** 2 / (2.0 * c.acceleration_limit))
    k = int(np.argmax(lead))
    return (float(lead[k]), float(t[k])) if lead[k] >= after else (after, None)


def deviation_bound(c: LoopConstants, force: float, duration: float) -> dict:
    """The closed-form maximum of the micro's offset from its centre [m] for a pulse of
    ``force`` N lasting ``duration`` s, when it happens after the pulse's start (s; None for
    the saturated run-out) and whether after the release, the regime that gives it ("linear" or
    "saturated"), the macro's peak demanded acceleration and the ratio rho = a_M / (F / M_s)."""
    horizon = duration + c.reaction_time + 10.0 / min(np.sqrt(c.k_p), c.stiffness / c.damping)
    t = np.linspace(0.0, horizon, BOUND_SAMPLES)
    linear = linear_deviation(c, force, duration, t)
    demand = float(np.max(np.abs(linear["acceleration"])))
    if demand <= c.acceleration_limit:
        k = int(np.argmax(np.abs(linear["offset"])))
        value, at, regime = float(abs(linear["offset"][k])), float(t[k]), "linear"
    else:
        (value, at), regime = saturated_deviation(c, force, duration), "saturated"
    return dict(
        bound_m=value,
        bound_at_s=at,
        bound_after_release=at is None or at >= duration,
        regime=regime,
        peak_demanded_acceleration_m_s2=demand,
        acceleration_ratio=c.acceleration_limit / (abs(force) / c.mass),
        reaction_time_s=c.reaction_time,
        static_deflection_m=abs(force) / c.stiffness,
    )


def simulated_deviation(log: dict) -> tuple[float, float]:
    """max_t |x_i(t) - x_i(t_0)| after the pulse's start t_0 [m] and the time it is reached."""
    t, x_i = log["t"], log["x_i"]
    start = int(np.searchsorted(t, PULSE_START_S))
    offset = np.linalg.norm(x_i[start:] - x_i[start], axis=1)
    k = int(np.argmax(offset))
    return float(offset[k]), float(t[start + k])


SIMULATED_KEYS = ("simulated_m", "simulated_at_s", "macro_limit_active", "wall_s")
"""What a run contributes to a case's record (the rest is the bound, computed from the case)."""


def simulate_case(case: dict) -> dict:
    """Simulates one case dict (keys of FULL_GRID and ``after_s``): the case with the simulated
    maximum, when it happened and whether the generator's acceleration limit was met, or with
    ``failed``."""
    from mm_drake.run import simulate
    from mm_drake.scenario import load_scenario

    record = dict(case)
    try:
        log, wall = simulate(load_scenario(BASE_SCENARIO, case_overrides(case)), progress=False)
    except (RuntimeError, ValueError) as error:
        record.update(failed=str(error))
        return record
    simulated, at = simulated_deviation(log)
    record.update(
        simulated_m=simulated,
        simulated_at_s=at,
        macro_limit_active=bool(np.any(log["limit_active"][:, 0] > 0.0)),
        wall_s=wall,
    )
    return record


def add_bound(record: dict, servo: tuple[float, float, float] | None = None) -> dict:
    """The record with the bound of its case (:func:`deviation_bound`), its relative error
    (bound - simulated) / simulated and whether the simulated maximum stays within the micro's
    half-workspace (its workspace_half_width, centre to edge)."""
    from mm_drake.scenario import load_scenario

    if "simulated_m" not in record:
        return record
    scenario = load_scenario(BASE_SCENARIO, case_overrides(record))
    bound = deviation_bound(
        loop_constants(scenario, servo), record["force_N"], record["duration_s"]
    )
    simulated = record["simulated_m"]
    return dict(
        record,
        **bound,
        relative_error=(bound["bound_m"] - simulated) / simulated,
        within_half_workspace=simulated <= scenario.robot.micro.workspace_half_width,
    )


def run_case(case: dict) -> dict:
    """Simulates one case dict and returns its record with the bound (:func:`simulate_case`,
    :func:`add_bound`)."""
    return add_bound(simulate_case(case))


def _reused(case: dict, earlier: list[dict]) -> dict | None:
    """The simulated part of an earlier record of the same case, if any."""
    for record in earlier:
        if all(record.get(k) == v for k, v in case.items()) and "simulated_m" in record:
            return dict(case, **{k: record[k] for k in SIMULATED_KEYS})
    return None


def grid_cases(grid: dict, after_s: float) -> list[dict]:
    """The product of the grid's values as case dicts."""
    keys = list(grid)
    return [
        dict(zip(keys, values, strict=True), after_s=after_s)
        for values in itertools.product(*(grid[k] for k in keys))
    ]


REGION_LIMITS = (0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 5.0)
"""Acceleration limits a_M [m/s^2] at which the half-workspace region is evaluated (the quick
study takes those of its grid)."""


def workspace_region(
    half_width: float, durations, reactions, limits=REGION_LIMITS, scenario_name=BASE_SCENARIO
) -> list[dict]:
    """Where the micro's half-workspace suffices, by the bound: for each pulse duration and
    reaction, the largest force (up to the micro's capacity) whose bound stays within
    ``half_width``, at each of a range of acceleration limits."""
    from mm_drake.scenario import load_scenario

    servo = servo_constants(load_scenario(scenario_name))
    out = []
    for duration, (period, latency) in itertools.product(durations, reactions):
        for limit in limits:
            case = dict(
                acceleration_limit=limit,
                force_N=1.0,
                duration_s=duration,
                reaction=[period, latency],
                after_s=0.0,
            )
            scenario = load_scenario(scenario_name, case_overrides(case))
            constants = loop_constants(scenario, servo)
            capacity = scenario.robot.micro.force_capacity
            forces = np.linspace(capacity / REGION_FORCES, capacity, REGION_FORCES)
            fits = [
                f
                for f in forces
                if deviation_bound(constants, f, duration)["bound_m"] <= half_width
            ]
            out.append(
                dict(
                    duration_s=duration,
                    reaction=[period, latency],
                    acceleration_limit=limit,
                    max_force_within_half_workspace_N=float(max(fits)) if fits else 0.0,
                    force_capacity_N=capacity,
                )
            )
    return out


def plot(result: dict, path: Path) -> Path:
    """Bound against simulated maximum per case (the 20 % band shaded), and the relative error
    per case coloured by regime."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cases = [c for c in result["grid"] if "simulated_m" in c]
    fig, (left, right) = plt.subplots(1, 2, figsize=(13, 5.5))
    sim = np.array([c["simulated_m"] for c in cases]) * 1e3
    bound = np.array([c["bound_m"] for c in cases]) * 1e3
    colours = ["tab:blue" if c["regime"] == "linear" else "tab:orange" for c in cases]
    left.scatter(sim, bound, c=colours, s=25)
    top = max(sim.max(), bound.max()) * 1.1
    line = np.array([0.0, top])
    left.plot(line, line, "k-", linewidth=1)
    left.fill_between(line, 0.8 * line, 1.2 * line, color="k", alpha=0.08, label="+-20 %")
    left.set_xlabel("simulated max deviation from centre, mm")
    left.set_ylabel("closed-form bound, mm")
    left.set_title("blue: linear regime, orange: a_M saturated")
    left.legend()
    left.grid(True, alpha=0.3)
    right.bar(np.arange(len(cases)), [100 * c["relative_error"] for c in cases], color=colours)
    right.axhline(20, color="k", linestyle="--")
    right.axhline(-20, color="k", linestyle="--")
    right.set_xticks(np.arange(len(cases)))
    right.set_xticklabels(
        [
            f"{c['acceleration_limit']:g}|{c['force_N']:g}|{c['duration_s']:g}|"
            f"{1e3 * c['reaction'][0]:g}+{1e3 * c['reaction'][1]:g}"
            for c in cases
        ],
        rotation=90,
        fontsize=6,
    )
    right.set_ylabel("(bound - simulated) / simulated, %")
    right.set_title("a_M m/s^2 | F N | T s | h + d ms")
    right.grid(True, axis="y", alpha=0.3)
    fig.suptitle(
        f"Micro deviation under a force pulse: worst relative error "
        f"{100 * result['bound_max_rel_error']:.1f} %"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def run_study(
    out_dir: Path, *, quick: bool = False, workers: int = MAX_WORKERS, reuse: Path | None = None
) -> dict:
    """Runs the grid (a pool of at most MAX_WORKERS processes), writes ``deviation.json`` and
    ``deviation.png`` into ``out_dir`` and returns the JSON's content. With ``reuse`` (a
    ``deviation.json`` of an earlier study), the runs it holds for the same cases are taken
    from it instead of simulated again; the bounds are always computed afresh (they are cheap,
    the runs are not)."""
    from mm_drake.scenario import load_scenario

    grid = QUICK_GRID if quick else FULL_GRID
    cases = grid_cases(grid, QUICK_AFTER_S if quick else AFTER_S)
    earlier = json.loads(Path(reuse).read_text())["grid"] if reuse is not None else []
    simulated = [_reused(case, earlier) for case in cases]
    missing = [case for case, done in zip(cases, simulated, strict=True) if done is None]
    workers = max(1, min(workers, MAX_WORKERS))
    if workers == 1 or len(missing) <= 1:
        fresh = [simulate_case(case) for case in missing]
    else:
        with concurrent.futures.ProcessPoolExecutor(max_workers=workers) as pool:
            fresh = list(pool.map(simulate_case, missing))
    fresh.reverse()
    simulated = [done if done is not None else fresh.pop() for done in simulated]
    servo = servo_constants(load_scenario(BASE_SCENARIO))
    records = [add_bound(record, servo) for record in simulated]
    done = [r for r in records if "simulated_m" in r]
    errors = [abs(r["relative_error"]) for r in done]
    worst = max(done, key=lambda r: abs(r["relative_error"])) if done else None
    half_width = load_scenario(BASE_SCENARIO).robot.micro.workspace_half_width
    result = dict(
        scenario=BASE_SCENARIO,
        pulse_start_s=PULSE_START_S,
        grid_values=grid,
        bound_max_rel_error=float(max(errors)) if errors else None,
        bound_mean_abs_rel_error=float(np.mean(errors)) if errors else None,
        accepted=bool(errors) and max(errors) <= ACCEPTANCE,
        acceptance=ACCEPTANCE,
        worst_case=worst,
        failed=[r for r in records if "failed" in r],
        half_workspace_m=half_width,
        all_simulated_within_half_workspace=all(r["within_half_workspace"] for r in done),
        half_workspace_region=workspace_region(
            half_width,
            grid["duration_s"],
            grid["reaction"][:1],
            grid["acceleration_limit"] if quick else REGION_LIMITS,
        ),
        grid=records,
    )
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "deviation.json").write_text(json.dumps(result, indent=2) + "\n")
    if done:
        plot(result, out_dir / "deviation.png")
    return result
