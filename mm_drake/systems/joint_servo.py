"""Independent-joint position servos of the macro arm (paper §1, §3.0, Figure 9)."""

from __future__ import annotations

import copy
import math

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from mm_drake.params.base import validate
from mm_drake.params.macro_control import JointServoParams
from mm_drake.params.robot import MacroParams

NUM_JOINTS = 5


def _clip(x: float, low: float, high: float) -> float:
    """np.clip of one float between low <= high (max first, then min, by > and <)."""
    x = x if x > low else low
    return x if x < high else high


def _sign(x: float) -> float:
    """np.sign of one finite float."""
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


class JointServos(LeafSystem):
    """PID position servo per macro joint, with integral anti-windup and torque limits.

    The paper's macro servo is "a simple position controller without feedback from the micro
    robot" (§3.0); the high reduction ratios make independent joints adequate (§1).

    Gains are given motor-side: a motor torque tau_m = k_m (theta_md - theta_m) on the motor
    angle theta_m = N q is a joint torque tau = N tau_m = N^2 k_m (q_d - q), so the joint-side
    gains are K = N^2 k_m for the proportional, derivative and integral terms alike
    (N = MacroParams.gear_ratio).

    At each tick t_k (period T = JointServoParams.period), reading the inputs at t_k:
      e = q_ref - q,  e_dot = qd_d - q_dot                                     [rad, rad/s]
      q_ref = q_d + qd_d (t_k - t_d),   t_d the tick at which q_d last changed
    (the setpoints come from the macro IK at its slower rate; extrapolating them with their
    rate turns the staircase into a ramp, so the servo does not kick at every IK sample)
      u = K_p e + K_d e_dot + K_i z_k                                          [N*m]
      tau = clip(u, -tau_max, tau_max),  tau_max = MacroParams.effort_limit
      z_k+1 = clip(z_k + T e, -z_max, z_max),  z_max = integral_torque_limit / K_i,
    and, per joint, z is not integrated while u saturates in the direction of e (clamping
    anti-windup: conditional integration plus a bound on the integral torque K_i z).
    q_dot in e_dot is the velocity estimate through a first-order low-pass,
      v_k = v_k-1 + a (q_dot_k - v_k-1),  a = 1 - exp(-2 pi f_c T),  v_0 = q_dot_0,
    with f_c = ``velocity_filter_hz`` (0: no filter): at speed the velocity unit counts
    pulses per sample, 1 count / T quantisation, which K_d = N^2 k_d would turn into torque
    chatter.

    A non-finite input (any element of any port) sets fault = 1 and tau = 0 for that tick
    (the worm gears of joints 1-3 are not back-drivable, §1; the amplifiers are disabled), with
    the integral held; it never becomes a torque.

    Input ports:
      q_d (5) desired joint angles, rad;  qd_d (5) desired joint rates, rad/s;
      q (5) joint angles as measured, rad;  q_dot (5) joint rates as estimated, rad/s.
    Output ports (sampled, from discrete state, no direct feedthrough):
      tau (5) joint-side torque command for the DAC, N*m;  fault (1) 1.0 on a bad input.
    Discrete state groups (one periodic update at ``period``):
      tau (5) N*m;  integral (5) z = integral of e, rad*s;  fault (1);
      velocity (6) [v (5) rad/s, 1 once v holds a first estimate];
      setpoint (6) [q_d (5) as last received, rad; t_d, s].
    """

    def __init__(
        self, params: JointServoParams | None = None, macro: MacroParams | None = None
    ) -> None:
        super().__init__()
        self._params = copy.deepcopy(params if params is not None else JointServoParams())
        self._macro = copy.deepcopy(macro if macro is not None else MacroParams())
        validate(self._params, prefix="servo.")
        validate(self._macro, prefix="macro.")
        n2 = np.asarray(self._macro.gear_ratio) ** 2
        self.kp = n2 * np.asarray(self._params.kp_motor)
        self.kd = n2 * np.asarray(self._params.kd_motor)
        self.ki = n2 * np.asarray(self._params.ki_motor)
        self.tau_max = np.asarray(self._macro.effort_limit, dtype=float)
        limit = np.asarray(self._params.integral_torque_limit, dtype=float)
        self.z_max = np.divide(limit, self.ki, out=np.zeros(NUM_JOINTS), where=self.ki > 0.0)
        self.period = self._params.period
        self._kp, self._kd, self._ki = self.kp.tolist(), self.kd.tolist(), self.ki.tolist()
        self._tau_max, self._z_max = self.tau_max.tolist(), self.z_max.tolist()
        cutoff = self._params.velocity_filter_hz
        self.velocity_gain = 1.0 - np.exp(-2.0 * np.pi * cutoff * self.period) if cutoff else 1.0

        self._q_d = self.DeclareVectorInputPort("q_d", NUM_JOINTS)
        self._qd_d = self.DeclareVectorInputPort("qd_d", NUM_JOINTS)
        self._q = self.DeclareVectorInputPort("q", NUM_JOINTS)
        self._q_dot = self.DeclareVectorInputPort("q_dot", NUM_JOINTS)
        self._tau_state = self.DeclareDiscreteState(NUM_JOINTS)
        self._integral_state = self.DeclareDiscreteState(NUM_JOINTS)
        self._fault_state = self.DeclareDiscreteState(1)
        self._velocity_state = self.DeclareDiscreteState(NUM_JOINTS + 1)
        self._setpoint_state = self.DeclareDiscreteState(np.full(NUM_JOINTS + 1, np.nan))
        self.DeclareStateOutputPort("tau", self._tau_state)
        self.DeclareStateOutputPort("fault", self._fault_state)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)

    @property
    def tau_state_index(self):
        """Index of the discrete state group holding tau."""
        return self._tau_state

    @property
    def integral_state_index(self):
        """Index of the discrete state group holding the error integral z."""
        return self._integral_state

    @property
    def fault_state_index(self):
        """Index of the discrete state group holding the fault flag."""
        return self._fault_state

    def control_law(
        self,
        q_d: np.ndarray,
        qd_d: np.ndarray,
        q: np.ndarray,
        q_dot: np.ndarray,
        z: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, bool]:
        """One tick of the law: returns (tau, z_next, fault) for the given inputs and integral."""
        inputs = np.concatenate([q_d, qd_d, q, q_dot])
        if not np.all(np.isfinite(inputs)):
            return np.zeros(NUM_JOINTS), np.array(z, dtype=float), True
        e = np.asarray(q_d) - np.asarray(q)
        e_dot = np.asarray(qd_d) - np.asarray(q_dot)
        u = self.kp * e + self.kd * e_dot + self.ki * z
        tau = np.clip(u, -self.tau_max, self.tau_max)
        winding_up = (np.abs(u) > self.tau_max) & (np.sign(u) == np.sign(e))
        z_next = np.where(winding_up, z, z + self.period * e)
        z_next = np.clip(z_next, -self.z_max, self.z_max)
        return tau, z_next, False

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        state = context.get_discrete_state()
        memory = state.get_value(self._velocity_state).tolist()
        setpoint = state.get_value(self._setpoint_state).tolist()
        q_dot, q_d, qd_d, q = (
            port.Eval(context).tolist() for port in (self._q_dot, self._q_d, self._qd_d, self._q)
        )
        if not all(map(math.isfinite, q_dot + q_d + qd_d + q)):
            self._update_arrays(context, discrete_state)
            return
        gain, now = self.velocity_gain, context.get_time()
        if memory[-1]:
            v = [m + gain * (x - m) for m, x in zip(memory[:-1], q_dot, strict=True)]
        else:
            v = q_dot
        if q_d != setpoint[:-1]:
            setpoint = [*q_d, now]
        since = now - setpoint[-1]
        q_ref = [a + b * since for a, b in zip(q_d, qd_d, strict=True)]
        if not all(map(math.isfinite, q_ref + v)):
            self._update_arrays(context, discrete_state)
            return
        z = state.get_value(self._integral_state).tolist()
        tau, z_next = [0.0] * NUM_JOINTS, [0.0] * NUM_JOINTS
        for i in range(NUM_JOINTS):
            # control_law on floats: the same IEEE operations in the same order, np.clip's
            # and np.sign's comparisons.
            e = q_ref[i] - q[i]
            u = self._kp[i] * e + self._kd[i] * (qd_d[i] - v[i]) + self._ki[i] * z[i]
            limit = self._tau_max[i]
            tau[i] = _clip(u, -limit, limit)
            winding_up = abs(u) > limit and _sign(u) == _sign(e)
            z_i = z[i] if winding_up else z[i] + self.period * e
            z_next[i] = _clip(z_i, -self._z_max[i], self._z_max[i])
        discrete_state.set_value(self._velocity_state, [*v, 1.0])
        discrete_state.set_value(self._setpoint_state, setpoint)
        discrete_state.set_value(self._tau_state, tau)
        discrete_state.set_value(self._integral_state, z_next)
        discrete_state.get_mutable_value(self._fault_state)[0] = 0.0

    def _update_arrays(self, context: Context, discrete_state: DiscreteValues) -> None:
        """``_update`` with arrays and ``control_law``, for inputs that are not all finite
        (the fault path)."""
        z = context.get_discrete_state(self._integral_state).get_value()
        memory = context.get_discrete_state(self._velocity_state).get_value()
        q_dot = self._q_dot.Eval(context)
        if memory[-1] and np.all(np.isfinite(q_dot)):
            v = memory[:-1] + self.velocity_gain * (q_dot - memory[:-1])
        else:
            v = q_dot
        q_d, qd_d = self._q_d.Eval(context), self._qd_d.Eval(context)
        setpoint = context.get_discrete_state(self._setpoint_state).get_value()
        now = context.get_time()
        if not np.array_equal(q_d, setpoint[:-1]):
            setpoint = np.array([*q_d, now])
        q_ref = q_d + qd_d * (now - setpoint[-1])
        tau, z_next, fault = self.control_law(q_ref, qd_d, self._q.Eval(context), v, z)
        if not fault:
            velocity = discrete_state.get_mutable_value(self._velocity_state)
            velocity[:-1] = v
            velocity[-1] = 1.0
            discrete_state.set_value(self._setpoint_state, setpoint)
        discrete_state.set_value(self._tau_state, tau)
        discrete_state.set_value(self._integral_state, z_next)
        discrete_state.get_mutable_value(self._fault_state)[0] = float(fault)
