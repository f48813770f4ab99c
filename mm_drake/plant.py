"""The robot's MultibodyPlant: the macro arm, the micro welded to its flange, the
spindle tool, the chosen work piece, the micro's closing constraints, flex-bearing springs and
point contact, in a discrete plant with the SAP solver.

The model text is generated from the caller's ``RobotParams`` (``mm_drake.models``), so the
plant always matches the parameters; the committed files in urdf/ are the same text for the
default parameters.

The micro's closed chain (paper §1.1): the tip carriage is carried by three prismatic stages
along x_M, y_M, z_M (translation at constant orientation, the parallel 5-bar), and each of the
three link-length relations

    |Tip - P_k(theta_k)| = L_k,   k = 1, 2, 3                                    [m]

is a Drake distance constraint between the arm end P_k(0) = A_k r_k (fixed on arm k) and the tip
point (origin of the tip carriage). The flex bearings are RevoluteSprings, tau_k = -K_F theta_k
[N*m], with viscous joint damping flex_bearing_damping [N*m*s/rad] from the model file.

Actuation input (``plant.get_actuation_input_port()``, 9 channels, the paper's 9 DAC channels
of §2.0): u = [macro waist, shoulder, elbow, wrist_roll, wrist_pitch, theta_1, theta_2, theta_3,
spindle]. Each u_i is the JOINT-SIDE generalized force (N*m): Drake maps u straight to the
joint, tau = B u, and uses the gear ratio N and rotor inertia I only to add the reflected
inertia N^2 I to the mass matrix (checked by tests/test_plant.py). A motor torque tau_m is
therefore u = N tau_m.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    MultibodyPlant,
    MultibodyPlantConfig,
)
from pydrake.multibody.tree import (
    FixedOffsetFrame,
    Frame,
    JointActuatorIndex,
    ModelInstanceIndex,
    PrismaticJoint,
    RevoluteJoint,
    RevoluteSpring,
    RigidBody,
)
from pydrake.systems.framework import DiagramBuilder

from mm_drake.kinematics.micro_geometry import MicroGeometry
from mm_drake.models import home_configuration, macro_urdf, micro_urdf, workpiece_urdf
from mm_drake.models import macro as macro_model
from mm_drake.models import micro as micro_model
from mm_drake.models.workpieces import BODY as WORKPIECE_BODY
from mm_drake.params import RobotParams, WorkpieceParams, validate

HOME_Q = home_configuration(RobotParams())
"""Macro home configuration (5,) rad for the default parameters: flange pointing straight down
over the work piece centre, pad 5 cm above it (``mm_drake.models.macro.home_configuration``)."""

NO_WORKPIECE = "none"


@dataclasses.dataclass(frozen=True)
class MicroHandles:
    """Handles of one micro manipulator in a plant (see ``add_micro``).

    Frames: M = the housing's body frame (origin at the workspace centre, the tip at theta = 0);
    pad_frame = pad centre on the tip carriage (does not spin, axes of M).
    """

    model: ModelInstanceIndex
    housing: RigidBody
    micro_frame: Frame
    stage_joints: tuple[PrismaticJoint, PrismaticJoint, PrismaticJoint]
    stage_bodies: tuple[RigidBody, RigidBody, RigidBody]
    tip_carriage: RigidBody
    arm_joints: tuple[RevoluteJoint, RevoluteJoint, RevoluteJoint]
    arm_bodies: tuple[RigidBody, RigidBody, RigidBody]
    spindle_joint: RevoluteJoint
    spindle: RigidBody
    pad_frame: Frame
    springs: tuple[RevoluteSpring, RevoluteSpring, RevoluteSpring]
    constraint_ids: tuple
    arm_actuators: tuple[JointActuatorIndex, JointActuatorIndex, JointActuatorIndex]
    spindle_actuator: JointActuatorIndex
    p_ArmEnd: np.ndarray
    """(3, 3): row k is P_k(0) = A_k r_k in arm k's body frame, m."""


@dataclasses.dataclass(frozen=True)
class RobotHandles:
    """Handles of the whole robot returned by ``add_robot``.

    Positions q (nq = 12) and velocities v (nv = 12) of the plant, in Drake's order, which for
    this tree is: the 5 macro joints (waist, shoulder, elbow, wrist_roll, wrist_pitch), then the
    micro's stage_x, stage_y, stage_z, spindle, theta_1, theta_2, theta_3 (q[5:12]). Do not
    hard-code it: use ``macro_q`` / ``theta_q`` / ``stage_q`` / ``spindle_q`` (indices into q) or
    the joints' ``position_start()``.

    Actuation (9): ``actuation_order`` lists the actuator indices in input order; macro j1..j5,
    theta_1..3, spindle. Values are joint-side torques, N*m.
    """

    plant: MultibodyPlant
    scene_graph: object
    params: RobotParams
    macro: ModelInstanceIndex
    micro: ModelInstanceIndex
    workpiece: ModelInstanceIndex | None
    macro_joints: tuple[RevoluteJoint, ...]
    macro_actuators: tuple[JointActuatorIndex, ...]
    flange_frame: Frame
    micro_handles: MicroHandles
    workpiece_body: RigidBody | None

    @property
    def micro_frame(self) -> Frame:
        return self.micro_handles.micro_frame

    @property
    def pad_frame(self) -> Frame:
        return self.micro_handles.pad_frame

    @property
    def tip_carriage(self) -> RigidBody:
        return self.micro_handles.tip_carriage

    @property
    def arm_joints(self) -> tuple[RevoluteJoint, RevoluteJoint, RevoluteJoint]:
        return self.micro_handles.arm_joints

    @property
    def arm_bodies(self) -> tuple[RigidBody, RigidBody, RigidBody]:
        return self.micro_handles.arm_bodies

    @property
    def stage_joints(self) -> tuple[PrismaticJoint, PrismaticJoint, PrismaticJoint]:
        return self.micro_handles.stage_joints

    @property
    def spindle_joint(self) -> RevoluteJoint:
        return self.micro_handles.spindle_joint

    @property
    def actuation_order(self) -> tuple[JointActuatorIndex, ...]:
        micro = self.micro_handles
        return self.macro_actuators + micro.arm_actuators + (micro.spindle_actuator,)

    @property
    def macro_q(self) -> np.ndarray:
        return np.array([j.position_start() for j in self.macro_joints])

    @property
    def theta_q(self) -> np.ndarray:
        return np.array([j.position_start() for j in self.arm_joints])

    @property
    def stage_q(self) -> np.ndarray:
        return np.array([j.position_start() for j in self.stage_joints])

    @property
    def spindle_q(self) -> int:
        return self.spindle_joint.position_start()

    def set_macro_positions(self, plant_context, q: np.ndarray) -> None:
        """Sets the 5 macro joint angles (rad) in ``plant_context``; the micro is untouched."""
        q = np.asarray(q, dtype=float)
        if q.shape != (5,) or not np.all(np.isfinite(q)):
            raise ValueError(f"q: expected 5 finite joint angles (rad), got {q!r}")
        for joint, value in zip(self.macro_joints, q, strict=True):
            joint.set_angle(plant_context, value)


def _actuator(
    plant: MultibodyPlant, joint_name: str, model: ModelInstanceIndex
) -> JointActuatorIndex:
    """The actuator of a joint (the model files name it "<joint>_motor")."""
    return plant.GetJointActuatorByName(f"{joint_name}_motor", model).index()


def _parse(plant: MultibodyPlant, text: str) -> ModelInstanceIndex:
    parser = Parser(plant)
    parser.SetStrictParsing()
    (model,) = parser.AddModelsFromString(text, "urdf")
    return model


def add_micro(
    plant: MultibodyPlant, params: RobotParams, parent_frame: Frame, X_PM: RigidTransform
) -> MicroHandles:
    """Adds the micro manipulator with its spindle, springs and distance constraints to a
    (not yet finalized, discrete SAP) ``plant``, its housing (frame M) welded to
    ``parent_frame`` at X_PM.

    Raises:
      ValueError: for bad parameters (``validate``) or a plant that is finalized or not
        discrete (the distance constraints need the SAP solver).
    """
    validate(params)
    if plant.is_finalized():
        raise ValueError("plant: add_micro needs a plant that is not finalized yet")
    if not plant.time_step() > 0:
        raise ValueError("plant: the micro's distance constraints need a discrete (SAP) plant")
    micro, tool = params.micro, params.tool
    model = _parse(plant, micro_urdf(micro, tool))
    housing = plant.GetBodyByName(micro_model.HOUSING, model)
    plant.WeldFrames(parent_frame, housing.body_frame(), X_PM)
    geometry = MicroGeometry.from_params(micro)

    stage_joints = tuple(plant.GetJointByName(n, model) for n in micro_model.STAGE_JOINTS)
    stage_bodies = tuple(plant.GetBodyByName(n, model) for n in micro_model.STAGE_BODIES)
    arm_joints = tuple(plant.GetJointByName(n, model) for n in micro_model.ARM_JOINTS)
    arm_bodies = tuple(plant.GetBodyByName(n, model) for n in micro_model.ARM_BODIES)
    tip_carriage = stage_bodies[-1]
    p_ArmEnd = np.asarray(micro.arm_length)[:, None] * geometry.r
    springs = tuple(
        plant.AddForceElement(RevoluteSpring(joint, 0.0, stiffness))
        for joint, stiffness in zip(arm_joints, micro.flex_bearing_stiffness, strict=True)
    )
    constraint_ids = tuple(
        plant.AddDistanceConstraint(arm, p_ArmEnd[k], tip_carriage, np.zeros(3), length)
        for k, (arm, length) in enumerate(zip(arm_bodies, micro.link_length, strict=True))
    )
    pad_frame = plant.AddFrame(
        FixedOffsetFrame(
            "pad", tip_carriage.body_frame(), RigidTransform([0.0, 0.0, tool.tool_length])
        )
    )
    return MicroHandles(
        model=model,
        housing=housing,
        micro_frame=housing.body_frame(),
        stage_joints=stage_joints,
        stage_bodies=stage_bodies,
        tip_carriage=tip_carriage,
        arm_joints=arm_joints,
        arm_bodies=arm_bodies,
        spindle_joint=plant.GetJointByName(micro_model.SPINDLE, model),
        spindle=plant.GetBodyByName(micro_model.SPINDLE, model),
        pad_frame=pad_frame,
        springs=springs,
        constraint_ids=constraint_ids,
        arm_actuators=tuple(_actuator(plant, n, model) for n in micro_model.ARM_JOINTS),
        spindle_actuator=_actuator(plant, micro_model.SPINDLE, model),
        p_ArmEnd=p_ArmEnd,
    )


def plant_config(time_step: float) -> MultibodyPlantConfig:
    """Discrete plant, SAP solver with the "similar" contact approximation, point contact.

    All of Drake's SAP approximations ("sap", "similar", "lagged") run the SAP solver, which the
    micro's distance constraints need (TAMSI and continuous integrators refuse them). "similar"
    is chosen because it models the pad's Hunt-Crossley dissipation: with the "sap"
    approximation (which ignores it and uses a relaxation time instead) the pad pressed at 11 N
    on a plate sliding at 50 mm/s with friction 0.3 chattered between 0 and ~20 N from step to
    step (standard deviation 9.8 N, plant alone, arms at constant torque), with "similar" it
    slid at a constant 11.38 N.
    """
    if not (math.isfinite(time_step) and time_step > 0):
        raise ValueError(f"time_step = {time_step!r}: must be a finite number > 0 s")
    return MultibodyPlantConfig(
        time_step=time_step, discrete_contact_approximation="similar", contact_model="point"
    )


def add_robot(
    builder: DiagramBuilder,
    params: RobotParams,
    *,
    time_step: float = 5e-4,
    workpiece: str | None = None,
    finalize: bool = True,
) -> RobotHandles:
    """Adds a MultibodyPlant + SceneGraph holding the whole robot to ``builder``.

    Args:
      builder: the diagram builder.
      params: every mechanical parameter; validated first.
      time_step: the plant's discrete step, s.
      workpiece: one of WorkpieceParams.KINDS, None for params.workpiece.kind, or "none" for no
        work piece.
      finalize: finalize the plant (pass False to add more models or elements first, then call
        ``handles.plant.Finalize()``).

    Raises:
      ValueError: naming the bad parameter or argument.
    """
    validate(params)
    kind = params.workpiece.kind if workpiece is None else workpiece
    if kind != NO_WORKPIECE and kind not in WorkpieceParams.KINDS:
        raise ValueError(
            f"workpiece = {kind!r}: must be one of {WorkpieceParams.KINDS} or {NO_WORKPIECE!r}"
        )
    plant, scene_graph = AddMultibodyPlant(plant_config(time_step), builder)
    macro = _parse(plant, macro_urdf(params.macro))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(macro_model.LINK_NAMES[0], macro))
    flange_frame = plant.GetFrameByName(macro_model.FLANGE, macro)
    micro_handles = add_micro(
        plant, params, flange_frame, RigidTransform([0.0, 0.0, params.micro.flange_to_centre])
    )
    workpiece_model, workpiece_body = None, None
    if kind != NO_WORKPIECE:
        workpiece_model = _parse(plant, workpiece_urdf(params.workpiece, kind))
        workpiece_body = plant.GetBodyByName(WORKPIECE_BODY, workpiece_model)
    macro_joints = tuple(plant.GetJointByName(n, macro) for n in macro_model.JOINT_NAMES)
    if finalize:
        plant.Finalize()
    return RobotHandles(
        plant=plant,
        scene_graph=scene_graph,
        params=params,
        macro=macro,
        micro=micro_handles.model,
        workpiece=workpiece_model,
        macro_joints=macro_joints,
        macro_actuators=tuple(_actuator(plant, n, macro) for n in macro_model.JOINT_NAMES),
        flange_frame=flange_frame,
        micro_handles=micro_handles,
        workpiece_body=workpiece_body,
    )
