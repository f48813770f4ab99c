"""Tests of the controller-side macro kinematics (mm_drake.kinematics.macro)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import FixedOffsetFrame, JacobianWrtVariable

from mm_drake.kinematics.macro import JOINT_NAMES, MACRO_URDF, MacroKinematics
from mm_drake.models import home_configuration
from mm_drake.params import MicroParams, RobotParams

KIN = MacroKinematics()
D = MicroParams().flange_to_centre


def _drake_macro():
    plant = MultibodyPlant(0.0)
    parser = Parser(plant)
    parser.SetStrictParsing()
    parser.AddModels(str(MACRO_URDF))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base"))
    frame_m = plant.AddFrame(
        FixedOffsetFrame("M", plant.GetFrameByName("flange"), RigidTransform([0.0, 0.0, D]))
    )
    plant.Finalize()
    q_index = [plant.GetJointByName(n).position_start() for n in JOINT_NAMES]
    v_index = [plant.GetJointByName(n).velocity_start() for n in JOINT_NAMES]
    return plant, frame_m, q_index, v_index


DRAKE = _drake_macro()


def _random_q(rng, shrink=0.95):
    middle = 0.5 * (KIN.lower + KIN.upper)
    half = 0.5 * (KIN.upper - KIN.lower) * shrink
    return rng.uniform(middle - half, middle + half)


def test_model_structure():
    assert KIN.model.nq == 5
    assert tuple(KIN.model.names)[1:] == JOINT_NAMES
    lower = [KIN.model.lowerPositionLimit[i] for i in range(5)]
    plant, _, q_index, _ = DRAKE
    np.testing.assert_array_equal(lower, plant.GetPositionLowerLimits()[q_index])
    np.testing.assert_array_equal(KIN.upper, plant.GetPositionUpperLimits()[q_index])


def test_fk_and_jacobian_match_drake():
    plant, frame_m, q_index, v_index = DRAKE
    context = plant.CreateDefaultContext()
    rng = np.random.default_rng(7)
    for _ in range(25):
        q = _random_q(rng)
        q_drake = np.zeros(plant.num_positions())
        q_drake[q_index] = q
        plant.SetPositions(context, q_drake)
        X_WM = frame_m.CalcPoseInWorld(context)
        x_a, R_WM = KIN.fk(q)
        np.testing.assert_allclose(x_a, X_WM.translation(), atol=1e-12)
        np.testing.assert_allclose(R_WM, X_WM.rotation().matrix(), atol=1e-12)
        # Drake's spatial velocity Jacobian is [omega; v]; Pinocchio's is [v; omega].
        J_drake = plant.CalcJacobianSpatialVelocity(
            context,
            JacobianWrtVariable.kV,
            frame_m,
            [0.0, 0.0, 0.0],
            plant.world_frame(),
            plant.world_frame(),
        )[:, v_index]
        np.testing.assert_allclose(
            KIN.jacobian(q), np.vstack([J_drake[3:], J_drake[:3]]), atol=1e-12
        )


def test_micro_frame_offset_along_flange_z():
    q = home_configuration(RobotParams())
    x_a, R_WM = KIN.fk(q)
    shorter = MacroKinematics(MACRO_URDF, D / 2)
    x_half, R_half = shorter.fk(q)
    np.testing.assert_allclose(x_a - x_half, R_WM[:, 2] * D / 2, atol=1e-12)
    np.testing.assert_allclose(R_WM, R_half, atol=1e-15)


def test_motion_matches_finite_differences():
    """Velocity and acceleration of M along q(t) = q0 + q' t + q'' t^2 / 2 against central
    differences of the forward kinematics."""
    rng = np.random.default_rng(3)
    step = 1e-4
    for _ in range(10):
        q0, q_dot, q_ddot = _random_q(rng, 0.8), rng.uniform(-1, 1, 5), rng.uniform(-2, 2, 5)

        def pose(t, q0=q0, q_dot=q_dot, q_ddot=q_ddot):
            return KIN.fk(q0 + q_dot * t + 0.5 * q_ddot * t**2)

        (x_m, r_m), (x_0, r_0), (x_p, r_p) = pose(-step), pose(0.0), pose(step)
        motion = KIN.motion(q0, q_dot, q_ddot)
        np.testing.assert_allclose(motion.x_a, x_0, atol=1e-14)
        np.testing.assert_allclose(motion.xd_a, (x_p - x_m) / (2 * step), atol=1e-7)
        np.testing.assert_allclose(motion.xdd_a, (x_p - 2 * x_0 + x_m) / step**2, atol=2e-5)
        np.testing.assert_allclose(motion.R_dot, (r_p - r_m) / (2 * step), atol=1e-7)
        np.testing.assert_allclose(motion.R_ddot, (r_p - 2 * r_0 + r_m) / step**2, atol=2e-5)
        np.testing.assert_allclose(motion.omega, KIN.jacobian(q0)[3:] @ q_dot, atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), spread=st.floats(0.0, 0.5))
def test_ik_then_fk_returns_the_target(seed, spread):
    """Targets inside the workspace (FK of in-limit joints); the guess is the true joints
    perturbed by up to ``spread`` rad."""
    rng = np.random.default_rng(seed)
    q_true = _random_q(rng, 0.9)
    x_target, R_target = KIN.fk(q_true)
    o_d = R_target[:, 2]
    guess = np.clip(q_true + rng.uniform(-spread, spread, 5), KIN.lower, KIN.upper)
    q = KIN.ik(x_target, o_d, guess)
    assert np.all(q >= KIN.lower) and np.all(q <= KIN.upper)
    x, R = KIN.fk(q)
    assert np.linalg.norm(x - x_target) < 1e-6
    angle = np.arctan2(np.linalg.norm(np.cross(R[:, 2], o_d)), R[:, 2] @ o_d)
    assert angle < 1e-6


def test_ik_from_home_over_the_work_area():
    """Tool pointing down over a grid of the work area, each solved from the home pose."""
    home = home_configuration(RobotParams())
    down = np.array([0.0, 0.0, -1.0])
    for x in (0.55, 0.7, 0.8):
        for y in (-0.25, 0.0, 0.25):
            for z in (0.3, 0.45):
                target = np.array([x, y, z])
                q = KIN.ik(target, down, home)
                position, angle = KIN.pose_error(q, target, down)
                assert position < 1e-6 and angle < 1e-6


def test_unreachable_target_says_how_far():
    home = home_configuration(RobotParams())
    with pytest.raises(ValueError, match=r"unreachable.* 2 m and .* rad away"):
        KIN.ik(np.array([3.0, 0.0, 0.0]), np.array([0.0, 0.0, -1.0]), home)


def test_unreachable_because_of_joint_limits():
    """The base itself (inside the reach sphere, but only with joints past their limits)."""
    home = home_configuration(RobotParams())
    with pytest.raises(ValueError, match="unreachable"):
        KIN.ik(np.array([0.0, 0.0, 0.1]), np.array([0.0, 0.0, 1.0]), home)


@pytest.mark.parametrize(
    "target, o_d, match",
    [
        ([0.7, 0.0, np.nan], [0, 0, -1], "x_a_target"),
        ([0.7, 0.0, 0.4], [0, 0, 0], "o_d"),
        ([0.7, 0.0, 0.4], [0, np.inf, 0], "o_d"),
    ],
)
def test_bad_ik_inputs(target, o_d, match):
    with pytest.raises(ValueError, match=match):
        KIN.ik(np.array(target, dtype=float), np.array(o_d, dtype=float), np.zeros(5))


def test_bad_q_and_offset_rejected():
    with pytest.raises(ValueError, match="q"):
        KIN.fk(np.array([0.0, np.nan, 0.0, 0.0, 0.0]))
    with pytest.raises(ValueError, match="q"):
        KIN.fk(np.zeros(4))
    with pytest.raises(ValueError, match="flange_to_centre"):
        MacroKinematics(MACRO_URDF, -0.1)


def test_from_params_matches_committed_file():
    kin = MacroKinematics.from_params(RobotParams())
    q = home_configuration(RobotParams())
    np.testing.assert_allclose(kin.fk(q)[0], KIN.fk(q)[0], atol=1e-12)
