"""The trajectory planner of Figure 9 (the compute unit of §4.0 "used for a trajectory
planner")."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from mm_drake.layouts import PLANNER_TARGETS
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
      targets (18, PLANNER_TARGETS): X_0 [m], X_0' [m/s], X_0'' [m/s^2] and the target
        impedance M_s [kg], C_s [N*s/m], K_s [N/m] per world axis in force at t_k
        (``EquilibriumPlan.impedance``: ``scenario.impedance`` then
        ``scenario.impedance_schedule``, piecewise constant; the same K_s the plan's X_0 is
        computed with);
      o_d (3) desired tool axis (unit vector); f_desired (3) nominal force of the surface on
      the tool [N]; phase (1) the plan's phase index (``mm_drake.plan.PHASE_NAMES``).
    Computed output ports, the fields of targets for loggers and users: x_eq, xd_eq, xdd_eq,
      Ms, Cs, Ks (3 each).

    ``plan``: an ``EquilibriumPlan`` (or subclass) to sample instead of the scenario's own.
    """

    _STATES = (("targets", PLANNER_TARGETS.size), ("o_d", 3), ("f_desired", 3), ("phase", 1))

    def __init__(
        self,
        scenario: Scenario,
        params: PlannerParams | None = None,
        plan: EquilibriumPlan | None = None,
    ):
        super().__init__()
        validate(scenario)
        self._params = params or PlannerParams()
        validate(self._params, prefix="planner.")
        self.plan = EquilibriumPlan(scenario) if plan is None else plan
        self._x_eq, self._xd_eq, self._xdd_eq, self._ms, self._cs, self._ks = (
            PLANNER_TARGETS.slice(name) for name in ("x_eq", "xd_eq", "xdd_eq", "Ms", "Cs", "Ks")
        )
        initial = self.sample(0.0)
        self._state_index = {}
        for name, _ in self._STATES:
            index = self.DeclareDiscreteState(BasicVector(initial[name]))
            self._state_index[name] = index
            self.DeclareStateOutputPort(name, index)
        self._indices = tuple(self._state_index.values())
        targets = self._state_index["targets"]
        for field in PLANNER_TARGETS.names:
            self.DeclareVectorOutputPort(
                field,
                PLANNER_TARGETS.field_size(field),
                self._target_field(targets, PLANNER_TARGETS.slice(field)),
                {self.discrete_state_ticket(targets)},
            )
        self.DeclarePeriodicDiscreteUpdateEvent(self._params.period, 0.0, self._update)

    def _target_field(self, index, field: slice):
        def calc(context: Context, output: BasicVector) -> None:
            output.SetFromVector(context.get_discrete_state(index).get_value()[field])

        return calc

    def sample(self, t: float) -> dict[str, np.ndarray]:
        """The state vectors at time t, by name (targets, o_d, f_desired, phase)."""
        plan = self.plan.evaluate(t)
        dtype = np.asarray(plan.x).dtype
        values = {name: np.empty(size, dtype=dtype) for name, size in self._STATES}
        self._write(plan, self.plan.impedance(t), *values.values())
        return values

    def _write(self, plan, impedance, targets, o_d, f_desired, phase) -> None:
        """Writes one plan sample and its impedance (M_s, C_s, K_s) into the state vectors."""
        targets[self._x_eq] = plan.x
        targets[self._xd_eq] = plan.xd
        targets[self._xdd_eq] = plan.xdd
        targets[self._ms], targets[self._cs], targets[self._ks] = impedance
        o_d[:] = plan.o_d
        f_desired[:] = plan.f_desired
        phase[0] = float(plan.phase)

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        t = context.get_time()
        self._write(
            self.plan.evaluate(t),
            self.plan.impedance(t),
            *(discrete_state.get_mutable_value(index) for index in self._indices),
        )
