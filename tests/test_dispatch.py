"""pydrake's per-step lookup of a Python DoGetWitnessFunctions, and skipping it
(``mm_drake.dispatch``): counted at the attribute lookup itself, with the simulation's result
and a Python witness function that must keep working checked against closed forms."""

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import (
    BasicVector,
    DiagramBuilder,
    LeafSystem,
    PublishEvent,
    TriggerType,
    WitnessFunctionDirection,
)

from mm_drake.dispatch import WITNESS_OVERRIDE, python_leaf_classes, skip_witness_lookup

PERIOD = 1e-3


def _counting_class():
    """A fresh LeafSystem class (pybind11 caches per class) counting the lookups of
    DoGetWitnessFunctions on its instances; it counts its ticks, and an unrestricted update at
    every tick stands for the plant's step (after which the simulator asks again)."""
    lookups = []

    class Ticker(LeafSystem):
        def __init__(self):
            super().__init__()
            self.DeclareDiscreteState(1)
            self.DeclarePeriodicDiscreteUpdateEvent(PERIOD, 0.0, self._tick)
            self.DeclarePeriodicUnrestrictedUpdateEvent(PERIOD, 0.0, self._nothing)

        def _tick(self, context, state):
            state.get_mutable_vector(0).SetAtIndex(0, context.get_discrete_state(0)[0] + 1.0)

        def _nothing(self, context, state):
            pass

        def __getattribute__(self, name):
            if name == WITNESS_OVERRIDE:
                lookups.append(name)
            return super().__getattribute__(name)

    return Ticker, lookups


def _run(ticker_class, *, skip, duration=0.1):
    builder = DiagramBuilder()
    ticker = builder.AddSystem(ticker_class())
    diagram = builder.Build()
    changed = skip_witness_lookup(diagram) if skip else None
    simulator = Simulator(diagram)
    simulator.Initialize()
    simulator.AdvanceTo(duration)
    ticks = ticker.GetMyContextFromRoot(simulator.get_context()).get_discrete_state(0)[0]
    return changed, ticks


def test_without_it_pydrake_looks_the_override_up_at_every_step_and_with_it_once():
    ticker_class, lookups = _counting_class()
    _, ticks = _run(ticker_class, skip=False)
    assert ticks == 100.0  # 0.1 s at 1 ms
    assert len(lookups) >= 100  # one failing lookup per step, never remembered
    lookups.clear()
    changed, ticks = _run(ticker_class, skip=True)
    assert changed == [ticker_class]
    assert ticks == 100.0
    assert len(lookups) <= 1  # found to be the C++ binding once, then cached by pybind11
    lookups.clear()
    assert _run(ticker_class, skip=True) == ([], 100.0)  # already done: nothing changed
    assert lookups == []


class _Ball(LeafSystem):
    """x' = -1 from x(0) = 0.25 with a Python witness function x (falling through zero) whose
    publish event records the time: the crossing is at t = 0.25 s."""

    def __init__(self):
        super().__init__()
        self.DeclareContinuousState(BasicVector([0.25]))
        self.crossings = []
        self._witness = self.MakeWitnessFunction(
            "x",
            WitnessFunctionDirection.kPositiveThenNonPositive,
            self._x,
            PublishEvent(TriggerType.kWitness, self._record),
        )

    def DoCalcTimeDerivatives(self, context, derivatives):
        derivatives.SetFromVector([-1.0])

    def DoGetWitnessFunctions(self, context):
        return [self._witness]

    def _x(self, context):
        return context.get_continuous_state_vector()[0]

    def _record(self, context, event):
        self.crossings.append(context.get_time())


def test_a_python_witness_function_is_left_alone_and_still_fires():
    builder = DiagramBuilder()
    ball = builder.AddSystem(_Ball())
    diagram = builder.Build()
    assert python_leaf_classes(diagram) == [_Ball]
    assert skip_witness_lookup(diagram) == []
    assert _Ball.DoGetWitnessFunctions.__qualname__ == "_Ball.DoGetWitnessFunctions"
    simulator = Simulator(diagram)
    simulator.get_mutable_context().SetAccuracy(1e-8)  # the witness's isolation needs one
    simulator.Initialize()
    simulator.AdvanceTo(0.5)
    assert len(ball.crossings) == 1
    np.testing.assert_allclose(ball.crossings[0], 0.25, atol=1e-6)
