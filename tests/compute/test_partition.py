"""Utilisation, response-time and latency arithmetic against hand-computed cases."""

import dataclasses
import math

import pytest

from mm_drake.compute.costs import TaskCost
from mm_drake.compute.flops import OpCounts
from mm_drake.compute.partition import (
    Job,
    Task,
    analyse,
    evaluate,
    hyperperiod,
    response_times,
    simulate_schedule,
)
from mm_drake.compute.task_graph import Message
from mm_drake.layouts import Layout
from mm_drake.params.compute import ComputeConfig, ComputeUnitConfig, TaskAssignment

# 1 flop-eq takes 1 / (10 MFLOPS * 0.5) = 0.2 us on these units.
UNITS = [ComputeUnitConfig(name=n, peak_mflops=10.0, efficiency=0.5) for n in ("a", "b")]


def _task(name: str, period: float, adds: float, io: float = 0.0) -> Task:
    return Task(name, period, TaskCost(OpCounts(add=adds), io, "hand"))


def _config(assignment: dict[str, str]) -> ComputeConfig:
    return ComputeConfig(
        units=list(UNITS),
        assignment=[TaskAssignment(task=t, unit=u) for t, u in assignment.items()],
    )


def _messages(*triples) -> list[Message]:
    return [Message(s, r, "m", Layout("m", data=w)) for s, r, w in triples]


def test_utilisation_response_and_latency_by_hand():
    # planner: 1000 flop = 200 us every 1 ms; impedance_force: 250 flop = 50 us + 10 us I/O
    # every 0.25 ms; macro_ik: 2500 flop = 500 us every 5 ms, all on unit a except planner.
    tasks = [
        _task("planner", 1e-3, 1000.0),
        _task("impedance_force", 0.25e-3, 250.0, io=10e-6),
        _task("macro_ik", 5e-3, 2500.0),
    ]
    config = _config({"planner": "b", "impedance_force": "a", "macro_ik": "a"})
    messages = _messages(("planner", "impedance_force", 10), ("impedance_force", "macro_ik", 3))
    report = analyse(tasks, config, messages)
    write = 3e-6 + 10 * 0.18e-6  # 4.8 us, charged to the planner and read on unit a
    c_planner = 200e-6 + write
    c_force = 60e-6
    c_ik = 500e-6
    units = {u.name: u for u in report.units}
    assert units["b"].utilisation == pytest.approx(c_planner / 1e-3)
    u_a = write / 1e-3 + c_force / 0.25e-3 + c_ik / 5e-3
    assert units["a"].utilisation == pytest.approx(u_a)
    # Response times on a: the mailbox interrupt first (4.8 us), then force, then IK:
    # R_force = 60 + 4.8 = 64.8 us; R_ik = 500 + ceil(R/250us) 60 + ceil(R/1ms) 4.8 ->
    # 500 + 3*60 + 1*4.8 = 684.8 -> ceil(684.8/250) = 3, ceil(684.8/1000) = 1: fixed point.
    jobs = {j.name: j for j in units["a"].jobs}
    assert jobs["impedance_force"].response == pytest.approx(c_force + write)
    assert jobs["macro_ik"].response == pytest.approx(c_ik + 3 * c_force + write)
    # Latency planner -> force (other unit) = R_planner + R_read = c_planner + write.
    assert report.delays[("planner", "impedance_force")] == pytest.approx(c_planner + write)
    # Same unit: latency = R_sender.
    assert report.delays[("impedance_force", "macro_ik")] == pytest.approx(c_force + write)
    assert report.periods == {"planner": 1e-3, "impedance_force": 0.25e-3, "macro_ik": 5e-3}


def test_overloaded_unit_is_refused_with_its_name_and_excess():
    tasks = [_task("planner", 1e-3, 100.0), _task("impedance_force", 1e-3, 6000.0)]
    config = _config({"planner": "a", "impedance_force": "b"})
    with pytest.raises(ValueError, match=r"b is over by 20\.0 %"):
        analyse(tasks, config, [])
    assert not evaluate(tasks, config, []).feasible


def test_unit_above_max_utilisation_is_refused_with_its_name_and_excess():
    # b: 3750 flop = 750 us every 1 ms, U = 0.75: schedulable, but above the 0.7 limit.
    tasks = [_task("planner", 1e-3, 100.0), _task("impedance_force", 1e-3, 3750.0)]
    config = _config({"planner": "a", "impedance_force": "b"})
    with pytest.raises(ValueError, match=r"b is loaded 75\.0 %, 5\.0 % above"):
        analyse(tasks, config, [])
    relaxed = dataclasses.replace(config, max_utilisation=0.8)
    assert analyse(tasks, relaxed, []).units[1].utilisation == pytest.approx(0.75)


def test_deadline_miss_below_full_load_is_refused():
    # C = 1 ms every 2 ms and 2.4 ms every 5 ms: U = 0.98 < 1, but the RTA iterates
    # 2.4 -> 3.4 -> 4.4 -> 5.4 ms > 5 ms: a miss by at least 0.4 ms.
    tasks = [_task("planner", 2e-3, 5000.0), _task("macro_ik", 5e-3, 12000.0)]
    config = _config({"planner": "a", "macro_ik": "a"})
    with pytest.raises(
        ValueError, match=r"a: macro_ik misses its period 5000\.0 us by at least 400\.0 us"
    ):
        analyse(tasks, config)


def test_unassigned_task_and_unknown_unit_are_refused():
    tasks = [_task("planner", 1e-3, 10.0), _task("macro_ik", 1e-3, 10.0)]
    with pytest.raises(ValueError, match="macro_ik"):
        evaluate(tasks, _config({"planner": "a"}))
    with pytest.raises(ValueError, match=r"assignment\[0\]\.unit"):
        evaluate(tasks, _config({"planner": "z", "macro_ik": "a"}))


def test_response_times_match_a_simulated_schedule():
    jobs = [
        Job("isr", 0.25e-3, 5e-6, 0, True),
        Job("fast", 0.25e-3, 80e-6, 1, False),
        Job("mid", 1e-3, 200e-6, 2, False),
        Job("slow", 5e-3, 900e-6, 3, False),
    ]
    analytic = response_times(jobs)
    segments = simulate_schedule(jobs, 5e-3)
    for job, r in zip(jobs, analytic, strict=True):
        finish = max(end for name, _, end in segments if name == job.name and end <= r + 1e-9)
        # The first job (released at the critical instant 0) finishes at the analytic bound.
        assert finish == pytest.approx(r, abs=5e-9)
    assert hyperperiod([0.25e-3, 1e-3, 2e-3, 5e-3]) == pytest.approx(10e-3)
    assert math.isclose(sum(e - s for _, s, e in segments), 20 * 85e-6 + 5 * 200e-6 + 900e-6)
