"""Quadrature encoders of the position, velocity and digital I/O unit (paper §2.0)."""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from mm_drake.params.base import validate
from mm_drake.params.hardware import (
    ENCODER_CHANNELS,
    EncoderParams,
    counts_per_radian,
    encoder_gear_ratios,
)
from mm_drake.params.robot import MacroParams


def count_of_angle(theta: np.ndarray, kappa: np.ndarray) -> np.ndarray:
    """Absolute 4x-decoded count of joint angle ``theta`` (rad) at ``kappa`` counts/rad.

    c = floor(kappa theta + 1/2): the count edges lie half a count either side of each
    multiple of 1/kappa, so the angle read back, c / kappa, is within half a count of theta.
    """
    return np.floor(kappa * theta + 0.5)


def wrap_register(counts: np.ndarray, bits: int) -> np.ndarray:
    """The ``bits``-wide two's-complement register holding ``counts``: values in
    [-2^(bits-1), 2^(bits-1)), wrapping modulo 2^bits."""
    half = 2.0 ** (bits - 1)
    return np.mod(counts + half, 2.0 * half) - half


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

    Limits: the index is detected from consecutive samples, so an index passed and re-crossed
    within one sample period is missed. With the default parameters the 24-bit register wraps
    at +/-8.4 macro joint revolutions or 33 micro arm revolutions, beyond every joint limit, so
    theta_measured needs no unwrapping.

    Input port:  theta (N) true joint angle, rad.
    Output ports (sampled every sample_period from discrete state, no direct feedthrough):
      counts (N) register value, count;  theta_measured (N) rad;
      homed (N) 1 once homed;  valid (N) 1 if theta_measured is current and trusted.
    Discrete state groups: counts, theta_measured, homed, valid (N each), and the internal
    group [offset, e, theta_prev, seen_prev, error] (5N); an initialization event reads theta(0).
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
        self._params = copy.deepcopy(params if params is not None else EncoderParams())
        validate(self._params, prefix="encoder.")
        if gear_ratio is None:
            gear_ratio = encoder_gear_ratios(MacroParams().gear_ratio)
        ratio = np.asarray(gear_ratio, dtype=float)
        if ratio.shape != (ENCODER_CHANNELS,) or not np.all(np.isfinite(ratio) & (ratio > 0)):
            raise ValueError(
                f"encoder.gear_ratio = {list(ratio)}: expected {ENCODER_CHANNELS} values "
                "in (0, inf)"
            )
        n = ENCODER_CHANNELS
        self.kappa = np.asarray(counts_per_radian(self._params, list(ratio)))
        self.bits = self._params.position_bits
        self.period = self._params.sample_period
        self.index_angle = np.asarray(self._params.index_angle, dtype=float)
        self._fault_free = not (self._params.glitches or self._params.dropouts)
        self._clean_flags = [1.0] * n + [0.0] * n  # [seen_prev, error]: all seen, no error
        self._kappa_floats = self.kappa.tolist()
        self._index_floats = self.index_angle.tolist()
        self._theta = self.DeclareVectorInputPort("theta", n)
        self._counts = self.DeclareDiscreteState(n)
        self._theta_measured = self.DeclareDiscreteState(n)
        self._homed = self.DeclareDiscreteState(n)
        self._valid = self.DeclareDiscreteState(n)
        self._internal = self.DeclareDiscreteState(5 * n)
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

    def _dropped(self, t: float) -> np.ndarray:
        dropped = np.zeros(ENCODER_CHANNELS, dtype=bool)
        for dropout in self._params.dropouts:
            if dropout.start <= t < dropout.end:
                dropped[dropout.channel] = True
        return dropped

    def _glitch_counts(self, t: float) -> np.ndarray:
        """Glitch counts falling in (t - period, t]."""
        counts = np.zeros(ENCODER_CHANNELS)
        for glitch in self._params.glitches:
            if t - self.period < glitch.time <= t:
                counts[glitch.channel] += glitch.counts
        return counts

    def _write(
        self,
        state: DiscreteValues,
        theta: np.ndarray,
        seen: np.ndarray,
        homed: np.ndarray,
        internal: tuple[np.ndarray, ...],
    ) -> None:
        offset, error_counts, theta_prev, error = internal
        held = state.get_vector(self._theta_measured).CopyToVector()
        counts = state.get_vector(self._counts).CopyToVector()
        absolute = count_of_angle(np.where(seen, theta, 0.0), self.kappa)
        counts = np.where(seen, wrap_register(absolute - offset - error_counts, self.bits), counts)
        valid = homed & ~error & seen
        state.get_mutable_vector(self._counts).SetFromVector(counts)
        state.get_mutable_vector(self._theta_measured).SetFromVector(
            np.where(valid, counts / self.kappa, held)
        )
        state.get_mutable_vector(self._homed).SetFromVector(homed.astype(float))
        state.get_mutable_vector(self._valid).SetFromVector(valid.astype(float))
        state.get_mutable_vector(self._internal).SetFromVector(
            np.concatenate([offset, error_counts, theta_prev, seen, error]).astype(float)
        )

    def _seen(self, context: Context) -> tuple[np.ndarray, np.ndarray]:
        theta = np.asarray(self._theta.Eval(context), dtype=float)
        if self._fault_free:
            return theta, np.isfinite(theta)
        return theta, np.isfinite(theta) & ~self._dropped(context.get_time())

    def _update_clean(self, state: DiscreteValues, theta: np.ndarray, stored: np.ndarray) -> None:
        """``_update`` when no fault is configured, every channel is seen now and was seen at
        the last sample (so theta_prev is known), and no error is latched: the same result
        with the terms that are then constant dropped (no dropout to resume from, no first
        sight, no glitch; only an index passage can change offset, error counts and homing).
        ``state`` starts as a copy of the current state, so only the entries that change are
        written, in place (``stored`` is a view of its internal group): valid equals homed
        here (no error, every channel seen). Channel by channel on Python floats: the counts
        are integers below 2^53, so a - (offset + e) is exactly a - offset - e, and Python's
        float % is numpy's np.mod."""
        n = ENCODER_CHANNELS
        half = 2.0 ** (self.bits - 1)
        offset, error_counts, prev = stored[0 : 3 * n].reshape(3, n).tolist()
        homed = state.get_mutable_value(self._homed)
        homed_now = homed.tolist()
        measured = state.get_mutable_value(self._theta_measured)
        held = measured.tolist()
        angles = theta.tolist()
        counts = [0.0] * n
        for i, (kappa, index) in enumerate(
            zip(self._kappa_floats, self._index_floats, strict=True)
        ):
            now = angles[i]
            if (now < index) != (prev[i] < index):
                offset[i] = error_counts[i] = 0.0
                homed_now[i] = 1.0
                state.get_mutable_value(self._valid)[i] = 1.0
            count = (
                float(math.floor(kappa * now + 0.5)) - (offset[i] + error_counts[i]) + half
            ) % (2.0 * half) - half
            counts[i] = count
            if homed_now[i] > 0.5:
                held[i] = count / kappa
        stored[0 : 3 * n] = offset + error_counts + angles
        homed[:] = homed_now
        measured[:] = held
        state.set_value(self._counts, counts)

    def _initialize(self, context: Context, state: DiscreteValues) -> None:
        theta, seen = self._seen(context)
        homed = np.full(ENCODER_CHANNELS, self._params.already_homed)
        absolute = count_of_angle(np.where(seen, theta, 0.0), self.kappa)
        offset = np.where(homed, 0.0, absolute)
        theta_prev = np.where(seen, theta, np.nan)
        internal = (offset, np.zeros(ENCODER_CHANNELS), theta_prev, ~seen)
        self._write(state, theta, seen, homed, internal)

    def _update(self, context: Context, state: DiscreteValues) -> None:
        n = ENCODER_CHANNELS
        stored = state.get_mutable_value(self._internal)
        if self._fault_free and stored[3 * n :].tolist() == self._clean_flags:
            theta = self._theta.Eval(context)
            if np.isfinite(theta).all():
                self._update_clean(state, theta, stored)
                return
        theta, seen = self._seen(context)
        internal = state.get_vector(self._internal).CopyToVector().reshape(5, n)
        offset, error_counts, theta_prev = internal[0], internal[1], internal[2]
        prev_seen, error = internal[3] > 0.5, internal[4] > 0.5
        homed = state.get_vector(self._homed).CopyToVector() > 0.5
        known = np.isfinite(theta_prev)
        now = count_of_angle(np.where(seen, theta, 0.0), self.kappa)
        before = count_of_angle(np.where(known, theta_prev, 0.0), self.kappa)
        # Signal back after a dropout or a non-finite reading: the counts missed meanwhile
        # never reached the register (so it resumes from its frozen value) and are unknown to
        # the controller, hence the latched error.
        resumed = seen & ~prev_seen & known
        error_counts = error_counts + np.where(resumed, now - before, 0.0)
        first_sight = seen & ~known
        offset = np.where(first_sight & ~homed, now, offset)
        glitch = self._glitch_counts(context.get_time())
        error_counts = error_counts - glitch
        error = error | ~seen | (glitch != 0.0)
        below_now = np.where(seen, theta, 0.0) < self.index_angle
        below_before = np.where(known, theta_prev, 0.0) < self.index_angle
        passed = seen & prev_seen & known & (below_now != below_before)
        homed = homed | passed
        offset = np.where(passed, 0.0, offset)
        error_counts = np.where(passed, 0.0, error_counts)
        error = error & ~passed
        theta_prev = np.where(seen, theta, theta_prev)
        self._write(state, theta, seen, homed, (offset, error_counts, theta_prev, error))
