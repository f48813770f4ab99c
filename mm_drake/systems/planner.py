"""The trajectory planner of Figure 9 (the compute unit of §4.0 "used for a trajectory
planner")."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from mm_drake.dynamics.safety_law import (
    MODE_RUN,
    retreat_damping,
    retreat_distance,
    retreat_update,
)
from mm_drake.layouts import PLANNER_TARGETS, RETREAT_STATE, RETREAT_STATE_OFFSET, SAFETY_MODE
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

    Input port safety_mode (1, optional: unconnected means run): the safety monitor's mode
    (``mm_drake.dynamics.safety_law``). Outside run, X_0 steps out along the surface normal
    -o_d by d = |F_des| / k_n + ``safety.retreat_clearance`` (k_n the target stiffness along
    the normal: the impedance spring slack, the pad above the surface); back in run, d returns
    to zero at ``safety.reapproach_speed`` (X_0' carries the ramp's rate), so the force comes
    back as a ramp from zero and the pad re-touches at that speed. Outside run C_s is also
    raised to at least critical damping 2 sqrt(K_s M_s) (``retreat_damping``), so a tool
    released after a pull-off returns to X_0 without overshooting into the surface
    (``retreat_update``; the retreat state, RETREAT_STATE, is a discrete state group).
    Outside run the task also pauses: the plan is sampled at the plan time tau = t - t_paused,
    where t_paused (a discrete state, s) grows by one period at every tick outside run, so X_0
    stops along the path (X_0' = X_0'' = 0 but for the retreat) and the task resumes where it
    paused; a held macro then does not drag the micro to the end of its stroke. Without a fault
    t_paused stays 0 and tau = t.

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
        self._clearance = scenario.safety.retreat_clearance
        self._reapproach_speed = scenario.safety.reapproach_speed
        self._safety_mode = self.DeclareVectorInputPort("safety_mode", SAFETY_MODE.size)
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
        self._retreat = int(self.DeclareDiscreteState(RETREAT_STATE.size))
        self._paused = int(self.DeclareDiscreteState(1))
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
        mode = MODE_RUN
        if self._safety_mode.HasValue(context):
            mode = int(self._safety_mode.Eval(context)[0])
        paused = discrete_state.get_mutable_value(self._paused)
        tau = context.get_time() - paused[0]
        plan, impedance = self.plan.evaluate(tau), self.plan.impedance(tau)
        targets_index, o_d_index, f_desired_index, phase_index = self._indices
        targets = discrete_state.get_mutable_value(targets_index)
        o_d = discrete_state.get_mutable_value(o_d_index)
        f_desired = discrete_state.get_mutable_value(f_desired_index)
        phase = discrete_state.get_mutable_value(phase_index)
        self._write(plan, impedance, targets, o_d, f_desired, phase)
        if mode != MODE_RUN:
            paused[0] += self._params.period
            targets[self._xd_eq] = 0.0
            targets[self._xdd_eq] = 0.0
        retreat = discrete_state.get_mutable_value(self._retreat)
        if mode == MODE_RUN and retreat[RETREAT_STATE_OFFSET] == 0.0:
            return
        distance = retreat_distance(f_desired, o_d, impedance[2], self._clearance)
        retreat_update(mode, self._params.period, distance, self._reapproach_speed, retreat)
        offset, rate = retreat
        targets[self._x_eq] -= offset * o_d
        targets[self._xd_eq] -= rate * o_d
        if mode != MODE_RUN:
            retreat_damping(targets)
