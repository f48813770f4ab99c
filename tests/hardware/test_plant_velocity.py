"""The real plant through the encoder and the dual-mode velocity unit: at low speed the
dual-mode estimate beats the plain count difference (paper §2.0, "a more accurate velocity
signal with minimized quantization effects")."""

import math

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import MatrixGain, Multiplexer, TrajectorySource, ZeroOrderHold
from pydrake.trajectories import PiecewisePolynomial

from mm_drake.hardware.quadrature_encoder import QuadratureEncoder
from mm_drake.hardware.velocity_estimator import VelocityEstimator
from mm_drake.params import RobotParams
from mm_drake.plant import HOME_Q, add_robot

T = 1.0e-3
AMPLITUDE = 0.003  # rad, waist
FREQUENCY = 0.5  # Hz: peak 9.4 mrad/s, 1.5 counts per 1 ms sample at 159155 counts/rad
DURATION = 2.5
SETTLE = 0.5  # s discarded while the other joints sag onto their PD springs


def test_dual_mode_beats_count_difference_at_low_speed():
    builder = DiagramBuilder()
    robot = add_robot(builder, RobotParams(), workpiece="none")
    plant = robot.plant
    nq, nv = plant.num_positions(), plant.num_velocities()
    macro_q = robot.macro_q
    macro_v = np.array([j.velocity_start() for j in robot.macro_joints])
    # Joint-space PD on the 5 macro joints (C++ primitives only): tau = K (x_d - x).
    gains = np.zeros((nv, nq + nv))
    for q_index, v_index in zip(macro_q, macro_v, strict=True):
        gains[v_index, q_index] = 2.0e4  # N*m/rad
        gains[v_index, nq + v_index] = 4.0e2  # N*m*s/rad
    actuation = plant.MakeActuationMatrix().T  # 9 x nv selection (joint-side torques)
    pd = builder.AddSystem(MatrixGain(actuation @ np.hstack([gains, -gains])))
    times = np.arange(0.0, DURATION + 0.01, 0.01)
    q_d = np.zeros((nq, times.size))
    q_d[macro_q, :] = HOME_Q[:, np.newaxis]
    q_d[macro_q[0], :] += AMPLITUDE * np.sin(2 * math.pi * FREQUENCY * times)
    qd_d = np.zeros_like(q_d)
    qd_d[macro_q[0], :] = (
        AMPLITUDE * 2 * math.pi * FREQUENCY * np.cos(2 * math.pi * FREQUENCY * times)
    )
    desired = builder.AddSystem(
        TrajectorySource(PiecewisePolynomial.CubicHermite(times, q_d, qd_d), 1)
    )
    mux = builder.AddSystem(Multiplexer([nq + nv, nq + nv]))
    builder.Connect(desired.get_output_port(), mux.get_input_port(0))
    builder.Connect(plant.get_state_output_port(), mux.get_input_port(1))
    builder.Connect(mux.get_output_port(), pd.get_input_port())
    builder.Connect(pd.get_output_port(), plant.get_actuation_input_port())
    # The 8 encoder angles: macro joints, then theta_1..3.
    select = np.zeros((8, nq + nv))
    for row, q_index in enumerate(list(macro_q) + list(robot.theta_q)):
        select[row, q_index] = 1.0
    angles = builder.AddSystem(MatrixGain(select))
    builder.Connect(plant.get_state_output_port(), angles.get_input_port())
    encoder = builder.AddSystem(QuadratureEncoder())
    velocity = builder.AddSystem(VelocityEstimator())
    builder.Connect(angles.get_output_port(), encoder.get_input_port())
    builder.Connect(angles.get_output_port(), velocity.get_input_port())
    true_rate = builder.AddSystem(ZeroOrderHold(T, 1))  # sampled like the estimator
    pick = builder.AddSystem(MatrixGain(np.eye(nq + nv)[[nq + macro_v[0]], :]))
    builder.Connect(plant.get_state_output_port(), pick.get_input_port())
    builder.Connect(pick.get_output_port(), true_rate.get_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    root = simulator.get_mutable_context()
    robot.set_macro_positions(plant.GetMyMutableContextFromRoot(root), HOME_Q)
    contexts = [s.GetMyContextFromRoot(root) for s in (encoder, velocity, true_rate)]

    counts, dual, truth = [], [], []
    for k in range(1, round(DURATION / T)):
        simulator.AdvanceTo(k * T + 0.25 * T)
        counts.append(encoder.GetOutputPort("counts").Eval(contexts[0])[0])
        dual.append(velocity.GetOutputPort("theta_dot").Eval(contexts[1])[0])
        truth.append(true_rate.get_output_port().Eval(contexts[2])[0])
    counts, dual, truth = np.array(counts), np.array(dual), np.array(truth)
    kappa = encoder.kappa[0]
    difference = np.diff(counts) / (kappa * T)  # plain count difference at reads 2..K
    keep = slice(round(SETTLE / T), None)
    midpoint = 0.5 * (truth[1:] + truth[:-1])[keep]  # the count difference's best alignment
    truth, dual = truth[1:][keep], dual[1:][keep]
    difference = difference[keep]
    # The joint really moves slowly: under 2 counts per sample, i.e. below 1/(kappa T) x 2.
    assert 0.5 * AMPLITUDE * 2 * math.pi * FREQUENCY < np.abs(truth).max() < 2.0 / (kappa * T)
    rms_dual = np.sqrt(np.mean((dual - truth) ** 2))
    rms_difference = np.sqrt(np.mean((difference - truth) ** 2))
    rms_difference_mid = np.sqrt(np.mean((difference - midpoint) ** 2))
    print(
        f"low-speed RMS error: dual-mode {rms_dual:.3e} rad/s, count difference "
        f"{rms_difference:.3e} rad/s ({rms_difference_mid:.3e} vs the mid-sample rate), "
        f"peak speed {np.abs(truth).max():.3e} rad/s"
    )
    assert rms_dual < 0.5 * min(rms_difference, rms_difference_mid)
