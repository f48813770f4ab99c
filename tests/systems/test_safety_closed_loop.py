"""The safety monitor in the whole diagram: three faults that, without it, drive the contact
force far above the micro's 29.4 N payload (paper §1) now keep it below, on a shortened
approach_slide_leave (0.3 s approach, 0.2 s press, a 30 mm slide) with the fault in the slide
at 0.6 s. Without the monitor these runs reach 289 N (encoder), 59 N (gauge re-strike) and
249 N (pull-off return) within 0.6 s of the onset."""

import numpy as np

from mm_drake.dynamics.safety_law import (
    MODE_HOLD,
    MODE_RETREAT,
    MODE_RUN,
    REASON_GAUGE_NEEDED,
    REASON_MACRO_ENCODER,
)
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


def test_shoulder_encoder_dropout_holds_the_macro_and_retreats():
    log, t, peak = run("hardware.encoder.dropouts=[{channel: 1, start: 0.6}]", duration=1.2)
    when, mode, reason = first_change(log, t)
    assert (mode, reason) == (MODE_HOLD, REASON_MACRO_ENCODER)
    assert when - ONSET <= 2e-3
    assert peak < PAYLOAD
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
