# %% [markdown]
# # 4. Approximate against exact micro kinematics: the Figure 10 error and its cost
#
# The micro is a closed chain: its tip is where three spheres meet, |Tip - P_k| = L_k (§1.1).
# The paper avoids the exact solution ("a very large and complex high order polynomial") and
# servos with an approximation, accurate when the links stay within about 10 degrees of centre:
#
#     Tip_k = A_k sin(theta_k) - L_k [(1 - cos alpha_k) + (1 - cos beta_k)]
#
# (`mm_drake.kinematics.micro_approx`: the link angles alpha, beta depend on the tip itself, so
# the recipe is applied in `passes` rounds, default 4.) §3.0 then measures what the
# approximation does to the impedance law: torques from both kinematics, mapped to one tip force
# by (J^T)^-1, compared in magnitude (%) and direction (deg), at the workspace centre and out to
# its edge (Figure 10a) and with tip velocity (Figure 10b). The paper's bound: under 2 % and
# 1 degree everywhere.

# %%
import functools
import os
import timeit
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from mm_drake.compute import flops
from mm_drake.figures.fig10 import (
    PAPER_DIRECTION_BOUND_DEG,
    PAPER_MAGNITUDE_BOUND_PCT,
    Figure10Params,
    compute_fig10,
)
from mm_drake.jit import interpreted
from mm_drake.kinematics import micro_approx, micro_exact
from mm_drake.kinematics.micro_geometry import MicroGeometry
from mm_drake.params import MicroParams
from mm_drake.params.compute import ComputeConfig

OUT = Path(os.environ.get("MM_DRAKE_TUTORIAL_OUT", "out/tutorials/04_approx_vs_exact"))
SHORT = os.environ.get("MM_DRAKE_TUTORIAL_SHORT", "0") == "1"
OUT.mkdir(parents=True, exist_ok=True)

# %% [markdown]
# ## Figure 10, for each number of passes
#
# `compute_fig10` evaluates the law along x_M (Figure 10a, 10b) and on a grid over the whole
# workspace; with one pass the recipe is the paper's formula with the link angles taken at the
# arm ends, more passes refine them.

# %%
samples = dict(offsets=11, grid=5) if SHORT else dict(offsets=51, grid=9)
studies = {
    p: compute_fig10(Figure10Params(approximation_passes=p, **samples)) for p in (1, 2, 3, 4)
}
offsets_mm = np.array(studies[4]["offsets_m"]) * 1e3
fig, (top, bottom) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
for passes, data in studies.items():
    top.semilogy(offsets_mm, data["fig10a"]["magnitude_error_pct"], label=f"{passes} pass(es)")
    bottom.semilogy(offsets_mm, data["fig10a"]["direction_error_deg"], label=f"{passes} pass(es)")
top.axhline(PAPER_MAGNITUDE_BOUND_PCT, color="k", ls="--", label="paper bound")
bottom.axhline(PAPER_DIRECTION_BOUND_DEG, color="k", ls="--")
top.set_ylabel("magnitude error [%]")
bottom.set_ylabel("direction error [deg]")
bottom.set_xlabel("tip offset along x_M [mm]")
top.set_title("Figure 10a: force error of the approximate law (v = 0, 4 lbf per axis)")
top.legend(fontsize=8)
fig.tight_layout()
fig.savefig(OUT / "fig10a_by_passes.png", dpi=110)

# %%
data = studies[4]
fig, ax = plt.subplots(figsize=(7, 3.5))
for sweep in data["fig10b"]:
    speed = np.linalg.norm(sweep["velocity_m_s"])
    ax.plot(offsets_mm, sweep["magnitude_error_pct"], label=f"|v| = {speed:.2f} m/s")
ax.plot(offsets_mm, data["fig10a"]["magnitude_error_pct"], "k", label="v = 0")
ax.set_xlabel("tip offset along x_M [mm]")
ax.set_ylabel("magnitude error [%]")
ax.set_title("Figure 10b: with tip velocity (4 passes, the controller's default)")
ax.legend(fontsize=8)
fig.tight_layout()
fig.savefig(OUT / "fig10b.png", dpi=110)

# %% [markdown]
# The error is zero at the centre and grows towards the edge, as the paper says. With one pass
# it exceeds the paper's 2 % near the edge of our micro's workspace; from two passes on it is
# well inside.

# %% [markdown]
# ## What it costs
#
# Two measures: the arithmetic (counted by running the kernels the simulation runs,
# `micro_approx.approx_evaluate` and `micro_exact.exact_evaluate`, interpreted on
# `mm_drake.compute.flops.Counted` numbers, weighted as the TMS320C31 compute unit is: a divide,
# a square root and a sine cost several plain operations), and the wall time per call here of
# the compiled kernel. The evaluation is the full one: tip, J theta_dot, J and J' (the force
# group needs only tip, J theta_dot and J' theta_dot, `tip_rates`, less).

# %%
geometry = MicroGeometry.from_params(MicroParams()).vector
theta = np.array([0.05, -0.03, 0.02])
theta_dot = np.array([0.1, 0.2, -0.1])
weights = ComputeConfig().flop_weights
unit = ComputeConfig().units[0]


def outputs(dtype) -> list[np.ndarray]:
    """tip, tip_dot, J, J_dot for a kernel to write into."""
    return [np.empty(n, dtype=dtype) for n in (3, 3, 9, 9)]


methods = {f"approx, {p} pass(es)": (micro_approx.approx_evaluate, (p,)) for p in (1, 2, 3, 4)}
methods["exact (trilateration)"] = (micro_exact.exact_evaluate, ())
rows = []
for name, (kernel, passes) in methods.items():
    ops, _ = flops.count(
        interpreted(kernel),
        geometry,
        flops.counted(theta),
        flops.counted(theta_dot),
        *passes,
        *outputs(object),
    )
    cost = ops.weighted(weights.divide, weights.sqrt, weights.trig, weights.compare)
    c31_us = cost / (unit.peak_mflops * 1e6 * unit.efficiency) * 1e6
    calls = 2000 if SHORT else 20000
    arguments = (geometry, theta, theta_dot, *passes, *outputs(float))
    wall_us = timeit.timeit(functools.partial(kernel, *arguments), number=calls) / calls * 1e6
    rows.append((name, cost, c31_us, wall_us))
    print(f"{name:>22}: {cost:6.0f} flop-eq, {c31_us:5.1f} us on a C31, {wall_us:5.2f} us here")
worst = {p: max(studies[p]["workspace_grid"]["max_magnitude_error_pct"], 1e-6) for p in studies}

fig, ax = plt.subplots(figsize=(7, 3.8))
for passes in (1, 2, 3, 4):
    ax.scatter(rows[passes - 1][1], worst[passes], label=f"approx, {passes} pass(es)")
ax.axvline(rows[-1][1], color="k", ls=":", label="exact: cost (error 0)")
ax.axhline(PAPER_MAGNITUDE_BOUND_PCT, color="k", ls="--", label="paper bound")
ax.set_yscale("log")
ax.set_xlabel("flop-equivalents per evaluation (tip, J, J')")
ax.set_ylabel("worst magnitude error over the workspace [%]")
ax.set_title("Accuracy against cost")
ax.legend(fontsize=8)
fig.tight_layout()
fig.savefig(OUT / "cost_vs_error.png", dpi=110)

# %% [markdown]
# A finding worth knowing: the paper's premise was that the exact solution is too costly, but
# solved by trilateration (a change of basis, one square root) it costs little: for the full
# evaluation about as much as one pass of the approximation, whose six square roots and six
# divides weigh more than the exact solution's extra multiplies. The single-pass recipe is
# what the paper's formula is; its error over our geometry's whole workspace reaches several
# percent. In the simulation the plant is always exact (the MultibodyPlant enforces
# |Tip - P_k| = L_k with distance constraints), so the controller's choice,
# `impedance.kinematics: approx | exact` in a scenario, shows up as a real modelling error, as
# on the robot.
