"""The controller's task graph (paper Figures 9 and 11): every task, the diagram system that runs
it and where its period comes from, and every message between two tasks, named once.

A message is one mailbox write on the real machine (§2.0) and ONE port in the diagram: the
sender's output port and the receiver's input port share its name (``port``), and its length in
32-bit words is the size of its layout in ``mm_drake.layouts`` (one C31 float per scalar). The
partition report (``mm_drake.compute.partition``), the latencies ``build_diagram`` puts on the
wires (``mm_drake.compute.apply``), the balancing helper and the partition study all read these
two tables; nothing else lists the tasks or the messages.

Tasks (in data-flow order, which breaks rate-monotonic priority ties):

    micro_sensor_read    station          micro encoders + velocity unit -> micro_sensors
    adc_read             station          strain-gauge A/D -> force_reading
    macro_sensor_read    station          macro encoders + velocity unit -> macro_sensors
    planner              planner          targets, o_d
    macro_state          macro_state_estimator     macro_state
    impedance_force      micro_controller          tau, x_i
    safety_monitor       safety_monitor   mode (to the planner), brake (to the macro D/A write)
    impedance_position   impedance_position_group  position_group
    macro_trajectory     macro_trajectory_generator  macro_target, xdd_ad
    macro_ik             macro_ik         joint_target
    joint_servos         joint_servos     tau
    micro_dac_write      tau_command      the D/A's micro channels (Multiplexer input u1)
    macro_dac_write      tau_command      the D/A's macro channels (Multiplexer input u0)

The safety monitor (beyond the paper) runs at the force group's rate on its unit. Its gate on
the D/A commands and the servos' target (``mm_drake.diagram.GATED_COMMANDS``) is modelled as
settings it writes at its tick and the receivers apply (``mm_drake.diagram.GATES``): they
reach the receivers with no mailbox delay, which on the macro's unit is shorter than one D/A
period and so unobservable there (``mm_drake.compute.apply``: L < gcd of the periods); they
are not messages of their own.
Its brake command is one: the macro's D/A write sets the holding brakes' coil drivers with
the torques (``mm_drake.diagram.STATION_COMMANDS``: the station's ``brake`` input).

``macro_state`` (the macro's forward kinematics and the motion of the micro frame from the
measured joints, which the impedance law and the macro trajectory generator both need) is not
named in the paper; it is a task of its own so that it can be placed.
"""

from __future__ import annotations

import dataclasses
import functools

from mm_drake import layouts
from mm_drake.layouts import Layout


@dataclasses.dataclass(frozen=True)
class TaskNode:
    """One periodic task: its name, the name of the diagram system that runs it, and the
    scenario fields (dotted paths) its period is read from: the smallest of them, s."""

    name: str
    system: str
    period_fields: tuple[str, ...]

    def period(self, scenario) -> float:
        """The task's period in ``scenario``, s."""
        return min(_field(scenario, path) for path in self.period_fields)


@dataclasses.dataclass(frozen=True)
class Message:
    """Data ``sender`` posts to ``receiver`` at the sender's rate: the sender's output port
    ``port`` to the receiver's input port of the same name (``receiver_port`` when the
    receiving system names it otherwise), ``layout.size`` 32-bit words."""

    sender: str
    receiver: str
    port: str
    layout: Layout
    receiver_port: str = ""

    @property
    def words(self) -> int:
        """Length of the message, 32-bit words."""
        return self.layout.size

    @property
    def input_port(self) -> str:
        """The receiving system's input port."""
        return self.receiver_port or self.port


_SENSOR_PERIODS = ("hardware.encoder.sample_period", "hardware.velocity.sample_period")

TASKS: tuple[TaskNode, ...] = (
    TaskNode("micro_sensor_read", "station", _SENSOR_PERIODS),
    TaskNode("adc_read", "station", ("hardware.gauges.sample_period",)),
    TaskNode("macro_sensor_read", "station", _SENSOR_PERIODS),
    TaskNode("planner", "planner", ("planner.period",)),
    # The macro state estimate runs at the position group's rate (both feed the force group's
    # slow-changing terms).
    TaskNode("macro_state", "macro_state_estimator", ("impedance.position_period",)),
    TaskNode("impedance_force", "micro_controller", ("impedance.force_period",)),
    TaskNode("safety_monitor", "safety_monitor", ("impedance.force_period",)),
    TaskNode("impedance_position", "impedance_position_group", ("impedance.position_period",)),
    TaskNode(
        "macro_trajectory", "macro_trajectory_generator", ("macro_control.trajectory.period",)
    ),
    TaskNode("macro_ik", "macro_ik", ("macro_control.ik.period",)),
    TaskNode("joint_servos", "joint_servos", ("macro_control.servo.period",)),
    TaskNode("micro_dac_write", "tau_command", ("hardware.dac.sample_period",)),
    TaskNode("macro_dac_write", "tau_command", ("hardware.dac.sample_period",)),
)
"""Every task, in data-flow order."""

TASK_NAMES: tuple[str, ...] = tuple(task.name for task in TASKS)

MESSAGES: tuple[Message, ...] = (
    # The planner's outputs (Figure 9): X_0, X_0', X_0'' and M_s, C_s, K_s to the force group
    # and (its feed-forward) to the macro trajectory generator; o_d to the macro IK.
    Message("planner", "impedance_force", "targets", layouts.PLANNER_TARGETS),
    Message("planner", "macro_trajectory", "targets", layouts.PLANNER_TARGETS),
    Message("planner", "macro_ik", "o_d", layouts.TOOL_AXIS),
    # Sensors: micro theta, theta_dot; the 5 gauge readings and their valid flags; macro q, q'.
    Message("micro_sensor_read", "impedance_force", "micro_sensors", layouts.MICRO_SENSORS),
    Message("micro_sensor_read", "impedance_position", "micro_sensors", layouts.MICRO_SENSORS),
    Message("adc_read", "impedance_force", "force_reading", layouts.FORCE_READING),
    Message("macro_sensor_read", "joint_servos", "macro_sensors", layouts.MACRO_SENSORS),
    Message("macro_sensor_read", "macro_state", "macro_sensors", layouts.MACRO_SENSORS),
    # Figure 11: the position-only terms to the force-dependent group.
    Message("impedance_position", "impedance_force", "position_group", layouts.POSITION_GROUP),
    # The macro motion estimate to both impedance groups and the macro trajectory generator.
    Message("macro_state", "impedance_force", "macro_state", layouts.MACRO_STATE),
    Message("macro_state", "impedance_position", "macro_state", layouts.MACRO_STATE),
    Message("macro_state", "macro_trajectory", "macro_state", layouts.MACRO_STATE),
    # The micro offset x_i back to the macro trajectory generator (Figure 9's feedback).
    Message("impedance_force", "macro_trajectory", "x_i", layouts.MICRO_OFFSET),
    Message("impedance_force", "micro_dac_write", "tau", layouts.MICRO_TORQUE, "u1"),
    Message("macro_trajectory", "macro_ik", "macro_target", layouts.MACRO_TARGET),
    # The generator's x_ad'' fed forward into the macro state estimate (its xdd_a).
    Message("macro_trajectory", "macro_state", "xdd_ad", layouts.MACRO_FEEDFORWARD),
    Message("macro_ik", "joint_servos", "joint_target", layouts.JOINT_TARGET),
    Message("joint_servos", "macro_dac_write", "tau", layouts.MACRO_TORQUE, "u0"),
    # The safety monitor: every validity flag, the force, the micro's motion, the plan's force
    # and the position group's J and static torque in; its mode to the planner (the retreat).
    Message("micro_sensor_read", "safety_monitor", "encoder_valid", layouts.VALID_FLAGS),
    Message("micro_sensor_read", "safety_monitor", "velocity_valid", layouts.VALID_FLAGS),
    Message("micro_sensor_read", "safety_monitor", "micro_sensors", layouts.MICRO_SENSORS),
    Message("adc_read", "safety_monitor", "force_reading", layouts.FORCE_READING),
    Message("planner", "safety_monitor", "f_desired", layouts.FORCE_DESIRED),
    Message("impedance_position", "safety_monitor", "position_group", layouts.POSITION_GROUP),
    # The macro state estimate and the force group's tip estimate: the momentum observer's
    # base-motion torque and R_WM (as the force group reads them).
    Message("macro_state", "safety_monitor", "macro_state", layouts.MACRO_STATE),
    Message("impedance_force", "safety_monitor", "x_i", layouts.MICRO_OFFSET),
    Message("safety_monitor", "planner", "mode", layouts.SAFETY_MODE, "safety_mode"),
    # Its brake command to the macro's holding brakes, whose coil drivers the macro's D/A
    # write sets with the torques (the station's ``brake`` input).
    Message("safety_monitor", "macro_dac_write", "brake", layouts.BRAKE_COMMAND),
)
"""Every message between two tasks (one port each)."""

TAU_COMMAND_SIZES = tuple(layouts.ACTUATION.field_size(name) for name in layouts.ACTUATION.names)
"""The ``tau_command`` Multiplexer's inputs (``layouts.ACTUATION``): u0 the macro D/A channels,
u1 the micro's, u2 the spindle drive's channel (from the station)."""


def task(name: str) -> TaskNode:
    """The task called ``name``.

    Raises:
      ValueError: if there is no such task.
    """
    for node in TASKS:
        if node.name == name:
            return node
    raise ValueError(f"task {name!r}: not one of {TASK_NAMES}")


def periods(scenario) -> dict[str, float]:
    """Task name -> period in ``scenario``, s."""
    return {node.name: node.period(scenario) for node in TASKS}


def _field(scenario, path: str) -> float:
    return float(functools.reduce(getattr, path.split("."), scenario))


def _check() -> None:
    names = set(TASK_NAMES)
    if len(names) != len(TASKS):
        raise ValueError(f"task names {TASK_NAMES} must be distinct")
    seen = set()
    for message in MESSAGES:
        for role in ("sender", "receiver"):
            if getattr(message, role) not in names:
                raise ValueError(f"message {message}: {role} is not a task")
        key = (message.sender, message.receiver, message.input_port)
        if key in seen:
            raise ValueError(f"message {key} listed twice")
        seen.add(key)


_check()
