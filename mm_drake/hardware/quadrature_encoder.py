"""Quadrature encoders of the position, velocity and digital I/O unit (paper §2.0)."""

from __future__ import annotations

import copy
from collections.abc import Sequence

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from mm_drake.jit import kernel
from mm_drake.layouts import (
    ENCODER_INTERNAL,
    ENCODER_INTERNAL_ERROR,
    ENCODER_INTERNAL_ERROR_COUNTS,
    ENCODER_INTERNAL_OFFSET,
    ENCODER_INTERNAL_SEEN_PREV,
    ENCODER_INTERNAL_THETA_PREV,
)
from mm_drake.params.base import validate
from mm_drake.params.hardware import (
    ENCODER_CHANNELS,
    EncoderParams,
    counts_per_radian,
    encoder_gear_ratios,
)
from mm_drake.params.robot import MacroParams


@kernel
def count_of_angle(theta: float, kappa: float) -> float:
    """Absolute 4x-decoded count of joint angle ``theta`` (rad) at ``kappa`` counts/rad.

    c = floor(kappa theta + 1/2): the count edges lie half a count either side of each
    multiple of 1/kappa, so the angle read back, c / kappa, is within half a count of theta.
    """
    return np.floor(kappa * theta + 0.5)


@kernel
def wrap_register(counts: float, half: float) -> float:
    """The two's-complement register of 2 ``half`` = 2^bits values holding ``counts``: a value
    in [-half, half), wrapping modulo 2 half."""
    return (counts + half) % (2.0 * half) - half


@kernel
def register_angle(counts: np.ndarray, kappa: np.ndarray, valid: np.ndarray, angle: np.ndarray):
    """What the controller reads: angle = register / kappa [rad] for the valid channels; the
    others keep their last value in ``angle``."""
    for i in range(counts.shape[0]):
        if valid[i] > 0.5:
            angle[i] = counts[i] / kappa[i]


@kernel
def encoder_update(
    theta: np.ndarray,
    dropped: np.ndarray,
    glitch_counts: np.ndarray,
    kappa: np.ndarray,
    index_angle: np.ndarray,
    half: float,
    first: bool,
    counts: np.ndarray,
    theta_measured: np.ndarray,
    homed: np.ndarray,
    valid: np.ndarray,
    internal: np.ndarray,
) -> None:
    """One sample of the encoder channels, in place (see ``QuadratureEncoder``).

    Inputs per channel: ``theta`` [rad], ``dropped`` 1.0 when the signal is lost now,
    ``glitch_counts`` spurious counts since the last sample [count]. ``first`` marks the
    initial sample (``homed`` then holds ``already_homed``). Updates the registers ``counts``,
    ``theta_measured``, ``homed``, ``valid`` and ``internal`` (ENCODER_INTERNAL).
    """
    n = theta.shape[0]
    for i in range(n):
        now_theta = theta[i]
        seen = np.isfinite(now_theta) and dropped[i] < 0.5
        sample = now_theta if seen else 0.0
        now = count_of_angle(sample, kappa[i])
        offset = internal[ENCODER_INTERNAL_OFFSET + i]
        error_counts = internal[ENCODER_INTERNAL_ERROR_COUNTS + i]
        theta_prev = internal[ENCODER_INTERNAL_THETA_PREV + i]
        is_homed = homed[i] > 0.5
        if first:
            offset = 0.0 if is_homed else now
            error_counts = 0.0
            error = not seen
            theta_prev = now_theta if seen else np.nan
        else:
            prev_seen = internal[ENCODER_INTERNAL_SEEN_PREV + i] > 0.5
            error = internal[ENCODER_INTERNAL_ERROR + i] > 0.5
            known = np.isfinite(theta_prev)
            previous = theta_prev if known else 0.0
            if seen and not prev_seen and known:
                # Signal back after a dropout or a non-finite reading: the counts missed
                # meanwhile never reached the register (it resumes from its frozen value) and
                # are unknown to the controller, hence the latched error.
                error_counts += now - count_of_angle(previous, kappa[i])
            if seen and not known and not is_homed:
                offset = now
            error_counts -= glitch_counts[i]
            error = error or not seen or glitch_counts[i] != 0.0
            if (
                seen
                and prev_seen
                and known
                and ((sample < index_angle[i]) != (previous < index_angle[i]))
            ):
                is_homed = True
                offset = 0.0
                error_counts = 0.0
                error = False
            if seen:
                theta_prev = now_theta
        if seen:
            counts[i] = wrap_register(now - offset - error_counts, half)
        homed[i] = 1.0 if is_homed else 0.0
        valid[i] = 1.0 if is_homed and not error and seen else 0.0
        internal[ENCODER_INTERNAL_OFFSET + i] = offset
        internal[ENCODER_INTERNAL_ERROR_COUNTS + i] = error_counts
        internal[ENCODER_INTERNAL_THETA_PREV + i] = theta_prev
        internal[ENCODER_INTERNAL_SEEN_PREV + i] = 1.0 if seen else 0.0
        internal[ENCODER_INTERNAL_ERROR + i] = 1.0 if error else 0.0
    register_angle(counts, kappa, valid, theta_measured)


def encoder_faults(
    params: EncoderParams, t: float, period: float, dropped: np.ndarray, glitch_counts: np.ndarray
) -> None:
    """The injected faults of ``params`` at a sample at ``t`` as data, written into ``dropped``
    (1.0 for a channel whose signal is lost at t) and ``glitch_counts`` (the glitch counts that
    fall in (t - period, t])."""
    dropped.fill(0.0)
    glitch_counts.fill(0.0)
    for dropout in params.dropouts:
        if dropout.start <= t < dropout.end:
            dropped[dropout.channel] = 1.0
    for glitch in params.glitches:
        if t - period < glitch.time <= t:
            glitch_counts[glitch.channel] += glitch.counts


def checked_gear_ratio(gear_ratio: Sequence[float] | None, prefix: str) -> np.ndarray:
    """The motor-to-joint ratio per encoder channel (default: ``MacroParams().gear_ratio``
    then 1 for the micro arms).

    Raises:
      ValueError: unless there are ENCODER_CHANNELS finite values > 0 (naming the field).
    """
    if gear_ratio is None:
        gear_ratio = encoder_gear_ratios(MacroParams().gear_ratio)
    ratio = np.asarray(gear_ratio, dtype=float)
    if ratio.shape != (ENCODER_CHANNELS,) or not np.all(np.isfinite(ratio) & (ratio > 0)):
        raise ValueError(
            f"{prefix}gear_ratio = {list(ratio)}: expected {ENCODER_CHANNELS} values in (0, inf)"
        )
    return ratio


class EncoderChannels:
    """The encoder law's constants and fault inputs for the N channels, shared by the systems
    that sample encoders (``QuadratureEncoder``, ``PositionVelocityUnit``); it holds no state
    (the registers live in the caller's Context)."""

    def __init__(self, params: EncoderParams | None, gear_ratio: Sequence[float] | None) -> None:
        self.params = copy.deepcopy(params if params is not None else EncoderParams())
        validate(self.params, prefix="encoder.")
        ratio = checked_gear_ratio(gear_ratio, "encoder.")
        self.kappa = np.asarray(counts_per_radian(self.params, list(ratio)))
        self.bits = self.params.position_bits
        self.period = self.params.sample_period
        self.index_angle = np.asarray(self.params.index_angle, dtype=float)
        self._half = 2.0 ** (self.bits - 1)
        self.faulty = bool(self.params.glitches or self.params.dropouts)
        # Fault inputs of the kernel (rewritten before every use).
        self.dropped = np.zeros(ENCODER_CHANNELS)
        self.glitch_counts = np.zeros(ENCODER_CHANNELS)

    def sample(
        self,
        t: float,
        theta: np.ndarray,
        first: bool,
        counts: np.ndarray,
        theta_measured: np.ndarray,
        homed: np.ndarray,
        valid: np.ndarray,
        internal: np.ndarray,
    ) -> None:
        """``encoder_update`` at t on the state views given (written in place)."""
        if self.faulty:
            encoder_faults(self.params, t, self.period, self.dropped, self.glitch_counts)
        if first:
            homed.fill(1.0 if self.params.already_homed else 0.0)
        encoder_update(
            theta,
            self.dropped,
            self.glitch_counts,
            self.kappa,
            self.index_angle,
            self._half,
            first,
            counts,
            theta_measured,
            homed,
            valid,
            internal,
        )


class QuadratureEncoder(LeafSystem):
    """N quadrature encoder channels with 4x decoding, a wrapping position register, index
    homing and fault injection (dropouts, count glitches).

    Per channel, with kappa = line_count * decoding * gear_ratio / (2 pi) counts per joint
    radian (macro encoders sit on the motor, before the gear train) and the absolute count
    a(theta) = floor(kappa theta + 1/2):

      register = wrap_b(a(theta) - offset - e),  b = position_bits (two's complement),
      theta_measured = register / kappa  while valid (else the last valid value is held),

    where ``offset`` is a(theta(0)) until the channel is homed (counts relative to power-on)
    and 0 after (absolute); homing happens when theta passes ``index_angle`` between two
    samples, or at start when ``already_homed``. ``e`` collects counts lost to dropouts and
    added by glitches; either latches ``valid = 0`` until the next index passage re-homes the
    channel. A non-finite theta counts as a dropout of that sample (never a number).

    Sampling: at t_k = k T, an instant of the plant's steps when T is a multiple of the step h;
    a discrete update there sees the plant's post-step state, that of t_k + h, and the
    controllers read the result at t_k + h (updates at one instant see each other's previous
    values): the reading is the angle at the instant it is read.

    Limits: the index is detected from consecutive samples, so an index passed and re-crossed
    within one sample period is missed. With the default parameters the 24-bit register wraps
    at +/-8.4 macro joint revolutions or 33 micro arm revolutions, beyond every joint limit, so
    theta_measured needs no unwrapping.

    The law is the kernel ``encoder_update`` (faults enter it as data, so a faulty and a
    fault-free sample run the same code).

    Input port:  theta (N) true joint angle, rad.
    Output ports (sampled every sample_period from discrete state, no direct feedthrough):
      counts (N) register value, count;  theta_measured (N) rad;
      homed (N) 1 once homed;  valid (N) 1 if theta_measured is current and trusted.
    Discrete state groups: counts, theta_measured, homed, valid (N each), and internal
    (``mm_drake.layouts.ENCODER_INTERNAL``); an initialization event reads theta(0).
    """

    def __init__(
        self,
        params: EncoderParams | None = None,
        gear_ratio: Sequence[float] | None = None,
    ) -> None:
        """Args:
        params: encoder parameters (default ``EncoderParams()``).
        gear_ratio: motor-to-joint ratio per channel (8); default: the macro's
          ``MacroParams().gear_ratio`` then 1 for the micro arms.
        """
        super().__init__()
        self._channels = EncoderChannels(params, gear_ratio)
        self._params = self._channels.params
        self.kappa = self._channels.kappa
        self.bits = self._channels.bits
        self.period = self._channels.period
        self.index_angle = self._channels.index_angle
        n = ENCODER_CHANNELS
        self._theta = self.DeclareVectorInputPort("theta", n)
        self._counts = self.DeclareDiscreteState(n)
        self._theta_measured = self.DeclareDiscreteState(n)
        self._homed = self.DeclareDiscreteState(n)
        self._valid = self.DeclareDiscreteState(n)
        self._internal = self.DeclareDiscreteState(ENCODER_INTERNAL.size)
        self.DeclareStateOutputPort("counts", self._counts)
        self.DeclareStateOutputPort("theta_measured", self._theta_measured)
        self.DeclareStateOutputPort("homed", self._homed)
        self.DeclareStateOutputPort("valid", self._valid)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)

    @property
    def params(self) -> EncoderParams:
        """A copy of the parameters in use."""
        return copy.deepcopy(self._params)

    def _sample(self, context: Context, state: DiscreteValues, first: bool) -> None:
        self._channels.sample(
            context.get_time(),
            self._theta.Eval(context),
            first,
            state.get_mutable_value(self._counts),
            state.get_mutable_value(self._theta_measured),
            state.get_mutable_value(self._homed),
            state.get_mutable_value(self._valid),
            state.get_mutable_value(self._internal),
        )

    def _initialize(self, context: Context, state: DiscreteValues) -> None:
        self._sample(context, state, first=True)

    def _update(self, context: Context, state: DiscreteValues) -> None:
        self._sample(context, state, first=False)
