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
(``MicroWorkspace``: the cube and links within max_link_angle) at velocity 0, checks the paper's
claim "never exceeds 2 percent in magnitude and 1 degree in orientation" beyond the x axis.
Near X = -K_s^-1 F (the static equilibrium under F) the commanded force nearly vanishes and the
relative errors grow without bound, so the grid also reports the absolute error |F_a - F_e| [N]
and that error as a percentage of |F|.
"""

from __future__ import annotations

import dataclasses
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


def _errors(f_approx: np.ndarray, f_exact: np.ndarray) -> tuple[float, float, float]:
    norm_e, norm_a = np.linalg.norm(f_exact), np.linalg.norm(f_approx)
    magnitude = abs(norm_a - norm_e) / norm_e * 100.0
    cosine = np.clip(f_approx @ f_exact / (norm_a * norm_e), -1.0, 1.0)
    direction = float(np.degrees(np.arccos(cosine)))
    force = np.linalg.norm(f_approx - f_exact) / norm_e * 100.0
    return float(magnitude), direction, float(force)


@dataclasses.dataclass(frozen=True)
class ForceErrorStudy:
    """Evaluates the impedance law with both kinematics at given tip states."""

    robot: RobotParams
    impedance: ImpedanceParams
    force: np.ndarray
    base: BaseMotion

    @classmethod
    def nominal(cls, force_lbf: float = 4.0) -> ForceErrorStudy:
        return cls(
            robot=RobotParams(),
            impedance=ImpedanceParams(),
            force=np.full(3, force_lbf * NEWTONS_PER_LBF),
            base=BaseMotion(R_WM=np.diag([1.0, -1.0, -1.0])),
        )

    def __post_init__(self) -> None:
        validate(self.robot)
        validate(self.impedance)

    def forces(self, tip: np.ndarray, tip_velocity: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(F_exact, F_approx), the two law torques mapped to the tip by J_exact^-T, N."""
        workspace = MicroWorkspace.from_params(self.robot.micro)
        geometry = workspace.geometry
        dynamics = MicroDynamics.from_params(self.robot)
        theta = workspace.inverse_kinematics(tip)
        theta_dot = np.linalg.solve(micro_exact.jacobian(geometry, theta), tip_velocity)
        exact = micro_exact.evaluate(geometry, theta, theta_dot)
        approx = micro_approx.evaluate(geometry, theta, theta_dot)
        forces = []
        for kinematics in (exact, approx):
            tau = impedance_torque(
                dynamics,
                theta,
                theta_dot,
                kinematics,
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
        return forces[0], forces[1]

    def errors(self, tip: np.ndarray, tip_velocity: np.ndarray) -> tuple[float, float, float]:
        """(magnitude error %, direction error deg, force error %) at one tip state."""
        f_exact, f_approx = self.forces(tip, tip_velocity)
        return _errors(f_approx, f_exact)


def compute_fig10(params: Figure10Params | None = None) -> dict:
    """The data of Figure 10 as a JSON-ready dict (see the module docstring)."""
    params = Figure10Params() if params is None else params
    validate(params)
    study = ForceErrorStudy.nominal(params.force_lbf)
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
    grid_rows = []
    for tip in grid:
        f_exact, f_approx = study.forces(tip, np.zeros(3))
        grid_rows.append(
            (
                *_errors(f_approx, f_exact),
                np.linalg.norm(f_exact),
                np.linalg.norm(f_approx - f_exact),
            )
        )
    grid_rows = np.array(grid_rows)
    worst_magnitude, worst_direction = np.argmax(grid_rows[:, 0]), np.argmax(grid_rows[:, 1])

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
            max_magnitude_error_pct=float(grid_rows[worst_magnitude, 0]),
            tip_at_max_magnitude_m=grid[worst_magnitude].tolist(),
            exact_force_at_max_magnitude_N=float(grid_rows[worst_magnitude, 3]),
            max_direction_error_deg=float(grid_rows[worst_direction, 1]),
            tip_at_max_direction_m=grid[worst_direction].tolist(),
            max_force_error_pct=float(grid_rows[:, 2].max()),
            min_exact_force_N=float(grid_rows[:, 3].min()),
            max_force_error_N=float(grid_rows[:, 4].max()),
            max_force_error_pct_of_external=float(
                grid_rows[:, 4].max() / np.linalg.norm(study.force) * 100.0
            ),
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


def _plot(path: Path, offsets: np.ndarray, sets: list[dict], labels: list[str], title: str):
    figure, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(6.4, 6.0))
    for data, label in zip(sets, labels, strict=True):
        top.plot(offsets * 1e3, data["magnitude_error_pct"], label=label)
        bottom.plot(offsets * 1e3, data["direction_error_deg"], label=label)
    top.axhline(PAPER_MAGNITUDE_BOUND_PCT, color="k", linestyle="--", label="paper bound")
    bottom.axhline(PAPER_DIRECTION_BOUND_DEG, color="k", linestyle="--", label="paper bound")
    top.set_ylabel("magnitude error [%]")
    bottom.set_ylabel("direction error [deg]")
    bottom.set_xlabel("tip offset along x_M [mm]")
    top.set_title(title)
    top.legend(fontsize="small")
    for axes in (top, bottom):
        axes.grid(True, alpha=0.3)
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
        ["velocity 0"],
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
