"""The Figure 9 diagram: the station's ports, physics honesty of the wiring, and the compute
partition's latencies applied on the wires between units."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from mm_drake.compute.apply import wire_delays
from mm_drake.diagram import MakeMacroMicroStation, build_diagram
from mm_drake.params.planner import PlannerParams
from mm_drake.scenario import load_scenario

STATION_INPUTS = {"tau_command": 9, "f_disturbance_W": 3}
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
    "state": 24,
    "contact_force_W": 3,
}
TRUTH = {"state", "contact_force_W", "contact_results", "body_poses", "query_object"}


@pytest.fixture(scope="module")
def robot():
    return build_diagram(load_scenario("approach_slide_leave"))


def test_station_ports():
    handle = MakeMacroMicroStation(load_scenario("approach_slide_leave"))
    assert set(handle.port_names()["inputs"]) == set(STATION_INPUTS)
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


def test_controllers_never_read_ground_truth(robot):
    """Every controller input comes from a hardware output of the station or another
    controller (possibly through a partition delay), never from the plant's truth ports."""
    station = robot.station.diagram
    truth_ports = {station.GetOutputPort(name) for name in TRUTH}
    loggers = set(robot.loggers.values())
    for (system, _), (source, port_index) in robot.diagram.connection_map().items():
        if system in loggers:
            continue
        if source is station:
            assert source.get_output_port(port_index) not in truth_ports, system.get_name()


def test_inter_unit_latency_shows_in_the_simulated_signal(robot):
    """planner (unit 1) -> impedance law (unit 2): the impedance law's x_eq input takes the
    planner's new sample L = the partition's latency after the planner's tick, not before."""
    delays = wire_delays(robot.partition)
    latency = delays[("planner", "impedance_force")].latency
    period = PlannerParams().period
    assert 0.0 < latency < period
    simulator = Simulator(robot.diagram)
    context = simulator.get_mutable_context()
    robot.initialize(context)
    planner_context = robot.planner.GetMyContextFromRoot(context)
    micro_context = robot.impedance.GetMyContextFromRoot(context)
    tick = 0.5  # inside the approach: X_0 moves every planner sample
    simulator.AdvanceTo(tick + 0.5 * latency)
    new = robot.planner.GetOutputPort("x_eq").Eval(planner_context).copy()
    seen_early = robot.impedance.GetInputPort("x_eq").Eval(micro_context).copy()
    simulator.AdvanceTo(tick + latency + 1e-6)
    seen_late = robot.impedance.GetInputPort("x_eq").Eval(micro_context).copy()
    assert not np.array_equal(seen_early, new)
    np.testing.assert_array_equal(seen_late, new)
    np.testing.assert_array_equal(seen_early, robot.planner.plan.evaluate(tick - period).x)


def test_a_micro_controller_with_an_unknown_port_is_refused():
    from pydrake.systems.framework import LeafSystem

    class Misspelled(LeafSystem):
        def __init__(self):
            super().__init__()
            self.DeclareVectorInputPort("thetta", 3)
            self.DeclareVectorOutputPort("tau", 3, lambda c, o: o.SetZero())
            self.DeclareVectorOutputPort("x_i", 3, lambda c, o: o.SetZero())

    with pytest.raises(ValueError, match="thetta"):
        build_diagram(load_scenario("approach_slide_leave"), micro_controller=Misspelled())


def test_station_initialize_sets_the_start_pose():
    handle = MakeMacroMicroStation(load_scenario("approach_slide_leave"))
    context = handle.diagram.CreateDefaultContext()
    q0 = np.array([0.1, 0.8, 0.1, 0.0, 0.9])
    handle.initialize(context, q0)
    robot = handle.robot
    plant_context = robot.plant.GetMyContextFromRoot(context)
    np.testing.assert_array_equal(robot.plant.GetPositions(plant_context)[robot.macro_q], q0)
    speed = robot.spindle_joint.get_angular_rate(plant_context)
    assert speed == robot.params.tool.speed
