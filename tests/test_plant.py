"""The robot plant: structure, actuation semantics, the micro's closed chain, its masses, the
home pose, and passive simulation over every work piece."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Sine

from mm_drake.kinematics import micro_exact
from mm_drake.kinematics.micro_geometry import MicroGeometry
from mm_drake.models.macro import JOINT_NAMES
from mm_drake.params import RobotParams
from mm_drake.plant import HOME_Q, add_micro, add_robot, plant_config

PARAMS = RobotParams()
GEOMETRY = MicroGeometry.from_params(PARAMS.micro)


def _robot(workpiece: str | None = None, time_step: float = 5e-4):
    builder = DiagramBuilder()
    handles = add_robot(builder, PARAMS, time_step=time_step, workpiece=workpiece)
    diagram = builder.Build()
    return handles, diagram


def _micro_on_world(builder: DiagramBuilder | None = None):
    """The micro alone, its housing welded to the world with z_M pointing down (as at home)."""
    builder = builder or DiagramBuilder()
    plant, _ = AddMultibodyPlant(plant_config(5e-4), builder)
    X_WM = RigidTransform(RotationMatrix.MakeYRotation(np.pi), [0.0, 0.0, 1.0])
    micro = add_micro(plant, PARAMS, plant.world_frame(), X_WM)
    plant.Finalize()
    return plant, micro, builder


def test_structure_and_actuation_order():
    handles, _ = _robot()
    plant = handles.plant
    assert plant.is_finalized() and plant.time_step() == 5e-4
    assert plant.num_positions() == 12 and plant.num_velocities() == 12
    assert plant.num_actuators() == 9 and plant.get_actuation_input_port().size() == 9
    expected = [*JOINT_NAMES, "theta_1", "theta_2", "theta_3", "spindle"]
    names = [plant.get_joint_actuator(i).joint().name() for i in handles.actuation_order]
    assert names == expected
    assert [int(i) for i in handles.actuation_order] == list(range(9))
    B = plant.MakeActuationMatrix()
    joints = [*handles.macro_joints, *handles.arm_joints, handles.spindle_joint]
    for column, joint in enumerate(joints):
        assert B[joint.velocity_start(), column] == 1.0 and B[:, column].sum() == 1.0
    np.testing.assert_array_equal(handles.macro_q, range(5))
    np.testing.assert_array_equal(handles.stage_q, [5, 6, 7])
    assert handles.spindle_q == 8
    np.testing.assert_array_equal(handles.theta_q, [9, 10, 11])
    assert plant.num_constraints() == 3
    assert handles.flange_frame.name() == "flange" and handles.pad_frame.name() == "pad"
    assert plant.GetModelInstanceName(handles.workpiece) == "flat_plate"


def test_actuation_input_is_joint_side_torque():
    """One SAP step from rest: the velocity change per unit of u_j is
    dt (M + dt D)^-1 e_j with M including N^2 I (joint-side torque); a motor-side input would
    be N times larger."""
    dt = 5e-4
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(plant_config(dt), builder)
    from pydrake.multibody.parsing import Parser

    from mm_drake.models import macro_urdf

    parser = Parser(plant)
    parser.SetStrictParsing()
    parser.AddModelsFromString(macro_urdf(PARAMS.macro), "urdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base"))
    plant.Finalize()
    diagram = builder.Build()
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, HOME_Q)
    M = plant.CalcMassMatrix(context)
    A = M + dt * np.diag(PARAMS.macro.joint_damping)

    def step(u):
        root = diagram.CreateDefaultContext()
        plant_context = plant.GetMyMutableContextFromRoot(root)
        plant.SetPositions(plant_context, HOME_Q)
        plant.get_actuation_input_port().FixValue(plant_context, u)
        Simulator(diagram, root).AdvanceTo(dt)
        return plant.GetVelocities(plant_context)

    base = step(np.zeros(5))
    for j in range(5):
        u = np.zeros(5)
        u[j] = 10.0
        np.testing.assert_allclose(step(u) - base, dt * np.linalg.solve(A, u), rtol=1e-6)


def test_home_pose_points_the_flange_down_over_the_plate():
    handles, diagram = _robot()
    plant = handles.plant
    context = plant.CreateDefaultContext()
    handles.set_macro_positions(context, HOME_Q)
    X_WF = plant.CalcRelativeTransform(context, plant.world_frame(), handles.flange_frame)
    np.testing.assert_allclose(X_WF.rotation().col(2), [0, 0, -1], atol=1e-9)
    p_WPad = plant.CalcPointsPositions(context, handles.pad_frame, np.zeros(3), plant.world_frame())
    piece, tool = PARAMS.workpiece, PARAMS.tool
    np.testing.assert_allclose(p_WPad[:2, 0], piece.position[:2], atol=1e-9)
    gap = p_WPad[2, 0] - tool.pad_radius - piece.position[2]
    assert gap == pytest.approx(piece.home_clearance, abs=1e-9)
    X_WM = plant.CalcRelativeTransform(context, plant.world_frame(), handles.micro_frame)
    np.testing.assert_allclose(
        X_WM.translation() - X_WF.translation(),
        -PARAMS.micro.flange_to_centre * np.array([0, 0, 1]),
        atol=1e-9,
    )


def test_micro_total_mass_and_arm_inertia():
    plant, micro, _ = _micro_on_world()
    context = plant.CreateDefaultContext()
    assert plant.CalcTotalMass(context, [micro.model]) == pytest.approx(6.3, abs=1e-12)
    for k, arm in enumerate(micro.arm_bodies):
        G = arm.default_spatial_inertia()
        np.testing.assert_allclose(G.get_com(), 0.0, atol=1e-15)
        np.testing.assert_allclose(
            G.CalcRotationalInertia().CopyToFullMatrix3(),
            PARAMS.micro.arm_inertia[k] * np.eye(3),
            rtol=1e-12,
        )
        X_MA = micro.arm_joints[k].frame_on_parent().GetFixedPoseInBodyFrame()
        np.testing.assert_allclose(X_MA.translation(), GEOMETRY.pivot[k], atol=1e-15)


def _tip_task_space_mass(plant: MultibodyPlant, micro, context) -> np.ndarray:
    """(J_tip N (N^T M N)^-1 N^T J_tip^T)^-1 with N a basis of the null space of the distance
    constraints' Jacobian G (rows u_k^T (J_tip - J_Pk)): the tip's task-space inertia on the
    constraint manifold, from the plant's own mass matrix and Jacobians."""
    M = plant.CalcMassMatrix(context)
    M_frame = micro.micro_frame
    J_tip = plant.CalcJacobianTranslationalVelocity(
        context,
        JacobianWrtVariable.kV,
        micro.tip_carriage.body_frame(),
        np.zeros(3),
        M_frame,
        M_frame,
    )
    p_tip = plant.CalcPointsPositions(
        context, micro.tip_carriage.body_frame(), np.zeros(3), M_frame
    )[:, 0]
    rows = []
    for k, arm in enumerate(micro.arm_bodies):
        J_P = plant.CalcJacobianTranslationalVelocity(
            context, JacobianWrtVariable.kV, arm.body_frame(), micro.p_ArmEnd[k], M_frame, M_frame
        )
        p_P = plant.CalcPointsPositions(context, arm.body_frame(), micro.p_ArmEnd[k], M_frame)
        u = (p_tip - p_P[:, 0]) / np.linalg.norm(p_tip - p_P[:, 0])
        rows.append(u @ (J_tip - J_P))
    N = scipy.linalg.null_space(np.array(rows))
    inverse = J_tip @ N @ np.linalg.solve(N.T @ M @ N, N.T @ J_tip.T)
    return np.linalg.inv(inverse)


def test_effective_tip_mass_at_workspace_centre():
    """Closed form at theta = 0 (dTip = A dtheta per axis): m_axis + I_k / A_k^2, where m_axis
    is the mass the stacked stages carry along that axis (MicroParams.tip_mass_per_axis); and
    paper §1: 'the resulting tip inertia is roughly 250 gms' (+/- 20 %)."""
    plant, micro, _ = _micro_on_world()
    context = plant.CreateDefaultContext()
    Lambda = _tip_task_space_mass(plant, micro, context)
    micro_params = PARAMS.micro
    expected = (
        np.asarray(micro_params.tip_mass_per_axis(PARAMS.tool.spindle_mass))
        + np.asarray(micro_params.arm_inertia) / np.asarray(micro_params.arm_length) ** 2
    )
    np.testing.assert_allclose(np.diag(Lambda), expected, rtol=1e-9)
    np.testing.assert_allclose(Lambda - np.diag(np.diag(Lambda)), 0.0, atol=1e-9)
    assert np.all(np.abs(np.diag(Lambda) - 0.250) <= 0.2 * 0.250)


def _drive_micro(torque_fraction: float, time_step: float, samples: int = 100) -> dict:
    """Drives the arms of a world-mounted micro for 1 s with sinusoids of amplitude
    torque_fraction * torque_limit (and the spindle at its torque limit); returns the worst
    link-length error |Tip - P_k| - L_k (m), tip rotation (rad), distance between the simulated
    tip and the exact FK of the simulated theta (m), the arms' range of motion and peak speed."""
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(plant_config(time_step), builder)
    X_WM = RigidTransform(RotationMatrix.MakeYRotation(np.pi), [0.0, 0.0, 1.0])
    micro = add_micro(plant, PARAMS, plant.world_frame(), X_WM)
    plant.Finalize()
    amplitudes = np.append(
        torque_fraction * np.asarray(PARAMS.micro.torque_limit), PARAMS.tool.torque_limit
    )
    source = builder.AddSystem(Sine(amplitudes, [7.0, 11.0, 5.0, 3.0], [0.0, 1.0, 2.0, 0.5]))
    builder.Connect(source.get_output_port(0), plant.get_actuation_input_port())
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyContextFromRoot(context)
    simulator = Simulator(diagram, context)
    link_error, angle, fk_error, thetas, speed = 0.0, 0.0, 0.0, [], 0.0
    frame_M, frame_tip = micro.micro_frame, micro.tip_carriage.body_frame()
    for t in np.linspace(1.0 / samples, 1.0, samples):
        simulator.AdvanceTo(t)
        p_tip = plant.CalcPointsPositions(plant_context, frame_tip, np.zeros(3), frame_M)[:, 0]
        theta = np.array([j.get_angle(plant_context) for j in micro.arm_joints])
        for k, arm in enumerate(micro.arm_bodies):
            p_P = plant.CalcPointsPositions(
                plant_context, arm.body_frame(), micro.p_ArmEnd[k], frame_M
            )[:, 0]
            error = abs(np.linalg.norm(p_tip - p_P) - PARAMS.micro.link_length[k])
            link_error = max(link_error, error)
        R_MTip = plant.CalcRelativeRotationMatrix(plant_context, frame_M, frame_tip)
        angle = max(angle, R_MTip.ToAngleAxis().angle())
        exact = micro_exact.forward_kinematics(GEOMETRY, theta)
        fk_error = max(fk_error, np.linalg.norm(exact - p_tip))
        thetas.append(theta)
        rates = [j.get_angular_rate(plant_context) for j in micro.arm_joints]
        speed = max(speed, np.max(np.abs(rates)))
    assert np.all(np.isfinite(plant.GetPositionsAndVelocities(plant_context)))
    return dict(
        link_error=link_error,
        angle=angle,
        fk_error=fk_error,
        stroke=np.ptp(np.array(thetas), axis=0),
        speed=speed,
    )


def test_micro_constraints_hold_under_bounded_torques(no_drake_warnings):
    """Sinusoidal arm torques of 0.1 torque_limit for 1 s at the default step swing the arms
    from stop to stop at up to about the arm velocity limit: every |Tip - P_k| stays L_k within
    1e-5 m, the tip keeps its orientation within 1e-4 rad, and the simulated tip agrees with the
    exact forward kinematics of the simulated theta (mm_drake.kinematics.micro_exact)."""
    result = _drive_micro(0.1, 5e-4)
    assert np.all(result["stroke"] > 0.5)  # the arms really moved, stop to stop (+/-0.35 rad)
    assert result["speed"] <= PARAMS.micro.arm_velocity_limit
    assert result["link_error"] < 1e-5
    assert result["angle"] < 1e-4
    assert result["fk_error"] < 2e-5


@pytest.mark.slow
def test_micro_constraints_hold_under_full_torque_at_a_fine_step():
    """At the full torque_limit the free micro's arms reach about 37 rad/s (3.7 m/s at the
    tip). SAP enforces the distance constraints at the velocity level, so the length drift per
    step grows like (v dt)^2 / L: 3.4e-5 m at dt = 5e-4 s, 1.1e-5 m at 2.5e-4 s, 2e-6 m at
    1e-4 s (measured). At 1e-4 s the 1e-5 m bound holds for any torque within the limits."""
    result = _drive_micro(1.0, 1e-4)
    assert result["speed"] > 2 * PARAMS.micro.arm_velocity_limit
    assert result["link_error"] < 1e-5
    assert result["angle"] < 1e-4


@pytest.mark.parametrize(
    "workpiece", ["flat_plate", "inclined_plate", "curved_surface", "burr_plate"]
)
def test_robot_simulates_one_second_passively(workpiece, no_drake_warnings):
    """From HOME_Q with no torques the arm sags onto the work piece: contact, limits and the
    micro's constraints together, with no NaN and no warnings."""
    handles, diagram = _robot(workpiece)
    plant = handles.plant
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    handles.set_macro_positions(plant_context, HOME_Q)
    plant.get_actuation_input_port().FixValue(plant_context, np.zeros(9))
    Simulator(diagram, context).AdvanceTo(1.0)
    assert np.all(np.isfinite(plant.GetPositionsAndVelocities(plant_context)))


def test_bad_arguments_raise_value_error():
    with pytest.raises(ValueError, match="workpiece"):
        add_robot(DiagramBuilder(), PARAMS, workpiece="sphere")
    with pytest.raises(ValueError, match="time_step"):
        add_robot(DiagramBuilder(), PARAMS, time_step=-1e-3)
    handles, _ = _robot("none")
    assert handles.workpiece is None
    context = handles.plant.CreateDefaultContext()
    with pytest.raises(ValueError, match="q"):
        handles.set_macro_positions(context, [0.0, np.nan, 0.0, 0.0, 0.0])
    continuous = MultibodyPlant(0.0)
    with pytest.raises(ValueError, match="discrete"):
        add_micro(continuous, PARAMS, continuous.world_frame(), RigidTransform())
    with pytest.raises(ValueError, match="finalized"):
        add_micro(handles.plant, PARAMS, handles.plant.world_frame(), RigidTransform())
