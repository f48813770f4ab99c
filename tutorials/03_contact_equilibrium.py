# %% [markdown]
# # 3. Contact through the equilibrium point (Figure 8)
#
# Paper §3.0: with impedance control "specific forces or positions are never specified. The
# control variable is the equilibrium point of the mass, spring, damper system". Figure 8
# shows an equilibrium path X_0 that comes down to a surface, slides across it and leaves:
# where X_0 runs *inside* the surface the tool cannot follow, the target spring is stretched and
# pushes on the surface with K_s (X_R - X_0). "By using the spring constant and surface location
# information, it is simple to calculate the equilibrium point's trajectory to produce a desired
# force": to press with F_d, put X_0 a depth F_d / K_s below the point where the tool rests.
#
# The planner (`mm_drake.plan.EquilibriumPlan`) does exactly that; it also knows the contact's
# own stiffness k_e (pad and work piece in series), so the tool rests F_d / k_e inside the
# surface and X_0 a further F_d / K_s.

# %%
import os
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from mm_drake.plan import PHASE_NAMES, SLIDE, EquilibriumPlan
from mm_drake.run import simulate, task_figures, write_animation
from mm_drake.scenario import QUICK_TASK_OVERRIDES, load_scenario
from mm_drake.surfaces import Surface, contact_stiffness

OUT = Path(os.environ.get("MM_DRAKE_TUTORIAL_OUT", "out/tutorials/03_contact_equilibrium"))
SHORT = os.environ.get("MM_DRAKE_TUTORIAL_SHORT", "0") == "1"
OUT.mkdir(parents=True, exist_ok=True)

# %% [markdown]
# ## The plan
#
# The bundled `approach_slide_leave` scenario presses 10 N with K_s = 1000 N/m on the flat
# plate. We shorten the slide to 8 cm (the short run of the tests shortens every phase).

# %%
if SHORT:
    overrides = list(QUICK_TASK_OVERRIDES)
else:
    overrides = ["task.path_uv=[[-0.04, 0.0], [0.04, 0.0]]", "duration_s=4.2"]
scenario = load_scenario("approach_slide_leave", overrides)
plan = EquilibriumPlan(scenario)
surface = Surface(scenario.robot.workpiece)
c0, n0 = surface.point_and_normal(np.zeros(2))
F_d = scenario.task.desired_force_N
K_s = scenario.impedance.stiffness[2]
k_e = contact_stiffness(scenario.robot)
reach = scenario.robot.tool.tool_length + scenario.robot.tool.pad_radius
print(f"F_d = {F_d} N, K_s = {K_s} N/m, k_e = {k_e:.0f} N/m")
print(
    f"X_0 below the resting tool: F_d/K_s = {F_d / K_s * 1e3:.1f} mm; "
    f"tool inside the surface: F_d/k_e = {F_d / k_e * 1e3:.3f} mm"
)
for phase in range(len(PHASE_NAMES)):
    t0, t1 = plan.phase_times(phase)
    if np.isfinite(t0):
        print(f"  {PHASE_NAMES[phase]:>8}: {t0:.2f} .. {min(t1, scenario.duration_s):.2f} s")

# %% [markdown]
# ## Simulate and compare with Figure 8

# %%
log, wall = simulate(scenario, progress=False)
print(f"simulated {scenario.duration_s} s in {wall:.1f} s")
t = log["t"]
height = lambda p: (p - c0) @ n0  # noqa: E731  height above the plate, m
X0_h = height(log["X0_W"]) - reach
tool_h = height(log["p_WTool"])
normal = -log["o_d"]
f_normal = np.einsum("ij,ij->i", log["contact_force_W"], normal)
f_desired = np.einsum("ij,ij->i", log["desired_force_W"], normal)

fig, ax = plt.subplots(figsize=(7, 3.5))
ax.axhspan(-0.02, 0.0, color="0.85", label="work piece")
ax.plot(log["X0_W"][:, 0] * 1e3, X0_h * 1e3, "--", label="equilibrium point X_0 (pad frame)")
ax.plot(log["p_WTool"][:, 0] * 1e3, tool_h * 1e3, label="tool pad X_R")
ax.set_ylim(-0.02e3, (scenario.task.start_height_m + 0.005) * 1e3)
ax.set_xlabel("x_W [mm]")
ax.set_ylabel("height above the plate [mm]")
ax.set_title("Figure 8: X_0 runs F_d/K_s inside the surface; the tool slides on it")
ax.legend(fontsize=8)
fig.tight_layout()
fig.savefig(OUT / "figure8_paths.png", dpi=110)

# %% [markdown]
# X_0 is drawn shifted by the tool length so both curves are heights of the pad: the pad stops
# on the surface while X_0 carries on down to 10 mm below it, slides, and comes back up. The
# force the spring produces:

# %%
fig, axes = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True)
axes[0].plot(t, f_normal, label="contact force along the normal")
axes[0].plot(t, f_desired, "--", label="nominal K_s depth (planner)")
axes[0].set_ylabel("N")
axes[0].legend(fontsize=8)
depth = -(X0_h - tool_h)
axes[1].plot(t, depth * 1e3, label="X_R - X_0 along the normal")
axes[1].axhline(F_d / K_s * 1e3, color="0.5", lw=0.8, label="F_d / K_s")
axes[1].set_ylabel("mm")
axes[1].set_xlabel("t [s]")
axes[1].legend(fontsize=8)
for ax in axes:
    for phase in (SLIDE,):
        t0, t1 = plan.phase_times(phase)
        ax.axvspan(t0, min(t1, t[-1]), color="#e6f4ea", zorder=0)
fig.suptitle("Force from the spring: F = K_s (X_R - X_0) (slide shaded)")
fig.tight_layout()
fig.savefig(OUT / "contact_force.png", dpi=110)

# %%
figures = task_figures(scenario, log)
for key in ("mean_normal_force_N", "normal_force_rms_error_N", "first_touch_peak_N"):
    if key in figures:
        print(f"{key}: {figures[key]}")

# %% [markdown]
# In the slide the normal force stays close to F_d (the printed RMS error is over the slide
# after 0.2 s of settling). At the instant of touch a brief spike appears: the pad arrives with
# some speed and is stopped by the stiff contact, and the mass and damper terms of the
# impedance act on it (tutorial 2); a slower approach or smaller M_s and C_s reduce it. In the
# short test run the approach is rushed, so that peak is large.

# %%
write_animation(scenario, log, OUT / "approach_slide_leave.html")
