"""D/A outputs and servo amplifiers of the A-to-D D-to-A unit (paper §2.0), and the holding
brakes on the macro's motors (beyond the paper)."""

from __future__ import annotations

import copy
from collections.abc import Sequence

import numpy as np
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from mm_drake.dynamics.safety_law import apply_gate
from mm_drake.jit import bind, kernel
from mm_drake.layouts import (
    BRAKE_COMMAND,
    BRAKE_CONFIG,
    BRAKE_CONFIG_DAMPING,
    BRAKE_CONFIG_ENGAGE_TIME,
    BRAKE_CONFIG_HOLDING_TORQUE,
    BRAKE_CONFIG_PERIOD,
    BRAKE_CONFIG_RELEASE_TIME,
    BRAKE_CONFIG_STIFFNESS,
    BRAKE_STATE,
    BRAKE_STATE_ENGAGED,
    BRAKE_STATE_Q_LOCK,
    BRAKE_STATE_TIMER,
    BRAKE_STATE_TORQUE,
    DAC_CONSTANTS,
    DAC_CONSTANTS_CODE_MAX,
    DAC_CONSTANTS_CODE_MIN,
    DAC_CONSTANTS_LSB,
    DAC_FLAGS,
    DAC_FLAGS_SATURATED,
    DAC_FLAGS_VALID,
    MACRO_GATE,
    MICRO_GATE,
    SHAFT_STATE,
    SHAFT_STATE_Q,
    SHAFT_STATE_V,
)
from mm_drake.params.base import validate
from mm_drake.params.hardware import (
    DAC_CHANNELS,
    MACRO_JOINTS,
    BrakeParams,
    DacParams,
    dac_gear_ratios,
)
from mm_drake.params.robot import MacroParams


@kernel
def dac_write(
    command: np.ndarray,
    stuck: np.ndarray,
    lsb: np.ndarray,
    code_min: float,
    code_max: float,
    tau: np.ndarray,
    valid: np.ndarray,
    saturated: np.ndarray,
) -> None:
    """One write of the D/A channels, in place: per channel with ``lsb`` = g q [N*m/code],
    code = clip(floor(command / lsb + 1/2), code_min, code_max) and tau = lsb code [N*m];
    a non-finite command or a ``stuck`` channel (1.0) holds ``tau`` and clears ``valid``;
    ``saturated`` = 1.0 when the code was clipped."""
    for i in range(command.shape[0]):
        c = command[i]
        ok = np.isfinite(c) and stuck[i] < 0.5
        if ok:
            raw = np.floor(c / lsb[i] + 0.5)
            code = min(max(raw, code_min), code_max)
            tau[i] = lsb[i] * code
            saturated[i] = 1.0 if raw != code else 0.0
        else:
            saturated[i] = 0.0
        valid[i] = 1.0 if ok else 0.0


@kernel
def dac_update(
    command: np.ndarray,
    stuck: np.ndarray,
    off: np.ndarray,
    constants: np.ndarray,
    tau: np.ndarray,
    flags: np.ndarray,
    register: np.ndarray,
) -> None:
    """``dac_write`` with the ``constants`` (DAC_CONSTANTS) and the ``flags`` (DAC_FLAGS) each
    in one array, in place; then the amplifiers: a channel whose amplifier is ``off`` (1.0)
    applies tau = 0 whatever the D/A outputs, and its flags are the D/A's (nothing flags it).
    ``register`` keeps the command written [N*m] (the D/A's input latch)."""
    n = command.shape[0]
    for i in range(n):
        register[i] = command[i]
    dac_write(
        command,
        stuck,
        constants[DAC_CONSTANTS_LSB : DAC_CONSTANTS_LSB + n],
        constants[DAC_CONSTANTS_CODE_MIN],
        constants[DAC_CONSTANTS_CODE_MAX],
        tau,
        flags[DAC_FLAGS_VALID : DAC_FLAGS_VALID + n],
        flags[DAC_FLAGS_SATURATED : DAC_FLAGS_SATURATED + n],
    )
    for i in range(n):
        if off[i] > 0.5:
            tau[i] = 0.0


@kernel
def brake_update(config, command, shaft, state, tau, actuation) -> None:
    """One step of the macro's holding brakes and the torque the plant receives, in place.

    Per joint i (of the 5 in ``command``, BRAKE_COMMAND; ``shaft`` SHAFT_STATE, the true
    q [rad], q' [rad/s]; ``state`` BRAKE_STATE; ``config`` BRAKE_CONFIG):

    * the brake follows its command after a delay: the timer is the time since the command
      first differed from the engaged flag; at engage_time (command on) the brake engages
      with its anchor q_lock = q, at release_time (command off) it releases;
    * engaged, it is a spring-damper to its anchor saturated at the holding torque T:
      tau_b = -sat(k (q - q_lock) + b q', T) [N*m]; when |k (q - q_lock)| > T the disc slips
      and the anchor follows the shaft, q_lock = q - sign(q - q_lock) T / k, so a load beyond
      T turns the joint against T and a load within T leaves it at the static deflection
      q - q_lock = tau_load / k (tau_load the joint's other torque);
    * released, tau_b = 0.

    ``actuation`` (9) = ``tau`` (9, the amplifiers' joint-side torque) with tau_b added on the
    engaged macro joints (exactly ``tau`` on every other channel)."""
    h = config[BRAKE_CONFIG_PERIOD]
    for k in range(tau.shape[0]):
        actuation[k] = tau[k]
    for i in range(command.shape[0]):
        on = 1.0 if command[i] > 0.5 else 0.0
        engaged = state[BRAKE_STATE_ENGAGED + i]
        q = shaft[SHAFT_STATE_Q + i]
        if on != engaged:
            delay = (
                config[BRAKE_CONFIG_ENGAGE_TIME] if on > 0.5 else config[BRAKE_CONFIG_RELEASE_TIME]
            )
            if state[BRAKE_STATE_TIMER + i] >= delay * (1.0 - 1e-9):
                engaged = on
                state[BRAKE_STATE_ENGAGED + i] = on
                state[BRAKE_STATE_TIMER + i] = 0.0
                state[BRAKE_STATE_Q_LOCK + i] = q
            else:
                state[BRAKE_STATE_TIMER + i] += h
        else:
            state[BRAKE_STATE_TIMER + i] = 0.0
        if engaged < 0.5:
            state[BRAKE_STATE_TORQUE + i] = 0.0
            continue
        hold = config[BRAKE_CONFIG_HOLDING_TORQUE + i]
        stiffness = config[BRAKE_CONFIG_STIFFNESS + i]
        spring = stiffness * (q - state[BRAKE_STATE_Q_LOCK + i])
        if spring > hold:
            state[BRAKE_STATE_Q_LOCK + i] = q - hold / stiffness
            spring = hold
        elif spring < -hold:
            state[BRAKE_STATE_Q_LOCK + i] = q + hold / stiffness
            spring = -hold
        torque = -(spring + config[BRAKE_CONFIG_DAMPING + i] * shaft[SHAFT_STATE_V + i])
        torque = min(max(torque, -hold), hold)
        state[BRAKE_STATE_TORQUE + i] = torque
        actuation[i] = tau[i] + torque


@kernel
def dac_and_brakes_update(
    command,
    stuck,
    off,
    constants,
    tau,
    flags,
    register,
    brake_config,
    brake_command,
    shaft,
    brakes,
    actuation,
) -> None:
    """One D/A write and the holding brakes' step of the same instant, in one call (one
    dispatch from Python a write): ``dac_update`` (command, stuck, off, constants, tau,
    flags, register), then ``brake_update`` (brake_config, brake_command, shaft, brakes, the
    ``tau`` just written, actuation)."""
    dac_update(command, stuck, off, constants, tau, flags, register)
    brake_update(brake_config, brake_command, shaft, brakes, tau, actuation)


@kernel
def gate_command(command, macro_gate, micro_gate, out) -> None:
    """The command the D/A writes (9, in place into ``out``): ``command`` with the safety
    monitor's gate applied to the macro channels 0-4 (``macro_gate``, MACRO_GATE) and the micro
    channels 5-7 (``micro_gate``, MICRO_GATE) by ``safety_law.apply_gate``; the spindle
    channel passes."""
    for i in range(command.shape[0]):
        out[i] = command[i]
    apply_gate(macro_gate, command, 0, out)
    apply_gate(micro_gate, command, MACRO_JOINTS, out)


class DacAmplifier(LeafSystem):
    """Nine 12-bit D/A channels driving current amplifiers and motors, held between writes.

    Per channel, with joint-side torque per volt g = N K_a K_t (N gear ratio, K_a amplifier
    gain A/V, K_t torque constant N*m/A) and q = V_fs / 2^(b-1) volts per code:
      code = clip(floor(tau_command / (g q) + 1/2), -2^(b-1), 2^(b-1) - 1)
      tau = g q code                                     (joint-side torque, N*m)
    written every T = sample_period and held until the next write (zero-order hold). Inside
    the range |tau - tau_command| <= g q / 2 (half an LSB); outside it tau saturates at
    g q (2^(b-1) - 1) or -g q 2^(b-1), and ``saturated`` = 1.

    The plant's actuation input is joint-side torque, so the macro channels include the gear
    ratio (``MacroParams.gear_ratio``: motor torque K_t i times N); the micro arms and the
    spindle are direct drive (N = 1).

    Invalid commands: a non-finite tau_command holds the channel's last output and sets
    valid = 0; a stuck channel (``DacParams.faults``) holds its output whatever the command
    and sets valid = 0. tau is always the torque physically applied. The law is the kernel
    ``dac_write`` (a stuck channel enters it as data). An amplifier that is off
    (``DacParams.amplifier_off``) applies tau = 0 while the D/A converts as usual: valid stays
    1, so only the motion shows it.

    Input ports: tau_command (9) joint-side torque command, N*m; macro_gate (10, MACRO_GATE),
      micro_gate (6, MICRO_GATE) the safety monitor's gate on channels 0-4 and 5-7: a closed
      channel writes the gate's value instead of its command (``gate_command``; unconnected:
      no gate). The register and ``dac_write`` see the gated command.
    Output ports (from discrete state, no direct feedthrough):
      tau (9) N*m (a state output port);  valid (9) 1 if tau follows the command;
      saturated (9) 1 at a rail (slices of the flags); command_register (9) the command of
      the last write, N*m (state: the D/A's input latch, read by no controller; logged beside
      tau, so a stuck channel or a dead amplifier shows where tau leaves what a healthy
      channel makes of it, ``dac_write`` of the register).
    Discrete state groups: tau (9), flags (``mm_drake.layouts.DAC_FLAGS``: valid, saturated),
    the register (9); initially zero torque and command, valid. One write is one call of the
    kernel ``dac_update`` (``dac_and_brakes_update`` with brakes).

    With ``brakes`` (BrakeParams), the macro motors' holding brakes, which act on the shafts
    (the true joint state: they are physics, like the plant), stepped at the same write by
    the kernel ``brake_update``; the plant then reads ``actuation`` = tau plus the brake
    torque on the engaged joints (tau itself while no brake is engaged). Extra ports:
      inputs  brake (5) the brake command (BRAKE_COMMAND, 1 = brake; unconnected: released),
              shaft_state (10) the true macro q [rad], q' [rad/s] (SHAFT_STATE);
      outputs actuation (9) N*m (state), brake_state (20, BRAKE_STATE, state: engaged
              flags, timers, anchors, torques), and its slices brake_engaged (5) 1 while
              engaged and tau_brake (5) the brake torque on each macro joint, N*m.
    The brake torque enters at the next plant step: it acts on the state of one step before.
    """

    def __init__(
        self,
        params: DacParams | None = None,
        gear_ratio: Sequence[float] | None = None,
        brakes: BrakeParams | None = None,
    ) -> None:
        """Args:
        params: DAC and amplifier parameters (default ``DacParams()``).
        gear_ratio: per channel (9); default ``MacroParams().gear_ratio`` then 1, 1, 1, 1.
        brakes: the macro's holding brakes (default none: no brake ports).
        """
        super().__init__()
        # The kernels this system calls at every tick, bound to their compiled code.
        bind(self, "_dac_update", dac_update)
        bind(self, "_dac_and_brakes_update", dac_and_brakes_update)
        bind(self, "_gate_command", gate_command)
        self._params = copy.deepcopy(params if params is not None else DacParams())
        validate(self._params, prefix="dac.")
        if gear_ratio is None:
            gear_ratio = dac_gear_ratios(MacroParams().gear_ratio)
        ratio = np.asarray(gear_ratio, dtype=float)
        if ratio.shape != (DAC_CHANNELS,) or not np.all(np.isfinite(ratio) & (ratio > 0)):
            raise ValueError(
                f"dac.gear_ratio = {list(ratio)}: expected {DAC_CHANNELS} values in (0, inf)"
            )
        p = self._params
        self.period = p.sample_period
        self.code_min = -(2.0 ** (p.bits - 1))
        self.code_max = 2.0 ** (p.bits - 1) - 1.0
        self.volts_per_code = p.full_scale / 2.0 ** (p.bits - 1)
        self.torque_per_volt = ratio * np.asarray(p.amplifier_gain) * np.asarray(p.torque_constant)
        self.lsb = self.torque_per_volt * self.volts_per_code
        self._faults = p.faults
        self._amplifier_off = p.amplifier_off
        # Kernel inputs, rewritten before every use.
        self._stuck = np.zeros(DAC_CHANNELS)
        self._off = np.zeros(DAC_CHANNELS)
        self._tau_command = self.DeclareVectorInputPort("tau_command", DAC_CHANNELS)
        self._macro_gate = self.DeclareVectorInputPort("macro_gate", MACRO_GATE.size)
        self._micro_gate = self.DeclareVectorInputPort("micro_gate", MICRO_GATE.size)
        self._gated = np.zeros(DAC_CHANNELS)  # the gated command, rewritten at every write
        self._open_macro, self._open_micro = np.zeros(MACRO_GATE.size), np.zeros(MICRO_GATE.size)
        self._constants = DAC_CONSTANTS.pack(
            lsb=self.lsb, code_min=self.code_min, code_max=self.code_max
        )
        tau = self.DeclareDiscreteState(DAC_CHANNELS)
        flags = self.DeclareDiscreteState(DAC_FLAGS.pack(valid=np.ones(DAC_CHANNELS)))
        register = self.DeclareDiscreteState(DAC_CHANNELS)
        # plain ints: DiscreteValues.get_mutable_value takes them faster than the index objects
        self._tau, self._flags, self._register = int(tau), int(flags), int(register)
        self.DeclareStateOutputPort("tau", tau)
        self.DeclareStateOutputPort("command_register", register)
        for name in ("valid", "saturated"):
            self.DeclareVectorOutputPort(
                name,
                DAC_CHANNELS,
                self._flag(DAC_FLAGS.slice(name)),
                prerequisites_of_calc={self.discrete_state_ticket(flags)},
            )
        self._brakes = None
        if brakes is not None:
            self._declare_brakes(brakes)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)

    def _declare_brakes(self, brakes: BrakeParams) -> None:
        self._brakes = copy.deepcopy(brakes)
        validate(self._brakes, prefix="hardware.brakes.")
        b = self._brakes
        self.brake_config = BRAKE_CONFIG.pack(
            holding_torque=b.holding_torque,
            stiffness=b.stiffness,
            damping=b.damping,
            engage_time=b.engage_time,
            release_time=b.release_time,
            period=self.period,
        )
        self.brake_config.flags.writeable = False
        self._released = np.zeros(MACRO_JOINTS)
        self._brake_command = self.DeclareVectorInputPort("brake", BRAKE_COMMAND.size)
        self._shaft_state = self.DeclareVectorInputPort("shaft_state", SHAFT_STATE.size)
        actuation = self.DeclareDiscreteState(DAC_CHANNELS)
        brake_state = self.DeclareDiscreteState(BRAKE_STATE.size)
        self._actuation, self._brake_state = int(actuation), int(brake_state)
        self.DeclareStateOutputPort("actuation", actuation)
        self.DeclareStateOutputPort("brake_state", brake_state)
        for name, field in (("brake_engaged", "engaged"), ("tau_brake", "torque")):
            self.DeclareVectorOutputPort(
                name,
                MACRO_JOINTS,
                self._slice(self._brake_state, BRAKE_STATE.slice(field)),
                prerequisites_of_calc={self.discrete_state_ticket(brake_state)},
            )

    @property
    def brakes(self) -> BrakeParams | None:
        """The holding brakes' parameters, or None without brakes."""
        return self._brakes

    @property
    def brake_state_index(self):
        """Index of the discrete state group holding BRAKE_STATE (with brakes only)."""
        return self._brake_state

    def torque_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """(lowest, highest) joint-side torque each channel can output, N*m."""
        return self.lsb * self.code_min, self.lsb * self.code_max

    def _flag(self, rows: slice):
        return self._slice(self._flags, rows)

    @staticmethod
    def _slice(group, rows: slice):
        def calc(context: Context, output: BasicVector) -> None:
            output.SetFromVector(context.get_discrete_state(group).value()[rows])

        return calc

    @staticmethod
    def _mark_active(windows, t: float, mask: np.ndarray) -> None:
        """mask[channel] = 1.0 for each window (channel, start, end) with start <= t < end,
        0.0 elsewhere."""
        mask.fill(0.0)
        for window in windows:
            if window.start <= t < window.end:
                mask[window.channel] = 1.0

    def _command(self, context: Context) -> np.ndarray:
        """tau_command through the safety monitor's gate (an unconnected gate input is open)."""
        command = self._tau_command.Eval(context)
        macro, micro = self._macro_gate, self._micro_gate
        has_macro, has_micro = macro.HasValue(context), micro.HasValue(context)
        if not (has_macro or has_micro):
            return command
        self._gate_command(
            command,
            macro.Eval(context) if has_macro else self._open_macro,
            micro.Eval(context) if has_micro else self._open_micro,
            self._gated,
        )
        return self._gated

    def _update(self, context: Context, state: DiscreteValues) -> None:
        if self._faults:
            self._mark_active(self._faults, context.get_time(), self._stuck)
        if self._amplifier_off:
            self._mark_active(self._amplifier_off, context.get_time(), self._off)
        if self._brakes is None:
            self._dac_update(
                self._command(context),
                self._stuck,
                self._off,
                self._constants,
                state.get_mutable_value(self._tau),
                state.get_mutable_value(self._flags),
                state.get_mutable_value(self._register),
            )
            return
        command = self._brake_command
        self._dac_and_brakes_update(
            self._command(context),
            self._stuck,
            self._off,
            self._constants,
            state.get_mutable_value(self._tau),
            state.get_mutable_value(self._flags),
            state.get_mutable_value(self._register),
            self.brake_config,
            command.Eval(context) if command.HasValue(context) else self._released,
            self._shaft_state.Eval(context),
            state.get_mutable_value(self._brake_state),
            state.get_mutable_value(self._actuation),
        )
