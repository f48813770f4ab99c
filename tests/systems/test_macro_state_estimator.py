"""MacroStateEstimator: the macro tip motion from the encoders, checked against Drake's plant
(a second library: the estimator uses Pinocchio)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import DiagramBuilder

from mm_drake.kinematics.macro import MacroKinematics
from mm_drake.layouts import MACRO_SENSORS, MACRO_STATE
from mm_drake.params import RobotParams
from mm_drake.plant import HOME_Q, add_robot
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
    bias = plant.CalcBiasSpatialAcceleration(
        context,
        JacobianWrtVariable.kV,
        frame,
        np.zeros(3),
        plant.world_frame(),
        plant.world_frame(),
    )
    columns = [j.velocity_start() for j in robot.macro_joints]
    return dict(
        x_a=X_WM.translation(),
        R=X_WM.rotation().matrix(),
        xd_a=V[3:],
        omega=V[:3],
        J_v=J[3:, columns],
        J_w=J[:3, columns],
        a_v=bias.translational(),
        a_w=bias.rotational(),
    )


def _update(q, q_dot, xdd_ad):
    dut = _dut()
    context = dut.CreateDefaultContext()
    dut.GetInputPort("macro_sensors").FixValue(context, MACRO_SENSORS.pack(q=q, q_dot=q_dot))
    dut.GetInputPort("xdd_ad").FixValue(context, xdd_ad)
    return MACRO_STATE.unpack(
        dut.EvalUniquePeriodicDiscreteUpdate(context).get_vector(0).get_value()
    )


def _skew(w):
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def test_ports_and_state():
    dut = _dut()
    assert [dut.get_input_port(i).get_name() for i in range(dut.num_input_ports())] == [
        "macro_sensors",
        "xdd_ad",
    ]
    sizes = {
        dut.get_output_port(i).get_name(): dut.get_output_port(i).size()
        for i in range(dut.num_output_ports())
    }
    assert sizes == {"macro_state": 24, "valid": 1}
    assert not dut.HasAnyDirectFeedthrough()


joint_offsets = st.lists(st.floats(-0.3, 0.3), min_size=5, max_size=5)
joint_rates = st.lists(st.floats(-0.5, 0.5), min_size=5, max_size=5)


@settings(max_examples=15, deadline=None)
@given(joint_offsets, joint_rates)
def test_update_matches_drake(dq, q_dot):
    q = HOME_Q + np.array(dq)
    q_dot = np.array(q_dot)
    state = _update(q, q_dot, np.array([0.3, -0.2, 0.1]))
    drake = _drake_motion(q, q_dot)
    np.testing.assert_allclose(state["x_a"], drake["x_a"], atol=1e-10)
    np.testing.assert_allclose(state["R_WM"], drake["R"].reshape(-1), atol=1e-10)
    np.testing.assert_allclose(state["xd_a"], drake["xd_a"], atol=1e-10)
    np.testing.assert_allclose(state["omega_WM"], drake["omega"], atol=1e-10)


@settings(max_examples=15, deadline=None)
@given(joint_offsets, joint_rates)
def test_base_acceleration_is_one_joint_acceleration_through_drake(dq, q_dot):
    """Linear and angular acceleration come from ONE q'': with Drake's Jacobian and bias
    acceleration J' q', the q'' that gives the tip xdd_ad with the tool axis not turned
    (least squares by numpy's SVD) reproduces both; the tip acceleration is xdd_ad (to the
    estimator's damping, ~1e-7 relative here)."""
    q = HOME_Q + np.array(dq)
    q_dot = np.array(q_dot)
    xdd_ad = np.array([0.3, -0.2, 0.1])
    state = _update(q, q_dot, xdd_ad)
    drake = _drake_motion(q, q_dot)
    z = drake["R"][:, 2]
    task = np.vstack([drake["J_v"], -_skew(z) @ drake["J_w"]])
    rhs = np.concatenate([xdd_ad - drake["a_v"], _skew(z) @ drake["a_w"]])
    q_ddot = np.linalg.lstsq(task, rhs, rcond=None)[0]
    np.testing.assert_allclose(state["xdd_a"], xdd_ad, atol=1e-6)
    np.testing.assert_allclose(state["xdd_a"], drake["J_v"] @ q_ddot + drake["a_v"], atol=1e-6)
    np.testing.assert_allclose(
        state["omegadot_WM"], drake["J_w"] @ q_ddot + drake["a_w"], atol=1e-6
    )
    np.testing.assert_allclose(np.cross(state["omegadot_WM"], z), 0.0, atol=1e-6)


def test_angular_acceleration_holds_the_j_qddot_part():
    """At rest (q' = 0: no velocity-product term) an accelerating tip still turns the arm's
    links: omegadot = J_w q'' is not zero, and it lies along the tool axis."""
    state = _update(HOME_Q, np.zeros(5), np.array([1.0, 0.5, 0.0]))
    z = state["R_WM"].reshape(3, 3)[:, 2]
    assert np.linalg.norm(state["omegadot_WM"]) > 0.1
    # The damping (ACCELERATION_DAMPING / sigma_min)^2 = (1e-4 / 0.25)^2 leaves ~1e-7 relative.
    np.testing.assert_allclose(np.cross(state["omegadot_WM"], z), 0.0, atol=1e-6)


def test_nan_reading_is_flagged_and_the_estimate_held():
    dut = _dut()
    context = dut.CreateDefaultContext()
    before = dut.GetOutputPort("macro_state").Eval(context).copy()
    dut.GetInputPort("macro_sensors").FixValue(context, MACRO_SENSORS.pack(q=np.full(5, np.nan)))
    dut.GetInputPort("xdd_ad").FixValue(context, np.zeros(3))
    update = dut.EvalUniquePeriodicDiscreteUpdate(context)
    np.testing.assert_array_equal(update.get_vector(0).get_value(), before)
    assert update.get_vector(1).get_value()[0] == 0.0


def test_bad_period_is_refused():
    with pytest.raises(ValueError, match="period"):
        MacroStateEstimator(KINEMATICS, HOME_Q, 0.0)
    with pytest.raises(ValueError, match="q0"):
        MacroStateEstimator(KINEMATICS, np.zeros(4), PERIOD)
