"""The model files in urdf/: generated from the parameters, load in Drake with strict parsing
and in Pinocchio, simulate passively, and Drake and Pinocchio agree on the macro."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import scipy.optimize
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from mm_drake import URDF_DIR
from mm_drake.kinematics.micro_geometry import MicroGeometry
from mm_drake.models import PACKAGE_XML, model_files, package_url, workpiece_urdf
from mm_drake.models.macro import FLANGE, JOINT_NAMES
from mm_drake.models.micro import housing_box, housing_mass
from mm_drake.params import RobotParams
from mm_drake.plant import plant_config

PARAMS = RobotParams()
MODEL_PATHS = sorted(model_files(PARAMS))
ROOT_LINKS = {"macro/macro.urdf": "base", "micro/micro.urdf": "housing"}


@pytest.mark.parametrize("relative_path", MODEL_PATHS)
def test_committed_file_equals_generated(relative_path):
    committed = (URDF_DIR / relative_path).read_text()
    assert committed == model_files(PARAMS)[relative_path], (
        f"urdf/{relative_path} is stale: run `python -m mm_drake.models`"
    )


@pytest.mark.parametrize("relative_path", MODEL_PATHS)
def test_model_loads_strictly_and_simulates_one_second(relative_path, no_drake_warnings):
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(plant_config(5e-4), builder)
    parser = Parser(plant)
    parser.SetStrictParsing()
    parser.package_map().AddPackageXml(str(PACKAGE_XML))
    (model,) = parser.AddModelsFromUrl(package_url(relative_path))
    if relative_path in ROOT_LINKS:
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(ROOT_LINKS[relative_path]))
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    plant.get_actuation_input_port().FixValue(plant_context, np.zeros(plant.num_actuators()))
    plant.SetVelocities(plant_context, np.full(plant.num_velocities(), 0.1))
    Simulator(diagram, context).AdvanceTo(1.0)
    assert context.get_time() == pytest.approx(1.0)
    assert np.all(np.isfinite(plant.GetPositionsAndVelocities(plant_context)))
    assert plant.num_model_instances() == 3 and plant.GetModelInstanceName(model)


def _pinocchio_macro():
    model = pin.buildModelFromUrdf(str(URDF_DIR / "macro" / "macro.urdf"))
    return model, model.createData()


def _drake_macro():
    from pydrake.multibody.plant import MultibodyPlant

    plant = MultibodyPlant(0.0)
    parser = Parser(plant)
    parser.SetStrictParsing()
    parser.AddModels(str(URDF_DIR / "macro" / "macro.urdf"))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base"))
    plant.Finalize()
    return plant, plant.CreateDefaultContext()


def test_macro_joint_order_matches_pinocchio():
    model, _ = _pinocchio_macro()
    plant, _ = _drake_macro()
    assert list(model.names)[1:] == list(JOINT_NAMES)
    assert [
        plant.get_joint(plant.GetJointByName(n).index()).position_start() for n in JOINT_NAMES
    ] == [0, 1, 2, 3, 4]


def _random_configurations(count: int, seed: int) -> np.ndarray:
    macro = PARAMS.macro
    rng = np.random.default_rng(seed)
    return rng.uniform(macro.lower_limit, macro.upper_limit, size=(count, 5))


def test_drake_and_pinocchio_agree_on_flange_pose():
    model, data = _pinocchio_macro()
    plant, context = _drake_macro()
    flange_id = model.getFrameId(FLANGE)
    for q in _random_configurations(25, seed=1):
        pin.framesForwardKinematics(model, data, q)
        X_pin = data.oMf[flange_id]
        plant.SetPositions(context, q)
        X_drake = plant.CalcRelativeTransform(
            context, plant.world_frame(), plant.GetFrameByName(FLANGE)
        )
        np.testing.assert_allclose(X_drake.translation(), X_pin.translation, rtol=0, atol=1e-12)
        np.testing.assert_allclose(X_drake.rotation().matrix(), X_pin.rotation, atol=1e-12)


def test_drake_mass_matrix_is_pinocchios_plus_reflected_rotor_inertia():
    """Drake adds N^2 I_rotor from <drake:gear_ratio>/<drake:rotor_inertia>; Pinocchio ignores
    those tags, so M_drake = M_pinocchio + diag(N^2 I) (compared both ways: Pinocchio without
    armature plus the diagonal by hand, and Pinocchio with armature = N^2 I)."""
    model, data = _pinocchio_macro()
    plant, context = _drake_macro()
    reflected = np.asarray(PARAMS.macro.gear_ratio) ** 2 * np.asarray(PARAMS.macro.rotor_inertia)
    np.testing.assert_allclose(reflected, [7.5, 7.5, 7.5, 0.3, 0.3], rtol=1e-12)
    armed = model.copy()
    armed.armature = reflected
    armed_data = armed.createData()
    for q in _random_configurations(25, seed=2):
        plant.SetPositions(context, q)
        M_drake = plant.CalcMassMatrix(context)
        M_links = pin.crba(model, data, q)
        M_links = np.triu(M_links) + np.triu(M_links, 1).T
        M_armed = pin.crba(armed, armed_data, q)
        M_armed = np.triu(M_armed) + np.triu(M_armed, 1).T
        scale = np.linalg.norm(M_drake)
        assert np.linalg.norm(M_drake - np.diag(reflected) - M_links) / scale < 1e-9
        assert np.linalg.norm(M_drake - M_armed) / scale < 1e-9


def test_drake_and_pinocchio_agree_on_gravity_torque():
    model, data = _pinocchio_macro()
    plant, context = _drake_macro()
    for q in _random_configurations(10, seed=3):
        plant.SetPositions(context, q)
        tau_drake = -plant.CalcGravityGeneralizedForces(context)
        tau_pin = pin.computeGeneralizedGravity(model, data, q)
        np.testing.assert_allclose(tau_drake, tau_pin, rtol=1e-9, atol=1e-9)


def _macro_with_payload(gravity: float):
    """Pinocchio macro carrying the 6.3 kg micro (as a point mass at its CoM, from the
    parameters) and 3 kg at the pad centre, under ``gravity`` m/s^2."""
    model, _ = _pinocchio_macro()
    micro, tool = PARAMS.micro, PARAMS.tool
    geometry = MicroGeometry.from_params(micro)
    masses = [housing_mass(micro, tool), *micro.arm_mass, sum(micro.stage_mass) + tool.spindle_mass]
    points = [housing_box(micro)[0], *geometry.pivot, np.zeros(3)]
    p_MCm = sum(m * p for m, p in zip(masses, points, strict=True)) / sum(masses)
    flange = model.frames[model.getFrameId(FLANGE)]
    X_JM = flange.placement * pin.SE3(np.eye(3), np.array([0, 0, micro.flange_to_centre]))
    zero = np.zeros((3, 3))
    model.appendBodyToJoint(flange.parentJoint, pin.Inertia(sum(masses), p_MCm, zero), X_JM)
    p_MPad = np.array([0, 0, tool.tool_length])
    model.appendBodyToJoint(flange.parentJoint, pin.Inertia(3.0, p_MPad, zero), X_JM)
    model.gravity.linear = np.array([0.0, 0.0, -gravity])
    return model, model.createData(), sum(masses)


def test_effort_limits_hold_the_micro_and_3kg_at_2g():
    """Paper §1: the macro supports the micro and its 3 kg force capacity with 1 g of
    acceleration, i.e. the static torque at 2 g; worst case over the joint range by random
    search refined with a bounded local optimiser."""
    model, data, micro_mass = _macro_with_payload(2.0 * 9.81)
    assert micro_mass == pytest.approx(6.3, abs=1e-12)
    macro = PARAMS.macro
    bounds = list(zip(macro.lower_limit, macro.upper_limit, strict=True))
    samples = _random_configurations(4000, seed=4)
    torques = np.abs([pin.computeGeneralizedGravity(model, data, q) for q in samples])
    worst = torques.max(axis=0)
    for j in range(1, 5):
        start = samples[np.argmax(torques[:, j])]
        result = scipy.optimize.minimize(
            lambda q, j=j: -abs(pin.computeGeneralizedGravity(model, data, q)[j]),
            start,
            bounds=bounds,
        )
        worst[j] = max(worst[j], -result.fun)
    assert worst[0] < 1e-9  # the waist axis is vertical: gravity never loads it
    assert np.all(worst[1:] <= np.asarray(macro.effort_limit[1:]))
    assert np.all(worst[1:] >= 0.6 * np.asarray(macro.effort_limit[1:]))  # limits not inflated


@pytest.mark.parametrize("kind", PARAMS.workpiece.KINDS)
def test_workpiece_top_surface_is_at_position(kind):
    """A point 1 cm above the top-surface centre, along the surface normal (z_W, tilted by
    incline_deg about y_W for the inclined plate), is 1 cm from the work piece's geometry."""
    piece = PARAMS.workpiece
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(plant_config(1e-3), builder)
    Parser(plant).AddModelsFromString(workpiece_urdf(piece, kind), "urdf")
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    X_WB = plant.EvalBodyPoseInWorld(
        plant.GetMyContextFromRoot(context), plant.GetBodyByName("workpiece")
    )
    np.testing.assert_allclose(X_WB.translation(), piece.position, atol=1e-12)
    angle = np.radians(piece.incline_deg) if kind == "inclined_plate" else 0.0
    normal = np.array([np.sin(angle), 0.0, np.cos(angle)])
    query = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(context))
    for height in (0.01, 0.002):
        point = np.asarray(piece.position) + height * normal
        distances = query.ComputeSignedDistanceToPoint(point)
        assert min(d.distance for d in distances) == pytest.approx(height, abs=1e-9)


def test_workpiece_rejects_unknown_kind():
    with pytest.raises(ValueError, match="workpiece kind"):
        workpiece_urdf(PARAMS.workpiece, "sphere")


def test_drake_jacobian_of_flange_matches_pinocchio():
    model, data = _pinocchio_macro()
    plant, context = _drake_macro()
    flange_id = model.getFrameId(FLANGE)
    for q in _random_configurations(5, seed=5):
        plant.SetPositions(context, q)
        J_drake = plant.CalcJacobianSpatialVelocity(
            context,
            JacobianWrtVariable.kV,
            plant.GetFrameByName(FLANGE),
            np.zeros(3),
            plant.world_frame(),
            plant.world_frame(),
        )
        J_pin = pin.computeFrameJacobian(model, data, q, flange_id, pin.LOCAL_WORLD_ALIGNED)
        np.testing.assert_allclose(J_drake[:3], J_pin[3:], atol=1e-12)
        np.testing.assert_allclose(J_drake[3:], J_pin[:3], atol=1e-12)
