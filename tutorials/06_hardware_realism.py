# %% [markdown]
# # 6. Hardware realism: quantisation, the dual-mode velocity, delays
#
# The controllers never see the plant's true state; they see what the paper's §2.0 hardware
# delivers: encoder counts (24-bit position registers), a velocity from the position/velocity
# unit, force readings from one 12-bit A/D converter multiplexed over the strain gauges (3 us
# per channel), and torques through 12-bit D/A converters; and the compute units exchange
# messages with a latency. Each of these is a Drake system in `mm_drake/hardware/`, which we
# drive here alone with known signals.

# %%
import os
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource, VectorLogSink
from pydrake.trajectories import PiecewisePolynomial

from mm_drake.compute.report import table
from mm_drake.diagram import partition_report
from mm_drake.hardware.delay import TransportDelay
from mm_drake.hardware.quadrature_encoder import QuadratureEncoder
from mm_drake.hardware.strain_gauge_adc import StrainGaugeADC
from mm_drake.hardware.velocity_estimator import MODE_TIMER, VelocityEstimator
from mm_drake.params.hardware import EncoderParams, StrainGaugeParams, VelocityParams
from mm_drake.scenario import load_scenario

OUT = Path(os.environ.get("MM_DRAKE_TUTORIAL_OUT", "out/tutorials/06_hardware_realism"))
SHORT = os.environ.get("MM_DRAKE_TUTORIAL_SHORT", "0") == "1"
OUT.mkdir(parents=True, exist_ok=True)
MICRO = 5  # channel of theta_1 (channels: macro joints 0-4, micro arms 5-7)


def drive(system, input_name: str, trajectory, outputs: list[str], t_end: float, dt: float):
    """Feeds ``trajectory`` into ``system``'s input and logs its outputs every dt seconds."""
    builder = DiagramBuilder()
    dut = builder.AddSystem(system)
    source = builder.AddSystem(TrajectorySource(trajectory))
    builder.Connect(source.get_output_port(), dut.GetInputPort(input_name))
    sinks = {}
    for name in outputs:
        port = dut.GetOutputPort(name)
        sinks[name] = builder.AddSystem(VectorLogSink(port.size(), dt))
        builder.Connect(port, sinks[name].get_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(t_end)
    context = simulator.get_context()
    logs = {name: sink.FindLog(context) for name, sink in sinks.items()}
    t = logs[outputs[0]].sample_times()
    return t, {name: log.data().T for name, log in logs.items()}


# %% [markdown]
# ## Encoder quantisation
#
# A micro arm's encoder: 10000 lines, 4x decoding, so kappa = 40000 / (2 pi) = 6366 counts per
# radian; the reading is a whole number of counts, within half a count of the truth. (In the
# station, `PositionVelocityUnit` samples the encoders and the velocity unit below together and
# hands the controllers the messages `macro_sensors` and `micro_sensors`.)

# %%
t_end = 0.05 if SHORT else 0.2
times = np.linspace(0.0, t_end, 201)
truth = np.zeros((8, times.size))
truth[MICRO] = 2e-3 * np.sin(2 * np.pi * 10.0 * times)
theta_source = PiecewisePolynomial.FirstOrderHold(times, truth)
encoder = QuadratureEncoder(EncoderParams())
t, out = drive(encoder, "theta", theta_source, ["theta_measured"], t_end, 1e-4)
true_now = np.array([theta_source.value(x)[MICRO, 0] for x in t])
kappa = encoder.kappa[MICRO]

fig, axes = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
axes[0].plot(t, true_now * 1e3, label="true theta_1")
axes[0].step(t, out["theta_measured"][:, MICRO] * 1e3, where="post", label="encoder reading")
axes[0].set_ylabel("mrad")
axes[0].legend(fontsize=8)
axes[1].plot(t, (out["theta_measured"][:, MICRO] - true_now) * kappa)
axes[1].axhline(0.5, color="k", ls="--", lw=0.8)
axes[1].axhline(-0.5, color="k", ls="--", lw=0.8)
axes[1].set_ylabel("error [counts]")
axes[1].set_xlabel("t [s]")
axes[1].set_title("within +/- 1/2 count, plus the hold between the 2 kHz reads", fontsize=9)
fig.tight_layout()
fig.savefig(OUT / "encoder_quantisation.png", dpi=110)

# %% [markdown]
# ## The dual-mode velocity estimate
#
# §2.0: "At low speeds, velocity is generated in hardware by a free running counter which
# measures time between successive encoder counts. At high speeds, velocity is determined by
# calculating the number of encoder counts which have passed during the previous sample period",
# chosen on every read by comparing the counter with a threshold. Drive theta_1 with a steadily
# rising speed, 0 to 4 rad/s, and compare the estimate with the plain count difference
# (counts per read / T), whose resolution is 1 / (kappa T) = 0.31 rad/s at T = 0.5 ms.

# %%
t_end = 0.25 if SHORT else 1.0
accel = 4.0  # rad/s^2, so theta_dot = 4 t
times = np.linspace(0.0, t_end, 401)
truth = np.zeros((8, times.size))
truth[MICRO] = 0.5 * accel * times**2
speed_source = PiecewisePolynomial.CubicShapePreserving(
    times, truth, zero_end_point_derivatives=False
)
velocity_params = VelocityParams()
period = velocity_params.sample_period
estimator = VelocityEstimator(velocity_params, EncoderParams())
t, out = drive(estimator, "theta", speed_source, ["theta_dot", "mode"], t_end, period)
reads = np.array([speed_source.value(x)[MICRO, 0] for x in t])
counts = np.floor(reads * kappa + 0.5)
count_difference = np.concatenate([[0.0], np.diff(counts) / (kappa * period)])
switch_speed = velocity_params.timer_clock / (velocity_params.threshold * kappa)

fig, axes = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True)
axes[0].plot(t, count_difference - accel * t, color="0.7", label="count difference only")
axes[0].plot(t, out["theta_dot"][:, MICRO] - accel * t, label="dual-mode estimate")
axes[0].set_ylabel("rate error [rad/s]")
axes[0].set_title("error against the true rate 4 t", fontsize=9)
axes[0].legend(fontsize=8)
axes[1].plot(t, out["mode"][:, MICRO] == MODE_TIMER)
axes[1].set_yticks([0, 1], ["count diff.", "timer"])
axes[1].set_xlabel("t [s]")
axes[1].set_title(f"timer below {switch_speed:.2f} rad/s, count difference above", fontsize=9)
fig.tight_layout()
fig.savefig(OUT / "dual_mode_velocity.png", dpi=110)
slow = (t > 0.05) & (accel * t < switch_speed)
print(
    f"RMS error where the timer is used: dual-mode "
    f"{np.sqrt(np.mean((out['theta_dot'][slow, MICRO] - accel * t[slow]) ** 2)):.3f} rad/s, "
    f"count difference {np.sqrt(np.mean((count_difference[slow] - accel * t[slow]) ** 2)):.3f}"
)

# %% [markdown]
# At low speed the timer is much finer, but it lags: it averages the speed between the last
# two counts, which at the lowest speeds are milliseconds apart ("there may be significant
# time delay between new velocity acquisitions", §2.0). Once the counts come fast the count
# difference takes over.
#
# ## Force readings through the 12-bit A/D
#
# A slow ramp of f_z from 0 to 1 N: the reading steps by one code (50 N full scale over 2048
# codes, 0.024 N, times the calibration) and carries about half an LSB of amplifier noise.

#
# Here the input is a continuous ramp, so the A/D is asked to sample every channel at its own
# instant of the multiplexer's scan (`input_period=0`). In the station its input comes from the
# discrete plant, whose state changes only at its 0.5 ms steps: there the A/D converts every
# channel at the read instant from the plant's state after its step, the state the encoders
# see too, and the scan's ages (at most 15 us, below the step) remain a documented latency.

# %%
t_end = 0.05 if SHORT else 0.2
times = np.array([0.0, t_end])
wrench = np.zeros((6, 2))
wrench[5] = [0.0, 1.0]
gauges = StrainGaugeADC(StrainGaugeParams(input_period=0.0))
t, out = drive(
    gauges,
    "wrench",
    PiecewisePolynomial.FirstOrderHold(times, wrench),
    ["f"],
    t_end,
    StrainGaugeParams().sample_period,
)
fig, ax = plt.subplots(figsize=(7, 3.2))
ax.plot(t, t / t_end, "k--", label="true f_z")
ax.step(t, out["f"][:, 2], where="post", label="A/D reading f_z")
ax.set_xlabel("t [s]")
ax.set_ylabel("N")
ax.legend(fontsize=8)
fig.tight_layout()
fig.savefig(OUT / "adc_quantisation.png", dpi=110)
print(
    "multiplexer: age of each channel's sample at the read [us]:",
    [round(gauges.sample_age(k) * 1e6, 1) for k in range(5)],
)

# %% [markdown]
# ## Delays
#
# The multiplexer samples the five channels 3 us apart, so the oldest reading is 15 us old
# when the controller reads it (printed above). Larger delays come from the compute partition
# of §4.0: each message between compute units goes through the global memory mailbox (3 us
# plus 180 ns per word) and waits for the receiver's next cycle. `build_diagram` puts these
# latencies on the wires as `TransportDelay`s (a sampled signal held and shifted by d):

# %%
delay = TransportDelay(delay=1.25e-3, period=5e-4, size=1)
step = PiecewisePolynomial.ZeroOrderHold([0.0, 2e-3, 1.0], np.array([[0.0, 1.0, 1.0]]))
t, out = drive(delay, "u", step, ["y"], 8e-3, 5e-5)
fig, ax = plt.subplots(figsize=(7, 3))
ax.step(t, [step.value(x)[0, 0] for x in t], where="post", label="u: step at 2 ms")
ax.step(t, out["y"][:, 0], where="post", label="y: sampled at 2 kHz, delayed 1.25 ms")
ax.set_xlabel("t [s]")
ax.legend(fontsize=8)
fig.tight_layout()
fig.savefig(OUT / "transport_delay.png", dpi=110)

scenario = load_scenario("disturbance")
report = partition_report(scenario)
print(table(report, scenario.compute))
worst = sorted(report.delays.items(), key=lambda item: -item[1])[:5]
for (sender, receiver), latency in worst:
    print(f"{sender} -> {receiver}: {latency * 1e6:.0f} us")
