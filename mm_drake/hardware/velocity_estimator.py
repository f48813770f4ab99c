"""Dual-mode velocity measurement of the position, velocity and digital I/O unit (paper §2.0)."""

from __future__ import annotations

import copy
from collections.abc import Sequence

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from mm_drake.hardware.quadrature_encoder import (
    checked_gear_ratio,
    count_of_angle,
    encoder_faults,
)
from mm_drake.jit import kernel
from mm_drake.layouts import (
    VELOCITY_INTERNAL,
    VELOCITY_INTERNAL_DIRECTION,
    VELOCITY_INTERNAL_HAVE_EDGE,
    VELOCITY_INTERNAL_LAST_EDGE_TICK,
    VELOCITY_INTERNAL_PERIOD,
    VELOCITY_INTERNAL_SEEN_PREV,
    VELOCITY_INTERNAL_THETA_PREV,
)
from mm_drake.params.base import validate
from mm_drake.params.hardware import (
    ENCODER_CHANNELS,
    EncoderParams,
    VelocityParams,
    counts_per_radian,
)

TICK_EPSILON = 1e-9  # ticks; keeps floor(t f) exact where t f is an integer up to rounding
MODE_COUNT_DIFFERENCE = 0.0
MODE_TIMER = 1.0


@kernel
def timer_tick(t: float, clock: float) -> float:
    """The free-running timer's count at time t [s]: floor(f t) [tick]."""
    return np.floor(t * clock + TICK_EPSILON)


@kernel
def dual_mode_velocity(
    counts: float,
    period: float,
    direction: float,
    kappa: float,
    clock: float,
    count_scale: float,
    threshold: float,
    period_max: float,
) -> tuple[float, float]:
    """What the controller computes from the unit's registers: (theta_dot [rad/s], mode), from
    the counts of the last sample period, the period register P [tick] (P_max when the channel
    has not counted for P_max ticks) and the direction of the last count:

    P >= P_max:          theta_dot = 0,                          mode 1 (timer, stopped)
    P >= threshold:      theta_dot = direction f / (kappa P),    mode 1 (timer)
    otherwise:           theta_dot = counts / (kappa T),         mode 0 (count difference)
    with count_scale = kappa T [count s/rad].
    """
    if period >= period_max:
        return 0.0, MODE_TIMER
    if period >= threshold:
        return direction * clock / (kappa * max(period, 1.0)), MODE_TIMER
    return counts / count_scale, MODE_COUNT_DIFFERENCE


@kernel
def velocity_update(
    t: float,
    theta: np.ndarray,
    dropped: np.ndarray,
    glitched: np.ndarray,
    kappa: np.ndarray,
    count_scale: np.ndarray,
    sample_period: float,
    clock: float,
    threshold: float,
    period_max: float,
    theta_dot: np.ndarray,
    mode: np.ndarray,
    valid: np.ndarray,
    internal: np.ndarray,
) -> None:
    """One read at time ``t`` of the velocity channels, in place (see ``VelocityEstimator``).

    Inputs per channel: ``theta`` [rad], ``dropped`` 1.0 when the signal is lost now,
    ``glitched`` 1.0 when a glitch fell since the last read; ``count_scale`` = kappa T.
    Updates ``theta_dot`` [rad/s], ``mode``, ``valid`` and ``internal`` (VELOCITY_INTERNAL).
    """
    now_tick = timer_tick(t, clock)
    for i in range(theta.shape[0]):
        k = kappa[i]
        now_theta = theta[i]
        seen = np.isfinite(now_theta) and dropped[i] < 0.5
        before = internal[VELOCITY_INTERNAL_THETA_PREV + i]
        ok = seen and internal[VELOCITY_INTERNAL_SEEN_PREV + i] > 0.5 and glitched[i] < 0.5
        last_tick = internal[VELOCITY_INTERNAL_LAST_EDGE_TICK + i]
        period = internal[VELOCITY_INTERNAL_PERIOD + i]
        direction = internal[VELOCITY_INTERNAL_DIRECTION + i]
        have_edge = internal[VELOCITY_INTERNAL_HAVE_EDGE + i] > 0.5
        counts = 0.0
        if ok:
            count_now = count_of_angle(now_theta, k)
            counts = count_now - count_of_angle(before, k)
            if counts != 0.0:
                # Edge times by linear interpolation between the two samples.
                sign = 1.0 if counts > 0.0 else -1.0
                step = now_theta - before
                edge_last = (count_now - 0.5 * sign) / k
                tick_last = timer_tick(
                    t - sample_period * (1.0 - (edge_last - before) / step), clock
                )
                if abs(counts) >= 2.0:
                    edge_second = edge_last - sign / k
                    tick_second = timer_tick(
                        t - sample_period * (1.0 - (edge_second - before) / step), clock
                    )
                    latched = tick_last - tick_second
                elif have_edge:
                    latched = tick_last - last_tick
                else:
                    latched = period_max
                period = min(latched, period_max)
                last_tick = tick_last
                direction = sign
                have_edge = True
            stopped = period >= period_max or not have_edge or now_tick - last_tick >= period_max
            register = period_max if stopped else period
            theta_dot[i], mode[i] = dual_mode_velocity(
                counts, register, direction, k, clock, count_scale[i], threshold, period_max
            )
        else:
            # Lost signal or a glitch: theta_dot and mode hold, the edge timing starts again.
            period = period_max
            have_edge = False
        valid[i] = 1.0 if ok else 0.0
        if seen:
            internal[VELOCITY_INTERNAL_THETA_PREV + i] = now_theta
        internal[VELOCITY_INTERNAL_SEEN_PREV + i] = 1.0 if seen else 0.0
        internal[VELOCITY_INTERNAL_LAST_EDGE_TICK + i] = last_tick
        internal[VELOCITY_INTERNAL_PERIOD + i] = period
        internal[VELOCITY_INTERNAL_DIRECTION + i] = direction
        internal[VELOCITY_INTERNAL_HAVE_EDGE + i] = 1.0 if have_edge else 0.0


@kernel
def velocity_initialize(
    theta: np.ndarray,
    dropped: np.ndarray,
    period_max: float,
    theta_dot: np.ndarray,
    mode: np.ndarray,
    valid: np.ndarray,
    internal: np.ndarray,
) -> None:
    """The first sample: no edge timed yet (period register P_max, mode 1, theta_dot 0)."""
    for i in range(theta.shape[0]):
        seen = np.isfinite(theta[i]) and dropped[i] < 0.5
        theta_dot[i] = 0.0
        mode[i] = MODE_TIMER
        valid[i] = 1.0 if seen else 0.0
        internal[VELOCITY_INTERNAL_THETA_PREV + i] = theta[i] if seen else 0.0
        internal[VELOCITY_INTERNAL_SEEN_PREV + i] = 1.0 if seen else 0.0
        internal[VELOCITY_INTERNAL_LAST_EDGE_TICK + i] = 0.0
        internal[VELOCITY_INTERNAL_PERIOD + i] = period_max
        internal[VELOCITY_INTERNAL_DIRECTION + i] = 0.0
        internal[VELOCITY_INTERNAL_HAVE_EDGE + i] = 0.0


def velocity_faults(params: VelocityParams, t: float, lost: np.ndarray) -> None:
    """Marks in ``lost`` (1.0) every channel whose velocity reading ``params.dropouts`` lose at
    a read at ``t``; the other entries are left as they are (the encoder's ``dropped``)."""
    for dropout in params.dropouts:
        if dropout.start <= t < dropout.end:
            lost[dropout.channel] = 1.0


class VelocityChannels:
    """The dual-mode velocity law's constants and fault inputs for the N channels, shared by
    the systems that read the velocity unit (``VelocityEstimator``, ``PositionVelocityUnit``);
    it holds no state (the registers live in the caller's Context)."""

    def __init__(
        self,
        params: VelocityParams | None,
        encoder: EncoderParams | None,
        gear_ratio: Sequence[float] | None,
    ) -> None:
        self.params = copy.deepcopy(params if params is not None else VelocityParams())
        self.encoder = copy.deepcopy(encoder if encoder is not None else EncoderParams())
        validate(self.params, prefix="velocity.")
        validate(self.encoder, prefix="encoder.")
        ratio = checked_gear_ratio(gear_ratio, "velocity.")
        self.kappa = np.asarray(counts_per_radian(self.encoder, list(ratio)))
        self.period = self.params.sample_period
        self.clock = self.params.timer_clock
        self.threshold = self.params.threshold
        self.period_max = float(2**self.params.velocity_bits - 1)
        self.count_scale = self.kappa * self.period
        self.faulty = bool(self.encoder.glitches or self.encoder.dropouts or self.params.dropouts)
        # Fault inputs of the kernels (rewritten before every use).
        self.dropped = np.zeros(ENCODER_CHANNELS)
        self.glitch_counts = np.zeros(ENCODER_CHANNELS)
        self.glitched = np.zeros(ENCODER_CHANNELS)

    def _faults(self, t: float) -> None:
        if self.faulty:
            encoder_faults(self.encoder, t, self.period, self.dropped, self.glitch_counts)
            self.glitched[:] = self.glitch_counts != 0.0
            velocity_faults(self.params, t, self.dropped)

    def initialize(
        self,
        t: float,
        theta: np.ndarray,
        theta_dot: np.ndarray,
        mode: np.ndarray,
        valid: np.ndarray,
        internal: np.ndarray,
    ) -> None:
        """``velocity_initialize`` at t on the state views given (written in place)."""
        self._faults(t)
        velocity_initialize(theta, self.dropped, self.period_max, theta_dot, mode, valid, internal)

    def read(
        self,
        t: float,
        theta: np.ndarray,
        theta_dot: np.ndarray,
        mode: np.ndarray,
        valid: np.ndarray,
        internal: np.ndarray,
    ) -> None:
        """``velocity_update`` at t on the state views given (written in place)."""
        self._faults(t)
        velocity_update(
            t,
            theta,
            self.dropped,
            self.glitched,
            self.kappa,
            self.count_scale,
            self.period,
            self.clock,
            self.threshold,
            self.period_max,
            theta_dot,
            mode,
            valid,
            internal,
        )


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

    Sampling: read at t_k = k T with the encoders (the same discrete-update instant), so both
    see the same plant state.

    The law is the kernel ``velocity_update``, whose register-to-velocity part is
    ``dual_mode_velocity`` (the controller's arithmetic, counted by the compute partition).

    Faults: the encoder's dropouts and glitches (``EncoderParams``) apply to the same signal: a
    sample without signal, a glitch, or a non-finite theta sets valid = 0 and holds the last
    theta_dot; timing restarts after it. A dropout of the velocity unit itself
    (``VelocityParams.dropouts``) does the same to the velocity only (``velocity_faults``).

    Input port:  theta (N) true joint angle, rad.
    Output ports (sampled, from discrete state, no direct feedthrough):
      theta_dot (N) rad/s;  mode (N) 1 timer, 0 count difference;  valid (N) 1 if trusted.
    Discrete state groups: theta_dot, mode, valid (N each), internal
      (``mm_drake.layouts.VELOCITY_INTERNAL``).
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
        self._channels = VelocityChannels(params, encoder, gear_ratio)
        self.kappa = self._channels.kappa
        self.period = self._channels.period
        self.clock = self._channels.clock
        self.threshold = self._channels.threshold
        self.period_max = self._channels.period_max
        n = ENCODER_CHANNELS
        self._theta = self.DeclareVectorInputPort("theta", n)
        self._theta_dot = self.DeclareDiscreteState(n)
        self._mode = self.DeclareDiscreteState(n)
        self._valid = self.DeclareDiscreteState(n)
        self._internal = self.DeclareDiscreteState(VELOCITY_INTERNAL.size)
        self.DeclareStateOutputPort("theta_dot", self._theta_dot)
        self.DeclareStateOutputPort("mode", self._mode)
        self.DeclareStateOutputPort("valid", self._valid)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)

    def slowest_speed(self) -> np.ndarray:
        """Smallest |theta_dot| the timer resolves, kappa^-1 f / P_max, rad/s per channel."""
        return self.clock / (self.kappa * self.period_max)

    def _initialize(self, context: Context, state: DiscreteValues) -> None:
        self._channels.initialize(
            context.get_time(), self._theta.Eval(context), *self._views(state)
        )

    def _update(self, context: Context, state: DiscreteValues) -> None:
        self._channels.read(context.get_time(), self._theta.Eval(context), *self._views(state))

    def _views(self, state: DiscreteValues) -> tuple[np.ndarray, ...]:
        return tuple(
            state.get_mutable_value(group)
            for group in (self._theta_dot, self._mode, self._valid, self._internal)
        )
