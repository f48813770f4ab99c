# %% [markdown]
# # 2. The impedance law: the tool behaves like the mass-spring-damper you choose
#
# Paper §3.0: "The manipulator's end-effector reacts to environmental disturbances in the same
# manner as a linear mass, spring, damper system. The mass, spring, and damper values are
# controlled electronically and can be different along different axes":
#
#     F_ext = M_s (X_R'' - X_0'') + C_s (X_R' - X_0') + K_s (X_R - X_0)
#
# The impedance law's two groups (`ImpedancePositionGroup` at 500 Hz, `ImpedanceForceGroup` at
# 2 kHz, Figure 11) combine this target with the micro's §1.2 dynamics and output the micro
# torques. Here we give each world axis its own M_s, C_s, K_s, push the tool in free space
# with the same force along all three axes and compare each axis with the closed-form
# mass-spring-damper: static deflection F / K_s, ringing at sqrt(K_s / M_s), damping ratio
# C_s / (2 sqrt(K_s M_s)).

# %%
import os
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from scipy.signal import lsim

from mm_drake.run import simulate, write_animation
from mm_drake.scenario import load_scenario

OUT = Path(os.environ.get("MM_DRAKE_TUTORIAL_OUT", "out/tutorials/02_impedance_law"))
SHORT = os.environ.get("MM_DRAKE_TUTORIAL_SHORT", "0") == "1"
OUT.mkdir(parents=True, exist_ok=True)

# %% [markdown]
# ## Three axes, three impedances
#
# x: light and lightly damped (it rings); y: stiff, damping ratio 0.7; z: heavy, critically
# damped. The gains go in through scenario overrides (validated: a negative mass is refused
# with an error that names `impedance.mass`).

# %%
mass = np.array([0.2, 0.5, 1.0])  # M_s, kg
stiffness = np.array([1000.0, 2000.0, 1500.0])  # K_s, N/m
zeta = np.array([0.15, 0.7, 1.0])  # chosen damping ratios
damping = 2.0 * zeta * np.sqrt(stiffness * mass)  # C_s, N*s/m
push_N = 4.0
start, duration, total = (0.05, 0.15, 0.3) if SHORT else (0.3, 0.6, 1.5)
scenario = load_scenario(
    "disturbance",
    [
        f"impedance.mass={mass.tolist()}",
        f"impedance.damping={damping.tolist()}",
        f"impedance.stiffness={stiffness.tolist()}",
        f"disturbance.force_W={[push_N] * 3}",
        f"disturbance.start_s={start}",
        f"disturbance.duration_s={duration}",
        f"duration_s={total}",
    ],
)
for axis, m, c, k, z in zip("xyz", mass, damping, stiffness, zeta, strict=True):
    print(
        f"{axis}: M_s={m} kg C_s={c:.1f} N*s/m K_s={k:.0f} N/m -> F/K={push_N / k * 1e3:.2f} mm,"
        f" omega_n={np.sqrt(k / m):.1f} rad/s, zeta={z}"
    )
log, wall = simulate(scenario, progress=False)
print(f"simulated {total} s in {wall:.1f} s")

# %% [markdown]
# ## Compare with the ideal mass-spring-damper
#
# The reference is the linear system M x'' + C x' + K x = F(t) driven by the same logged push,
# solved by `scipy.signal.lsim`. The simulation is the whole robot: the plant with its flex
# bearings and the exact closed-chain kinematics, quantised and delayed sensors, the 12-bit
# D/A, the controller's approximate kinematics and the macro moving underneath.

# %%
t = log["t"]
deflection = log["X_R_W"] - log["X0_W"]
force = log["f_disturbance_W"]
fig, axes = plt.subplots(3, 1, figsize=(7, 8), sharex=True)
for i, (ax, axis) in enumerate(zip(axes, "xyz", strict=True)):
    _, ideal, _ = lsim(([1.0], [mass[i], damping[i], stiffness[i]]), force[:, i], t)
    ax.plot(t, deflection[:, i] * 1e3, label="simulated X_R - X_0")
    ax.plot(t, ideal * 1e3, "--", label="ideal M-C-K")
    ax.axhline(push_N / stiffness[i] * 1e3, color="0.6", lw=0.8, label="F / K_s")
    ax.set_ylabel(f"{axis} [mm]")
    ax.set_title(
        f"{axis}: M_s={mass[i]} kg, K_s={stiffness[i]:.0f} N/m, zeta={zeta[i]}", fontsize=9
    )
    error = np.abs(deflection[t >= start, i] - ideal[t >= start]).max()
    print(f"{axis}: largest gap to the ideal response from the push on {error * 1e3:.3f} mm")
axes[0].legend(fontsize=8)
axes[-1].set_xlabel("t [s]")
fig.tight_layout()
fig.savefig(OUT / "per_axis_response.png", dpi=110)

# %% [markdown]
# Each axis follows its own second-order response closely: the x axis rings at
# sqrt(K_s/M_s) = 71 rad/s and settles at F/K_s = 4 mm; z creeps to F/K_s without overshoot.
# The law shapes the tool's response, not the robot's true mass (about 0.25 kg at the tip,
# §1): that is what "controlled electronically" means. The small dip of z at t = 0 is the
# start-up transient: the arm starts at rest and the macro servos and the gravity compensation
# settle in the first 0.1 s.

# %% [markdown]
# ## Why small M_s and C_s matter for force precision
#
# On a surface, §3.0 puts the nominal force in the spring: X_0 sits F_d / K_s inside the
# surface. "The force at the contact point will be influenced by contributions due to the
# mass and damper as well. Consequently, if precise force control is important, the smaller
# the mass and damper values are the better." When the tool slides over a wavy surface of
# height a sin(omega t) while X_0 follows the nominal surface, X_R - X_0 carries the waviness,
# and the force varies by |K_s - M_s omega^2 + i C_s omega| a: at low frequency only the spring
# acts (that part is the intended compliance), above sqrt(K_s/M_s) the mass and damper
# dominate. The same terms push on the surface whenever X_R'' or X_R' differ from X_0's, e.g.
# at the first touch. The macro-micro design makes small M_s possible: the micro's tip
# inertia is only about 250 g (§1).

# %%
omega = np.logspace(0, 3, 200)
waviness = 0.2e-3  # m
fig, ax = plt.subplots(figsize=(7, 3.8))
for m, c, label in ((0.2, 12.0, "M_s=0.2 kg, C_s=12 N*s/m"), (2.0, 120.0, "M_s=2 kg, C_s=120")):
    k = 1000.0
    ax.loglog(omega, np.abs(k - m * omega**2 + 1j * c * omega) * waviness, label=label)
ax.loglog(omega, 1000.0 * waviness * np.ones_like(omega), "k:", label="spring alone")
ax.set_xlabel("waviness frequency seen by the sliding tool [rad/s]")
ax.set_ylabel("force variation [N]")
ax.set_title("0.2 mm waviness under K_s = 1000 N/m")
ax.legend(fontsize=8)
fig.tight_layout()
fig.savefig(OUT / "mass_damper_force_error.png", dpi=110)

# %% [markdown]
# The motion, in MeshCat (open the HTML in a browser; it plays offline).

# %%
write_animation(scenario, log, OUT / "push_response.html")
