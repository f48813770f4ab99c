"""The partition study's cases (consistent, valid overrides per rate) and its latency knob
(ComputeConfig.extra_latency in the partition report, the CLI and the simulated signals)."""

import dataclasses
import json
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from mm_drake.cli import main
from mm_drake.compute.apply import connect_with_latency, wire_delays
from mm_drake.compute.costs import TaskCost
from mm_drake.compute.flops import OpCounts
from mm_drake.compute.partition import Task, analyse, default_tasks, evaluate
from mm_drake.compute.report import summary, table
from mm_drake.compute.task_graph import Message
from mm_drake.hardware.delay import TransportDelay
from mm_drake.layouts import Layout
from mm_drake.params.compute import (
    ComputeConfig,
    ComputeUnitConfig,
    TaskAssignment,
)
from mm_drake.params.hardware import VelocityParams
from mm_drake.scenario import load_scenario
from mm_drake.studies.partition import (
    DEFAULT_RATES,
    bracket,
    case_scenario,
    make_case,
    partition_summary,
    velocity_threshold,
)
from mm_drake.studies.partition import _refine_latencies as refine_latencies
from mm_drake.studies.partition import _refine_rates as refine_rates

BASE_STEP = 5e-4  # approach_slide_leave's plant step, s


def _check_consistent(case, rate):
    scenario = case_scenario(case)
    hardware = scenario.hardware
    period = 1.0 / rate
    assert scenario.impedance.force_period == pytest.approx(period, rel=1e-12)
    assert scenario.impedance.position_period == pytest.approx(4.0 * period, rel=1e-12)
    for sensor in (hardware.encoder, hardware.velocity, hardware.gauges, hardware.dac):
        assert sensor.sample_period == pytest.approx(period, rel=1e-12)
    assert scenario.time_step == pytest.approx(min(BASE_STEP, period), rel=1e-12)
    assert hardware.gauges.input_period == scenario.time_step
    steps = period / scenario.time_step
    assert steps == pytest.approx(round(steps), rel=1e-9)
    assert scenario.macro_control.servo.period >= period * (1.0 - 1e-12)
    assert scenario.macro_control.servo.period >= 1e-3
    # The partition's periods are the ones the simulation uses.
    periods = {task.name: task.period for task in default_tasks(scenario)}
    assert periods["impedance_force"] == pytest.approx(period, rel=1e-12)
    assert periods["adc_read"] == pytest.approx(period, rel=1e-12)
    assert periods["micro_dac_write"] == pytest.approx(period, rel=1e-12)
    return scenario


@pytest.mark.parametrize("rate", DEFAULT_RATES)
def test_each_default_rate_is_consistent_and_valid(rate):
    _check_consistent(make_case("rate", rate), rate)


@given(k=st.integers(min_value=1, max_value=40))
def test_rates_on_the_plant_step_grid_are_consistent(k):
    rate = 1.0 / (k * BASE_STEP)
    _check_consistent(make_case("rate", rate), rate)


def test_velocity_threshold_follows_its_derivation():
    # VelocityParams' documented value at its 0.5 ms read and 100 kHz clock.
    params = VelocityParams()
    assert velocity_threshold(params.timer_clock, 5e-4) == params.threshold
    # sqrt(1e5 * T): 5 (0.25 ms), 10 (1 ms), 14.14 (2 ms), 20 (4 ms).
    for period, expected in ((2.5e-4, 5.5), (1e-3, 10.5), (2e-3, 14.5), (4e-3, 20.5)):
        assert velocity_threshold(1e5, period) == expected


def test_4khz_runs_the_plant_at_a_quarter_millisecond_and_the_control_run_too():
    assert case_scenario(make_case("rate", 4000.0)).time_step == 2.5e-4
    control = make_case("rate", 2000.0, plant_step=2.5e-4)
    scenario = case_scenario(control)
    assert scenario.time_step == 2.5e-4
    assert scenario.hardware.gauges.sample_period == 5e-4


def test_bad_cases_are_refused_with_the_field():
    with pytest.raises(ValueError, match="force_rate = 1500.0 Hz"):
        make_case("rate", 1500.0)  # 0.667 ms is not a whole number of 0.5 ms steps
    with pytest.raises(ValueError, match="force_rate"):
        make_case("rate", math.nan)
    with pytest.raises(ValueError, match="extra_latency"):
        make_case("latency", 2000.0, extra_latency=-1e-3)
    with pytest.raises(ValueError, match="partition"):
        make_case("latency", 2000.0, partition="nowhere")
    with pytest.raises(ValueError, match="compute.extra_latency"):
        load_scenario("approach_slide_leave", ["compute.extra_latency=-0.001"])


def test_4khz_is_beyond_the_c31s_and_the_remote_gauges_cross_units():
    # The force update (exact kinematics), its sensor reads, the safety monitor and the D/A
    # write every 250 us load unit 2 on its C31 above the 70 % limit (mm-drake partition).
    summary_4k = partition_summary(make_case("rate", 4000.0))
    assert not summary_4k["feasible"]
    assert summary_4k["violations"][0].startswith("unit2 is ")
    assert "above compute.max_utilisation = 70.0 %" in summary_4k["violations"][0]
    paper = partition_summary(make_case("latency", 2000.0, extra_latency=2e-3))
    remote = partition_summary(
        make_case("latency", 2000.0, extra_latency=2e-3, partition="gauges_remote")
    )
    # Paper: the gauges are read on the force group's unit (no extra); remote: 2 ms more.
    assert paper["latency_into_force_group_s"]["adc_read"] < 1e-4
    assert remote["latency_into_force_group_s"]["adc_read"] > 2e-3
    units = {
        a.task: a.unit
        for a in case_scenario(
            make_case("latency", 2000.0, partition="gauges_remote")
        ).compute.assignment
    }
    assert units["adc_read"] == "unit3" and units["impedance_force"] == "unit2"


def test_bracket_and_refinement_by_hand():
    # Rates: stable down to 500, unstable at 250 and below (walk from the high end).
    assert bracket([4000, 2000, 1000, 500, 250, 125], [1, 1, 1, 1, 0, 0], unstable_above=False) == (
        dict(last_stable=500, first_unstable=250)
    )
    # Latencies: stable up to 5 ms; an isolated stable point after the first failure is ignored.
    assert bracket([0, 1, 5, 10, 20], [1, 1, 1, 0, 1], unstable_above=True) == (
        dict(last_stable=5, first_unstable=10)
    )
    assert bracket([0, 1], [1, 1], unstable_above=True) == dict(last_stable=1, first_unstable=None)
    # Between 500 Hz (k = 4 steps of 0.5 ms) and 250 Hz (k = 8): k = 5 and 6 (geometric thirds
    # 4^(2/3) 8^(1/3) = 5.04, 4^(1/3) 8^(2/3) = 6.35).
    assert refine_rates(250.0, 500.0, 5e-4) == pytest.approx([400.0, 1.0 / 3e-3])
    assert refine_rates(1000.0, 2000.0, 5e-4) == []
    assert refine_latencies(0.0, 3e-3) == pytest.approx([1e-3, 2e-3])
    assert refine_latencies(1e-3, 8e-3) == pytest.approx([2e-3, 4e-3])


# --- the knob in the partition report --------------------------------------------------------


def test_extra_latency_is_added_to_every_cross_unit_connection_only():
    scenario = load_scenario("approach_slide_leave")
    tasks = default_tasks(scenario)
    extra = 3.7e-3
    config = dataclasses.replace(scenario.compute, extra_latency=extra)
    base, late = evaluate(tasks, scenario.compute), evaluate(tasks, config)
    assert late.feasible
    crossing = 0
    for before, after in zip(base.connections, late.connections, strict=True):
        expected = before.latency + (extra if before.crosses_units else 0.0)
        assert after.latency == pytest.approx(expected, abs=1e-12)
        crossing += before.crosses_units
    assert crossing >= 10
    assert [u.utilisation for u in late.units] == [u.utilisation for u in base.units]
    # The table and the JSON report the latency with the extra.
    lines = {line[:40].strip(): line for line in table(late, config).splitlines()}
    row = lines["planner -> impedance_force"]
    assert row.split()[3:6] == ["targets", "18", "unit1>unit2"]
    planner_force = next(
        c for c in base.connections if (c.sender, c.receiver) == ("planner", "impedance_force")
    )
    latency_us = float(row.split()[6])
    assert latency_us == pytest.approx((planner_force.latency + extra) * 1e6, abs=0.1)
    assert row.split()[8] == "built"
    connections = summary(late, config)["connections"]
    latency = {(c["sender"], c["receiver"]): c["latency_s"] for c in connections}
    assert latency[("planner", "impedance_force")] == pytest.approx(planner_force.latency + extra)
    assert latency[("adc_read", "impedance_force")] == pytest.approx(
        next(c.latency for c in base.connections if c.sender == "adc_read")
    )


def test_partition_cli_reports_the_extra_latency(tmp_path, capsys):
    reports = {}
    for extra in (0.0, 0.002):
        path = tmp_path / f"late_{extra}.yaml"
        path.write_text(
            "description: approach_slide_leave with more latency between units\n"
            "robot:\n  workpiece: {kind: flat_plate}\n"
            f"compute:\n  extra_latency: {extra}\n"
        )
        assert main(["partition", str(path), "--json", "--out", str(tmp_path)]) == 0
        reports[extra] = json.loads(capsys.readouterr().out)
    base, late = reports[0.0], reports[0.002]
    assert [u["utilisation"] for u in late["units"]] == [u["utilisation"] for u in base["units"]]
    for before, after in zip(base["connections"], late["connections"], strict=True):
        crosses = before["sender_unit"] != before["receiver_unit"]
        assert after["latency_s"] == pytest.approx(
            before["latency_s"] + (2e-3 if crosses else 0.0), abs=1e-12
        )


# --- the knob in the simulated signals -------------------------------------------------------


class _Counter(LeafSystem):
    """Output k on [k T, (k + 1) T): a task sampled at T."""

    def __init__(self, period):
        super().__init__()
        self._period = period
        state = self.DeclareDiscreteState(1)
        self.DeclareStateOutputPort("y", state)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._tick)

    def _tick(self, context, state):
        state.get_mutable_vector(0).SetAtIndex(0, round(context.get_time() / self._period))


class _Reader(LeafSystem):
    def __init__(self):
        super().__init__()
        self.DeclareVectorInputPort("u", 1)


def _two_unit_report(extra):
    # 1 flop-eq = 1 / (20 MFLOPS * 0.5) = 0.1 us. The planner alone on unit "p": 2000 flops =
    # 200 us per 1 ms plus writing 5 words (3 + 5 * 0.18 = 3.9 us): R_planner = 203.9 us. The
    # force task on unit "f" reads the message in the highest-priority interrupt: R_read =
    # 3.9 us. L = 203.9 + 3.9 + extra (hand computed).
    units = [ComputeUnitConfig(name=n, peak_mflops=20.0, efficiency=0.5) for n in ("p", "f")]
    tasks = [
        Task("planner", 1e-3, TaskCost(OpCounts(add=2000.0), 0.0, "hand")),
        Task("impedance_force", 2.5e-4, TaskCost(OpCounts(mul=500.0), 0.0, "hand")),
    ]
    config = ComputeConfig(
        units=units,
        assignment=[
            TaskAssignment(task="planner", unit="p"),
            TaskAssignment(task="impedance_force", unit="f"),
        ],
        extra_latency=extra,
    )
    messages = [Message("planner", "impedance_force", "targets", Layout("m", data=5))]
    return analyse(tasks, config, messages)


def _value_seen(report, times):
    builder = DiagramBuilder()
    counter = builder.AddSystem(_Counter(1e-3))
    reader = builder.AddSystem(_Reader())
    delay = connect_with_latency(
        builder,
        report,
        "planner",
        "impedance_force",
        counter.get_output_port(),
        reader.get_input_port(),
        exact=True,
    )
    simulator = Simulator(builder.Build())
    simulator.Initialize()
    seen = []
    for t in times:
        simulator.AdvanceTo(t)
        context = delay.GetMyContextFromRoot(simulator.get_context())
        seen.append(delay.get_output_port().Eval(context)[0])
    return np.array(seen)


@pytest.mark.parametrize("extra", [0.0, 4.5e-4, 1.5e-3, 3.25e-3])
def test_signal_crossing_two_units_is_late_by_latency_plus_extra(extra):
    report = _two_unit_report(extra)
    latency = 203.9e-6 + 3.9e-6 + extra
    assert wire_delays(report)[("planner", "impedance_force")].latency == pytest.approx(latency)
    ticks = np.arange(1, 6) * 1e-3
    before = _value_seen(report, ticks + latency - 10e-6)
    after = _value_seen(report, ticks + latency + 10e-6)
    np.testing.assert_array_equal(before, np.arange(0, 5))
    np.testing.assert_array_equal(after, np.arange(1, 6))


def test_full_diagram_puts_the_extra_on_the_force_feedback_wire():
    from mm_drake.diagram import build_diagram

    extra = 2e-3
    case = make_case("latency", 2000.0, extra_latency=extra, partition="gauges_remote")
    scenario = case_scenario(case)
    robot = build_diagram(scenario)
    latency = robot.partition.delays[("adc_read", "impedance_force")]
    block = robot.diagram.GetSubsystemByName("delay_adc_read_impedance_force_force_reading")
    assert isinstance(block, TransportDelay)
    # TransportDelay(L' - T, T), T = 0.5 ms: whole periods m and remainder r of L' - T, L' the
    # middle of L's interval of the gcd of the sender's and receiver's periods (0.5 ms).
    period = scenario.hardware.gauges.sample_period
    hold_latency = (np.floor(latency / period) + 0.5) * period
    assert block.steps * period + block.remainder == pytest.approx(hold_latency - period, abs=1e-12)
    assert latency > extra
    paper = build_diagram(case_scenario(make_case("latency", 2000.0, extra_latency=extra)))
    names = {s.get_name() for s in paper.diagram.GetSystems()}
    assert "delay_adc_read_impedance_force_force_reading" not in names
    assert "delay_macro_state_impedance_force_macro_state" in names
