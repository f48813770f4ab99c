"""The safety monitor alone: its ports, each reaction on known inputs, its gate, the planner's
retreat. Expectations are the documented thresholds and hand-computed tick counts."""

import numpy as np
import pytest

from mm_drake.dynamics.micro_dynamics import MicroDynamics
from mm_drake.dynamics.safety_law import (
    MODE_HOLD,
    MODE_RETREAT,
    MODE_RUN,
    MODE_STOP,
    OBSERVER_SETTLE_TIME,
    REASON_CONTACT_LOST,
    REASON_FORCE_LIMIT,
    REASON_FORCE_RELATIVE,
    REASON_FORCE_RESIDUAL,
    REASON_GAUGE_DEGRADED,
    REASON_GAUGE_NEEDED,
    REASON_MACRO_ENCODER,
    REASON_MACRO_VELOCITY,
    REASON_MICRO_ENCODER,
    REASON_MICRO_STUCK,
    REASON_MICRO_VELOCITY,
    REASON_NONE,
    apply_gate,
    retreat_distance,
    retreat_update,
)
from mm_drake.layouts import (
    FORCE_READING,
    JOINT_TARGET,
    MACRO_GATE,
    MACRO_STATE,
    MICRO_GATE,
    MICRO_SENSORS,
    PLANNER_TARGETS,
    POSITION_GROUP,
    RETREAT_STATE,
    SERVO_GATE,
)
from mm_drake.params.safety import SafetyParams
from mm_drake.scenario import load_scenario
from mm_drake.systems.planner import TrajectoryPlanner
from mm_drake.systems.safety_monitor import SafetyMonitor

PERIOD = 5.0e-4
F_D = 10.0
THETA = np.array([0.01, -0.02, 0.03])
STIFFNESS = 11.0
TAU_STATIC = STIFFNESS * THETA  # [0.11, -0.22, 0.33] N*m: the flex springs alone
J = 0.1 * np.eye(3)
MODEL = MicroDynamics(
    stage_masses=np.array([0.1, 0.1, 0.1, 0.1]),
    arm_inertia=np.full(3, 1e-3),
    arm_axes=np.eye(3),
    stiffness=np.full(3, STIFFNESS),
    damping=np.zeros(3),
    gravity_W=np.zeros(3),
)
"""The monitor's model of the micro on the bench: no gravity, K_F = 11 N*m/rad, so the static
torque K_F theta at THETA is TAU_STATIC."""


def nominal_inputs(**overrides) -> dict[str, np.ndarray]:
    """In contact at F_d along -z_M (f_z = -10 N), everything valid, the law's command equal
    to the static torque minus J^T F_tip (no accelerating torque)."""
    f = np.array([0.0, 0.0, -F_D, 0.0, 0.0])
    inputs = dict(
        encoder_valid=np.ones(8),
        velocity_valid=np.ones(8),
        force_reading=FORCE_READING.pack(f=f, f_valid=np.ones(5)),
        micro_sensors=MICRO_SENSORS.pack(theta=THETA),
        f_desired=np.array([0.0, 0.0, F_D]),
        position_group=POSITION_GROUP.pack(
            theta=THETA, J=J, J_inv=np.eye(3) * 10.0, tau_static=TAU_STATIC
        ),
        macro_state=MACRO_STATE.pack(R_WM=np.eye(3)),
        x_i=np.array([0.0, 0.0, 0.05]),
        micro_tau=TAU_STATIC - J.T @ f[:3],
        macro_tau=np.array([1.0, 2.0, 3.0, 4.0, 5.0]),
        joint_target=JOINT_TARGET.pack(q_d=[0.1, 0.2, 0.3, 0.4, 0.5], qd_d=[0.01] * 5),
    )
    inputs.update({k: np.asarray(v, dtype=float) for k, v in overrides.items()})
    return inputs


def reading(f, valid=(1, 1, 1, 1, 1)) -> np.ndarray:
    return FORCE_READING.pack(f=f, f_valid=valid)


GATED = {"micro_tau": "micro_gate", "macro_tau": "macro_gate", "joint_target": "servo_gate"}
"""The commands the monitor watches -> its gate on them, which their receivers apply."""


class Bench:
    """A monitor with fixed inputs, stepped one periodic update at a time; ``out`` of a gated
    command is that input through the monitor's gate (``apply_gate``, as its receiver does)."""

    def __init__(self, params: SafetyParams | None = None, desired_force: float = F_D):
        self.dut = SafetyMonitor(params, period=PERIOD, desired_force=desired_force, model=MODEL)
        self.context = self.dut.CreateDefaultContext()
        self.inputs: dict[str, np.ndarray] = {}
        self.set(**nominal_inputs())

    def set(self, **inputs) -> None:
        for name, value in inputs.items():
            self.inputs[name] = np.asarray(value, dtype=float)
            self.dut.GetInputPort(name).FixValue(self.context, self.inputs[name])

    def step(self, ticks: int = 1) -> None:
        for _ in range(ticks):
            values = self.dut.EvalUniquePeriodicDiscreteUpdate(self.context)
            self.context.get_mutable_discrete_state().SetFrom(values)

    def out(self, name: str) -> np.ndarray:
        if name in GATED:
            command = self.inputs[name]
            gated = np.full_like(command, np.nan)
            apply_gate(self.out(GATED[name]), command, 0, gated)
            return gated
        return self.dut.GetOutputPort(name).Eval(self.context)

    @property
    def mode(self) -> int:
        return int(self.out("mode")[0])

    @property
    def reason(self) -> int:
        return int(self.out("reason")[0])

    @property
    def source(self) -> int:
        return int(self.out("source")[0])


def test_ports():
    dut = SafetyMonitor(period=PERIOD, desired_force=F_D)
    inputs = {dut.get_input_port(i).get_name(): dut.get_input_port(i).size()
              for i in range(dut.num_input_ports())}  # fmt: skip
    assert inputs == dict(
        encoder_valid=8,
        velocity_valid=8,
        force_reading=10,
        micro_sensors=6,
        f_desired=3,
        position_group=POSITION_GROUP.size,
        macro_state=MACRO_STATE.size,
        x_i=3,
        micro_tau=3,
        macro_tau=5,
        joint_target=10,
    )
    outputs = {dut.get_output_port(i).get_name(): dut.get_output_port(i).size()
               for i in range(dut.num_output_ports())}  # fmt: skip
    assert outputs == dict(
        mode=1,
        reason=1,
        source=1,
        brake=5,
        micro_gate=MICRO_GATE.size,
        macro_gate=MACRO_GATE.size,
        servo_gate=SERVO_GATE.size,
    )


def test_nominal_contact_runs_and_the_gate_passes_the_commands_exactly():
    bench = Bench()
    bench.step(400)  # 0.2 s in contact at F_d
    assert (bench.mode, bench.reason, bench.source) == (MODE_RUN, REASON_NONE, -1)
    inputs = nominal_inputs()
    for name in ("micro_tau", "macro_tau", "joint_target"):
        np.testing.assert_array_equal(bench.out(name), inputs[name])


def test_force_above_the_payload_retreats_within_one_tick_with_the_safe_torque():
    bench = Bench(desired_force=20.0)  # relative limit 40 N: the payload decides
    bench.step(10)
    bench.set(force_reading=reading([0.0, 0.0, -29.5, 0.0, 0.0]))
    bench.step()
    assert (bench.mode, bench.reason) == (MODE_RETREAT, REASON_FORCE_LIMIT)
    np.testing.assert_array_equal(bench.out("micro_tau"), TAU_STATIC)
    np.testing.assert_array_equal(bench.out("macro_tau"), nominal_inputs()["macro_tau"])


def test_force_above_twice_the_task_force_retreats():
    bench = Bench()
    bench.set(force_reading=reading([0.0, 0.0, -19.9, 0.0, 0.0]))
    bench.step()
    assert bench.mode == MODE_RUN
    bench.set(force_reading=reading([12.0, 0.0, -16.5, 0.0, 0.0]))  # |f| = 20.4 N > 2 F_d
    bench.step()
    assert (bench.mode, bench.reason) == (MODE_RETREAT, REASON_FORCE_RELATIVE)


def test_a_retreat_clears_after_clear_time_without_the_fault():
    bench = Bench()
    bench.set(force_reading=reading([0.0, 0.0, -35.0, 0.0, 0.0]))
    bench.step()
    # Off the surface, the law's command is the static torque (nothing to accelerate).
    bench.set(force_reading=reading([0.0, 0.0, 0.0, 0.0, 0.0]), micro_tau=TAU_STATIC)
    ticks = round(SafetyParams().clear_time / PERIOD)  # 100
    bench.step(ticks - 1)
    assert bench.mode == MODE_RETREAT
    np.testing.assert_array_equal(bench.out("micro_tau"), TAU_STATIC)
    bench.step()
    assert (bench.mode, bench.reason) == (MODE_RUN, REASON_NONE)


@pytest.mark.parametrize(
    "flag, reason",
    [("encoder_valid", REASON_MACRO_ENCODER), ("velocity_valid", REASON_MACRO_VELOCITY)],
)
def test_a_macro_channel_invalid_holds_the_macro(flag, reason):
    bench = Bench()
    bench.step(5)
    held = nominal_inputs()
    flags = np.ones(8)
    flags[1] = 0.0
    moved_target = JOINT_TARGET.pack(q_d=[0.2] * 5, qd_d=[0.05] * 5)
    bench.set(**{flag: flags}, macro_tau=[9.0] * 5, joint_target=moved_target)
    bench.step()
    assert (bench.mode, bench.reason, bench.source) == (MODE_HOLD, reason, 1)
    # The servos hold the last target of run; only the blind channel 1 holds its torque.
    target = bench.out("joint_target")
    np.testing.assert_array_equal(target[JOINT_TARGET.slice("q_d")], held["joint_target"][:5])
    np.testing.assert_array_equal(target[JOINT_TARGET.slice("qd_d")], np.zeros(5))
    np.testing.assert_array_equal(bench.out("macro_tau"), [9.0, 2.0, 9.0, 9.0, 9.0])
    np.testing.assert_array_equal(bench.out("micro_tau"), held["micro_tau"])
    # The blind joint's holding brake, only that one.
    np.testing.assert_array_equal(bench.out("brake"), [0.0, 1.0, 0.0, 0.0, 0.0])


def test_a_hold_that_clears_releases_the_brake_and_the_servos_take_the_moved_target():
    bench = Bench()
    np.testing.assert_array_equal(bench.out("brake"), np.zeros(5))
    flags = np.ones(8)
    flags[2] = 0.0
    bench.set(encoder_valid=flags)
    bench.step()
    np.testing.assert_array_equal(bench.out("brake"), [0.0, 0.0, 1.0, 0.0, 0.0])
    bench.set(encoder_valid=np.ones(8))
    clear_ticks = round(SafetyParams().clear_time / PERIOD)
    bench.step(clear_ticks - 1)
    assert bench.mode == MODE_HOLD
    np.testing.assert_array_equal(bench.out("brake"), [0.0, 0.0, 1.0, 0.0, 0.0])
    bench.step()
    assert bench.mode == MODE_RUN
    np.testing.assert_array_equal(bench.out("brake"), np.zeros(5))
    np.testing.assert_array_equal(bench.out("macro_tau"), nominal_inputs()["macro_tau"])


@pytest.mark.parametrize(
    "flag, reason",
    [("encoder_valid", REASON_MICRO_ENCODER), ("velocity_valid", REASON_MICRO_VELOCITY)],
)
def test_a_micro_channel_invalid_stops_and_stays_stopped(flag, reason):
    bench = Bench()
    flags = np.ones(8)
    flags[6] = 0.0
    bench.set(**{flag: flags})
    bench.step()
    assert (bench.mode, bench.reason, bench.source) == (MODE_STOP, reason, 6)
    np.testing.assert_array_equal(bench.out("micro_tau"), np.zeros(3))
    np.testing.assert_array_equal(bench.out("brake"), np.ones(5))  # every macro brake
    bench.set(**{flag: np.ones(8)})
    bench.step(1000)
    assert bench.mode == MODE_STOP
    np.testing.assert_array_equal(bench.out("brake"), np.ones(5))


def test_the_normal_force_gauge_invalid_retreats_another_degrades_its_axis():
    bench = Bench()
    bench.set(force_reading=reading([0.0, 0.0, -10.0, 0.0, 0.0], valid=[0, 1, 1, 1, 1]))
    bench.step()
    assert (bench.mode, bench.reason, bench.source) == (MODE_RUN, REASON_GAUGE_DEGRADED, 0)
    bench.set(force_reading=reading([0.0, 0.0, -10.0, 0.0, 0.0], valid=[1, 1, 1, 1, 0]))
    bench.step()
    assert (bench.mode, bench.reason, bench.source) == (MODE_RUN, REASON_GAUGE_DEGRADED, 4)
    bench.set(force_reading=reading([0.0, 0.0, np.nan, 0.0, 0.0], valid=[1, 1, 1, 1, 1]))
    bench.step()
    assert (bench.mode, bench.reason, bench.source) == (MODE_RETREAT, REASON_GAUGE_NEEDED, 2)


def test_needed_gauge_channels_choose_which_channel_retreats():
    bench = Bench(SafetyParams(needed_gauge_channels=[0]))
    bench.set(force_reading=reading([0.0, 0.0, -10.0, 0.0, 0.0], valid=[1, 1, 0, 1, 1]))
    bench.step()
    assert (bench.mode, bench.reason) == (MODE_RUN, REASON_GAUGE_DEGRADED)
    bench.set(force_reading=reading([0.0, 0.0, -10.0, 0.0, 0.0], valid=[0, 1, 1, 1, 1]))
    bench.step()
    assert (bench.mode, bench.reason) == (MODE_RETREAT, REASON_GAUGE_NEEDED)


def test_contact_lost_after_contact_was_made():
    ticks = round(SafetyParams().contact_lost_time / PERIOD)  # 20
    bench = Bench()
    low = dict(force_reading=reading([0.0, 0.0, -1.0, 0.0, 0.0]), micro_tau=TAU_STATIC)
    bench.set(**low)  # below 0.2 F_d: contact never made
    bench.step(200)
    assert bench.mode == MODE_RUN
    bench.set(**nominal_inputs())
    bench.step()
    bench.set(**low)
    bench.step(ticks - 1)
    assert bench.mode == MODE_RUN
    bench.step()
    assert (bench.mode, bench.reason) == (MODE_RETREAT, REASON_CONTACT_LOST)


def test_a_micro_arm_that_does_not_follow_its_torque_stops():
    """0.1 N*m more command than the arm's motion shows on arm 2 (it stays at rest): the
    residual has converged to -0.1 N*m within the observer's settle time (22 / K_o), so
    stuck_time after it the arm is declared stuck (a D/A stuck or a dead amplifier). The same
    torque on arm 3, which J^T e_z loads, is a force residual of the needed f_z channel."""
    params = SafetyParams()
    settle = round(OBSERVER_SETTLE_TIME / PERIOD)
    ticks = settle + round(params.stuck_time / PERIOD) - 1
    position = POSITION_GROUP.pack(
        theta=THETA,
        J=J,
        J_inv=np.eye(3) * 10.0,
        mass_matrix=np.eye(3) * 3e-3,
        tau_static=TAU_STATIC,
    )
    for arm, reason, source in ((1, REASON_MICRO_STUCK, 6), (2, REASON_FORCE_RESIDUAL, 2)):
        command = nominal_inputs()["micro_tau"] + 0.1 * np.eye(3)[arm]
        bench = Bench()
        bench.set(micro_tau=command, position_group=position)
        bench.step(ticks - 2)
        assert bench.mode == MODE_RUN
        bench.step(2)
        assert (bench.mode, bench.reason, bench.source) == (MODE_STOP, reason, source)
    still = Bench()
    still.set(position_group=position)  # the command the model explains: no residual
    still.step(4 * ticks)
    assert still.mode == MODE_RUN


def test_retreat_steps_out_and_returns_at_the_reapproach_speed():
    state = np.zeros(RETREAT_STATE.size)
    retreat_update(MODE_RETREAT, 2e-3, 0.015, 0.01, state)
    np.testing.assert_array_equal(state, [0.015, 0.0])
    for _ in range(100):
        retreat_update(MODE_RUN, 2e-3, 0.015, 0.01, state)
    assert state[0] == pytest.approx(0.015 - 100 * 2e-3 * 0.01)
    assert state[1] == -0.01
    for _ in range(700):
        retreat_update(MODE_RUN, 2e-3, 0.015, 0.01, state)
    np.testing.assert_array_equal(state, [0.0, 0.0])


def test_retreat_distance_is_the_spring_offset_plus_clearance():
    o_d = np.array([0.0, 0.6, -0.8])
    stiffness = np.array([500.0, 1000.0, 2000.0])
    k_n = 1000.0 * 0.36 + 2000.0 * 0.64
    expected = 10.0 / k_n + 0.005
    assert retreat_distance(-10.0 * o_d, o_d, stiffness, 0.005) == pytest.approx(expected)


def test_the_planner_retreats_x_eq_along_the_surface_normal():
    scenario = load_scenario("approach_slide_leave")
    planner = TrajectoryPlanner(scenario, scenario.planner)
    context = planner.CreateDefaultContext()
    context.SetTime(1.5)  # pressing at F_d
    planner.GetInputPort("safety_mode").FixValue(context, [float(MODE_RUN)])
    run = planner.EvalUniquePeriodicDiscreteUpdate(context).get_vector(0).CopyToVector()
    planner.GetInputPort("safety_mode").FixValue(context, [float(MODE_RETREAT)])
    out = planner.EvalUniquePeriodicDiscreteUpdate(context).get_vector(0).CopyToVector()
    o_d = planner.sample(1.5)["o_d"]
    distance = F_D / 1000.0 + scenario.safety.retreat_clearance
    x = PLANNER_TARGETS.slice("x_eq")
    np.testing.assert_allclose(out[x] - run[x], -distance * o_d, atol=1e-12)
    critical = 2.0 * np.sqrt(1000.0 * 0.2)
    np.testing.assert_allclose(out[PLANNER_TARGETS.slice("Cs")], critical)
