"""The macro's holding brakes (in the DacAmplifier): ports, the engage and release delays, the
explicit update against its characteristic polynomial, and in the station a joint held on its
brake under gravity (Drake's gravity torque) at the static deflection tau / k, slipping
beyond the holding torque."""

import dataclasses

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from mm_drake.diagram import MakeMacroMicroStation
from mm_drake.hardware.dac_amplifier import DacAmplifier, brake_update
from mm_drake.layouts import BRAKE_CONFIG, BRAKE_STATE, SHAFT_STATE
from mm_drake.params import BrakeParams, DacParams, MacroParams
from mm_drake.params.hardware import brake_spectral_radius, check_brake_stability
from mm_drake.scenario import load_scenario

T = DacParams().sample_period
BRAKES = BrakeParams()


def test_ports():
    dut = DacAmplifier(brakes=BRAKES)
    inputs = {dut.get_input_port(i).get_name(): dut.get_input_port(i).size()
              for i in range(dut.num_input_ports())}  # fmt: skip
    assert inputs == dict(tau_command=9, macro_gate=10, micro_gate=6, brake=5, shaft_state=10)
    outputs = {dut.get_output_port(i).get_name(): dut.get_output_port(i).size()
               for i in range(dut.num_output_ports())}  # fmt: skip
    assert outputs == dict(
        tau=9,
        command_register=9,
        valid=9,
        saturated=9,
        actuation=9,
        brake_state=20,
        brake_engaged=5,
        tau_brake=5,
    )
    assert not dut.HasAnyDirectFeedthrough()


def test_engages_after_engage_time_at_the_angle_then_and_releases_after_release_time():
    dut = DacAmplifier(brakes=BRAKES)
    context = dut.CreateDefaultContext()
    dut.GetInputPort("tau_command").FixValue(context, np.arange(9.0))
    command = np.array([0.0, 1.0, 0.0, 0.0, 0.0])
    dut.GetInputPort("brake").FixValue(context, command)
    q_at_engage = np.array([0.1, -0.2, 0.3, 0.4, 0.5])
    dut.GetInputPort("shaft_state").FixValue(context, SHAFT_STATE.pack(q=q_at_engage))
    simulator = Simulator(dut, context)
    engage = round(BRAKES.engage_time / T)  # writes at 0, T, ..., the last one engages
    simulator.AdvanceTo((engage - 1) * T + 0.5 * T)
    assert not dut.GetOutputPort("brake_engaged").Eval(context).any()
    simulator.AdvanceTo(engage * T + 0.5 * T)
    np.testing.assert_array_equal(dut.GetOutputPort("brake_engaged").Eval(context), command)
    # At its anchor and at rest the brake applies nothing: actuation = the amplifiers' tau.
    applied = dut.GetOutputPort("tau").Eval(context).copy()
    np.testing.assert_array_equal(dut.GetOutputPort("actuation").Eval(context), applied)
    # Turned by 1 mrad and moving at 1 mrad/s: -(k dq + b v), within the holding torque.
    moved = q_at_engage + np.array([0.0, 1e-3, 0.0, 0.0, 0.0])
    v = np.array([0.0, 1e-3, 0.0, 0.0, 0.0])
    dut.GetInputPort("shaft_state").FixValue(context, SHAFT_STATE.pack(q=moved, v=v))
    simulator.AdvanceTo(simulator.get_context().get_time() + T)
    expected = -(BRAKES.stiffness[1] * 1e-3 + BRAKES.damping[1] * 1e-3)
    assert dut.GetOutputPort("tau_brake").Eval(context)[1] == pytest.approx(expected, rel=1e-12)
    actuation = dut.GetOutputPort("actuation").Eval(context)
    assert actuation[1] == pytest.approx(applied[1] + expected, rel=1e-12)
    np.testing.assert_array_equal(np.delete(actuation, 1), np.delete(applied, 1))
    # Released: still engaged for release_time, then free.
    dut.GetInputPort("brake").FixValue(context, np.zeros(5))
    first = simulator.get_context().get_time() + 0.5 * T  # the first write that sees it
    release = round(BRAKES.release_time / T)
    simulator.AdvanceTo(first + (release - 0.5) * T)
    assert dut.GetOutputPort("brake_engaged").Eval(context)[1] == 1.0
    simulator.AdvanceTo(first + (release + 0.5) * T)
    assert not dut.GetOutputPort("brake_engaged").Eval(context).any()
    np.testing.assert_array_equal(dut.GetOutputPort("actuation").Eval(context), applied)


def _one_joint(inertia, load, steps, brakes=BRAKES, joint=0):
    """A rigid joint of ``inertia`` under a constant ``load`` [N*m] held by brake ``joint``
    (engaged at q = 0 from the start), stepped as the plant steps it (semi-implicit Euler,
    the brake torque of the state one step old). Returns q and the brake torque per step."""
    config = BRAKE_CONFIG.pack(
        holding_torque=brakes.holding_torque,
        stiffness=brakes.stiffness,
        damping=brakes.damping,
        engage_time=brakes.engage_time,
        release_time=brakes.release_time,
        period=T,
    )
    state = BRAKE_STATE.pack(engaged=np.ones(5))
    command = np.ones(5)
    tau, actuation = np.zeros(9), np.zeros(9)
    shaft = np.zeros(SHAFT_STATE.size)
    q = v = 0.0
    qs, torques = np.empty(steps), np.empty(steps)
    for n in range(steps):
        applied = actuation[joint]  # written at the previous step
        brake_update(config, command, shaft, state, tau, actuation)
        v += T * (load + applied) / inertia
        q += T * v
        shaft[joint], shaft[5 + joint] = q, v
        qs[n], torques[n] = q, applied
    return qs, torques


def test_a_held_joint_settles_at_the_static_deflection_at_the_rate_of_its_polynomial():
    macro = MacroParams()
    inertia = macro.gear_ratio[0] ** 2 * macro.rotor_inertia[0]  # 7.5 kg*m^2
    load = 120.0
    q, _ = _one_joint(inertia, load, 4000)
    k, b = BRAKES.stiffness[0], BRAKES.damping[0]
    assert q[-1] == pytest.approx(load / k, rel=1e-9)
    # The error decays as the spectral radius of the characteristic polynomial.
    rho = brake_spectral_radius(inertia, k, b, T)
    error = np.abs(q - load / k)
    n1, n2 = 200, 400  # windows of one oscillation period (109 steps) each
    rate = (error[n1 - 60 : n1 + 60].max() / error[n2 - 60 : n2 + 60].max()) ** (1 / (n1 - n2))
    assert rate == pytest.approx(rho, abs=2e-3)


def test_beyond_the_holding_torque_the_brake_slips_against_it():
    macro = MacroParams()
    inertia = macro.gear_ratio[0] ** 2 * macro.rotor_inertia[0]
    hold = BRAKES.holding_torque[0]
    q, torque = _one_joint(inertia, 1.5 * hold, 4000)
    # Slipping, the brake brakes with its holding torque: q'' = (1.5 T - T) / J.
    np.testing.assert_allclose(torque[2000:], -hold, rtol=1e-12)
    seconds = np.arange(1, 4001) * T
    assert q[-1] == pytest.approx(0.5 * (0.5 * hold / inertia) * seconds[-1] ** 2, rel=0.02)
    assert q[-1] > 100 * hold / BRAKES.stiffness[0]


def test_an_unstable_brake_is_refused_naming_the_field():
    macro = MacroParams()
    stiff = dataclasses.replace(BRAKES, stiffness=[1e8] + BRAKES.stiffness[1:])
    with pytest.raises(ValueError, match=r"^hardware\.brakes\.stiffness\[0\]"):
        check_brake_stability(stiff, macro.gear_ratio, macro.rotor_inertia, T)
    with pytest.raises(ValueError, match=r"^hardware\.brakes\.damping\[3\]"):
        load_scenario(
            "approach_slide_leave", ["hardware.brakes.damping=[1000, 1000, 1000, 2000, 100]"]
        )


def _hanging_station(overrides=(), duration=0.4):
    """The station at its home pose with every amplifier at zero and every brake commanded
    from t = 0: the macro hangs on its brakes under gravity."""
    scenario = load_scenario("approach_slide_leave", list(overrides))
    station = MakeMacroMicroStation(scenario)
    builder = DiagramBuilder()
    builder.AddSystem(station.diagram)
    for name, value in (("tau_command", np.zeros(9)), ("f_disturbance_W", np.zeros(3)),
                        ("brake", np.ones(5))):  # fmt: skip
        source = builder.AddSystem(ConstantVectorSource(value))
        builder.Connect(source.get_output_port(), station.diagram.GetInputPort(name))
    simulator = Simulator(builder.Build())
    context = simulator.get_mutable_context()
    station.initialize(context)
    simulator.AdvanceTo(duration)
    dac = station.diagram.GetSubsystemByName("dac")
    plant = station.robot.plant
    return station, dac, dac.GetMyContextFromRoot(context), plant.GetMyContextFromRoot(context)


def test_in_the_station_a_braked_arm_hangs_at_the_static_deflection_of_its_gravity_load():
    station, dac, dac_context, plant_context = _hanging_station()
    plant = station.robot.plant
    rows = [joint.velocity_start() for joint in station.robot.macro_joints]
    gravity = plant.CalcGravityGeneralizedForces(plant_context)[rows]
    assert np.abs(gravity).max() > 10.0  # a real load on the brakes
    state = dac_context.get_discrete_state(dac.brake_state_index).get_value()
    q = station.robot.plant.GetPositions(plant_context)[station.robot.macro_q]
    deflection = q - state[BRAKE_STATE.slice("q_lock")]
    # q - q_lock = tau_g / k to 0.5 N*m of the load (0.5 % of the shoulder's 94 N*m): the
    # micro still swings a little on its lightly damped flex bearings.
    k = np.asarray(BRAKES.stiffness)
    np.testing.assert_allclose(deflection * k, gravity, rtol=0, atol=0.5)
    np.testing.assert_allclose(dac.GetOutputPort("tau_brake").Eval(dac_context), -gravity,
                               rtol=0, atol=0.5)  # fmt: skip


def test_in_the_station_a_load_beyond_the_holding_torque_slips():
    hold = [300.0, 20.0, 210.0, 65.0, 65.0]
    station, dac, dac_context, plant_context = _hanging_station(
        [f"hardware.brakes.holding_torque={hold}"], duration=0.15
    )
    plant = station.robot.plant
    shoulder = station.robot.macro_joints[1]
    gravity = plant.CalcGravityGeneralizedForces(plant_context)[shoulder.velocity_start()]
    assert abs(gravity) > 2 * hold[1]
    assert dac.GetOutputPort("tau_brake").Eval(dac_context)[1] == pytest.approx(
        -np.sign(gravity) * hold[1], rel=1e-12
    )
    assert abs(shoulder.get_angular_rate(plant_context)) > 0.1  # still falling
