"""An external force pushed onto the tool (a disturbance), as the plant's applied force."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import Value
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.multibody.tree import RigidBody
from pydrake.systems.framework import Context, LeafSystem


class ToolForce(LeafSystem):
    """Applies f_W at the pad centre of the tool body: the plant's applied_spatial_force.

    Input port:  f_disturbance_W (3) force on the tool, W frame, N.
    Output port: applied_force (abstract list of one ExternallyAppliedSpatialForce) with
      F_Bq_W = [0; f_W] at p_BoBq_B = the pad centre in the tool body's frame.
    """

    def __init__(self, tool_body: RigidBody, p_ToolPad: np.ndarray):
        super().__init__()
        self._body = tool_body.index()
        self._p = np.asarray(p_ToolPad, dtype=float)
        self._f = self.DeclareVectorInputPort("f_disturbance_W", 3)
        # Depends on the input only (not on time). Drake's sources declare their outputs on
        # every source (time included), so the port is still recomputed at each step; the
        # list built for the last input value is reused (a cache of a pure function of f_W).
        self._last: tuple[bytes | None, list[ExternallyAppliedSpatialForce]] = (None, [])
        self.DeclareAbstractOutputPort(
            "applied_force",
            lambda: Value[list[ExternallyAppliedSpatialForce]]([]),
            self._calc,
            prerequisites_of_calc={self.input_port_ticket(self._f.get_index())},
        )

    def _calc(self, context: Context, output) -> None:
        f_W = self._f.Eval(context)
        key = f_W.tobytes()
        last_key, forces = self._last
        if key != last_key:
            force = ExternallyAppliedSpatialForce()
            force.body_index = self._body
            force.p_BoBq_B = self._p
            force.F_Bq_W = SpatialForce(np.zeros(3), f_W)
            forces = [force]
            self._last = (key, forces)  # one assignment: a consistent pair for any reader
        output.set_value(forces)
