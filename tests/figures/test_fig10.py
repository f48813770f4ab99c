"""Tests of the Figure 10 reproduction (mm_drake.figures.fig10)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mm_drake.figures.fig10 import (
    NEWTONS_PER_LBF,
    PAPER_DIRECTION_BOUND_DEG,
    PAPER_MAGNITUDE_BOUND_PCT,
    Figure10Params,
    ForceErrorStudy,
    write_fig10,
)

SMALL = Figure10Params(offsets=21, grid=5)


@pytest.fixture(scope="module")
def fig10(tmp_path_factory):
    out = tmp_path_factory.mktemp("fig10")
    summary = write_fig10(out, SMALL)
    return out, summary


def test_writes_the_json_and_both_plots(fig10):
    out, summary = fig10
    data = json.loads((out / "fig10.json").read_text())
    assert data == json.loads(json.dumps(summary))
    for key in (
        "offsets_m",
        "fig10a",
        "fig10b",
        "max_magnitude_error_pct",
        "max_direction_error_deg",
        "workspace_grid",
    ):
        assert key in data
    assert len(data["offsets_m"]) == 21 and len(data["fig10b"]) == 3
    for name in ("fig10a.png", "fig10b.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    np.testing.assert_allclose(data["force_N"], 17.7929, rtol=1e-4)
    expected_max = max(max(s["magnitude_error_pct"]) for s in [data["fig10a"], *data["fig10b"]])
    assert data["max_magnitude_error_pct"] == expected_max


def test_error_vanishes_at_the_centre_and_grows_towards_the_edge(fig10):
    _, data = fig10
    offsets = np.array(data["offsets_m"])
    magnitude = np.array(data["fig10a"]["magnitude_error_pct"])
    direction = np.array(data["fig10a"]["direction_error_deg"])
    centre = int(np.argmin(np.abs(offsets)))
    # the approximate kinematics are exact at the centre (micro_approx)
    assert magnitude[centre] < 1e-9 and direction[centre] < 1e-6
    assert np.all(np.diff(direction[centre:]) > 0) and np.all(np.diff(direction[: centre + 1]) < 0)
    assert np.all(np.diff(magnitude[centre:]) > 0)


def test_paper_bounds_hold_within_20_mm_of_the_centre(fig10):
    # paper §3.0: <= 2 % and <= 1 deg. With this geometry they hold up to 20 mm along x; at the
    # 25 mm edge (links at 9.6 deg) the one-pass approximation reaches about 2.9 % and 1.15 deg
    _, data = fig10
    offsets = np.array(data["offsets_m"])
    inner = np.abs(offsets) <= 0.020 + 1e-12
    for sweep in [data["fig10a"], *data["fig10b"]]:
        assert np.max(np.array(sweep["direction_error_deg"])[inner]) <= PAPER_DIRECTION_BOUND_DEG
    assert np.max(np.array(data["fig10a"]["magnitude_error_pct"])[inner]) <= (
        PAPER_MAGNITUDE_BOUND_PCT
    )


def test_the_two_laws_agree_exactly_at_the_centre_for_any_velocity():
    study = ForceErrorStudy.nominal()
    f_exact, f_approx = study.forces(np.zeros(3), np.array([0.3, -0.2, 0.1]))
    np.testing.assert_allclose(f_approx, f_exact, rtol=1e-12, atol=1e-12)
    # at rest at the centre J = A I, so F = Lambda M_s^-1 F_ext - F_ext - M_T R^T g with
    # Lambda = M_T + I_arm / A^2 (micro_dynamics), R = diag(1, -1, -1) (tool pointing down)
    f_rest, _ = study.forces(np.zeros(3), np.zeros(3))
    robot = study.robot
    m_t = np.array(robot.micro.tip_mass_per_axis(robot.tool.spindle_mass))
    lam = m_t + np.array(robot.micro.arm_inertia) / np.array(robot.micro.arm_length) ** 2
    f_ext = np.full(3, 4 * NEWTONS_PER_LBF)
    expected = lam / np.array(study.impedance.mass) * f_ext - f_ext - m_t * [0.0, 0.0, 9.81]
    np.testing.assert_allclose(f_rest, expected, rtol=1e-12)


def test_bad_sampling_is_rejected(tmp_path):
    with pytest.raises(ValueError, match="offsets"):
        write_fig10(tmp_path, Figure10Params(offsets=0))
