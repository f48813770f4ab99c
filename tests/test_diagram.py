"""The Figure 9 diagram: the station's ports, physics honesty of the wiring (no controller
reads the plant's truth along any path), and the compute partition's latencies as the
receivers see them in the simulated diagram."""

import numpy as np
import pytest
from pydrake.geometry import Meshcat
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import LeafSystem

from mm_drake.compute.apply import common_period, wire_delays
from mm_drake.compute.partition import default_tasks, evaluate
from mm_drake.compute.report import summary
from mm_drake.compute.task_graph import MESSAGES
from mm_drake.diagram import (
    GATED_COMMANDS,
    MICRO_CONTROLLER_INPUTS,
    STATION_COMMANDS,
    MakeMacroMicroStation,
    build_diagram,
)
from mm_drake.layouts import PLANNER_TARGETS
from mm_drake.run import collect_log
from mm_drake.scenario import load_scenario

STATION_INPUTS = {
    "tau_command": 9,
    "f_disturbance_W": 3,
    "brake": 5,
    "macro_gate": 10,
    "micro_gate": 6,
}
STATION_OUTPUTS = {
    "q": 5,
    "q_dot": 5,
    "theta": 3,
    "theta_dot": 3,
    "encoder_valid": 8,
    "velocity_valid": 8,
    "f": 5,
    "f_valid": 5,
    "macro_sensors": 10,
    "micro_sensors": 6,
    "force_reading": 10,
    "tau": 9,
    "spindle_command": 1,
}
TRUTH = {
    "state",
    "contact_force_W",
    "contact_results",
    "body_poses",
    "query_object",
    "brake_state",
    "tau_register",
}
START = 0.5
"""Inside the approach: the planner's targets and the robot move every sample, s."""
WINDOW = 0.05
"""The window in which the receivers' inputs are checked, s (10 ticks of the slowest task)."""
GRID = 500e-6
"""Every task's period is a multiple of this, s: the receivers' instants are on it."""
BEFORE = 0.7e-6
"""The receivers' inputs are probed this long before each instant of the grid, s (what a
receiver sampled at t reads is its input just before t: events at t are simultaneous)."""


def _scenario(*overrides):
    return load_scenario("approach_slide_leave", list(overrides))


@pytest.fixture(scope="module")
def robot():
    return build_diagram(_scenario())


def test_station_ports():
    handle = MakeMacroMicroStation(_scenario())
    station = handle.diagram
    inputs = {
        station.get_input_port(i).get_name(): station.get_input_port(i).size()
        for i in range(station.num_input_ports())
    }
    assert inputs == STATION_INPUTS
    outputs = {station.get_output_port(i).get_name() for i in range(station.num_output_ports())}
    assert outputs == set(STATION_OUTPUTS) | TRUTH
    for name, size in STATION_OUTPUTS.items():
        assert station.GetOutputPort(name).size() == size, name


def _sources(diagram):
    """(system, input port index) -> (source system, output port index) of every wire."""
    return {
        (system, int(index)): (source, int(port))
        for (system, index), (source, port) in diagram.connection_map().items()
    }


def test_controllers_never_read_ground_truth_along_any_path(robot):
    """From every input of every controller (every system but the station and the logger),
    back through every system on the way (holds, gains, multiplexers, other controllers) to
    the station: only its hardware outputs are ever reached, never its truth ports."""
    station = robot.station.diagram
    wires = _sources(robot.diagram)
    logging = {robot.logger, robot.diagram.GetSubsystemByName("log_rows")}
    controllers = [s for s in robot.diagram.GetSystems() if s is not station and s not in logging]
    reached = set()
    for controller in controllers:
        stack, seen = [controller], {controller}
        while stack:
            system = stack.pop()
            for index in range(system.num_input_ports()):
                source, port = wires[(system, index)]
                if source is station:
                    name = station.get_output_port(port).get_name()
                    assert name not in TRUTH, f"{controller.get_name()} reads {name}"
                    reached.add(name)
                elif source not in seen:
                    seen.add(source)
                    stack.append(source)
    assert {"micro_sensors", "force_reading", "macro_sensors"} <= reached


def _receiving_port(robot, message):
    """The system and input port a message arrives at: the receiver's (a command through the
    safety monitor's gate, GATED_COMMANDS, reaches the monitor's input too, from the same
    wire), or the station's for a command of its own (STATION_COMMANDS)."""
    direct = STATION_COMMANDS.get((message.receiver, message.input_port))
    if direct is not None:
        return robot.station.diagram, direct
    return robot.systems[message.receiver], message.input_port


def test_every_message_is_one_wire_between_its_tasks_systems(robot):
    wires = _sources(robot.diagram)
    for message in MESSAGES:
        receiver, input_port = _receiving_port(robot, message)
        sender = robot.systems[message.sender]
        source, port = wires[(receiver, int(receiver.GetInputPort(input_port).get_index()))]
        gated = GATED_COMMANDS.get((message.receiver, message.input_port))
        if gated is not None:  # the monitor watches what the receiver gets
            monitor_input = int(robot.safety.GetInputPort(gated).get_index())
            assert wires[(robot.safety, monitor_input)] == (source, port), message
        if source is not sender:  # a hold on the wire
            assert source in robot.holds, message
            source, port = _sources(robot.diagram)[(source, 0)]
        assert source is sender, message
        assert sender.get_output_port(port).get_name() == message.port


def _cross_unit(report):
    return [c for c in report.connections if c.crosses_units]


def _probe(robot, connections):
    """Simulates to START, then records just before every grid instant t_j of the window the
    sender's message port and the receiver's input port of every connection; returns the
    instants and {(sender, receiver): (sent, seen)}."""
    simulator = Simulator(robot.diagram)
    context = simulator.get_mutable_context()
    robot.initialize(context)
    simulator.Initialize()
    simulator.AdvanceTo(START)
    ports = {}
    for c in connections:
        (message,) = [
            m for m in MESSAGES if (m.sender, m.receiver, m.port) == (c.sender, c.receiver, c.port)
        ]
        sender = robot.systems[c.sender]
        receiver, input_port = _receiving_port(robot, message)
        ports[(c.sender, c.receiver)] = (
            sender.GetOutputPort(message.port),
            sender.GetMyContextFromRoot(context),
            receiver.GetInputPort(input_port),
            receiver.GetMyContextFromRoot(context),
        )
    instants = START + GRID * np.arange(1, round(WINDOW / GRID) + 1)
    records = {key: ([], []) for key in ports}
    for t in instants:
        simulator.AdvanceTo(t - BEFORE)
        for key, (out, out_context, inp, inp_context) in ports.items():
            records[key][0].append(np.array(out.Eval(out_context)))
            records[key][1].append(np.array(inp.Eval(inp_context)))
    return instants, {k: (np.array(a), np.array(b)) for k, (a, b) in records.items()}


def _check_late_by_latency(instants, sent, seen, period, receiver_period, latency):
    """At each of its instants t the receiver reads what the sender sent at its last tick
    k T_s with k T_s + L < t (the sender's port on (k T_s, (k + 1) T_s)). Returns how many
    distinct values the receiver read (so a test can tell a moving signal from a constant
    one)."""
    ns = np.round(instants * 1e9).astype(np.int64)
    probes = ns - round(BEFORE * 1e9)
    n_s, n_r, n_l = round(period * 1e9), round(receiver_period * 1e9), round(latency * 1e9)
    read = []
    for j, t in enumerate(ns):
        if t % n_r:
            continue  # not an instant of this receiver
        k = (t - n_l - 1) // n_s
        inside = np.flatnonzero((probes > k * n_s) & (probes < (k + 1) * n_s))
        if not inside.size:
            continue  # that tick is before the window
        np.testing.assert_array_equal(seen[j], sent[inside[0]], err_msg=f"t = {t} ns")
        read.append(seen[j].tobytes())
    assert len(read) >= 4
    return len(set(read))


@pytest.mark.parametrize("extra_latency", [0.0, 2.4e-3])
def test_every_cross_unit_message_is_seen_exactly_its_latency_late(extra_latency):
    """Every message between units of ``mm-drake partition --json`` (the same summary), with
    every hold built at its exact latency (also those the elision rule leaves out): at each of
    its instants t the receiver reads the sender's sample of its last tick before t - L. With
    2.4 ms of extra latency the rule builds every hold itself (L >= gcd of the periods, 5 ms at
    most), at the middle of L's gcd interval, and the receivers read the same."""
    scenario = _scenario(f"compute.extra_latency={extra_latency!r}")
    report = evaluate(default_tasks(scenario), scenario.compute)
    crossing = [
        (c["sender"], c["receiver"])
        for c in summary(report, scenario.compute)["connections"]
        if c["sender_unit"] != c["receiver_unit"]
    ]
    assert ("impedance_position", "impedance_force") in crossing
    assert ("micro_sensor_read", "impedance_position") in crossing
    robot = build_diagram(scenario, exact_holds=extra_latency == 0.0)
    delays = wire_delays(robot.partition)
    assert len(robot.holds) == len(crossing)
    times, records = _probe(robot, _cross_unit(robot.partition))
    moving = 0
    for key in crossing:
        delay = delays[key]
        assert delay.observable or extra_latency == 0.0
        sent, seen = records[key]
        moving += (
            _check_late_by_latency(
                times, sent, seen, delay.period, delay.receiver_period, delay.latency
            )
            > 1
        )
    # Constant on the plate: o_d (planner -> macro_ik), f_desired (planner -> safety_monitor),
    # the safety mode (safety_monitor -> planner, run throughout) and its brake command
    # (safety_monitor -> macro_dac_write, released throughout).
    assert moving >= len(crossing) - 4


def test_holds_the_receivers_cannot_see_change_nothing_in_the_log():
    """With the paper's partition most cross-unit latencies are below gcd(T_s, T_r) and their
    holds are not built; building them all leaves every logged signal bitwise the same."""
    scenario = _scenario("duration_s=0.6")
    elided = build_diagram(scenario)
    forced = build_diagram(scenario, exact_holds=True)
    report = elided.partition
    unobservable = [d for d in wire_delays(report).values() if not d.observable]
    assert len(unobservable) >= 5
    for delay in unobservable:
        assert delay.latency < common_period(delay.period, delay.receiver_period)
    assert len(forced.holds) == len(elided.holds) + len(unobservable)
    logs = []
    for robot in (elided, forced):
        simulator = Simulator(robot.diagram)
        context = simulator.get_mutable_context()
        robot.initialize(context)
        simulator.Initialize()
        simulator.AdvanceTo(scenario.duration_s)
        logs.append(collect_log(robot, context))
    assert logs[0].keys() == logs[1].keys()
    for key in logs[0]:
        np.testing.assert_array_equal(logs[0][key], logs[1][key], err_msg=key)


def test_holds_start_from_their_inputs_initial_value():
    """A built hold's state after ``initialize`` is its sender's output after initialization
    (not zero): here every hold forced in, read before the first tick."""
    robot = build_diagram(_scenario(), exact_holds=True)
    simulator = Simulator(robot.diagram)
    context = simulator.get_mutable_context()
    robot.initialize(context)
    simulator.Initialize()
    assert robot.holds
    for hold in robot.holds:
        value = hold.get_output_port().Eval(hold.GetMyContextFromRoot(context))
        source = hold.get_input_port().Eval(hold.GetMyContextFromRoot(context))
        np.testing.assert_array_equal(value, source, err_msg=hold.get_name())
    (targets,) = [h for h in robot.holds if "planner_impedance_force" in h.get_name()]
    assert np.any(targets.get_output_port().Eval(targets.GetMyContextFromRoot(context)))


class _UserController(LeafSystem):
    """A micro controller taking single signals (as tutorials' hybrid controller does)."""

    def __init__(self):
        super().__init__()
        for name, size in (("x_eq", 3), ("Ks", 3), ("theta", 3), ("f_valid", 5), ("o_d", 3)):
            self.DeclareVectorInputPort(name, size)
        self.DeclareVectorOutputPort("tau", 3, lambda context, out: out.SetZero())
        self.DeclareVectorOutputPort("x_i", 3, lambda context, out: out.SetZero())


def test_a_micro_controller_takes_single_signals_by_name():
    robot = build_diagram(_scenario(), micro_controller=_UserController(), apply_partition=False)
    # The position group is built for the safety monitor (J, the safe torque) all the same.
    assert not robot.impedance.HasInputPort("position_group")
    index = int(robot.safety.GetInputPort("position_group").get_index())
    assert _sources(robot.diagram)[(robot.safety, index)][0] is robot.impedance_position
    context = robot.diagram.CreateDefaultContext()
    robot.initialize(context)
    user = robot.impedance
    user_context = user.GetMyContextFromRoot(context)
    targets = robot.planner.GetOutputPort("targets").Eval(
        robot.planner.GetMyContextFromRoot(context)
    )
    np.testing.assert_array_equal(
        user.GetInputPort("x_eq").Eval(user_context), targets[PLANNER_TARGETS.slice("x_eq")]
    )
    np.testing.assert_array_equal(
        user.GetInputPort("Ks").Eval(user_context), targets[PLANNER_TARGETS.slice("Ks")]
    )
    station = robot.station.diagram
    station_context = station.GetMyContextFromRoot(context)
    for name in ("theta", "f_valid"):
        np.testing.assert_array_equal(
            user.GetInputPort(name).Eval(user_context),
            station.GetOutputPort(name).Eval(station_context),
        )
    assert "theta" in MICRO_CONTROLLER_INPUTS and "position_group" in MICRO_CONTROLLER_INPUTS


def test_a_micro_controller_with_an_unknown_port_is_refused():
    class Misspelled(LeafSystem):
        def __init__(self):
            super().__init__()
            self.DeclareVectorInputPort("thetta", 3)
            self.DeclareVectorOutputPort("tau", 3, lambda c, o: o.SetZero())
            self.DeclareVectorOutputPort("x_i", 3, lambda c, o: o.SetZero())

    with pytest.raises(ValueError, match="thetta"):
        build_diagram(_scenario(), micro_controller=Misspelled())


def test_meshcat_draws_the_station_live_and_a_wrong_type_is_refused():
    meshcat = Meshcat()
    built = build_diagram(_scenario(), meshcat=meshcat)
    assert built.meshcat is meshcat
    kinds = {type(system).__name__ for system in built.station.diagram.GetSystems()}
    assert {"MeshcatVisualizer", "ContactVisualizer"} <= kinds
    simulator = Simulator(built.diagram)
    built.initialize(simulator.get_mutable_context())
    simulator.AdvanceTo(0.01)
    assert meshcat.HasPath("/drake/illustration")
    with pytest.raises(TypeError, match="meshcat = .*must be a pydrake.geometry.Meshcat"):
        build_diagram(_scenario(), meshcat=object())


def test_an_infeasible_partition_is_refused():
    with pytest.raises(ValueError, match=r"unit\d is loaded .* above compute.max_utilisation"):
        build_diagram(_scenario("compute.max_utilisation=0.3"))


def test_station_initialize_sets_the_start_pose():
    handle = MakeMacroMicroStation(_scenario())
    context = handle.diagram.CreateDefaultContext()
    q0 = np.array([0.1, 0.8, 0.1, 0.0, 0.9])
    handle.initialize(context, q0)
    robot = handle.robot
    plant_context = robot.plant.GetMyContextFromRoot(context)
    np.testing.assert_array_equal(robot.plant.GetPositions(plant_context)[robot.macro_q], q0)
    speed = robot.spindle_joint.get_angular_rate(plant_context)
    assert speed == robot.params.tool.speed
