"""The partition's latencies applied as delays on the diagram's wires: a signal crossing two
units arrives late by the computed latency."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import DiscreteTimeDelay, ZeroOrderHold

from mm_drake.compute.apply import WireDelay, connect_with_latency, initialize_holds, wire_delays
from mm_drake.compute.costs import TaskCost
from mm_drake.compute.flops import OpCounts
from mm_drake.compute.partition import Task, analyse
from mm_drake.compute.task_graph import Message
from mm_drake.layouts import Layout
from mm_drake.params.compute import ComputeConfig, ComputeUnitConfig, TaskAssignment


class _Ticker(LeafSystem):
    """A sampled producer: output k on [k T, (k + 1) T) (a discrete update at every tick)."""

    def __init__(self, period):
        super().__init__()
        self._period = period
        self._state = self.DeclareDiscreteState(1)
        self.DeclareStateOutputPort("y", self._state)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareInitializationDiscreteUpdateEvent(self._start)

    def _start(self, context, state):
        state.get_mutable_vector(0).SetFromVector([0.0])

    def _update(self, context, state):
        k = round(context.get_time() / self._period)
        state.get_mutable_vector(0).SetFromVector([float(k)])


class _Sink(LeafSystem):
    def __init__(self):
        super().__init__()
        self.DeclareVectorInputPort("u", 1)


def _report():
    # 1 flop-eq = 0.2 us. planner on unit b: 1000 flops = 200 us every 1 ms; the force task on
    # a. Message planner -> force (10 words, 4.8 us written by the planner, read on a by an
    # interrupt of 4.8 us): L = (200 + 4.8) + 4.8 = 209.6 us.
    units = [ComputeUnitConfig(name=n, peak_mflops=10.0, efficiency=0.5) for n in ("a", "b")]
    tasks = [
        Task("planner", 1e-3, TaskCost(OpCounts(add=1000.0), 0.0, "hand")),
        Task("impedance_force", 0.25e-3, TaskCost(OpCounts(add=250.0), 0.0, "hand")),
        Task("macro_ik", 1e-3, TaskCost(OpCounts(add=100.0), 0.0, "hand")),
    ]
    config = ComputeConfig(
        units=units,
        assignment=[
            TaskAssignment(task="planner", unit="b"),
            TaskAssignment(task="impedance_force", unit="a"),
            TaskAssignment(task="macro_ik", unit="b"),
        ],
    )
    messages = [
        Message("planner", "impedance_force", "targets", Layout("m", data=10)),
        Message("planner", "macro_ik", "o_d", Layout("m", data=3)),
    ]
    return analyse(tasks, config, messages)


def test_latency_by_hand_and_same_unit_gets_no_delay():
    delays = wire_delays(_report())
    assert set(delays) == {("planner", "impedance_force")}
    assert delays[("planner", "impedance_force")].latency == pytest.approx(209.6e-6)
    assert delays[("planner", "impedance_force")].period == 1e-3


def _simulate(build, times):
    builder = DiagramBuilder()
    ticker = builder.AddSystem(_Ticker(1e-3))
    sink = builder.AddSystem(_Sink())
    delay = build(builder, ticker.get_output_port(), sink.get_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.Initialize()
    out = []
    for t in times:
        simulator.AdvanceTo(t)
        context = delay.GetMyContextFromRoot(simulator.get_context())
        out.append(delay.get_output_port().Eval(context)[0])
    return np.array(out)


def test_signal_crossing_two_units_is_late_by_the_latency():
    report = _report()
    latency = wire_delays(report)[("planner", "impedance_force")].latency

    def build(builder, output_port, input_port):
        return connect_with_latency(
            builder, report, "planner", "impedance_force", output_port, input_port, exact=True
        )

    ticks = np.arange(1, 6) * 1e-3
    before = _simulate(build, ticks + latency - 20e-6)
    after = _simulate(build, ticks + latency + 20e-6)
    # The value of tick k (= k) appears between t_k + L - 20 us and t_k + L + 20 us.
    np.testing.assert_array_equal(before, np.arange(0, 5))
    np.testing.assert_array_equal(after, np.arange(1, 6))


def test_latency_longer_than_the_period():
    delay = WireDelay("planner", "impedance_force", "targets", 2.5e-3, 1e-3, 0.25e-3)

    def build(builder, output_port, input_port):
        block = builder.AddSystem(delay.make_system(1, exact=True))
        builder.Connect(output_port, block.get_input_port())
        builder.Connect(block.get_output_port(), input_port)
        return block

    ticks = np.arange(1, 5) * 1e-3
    before = _simulate(build, ticks + 2.5e-3 - 20e-6)
    after = _simulate(build, ticks + 2.5e-3 + 20e-6)
    np.testing.assert_array_equal(before, np.arange(0, 4))
    np.testing.assert_array_equal(after, np.arange(1, 5))


def test_direct_connection_on_one_unit_and_unknown_task():
    report = _report()

    def build(builder, output_port, input_port):
        assert (
            connect_with_latency(builder, report, "planner", "macro_ik", output_port, input_port)
            is None
        )
        return None

    builder = DiagramBuilder()
    ticker = builder.AddSystem(_Ticker(1e-3))
    sink = builder.AddSystem(_Sink())
    build(builder, ticker.get_output_port(), sink.get_input_port())
    with pytest.raises(ValueError, match="receiver = 'nobody'"):
        connect_with_latency(
            DiagramBuilder(), report, "planner", "nobody", ticker.get_output_port(), None
        )


class _Recorder(LeafSystem):
    """A receiver sampled at its period T_r (offset 0): its state is the input it last read."""

    def __init__(self, period):
        super().__init__()
        self.DeclareVectorInputPort("u", 1)
        self._state = self.DeclareDiscreteState(1)
        self.DeclareStateOutputPort("y", self._state)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)

    def _update(self, context, state):
        state.get_mutable_vector(0).SetFromVector(self.get_input_port().Eval(context))


class _Source(_Ticker):
    """A _Ticker starting (initialization event) at -1 and then counting its ticks."""

    def _start(self, context, state):
        state.get_mutable_vector(0).SetFromVector([-1.0])


def _received(sender_period, receiver_period, latency, *, exact, horizon, step=None, times=None):
    """What the receiver read at each of its ticks in [0, horizon], through the hold of a
    message of latency L between units (or directly when the hold is elided), built for a
    simulation ``step``; ``times`` (a list) collects the time of every simulator step."""
    tasks = [
        Task("planner", sender_period, TaskCost(OpCounts(), 0.0, "hand")),
        Task("macro_ik", receiver_period, TaskCost(OpCounts(), 0.0, "hand")),
    ]
    config = ComputeConfig(
        units=[ComputeUnitConfig(name=n) for n in ("a", "b")],
        assignment=[
            TaskAssignment(task="planner", unit="a"),
            TaskAssignment(task="macro_ik", unit="b"),
        ],
    )
    messages = [Message("planner", "macro_ik", "o_d", Layout("m", data=1))]
    # The mailbox's write and read (no flops) plus the extra latency that makes L = latency.
    mailbox = analyse(tasks, config, messages).delays[("planner", "macro_ik")]
    config.extra_latency = latency - mailbox
    report = analyse(tasks, config, messages)
    assert report.delays[("planner", "macro_ik")] == pytest.approx(latency, abs=1e-15)
    builder = DiagramBuilder()
    source = builder.AddSystem(_Source(sender_period))
    recorder = builder.AddSystem(_Recorder(receiver_period))
    hold = connect_with_latency(
        builder,
        report,
        "planner",
        "macro_ik",
        source.get_output_port(),
        recorder.get_input_port(),
        exact=exact,
        step=step,
    )
    diagram = builder.Build()
    simulator = Simulator(diagram)
    if times is not None:
        simulator.set_monitor(lambda context: times.append(context.get_time()))
    context = simulator.get_mutable_context()
    initialize_holds(diagram, [] if hold is None else [hold], context)
    simulator.Initialize()
    seen = []
    for m in range(round(horizon / receiver_period) + 1):
        simulator.AdvanceTo(m * receiver_period + 1e-7)
        seen.append(recorder.get_output_port().Eval(recorder.GetMyContextFromRoot(context))[0])
    return hold, np.array(seen)


@pytest.mark.parametrize(
    "sender_period, receiver_period, latency",
    [
        (2e-3, 0.5e-3, 0.4e-3),  # g = 0.5 ms
        (0.5e-3, 5e-3, 0.3e-3),  # g = 0.5 ms
        (5e-3, 5e-3, 2.7e-3),  # same rate: g = T
        (2e-3, 5e-3, 0.9e-3),  # g = 1 ms
        (0.75e-3, 1e-3, 0.2e-3),  # g = 0.25 ms
    ],
)
def test_a_hold_below_the_gcd_of_the_periods_is_unobservable_and_not_built(
    sender_period, receiver_period, latency
):
    horizon = 60e-3
    forced, with_hold = _received(
        sender_period, receiver_period, latency, exact=True, horizon=horizon
    )
    elided, direct = _received(
        sender_period, receiver_period, latency, exact=False, horizon=horizon
    )
    assert forced is not None and elided is None
    np.testing.assert_array_equal(with_hold, direct)


@pytest.mark.parametrize(
    "sender_period, receiver_period, latency",
    [
        (2e-3, 0.5e-3, 0.5e-3),  # L = g: observable
        (2e-3, 0.5e-3, 1.3e-3),
        (5e-3, 2e-3, 2.7e-3),  # g = 1 ms
        (0.5e-3, 5e-3, 7.2e-3),  # L > T_s: a TransportDelay
        (0.75e-3, 1e-3, 0.3e-3),  # g = 0.25 ms
    ],
)
def test_an_observable_hold_shows_each_sample_exactly_latency_late(
    sender_period, receiver_period, latency
):
    horizon = 60e-3
    hold, seen = _received(sender_period, receiver_period, latency, exact=False, horizon=horizon)
    assert hold is not None
    np.testing.assert_array_equal(seen, _expected(sender_period, receiver_period, latency, seen))
    # The hold samples at the middle of L's gcd interval, and the receiver sees what the
    # exact latency shows it.
    n_s, n_l = round(sender_period * 1e9), round(latency * 1e9)
    g = round(np.gcd(n_s, round(receiver_period * 1e9)))
    assert hold.get_name().startswith("delay_planner_macro_ik")
    assert round(wire_delay_of(sender_period, receiver_period, latency).hold_latency * 1e9) == (
        n_l // g * g + g // 2
    )
    _, exact = _received(sender_period, receiver_period, latency, exact=True, horizon=horizon)
    np.testing.assert_array_equal(seen, exact)


def _expected(sender_period, receiver_period, latency, seen):
    """Independent expectation: at t = m T_r the receiver reads the sender's tick k (value k,
    -1 before the first) with the largest k T_s < t - L; the tick at 0 leaves -1 until the
    next: the source's initial value is what the hold starts from."""
    n_s = round(sender_period * 1e9)
    n_l = round(latency * 1e9)
    expected = []
    for m in range(len(seen)):
        age = round(m * receiver_period * 1e9) - n_l  # t - L in ns
        k = (age - 1) // n_s if age > 0 else -1  # no tick yet: the initial -1
        expected.append(float(k))
    return expected


@pytest.mark.parametrize(
    "sender_period, receiver_period, latency, steps",
    [
        (5e-3, 2e-3, 2.7083e-3, 4),  # the paper's macro_trajectory -> macro_state: L' = 2.5 ms
        (2e-3, 4e-3, 4.5e-3, 9),  # g = 2 ms: L' = 5 ms, beyond T_s
        (5e-3, 5e-3, 6.2e-3, 14),  # same rate: g = T, L' = 7.5 ms
    ],
)
def test_a_hold_on_the_step_grid_samples_at_every_step_and_adds_no_instant(
    sender_period, receiver_period, latency, steps
):
    """Given the simulation's step h (0.5 ms) with g/2 a multiple of it, the hold is a
    DiscreteTimeDelay at h: the receiver sees each sample exactly L late, and the simulator
    meets no instant off the grid of h (no doubled instant an ulp apart)."""
    horizon, h = 60e-3, 0.5e-3
    times = []
    hold, seen = _received(
        sender_period, receiver_period, latency, exact=False, horizon=horizon, step=h, times=times
    )
    assert isinstance(hold, DiscreteTimeDelay)
    assert wire_delay_of(sender_period, receiver_period, latency, h).grid_steps == steps
    np.testing.assert_array_equal(seen, _expected(sender_period, receiver_period, latency, seen))
    # Leave out the steps that end where _received stops to read (0.1 us past a receiver
    # tick); every other step (and the monitor's call at initialization) is on the grid of
    # h, each grid instant once.
    t = np.array(times)
    stops = np.abs((t - 1e-7) / receiver_period - np.round((t - 1e-7) / receiver_period)) < 1e-6
    events = t[~stops]
    np.testing.assert_array_equal(events, np.arange(len(events)) * h)  # from t = 0
    assert len(events) == round(horizon / h) + 1


@pytest.mark.parametrize("period", [0.5e-3, 1e-3, 2e-3, 5e-3])
def test_the_tasks_instants_are_the_plants_bitwise(period):
    """What the holds (and their elision) rest on: a task's k-th instant, computed as Drake
    computes periodic event times (offset 0: k T), is bitwise the plant's (k T / h)-th,
    for the paper's periods against h = 0.5 ms, over 600 s."""
    h = 0.5e-3
    ratio = round(period / h)
    k = np.arange(round(600.0 / period) + 1)
    np.testing.assert_array_equal(k * period, (k * ratio) * h)


def test_no_step_grid_where_half_the_gcd_is_not_a_whole_number_of_steps():
    """g = 0.5 ms and h = 0.5 ms: L' = (n + 1/2) g is between two steps, so the hold stays a
    ZeroOrderHold at its own offset (and shows the same as without a step)."""
    delay = wire_delay_of(2e-3, 0.5e-3, 1.3e-3, 0.5e-3)
    assert delay.grid_steps is None
    assert isinstance(delay.make_system(1), ZeroOrderHold)
    _, seen = _received(2e-3, 0.5e-3, 1.3e-3, exact=False, horizon=20e-3, step=0.5e-3)
    np.testing.assert_array_equal(seen, _expected(2e-3, 0.5e-3, 1.3e-3, seen))


def wire_delay_of(sender_period, receiver_period, latency, step=None):
    return WireDelay("planner", "macro_ik", "o_d", latency, sender_period, receiver_period, step)
