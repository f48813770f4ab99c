"""StrainGaugeADC: ports, counts and clipping, per-channel sample age, calibration, faults."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from mm_drake.hardware.strain_gauge_adc import NOISE_BLOCK, StrainGaugeADC
from mm_drake.params import GaugeFault, StrainGaugeParams

LSB = 10.0 / 2048  # V per code: +/-10 V over 12 bits
TAU = 3.0e-6
T = StrainGaugeParams().sample_period  # read period, s
# Hand-built gauge matrix for the defaults: 10 V at 50 N / 5 N*m, 2 % cross-talk.
SCALE = np.array([10 / 50] * 3 + [10 / 5] * 2)
COUPLING = np.eye(5) + 0.02 * (np.ones((5, 5)) - np.eye(5))
G5 = COUPLING * SCALE[np.newaxis, :]  # columns [f_x, f_y, f_z, m_x, m_y]


def sensed(wrench):
    """[f_x, f_y, f_z, m_x, m_y] of a SpatialForce-ordered [m; f] wrench."""
    w = np.asarray(wrench, float)
    return np.array([w[3], w[4], w[5], w[0], w[1]])


def quantise(volts):
    return np.clip(np.floor(volts / LSB + 0.5), -2048, 2047)


def quiet(**kwargs):
    return StrainGaugeParams(noise_std=0.0, **kwargs)


def fixed(wrench, params):
    dut = StrainGaugeADC(params)
    context = dut.CreateDefaultContext()
    dut.get_input_port().FixValue(context, np.asarray(wrench, float))
    simulator = Simulator(dut, context)
    simulator.Initialize()
    return dut, context, simulator


def out(dut, context, name):
    return dut.GetOutputPort(name).Eval(context).copy()


def test_ports():
    dut = StrainGaugeADC()
    assert dut.get_input_port().get_name() == "wrench" and dut.get_input_port().size() == 6
    names = [dut.get_output_port(i).get_name() for i in range(dut.num_output_ports())]
    assert names == ["counts", "f", "valid", "channel_valid", "force_reading"]
    assert all(dut.get_output_port(i).size() == 5 for i in range(4))
    assert dut.GetOutputPort("force_reading").size() == 10
    assert not dut.HasAnyDirectFeedthrough()


def test_counts_and_calibration_known_answer():
    wrench = [0.4, -0.3, 9.0, 10.0, -5.0, 20.0]  # m_z = 9 N*m is not sensed
    dut, context, _ = fixed(wrench, quiet())
    codes = quantise(G5 @ sensed(wrench))
    np.testing.assert_array_equal(out(dut, context, "counts"), codes)
    # f_z channel: 0.2*20 + 0.02 (0.2*10 - 0.2*5 + 2*0.4 - 2*0.3) = 4.024 V = 824.1 LSB -> 824
    assert codes[2] == 824
    f = out(dut, context, "f")
    np.testing.assert_allclose(f, np.linalg.solve(G5, LSB * codes), rtol=1e-12)
    bound = np.abs(np.linalg.inv(G5)) @ np.full(5, LSB / 2)  # half an LSB per channel
    assert np.all(np.abs(f - sensed(wrench)) <= bound)
    np.testing.assert_array_equal(out(dut, context, "valid"), np.ones(5))


def test_clipping_flags_channel():
    wrench = [0.0, 0.0, 0.0, 80.0, 0.0, -90.0]  # beyond the 50 N full scale
    dut, context, _ = fixed(wrench, quiet())
    counts = out(dut, context, "counts")
    assert counts[0] == 2047 and counts[2] == -2048
    np.testing.assert_array_equal(out(dut, context, "channel_valid"), [0, 1, 0, 1, 1])
    # The other rows use the clipped channels only through the 2 % cross-coupling correction
    # (relative weight below HELD_WEIGHT_TOLERANCE): they stay valid.
    np.testing.assert_array_equal(out(dut, context, "valid"), [0, 1, 0, 1, 1])


@settings(max_examples=80, deadline=None)
@given(
    st.lists(st.floats(min_value=-40.0, max_value=40.0), min_size=3, max_size=3),
    st.lists(st.floats(min_value=-4.0, max_value=4.0), min_size=2, max_size=2),
)
def test_quantisation_within_half_lsb(forces, moments):
    wrench = [*moments, 0.0, *forces]
    volts = G5 @ sensed(wrench)
    if np.any(np.abs(volts) >= 10.0 - LSB):
        return
    dut, context, _ = fixed(wrench, quiet())
    assert np.all(np.abs(out(dut, context, "counts") * LSB - volts) <= LSB / 2 + 1e-12)


@pytest.mark.parametrize("order", [[0, 1, 2, 3, 4], [4, 2, 0, 3, 1]])
def test_sample_age_per_channel(order):
    # A ramp in every wrench element; the read at t_k = k T returns channel i sampled at
    # t_k - (5 - p_i) tau, p_i its place in the scan (dm_control style: the expected sample
    # time computed here).
    # Fast enough to move every channel by several codes per 3 us near the read at 3 ms,
    # where every channel is mid-range (earlier readings clip, which does not matter here).
    rate = np.array([3.0e3, -2.0e3, 0.0, 3.0e4, -2.5e4, 2.0e4])  # N*m/s, N/s
    w_read = np.array([0.1, -0.2, 0.0, 5.0, -3.0, 10.0])
    builder = DiagramBuilder()
    traj = PiecewisePolynomial.FirstOrderHold(
        [0.0, 0.006], np.stack([w_read - rate * 0.003, w_read + rate * 0.003], 1)
    )
    source = builder.AddSystem(TrajectorySource(traj))
    dut = builder.AddSystem(StrainGaugeADC(quiet(scan_order=order, input_period=0.0)))
    builder.Connect(source.get_output_port(), dut.get_input_port())
    simulator = Simulator(builder.Build())
    context = dut.GetMyContextFromRoot(simulator.get_mutable_context())
    k = round(0.003 / T)  # the read at 3 ms
    simulator.AdvanceTo(k * T + 0.5e-4)
    counts = out(dut, context, "counts")
    for channel in range(5):
        age = (5 - order.index(channel)) * TAU
        assert dut.sample_age(channel) == pytest.approx(age)
        t_sample = k * T - age
        expected = quantise(G5 @ sensed(w_read + rate * (t_sample - k * T)))[channel]
        assert counts[channel] == expected, channel
        # and the reading is distinguishable from one taken at the read instant
        assert expected != quantise(G5 @ sensed(w_read))[channel]


def ramp_counts(params, reads):
    """Counts of the reads 1..reads for a wrench ramp fast enough to move codes within a scan
    (as in test_sample_age_per_channel)."""
    rate = np.array([3.0e3, -2.0e3, 0.0, 3.0e4, -2.5e4, 2.0e4])
    w0 = np.array([0.1, -0.2, 0.0, 5.0, -3.0, 10.0]) - rate * 0.003
    traj = PiecewisePolynomial.FirstOrderHold([0.0, 0.006], np.stack([w0, w0 + rate * 0.006], 1))
    return hold_counts(TrajectorySource(traj), params, reads)


def hold_counts(source_system, params, reads):
    builder = DiagramBuilder()
    source = builder.AddSystem(source_system)
    dut = builder.AddSystem(StrainGaugeADC(params))
    builder.Connect(source.get_output_port(), dut.get_input_port())
    simulator = Simulator(builder.Build())
    context = dut.GetMyContextFromRoot(simulator.get_mutable_context())
    series = []
    for k in range(1, reads + 1):
        simulator.AdvanceTo(k * T + 0.5 * T)
        series.append(out(dut, context, "counts"))
    return np.array(series)


@pytest.mark.parametrize("h_over_t", [1.0, 0.2, 2.0])
def test_per_read_sampling_converts_the_held_input_at_the_read(h_over_t):
    # A wrench that jumps at every multiple of h (a zero-order hold on the grid, as a discrete
    # plant's output) and moves codes at each jump: each read k converts every channel from
    # the value held at t_k, the one after a jump at t_k (as a discrete plant's post-step
    # output), not the one of t_k - 5 tau.
    h = h_over_t * T
    reads = 40
    breaks = np.arange(0.0, (reads + 2) * T + h, h)
    values = np.random.default_rng(7).uniform(-1.0, 1.0, (6, len(breaks)))
    values *= np.array([4.0, 4.0, 1.0, 40.0, 40.0, 40.0])[:, None]
    hold = PiecewisePolynomial.ZeroOrderHold(breaks, values)
    per_read = hold_counts(TrajectorySource(hold), quiet(input_period=h), reads)
    for k in range(1, reads + 1):
        held = hold.value(k * T).ravel()
        np.testing.assert_array_equal(per_read[k - 1], quantise(G5 @ sensed(held)), str(k))
        if h_over_t == 1.0:  # a jump at every read: the scan's oldest instant saw another value
            before = hold.value(k * T - 5 * TAU).ravel()
            assert np.any(quantise(G5 @ sensed(before)) != per_read[k - 1])
    changes = min(reads, reads / h_over_t)  # reads that see a new input value
    assert len(np.unique(per_read, axis=0)) >= changes - 1  # the input did move the codes


def test_per_read_sampling_takes_every_channel_at_the_read():
    # On an input that is NOT held (the declared input_period is then wrong), the per-read mode
    # shows what it does: every channel converted at t_k, and so differs from the exact
    # per-channel samples by the ages' worth of ramp.
    k = round(0.003 / T)
    exact = ramp_counts(quiet(input_period=0.0), k)[-1]
    per_read = ramp_counts(quiet(input_period=T), k)[-1]
    w_read = np.array([0.1, -0.2, 0.0, 5.0, -3.0, 10.0])
    np.testing.assert_array_equal(per_read, quantise(G5 @ sensed(w_read)))
    assert np.any(per_read != exact)


def test_per_read_sampling_adds_no_simulator_instant():
    # Sampled with the read: a run of 10 reads takes the 10 read instants only; per-channel
    # sampling adds the 5 scan instants before each read.
    for input_period, steps in ((T, 10), (0.0, 60)):
        dut, context, simulator = fixed(np.zeros(6), quiet(input_period=input_period))
        simulator.AdvanceTo(10 * T)
        assert simulator.get_num_steps_taken() == steps, input_period


def test_noise_blocks_are_seeded_by_block():
    dut = StrainGaugeADC(StrainGaugeParams(noise_seed=11))
    block = np.random.default_rng((11, 2)).standard_normal((NOISE_BLOCK, 5))
    np.testing.assert_array_equal(dut.noise(2 * NOISE_BLOCK + 17), block[17])
    np.testing.assert_array_equal(dut.noise(0), np.random.default_rng((11, 0)).standard_normal(5))


def test_noise_is_seeded_and_reproducible():
    wrench = [0.1, 0.1, 0.0, 5.0, 5.0, 5.0]

    def run(seed):
        dut, context, simulator = fixed(wrench, StrainGaugeParams(noise_seed=seed))
        series = []
        for k in range(1, 200):
            simulator.AdvanceTo(k * T + 1e-5)
            series.append(out(dut, context, "counts"))
        return np.array(series)

    first, again, other = run(3), run(3), run(4)
    np.testing.assert_array_equal(first, again)
    assert np.any(first != other)
    # sigma = 2.5 mV = 0.512 LSB: the code spread matches (rounding adds LSB^2 / 12)
    spread = first.std(axis=0)
    expected = np.sqrt(0.512**2 + 1 / 12)
    assert np.all(np.abs(spread - expected) < 0.15)


@pytest.mark.parametrize("kind", ["stuck", "saturated", "nan"])
def test_gauge_faults_flagged_and_held(kind):
    params = quiet(faults=[GaugeFault(channel=2, kind=kind, start=2.5e-3)])
    builder = DiagramBuilder()
    w0 = np.array([0.0, 0.0, 0.0, 1.0, 2.0, 3.0])
    traj = PiecewisePolynomial.FirstOrderHold([0.0, 0.01], np.stack([w0, w0 * 4], 1))
    source = builder.AddSystem(TrajectorySource(traj))
    dut = builder.AddSystem(StrainGaugeADC(params))
    builder.Connect(source.get_output_port(), dut.get_input_port())
    simulator = Simulator(builder.Build())
    context = dut.GetMyContextFromRoot(simulator.get_mutable_context())
    simulator.AdvanceTo(0.0021)
    before_counts, before_f = out(dut, context, "counts"), out(dut, context, "f")
    simulator.AdvanceTo(0.0051)
    assert out(dut, context, "channel_valid")[2] == 0.0
    # Only f_z is invalid: the other rows use channel 2 through the cross-coupling correction
    # alone, with its last valid code.
    np.testing.assert_array_equal(out(dut, context, "valid"), [1, 1, 0, 1, 1])
    f = out(dut, context, "f")
    assert f[2] == before_f[2]  # held, never a new value
    assert np.all(f[[3, 4]] != before_f[[3, 4]])  # the moments carry on
    assert np.all(np.isfinite(out(dut, context, "counts")))
    counts = out(dut, context, "counts")
    if kind == "stuck":
        assert counts[2] == before_counts[2]
    if kind == "saturated":
        assert counts[2] == 2047
    assert counts[0] != before_counts[0]  # the others carry on


@settings(max_examples=20, deadline=None)
@given(st.lists(st.integers(0, 5), min_size=1, max_size=6, unique=True))
def test_nan_wrench_never_passes(elements):
    wrench = np.array([0.1, 0.1, 0.0, 1.0, 2.0, 3.0])
    dut, context, simulator = fixed(wrench, StrainGaugeParams())
    simulator.AdvanceTo(0.0021)
    wrench[elements] = np.nan
    dut.get_input_port().FixValue(context, wrench)
    simulator.AdvanceTo(0.0041)
    for name in ("counts", "f", "valid", "channel_valid"):
        assert np.all(np.isfinite(out(dut, context, name)))
    g6 = np.zeros((5, 6))
    g6[:, [3, 4, 5, 0, 1]] = G5
    touched = np.any(g6[:, elements] != 0.0, axis=1)
    assert np.all(out(dut, context, "channel_valid")[touched] == 0.0)


@pytest.mark.parametrize(
    "field, value",
    [
        ("full_scale", 0.0),
        ("full_scale", -10.0),
        ("adc_bits", 0),
        ("adc_bits", 33),
        ("noise_std", -1e-3),
        ("sample_period", 0.0),
        ("sample_period", 1.0e-5),  # shorter than one 15 us scan
        ("scan_order", [0, 0, 1, 2, 3]),
        ("conversion_time", 0.0),
        ("input_period", -1.0e-4),
        ("input_period", 7.0e-6),  # the 7 us grid meets the 0.5 ms reads every 1 us < 15 us
        ("input_period", 1.0e-3 / 3.0),  # not a whole number of nanoseconds
    ],
)
def test_bad_parameters(field, value):
    with pytest.raises(ValueError, match=field):
        StrainGaugeADC(StrainGaugeParams(**{field: value}))


@pytest.mark.parametrize("value", [0.0, 1.0e-4, 5.0e-4, 1.0e-3, 2.0e-3])
def test_input_periods_on_a_common_grid_are_accepted(value):
    assert StrainGaugeADC(StrainGaugeParams(input_period=value)).sample_age(0) == 5 * TAU
