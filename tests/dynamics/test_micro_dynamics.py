"""Tests of the micro's closed-form dynamics (mm_drake.dynamics.micro_dynamics)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from mm_drake.dynamics.micro_dynamics import (
    BaseMotion,
    MicroDynamics,
    impedance_torque,
)
from mm_drake.kinematics import micro_exact
from mm_drake.kinematics.micro_geometry import MicroGeometry
from mm_drake.params import RobotParams

ROBOT = RobotParams()
GEOMETRY = MicroGeometry.from_params(ROBOT.micro)
DYNAMICS = MicroDynamics.from_params(ROBOT)

small = st.floats(-0.15, 0.15)
vec = st.tuples(small, small, small).map(np.array)
rates = st.tuples(*[st.floats(-3.0, 3.0)] * 3).map(np.array)


def _lagrangian(theta, theta_dot, t, base_at):
    """L = T - V of the whole micro in W, from the stage and arm model written out directly."""
    R, o_dot, w_W, o = base_at(t)
    tip = micro_exact.forward_kinematics(GEOMETRY, theta)
    tip_dot = micro_exact.jacobian(GEOMETRY, theta) @ theta_dot
    selections = np.array([[1, 0, 0], [1, 1, 0], [1, 1, 1], [1, 1, 1]], dtype=float)
    T = 0.0
    V = 0.0
    for m, sel in zip(DYNAMICS.stage_masses, selections, strict=True):
        p_M = sel * tip
        velocity_W = o_dot + np.cross(w_W, R @ p_M) + R @ (sel * tip_dot)
        T += 0.5 * m * velocity_W @ velocity_W
        V -= m * DYNAMICS.gravity_W @ (o + R @ p_M)
    omega_M = R.T @ w_W
    for k in range(3):
        w_arm = omega_M + theta_dot[k] * DYNAMICS.arm_axes[k]
        T += 0.5 * DYNAMICS.arm_inertia[k] * w_arm @ w_arm
    V += 0.5 * DYNAMICS.stiffness @ theta**2
    return T - V


def _base_trajectory(R0, w, alpha, a, v0):
    """R(t) = exp([w t + alpha t^2 / 2]) R0, o(t) = v0 t + a t^2 / 2; returns a function of t
    giving (R, o_dot, w_W, o) with the angular velocity by finite differences of R."""

    def rotation(t):
        return Rotation.from_rotvec(w * t + 0.5 * alpha * t**2).as_matrix() @ R0

    def at(t):
        h = 1e-6
        R_dot = (rotation(t + h) - rotation(t - h)) / (2 * h)
        skew = R_dot @ rotation(t).T
        w_W = np.array([skew[2, 1], skew[0, 2], skew[1, 0]])
        return rotation(t), v0 + a * t, w_W, v0 * t + 0.5 * a * t**2

    return at


def _euler_lagrange_torque(theta0, theta_dot0, theta_ddot0, base_at, h=1e-4, e=1e-6):
    """d/dt dL/dtheta_dot - dL/dtheta + D theta_dot by central finite differences."""

    def theta_of(t):
        return theta0 + theta_dot0 * t + 0.5 * theta_ddot0 * t**2, theta_dot0 + theta_ddot0 * t

    def dL_dthetadot(t):
        th, thd = theta_of(t)
        return np.array(
            [
                (
                    _lagrangian(th, thd + e * u, t, base_at)
                    - _lagrangian(th, thd - e * u, t, base_at)
                )
                / (2 * e)
                for u in np.eye(3)
            ]
        )

    ddt = (dL_dthetadot(h) - dL_dthetadot(-h)) / (2 * h)
    dL_dtheta = np.array(
        [
            (
                _lagrangian(theta0 + e * u, theta_dot0, 0.0, base_at)
                - _lagrangian(theta0 - e * u, theta_dot0, 0.0, base_at)
            )
            / (2 * e)
            for u in np.eye(3)
        ]
    )
    return ddt - dL_dtheta + DYNAMICS.damping * theta_dot0


def test_tip_mass_is_the_stage_stacking():
    expected = ROBOT.micro.tip_mass_per_axis(ROBOT.tool.spindle_mass)
    np.testing.assert_allclose(np.diag(DYNAMICS.tip_mass), expected, rtol=1e-15)


def test_task_space_mass_at_centre_is_tip_mass_plus_reflected_arm_inertia():
    J = micro_exact.jacobian(GEOMETRY, np.zeros(3))
    expected = DYNAMICS.tip_mass + np.diag(DYNAMICS.arm_inertia / GEOMETRY.A**2)
    np.testing.assert_allclose(DYNAMICS.task_space_mass_matrix(J), expected, atol=1e-12)
    # paper §1: "the resulting tip inertia is roughly 250 gms"
    assert 0.15 < np.diag(expected).mean() < 0.35


@settings(max_examples=15, deadline=None)
@given(theta=vec, theta_dot=rates, theta_ddot=rates.map(lambda v: 20 * v), force=rates)
def test_forward_inverts_inverse_dynamics(theta, theta_dot, theta_ddot, force):
    base = BaseMotion(
        R_WM=Rotation.from_rotvec([0.3, -0.5, 2.0]).as_matrix(),
        w_WM_W=np.array([0.5, -1.0, 0.7]),
        alpha_WM_W=np.array([3.0, 1.0, -2.0]),
        a_WMo_W=np.array([2.0, -4.0, 1.0]),
    )
    kin = micro_exact.evaluate(GEOMETRY, theta, theta_dot)
    tau = DYNAMICS.inverse_dynamics(theta, theta_dot, theta_ddot, kin, 5 * force, base)
    back = DYNAMICS.forward_dynamics(theta, theta_dot, tau, kin, 5 * force, base)
    np.testing.assert_allclose(back, theta_ddot, atol=1e-9 * (1 + np.abs(theta_ddot).max()))


CASES = [
    # (R0 rotvec, w, alpha, a_o, v_o)
    ([0, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, 0]),
    ([np.pi, 0, 0], [0, 0, 0], [0, 0, 0], [3.0, -2.0, 5.0], [0.2, 0, 0]),
    ([0.4, -0.3, 1.2], [1.5, -0.8, 2.0], [0, 0, 0], [0, 0, 0], [0, 0.3, 0]),
    ([0.4, -0.3, 1.2], [0.5, 1.0, -0.7], [8.0, -5.0, 3.0], [1.0, 2.0, -9.0], [0.1, 0.1, 0.1]),
]


@pytest.mark.parametrize("case", CASES)
def test_inverse_dynamics_matches_lagrange_equations(case):
    R0 = Rotation.from_rotvec(case[0]).as_matrix()
    w, alpha, a, v0 = (np.array(c, dtype=float) for c in case[1:])
    base_at = _base_trajectory(R0, w, alpha, a, v0)
    base = BaseMotion(R_WM=R0, w_WM_W=w, alpha_WM_W=alpha, a_WMo_W=a)
    theta = np.array([0.12, -0.08, 0.1])
    theta_dot = np.array([1.5, -2.0, 1.0])
    theta_ddot = np.array([30.0, 10.0, -20.0])
    force = np.array([3.0, -1.0, 4.0])
    kin = micro_exact.evaluate(GEOMETRY, theta, theta_dot)
    tau = DYNAMICS.inverse_dynamics(theta, theta_dot, theta_ddot, kin, force, base)
    expected = _euler_lagrange_torque(theta, theta_dot, theta_ddot, base_at)
    expected -= kin.J.T @ force
    np.testing.assert_allclose(tau, expected, atol=1e-5 * np.abs(expected).max())


def test_impedance_law_produces_the_target_acceleration():
    """The law of the impedance force group (impedance_torque), driven through this module's
    forward dynamics: with M at W's origin at this instant (x_a = x_a' = 0) but accelerating and
    rotating, the world tip X_R = R x_i has X_R' = w x R x_i + R x_i' and
    X_R'' = a_o + (alpha x + w x w x) R x_i + 2 w x R x_i' + R x_i'', and
    M_s X_R'' + C_s X_R' + K_s X_R = R F_tip (X_0 = 0)."""
    theta = np.array([0.1, -0.05, 0.08])
    theta_dot = np.array([0.5, 0.2, -0.4])
    kin = micro_exact.evaluate(GEOMETRY, theta, theta_dot)
    R = Rotation.from_rotvec([0.3, -0.5, 2.0]).as_matrix()
    w, alpha, a_o = np.array([0.2, 0.1, 0.3]), np.array([1.0, -2.0, 0.5]), np.array([0, 1.0, 2])
    base = BaseMotion(R_WM=R, w_WM_W=w, alpha_WM_W=alpha, a_WMo_W=a_o)
    x_eq, mass, damping, stiffness = np.zeros(3), np.array([0.5, 0.3, 0.8]), np.full(3, 44.0), 2e3
    force = np.array([17.79, -10.0, 5.0])
    tau = impedance_torque(
        DYNAMICS,
        theta,
        theta_dot,
        kin,
        x_eq,
        np.zeros(3),
        np.zeros(3),
        force,
        mass,
        damping,
        np.full(3, stiffness),
        base,
    )
    theta_ddot = DYNAMICS.forward_dynamics(theta, theta_dot, tau, kin, force, base)
    tip_ddot = kin.J @ theta_ddot + kin.J_dot @ theta_dot
    p, v = R @ kin.tip, R @ kin.tip_dot
    X_R_dot = np.cross(w, p) + v
    X_R_ddot = a_o + np.cross(alpha, p) + np.cross(w, np.cross(w, p)) + 2 * np.cross(w, v)
    X_R_ddot = X_R_ddot + R @ tip_ddot
    lhs = mass * X_R_ddot + damping * X_R_dot + stiffness * p
    np.testing.assert_allclose(lhs, R @ force, rtol=1e-9, atol=1e-9)


def test_mass_matrix_and_static_torque_by_hand():
    """At theta = 0, J = diag(A): M = diag(A^2 M_T + I) and the static torque with M aligned
    with W is -A M_T g (springs relaxed); K_F theta adds for theta != 0."""
    J = np.diag(GEOMETRY.A)
    m_t = np.array(ROBOT.micro.tip_mass_per_axis(ROBOT.tool.spindle_mass))
    np.testing.assert_allclose(
        DYNAMICS.mass_matrix(J), np.diag(GEOMETRY.A**2 * m_t + DYNAMICS.arm_inertia), atol=1e-15
    )
    theta = np.array([0.01, -0.02, 0.03])
    expected = DYNAMICS.stiffness * theta - GEOMETRY.A * m_t * DYNAMICS.gravity_W
    np.testing.assert_allclose(DYNAMICS.static_torque(theta, J, np.eye(3)), expected, atol=1e-15)
    np.testing.assert_allclose(
        DYNAMICS.gravity_torque(J, np.eye(3)), -GEOMETRY.A * m_t * DYNAMICS.gravity_W, atol=1e-15
    )


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(R_WM=np.diag([1.0, 1.0, -1.0])), "R_WM"),
        (dict(w_WM_W=np.array([np.nan, 0, 0])), "w_WM_W"),
        (dict(a_WMo_W=np.zeros(2)), "a_WMo_W"),
    ],
)
def test_bad_base_motion_is_rejected(kwargs, field):
    with pytest.raises(ValueError, match=field):
        BaseMotion(**kwargs)


def test_bad_impedance_gain_is_rejected():
    kin = micro_exact.evaluate(GEOMETRY, np.zeros(3))
    with pytest.raises(ValueError, match="mass"):
        impedance_torque(
            DYNAMICS,
            np.zeros(3),
            np.zeros(3),
            kin,
            np.zeros(3),
            np.zeros(3),
            np.zeros(3),
            np.zeros(3),
            np.array([0.5, 0.0, 0.5]),
            np.ones(3),
            np.ones(3),
        )


def _drake_micro_on_a_floating_base():
    from pydrake.math import RigidTransform
    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.multibody.tree import SpatialInertia, UnitInertia

    from mm_drake.plant import add_micro

    plant = MultibodyPlant(1e-3)
    base = plant.AddRigidBody(
        "base", SpatialInertia(1.0, np.zeros(3), UnitInertia.SolidSphere(0.1))
    )
    handles = add_micro(plant, ROBOT, base.body_frame(), RigidTransform())
    plant.Finalize()
    return plant, base, handles


def _drake_arm_torques(plant, base, handles, theta, theta_dot, theta_ddot, force, base_motion):
    """Arm torques of the Drake micro for a prescribed motion.

    The tree (floating base, stages, arms, spindle) is given the full state and every
    acceleration: the base's (alpha, a_o), the arms' theta_ddot and the stages' tip acceleration
    J theta_ddot + J_dot theta_dot. CalcInverseDynamics with the force elements (gravity, flex
    springs, joint damping) and the tip force (through Drake's own tip Jacobian) gives the tree's
    generalized forces tau_tree = tau_motor + G^T lambda, with G the Jacobian of the three
    distance constraints built from Drake's point Jacobians. The stages are unactuated, so their
    rows give the constraint forces lambda; the arm rows then give the motor torques.
    """
    from pydrake.math import RigidTransform, RotationMatrix
    from pydrake.multibody.math import SpatialVelocity
    from pydrake.multibody.tree import JacobianWrtVariable, MultibodyForces

    context = plant.CreateDefaultContext()
    kin = micro_exact.evaluate(GEOMETRY, theta, theta_dot)
    R = base_motion.R_WM
    plant.SetFreeBodyPose(context, base, RigidTransform(RotationMatrix(R), [0.3, 0.2, 1.0]))
    plant.SetFreeBodySpatialVelocity(
        context, base, SpatialVelocity(base_motion.w_WM_W, np.array([0.1, -0.2, 0.3]))
    )
    for joint, x, v in zip(handles.stage_joints, kin.tip, kin.tip_dot, strict=True):
        joint.set_translation(context, x)
        joint.set_translation_rate(context, v)
    for joint, x, v in zip(handles.arm_joints, theta, theta_dot, strict=True):
        joint.set_angle(context, x)
        joint.set_angular_rate(context, v)
    handles.spindle_joint.set_angular_rate(context, ROBOT.tool.speed)
    vdot = np.zeros(plant.num_velocities())
    start = base.floating_velocities_start_in_v()
    vdot[start : start + 3] = base_motion.alpha_WM_W
    vdot[start + 3 : start + 6] = base_motion.a_WMo_W
    tip_ddot = kin.J @ theta_ddot + kin.J_dot @ theta_dot
    stage_v = [joint.velocity_start() for joint in handles.stage_joints]
    arm_v = [joint.velocity_start() for joint in handles.arm_joints]
    vdot[stage_v] = tip_ddot
    vdot[arm_v] = theta_ddot
    forces = MultibodyForces(plant)
    plant.CalcForceElementsContribution(context, forces)
    tau_tree = plant.CalcInverseDynamics(context, vdot, forces)
    W = plant.world_frame()
    carriage = handles.tip_carriage.body_frame()
    J_tip = plant.CalcJacobianTranslationalVelocity(
        context, JacobianWrtVariable.kV, carriage, np.zeros(3), W, W
    )
    tau_tree -= J_tip.T @ (R @ force)
    p_tip = plant.CalcPointsPositions(context, carriage, np.zeros(3), W).ravel()
    rows = []
    for k, arm in enumerate(handles.arm_bodies):
        p_end = plant.CalcPointsPositions(context, arm.body_frame(), handles.p_ArmEnd[k], W)
        J_end = plant.CalcJacobianTranslationalVelocity(
            context, JacobianWrtVariable.kV, arm.body_frame(), handles.p_ArmEnd[k], W, W
        )
        direction = p_tip - p_end.ravel()
        rows.append(direction / np.linalg.norm(direction) @ (J_tip - J_end))
    G = np.array(rows)
    constraint_force = np.linalg.solve(G[:, stage_v].T, tau_tree[stage_v])
    return tau_tree[arm_v] - G[:, arm_v].T @ constraint_force, tau_tree


GRID_THETA = [
    (np.array([0.12, -0.08, 0.1]), np.array([1.5, -2.0, 1.0]), np.array([30.0, 10.0, -20.0])),
    (np.array([-0.2, 0.15, 0.25]), np.array([-3.0, 0.5, 2.0]), np.array([-50.0, 40.0, 5.0])),
]


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("joint_state", GRID_THETA)
def test_inverse_dynamics_matches_the_drake_micro_on_a_moving_base(case, joint_state):
    plant, base, handles = _drake_micro_on_a_floating_base()
    theta, theta_dot, theta_ddot = joint_state
    force = np.array([3.0, -1.0, 4.0])
    base_motion = BaseMotion(
        R_WM=Rotation.from_rotvec(case[0]).as_matrix(),
        w_WM_W=np.array(case[1], dtype=float),
        alpha_WM_W=np.array(case[2], dtype=float),
        a_WMo_W=np.array(case[3], dtype=float),
    )
    expected, tau_tree = _drake_arm_torques(
        plant, base, handles, theta, theta_dot, theta_ddot, force, base_motion
    )
    kin = micro_exact.evaluate(GEOMETRY, theta, theta_dot)
    tau = DYNAMICS.inverse_dynamics(theta, theta_dot, theta_ddot, kin, force, base_motion)
    # the two models are the same mechanics, so they agree to round-off (far inside 1 % of the
    # largest term)
    largest = max(np.abs(expected).max(), np.abs(tau_tree[6:]).max())
    np.testing.assert_allclose(tau, expected, atol=1e-8 * largest)
