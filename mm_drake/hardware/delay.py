"""A transport delay on any vector signal, built from Drake's sampled primitives."""

from __future__ import annotations

import math

from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import DiscreteTimeDelay, ZeroOrderHold

RELATIVE_TOLERANCE = 1e-9  # a delay within this fraction of a period of a multiple is one


class TransportDelay(Diagram):
    """y(t) = u(t_j - m T) for t in [t_j + r, t_j+1 + r), t_j = j T: a signal sampled every T
    and delayed by d = m T + r (m whole periods, 0 <= r < T).

    Built as ``DiscreteTimeDelay(T, m)`` (m >= 1) or ``ZeroOrderHold(T)`` (m = 0: sampling
    only), followed when r > 0 by ``ZeroOrderHold(T, offset = r)``, which picks up the held
    value at t_j + r. For an input that changes only at the instants t_j (the
    output of a block sampled at period T) the result is exactly that input delayed by d.
    Sampling at the same instant as the block that produces the input reads its value from
    before that block's update (updates at one instant all read the values from before any of
    them), one more period of latency: connect such inputs with d reduced by T, or give the
    producer an offset.

    Input port u (size), output port y (size).
    """

    def __init__(self, delay: float, period: float, size: int) -> None:
        """Args:
        delay: d, s, >= 0.
        period: T, s, > 0: the sampling period of the delayed signal.
        size: length of the vector signal, >= 1.
        """
        super().__init__()
        if not (isinstance(period, int | float) and math.isfinite(period) and period > 0.0):
            raise ValueError(f"delay.period = {period!r}: must be a finite number > 0 s")
        if not (isinstance(delay, int | float) and math.isfinite(delay) and delay >= 0.0):
            raise ValueError(f"delay.delay = {delay!r}: must be a finite number >= 0 s")
        if isinstance(size, bool) or not isinstance(size, int) or size < 1:
            raise ValueError(f"delay.size = {size!r}: must be an integer >= 1")
        steps = math.floor(delay / period + RELATIVE_TOLERANCE)
        remainder = delay - steps * period
        if remainder < RELATIVE_TOLERANCE * period:
            remainder = 0.0
        self.steps = steps
        self.remainder = remainder
        builder = DiagramBuilder()
        if steps >= 1:
            stages = [builder.AddSystem(DiscreteTimeDelay(period, steps, size))]
        else:
            stages = [builder.AddSystem(ZeroOrderHold(period, size))]
        if remainder > 0.0:
            stages.append(builder.AddSystem(ZeroOrderHold(period, size, remainder)))
        for upstream, downstream in zip(stages[:-1], stages[1:], strict=True):
            builder.Connect(upstream.get_output_port(), downstream.get_input_port())
        builder.ExportInput(stages[0].get_input_port(), "u")
        builder.ExportOutput(stages[-1].get_output_port(), "y")
        builder.BuildInto(self)
