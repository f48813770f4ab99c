"""The commercial macro interface: its kernel against the closed forms of a sampled command, a
transport delay and a first-order lag; on the arm, the joints follow the lagged command."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, MatrixGain

from mm_drake.diagram import MakeMacroMicroStation, build_diagram
from mm_drake.kinematics.macro import MacroKinematics
from mm_drake.layouts import COMMERCIAL_MEMORY, MACRO_SENSORS, MACRO_TARGET, SERVO_MEMORY
from mm_drake.params.commercial_macro import CommercialMacroParams
from mm_drake.plant import HOME_Q
from mm_drake.scenario import load_scenario
from mm_drake.systems.commercial_macro import (
    WORK_SIZE,
    CommercialMacroInterface,
    commercial_tick,
)

Q0 = HOME_Q + np.array([0.1, 0.2, -0.3, 0.1, 0.2])
STEP = np.array([0.02, 0.0, 0.0, 0.0, 0.0])


def _interface(**settings):
    params = CommercialMacroParams(**settings)
    return CommercialMacroInterface(Q0, params, MacroKinematics()), params


def _target_for(q):
    x, rotation = MacroKinematics().fk(q)
    return MACRO_TARGET.pack(x_ad=x), rotation[:, 2].copy()


def _run_kernel(system, params, ticks):
    """The reference r_k the kernel feeds its servo, the sensors held at q0."""
    memory = COMMERCIAL_MEMORY.pack(
        joint_target=np.concatenate([Q0, np.zeros(5)]), reference=Q0, ring=np.tile(Q0, 128)
    )
    servo = SERVO_MEMORY.pack(setpoint=np.full(5, np.nan), setpoint_time=np.nan)
    work, tau = np.empty(WORK_SIZE), np.zeros(5)
    target, o_d = _target_for(Q0 + STEP)
    sensors = MACRO_SENSORS.pack(q=Q0)
    out = []
    for k in range(ticks):
        commercial_tick(
            system.constants, system.ik_constants, system.servo_constants, target, o_d,
            sensors, k * params.servo_period, memory, servo, work, tau,
        )  # fmt: skip
        out.append(memory[COMMERCIAL_MEMORY.slice("reference")].copy())
    return np.array(out)


def test_reference_is_the_delayed_first_order_lag_of_the_ik_solution():
    system, params = _interface(command_period=4e-3, latency=10e-3, bandwidth_hz=10.0)
    r = _run_kernel(system, params, 200)
    h = params.servo_period
    delay = round(params.latency / h)
    # Nothing moves before the command sent at tick 0 arrives, n_L = 20 ticks later.
    np.testing.assert_array_equal(r[:delay], np.tile(Q0, (delay, 1)))
    # Then c - r_k = c exp(-w_b h (k - n_L + 1)): the exact samples of the continuous lag.
    k = np.arange(delay, 200)
    expected = STEP[0] * (1.0 - np.exp(-2 * np.pi * params.bandwidth_hz * h * (k - delay + 1)))
    np.testing.assert_allclose(r[delay:, 0] - Q0[0], expected, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(r[:, 1:], np.tile(Q0[1:], (200, 1)), atol=1e-9)


def test_latency_above_the_ring_is_refused():
    with pytest.raises(ValueError, match="macro_interface.latency"):
        CommercialMacroInterface(
            Q0, CommercialMacroParams(latency=0.05, servo_period=2e-4), MacroKinematics()
        )
    with pytest.raises(ValueError, match="command_period"):
        CommercialMacroParams(command_period=1.25e-3)._validate_extra("macro_interface.")


def test_the_arm_follows_the_lagged_command():
    """On the model's arm (gears, rotor inertia, friction, gravity, the D/A): the waist
    starts after the latency and reaches 1 - exp(-1) of the step about one lag time constant
    (plus the stiff servo's own lag) later."""
    scenario = load_scenario("approach_slide_leave")
    params = CommercialMacroParams(command_period=2e-3, latency=20e-3, bandwidth_hz=5.0)
    builder = DiagramBuilder()
    station = MakeMacroMicroStation(scenario)
    builder.AddSystem(station.diagram)
    interface = builder.AddSystem(CommercialMacroInterface(Q0, params, MacroKinematics()))
    target, o_d = _target_for(Q0 + STEP)
    for name, value in (("macro_target", target), ("o_d", o_d)):
        source = builder.AddSystem(ConstantVectorSource(value))
        builder.Connect(source.get_output_port(), interface.GetInputPort(name))
    st = station.diagram
    builder.Connect(st.GetOutputPort("macro_sensors"), interface.GetInputPort("macro_sensors"))
    # The interface's torques on the macro's D/A channels, zero on the micro and spindle.
    pad = builder.AddSystem(MatrixGain(np.vstack([np.eye(5), np.zeros((4, 5))])))
    builder.Connect(interface.GetOutputPort("tau"), pad.get_input_port())
    builder.Connect(pad.get_output_port(), st.GetInputPort("tau_command"))
    push = builder.AddSystem(ConstantVectorSource(np.zeros(3)))
    builder.Connect(push.get_output_port(), st.GetInputPort("f_disturbance_W"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    station.initialize(context, Q0)
    plant_context = station.robot.plant.GetMyContextFromRoot(context)
    waist = station.robot.macro_joints[0]
    tau_lag = 1.0 / (2 * np.pi * params.bandwidth_hz)
    simulator.AdvanceTo(params.latency - 2e-3)
    assert abs(waist.get_angle(plant_context) - Q0[0]) < 0.02 * STEP[0]
    simulator.AdvanceTo(params.latency + tau_lag)
    early = (waist.get_angle(plant_context) - Q0[0]) / STEP[0]
    simulator.AdvanceTo(params.latency + 6 * tau_lag)
    late = (waist.get_angle(plant_context) - Q0[0]) / STEP[0]
    # One time constant: 63 % for the lag alone; the stiff servo (40 Hz) lags it a little.
    assert 0.4 < early < 0.68
    assert late == pytest.approx(1.0, abs=0.03)


def test_build_diagram_option_replaces_the_ik_and_servos():
    scenario = load_scenario("approach_slide_leave")
    default = build_diagram(scenario)
    assert default.macro_interface is None and default.servos is not None
    robot = build_diagram(scenario, macro_interface=CommercialMacroParams())
    assert robot.macro_ik is None and robot.servos is None
    assert robot.systems["joint_servos"] is robot.macro_interface
    names = {system.get_name() for system in robot.diagram.GetSystems()}
    assert "commercial_macro_interface" in names and "macro_ik" not in names
