"""Dual-mode velocity measurement of the position, velocity and digital I/O unit (paper §2.0)."""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from mm_drake.hardware.quadrature_encoder import count_of_angle
from mm_drake.params.base import validate
from mm_drake.params.hardware import (
    ENCODER_CHANNELS,
    EncoderParams,
    VelocityParams,
    counts_per_radian,
    encoder_gear_ratios,
)
from mm_drake.params.robot import MacroParams

TICK_EPSILON = 1e-9  # ticks; keeps floor(t f) exact where t f is an integer up to rounding
MODE_COUNT_DIFFERENCE = 0.0
MODE_TIMER = 1.0


class VelocityEstimator(LeafSystem):
    """Joint velocity from the encoder signal, by timer at low speed and by count difference at
    high speed, chosen per read as in the paper (§2.0).

    Hardware model, per channel (kappa counts/rad as in ``QuadratureEncoder``, count edges at
    theta = (m + 1/2) / kappa): a free-running counter ticking at f = timer_clock latches, at
    each count edge, the ticks since the previous edge,
        P = floor(f t_m) - floor(f t_(m-1)),  saturated at P_max = 2^velocity_bits - 1,
    and keeps the direction of the last edge. A channel that has not counted for P_max ticks
    (or not at all yet) reads P_max: "slower than 1 count / (P_max / f)".

    Read at t_k (every T = sample_period), with n = a(theta_k) - a(theta_(k-1)):
        P >= P_max or f t_k - f t_m >= P_max:  theta_dot = 0                 (mode 1, stopped)
        P >= threshold:                         theta_dot = dir f / (kappa P)  (mode 1, timer)
        P <  threshold:                         theta_dot = n / (kappa T)      (mode 0, counts)
    The timer result averages the velocity between the last two edges, the newer of which can
    be up to P_max / f old: the latency the paper warns of at low speed. Its quantisation is
    relative, |dv| / v <= 1 / P; the count difference has absolute quantisation 1 / (kappa T).

    Edge timing: theta is sampled at the read instants only and the edge times are found by
    linear interpolation between consecutive samples, exact for motion at constant velocity
    over each sample period (and for a plant whose state is piecewise linear between those
    instants); otherwise the edge-time error is about |theta_ddot| T^2 / (8 |theta_dot|).

    Faults: the encoder's dropouts and glitches (``EncoderParams``) apply to the same signal: a
    sample without signal, a glitch, or a non-finite theta sets valid = 0 and holds the last
    theta_dot; timing restarts after it.

    Input port:  theta (N) true joint angle, rad.
    Output ports (sampled, from discrete state, no direct feedthrough):
      theta_dot (N) rad/s;  mode (N) 1 timer, 0 count difference;  valid (N) 1 if trusted.
    Discrete state groups: theta_dot, mode, valid (N each), internal (6N):
      [theta_prev, seen_prev, last_edge_tick, period P, direction, have_edge].
    """

    def __init__(
        self,
        params: VelocityParams | None = None,
        encoder: EncoderParams | None = None,
        gear_ratio: Sequence[float] | None = None,
    ) -> None:
        """Args:
        params: velocity-unit parameters (default ``VelocityParams()``).
        encoder: the encoders the unit reads (line count, decoding, faults).
        gear_ratio: motor-to-joint ratio per channel (8); default: ``MacroParams().gear_ratio``
          then 1 for the micro arms.
        """
        super().__init__()
        self._params = copy.deepcopy(params if params is not None else VelocityParams())
        self._encoder = copy.deepcopy(encoder if encoder is not None else EncoderParams())
        validate(self._params, prefix="velocity.")
        validate(self._encoder, prefix="encoder.")
        if gear_ratio is None:
            gear_ratio = encoder_gear_ratios(MacroParams().gear_ratio)
        ratio = np.asarray(gear_ratio, dtype=float)
        if ratio.shape != (ENCODER_CHANNELS,) or not np.all(np.isfinite(ratio) & (ratio > 0)):
            raise ValueError(
                f"velocity.gear_ratio = {list(ratio)}: expected {ENCODER_CHANNELS} values "
                "in (0, inf)"
            )
        n = ENCODER_CHANNELS
        self.kappa = np.asarray(counts_per_radian(self._encoder, list(ratio)))
        self.period = self._params.sample_period
        self.clock = self._params.timer_clock
        self.threshold = self._params.threshold
        self.period_max = float(2**self._params.velocity_bits - 1)
        self._fault_free = not (self._encoder.glitches or self._encoder.dropouts)
        self._all_valid = np.ones(ENCODER_CHANNELS)
        self._all_seen = [1.0] * ENCODER_CHANNELS
        self._kappa_floats = self.kappa.tolist()
        # counts / (kappa T) is counts / this, channel by channel
        self._count_scale_floats = (self.kappa * self.period).tolist()
        self._theta = self.DeclareVectorInputPort("theta", n)
        self._theta_dot = self.DeclareDiscreteState(n)
        self._mode = self.DeclareDiscreteState(n)
        self._valid = self.DeclareDiscreteState(n)
        self._internal = self.DeclareDiscreteState(6 * n)
        self.DeclareStateOutputPort("theta_dot", self._theta_dot)
        self.DeclareStateOutputPort("mode", self._mode)
        self.DeclareStateOutputPort("valid", self._valid)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)

    def slowest_speed(self) -> np.ndarray:
        """Smallest |theta_dot| the timer resolves, kappa^-1 f / P_max, rad/s per channel."""
        return self.clock / (self.kappa * self.period_max)

    def _seen(self, context: Context) -> tuple[np.ndarray, np.ndarray]:
        theta = np.asarray(self._theta.Eval(context), dtype=float)
        if self._fault_free:
            return theta, np.isfinite(theta)
        t = context.get_time()
        dropped = np.zeros(ENCODER_CHANNELS, dtype=bool)
        for dropout in self._encoder.dropouts:
            if dropout.start <= t < dropout.end:
                dropped[dropout.channel] = True
        return theta, np.isfinite(theta) & ~dropped

    def _glitched(self, t: float) -> np.ndarray:
        """Channels with a glitch in (t - period, t]."""
        glitch = np.zeros(ENCODER_CHANNELS, dtype=bool)
        for g in self._encoder.glitches:
            if t - self.period < g.time <= t:
                glitch[g.channel] = True
        return glitch

    def _ticks(self, t: np.ndarray | float) -> np.ndarray:
        return np.floor(np.asarray(t) * self.clock + TICK_EPSILON)

    def _initialize(self, context: Context, state: DiscreteValues) -> None:
        theta, seen = self._seen(context)
        n = ENCODER_CHANNELS
        zeros = np.zeros(n)
        state.get_mutable_vector(self._theta_dot).SetFromVector(zeros)
        state.get_mutable_vector(self._mode).SetFromVector(np.full(n, MODE_TIMER))
        state.get_mutable_vector(self._valid).SetFromVector(seen.astype(float))
        internal = [np.where(seen, theta, 0.0), seen, zeros, np.full(n, self.period_max)]
        state.get_mutable_vector(self._internal).SetFromVector(
            np.concatenate(internal + [zeros, zeros]).astype(float)
        )

    def _update_clean(
        self, t: float, state: DiscreteValues, theta: np.ndarray, internal: np.ndarray
    ) -> None:
        """``_update`` when no fault is configured and every channel is seen now and was at
        the last read (every channel usable): the same operations without the selections by
        ``ok`` (all true), channel by channel on Python floats (the same IEEE operations in
        the same order as the array form, cheaper for 8 channels), the edge timing only for
        the channels that moved, and the results written in place into ``state`` (a copy of
        the current state; ``internal`` is a view of its internal group, rows as in the class
        docstring)."""
        clock, period_max, threshold, sample = (
            self.clock,
            self.period_max,
            self.threshold,
            self.period,
        )
        prev = internal[0].tolist()
        last_tick, period, direction, have_edge = internal[2:6].tolist()
        now_tick = float(math.floor(t * clock + TICK_EPSILON))
        estimate, mode = [0.0] * ENCODER_CHANNELS, [0.0] * ENCODER_CHANNELS
        for i, (kappa, scale, now, before) in enumerate(
            zip(self._kappa_floats, self._count_scale_floats, theta.tolist(), prev, strict=True)
        ):
            count_now = float(math.floor(kappa * now + 0.5))
            counts = count_now - float(math.floor(kappa * before + 0.5))
            if counts != 0.0:
                sign = 1.0 if counts > 0.0 else -1.0
                step = now - before
                edge_last = (count_now - 0.5 * sign) / kappa
                edge_second = edge_last - sign / kappa
                tick_last = float(
                    math.floor(
                        (t - sample * (1.0 - (edge_last - before) / step)) * clock + TICK_EPSILON
                    )
                )
                if abs(counts) >= 2.0:
                    tick_second = float(
                        math.floor(
                            (t - sample * (1.0 - (edge_second - before) / step)) * clock
                            + TICK_EPSILON
                        )
                    )
                    latched = tick_last - tick_second
                elif have_edge[i] > 0.5:
                    latched = tick_last - last_tick[i]
                else:
                    latched = period_max
                period[i] = min(latched, period_max)
                last_tick[i], direction[i], have_edge[i] = tick_last, sign, 1.0
            stopped = (
                period[i] >= period_max
                or have_edge[i] < 0.5
                or now_tick - last_tick[i] >= period_max
            )
            if stopped or period[i] >= threshold:
                mode[i] = MODE_TIMER
                if not stopped:
                    estimate[i] = direction[i] * clock / (kappa * max(period[i], 1.0))
            else:
                mode[i] = MODE_COUNT_DIFFERENCE
                estimate[i] = counts / scale
        internal[2:6] = (last_tick, period, direction, have_edge)
        internal[0] = theta
        state.set_value(self._theta_dot, estimate)
        state.set_value(self._mode, mode)
        state.set_value(self._valid, self._all_valid)

    def _update(self, context: Context, state: DiscreteValues) -> None:
        n_ch = ENCODER_CHANNELS
        t = context.get_time()
        stored = state.get_mutable_value(self._internal)
        if self._fault_free and stored[n_ch : 2 * n_ch].tolist() == self._all_seen:
            theta = self._theta.Eval(context)
            if np.isfinite(theta).all():
                self._update_clean(t, state, theta, stored.reshape(6, n_ch))
                return
        theta, seen = self._seen(context)
        internal = state.get_vector(self._internal).CopyToVector().reshape(6, n_ch)
        theta_prev, prev_seen, last_tick, period, direction, have_edge = internal
        prev_seen, have_edge = prev_seen > 0.5, have_edge > 0.5
        ok = seen & prev_seen
        if not self._fault_free:
            ok = ok & ~self._glitched(t)
        # Every channel usable (the usual case): the np.where(ok, ...) selections below are
        # the identity and are skipped.
        all_ok = bool(ok.all())
        now = theta if all_ok else np.where(ok, theta, 0.0)
        before = theta_prev if all_ok else np.where(ok, theta_prev, 0.0)
        count_now = count_of_angle(now, self.kappa)
        counts = count_now - count_of_angle(before, self.kappa)
        moved = counts != 0.0
        sign = np.sign(counts)
        step = np.where(moved, now - before, 1.0)
        edge_last = (count_now - 0.5 * sign) / self.kappa
        tick_last = self._ticks(t - self.period * (1.0 - (edge_last - before) / step))
        edge_second = edge_last - sign / self.kappa
        tick_second = self._ticks(t - self.period * (1.0 - (edge_second - before) / step))
        latched = np.where(
            np.abs(counts) >= 2.0,
            tick_last - tick_second,
            np.where(have_edge, tick_last - last_tick, self.period_max),
        )
        period = np.where(moved, np.minimum(latched, self.period_max), period)
        last_tick = np.where(moved, tick_last, last_tick)
        direction = np.where(moved, sign, direction)
        have_edge = have_edge | moved
        if not all_ok:
            # Lost signal or a glitch: the edge timing is no longer known; start again.
            period = np.where(ok, period, self.period_max)
            have_edge = have_edge & ok

        elapsed = self._ticks(t) - last_tick
        stopped = (period >= self.period_max) | ~have_edge | (elapsed >= self.period_max)
        slow = stopped | (period >= self.threshold)
        timer = np.where(
            stopped, 0.0, direction * self.clock / (self.kappa * np.maximum(period, 1.0))
        )
        estimate = np.where(slow, timer, counts / (self.kappa * self.period))
        mode = np.where(slow, MODE_TIMER, MODE_COUNT_DIFFERENCE)
        if not all_ok:
            estimate = np.where(ok, estimate, state.get_vector(self._theta_dot).CopyToVector())
            mode = np.where(ok, mode, state.get_vector(self._mode).CopyToVector())
        state.get_mutable_vector(self._theta_dot).SetFromVector(estimate)
        state.get_mutable_vector(self._mode).SetFromVector(mode)
        state.get_mutable_vector(self._valid).SetFromVector(ok.astype(float))
        theta_prev = theta if seen.all() else np.where(seen, theta, theta_prev)
        state.get_mutable_vector(self._internal).SetFromVector(
            np.concatenate([theta_prev, seen, last_tick, period, direction, have_edge]).astype(
                float
            )
        )
