# %% [markdown]
# # 5. Redundancy: the macro keeps the micro centred
#
# The robot has 8 joints for a 3-D tool position plus 2 orientation angles: "3 degrees of
# redundancy along the translational axes" (§3.0). The micro gives the fast, light, precise
# response but has a small workspace (about +/- 25 mm); the macro has the reach but is slow and
# purely position controlled. "The redundancy should be used to keep the micro robot from
# reaching its workspace limit, where one or more degrees of freedom would be lost": the
# **macro trajectory generator** of Figure 9 reads the micro's tip offset x_i and keeps
# updating the macro's desired position x_ad "such that the micro robot is centered in its
# workspace". Here we slide 8 cm across the plate with the generator on, and with it off
# (`build_diagram(..., centring=False)`: the macro holds its start pose and the micro alone
# has to follow X_0).

# %%
import os
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from mm_drake.plan import SLIDE, EquilibriumPlan
from mm_drake.run import simulate, task_figures
from mm_drake.scenario import QUICK_TASK_OVERRIDES, load_scenario

OUT = Path(os.environ.get("MM_DRAKE_TUTORIAL_OUT", "out/tutorials/05_redundancy"))
SHORT = os.environ.get("MM_DRAKE_TUTORIAL_SHORT", "0") == "1"
OUT.mkdir(parents=True, exist_ok=True)

# %%
if SHORT:
    overrides = list(QUICK_TASK_OVERRIDES)
else:
    overrides = ["task.path_uv=[[-0.04, 0.0], [0.04, 0.0]]", "duration_s=4.2"]
scenario = load_scenario("approach_slide_leave", overrides)


logs = {
    "centring on": simulate(scenario, progress=False, centring=True)[0],
    "centring off": simulate(scenario, progress=False, centring=False)[0],
}

# %% [markdown]
# ## Where the micro is in its workspace
#
# x_i is the true micro tip offset from its workspace centre, in the micro frame M (x_M along
# the slide here). With centring the macro follows the slide and x_i stays within a few mm;
# without it x_i must cover the whole slide and runs into the edge of the workspace.

# %%
half = scenario.robot.micro.workspace_half_width
plan = EquilibriumPlan(scenario)
slide = plan.phase_times(SLIDE)
fig, axes = plt.subplots(3, 1, figsize=(7, 8), sharex=True)
for label, log in logs.items():
    axes[0].plot(log["t"], log["x_i"][:, 0] * 1e3, label=label)
    axes[1].plot(log["t"], (log["x_a_W"][:, 0] - log["x_a_W"][0, 0]) * 1e3, label=label)
    normal = -log["o_d"]
    axes[2].plot(log["t"], np.einsum("ij,ij->i", log["contact_force_W"], normal), label=label)
for sign in (1, -1):
    axes[0].axhline(sign * half * 1e3, color="k", ls="--", lw=0.8)
axes[0].set_ylabel("micro offset x_i,x [mm]")
axes[0].set_title(f"dashed: workspace half width {half * 1e3:.0f} mm", fontsize=9)
axes[1].set_ylabel("macro tip x_a moved [mm]")
axes[2].set_ylabel("normal force [N]")
axes[2].axhline(scenario.task.desired_force_N, color="0.5", lw=0.8)
axes[2].set_xlabel("t [s]")
for ax in axes:
    ax.axvspan(slide[0], min(slide[1], scenario.duration_s), color="#e6f4ea", zorder=0)
axes[0].legend(fontsize=8)
fig.tight_layout()
fig.savefig(OUT / "centring_on_off.png", dpi=110)

# %%
for label, log in logs.items():
    figures = task_figures(scenario, log)
    offset = np.array(figures["max_micro_offset_m"]) * 1e3
    rms = figures.get("normal_force_rms_error_N")
    print(
        f"{label}: largest |x_i| per axis {np.round(offset, 1)} mm, "
        f"normal-force RMS error in the slide {rms if rms is None else round(rms, 3)} N"
    )

# %% [markdown]
# Without centring, x_i runs along with X_0 (x_M points against x_W in this pose, hence the
# sign), passes the nominal +/- 25 mm workspace and stops at the end of the arms' travel near
# 39 mm: from there on the tool no longer slides although X_0 moves on, the tangential spring
# stretches, friction and the stretched links disturb the normal force (RMS error several
# times larger), and the lift-off comes late. Near that limit the micro's Jacobian degrades
# and the law's approximate kinematics errs more (tutorial 4); at the limit a direction of
# motion is lost. With centring the macro carries the micro along the 8 cm slide and x_i stays
# within a few mm: the whole robot "can respond to external disturbances with the quick
# reaction of the micro robot over the entire workspace of the macro robot" (§3.0).
