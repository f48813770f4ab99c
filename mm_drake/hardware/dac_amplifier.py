"""D/A outputs and servo amplifiers of the A-to-D D-to-A unit (paper §2.0)."""

from __future__ import annotations

import copy
from collections.abc import Sequence

import numpy as np
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from mm_drake.jit import kernel
from mm_drake.layouts import (
    DAC_CONSTANTS,
    DAC_CONSTANTS_CODE_MAX,
    DAC_CONSTANTS_CODE_MIN,
    DAC_CONSTANTS_LSB,
    DAC_FLAGS,
    DAC_FLAGS_SATURATED,
    DAC_FLAGS_VALID,
)
from mm_drake.params.base import validate
from mm_drake.params.hardware import DAC_CHANNELS, DacParams, dac_gear_ratios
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
) -> None:
    """``dac_write`` with the ``constants`` (DAC_CONSTANTS) and the ``flags`` (DAC_FLAGS) each
    in one array, in place; then the amplifiers: a channel whose amplifier is ``off`` (1.0)
    applies tau = 0 whatever the D/A outputs, and its flags are the D/A's (nothing flags it)."""
    n = command.shape[0]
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

    Input port:  tau_command (9) joint-side torque command, N*m.
    Output ports (from discrete state, no direct feedthrough):
      tau (9) N*m (a state output port);  valid (9) 1 if tau follows the command;
      saturated (9) 1 at a rail (slices of the flags).
    Discrete state groups: tau (9), flags (``mm_drake.layouts.DAC_FLAGS``: valid, saturated);
    initially zero torque, valid. One write is one call of the kernel ``dac_update``.
    """

    def __init__(
        self, params: DacParams | None = None, gear_ratio: Sequence[float] | None = None
    ) -> None:
        """Args:
        params: DAC and amplifier parameters (default ``DacParams()``).
        gear_ratio: per channel (9); default ``MacroParams().gear_ratio`` then 1, 1, 1, 1.
        """
        super().__init__()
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
        self._constants = DAC_CONSTANTS.pack(
            lsb=self.lsb, code_min=self.code_min, code_max=self.code_max
        )
        self._tau = self.DeclareDiscreteState(DAC_CHANNELS)
        self._flags = self.DeclareDiscreteState(DAC_FLAGS.pack(valid=np.ones(DAC_CHANNELS)))
        self.DeclareStateOutputPort("tau", self._tau)
        for name in ("valid", "saturated"):
            self.DeclareVectorOutputPort(
                name,
                DAC_CHANNELS,
                self._flag(DAC_FLAGS.slice(name)),
                prerequisites_of_calc={self.discrete_state_ticket(self._flags)},
            )
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)

    def torque_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """(lowest, highest) joint-side torque each channel can output, N*m."""
        return self.lsb * self.code_min, self.lsb * self.code_max

    def _flag(self, rows: slice):
        def calc(context: Context, output: BasicVector) -> None:
            output.SetFromVector(context.get_discrete_state(self._flags).value()[rows])

        return calc

    def _update(self, context: Context, state: DiscreteValues) -> None:
        if self._faults:
            t = context.get_time()
            self._stuck.fill(0.0)
            for fault in self._faults:
                if fault.start <= t < fault.end:
                    self._stuck[fault.channel] = 1.0
        if self._amplifier_off:
            t = context.get_time()
            self._off.fill(0.0)
            for fault in self._amplifier_off:
                if fault.start <= t < fault.end:
                    self._off[fault.channel] = 1.0
        dac_update(
            self._tau_command.Eval(context),
            self._stuck,
            self._off,
            self._constants,
            state.get_mutable_value(self._tau),
            state.get_mutable_value(self._flags),
        )
