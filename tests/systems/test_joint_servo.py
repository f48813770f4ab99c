"""Tests of the macro's independent-joint servos (mm_drake.systems.joint_servo)."""

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, MatrixGain, VectorLogSink

from mm_drake.layouts import JOINT_TARGET, MACRO_SENSORS, SERVO_GATE, SERVO_MEMORY
from mm_drake.params import RobotParams
from mm_drake.params.macro_control import JointServoParams
from mm_drake.params.robot import MacroParams
from mm_drake.plant import HOME_Q, add_robot
from mm_drake.systems.joint_servo import JointServos

MACRO = MacroParams()
N = np.array(MACRO.gear_ratio)
TAU_MAX = np.array(MACRO.effort_limit)


def _fix(dut, context, q_d, qd_d, q, q_dot):
    dut.GetInputPort("joint_target").FixValue(context, JOINT_TARGET.pack(q_d=q_d, qd_d=qd_d))
    dut.GetInputPort("macro_sensors").FixValue(context, MACRO_SENSORS.pack(q=q, q_dot=q_dot))


def _set_integral(dut, context, z):
    memory = context.get_discrete_state(dut.memory_state_index).get_value().copy()
    memory[SERVO_MEMORY.slice("integral")] = z
    context.SetDiscreteState(dut.memory_state_index, memory)


def _integral(dut, values):
    return values.get_vector(dut.memory_state_index).get_value()[SERVO_MEMORY.slice("integral")]


def test_structure():
    dut = JointServos()
    inputs = {dut.get_input_port(i).get_name(): dut.get_input_port(i).size()
              for i in range(dut.num_input_ports())}  # fmt: skip
    assert inputs == dict(joint_target=10, servo_gate=20, macro_sensors=10)
    assert dut.GetOutputPort("tau").size() == 5
    assert dut.GetOutputPort("fault").size() == 1
    assert dut.num_discrete_state_groups() == 3
    assert dut.num_continuous_states() == 0
    assert not dut.HasAnyDirectFeedthrough()
    assert dut.period == pytest.approx(JointServoParams().period)


def test_step_update_by_hand():
    """One tick with a preset integral, against the law written out with the numbers."""
    params = JointServoParams(
        kp_motor=[0.4, 0.4, 0.4, 0.1, 0.1],
        kd_motor=[0.01, 0.01, 0.01, 0.002, 0.002],
        ki_motor=[1.0, 1.0, 1.0, 0.5, 0.5],
    )
    dut = JointServos(params)
    context = dut.CreateDefaultContext()
    q_d = [0.001, -0.002, 0.0005, 0.01, -0.01]
    qd_d = [0.01, 0.0, 0.0, 0.1, 0.0]
    q = [0.0, 0.0, 0.0, 0.0, 0.0]
    q_dot = [0.0, 0.02, 0.0, 0.0, 0.05]
    z0 = np.array([1e-4, -2e-4, 0.0, 1e-3, 0.0])
    _set_integral(dut, context, z0)
    _fix(dut, context, q_d, qd_d, q, q_dot)
    update = dut.EvalUniquePeriodicDiscreteUpdate(context)
    # Joint-side gains N^2 k: 62500 * 0.4 = 25000, 62500 * 0.01 = 625, 62500 * 1 = 62500 on
    # joints 1-3; 10000 * 0.1 = 1000, 10000 * 0.002 = 20, 10000 * 0.5 = 5000 on joints 4-5.
    expected_tau = np.array(
        [
            25000 * 0.001 + 625 * 0.01 + 62500 * 1e-4,
            25000 * -0.002 + 625 * -0.02 + 62500 * -2e-4,
            25000 * 0.0005,
            1000 * 0.01 + 20 * 0.1 + 5000 * 1e-3,
            1000 * -0.01 + 20 * -0.05,
        ]
    )
    np.testing.assert_allclose(
        update.get_vector(dut.tau_state_index).get_value(), expected_tau, rtol=1e-12
    )
    expected_z = z0 + 1e-3 * np.array(q_d)
    np.testing.assert_allclose(_integral(dut, update), expected_z, rtol=1e-12)
    assert update.get_vector(dut.fault_state_index).get_value()[0] == 0.0


def test_the_safety_gate_replaces_the_closed_elements_of_the_target():
    """A gate closed on q_d of joints 2 and 4 and on every q_d': the tick is the one of the
    ungated servos given the gate's values there; an open gate is no gate, bit for bit."""
    target = dict(q_d=[0.001, -0.002, 0.0005, 0.01, -0.01], qd_d=[0.01, 0.02, 0.0, 0.1, 0.0])
    sensors = dict(q=np.zeros(5), q_dot=[0.0, 0.02, 0.0, 0.0, 0.05])
    closed = JOINT_TARGET.pack(q_d=[0, 1, 0, 1, 0], qd_d=np.ones(5))
    value = JOINT_TARGET.pack(q_d=[0, 0.003, 0, -0.004, 0], qd_d=np.zeros(5))
    held = dict(q_d=[0.001, 0.003, 0.0005, -0.004, -0.01], qd_d=np.zeros(5))

    def tick(target, gate=None):
        dut = JointServos()
        context = dut.CreateDefaultContext()
        _fix(dut, context, **target, **sensors)
        if gate is not None:
            dut.GetInputPort("servo_gate").FixValue(context, gate)
        update = dut.EvalUniquePeriodicDiscreteUpdate(context)
        return update.get_vector(dut.tau_state_index).get_value().copy()

    gated = tick(target, SERVO_GATE.pack(closed=closed, value=value))
    np.testing.assert_array_equal(gated, tick(held))
    assert not np.array_equal(gated, tick(target))
    open_gate = SERVO_GATE.pack(value=np.ones(10))
    np.testing.assert_array_equal(tick(target, open_gate), tick(target))


def test_saturation_at_effort_limit():
    dut = JointServos()
    context = dut.CreateDefaultContext()
    big = np.array([1.0, -1.0, 1.0, -1.0, 1.0])
    _fix(dut, context, big, np.zeros(5), np.zeros(5), np.zeros(5))
    tau = dut.EvalUniquePeriodicDiscreteUpdate(context).get_vector(dut.tau_state_index).get_value()
    np.testing.assert_array_equal(tau, np.sign(big) * TAU_MAX)


def test_integral_anti_windup_bound():
    """A constant error held for 2 s: the integral torque stops at its limit, and no integral
    accumulates while the output is saturated."""
    params = JointServoParams()
    dut = JointServos(params)
    simulator = Simulator(dut)
    context = simulator.get_mutable_context()
    # Small error on joints 1-2 (unsaturated: the integral grows to its clamp), large on 3-5
    # (saturated from the first tick: conditional integration keeps z at 0).
    e = np.array([2e-3, -2e-3, 1.0, 1.0, -1.0])
    _fix(dut, context, e, np.zeros(5), np.zeros(5), np.zeros(5))
    simulator.AdvanceTo(2.0)
    z = _integral(dut, context.get_discrete_state())
    ki_joint = N**2 * np.array(params.ki_motor)
    limit = np.array(params.integral_torque_limit)
    np.testing.assert_allclose(np.abs(ki_joint[:2] * z[:2]), limit[:2], rtol=1e-12)
    np.testing.assert_array_equal(z[2:], 0.0)
    tau = context.get_discrete_state(dut.tau_state_index).get_value()
    kp_joint = N**2 * np.array(params.kp_motor)
    np.testing.assert_allclose(tau[:2], kp_joint[:2] * e[:2] + np.sign(e[:2]) * limit[:2])


@pytest.mark.parametrize("field", ["kp_motor", "kd_motor", "period"])
@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan")])
def test_non_positive_gains_rejected(field, bad):
    value = bad if field == "period" else [bad, 0.4, 0.4, 0.1, 0.1]
    params = dataclasses.replace(JointServoParams(), **{field: value})
    with pytest.raises(ValueError, match=f"servo.{field}"):
        JointServos(params)


def test_negative_integral_gain_rejected():
    params = JointServoParams(ki_motor=[1.0, -1.0, 1.0, 1.0, 1.0])
    with pytest.raises(ValueError, match="servo.ki_motor"):
        JointServos(params)


@pytest.mark.parametrize("field", ["q_d", "qd_d", "q", "q_dot"])
def test_nan_input_flagged_never_a_torque(field):
    dut = JointServos()
    context = dut.CreateDefaultContext()
    z0 = np.full(5, 1e-4)
    _set_integral(dut, context, z0)
    memory = context.get_discrete_state(dut.memory_state_index).get_value().copy()
    values = {name: np.full(5, 0.01) for name in ("q_d", "qd_d", "q", "q_dot")}
    values[field][2] = np.nan
    _fix(dut, context, *values.values())
    update = dut.EvalUniquePeriodicDiscreteUpdate(context)
    np.testing.assert_array_equal(update.get_vector(dut.tau_state_index).get_value(), np.zeros(5))
    np.testing.assert_array_equal(update.get_vector(dut.memory_state_index).get_value(), memory)
    assert update.get_vector(dut.fault_state_index).get_value()[0] == 1.0


finite = st.floats(-10.0, 10.0, allow_nan=False)
vec5 = st.lists(finite, min_size=5, max_size=5)


@settings(max_examples=50, deadline=None)
@given(q_d=vec5, qd_d=vec5, q=vec5, q_dot=vec5, z=vec5)
def test_torque_never_exceeds_effort_limit(q_d, qd_d, q, q_dot, z):
    dut = JointServos()
    memory = SERVO_MEMORY.pack(integral=z, setpoint=np.full(5, np.nan), setpoint_time=np.nan)
    tau = np.empty(5)
    fault = dut.tick(
        JOINT_TARGET.pack(q_d=q_d, qd_d=qd_d),
        MACRO_SENSORS.pack(q=q, q_dot=q_dot),
        0.0,
        memory,
        tau,
    )
    assert not fault
    assert np.all(np.abs(tau) <= TAU_MAX)
    assert np.all(np.abs(memory[SERVO_MEMORY.slice("integral")]) <= dut.z_max)


def _servo_step_response(step):
    """The servos on the Drake plant (true joint state fed back, micro unpowered, no work
    piece): hold HOME_Q for 3 s, then step q_d by ``step`` on all joints; returns the time
    from the step and the normalised response (q - q_before) / step, per joint."""
    builder = DiagramBuilder()
    robot = add_robot(builder, RobotParams(), workpiece="none")
    plant = robot.plant
    nq = plant.num_positions()
    pick_q = np.zeros((5, nq + plant.num_velocities()))
    pick_sensors = np.zeros((10, nq + plant.num_velocities()))
    for i, joint in enumerate(robot.macro_joints):
        pick_q[i, joint.position_start()] = 1.0
        pick_sensors[i, joint.position_start()] = 1.0
        pick_sensors[5 + i, nq + joint.velocity_start()] = 1.0
    to_actuation = np.zeros((plant.num_actuators(), 5))
    for i, actuator in enumerate(robot.macro_actuators):
        to_actuation[int(actuator), i] = 1.0
    dut = builder.AddSystem(JointServos())
    q_sel = builder.AddSystem(MatrixGain(pick_q))
    sensors = builder.AddSystem(MatrixGain(pick_sensors))
    actuation = builder.AddSystem(MatrixGain(to_actuation))
    target = builder.AddSystem(ConstantVectorSource(JOINT_TARGET.pack(q_d=HOME_Q)))
    log = builder.AddSystem(VectorLogSink(5, 1e-3))
    builder.Connect(plant.get_state_output_port(), q_sel.get_input_port())
    builder.Connect(plant.get_state_output_port(), sensors.get_input_port())
    builder.Connect(sensors.get_output_port(), dut.GetInputPort("macro_sensors"))
    builder.Connect(target.get_output_port(), dut.GetInputPort("joint_target"))
    builder.Connect(dut.GetOutputPort("tau"), actuation.get_input_port())
    builder.Connect(actuation.get_output_port(), plant.get_actuation_input_port())
    builder.Connect(q_sel.get_output_port(), log.get_input_port())
    simulator = Simulator(builder.Build())
    context = simulator.get_mutable_context()
    robot.set_macro_positions(plant.GetMyContextFromRoot(context), HOME_Q)
    simulator.AdvanceTo(3.0)
    q_before = q_sel.get_output_port().Eval(q_sel.GetMyContextFromRoot(context))
    target.get_mutable_source_value(target.GetMyContextFromRoot(context)).set_value(
        JOINT_TARGET.pack(q_d=HOME_Q + step)
    )
    simulator.AdvanceTo(5.0)
    data = log.FindLog(context)
    after = data.sample_times() >= 3.0
    return data.sample_times()[after] - 3.0, (data.data().T[after] - q_before) / step


def test_closed_loop_step_on_the_drake_plant():
    """The servo tracks a q_d step (5 mrad, inside the torque limits) with an overshoot below
    25 % and a 2 % settling time below 1 s on every joint; the values measured with the
    default gains are 11-21 % and 0.69-0.72 s."""
    t, response = _servo_step_response(np.full(5, 0.005))
    overshoot = response.max(axis=0) - 1.0
    outside = np.abs(response - 1.0) > 0.02
    settling = np.array([t[np.nonzero(outside[:, j])[0].max()] for j in range(5)])
    assert np.all(overshoot < 0.25), overshoot
    assert np.all(settling < 1.0), settling
    np.testing.assert_allclose(response[-1], 1.0, atol=0.01)


def test_setpoint_extrapolation_and_velocity_filter_over_two_ticks():
    """Tick 0 takes q_d and q_dot as they are; at tick 1, with q_d unchanged, the reference is
    q_d + qd_d T and the D term sees v_1 = v_0 + a (q_dot_1 - v_0), a = 1 - exp(-2 pi f_c T);
    with ki = 0 so that the integral plays no part."""
    params = JointServoParams(ki_motor=[0.0] * 5)
    dut = JointServos(params)
    T = params.period
    a = 1.0 - np.exp(-2.0 * np.pi * params.velocity_filter_hz * T)
    context = dut.CreateDefaultContext()
    q_d, qd_d, q = np.full(5, 0.002), np.full(5, 0.1), np.zeros(5)
    q_dot_0, q_dot_1 = np.full(5, 0.04), np.full(5, -0.02)
    _fix(dut, context, q_d, qd_d, q, q_dot_0)
    simulator = Simulator(dut, context)
    simulator.AdvanceTo(0.5 * T)
    _fix(dut, context, q_d, qd_d, q, q_dot_1)
    simulator.AdvanceTo(1.5 * T)
    tau = context.get_discrete_state(dut.tau_state_index).get_value()
    v_1 = q_dot_0 + a * (q_dot_1 - q_dot_0)
    expected = np.clip(dut.kp * (q_d + qd_d * T - q) + dut.kd * (qd_d - v_1), -TAU_MAX, TAU_MAX)
    np.testing.assert_allclose(tau, expected, rtol=1e-12)
