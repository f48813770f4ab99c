"""Parameters of the trajectory planner (paper Figure 9, compute unit 1)."""

import dataclasses

from mm_drake.params.base import param


@dataclasses.dataclass
class PlannerParams:
    """The planner's sample period: the slowest level of Figure 11's update hierarchy."""

    period: float = param(
        2.0e-3,
        unit="s",
        upper=0.1,
        source="assumption: 500 Hz, slower than the impedance law's position group (Figure 11 "
        "puts the planner at the top of the hierarchy); X_0 moves at most 0.1 m/s, so a 2 ms "
        "step is 0.2 mm, and the velocity feed-forward bridges the samples",
    )
