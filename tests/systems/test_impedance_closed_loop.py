"""Closed-loop checks of the impedance law with the Drake plant.

The micro is mounted with ``plant.add_micro`` on a base (the macro is replaced by a welded or a
prescribed-motion base: the macro "held still" is the micro welded to the world at the macro's
home orientation, tool pointing down). The controller sees the robot only through the hardware
models (quadrature encoders, dual-mode velocity, strain-gauge A/D) and drives it through the
DAC; the external force reaches it only through the strain gauges, which are fed the same
wrench as the plant's applied_spatial_force input.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import AddMultibodyPlant, ExternallyAppliedSpatialForce
from pydrake.multibody.tree import PrismaticJoint, SpatialInertia, UnitInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import (
    Adder,
    ConstantValueSource,
    ConstantVectorSource,
    MatrixGain,
    Multiplexer,
    VectorLogSink,
)
from scipy.optimize import least_squares

from mm_drake.hardware.dac_amplifier import DacAmplifier
from mm_drake.hardware.quadrature_encoder import QuadratureEncoder
from mm_drake.hardware.strain_gauge_adc import StrainGaugeADC
from mm_drake.hardware.velocity_estimator import VelocityEstimator
from mm_drake.kinematics.micro_ik import MicroWorkspace
from mm_drake.layouts import MACRO_STATE, PLANNER_TARGETS
from mm_drake.params import ImpedanceParams, RobotParams
from mm_drake.params.hardware import HardwareParams
from mm_drake.plant import add_micro, plant_config
from mm_drake.systems.impedance_force import ImpedanceForceGroup, add_impedance_controller

R_WM_HOME = RotationMatrix.MakeXRotation(np.pi)
p_WM_HOME = np.array([0.6, 0.0, 0.5])
BASE_MASS = 1000.0  # kg; heavy carrier so the micro's reaction barely disturbs its motion


@dataclasses.dataclass(frozen=True)
class BaseProfile:
    """Prescribed carrier acceleration a(t) = u a_max s(t) along the unit vector u (W), with
    s = +1 for the first quarter period, then alternating -1 / +1 every half period: the
    velocity is a zero-mean triangle wave, the displacement stays in [0, a_max P^2 / 16]."""

    direction: np.ndarray
    acceleration: float
    period: float

    def sign(self, t: float) -> float:
        phase = (t + 0.25 * self.period) / (0.5 * self.period)
        return 1.0 if int(np.floor(phase)) % 2 == 0 else -1.0

    def accel_W(self, t: float) -> np.ndarray:
        return self.direction * self.acceleration * self.sign(t)

    @property
    def amplitude(self) -> float:
        return self.acceleration * self.period**2 / 16.0


class CarrierDriver(LeafSystem):
    """Test fixture: the carrier's actuation F = m_total (a(t) - g.u) and the controller's
    macro_state from the carrier's true position/velocity and the prescribed a(t)."""

    def __init__(self, profile, total_mass, p_WM0, R_WM, nx, q_index, v_index):
        super().__init__()
        self._profile, self._mass = profile, total_mass
        self._p_WM0, self._R_WM = p_WM0, R_WM
        self._q, self._v = q_index, v_index
        self._state = self.DeclareVectorInputPort("plant_state", nx)
        self.DeclareVectorOutputPort("force", 1, self._calc_force)
        self.DeclareVectorOutputPort("macro_state", 24, self._calc_macro_state)

    def _calc_force(self, context, output):
        a = self._profile.accel_W(context.get_time())
        gravity = np.array([0.0, 0.0, -9.81])
        output.SetFromVector([self._mass * (a - gravity) @ self._profile.direction])

    def _calc_macro_state(self, context, output):
        x = self._state.Eval(context)
        u = self._profile.direction
        output.SetFromVector(
            MACRO_STATE.pack(
                x_a=self._p_WM0 + u * x[self._q],
                xd_a=u * x[self._v],
                xdd_a=self._profile.accel_W(context.get_time()),
                R_WM=self._R_WM,
            )
        )


@dataclasses.dataclass
class Loop:
    simulator: Simulator
    controller: ImpedanceForceGroup
    state_log: VectorLogSink
    stage_q: np.ndarray
    carrier_q: int | None
    p_WM0: np.ndarray
    R_WM: np.ndarray
    profile: BaseProfile | None

    def run(self, duration: float) -> tuple[np.ndarray, np.ndarray]:
        """Simulates and returns (t, X_R(t)), the true tip in W (rows), from the plant."""
        self.simulator.AdvanceTo(duration)
        log = self.state_log.FindLog(self.simulator.get_context())
        t, x = log.sample_times(), log.data()
        x_i = x[self.stage_q, :].T
        p_WM = np.tile(self.p_WM0, (len(t), 1))
        if self.carrier_q is not None:
            p_WM = p_WM + np.outer(x[self.carrier_q, :], self.profile.direction)
        return t, p_WM + x_i @ self.R_WM.T


def hardware_at(rate_period: float) -> HardwareParams:
    """The default hardware with every sampled unit read at the force-group period."""
    hardware = HardwareParams()
    for unit in (hardware.encoder, hardware.velocity, hardware.gauges, hardware.dac):
        unit.sample_period = rate_period
    hardware.gauges.input_period = rate_period  # the plant runs at the same step
    return hardware


def build_loop(
    gains: ImpedanceParams,
    force_W: np.ndarray | None = None,
    *,
    profile: BaseProfile | None = None,
    x_i0: np.ndarray | None = None,
    base_motion_terms: bool = True,
    true_velocity: bool = False,
) -> Loop:
    """Micro welded at (p_WM_HOME, R_WM_HOME), or on a carrier following ``profile``; tip starting
    at x_i0 (in M) at rest, X_0 = that start point; a constant force force_W on the tip from
    t = 0. ``true_velocity`` feeds the plant's theta_dot instead of the velocity unit's."""
    robot = RobotParams()
    period = gains.force_period
    hardware = hardware_at(period)
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(plant_config(period), builder)
    R_WM = R_WM_HOME.matrix()
    X_WM = RigidTransform(R_WM_HOME, p_WM_HOME)
    if profile is None:
        handles = add_micro(plant, robot, plant.world_frame(), X_WM)
    else:
        carrier = plant.AddRigidBody(
            "carrier", SpatialInertia(BASE_MASS, np.zeros(3), UnitInertia.SolidSphere(0.1))
        )
        slide = plant.AddJoint(
            PrismaticJoint(
                "carrier_slide", plant.world_frame(), carrier.body_frame(), profile.direction
            )
        )
        plant.AddJointActuator("carrier_motor", slide)
        handles = add_micro(plant, robot, carrier.body_frame(), X_WM)
    plant.Finalize()
    nx = plant.num_multibody_states()
    nq = plant.num_positions()
    stage_q = np.array([j.position_start() for j in handles.stage_joints])
    theta_q = np.array([j.position_start() for j in handles.arm_joints])

    # Plant state -> the 8 encoder channels (macro channels 0..4 read zero, micro 5..7).
    select = np.zeros((8, nx))
    select[5 + np.arange(3), theta_q] = 1.0
    to_channels = builder.AddSystem(MatrixGain(select))
    builder.Connect(plant.get_state_output_port(), to_channels.get_input_port())
    encoder = builder.AddSystem(QuadratureEncoder(hardware.encoder))
    velocity = builder.AddSystem(VelocityEstimator(hardware.velocity, hardware.encoder))
    builder.Connect(to_channels.get_output_port(), encoder.GetInputPort("theta"))
    builder.Connect(to_channels.get_output_port(), velocity.GetInputPort("theta"))
    micro_rows = np.zeros((3, 8))
    micro_rows[np.arange(3), 5 + np.arange(3)] = 1.0
    theta_meas = builder.AddSystem(MatrixGain(micro_rows))
    theta_dot_meas = builder.AddSystem(MatrixGain(micro_rows))
    builder.Connect(encoder.GetOutputPort("theta_measured"), theta_meas.get_input_port())
    if true_velocity:
        select_v = np.zeros((3, nx))
        select_v[np.arange(3), nq + theta_q] = 1.0
        theta_dot_meas = builder.AddSystem(MatrixGain(select_v))
        builder.Connect(plant.get_state_output_port(), theta_dot_meas.get_input_port())
    else:
        builder.Connect(velocity.GetOutputPort("theta_dot"), theta_dot_meas.get_input_port())

    # The external force: on the plant's tip carriage, and on the strain gauges (in M).
    force_W = np.zeros(3) if force_W is None else np.asarray(force_W, dtype=float)
    x_i0 = np.zeros(3) if x_i0 is None else np.asarray(x_i0, dtype=float)
    applied = ExternallyAppliedSpatialForce()
    applied.body_index = handles.tip_carriage.index()
    applied.p_BoBq_B = np.zeros(3)
    applied.F_Bq_W = SpatialForce(np.zeros(3), force_W)
    force_source = builder.AddSystem(ConstantValueSource(AbstractValue.Make([applied])))
    builder.Connect(force_source.get_output_port(), plant.get_applied_spatial_force_input_port())
    wrench_M = builder.AddSystem(
        ConstantVectorSource(np.concatenate([np.zeros(3), R_WM.T @ force_W]))
    )
    gauges = builder.AddSystem(StrainGaugeADC(hardware.gauges))
    builder.Connect(wrench_M.get_output_port(), gauges.GetInputPort("wrench"))

    position, controller = add_impedance_controller(
        builder, robot, gains, base_motion_terms=base_motion_terms
    )
    X_0 = p_WM_HOME + R_WM @ x_i0
    targets = PLANNER_TARGETS.pack(x_eq=X_0, Ms=gains.mass, Cs=gains.damping, Ks=gains.stiffness)
    targets_source = builder.AddSystem(ConstantVectorSource(targets))
    builder.Connect(targets_source.get_output_port(), controller.GetInputPort("targets"))
    micro_sensors = builder.AddSystem(Multiplexer([3, 3]))
    builder.Connect(theta_meas.get_output_port(), micro_sensors.get_input_port(0))
    builder.Connect(theta_dot_meas.get_output_port(), micro_sensors.get_input_port(1))
    force_reading = builder.AddSystem(Multiplexer([5, 5]))
    builder.Connect(gauges.GetOutputPort("f"), force_reading.get_input_port(0))
    builder.Connect(gauges.GetOutputPort("valid"), force_reading.get_input_port(1))
    for group in (position, controller):
        builder.Connect(micro_sensors.get_output_port(), group.GetInputPort("micro_sensors"))
    builder.Connect(force_reading.get_output_port(), controller.GetInputPort("force_reading"))

    # tau (3) -> DAC channels 5..7 -> the plant's actuators.
    dac_rows = np.zeros((9, 3))
    dac_rows[5 + np.arange(3), np.arange(3)] = 1.0
    to_dac = builder.AddSystem(MatrixGain(dac_rows))
    builder.Connect(controller.GetOutputPort("tau"), to_dac.get_input_port())
    dac = builder.AddSystem(DacAmplifier(hardware.dac))
    builder.Connect(to_dac.get_output_port(), dac.GetInputPort("tau_command"))
    nu = plant.num_actuated_dofs()
    from_dac = np.zeros((nu, 9))
    for channel, actuator in zip(range(5, 8), handles.arm_actuators, strict=True):
        from_dac[plant.get_joint_actuator(actuator).input_start(), channel] = 1.0
    actuation = builder.AddSystem(MatrixGain(from_dac))
    builder.Connect(dac.GetOutputPort("tau"), actuation.get_input_port())

    carrier_q = None
    if profile is None:
        macro = builder.AddSystem(ConstantVectorSource(MACRO_STATE.pack(x_a=p_WM_HOME, R_WM=R_WM)))
        for group in (position, controller):
            builder.Connect(macro.get_output_port(), group.GetInputPort("macro_state"))
        builder.Connect(actuation.get_output_port(), plant.get_actuation_input_port())
    else:
        carrier_q = slide.position_start()
        driver = builder.AddSystem(
            CarrierDriver(profile, 1.0, p_WM_HOME, R_WM, nx, carrier_q, nq + slide.velocity_start())
        )
        builder.Connect(plant.get_state_output_port(), driver.GetInputPort("plant_state"))
        for group in (position, controller):
            builder.Connect(driver.GetOutputPort("macro_state"), group.GetInputPort("macro_state"))
        carrier_row = np.zeros((nu, 1))
        carrier_row[plant.GetJointActuatorByName("carrier_motor").input_start(), 0] = 1.0
        carrier_force = builder.AddSystem(MatrixGain(carrier_row))
        builder.Connect(driver.GetOutputPort("force"), carrier_force.get_input_port())
        adder = builder.AddSystem(Adder(2, nu))
        builder.Connect(actuation.get_output_port(), adder.get_input_port(0))
        builder.Connect(carrier_force.get_output_port(), adder.get_input_port(1))
        builder.Connect(adder.get_output_port(), plant.get_actuation_input_port())

    state_log = builder.AddSystem(VectorLogSink(nx, publish_period=period))
    builder.Connect(plant.get_state_output_port(), state_log.get_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    if profile is not None:
        driver._mass = plant.CalcTotalMass(plant_context)
    if np.any(x_i0 != 0.0):
        theta0 = MicroWorkspace.from_params(robot.micro).inverse_kinematics(x_i0)
        for joint, value in zip(handles.arm_joints, theta0, strict=True):
            joint.set_angle(plant_context, value)
        for joint, value in zip(handles.stage_joints, x_i0, strict=True):
            joint.set_translation(plant_context, value)
    simulator.Initialize()
    return Loop(simulator, controller, state_log, stage_q, carrier_q, p_WM_HOME, R_WM, profile)


def step_response(t: np.ndarray, x_ss: float, wn: float, zeta: float, t0: float) -> np.ndarray:
    """Underdamped second-order step response from rest, starting at t0."""
    tau = np.maximum(t - t0, 0.0)
    wd = wn * np.sqrt(1.0 - zeta**2)
    envelope = np.exp(-zeta * wn * tau)
    return x_ss * (
        1.0 - envelope * (np.cos(wd * tau) + zeta / np.sqrt(1.0 - zeta**2) * np.sin(wd * tau))
    )


def fit_step(t: np.ndarray, x: np.ndarray, wn_guess: float, zeta_guess: float) -> np.ndarray:
    """Least-squares (x_ss, wn, zeta, t0) of an underdamped step response."""

    def residual(p):
        return step_response(t, *p) - x

    start = [x[-1], wn_guess, zeta_guess, 0.0]
    bounds = ([-np.inf, 0.1 * wn_guess, 0.01, -0.01], [np.inf, 10 * wn_guess, 0.99, 0.01])
    return least_squares(residual, start, bounds=bounds, x_scale="jac").x


# ---------------------------------------------------------------------------------------------
# Force step: steady deflection F/K_s and the mass-spring-damper's wn, zeta.

TIP_MASS = 0.25  # kg, the micro's physical tip inertia (paper §1: "roughly 250 gms")
FORCE_W = np.array([3.0, -4.0, 5.0])  # N, one step on all three axes at once


def measure_step(gains: ImpedanceParams, true_velocity: bool = False) -> dict[str, np.ndarray]:
    """Runs a force step and returns per axis: the steady deflection (mean over the last 40 %)
    and the (wn, zeta) of a least-squares step-response fit, with the targets."""
    m, c, k = (np.asarray(v, dtype=float) for v in (gains.mass, gains.damping, gains.stiffness))
    wn, zeta = np.sqrt(k / m), c / (2.0 * np.sqrt(k * m))
    duration = float(np.max(10.0 / (zeta * wn)))
    t, X_R = build_loop(gains, FORCE_W, true_velocity=true_velocity).run(duration)
    deflection = X_R - X_R[0]
    tail = t > 0.6 * duration
    fits = np.array([fit_step(t, deflection[:, axis], wn[axis], zeta[axis]) for axis in range(3)])
    return dict(
        deflection=deflection[tail].mean(axis=0),
        deflection_target=FORCE_W / k,
        wn=fits[:, 1],
        wn_target=wn,
        zeta=fits[:, 2],
        zeta_target=zeta,
    )


def check_step(result: dict[str, np.ndarray]) -> None:
    np.testing.assert_allclose(result["deflection"], result["deflection_target"], rtol=0.03)
    np.testing.assert_allclose(result["wn"], result["wn_target"], rtol=0.10)
    np.testing.assert_allclose(result["zeta"], result["zeta_target"], rtol=0.10)


def test_force_step_target_mass_below_tip_mass():
    """M_s = 0.1 kg < the 0.25 kg tip: the law must cancel inertia with the force readings."""
    gains = ImpedanceParams(mass=[0.1] * 3, damping=[6.3] * 3, stiffness=[400.0] * 3)
    assert gains.mass[0] < TIP_MASS
    check_step(measure_step(gains))


GAIN_SETS = {
    "nominal_mass_light_damping": ImpedanceParams(
        mass=[0.5] * 3, damping=[20.0] * 3, stiffness=[2000.0] * 3
    ),
    # M_s below the tip mass at wn = 100 rad/s. The loop's sense-to-torque delay T (about two
    # 0.5 ms periods) turns K_s x(t - T) into a damping loss of about K_s T (~1 N*s/m here), so
    # the set uses zeta = 0.5 (C_s = 12 N*s/m), where that loss stays inside the 10 % bound;
    # with C_s = 7 (zeta = 0.29) the same loss is 12 %.
    "light_and_stiff": ImpedanceParams(mass=[0.12] * 3, damping=[12.0] * 3, stiffness=[1200.0] * 3),
    "per_axis": ImpedanceParams(
        mass=[0.2, 0.5, 0.8], damping=[8.0, 20.0, 30.0], stiffness=[800.0, 2000.0, 2500.0]
    ),
}


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(GAIN_SETS))
def test_force_step_gain_sets(name):
    check_step(measure_step(GAIN_SETS[name]))


@pytest.mark.slow
def test_force_step_heavy_damping_limited_by_velocity_latency():
    """With C_s / M_s large, the dual-mode velocity unit's latency T_v (timer mode averages over
    the last edge interval) lowers the apparent mass by about C_s T_v: with M_s = 1 kg,
    C_s = 40 N*s/m the measured wn is 6-11 % high. Fed the true theta_dot, the same loop is a
    mass-spring-damper (so the law itself is exact) once the loop's own delay is counted:
    theta and theta_dot are sampled one force period before the update and the torque reaches
    the plant one period after it, T = 2 force periods, and the delayed feedback
    C_s x'(t - T) + K_s x(t - T) ~ C_s x' + K_s x - C_s T x'' - K_s T x' is the
    mass-spring-damper with M_s - C_s T and C_s - K_s T (0.96 kg and 35 N*s/m here): wn within
    2 % and zeta within 6 % of that model (against the nominal M_s, C_s: wn +2 %, zeta -10 %)."""
    gains = ImpedanceParams(mass=[1.0] * 3, damping=[40.0] * 3, stiffness=[5000.0] * 3)
    result = measure_step(gains, true_velocity=True)
    m, c, k = (np.asarray(v, dtype=float) for v in (gains.mass, gains.damping, gains.stiffness))
    loop_delay = 2.0 * gains.force_period
    m_delayed, c_delayed = m - c * loop_delay, c - k * loop_delay
    np.testing.assert_allclose(result["deflection"], result["deflection_target"], rtol=0.01)
    np.testing.assert_allclose(result["wn"], np.sqrt(k / m_delayed), rtol=0.02)
    np.testing.assert_allclose(
        result["zeta"], c_delayed / (2.0 * np.sqrt(k * m_delayed)), rtol=0.06
    )


# ---------------------------------------------------------------------------------------------
# Base motion: the carrier accelerating at the macro's limit, tool held at a fixed X_0.

MACRO_ACCELERATION_LIMIT = 2.0  # m/s^2 per axis, MacroTrajectoryParams.acceleration_limit
BASE_PROFILE = BaseProfile(
    direction=np.ones(3) / np.sqrt(3.0),
    acceleration=MACRO_ACCELERATION_LIMIT * np.sqrt(3.0),
    period=0.3,
)


def base_motion_error(base_motion_terms: bool, duration: float = 0.6) -> float:
    """Largest |X_R - X_0| (m) while the carrier follows BASE_PROFILE (2 m/s^2 on each axis,
    switching sign), X_0 at the middle of its travel."""
    profile = BASE_PROFILE
    x_i0 = R_WM_HOME.matrix().T @ (profile.direction * profile.amplitude / 2.0)
    loop = build_loop(
        ImpedanceParams(), profile=profile, x_i0=x_i0, base_motion_terms=base_motion_terms
    )
    _, X_R = loop.run(duration)
    X_0 = p_WM_HOME + R_WM_HOME.matrix() @ x_i0
    return float(np.linalg.norm(X_R - X_0, axis=1).max())


@pytest.mark.slow
def test_base_motion_terms_matter():
    error_on = base_motion_error(True)
    error_off = base_motion_error(False)
    assert error_on < 0.2e-3
    assert error_off > 0.5e-3
    assert error_off > 4.0 * error_on
