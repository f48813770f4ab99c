"""A compute unit's overrun as the receivers of its messages see it (``ComputeConfig.overruns``).

A unit that overruns completes none of its tasks: every message it posts (mailbox words, D/A
writes) keeps the last value it had before the stall. ``build_diagram`` puts one
:class:`MessageFreeze` on every message whose sender task the partition places on an overrunning
unit (``mm_drake.compute.task_graph``: the tasks, their messages and their periods;
``ComputeConfig.assignment``: the units), on the sender's side of the wire, before any latency
hold. With no overrun configured nothing is inserted.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from mm_drake.params.compute import ComputeConfig, UnitOverrun

_EPSILON = 1e-9  # relative; keeps a window edge on a tick when it lies there up to rounding


def overrun_units(config: ComputeConfig) -> dict[str, list[UnitOverrun]]:
    """Unit name -> its overrun windows (only the units that have one)."""
    units: dict[str, list[UnitOverrun]] = {}
    for overrun in config.overruns:
        units.setdefault(overrun.unit, []).append(overrun)
    return units


def stalled_tasks(config: ComputeConfig) -> dict[str, list[UnitOverrun]]:
    """Task name -> the overrun windows of the unit ``config.assignment`` places it on (only
    the tasks of overrunning units)."""
    units = overrun_units(config)
    return {a.task: units[a.unit] for a in config.assignment if a.unit in units}


class MessageFreeze(LeafSystem):
    """One message of a task on an overrunning unit, as its receivers read it.

    With the sender's period T and an overrun window [start, end), the first job that does not
    complete is the one released at t_f = ceil(start / T) T; the receivers then keep reading
    the value the sender posted at t_f - T until ``end``:

        y(t) = u(t)      outside [t_f, end)
        y(t) = u(t_f-)   on [t_f, end)       (the last posted value, held)

    u(t_f-) is what a discrete update at t_f reads (updates at one instant see the values from
    before it). Outside the windows y is u itself (direct feedthrough, no delay), so a message
    is changed only while its unit is stalled.

    Input port:  u (n) the message as the sender task computes it.
    Output port: y (n) the message as posted (direct feedthrough from u outside the windows).
    Discrete state: the held message (n), sampled every T at offset 0 and at initialization.
    """

    def __init__(self, size: int, period: float, windows: Sequence[UnitOverrun]) -> None:
        """Args:
        size: the message's length n.
        period: the sender task's period T, s.
        windows: the unit's overrun windows (``UnitOverrun``: start, end in s).

        Raises:
          ValueError: for a size < 1, a period <= 0 or no window.
        """
        super().__init__()
        if size < 1 or not period > 0.0 or not windows:
            raise ValueError(
                f"MessageFreeze: size = {size}, period = {period} s, {len(windows)} windows: "
                "needs size >= 1, period > 0 and at least one window"
            )
        self.period = period
        self.windows = [(math.ceil(w.start / period - _EPSILON) * period, w.end) for w in windows]
        """(t_f, end) of each window, s."""
        self._u = self.DeclareVectorInputPort("u", size)
        self._held = self.DeclareDiscreteState(size)
        self.DeclareVectorOutputPort(
            "y",
            size,
            self._output,
            prerequisites_of_calc={
                self.input_port_ticket(self._u.get_index()),
                self.discrete_state_ticket(self._held),
                self.time_ticket(),
            },
        )
        self.DeclareInitializationDiscreteUpdateEvent(self._store)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._store)

    def frozen(self, t: float) -> bool:
        """Whether the message is held at time t (inside some [t_f, end))."""
        margin = _EPSILON * self.period
        return any(first - margin <= t < end for first, end in self.windows)

    def _stalled(self, t: float) -> bool:
        """Inside a window after its first stalled release: the held value must stay."""
        margin = _EPSILON * self.period
        return any(first + margin < t < end for first, end in self.windows)

    def _store(self, context: Context, state: DiscreteValues) -> None:
        if not self._stalled(context.get_time()):
            state.get_mutable_vector(self._held).SetFromVector(self._u.Eval(context))

    def _output(self, context: Context, output: BasicVector) -> None:
        if self.frozen(context.get_time()):
            output.SetFromVector(context.get_discrete_state(self._held).value())
        else:
            output.SetFromVector(self._u.Eval(context))


def freeze_message(builder, name: str, output_port, period: float, windows) -> object:
    """Adds a :class:`MessageFreeze` named ``name`` fed by ``output_port``; returns its output
    port (to wire in place of ``output_port``)."""
    block = builder.AddNamedSystem(name, MessageFreeze(output_port.size(), period, windows))
    builder.Connect(output_port, block.get_input_port())
    return block.get_output_port()


def freeze_input(builder, name: str, input_port, period: float, windows) -> object:
    """Adds a :class:`MessageFreeze` named ``name`` that feeds ``input_port``; returns its input
    port (to wire the message to in place of ``input_port``)."""
    block = builder.AddNamedSystem(name, MessageFreeze(input_port.size(), period, windows))
    builder.Connect(block.get_output_port(), input_port)
    return block.get_input_port()


__all__ = ["MessageFreeze", "freeze_input", "freeze_message", "overrun_units", "stalled_tasks"]
