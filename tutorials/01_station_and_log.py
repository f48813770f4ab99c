# %% [markdown]
# # 1. The station, the Figure 9 diagram and the log
#
# The model is a Drake `Diagram`. It has two layers, as in Drake's own hardware-station
# examples:
#
# * the **station** (`MakeMacroMicroStation`): the 8-DOF robot (a `MultibodyPlant`) seen
#   through the hardware of the paper's §2.0, the quadrature encoders, the dual-mode velocity
#   unit, the strain gauges behind the multiplexed 12-bit A/D converter and the 12-bit D/A
#   converters with their amplifiers. A controller reads `q`, `theta`, `f`, ... and writes
#   `tau_command`, as the paper's compute units did;
# * the **controllers** of Figure 9 (`build_diagram`): trajectory planner, impedance law,
#   macro trajectory generator, macro inverse kinematics and joint servos, wired around the
#   station, plus a logger.
#
# In this tutorial we first put the bare station in our own `DiagramBuilder` and drive it with
# zero torque (the robot sags under gravity and we watch what the sensors report), then build
# the whole Figure 9 diagram, simulate it and read its log.
#
# Settings: `MM_DRAKE_TUTORIAL_OUT` (output directory) and `MM_DRAKE_TUTORIAL_SHORT=1` (a short
# horizon, used by the tests).

# %%
import os
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, Multiplexer, VectorLogSink

from mm_drake.diagram import LOG_PERIOD, MakeMacroMicroStation, build_diagram
from mm_drake.run import collect_log
from mm_drake.scenario import load_scenario

OUT = Path(os.environ.get("MM_DRAKE_TUTORIAL_OUT", "out/tutorials/01_station_and_log"))
SHORT = os.environ.get("MM_DRAKE_TUTORIAL_SHORT", "0") == "1"
OUT.mkdir(parents=True, exist_ok=True)

# %% [markdown]
# ## The station in your own builder
#
# A scenario (a YAML file of typed dataclasses, every field validated) describes the robot, the
# hardware, the controller gains and the task. `load_scenario` takes a bundled name or a path
# and `key.path=value` overrides.

# %%
short = ["duration_s=0.3", "disturbance.start_s=0.05"]  # the push must start inside the run
scenario = load_scenario("disturbance", short if SHORT else ["duration_s=2.5"])
station = MakeMacroMicroStation(scenario)
robot = station.robot
print(
    "station inputs: ",
    [
        station.diagram.get_input_port(i).get_name()
        for i in range(station.diagram.num_input_ports())
    ],
)
print(
    "station outputs:",
    [
        station.diagram.get_output_port(i).get_name()
        for i in range(station.diagram.num_output_ports())
    ],
)

# %% [markdown]
# With every torque command at zero (the spindle's drive wired in, as `build_diagram` does),
# the arm falls. The encoders (`q`, `theta`) report the fall quantised to whole counts; the
# plant's `state` port is the ground truth, for logging only: a controller must never read it.

# %%
builder = DiagramBuilder()
st = builder.AddNamedSystem("station", station.diagram)
zeros = builder.AddSystem(ConstantVectorSource(np.zeros(8)))
commands = builder.AddSystem(Multiplexer([8, 1]))
builder.Connect(zeros.get_output_port(), commands.get_input_port(0))
builder.Connect(st.GetOutputPort("spindle_command"), commands.get_input_port(1))
builder.Connect(commands.get_output_port(), st.GetInputPort("tau_command"))
no_push = builder.AddSystem(ConstantVectorSource(np.zeros(3)))
builder.Connect(no_push.get_output_port(), st.GetInputPort("f_disturbance_W"))
sinks = {}
for name in ("theta", "state"):
    port = st.GetOutputPort(name)
    sinks[name] = builder.AddSystem(VectorLogSink(port.size(), LOG_PERIOD))
    builder.Connect(port, sinks[name].get_input_port())
diagram = builder.Build()

simulator = Simulator(diagram)
context = simulator.get_mutable_context()
plant_context = robot.plant.GetMyMutableContextFromRoot(context)
robot.spindle_joint.set_angular_rate(plant_context, scenario.robot.tool.speed)
simulator.AdvanceTo(0.05 if SHORT else 0.2)

theta_log = sinks["theta"].FindLog(context)
state_log = sinks["state"].FindLog(context)
t_fall = theta_log.sample_times()
theta_measured = theta_log.data()[0]
theta_true = state_log.data()[robot.theta_q[0]]

fig, ax = plt.subplots(figsize=(7, 3.5))
ax.plot(t_fall, np.degrees(theta_true), label="true theta_1 (plant state)")
ax.step(t_fall, np.degrees(theta_measured), where="post", label="encoder reading theta_1")
ax.set_xlabel("t [s]")
ax.set_ylabel("deg")
ax.set_title("Zero torque: the micro arm falls; the encoder reads whole counts")
ax.legend()
fig.tight_layout()
fig.savefig(OUT / "station_zero_torque.png", dpi=110)

# %% [markdown]
# ## The whole Figure 9 diagram
#
# `build_diagram` adds the station and the controllers to one builder and returns handles to
# every block. `initialize` puts the arm at its start pose (macro from the closed-form inverse
# kinematics, micro centred, spindle at speed). The `disturbance` scenario holds the tool in
# free space and pushes it with 5 N along x_W for 0.8 s from t = 0.5 s (in the short run the
# push is moved earlier so that it happens at all).

# %%
overrides = ["duration_s=0.3", "disturbance.start_s=0.05", "disturbance.duration_s=0.15"]
scenario = load_scenario("disturbance", overrides if SHORT else [])
mm = build_diagram(scenario)
print("blocks:", [s.get_name() for s in mm.diagram.GetSystems()])
simulator = Simulator(mm.diagram)
context = simulator.get_mutable_context()
mm.initialize(context)
simulator.AdvanceTo(scenario.duration_s)

# %% [markdown]
# ## Reading the log
#
# `collect_log` turns the logger into named arrays (one row per millisecond, SI units, world
# frame W unless the name says otherwise; the full list is in `mm_drake.run`'s docstring).
# `X_R_W` is the true micro tip, `X0_W` the equilibrium point the planner commands, `x_i` the
# micro's offset from its workspace centre in its own frame M, `f_measured` the strain-gauge
# readings the controller saw.

# %%
log = collect_log(mm, context)
print({name: value.shape for name, value in log.items()})
t = log["t"]
deflection = log["X_R_W"] - log["X0_W"]

fig, axes = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
axes[0].plot(t, log["f_disturbance_W"][:, 0], label="push on the tool, x_W")
axes[0].plot(t, log["f_measured"][:, 0], label="strain gauge f_x (frame M)")
axes[0].set_ylabel("N")
axes[0].legend()
axes[1].plot(t, deflection * 1e3)
axes[1].set_ylabel("X_R - X_0 [mm]")
axes[1].legend(["x", "y", "z"])
axes[2].plot(t, log["tau_micro"])
axes[2].set_ylabel("micro torque [N*m]")
axes[2].set_xlabel("t [s]")
axes[2].legend(["tau_1", "tau_2", "tau_3"])
fig.suptitle("Figure 9 diagram, disturbance scenario: the log")
fig.tight_layout()
fig.savefig(OUT / "log_overview.png", dpi=110)

# %% [markdown]
# The push deflects the tip by about F / K_s along x, a spring, and it comes back when the
# push ends: tutorial 2 looks at that spring (and its mass and damper) closely. Note the
# strain gauge's sign: `f` is the force the world applies ON the tip, expressed in the micro
# frame M, whose axes are not the world's (here x_M = x_W).

# %%
push = log["f_disturbance_W"][:, 0] > 0
settled = push & (t > t[push][0] + 0.5 * (t[push][-1] - t[push][0]))
print(
    f"deflection under the push: {deflection[settled, 0].mean() * 1e3:.2f} mm, "
    f"F/K_s = {scenario.disturbance.force_W[0] / scenario.impedance.stiffness[0] * 1e3:.2f} mm"
)
