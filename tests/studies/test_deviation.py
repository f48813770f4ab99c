"""The closed-form bound of the micro's deviation from its centre, and the deviation study."""

import json

import matplotlib.image
import numpy as np
import pytest
import scipy.signal

from mm_drake.studies import deviation
from mm_drake.studies.deviation import (
    ACCEPTANCE,
    LoopConstants,
    _macro,
    _saturated_macro,
    _step_response,
    _tool,
    deviation_bound,
    linear_deviation,
    run_study,
)

CONSTANTS = LoopConstants(
    mass=0.5,
    damping=44.0,
    stiffness=2000.0,
    k_p=95.0,
    k_d=19.3,
    acceleration_limit=2.0,
    reaction_time=0.011,
    servo_inertia=9.3,
    servo_stiffness=12000.0,
    servo_damping=600.0,
    servo_integral=36000.0,
)


def test_step_responses_by_residues_match_scipy():
    t = np.linspace(0.0, 1.5, 301)
    (tool_num, tool_den), (macro_num, macro_den) = _tool(CONSTANTS), _macro(CONSTANTS)
    systems = [
        (tool_num, tool_den),
        (macro_num, macro_den),
        (np.polymul(tool_num, macro_num), np.polymul(tool_den, macro_den)),
    ]
    for num, den in systems:
        _, expected = scipy.signal.step((num, den), T=t)
        np.testing.assert_allclose(_step_response(num, den, t), expected, atol=1e-9)
        # and its second derivative, by finite differences
        fine = np.linspace(0.0, 0.5, 50001)
        second = np.gradient(np.gradient(_step_response(num, den, fine), fine), fine)
        np.testing.assert_allclose(
            _step_response(num, den, fine, 2)[100:-100], second[100:-100], rtol=1e-3, atol=1e-3
        )
    assert np.all(_step_response(tool_num, tool_den, np.array([-0.1, -1e-9])) == 0.0)


def test_the_tool_under_a_long_push_settles_at_F_over_K_with_the_second_order_overshoot():
    t = np.linspace(0.0, 1.0, 100001)
    tool = linear_deviation(CONSTANTS, 5.0, 2.0, t)["tool"]
    d = 5.0 / CONSTANTS.stiffness
    zeta = CONSTANTS.damping / (2.0 * np.sqrt(CONSTANTS.stiffness * CONSTANTS.mass))
    overshoot = np.exp(-np.pi * zeta / np.sqrt(1.0 - zeta**2))
    assert tool.max() == pytest.approx(d * (1.0 + overshoot), rel=1e-6)
    assert tool[-1] == pytest.approx(d, rel=1e-6)


def test_the_saturated_macro_accelerates_at_its_limit_then_rides_the_switching_line():
    d, c = 0.005, CONSTANTS
    run = np.linspace(0.0, 2.0, 200001)
    x, v = _saturated_macro(c, d, run)
    # v is the derivative of x (finite differences), |dv/dt| <= a_M at the start
    np.testing.assert_allclose(np.gradient(x, run), v, atol=2e-5)
    accel = np.gradient(v, run)
    assert accel[1:100].max() == pytest.approx(c.acceleration_limit, rel=1e-6)
    slope = c.k_p / c.k_d
    late = run > 1.0
    np.testing.assert_allclose(v[late], slope * (d - x[late]), atol=1e-12)
    assert x[-1] == pytest.approx(d, rel=1e-3) and np.all(np.diff(x) >= 0.0)


def test_the_bound_picks_its_regime_from_the_macro_demand():
    fast = deviation_bound(CONSTANTS, 5.0, 0.2)
    slow = deviation_bound(
        LoopConstants(**{**CONSTANTS.__dict__, "acceleration_limit": 0.05}), 5.0, 0.2
    )
    assert fast["regime"] == "linear" and slow["regime"] == "saturated"
    assert fast["peak_demanded_acceleration_m_s2"] <= CONSTANTS.acceleration_limit
    # a macro that cannot follow leaves the micro at least the tool's own peak deflection less
    # the arm's full give under the push, F / k_x
    d = 5.0 / CONSTANTS.stiffness
    zeta = CONSTANTS.damping / (2.0 * np.sqrt(CONSTANTS.stiffness * CONSTANTS.mass))
    peak = d * (1.0 + np.exp(-np.pi * zeta / np.sqrt(1.0 - zeta**2)))
    assert peak - 5.0 / CONSTANTS.servo_stiffness <= slow["bound_m"] <= peak
    assert slow["acceleration_ratio"] == pytest.approx(0.05 / (5.0 / CONSTANTS.mass))


def test_quick_study_against_the_closed_loop(tmp_path, monkeypatch):
    result = run_study(tmp_path, quick=True)
    data = json.loads((tmp_path / "deviation.json").read_text())
    assert data == json.loads(json.dumps(result))
    assert len(data["grid"]) == 2 and not data["failed"]
    regimes = {r["acceleration_limit"]: r["regime"] for r in data["grid"]}
    assert regimes == {0.1: "saturated", 2.0: "linear"}
    for record in data["grid"]:
        assert record["relative_error"] == pytest.approx(
            (record["bound_m"] - record["simulated_m"]) / record["simulated_m"]
        )
        assert record["macro_limit_active"] == (record["regime"] == "saturated")
    assert data["bound_max_rel_error"] == max(abs(r["relative_error"]) for r in data["grid"])
    assert data["bound_max_rel_error"] <= ACCEPTANCE
    assert data["half_workspace_region"]
    assert matplotlib.image.imread(tmp_path / "deviation.png").shape[1] > 600
    # the runs of an earlier study are reused, the bounds computed again: no simulation
    monkeypatch.setattr(deviation, "simulate_case", lambda case: pytest.fail("simulated"))
    again = run_study(tmp_path / "again", quick=True, reuse=tmp_path / "deviation.json")
    assert again["grid"] == result["grid"]


@pytest.mark.slow
def test_full_study(tmp_path):
    result = run_study(tmp_path)
    assert len(result["grid"]) == 54 and not result["failed"]
    assert result["bound_max_rel_error"] is not None


def test_both_studies_are_registered_with_the_cli():
    from mm_drake import cli
    from mm_drake.studies.cli import run_studya

    for name in ("deviation", "model-error"):
        args = cli.build_parser().parse_args(["study", name, "--quick", "--out", "x"])
        assert args.study == name and args.quick and args.func is run_studya
