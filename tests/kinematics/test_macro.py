"""Tests of the controller-side macro kinematics (mm_drake.kinematics.macro)."""

import re

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import FixedOffsetFrame, JacobianWrtVariable

from mm_drake.kinematics.macro import (
    JOINT_NAMES,
    MACRO_URDF,
    MacroKinematics,
    closed_form_branches,
    skew,
)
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


SIGMA_MIN = 0.02
"""Smallest singular value of the 5-DOF task Jacobian [J_v; -[z_M]x J_w] (m/rad and 1/rad)
below which a configuration counts as near a singularity: there the least squares converges
linearly and may stop short of 1e-6 m (hypothesis found such a q at 5.6e-6 m)."""


def _task_sigma_min(q):
    jac = KIN.jacobian(q)
    z = KIN.fk(q)[1][:, 2]
    task = np.vstack([jac[:3], -skew(z) @ jac[3:]])
    return np.linalg.svd(task, compute_uv=False).min()


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), spread=st.floats(0.0, 0.5))
def test_ik_then_fk_returns_the_target(seed, spread):
    """Targets inside the workspace: FK of joints 5 % of their range inside the limits and away
    from singularities (SIGMA_MIN); the guess is the true joints perturbed by up to ``spread``
    rad."""
    rng = np.random.default_rng(seed)
    q_true = _random_q(rng, 0.9)
    assume(_task_sigma_min(q_true) > SIGMA_MIN)
    x_target, R_target = KIN.fk(q_true)
    o_d = R_target[:, 2]
    guess = np.clip(q_true + rng.uniform(-spread, spread, 5), KIN.lower, KIN.upper)
    q = KIN.ik(x_target, o_d, guess)
    assert np.all(q >= KIN.lower) and np.all(q <= KIN.upper)
    x, R = KIN.fk(q)
    assert np.linalg.norm(x - x_target) < 1e-6
    angle = np.arctan2(np.linalg.norm(np.cross(R[:, 2], o_d)), R[:, 2] @ o_d)
    assert angle < 1e-6


# --- closed-form IK -----------------------------------------------------------------------------


def _regular(q, margin=0.05):
    """Away from the waist (wrist centre off the waist axis), elbow (arm not straight) and wrist
    (hand not along the forearm) singularities, and from the task Jacobian's rank loss."""
    geometry = KIN.puma
    r = geometry.l1 * np.sin(q[1]) + geometry.l2 * np.cos(q[1] + q[2])
    return (
        abs(r) > margin
        and abs(np.cos(q[2])) > margin
        and abs(np.sin(q[4])) > margin
        and _task_sigma_min(q) > SIGMA_MIN
    )


def test_closed_form_geometry_read_from_the_urdf():
    macro = RobotParams().macro
    geometry = KIN.puma
    assert geometry.h == pytest.approx(macro.shoulder_height, abs=1e-12)
    assert geometry.l1 == pytest.approx(macro.upper_arm_length, abs=1e-12)
    assert geometry.l2 == pytest.approx(macro.forearm_length, abs=1e-12)
    assert geometry.reach == pytest.approx(macro.wrist_to_flange + D, abs=1e-12)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_closed_form_round_trip_through_pinocchio_fk(seed):
    """q -> Pinocchio FK -> closed form with q as reference returns q, every in-limit branch
    reproduces the pose, and a reference perturbed by 0.05 rad still selects q."""
    rng = np.random.default_rng(seed)
    q_true = _random_q(rng, 0.9)
    assume(_regular(q_true))
    x_target, R_target = KIN.fk(q_true)
    o_d = R_target[:, 2]
    q = KIN.ik_closed_form(x_target, o_d, q_true)
    np.testing.assert_allclose(q, q_true, atol=1e-9)
    position, angle = KIN.pose_error(q, x_target, o_d)
    assert position < 1e-9 and angle < 1e-9
    nearby = KIN.ik_closed_form(x_target, o_d, q_true + rng.uniform(-0.05, 0.05, 5))
    np.testing.assert_allclose(nearby, q_true, atol=1e-9)
    branches = _branches(x_target, o_d, q_true)
    for branch in branches:
        position, angle = KIN.pose_error(np.asarray(branch), x_target, o_d)
        assert position < 1e-9 and angle < 1e-9


def test_closed_form_picks_the_branch_nearest_the_reference():
    """For each in-limit branch of a target (here four: waist front and back, wrist flipped or
    not; the elbow-down branches are past the elbow's limits), a reference near it selects it."""
    home = home_configuration(RobotParams())
    q_true = home + np.array([1.0, -0.8, 1.5, 0.5, -0.5])
    x_target, R_target = KIN.fk(q_true)
    branches = _branches(x_target, R_target[:, 2], q_true)
    found = 0
    for branch in branches:
        q_branch = np.array([_wrap_into_limits(a, k) for k, a in enumerate(branch)])
        if np.any(q_branch < KIN.lower) or np.any(q_branch > KIN.upper):
            continue
        found += 1
        q = KIN.ik_closed_form(x_target, R_target[:, 2], q_branch + 0.02)
        np.testing.assert_allclose(q, q_branch, atol=1e-9)
    assert found == 4


def _branches(x_target, o_d, q_near):
    """The eight closed-form branches (8 x 5) of a reachable target."""
    branches = np.empty(40)
    outside = closed_form_branches(KIN.puma.vector(), x_target, o_d, q_near, branches)
    assert outside == 0.0
    return branches.reshape(8, 5)


def _wrap_into_limits(angle, k):
    return KIN.lower[k] + np.mod(angle - KIN.lower[k], 2 * np.pi)


def test_closed_form_branch_continuity_along_a_path():
    """A smooth joint path (elbow up, wrist not flipped) through FK; tracking it with the
    previous solution as reference follows the same branch, without jumps."""
    home = home_configuration(RobotParams())
    start = home + np.array([-0.6, -0.2, 0.1, -1.0, -0.4])
    end = home + np.array([0.6, 0.3, -0.3, 1.0, 0.4])
    q = start.copy()
    for s in np.linspace(0.0, 1.0, 401):
        q_path = start + s * (end - start)
        x_target, R_target = KIN.fk(q_path)
        q_next = KIN.ik_closed_form(x_target, R_target[:, 2], q)
        assert np.max(np.abs(q_next - q)) < 0.01
        np.testing.assert_allclose(q_next, q_path, atol=1e-9)
        q = q_next


def test_closed_form_agrees_with_the_numeric_ik_over_the_work_area():
    home = home_configuration(RobotParams())
    down = np.array([0.0, 0.0, -1.0])
    for x in (0.55, 0.8):
        for y in (-0.25, 0.25):
            for z in (0.3, 0.45):
                target = np.array([x, y, z])
                q_numeric = KIN.ik(target, down, home)
                q = KIN.ik_closed_form(target, down, q_numeric)
                np.testing.assert_allclose(q, q_numeric, atol=1e-6)
                position, angle = KIN.pose_error(q, target, down)
                assert position < 1e-9 and angle < 1e-9


def test_closed_form_unreachable_says_how_far():
    """Out of reach: the wrist centre's distance from the shoulder beyond l_1 + l_2."""
    home = home_configuration(RobotParams())
    down = np.array([0.0, 0.0, -1.0])
    target = np.array([3.0, 0.0, 0.0])
    geometry = KIN.puma
    wrist = target - geometry.reach * down
    expected = np.hypot(wrist[0], wrist[2] - geometry.h) - (geometry.l1 + geometry.l2)
    with pytest.raises(ValueError, match=rf"unreachable: {expected:.3g} m and .* rad away"):
        KIN.ik_closed_form(target, down, home)


def test_closed_form_unreachable_because_of_joint_limits():
    """The wrist centre of home, the tool axis pointing back along the forearm: q_5 = pi on
    the home branch (limit 1.92 rad), no other branch fits either."""
    home = home_configuration(RobotParams())
    x_home, rotation = KIN.fk(home)
    wrist = x_home - KIN.puma.reach * rotation[:, 2]
    forearm = KIN.fk(np.array([home[0], home[1], home[2], 0.0, 0.0]))[1][:, 2]
    target = wrist - KIN.puma.reach * forearm
    with pytest.raises(ValueError, match=r"unreachable: 0 m and (\S+) rad away") as error:
        KIN.ik_closed_form(target, -forearm, home)
    excess = float(re.search(r"0 m and (\S+) rad", str(error.value)).group(1))
    assert 0.0 < excess <= np.pi - KIN.upper[4] + 1e-3


def test_closed_form_joint_rates_match_the_pseudo_inverse_and_finite_differences():
    rng = np.random.default_rng(11)
    checked = 0
    while checked < 20:
        q = _random_q(rng, 0.9)
        if not _regular(q, 0.2):
            continue
        checked += 1
        xd = rng.uniform(-0.3, 0.3, 3)
        rates = KIN.joint_rates_closed_form(q, xd)
        jac = KIN.jacobian(q)
        z = KIN.fk(q)[1][:, 2]
        task = np.vstack([jac[:3], -skew(z) @ jac[3:]])
        np.testing.assert_allclose(task @ rates, np.concatenate([xd, np.zeros(3)]), atol=1e-6)
        np.testing.assert_allclose(
            rates, np.linalg.pinv(task) @ np.concatenate([xd, np.zeros(3)]), atol=1e-6
        )
        x_a, rotation = KIN.fk(q)
        dt = 1e-6
        q_plus = KIN.ik_closed_form(x_a + xd * dt, rotation[:, 2], q)
        q_minus = KIN.ik_closed_form(x_a - xd * dt, rotation[:, 2], q)
        np.testing.assert_allclose(rates, (q_plus - q_minus) / (2 * dt), atol=1e-6)


def test_closed_form_refuses_a_non_puma_layout():
    text = MACRO_URDF.read_text().replace('xyz="0 -0.15 0.45"', 'xyz="0 -0.1 0.45"')
    assert text != MACRO_URDF.read_text()
    other = MacroKinematics(text, D, urdf_is_text=True)
    assert other.puma is None
    with pytest.raises(ValueError, match="PUMA-like"):
        other.ik_closed_form(np.array([0.7, 0.0, 0.4]), np.array([0.0, 0.0, -1.0]), np.zeros(5))


@pytest.mark.parametrize(
    "target, o_d, match",
    [
        ([0.7, 0.0, np.nan], [0, 0, -1], "x_a_target"),
        ([0.7, 0.0, 0.4], [0, 0, 0], "o_d"),
    ],
)
def test_bad_closed_form_inputs(target, o_d, match):
    with pytest.raises(ValueError, match=match):
        KIN.ik_closed_form(np.array(target, dtype=float), np.array(o_d, dtype=float), np.zeros(5))
    with pytest.raises(ValueError, match="q_near"):
        KIN.ik_closed_form(np.array([0.7, 0.0, 0.4]), np.array([0, 0, -1.0]), np.full(5, np.nan))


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
