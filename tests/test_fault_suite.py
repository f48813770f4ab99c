"""The fault suite: every row of ``mm_drake.faults.FAULTS`` injected mid-slide on
approach_slide_leave, the short table in ``make test``, the full one in ``make test-slow``.

After each fault's onset: the contact force stays within the micro's 29.4 N capacity (plus a
push the fault itself presses into the surface, by its own size), nothing is NaN, the safety
monitor reports the fault within the row's stated time (``FaultCase.detect_within_s``; a fault
the hardware cannot show is expected to stay unreported; a D/A or amplifier fault counts from
the instant it is observable, ``faults.OBSERVABLE_FACTOR``, and one that never is need not be
reported), the run's outcome is the row's expected one, and the fault did change the run (its
force trace leaves the reference's)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mm_drake.cli import main
from mm_drake.faults import (
    FAULTS,
    MOTION_DETECTION_S,
    OBSERVABLE_FACTOR,
    case,
    fault_names,
    run_fault,
)


def _params(slow: bool):
    marks = [pytest.mark.slow] if slow else []
    return [pytest.param(name, marks=marks) for name in fault_names()]


@pytest.fixture(scope="module")
def quick_reference():
    return run_fault(None, quick=True)


@pytest.fixture(scope="module")
def full_reference():
    return run_fault(None, quick=False)


def check(entry: dict, log: dict, reference: tuple[dict, dict]) -> None:
    ref_entry, ref_log = reference
    assert ref_entry["within_limit"] and ref_entry["finite"], ref_entry
    assert entry["finite"], entry
    assert entry["within_limit"], (
        f"{entry['name']}: peak {entry['peak_force_N']:.2f} N > {entry['limit_N']} N"
    )
    # The table's own verdict (``faults.evaluate``): no event where none is expected, else one
    # within the bound (to 1 ns: the times are differences of floats on the 1 ms log grid).
    assert entry["detected_in_time"], entry
    assert entry["outcome_as_expected"], entry
    # The fault changed the run: after the onset the force differs from the reference's.
    after = log["t"] >= entry["onset_s"]
    force = np.linalg.norm(log["contact_force_W"], axis=1)
    ref_force = np.linalg.norm(ref_log["contact_force_W"], axis=1)
    assert not np.array_equal(force[after], ref_force[after]), entry["name"]


@pytest.mark.parametrize("name", _params(slow=False))
def test_fault_quick(name, quick_reference):
    entry, log = run_fault(case(name), quick=True)
    check(entry, log, quick_reference)


@pytest.mark.parametrize("name", _params(slow=True))
def test_fault_full(name, full_reference):
    entry, log = run_fault(case(name), quick=False)
    check(entry, log, full_reference)


def test_the_table_covers_the_faults():
    assert len(FAULTS) >= 14
    fields = " ".join(" ".join(row.overrides(_timing())) for row in FAULTS)
    for field in (
        "hardware.encoder.dropouts",
        "hardware.encoder.glitches",
        "hardware.velocity.dropouts",
        "hardware.gauges.faults",
        "hardware.gauges.drifts",
        "hardware.dac.faults",
        "hardware.dac.amplifier_off",
        "compute.overruns",
        "disturbance.force_W",
        "robot.workpiece.hole",
        "robot.workpiece.step",
    ):
        assert field in fields, field
    assert "unit: unit2" in fields and "unit: unit3" in fields  # the force loop's, the macro's


def _timing():
    from mm_drake.faults import Timing

    return Timing(onset=1.0, u_onset=0.0, speed=0.05)


def test_faults_command_writes_the_table(tmp_path, capsys):
    out = tmp_path / "table"
    main(["faults", "--out", str(out), "--quick", "--only", "gauge_fx_nan"])
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("reference") and lines[1].startswith("gauge_fx_nan")
    data = json.loads((out / "faults.json").read_text())
    assert [e["name"] for e in data["faults"]] == ["reference", "gauge_fx_nan"]
    row = data["faults"][1]
    assert row["fields"] == ["hardware.gauges.faults=[{channel: 0, kind: nan, start: 1.45}]"]
    for key in ("onset_s", "peak_force_N", "within_limit", "detection_s", "outcome", "expected"):
        assert key in row
    assert (out / "faults.png").stat().st_size > 10_000


def _actuator_log(missing_at: float | None, detected_at: float | None):
    """A synthetic 1 ms log of micro arm 2's D/A (channel 6) sent 0.1 N*m, its amplifier dead
    (applied 0) from ``missing_at`` (None: healthy throughout, the command 0.01 N*m below the
    observable level), and a summary whose stop event is at ``detected_at``."""
    t = np.arange(0.0, 1.0, 1e-3)
    command = np.zeros((t.size, 3))
    command[:, 1] = 0.1 if missing_at is not None else 0.01
    applied = command.copy()
    if missing_at is not None:
        applied[t >= missing_at - 1e-9, 1] = 0.0
    else:
        applied[t >= 0.2 - 1e-9, 1] = 0.0  # dead, but what it misses stays below the level
    log = dict(
        t=t,
        contact_force_W=np.tile([0.0, 0.0, 10.0], (t.size, 1)),
        tau_command_micro=command,
        tau_micro=applied,
        tau_command_macro=np.zeros((t.size, 5)),
        tau_macro=np.zeros((t.size, 5)),
    )
    events = (
        [] if detected_at is None else [dict(t=detected_at, kind="micro_stuck", reaction="stop")]
    )
    final = "run" if detected_at is None else "stop"
    return log, dict(safety=dict(events=events, final_mode=final))


@pytest.mark.parametrize(
    "missing_at, detected_at, in_time, as_expected",
    [
        (0.3, 0.3 + MOTION_DETECTION_S, True, True),  # on the bound from observability
        (0.3, 0.3 + MOTION_DETECTION_S + 0.002, False, True),  # 2 ms late
        (0.3, None, False, False),  # observable, never reported
        (None, None, True, True),  # never observable: carrying on is right
        (None, 0.5, True, True),  # ... and so is a stop
    ],
)
def test_actuator_rows_count_from_observability(missing_at, detected_at, in_time, as_expected):
    from mm_drake.faults import evaluate
    from mm_drake.scenario import load_scenario

    row = case("amplifier_off")
    scenario = load_scenario("approach_slide_leave")
    log, summary = _actuator_log(missing_at, detected_at)
    entry = evaluate(row, scenario, log, summary, onset=0.2)
    # The missing torque: the command's D/A code times its LSB (2.44e-3 N*m) where applied 0.
    lsb = 2.44140625e-3
    expected_peak = (np.floor(0.1 / lsb + 0.5) if missing_at is not None else 4.0) * lsb
    assert entry["missing_torque_peak_Nm"] == pytest.approx(expected_peak, abs=1e-12)
    level = OBSERVABLE_FACTOR * scenario.safety.stuck_torque
    assert entry["observable_torque_Nm"] == level
    if missing_at is None:
        assert entry["observable_s"] is None
    else:
        assert entry["observable_s"] == pytest.approx(missing_at - 0.2, abs=1e-9)
        assert entry["detected_in_time_from_onset"] == (
            detected_at is not None and detected_at - 0.2 <= MOTION_DETECTION_S + 1e-9
        )
    assert entry["detected_in_time"] == in_time
    assert entry["outcome_as_expected"] == as_expected
