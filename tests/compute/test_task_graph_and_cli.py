"""The task graph drives the partition (one message per port, words from the layouts), every
compute field is honoured, and ``mm-drake partition`` reports an infeasible partition by its
exit status."""

import json
import re

import pytest

from mm_drake import layouts
from mm_drake.cli import main
from mm_drake.compute import task_graph
from mm_drake.compute.partition import default_tasks, evaluate
from mm_drake.params.hardware import GAUGE_CHANNELS
from mm_drake.scenario import load_scenario


def test_every_message_is_one_port_with_the_words_of_its_layout():
    sizes = {
        "targets": layouts.PLANNER_TARGETS.size,
        "micro_sensors": 6,
        "force_reading": 10,
        "macro_sensors": 10,
        "position_group": layouts.POSITION_GROUP.size,
        "macro_state": layouts.MACRO_STATE.size,
        "macro_target": 6,
        "joint_target": 10,
        "x_i": 3,
        "xdd_ad": 3,
        "o_d": 3,
        "encoder_valid": 8,
        "velocity_valid": 8,
        "f_desired": 3,
        "mode": 1,
        "brake": 5,
    }
    for message in task_graph.MESSAGES:
        if message.port == "tau":
            assert message.words == {"micro_dac_write": 3, "macro_dac_write": 5}[message.receiver]
        elif message.port == "mode":
            assert message.words == 1
        else:
            assert message.words == sizes[message.port], message
    report = evaluate(default_tasks(), load_scenario("approach_slide_leave").compute)
    assert [(c.sender, c.receiver, c.port, c.words) for c in report.connections] == [
        (m.sender, m.receiver, m.port, m.words) for m in task_graph.MESSAGES
    ]


def test_periods_come_from_the_fields_the_task_graph_names():
    scenario = load_scenario(
        "approach_slide_leave",
        ["impedance.force_rate=1000.0", "impedance.position_rate=250.0"],
    )
    periods = {t.name: t.period for t in default_tasks(scenario)}
    assert periods["impedance_force"] == 1e-3
    assert periods["impedance_position"] == periods["macro_state"] == 4e-3
    assert periods == task_graph.periods(scenario)
    with pytest.raises(ValueError, match="nobody"):
        task_graph.task("nobody")


def test_io_word_time_of_the_scenario_is_charged():
    base = load_scenario("approach_slide_leave")
    slow = load_scenario("approach_slide_leave", ["compute.io_word_time=1e-6"])
    t0 = {t.name: t for t in default_tasks(base)}
    t1 = {t.name: t for t in default_tasks(slow)}
    # micro_sensor_read: two register reads per channel, 3 channels.
    extra = 6 * (1e-6 - base.compute.io_word_time)
    assert t1["micro_sensor_read"].cost.io_time - t0["micro_sensor_read"].cost.io_time == (
        pytest.approx(extra)
    )
    r0, r1 = evaluate(list(t0.values()), base.compute), evaluate(list(t1.values()), slow.compute)
    assert r1.execution["micro_sensor_read"] - r0.execution["micro_sensor_read"] == (
        pytest.approx(extra)
    )


def test_the_ad_conversion_is_the_force_readings_age_not_cpu_time():
    base = load_scenario("approach_slide_leave")
    slow = load_scenario("approach_slide_leave", ["hardware.gauges.conversion_time=6e-6"])
    a0 = {t.name: t for t in default_tasks(base)}["adc_read"]
    a1 = {t.name: t for t in default_tasks(slow)}["adc_read"]
    assert a1.cost == a0.cost
    assert a0.sample_age == pytest.approx(GAUGE_CHANNELS * 3e-6)
    assert a1.sample_age == pytest.approx(GAUGE_CHANNELS * 6e-6)
    report = evaluate(default_tasks(slow), slow.compute)
    (force,) = [
        c for c in report.connections if (c.sender, c.receiver) == ("adc_read", "impedance_force")
    ]
    assert force.age == pytest.approx(force.latency + GAUGE_CHANNELS * 6e-6)
    with pytest.raises(ValueError, match="adc_channel_time"):
        load_scenario("approach_slide_leave", ["compute.adc_channel_time=3e-6"])


def test_cli_set_and_exit_status_of_an_infeasible_partition(tmp_path, capsys):
    out = str(tmp_path)
    assert main(["partition", "--json", "--set", "compute.io_word_time=2e-7", "--out", out]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["feasible"]
    assert main(["partition", "--json", "--set", "compute.max_utilisation=0.5", "--out", out]) == 2
    captured = capsys.readouterr()
    assert not json.loads(captured.out)["feasible"]
    (line,) = captured.err.strip().splitlines()
    assert re.fullmatch(
        r"mm-drake: error: partition infeasible: unit\d is loaded [\d.]+ %, [\d.]+ % above "
        r"compute\.max_utilisation = 50\.0 %(; .*)?",
        line,
    ), line
    assert not list(tmp_path.iterdir())
