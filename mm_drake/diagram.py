"""The Figure 9 diagram: the robot station (plant and hardware) and the controllers around it.

Two layers, in the style of Drake's hardware station:

* ``MakeMacroMicroStation(scenario)`` -> a ``Diagram`` holding the MultibodyPlant and SceneGraph,
  the sensors and actuators of §2.0 (quadrature encoders, dual-mode velocity estimators, the
  strain gauges behind the multiplexed A/D converter, the D/A converter and amplifiers) and the
  spindle's own speed-mode drive, and the macro motors' holding brakes (in the D/A's
  model, acting on the true shafts). Its exported ports are what the paper's controllers touch:

    inputs   tau_command (9)   joint-side torque commands to the D/A unit: macro 1-5, micro 1-3,
                               spindle (the spindle channel is driven by the station's own
                               spindle drive when left unconnected: see ``spindle_command``)
             brake (5)         the macro's holding brakes, 1 = brake (unconnected: released)
             macro_gate (10), micro_gate (6)   the safety monitor's gate on the D/A's macro
                               and micro channels (layouts MACRO_GATE, MICRO_GATE: per
                               channel closed, then the value written instead of the command;
                               unconnected: no gate)
             f_disturbance_W (3)  an external force pushed onto the pad, N (truth, for tests)
    outputs  q, q_dot (5)      macro joints as the encoders / velocity unit read them
             theta, theta_dot (3)  micro arm joints, likewise
             encoder_valid, velocity_valid (8)   flags of the position/velocity unit
             f, f_valid (5)    strain-gauge force/moment readings and their flags
             macro_sensors (10), micro_sensors (6), force_reading (10)   the same readings as
                               the controllers' messages, one port each (layouts
                               MACRO_SENSORS: q, q_dot; MICRO_SENSORS: theta, theta_dot;
                               FORCE_READING: f, f_valid), state output ports of the
                               position/velocity unit and the A/D, all sampled at the
                               plant's steps from its post-step state
             tau (9)           the torque the D/A and amplifiers apply, N*m
             tau_register (9)  the command of the D/A's last write, N*m (its input latch;
                               ground truth for the log: where tau leaves it, a D/A
                               channel or an amplifier failed)
             spindle_command (1)  the spindle drive's torque request (wire it to tau_command[8])
             state (24)        plant state (ground truth: log it, never feed it back)
             brake_state (20)  the holding brakes' state (layout BRAKE_STATE: engaged flags,
                               timers, anchors, torques; ground truth, likewise)
             contact_force_W (3)  the work piece's force on the tool (ground truth)
             query_object, contact_results, body_poses   for visualisers and loggers

* ``build_diagram(scenario)`` adds the station and the Figure 9 controllers to one builder: the
  trajectory planner, the impedance law's position and force groups, the macro state estimator,
  the macro trajectory generator, the macro inverse kinematics and the joint servos, plus
  one logger (one Multiplexer of the logged ports). Their wiring is the task graph's
  (``mm_drake.compute.task_graph``): one port per message, with the compute partition's
  latencies on the wires between units. Any of them can be replaced by building the station
  and wiring your own (see tutorials/).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import (
    AffineSystem,
    Demultiplexer,
    MatrixGain,
    Multiplexer,
    Saturation,
    TrajectorySource,
    VectorLogSink,
)
from pydrake.trajectories import PiecewisePolynomial

from mm_drake.animation import add_live_visualization
from mm_drake.compute.apply import connect_with_latency, initialize_holds
from mm_drake.compute.overrun import freeze_input, freeze_message, stalled_tasks
from mm_drake.compute.partition import PartitionReport, analyse, default_tasks
from mm_drake.compute.task_graph import MESSAGES, TAU_COMMAND_SIZES, periods, task
from mm_drake.dispatch import skip_witness_lookup
from mm_drake.hardware.dac_amplifier import DacAmplifier
from mm_drake.hardware.position_velocity_unit import PositionVelocityUnit
from mm_drake.hardware.strain_gauge_adc import StrainGaugeADC
from mm_drake.kinematics.macro import MacroKinematics
from mm_drake.layouts import (
    FORCE_READING,
    JOINT_TARGET,
    MACRO_TARGET,
    MICRO_SENSORS,
    PLANNER_TARGETS,
    TOOL_WRENCH,
    UNIT_REGISTERS,
    Layout,
)
from mm_drake.params import RobotParams, validate
from mm_drake.params.commercial_macro import CommercialMacroParams
from mm_drake.params.hardware import dac_gear_ratios, encoder_gear_ratios
from mm_drake.physics.tool_force import ToolForce
from mm_drake.physics.tool_wrench import ToolWrench
from mm_drake.plan import EquilibriumPlan
from mm_drake.plant import HOME_Q, RobotHandles, add_robot
from mm_drake.scenario import Scenario, check_flags, check_scenario
from mm_drake.systems.commercial_macro import CommercialMacroInterface
from mm_drake.systems.impedance_force import ImpedanceForceGroup
from mm_drake.systems.impedance_position import ImpedancePositionGroup
from mm_drake.systems.joint_servo import JointServos
from mm_drake.systems.macro_ik import MacroInverseKinematics
from mm_drake.systems.macro_state_estimator import MacroStateEstimator
from mm_drake.systems.macro_trajectory import MacroTrajectoryGenerator
from mm_drake.systems.planner import TrajectoryPlanner
from mm_drake.systems.safety_monitor import SafetyMonitor

MICRO_CONTROLLER_SIGNALS: dict[str, tuple[str, str, Layout | None]] = {
    **{name: ("planner", "targets", PLANNER_TARGETS) for name in PLANNER_TARGETS.names},
    "o_d": ("planner", "o_d", None),
    "f_desired": ("planner", "f_desired", None),
    **{name: ("micro_sensor_read", "micro_sensors", MICRO_SENSORS) for name in MICRO_SENSORS.names},
    **{name: ("adc_read", "force_reading", FORCE_READING) for name in FORCE_READING.names},
}
"""The single signals ``build_diagram`` offers a micro controller besides the force group's
messages: input port name -> (sender task, the sender's port, the layout of that port when the
signal is one field of it, else None)."""

MICRO_CONTROLLER_INPUTS = tuple(
    dict.fromkeys(
        [m.input_port for m in MESSAGES if m.receiver == "impedance_force"]
        + list(MICRO_CONTROLLER_SIGNALS)
    )
)
"""Every input port name a micro controller may have (connected by name)."""

GATED_COMMANDS = {
    ("micro_dac_write", "u1"): "micro_tau",
    ("macro_dac_write", "u0"): "macro_tau",
    ("joint_servos", "joint_target"): "joint_target",
}
"""The messages the safety monitor gates, (receiver task, input port) -> the monitor's input
of that name: the message reaches its receiver and, with the same latency, the monitor (which
watches the commands), and the receiver applies the monitor's gate (GATES): the D/A commands
(``tau_command``'s u1 micro, u0 macro) and the macro joint servos' target."""

GATES = {
    "micro_dac_write": "micro_gate",
    "macro_dac_write": "macro_gate",
    "joint_servos": "servo_gate",
}
"""The safety monitor's gate settings, receiver task -> the name of the monitor's state output
and of the receiver's input: the D/A's (a station input; the D/A writes select the gated value
per channel) and the joint servos'. They reach their receivers with no mailbox delay (the
compute partition's reasoning, ``mm_drake.compute.task_graph``)."""

MACRO_TRAJECTORY_SIGNALS = {
    "f_desired": ("planner", "f_desired"),
    "o_d": ("planner", "o_d"),
    "force_reading": ("adc_read", "force_reading"),
}
"""Signals a replacement of the macro trajectory generator may read besides the generator's
messages: input port name -> (sender task, port), wired directly."""

STATION_COMMANDS = {("macro_dac_write", "brake"): "brake"}
"""The messages a D/A-write task delivers to a station input of its own, (receiver task,
port) -> the station's input: the brake command, which the macro's D/A write sets on the
holding brakes' coil drivers beside the torques."""

LOG_PERIOD = 1.0e-3
"""Sample period of the logger, s (1 kHz: the force metrics resolve the contact transients)."""


def _selector(rows: np.ndarray, size: int) -> np.ndarray:
    """A matrix picking the entries ``rows`` of a vector of length ``size``."""
    matrix = np.zeros((len(rows), size))
    matrix[np.arange(len(rows)), rows] = 1.0
    return matrix


def initial_macro_configuration(plan: EquilibriumPlan, kinematics: MacroKinematics) -> np.ndarray:
    """Macro joints that put the micro's workspace centre at the plan's start with the tool
    along the plan's start axis (the micro centred), from the home pose.

    Raises:
      ValueError: if the start point is out of the macro's reach (with the distance).
    """
    return kinematics.ik(plan.start, plan.start_axis, HOME_Q)


@dataclasses.dataclass
class Station:
    """The station diagram and the handles of the robot inside it."""

    diagram: Diagram
    robot: RobotHandles

    def initialize(self, root_context, q0: np.ndarray = HOME_Q) -> None:
        """Puts the plant in ``root_context`` (the context of any diagram holding the
        station) at the macro joints ``q0`` (rad; default HOME_Q), the micro centred and the
        spindle at its working speed."""
        plant = self.robot.plant
        context = plant.GetMyMutableContextFromRoot(root_context)
        self.robot.set_macro_positions(context, q0)
        self.robot.spindle_joint.set_angular_rate(context, self.robot.params.tool.speed)

    def port_names(self) -> dict[str, list[str]]:
        """The station's exported ports: {"inputs": [...], "outputs": [...]}."""
        diagram = self.diagram
        return dict(
            inputs=[diagram.get_input_port(i).get_name() for i in range(diagram.num_input_ports())],
            outputs=[
                diagram.get_output_port(i).get_name() for i in range(diagram.num_output_ports())
            ],
        )


def _fields(builder: DiagramBuilder, name: str, port, layout: Layout) -> dict:
    """The fields of ``layout`` out of ``port`` as the output ports of one C++ Demultiplexer
    (named ``name``): {field: port}. Each field is an exact copy, computed only when read,
    without a Python call."""
    split = builder.AddNamedSystem(
        name, Demultiplexer([layout.field_size(field) for field in layout.names])
    )
    builder.Connect(port, split.get_input_port())
    return {field: split.get_output_port(i) for i, field in enumerate(layout.names)}


def _export_joint_messages(builder: DiagramBuilder, unit: PositionVelocityUnit) -> None:
    """Exports the position/velocity unit's messages ``macro_sensors`` and ``micro_sensors``
    (its state output ports), for loggers and users the per-quantity ports q, q_dot, theta,
    theta_dot (the unit's slices of the messages, computed only when read) and the flags
    encoder_valid, velocity_valid (fields of the unit's registers split in C++: the safety
    monitor reads both at every tick)."""
    for message in ("macro_sensors", "micro_sensors"):
        builder.ExportOutput(unit.GetOutputPort(message), message)
    for port, name in (
        ("macro_q", "q"),
        ("macro_q_dot", "q_dot"),
        ("micro_theta", "theta"),
        ("micro_theta_dot", "theta_dot"),
    ):
        builder.ExportOutput(unit.GetOutputPort(port), name)
    registers = _fields(builder, "unit_registers", unit.GetOutputPort("registers"), UNIT_REGISTERS)
    for name in ("encoder_valid", "velocity_valid"):
        builder.ExportOutput(registers[name], name)


def MakeMacroMicroStation(scenario: Scenario, *, meshcat: Meshcat | None = None) -> Station:
    """The robot, its sensors and its actuators as one Diagram (see the module docstring).

    With ``meshcat``, the station also draws itself there live as it simulates (illustration
    geometry and contact forces, ``mm_drake.animation.add_live_visualization``).

    Raises:
      TypeError: if ``scenario`` is not a Scenario or ``meshcat`` not a Meshcat.
      ValueError: naming the scenario's first bad field."""
    check_scenario(scenario)
    if meshcat is not None and not isinstance(meshcat, Meshcat):
        raise TypeError(f"meshcat = {meshcat!r}: must be a pydrake.geometry.Meshcat or None")
    builder = DiagramBuilder()
    robot = add_robot(builder, scenario.robot, time_step=scenario.time_step)
    plant = robot.plant
    hardware = scenario.hardware
    nx = plant.num_multibody_states()
    nq = plant.num_positions()
    joint_rows = np.concatenate([robot.macro_q, robot.theta_q])
    joints = builder.AddNamedSystem("joint_angles", MatrixGain(_selector(joint_rows, nx)))
    builder.Connect(plant.get_state_output_port(), joints.get_input_port())
    unit = builder.AddNamedSystem(
        "position_velocity_unit",
        PositionVelocityUnit(
            hardware.encoder,
            hardware.velocity,
            encoder_gear_ratios(scenario.robot.macro.gear_ratio),
        ),
    )
    builder.Connect(joints.get_output_port(), unit.GetInputPort("theta"))
    _export_joint_messages(builder, unit)

    micro = robot.micro_handles
    p_TipPad = np.array([0.0, 0.0, scenario.robot.tool.tool_length])
    wrench = builder.AddNamedSystem(
        "tool_wrench",
        ToolWrench(plant, micro.spindle, micro.tip_carriage, micro.housing, p_TipPad),
    )
    builder.Connect(plant.get_contact_results_output_port(), wrench.GetInputPort("contact_results"))
    builder.Connect(plant.get_geometry_pose_output_port(), wrench.GetInputPort("geometry_pose"))
    tool_force = builder.AddNamedSystem("tool_force", ToolForce(micro.spindle, p_TipPad))
    builder.Connect(
        tool_force.GetOutputPort("applied_force"), plant.get_applied_spatial_force_input_port()
    )
    builder.ExportInput(tool_force.GetInputPort("f_disturbance_W"), "f_disturbance_W")
    builder.ConnectInput("f_disturbance_W", wrench.GetInputPort("f_disturbance_W"))
    wrench_fields = _fields(
        builder, "tool_wrench_fields", wrench.GetOutputPort("tool_wrench"), TOOL_WRENCH
    )
    gauges = builder.AddNamedSystem("strain_gauge_adc", StrainGaugeADC(hardware.gauges))
    builder.Connect(wrench_fields["wrench"], gauges.GetInputPort("wrench"))
    builder.ExportOutput(gauges.GetOutputPort("force_reading"), "force_reading")
    builder.ExportOutput(gauges.GetOutputPort("f"), "f")
    builder.ExportOutput(gauges.GetOutputPort("valid"), "f_valid")

    dac = builder.AddNamedSystem(
        "dac",
        DacAmplifier(
            hardware.dac, dac_gear_ratios(scenario.robot.macro.gear_ratio), hardware.brakes
        ),
    )
    builder.ExportInput(dac.GetInputPort("tau_command"), "tau_command")
    builder.ExportInput(dac.GetInputPort("brake"), "brake")
    for gate in ("macro_gate", "micro_gate"):
        builder.ExportInput(dac.GetInputPort(gate), gate)
    macro_v = nq + np.array([joint.velocity_start() for joint in robot.macro_joints])
    shafts = builder.AddNamedSystem(
        "brake_shafts", MatrixGain(_selector(np.concatenate([robot.macro_q, macro_v]), nx))
    )
    builder.Connect(plant.get_state_output_port(), shafts.get_input_port())
    builder.Connect(shafts.get_output_port(), dac.GetInputPort("shaft_state"))
    builder.Connect(dac.GetOutputPort("actuation"), plant.get_actuation_input_port())
    builder.ExportOutput(dac.GetOutputPort("tau"), "tau")
    builder.ExportOutput(dac.GetOutputPort("command_register"), "tau_register")
    builder.ExportOutput(dac.GetOutputPort("brake_state"), "brake_state")

    tool = scenario.robot.tool
    spindle_v = nq + micro.spindle_joint.velocity_start()
    # The drive's request k (w* - w) from the plant's state, one C++ AffineSystem without
    # state: y = D x + y0, D = -k e_w^T, y0 = k w*.
    drive = builder.AddNamedSystem(
        "spindle_drive",
        AffineSystem(
            A=np.zeros((0, 0)),
            B=np.zeros((0, nx)),
            f0=np.zeros(0),
            C=np.zeros((1, 0)),
            D=-tool.speed_gain * _selector([spindle_v], nx),
            y0=[tool.speed_gain * tool.speed],
        ),
    )
    builder.Connect(plant.get_state_output_port(), drive.get_input_port())
    limit = builder.AddNamedSystem(
        "spindle_limit", Saturation([-tool.torque_limit], [tool.torque_limit])
    )
    builder.Connect(drive.get_output_port(), limit.get_input_port())
    builder.ExportOutput(limit.get_output_port(), "spindle_command")

    builder.ExportOutput(plant.get_state_output_port(), "state")
    builder.ExportOutput(wrench_fields["contact_force_W"], "contact_force_W")
    builder.ExportOutput(plant.get_contact_results_output_port(), "contact_results")
    builder.ExportOutput(plant.get_body_poses_output_port(), "body_poses")
    builder.ExportOutput(robot.scene_graph.get_query_output_port(), "query_object")
    if meshcat is not None:
        add_live_visualization(builder, (plant, robot.scene_graph), meshcat)
    diagram = builder.Build()
    diagram.set_name("macro_micro_station")
    skip_witness_lookup(diagram)
    return Station(diagram=diagram, robot=robot)


@dataclasses.dataclass
class MacroMicroDiagram:
    """The whole Figure 9 diagram and handles to its parts.

    ``systems`` maps every task of the task graph (``mm_drake.compute.task_graph``) to the
    system that runs it (the station for the sensor reads, the ``tau_command`` Multiplexer for
    the D/A writes); ``impedance`` is the force group (or the micro controller that replaced
    it), ``impedance_position`` the position group and ``safety`` the safety monitor;
    ``macro_ik`` and ``servos`` are None when a commercial macro interface
    (``macro_interface``) runs both tasks. ``logger`` samples, every LOG_PERIOD, one row laid
    out as ``log_layout`` (one field per logged port: the station's state, contact_force_W,
    force_reading and tau, the planner's targets, f_desired (as desired_force_W), phase and
    o_d, the disturbance f_disturbance_W, the macro trajectory generator's macro_target, xdd_ad
    and limit_active, the force group's fault as impedance_fault, those the diagram has, the
    safety monitor's mode, reason and source as safety_mode, safety_reason, safety_source, and
    the station's brake_state); ``log_arrays`` splits its log. ``holds`` are the partition's
    latency blocks on the wires; ``meshcat`` is whatever was passed to ``build_diagram``."""

    diagram: Diagram
    station: Station
    planner: TrajectoryPlanner
    impedance: LeafSystem
    impedance_position: ImpedancePositionGroup
    estimator: MacroStateEstimator
    macro_trajectory: LeafSystem
    macro_ik: MacroInverseKinematics | None
    servos: JointServos | None
    logger: VectorLogSink
    log_layout: Layout
    q0: np.ndarray
    partition: PartitionReport | None
    systems: dict[str, object]
    holds: list
    meshcat: object = None
    safety: SafetyMonitor | None = None
    macro_interface: CommercialMacroInterface | None = None

    def initialize(self, root_context) -> None:
        """Puts the plant at the start pose (macro at q0, micro centred, spindle at speed) and
        every latency hold at its input's initial value (``compute.apply.initialize_holds``)."""
        self.station.initialize(root_context, self.q0)
        initialize_holds(self.diagram, self.holds, root_context)

    def log_arrays(self, root_context) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """The logger's sample times (N,) and its fields by ``log_layout`` name, (N, size)
        arrays (copies)."""
        log = self.logger.FindLog(root_context)
        rows = log.data().T
        fields = {
            name: rows[:, self.log_layout.slice(name)].copy() for name in self.log_layout.names
        }
        return log.sample_times().copy(), fields


def partition_report(scenario: Scenario) -> PartitionReport:
    """The compute partition of ``scenario`` (``scenario.compute``) with the rates and costs
    of the systems it configures.

    Raises:
      ValueError: if the partition cannot meet its rates or its load limit (naming the unit
        and by how much).
    """
    return analyse(default_tasks(scenario), scenario.compute)


def build_diagram(
    scenario: Scenario,
    *,
    base_motion_terms: bool = True,
    centring: bool = True,
    apply_partition: bool = True,
    micro_controller: LeafSystem | None = None,
    meshcat=None,
    exact_holds: bool = False,
    controller_robot: RobotParams | None = None,
    safety_monitor: bool = True,
    macro_interface: CommercialMacroParams | None = None,
    macro_trajectory: LeafSystem | None = None,
    plan: EquilibriumPlan | None = None,
) -> MacroMicroDiagram:
    """The station and the Figure 9 controllers in one diagram, with a logger at LOG_PERIOD.

    Every message of the task graph (``mm_drake.compute.task_graph.MESSAGES``) is one wire
    from the sender's output port to the receiver's input port of the same name, through the
    partition's latency when the two tasks are on different units
    (``mm_drake.compute.apply.connect_with_latency``); the D/A-write tasks are the
    ``tau_command`` Multiplexer's inputs (u0 macro, u1 micro, u2 the spindle drive). The
    macro and micro ones and the joint servos' target pass the safety monitor's gate
    (GATED_COMMANDS): each reaches its receiver and, from the same wire, the monitor's input,
    and the receiver applies the gate the monitor writes (GATES: the station's D/A and the
    servos). The planner reads the monitor's mode (its retreat). A message whose sender's unit
    overruns (``scenario.compute.overruns``) passes a ``mm_drake.compute.overrun.MessageFreeze``
    first, and a gated command and its gate each pass one more when the monitor's unit or the
    receiver's unit overruns.

    Args:
      scenario: the validated scenario.
      base_motion_terms: keep the impedance law's §1.2 base-motion terms (default True).
      centring: run the macro trajectory generator; False holds the macro's desired tip at its
        start (the redundancy unused, for comparison).
      apply_partition: put the compute partition's inter-unit latencies on the wires between
        the tasks; False connects them directly.
      micro_controller: a LeafSystem to run instead of the impedance force group (and of the
        position group too when it has no ``position_group`` input). It must have the output
        ports ``tau`` (3) and ``x_i`` (3) and may have any input port of
        MICRO_CONTROLLER_INPUTS: the force group's messages (targets, micro_sensors,
        force_reading, macro_state, position_group) or single signals (x_eq, xd_eq, xdd_eq,
        Ms, Cs, Ks, o_d, f_desired, theta, theta_dot, f, f_valid), connected by name with the
        latency of their sender task. The partition's holds assume it samples its inputs
        every ``impedance.force_period`` at offset 0, as the force group does.
      meshcat: a Meshcat to draw the simulation in live, as it runs (the station's
        ``meshcat``; kept on the result).
      exact_holds: put a hold of the exact latency on every wire between units, also where
        the receiver cannot observe it (for tests); by default only the observable holds are
        built, each on its receiver's coarse grid and, where that allows, sampled at the
        plant's steps (``mm_drake.compute.apply``).
      controller_robot: the robot as the controllers know it (default ``scenario.robot``, the
        plant's own parameters): the impedance groups' micro model (tip masses, flex-bearing
        stiffness, micro geometry), the macro kinematics of the state estimator, the inverse
        kinematics and the start pose, the joint servos' gear ratios and torque limits, and the
        planner's surface, tool reach and contact stiffness. The plant and the hardware keep
        ``scenario.robot``, so a different model here is a model error (the ``model-error``
        study).
      safety_monitor: build the safety monitor and its gate (default True). False connects
        the commands straight to the D/A and leaves the planner in run mode: for reference
        controllers the monitor would end, such as the ``bandwidth`` study's macro-only force
        controller (its micro locked, its first touch above the payload); the product always
        runs with it.
      macro_interface: run a commercial robot's position interface
        (``mm_drake.systems.commercial_macro.CommercialMacroInterface`` with these settings)
        instead of the macro IK and the joint servos; it runs both tasks, its wires (x_ad and
        o_d in, the sensors in, tau out) are direct (the interface models its own latency; the
        partition's holds are those of the C31 units). None (default): the paper's macro.
      macro_trajectory: a LeafSystem to run instead of the macro trajectory generator (e.g.
        ``mm_drake.systems.macro_force.MacroForceController``), with its output ports
        ``macro_target`` (6) and ``xdd_ad`` (3); its inputs among the generator's messages
        and the signals of MACRO_TRAJECTORY_SIGNALS, connected by name.
      plan: an ``EquilibriumPlan`` for the planner to sample instead of the scenario's.

    Raises:
      ValueError: for a bad scenario or controller_robot, an unreachable start pose, an
        infeasible partition or a micro controller with an unknown input port or without
        ``tau``/``x_i``.
      TypeError: naming the argument of the wrong type.
    """
    check_scenario(scenario)
    check_flags(
        base_motion_terms=base_motion_terms,
        centring=centring,
        apply_partition=apply_partition,
        exact_holds=exact_holds,
        safety_monitor=safety_monitor,
    )
    if micro_controller is not None and not isinstance(micro_controller, LeafSystem):
        raise TypeError(
            f"micro_controller: must be a pydrake LeafSystem or None, got {micro_controller!r}"
        )
    if controller_robot is not None and not isinstance(controller_robot, RobotParams):
        raise TypeError(
            f"controller_robot: must be a RobotParams or None, got {controller_robot!r}"
        )
    model = scenario.robot if controller_robot is None else controller_robot
    validate(model, prefix="controller_robot.")
    report = partition_report(scenario) if apply_partition else None
    builder = DiagramBuilder()
    station = MakeMacroMicroStation(scenario, meshcat=meshcat)
    builder.AddNamedSystem("station", station.diagram)
    st = station.diagram
    kinematics = MacroKinematics.from_params(model)
    planner = builder.AddNamedSystem(
        task("planner").system,
        TrajectoryPlanner(dataclasses.replace(scenario, robot=model), scenario.planner, plan),
    )
    q0 = initial_macro_configuration(planner.plan, kinematics)
    if micro_controller is None:
        micro_controller = ImpedanceForceGroup(
            model, scenario.impedance, base_motion_terms=base_motion_terms
        )
    else:
        _check_micro_controller(micro_controller)
    impedance = builder.AddNamedSystem(task("impedance_force").system, micro_controller)
    # The position group is built for the safety monitor even when a micro controller
    # without a position_group input replaces the force group.
    position = builder.AddNamedSystem(
        task("impedance_position").system,
        ImpedancePositionGroup(model, scenario.impedance),
    )
    safety = None
    if safety_monitor:
        safety = builder.AddNamedSystem(
            task("safety_monitor").system,
            SafetyMonitor.from_scenario(scenario, model=position.dynamics),
        )
    estimator = builder.AddNamedSystem(
        task("macro_state").system,
        MacroStateEstimator(kinematics, q0, scenario.impedance.position_period),
    )
    control = scenario.macro_control
    x_a0, _ = kinematics.fk(q0)
    generator = MacroTrajectoryGenerator(x_a0, control.trajectory) if centring else _MacroHold(x_a0)
    replaced = macro_trajectory is not None
    if replaced:
        centring, generator = False, macro_trajectory
    macro_trajectory = builder.AddNamedSystem(task("macro_trajectory").system, generator)
    interface = macro_ik = servos = None
    if macro_interface is None:
        macro_ik = builder.AddNamedSystem(
            task("macro_ik").system, MacroInverseKinematics(q0, control.ik, kinematics)
        )
        servos = builder.AddNamedSystem(
            task("joint_servos").system, JointServos(control.servo, model.macro)
        )
    else:
        interface = builder.AddNamedSystem(
            "commercial_macro_interface",
            CommercialMacroInterface(
                q0, macro_interface, kinematics, model.macro, control.servo, control.ik
            ),
        )
    commands = builder.AddNamedSystem(
        task("micro_dac_write").system, Multiplexer(list(TAU_COMMAND_SIZES))
    )
    systems = {
        "micro_sensor_read": st,
        "adc_read": st,
        "macro_sensor_read": st,
        "planner": planner,
        "macro_state": estimator,
        "impedance_force": impedance,
        "impedance_position": position,
        "safety_monitor": safety,
        "macro_trajectory": macro_trajectory,
        "macro_ik": macro_ik or interface,
        "joint_servos": servos or interface,
        "micro_dac_write": commands,
        "macro_dac_write": commands,
    }
    holds = []
    stalled = stalled_tasks(scenario.compute)
    task_periods = periods(scenario)

    def wire(sender: str, receiver: str, output, input_):
        """Connects ``output`` to ``input_`` as the message from ``sender`` to ``receiver``;
        returns the port that reaches ``input_`` (after the sender's freeze and the latency
        hold, when there are)."""
        if sender in stalled:
            output = freeze_message(
                builder,
                f"overrun_{sender}_{receiver}_{input_.get_name()}",
                output,
                task_periods[sender],
                stalled[sender],
            )
        if report is None or (
            interface is not None and interface in (systems[sender], systems[receiver])
        ):
            builder.Connect(output, input_)
            return output
        hold = connect_with_latency(
            builder,
            report,
            sender,
            receiver,
            output,
            input_,
            exact=exact_holds,
            step=scenario.time_step,
        )
        if hold is None:
            return output
        holds.append(hold)
        return hold.get_output_port()

    for message in MESSAGES:
        receiver = systems[message.receiver]
        if receiver is None or systems[message.sender] is None:
            continue  # no safety monitor
        if receiver is systems[message.sender]:
            continue  # inside one system: the commercial interface runs macro_ik and joint_servos
        input_port = message.input_port
        gated = GATED_COMMANDS.get((message.receiver, input_port)) if safety is not None else None
        direct = STATION_COMMANDS.get((message.receiver, input_port))
        if direct is not None:
            receiver, input_port = st, direct
        if not receiver.HasInputPort(input_port):
            continue
        destination = receiver.GetInputPort(input_port)
        # The receiver of a gated command selects with the monitor's gate, so where the
        # receiver's or the monitor's unit stalls, the command freezes with the gate.
        windows = stalled.get(message.receiver, []) + stalled.get("safety_monitor", [])
        if gated is not None and windows:
            destination = freeze_input(
                builder,
                f"overrun_safety_monitor_{message.receiver}_{input_port}",
                destination,
                task_periods[message.receiver],
                windows,
            )
        delivered = wire(
            message.sender,
            message.receiver,
            systems[message.sender].GetOutputPort(message.port),
            destination,
        )
        if gated is not None:
            builder.Connect(delivered, safety.GetInputPort(gated))
    for receiver, port in GATES.items():
        target = st if systems[receiver] is commands else systems[receiver]
        if safety is None or target is None or not target.HasInputPort(port):
            continue
        source = safety.GetOutputPort(port)
        # The gate is written by the monitor and applied by the receiver's task: it freezes
        # when either unit stalls.
        windows = stalled.get(receiver, []) + stalled.get("safety_monitor", [])
        if windows:
            source = freeze_message(
                builder,
                f"overrun_safety_monitor_{receiver}_{port}",
                source,
                task_periods[receiver],
                windows,
            )
        builder.Connect(source, target.GetInputPort(port))
    if interface is not None and safety is not None:
        # A commercial controller keeps its joint target to itself: the monitor's hold target
        # is the start pose (its servo_gate then reaches no servo: the interface has none).
        start = builder.AddNamedSystem("start_joint_target", _constant(JOINT_TARGET.pack(q_d=q0)))
        builder.Connect(start.get_output_port(), safety.GetInputPort("joint_target"))
    for name, (sender, port, layout) in MICRO_CONTROLLER_SIGNALS.items():
        if impedance.HasInputPort(name):
            source = systems[sender].GetOutputPort(port)
            if layout is not None:
                source = _field(builder, f"{name}_of_{port}", source, layout, name)
            wire(sender, "impedance_force", source, impedance.GetInputPort(name))
    for name, (sender, port) in MACRO_TRAJECTORY_SIGNALS.items():
        if replaced and generator.HasInputPort(name):
            builder.Connect(systems[sender].GetOutputPort(port), generator.GetInputPort(name))
    builder.Connect(st.GetOutputPort("spindle_command"), commands.get_input_port(2))
    builder.Connect(commands.get_output_port(), st.GetInputPort("tau_command"))

    disturbance = scenario.disturbance
    pulse = builder.AddNamedSystem(
        "disturbance",
        _pulse_source(disturbance.force_W, disturbance.start_s, disturbance.duration_s),
    )
    builder.Connect(pulse.get_output_port(), st.GetInputPort("f_disturbance_W"))

    logged = {
        "state": st.GetOutputPort("state"),
        "contact_force_W": st.GetOutputPort("contact_force_W"),
        "force_reading": st.GetOutputPort("force_reading"),
        "tau": st.GetOutputPort("tau"),
        "tau_register": st.GetOutputPort("tau_register"),
        "targets": planner.GetOutputPort("targets"),
        "desired_force_W": planner.GetOutputPort("f_desired"),
        "phase": planner.GetOutputPort("phase"),
        "o_d": planner.GetOutputPort("o_d"),
        "f_disturbance_W": pulse.get_output_port(),
        "macro_target": macro_trajectory.GetOutputPort("macro_target"),
    }
    if centring:
        for name in ("xdd_ad", "limit_active"):
            logged[name] = macro_trajectory.GetOutputPort(name)
    if impedance.HasOutputPort("fault"):
        logged["impedance_fault"] = impedance.GetOutputPort("fault")
    if safety is not None:
        for name in ("mode", "reason", "source"):
            logged[f"safety_{name}"] = safety.GetOutputPort(name)
    logged["brake_state"] = st.GetOutputPort("brake_state")
    log_layout = Layout("log", **{name: port.size() for name, port in logged.items()})
    rows = builder.AddNamedSystem(
        "log_rows", Multiplexer([log_layout.field_size(name) for name in log_layout.names])
    )
    for index, port in enumerate(logged.values()):
        builder.Connect(port, rows.get_input_port(index))
    logger = builder.AddNamedSystem("log", VectorLogSink(log_layout.size, LOG_PERIOD))
    builder.Connect(rows.get_output_port(), logger.get_input_port())
    diagram = builder.Build()
    diagram.set_name("macro_micro_robot")
    skip_witness_lookup(diagram)  # the controllers (and any replacement) too
    return MacroMicroDiagram(
        diagram=diagram,
        station=station,
        planner=planner,
        impedance=impedance,
        impedance_position=position,
        estimator=estimator,
        macro_trajectory=macro_trajectory,
        macro_ik=macro_ik,
        servos=servos,
        logger=logger,
        log_layout=log_layout,
        q0=q0,
        partition=report,
        systems=systems,
        holds=holds,
        meshcat=meshcat,
        safety=safety,
        macro_interface=interface,
    )


def _check_micro_controller(system: LeafSystem) -> None:
    for index in range(system.num_input_ports()):
        name = system.get_input_port(index).get_name()
        if name not in MICRO_CONTROLLER_INPUTS:
            raise ValueError(
                f"micro_controller input port {name!r} is not one the diagram provides: "
                f"use one of {MICRO_CONTROLLER_INPUTS}"
            )
    for name in ("tau", "x_i"):
        if not system.HasOutputPort(name) or system.GetOutputPort(name).size() != 3:
            raise ValueError(f"micro_controller needs an output port {name!r} of size 3")


def _field(builder: DiagramBuilder, name: str, port, layout: Layout, field: str):
    """The output port of a C++ MatrixGain (named ``name``) picking ``field`` of ``layout``
    out of ``port``."""
    rows = np.arange(layout.size)[layout.slice(field)]
    pick = builder.AddNamedSystem(name, MatrixGain(_selector(rows, layout.size)))
    builder.Connect(port, pick.get_input_port())
    return pick.get_output_port()


class _MacroHold(LeafSystem):
    """Stands in for the macro trajectory generator when centring is off: x_ad held at its
    start, xd_ad = xdd_ad = 0 (the generator's ``macro_target`` and ``xdd_ad`` ports)."""

    def __init__(self, x_ad0: np.ndarray):
        super().__init__()
        target = MACRO_TARGET.pack(x_ad=x_ad0)
        self.DeclareVectorOutputPort(
            "macro_target",
            MACRO_TARGET.size,
            lambda context, out: out.SetFromVector(target),
            {self.nothing_ticket()},
        )
        self.DeclareVectorOutputPort(
            "xdd_ad", 3, lambda context, out: out.SetZero(), {self.nothing_ticket()}
        )


def _constant(y0: np.ndarray) -> AffineSystem:
    """y = y0 from a stateless AffineSystem without inputs, whose output Drake knows to be
    independent of time (a ConstantVectorSource's output depends on time, so whatever reads it
    is recomputed at every step)."""
    n = len(y0)
    return AffineSystem(
        A=np.zeros((0, 0)),
        B=np.zeros((0, 0)),
        f0=np.zeros(0),
        C=np.zeros((n, 0)),
        D=np.zeros((n, 0)),
        y0=np.asarray(y0, dtype=float),
    )


def _pulse_source(force_W: list[float], start: float, duration: float):
    """A force f_W for start <= t < start + duration, zero otherwise (a TrajectorySource of a
    zero-order-hold PiecewisePolynomial, so it runs in C++). No pulse: zero from a stateless
    AffineSystem without inputs (y = y0), whose output Drake knows to be independent of time,
    so the tool force and wrench built from it are not recomputed at every step (a
    ConstantVectorSource's output depends on time)."""
    force = np.asarray(force_W, dtype=float).reshape(3, 1)
    if duration <= 0.0 or not np.any(force):
        return _constant(np.zeros(3))
    times = [0.0, start, start + duration, start + duration + 1.0]
    values = np.hstack([np.zeros((3, 1)), force, np.zeros((3, 1)), np.zeros((3, 1))])
    if start == 0.0:
        times, values = times[1:], values[:, 1:]
    return TrajectorySource(PiecewisePolynomial.ZeroOrderHold(times, values))
