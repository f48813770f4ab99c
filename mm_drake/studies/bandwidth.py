"""Closed-loop force bandwidth, disturbance rejection and effective tip inertia of the
macro-micro impedance control, against a macro-only force controller (the micro locked).

Three controllers on the same plant and hardware:

* **macro_micro**: the paper's Figure 9 (the micro's impedance law, the macro centring it).
* **macro_only**: the micro locked (its arm and stage joints locked in the plant at the start,
  Drake's joint locking: a rigid tool, as if welded; its drives off,
  ``mm_drake.systems.micro_off.MicroDrivesOff``; a servo lock on the micro's 16 um encoder
  counts limit-cycles at tens of um) and explicit force control by the macro alone
  (``mm_drake.systems.macro_force.MacroForceController``: the planner's equilibrium path as a
  feed-forward plus an integral force loop along the normal, through the macro IK, the 8 Hz
  joint servos and the gears). Its IK runs at the 1 ms servo rate (not 5 ms), so the macro
  gets its fastest position loop. The integral gain is set for a phase margin of
  ``MACRO_PHASE_MARGIN_DEG`` on a model of the servoed macro (a critically damped second order
  at the servo's 8 Hz, ``SERVO_MODEL_HZ``, and ``MACRO_LOOP_DELAY_S`` of sampling and transport
  delay), L(s) = K e^(-s tau) / (s (1 + s / w_n)^2) with K = k_f k_e (k_e the planner's
  contact stiffness): the crossover w_c solves 90 deg - 2 atan(w_c / w_n) - w_c tau = PM and
  K = w_c (1 + (w_c / w_n)^2) puts |L(j w_c)| = 1. The margin on that model and the
  gain margin (the factor on k_f that brings the phase to -180 deg at the crossover) are
  reported.
* **micro_passive**: the micro's drives off (zero torque), the macro servoed as in Figure 9:
  the micro's own inertia at the tool, Khatib's bound for the effective inertia of the
  macro-micro system ("no more than that of the micro alone").

Runs (task "approach_slide_leave" with one path point: approach, press, leave):

* **force sweep**: in the press, F_d(t) = F_0 + A sin(phi(t)), a stepped sine with continuous
  phase over ``FREQUENCIES`` (``CYCLES`` cycles each, at least ``MIN_SEGMENT_S``), the
  equilibrium point moved by -n A sin(phi) (1 / k_e + 1 / K_s) (the planner's contact model;
  positions only, no derivative feed-forward, so F_d enters as the spring's equilibrium
  offset: the paper's "the nominal force ... is proportional to the spring constant"). The
  gain at each frequency is the least-squares fit of the plant's TRUE normal contact force
  (the log's contact_force_W) and of F_d by a sin(phi) + b cos(phi) + c over the segment's
  cycles after the first; H = fit(F) / fit(F_d). The -3 dB bandwidth is the first frequency at
  which |H| falls below |H(f_1)| / sqrt(2) (log-interpolated); if it never does, the highest
  frequency is reported with ``bandwidth_is_lower_bound``. The closed form of the ideal law on
  a rigid tool, H(s) = (k_e + K_s) / (M_s s^2 + C_s s + K_s + k_e), is drawn beside it.
* **disturbance**: before the sweep, a force pulse ``PULSE_N`` along -n (into the plate) for
  ``PULSE_S``; the contact force's peak deviation from F_d, its deviation at the pulse's end
  and the time after the pulse to come back within 5 % of F_d.
* **impulse**: in free space (task "hold"), a push ``PUSH_N`` along -z_W for ``PUSH_S``; the
  effective inertia m = (F T) / dv, dv the tool tip's velocity change over the push (central
  differences of the true tool position at the push's ends).
"""

from __future__ import annotations

import concurrent.futures
import json
import math
from pathlib import Path

import numpy as np

from mm_drake.plan import EquilibriumPlan

BASE_SCENARIO = "approach_slide_leave"
MAX_WORKERS = 2
MEAN_FORCE_N = 10.0
AMPLITUDE_N = 2.0
FREQUENCIES = (
    1.0,
    2.0,
    3.0,
    5.0,
    8.0,
    12.0,
    20.0,
    30.0,
    45.0,
    60.0,
    80.0,
    110.0,
    150.0,
    200.0,
    250.0,
    300.0,
    400.0,
)
QUICK_FREQUENCIES = (2.0, 20.0, 80.0)
CYCLES = 4
MIN_SEGMENT_S = 0.1
PRESS_SETTLE_S = 0.5
PULSE_N = 5.0
PULSE_S = 0.05
RECOVER_S = 1.0
PUSH_N = 5.0
PUSH_S = 0.004
PUSH_AT_S = 0.3
SETTLE_BAND = 0.05
SERVO_MODEL_HZ = 8.0
"""The macro servo's PD bandwidth (JointServoParams), the design model's natural frequency."""
MACRO_LOOP_DELAY_S = 4.0e-3
"""The macro force loop's delay in the design model: the controller's 1 ms sample, the IK's,
the servo's and the gauges' A/D, each about one 1 ms period or less."""
MACRO_PHASE_MARGIN_DEG = 60.0
MACRO_PERIOD_S = 1.0e-3
FAST_PLANNER = "planner.period=0.0005"
"""The planner at the force group's 2 kHz, so F_d is not held for 2 ms at 200 Hz."""


def segments(frequencies) -> list[tuple[float, float]]:
    """(frequency Hz, duration s) of each stepped-sine segment."""
    return [(f, max(CYCLES / f, MIN_SEGMENT_S)) for f in frequencies]


class ForceSweepPlan(EquilibriumPlan):
    """The scenario's plan with F_d + A sin(phi(t)) from ``start`` over ``segments``
    (module docstring): X_0 moved by -n dF (1 / k_e + 1 / K_n), f_desired by n dF."""

    def __init__(self, scenario, start: float, parts: list[tuple[float, float]], amplitude):
        super().__init__(scenario)
        self.sweep_start, self.parts, self.amplitude = start, parts, amplitude
        self.sweep_end = start + sum(duration for _, duration in parts)

    def phase_at(self, t: float) -> float:
        """phi(t), rad (0 outside the sweep's start)."""
        phi, t0 = 0.0, self.sweep_start
        for frequency, duration in self.parts:
            span = min(max(t - t0, 0.0), duration)
            phi += 2.0 * math.pi * frequency * span
            t0 += duration
        return phi

    def evaluate(self, t: float):
        sample = super().evaluate(t)
        if not self.sweep_start <= t < self.sweep_end:
            return sample
        n = -sample.o_d
        stiffness = float(n**2 @ self.impedance(t)[2])
        delta = self.amplitude * math.sin(self.phase_at(t))
        compliance = 1.0 / self._k_contact + 1.0 / stiffness
        return type(sample)(
            sample.x - n * delta * compliance,
            sample.xd,
            sample.xdd,
            sample.o_d,
            sample.f_desired + n * delta,
            sample.phase,
        )


def macro_only_design(k_contact: float) -> dict:
    """The macro-only loop's integral gain for MACRO_PHASE_MARGIN_DEG on the design model, and
    the model's margins (module docstring)."""
    omega_n = 2.0 * math.pi * SERVO_MODEL_HZ
    tau = MACRO_LOOP_DELAY_S
    target = math.radians(MACRO_PHASE_MARGIN_DEG)

    def margin(w: float) -> float:
        return math.pi / 2 - 2.0 * math.atan(w / omega_n) - w * tau

    lo, hi = 1e-3, omega_n
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if margin(mid) > target else (lo, mid)
    crossover = 0.5 * (lo + hi)
    lo, hi = crossover, 100.0 * omega_n
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if margin(mid) > 0.0 else (lo, mid)
    w180 = 0.5 * (lo + hi)

    gain = crossover * (1.0 + (crossover / omega_n) ** 2)

    def magnitude(w: float) -> float:
        return gain / w / (1.0 + (w / omega_n) ** 2)

    return dict(
        gain_m_per_Ns=gain / k_contact,
        crossover_rad_s=crossover,
        crossover_hz=crossover / (2.0 * math.pi),
        phase_margin_deg=math.degrees(margin(crossover)),
        gain_margin=1.0 / magnitude(w180),
        phase_crossover_hz=w180 / (2.0 * math.pi),
        contact_stiffness_N_m=k_contact,
        servo_model_hz=SERVO_MODEL_HZ,
        loop_delay_s=MACRO_LOOP_DELAY_S,
    )


def _timeline(scenario) -> dict:
    """Start of the press, of the pulse and of the sweep, s."""
    task = scenario.task
    press = task.start_hold_s + task.approach_s
    pulse = press + PRESS_SETTLE_S
    return dict(press=press, pulse=pulse, sweep=pulse + PULSE_S + RECOVER_S)


def sweep_scenario(frequencies, quick: bool):
    """The scenario of the force-sweep run and its plan's timeline."""
    from mm_drake.scenario import load_scenario

    base = load_scenario(BASE_SCENARIO)
    times = _timeline(base)
    length = sum(d for _, d in segments(frequencies))
    duration = times["sweep"] + length + 0.05
    overrides = [
        "task.path_uv=[[0.0, 0.0]]",
        f"task.desired_force_N={MEAN_FORCE_N!r}",
        f"task.press_s={duration - times['press'] + 1.0!r}",
        f"duration_s={duration!r}",
        FAST_PLANNER,
        f"disturbance.force_W=[0.0, 0.0, {-PULSE_N!r}]",
        f"disturbance.start_s={times['pulse']!r}",
        f"disturbance.duration_s={PULSE_S!r}",
    ]
    return load_scenario(BASE_SCENARIO, overrides), times


def impulse_scenario():
    """A free-space hold with a short push along -z_W."""
    from mm_drake.scenario import load_scenario

    return load_scenario(
        BASE_SCENARIO,
        [
            "task.kind=hold",
            f"duration_s={PUSH_AT_S + 0.05!r}",
            FAST_PLANNER,
            f"disturbance.force_W=[0.0, 0.0, {-PUSH_N!r}]",
            f"disturbance.start_s={PUSH_AT_S!r}",
            f"disturbance.duration_s={PUSH_S!r}",
        ],
    )


def build_options(controller: str, scenario, plan=None) -> dict:
    """The build_diagram options of ``controller`` (macro_micro, macro_only, micro_passive)."""
    from mm_drake.diagram import initial_macro_configuration
    from mm_drake.kinematics.macro import MacroKinematics
    from mm_drake.surfaces import contact_stiffness
    from mm_drake.systems.macro_force import MacroForceController
    from mm_drake.systems.micro_off import MicroDrivesOff

    options: dict = {} if plan is None else dict(plan=plan)
    if controller == "macro_micro":
        return options
    if controller == "micro_passive":
        return dict(options, micro_controller=MicroDrivesOff())
    plan = plan if plan is not None else EquilibriumPlan(scenario)
    kinematics = MacroKinematics.from_params(scenario.robot)
    q0 = initial_macro_configuration(plan, kinematics)
    x_a0, _ = kinematics.fk(q0)
    design = macro_only_design(contact_stiffness(scenario.robot))
    controller_system = MacroForceController(
        x_a0, plan.evaluate(0.0).x, design["gain_m_per_Ns"], MACRO_PERIOD_S
    )
    # Without the safety monitor: the micro is locked (the monitor would see its arms stuck
    # and stop) and the first touch of this slower loop passes the payload (the monitor would
    # retreat), so the reference controller is measured as it is.
    return dict(
        options,
        micro_controller=MicroDrivesOff(),
        macro_trajectory=controller_system,
        safety_monitor=False,
    )


def _with_fast_ik(scenario, controller: str):
    import dataclasses

    if controller != "macro_only":
        return scenario
    control = scenario.macro_control
    ik = dataclasses.replace(control.ik, period=MACRO_PERIOD_S)
    return dataclasses.replace(scenario, macro_control=dataclasses.replace(control, ik=ik))


def _normal_force(log: dict) -> tuple[np.ndarray, np.ndarray]:
    normal = -log["o_d"]
    force = np.einsum("ij,ij->i", log["contact_force_W"], normal)
    desired = np.einsum("ij,ij->i", log["desired_force_W"], normal)
    return force, desired


def _fit(t, phi, y):
    basis = np.column_stack([np.sin(phi), np.cos(phi), np.ones_like(phi)])
    (a, b, _), *_ = np.linalg.lstsq(basis, y, rcond=None)
    return complex(a, b)


def frequency_response(log: dict, plan: ForceSweepPlan) -> dict:
    """|H| and its phase at each segment from the log (module docstring)."""
    t = log["t"]
    force, desired = _normal_force(log)
    phi = np.array([plan.phase_at(x) for x in t])
    out = dict(frequency_hz=[], magnitude=[], phase_deg=[])
    t0 = plan.sweep_start
    for frequency, duration in plan.parts:
        window = (t >= t0 + duration / CYCLES) & (t < t0 + duration)
        h = _fit(t[window], phi[window], force[window]) / _fit(
            t[window], phi[window], desired[window]
        )
        out["frequency_hz"].append(frequency)
        out["magnitude"].append(abs(h))
        out["phase_deg"].append(math.degrees(math.atan2(h.imag, h.real)))
        t0 += duration
    return out


def bandwidth_hz(response: dict) -> tuple[float, bool]:
    """The -3 dB frequency (log-interpolated) and whether it is only a lower bound."""
    f = np.asarray(response["frequency_hz"])
    m = np.asarray(response["magnitude"])
    level = m[0] / math.sqrt(2.0)
    for k in range(1, len(f)):
        if m[k] < level:
            x0, x1 = math.log(f[k - 1]), math.log(f[k])
            y0, y1 = math.log(m[k - 1]), math.log(m[k])
            return float(math.exp(x0 + (math.log(level) - y0) * (x1 - x0) / (y1 - y0))), False
    return float(f[-1]), True


def disturbance_figures(log: dict, times: dict) -> dict:
    """The contact force's response to the pulse (module docstring)."""
    t = log["t"]
    force, desired = _normal_force(log)
    error = force - desired
    start, end = times["pulse"], times["pulse"] + PULSE_S
    during = (t >= start) & (t < end + RECOVER_S)
    at_end = int(np.searchsorted(t, end) - 1)
    after = np.flatnonzero((t >= end) & (t < end + RECOVER_S))
    outside = np.abs(error[after]) > SETTLE_BAND * MEAN_FORCE_N
    recovery = float(t[after[np.flatnonzero(outside)[-1]]] - end) if outside.any() else 0.0
    return dict(
        pulse_N=PULSE_N,
        pulse_s=PULSE_S,
        peak_deviation_N=float(np.abs(error[during]).max()),
        deviation_at_pulse_end_N=float(error[at_end]),
        recovery_s=recovery,
        recovered=bool(recovery < RECOVER_S - 0.01),
        curve_t=(t[during] - start).tolist(),
        curve_error_N=error[during].tolist(),
    )


def effective_inertia(log: dict) -> dict:
    """m = F T / dv along z_W from the push (module docstring). The velocities are one-sided
    differences of the true tool position that keep clear of the push: v_- over the sample
    before the push's start, v_+ over the sample after its end; dv is corrected for the
    acceleration the tool had before the push (gravity on a passive micro), a_0 from the
    velocity n samples earlier: dv = v_+ - v_- - a_0 (T + dt). Exact for a free mass under a
    constant background force (tests/studies/test_studyb.py)."""
    t, z = log["t"], log["p_WTool"][:, 2]
    dt = t[1] - t[0]
    k0 = int(round(PUSH_AT_S / dt))
    n = int(round(PUSH_S / dt))

    def velocity(k: int) -> float:
        return (z[k] - z[k - 1]) / dt

    v_minus, v_post = velocity(k0), velocity(k0 + n + 1)
    background = (v_minus - velocity(k0 - n)) / (n * dt)
    dv = v_post - v_minus - background * (PUSH_S + dt)
    window = (t >= PUSH_AT_S - 0.01) & (t <= PUSH_AT_S + 0.05)
    return dict(
        push_N=PUSH_N,
        push_s=PUSH_S,
        velocity_change_m_s=float(dv),
        effective_inertia_kg=float(-PUSH_N * PUSH_S / dv) if dv != 0.0 else math.inf,
        curve_t=(t[window] - PUSH_AT_S).tolist(),
        curve_z_m=(z[window] - z[k0]).tolist(),
    )


def simulate(scenario, controller: str, plan=None) -> tuple[dict, float]:
    """Builds and runs ``controller``'s diagram for the scenario's duration, the micro's joints
    locked in the plant for macro_only; returns (log, wall time s) as ``run.simulate``."""
    import time

    from pydrake.systems.analysis import Simulator

    from mm_drake.diagram import build_diagram
    from mm_drake.run import collect_log

    robot = build_diagram(scenario, **build_options(controller, scenario, plan))
    simulator = Simulator(robot.diagram)
    context = simulator.get_mutable_context()
    robot.initialize(context)
    if controller == "macro_only":
        handles = robot.station.robot
        plant_context = handles.plant.GetMyMutableContextFromRoot(context)
        for joint in handles.stage_joints:
            joint.Lock(plant_context)
    start = time.perf_counter()
    simulator.Initialize()
    simulator.AdvanceTo(scenario.duration_s)
    return collect_log(robot, context), time.perf_counter() - start


def run_case(case: dict) -> dict:
    """One run: {"controller", "kind": "sweep"|"impulse", "frequencies"}; pure and
    module-level (its diagram is built here)."""
    controller = case["controller"]
    if case["kind"] == "impulse":
        scenario = _with_fast_ik(impulse_scenario(), controller)
        log, wall = simulate(scenario, controller)
        return dict(case, impulse=effective_inertia(log), wall_s=wall)
    scenario, times = sweep_scenario(case["frequencies"], case["quick"])
    scenario = _with_fast_ik(scenario, controller)
    plan = ForceSweepPlan(scenario, times["sweep"], segments(case["frequencies"]), AMPLITUDE_N)
    log, wall = simulate(scenario, controller, plan)
    response = frequency_response(log, plan)
    band, lower_bound = bandwidth_hz(response)
    return dict(
        case,
        response=response,
        bandwidth_hz=band,
        bandwidth_is_lower_bound=lower_bound,
        disturbance=disturbance_figures(log, times),
        finite=bool(np.all(np.isfinite(log["positions"]))),
        wall_s=wall,
    )


def ideal_response(scenario, frequencies) -> list[float]:
    """|H(j w)| of the ideal impedance law on a rigid tool (module docstring)."""
    from mm_drake.surfaces import contact_stiffness

    k_e = contact_stiffness(scenario.robot)
    imp = scenario.impedance
    m, c, k = imp.mass[2], imp.damping[2], imp.stiffness[2]
    w = 2.0 * np.pi * np.asarray(frequencies)
    return np.abs((k_e + k) / (-m * w**2 + 1j * c * w + k + k_e)).tolist()


def run_study(out_dir: Path, *, quick: bool = False, workers: int = MAX_WORKERS) -> dict:
    """Runs the study; writes bandwidth.json, bandwidth_bode.png, bandwidth_impulse.png."""
    from mm_drake.scenario import load_scenario
    from mm_drake.surfaces import contact_stiffness

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    frequencies = QUICK_FREQUENCIES if quick else FREQUENCIES
    cases = [
        dict(controller=c, kind="sweep", frequencies=list(frequencies), quick=quick)
        for c in ("macro_micro", "macro_only")
    ] + [
        dict(controller=c, kind="impulse", frequencies=[], quick=quick)
        for c in ("macro_micro", "macro_only", "micro_passive")
    ]
    workers = max(1, min(int(workers), MAX_WORKERS))
    with concurrent.futures.ProcessPoolExecutor(max_workers=workers) as pool:
        records = list(pool.map(run_case, cases))
    sweep = {r["controller"]: r for r in records if r["kind"] == "sweep"}
    impulse = {r["controller"]: r["impulse"] for r in records if r["kind"] == "impulse"}
    base = load_scenario(BASE_SCENARIO)
    mm, mo = sweep["macro_micro"], sweep["macro_only"]
    bound = impulse["micro_passive"]["effective_inertia_kg"]
    micro = base.robot.micro
    result = dict(
        quick=quick,
        macro_micro_bandwidth_hz=mm["bandwidth_hz"],
        macro_only_bandwidth_hz=mo["bandwidth_hz"],
        ratio=mm["bandwidth_hz"] / mo["bandwidth_hz"],
        bandwidth_is_lower_bound=dict(
            macro_micro=mm["bandwidth_is_lower_bound"], macro_only=mo["bandwidth_is_lower_bound"]
        ),
        effective_tip_inertia_kg=impulse["macro_micro"]["effective_inertia_kg"],
        macro_only_tip_inertia_kg=impulse["macro_only"]["effective_inertia_kg"],
        khatib_bound_kg=bound,
        within_khatib_bound=bool(impulse["macro_micro"]["effective_inertia_kg"] <= bound),
        micro_moving_mass_z_kg=micro.tip_mass_per_axis(base.robot.tool.spindle_mass)[2],
        paper_tip_inertia_kg=0.25,
        target_mass_kg=base.impedance.mass[2],
        macro_only_design=macro_only_design(contact_stiffness(base.robot)),
        curves=dict(
            macro_micro=mm["response"],
            macro_only=mo["response"],
            ideal_impedance_magnitude=ideal_response(base, frequencies),
        ),
        disturbance=dict(macro_micro=mm["disturbance"], macro_only=mo["disturbance"]),
        impulse=impulse,
        finite=dict(macro_micro=mm["finite"], macro_only=mo["finite"]),
        settings=dict(
            mean_force_N=MEAN_FORCE_N,
            amplitude_N=AMPLITUDE_N,
            cycles=CYCLES,
            impedance=dict(M_s=base.impedance.mass, C_s=base.impedance.damping,
                           K_s=base.impedance.stiffness),
        ),
        wall_s={f"{r['controller']}_{r['kind']}": r["wall_s"] for r in records},
    )  # fmt: skip
    (out_dir / "bandwidth.json").write_text(json.dumps(result, indent=2) + "\n")
    plot_study(result, out_dir)
    return result


def plot_study(result: dict, out_dir: Path) -> list[Path]:
    """bandwidth_bode.png (|H| of both and the ideal law; the pulse responses) and
    bandwidth_impulse.png (the tool's motion under the push)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    curves = result["curves"]
    fig, (bode, pulse) = plt.subplots(1, 2, figsize=(14, 5.5))
    for name, colour in (("macro_micro", "tab:blue"), ("macro_only", "tab:orange")):
        c = curves[name]
        key = f"{name}_bandwidth_hz"
        bode.semilogx(
            c["frequency_hz"],
            20 * np.log10(c["magnitude"]),
            "o-",
            color=colour,
            label=f"{name}: -3 dB at {result[key]:.1f} Hz",
        )
        bode.axvline(result[key], color=colour, ls=":")
        d = result["disturbance"][name]
        pulse.plot(np.asarray(d["curve_t"]) * 1e3, d["curve_error_N"], color=colour, label=name)
    f = curves["macro_micro"]["frequency_hz"]
    bode.semilogx(f, 20 * np.log10(curves["ideal_impedance_magnitude"]), "k--", lw=1,
                  label="ideal impedance law, rigid tool")  # fmt: skip
    bode.axhline(-3.0, color="grey", lw=0.8)
    bode.set_xlabel("frequency of F_d, Hz")
    bode.set_ylabel("|F / F_d|, dB (true contact force)")
    bode.set_title(f"closed-loop force response, ratio {result['ratio']:.1f}x")
    bode.grid(True, which="both", alpha=0.3)
    bode.legend(fontsize=8)
    pulse.axvspan(0, PULSE_S * 1e3, color="grey", alpha=0.2, label=f"{PULSE_N:g} N pulse")
    pulse.set_xlabel("time after the pulse's start, ms")
    pulse.set_ylabel("F - F_d, N")
    pulse.set_title("disturbance rejection (force pulse on the tool, into the plate)")
    pulse.grid(True, alpha=0.3)
    pulse.legend(fontsize=8)
    fig.tight_layout()
    bode_path = out_dir / "bandwidth_bode.png"
    fig.savefig(bode_path, dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(7, 5))
    for name, record in result["impulse"].items():
        ax.plot(np.asarray(record["curve_t"]) * 1e3, np.asarray(record["curve_z_m"]) * 1e6,
                label=f"{name}: {record['effective_inertia_kg']:.3g} kg")  # fmt: skip
    ax.axvspan(0, PUSH_S * 1e3, color="grey", alpha=0.2, label=f"{PUSH_N:g} N push")
    ax.set_xlabel("time after the push, ms")
    ax.set_ylabel("tool tip z displacement, um")
    ax.set_title("impulse response: effective inertia at the tool = F T / dv")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    impulse_path = out_dir / "bandwidth_impulse.png"
    fig.savefig(impulse_path, dpi=110)
    plt.close(fig)
    return [bode_path, impulse_path]


def summary_text(result: dict) -> str:
    """The headline figures."""
    return (
        f"macro-micro bandwidth {result['macro_micro_bandwidth_hz']:.1f} Hz, macro-only "
        f"{result['macro_only_bandwidth_hz']:.2f} Hz, ratio {result['ratio']:.1f}x\n"
        f"effective tip inertia {result['effective_tip_inertia_kg']:.3f} kg (Khatib's bound, "
        f"the micro alone: {result['khatib_bound_kg']:.3f} kg; macro-only "
        f"{result['macro_only_tip_inertia_kg']:.2f} kg)"
    )
