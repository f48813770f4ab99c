"""Tests of the paper's approximate micro kinematics (mm_drake.kinematics.micro_approx)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from mm_drake.kinematics import micro_approx, micro_exact
from mm_drake.kinematics.micro_geometry import MicroGeometry
from mm_drake.kinematics.micro_ik import inverse_kinematics_unchecked
from mm_drake.params import MicroParams

GEOMETRY = MicroGeometry.from_params(MicroParams())
angles = st.tuples(*[st.floats(-0.3, 0.3)] * 3).map(np.array)
rates = st.tuples(*[st.floats(-5.0, 5.0)] * 3).map(np.array)


def test_exact_at_the_centre():
    approx = micro_approx.evaluate(GEOMETRY, np.zeros(3))
    exact = micro_exact.evaluate(GEOMETRY, np.zeros(3))
    np.testing.assert_allclose(approx.tip, exact.tip, atol=1e-15)
    np.testing.assert_allclose(approx.J, exact.J, atol=1e-15)


def test_error_grows_towards_the_edge_along_each_axis():
    offsets = np.linspace(0.0, 0.025, 11)
    for axis in range(3):
        tips = np.zeros((offsets.size, 3))
        tips[:, axis] = offsets
        theta = inverse_kinematics_unchecked(GEOMETRY, tips)
        error = np.linalg.norm(micro_approx.forward_kinematics(GEOMETRY, theta) - tips, axis=1)
        assert np.all(np.diff(error) > 0.0)
        # a first-order tip error feeds a quadratic link term: fourth order in the offset
        assert 12.0 < error[2] / error[1] < 20.0
        assert error[-1] < 1e-4


def test_each_branch_uses_its_own_link_length():
    # the paper prints L1 in all three lines; with unequal links that typo costs an order of
    # magnitude in accuracy near the centre
    params = MicroParams(link_length=[0.15, 0.20, 0.25])
    geometry = MicroGeometry.from_params(params)
    tip = np.array([0.004, -0.003, 0.002])
    theta = inverse_kinematics_unchecked(geometry, tip)
    error = np.abs(micro_approx.forward_kinematics(geometry, theta) - tip).max()
    assert error < 3e-6
    s = np.sin(theta)
    sigma = micro_approx._link_sines(geometry, s, np.cos(theta))
    with_l1 = geometry.A * s - geometry.L[0] * (1.0 - np.sqrt(1.0 - sigma**2)).sum(axis=-1)
    assert np.abs(with_l1 - tip).max() > 10 * error


@settings(max_examples=30, deadline=None)
@given(theta=angles, theta_dot=rates)
def test_jacobian_and_its_derivative_match_finite_differences(theta, theta_dot):
    h = 1e-6
    state = micro_approx.evaluate(GEOMETRY, theta, theta_dot)
    columns = [
        micro_approx.forward_kinematics(GEOMETRY, theta + h * u)
        - micro_approx.forward_kinematics(GEOMETRY, theta - h * u)
        for u in np.eye(3)
    ]
    np.testing.assert_allclose(state.J, np.stack(columns, axis=1) / (2 * h), atol=1e-9)
    J_dot = (
        micro_approx.jacobian(GEOMETRY, theta + h * theta_dot)
        - micro_approx.jacobian(GEOMETRY, theta - h * theta_dot)
    ) / (2 * h)
    np.testing.assert_allclose(state.J_dot, J_dot, atol=1e-8 * (1 + np.abs(theta_dot).max()))
    np.testing.assert_allclose(state.tip, micro_approx.forward_kinematics(GEOMETRY, theta))
