"""The safety monitor (beyond the paper): reads every validity flag the hardware exports, the
force, the micro's motion and the commands, chooses a mode the diagram obeys and gates the D/A
commands. Its law is ``mm_drake.dynamics.safety_law`` (modes, reasons, reactions)."""

from __future__ import annotations

import copy
import math

import numpy as np
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from mm_drake.dynamics.micro_dynamics import MicroDynamics
from mm_drake.dynamics.safety_law import (
    MODE_NAMES,
    REASON_NAMES,
    gate_settings,
    safety_update,
)
from mm_drake.jit import bind
from mm_drake.layouts import (
    BRAKE_COMMAND,
    FORCE_READING,
    JOINT_TARGET,
    MACRO_GATE,
    MACRO_STATE,
    MACRO_TORQUE,
    MICRO_GATE,
    MICRO_OFFSET,
    MICRO_SENSORS,
    MICRO_TORQUE,
    POSITION_GROUP,
    SAFETY_CONFIG,
    SAFETY_MEMORY,
    SAFETY_MEMORY_MODE,
    SAFETY_MEMORY_REASON,
    SAFETY_MEMORY_SOURCE,
    SERVO_GATE,
    VALID_FLAGS,
)
from mm_drake.params import RobotParams
from mm_drake.params.base import validate
from mm_drake.params.safety import SafetyParams

__all__ = ["MODE_NAMES", "REASON_NAMES", "SafetyMonitor"]


class SafetyMonitor(LeafSystem):
    """Every ``period`` (the force group's, at offset 0: no simulator instant of its own) one
    tick of ``safety_law.safety_update``: the mode (run 0, hold 1, retreat 2, stop 3) and the
    reason code with the channel it concerns, from

    * the flags of the position/velocity unit (macro channel invalid -> hold; micro channel
      invalid -> stop) and of the gauges (a channel the normal force needs -> retreat, another
      -> its axis degraded, the task runs);
    * the measured force |f| = |(f_x, f_y, f_z)| of the valid channels [N]: above
      min(force_limit, force_ratio |F_des|) -> retreat, with the micro's safe torque at the
      next D/A write; below contact_lost_fraction |F_des| for contact_lost_time after the
      contact was made, while the plan asks for at least |F_des| / 2 -> retreat;
    * the micro's command and motion: the momentum residual of each arm
      (``safety_law.momentum_observer``, r = K_o^2 / (s + K_o)^2 d from the encoders'
      positions, with d the torque the command, the flex bearings, gravity, the base's motion
      and J^T F_tip do not explain); an arm whose |r| stays above
      stuck_torque [N*m] for stuck_time while the other arms' stay below half of it (its D/A
      stuck or its amplifier dead) -> stop.

    Any mode but stop returns to run once every fault has been absent ``clear_time``.

    The brake command to the macro's holding brakes (``brake``, one flag per macro joint, 1 =
    brake): in hold on each joint whose encoder or velocity channel is blind (the servos hold
    the others; the blind joint's D/A keeps its last command, the brake takes what gravity
    and the contact change), in stop on all five, kept to the end; off in run and retreat,
    so a hold that clears releases the brakes while the servos hold again.

    The gate, written at every tick as settings for the commands until the next (state output
    ports; ``safety_law.gate_settings``) and applied by the receivers of the commands, the D/A
    and the joint servos (``safety_law.apply_gate``: per element the setting's value where it
    is closed, else the command, so a run that never leaves run sends the D/A exactly what it
    would without the monitor):
      micro_gate: closed with 0 in stop, with the safe torque K_F theta - J^T M_T R^T g while
        the force is above its limit, else open;
      macro_gate: in hold and stop, closed on a channel whose encoder or velocity went invalid
        (its servo is blind) with the last macro_tau input of run or retreat, else open;
      servo_gate: in hold and stop closed with the last q_d input of run or retreat and
        q_d' = 0 (the servos hold the macro where it was), else open.
    The commands reach the monitor's inputs from the wires that bring them to their receivers:
    what it watches is what they get.

    Input ports: encoder_valid, velocity_valid (8 each, VALID_FLAGS); force_reading (10,
    FORCE_READING); micro_sensors (6, MICRO_SENSORS); f_desired (3, the plan's force, N);
    position_group (34, POSITION_GROUP: M, J and the static torque); macro_state (24,
    MACRO_STATE, the macro state estimate: R_WM and the base's motion); x_i (3, the force
    group's tip estimate in M, m); micro_tau (3, the force group's command, N*m); macro_tau
    (5, the joint servos' command, N*m); joint_target (10, JOINT_TARGET, the macro IK's
    target).
    Output ports: mode, reason, source (1 each, state: the mode and reason codes of
    ``safety_law`` and the channel, -1 for none); brake (5, state, BRAKE_COMMAND); micro_gate
    (6, MICRO_GATE), macro_gate (10, MACRO_GATE), servo_gate (20, SERVO_GATE), state: the gate.
    """

    def __init__(
        self,
        params: SafetyParams | None = None,
        *,
        period: float,
        desired_force: float,
        model: MicroDynamics | None = None,
    ) -> None:
        """Args:
          params: thresholds and recovery (default SafetyParams()).
          period: the monitor's period, s (the force group's, ``impedance.force_period``).
          desired_force: |F_des|, the task's nominal force, N (0: no force task; the
            relative force limit and the contact-lost check are then off).
          model: the controller's model of the micro (the momentum observer's static and
            base-motion torques and the flex bearings' damping D_F; default the default
            robot's, ``MicroDynamics.from_params(RobotParams())``).

        Raises:
          ValueError: naming the field for a bad parameter.
        """
        super().__init__()
        # The kernels this system calls at every tick, bound to their compiled code.
        bind(self, "_gate_settings", gate_settings)
        self._params = copy.deepcopy(params if params is not None else SafetyParams())
        validate(self._params, prefix="safety.")
        if not (math.isfinite(period) and period > 0.0):
            raise ValueError(f"period = {period!r}: must be a finite number > 0 s")
        if not (math.isfinite(desired_force) and desired_force >= 0.0):
            raise ValueError(f"desired_force = {desired_force!r}: must be a finite number >= 0 N")
        p = self._params
        needed = np.zeros(3)
        needed[p.needed_gauge_channels] = 1.0
        if model is None:
            model = MicroDynamics.from_params(RobotParams())
        if not isinstance(model, MicroDynamics):
            raise TypeError(f"model = {model!r}: must be a MicroDynamics")
        relative = p.force_ratio * desired_force if desired_force > 0.0 else np.inf
        self.config = SAFETY_CONFIG.pack(
            period=period,
            force_limit=p.force_limit,
            force_relative=relative,
            force_nominal=desired_force,
            clear_time=p.clear_time,
            contact_lost_fraction=p.contact_lost_fraction,
            contact_lost_time=p.contact_lost_time,
            needed=needed,
            stuck_torque=p.stuck_torque,
            stuck_time=p.stuck_time,
            observer_gain=p.observer_gain,
            model=model.vector,
        )
        self.config.flags.writeable = False
        self.period = period

        self._encoder_valid = self.DeclareVectorInputPort("encoder_valid", VALID_FLAGS.size)
        self._velocity_valid = self.DeclareVectorInputPort("velocity_valid", VALID_FLAGS.size)
        self._force_reading = self.DeclareVectorInputPort("force_reading", FORCE_READING.size)
        self._micro_sensors = self.DeclareVectorInputPort("micro_sensors", MICRO_SENSORS.size)
        self._f_desired = self.DeclareVectorInputPort("f_desired", 3)
        self._position_group = self.DeclareVectorInputPort("position_group", POSITION_GROUP.size)
        self._macro_state = self.DeclareVectorInputPort("macro_state", MACRO_STATE.size)
        self._x_i = self.DeclareVectorInputPort("x_i", MICRO_OFFSET.size)
        self._micro_tau = self.DeclareVectorInputPort("micro_tau", MICRO_TORQUE.size)
        self._macro_tau = self.DeclareVectorInputPort("macro_tau", MACRO_TORQUE.size)
        self._joint_target = self.DeclareVectorInputPort("joint_target", JOINT_TARGET.size)

        memory = SAFETY_MEMORY.pack(source=-1.0)
        self._memory = self.DeclareDiscreteState(BasicVector(memory))
        self._mode = self.DeclareDiscreteState(1)
        self._reason = self.DeclareDiscreteState(1)
        self._source = self.DeclareDiscreteState(BasicVector([-1.0]))
        self.DeclareStateOutputPort("mode", self._mode)
        self.DeclareStateOutputPort("reason", self._reason)
        self.DeclareStateOutputPort("source", self._source)
        self._brake = self.DeclareDiscreteState(BRAKE_COMMAND.size)
        self.DeclareStateOutputPort("brake", self._brake)
        gates = tuple(
            self.DeclareDiscreteState(layout.size)
            for layout in (MICRO_GATE, MACRO_GATE, SERVO_GATE)
        )
        for name, group in zip(("micro_gate", "macro_gate", "servo_gate"), gates, strict=True):
            self.DeclareStateOutputPort(name, group)
        self._micro_gate, self._macro_gate, self._servo_gate = (int(group) for group in gates)
        indices = (self._memory, self._mode, self._reason, self._source, self._brake)
        (
            self._memory_index,
            self._mode_index,
            self._reason_index,
            self._source_index,
            self._brake_index,
        ) = (int(index) for index in indices)
        self._brake_rows = SAFETY_MEMORY.slice("brake")
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)

    @classmethod
    def from_scenario(cls, scenario, model: MicroDynamics | None = None) -> SafetyMonitor:
        """The monitor of a scenario: ``scenario.safety`` at ``impedance.force_period``, with
        |F_des| = |(F_d, edge force)| of its task (0 for a task without contact force) and the
        controller's ``model`` of the micro (default ``scenario.robot``'s)."""
        task = scenario.task
        force = 0.0
        if task.kind in ("approach_slide_leave", "polish", "deburr"):
            edge = task.edge_force_N if task.kind == "deburr" else 0.0
            force = math.hypot(task.desired_force_N, edge)
        return cls(
            scenario.safety,
            period=scenario.impedance.force_period,
            desired_force=force,
            model=model if model is not None else MicroDynamics.from_params(scenario.robot),
        )

    @property
    def params(self) -> SafetyParams:
        """The parameters the monitor was built with."""
        return self._params

    @property
    def memory_state_index(self):
        """Index of the discrete state group holding SAFETY_MEMORY."""
        return self._memory

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        memory = discrete_state.get_mutable_value(self._memory_index)
        safety_update(
            self.config,
            self._encoder_valid.Eval(context),
            self._velocity_valid.Eval(context),
            self._force_reading.Eval(context),
            self._micro_sensors.Eval(context),
            self._f_desired.Eval(context),
            self._position_group.Eval(context),
            self._macro_state.Eval(context),
            self._x_i.Eval(context),
            self._micro_tau.Eval(context),
            self._macro_tau.Eval(context),
            self._joint_target.Eval(context),
            memory,
        )
        discrete_state.get_mutable_value(self._mode_index)[0] = memory[SAFETY_MEMORY_MODE]
        discrete_state.get_mutable_value(self._reason_index)[0] = memory[SAFETY_MEMORY_REASON]
        discrete_state.get_mutable_value(self._source_index)[0] = memory[SAFETY_MEMORY_SOURCE]
        discrete_state.get_mutable_value(self._brake_index)[:] = memory[self._brake_rows]
        self._gate_settings(
            memory,
            discrete_state.get_mutable_value(self._micro_gate),
            discrete_state.get_mutable_value(self._macro_gate),
            discrete_state.get_mutable_value(self._servo_gate),
        )
