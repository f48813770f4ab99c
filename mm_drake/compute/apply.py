"""Applying a partition to a Drake diagram: the inter-unit latencies as holds on the wires.

On the real machine a message from a task on one unit reaches a task on another unit
``L = R_sender + R_read`` after the sender's release (``mm_drake.compute.partition``). In the
simulation every task is a block sampled at its period whose output changes at its ticks
t_k = k T_s (offset 0), so the hold to insert on the wire is the one that makes the value
computed at t_k visible from t_k + L until t_k+1 + L:

    L < T_s:   ZeroOrderHold(T_s, offset = L)         (samples at t_k + L, after the update)
    L >= T_s:  TransportDelay(L - T_s, T_s)           (samples at t_k, i.e. the value from
                                                       t_k-1, and delays it by L - T_s more)

(``mm_drake.hardware.delay.TransportDelay``; a block sampled at the producer's own instant reads
the value from before its update, one period late.) Messages between tasks on one unit (shared
memory) get no hold, and no receiver's update offset is changed (every task samples at 0).

When a hold cannot be observed. The receiver samples at t = m T_r. Events at one instant are
simultaneous in Drake: a block sampled at t reads its inputs as they were before any update at
t. Direct, the receiver at t reads the sender's output of the last tick before t, the largest
k with k T_s < t; through the hold, the last sample the hold took before t, the largest k with
k T_s + L < t. The two differ only if some tick k T_s lies in [t - L, t), i.e. if
0 < m T_r - k T_s <= L for some whole m, k >= 0. The differences m T_r - k T_s are exactly
the multiples of g = gcd(T_s, T_r) (Bezout on the 1 ns grid; every positive multiple occurs
for some m, k >= 0), the smallest positive one g itself. So the hold changes nothing the
receiver sees iff

    L < g = gcd(T_s, T_r),

and such a hold is not built (``WireDelay.observable`` False): it would only add simulator
instants. A receiver sampled at its sender's rate already sees data one sender period old,
more than any L < T_s.

For the same reason a hold that is built may sample at any L' with n g < L' < (n + 1) g,
n = floor(L / g): the receiver sees tick k iff m T_r - k T_s > L, i.e. (a multiple of g)
>= (n + 1) g, i.e. > L'. The hold samples at the middle, L' = (n + 1/2) g
(``WireDelay.hold_latency``): g/2 away from every receiver instant, so the strict order never
rests on two event times being equal in floating point, and on the grid of g/2, which the
other tasks' instants usually share. ``exact=True`` builds every hold, observable or not, with
the exact L: the reference the tests compare with.

On the simulation's step grid. A hold sampled at t_k + L' = k T_s + (n + 1/2) g is on the
grid of g/2 in exact arithmetic, but Drake computes its event times as offset + j * period in
floating point, which differs by an ulp from the plant's j' * h at about a quarter of them
(measured: the paper's one built hold, T_s = 5 ms, L' = 2.5 ms, added 54 simulator steps per
simulated second, each a step of ~1e-17 s). When the simulation's step h (the plant's) is
given and g/2 is a whole multiple of it, the hold is instead ``DiscreteTimeDelay(h, d)``
sampled at every step, d = L' / h - 1: the receiver at t reads what the delay presented after
its update at t - h, the sample it took at t - h - d h = t - L', i.e. the sender's last tick
before t - L', as above, and every event time is the plant's own j * h (bitwise, the same
period and offset 0). The samples it takes at the sender's ticks never reach a receiver
(t - L' is always half a g away from them). Like the elision above, this relies on the tasks'
instants k T being the plant's instants (k T / h) h bitwise, as Drake computes both (offset 0):
true of the paper's periods (0.5, 1, 2 and 5 ms against h = 0.5 ms) over 600 s, and checked
by the tests.

Every hold that is built starts from its input's initial value: :func:`initialize_holds` (run
by ``MacroMicroDiagram.initialize``) sets its state to what its input reads after the
diagram's initialization events, so until the sender's first sample arrives the receiver sees
what it would see without the hold.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pydrake.systems.framework import (
    Context,
    Diagram,
    DiagramBuilder,
    InputPort,
    LeafSystem,
    OutputPort,
)
from pydrake.systems.primitives import DiscreteTimeDelay, ZeroOrderHold

from mm_drake.compute.partition import PartitionReport
from mm_drake.hardware.delay import TransportDelay

_NS = 1e-9


def common_period(a: float, b: float) -> float:
    """gcd(a, b) on the 1 ns grid, s: the spacing of the instants where a grid of period a
    meets one of period b (and of their differences m b - k a).

    Raises:
      ValueError: if a period is not a positive whole number of nanoseconds.
    """
    ticks = []
    for period in (a, b):
        n = round(period / _NS)
        if n < 1 or abs(n * _NS - period) > 1e-6 * period:
            raise ValueError(f"period {period!r} s: must be a positive whole number of ns")
        ticks.append(n)
    return math.gcd(*ticks) * _NS


@dataclasses.dataclass(frozen=True)
class WireDelay:
    """The hold of one message between units: latency L (s) of a sender sampled at
    ``period`` T_s (s), read by a receiver sampled at ``receiver_period`` T_r (s)."""

    sender: str
    receiver: str
    port: str
    latency: float
    period: float
    receiver_period: float
    step: float | None = None
    """The simulation's step h, s (the plant's), or None: see ``grid_steps``."""

    @property
    def grid(self) -> float:
        """g = gcd(T_s, T_r), s."""
        return common_period(self.period, self.receiver_period)

    @property
    def observable(self) -> bool:
        """Whether the receiver can see the hold at all: L >= g (module docstring)."""
        return self.latency >= self.grid * (1.0 - 1e-9)

    @property
    def hold_latency(self) -> float:
        """L' = (floor(L / g) + 1/2) g, s: the receiver sees what L would show it."""
        g = self.grid
        return (math.floor(self.latency / g + 1e-9) + 0.5) * g

    @property
    def grid_steps(self) -> int | None:
        """d = L' / h - 1 when the hold can sample at every simulation step h (``step`` given
        and g/2 a whole multiple of h, both on the 1 ns grid), else None (module docstring)."""
        if self.step is None:
            return None
        h = round(self.step / _NS)
        if h < 1 or abs(h * _NS - self.step) > 1e-6 * self.step:
            return None
        g = round(self.grid / _NS)
        if g % (2 * h):
            return None
        return round(self.hold_latency / _NS) // h - 1

    def make_system(
        self, size: int, *, exact: bool = False
    ) -> LeafSystem | TransportDelay | DiscreteTimeDelay:
        """The Drake block that delays a ``size``-vector by ``hold_latency`` (or, with
        ``exact``, by the latency itself; module docstring): on the simulation's step grid
        when ``grid_steps`` allows it."""
        steps = None if exact else self.grid_steps
        if steps is not None:
            return DiscreteTimeDelay(self.step, steps, size)
        latency = self.latency if exact else self.hold_latency
        if latency < self.period:
            return ZeroOrderHold(self.period, size, latency)
        return TransportDelay(latency - self.period, self.period, size)


def wire_delays(
    report: PartitionReport, step: float | None = None
) -> dict[tuple[str, str], WireDelay]:
    """(sender task, receiver task) -> WireDelay for every message that crosses units, with
    the simulation's ``step`` (s, or None)."""
    periods = report.periods
    return {
        (c.sender, c.receiver): WireDelay(
            c.sender, c.receiver, c.port, c.latency, periods[c.sender], periods[c.receiver], step
        )
        for c in report.connections
        if c.crosses_units
    }


def connect_with_latency(
    builder: DiagramBuilder,
    report: PartitionReport,
    sender: str,
    receiver: str,
    output_port: OutputPort,
    input_port: InputPort,
    *,
    exact: bool = False,
    step: float | None = None,
) -> LeafSystem | TransportDelay | DiscreteTimeDelay | None:
    """Connects ``output_port`` (of the system running task ``sender``) to ``input_port`` (of
    the system running ``receiver``), through the partition's hold when the two tasks are on
    different units (a named system ``delay_<sender>_<receiver>_<port>``) and the receiver
    can observe it (``WireDelay.observable``), sampled at ``WireDelay.hold_latency`` (at
    every simulation ``step``, s, where ``WireDelay.grid_steps`` allows); with ``exact``,
    through a hold of the exact latency whether observable or not. Returns the hold, or None
    for a direct connection.

    Raises:
      ValueError: if ``sender`` or ``receiver`` is not a task of the report.
    """
    for role, task in (("sender", sender), ("receiver", receiver)):
        if task not in report.assignment:
            raise ValueError(f"{role} = {task!r}: not a task of the partition")
    delay = wire_delays(report, step).get((sender, receiver))
    if delay is None or not (exact or delay.observable):
        builder.Connect(output_port, input_port)
        return None
    name = f"delay_{sender}_{receiver}_{input_port.get_name()}"
    block = builder.AddNamedSystem(name, delay.make_system(output_port.size(), exact=exact))
    builder.Connect(output_port, block.get_input_port())
    builder.Connect(block.get_output_port(), input_port)
    return block


def initialize_holds(diagram: Diagram, holds, root_context: Context) -> None:
    """Sets every hold in ``holds`` (blocks returned by :func:`connect_with_latency`, inside
    ``diagram``) to its input's value after the diagram's initialization events, evaluated on
    a copy of ``root_context`` (whose plant and parameters must already be set). Repeated until
    no hold changes, for holds whose sender reads another hold at initialization."""
    holds = list(holds)
    if not holds:
        return
    for _ in range(len(holds) + 1):
        scratch = root_context.Clone()
        diagram.ExecuteInitializationEvents(scratch)
        changed = False
        for hold in holds:
            value = np.array(hold.get_input_port().Eval(hold.GetMyContextFromRoot(scratch)))
            for leaf in _leaves(hold):
                context = leaf.GetMyMutableContextFromRoot(root_context)
                state = context.get_discrete_state_vector()
                target = np.tile(value, state.size() // value.size)
                if not np.array_equal(state.CopyToVector(), target):
                    context.SetDiscreteState(target)
                    changed = True
        if not changed:
            return


def _leaves(system) -> list:
    if isinstance(system, Diagram):
        return [leaf for child in system.GetSystems() for leaf in _leaves(child)]
    return [system]
