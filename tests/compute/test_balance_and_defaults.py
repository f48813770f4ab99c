"""The balancing helper on a hand-solvable case; the default partition; the CLI's JSON."""

import dataclasses
import json

import numpy as np
import pytest

from mm_drake.compute import costs
from mm_drake.compute.balance import balance
from mm_drake.compute.costs import TaskCost
from mm_drake.compute.flops import OpCounts
from mm_drake.compute.partition import Task, default_tasks, evaluate
from mm_drake.params import HardwareParams, ImpedanceParams, JointServoParams
from mm_drake.params.compute import ComputeConfig, ComputeUnitConfig, TaskAssignment
from mm_drake.params.macro_control import MacroIkParams, MacroTrajectoryParams
from mm_drake.params.planner import PlannerParams
from mm_drake.systems.macro_trajectory import MacroTrajectoryGenerator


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


def test_default_partition_is_feasible_within_the_load_limit(tasks):
    """The default scenario's partition meets its rates with every unit at most 70 %
    loaded (the utilisations recomputed here from the execution times and periods)."""
    config = ComputeConfig()
    report = evaluate(tasks, config)
    assert report.feasible, report.violations
    assert config.max_utilisation == 0.7
    for unit in report.units:
        recomputed = sum(job.execution / job.period for job in unit.jobs)
        assert unit.utilisation == pytest.approx(recomputed)
        assert unit.utilisation <= config.max_utilisation, unit.name
        for job in unit.jobs:
            assert job.response <= job.period


def test_macro_tasks_cost_what_their_formulas_say(tasks):
    """The QP's cost at its iteration cap grows with the cap; the closed-form IK costs no
    Pinocchio pass (fewer than one FK's trig calls per branch) and far less than the numeric
    least squares."""
    by_name = {t.name: t for t in tasks}
    params = MacroTrajectoryParams()
    generator = MacroTrajectoryGenerator(np.zeros(3), params)
    doubled = MacroTrajectoryGenerator(
        np.zeros(3), dataclasses.replace(params, max_iterations=2 * params.max_iterations)
    )
    one = costs.macro_trajectory_cost(generator).ops.total()
    two = costs.macro_trajectory_cost(doubled).ops.total()
    per_iteration = costs.osqp_iteration_flops(
        3 * params.horizon, 6 * params.horizon, 3 * costs.kkt_factor_nonzeros(generator)[0]
    ).total()
    check = costs.osqp_check_flops(
        3 * params.horizon,
        6 * params.horizon,
        3 * params.horizon * (params.horizon + 1) // 2,
        3 * (params.horizon + int(np.count_nonzero(generator._s_v))),
    ).total()
    assert two - one == pytest.approx(params.max_iterations * per_iteration + check)
    assert by_name["macro_trajectory"].cost.ops.total() == pytest.approx(one)
    ik = by_name["macro_ik"].cost
    assert "closed-form" in ik.method
    assert ik.ops.trig <= 8 * 4 + 10 + 2
    assert ik.ops.sqrt == 7 + 1
