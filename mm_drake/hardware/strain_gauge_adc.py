"""Strain-gauge force sensing through the multiplexed A/D converter (paper §1, §2.0)."""

from __future__ import annotations

import copy

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from mm_drake.params.base import validate
from mm_drake.params.hardware import GAUGE_CHANNELS, StrainGaugeParams

WRENCH_SIZE = 6
# Rows of the 6-vector wrench [m_x, m_y, m_z, f_x, f_y, f_z] that the gauge channels
# [f_x, f_y, f_z, m_x, m_y] sense; m_z (about the tool axis) is not sensed (paper §1).
SENSED_ROWS = (3, 4, 5, 0, 1)
NOISE_BLOCK = 4096
"""Reads per block of gauge noise: block b holds the standard normals of reads b * NOISE_BLOCK
.. (b + 1) * NOISE_BLOCK - 1, drawn at once from numpy's generator seeded with (noise_seed, b)
(one generator per 2 s at 2 kHz instead of one per read, which costs ~15 us)."""


def gauge_matrix(params: StrainGaugeParams) -> np.ndarray:
    """G (5 x 6), channel volts per unit of wrench [m_x, m_y, m_z, f_x, f_y, f_z]:
    G[:, SENSED_ROWS] = V_fs (I + c (1 - I)) diag(1 / w_fs), zero column for m_z."""
    full = np.array([params.force_full_scale] * 3 + [params.moment_full_scale] * 2)
    coupling = np.eye(GAUGE_CHANNELS) + params.cross_coupling * (
        np.ones((GAUGE_CHANNELS, GAUGE_CHANNELS)) - np.eye(GAUGE_CHANNELS)
    )
    g = np.zeros((GAUGE_CHANNELS, WRENCH_SIZE))
    g[:, SENSED_ROWS] = params.full_scale * coupling / full
    return g


class StrainGaugeADC(LeafSystem):
    """The tool wrench seen through 5 strain-gauge channels, one multiplexed 12-bit A/D
    converter and a calibration back to forces and moments.

    Signal chain for channel i (volts, then counts, then N and N*m):
      v_i = (G w(t_i))_i + sigma n_i,k            G = ``gauge_matrix(params)``
      code_i = clip(floor(v_i / q + 1/2), -2^(b-1), 2^(b-1) - 1),   q = V_fs / 2^(b-1)
      f = C (q code),   C = inverse of G[:, SENSED_ROWS]: f = [f_x, f_y, f_z, m_x, m_y]
    where w = [m_x, m_y, m_z, f_x, f_y, f_z] is the wrench on the tool at the tip, expressed in
    the micro frame M (Drake's SpatialForce order), b = adc_bits, V_fs = full_scale, and n_i,k
    is a standard normal of read k: row k mod NOISE_BLOCK of the block drawn from numpy's
    generator seeded with (noise_seed, k // NOISE_BLOCK), so every run is bitwise reproducible.

    Multiplexer: the converter scans the n = 5 enabled channels in ``scan_order``, 3 us
    (``conversion_time`` tau) each, finishing as the controller reads at t_k = k T. The channel
    in scan place p (0-based) is sampled at t_i = t_k - (n - p) tau: the first is the oldest,
    n tau old, the paper's "maximum delay ... 3 us x number of selected channels".

    Sampling modes (``input_period`` h):
      * h = 0: each place has its own periodic sampling event at its instant, so the age is
        exact for any input (n events per read);
      * h > 0 (the default, h = the plant step): the input is declared piecewise constant on
        the grid j h, so one event at the oldest place, t_k - n tau, samples every channel:
        no grid instant falls inside (t_k - n tau, t_k - tau] (the parameters check that
        gcd(T, h) >= n tau), so each channel gets the value it would have sampled at its own
        place, exactly, with one event per read.
    The initialization event samples every channel at t = 0 (age 0 for that first reading).

    Invalid readings: a code at either rail (clipped), a non-finite v (the converter's code is
    then held) or an injected fault sets channel_valid = 0; a stuck channel repeats its code.
    valid[j] = 0 when any channel with a non-zero calibration weight in row j is invalid, and
    f[j] then holds its last valid value.

    Input port:  wrench (6) [torque; force] on the tool in frame M, N*m and N.
    Output ports (sampled at T = sample_period, from discrete state, no direct feedthrough):
      counts (5) converter codes;  f (5) [f_x, f_y, f_z, m_x, m_y] N, N*m;
      valid (5) per element of f;  channel_valid (5) per code.
    Discrete state groups: samples (5) V, counts, f, valid, channel_valid, held codes (5 each).
    """

    def __init__(self, params: StrainGaugeParams | None = None) -> None:
        super().__init__()
        self._params = copy.deepcopy(params if params is not None else StrainGaugeParams())
        validate(self._params, prefix="gauges.")
        p = self._params
        n = GAUGE_CHANNELS
        self.period = p.sample_period
        self.lsb = p.full_scale / 2.0 ** (p.adc_bits - 1)
        self.code_min = -(2.0 ** (p.adc_bits - 1))
        self.code_max = 2.0 ** (p.adc_bits - 1) - 1.0
        self.gauge = gauge_matrix(p)
        self.calibration = np.linalg.inv(self.gauge[:, SENSED_ROWS])
        self.scan_order = list(p.scan_order)
        self._weights = np.abs(self.calibration) > 0.0
        self._all_ok = np.ones(n)
        self._noise_block: tuple[int | None, np.ndarray | None] = (None, None)
        self._wrench = self.DeclareVectorInputPort("wrench", WRENCH_SIZE)
        self._samples = self.DeclareDiscreteState(n)
        self._counts = self.DeclareDiscreteState(n)
        self._f = self.DeclareDiscreteState(n)
        self._valid = self.DeclareDiscreteState(n)
        self._channel_valid = self.DeclareDiscreteState(n)
        self._held = self.DeclareDiscreteState(n)
        self.DeclareStateOutputPort("counts", self._counts)
        self.DeclareStateOutputPort("f", self._f)
        self.DeclareStateOutputPort("valid", self._valid)
        self.DeclareStateOutputPort("channel_valid", self._channel_valid)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        if p.input_period > 0.0:
            oldest = GAUGE_CHANNELS * p.conversion_time
            self.DeclarePeriodicDiscreteUpdateEvent(
                self.period, self.period - oldest, self._sample_all
            )
        else:
            for channel in self.scan_order:
                self.DeclarePeriodicDiscreteUpdateEvent(
                    self.period,
                    self.period - self.sample_age(channel),
                    self._make_sampler(channel),
                )
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._read)

    def sample_age(self, channel: int) -> float:
        """How long before each read channel ``channel`` is sampled: (n - p) tau, s."""
        place = self.scan_order.index(channel)
        return (GAUGE_CHANNELS - place) * self._params.conversion_time

    def _voltages(self, context: Context) -> np.ndarray:
        return self.gauge @ np.asarray(self._wrench.Eval(context), dtype=float)

    def _make_sampler(self, channel: int):
        def sample(context: Context, state: DiscreteValues) -> None:
            state.get_mutable_vector(self._samples).SetAtIndex(
                channel, self._voltages(context)[channel]
            )

        return sample

    def _sample_all(self, context: Context, state: DiscreteValues) -> None:
        state.get_mutable_vector(self._samples).SetFromVector(self._voltages(context))

    def noise(self, k: int) -> np.ndarray:
        """The 5 standard normals of read k (see NOISE_BLOCK)."""
        block, row = divmod(k, NOISE_BLOCK)
        cached_block, normals = self._noise_block
        if block != cached_block:
            rng = np.random.default_rng((self._params.noise_seed, block))
            normals = rng.standard_normal((NOISE_BLOCK, GAUGE_CHANNELS))
            self._noise_block = (block, normals)  # one assignment: a consistent pair
        return normals[row]

    def _initialize(self, context: Context, state: DiscreteValues) -> None:
        state.get_mutable_vector(self._samples).SetFromVector(self._voltages(context))
        state.get_mutable_vector(self._counts).SetFromVector(np.zeros(GAUGE_CHANNELS))
        self._convert(context.get_time(), state, first=True)

    def _read(self, context: Context, state: DiscreteValues) -> None:
        self._convert(context.get_time(), state, first=False)

    def _convert(self, t: float, state: DiscreteValues, first: bool) -> None:
        p = self._params
        k = int(round(t / self.period))
        volts = np.array(state.get_value(self._samples))
        if p.noise_std > 0.0:
            volts = volts + p.noise_std * self.noise(k)
        if not p.faults and np.isfinite(volts).all():
            # No fault configured and every voltage finite: the first branch below.
            code = np.clip(np.floor(volts / self.lsb + 0.5), self.code_min, self.code_max)
            if self.code_min < code.min() and code.max() < self.code_max:
                state.set_value(self._counts, code)
                state.set_value(self._held, code)
                state.set_value(self._f, self.calibration @ (self.lsb * code))
                state.set_value(self._valid, self._all_ok)
                state.set_value(self._channel_valid, self._all_ok)
                return
        previous = state.get_vector(self._counts).CopyToVector()
        stuck = np.zeros(GAUGE_CHANNELS, dtype=bool)
        for fault in p.faults:
            if fault.start <= t < fault.end:
                if fault.kind == "stuck":
                    stuck[fault.channel] = True
                elif fault.kind == "saturated":
                    volts[fault.channel] = 2.0 * p.full_scale
                else:
                    volts[fault.channel] = np.nan
        finite = np.isfinite(volts)
        held = state.get_vector(self._held).CopyToVector()
        if finite.all() and not stuck.any():
            code = np.clip(np.floor(volts / self.lsb + 0.5), self.code_min, self.code_max)
        else:
            code = np.clip(
                np.floor(np.where(finite, volts, 0.0) / self.lsb + 0.5),
                self.code_min,
                self.code_max,
            )
            keep = stuck & ~first
            code = np.where(finite & ~keep, code, previous)
        channel_ok = finite & ~stuck & (code > self.code_min) & (code < self.code_max)
        if channel_ok.all():
            held = code
            f_ok = np.ones(GAUGE_CHANNELS, dtype=bool)
            f = self.calibration @ (self.lsb * held)
        else:
            held = np.where(channel_ok, code, held)
            f_ok = ~np.any(self._weights & ~channel_ok[np.newaxis, :], axis=1)
            f_held = state.get_vector(self._f).CopyToVector()
            f = np.where(f_ok, self.calibration @ (self.lsb * held), f_held)
        state.get_mutable_vector(self._counts).SetFromVector(code)
        state.get_mutable_vector(self._held).SetFromVector(held)
        state.get_mutable_vector(self._f).SetFromVector(f)
        state.get_mutable_vector(self._valid).SetFromVector(f_ok.astype(float))
        state.get_mutable_vector(self._channel_valid).SetFromVector(channel_ok.astype(float))
