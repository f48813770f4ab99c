"""Physical limits: the impedance gains the force group can run stably, the plausibility of
masses against sizes, and the limits a finished run is checked against (summary.json
``limits``). The derivations are in docs/limits.md.

Gain bound (discrete-time stability of the force group). Along one axis the law commands, at
every force tick of period T and held until the next (zero-order hold),

    u = (m / M_s) (F - C_s v - K_s e) - F                 (F = -k_e x, the measured contact force)

on the tip mass m, which the contact spring k_e pushes continuously: m x'' = -k_e x + u. The
sampled part is a spring K_d = (m / M_s) K_s + (m / M_s - 1) k_e and a damper C_d = (m / M_s) C_s.
The closed loop over one tick is s_{k+1} = (Phi - Gamma [K_d, C_d]) s_k for s = (x, v), with
Phi, Gamma the exact zero-order-hold discretisation of the spring-mass; the gains are stable
when its spectral radius is below 1 (:func:`force_group_spectral_radius`). Without contact
(k_e = 0) this is Jury's test of the sampled double integrator: C_s T / M_s < 2 and
K_s T / 2 < C_s.

Payload bound: the impedance spring must reach the task's force inside the micro's
workspace, K_s w >= F_d (w the workspace half-width); the desired force itself is bounded by
the micro's capacity (``task.desired_force_N``).
"""

from __future__ import annotations

import math

import numpy as np

DENSITY_BOUND = 9000.0
"""kg/m^3: no solid part of the robot is denser than copper (8960 kg/m^3, the motors'
windings); a mass above density x envelope volume is refused as implausible."""
DISTURBANCE_BOUND_FACTOR = 10.0
"""A scenario's push on the tool may be at most this many times the micro's force capacity
(an assumption: beyond ten payloads the flex pivots and links would break, outside the model)."""


def check_density(path: str, mass: float, volume: float, what: str) -> None:
    """Refuses a ``mass`` (kg) above DENSITY_BOUND times the ``volume`` (m^3) it fills.

    Raises:
      ValueError: naming ``path``, the mass and the bound.
    """
    bound = DENSITY_BOUND * volume
    if mass > bound:
        raise ValueError(
            f"{path} = {mass:g} kg: implausible for {what} ({volume:.3g} m^3); must be <= "
            f"{bound:.4g} kg ({DENSITY_BOUND:g} kg/m^3: no part of the robot is denser)"
        )


def check_gyration(path: str, inertia: float, mass: float, radius: float, what: str) -> None:
    """Refuses an ``inertia`` (kg*m^2) whose radius of gyration sqrt(I / m) about its axis
    exceeds the ``radius`` (m) of the body that carries it.

    Raises:
      ValueError: naming ``path``, the radius it implies and the bound.
    """
    implied = math.sqrt(inertia / mass)
    if implied > radius:
        raise ValueError(
            f"{path} = {inertia:g} kg*m^2: implies a radius of gyration sqrt(I/m) = "
            f"{implied:.3g} m for {what}; must be <= {radius:g} m, so I <= "
            f"{mass * radius**2:.3g} kg*m^2"
        )


def force_group_spectral_radius(
    mass: float,
    damping: float,
    stiffness: float,
    *,
    tip_mass: float,
    contact_stiffness: float,
    period: float,
) -> float:
    """Spectral radius of the force group's closed loop along one axis over one tick (see the
    module docstring): below 1 the gains (M_s, C_s, K_s) are stable at ``period`` on a tip of
    ``tip_mass`` pressed on a contact of ``contact_stiffness``."""
    m, k_e, T = tip_mass, contact_stiffness, period
    ratio = m / mass
    k_d = ratio * stiffness + (ratio - 1.0) * k_e
    c_d = ratio * damping
    if k_e > 0.0:
        w = math.sqrt(k_e / m)
        c, s = math.cos(w * T), math.sin(w * T)
        phi = np.array([[c, s / w], [-w * s, c]])
        gamma = np.array([(1.0 - c) / (m * w * w), s / (m * w)])
    else:
        phi = np.array([[1.0, T], [0.0, 1.0]])
        gamma = np.array([T * T / (2.0 * m), T / m])
    closed = phi - np.outer(gamma, [k_d, c_d])
    return float(np.abs(np.linalg.eigvals(closed)).max())


def tip_masses(robot) -> list[float]:
    """The micro's task-space tip mass along x_M, y_M, z_M at the workspace centre, kg: the
    stacked stages and the spindle plus each arm's inertia reflected through its arm length
    (I / A^2), as the law's model M(theta) = J^T M_T J + I has it."""
    micro = robot.micro
    carried = micro.tip_mass_per_axis(robot.tool.spindle_mass)
    return [
        m + inertia / arm**2
        for m, inertia, arm in zip(carried, micro.arm_inertia, micro.arm_length, strict=True)
    ]


def check_impedance_gains(
    prefix: str,
    mass: list[float],
    damping: list[float],
    stiffness: list[float],
    *,
    robot,
    period: float,
    desired_force: float,
    stability: bool = True,
) -> None:
    """Refuses impedance gains (per world axis) that the force group cannot run stably at
    ``period`` on any of the micro's tip masses pressed on the work piece (unless
    ``stability`` is false), or whose stiffness cannot reach ``desired_force`` inside the
    workspace.

    Raises:
      ValueError: starting with ``prefix`` (e.g. "impedance") and the offending fields and
        axis, e.g. "impedance.mass/damping/stiffness[2]: ... unstable ...".
    """
    from mm_drake.surfaces import contact_stiffness

    k_e = contact_stiffness(robot)
    reach = robot.micro.workspace_half_width
    for axis, (m_s, c_s, k_s) in enumerate(zip(mass, damping, stiffness, strict=True)):
        for m in tip_masses(robot) if stability else []:
            radius = force_group_spectral_radius(
                m_s, c_s, k_s, tip_mass=m, contact_stiffness=k_e, period=period
            )
            if not radius < 1.0:
                raise ValueError(
                    f"{prefix}.mass/damping/stiffness[{axis}]: M_s = {m_s} kg, C_s = {c_s} N*s/m, "
                    f"K_s = {k_s} N/m "
                    f"are unstable at the force group's {period * 1e3:g} ms period on a "
                    f"{m:.3f} kg tip in contact ({k_e:.0f} N/m): spectral radius {radius:.3f} "
                    f">= 1; need about C_s T / M_s < 2 and C_s > (K_s + k_e) T / 2 "
                    "(docs/limits.md)"
                )
        if k_s * reach < desired_force:
            raise ValueError(
                f"{prefix}.stiffness[{axis}]: K_s = {k_s} N/m cannot reach task.desired_force_N = "
                f"{desired_force} N inside the micro's {reach} m half-workspace: must be >= "
                f"{desired_force / reach:g} N/m"
            )


def run_limits(scenario, log: dict[str, np.ndarray]) -> dict[str, dict]:
    """The limits a run is checked against, each {"ok", "value", "limit", "unit", "what"}:
    the contact force against the micro's capacity, the micro tip inside its workspace, and
    every logged number finite (summary.json ``limits``)."""
    micro = scenario.robot.micro
    finite = all(np.all(np.isfinite(value)) for value in log.values() if value.dtype.kind == "f")
    force = log["contact_force_W"]
    offset = log["x_i"]
    # A NaN propagates through max and fails the comparison (as in task_figures); the value
    # is then written as null (JSON has no NaN).
    max_force = float(np.linalg.norm(force, axis=1).max()) if len(force) else 0.0
    max_offset = float(np.abs(offset).max()) if len(offset) else 0.0
    return dict(
        force_within_capacity=dict(
            ok=bool(max_force <= micro.force_capacity),
            value=max_force if np.isfinite(max_force) else None,
            limit=micro.force_capacity,
            unit="N",
            what="largest contact force on the tool against the micro's 3 kg payload (§1)",
        ),
        micro_within_workspace=dict(
            ok=bool(max_offset <= micro.workspace_half_width),
            value=max_offset if np.isfinite(max_offset) else None,
            limit=micro.workspace_half_width,
            unit="m",
            what="largest micro tip offset from its workspace centre along a micro axis "
            "against the workspace half-width",
        ),
        finite=dict(
            ok=bool(finite),
            value=None,
            limit=None,
            unit="-",
            what="every logged number is finite (no NaN or infinity)",
        ),
    )


def broken_limits(limits: dict[str, dict]) -> list[str]:
    """The names of the limits of a summary's ``limits`` block that broke."""
    return [name for name, entry in limits.items() if not entry["ok"]]


def describe_limit(name: str, entry: dict) -> str:
    """One line naming a broken limit, its value and its bound."""
    if entry.get("value") is None:
        return f"limit {name} broke: {entry['what']}"
    return (
        f"limit {name} broke: {entry['value']:.6g} {entry['unit']} > {entry['limit']:.6g} "
        f"{entry['unit']} ({entry['what']})"
    )
