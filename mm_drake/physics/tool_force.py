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
        self.DeclareAbstractOutputPort(
            "applied_force",
            lambda: Value[list[ExternallyAppliedSpatialForce]]([]),
            self._calc,
        )

    def _calc(self, context: Context, output) -> None:
        force = ExternallyAppliedSpatialForce()
        force.body_index = self._body
        force.p_BoBq_B = self._p
        force.F_Bq_W = SpatialForce(np.zeros(3), self._f.Eval(context))
        output.set_value([force])
