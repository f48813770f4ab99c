"""The paper's Figure 10 (§3.0): impedance-law force error of the approximate kinematics.

At each configuration (tip X in M from the exact IK, tip velocity V, theta_dot = J_exact^-1 V)
the impedance control law ``mm_drake.dynamics.micro_dynamics.impedance_torque`` is evaluated
twice, with the exact kinematics and with the paper's approximate kinematics (§1.1), for the
nominal target impedance of ``ImpedanceParams`` (M_s, C_s, K_s), the workspace centre as the
equilibrium X_0 = 0 (at rest), the external force F = (4, 4, 4) lbf = 17.79 N per axis on the
tip, and a base at rest with the tool axis z_M pointing down (R_WM = diag(1, -1, -1)). Both
torques are mapped to a tip force with the exact Jacobian, F_* = (J_exact^T)^-1 tau_*, and

    magnitude error  = | |F_approx| - |F_exact| | / |F_exact|      [%]
    direction error  = angle(F_approx, F_exact)                     [deg]
    force error      = |F_approx - F_exact| / |F_exact|             [%]

Figure 10a: tip offset along x_M, velocity 0. Figure 10b: the same offsets with tip velocities
of several speeds along (1, 1, 1)/sqrt(3). A third set, a grid over the whole workspace
(``MicroWorkspace``: the cube and links within max_link_angle) at velocity 0 and at each
Figure 10b velocity, checks the paper's claim "never exceeds 2 percent in magnitude and 1 degree
in orientation" beyond the x axis. The commanded force vanishes at one configuration inside the
workspace (the static equilibrium under F, gravity and the law's inertia scaling, near
(-11.6, -13.6, -17.5) mm at rest), where any non-zero error is an unbounded relative error; so
the grid's relative maxima are taken where |F_exact| >= RELATIVE_ERROR_FLOOR |F|, and the
absolute error |F_a - F_e| [N] (also as a percentage of |F|) is reported at every point.
"""

from __future__ import annotations

import dataclasses
import functools
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from mm_drake.dynamics.micro_dynamics import (  # noqa: E402
    BaseMotion,
    MicroDynamics,
    impedance_torque,
)
from mm_drake.kinematics import micro_approx, micro_exact  # noqa: E402
from mm_drake.kinematics.micro_ik import MicroWorkspace  # noqa: E402
from mm_drake.params import RobotParams, validate  # noqa: E402
from mm_drake.params.base import param  # noqa: E402
from mm_drake.params.impedance import ImpedanceParams  # noqa: E402

NEWTONS_PER_LBF = 4.4482216152605
PAPER_MAGNITUDE_BOUND_PCT = 2.0
PAPER_DIRECTION_BOUND_DEG = 1.0
RELATIVE_ERROR_FLOOR = 0.1
"""Fraction of |F| below which |F_exact| is too small for a relative error (see the module
docstring); assumption: 10 %, i.e. 3.1 N of the 30.8 N external force."""
FIGURE10_R_WM = np.diag([1.0, -1.0, -1.0])
"""The base pose of the study: M at rest with the tool axis z_M pointing down (assumption: the
paper's Figure 10 gives no pose; this is the polishing posture)."""


@dataclasses.dataclass
class Figure10Params:
    """The sampling of Figure 10 (the impedance gains come from ImpedanceParams)."""

    force_lbf: float = param(
        4.0, unit="lbf", source="paper Figure 10a caption: 'Fx = Fy = Fz = 4 lbs'"
    )
    offsets: int = param(
        51, unit="-", source="assumption: samples along x_M across the workspace, 1 mm apart"
    )
    speeds: list[float] = param(
        [0.1, 0.25, 0.5],
        unit="m/s",
        size=3,
        source="assumption: tip speeds for Figure 10b (the paper gives none); 0.5 m/s is half "
        "the arms' 10 rad/s limit at A = 0.1 m, far above polishing feeds",
    )
    grid: int = param(13, unit="-", source="assumption: points per axis of the workspace-wide grid")
    approximation_passes: int = param(
        micro_approx.APPROXIMATION_PASSES,
        unit="-",
        source="micro_approx.APPROXIMATION_PASSES: passes of the link-angle recipe, the default "
        "the controller (ImpedanceForceGroup) runs",
    )

    def _validate_extra(self, prefix: str) -> None:
        micro_approx.check_passes(self.approximation_passes, f"{prefix}approximation_passes")


def _errors(f_approx: np.ndarray, f_exact: np.ndarray) -> tuple[float, float, float]:
    norm_e, norm_a = np.linalg.norm(f_exact), np.linalg.norm(f_approx)
    magnitude = abs(norm_a - norm_e) / norm_e * 100.0
    # atan2 of |a x b| and a . b resolves the tiny angles near the centre (arccos does not)
    direction = float(
        np.degrees(np.arctan2(np.linalg.norm(np.cross(f_approx, f_exact)), f_approx @ f_exact))
    )
    force = np.linalg.norm(f_approx - f_exact) / norm_e * 100.0
    return float(magnitude), direction, float(force)


@dataclasses.dataclass(frozen=True)
class ForceErrorStudy:
    """Evaluates the impedance law with both kinematics at given tip states."""

    robot: RobotParams
    impedance: ImpedanceParams
    force: np.ndarray
    base: BaseMotion
    passes: int = micro_approx.APPROXIMATION_PASSES

    @classmethod
    def nominal(
        cls, force_lbf: float = 4.0, passes: int = micro_approx.APPROXIMATION_PASSES
    ) -> ForceErrorStudy:
        return cls(
            robot=RobotParams(),
            impedance=ImpedanceParams(),
            force=np.full(3, force_lbf * NEWTONS_PER_LBF),
            base=BaseMotion(R_WM=FIGURE10_R_WM),
            passes=passes,
        )

    def __post_init__(self) -> None:
        validate(self.robot)
        validate(self.impedance)
        micro_approx.check_passes(self.passes)

    @functools.cached_property
    def _models(self) -> tuple[MicroWorkspace, MicroDynamics]:
        return MicroWorkspace.from_params(self.robot.micro), MicroDynamics.from_params(self.robot)

    def forces(self, tip: np.ndarray, tip_velocity: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(F_exact, F_approx), the two law torques mapped to the tip by J_exact^-T, N."""
        f_exact, (f_approx,) = self.forces_by_passes(tip, tip_velocity, (self.passes,))
        return f_exact, f_approx

    def forces_by_passes(
        self, tip: np.ndarray, tip_velocity: np.ndarray, passes: tuple[int, ...]
    ) -> tuple[np.ndarray, list[np.ndarray]]:
        """F_exact and F_approx for each number of passes in ``passes`` at one tip state (the
        IK and the exact law evaluated once), N."""
        workspace, dynamics = self._models
        geometry = workspace.geometry
        theta = workspace.inverse_kinematics(tip)
        theta_dot = np.linalg.solve(micro_exact.jacobian(geometry, theta), tip_velocity)
        exact = micro_exact.evaluate(geometry, theta, theta_dot)
        kinematics = [exact] + [
            micro_approx.evaluate(geometry, theta, theta_dot, p) for p in passes
        ]
        forces = []
        for state in kinematics:
            tau = impedance_torque(
                dynamics,
                theta,
                theta_dot,
                state,
                np.zeros(3),
                np.zeros(3),
                np.zeros(3),
                self.force,
                np.asarray(self.impedance.mass),
                np.asarray(self.impedance.damping),
                np.asarray(self.impedance.stiffness),
                self.base,
            )
            forces.append(np.linalg.solve(exact.J.T, tau))
        return forces[0], forces[1:]

    def errors(self, tip: np.ndarray, tip_velocity: np.ndarray) -> tuple[float, float, float]:
        """(magnitude error %, direction error deg, force error %) at one tip state."""
        f_exact, f_approx = self.forces(tip, tip_velocity)
        return _errors(f_approx, f_exact)


def _grid_set(study: ForceErrorStudy, grid: np.ndarray, velocity: np.ndarray, floor: float):
    rows = []
    for tip in grid:
        f_exact, f_approx = study.forces(tip, velocity)
        rows.append(
            (
                *_errors(f_approx, f_exact),
                np.linalg.norm(f_exact),
                np.linalg.norm(f_approx - f_exact),
            )
        )
    rows = np.array(rows)
    relative = rows[:, 3] >= floor
    worst_magnitude = np.flatnonzero(relative)[np.argmax(rows[relative, 0])]
    worst_direction = np.flatnonzero(relative)[np.argmax(rows[relative, 1])]
    return dict(
        velocity_m_s=velocity.tolist(),
        points_below_floor=int((~relative).sum()),
        max_magnitude_error_pct=float(rows[worst_magnitude, 0]),
        tip_at_max_magnitude_m=grid[worst_magnitude].tolist(),
        exact_force_at_max_magnitude_N=float(rows[worst_magnitude, 3]),
        max_direction_error_deg=float(rows[worst_direction, 1]),
        tip_at_max_direction_m=grid[worst_direction].tolist(),
        min_exact_force_N=float(rows[:, 3].min()),
        max_force_error_N=float(rows[:, 4].max()),
        max_force_error_pct_of_external=float(
            rows[:, 4].max() / np.linalg.norm(study.force) * 100.0
        ),
    )


def compute_fig10(params: Figure10Params | None = None) -> dict:
    """The data of Figure 10 as a JSON-ready dict (see the module docstring)."""
    params = Figure10Params() if params is None else params
    validate(params)
    study = ForceErrorStudy.nominal(params.force_lbf, int(params.approximation_passes))
    half_width = study.robot.micro.workspace_half_width
    offsets = np.linspace(-half_width, half_width, int(params.offsets))

    def sweep(velocity: np.ndarray) -> dict:
        rows = np.array([study.errors(np.array([x, 0.0, 0.0]), velocity) for x in offsets])
        return dict(
            velocity_m_s=velocity.tolist(),
            magnitude_error_pct=rows[:, 0].tolist(),
            direction_error_deg=rows[:, 1].tolist(),
            force_error_pct=rows[:, 2].tolist(),
        )

    fig10a = sweep(np.zeros(3))
    direction = np.ones(3) / np.sqrt(3.0)
    fig10b = [sweep(speed * direction) for speed in params.speeds]

    workspace = MicroWorkspace.from_params(study.robot.micro)
    axis = np.linspace(-half_width, half_width, int(params.grid))
    grid = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), axis=-1).reshape(-1, 3)
    grid = grid[workspace.in_workspace(grid)]
    floor = RELATIVE_ERROR_FLOOR * np.linalg.norm(study.force)
    grid_sets = [
        _grid_set(study, grid, velocity, floor)
        for velocity in [np.zeros(3), *(speed * direction for speed in params.speeds)]
    ]
    grid_magnitude = max(g["max_magnitude_error_pct"] for g in grid_sets)
    grid_direction = max(g["max_direction_error_deg"] for g in grid_sets)

    figure_sets = [fig10a, *fig10b]
    max_magnitude = max(max(s["magnitude_error_pct"]) for s in figure_sets)
    max_direction = max(max(s["direction_error_deg"]) for s in figure_sets)
    links = np.degrees(workspace.link_angles(np.array([half_width, 0.0, 0.0])))
    return dict(
        description=(
            "Impedance-law force error of the approximate kinematics (paper §3.0, Figure 10): "
            "both torques mapped to the tip by (J_exact^T)^-1; X_0 = workspace centre; "
            f"F = {params.force_lbf} lbf per axis; gains M_s, C_s, K_s = "
            f"{study.impedance.mass}, {study.impedance.damping}, {study.impedance.stiffness}"
        ),
        approximation_passes=study.passes,
        force_N=study.force.tolist(),
        offsets_m=offsets.tolist(),
        fig10a=fig10a,
        fig10b=fig10b,
        max_magnitude_error_pct=float(max_magnitude),
        max_direction_error_deg=float(max_direction),
        link_angles_at_x_edge_deg=links.tolist(),
        workspace_grid=dict(
            points=int(grid.shape[0]),
            spacing_m=float(axis[1] - axis[0]),
            max_link_angle_deg=float(np.degrees(workspace.link_angles(grid)).max()),
            relative_error_floor_N=float(floor),
            max_magnitude_error_pct=float(grid_magnitude),
            max_direction_error_deg=float(grid_direction),
            max_force_error_pct_of_external=float(
                max(g["max_force_error_pct_of_external"] for g in grid_sets)
            ),
            met_paper_bounds=bool(
                grid_magnitude <= PAPER_MAGNITUDE_BOUND_PCT
                and grid_direction <= PAPER_DIRECTION_BOUND_DEG
            ),
            sets=grid_sets,
        ),
        paper_bounds=dict(
            magnitude_pct=PAPER_MAGNITUDE_BOUND_PCT,
            direction_deg=PAPER_DIRECTION_BOUND_DEG,
            met_by_figure=bool(
                max_magnitude <= PAPER_MAGNITUDE_BOUND_PCT
                and max_direction <= PAPER_DIRECTION_BOUND_DEG
            ),
        ),
    )


PLOT_ERROR_FLOOR = 1e-8
"""Lower end of the log axes of Figure 10a/b [% and deg]; the centre, where both kinematics
agree to rounding (about 1e-14), falls below it."""


def _plot(path: Path, offsets: np.ndarray, sets: list[dict], labels: list[str], title: str):
    figure, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(6.4, 6.4))
    panels = (
        (top, "magnitude_error_pct", PAPER_MAGNITUDE_BOUND_PCT, "%", "magnitude error [%]"),
        (bottom, "direction_error_deg", PAPER_DIRECTION_BOUND_DEG, "deg", "direction error [deg]"),
    )
    for axes, key, bound, unit, ylabel in panels:
        for data, label in zip(sets, labels, strict=True):
            axes.plot(offsets * 1e3, data[key], label=label)
        axes.axhline(bound, color="k", linestyle="--", label=f"paper bound, {bound:g} {unit}")
        axes.set_yscale("log")
        axes.set_ylim(PLOT_ERROR_FLOOR, bound * 10.0)
        axes.set_ylabel(ylabel)
        axes.grid(True, which="major", alpha=0.3)
        axes.legend(fontsize="small", loc="lower right")
    bottom.set_xlabel("tip offset along x_M [mm]")
    top.set_title(title, fontsize="medium")
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)


def write_fig10(out_dir: Path, params: Figure10Params | None = None) -> dict:
    """Writes out_dir/fig10.json, fig10a.png, fig10b.png; returns the JSON dict."""
    params = Figure10Params() if params is None else params
    data = compute_fig10(params)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "fig10.json").write_text(json.dumps(data, indent=2))
    offsets = np.array(data["offsets_m"])
    _plot(
        out_dir / "fig10a.png",
        offsets,
        [data["fig10a"]],
        ["tip velocity 0"],
        f"Fig. 10a: force error vs tip offset along x (F = {params.force_lbf} lbf per axis)",
    )
    _plot(
        out_dir / "fig10b.png",
        offsets,
        data["fig10b"],
        [f"|V| = {s} m/s along (1,1,1)" for s in params.speeds],
        "Fig. 10b: force error with non-zero tip velocity",
    )
    return data
