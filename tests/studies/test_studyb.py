"""The commercial-macro and bandwidth studies: their estimators against closed forms, their
short forms writing JSON and PNG, the full forms (slow)."""

import cmath
import json
import math

import matplotlib.image
import numpy as np
import pytest

from mm_drake.scenario import load_scenario
from mm_drake.studies import bandwidth, commercial_macro


def _sweep_plan(parts):
    scenario = load_scenario("approach_slide_leave")
    return bandwidth.ForceSweepPlan(scenario, 0.5, parts, 2.0)


def test_bandwidth_of_a_first_order_response_is_its_corner():
    corner = 17.0
    f = np.asarray(bandwidth.FREQUENCIES)
    response = dict(
        frequency_hz=f.tolist(), magnitude=(1 / np.sqrt(1 + (f / corner) ** 2)).tolist()
    )
    band, lower = bandwidth.bandwidth_hz(response)
    assert not lower
    assert band == pytest.approx(corner, rel=0.05)
    flat = dict(frequency_hz=f.tolist(), magnitude=np.ones_like(f).tolist())
    assert bandwidth.bandwidth_hz(flat) == (f[-1], True)


def test_frequency_fit_recovers_gain_and_phase():
    plan = _sweep_plan(bandwidth.segments((3.0, 40.0)))
    t = np.arange(0.0, plan.sweep_end, 1e-3)
    phi = np.array([plan.phase_at(x) for x in t])
    gains = np.where(t < 0.5 + 4 / 3.0, 0.9, 0.4)
    lags = np.where(t < 0.5 + 4 / 3.0, 0.3, 1.2)
    desired = 10.0 + 2.0 * np.sin(phi)
    force = 10.0 + 2.0 * gains * np.sin(phi - lags)
    n = np.array([0.0, 0.0, 1.0])
    log = dict(
        t=t,
        o_d=np.tile(-n, (len(t), 1)),
        contact_force_W=np.outer(force, n),
        desired_force_W=np.outer(desired, n),
    )
    response = bandwidth.frequency_response(log, plan)
    np.testing.assert_allclose(response["magnitude"], [0.9, 0.4], rtol=1e-6)
    np.testing.assert_allclose(response["phase_deg"], np.degrees([-0.3, -1.2]), atol=1e-4)


def test_force_sweep_moves_the_equilibrium_by_the_contact_models_compliance():
    plan = _sweep_plan(bandwidth.segments((5.0,)))
    base = bandwidth.EquilibriumPlan(load_scenario("approach_slide_leave"))
    t = 0.5 + 0.05
    sample, nominal = plan.evaluate(t), base.evaluate(t)
    n = -sample.o_d
    delta = float(n @ (sample.f_desired - nominal.f_desired))
    assert delta == pytest.approx(2.0 * math.sin(2 * math.pi * 5.0 * 0.05))
    from mm_drake.surfaces import contact_stiffness

    scenario = load_scenario("approach_slide_leave")
    compliance = 1 / contact_stiffness(scenario.robot) + 1 / scenario.impedance.stiffness[2]
    np.testing.assert_allclose(sample.x - nominal.x, -n * delta * compliance, atol=1e-15)


def test_effective_inertia_of_a_falling_free_mass():
    """A 0.3 kg mass falling under gravity, pushed by F along -z for T: m back from F T / dv."""
    mass, dt = 0.3, 1e-3
    t = np.arange(0.0, 0.4, dt)
    t0, t1 = bandwidth.PUSH_AT_S, bandwidth.PUSH_AT_S + bandwidth.PUSH_S
    a = -9.81 - np.where((t >= t0) & (t < t1), bandwidth.PUSH_N / mass, 0.0)
    # Exact integration of the piecewise-constant acceleration on a fine grid, sampled.
    fine = np.arange(0.0, 0.4, dt / 100)
    af = -9.81 - np.where((fine >= t0) & (fine < t1), bandwidth.PUSH_N / mass, 0.0)
    v = np.concatenate([[0.0], np.cumsum(af[:-1]) * dt / 100])
    z = np.concatenate([[0.0], np.cumsum(v[:-1]) * dt / 100])[::100]
    assert len(z) == len(t) and a.shape == t.shape
    log = dict(t=t, p_WTool=np.column_stack([0 * z, 0 * z, z]))
    assert bandwidth.effective_inertia(log)["effective_inertia_kg"] == pytest.approx(mass, rel=0.03)


def test_macro_only_design_margins_match_the_loop_evaluated_numerically():
    design = bandwidth.macro_only_design(2.0e4)
    wn = 2 * np.pi * bandwidth.SERVO_MODEL_HZ
    wc, tau = design["crossover_rad_s"], bandwidth.MACRO_LOOP_DELAY_S
    gain = design["gain_m_per_Ns"] * 2.0e4

    def loop(w):
        return gain / (1j * w) / (1 + 1j * w / wn) ** 2 * cmath.exp(-1j * w * tau)

    assert abs(loop(wc)) == pytest.approx(1.0, rel=1e-9)
    assert math.degrees(cmath.phase(loop(wc))) + 180 == pytest.approx(60.0, abs=1e-3)
    w = np.linspace(wc, 20 * wn, 200001)
    phases = np.unwrap(np.angle([loop(x) for x in w]))
    k = int(np.argmax(phases < -np.pi))
    assert 1 / abs(loop(w[k])) == pytest.approx(design["gain_margin"], rel=1e-3)


def test_commercial_macro_quick_study(tmp_path):
    result = commercial_macro.run_study(tmp_path, quick=True)
    data = json.loads((tmp_path / "commercial_macro.json").read_text())
    assert data == json.loads(json.dumps(result))
    assert [c["label"] for c in data["cases"]] == ["franka_fci", "kuka_rsi_12ms"]
    for case in data["cases"]:
        figures = case["figures"]
        assert 0.0 < figures["normal_force_rms_error_N"] < 10.0
        assert 5.0 < figures["first_touch_peak_N"] < 30.0
        assert 0.0 < figures["max_micro_offset_m"] < 0.05
        assert case["served"] == (not case["reasons"])
    assert set(data["boundary"]) == {"franka_fci", "kuka_rsi_12ms"}
    assert matplotlib.image.imread(tmp_path / "commercial_macro.png").shape[1] > 1000


def test_bandwidth_quick_study(tmp_path):
    result = bandwidth.run_study(tmp_path, quick=True)
    data = json.loads((tmp_path / "bandwidth.json").read_text())
    for key in ("macro_micro_bandwidth_hz", "macro_only_bandwidth_hz", "ratio",
                "effective_tip_inertia_kg"):  # fmt: skip
        assert math.isfinite(data[key]) and data[key] > 0.0
    assert data["ratio"] == pytest.approx(
        data["macro_micro_bandwidth_hz"] / data["macro_only_bandwidth_hz"]
    )
    # The low-frequency gain is near 1 for both (F follows a slow F_d).
    for name in ("macro_micro", "macro_only"):
        assert data["curves"][name]["magnitude"][0] == pytest.approx(1.0, abs=0.25)
    assert result["finite"] == dict(macro_micro=True, macro_only=True)
    for name in ("bandwidth_bode.png", "bandwidth_impulse.png"):
        assert matplotlib.image.imread(tmp_path / name).shape[0] > 300


@pytest.mark.slow
def test_commercial_macro_full_study(tmp_path):
    data = commercial_macro.run_study(tmp_path)
    labels = [c["label"] for c in data["cases"]]
    assert len(labels) >= 7 and set(commercial_macro.PRODUCTS) <= set(labels)
    assert set(data["boundary"]) == set(commercial_macro.BOUNDARY_INTERFACES)
    assert (tmp_path / "commercial_macro.png").exists()


@pytest.mark.slow
def test_bandwidth_full_study(tmp_path):
    data = bandwidth.run_study(tmp_path)
    assert len(data["curves"]["macro_micro"]["frequency_hz"]) == len(bandwidth.FREQUENCIES)
    # Khatib: the macro-micro tool feels no more inertia than the micro alone, and far less
    # than the macro with the micro locked.
    assert data["effective_tip_inertia_kg"] <= data["khatib_bound_kg"]
    assert data["macro_only_tip_inertia_kg"] > 10 * data["khatib_bound_kg"]
    assert data["macro_micro_bandwidth_hz"] > data["macro_only_bandwidth_hz"]
