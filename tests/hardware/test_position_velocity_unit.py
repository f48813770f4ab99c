"""PositionVelocityUnit: the encoder and velocity readings of every channel, packed into the
controllers' two messages."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from mm_drake.hardware.position_velocity_unit import PositionVelocityUnit
from mm_drake.hardware.quadrature_encoder import QuadratureEncoder
from mm_drake.hardware.velocity_estimator import VelocityEstimator
from mm_drake.layouts import MACRO_SENSORS, MICRO_SENSORS, UNIT_REGISTERS
from mm_drake.params import EncoderGlitch, EncoderParams, VelocityParams

KAPPA = np.array([4000 * 250] * 3 + [4000 * 100] * 2 + [40000] * 3) / (2 * math.pi)
T = VelocityParams().sample_period
THRESHOLD = VelocityParams().threshold


def ramp(speeds, theta0, t_end=0.05):
    return TrajectorySource(
        PiecewisePolynomial.FirstOrderHold(
            [0.0, t_end], np.stack([theta0, theta0 + speeds * t_end], axis=1)
        )
    )


def test_ports():
    dut = PositionVelocityUnit()
    assert dut.get_input_port().get_name() == "theta" and dut.get_input_port().size() == 8
    sizes = {
        dut.get_output_port(i).get_name(): dut.get_output_port(i).size()
        for i in range(dut.num_output_ports())
    }
    assert sizes == dict(
        macro_sensors=10,
        micro_sensors=6,
        registers=UNIT_REGISTERS.size,
        macro_q=5,
        macro_q_dot=5,
        micro_theta=3,
        micro_theta_dot=3,
        counts=8,
        theta_measured=8,
        homed=8,
        encoder_valid=8,
        theta_dot=8,
        mode=8,
        velocity_valid=8,
    )
    assert not dut.HasAnyDirectFeedthrough()
    np.testing.assert_allclose(dut.kappa, KAPPA, rtol=1e-15)


def test_messages_on_a_ramp_against_the_true_motion():
    # theta_i = theta0_i + v_i t: the messages carry each angle within half a count and each
    # velocity within the dual-mode quantisation (timer |v| / threshold, counts 1 / (kappa T)).
    speeds = np.array([0.02, -0.05, 0.001, 0.3, -0.2, 1.0, -0.02, 0.5])
    theta0 = np.linspace(-0.3, 0.3, 8)
    builder = DiagramBuilder()
    source = builder.AddSystem(ramp(speeds, theta0))
    dut = builder.AddSystem(PositionVelocityUnit())
    builder.Connect(source.get_output_port(), dut.get_input_port())
    simulator = Simulator(builder.Build())
    context = dut.GetMyContextFromRoot(simulator.get_context())
    bound = np.maximum(np.abs(speeds) / THRESHOLD, 1.0 / (KAPPA * T))
    for k in range(40, 80):
        simulator.AdvanceTo((k + 0.5) * T)  # the read at k T done
        theta = theta0 + speeds * k * T
        macro = MACRO_SENSORS.unpack(dut.GetOutputPort("macro_sensors").Eval(context))
        micro = MICRO_SENSORS.unpack(dut.GetOutputPort("micro_sensors").Eval(context))
        angles = np.concatenate([macro["q"], micro["theta"]])
        rates = np.concatenate([macro["q_dot"], micro["theta_dot"]])
        assert np.all(np.abs(angles - theta) <= 0.5 / KAPPA * (1 + 1e-9)), k
        assert np.all(np.abs(rates - speeds) <= bound * (1 + 1e-9)), k


def test_same_readings_as_the_encoder_and_the_velocity_unit():
    # With faults, the unit's outputs are those of QuadratureEncoder and VelocityEstimator
    # sampling the same signal (the unit only reads both together).
    encoder = EncoderParams(glitches=[EncoderGlitch(channel=6, time=0.0101, counts=3)])
    speeds = np.array([0.02, -0.05, 0.001, 0.3, -0.2, 1.0, -0.02, 0.5])
    builder = DiagramBuilder()
    source = builder.AddSystem(ramp(speeds, np.zeros(8)))
    systems = [
        builder.AddSystem(PositionVelocityUnit(encoder)),
        builder.AddSystem(QuadratureEncoder(encoder)),
        builder.AddSystem(VelocityEstimator(None, encoder)),
    ]
    for system in systems:
        builder.Connect(source.get_output_port(), system.get_input_port())
    simulator = Simulator(builder.Build())
    unit, quadrature, velocity = (s.GetMyContextFromRoot(simulator.get_context()) for s in systems)
    pairs = [
        ("theta_measured", systems[1], "theta_measured"),
        ("encoder_valid", systems[1], "valid"),
        ("theta_dot", systems[2], "theta_dot"),
        ("velocity_valid", systems[2], "valid"),
    ]
    flagged = False
    for k in range(1, 40):
        simulator.AdvanceTo((k + 0.5) * T)
        for name, other, other_name in pairs:
            other_context = quadrature if other is systems[1] else velocity
            np.testing.assert_array_equal(
                systems[0].GetOutputPort(name).Eval(unit),
                other.GetOutputPort(other_name).Eval(other_context),
            )
        flagged |= systems[0].GetOutputPort("encoder_valid").Eval(unit)[6] == 0.0
    assert flagged  # the glitch was seen


def test_unequal_sample_periods_are_refused():
    with pytest.raises(ValueError, match="velocity.sample_period"):
        PositionVelocityUnit(EncoderParams(sample_period=1e-3), VelocityParams())
