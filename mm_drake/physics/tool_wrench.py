"""The true external wrench on the tool: what the micro's strain gauges respond to."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import Value
from pydrake.multibody.plant import ContactResults, MultibodyPlant
from pydrake.multibody.tree import RigidBody
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from mm_drake.vec import cross3


class ToolWrench(LeafSystem):
    """Sums the contact forces on the tool and the applied disturbance into one wrench.

    With F_c,j the force of contact j on the tool (point pair j, from the plant's contact
    results) at the point p_j, F_d the disturbance force applied at the pad centre p_P and
    p_T the micro tip (origin of the tip carriage), all in W:

        f_W = sum_j F_c,j + F_d                                                  [N]
        m_W = sum_j (p_j - p_T) x F_c,j + (p_P - p_T) x F_d                      [N*m]
        wrench = [R_WM^T m_W; R_WM^T f_W]     (Drake's SpatialForce order, frame M)

    Input ports:
      contact_results (abstract ContactResults) from the plant;
      body_poses (abstract list of RigidTransform) from the plant;
      f_disturbance_W (3) the force pushed onto the pad centre, N.
    Output ports (evaluated on demand and cached on the inputs alone; the plant is discrete, so
    they change only at its steps):
      wrench (6) on the tool about the tip, in M [N*m, N] (the strain gauges' input);
      contact_force_W (3) the force of the work piece on the tool, N (logged).
    """

    def __init__(
        self,
        plant: MultibodyPlant,
        tool_body: RigidBody,
        tip_body: RigidBody,
        micro_body: RigidBody,
        p_TipPad: np.ndarray,
    ):
        """Args:
        plant: the finalized plant.
        tool_body: the body carrying the pad (the spindle).
        tip_body: the tip carriage; its origin is the micro tip.
        micro_body: the body whose frame is M (the micro housing).
        p_TipPad: the pad centre in the tip carriage's frame, m.
        """
        super().__init__()
        self._tool = tool_body.index()
        self._tip = tip_body.index()
        self._micro = micro_body.index()
        self._p_TipPad = np.asarray(p_TipPad, dtype=float)
        self._contact_results = self.DeclareAbstractInputPort(
            "contact_results", Value(ContactResults())
        )
        self._body_poses = self.DeclareAbstractInputPort(
            "body_poses", plant.get_body_poses_output_port().Allocate()
        )
        self._f_disturbance = self.DeclareVectorInputPort("f_disturbance_W", 3)
        # Functions of the inputs only (not of time): evaluated once per change of the plant's
        # outputs, however many samplers read them between two plant steps.
        inputs = {
            self.input_port_ticket(port.get_index())
            for port in (self._contact_results, self._body_poses, self._f_disturbance)
        }
        self.DeclareVectorOutputPort("wrench", 6, self._calc_wrench, prerequisites_of_calc=inputs)
        self.DeclareVectorOutputPort(
            "contact_force_W",
            3,
            self._calc_contact_force,
            prerequisites_of_calc={self.input_port_ticket(self._contact_results.get_index())},
        )

    def _contacts(self, context: Context) -> tuple[np.ndarray, np.ndarray]:
        """(sum of contact forces on the tool, their moment about the origin of W)."""
        results = self._contact_results.Eval(context)
        force, moment = np.zeros(3), np.zeros(3)
        for i in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(i)
            if info.bodyB_index() == self._tool:
                f = info.contact_force()
            elif info.bodyA_index() == self._tool:
                f = -info.contact_force()
            else:
                continue
            force += f
            moment += cross3(info.contact_point(), f)
        return force, moment

    def _calc_contact_force(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._contacts(context)[0])

    def _calc_wrench(self, context: Context, output: BasicVector) -> None:
        poses = self._body_poses.Eval(context)
        X_WT = poses[int(self._tip)]
        R_WM = poses[int(self._micro)].rotation().matrix()
        p_WT = X_WT.translation()
        p_WP = X_WT.multiply(self._p_TipPad)
        f_d = self._f_disturbance.Eval(context)
        contact_force, contact_moment_Wo = self._contacts(context)
        force = contact_force + f_d
        moment = contact_moment_Wo - cross3(p_WT, contact_force) + cross3(p_WP - p_WT, f_d)
        output.SetFromVector(np.concatenate([R_WM.T @ moment, R_WM.T @ force]))
