"""The trajectory planner of Figure 9 (compute unit 1)."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from mm_drake.params import validate
from mm_drake.params.planner import PlannerParams
from mm_drake.plan import EquilibriumPlan
from mm_drake.scenario import Scenario


class TrajectoryPlanner(LeafSystem):
    """Samples the task's equilibrium-point plan (``mm_drake.plan``) at the planner rate.

    Every ``period`` seconds (and at t = 0 from the defaults) the outputs take the plan's
    values at the sample time t_k; between samples they hold (a zero-order hold, as the
    planner's unit writes them to global memory once per cycle).

    Output ports (all W frame, SI, from discrete state, no feedthrough):
      x_eq (3) X_0 [m]; xd_eq (3) X_0' [m/s]; xdd_eq (3) X_0'' [m/s^2];
      o_d (3) desired tool axis (unit vector); f_desired (3) nominal force of the surface on
      the tool [N]; phase (1) the plan's phase index (``mm_drake.plan.PHASE_NAMES``);
      Ms (3) [kg], Cs (3) [N*s/m], Ks (3) [N/m] the target impedance per world axis, from
      ``scenario.impedance`` then ``scenario.impedance_schedule`` (piecewise constant).
    """

    _OUTPUTS = (
        ("x_eq", 3),
        ("xd_eq", 3),
        ("xdd_eq", 3),
        ("o_d", 3),
        ("f_desired", 3),
        ("phase", 1),
        ("Ms", 3),
        ("Cs", 3),
        ("Ks", 3),
    )

    def __init__(self, scenario: Scenario, params: PlannerParams | None = None):
        super().__init__()
        validate(scenario)
        self._params = params or PlannerParams()
        validate(self._params, prefix="planner.")
        self.plan = EquilibriumPlan(scenario)
        base = scenario.impedance
        self._schedule = [(0.0, base.mass, base.damping, base.stiffness)] + [
            (p.start_s, p.mass, p.damping, p.stiffness)
            for p in sorted(scenario.impedance_schedule, key=lambda p: p.start_s)
        ]
        initial = self.sample(0.0)
        self._state_index = {}
        for name, size in self._OUTPUTS:
            index = self.DeclareDiscreteState(BasicVector(initial[name]))
            assert len(initial[name]) == size
            self._state_index[name] = index
            self.DeclareStateOutputPort(name, index)
        self.DeclarePeriodicDiscreteUpdateEvent(self._params.period, 0.0, self._update)

    def sample(self, t: float) -> dict[str, np.ndarray]:
        """All outputs at time t, by name."""
        plan = self.plan.evaluate(t)
        _, mass, damping, stiffness = next(
            entry for entry in reversed(self._schedule) if entry[0] <= t
        )
        return dict(
            x_eq=plan.x,
            xd_eq=plan.xd,
            xdd_eq=plan.xdd,
            o_d=plan.o_d,
            f_desired=plan.f_desired,
            phase=np.array([float(plan.phase)]),
            Ms=np.asarray(mass, float),
            Cs=np.asarray(damping, float),
            Ks=np.asarray(stiffness, float),
        )

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        values = self.sample(context.get_time())
        for name, index in self._state_index.items():
            discrete_state.set_value(index, values[name])
