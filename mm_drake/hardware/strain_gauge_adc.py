"""Strain-gauge force sensing through the multiplexed A/D converter (paper §1, §2.0)."""

from __future__ import annotations

import copy

import numpy as np
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from mm_drake.jit import bind, kernel
from mm_drake.layouts import (
    FORCE_READING,
    FORCE_READING_F,
    FORCE_READING_F_VALID,
    GAUGE_CODES,
    GAUGE_CODES_CHANNEL_VALID,
    GAUGE_CODES_COUNTS,
    GAUGE_CODES_HELD,
    GAUGE_CODES_VOLTS,
    GAUGE_CONSTANTS,
    GAUGE_CONSTANTS_CALIBRATION,
    GAUGE_CONSTANTS_CODE_MAX,
    GAUGE_CONSTANTS_CODE_MIN,
    GAUGE_CONSTANTS_FULL_SCALE,
    GAUGE_CONSTANTS_GAUGE,
    GAUGE_CONSTANTS_LSB,
    GAUGE_CONSTANTS_NOISE_STD,
)
from mm_drake.params.base import validate
from mm_drake.params.hardware import GAUGE_CHANNELS, GAUGE_FAULT_KINDS, StrainGaugeParams

WRENCH_SIZE = 6
# Rows of the 6-vector wrench [m_x, m_y, m_z, f_x, f_y, f_z] that the gauge channels
# [f_x, f_y, f_z, m_x, m_y] sense; m_z (about the tool axis) is not sensed (paper §1).
SENSED_ROWS = (3, 4, 5, 0, 1)
NOISE_BLOCK = 4096
"""Reads per block of gauge noise: block b holds the standard normals of reads b * NOISE_BLOCK
.. (b + 1) * NOISE_BLOCK - 1, drawn at once from numpy's generator seeded with (noise_seed, b)
(one generator per 2 s at 2 kHz instead of one per read, which costs ~15 us)."""
FAULT_NONE = 0.0
FAULT_STUCK = 1.0
FAULT_SATURATED = 2.0
FAULT_NAN = 3.0
FAULT_CODES = dict(zip(GAUGE_FAULT_KINDS, (FAULT_STUCK, FAULT_SATURATED, FAULT_NAN), strict=True))
"""The kernel's code of each ``GaugeFault.kind``."""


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


@kernel
def gauge_volts(wrench: np.ndarray, gauge: np.ndarray, volts: np.ndarray) -> None:
    """The bridge voltages v = G w [V] (``gauge`` G row-major, 5 x 6) into ``volts``."""
    for i in range(volts.shape[0]):
        total = 0.0
        for j in range(wrench.shape[0]):
            total += gauge[i * wrench.shape[0] + j] * wrench[j]
        volts[i] = total


HELD_WEIGHT_TOLERANCE = 0.1
"""|C_ji| / |C_jj| up to which an invalid channel i leaves f_j valid, entering with its last valid
code: the calibration's correction of the gauges' cross-coupling (weights about the coupling
c, 0.02 by default) then moves f_j by at most a tenth of that channel's change since it went
bad (0.1 N per N of a stuck f_x at the default), while a channel that carries f_j itself
still invalidates it."""


@kernel
def gauge_reading(
    lsb: float,
    code_min: float,
    code_max: float,
    calibration: np.ndarray,
    codes: np.ndarray,
    reading: np.ndarray,
) -> None:
    """What the controller computes from the converter's codes, in place.

    ``codes`` (GAUGE_CODES) holds the new codes and, in channel_valid, the converter's own
    verdict (1.0 = a number was converted); a channel is valid when that holds and its code is
    inside the rails, code_min < code < code_max; valid codes become the held codes. Then
    f_j = q sum_i C_ji held_i [N, N*m] (``calibration`` C row-major, 5 x 5) and f_valid_j = 1
    when channel j and every channel i with |C_ji| > HELD_WEIGHT_TOLERANCE |C_jj| are valid
    (a channel of smaller weight, the calibration's cross-coupling correction, enters with its
    last valid code: one bad channel does not invalidate the other axes); an invalid f_j holds
    its last value in ``reading`` (FORCE_READING).
    """
    n = GAUGE_CHANNELS
    for i in range(n):
        code = codes[GAUGE_CODES_COUNTS + i]
        ok = codes[GAUGE_CODES_CHANNEL_VALID + i] > 0.5 and code_min < code < code_max
        codes[GAUGE_CODES_CHANNEL_VALID + i] = 1.0 if ok else 0.0
        if ok:
            codes[GAUGE_CODES_HELD + i] = code
    for j in range(n):
        total = 0.0
        row_ok = True
        own = abs(calibration[j * n + j])
        for i in range(n):
            weight = calibration[j * n + i]
            if weight != 0.0:
                if i == j or abs(weight) > HELD_WEIGHT_TOLERANCE * own:
                    row_ok = row_ok and codes[GAUGE_CODES_CHANNEL_VALID + i] > 0.5
                total += weight * codes[GAUGE_CODES_HELD + i]
        if row_ok:
            reading[FORCE_READING_F + j] = lsb * total
        reading[FORCE_READING_F_VALID + j] = 1.0 if row_ok else 0.0


@kernel
def adc_convert(
    noise: np.ndarray,
    row: int,
    fault: np.ndarray,
    bias: np.ndarray,
    first: bool,
    constants: np.ndarray,
    codes: np.ndarray,
    reading: np.ndarray,
) -> None:
    """One conversion of the gauge channels and the controller's reading of it, in place.

    Per channel: v = volts + sigma n + b (volts in ``codes`` (GAUGE_CODES), n the standard
    normals ``noise[row]`` of the read, b the drifting ``bias`` [V] of the channel), replaced
    by 2 V_fs for a saturated fault and NaN for an open bridge (``fault`` per channel:
    FAULT_NONE, FAULT_STUCK, FAULT_SATURATED or FAULT_NAN);
    code = clip(floor(v / q + 1/2), code_min, code_max) (sigma, V_fs, q and the code range
    from ``constants``, GAUGE_CONSTANTS). A non-finite v keeps the previous code, and so does
    a stuck channel (except at the ``first`` conversion, which has no previous code); either
    marks the channel invalid. Then ``gauge_reading``.
    """
    noise_std = constants[GAUGE_CONSTANTS_NOISE_STD]
    full_scale = constants[GAUGE_CONSTANTS_FULL_SCALE]
    lsb = constants[GAUGE_CONSTANTS_LSB]
    code_min = constants[GAUGE_CONSTANTS_CODE_MIN]
    code_max = constants[GAUGE_CONSTANTS_CODE_MAX]
    for i in range(GAUGE_CHANNELS):
        v = codes[GAUGE_CODES_VOLTS + i]
        if noise_std > 0.0:
            v = v + noise_std * noise[row, i]
        v = v + bias[i]
        if fault[i] == FAULT_SATURATED:
            v = 2.0 * full_scale
        elif fault[i] == FAULT_NAN:
            v = np.nan
        stuck = fault[i] == FAULT_STUCK
        finite = np.isfinite(v)
        if finite and not (stuck and not first):
            codes[GAUGE_CODES_COUNTS + i] = min(max(np.floor(v / lsb + 0.5), code_min), code_max)
        codes[GAUGE_CODES_CHANNEL_VALID + i] = 1.0 if finite and not stuck else 0.0
    gauge_reading(
        lsb,
        code_min,
        code_max,
        constants[GAUGE_CONSTANTS_CALIBRATION : GAUGE_CONSTANTS_CALIBRATION + GAUGE_CHANNELS**2],
        codes,
        reading,
    )


@kernel
def adc_sample(
    wrench: np.ndarray,
    noise: np.ndarray,
    row: int,
    fault: np.ndarray,
    bias: np.ndarray,
    first: bool,
    constants: np.ndarray,
    codes: np.ndarray,
    reading: np.ndarray,
) -> None:
    """Every channel sampled and converted at once, in place: ``gauge_volts`` of ``wrench``
    (G from ``constants``) into the volts of ``codes``, then ``adc_convert``."""
    gauge_volts(
        wrench,
        constants[GAUGE_CONSTANTS_GAUGE : GAUGE_CONSTANTS_GAUGE + GAUGE_CHANNELS * WRENCH_SIZE],
        codes[GAUGE_CODES_VOLTS : GAUGE_CODES_VOLTS + GAUGE_CHANNELS],
    )
    adc_convert(noise, row, fault, bias, first, constants, codes, reading)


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
    (``conversion_time`` tau) each, continuously and asynchronously (§2.0), so the controller
    reading at t_k = k T finds the channel in scan place p (0-based) sampled at
    t_i = t_k - (n - p) tau (``sample_age``): the first is the oldest, n tau old, the paper's
    "maximum delay ... 3 us x number of selected channels". The conversion costs the
    controller no waiting, only the register reads.

    Sampling instants (``input_period`` h):
      * h > 0 (the default, h = the plant step): the input is the output of a discrete plant,
        which changes only at its steps. Every channel is converted in the read's own event at
        t_k, like the encoders: a discrete update at a plant-step instant sees the plant's
        post-step state, that of t_k + h, and the controllers read the result at t_k + h
        (updates at one instant see each other's previous values). So the reading is the
        plant state nearest to each channel's physical sample instant t_k + h - (n - p) tau,
        since the ages (<= n tau = 15 us) are below the step; they remain a documented
        latency (``sample_age``) below the model's time resolution. Sampling at
        t_k - (n - p) tau instead would see the pre-step state, one step older than the
        encoders' reading, and add a simulator instant per read. The parameters check that
        no plant step falls inside a scan (gcd(T, h) >= n tau).
      * h = 0: each channel has its own periodic sampling event at t_k - (n - p) tau, so the
        age is exact for any input (n more events, at their own instants, per read); the read
        at t_k converts the samples.
    The initialization event converts every channel at t = 0 (age 0 for that first reading).

    Drift (``StrainGaugeParams.drifts``): the bridge voltages carry the bias
    b = G[:, SENSED_ROWS] d(t), d_j = rate (t - start) on the drifting axis j, so the calibrated
    reading moves by d(t) (to the converter's resolution) and the channel stays valid.

    Invalid readings: a code at either rail (clipped), a non-finite v (the converter's code is
    then held) or an injected fault sets channel_valid = 0; a stuck channel repeats its code.
    valid[j] = 0 when channel j or a channel with a calibration weight in row j above
    HELD_WEIGHT_TOLERANCE |C_jj| is invalid (the smaller cross-coupling weights use the
    channel's last valid code), and f[j] then holds its last valid value. The law is the kernel
    ``adc_convert`` (faults enter it as data; ``adc_sample`` samples every channel and converts
    it, one call a read); its controller part ``gauge_reading`` is what the compute partition
    counts.

    Input port:  wrench (6) [torque; force] on the tool in frame M, N*m and N.
    Output ports (sampled at T = sample_period, no direct feedthrough):
      counts (5) converter codes;  f (5) [f_x, f_y, f_z, m_x, m_y] N, N*m;
      valid (5) per element of f;  channel_valid (5) per code;
      force_reading (10) the message [f; valid] (``mm_drake.layouts.FORCE_READING``), a state
      output port (counts, f, valid and channel_valid are slices of the state, for loggers).
    Discrete state groups: codes (``GAUGE_CODES``: the codes and the sampled volts),
      force_reading.
    """

    def __init__(self, params: StrainGaugeParams | None = None) -> None:
        super().__init__()
        # The kernels this system calls at every tick, bound to their compiled code.
        bind(self, "_adc_sample", adc_sample)
        bind(self, "_adc_convert", adc_convert)
        self._params = copy.deepcopy(params if params is not None else StrainGaugeParams())
        validate(self._params, prefix="gauges.")
        p = self._params
        n = GAUGE_CHANNELS
        self.period = p.sample_period
        self.lsb = p.full_scale / 2.0 ** (p.adc_bits - 1)
        self.code_min = -(2.0 ** (p.adc_bits - 1))
        self.code_max = 2.0 ** (p.adc_bits - 1) - 1.0
        self.gauge = gauge_matrix(p)
        self._gauge_sensed = self.gauge[:, SENSED_ROWS].copy()
        self.calibration = np.linalg.inv(self._gauge_sensed)
        self.scan_order = list(p.scan_order)
        self._constants = GAUGE_CONSTANTS.pack(
            noise_std=p.noise_std,
            full_scale=p.full_scale,
            lsb=self.lsb,
            code_min=self.code_min,
            code_max=self.code_max,
            gauge=self.gauge,
            calibration=self.calibration,
        )
        self._noisy = p.noise_std > 0.0
        self._noise_block: tuple[int | None, np.ndarray | None] = (None, None)
        self._faults = p.faults
        self._drifts = p.drifts
        # Kernel inputs rewritten before every use (no state).
        self._fault = np.zeros(n)
        self._bias = np.zeros(n)
        self._drift = np.zeros(n)
        self._no_noise = np.zeros((1, n))
        self._volts = np.zeros(n)
        self._wrench = self.DeclareVectorInputPort("wrench", WRENCH_SIZE)
        codes = self.DeclareDiscreteState(GAUGE_CODES.size)
        reading = self.DeclareDiscreteState(FORCE_READING.size)
        # plain ints: DiscreteValues.get_mutable_value takes them faster than the index objects
        self._codes, self._reading = int(codes), int(reading)
        for name, group, layout, field in (
            ("counts", codes, GAUGE_CODES, "counts"),
            ("f", reading, FORCE_READING, "f"),
            ("valid", reading, FORCE_READING, "f_valid"),
            ("channel_valid", codes, GAUGE_CODES, "channel_valid"),
        ):
            self.DeclareVectorOutputPort(
                name,
                n,
                self._slice_of(group, layout.slice(field)),
                prerequisites_of_calc={self.discrete_state_ticket(group)},
            )
        self.DeclareStateOutputPort("force_reading", reading)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        if p.input_period == 0.0:
            for channel in self.scan_order:
                self.DeclarePeriodicDiscreteUpdateEvent(
                    self.period,
                    self.period - self.sample_age(channel),
                    self._make_sampler(channel),
                )
            self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._read)
        else:
            self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._sample_and_read)

    def sample_age(self, channel: int) -> float:
        """How long before each read channel ``channel`` is sampled: (n - p) tau, s."""
        place = self.scan_order.index(channel)
        return (GAUGE_CHANNELS - place) * self._params.conversion_time

    def noise(self, k: int) -> np.ndarray:
        """The 5 standard normals of read k (see NOISE_BLOCK)."""
        normals, row = self._noise_row(k)
        return normals[row]

    def _noise_row(self, k: int) -> tuple[np.ndarray, int]:
        """The block of standard normals holding read k's, and read k's row in it."""
        block, row = divmod(k, NOISE_BLOCK)
        cached_block, normals = self._noise_block
        if block != cached_block:
            rng = np.random.default_rng((self._params.noise_seed, block))
            normals = rng.standard_normal((NOISE_BLOCK, GAUGE_CHANNELS))
            self._noise_block = (block, normals)  # one assignment: a consistent pair
        return normals, row

    def _slice_of(self, group: int, rows: slice):
        def calc(context: Context, output: BasicVector) -> None:
            output.SetFromVector(context.get_discrete_state(group).value()[rows])

        return calc

    def _make_sampler(self, channel: int):
        def sample(context: Context, state: DiscreteValues) -> None:
            gauge_volts(
                self._wrench.Eval(context),
                self._constants[GAUGE_CONSTANTS.slice("gauge")],
                self._volts,
            )
            state.get_mutable_value(self._codes)[GAUGE_CODES_VOLTS + channel] = self._volts[channel]

        return sample

    def _initialize(self, context: Context, state: DiscreteValues) -> None:
        self._convert(context, state, True, True)

    def _read(self, context: Context, state: DiscreteValues) -> None:
        self._convert(context, state, False, False)

    def _sample_and_read(self, context: Context, state: DiscreteValues) -> None:
        self._convert(context, state, False, True)

    def _convert(self, context: Context, state: DiscreteValues, first: bool, sample: bool) -> None:
        """``adc_sample`` (every channel sampled now) or ``adc_convert`` (of the samples
        taken) at the read at the context's time."""
        t = context.get_time()
        if self._noisy:
            noise, row = self._noise_row(int(round(t / self.period)))
        else:
            noise, row = self._no_noise, 0
        if self._faults:
            self._fault.fill(FAULT_NONE)
            for fault in self._faults:
                if fault.start <= t < fault.end:
                    self._fault[fault.channel] = FAULT_CODES[fault.kind]
        if self._drifts:
            self._drift.fill(0.0)
            for drift in self._drifts:
                if t > drift.start:
                    self._drift[drift.channel] += drift.rate * (t - drift.start)
            np.dot(self._gauge_sensed, self._drift, out=self._bias)
        codes = state.get_mutable_value(self._codes)
        reading = state.get_mutable_value(self._reading)
        if sample:
            self._adc_sample(
                self._wrench.Eval(context),
                noise,
                row,
                self._fault,
                self._bias,
                first,
                self._constants,
                codes,
                reading,
            )
        else:
            self._adc_convert(
                noise, row, self._fault, self._bias, first, self._constants, codes, reading
            )
