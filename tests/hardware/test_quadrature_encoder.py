"""QuadratureEncoder: ports, counts and the 24-bit wrap, homing, faults, NaN handling."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from mm_drake.hardware.quadrature_encoder import QuadratureEncoder
from mm_drake.params import EncoderDropout, EncoderGlitch, EncoderParams

N = 8
T = EncoderParams().sample_period  # read period, s
# Counts per joint radian, by hand: 1000 lines x 4 x gear ratio / (2 pi) (params/hardware.py).
KAPPA = np.array([4000 * 250] * 3 + [4000 * 100] * 2 + [40000] * 3) / (2 * math.pi)


def fixed(theta, params=None):
    dut = QuadratureEncoder(params)
    context = dut.CreateDefaultContext()
    dut.get_input_port().FixValue(context, np.asarray(theta, dtype=float))
    Simulator(dut, context).Initialize()
    return dut, context


def ramp_simulator(theta0, theta1, duration, params=None):
    """theta(t) linear from theta0 at t = 0 to theta1 at t = duration."""
    builder = DiagramBuilder()
    points = np.stack([np.asarray(theta0, float), np.asarray(theta1, float)], axis=1)
    source = builder.AddSystem(
        TrajectorySource(PiecewisePolynomial.FirstOrderHold([0.0, duration], points))
    )
    dut = builder.AddSystem(QuadratureEncoder(params))
    builder.Connect(source.get_output_port(), dut.get_input_port())
    simulator = Simulator(builder.Build())
    return dut, simulator, dut.GetMyContextFromRoot(simulator.get_mutable_context())


def out(dut, context, name):
    return dut.GetOutputPort(name).Eval(context).copy()


def advance(simulator, t):
    """Runs through the read at k T, the read instant nearest t (not past the next); returns
    k T."""
    k = round(t / T)
    simulator.AdvanceTo((k + 0.5) * T)
    return k * T


def test_ports():
    dut = QuadratureEncoder()
    assert dut.num_input_ports() == 1 and dut.get_input_port().get_name() == "theta"
    assert dut.get_input_port().size() == N
    names = [dut.get_output_port(i).get_name() for i in range(dut.num_output_ports())]
    assert names == ["counts", "theta_measured", "homed", "valid"]
    assert all(dut.get_output_port(i).size() == N for i in range(4))
    assert not dut.HasAnyDirectFeedthrough()
    np.testing.assert_allclose(dut.kappa, KAPPA, rtol=1e-15)


def test_counts_known_answer():
    # 0.1 rad: macro 1e6 / (2 pi) * 0.1 = 15915.49 -> 15915; wrist 6366.2 -> 6366;
    # micro 40000 / (2 pi) * 0.1 = 636.62 -> 637 (nearest count, edges at half counts).
    dut, context = fixed(np.full(N, 0.1))
    np.testing.assert_array_equal(out(dut, context, "counts"), [15915] * 3 + [6366] * 2 + [637] * 3)
    measured = out(dut, context, "theta_measured")
    assert np.all(np.abs(measured - 0.1) <= 0.5 / KAPPA)
    np.testing.assert_array_equal(out(dut, context, "valid"), np.ones(N))


def test_wrap_at_24_bit_boundary():
    # Two's complement: count 2^23 - 1 is the top; 2^23 reads -2^23; -2^23 - 1 reads 2^23 - 1.
    top = 2**23
    theta = np.array([(top - 1 + 0.2), (top + 0.2), (-top - 1 + 0.2), 0, 0, 0, 0, 0]) / KAPPA[0]
    dut, context = fixed(theta)
    np.testing.assert_array_equal(out(dut, context, "counts")[:3], [top - 1, -top, top - 1])


@settings(max_examples=60, deadline=None)
@given(
    bits=st.integers(min_value=2, max_value=16),
    theta=st.floats(min_value=-3.0, max_value=3.0, allow_nan=False),
)
def test_register_is_count_modulo_2_to_the_bits(bits, theta):
    dut, context = fixed(np.full(N, theta), EncoderParams(position_bits=bits))
    counts = out(dut, context, "counts")
    absolute = np.floor(KAPPA * theta + 0.5)
    assert np.all(counts >= -(2 ** (bits - 1))) and np.all(counts < 2 ** (bits - 1))
    np.testing.assert_array_equal(np.mod(counts - absolute, 2**bits), np.zeros(N))


def test_homing_at_index():
    # Channel 0 starts at 0.0123 rad unhomed and moves at 1 rad/s through the index at 0.0505.
    index = [0.0505] + [10.0] * 7
    params = EncoderParams(already_homed=False, index_angle=index)
    theta0 = np.full(N, 0.0123)
    dut, simulator, context = ramp_simulator(theta0, theta0 + 0.1, 0.1, params)
    simulator.Initialize()
    assert out(dut, context, "homed")[0] == 0.0 and out(dut, context, "valid")[0] == 0.0
    t = advance(simulator, 0.030)  # theta = 0.0423 at the last read (before the index)
    theta = 0.0123 + t
    relative = np.floor(KAPPA[0] * theta + 0.5) - np.floor(KAPPA[0] * 0.0123 + 0.5)
    assert out(dut, context, "counts")[0] == relative
    assert out(dut, context, "homed")[0] == 0.0
    t = advance(simulator, 0.039)  # theta = 0.0513 > index, passed at t = 0.0382
    theta = 0.0123 + t
    assert t > 0.0382
    assert out(dut, context, "homed")[0] == 1.0 and out(dut, context, "valid")[0] == 1.0
    assert out(dut, context, "counts")[0] == np.floor(KAPPA[0] * theta + 0.5)
    assert abs(out(dut, context, "theta_measured")[0] - theta) <= 0.5 / KAPPA[0]
    assert np.all(out(dut, context, "homed")[1:] == 0.0)


def test_dropout_freezes_flags_and_rehoming_clears():
    params = EncoderParams(
        index_angle=[0.0] * 2 + [0.0805] + [0.0] * 5,
        dropouts=[EncoderDropout(channel=2, start=0.02, end=0.04)],
    )
    theta0 = np.full(N, 0.0123)
    dut, simulator, context = ramp_simulator(theta0, theta0 + 0.1, 0.1, params)
    t_last = advance(simulator, 0.02 - T)  # the last read before the dropout at 0.02
    frozen = out(dut, context, "counts")[2]
    held = out(dut, context, "theta_measured")[2]
    advance(simulator, 0.030)
    assert out(dut, context, "counts")[2] == frozen
    assert out(dut, context, "theta_measured")[2] == held
    assert out(dut, context, "valid")[2] == 0.0
    t = advance(simulator, 0.050)  # signal back at 0.04; register resumes from the frozen value
    theta = 0.0123 + t
    a_back = np.floor(KAPPA[2] * (0.0123 + 0.040) + 0.5)  # first read with signal again
    expected = frozen + np.floor(KAPPA[2] * theta + 0.5) - a_back
    assert frozen == np.floor(KAPPA[2] * (0.0123 + t_last) + 0.5)
    assert out(dut, context, "counts")[2] == expected
    assert out(dut, context, "valid")[2] == 0.0 and out(dut, context, "theta_measured")[2] == held
    t = advance(simulator, 0.070)  # index at 0.0805 passed at t = 0.0682: absolute again
    theta = 0.0123 + t
    assert out(dut, context, "valid")[2] == 1.0
    assert out(dut, context, "counts")[2] == np.floor(KAPPA[2] * theta + 0.5)
    assert np.all(out(dut, context, "valid")[[0, 1, 3, 4, 5, 6, 7]] == 1.0)


def test_glitch_adds_counts_and_flags():
    params = EncoderParams(glitches=[EncoderGlitch(channel=1, time=0.0302, counts=5)])
    theta0 = np.full(N, 0.0123)
    dut, simulator, context = ramp_simulator(theta0, theta0 + 0.1, 0.1, params)
    t = advance(simulator, math.ceil(0.0302 / T) * T)  # the first read after the glitch
    theta = 0.0123 + t
    assert out(dut, context, "counts")[1] == np.floor(KAPPA[1] * theta + 0.5) + 5
    assert out(dut, context, "valid")[1] == 0.0
    assert out(dut, context, "valid")[0] == 1.0


@settings(max_examples=30, deadline=None)
@given(channels=st.lists(st.integers(0, N - 1), min_size=1, max_size=N, unique=True))
def test_nan_never_passes(channels):
    theta0 = np.full(N, 0.2)
    dut, simulator, context = ramp_simulator(theta0, theta0, 1.0)
    simulator.AdvanceTo(2.5 * T)
    held = out(dut, context, "theta_measured")
    bad = theta0.copy()
    bad[channels] = np.nan
    dut.get_input_port().FixValue(context, bad)
    simulator.AdvanceTo(5.5 * T)
    for name in ("counts", "theta_measured", "homed", "valid"):
        assert np.all(np.isfinite(out(dut, context, name)))
    valid = out(dut, context, "valid")
    assert np.all(valid[channels] == 0.0)
    np.testing.assert_array_equal(out(dut, context, "theta_measured"), held)


@pytest.mark.parametrize(
    "field, value, pattern",
    [
        ("line_count", [0.0] * N, "line_count"),
        ("line_count", [-1000.0] * N, "line_count"),
        ("sample_period", 0.0, "sample_period"),
        ("sample_period", -1e-3, "sample_period"),
        ("position_bits", 0, "position_bits"),
        ("position_bits", 33, "position_bits"),
        ("decoding", 3, "decoding"),
    ],
)
def test_bad_parameters(field, value, pattern):
    with pytest.raises(ValueError, match=pattern):
        QuadratureEncoder(EncoderParams(**{field: value}))


def test_bad_gear_ratio():
    with pytest.raises(ValueError, match="gear_ratio"):
        QuadratureEncoder(gear_ratio=[0.0] * N)


def test_default_register_never_wraps_inside_joint_limits():
    from mm_drake.params import MacroParams

    macro = MacroParams()
    reach = np.array(
        [max(abs(lo), abs(hi)) for lo, hi in zip(macro.lower_limit, macro.upper_limit, strict=True)]
        + [2 * math.pi] * 3  # the micro's limited-angle arms turn far less than a revolution
    )
    assert np.all(KAPPA * reach < 2**23)
