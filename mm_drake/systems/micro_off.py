"""The micro's drives switched off: a stand-in micro controller that commands zero torque."""

from __future__ import annotations

from pydrake.systems.framework import LeafSystem


class MicroDrivesOff(LeafSystem):
    """Commands zero torque to the micro's three direct drives (tau = 0, N*m) and reports the
    micro centred (x_i = 0, m): the micro controller of the bandwidth study's macro-only runs
    (the micro's joints locked in the plant: ``mm_drake.studies.bandwidth``) and of its
    passive-micro run (the micro free, its drives off: its own inertia at the tool).

    It has the micro controller's ports (``build_diagram(micro_controller=...)``): input
    micro_sensors (6, read by nothing: it keeps the diagram's wiring); outputs tau (3), x_i (3).
    """

    def __init__(self) -> None:
        super().__init__()
        self.DeclareVectorInputPort("micro_sensors", 6)
        for name in ("tau", "x_i"):
            self.DeclareVectorOutputPort(
                name, 3, lambda context, out: out.SetZero(), {self.nothing_ticket()}
            )
