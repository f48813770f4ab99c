"""The true external wrench on the tool: what the micro's strain gauges respond to."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import Value
from pydrake.multibody.plant import ContactResults, MultibodyPlant
from pydrake.multibody.tree import RigidBody
from pydrake.systems.framework import BasicVector, Context, LeafSystem, ValueProducer

from mm_drake.vec import cross3_floats, mat_t_vec3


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
    Output ports (evaluated on demand and cached on the inputs alone, the contact sums in a
    cache entry both share; the plant is discrete, so they change only at its steps):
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
        self._tip_position, self._micro_position = int(self._tip), int(self._micro)
        self._p_TipPad = np.asarray(p_TipPad, dtype=float)
        self._contact_results = self.DeclareAbstractInputPort(
            "contact_results", Value(ContactResults())
        )
        self._body_poses = self.DeclareAbstractInputPort(
            "body_poses", plant.get_body_poses_output_port().Allocate()
        )
        self._f_disturbance = self.DeclareVectorInputPort("f_disturbance_W", 3)
        # Functions of the inputs only (not of time): evaluated once per change of the plant's
        # outputs, however many samplers read them between two plant steps. The contact sums
        # are a cache entry of their own, so the logger's contact_force_W and the gauges'
        # wrench share one pass over the contacts per plant step.
        contact_ticket = self.input_port_ticket(self._contact_results.get_index())
        self._contact_sums = self.DeclareCacheEntry(
            "contact force and moment about W's origin on the tool, W",
            ValueProducer(allocate=lambda: Value[object](None), calc=self._calc_contact_sums),
            {contact_ticket},
        )
        inputs = {
            self._contact_sums.ticket(),
            self.input_port_ticket(self._body_poses.get_index()),
            self.input_port_ticket(self._f_disturbance.get_index()),
        }
        self.DeclareVectorOutputPort("wrench", 6, self._calc_wrench, prerequisites_of_calc=inputs)
        self.DeclareVectorOutputPort(
            "contact_force_W",
            3,
            self._calc_contact_force,
            prerequisites_of_calc={self._contact_sums.ticket()},
        )

    def _calc_contact_sums(self, context: Context, value) -> None:
        """(sum of contact forces on the tool, their moment about the origin of W), as two
        lists of 3 floats."""
        results = self._contact_results.Eval(context)
        tool = self._tool
        fx = fy = fz = mx = my = mz = 0.0
        for i in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(i)
            if info.bodyB_index() == tool:
                f0, f1, f2 = info.contact_force().tolist()
            elif info.bodyA_index() == tool:
                f0, f1, f2 = (-info.contact_force()).tolist()
            else:
                continue
            p0, p1, p2 = info.contact_point().tolist()
            fx, fy, fz = fx + f0, fy + f1, fz + f2
            mx, my, mz = (
                mx + (p1 * f2 - p2 * f1),
                my + (p2 * f0 - p0 * f2),
                mz + (p0 * f1 - p1 * f0),
            )
        value.set_value(([fx, fy, fz], [mx, my, mz]))

    def _contacts(self, context: Context) -> tuple[list[float], list[float]]:
        """The cached contact sums (``_calc_contact_sums``)."""
        return self._contact_sums.Eval(context)

    def _calc_contact_force(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._contacts(context)[0])

    def _calc_wrench(self, context: Context, output: BasicVector) -> None:
        poses = self._body_poses.Eval(context)
        X_WT = poses[self._tip_position]
        R = poses[self._micro_position].rotation().matrix().tolist()
        p_WT = X_WT.translation().tolist()
        p_WP = X_WT.multiply(self._p_TipPad).tolist()
        f_d = self._f_disturbance.Eval(context).tolist()
        contact_force, contact_moment_Wo = self._contacts(context)
        force = [contact_force[k] + f_d[k] for k in range(3)]
        lever = cross3_floats(p_WT, contact_force)
        pad = cross3_floats([p_WP[k] - p_WT[k] for k in range(3)], f_d)
        moment = [contact_moment_Wo[k] - lever[k] + pad[k] for k in range(3)]
        output.SetFromVector(np.array(mat_t_vec3(R, moment) + mat_t_vec3(R, force)))
