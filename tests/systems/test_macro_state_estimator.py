"""MacroStateEstimator: the macro tip motion from the encoders, checked against Drake's plant
(a second library: the estimator uses Pinocchio)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import DiagramBuilder

from mm_drake.kinematics.macro import MacroKinematics
from mm_drake.params import RobotParams
from mm_drake.plant import HOME_Q, add_robot
from mm_drake.systems.impedance import MACRO_STATE_LAYOUT
from mm_drake.systems.macro_state_estimator import MacroStateEstimator

PERIOD = 2.0e-3
KINEMATICS = MacroKinematics.from_params(RobotParams())


def _dut():
    return MacroStateEstimator(KINEMATICS, HOME_Q, PERIOD)


def _drake_motion(q, q_dot):
    builder = DiagramBuilder()
    robot = add_robot(builder, RobotParams(), workpiece="none")
    plant = robot.plant
    context = plant.CreateDefaultContext()
    robot.set_macro_positions(context, q)
    v = np.zeros(plant.num_velocities())
    v[[j.velocity_start() for j in robot.macro_joints]] = q_dot
    plant.SetVelocities(context, v)
    frame = robot.micro_frame
    X_WM = frame.CalcPoseInWorld(context)
    J = plant.CalcJacobianSpatialVelocity(
        context,
        JacobianWrtVariable.kV,
        frame,
        np.zeros(3),
        plant.world_frame(),
        plant.world_frame(),
    )
    V = J @ v
    return X_WM.translation(), X_WM.rotation().matrix(), V[3:], V[:3]


def test_ports_and_state():
    dut = _dut()
    assert [dut.get_input_port(i).get_name() for i in range(dut.num_input_ports())] == [
        "q",
        "q_dot",
        "xdd_ad",
    ]
    sizes = {
        dut.get_output_port(i).get_name(): dut.get_output_port(i).size()
        for i in range(dut.num_output_ports())
    }
    assert sizes == {"macro_state": 24, "x_a": 3, "R_WM": 9, "valid": 1}
    assert not dut.HasDirectFeedthrough(0, 0)


@settings(max_examples=15, deadline=None)
@given(
    st.lists(st.floats(-0.3, 0.3), min_size=5, max_size=5),
    st.lists(st.floats(-0.5, 0.5), min_size=5, max_size=5),
)
def test_update_matches_drake(dq, q_dot):
    q = HOME_Q + np.array(dq)
    q_dot = np.array(q_dot)
    xdd_ad = np.array([0.3, -0.2, 0.1])
    dut = _dut()
    context = dut.CreateDefaultContext()
    dut.GetInputPort("q").FixValue(context, q)
    dut.GetInputPort("q_dot").FixValue(context, q_dot)
    dut.GetInputPort("xdd_ad").FixValue(context, xdd_ad)
    state = dut.EvalUniquePeriodicDiscreteUpdate(context).get_vector(0).get_value()
    x_a, R, xd_a, omega = _drake_motion(q, q_dot)
    np.testing.assert_allclose(state[MACRO_STATE_LAYOUT["x_a"]], x_a, atol=1e-10)
    np.testing.assert_allclose(state[MACRO_STATE_LAYOUT["R_WM"]], R.reshape(-1), atol=1e-10)
    np.testing.assert_allclose(state[MACRO_STATE_LAYOUT["xd_a"]], xd_a, atol=1e-10)
    np.testing.assert_allclose(state[MACRO_STATE_LAYOUT["omega_WM"]], omega, atol=1e-10)
    np.testing.assert_array_equal(state[MACRO_STATE_LAYOUT["xdd_a"]], xdd_ad)


def test_nan_reading_is_flagged_and_the_estimate_held():
    dut = _dut()
    context = dut.CreateDefaultContext()
    before = dut.GetOutputPort("macro_state").Eval(context).copy()
    dut.GetInputPort("q").FixValue(context, np.full(5, np.nan))
    dut.GetInputPort("q_dot").FixValue(context, np.zeros(5))
    dut.GetInputPort("xdd_ad").FixValue(context, np.zeros(3))
    update = dut.EvalUniquePeriodicDiscreteUpdate(context)
    np.testing.assert_array_equal(update.get_vector(0).get_value(), before)
    assert update.get_vector(3).get_value()[0] == 0.0


def test_bad_period_is_refused():
    with pytest.raises(ValueError, match="period"):
        MacroStateEstimator(KINEMATICS, HOME_Q, 0.0)
    with pytest.raises(ValueError, match="q0"):
        MacroStateEstimator(KINEMATICS, np.zeros(4), PERIOD)
