"""The balancing helper on a hand-solvable case; the default partition; the CLI's JSON."""

import json

import pytest

from mm_drake.compute.balance import balance
from mm_drake.compute.costs import TaskCost
from mm_drake.compute.flops import OpCounts
from mm_drake.compute.partition import Task, default_tasks
from mm_drake.params import HardwareParams, ImpedanceParams, JointServoParams
from mm_drake.params.compute import ComputeConfig, ComputeUnitConfig, TaskAssignment
from mm_drake.params.macro_control import MacroIkParams, MacroTrajectoryParams
from mm_drake.params.planner import PlannerParams


def test_balance_finds_the_even_split():
    # Loads (1 flop-eq = 0.1 us, period 1 ms): 0.5, 0.4, 0.3, 0.2 (planner 0.1, alone).
    # Two control units: {0.5, 0.2} and {0.4, 0.3} give max 0.7, the optimum.
    units = [ComputeUnitConfig(name=n, peak_mflops=20.0, efficiency=0.5) for n in "pqr"]
    names = ["planner", "impedance_force", "impedance_position", "macro_ik", "joint_servos"]
    loads = [0.1, 0.5, 0.4, 0.3, 0.2]
    tasks = [
        Task(n, 1e-3, TaskCost(OpCounts(add=load * 1e4), 0.0, "hand"))
        for n, load in zip(names, loads, strict=True)
    ]
    config = ComputeConfig(
        units=units,
        assignment=[TaskAssignment(task=n, unit="p") for n in names],
        messages=[],
    )
    result = balance(tasks, config)
    assert result.max_utilisation == pytest.approx(0.7)
    where = {a.task: a.unit for a in result.assignment}
    assert where["planner"] == "p" and "p" not in {where[n] for n in names[1:]}
    assert where["impedance_force"] == where["joint_servos"]
    assert where["impedance_position"] == where["macro_ik"] != where["impedance_force"]


@pytest.fixture(scope="module")
def tasks():
    return default_tasks()


def test_default_rates_are_the_simulations(tasks):
    periods = {t.name: t.period for t in tasks}
    impedance, hardware = ImpedanceParams(), HardwareParams()
    assert periods["impedance_force"] == impedance.force_period
    assert periods["impedance_position"] == impedance.position_period
    assert periods["joint_servos"] == JointServoParams().period
    assert periods["macro_trajectory"] == MacroTrajectoryParams().period
    assert periods["macro_ik"] == MacroIkParams().period
    assert periods["planner"] == PlannerParams().period
    assert periods["adc_read"] == hardware.gauges.sample_period
    assert periods["micro_dac_write"] == hardware.dac.sample_period


def test_cli_json_shape(tmp_path, capsys):
    from mm_drake.cli import main

    assert main(["partition", "--json", "--out", str(tmp_path)]) == 0
    data = json.loads(capsys.readouterr().out)
    assert [u["name"] for u in data["units"]] == [u.name for u in ComputeConfig().units]
    assert all(0.0 <= u["utilisation"] <= 1.0 for u in data["units"])
    assert {t["name"] for t in data["tasks"]} >= {"planner", "impedance_force", "macro_ik"}
    assert (tmp_path / "partition_timeline.png").stat().st_size > 0
