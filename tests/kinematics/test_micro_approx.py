"""Tests of the paper's approximate micro kinematics (mm_drake.kinematics.micro_approx)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mm_drake.kinematics import micro_approx, micro_exact
from mm_drake.kinematics.micro_geometry import MicroGeometry
from mm_drake.kinematics.micro_ik import inverse_kinematics_unchecked
from mm_drake.params import MicroParams

GEOMETRY = MicroGeometry.from_params(MicroParams())
angles = st.tuples(*[st.floats(-0.3, 0.3)] * 3).map(np.array)
rates = st.tuples(*[st.floats(-5.0, 5.0)] * 3).map(np.array)


def link_sines(geometry: MicroGeometry, tip: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """sigma_kj = (tip - P_k(theta_k)) . e_j / L_k for j != k (zero on the diagonal): the sines
    of the link angles of a tip, from the arm ends' definition."""
    P = geometry.pivot + geometry.A[:, None] * (
        np.sin(theta)[:, None] * geometry.e + np.cos(theta)[:, None] * geometry.r
    )
    return (1.0 - np.eye(3)) * ((tip - P) @ geometry.e.T) / geometry.L[:, None]


def test_exact_at_the_centre():
    approx = micro_approx.evaluate(GEOMETRY, np.zeros(3))
    exact = micro_exact.evaluate(GEOMETRY, np.zeros(3))
    np.testing.assert_allclose(approx.tip, exact.tip, atol=1e-15)
    np.testing.assert_allclose(approx.J, exact.J, atol=1e-15)


def test_one_pass_error_grows_towards_the_edge_along_each_axis():
    offsets = np.linspace(0.0, 0.025, 11)
    for axis in range(3):
        tips = np.zeros((offsets.size, 3))
        tips[:, axis] = offsets
        theta = inverse_kinematics_unchecked(GEOMETRY, tips)
        error = np.linalg.norm(
            micro_approx.forward_kinematics(GEOMETRY, theta, passes=1) - tips, axis=1
        )
        assert np.all(np.diff(error) > 0.0)
        # a first-order tip error feeds a quadratic link term: fourth order in the offset
        assert 12.0 < error[2] / error[1] < 20.0
        assert error[-1] < 1e-4


def test_each_pass_shrinks_the_error_on_the_axes():
    # on an axis every link has at most one non-zero link angle, so the separable form is exact
    # there and the passes converge to the exact tip (contraction factor ~ the link sines)
    tips = np.array([[0.025, 0.0, 0.0], [0.0, -0.025, 0.0], [0.0, 0.0, 0.025]])
    theta = inverse_kinematics_unchecked(GEOMETRY, tips)
    exact_J = micro_exact.jacobian(GEOMETRY, theta)
    tip_errors, J_errors = [], []
    for passes in range(1, 6):
        state = micro_approx.evaluate(GEOMETRY, theta, passes=passes)
        tip_errors.append(np.abs(state.tip - tips).max())
        J_errors.append(np.abs(state.J - exact_J).max())
    assert np.all(np.diff(np.log(tip_errors)) < np.log(0.25))
    assert np.all(np.diff(np.log(J_errors)) < np.log(0.25))
    assert tip_errors[-1] < 1e-8


def test_many_passes_reach_the_fixed_point_of_the_paper_formula():
    # Tip = A s - L sum (1 - sqrt(1 - sigma(Tip)^2)) off the axes; it differs from the exact tip
    # X only by the separable form's terms d_k = L_k sin^2(alpha_k) sin^2(beta_k) / 4, fed
    # through the other links: (I + Q) (Tip - X) = d to first order, Q_kj = d(1 - cos)/d sigma
    tip = np.array([0.015, -0.015, 0.015])
    theta = inverse_kinematics_unchecked(GEOMETRY, tip)
    fixed = micro_approx.forward_kinematics(GEOMETRY, theta, passes=40)
    sigma = link_sines(GEOMETRY, fixed, theta)
    residual = GEOMETRY.A * np.sin(theta) - GEOMETRY.L * (1 - np.sqrt(1 - sigma**2)).sum(-1)
    np.testing.assert_allclose(residual, fixed, atol=1e-15)
    exact_sigma = link_sines(GEOMETRY, tip, theta)
    separable = GEOMETRY.L * (exact_sigma**2).prod(axis=-1, where=exact_sigma != 0) / 4
    q = exact_sigma / np.sqrt(1 - exact_sigma**2)
    np.testing.assert_allclose(fixed - tip, np.linalg.solve(np.eye(3) + q, separable), rtol=0.02)
    # each pass is a contraction towards the fixed point (factor ~ the link sines, here 0.1)
    distance = [
        np.abs(micro_approx.forward_kinematics(GEOMETRY, theta, n) - fixed).max()
        for n in range(1, 6)
    ]
    assert np.all(np.diff(np.log(distance)) < np.log(0.25))


def test_bad_pass_counts_are_rejected():
    for bad in (0, -1, 1.5, True, "2"):
        with pytest.raises(ValueError, match="passes"):
            micro_approx.ApproxMicroKinematics(GEOMETRY, bad)
        with pytest.raises(ValueError, match="passes"):
            micro_approx.forward_kinematics(GEOMETRY, np.zeros(3), passes=bad)


def test_each_branch_uses_its_own_link_length():
    # the paper prints L1 in all three lines; with unequal links that typo costs an order of
    # magnitude in accuracy near the centre
    params = MicroParams(link_length=[0.15, 0.20, 0.25])
    geometry = MicroGeometry.from_params(params)
    tip = np.array([0.004, -0.003, 0.002])
    theta = inverse_kinematics_unchecked(geometry, tip)
    error = np.abs(micro_approx.forward_kinematics(geometry, theta, passes=1) - tip).max()
    assert error < 3e-6
    s = np.sin(theta)
    sigma = link_sines(geometry, geometry.A * s, theta)
    with_l1 = geometry.A * s - geometry.L[0] * (1.0 - np.sqrt(1.0 - sigma**2)).sum(axis=-1)
    assert np.abs(with_l1 - tip).max() > 10 * error


@settings(max_examples=30, deadline=None, derandomize=True)
@given(theta=angles, theta_dot=rates, passes=st.integers(1, 5))
def test_jacobian_and_its_derivative_match_finite_differences(theta, theta_dot, passes):
    h = 1e-6
    kinematics = micro_approx.ApproxMicroKinematics(GEOMETRY, passes)
    state = kinematics.evaluate(theta, theta_dot)
    columns = [kinematics.tip(theta + h * u) - kinematics.tip(theta - h * u) for u in np.eye(3)]
    np.testing.assert_allclose(state.J, np.stack(columns, axis=1) / (2 * h), atol=1e-9)
    J_dot = (
        kinematics.jacobian(theta + h * theta_dot) - kinematics.jacobian(theta - h * theta_dot)
    ) / (2 * h)
    np.testing.assert_allclose(state.J_dot, J_dot, atol=1e-8 * (1 + np.abs(theta_dot).max()))
    np.testing.assert_allclose(state.tip, kinematics.tip(theta), rtol=0, atol=1e-16)
    np.testing.assert_allclose(state.tip_dot, state.J @ theta_dot, rtol=1e-12, atol=1e-15)


@settings(max_examples=30, deadline=None, derandomize=True)
@given(theta=angles, theta_dot=rates, passes=st.integers(1, 5))
def test_tip_rates_match_finite_differences_along_theta_dot(theta, theta_dot, passes):
    # tip_dot = d/dt tip(theta + t theta_dot) and J_dot theta_dot = d/dt (J theta_dot) at fixed
    # theta_dot, from the kernel's own tip and J theta_dot at theta +- h theta_dot
    h = 1e-6
    kinematics = micro_approx.ApproxMicroKinematics(GEOMETRY, passes)
    tip, tip_dot, bias = kinematics.tip_rates(theta, theta_dot)
    ahead = np.array(kinematics.tip_rates(theta + h * theta_dot, theta_dot))
    behind = np.array(kinematics.tip_rates(theta - h * theta_dot, theta_dot))
    scale = 1 + np.abs(theta_dot).max()
    np.testing.assert_allclose(tip, kinematics.tip(theta), rtol=0, atol=1e-16)
    np.testing.assert_allclose(tip_dot, (ahead[0] - behind[0]) / (2 * h), atol=1e-9 * scale)
    np.testing.assert_allclose(bias, (ahead[1] - behind[1]) / (2 * h), atol=1e-8 * scale**2)


def test_batched_evaluation_loops_over_every_configuration():
    # the batch (with theta_dot broadcast) puts configuration i's result at index i
    theta = np.random.default_rng(3).uniform(-0.2, 0.2, (2, 2, 3))
    theta_dot = np.random.default_rng(4).uniform(-3, 3, 3)
    batch = micro_approx.evaluate(GEOMETRY, theta, theta_dot)
    assert batch.J.shape == (2, 2, 3, 3) and batch.tip_dot.shape == (2, 2, 3)
    for i in np.ndindex(2, 2):
        single = micro_approx.evaluate(GEOMETRY, theta[i], theta_dot)
        for field in ("tip", "tip_dot", "J", "J_dot"):
            np.testing.assert_array_equal(getattr(batch, field)[i], getattr(single, field))
    np.testing.assert_array_equal(micro_approx.jacobian(GEOMETRY, theta), batch.J)
    np.testing.assert_array_equal(micro_approx.forward_kinematics(GEOMETRY, theta), batch.tip)


@pytest.mark.parametrize(
    ("theta", "theta_dot", "match"),
    [
        (np.zeros(2), np.zeros(3), "theta"),
        (np.array([0.0, np.nan, 0.0]), np.zeros(3), "theta"),
        (np.zeros(3), np.array([np.inf, 0.0, 0.0]), "theta_dot"),
        (np.full(3, 1.5), np.zeros(3), "outside the domain"),
    ],
)
def test_bad_joint_states_are_rejected(theta, theta_dot, match):
    kinematics = micro_approx.ApproxMicroKinematics(GEOMETRY)
    with pytest.raises(ValueError, match=match):
        kinematics.evaluate(theta, theta_dot)
    with pytest.raises(ValueError, match=match):
        kinematics.tip_rates(theta, theta_dot)
