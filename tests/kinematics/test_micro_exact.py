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


@settings(max_examples=50, deadline=None)
@given(theta=angles)
def test_tip_lies_on_the_three_spheres_on_the_real_branch(theta):
    tip = micro_exact.forward_kinematics(GEOMETRY, theta)
    d = tip - GEOMETRY.arm_ends(theta)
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


def test_batch_evaluation_equals_single_evaluations():
    rng = np.random.default_rng(1)
    theta = rng.uniform(-0.25, 0.25, (4, 5, 3))
    theta_dot = rng.uniform(-2, 2, (4, 5, 3))
    batch = micro_exact.evaluate(GEOMETRY, theta, theta_dot)
    one = micro_exact.evaluate(GEOMETRY, theta[2, 3], theta_dot[2, 3])
    np.testing.assert_allclose(batch.tip[2, 3], one.tip, rtol=1e-15, atol=1e-18)
    np.testing.assert_allclose(batch.J_dot[2, 3], one.J_dot, rtol=1e-13, atol=1e-16)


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


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.floats(-0.3, 0.3), min_size=3, max_size=3),
    st.lists(st.floats(-5.0, 5.0), min_size=3, max_size=3),
)
def test_tip_rates_match_evaluate(theta, theta_dot):
    """The float path (X, J theta_dot, J_dot theta_dot) against the numpy evaluate."""
    theta, theta_dot = np.array(theta), np.array(theta_dot)
    state = micro_exact.evaluate(GEOMETRY, theta, theta_dot)
    kinematics = micro_exact.ExactMicroKinematics(GEOMETRY)
    tip, tip_dot, bias = kinematics.tip_rates(theta.tolist(), theta_dot.tolist())
    np.testing.assert_allclose(tip, state.tip, atol=1e-12)
    np.testing.assert_allclose(tip_dot, state.tip_dot, atol=1e-12)
    np.testing.assert_allclose(bias, state.J_dot @ theta_dot, atol=1e-12)
