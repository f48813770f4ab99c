"""Tests of the macro inverse kinematics block (mm_drake.systems.macro_ik)."""

import dataclasses

import numpy as np
import pytest

from mm_drake.kinematics.macro import MACRO_URDF, MacroKinematics
from mm_drake.models import home_configuration
from mm_drake.params import MacroIkParams, MicroParams, RobotParams
from mm_drake.systems.macro_ik import MacroInverseKinematics

KIN = MacroKinematics()
HOME = home_configuration(RobotParams())
DOWN = np.array([0.0, 0.0, -1.0])


def _fix(dut, context, x_ad, xd_ad, o_d):
    for name, value in (("x_ad", x_ad), ("xd_ad", xd_ad), ("o_d", o_d)):
        dut.GetInputPort(name).FixValue(context, np.asarray(value, dtype=float))


@pytest.fixture(scope="module")
def dut():
    return MacroInverseKinematics(HOME, kinematics=KIN)


def test_structure(dut):
    inputs = {dut.get_input_port(i).get_name(): dut.get_input_port(i).size() for i in range(3)}
    assert inputs == {"x_ad": 3, "xd_ad": 3, "o_d": 3}
    outputs = {dut.get_output_port(i).get_name(): dut.get_output_port(i).size() for i in range(3)}
    assert outputs == {"q_d": 5, "qd_d": 5, "fault": 1}
    assert dut.num_discrete_state_groups() == 3
    assert not dut.HasAnyDirectFeedthrough()
    context = dut.CreateDefaultContext()
    np.testing.assert_array_equal(dut.GetOutputPort("q_d").Eval(context), HOME)
    assert dut.period == MacroIkParams().period


def test_update_solves_the_target_and_rates_match_finite_differences(dut):
    context = dut.CreateDefaultContext()
    x_home = KIN.fk(HOME)[0]
    target = x_home + np.array([0.03, -0.02, 0.01])
    o_d = np.array([0.1, 0.05, -1.0])
    xd_ad = np.array([0.1, 0.2, -0.05])
    _fix(dut, context, target, xd_ad, o_d)
    update = dut.EvalUniquePeriodicDiscreteUpdate(context)
    q_d, qd_d = update.get_vector(0).get_value(), update.get_vector(1).get_value()
    assert update.get_vector(2).get_value()[0] == 0.0
    position, angle = KIN.pose_error(q_d, target, o_d / np.linalg.norm(o_d))
    assert position < 1e-6 and angle < 1e-6
    # Joint rates: central differences of IK along the target's motion, tool axis fixed.
    dt = 1e-5
    q_plus = KIN.ik(target + xd_ad * dt, o_d, q_d)
    q_minus = KIN.ik(target - xd_ad * dt, o_d, q_d)
    np.testing.assert_allclose(qd_d, (q_plus - q_minus) / (2 * dt), atol=1e-5)


def test_initial_guess_is_the_previous_solution(dut):
    """Two targets with two IK branches (wrist flipped): the state picks the nearby one."""
    context = dut.CreateDefaultContext()
    flipped = HOME + np.array([0.0, 0.0, 0.0, np.pi - 0.2, 0.0])
    x_target, rotation = KIN.fk(flipped)
    context.SetDiscreteState(0, flipped + 0.01)
    _fix(dut, context, x_target, np.zeros(3), rotation[:, 2])
    q_d = dut.EvalUniquePeriodicDiscreteUpdate(context).get_vector(0).get_value()
    np.testing.assert_allclose(q_d, flipped, atol=1e-5)


def test_unreachable_target_faults_and_holds(dut):
    context = dut.CreateDefaultContext()
    previous = HOME + 0.01
    context.SetDiscreteState(0, previous)
    _fix(dut, context, [3.0, 0.0, 0.0], [0.1, 0.0, 0.0], DOWN)
    update = dut.EvalUniquePeriodicDiscreteUpdate(context)
    np.testing.assert_array_equal(update.get_vector(0).get_value(), previous)
    np.testing.assert_array_equal(update.get_vector(1).get_value(), np.zeros(5))
    assert update.get_vector(2).get_value()[0] == 1.0


@pytest.mark.parametrize("port", ["x_ad", "xd_ad", "o_d"])
def test_nan_input_faults_and_holds(dut, port):
    context = dut.CreateDefaultContext()
    values = {"x_ad": KIN.fk(HOME)[0], "xd_ad": np.zeros(3), "o_d": DOWN.copy()}
    values[port] = np.array([np.nan, 0.0, 0.0])
    _fix(dut, context, *values.values())
    update = dut.EvalUniquePeriodicDiscreteUpdate(context)
    np.testing.assert_array_equal(update.get_vector(0).get_value(), HOME)
    assert update.get_vector(2).get_value()[0] == 1.0


def test_bad_construction_rejected():
    with pytest.raises(ValueError, match="q0"):
        MacroInverseKinematics(np.array([0.0, 0.0, 0.0, 0.0, 5.0]), kinematics=KIN)
    with pytest.raises(ValueError, match="q0"):
        MacroInverseKinematics(np.zeros(4), kinematics=KIN)
    with pytest.raises(ValueError, match="ik.period"):
        MacroInverseKinematics(HOME, dataclasses.replace(MacroIkParams(), period=0.0), KIN)


def test_numeric_method_gives_the_same_update(dut):
    """The closed form (default) against the bounded least squares on the same tick."""
    numeric = MacroInverseKinematics(
        HOME, dataclasses.replace(MacroIkParams(), method="numeric"), KIN
    )
    target = KIN.fk(HOME)[0] + np.array([-0.05, 0.04, 0.02])
    o_d, xd_ad = np.array([0.05, -0.1, -1.0]), np.array([0.05, -0.1, 0.02])
    results = []
    for system in (dut, numeric):
        context = system.CreateDefaultContext()
        _fix(system, context, target, xd_ad, o_d)
        update = system.EvalUniquePeriodicDiscreteUpdate(context)
        results.append([update.get_vector(k).get_value().copy() for k in range(3)])
    (q_cf, qd_cf, fault_cf), (q_num, qd_num, fault_num) = results
    assert fault_cf[0] == fault_num[0] == 0.0
    np.testing.assert_allclose(q_cf, q_num, atol=1e-6)
    np.testing.assert_allclose(qd_cf, qd_num, atol=1e-6)


def test_bad_method_and_non_puma_model_rejected():
    with pytest.raises(ValueError, match="ik.method"):
        MacroInverseKinematics(HOME, dataclasses.replace(MacroIkParams(), method="jacobi"), KIN)
    text = MACRO_URDF.read_text().replace('xyz="0 -0.15 0.45"', 'xyz="0 -0.1 0.45"')
    other = MacroKinematics(text, MicroParams().flange_to_centre, urdf_is_text=True)
    with pytest.raises(ValueError, match="closed_form"):
        MacroInverseKinematics(HOME, kinematics=other)
    numeric = MacroInverseKinematics(
        HOME, dataclasses.replace(MacroIkParams(), method="numeric"), other
    )
    assert numeric.period == MacroIkParams().period
