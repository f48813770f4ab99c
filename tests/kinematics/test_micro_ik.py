"""Tests of the exact micro inverse kinematics and workspace (mm_drake.kinematics.micro_ik)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from mm_drake.kinematics import micro_exact
from mm_drake.kinematics.micro_ik import MicroWorkspace, micro_ik
from mm_drake.params import MicroParams

WORKSPACE = MicroWorkspace.from_params(MicroParams())
GEOMETRY = WORKSPACE.geometry
H = WORKSPACE.half_width
tips = st.tuples(*[st.floats(-H, H)] * 3).map(np.array)
angles = st.tuples(*[st.floats(-0.3, 0.3)] * 3).map(np.array)


@settings(max_examples=100, deadline=None)
@given(tip=tips)
def test_fk_of_ik_returns_the_tip(tip):
    assume(WORKSPACE.in_workspace(tip))
    theta = WORKSPACE.inverse_kinematics(tip)
    np.testing.assert_allclose(micro_exact.forward_kinematics(GEOMETRY, theta), tip, atol=1e-9)


@settings(max_examples=100, deadline=None)
@given(theta=angles)
def test_ik_of_fk_returns_the_joints(theta):
    assume(WORKSPACE.in_joint_workspace(theta))
    tip = micro_exact.forward_kinematics(GEOMETRY, theta)
    np.testing.assert_allclose(WORKSPACE.inverse_kinematics(tip), theta, atol=1e-9)


def test_link_angles_on_the_axes_and_at_the_corner():
    # along x the y and z links tilt by asin(x / L), up to the arm end's drop A (1 - cos theta)
    face = WORKSPACE.link_angles(np.array([H, 0.0, 0.0]))
    assert face[1] == pytest.approx(math.asin(H / GEOMETRY.L[1]), rel=1e-5)
    assert np.all(np.degrees(face) < 10.0)
    assert WORKSPACE.in_workspace(np.array([H, 0.0, 0.0]))
    assert not WORKSPACE.in_workspace(np.array([H, H, H]))


def _radial_exit_distance(tip, n=600, seed=0):
    """Brute force: the nearest exit over many directions, by bisection on in_workspace."""
    directions = np.random.default_rng(seed).normal(size=(n, 3))
    directions /= np.linalg.norm(directions, axis=1)[:, None]
    lo, hi = np.zeros(n), np.full(n, 0.06)
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        inside = WORKSPACE.in_workspace(tip + mid[:, None] * directions)
        lo, hi = np.where(inside, mid, lo), np.where(inside, hi, mid)
    return lo.min()


@pytest.mark.parametrize(
    "tip", [[0.0, 0.0, 0.0], [0.005, -0.003, 0.002], [0.0, 0.012, 0.012], [0.015, 0.0, -0.014]]
)
def test_distance_to_boundary_matches_a_brute_force_search(tip):
    tip = np.array(tip)
    distance = WORKSPACE.distance_to_boundary(tip)
    # the brute force over finitely many directions can only overestimate the distance
    brute = _radial_exit_distance(tip)
    assert distance <= brute + 1e-9
    assert brute - distance < 2e-4


@settings(max_examples=50, deadline=None)
@given(tip=st.tuples(*[st.floats(-0.035, 0.035)] * 3).map(np.array))
def test_distance_sign_agrees_with_membership(tip):
    distance = WORKSPACE.distance_to_boundary(tip)
    assume(abs(distance) > 1e-9)
    assert (distance > 0) == bool(WORKSPACE.in_workspace(tip))


def test_ik_outside_says_how_far():
    with pytest.raises(ValueError, match=r"outside the micro workspace by at least 5\.000 mm"):
        WORKSPACE.inverse_kinematics(np.array([H + 0.005, 0.0, 0.0]))


def test_the_ik_kernel_flags_each_branch_that_cannot_reach():
    # z = 0.5 m is beyond every branch's reach; x = -0.2 m beyond the y branch's only
    theta = np.empty(3)
    assert not micro_ik(GEOMETRY.vector, np.array([0.0, 0.0, 0.5]), theta)
    assert np.all(np.isnan(theta))
    assert not micro_ik(GEOMETRY.vector, np.array([-0.2, 0.0, 0.0]), theta)
    assert np.isnan(theta[1]) and np.isfinite(theta[0]) and np.isfinite(theta[2])
    assert micro_ik(GEOMETRY.vector, np.zeros(3), theta)
    np.testing.assert_allclose(theta, 0.0, atol=1e-15)


def test_unreachable_tip_is_rejected():
    with pytest.raises(ValueError, match="out of reach"):
        WORKSPACE.distance_to_boundary(np.array([0.0, 0.0, 0.5]))


@pytest.mark.parametrize("tip", [np.zeros(2), np.array([0.0, np.inf, 0.0])])
def test_bad_tip_is_rejected(tip):
    with pytest.raises(ValueError, match="tip"):
        WORKSPACE.in_workspace(tip)
