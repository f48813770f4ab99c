"""The true external wrench on the tool: what the micro's strain gauges respond to."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import Value
from pydrake.geometry import FramePoseVector
from pydrake.multibody.plant import ContactResults, MultibodyPlant
from pydrake.multibody.tree import RigidBody
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from mm_drake.jit import bind, kernel
from mm_drake.layouts import TOOL_WRENCH, TOOL_WRENCH_CONTACT_FORCE_W, TOOL_WRENCH_WRENCH

CONTACT_SUMS_SIZE = 6
"""[f_W (3), m_Wo (3)]: the summed contact force on the tool and its moment about W's origin."""


@kernel
def add_contact(sums: np.ndarray, force: np.ndarray, point: np.ndarray, sign: float) -> None:
    """Adds the contact force sign * force [N] at ``point`` [m] (both in W) to ``sums``
    ([f_W; m_Wo]): f_W += F, m_Wo += p x F."""
    f0, f1, f2 = sign * force[0], sign * force[1], sign * force[2]
    p0, p1, p2 = point[0], point[1], point[2]
    sums[0] += f0
    sums[1] += f1
    sums[2] += f2
    sums[3] += p1 * f2 - p2 * f1
    sums[4] += p2 * f0 - p0 * f2
    sums[5] += p0 * f1 - p1 * f0


@kernel
def wrench_about_tip(
    sums: np.ndarray,
    X_WT: np.ndarray,
    X_WM: np.ndarray,
    p_TP: np.ndarray,
    f_d: np.ndarray,
    wrench: np.ndarray,
) -> None:
    """The wrench on the tool about the tip T in frame M, [m_M; f_M] (Drake's SpatialForce
    order), from the contact ``sums`` [f_c; m_Wo], the disturbance f_d applied at the pad
    centre P (``p_TP`` in T's frame) and the poses X_WT, X_WM (3 x 4, [R | p]):
    p_WP = p_WT + R_WT p_TP, f = f_c + f_d, m = m_Wo - p_WT x f_c + (p_WP - p_WT) x f_d,
    then R_WM^T m, R_WM^T f [N*m, N]."""
    f0, f1, f2 = sums[0], sums[1], sums[2]
    d0, d1, d2 = f_d[0], f_d[1], f_d[2]
    t0, t1, t2 = X_WT[0, 3], X_WT[1, 3], X_WT[2, 3]
    p_WP = (
        t0 + (X_WT[0, 0] * p_TP[0] + X_WT[0, 1] * p_TP[1] + X_WT[0, 2] * p_TP[2]),
        t1 + (X_WT[1, 0] * p_TP[0] + X_WT[1, 1] * p_TP[1] + X_WT[1, 2] * p_TP[2]),
        t2 + (X_WT[2, 0] * p_TP[0] + X_WT[2, 1] * p_TP[1] + X_WT[2, 2] * p_TP[2]),
    )
    l0, l1, l2 = p_WP[0] - t0, p_WP[1] - t1, p_WP[2] - t2
    force = (f0 + d0, f1 + d1, f2 + d2)
    moment = (
        sums[3] - (t1 * f2 - t2 * f1) + (l1 * d2 - l2 * d1),
        sums[4] - (t2 * f0 - t0 * f2) + (l2 * d0 - l0 * d2),
        sums[5] - (t0 * f1 - t1 * f0) + (l0 * d1 - l1 * d0),
    )
    for k in range(3):
        wrench[k] = X_WM[0, k] * moment[0] + X_WM[1, k] * moment[1] + X_WM[2, k] * moment[2]
        wrench[3 + k] = X_WM[0, k] * force[0] + X_WM[1, k] * force[1] + X_WM[2, k] * force[2]


@kernel
def tool_wrench_message(
    sums: np.ndarray,
    force: np.ndarray,
    point: np.ndarray,
    sign: float,
    X_WT: np.ndarray,
    X_WM: np.ndarray,
    p_TP: np.ndarray,
    f_d: np.ndarray,
    message: np.ndarray,
) -> None:
    """The TOOL_WRENCH ``message``: the last contact on the tool added to the ``sums`` of the
    others (``add_contact`` with ``force``, ``point``, ``sign``; none when ``sign`` is 0), then
    its ``wrench`` by ``wrench_about_tip`` (the other arguments as there) and its
    ``contact_force_W`` f_c [N]. One call a plant step whatever the number of contacts (one, on
    the tasks), so one dispatch from Python. ``sums`` is left zero for the next step's
    contacts (so the caller need not clear it)."""
    if sign != 0.0:
        add_contact(sums, force, point, sign)
    wrench_about_tip(
        sums, X_WT, X_WM, p_TP, f_d, message[TOOL_WRENCH_WRENCH : TOOL_WRENCH_WRENCH + 6]
    )
    for k in range(3):
        message[TOOL_WRENCH_CONTACT_FORCE_W + k] = sums[k]
    for k in range(CONTACT_SUMS_SIZE):
        sums[k] = 0.0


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
      geometry_pose (abstract FramePoseVector) from the plant: the poses X_WT of the tip
        carriage and X_WM of the micro housing, read by their bodies' geometry frames (two
        poses, not a list of every body's pose);
      f_disturbance_W (3) the force pushed onto the pad centre, N.
    Output port (evaluated on demand and cached on the inputs alone; the plant is discrete, so
    it changes only at its steps): tool_wrench (9, ``mm_drake.layouts.TOOL_WRENCH``), one
    message of
      wrench (6) on the tool about the tip, in M [N*m, N] (the strain gauges' input), and
      contact_force_W (3) the force of the work piece on the tool, N (logged),
    so the contacts are read and summed once a plant step for both: the A/D reads the wrench at
    every step and the logger the force at every other, and the station splits the message
    with a C++ Demultiplexer (no Python call per reader). The arithmetic is the kernels
    ``add_contact`` and ``tool_wrench_message`` (``wrench_about_tip``).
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
        # The kernels this system calls at every tick, bound to their compiled code.
        bind(self, "_add_contact", add_contact)
        bind(self, "_tool_wrench_message", tool_wrench_message)
        self._tool = tool_body.index()
        self._tip_frame = plant.GetBodyFrameIdOrThrow(tip_body.index())
        self._micro_frame = plant.GetBodyFrameIdOrThrow(micro_body.index())
        self._p_TipPad = np.asarray(p_TipPad, dtype=float)
        self._contact_results = self.DeclareAbstractInputPort(
            "contact_results", Value(ContactResults())
        )
        self._geometry_pose = self.DeclareAbstractInputPort(
            "geometry_pose", Value(FramePoseVector())
        )
        self._f_disturbance = self.DeclareVectorInputPort("f_disturbance_W", 3)
        # The three input reads of every call, looked up once.
        self._eval_contacts = self._contact_results.Eval
        self._eval_poses = self._geometry_pose.Eval
        self._eval_disturbance = self._f_disturbance.Eval
        # Kernel scratch: zero between calls (the message kernel clears it after use).
        self._sums = np.zeros(CONTACT_SUMS_SIZE)
        self._no_contact = (np.zeros(3), np.zeros(3), 0.0)  # (force, point, sign): none
        # A function of the inputs only (not of time): evaluated once per change of the plant's
        # outputs, however many samplers read it between two plant steps.
        inputs = {
            self.input_port_ticket(self._contact_results.get_index()),
            self.input_port_ticket(self._geometry_pose.get_index()),
            self.input_port_ticket(self._f_disturbance.get_index()),
        }
        self.DeclareVectorOutputPort(
            "tool_wrench", TOOL_WRENCH.size, self._calc_tool_wrench, prerequisites_of_calc=inputs
        )

    def _calc_tool_wrench(self, context: Context, output: BasicVector) -> None:
        # The contacts on the tool: all but the last summed here by ``add_contact``, the last
        # one added by the message kernel itself.
        results = self._eval_contacts(context)
        tool = self._tool
        sums = self._sums
        last = self._no_contact
        for i in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(i)
            if info.bodyA_index() == tool:
                sign = -1.0
            elif info.bodyB_index() == tool:
                sign = 1.0
            else:
                continue
            if last[2] != 0.0:
                self._add_contact(sums, *last)
            last = (info.contact_force(), info.contact_point(), sign)
        poses = self._eval_poses(context)
        X_WT = poses.value(self._tip_frame).GetAsMatrix34()
        X_WM = poses.value(self._micro_frame).GetAsMatrix34()
        self._tool_wrench_message(
            sums,
            *last,
            X_WT,
            X_WM,
            self._p_TipPad,
            self._eval_disturbance(context),
            output.get_mutable_value(),
        )
