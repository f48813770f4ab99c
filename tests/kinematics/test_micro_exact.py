"""Tests of the exact micro forward kinematics (mm_drake.kinematics.micro_exact)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mm_drake.kinematics import micro_exact
from mm_drake.kinematics.micro_geometry import MicroGeometry
from mm_drake.params import MicroParams

GEOMETRY = MicroGeometry.from_params(MicroParams())
angles = st.tuples(*[st.floats(-0.3, 0.3)] * 3).map(np.array)
rates = st.tuples(*[st.floats(-5.0, 5.0)] * 3).map(np.array)


def test_centre_tip_and_jacobian_in_closed_form():
    state = micro_exact.evaluate(GEOMETRY, np.zeros(3))
    np.testing.assert_allclose(state.tip, np.zeros(3), atol=1e-15)
    # at theta = 0: d_k = L e_k, P'_k = A e_k, so J = A I
    np.testing.assert_allclose(state.J, np.diag(GEOMETRY.A), atol=1e-15)


def arm_ends(theta: np.ndarray) -> np.ndarray:
    """P_k = C_k + A_k (sin(theta_k) e_k + cos(theta_k) r_k) as rows (micro_geometry's law)."""
    s, c = np.sin(theta)[:, None], np.cos(theta)[:, None]
    return GEOMETRY.pivot + GEOMETRY.A[:, None] * (s * GEOMETRY.e + c * GEOMETRY.r)


@settings(max_examples=50, deadline=None)
@given(theta=angles)
def test_tip_lies_on_the_three_spheres_on_the_real_branch(theta):
    # trilateration residual |Tip - P_k| = L_k, with P_k from the definition
    tip = micro_exact.forward_kinematics(GEOMETRY, theta)
    np.testing.assert_allclose(GEOMETRY.arm_ends(theta), arm_ends(theta), rtol=0, atol=1e-16)
    d = tip - arm_ends(theta)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), GEOMETRY.L, rtol=1e-13)
    assert np.all(np.einsum("ki,ki->k", d, GEOMETRY.e) > 0.9 * GEOMETRY.L)


@settings(max_examples=30, deadline=None)
@given(theta=angles, theta_dot=rates)
def test_jacobian_and_its_derivative_match_finite_differences(theta, theta_dot):
    h = 1e-6
    state = micro_exact.evaluate(GEOMETRY, theta, theta_dot)
    columns = [
        micro_exact.forward_kinematics(GEOMETRY, theta + h * u)
        - micro_exact.forward_kinematics(GEOMETRY, theta - h * u)
        for u in np.eye(3)
    ]
    np.testing.assert_allclose(state.J, np.stack(columns, axis=1) / (2 * h), atol=1e-9)
    J_dot = (
        micro_exact.jacobian(GEOMETRY, theta + h * theta_dot)
        - micro_exact.jacobian(GEOMETRY, theta - h * theta_dot)
    ) / (2 * h)
    np.testing.assert_allclose(state.J_dot, J_dot, atol=1e-8 * (1 + np.abs(theta_dot).max()))
    np.testing.assert_allclose(state.tip_dot, state.J @ theta_dot, rtol=1e-14)


def test_batch_evaluation_loops_over_every_configuration():
    rng = np.random.default_rng(1)
    theta = rng.uniform(-0.25, 0.25, (4, 5, 3))
    theta_dot = rng.uniform(-2, 2, (4, 5, 3))
    batch = micro_exact.evaluate(GEOMETRY, theta, theta_dot)
    one = micro_exact.evaluate(GEOMETRY, theta[2, 3], theta_dot[2, 3])
    for field in ("tip", "tip_dot", "J", "J_dot"):
        np.testing.assert_array_equal(getattr(batch, field)[2, 3], getattr(one, field))
    np.testing.assert_array_equal(micro_exact.jacobian(GEOMETRY, theta), batch.J)
    np.testing.assert_array_equal(micro_exact.forward_kinematics(GEOMETRY, theta), batch.tip)


@pytest.mark.parametrize("theta", [np.zeros(2), np.array([0.0, np.nan, 0.0])])
def test_bad_joint_angles_are_rejected(theta):
    with pytest.raises(ValueError, match="theta"):
        micro_exact.forward_kinematics(GEOMETRY, theta)


def test_unreachable_joint_angles_are_rejected():
    with pytest.raises(ValueError, match="do not meet"):
        micro_exact.forward_kinematics(GEOMETRY, np.array([-1.5, -1.5, -1.5]))


@pytest.mark.parametrize(
    "theta", [[0.0, 0.0, 0.0], [0.12, -0.08, 0.1], [-0.25, 0.2, -0.15], [0.28, 0.28, 0.28]]
)
def test_exact_fk_agrees_with_the_drake_plants_closed_chain(theta):
    """Lock the arms of the Drake micro at theta, let the distance constraints pull the free
    stages (from the centre, under gravity) to their equilibrium, compare the tip."""
    from pydrake.math import RigidTransform
    from pydrake.multibody.plant import AddMultibodyPlant
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder

    from mm_drake.params import RobotParams
    from mm_drake.plant import add_micro, plant_config

    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(plant_config(1e-3), builder)
    handles = add_micro(plant, RobotParams(), plant.world_frame(), RigidTransform())
    plant.Finalize()
    simulator = Simulator(builder.Build())
    context = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    plant.get_actuation_input_port().FixValue(context, np.zeros(plant.num_actuated_dofs()))
    for joint, angle in zip(handles.arm_joints, theta, strict=True):
        joint.set_angle(context, angle)
        joint.Lock(context)
    simulator.AdvanceTo(0.3)
    tip = np.array([joint.get_translation(context) for joint in handles.stage_joints])
    expected = micro_exact.forward_kinematics(GEOMETRY, np.array(theta))
    np.testing.assert_allclose(tip, expected, atol=1e-5)


@settings(max_examples=30, deadline=None)
@given(theta=angles, theta_dot=rates)
def test_tip_rates_match_finite_differences_along_theta_dot(theta, theta_dot):
    # X_dot = d/dt X(theta + t theta_dot), J_dot theta_dot = d/dt (J theta_dot) at fixed theta_dot
    h = 1e-6
    kinematics = micro_exact.ExactMicroKinematics(GEOMETRY)
    tip, tip_dot, bias = kinematics.tip_rates(theta, theta_dot)
    ahead = np.array(kinematics.tip_rates(theta + h * theta_dot, theta_dot))
    behind = np.array(kinematics.tip_rates(theta - h * theta_dot, theta_dot))
    scale = 1 + np.abs(theta_dot).max()
    np.testing.assert_allclose(tip, kinematics.tip(theta), rtol=0, atol=1e-16)
    np.testing.assert_allclose(tip_dot, (ahead[0] - behind[0]) / (2 * h), atol=1e-9 * scale)
    np.testing.assert_allclose(bias, (ahead[1] - behind[1]) / (2 * h), atol=1e-8 * scale**2)


def test_unreachable_tip_rates_are_rejected():
    kinematics = micro_exact.ExactMicroKinematics(GEOMETRY)
    with pytest.raises(ValueError, match="do not meet"):
        kinematics.tip_rates(np.full(3, -1.5), np.zeros(3))
    with pytest.raises(ValueError, match="theta_dot"):
        kinematics.tip_rates(np.zeros(3), np.array([0.0, np.nan, 0.0]))
