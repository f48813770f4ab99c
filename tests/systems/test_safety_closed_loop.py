"""The safety monitor in the whole diagram: three faults that, without it, drive the contact
force far above the micro's 29.4 N payload (paper §1) now keep it below, on a shortened
approach_slide_leave (0.3 s approach, 0.2 s press, a 30 mm slide) with the fault in the slide
at 0.6 s. Without the monitor these runs reach 289 N (encoder), 59 N (gauge re-strike) and
249 N (pull-off return) within 0.6 s of the onset; the encoder case is held on the
shoulder's holding brake to 3 s after the onset."""

import numpy as np

from mm_drake.dynamics.safety_law import (
    MODE_HOLD,
    MODE_RETREAT,
    MODE_RUN,
    REASON_GAUGE_DEGRADED,
    REASON_GAUGE_NEEDED,
    REASON_MACRO_ENCODER,
)
from mm_drake.params import BrakeParams
from mm_drake.run import safety_summary, simulate
from mm_drake.scenario import load_scenario

ONSET = 0.6
PAYLOAD = 29.4
SHORT_TASK = (
    "task.start_hold_s=0.02",
    "task.approach_s=0.3",
    "task.press_s=0.2",
    "task.path_uv=[[0.0, 0.0], [0.03, 0.0]]",
    "task.ramp_s=0.05",
    "task.leave_s=0.1",
)


def run(*overrides: str, duration: float):
    scenario = load_scenario(
        "approach_slide_leave", [*SHORT_TASK, f"duration_s={duration}", *overrides]
    )
    log, _ = simulate(scenario, progress=False)
    t = log["t"]
    force = np.linalg.norm(log["contact_force_W"], axis=1)
    after = t >= ONSET
    assert force[~after].max() > 5.0  # in contact before the onset
    assert np.all(np.isfinite(log["positions"]))
    return log, t, force[after].max()


def first_change(log, t):
    changed = np.flatnonzero(log["safety_mode"] != MODE_RUN)
    return t[changed[0]], int(log["safety_mode"][changed[0]]), int(log["safety_reason"][changed[0]])


def test_shoulder_encoder_dropout_holds_the_macro_on_its_brake_and_retreats():
    """3 s after the onset. Without the brake the blind shoulder slowly falls (its D/A holds
    its last torque, the gears are back-drivable): the macro's tip dropped 33 mm and the tool
    struck the plate again, 54.6 N at 1.48 s. With it, the force after the onset never
    exceeds the 10.7 N before it and the macro's tip drops 0.46 mm."""
    log, t, peak = run("hardware.encoder.dropouts=[{channel: 1, start: 0.6}]", duration=ONSET + 3.0)
    when, mode, reason = first_change(log, t)
    assert (mode, reason) == (MODE_HOLD, REASON_MACRO_ENCODER)
    assert when - ONSET <= 2e-3
    assert t[-1] >= ONSET + 3.0 - 1e-9
    assert peak < PAYLOAD  # to the end of the run
    # The shoulder's brake only, engaged engage_time after the hold (plus the wire's latency).
    braked = np.flatnonzero(log["brake"].any(axis=1))
    assert np.all(log["brake"][braked[0] :] == [0.0, 1.0, 0.0, 0.0, 0.0])
    assert t[braked[0]] - when <= BrakeParams().engage_time + 2e-3
    onset = np.searchsorted(t, ONSET)
    drop = log["x_a_W"][onset, 2] - log["x_a_W"][onset:, 2].min()
    assert drop < 1.0e-3  # 0.46 mm measured
    summary = safety_summary(log)
    assert summary["events"][0]["kind"] == "macro_encoder"
    assert summary["events"][0]["source"] == "encoder 1 (macro joint 2)"
    assert summary["final_mode"] == "hold"


def test_short_gauge_fault_retreats_and_resumes_without_a_strike():
    log, t, peak = run(
        "hardware.gauges.faults=[{channel: 2, kind: stuck, start: 0.6, end: 0.65}]",
        duration=1.0,
    )
    when, mode, reason = first_change(log, t)
    assert (mode, reason) == (MODE_RETREAT, REASON_GAUGE_NEEDED)
    assert when - ONSET <= 2e-3
    assert peak < PAYLOAD
    kinds = [event["kind"] for event in safety_summary(log)["events"]]
    assert kinds == ["gauge_needed", "cleared"]


def test_pull_off_does_not_strike_on_the_return():
    """60 N away from the plate (+z_W) for 50 ms: the tool leaves the surface."""
    log, t, peak = run(
        "disturbance.force_W=[0.0, 0.0, 60.0]",
        f"disturbance.start_s={ONSET}",
        "disturbance.duration_s=0.05",
        duration=1.0,
    )
    when, mode, _ = first_change(log, t)
    assert mode == MODE_RETREAT
    assert when - ONSET <= 2e-3
    assert peak < PAYLOAD


def test_a_bad_f_x_gauge_degrades_its_axis_and_the_task_goes_on():
    """Without the monitor's per-axis degradation the law dropped to its safe torque and the
    tool left the plate (0 N); now the slide keeps pressing at F_d = 10 N."""
    log, t, peak = run("hardware.gauges.faults=[{channel: 0, kind: nan, start: 0.6}]", duration=1.0)
    assert np.all(log["safety_mode"] == MODE_RUN)
    degraded = log["safety_reason"][t >= ONSET + 2e-3]
    assert np.all(degraded == REASON_GAUGE_DEGRADED)
    assert np.all(log["safety_source"][t >= ONSET + 2e-3] == 0)
    normal = -np.einsum("ij,ij->i", log["contact_force_W"], log["o_d"])
    sliding = (t >= 0.7) & (t <= 0.9)
    assert np.abs(normal[sliding] - 10.0).max() < 2.0
    assert peak < PAYLOAD
    (event,) = safety_summary(log)["events"]
    assert (event["kind"], event["source"], event["reaction"]) == (
        "gauge_degraded",
        "gauge f_x",
        "degraded_axis",
    )
