"""Parameters of the trajectory planner (paper Figure 9; §4.0: "One of the compute units is
used for a trajectory planner")."""

import dataclasses

from mm_drake.params.base import param


@dataclasses.dataclass
class PlannerParams:
    """The planner's sample period."""

    period: float = param(
        2.0e-3,
        unit="s",
        upper=0.1,
        source="assumption: 500 Hz, the rate of the impedance law's position group "
        "(ImpedanceParams.position_rate); the paper gives the planner its own compute unit "
        "(§4.0) but no rate; at the bundled scenarios' speeds (0.04-0.06 m/s sliding, "
        "0.2 m/s in the transfer) a 2 ms step is 0.08-0.4 mm, and the velocity feed-forward "
        "bridges the samples",
    )
