"""TransportDelay: y(t) = u delayed by m T + r, in closed form for a sampled ramp."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from mm_drake.hardware.delay import TransportDelay

T = 1.0e-3


def delayed_ramp(delay, times):
    """Output of TransportDelay on u(t) = t (size 2: t and -t) at the given times."""
    builder = DiagramBuilder()
    source = builder.AddSystem(
        TrajectorySource(PiecewisePolynomial.FirstOrderHold([0.0, 1.0], [[0.0, 1.0], [0, -1]]))
    )
    dut = builder.AddSystem(TransportDelay(delay, T, 2))
    builder.Connect(source.get_output_port(), dut.GetInputPort("u"))
    simulator = Simulator(builder.Build())
    context = dut.GetMyContextFromRoot(simulator.get_mutable_context())
    values = []
    for t in times:
        simulator.AdvanceTo(t)
        values.append(dut.GetOutputPort("y").Eval(context).copy())
    return dut, np.array(values)


@pytest.mark.parametrize("delay", [0.0, 0.4e-3, 2.0e-3, 3.0e-3 + 3.9e-6, 2.5e-3])
def test_delay_closed_form(delay):
    # Sampled input u_j = u(j T); d = m T + r: y(t) = u((j - m) T) on [j T + r, (j+1) T + r).
    m = math.floor(delay / T + 1e-9)
    r = delay - m * T
    times = np.arange(0.0, 0.02, 0.37e-3) + 1e-7
    dut, values = delayed_ramp(delay, times)
    assert dut.steps == m and dut.remainder == pytest.approx(r if r > 1e-12 else 0.0)
    for t, y in zip(times, values, strict=True):
        j = math.floor((t - r) / T + 1e-9)
        expected = (j - m) * T if j - m >= 0 and t >= r else 0.0
        assert y[0] == pytest.approx(expected, abs=1e-12), t
        assert y[1] == pytest.approx(-expected, abs=1e-12)


@pytest.mark.parametrize(
    "delay, period, size, field",
    [
        (-1e-3, T, 1, "delay"),
        (float("nan"), T, 1, "delay"),
        (1e-3, 0.0, 1, "period"),
        (1e-3, -1e-3, 1, "period"),
        (1e-3, T, 0, "size"),
    ],
)
def test_bad_arguments(delay, period, size, field):
    with pytest.raises(ValueError, match=field):
        TransportDelay(delay, period, size)
