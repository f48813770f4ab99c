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

    timing_calls: int = param(
        2000,
        unit="-",
        source="assumption: calls per timing repeat of each kinematics kernel (best of 5 "
        "repeats), enough for a stable time per call of about a microsecond",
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
        return self.forces_at_joints(self._models[0].inverse_kinematics(tip), tip_velocity, passes)

    def forces_at_joints(
        self, theta: np.ndarray, tip_velocity: np.ndarray, passes: tuple[int, ...]
    ) -> tuple[np.ndarray, list[np.ndarray]]:
        """:meth:`forces_by_passes` at the joint angles ``theta`` of the tip (its IK), N."""
        workspace, dynamics = self._models
        geometry = workspace.geometry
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


COMPARED_PASSES = (1, 2, 3, 4)
"""Pass counts of the link-angle recipe compared with the exact kinematics: 1 is the paper's
formula with the link angles taken from the first-order tip, more passes refine them."""
COST_THETA = np.array([0.05, -0.03, 0.02])
COST_THETA_DOT = np.array([0.1, 0.2, -0.1])
"""The configuration at which the kernels' operations are counted and timed, rad and rad/s
(the counts do not depend on it: the kernels have no data-dependent loops)."""


def _method_kernels(geometry: np.ndarray, passes: int | None) -> dict:
    """name -> (kernel, arguments without the outputs, output sizes) for one method (passes
    None: the exact kinematics): ``tip_rates`` (the force group's kinematics, every force
    tick), ``jacobian`` (the position group's) and ``evaluate`` (tip, J theta_dot, J, J_dot:
    what Figure 10 evaluates)."""
    theta, rate = COST_THETA, COST_THETA_DOT
    if passes is None:
        return dict(
            tip_rates=(micro_exact.exact_tip_rates, (geometry, theta, rate), (3, 3, 3)),
            jacobian=(micro_exact.exact_jacobian, (geometry, theta), (3, 9)),
            evaluate=(micro_exact.exact_evaluate, (geometry, theta, rate), (3, 3, 9, 9)),
        )
    return dict(
        tip_rates=(micro_approx.approx_tip_rates, (geometry, theta, rate, passes), (3, 3, 3)),
        jacobian=(micro_approx.approx_jacobian, (geometry, theta, passes), (3, 9)),
        evaluate=(micro_approx.approx_evaluate, (geometry, theta, rate, passes), (3, 3, 9, 9)),
    )


def kinematics_costs(passes=COMPARED_PASSES, timing_calls: int = 2000) -> dict:
    """Per method ("approx_<n>_pass", "exact"): the operation counts of each kernel of
    :func:`_method_kernels` (the counter of ``mm_drake.compute.flops`` on the kernel's own
    code), their C31 flop-equivalents (``ComputeConfig().flop_weights``) and time on a C31
    unit (peak MFLOPS x efficiency), the controller's load (tip_rates at the force rate plus
    jacobian at the position rate, ``ImpedanceParams``), and the measured wall time per call
    of the compiled kernel here (best of 5 repeats of ``timing_calls`` calls; it varies with the
    machine's load). The geometry is a known constant (free multiplies by its zeros and
    ones, as in hand-written DSP code); theta and theta_dot are counted."""
    import timeit

    from mm_drake.compute import flops
    from mm_drake.jit import interpreted
    from mm_drake.kinematics.micro_geometry import MicroGeometry
    from mm_drake.params.compute import ComputeConfig

    compute = ComputeConfig()
    weights, unit = compute.flop_weights, compute.units[0]
    impedance = ImpedanceParams()
    geometry = MicroGeometry.from_params(RobotParams().micro).vector
    methods = {f"approx_{n}_pass": n for n in passes}
    methods["exact"] = None
    out = {}
    for name, n in methods.items():
        entry = dict(passes=n, flop_equivalents={}, c31_us={}, wall_us={}, counts={})
        for kind, (kernel, args, sizes) in _method_kernels(geometry, n).items():
            counted_args = [
                flops.counted(a) if a is COST_THETA or a is COST_THETA_DOT else a for a in args
            ]
            objects = [np.empty(k, dtype=object) for k in sizes]
            ops, ok = flops.count(interpreted(kernel), *counted_args, *objects)
            if not ok:
                raise RuntimeError(f"{kernel.__name__} failed at {COST_THETA.tolist()}")
            cost = ops.weighted(weights.divide, weights.sqrt, weights.trig, weights.compare)
            entry["counts"][kind] = ops.as_dict()
            entry["flop_equivalents"][kind] = float(cost)
            entry["c31_us"][kind] = float(cost / (unit.peak_mflops * unit.efficiency))
            outputs = [np.empty(k) for k in sizes]
            call = functools.partial(kernel, *args, *outputs)
            call()
            best = min(timeit.repeat(call, number=timing_calls, repeat=5))
            entry["wall_us"][kind] = best / timing_calls * 1e6
        entry["controller_kflop_eq_per_s"] = (
            entry["flop_equivalents"]["tip_rates"] * impedance.force_rate
            + entry["flop_equivalents"]["jacobian"] * impedance.position_rate
        ) / 1e3
        out[name] = entry
    return out


def _holds(magnitude: np.ndarray, direction: np.ndarray) -> np.ndarray:
    return (magnitude <= PAPER_MAGNITUDE_BOUND_PCT) & (direction <= PAPER_DIRECTION_BOUND_DEG)


def passes_comparison(params: Figure10Params, passes=COMPARED_PASSES) -> dict:
    """Where the paper's bound holds for each pass count: along x_M at rest (Figure 10a) and on
    the workspace grid at rest and at each Figure 10b speed (the worst of the speeds at each
    point; relative errors where |F_exact| >= RELATIVE_ERROR_FLOOR |F|, as the figure).

    Per pass count: the errors at the +x edge, the largest |x| along x_M within which the
    bound holds, the largest centred cube (half-width on the grid's axis values) within which
    it holds at every grid point, the fraction of grid points where it holds, and the grid's
    worst errors."""
    passes = tuple(passes)
    study = ForceErrorStudy.nominal(params.force_lbf, passes[0])
    half_width = study.robot.micro.workspace_half_width
    offsets = np.linspace(-half_width, half_width, int(params.offsets))
    workspace = MicroWorkspace.from_params(study.robot.micro)
    axis = np.linspace(-half_width, half_width, int(params.grid))
    grid = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), axis=-1).reshape(-1, 3)
    grid = grid[workspace.in_workspace(grid)]
    floor = RELATIVE_ERROR_FLOOR * np.linalg.norm(study.force)
    direction = np.ones(3) / np.sqrt(3.0)
    velocities = [np.zeros(3), *(speed * direction for speed in params.speeds)]
    joints: dict[int, list[np.ndarray]] = {}

    def errors_at(tips, velocity):
        """(magnitude %, direction deg) arrays (points, passes) and |F_exact| (points,)."""
        key = id(tips)
        if key not in joints:
            joints[key] = [workspace.inverse_kinematics(tip) for tip in tips]
        magnitude = np.zeros((len(tips), len(passes)))
        angle = np.zeros_like(magnitude)
        norms = np.zeros(len(tips))
        for i, theta in enumerate(joints[key]):
            f_exact, approximations = study.forces_at_joints(theta, velocity, passes)
            norms[i] = np.linalg.norm(f_exact)
            for j, f_approx in enumerate(approximations):
                magnitude[i, j], angle[i, j], _ = _errors(f_approx, f_exact)
        return magnitude, angle, norms

    line = errors_at(np.stack([offsets, 0 * offsets, 0 * offsets], axis=1), np.zeros(3))
    worst_magnitude = np.zeros((len(grid), len(passes)))
    worst_angle = np.zeros_like(worst_magnitude)
    for velocity in velocities:
        magnitude, angle, norms = errors_at(grid, velocity)
        relative = (norms >= floor)[:, None]
        worst_magnitude = np.maximum(worst_magnitude, np.where(relative, magnitude, 0.0))
        worst_angle = np.maximum(worst_angle, np.where(relative, angle, 0.0))
    reach = np.abs(grid).max(axis=1)
    out = {}
    for j, n in enumerate(passes):
        holds_line = _holds(line[0][:, j], line[1][:, j])
        inside_line = np.abs(offsets)
        bad_line = inside_line[~holds_line]
        holds_grid = _holds(worst_magnitude[:, j], worst_angle[:, j])
        bad_grid = reach[~holds_grid]
        cube = [r for r in np.abs(axis) if not np.any(bad_grid <= r + 1e-12)]
        edge = int(np.argmax(offsets))
        out[f"approx_{n}_pass"] = dict(
            passes=n,
            fig10a_magnitude_error_pct=line[0][:, j].tolist(),
            fig10a_direction_error_deg=line[1][:, j].tolist(),
            x_edge_m=float(offsets[edge]),
            x_edge_magnitude_error_pct=float(line[0][edge, j]),
            x_edge_direction_error_deg=float(line[1][edge, j]),
            bound_holds_along_x_within_m=float(
                bad_line.min() - (offsets[1] - offsets[0]) if bad_line.size else half_width
            ),
            bound_holds_in_cube_within_m=float(max(cube)) if cube else 0.0,
            grid_fraction_within_bound=float(holds_grid.mean()),
            grid_max_magnitude_error_pct=float(worst_magnitude[:, j].max()),
            grid_max_direction_error_deg=float(worst_angle[:, j].max()),
            met_paper_bounds_everywhere=bool(holds_grid.all() and holds_line.all()),
        )
    return dict(offsets_m=offsets.tolist(), grid_points=int(len(grid)), methods=out)


def choose_default(comparison: dict, costs: dict) -> dict:
    """The kinematics the study recommends: the cheapest method (controller load,
    ``controller_kflop_eq_per_s``) among those that meet the paper's bound everywhere (the
    exact kinematics always do: their error is zero), with the reason."""
    meeting = {
        name: costs[name]["controller_kflop_eq_per_s"]
        for name, entry in comparison["methods"].items()
        if entry["met_paper_bounds_everywhere"]
    }
    meeting["exact"] = costs["exact"]["controller_kflop_eq_per_s"]
    best = min(meeting, key=meeting.get)
    current = ImpedanceParams().kinematics
    current_name = (
        "exact" if current == "exact" else f"approx_{micro_approx.APPROXIMATION_PASSES}_pass"
    )
    reason = (
        f"{best} is the cheapest of the methods that meet the paper's 2 % / 1 deg bound over the "
        f"whole workspace: {meeting[best]:.0f} kflop-eq/s for the controller "
        f"(tip_rates at the force rate + jacobian at the position rate) against "
        + ", ".join(
            f"{k} {v:.0f}" for k, v in sorted(meeting.items(), key=lambda kv: kv[1]) if k != best
        )
    )
    if best == "exact":
        reason += "; the exact kinematics also have no kinematic error at all"
    return dict(
        current_default=current_name,
        recommended_default=best,
        change_recommended=best != current_name,
        reason=reason,
    )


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
    comparison = passes_comparison(params)
    costs = kinematics_costs(timing_calls=int(params.timing_calls))
    data["one_pass_and_refined"] = dict(
        description=(
            "The paper's one-pass formula (approx_1_pass) and the refined passes side by side "
            "with the exact kinematics: where the paper's 2 % / 1 deg bound holds (along x_M "
            "at rest, and on the workspace grid at rest and at the Figure 10b speeds) and what "
            "each costs (operation counts of the kernels, C31 flop-equivalents and time, "
            "wall time per call of the compiled kernel here)"
        ),
        **comparison,
        costs=costs,
        default=choose_default(comparison, costs),
    )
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
    _plot_passes(out_dir / "fig10_passes.png", data["one_pass_and_refined"])
    return data


def _plot_passes(path: Path, comparison: dict) -> None:
    """Figure 10a's errors for each pass count (left) and each method's worst grid error
    against its controller cost (right)."""
    figure, (left, right) = plt.subplots(1, 2, figsize=(12, 4.8))
    offsets = np.array(comparison["offsets_m"]) * 1e3
    for name, entry in comparison["methods"].items():
        left.semilogy(offsets, entry["fig10a_magnitude_error_pct"], label=f"{name}, magnitude %")
        left.semilogy(
            offsets, entry["fig10a_direction_error_deg"], "--", label=f"{name}, direction deg"
        )
    left.axhline(PAPER_MAGNITUDE_BOUND_PCT, color="k", label="paper bound 2 % (1 deg dotted)")
    left.axhline(PAPER_DIRECTION_BOUND_DEG, color="k", linestyle=":")
    left.set_ylim(PLOT_ERROR_FLOOR * 1e4, 20.0)
    left.set_xlabel("tip offset along x_M [mm] (v = 0)")
    left.set_ylabel("force error")
    left.legend(fontsize=6)
    left.grid(True, alpha=0.3)
    costs = comparison["costs"]
    for name, entry in comparison["methods"].items():
        x = costs[name]["controller_kflop_eq_per_s"]
        right.scatter(x, entry["grid_max_magnitude_error_pct"], label=name)
        right.annotate(
            f"{entry['grid_max_direction_error_deg']:.2f} deg",
            (x, entry["grid_max_magnitude_error_pct"]),
            fontsize=7,
        )
    right.axvline(
        costs["exact"]["controller_kflop_eq_per_s"],
        color="k",
        linestyle=":",
        label="exact (error 0)",
    )
    right.axhline(PAPER_MAGNITUDE_BOUND_PCT, color="k", linestyle="--", label="paper bound")
    right.set_yscale("log")
    right.set_xlabel("controller load, kflop-eq/s on a C31 (tip_rates at 2 kHz + J at 500 Hz)")
    right.set_ylabel("worst magnitude error on the workspace grid [%]")
    right.legend(fontsize=7)
    right.grid(True, alpha=0.3)
    figure.suptitle(f"Recommended default: {comparison['default']['recommended_default']}")
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)
