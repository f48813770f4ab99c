# %% [markdown]
# # 7. Replace a block with your own: hybrid position/force control
#
# Every block of Figure 9 is a Drake `LeafSystem` with named ports, so you can swap one for
# your own. Here we replace the impedance law with the method §3.0 contrasts it with,
# **hybrid position/force control** (Raibert and Craig): the force is specified along the
# surface normal and the position along the surface. "Hybrid position/force control ...
# requires a switch in control methods and control variables whenever the robot changes the
# configuration in which it interacts with its environment": our controller has to detect
# the contact and switch the normal axis from position to force control, which the impedance
# law never needs.
#
# `build_diagram(scenario, micro_controller=...)` takes any LeafSystem with output ports
# `tau` (3, micro joint torques) and `x_i` (3, its estimate of the micro tip in the micro
# frame M, read by the macro trajectory generator to keep the micro centred) and connects the
# impedance law's input ports by name: x_eq, xd_eq, xdd_eq, Ms, Cs, Ks, theta, theta_dot, f,
# f_valid, macro_state, o_d, f_desired (declare the ones you need).

# %%
import os
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from mm_drake.dynamics.micro_dynamics import MicroDynamics
from mm_drake.kinematics import micro_approx
from mm_drake.kinematics.micro_geometry import MicroGeometry
from mm_drake.layouts import MACRO_STATE
from mm_drake.plan import SLIDE, EquilibriumPlan
from mm_drake.run import simulate
from mm_drake.scenario import QUICK_TASK_OVERRIDES, load_scenario

OUT = Path(os.environ.get("MM_DRAKE_TUTORIAL_OUT", "out/tutorials/07_replace_a_block"))
SHORT = os.environ.get("MM_DRAKE_TUTORIAL_SHORT", "0") == "1"
OUT.mkdir(parents=True, exist_ok=True)

# %% [markdown]
# ## The controller
#
# Every force tick (2 kHz, like the impedance law's force group), with n = -o_d the surface
# normal, P = I - n n^T the tangent projector, X_R = x_a + R x_i and its rate from the
# approximate micro kinematics (§1.1) and the macro state:
#
# * along the surface, position PD: F_t = P [K_p (X_0 - X_R) - K_d (X_R' - X_0')];
# * along the normal, before contact the same PD; in contact (measured normal force above
#   `touch_N`, and kept while the planner asks for more than `release_N`) a force PI with
#   damping: F_n = -[F_ref + k_f e + k_i integral(e)] - C_n v_n, e = F_ref - f_n, where
#   F_ref = f_desired . n and f_n the strain-gauge force along n;
# * tau = J^T R^T (F_t + F_n n) + K_F theta + D_F theta' - J^T M_T R^T g (flex springs and
#   gravity compensated, as the impedance law's safe torque).


# %%
class HybridForcePosition(LeafSystem):
    """Hybrid position/force control of the micro (a user-written block for tutorial 7).

    Input ports: x_eq, xd_eq (3 each, W, m, m/s); theta, theta_dot (3, rad, rad/s); f (5, the
    strain-gauge readings, f[0:3] the force on the tip in M, N); macro_state (24,
    mm_drake.layouts.MACRO_STATE); o_d (3, desired tool axis); f_desired (3, W, N).
    Output ports: tau (3, N*m); x_i (3, m); mode (1: 1 = force control along the normal).
    Discrete state: tau (3), x_i (3), [mode, integral of the force error (N*s)] (2), updated
    every ``period`` s.
    """

    def __init__(self, scenario, period: float, gains: dict):
        super().__init__()
        self._geometry = MicroGeometry.from_params(scenario.robot.micro)
        self._dynamics = MicroDynamics.from_params(scenario.robot)
        self._gains = dict(gains)
        self._period = period
        self._x_eq = self.DeclareVectorInputPort("x_eq", 3)
        self._xd_eq = self.DeclareVectorInputPort("xd_eq", 3)
        self._theta = self.DeclareVectorInputPort("theta", 3)
        self._theta_dot = self.DeclareVectorInputPort("theta_dot", 3)
        self._f = self.DeclareVectorInputPort("f", 5)
        self._macro_state = self.DeclareVectorInputPort("macro_state", MACRO_STATE.size)
        self._o_d = self.DeclareVectorInputPort("o_d", 3)
        self._f_desired = self.DeclareVectorInputPort("f_desired", 3)
        self._tau = self.DeclareDiscreteState(3)
        self._x_i = self.DeclareDiscreteState(3)
        self._mode = self.DeclareDiscreteState(2)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareStateOutputPort("tau", self._tau)
        self.DeclareStateOutputPort("x_i", self._x_i)
        self.DeclareVectorOutputPort("mode", 1, self._calc_mode, {self.xd_ticket()})

    def _calc_mode(self, context, output: BasicVector) -> None:
        output.SetAtIndex(0, context.get_discrete_state(self._mode).GetAtIndex(0))

    def _update(self, context, discrete_state) -> None:
        g = self._gains
        theta = self._theta.Eval(context)
        theta_dot = self._theta_dot.Eval(context)
        macro = self._macro_state.Eval(context)
        R_WM = macro[MACRO_STATE.slice("R_WM")].reshape(3, 3)
        x_a = macro[MACRO_STATE.slice("x_a")]
        xd_a = macro[MACRO_STATE.slice("xd_a")]
        omega = macro[MACRO_STATE.slice("omega_WM")]
        kin = micro_approx.evaluate(self._geometry, theta, theta_dot)
        offset_W = R_WM @ kin.tip
        X_R = x_a + offset_W
        Xd_R = xd_a + np.cross(omega, offset_W) + R_WM @ kin.tip_dot
        n = -self._o_d.Eval(context)
        tangent = np.eye(3) - np.outer(n, n)
        error = self._x_eq.Eval(context) - X_R
        rate_error = Xd_R - self._xd_eq.Eval(context)
        pd = g["K_p"] * error - g["K_d"] * rate_error
        f_n = float(n @ (R_WM @ self._f.Eval(context)[:3]))
        f_ref = float(n @ self._f_desired.Eval(context))
        mode, integral = context.get_discrete_state(self._mode).get_value()
        in_contact = f_n > g["touch_N"] or (mode > 0.5 and f_ref > g["release_N"])
        if in_contact:
            force_error = f_ref - f_n
            integral += force_error * self._period
            push = f_ref + g["k_f"] * force_error + g["k_i"] * integral
            F_W = tangent @ pd - (push + g["C_n"] * float(n @ Xd_R)) * n
        else:
            integral = 0.0
            F_W = pd
        tau = (
            kin.J.T @ (R_WM.T @ F_W)
            + self._dynamics.static_torque(theta, kin.J, R_WM)
            + self._dynamics.damping * theta_dot
        )
        discrete_state.set_value(self._tau, tau)
        discrete_state.set_value(self._x_i, kin.tip)
        discrete_state.set_value(self._mode, [1.0 if in_contact else 0.0, integral])


# %% [markdown]
# ## The same task, both controllers
#
# The Figure 8 task of tutorial 3 (10 N on the flat plate, an 8 cm slide). The hybrid
# controller uses the planner's X_0 as its position target (tangentially) and the planner's
# nominal force as its force target; the gains are chosen to match the impedance law's
# stiffness (K_p = K_s = 1000 N/m) with a damping ratio near 0.7 on the 0.25 kg tip.

# %%
if SHORT:
    overrides = list(QUICK_TASK_OVERRIDES)
else:
    overrides = ["task.path_uv=[[-0.04, 0.0], [0.04, 0.0]]", "duration_s=4.2"]
scenario = load_scenario("approach_slide_leave", overrides)
gains = dict(K_p=1000.0, K_d=22.0, k_f=0.5, k_i=30.0, C_n=15.0, touch_N=1.0, release_N=0.5)


hybrid = HybridForcePosition(scenario, scenario.impedance.force_period, gains)
logs = {
    "impedance law (§3.0)": simulate(scenario, progress=False)[0],
    "hybrid position/force": simulate(scenario, progress=False, micro_controller=hybrid)[0],
}

# %%
plan = EquilibriumPlan(scenario)
slide0, slide1 = plan.phase_times(SLIDE)
fig, axes = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
for label, log in logs.items():
    normal = -log["o_d"]
    f_n = np.einsum("ij,ij->i", log["contact_force_W"], normal)
    axes[0].plot(log["t"], f_n, label=label)
    axes[1].plot(log["t"], (log["p_WTool"][:, 0] - log["X0_W"][:, 0]) * 1e3, label=label)
    window = (log["t"] >= slide0 + 0.2) & (log["t"] < slide1)
    if window.any():
        rms = np.sqrt(np.mean((f_n[window] - scenario.task.desired_force_N) ** 2))
        print(f"{label}: normal-force RMS error in the slide {rms:.3f} N, peak {f_n.max():.1f} N")
desired = np.einsum(
    "ij,ij->i",
    logs["hybrid position/force"]["desired_force_W"],
    -logs["hybrid position/force"]["o_d"],
)
axes[0].plot(logs["hybrid position/force"]["t"], desired, "k--", lw=0.8, label="F_ref")
axes[0].set_ylabel("normal force [N]")
axes[0].legend(fontsize=8)
axes[1].set_ylabel("tool x - X_0 x [mm]")
axes[1].set_xlabel("t [s]")
for ax in axes:
    ax.axvspan(slide0, min(slide1, scenario.duration_s), color="#e6f4ea", zorder=0)
fig.suptitle("Impedance law against hybrid position/force control (slide shaded)")
fig.tight_layout()
fig.savefig(OUT / "impedance_vs_hybrid.png", dpi=110)

# %% [markdown]
# Both reach the requested force, and both drag the same way along the slide: friction pulls
# the pad back until the tangential spring (K_s or K_p = 1000 N/m) carries it, about 3 mm
# behind X_0, i.e. about 3 N of drag. In the slide the hybrid law's integral action removes
# the small steady force offset the impedance law leaves (its force comes from where X_0 is
# placed, tutorial 3, so any error in the surface or contact-stiffness model shows up
# directly); the printed RMS errors compare the two. The price is the one §3.0 names: the
# hybrid law needs the contact switch, a release rule and an explicit force target, while
# the impedance law has one control variable, X_0, for free motion, the touch, the slide and
# the lift-off. Try other gains in `gains`, or drop the release rule, and watch the touch and
# the lift-off.
