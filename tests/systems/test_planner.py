"""TrajectoryPlanner: ports, sampling, and the equilibrium-point law of §3.0 in closed form."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydrake.systems.analysis import Simulator

from mm_drake.layouts import PLANNER_TARGETS
from mm_drake.params.planner import PlannerParams
from mm_drake.plan import APPROACH, HOLD, LEAVE, PRESS, SLIDE, cruise, leg_duration, min_jerk
from mm_drake.scenario import load_scenario
from mm_drake.surfaces import contact_stiffness
from mm_drake.systems.planner import TrajectoryPlanner


@pytest.fixture
def scenario():
    return load_scenario("approach_slide_leave")


def test_ports(scenario):
    dut = TrajectoryPlanner(scenario)
    assert dut.num_input_ports() == 1
    assert dut.get_input_port(0).get_name() == "safety_mode"
    assert dut.get_input_port(0).size() == 1
    sizes = {
        dut.get_output_port(i).get_name(): dut.get_output_port(i).size()
        for i in range(dut.num_output_ports())
    }
    assert sizes == {
        "targets": 18,
        "o_d": 3,
        "f_desired": 3,
        "phase": 1,
        "x_eq": 3,
        "xd_eq": 3,
        "xdd_eq": 3,
        "Ms": 3,
        "Cs": 3,
        "Ks": 3,
    }
    assert not dut.HasAnyDirectFeedthrough()
    context = dut.CreateDefaultContext()
    targets = PLANNER_TARGETS.unpack(dut.GetOutputPort("targets").Eval(context))
    for name, value in targets.items():
        np.testing.assert_array_equal(dut.GetOutputPort(name).Eval(context), value)


def test_outputs_are_sampled_and_held(scenario):
    dut = TrajectoryPlanner(scenario)
    simulator = Simulator(dut)
    context = simulator.get_mutable_context()
    period = PlannerParams().period
    simulator.AdvanceTo(500 * period + 0.75 * period)
    held = dut.GetOutputPort("x_eq").Eval(dut.GetMyContextFromRoot(context))
    np.testing.assert_array_equal(held, dut.plan.evaluate(500 * period).x)
    assert not np.allclose(held, dut.plan.evaluate(500.75 * period).x)


def test_rest_point_is_inside_the_surface_by_the_compliances(scenario):
    plan = TrajectoryPlanner(scenario).plan
    t0, t1 = plan.phase_times(PRESS)
    sample = plan.evaluate(0.5 * (t0 + t1))
    robot = scenario.robot
    top = robot.workpiece.position[2]
    reach = robot.tool.tool_length + robot.tool.pad_radius
    force = scenario.task.desired_force_N
    stiffness = scenario.impedance.stiffness[2]
    expected = top + reach - force / contact_stiffness(robot) - force / stiffness
    assert sample.x[2] == pytest.approx(expected, abs=1e-12)
    np.testing.assert_allclose(sample.f_desired, [0.0, 0.0, force])
    np.testing.assert_allclose(sample.o_d, [0.0, 0.0, -1.0])


def test_phases_in_order_and_slide_at_speed(scenario):
    plan = TrajectoryPlanner(scenario).plan
    starts = [plan.phase_times(p)[0] for p in (HOLD, APPROACH, PRESS, SLIDE, LEAVE)]
    assert starts == sorted(starts)
    t0, t1 = plan.phase_times(SLIDE)
    mid = plan.evaluate(0.5 * (t0 + t1))
    assert np.linalg.norm(mid.xd) == pytest.approx(0.05)
    travel = np.linalg.norm(plan.evaluate(t1 - 1e-9).x - plan.evaluate(t0).x)
    assert travel == pytest.approx(0.16, abs=1e-6)


@pytest.mark.parametrize("name", ["approach_slide_leave", "polish_incline", "polish_curved"])
def test_derivatives_match_finite_differences(name):
    plan = TrajectoryPlanner(load_scenario(name)).plan
    h = 1e-6
    for t in np.linspace(0.01, plan.task_end - 0.01, 97):
        numeric_v = (plan.evaluate(t + h).x - plan.evaluate(t - h).x) / (2 * h)
        numeric_a = (plan.evaluate(t + h).xd - plan.evaluate(t - h).xd) / (2 * h)
        np.testing.assert_allclose(plan.evaluate(t).xd, numeric_v, atol=1e-5)
        np.testing.assert_allclose(plan.evaluate(t).xdd, numeric_a, atol=1e-3)


def test_curved_surface_rest_points_lie_on_the_offset_cylinder():
    scenario = load_scenario("polish_curved")
    plan = TrajectoryPlanner(scenario).plan
    wp, tool = scenario.robot.workpiece, scenario.robot.tool
    centre = np.array(wp.position) - np.array([0.0, 0.0, wp.curvature_radius])
    force = scenario.task.desired_force_N
    stiffness = scenario.impedance.stiffness[0]
    assert scenario.impedance.stiffness == [stiffness] * 3
    radius = (
        wp.curvature_radius
        + tool.tool_length
        + tool.pad_radius
        - force / contact_stiffness(scenario.robot)
        - force / stiffness
    )
    t0, t1 = plan.phase_times(SLIDE)
    for t in np.linspace(t0, t1, 11)[:-1]:
        sample = plan.evaluate(t)
        offset = sample.x - centre
        assert np.hypot(offset[0], offset[2]) == pytest.approx(radius, abs=1e-12)
        np.testing.assert_allclose(
            -sample.o_d[[0, 2]], offset[[0, 2]] / np.hypot(*offset[[0, 2]]), atol=1e-15
        )


SOFTER = (
    "impedance_schedule=[{start_s: 2.0, mass: [0.2,0.2,0.2], damping: [20,20,20],"
    " stiffness: [500,500,500]}]"
)


def test_impedance_schedule_switches():
    scenario = load_scenario("approach_slide_leave", [SOFTER])
    dut = TrajectoryPlanner(scenario)
    stiffness = PLANNER_TARGETS.slice("Ks")
    np.testing.assert_array_equal(
        dut.sample(1.99)["targets"][stiffness], scenario.impedance.stiffness
    )
    np.testing.assert_array_equal(dut.sample(2.0)["targets"][stiffness], [500.0] * 3)


@pytest.mark.parametrize("start", [1.2, 2.0])
def test_force_stays_at_f_d_when_the_stiffness_changes_in_contact(start):
    """K_s drops from 1000 to 500 N/m during the press (1.2 s) or the slide (2.0 s). The tool
    at rest between the target spring K_s (from X_0) and the contact k_e (from the surface) is
    two springs in series along the normal: with h the height of X_0 above the surface point
    and l the pad's reach, k_e (l - y) = K_s (y - h) gives the tip height y and the contact
    force k_e (l - y). That force is F_d before and after the change, with the K_s the
    planner sends at each instant."""
    schedule = SOFTER.replace("start_s: 2.0", f"start_s: {start}")
    scenario = load_scenario("approach_slide_leave", [schedule])
    dut = TrajectoryPlanner(scenario)
    plan = dut.plan
    robot = scenario.robot
    k_e = contact_stiffness(robot)
    reach = robot.tool.tool_length + robot.tool.pad_radius
    top = robot.workpiece.position[2]
    assert plan.phase_times(PRESS)[0] < start < plan.phase_times(SLIDE)[1]
    t0, t1 = plan.phase_times(PRESS)[0], plan.phase_times(SLIDE)[1]
    forces = []
    for t in np.linspace(t0, t1, 41)[:-1]:
        targets = PLANNER_TARGETS.unpack(dut.sample(t)["targets"])
        k_s = targets["Ks"][2]
        h = targets["x_eq"][2] - top
        y = (k_e * reach + k_s * h) / (k_e + k_s)
        forces.append(k_e * (reach - y))
    np.testing.assert_allclose(forces, scenario.task.desired_force_N, rtol=1e-9)


@settings(max_examples=50, deadline=None)
@given(st.floats(0.01, 0.3), st.floats(0.01, 0.2), st.floats(0.05, 0.5))
def test_cruise_profile_is_consistent(length, speed, ramp):
    total = leg_duration(length, speed, ramp)
    assert cruise(total, length, speed, ramp)[0] == pytest.approx(length)
    assert cruise(0.0, length, speed, ramp)[1] == 0.0
    assert cruise(total, length, speed, ramp)[1] == pytest.approx(0.0, abs=1e-12)
    ts = np.linspace(0.0, total, 400)
    s = np.array([cruise(t, length, speed, ramp)[0] for t in ts])
    assert np.all(np.diff(s) >= -1e-15)
    assert np.max(np.array([cruise(t, length, speed, ramp)[1] for t in ts])) <= speed + 1e-12


def test_min_jerk_boundary_values():
    assert min_jerk(0.0) == (0.0, 0.0, 0.0)
    s, ds, dds = min_jerk(1.0)
    assert (s, ds, dds) == pytest.approx((1.0, 0.0, 0.0))
    assert min_jerk(0.5)[1] == pytest.approx(1.875)


def test_outside_run_the_task_pauses_and_resumes_where_it_paused(scenario):
    """Hold from mid-slide for 0.2 s: X_0 stops along the path (only the retreat along the
    normal moves it), X_0' along the path is zero, and after the hold the plan continues from
    the plan time it paused at: the sample at t is the plan's at t - 0.2 s (plus the retreat's
    return along the normal, which the comparison removes)."""
    from mm_drake.dynamics.safety_law import MODE_HOLD, MODE_RUN

    dut = TrajectoryPlanner(scenario)
    period = PlannerParams().period
    simulator = Simulator(dut)
    context = simulator.get_mutable_context()
    mode = dut.GetInputPort("safety_mode")
    start = 2.0
    mode.FixValue(context, [MODE_RUN])
    simulator.AdvanceTo(start - 0.5 * period)
    assert dut.plan.evaluate(start).phase == SLIDE
    mode.FixValue(context, [MODE_HOLD])
    o_d = dut.GetOutputPort("o_d").Eval(context)

    def along_path(x):
        return x - np.dot(x, o_d) * o_d

    x_paused = along_path(dut.plan.evaluate(start).x)
    for k in range(1, 100):
        simulator.AdvanceTo(start + k * period + 0.5 * period)
        np.testing.assert_allclose(along_path(dut.GetOutputPort("x_eq").Eval(context)), x_paused)
        np.testing.assert_allclose(along_path(dut.GetOutputPort("xd_eq").Eval(context)), 0.0)
    mode.FixValue(context, [MODE_RUN])
    resume = start + 100 * period
    simulator.AdvanceTo(resume + 50 * period + 0.5 * period)
    expected = dut.plan.evaluate(resume + 50 * period - 100 * period).x
    np.testing.assert_allclose(
        along_path(dut.GetOutputPort("x_eq").Eval(context)), along_path(expected), atol=1e-12
    )


@pytest.mark.parametrize("phase", [HOLD, APPROACH, PRESS, SLIDE, LEAVE])
def test_a_sample_cannot_change_the_plan(scenario, phase):
    """evaluate returns the plan's constant vectors themselves (no copy a tick), read-only: a
    caller writing into a sample raises instead of changing every later sample."""
    plan = TrajectoryPlanner(scenario).plan
    t0, t1 = plan.phase_times(phase)
    t = 0.5 * (t0 + t1)
    fields = ("x", "xd", "xdd", "o_d", "f_desired")
    before = [getattr(plan.evaluate(t), name) for name in fields]
    expected = [np.array(v, copy=True) for v in before]
    for vector in before:
        try:
            vector += 1.0
        except ValueError:
            pass  # a read-only constant
    after = plan.evaluate(t)
    for vector, value in zip([getattr(after, name) for name in fields], expected, strict=True):
        np.testing.assert_array_equal(vector, value)
