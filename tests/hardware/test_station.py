"""MakeMacroMicroStation's hardware: the message ports, and which plant state the samplers see."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from mm_drake.diagram import MakeMacroMicroStation
from mm_drake.layouts import FORCE_READING, MACRO_SENSORS, MICRO_SENSORS, TOOL_WRENCH
from mm_drake.scenario import load_scenario

PERIOD = 5.0e-4  # s: the plant step and every sampler's period in the scenario


def falling_station(adc_bits=12):
    """The station with zero torque (the arm falls under gravity, so the joint angles and the
    tool wrench in M change every plant step) and a constant force of 23 N on the pad."""
    scenario = load_scenario("approach_slide_leave")
    scenario.hardware.gauges.noise_std = 0.0
    scenario.hardware.gauges.adc_bits = adc_bits
    station = MakeMacroMicroStation(scenario)
    builder = DiagramBuilder()
    builder.AddSystem(station.diagram)
    command = builder.AddSystem(ConstantVectorSource(np.zeros(9)))
    builder.Connect(command.get_output_port(), station.diagram.GetInputPort("tau_command"))
    push = builder.AddSystem(ConstantVectorSource([20.0, 5.0, -10.0]))
    builder.Connect(push.get_output_port(), station.diagram.GetInputPort("f_disturbance_W"))
    simulator = Simulator(builder.Build())
    station.initialize(simulator.get_mutable_context())
    return station, simulator


def test_message_ports_are_the_readings():
    station, simulator = falling_station()
    simulator.AdvanceTo(20 * PERIOD)
    diagram = station.diagram
    context = diagram.GetMyContextFromRoot(simulator.get_context())

    def read(name):
        return diagram.GetOutputPort(name).Eval(context)

    for name, layout in (
        ("macro_sensors", MACRO_SENSORS),
        ("micro_sensors", MICRO_SENSORS),
        ("force_reading", FORCE_READING),
    ):
        assert diagram.GetOutputPort(name).size() == layout.size, name
    macro = MACRO_SENSORS.unpack(read("macro_sensors"))
    micro = MICRO_SENSORS.unpack(read("micro_sensors"))
    force = FORCE_READING.unpack(read("force_reading"))
    for message, fields in (
        (macro, dict(q="q", q_dot="q_dot")),
        (micro, dict(theta="theta", theta_dot="theta_dot")),
        (force, dict(f="f", f_valid="f_valid")),
    ):
        for field, port in fields.items():
            np.testing.assert_array_equal(message[field], read(port), port)
    assert np.any(macro["q_dot"] != 0.0)  # the arm is falling: the readings are live


def test_split_fields_are_the_systems_own_values():
    # The flags and the tool wrench reach their readers through C++ Demultiplexers: exact
    # copies of the unit's flag registers and of the tool wrench message, sign of zero included.
    station, simulator = falling_station()
    simulator.AdvanceTo(20 * PERIOD)
    root = simulator.get_context()
    diagram = station.diagram
    context = diagram.GetMyContextFromRoot(root)
    unit = diagram.GetSubsystemByName("position_velocity_unit")
    unit_context = unit.GetMyContextFromRoot(root)
    for name in ("encoder_valid", "velocity_valid"):
        exported = diagram.GetOutputPort(name).Eval(context)
        own = unit.GetOutputPort(name).Eval(unit_context)
        assert exported.tobytes() == own.tobytes(), name
    wrench = diagram.GetSubsystemByName("tool_wrench")
    message = wrench.GetOutputPort("tool_wrench").Eval(wrench.GetMyContextFromRoot(root))
    force = diagram.GetOutputPort("contact_force_W").Eval(context)
    assert force.tobytes() == message[TOOL_WRENCH.slice("contact_force_W")].tobytes()
    gauges = diagram.GetSubsystemByName("strain_gauge_adc")
    sensed = gauges.GetInputPort("wrench").Eval(gauges.GetMyContextFromRoot(root))
    assert sensed.tobytes() == message[TOOL_WRENCH.slice("wrench")].tobytes()
    # A 23 N push on the pad: the wrench carries it, the contact force is zero (no contact).
    np.testing.assert_allclose(np.linalg.norm(sensed[3:]), np.sqrt(20**2 + 5**2 + 10**2))
    np.testing.assert_array_equal(force, 0.0)


def test_encoders_and_adc_see_the_post_step_plant_state():
    # At every read t_k both samplers see the plant state of the step at t_k: the encoders
    # within half a count of the plant's joint angles then (and not those of t_(k-1)); the
    # A/D (24 bits: resolving one step of change) within half an LSB of the tool wrench then.
    station, simulator = falling_station(adc_bits=24)
    diagram = station.diagram
    wrench_system = diagram.GetSubsystemByName("tool_wrench")
    rows = list(station.robot.macro_q)
    kappa = diagram.GetSubsystemByName("position_velocity_unit").kappa[: len(rows)]  # counts/rad
    lsb_force = 50.0 / 2**23  # N (moments: 5 N*m / 2^23), plus the 2 % cross-talk inverse
    previous = None
    for k in range(1, 40):
        simulator.AdvanceTo(k * PERIOD)
        root = simulator.get_context()
        context = diagram.GetMyContextFromRoot(root)
        q_plant = diagram.GetOutputPort("state").Eval(context)[rows]
        message = wrench_system.GetOutputPort("tool_wrench")
        w = message.Eval(wrench_system.GetMyContextFromRoot(root))[TOOL_WRENCH.slice("wrench")]
        sensed = np.array([w[3], w[4], w[5], w[0], w[1]])
        q = diagram.GetOutputPort("q").Eval(context)
        f = diagram.GetOutputPort("f").Eval(context)
        assert np.all(np.abs(q - q_plant) <= 0.5 / kappa + 1e-12), k
        assert np.all(np.abs(f - sensed) <= 2 * lsb_force * np.array([1, 1, 1, 0.1, 0.1])), k
        if previous is not None and k > 5:
            assert np.any(np.abs(q - previous[0]) > 0.5 / kappa)  # distinguishable
            assert np.any(np.abs(f - previous[1]) > 4 * lsb_force)
        previous = (q_plant, sensed)


@pytest.mark.parametrize("input_period, instants_per_step", [(PERIOD, 1), (0.0, 6)])
def test_samplers_add_no_simulator_instant(input_period, instants_per_step):
    # Every sampler reads at the plant's steps: the simulator takes one step per plant step;
    # per-channel A/D sampling (input_period = 0) adds the five scan instants before each read.
    scenario = load_scenario("approach_slide_leave")
    scenario.hardware.gauges.input_period = input_period
    station = MakeMacroMicroStation(scenario)
    builder = DiagramBuilder()
    builder.AddSystem(station.diagram)
    for name, size in (("tau_command", 9), ("f_disturbance_W", 3)):
        source = builder.AddSystem(ConstantVectorSource(np.zeros(size)))
        builder.Connect(source.get_output_port(), station.diagram.GetInputPort(name))
    simulator = Simulator(builder.Build())
    station.initialize(simulator.get_mutable_context())
    simulator.AdvanceTo(10 * PERIOD)
    assert simulator.get_num_steps_taken() == 10 * instants_per_step
