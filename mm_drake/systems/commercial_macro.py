"""A commercial robot as the macro: its streaming position interface in place of the macro IK
and joint servos of Figure 9 (the paper's open question, §3.0: "the success of this approach is
dependant upon the ability of the commercial robot to accept and quickly respond to new
position commands")."""

from __future__ import annotations

import copy

import numpy as np
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from mm_drake.jit import kernel
from mm_drake.kinematics.macro import NUM_JOINTS, MacroKinematics
from mm_drake.layouts import (
    COMMERCIAL_CONSTANTS,
    COMMERCIAL_CONSTANTS_COMMAND_TICKS,
    COMMERCIAL_CONSTANTS_DELAY_TICKS,
    COMMERCIAL_CONSTANTS_LAG_GAIN,
    COMMERCIAL_CONSTANTS_LAG_RATE,
    COMMERCIAL_MEMORY,
    COMMERCIAL_MEMORY_JOINT_TARGET,
    COMMERCIAL_MEMORY_REFERENCE,
    COMMERCIAL_MEMORY_RING,
    COMMERCIAL_MEMORY_TARGET_TIME,
    COMMERCIAL_MEMORY_TICK,
    COMMERCIAL_RING_SLOTS,
    JOINT_TARGET,
    JOINT_TARGET_Q_D,
    JOINT_TARGET_QD_D,
    JOINT_TARGET_SIZE,
    MACRO_SENSORS_SIZE,
    MACRO_TARGET_SIZE,
    SERVO_MEMORY,
)
from mm_drake.params.base import validate
from mm_drake.params.commercial_macro import CommercialMacroParams
from mm_drake.params.macro_control import JointServoParams, MacroIkParams
from mm_drake.params.robot import MacroParams
from mm_drake.systems.joint_servo import (
    SERVO_KD,
    SERVO_KI,
    SERVO_KP,
    SERVO_PERIOD,
    SERVO_VELOCITY_GAIN,
    SERVO_Z_MAX,
    JointServos,
    servo_tick,
)
from mm_drake.systems.macro_ik import IK_WORK_SIZE, MacroInverseKinematics, closed_form_update

BASELINE_SERVO_HZ = 8.0
"""The PD bandwidth of the model's own macro servo gains (JointServoParams), Hz."""
VELOCITY_FILTER_FACTOR = 10.0
"""The stiff servo's velocity filter sits this many times above its bandwidth."""
WORK_SIZE = IK_WORK_SIZE + JOINT_TARGET_SIZE + 1
"""Scratch of one tick: the IK's, the servo's joint target (r, r'), the IK's fault flag."""


@kernel
def commercial_tick(
    interface, ik_constants, servo_constants, macro_target, o_d, macro_sensors, now, memory,
    servo_memory, work, tau,
):  # fmt: skip
    """One servo tick of :class:`CommercialMacroInterface` (its equations), at t_k = k h.

    Args (flat float64 arrays and floats): interface (COMMERCIAL_CONSTANTS); ik_constants (the
    macro IK's closed-form constants); servo_constants (the servo's, SERVO_* offsets);
    macro_target (MACRO_TARGET: x_ad m, xd_ad m/s); o_d (3); macro_sensors (MACRO_SENSORS);
    now t_k [s]; memory (COMMERCIAL_MEMORY) and servo_memory (SERVO_MEMORY), updated in place;
    work (WORK_SIZE) scratch; tau (5) written [N*m].

    Returns:
      True (a fault) when the client's IK refused the target (q_d held) or the servo saw a
      non-finite input (tau = 0).
    """
    k = int(memory[COMMERCIAL_MEMORY_TICK])
    command_ticks = int(interface[COMMERCIAL_CONSTANTS_COMMAND_TICKS])
    delay_ticks = int(interface[COMMERCIAL_CONSTANTS_DELAY_TICKS])
    target = memory[COMMERCIAL_MEMORY_JOINT_TARGET : COMMERCIAL_MEMORY_JOINT_TARGET + 10]
    servo_target = work[IK_WORK_SIZE : IK_WORK_SIZE + 10]
    ik_fault = work[IK_WORK_SIZE + 10 : IK_WORK_SIZE + 11]
    ik_fault[0] = 0.0
    slot = COMMERCIAL_MEMORY_RING + 5 * (k % COMMERCIAL_RING_SLOTS)
    if k % command_ticks == 0:
        for i in range(NUM_JOINTS):
            servo_target[i] = target[JOINT_TARGET_Q_D + i]
        closed_form_update(ik_constants, macro_target, o_d, target, work, ik_fault)
        for i in range(NUM_JOINTS):
            if target[JOINT_TARGET_Q_D + i] != servo_target[i]:
                memory[COMMERCIAL_MEMORY_TARGET_TIME] = now
        since = now - memory[COMMERCIAL_MEMORY_TARGET_TIME]
        for i in range(NUM_JOINTS):
            memory[slot + i] = target[JOINT_TARGET_Q_D + i] + target[JOINT_TARGET_QD_D + i] * since
    else:
        previous = COMMERCIAL_MEMORY_RING + 5 * ((k - 1) % COMMERCIAL_RING_SLOTS)
        for i in range(NUM_JOINTS):
            memory[slot + i] = memory[previous + i]
    arrived = COMMERCIAL_MEMORY_RING + 5 * ((k - delay_ticks) % COMMERCIAL_RING_SLOTS)
    if k < delay_ticks:
        arrived = COMMERCIAL_MEMORY_REFERENCE
    gain = interface[COMMERCIAL_CONSTANTS_LAG_GAIN]
    rate = interface[COMMERCIAL_CONSTANTS_LAG_RATE]
    for i in range(NUM_JOINTS):
        r = memory[COMMERCIAL_MEMORY_REFERENCE + i]
        c = memory[arrived + i]
        r = r + gain * (c - r)
        memory[COMMERCIAL_MEMORY_REFERENCE + i] = r
        servo_target[JOINT_TARGET_Q_D + i] = r
        servo_target[JOINT_TARGET_QD_D + i] = rate * (c - r)
    memory[COMMERCIAL_MEMORY_TICK] = k + 1.0
    servo_fault = servo_tick(servo_target, macro_sensors, now, servo_constants, servo_memory, tau)
    return servo_fault or ik_fault[0] != 0.0


class CommercialMacroInterface(LeafSystem):
    """What a commercial robot controller offers, in place of the macro IK and joint servos.

    Command: JOINT positions. Every commercial real-time interface the study spans streams
    joint positions (Franka FCI joint position, UR RTDE servoj, KUKA RSI axis corrections, ABB
    EGM joint targets), and a joint command keeps the vendor's own Cartesian interpolation and
    singularity handling (unknown and vendor-specific) out of the loop: the client (our
    controller) solves the macro IK itself. So the system has two halves.

    Client, every command period T_c = n_c h (at the servo ticks k with k mod n_c = 0): the
    macro IK of Figure 9 (its closed-form kernel, ``macro_ik.closed_form_update``) turns the
    trajectory generator's x_ad, xd_ad and the tool axis o_d into q_d, qd_d, and sends
      c_k = q_d + qd_d (t_k - t_d)                                                 [rad]
    (t_d the tick at which q_d last changed: the generator updates more slowly than a fast
    interface, and a client streams the interpolated target); between commands c is held.

    Robot, every servo period h (``servo_period``):
      latency      c~_k = c_{k - n_L},  n_L = round(L / h)                       [rad]
      position loop (first order, bandwidth f_b):
                   r_k = r_{k-1} + a (c~_k - r_{k-1}),  a = 1 - exp(-2 pi f_b h)   [rad]
                   r'_k = 2 pi f_b (c~_k - r_k)                                 [rad/s]
      stiff servo  tau = JointServos' PID law (``joint_servo.servo_tick``) on (r, r'), gains
                   K_p, K_i scaled by s^2 and K_d by s, s = servo_bandwidth_hz / 8 Hz, from
                   the model's own servo gains (8 Hz, JointServoParams), and its velocity
                   filter at 10 servo_bandwidth_hz                                  [N*m]
    The realization is physical: the model's arm (its gears, rotor inertias, friction and the
    D/A) is driven by joint torques of a high-gain servo that follows the lagged, delayed,
    sampled command, as a vendor's drives do; nothing sets the joints kinematically. The
    closed loop c -> q is the lag times the stiff servo's response (near 1 below
    servo_bandwidth_hz): tests/systems/test_commercial_macro.py measures it.

    Before the first command arrives (k < n_L) the servo holds q0. An IK refusal (unreachable
    target) holds the last q_d and sets fault = 1, as does a non-finite sensor input (tau = 0).

    Input ports:
      macro_target (6, MACRO_TARGET): x_ad m, xd_ad m/s;  o_d (3) tool axis;
      macro_sensors (10, MACRO_SENSORS): q rad, q_dot rad/s (the robot's own encoders: the
        model's position/velocity unit).
    Output ports (sampled, from discrete state): tau (5) joint torques for the macro's D/A,
      N*m;  fault (1).
    Discrete state groups (one periodic update at servo_period): tau, fault, memory
      (COMMERCIAL_MEMORY), servo memory (SERVO_MEMORY).
    """

    def __init__(
        self,
        q0: np.ndarray,
        params: CommercialMacroParams | None = None,
        kinematics: MacroKinematics | None = None,
        macro: MacroParams | None = None,
        servo: JointServoParams | None = None,
        ik: MacroIkParams | None = None,
    ) -> None:
        super().__init__()
        self.params = copy.deepcopy(params if params is not None else CommercialMacroParams())
        validate(self.params, prefix="macro_interface.")
        p = self.params
        ik_system = MacroInverseKinematics(q0, ik, kinematics)
        self.ik_constants = ik_system.constants
        base = JointServos(servo, macro)
        scale = p.servo_bandwidth_hz / BASELINE_SERVO_HZ
        constants = base.constants.copy()
        constants[SERVO_KP : SERVO_KP + NUM_JOINTS] *= scale**2
        constants[SERVO_KD : SERVO_KD + NUM_JOINTS] *= scale
        constants[SERVO_KI : SERVO_KI + NUM_JOINTS] *= scale**2
        constants[SERVO_Z_MAX : SERVO_Z_MAX + NUM_JOINTS] /= scale**2
        constants[SERVO_PERIOD] = p.servo_period
        cutoff = VELOCITY_FILTER_FACTOR * p.servo_bandwidth_hz
        constants[SERVO_VELOCITY_GAIN] = 1.0 - np.exp(-2.0 * np.pi * cutoff * p.servo_period)
        self.servo_constants = constants
        self.delay_ticks = int(round(p.latency / p.servo_period))
        if self.delay_ticks >= COMMERCIAL_RING_SLOTS:
            raise ValueError(
                f"macro_interface.latency = {p.latency} s: must be below "
                f"{COMMERCIAL_RING_SLOTS} servo periods "
                f"({COMMERCIAL_RING_SLOTS * p.servo_period} s)"
            )
        omega = 2.0 * np.pi * p.bandwidth_hz
        self.constants = COMMERCIAL_CONSTANTS.pack(
            command_ticks=round(p.command_period / p.servo_period),
            delay_ticks=self.delay_ticks,
            lag_gain=1.0 - np.exp(-omega * p.servo_period),
            lag_rate=omega,
        )
        q0 = np.asarray(q0, dtype=float)
        memory = COMMERCIAL_MEMORY.pack(
            joint_target=JOINT_TARGET.pack(q_d=q0),
            reference=q0,
            ring=np.tile(q0, COMMERCIAL_RING_SLOTS),
        )
        self._work = np.empty(WORK_SIZE)
        self._macro_target = self.DeclareVectorInputPort("macro_target", MACRO_TARGET_SIZE)
        self._o_d = self.DeclareVectorInputPort("o_d", 3)
        self._macro_sensors = self.DeclareVectorInputPort("macro_sensors", MACRO_SENSORS_SIZE)
        self._tau_state = self.DeclareDiscreteState(NUM_JOINTS)
        self._fault_state = self.DeclareDiscreteState(1)
        self._memory_state = self.DeclareDiscreteState(BasicVector(memory))
        servo_memory = SERVO_MEMORY.pack(setpoint=np.full(NUM_JOINTS, np.nan), setpoint_time=np.nan)
        self._servo_state = self.DeclareDiscreteState(BasicVector(servo_memory))
        self.DeclareStateOutputPort("tau", self._tau_state)
        self.DeclareStateOutputPort("fault", self._fault_state)
        self.DeclarePeriodicDiscreteUpdateEvent(p.servo_period, 0.0, self._update)

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        fault = commercial_tick(
            self.constants,
            self.ik_constants,
            self.servo_constants,
            self._macro_target.Eval(context),
            self._o_d.Eval(context),
            self._macro_sensors.Eval(context),
            context.get_time(),
            discrete_state.get_mutable_value(self._memory_state),
            discrete_state.get_mutable_value(self._servo_state),
            self._work,
            discrete_state.get_mutable_value(self._tau_state),
        )
        discrete_state.get_mutable_value(self._fault_state)[0] = 1.0 if fault else 0.0
