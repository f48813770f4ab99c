"""The equilibrium-point plan of a task (paper §3.0, Figure 8), as a pure function of time.

The tool tip X_R (the micro tip, paper §3.0) is commanded only through the equilibrium point
X_0 of the target impedance. For a desired contact force F_des (the force the surface applies to
the tool, W frame) at a surface point c with outward normal n, the tip rests where

    X_R = c + l n - F_des / k_e        (the pad, l = tool_length + pad_radius beyond the tip,
                                        pressed into a surface of contact stiffness k_e)
    X_0 = X_R - K_s^-1 F_des           (the target spring K_s carries F_des at rest),

with K_s the target stiffness in force at that instant (``scenario.impedance``, then each
``scenario.impedance_schedule`` entry from its start: :meth:`EquilibriumPlan.impedance`, the one
schedule the planner also sends to the impedance law), so the nominal force is the one asked
for (§3.0: "by using the spring constant and surface location information, it is simple to
calculate the equilibrium point's trajectory"); where K_s steps, X_0 steps with it. The
contact stiffness k_e (the pad and the work piece in series, ``surfaces.contact_stiffness``) is
known to the planner as a calibrated tool property (assumption: without it, the force would be
short by the factor k_e / (k_e + K_s)).

Phases (the ``phase`` index logged with every sample):
  0 hold at the start point, 1 approach, 2 press (dwell in contact), 3 slide, 4 leave, 5 done,
  6 transfer (a "transfer" task: X_0 moves along the path in free space, start_height_m above
  the touch points, then stops).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from mm_drake.scenario import Scenario
from mm_drake.surfaces import Surface, contact_stiffness

PHASE_NAMES = ("hold", "approach", "press", "slide", "leave", "done", "transfer")
HOLD, APPROACH, PRESS, SLIDE, LEAVE, DONE, TRANSFER = range(7)


@dataclasses.dataclass(frozen=True, slots=True)
class PlanSample:
    """The plan at one instant, W frame, SI units (immutable; built at every planner tick)."""

    x: np.ndarray  # X_0, m
    xd: np.ndarray  # X_0', m/s
    xdd: np.ndarray  # X_0'', m/s^2
    o_d: np.ndarray  # desired tool axis (unit), -
    f_desired: np.ndarray  # nominal force of the surface on the tool, N
    phase: int


def min_jerk(tau: float) -> tuple[float, float, float]:
    """s, ds/dtau, d2s/dtau2 of the minimum-jerk blend 10 tau^3 - 15 tau^4 + 6 tau^5."""
    tau = min(max(tau, 0.0), 1.0)
    s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
    ds = 30.0 * tau**2 * (1.0 - tau) ** 2
    dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau)
    return s, ds, dds


def cruise(t: float, length: float, speed: float, ramp: float) -> tuple[float, float, float]:
    """Distance, speed and acceleration along a leg of ``length`` travelled at ``speed`` with
    smooth-step speed ramps of duration ``ramp`` at both ends (continuous acceleration).

    A leg too short to reach ``speed`` (length < speed * ramp) is travelled at length / ramp.
    The leg lasts ``leg_duration(length, speed, ramp)`` seconds.
    """
    speed = min(speed, length / ramp)
    total = length / speed + ramp
    t = min(max(t, 0.0), total)
    if t < ramp:
        return _ramp_up(t, speed, ramp)
    if t > total - ramp:
        s, v, a = _ramp_up(total - t, speed, ramp)
        return length - s, v, -a
    return speed * ramp / 2.0 + speed * (t - ramp), speed, 0.0


def _ramp_up(time: float, speed: float, ramp: float) -> tuple[float, float, float]:
    """Distance, speed and acceleration ``time`` into a :func:`cruise` ramp up to ``speed``."""
    tau = time / ramp
    s = speed * ramp * (tau**3 - 0.5 * tau**4)
    v = speed * (3.0 * tau**2 - 2.0 * tau**3)
    a = speed / ramp * (6.0 * tau - 6.0 * tau**2)
    return s, v, a


def leg_duration(length: float, speed: float, ramp: float) -> float:
    """Duration of a :func:`cruise` leg, s."""
    return length / min(speed, length / ramp) + ramp


def _constant(array: np.ndarray) -> np.ndarray:
    """A read-only float copy of ``array``: a plan constant that
    :meth:`EquilibriumPlan.evaluate` returns itself at every sample instead of a fresh copy."""
    array = np.array(array, dtype=float)
    array.flags.writeable = False
    return array


_ZERO = _constant(np.zeros(3))


@dataclasses.dataclass(frozen=True)
class _Segment:
    t0: float
    t1: float
    phase: int
    kind: str  # "hold", "blend", "leg"
    data: dict


class EquilibriumPlan:
    """X_0(t), its derivatives, the tool axis and the nominal force for a scenario's task."""

    def __init__(self, scenario: Scenario):
        self._build(scenario)
        self._constants = [
            [self._segment_constants(segment, entry[3]) for entry in self._schedule]
            for segment in self._segments
        ]

    def _build(self, scenario: Scenario) -> None:
        robot, task = scenario.robot, scenario.task
        self._surface = Surface(robot.workpiece)
        self._reach = robot.tool.tool_length + robot.tool.pad_radius
        self._k_contact = contact_stiffness(robot)
        base = scenario.impedance
        entries = [(0.0, base.mass, base.damping, base.stiffness)] + [
            (p.start_s, p.mass, p.damping, p.stiffness)
            for p in sorted(scenario.impedance_schedule, key=lambda p: p.start_s)
        ]
        self._schedule = [
            (start, *(np.asarray(value, dtype=float) for value in values))
            for start, *values in entries
        ]
        self._task = task
        self.duration = scenario.duration_s
        path = [np.asarray(p, dtype=float) for p in task.path_uv]
        c0, n0 = self._surface.point_and_normal(path[0])
        self._segments: list[_Segment] = []
        t = 0.0
        start = c0 + (self._reach + task.start_height_m) * n0
        self.start = start
        self.start_axis = -n0
        if task.kind == "hold":
            self._segments.append(_Segment(0.0, np.inf, HOLD, "hold", dict(at=dict(x=start), n=n0)))
            return
        self._add_hold(t, task.start_hold_s, HOLD, dict(x=start), n0)
        t += task.start_hold_s
        if task.kind == "transfer":
            t = self._add_legs(t, path, TRANSFER)
            c1, n1 = self._surface.point_and_normal(path[-1])
            end = c1 + (self._reach + task.start_height_m) * n1
            self._segments.append(_Segment(t, np.inf, DONE, "hold", dict(at=dict(x=end), n=n1)))
            self.task_end = t
            return
        press0 = dict(c=c0, n=n0, edge=True)
        touch0 = dict(c=c0, n=n0, edge=False)
        approach = dict(a=dict(x=start), b=touch0, n=n0, c=c0)
        self._segments.append(_Segment(t, t + task.approach_s, APPROACH, "blend", approach))
        t += task.approach_s
        if task.kind == "deburr" and task.press_s > 0.0:
            press = dict(a=touch0, b=press0, n=n0, c=c0)
            self._segments.append(_Segment(t, t + task.press_s, PRESS, "blend", press))
        else:
            self._add_hold(t, task.press_s, PRESS, press0, n0)
        t += task.press_s
        t = self._add_legs(t, path, SLIDE)
        c1, n1 = self._surface.point_and_normal(path[-1])
        end = c1 + (self._reach + task.start_height_m) * n1
        self._segments.append(
            _Segment(
                t,
                t + task.leave_s,
                LEAVE,
                "blend",
                dict(a=dict(c=c1, n=n1, edge=True), b=dict(x=end), n=n1, c=c1),
            )
        )
        t += task.leave_s
        self._segments.append(_Segment(t, np.inf, DONE, "hold", dict(at=dict(x=end), n=n1)))
        self.task_end = t

    def _add_legs(self, t: float, path: list[np.ndarray], phase: int) -> float:
        """Appends the straight legs through ``path`` from time t; returns the end time."""
        task = self._task
        for a, b in zip(path[:-1], path[1:], strict=True):
            length = float(np.linalg.norm(b - a))
            if length == 0.0:
                continue
            duration = leg_duration(length, task.speed_m_s, task.ramp_s)
            leg = dict(uv0=a, direction=(b - a) / length, length=length)
            self._segments.append(_Segment(t, t + duration, phase, "leg", leg))
            t += duration
        return t

    def _add_hold(self, t: float, duration: float, phase: int, at: dict, n: np.ndarray):
        if duration > 0.0:
            self._segments.append(_Segment(t, t + duration, phase, "hold", dict(at=at, n=n)))

    def _entry(self, t: float) -> int:
        """Index of the impedance schedule entry in force at time t."""
        index = len(self._schedule) - 1
        while index > 0 and self._schedule[index][0] > t:
            index -= 1
        return index

    def impedance(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The target impedance (M_s [kg], C_s [N*s/m], K_s [N/m], per world axis) in force at
        time t: ``scenario.impedance``, then each ``impedance_schedule`` entry from its
        ``start_s`` on (piecewise constant)."""
        _, mass, damping, stiffness = self._schedule[self._entry(t)]
        return mass, damping, stiffness

    def _force(self, n: np.ndarray, edge: bool = True) -> np.ndarray:
        """F_des: the surface's push F_d n plus, for deburring (and ``edge``), the raised
        edge's push along -x_W. The approach ends on the plate beside the edge; the press
        phase then blends the push into the edge in."""
        force = self._task.desired_force_N * n
        if edge and self._task.kind == "deburr":
            force = force - self._task.edge_force_N * np.array([1.0, 0.0, 0.0])
        return force

    def _offset(self, n: np.ndarray, stiffness: np.ndarray, edge: bool = True) -> np.ndarray:
        """X_0 - c at rest in contact: l n - F_des / k_e - K_s^-1 F_des (K_s = ``stiffness``)."""
        force = self._force(n, edge)
        return self._reach * n - force / self._k_contact - force / stiffness

    def _point(self, at: dict, stiffness: np.ndarray) -> np.ndarray:
        """A fixed point (``x``) or the rest point in contact at surface point ``c``."""
        if "x" in at:
            return at["x"]
        return at["c"] + self._offset(at["n"], stiffness, at["edge"])

    def phase_times(self, phase: int) -> tuple[float, float]:
        """First start and last end time of a phase (nan, nan if it does not occur)."""
        times = [(s.t0, s.t1) for s in self._segments if s.phase == phase]
        if not times:
            return float("nan"), float("nan")
        return times[0][0], times[-1][1]

    def _segment_constants(self, segment: _Segment, stiffness: np.ndarray) -> dict:
        """What :meth:`evaluate` needs of ``segment`` that does not change with time, for the
        target stiffness ``stiffness`` (computed once per segment and schedule entry)."""
        d = segment.data
        if segment.kind == "hold":
            n = d["n"]
            force = self._force(n) if segment.phase == PRESS else np.zeros(3)
            return dict(
                x=_constant(self._point(d["at"], stiffness)),
                force=_constant(force),
                axis=_constant(-n),
            )
        if segment.kind == "blend":
            n, c = d["n"], d["c"]
            start = self._point(d["a"], stiffness)
            touch = c + self._reach * n
            return dict(
                start=start,
                delta=self._point(d["b"], stiffness) - start,
                touch=touch,
                full=float(n @ (touch - (c + self._offset(n, stiffness, edge=False)))),
                press=_constant(self._force(n)),
                nominal=self._force(n, edge=False),
                axis=_constant(-n),
            )
        compliance = 1.0 / self._k_contact + 1.0 / stiffness
        lever = self._reach - self._task.desired_force_N * compliance
        if segment.phase == TRANSFER or not self._surface.flat:
            return dict(lever=lever)
        # On a plate the normal and the derivatives along the leg do not change with s.
        sample = self._surface.sample(d["uv0"], d["direction"], 0.0)
        return dict(
            lever=lever,
            axis=_constant(-sample.n),
            offset=self._offset(sample.n, stiffness),
            force=_constant(self._force(sample.n)),
            dx_ds=sample.dc + lever * sample.dn,
            ddx_ds=sample.ddc + lever * sample.ddn,
        )

    def evaluate(self, t: float) -> PlanSample:
        """The plan at time t (s)."""
        index = len(self._segments) - 1
        for candidate, segment in enumerate(self._segments):
            if t < segment.t1:
                index = candidate
                break
        segment = self._segments[index]
        entry = self._entry(t)
        known = self._constants[index][entry]
        d = segment.data
        # The constants (read-only) are returned as they are, not copied.
        if segment.kind == "hold":
            return PlanSample(
                known["x"], _ZERO, _ZERO, known["axis"], known["force"], segment.phase
            )
        if segment.kind == "blend":
            duration = segment.t1 - segment.t0
            s, ds, dds = min_jerk((t - segment.t0) / duration)
            delta = known["delta"]
            x = known["start"] + s * delta
            if segment.phase == PRESS:
                force = known["press"]
            else:
                # The force implied by X_0's depth below the touch point, F_des at full depth.
                full = known["full"]
                depth = float(d["n"].dot(known["touch"] - x))  # (.dot: the product of @)
                fraction = min(max(depth / full, 0.0), 1.0) if full > 0.0 else 0.0
                force = fraction * known["nominal"]
            xd, xdd = ds / duration * delta, dds / duration**2 * delta
            return PlanSample(x, xd, xdd, known["axis"], force, segment.phase)
        s, v, a = cruise(t - segment.t0, d["length"], self._task.speed_m_s, self._task.ramp_s)
        if "offset" in known:
            x = self._surface.plate_point(d["uv0"], d["direction"], s) + known["offset"]
            dx_ds, ddx_ds = known["dx_ds"], known["ddx_ds"]
            xd, xdd = dx_ds * v, ddx_ds * v**2 + dx_ds * a
            return PlanSample(x, xd, xdd, known["axis"], known["force"], segment.phase)
        sample = self._surface.sample(d["uv0"], d["direction"], s)
        if segment.phase == TRANSFER:
            lever = self._reach + self._task.start_height_m
            x, force = sample.c + lever * sample.n, np.zeros(3)
        else:
            stiffness = self._schedule[entry][3]
            x, force = sample.c + self._offset(sample.n, stiffness), self._force(sample.n)
            lever = known["lever"]
        dx_ds = sample.dc + lever * sample.dn
        ddx_ds = sample.ddc + lever * sample.ddn
        xd, xdd = dx_ds * v, ddx_ds * v**2 + dx_ds * a
        return PlanSample(x, xd, xdd, -sample.n, force, segment.phase)
