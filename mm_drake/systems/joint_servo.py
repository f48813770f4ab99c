"""Independent-joint position servos of the macro arm (paper §1, §3.0, Figure 9)."""

from __future__ import annotations

import copy

import numpy as np
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from mm_drake.dynamics.safety_law import apply_gate
from mm_drake.jit import bind, kernel
from mm_drake.layouts import (
    JOINT_TARGET_Q_D,
    JOINT_TARGET_QD_D,
    JOINT_TARGET_SIZE,
    MACRO_SENSORS_Q,
    MACRO_SENSORS_Q_DOT,
    MACRO_SENSORS_SIZE,
    SERVO_GATE,
    SERVO_MEMORY,
    SERVO_MEMORY_INTEGRAL,
    SERVO_MEMORY_SETPOINT,
    SERVO_MEMORY_SETPOINT_TIME,
    SERVO_MEMORY_VELOCITY,
    SERVO_MEMORY_VELOCITY_READY,
)
from mm_drake.params.base import validate
from mm_drake.params.macro_control import JointServoParams
from mm_drake.params.robot import MacroParams

NUM_JOINTS = 5
SERVO_KP, SERVO_KD, SERVO_KI, SERVO_TAU_MAX, SERVO_Z_MAX = range(0, 25, NUM_JOINTS)
SERVO_PERIOD, SERVO_VELOCITY_GAIN = 25, 26
SERVO_CONSTANTS_SIZE = 27
"""Offsets in the servos' constant vector (:attr:`JointServos.constants`): kp, kd, ki,
tau_max, z_max (5 each), the period T, the velocity filter's gain a."""


@kernel
def servo_tick(joint_target, macro_sensors, now, constants, memory, tau):
    """One tick of the five PID servos (the law of :class:`JointServos`).

    Args (flat float64 arrays and floats):
      joint_target: JOINT_TARGET (q_d [rad], qd_d [rad/s]);  macro_sensors: MACRO_SENSORS
        (q [rad], q_dot [rad/s]);  now: the tick's time t_k [s];
      constants (SERVO_CONSTANTS_SIZE): the joint-side gains kp, kd, ki (5 each) [N*m/rad,
        N*m*s/rad, N*m/(rad*s)], tau_max (5) [N*m], z_max (5) the integral's bound [rad*s], the
        period T [s] and the velocity filter's gain a [-] at the SERVO_* offsets;
      memory: SERVO_MEMORY, read and updated in place;  tau (5): written [N*m].

    Returns:
      True (a fault) when an input is not finite: then tau = 0 and memory is left as it was.
    """
    for i in range(NUM_JOINTS):
        if not (
            np.isfinite(joint_target[JOINT_TARGET_Q_D + i])
            and np.isfinite(joint_target[JOINT_TARGET_QD_D + i])
            and np.isfinite(macro_sensors[MACRO_SENSORS_Q + i])
            and np.isfinite(macro_sensors[MACRO_SENSORS_Q_DOT + i])
        ):
            for j in range(NUM_JOINTS):
                tau[j] = 0.0
            return True
    period, velocity_gain = constants[SERVO_PERIOD], constants[SERVO_VELOCITY_GAIN]
    ready = memory[SERVO_MEMORY_VELOCITY_READY] != 0.0
    changed = False
    for i in range(NUM_JOINTS):
        if joint_target[JOINT_TARGET_Q_D + i] != memory[SERVO_MEMORY_SETPOINT + i]:
            changed = True
    if changed:
        for i in range(NUM_JOINTS):
            memory[SERVO_MEMORY_SETPOINT + i] = joint_target[JOINT_TARGET_Q_D + i]
        memory[SERVO_MEMORY_SETPOINT_TIME] = now
    since = now - memory[SERVO_MEMORY_SETPOINT_TIME]
    for i in range(NUM_JOINTS):
        q_dot = macro_sensors[MACRO_SENSORS_Q_DOT + i]
        if ready:
            held = memory[SERVO_MEMORY_VELOCITY + i]
            v = held + velocity_gain * (q_dot - held)
        else:
            v = q_dot
        memory[SERVO_MEMORY_VELOCITY + i] = v
        qd_d = joint_target[JOINT_TARGET_QD_D + i]
        e = joint_target[JOINT_TARGET_Q_D + i] + qd_d * since - macro_sensors[MACRO_SENSORS_Q + i]
        z = memory[SERVO_MEMORY_INTEGRAL + i]
        u = (
            constants[SERVO_KP + i] * e
            + constants[SERVO_KD + i] * (qd_d - v)
            + constants[SERVO_KI + i] * z
        )
        limit = constants[SERVO_TAU_MAX + i]
        tau[i] = -limit if u < -limit else (limit if u > limit else u)
        winding_up = abs(u) > limit and (u > 0.0) == (e > 0.0) and (u < 0.0) == (e < 0.0)
        if not winding_up:
            z = z + period * e
        bound = constants[SERVO_Z_MAX + i]
        memory[SERVO_MEMORY_INTEGRAL + i] = -bound if z < -bound else (bound if z > bound else z)
    memory[SERVO_MEMORY_VELOCITY_READY] = 1.0
    return False


class JointServos(LeafSystem):
    """PID position servo per macro joint, with integral anti-windup and torque limits.

    The paper's macro servo is "a simple position controller without feedback from the micro
    robot" (§3.0); the high reduction ratios make independent joints adequate (§1).

    Gains are given motor-side: a motor torque tau_m = k_m (theta_md - theta_m) on the motor
    angle theta_m = N q is a joint torque tau = N tau_m = N^2 k_m (q_d - q), so the joint-side
    gains are K = N^2 k_m for the proportional, derivative and integral terms alike
    (N = MacroParams.gear_ratio).

    At each tick t_k (period T = JointServoParams.period), reading the inputs at t_k
    (:func:`servo_tick`):
      e = q_ref - q,  e_dot = qd_d - v                                         [rad, rad/s]
      q_ref = q_d + qd_d (t_k - t_d),   t_d the tick at which q_d last changed
    (the setpoints come from the macro IK at its slower rate; extrapolating them with their
    rate turns the staircase into a ramp, so the servo does not kick at every IK sample)
      u = K_p e + K_d e_dot + K_i z_k                                          [N*m]
      tau = clip(u, -tau_max, tau_max),  tau_max = MacroParams.effort_limit
      z_k+1 = clip(z_k + T e, -z_max, z_max),  z_max = integral_torque_limit / K_i,
    and, per joint, z is not integrated while u saturates in the direction of e (clamping
    anti-windup: conditional integration plus a bound on the integral torque K_i z).
    v is the velocity estimate q_dot through a first-order low-pass,
      v_k = v_k-1 + a (q_dot_k - v_k-1),  a = 1 - exp(-2 pi f_c T),  v_0 = q_dot_0,
    with f_c = ``velocity_filter_hz`` (0: no filter): at speed the velocity unit counts
    pulses per sample, 1 count / T quantisation, which K_d = N^2 k_d would turn into torque
    chatter.

    A non-finite input (any element of either port) sets fault = 1 and tau = 0 for that tick
    (the amplifiers are disabled), with the memory (integral, filter, setpoint) held; it never
    becomes a torque.

    Input ports:
      joint_target (10, JOINT_TARGET): q_d rad, qd_d rad/s, from the macro IK;
      servo_gate (20, SERVO_GATE): the safety monitor's gate on the target, applied to it
        (``safety_law.apply_gate``; unconnected: no gate);
      macro_sensors (10, MACRO_SENSORS): q rad as measured, q_dot rad/s as estimated.
    Output ports (sampled, from discrete state, no direct feedthrough):
      tau (5) joint-side torque command for the DAC, N*m;  fault (1) 1.0 on a bad input.
    Discrete state groups (one periodic update at ``period``):
      tau (5) N*m;  fault (1);  memory (SERVO_MEMORY).
    """

    def __init__(
        self, params: JointServoParams | None = None, macro: MacroParams | None = None
    ) -> None:
        super().__init__()
        # The kernels this system calls at every tick, bound to their compiled code.
        bind(self, "_servo_tick", servo_tick)
        bind(self, "_apply_gate", apply_gate)
        self._params = copy.deepcopy(params if params is not None else JointServoParams())
        self._macro = copy.deepcopy(macro if macro is not None else MacroParams())
        validate(self._params, prefix="servo.")
        validate(self._macro, prefix="macro.")
        n2 = np.asarray(self._macro.gear_ratio, dtype=float) ** 2
        self.kp = n2 * np.asarray(self._params.kp_motor, dtype=float)
        self.kd = n2 * np.asarray(self._params.kd_motor, dtype=float)
        self.ki = n2 * np.asarray(self._params.ki_motor, dtype=float)
        self.tau_max = np.asarray(self._macro.effort_limit, dtype=float)
        limit = np.asarray(self._params.integral_torque_limit, dtype=float)
        self.z_max = np.divide(limit, self.ki, out=np.zeros(NUM_JOINTS), where=self.ki > 0.0)
        self.period = self._params.period
        cutoff = self._params.velocity_filter_hz
        self.velocity_gain = (
            float(1.0 - np.exp(-2.0 * np.pi * cutoff * self.period)) if cutoff else 1.0
        )
        self.constants = np.concatenate(
            [self.kp, self.kd, self.ki, self.tau_max, self.z_max, [self.period, self.velocity_gain]]
        )

        self._joint_target = self.DeclareVectorInputPort("joint_target", JOINT_TARGET_SIZE)
        self._servo_gate = self.DeclareVectorInputPort("servo_gate", SERVO_GATE.size)
        self._gated = np.zeros(JOINT_TARGET_SIZE)  # the gated target, rewritten at every tick
        self._macro_sensors = self.DeclareVectorInputPort("macro_sensors", MACRO_SENSORS_SIZE)
        tau = self.DeclareDiscreteState(NUM_JOINTS)
        fault = self.DeclareDiscreteState(1)
        memory = SERVO_MEMORY.pack(setpoint=np.full(NUM_JOINTS, np.nan), setpoint_time=np.nan)
        memory_state = self.DeclareDiscreteState(BasicVector(memory))
        self.DeclareStateOutputPort("tau", tau)
        self.DeclareStateOutputPort("fault", fault)
        # plain ints: DiscreteValues.get_mutable_value takes them faster than the index objects
        self._tau_state, self._fault_state, self._memory_state = (
            int(tau),
            int(fault),
            int(memory_state),
        )
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)

    @property
    def tau_state_index(self):
        """Index of the discrete state group holding tau."""
        return self._tau_state

    @property
    def fault_state_index(self):
        """Index of the discrete state group holding the fault flag."""
        return self._fault_state

    @property
    def memory_state_index(self):
        """Index of the discrete state group holding SERVO_MEMORY (integral, filter, setpoint)."""
        return self._memory_state

    def tick(self, joint_target, macro_sensors, now: float, memory: np.ndarray, tau: np.ndarray):
        """:func:`servo_tick` with this system's gains (memory updated, tau written in place;
        returns the fault flag)."""
        return servo_tick(joint_target, macro_sensors, now, self.constants, memory, tau)

    def _target(self, context: Context) -> np.ndarray:
        """joint_target through the safety monitor's gate (none while it is unconnected)."""
        target = self._joint_target.Eval(context)
        if not self._servo_gate.HasValue(context):
            return target
        self._apply_gate(self._servo_gate.Eval(context), target, 0, self._gated)
        return self._gated

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        fault = self._servo_tick(
            self._target(context),
            self._macro_sensors.Eval(context),
            context.get_time(),
            self.constants,
            discrete_state.get_mutable_value(self._memory_state),
            discrete_state.get_mutable_value(self._tau_state),
        )
        discrete_state.get_mutable_value(self._fault_state)[0] = 1.0 if fault else 0.0
