"""Applying a partition to a Drake diagram: the inter-unit latencies as delays on the wires.

On the real machine a message from a task on one unit reaches a task on another unit
``L = R_sender + R_read`` after the sender's release (``mm_drake.compute.partition``). In the
simulation every task is a block sampled at its period T whose output changes at its ticks
t_j = j T, so the delay to insert on the wire is the one that makes the value computed at t_j
visible from t_j + L until t_j+1 + L:

    L < T:   ZeroOrderHold(T, offset = L)            (samples at t_j + L, after the update)
    L >= T:  TransportDelay(L - T, T)                 (samples at t_j, i.e. the value from
                                                       t_j-1, and delays it by L - T more)

(``mm_drake.hardware.delay.TransportDelay``; DESIGN §8: a block sampled at the producer's own
instant reads the value from before its update, one period late.) A receiver sampled at the
sender's instants then sees the data of the sender's previous tick, as on the real machine when
L < T. Messages between tasks on one unit (shared memory) get no delay. The update offsets of
the receiving tasks are not changed (every system updates at offset 0).

The diagram's wires and the partition's messages (``params.compute._MESSAGES``), as
``build_diagram`` connects them (sender task -> receiver task: ports):

    planner -> impedance_force:        x_eq, xd_eq, xdd_eq, Ms, Cs, Ks
    planner -> macro_trajectory:       xd_eq, xdd_eq
    planner -> macro_ik:               o_d
    macro_state -> impedance_force:    macro_state
    macro_state -> macro_trajectory:   x_a, R_WM
    impedance_force -> macro_trajectory: x_i
    macro_trajectory -> macro_ik:      x_ad, xd_ad
    macro_trajectory -> macro_state:   xdd_ad
    macro_ik -> joint_servos:          q_d, qd_d
    micro_sensor_read -> impedance_force: theta, theta_dot;  adc_read -> impedance_force: f,
    f_valid;  macro_sensor_read -> macro_state / joint_servos: q, q_dot;
    impedance_force -> micro_dac_write / joint_servos -> macro_dac_write: tau
"""

import dataclasses

from pydrake.systems.framework import DiagramBuilder, InputPort, LeafSystem, OutputPort
from pydrake.systems.primitives import ZeroOrderHold

from mm_drake.compute.partition import PartitionReport
from mm_drake.hardware.delay import TransportDelay


@dataclasses.dataclass(frozen=True)
class WireDelay:
    """The delay of one message between units: latency L (s) of a sender sampled at T (s)."""

    sender: str
    receiver: str
    latency: float
    period: float

    def make_system(self, size: int) -> LeafSystem | TransportDelay:
        """The Drake block that delays a ``size``-vector by this latency (module docstring)."""
        if self.latency < self.period:
            return ZeroOrderHold(self.period, size, self.latency)
        return TransportDelay(self.latency - self.period, self.period, size)


def wire_delays(report: PartitionReport) -> dict[tuple[str, str], WireDelay]:
    """(sender task, receiver task) -> WireDelay for every message that crosses units."""
    periods = report.periods
    return {
        (c.sender, c.receiver): WireDelay(c.sender, c.receiver, c.latency, periods[c.sender])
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
) -> LeafSystem | TransportDelay | None:
    """Connects ``output_port`` (of the system running task ``sender``) to ``input_port`` (of
    the system running ``receiver``), through the partition's delay when the two tasks are on
    different units (a named system ``delay_<sender>_<receiver>_<port>``); returns the delay
    block, or None for a direct connection.

    Raises:
      ValueError: if ``sender`` or ``receiver`` is not a task of the report.
    """
    for role, task in (("sender", sender), ("receiver", receiver)):
        if task not in report.assignment:
            raise ValueError(f"{role} = {task!r}: not a task of the partition")
    delay = wire_delays(report).get((sender, receiver))
    if delay is None:
        builder.Connect(output_port, input_port)
        return None
    name = f"delay_{sender}_{receiver}_{input_port.get_name()}"
    block = builder.AddNamedSystem(name, delay.make_system(output_port.size()))
    builder.Connect(output_port, block.get_input_port())
    builder.Connect(block.get_output_port(), input_port)
    return block
