"""Tests of the macro inverse kinematics block (mm_drake.systems.macro_ik)."""

import dataclasses

import numpy as np
import pytest

from mm_drake.kinematics.macro import MACRO_URDF, MacroKinematics
from mm_drake.layouts import JOINT_TARGET, MACRO_TARGET
from mm_drake.models import home_configuration
from mm_drake.params import MacroIkParams, MicroParams, RobotParams
from mm_drake.systems.macro_ik import MacroInverseKinematics

KIN = MacroKinematics()
HOME = home_configuration(RobotParams())
DOWN = np.array([0.0, 0.0, -1.0])


def _fix(dut, context, x_ad, xd_ad, o_d):
    dut.GetInputPort("macro_target").FixValue(context, MACRO_TARGET.pack(x_ad=x_ad, xd_ad=xd_ad))
    dut.GetInputPort("o_d").FixValue(context, np.asarray(o_d, dtype=float))


def _groups(update):
    """q_d, qd_d, fault of a discrete update."""
    target = JOINT_TARGET.unpack(update.get_vector(0).get_value())
    return target["q_d"], target["qd_d"], update.get_vector(1).get_value()


def _set_q_d(context, q_d):
    context.SetDiscreteState(0, JOINT_TARGET.pack(q_d=q_d))


@pytest.fixture(scope="module")
def dut():
    return MacroInverseKinematics(HOME, kinematics=KIN)


def test_structure(dut):
    inputs = {dut.get_input_port(i).get_name(): dut.get_input_port(i).size() for i in range(2)}
    assert inputs == {"macro_target": 6, "o_d": 3}
    outputs = {dut.get_output_port(i).get_name(): dut.get_output_port(i).size() for i in range(2)}
    assert outputs == {"joint_target": 10, "fault": 1}
    assert dut.num_discrete_state_groups() == 2
    assert not dut.HasAnyDirectFeedthrough()
    context = dut.CreateDefaultContext()
    np.testing.assert_array_equal(dut.GetOutputPort("joint_target").Eval(context)[:5], HOME)
    assert dut.period == MacroIkParams().period


def test_update_solves_the_target_and_rates_match_finite_differences(dut):
    context = dut.CreateDefaultContext()
    x_home = KIN.fk(HOME)[0]
    target = x_home + np.array([0.03, -0.02, 0.01])
    o_d = np.array([0.1, 0.05, -1.0])
    xd_ad = np.array([0.1, 0.2, -0.05])
    _fix(dut, context, target, xd_ad, o_d)
    update = dut.EvalUniquePeriodicDiscreteUpdate(context)
    q_d, qd_d, fault = _groups(update)
    assert fault[0] == 0.0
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
    _set_q_d(context, flipped + 0.01)
    _fix(dut, context, x_target, np.zeros(3), rotation[:, 2])
    q_d = _groups(dut.EvalUniquePeriodicDiscreteUpdate(context))[0]
    np.testing.assert_allclose(q_d, flipped, atol=1e-5)


def test_unreachable_target_faults_and_holds(dut):
    context = dut.CreateDefaultContext()
    previous = HOME + 0.01
    _set_q_d(context, previous)
    _fix(dut, context, [3.0, 0.0, 0.0], [0.1, 0.0, 0.0], DOWN)
    update = dut.EvalUniquePeriodicDiscreteUpdate(context)
    np.testing.assert_array_equal(_groups(update)[0], previous)
    np.testing.assert_array_equal(_groups(update)[1], np.zeros(5))
    assert _groups(update)[2][0] == 1.0


@pytest.mark.parametrize("port", ["x_ad", "xd_ad", "o_d"])
def test_nan_input_faults_and_holds(dut, port):
    """A NaN in either field of macro_target or in o_d."""
    context = dut.CreateDefaultContext()
    values = {"x_ad": KIN.fk(HOME)[0], "xd_ad": np.zeros(3), "o_d": DOWN.copy()}
    values[port] = np.array([np.nan, 0.0, 0.0])
    _fix(dut, context, *values.values())
    update = dut.EvalUniquePeriodicDiscreteUpdate(context)
    np.testing.assert_array_equal(_groups(update)[0], HOME)
    assert _groups(update)[2][0] == 1.0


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
        results.append([group.copy() for group in _groups(update)])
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
