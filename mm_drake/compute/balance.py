"""A balancing helper: the assignment of tasks to units that minimises the largest utilisation,
with the planner alone on its own unit (paper §4.0 did this by hand).

Exact by depth-first branch and bound over the assignments of the other tasks to the remaining
units. Units are interchangeable when they have the same speed, so a task may only open the
next empty unit (symmetry breaking). The bound: a partial assignment's largest utilisation
counting only the assigned tasks' own execution (mailbox costs can only add load), so a branch
that already reaches the best complete value is cut. Complete assignments are scored with
:func:`mm_drake.compute.partition.evaluate` utilisations, mailbox costs included; ties are broken
by the fewest words crossing units.
"""

import dataclasses

from mm_drake.compute.partition import Task, evaluate, flop_time, messages_of
from mm_drake.params.compute import ComputeConfig, TaskAssignment

PLANNER = "planner"


@dataclasses.dataclass(frozen=True)
class Balance:
    """The balancer's best assignment and its largest utilisation."""

    assignment: list[TaskAssignment]
    max_utilisation: float
    words_crossing: int


def _score(tasks: list[Task], config: ComputeConfig, assignment: dict[str, str], messages):
    trial = dataclasses.replace(
        config, assignment=[TaskAssignment(task=t, unit=u) for t, u in assignment.items()]
    )
    report = evaluate(tasks, trial, messages)
    crossing = sum(
        m.words
        for m in messages_of(tasks, messages)
        if assignment[m.sender] != assignment[m.receiver]
    )
    return report.max_utilisation, crossing, trial.assignment


def balance(
    tasks: list[Task], config: ComputeConfig, units: int | None = None, messages=None
) -> Balance:
    """Best assignment of ``tasks`` onto the first ``units`` units of ``config`` (default all),
    the planner alone on the first unit, with the task graph's messages (or ``messages``).

    Raises:
      ValueError: if fewer than two units are available or there is no planner task.
    """
    count = len(config.units) if units is None else units
    if not 2 <= count <= len(config.units):
        raise ValueError(f"units = {units!r}: must be in [2, {len(config.units)}]")
    names = [t.name for t in tasks]
    if PLANNER not in names:
        raise ValueError(f"balance: no {PLANNER!r} task among {names}")
    unit_names = [u.name for u in config.units[:count]]
    planner_unit, control_units = unit_names[0], unit_names[1:]
    others = sorted(
        (t for t in tasks if t.name != PLANNER),
        key=lambda t: -flop_time(t, config.units[1], config) / t.period,
    )
    loads = {
        t.name: (flop_time(t, config.units[1], config) + t.cost.io_time) / t.period for t in others
    }
    identical = len({(u.peak_mflops, u.efficiency) for u in config.units[1:count]}) == 1
    best: list = [float("inf"), 0, None]
    partial = {PLANNER: planner_unit}
    unit_load = dict.fromkeys(control_units, 0.0)

    def search(index: int, opened: int) -> None:
        if max(unit_load.values()) >= best[0]:
            return
        if index == len(others):
            score = _score(tasks, config, dict(partial), messages)
            if (score[0], score[1]) < (best[0], best[1]):
                best[:] = list(score)
            return
        task = others[index]
        limit = min(opened + 1, len(control_units)) if identical else len(control_units)
        for k in range(limit):
            unit = control_units[k]
            partial[task.name] = unit
            unit_load[unit] += loads[task.name]
            search(index + 1, max(opened, k + 1))
            unit_load[unit] -= loads[task.name]
        del partial[task.name]

    search(0, 0)
    order = {name: k for k, name in enumerate(names)}
    assignment = sorted(best[2], key=lambda a: order[a.task])
    return Balance(assignment, best[0], best[1])
