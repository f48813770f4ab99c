"""The controllers' own robot model (build_diagram's controller_robot) and the model-error study."""

import copy
import json

import matplotlib.image
import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from mm_drake.diagram import build_diagram
from mm_drake.kinematics.macro import MacroKinematics
from mm_drake.plan import PRESS
from mm_drake.scenario import QUICK_TASK_OVERRIDES, load_scenario
from mm_drake.studies.model_error import (
    GROUP_SIZES,
    GROUPS,
    ModelErrorConfig,
    make_cases,
    perturbed_robot,
    run_study,
)
from mm_drake.surfaces import contact_stiffness


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("approach_slide_leave")


def _short_log(scenario, duration=0.05, **options):
    robot = build_diagram(scenario, **options)
    simulator = Simulator(robot.diagram)
    robot.initialize(simulator.get_mutable_context())
    simulator.AdvanceTo(duration)
    return robot.log_arrays(simulator.get_context())[1]


def test_the_plants_own_parameters_as_the_model_change_nothing(scenario):
    nominal = _short_log(scenario)
    same = _short_log(scenario, controller_robot=copy.deepcopy(scenario.robot))
    assert nominal.keys() == same.keys()
    for key in nominal:
        np.testing.assert_array_equal(nominal[key], same[key], err_msg=key)


def test_macro_link_masses_enter_no_controller(scenario):
    # why the study does not sample them: the servos are PID loops without an arm model
    model = copy.deepcopy(scenario.robot)
    model.macro.link_mass = (1.2 * np.asarray(model.macro.link_mass)).tolist()
    nominal = _short_log(scenario)
    heavier = _short_log(scenario, controller_robot=model)
    for key in nominal:
        np.testing.assert_array_equal(nominal[key], heavier[key], err_msg=key)


def test_the_controllers_get_the_model_and_the_plant_keeps_the_robot(scenario):
    factors = {group: [1.0] * GROUP_SIZES[group] for group in GROUPS}
    factors["tip_mass"] = [1.1, 0.9, 1.2, 0.8]
    factors["contact_stiffness"] = [0.5]
    factors["macro_link_length"] = [1.1, 1.0]
    model = perturbed_robot(scenario.robot, factors)
    nominal = build_diagram(scenario, apply_partition=False)
    robot = build_diagram(scenario, apply_partition=False, controller_robot=model)
    # the plant is the scenario's robot
    assert robot.station.robot.params == scenario.robot
    # the impedance law's tip mass is the model's: M_T per axis of the stacked stages
    stages = np.asarray(scenario.robot.micro.stage_mass) * [1.1, 0.9, 1.2]
    spindle = scenario.robot.tool.spindle_mass * 0.8
    expected = [stages.sum() + spindle, stages[1:].sum() + spindle, stages[2] + spindle]
    np.testing.assert_allclose(robot.impedance.dynamics.tip_mass_diagonal, expected, rtol=1e-12)
    # the planner's X_0 in the press lies F_d (1/k_e' - 1/k_e) further inside the surface
    # (Figure 8: the contact spring in series with K_s), k_e' = k_e / 2
    plan, plan0 = robot.planner.plan, nominal.planner.plan
    t = next(t for t in np.arange(0.0, 3.0, 0.01) if plan0.evaluate(t).phase == PRESS) + 0.2
    k_e = contact_stiffness(scenario.robot)
    depth = scenario.task.desired_force_N * (2.0 / k_e - 1.0 / k_e)
    np.testing.assert_allclose(plan0.evaluate(t).x - plan.evaluate(t).x, [0, 0, depth], atol=1e-12)
    # the start pose solves the model's kinematics, not the plant's: 10 % longer upper arm
    x_model, _ = MacroKinematics.from_params(model).fk(robot.q0)
    x_true, _ = MacroKinematics.from_params(scenario.robot).fk(robot.q0)
    np.testing.assert_allclose(x_model, plan.start, atol=1e-6)
    assert np.linalg.norm(x_true - x_model) > 0.01


def test_perturbed_robot_scales_each_group_and_refuses_bad_ones(scenario):
    robot = scenario.robot
    factors = dict(micro_link_length=[0.8, 1.0, 1.2], flex_bearing_stiffness=[1.1, 1.1, 0.9])
    model = perturbed_robot(robot, factors)
    np.testing.assert_allclose(
        model.micro.link_length, np.multiply(robot.micro.link_length, factors["micro_link_length"])
    )
    np.testing.assert_allclose(
        model.micro.flex_bearing_stiffness,
        np.multiply(robot.micro.flex_bearing_stiffness, [1.1, 1.1, 0.9]),
    )
    # the shorter link still holds its 10 deg workspace: L sin(10 deg) = 20.8 mm
    assert model.micro.workspace_half_width <= 0.12 * np.sin(np.radians(10.0))
    assert model.micro.arm_length == robot.micro.arm_length
    with pytest.raises(ValueError, match="group"):
        perturbed_robot(robot, dict(gear_ratio=[1.0]))
    with pytest.raises(ValueError, match="tip_mass"):
        perturbed_robot(robot, dict(tip_mass=[1.0]))


def test_cases_are_seeded_and_within_the_spread():
    first, again = make_cases(5, seed=3), make_cases(5, seed=3)
    assert first == again and make_cases(5, seed=4) != first
    assert all(f == 1.0 for values in first[0]["factors"].values() for f in values)
    assert [c["kind"] for c in first] == ["nominal"] + ["random"] * 5
    single = make_cases(0, one_at_a_time=True)[1:]
    assert len(single) == 2 * len(GROUPS)
    for case in single:
        moved = [g for g, values in case["factors"].items() if values != [1.0] * GROUP_SIZES[g]]
        assert moved == [case["group"]] and case["factors"][case["group"]][0] in (0.8, 1.2)
    values = np.concatenate([np.concatenate(list(c["factors"].values())) for c in first[1:]])
    assert values.min() >= 0.8 and values.max() <= 1.2 and values.std() > 0.05


def test_quick_study_writes_json_and_png(tmp_path):
    result = run_study(ModelErrorConfig.quick_config(), tmp_path)
    data = json.loads((tmp_path / "model_error.json").read_text())
    assert data == json.loads(json.dumps(result))
    assert data["samples"] == 2 and len(data["cases"]) == 3
    for record in data["cases"]:
        assert record["overrides"] == list(QUICK_TASK_OVERRIDES)
        assert record["stable"] == (not record["reasons"])
        assert set(record["figures"]) >= {"normal_force_rms_error_N", "first_touch_peak_N"}
    # the nominal quick run touches the plate (the hurried approach of the quick task)
    assert data["nominal"]["figures"]["max_force_N"] > 0.0
    assert matplotlib.image.imread(tmp_path / "model_error.png").shape[1] > 600


@pytest.mark.slow
def test_full_study(tmp_path):
    result = run_study(ModelErrorConfig(), tmp_path)
    assert result["samples"] == 16 and len(result["one_at_a_time"]) == 2 * len(GROUPS)
    assert result["nominal"]["figures"]["normal_force_rms_error_N"] == pytest.approx(
        0.1231, abs=0.01
    )
    assert result["statistics"]["normal_force_rms_error_N"]
