"""VelocityEstimator: both modes, the threshold, quantisation and latency in closed form."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from mm_drake.hardware.velocity_estimator import VelocityEstimator
from mm_drake.params import EncoderDropout, EncoderGlitch, EncoderParams, VelocityParams

N = 8
KAPPA = np.array([4000 * 250] * 3 + [4000 * 100] * 2 + [40000] * 3) / (2 * math.pi)
F = VelocityParams().timer_clock  # Hz
T = VelocityParams().sample_period  # read period, s
P_MAX = 1023  # 10-bit period register
THRESHOLD = VelocityParams().threshold  # ticks


def simulator_for(breaks, points, velocity=None, encoder=None):
    builder = DiagramBuilder()
    source = builder.AddSystem(
        TrajectorySource(PiecewisePolynomial.FirstOrderHold(breaks, np.asarray(points, float)))
    )
    dut = builder.AddSystem(VelocityEstimator(velocity, encoder))
    builder.Connect(source.get_output_port(), dut.get_input_port())
    simulator = Simulator(builder.Build())
    return dut, simulator, dut.GetMyContextFromRoot(simulator.get_mutable_context())


def read(dut, context):
    return [dut.GetOutputPort(n).Eval(context).copy() for n in ("theta_dot", "mode", "valid")]


def expected_constant(theta0, v, kappa, t_k):
    """The hardware's reading at t_k for theta = theta0 + v t, from the edge times in closed
    form: count edges at theta = (m + 1/2) / kappa, i.e. t_m = ((m + 1/2) / kappa - theta0) / v.
    Returns (theta_dot, mode)."""
    count = lambda t: math.floor(kappa * (theta0 + v * t) + 0.5)  # noqa: E731
    if v == 0.0:
        return 0.0, 1.0
    edges = []
    lo, hi = sorted([count(0.0), count(t_k)])
    for m in range(lo, hi + 1):
        t_m = ((m - 0.5) / kappa - theta0) / v
        if 0.0 < t_m <= t_k:
            edges.append(t_m)
    edges.sort()
    if len(edges) < 2:
        return 0.0, 1.0
    period = min(math.floor(F * edges[-1]) - math.floor(F * edges[-2]), P_MAX)
    if period >= P_MAX or math.floor(F * t_k) - math.floor(F * edges[-1]) >= P_MAX:
        return 0.0, 1.0
    if period >= THRESHOLD:
        return math.copysign(F / (kappa * period), v), 1.0
    n = count(t_k) - count(t_k - T)
    return n / (kappa * T), 0.0


def test_ports():
    dut = VelocityEstimator()
    assert dut.get_input_port().get_name() == "theta" and dut.get_input_port().size() == N
    names = [dut.get_output_port(i).get_name() for i in range(dut.num_output_ports())]
    assert names == ["theta_dot", "mode", "valid"]
    assert all(dut.get_output_port(i).size() == N for i in range(3))
    assert not dut.HasAnyDirectFeedthrough()
    np.testing.assert_allclose(dut.slowest_speed(), F / (KAPPA * P_MAX))


# Speeds spanning stopped, timer and count-difference modes; the theta0 put edges off ticks.
SPEEDS = np.array([2.0e-4, 1.0e-3, -4.0e-3, 0.05, 0.9, 2.0e-3, -0.02, 3.0])
THETA0 = np.array([1.3e-6, 2.1e-6, 0.7e-6, 4.1e-6, 3.3e-6, 1.1e-5, 2.3e-5, 3.7e-5])


def test_constant_velocity_matches_closed_form():
    duration = 0.2
    dut, simulator, context = simulator_for(
        [0.0, duration], np.stack([THETA0, THETA0 + SPEEDS * duration], axis=1)
    )
    modes_seen = set()
    for k in range(1, 150):
        t_k = k * T
        simulator.AdvanceTo(t_k + 0.5 * T)
        theta_dot, mode, valid = read(dut, context)
        assert np.all(valid == 1.0)
        for i in range(N):
            want, want_mode = expected_constant(THETA0[i], SPEEDS[i], KAPPA[i], t_k)
            assert theta_dot[i] == pytest.approx(want, rel=1e-9, abs=1e-12), (k, i)
            assert mode[i] == want_mode, (k, i)
            modes_seen.add((i, mode[i], want == 0.0))
    # Channel 0 is below the slowest measurable speed, channel 4 in count-difference mode.
    assert (0, 1.0, True) in modes_seen and (4, 0.0, False) in modes_seen
    assert (1, 1.0, False) in modes_seen  # timer mode


def test_at_the_threshold():
    # The smallest whole period the timer mode takes, P_on = ceil(threshold) ticks (8 at the
    # default 7.5), on channel 0 (timer mode, exact value); one tick less on channel 1 (count
    # difference: floor or ceil of F T / P_off counts per read).
    p_on = math.ceil(THRESHOLD)
    p_off = p_on - 1
    speeds = np.zeros(N)
    speeds[0] = F / (p_on * KAPPA[0])
    speeds[1] = F / (p_off * KAPPA[1])
    theta0 = np.zeros(N)
    theta0[:2] = 0.5 / KAPPA[:2] + speeds[:2] * 5.0e-6  # edges in the middle of a tick
    duration = 0.05
    dut, simulator, context = simulator_for(
        [0.0, duration], np.stack([theta0, theta0 + speeds * duration], axis=1)
    )
    simulator.AdvanceTo(round(0.02 / T) * T + 0.5 * T)
    theta_dot, mode, _ = read(dut, context)
    assert mode[0] == 1.0 and theta_dot[0] == pytest.approx(speeds[0], rel=1e-12)
    assert mode[1] == 0.0
    assert theta_dot[1] * KAPPA[1] * T == pytest.approx(round(theta_dot[1] * KAPPA[1] * T))
    per_read = F * T / p_off
    assert round(theta_dot[1] * KAPPA[1] * T) in (math.floor(per_read), math.ceil(per_read))


def test_latency_after_a_stop():
    # Channel 5 (micro, 40000 counts/rev) at 0.03 rad/s (a count every 5.2 ms) stops at a
    # sample instant, t = 0.1 s; the timer holds its last period until 1023 ticks after the
    # last edge, then reads 0.
    v = 0.03
    theta0 = np.full(N, 1.1e-5)
    stop = np.full(N, 1.1e-5)
    stop[5] += v * 0.1
    dut, simulator, context = simulator_for([0.0, 0.1, 0.3], np.stack([theta0, stop, stop], 1))
    kappa = KAPPA[5]
    edges = [((m - 0.5) / kappa - theta0[5]) / v for m in range(1, 200)]
    edges = [t for t in edges if 0.0 < t <= 0.1]
    last, before = edges[-1], edges[-2]
    period = math.floor(F * last) - math.floor(F * before)
    moving = F / (kappa * period)
    for k in range(round(0.1 / T), round(0.125 / T)):  # the reads from the stop to 25 ms after
        simulator.AdvanceTo(k * T + 0.5 * T)
        theta_dot = read(dut, context)[0][5]
        if math.floor(F * k * T) - math.floor(F * last) >= P_MAX:
            assert theta_dot == 0.0, k
        else:
            assert theta_dot == pytest.approx(moving, rel=1e-12), k
    # the stale reading outlived the motion: the low-speed latency
    assert last + P_MAX / F > 0.101


@settings(max_examples=40, deadline=None)
@given(
    v=st.floats(min_value=0.002, max_value=1.2) | st.floats(min_value=-1.2, max_value=-0.002),
)
def test_quantisation_bound(v):
    # Timer: |error| <= |v| / P <= |v| / threshold. Count difference: <= 1 / (kappa T).
    speeds = np.zeros(N)
    speeds[0] = v
    theta0 = np.full(N, 1.0e-7)
    dut, simulator, context = simulator_for(
        [0.0, 0.05], np.stack([theta0, theta0 + speeds * 0.05], axis=1)
    )
    bound = max(abs(v) / THRESHOLD, 1.0 / (KAPPA[0] * T))
    for k in range(20, 40):
        simulator.AdvanceTo(k * T + 0.5 * T)
        assert abs(read(dut, context)[0][0] - v) <= bound * (1 + 1e-9)


def test_faults_and_nan_are_flagged_and_held():
    glitch_time = 0.0252  # between two reads for any read period dividing 0.1 ms
    encoder = EncoderParams(
        dropouts=[EncoderDropout(channel=3, start=0.02, end=0.03)],
        glitches=[EncoderGlitch(channel=4, time=glitch_time, counts=7)],
    )
    speeds = np.full(N, 0.01)
    theta0 = np.full(N, 1.0e-6)
    dut, simulator, context = simulator_for(
        [0.0, 0.1], np.stack([theta0, theta0 + speeds * 0.1], axis=1), encoder=encoder
    )
    k_glitch = math.ceil(glitch_time / T)  # the read that sees the glitch
    simulator.AdvanceTo(round(0.02 / T) * T - 0.5 * T)  # the last read before the dropout
    before = read(dut, context)[0]
    simulator.AdvanceTo(k_glitch * T - 0.5 * T)  # in the dropout, before the glitch
    theta_dot, _, valid = read(dut, context)
    assert valid[3] == 0.0 and theta_dot[3] == before[3]
    assert valid[4] == 1.0
    simulator.AdvanceTo(k_glitch * T + 0.5 * T)
    theta_dot, _, valid = read(dut, context)
    assert valid[4] == 0.0 and valid[3] == 0.0
    assert np.all(valid[[0, 1, 2, 5, 6, 7]] == 1.0)
    simulator.AdvanceTo(0.05 + 0.5 * T)
    assert np.all(read(dut, context)[2] == 1.0)


@settings(max_examples=20, deadline=None)
@given(channels=st.lists(st.integers(0, N - 1), min_size=1, max_size=N, unique=True))
def test_nan_never_passes(channels):
    dut = VelocityEstimator()
    context = dut.CreateDefaultContext()
    theta = np.full(N, 0.1)
    dut.get_input_port().FixValue(context, theta)
    simulator = Simulator(dut, context)
    simulator.AdvanceTo(2.5 * T)
    theta[channels] = np.nan
    dut.get_input_port().FixValue(context, theta)
    simulator.AdvanceTo(4.5 * T)
    theta_dot, mode, valid = read(dut, context)
    assert np.all(np.isfinite(theta_dot)) and np.all(np.isfinite(mode))
    assert np.all(valid[channels] == 0.0)


@pytest.mark.parametrize(
    "field, value",
    [
        ("timer_clock", 0.0),
        ("timer_clock", -1.0),
        ("sample_period", 0.0),
        ("velocity_bits", 0),
        ("velocity_bits", 33),
        ("threshold", 2000.0),
    ],
)
def test_bad_parameters(field, value):
    with pytest.raises(ValueError, match=field):
        VelocityEstimator(VelocityParams(**{field: value}))
