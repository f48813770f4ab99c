"""The macro trajectory generator of Figure 9: uses the redundancy to keep the micro centred."""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import osqp
import scipy.linalg
import scipy.sparse as sparse
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from mm_drake.dynamics.rotation import ROTATION_TOLERANCE, rotation_check
from mm_drake.jit import bind, kernel
from mm_drake.layouts import (
    MACRO_STATE_R_WM,
    MACRO_STATE_SIZE,
    MACRO_STATE_X_A,
    MACRO_TARGET,
    MACRO_TARGET_X_AD,
    MACRO_TARGET_XD_AD,
    PLANNER_TARGETS_SIZE,
    PLANNER_TARGETS_XD_EQ,
    PLANNER_TARGETS_XDD_EQ,
)
from mm_drake.params.base import validate
from mm_drake.params.macro_control import MacroTrajectoryParams

ACTIVE_FRACTION = 1.0 - 1e-6  # a move within this fraction of a limit is put on the limit
CHECK_TERMINATION = 25  # OSQP checks its residuals every 25 iterations (its default)


@dataclasses.dataclass(frozen=True)
class QpResult:
    """OSQP's answer: x (3N, axis-major) m/s^2 and the iterations it used."""

    x: np.ndarray
    iterations: int


_ACCEPTED = frozenset(
    int(status)
    for status in (
        osqp.SolverStatus.OSQP_SOLVED,
        osqp.SolverStatus.OSQP_SOLVED_INACCURATE,
        osqp.SolverStatus.OSQP_MAX_ITER_REACHED,
    )
)
"""The workspace's ``info.status_val`` (an int) of an answer that is used."""


def double_integrator(step: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact discretisation of p'' = a with a held over ``step``: s+ = A s + B a, s = (p, v)."""
    a = np.array([[1.0, step], [0.0, 1.0]])
    b = np.array([[0.5 * step**2], [step]])
    return a, b


def lq_terminal_cost(params: MacroTrajectoryParams) -> np.ndarray:
    """Infinite-horizon cost-to-go S of the per-axis tracking error (discrete Riccati equation).

    Used as the horizon's terminal weight, so that with no limit active the QP's first move is
    exactly the infinite-horizon LQ feedback -K e (see :func:`lq_gain`).
    """
    a, b = double_integrator(params.period)
    q = np.diag([params.weight_offset, params.weight_velocity])
    r = np.array([[params.weight_effort]])
    return scipy.linalg.solve_discrete_are(a, b, q, r)


def lq_gain(params: MacroTrajectoryParams) -> np.ndarray:
    """Infinite-horizon LQ gain K (1x2): a - Xdd_0 = -K (p - X_R, v - Xd_R)."""
    a, b = double_integrator(params.period)
    s = lq_terminal_cost(params)
    r = np.array([[params.weight_effort]])
    return np.linalg.solve(r + b.T @ s @ b, b.T @ s @ a)


def prediction_matrices(step: float, horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-axis maps from the accelerations a_0..a_N-1 to p_1..p_N and v_1..v_N (free response
    removed): p_k = p_0 + k h v_0 + sum_j<k h^2 (k - j - 1/2) a_j, v_k = v_0 + sum_j<k h a_j."""
    k = np.arange(1, horizon + 1)[:, None]
    j = np.arange(horizon)[None, :]
    before = j < k
    s_p = np.where(before, step**2 * (k - j - 0.5), 0.0)
    s_v = np.where(before, step, 0.0)
    return s_p, s_v


MOVE_PERIOD, MOVE_A_MAX, MOVE_V_MAX, MOVE_WEIGHT_EFFORT, MOVE_HALF_H2, MOVE_MARGIN = range(6)
MOVE_WEIGHTS = 6
"""Offsets in the generator's constant vector (:meth:`MacroTrajectoryGenerator.constants`):
h [s], a_max [m/s^2], v_max [m/s], w_e, h^2/2 [s^2], the active margin (1 - ACTIVE_FRACTION)
a_max [m/s^2], then the per-step weights w_pp, w_vv, w_pv (N each) from MOVE_WEIGHTS."""


@kernel
def qp_vectors(constants, matrices, target, x_r, xd_eq, xdd_eq, work, q, lower, upper, start):
    """The QP's linear cost q, bounds l, u and OSQP's starting x (all axis-major, 3N, 6N,
    6N, 3N) for the desired state (p_0, v_0) in ``target`` (MACRO_TARGET), the tool position
    X_R and the feed-forward Xd_0, Xdd_0 (3 each); the Hessian is fixed at set-up.

    Per axis, with t_k = k h (k = 1..N), the free-response errors against the extrapolated
    tool e_p,k = p_0 + t_k v_0 - T_k, e_v,k = v_0 - Td_k give
      q = S_p^T (w_pp e_p + w_pv e_v) + S_v^T (w_vv e_v + w_pv e_p) - w_e Xdd_0,
      l = (-a_max (N), -v_max - v_0 (N)),  u = (a_max (N), v_max - v_0 (N)),
    and the start is the unconstrained optimum -P^-1 q made feasible step by step: a_k clipped
    to [max(-a_max, (-v_max - v_k) / h), min(a_max, (v_max - v_k) / h)], v_k+1 = v_k + h a_k.

    ``constants`` as MOVE_*; ``matrices`` (3, N, N): S_p, S_v (:func:`prediction_matrices`)
    and -P^-1 of one axis; ``work`` (2N) scratch.
    """
    n = matrices.shape[1]
    h = constants[MOVE_PERIOD]
    a_max, v_max = constants[MOVE_A_MAX], constants[MOVE_V_MAX]
    grad_p, grad_v = work[:n], work[n:]
    for axis in range(3):
        p0, v0 = target[MACRO_TARGET_X_AD + axis], target[MACRO_TARGET_XD_AD + axis]
        for k in range(n):
            t = h * (k + 1)
            target_p = x_r[axis] + t * xd_eq[axis] + 0.5 * (t * t) * xdd_eq[axis]
            target_v = xd_eq[axis] + t * xdd_eq[axis]
            err_p = p0 + t * v0 - target_p
            err_v = v0 - target_v
            w_pv = constants[MOVE_WEIGHTS + 2 * n + k]
            grad_p[k] = constants[MOVE_WEIGHTS + k] * err_p + w_pv * err_v
            grad_v[k] = constants[MOVE_WEIGHTS + n + k] * err_v + w_pv * err_p
        gradient = np.dot(matrices[0].T, grad_p) + np.dot(matrices[1].T, grad_v)
        effort = constants[MOVE_WEIGHT_EFFORT] * xdd_eq[axis]
        for k in range(n):
            q[axis * n + k] = gradient[k] - effort
            lower[2 * axis * n + k] = -a_max
            upper[2 * axis * n + k] = a_max
            lower[(2 * axis + 1) * n + k] = -v_max - v0
            upper[(2 * axis + 1) * n + k] = v_max - v0
        free = np.dot(matrices[2], q[axis * n : (axis + 1) * n])
        v = v0
        for k in range(n):
            low = max(-a_max, (-v_max - v) / h)
            high = min(a_max, (v_max - v) / h)
            a = min(max(free[k], low), high)
            v = v + h * a
            start[axis * n + k] = a


@kernel
def prepare(
    constants,
    matrices,
    target,
    x_i,
    macro_state,
    targets,
    rotation,
    x_r,
    work,
    q,
    lower,
    upper,
    start,
):
    """Checks the inputs and writes the QP's data (:func:`qp_vectors`); returns False (a fault,
    nothing written) when an input is not finite or R_WM is not a proper rotation
    (``rotation_check``, which writes the projected R into ``rotation``, 9).

    x_i (3), macro_state (MACRO_STATE: x_a, R_WM read), targets (PLANNER_TARGETS: xd_eq, xdd_eq
    read); X_R = x_a + R_WM x_i is written into ``x_r`` (3).
    """
    for k in range(3):
        if not (
            np.isfinite(x_i[k])
            and np.isfinite(macro_state[MACRO_STATE_X_A + k])
            and np.isfinite(targets[PLANNER_TARGETS_XD_EQ + k])
            and np.isfinite(targets[PLANNER_TARGETS_XDD_EQ + k])
        ):
            return False
    if not rotation_check(
        macro_state[MACRO_STATE_R_WM : MACRO_STATE_R_WM + 9], ROTATION_TOLERANCE, rotation
    ):
        return False
    turned = np.dot(rotation.reshape(3, 3), x_i)
    for k in range(3):
        x_r[k] = macro_state[MACRO_STATE_X_A + k] + turned[k]
    qp_vectors(
        constants,
        matrices,
        target,
        x_r,
        targets[PLANNER_TARGETS_XD_EQ : PLANNER_TARGETS_XD_EQ + 3],
        targets[PLANNER_TARGETS_XDD_EQ : PLANNER_TARGETS_XDD_EQ + 3],
        work,
        q,
        lower,
        upper,
        start,
    )
    return True


@kernel
def project_move(constants, a0, v0, v1, limits):
    """Puts the first move a0 (3, in place) inside (and, within the active margin, onto) the
    feasible interval max(-a_max, (-v_max - v_0)/h) <= a_0 <= min(a_max, (v_max - v_0)/h);
    writes v_1 = v_0 + h a_0 (3, clipped to +-v_max, on it when the speed limit is met) and
    ``limits`` (2): [acceleration limit active, velocity limit active]."""
    h, a_max, v_max = constants[MOVE_PERIOD], constants[MOVE_A_MAX], constants[MOVE_V_MAX]
    margin = constants[MOVE_MARGIN]
    on_acceleration, on_velocity = False, False
    for k in range(3):
        v_low, v_high = (-v_max - v0[k]) / h, (v_max - v0[k]) / h
        low, high = max(-a_max, v_low), min(a_max, v_high)
        a = min(max(a0[k], low), high)
        if a >= high - margin:
            a = high
        elif a <= low + margin:
            a = low
        on_speed = (a == high and high == v_high) or (a == low and low == v_low)
        v = min(max(v0[k] + h * a, -v_max), v_max)
        if on_speed:
            v = v_max if v > 0.0 else (-v_max if v < 0.0 else 0.0)
        a0[k] = a
        v1[k] = v
        on_acceleration = on_acceleration or abs(a) == a_max
        on_velocity = on_velocity or on_speed
    limits[0] = 1.0 if on_acceleration else 0.0
    limits[1] = 1.0 if on_velocity else 0.0


@kernel
def apply_move(constants, solution, horizon, ok, target, xdd_ad, limits, fault):
    """Applies the first move: a_0 = the QP's ``solution`` (axis-major, ``horizon`` steps per
    axis) when ``ok``, else the brake -v_0 / h clipped to +-a_max; projected
    (:func:`project_move`), then x_ad += h xd_ad + h^2/2 a_0, xd_ad = v_1 in ``target``
    (MACRO_TARGET, in place), xdd_ad (3) = a_0, ``limits`` (2) and ``fault`` (1) written."""
    h, a_max = constants[MOVE_PERIOD], constants[MOVE_A_MAX]
    v0 = np.empty_like(xdd_ad)
    for k in range(3):
        v0[k] = target[MACRO_TARGET_XD_AD + k]
        if ok:
            xdd_ad[k] = solution[k * horizon]
        else:
            xdd_ad[k] = min(max(-v0[k] / h, -a_max), a_max)
    project_move(constants, xdd_ad, v0, target[MACRO_TARGET_XD_AD : MACRO_TARGET_XD_AD + 3], limits)
    for k in range(3):
        p0 = target[MACRO_TARGET_X_AD + k]
        target[MACRO_TARGET_X_AD + k] = p0 + h * v0[k] + constants[MOVE_HALF_H2] * xdd_ad[k]
    fault[0] = 0.0 if ok else 1.0


class MacroTrajectoryGenerator(LeafSystem):
    """Receding-horizon QP (OSQP) that drives the macro's desired tip x_ad to the tool so that
    the micro returns to its workspace centre (paper §3.0, Figure 9).

    The tool tip is X_R = x_a + R_WM x_i (x_i the micro tip offset in M, x_a the macro tip,
    both as the controller estimates them). The micro is centred (x_i = 0) when the macro's
    tip is at the tool, so the generator makes x_ad follow X_R, with the equilibrium point's
    velocity and acceleration Xd_0, Xdd_0 as feed-forward. The position x_eq itself is not an
    input: in contact X_0 lies inside the surface and following it would push the micro to its
    limit; the tool position is what keeps the micro centred.

    Each update (period h) solves, for the three axes of W at once, with the desired state
    (p_0, v_0) = (x_ad, xd_ad) from the discrete state and the double-integrator model
    p_k+1 = p_k + h v_k + h^2/2 a_k, v_k+1 = v_k + h a_k:
      min over a_0..a_N-1 of
        sum_k=1..N-1 [w_o |p_k - T_k|^2 + w_v |v_k - Td_k|^2] + e_N^T S e_N
          + sum_k=0..N-1 w_e |a_k - Xdd_0|^2
      s.t. |a_k| <= a_max,  |v_k| <= v_max   (per axis of W, k = 0..N-1 and 1..N),
    where T_k = X_R + t_k Xd_0 + t_k^2/2 Xdd_0 and Td_k = Xd_0 + t_k Xdd_0 (t_k = k h) are the
    tool extrapolated with the feed-forward, so p_k - T_k is minus the predicted micro offset,
    e_N = (p_N - T_N, v_N - Td_N) and S is the infinite-horizon LQ cost-to-go
    (:func:`lq_terminal_cost`): with no limit active the first move is the LQ law
    a_0 = Xdd_0 - K (p_0 - X_R, v_0 - Xd_0). The problem is set up once in OSQP; each update
    changes only the vectors q, l, u. The three axes are independent (P and A are block
    diagonal), so this one QP is three small ones solved together.

    Warm start and iteration cap (a fixed real-time budget, as in early-terminated MPC: Wang &
    Boyd, "Fast model predictive control using online optimization", IEEE TCST 18(2), 2010):
    every solve starts from x = the unconstrained optimum -P^-1 q (P^-1 precomputed, N^2
    multiplies per axis) made feasible step by step (:func:`qp_vectors`) and y = 0. While no
    limit is active that start is ADMM's fixed point, so OSQP returns the exact answer at its
    first termination check; when limits are active it runs at most ``params.max_iterations``
    iterations (adaptive rho off, so no refactorisation). The applied move is projected onto
    the limits below in any case, so an early stop can cost optimality but never a limit.

    The first move a_0 is then applied: xdd_ad = a_0, xd_ad += h a_0, x_ad += h xd_ad +
    h^2/2 a_0. It is projected onto [-a_max, a_max] and onto |v_0 + h a_0| <= v_max, and a
    move within a fraction 1e-6 of a limit is put on it (changes of the order of the solver
    tolerance), so that the limits hold exactly and an active limit is met exactly.

    A non-finite input, or an R_WM that is not a proper rotation (``rotation_check`` of
    ``mm_drake.dynamics.rotation``: R^T R = I to ROTATION_TOLERANCE and det R > 0, so a
    reflection is refused; an accepted R is projected onto SO(3)), sets fault = 1 and the
    desired trajectory brakes to rest at the acceleration limit without using the bad data.

    The OSQP workspace is a solver cache, not state: every update sets all of its data (q, l,
    u and the starting x, y; rho is fixed), so an update depends only on its inputs and the
    discrete state. One update is two kernels around the solver: :func:`prepare` (the input
    checks, X_R and the QP's vectors with the start) and :func:`apply_move` (the projection
    and the new desired state).

    Input ports:
      x_i (3) micro tip offset from its workspace centre in M, m;
      macro_state (24, MACRO_STATE): x_a, the macro tip (origin of M) in W, m, and R_WM are read;
      targets (18, PLANNER_TARGETS): xd_eq m/s and xdd_eq m/s^2, the equilibrium point's
        velocity and acceleration in W, are read.
    Output ports (sampled, from discrete state):
      macro_target (6, MACRO_TARGET): x_ad m, xd_ad m/s, the macro's desired tip motion in W;
      xdd_ad (3) m/s^2;  limit_active (2): [acceleration limit active, velocity limit active]
      on the applied move;  fault (1): 1.0 when the inputs were rejected;
      x_ad (3), xd_ad (3): the fields of macro_target, for logging.
    Discrete state groups, one periodic update at ``params.period``: macro_target, xdd_ad,
    limit_active, fault, in that order.
    """

    def __init__(self, x_ad0: np.ndarray, params: MacroTrajectoryParams | None = None) -> None:
        super().__init__()
        self._params = copy.deepcopy(params if params is not None else MacroTrajectoryParams())
        validate(self._params, prefix="trajectory.")
        x_ad0 = np.asarray(x_ad0, dtype=float)
        if x_ad0.shape != (3,) or not np.all(np.isfinite(x_ad0)):
            raise ValueError(f"x_ad0 = {x_ad0!r}: must be 3 finite numbers (m, in W)")
        self.period = self._params.period
        self.horizon = self._params.horizon
        self.a_max = self._params.acceleration_limit
        self.v_max = self._params.velocity_limit
        self._setup_qp()
        # The kernels of every tick, bound to their compiled code (called on this system's own
        # arrays and its inputs' values only).
        bind(self, "_prepare", prepare)
        bind(self, "_apply_move", apply_move)

        self._x_i = self.DeclareVectorInputPort("x_i", 3)
        self._macro_state = self.DeclareVectorInputPort("macro_state", MACRO_STATE_SIZE)
        self._targets = self.DeclareVectorInputPort("targets", PLANNER_TARGETS_SIZE)
        self._target_state = self.DeclareDiscreteState(BasicVector(MACRO_TARGET.pack(x_ad=x_ad0)))
        self._xdd_ad_state = self.DeclareDiscreteState(3)
        self._limit_state = self.DeclareDiscreteState(2)
        self._fault_state = self.DeclareDiscreteState(1)
        self.DeclareStateOutputPort("macro_target", self._target_state)
        self.DeclareStateOutputPort("xdd_ad", self._xdd_ad_state)
        self.DeclareStateOutputPort("limit_active", self._limit_state)
        self.DeclareStateOutputPort("fault", self._fault_state)
        for name in ("x_ad", "xd_ad"):
            self.DeclareVectorOutputPort(
                name,
                3,
                self._target_field(MACRO_TARGET.slice(name)),
                {self.discrete_state_ticket(self._target_state)},
            )
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)

    def _target_field(self, field: slice):
        def calc(context: Context, output: BasicVector) -> None:
            output.SetFromVector(context.get_discrete_state(self._target_state).get_value()[field])

        return calc

    def _setup_qp(self) -> None:
        p, n, h = self._params, self.horizon, self.period
        s_p, s_v = prediction_matrices(h, n)
        terminal = lq_terminal_cost(p)
        # Per-axis weights on (p_k - T_k) and (v_k - Td_k), k = 1..N, with S on the last step.
        w_pp = np.full(n, p.weight_offset)
        w_vv = np.full(n, p.weight_velocity)
        w_pv = np.zeros(n)
        w_pp[-1], w_vv[-1], w_pv[-1] = terminal[0, 0], terminal[1, 1], terminal[0, 1]
        self._s_p, self._s_v = s_p, s_v
        self._w_pp, self._w_vv, self._w_pv = w_pp, w_vv, w_pv
        hessian = (
            s_p.T @ (w_pp[:, None] * s_p)
            + s_v.T @ (w_vv[:, None] * s_v)
            + s_p.T @ (w_pv[:, None] * s_v)
            + s_v.T @ (w_pv[:, None] * s_p)
            + p.weight_effort * np.eye(n)
        )
        self._hessian = hessian
        self._matrices = np.stack([s_p, s_v, -np.linalg.inv(hessian)])
        self._constants = np.concatenate(
            [
                [
                    h,
                    self.a_max,
                    self.v_max,
                    p.weight_effort,
                    0.5 * h**2,
                    (1.0 - ACTIVE_FRACTION) * self.a_max,
                ],
                w_pp,
                w_vv,
                w_pv,
            ]
        )
        self._q, self._start = np.empty(3 * n), np.empty(3 * n)
        self._lower, self._upper = np.empty(6 * n), np.empty(6 * n)
        self._y0 = np.zeros(6 * n)
        self._work, self._rotation, self._x_r = np.empty(2 * n), np.empty(9), np.empty(3)
        constraint = np.vstack([np.eye(n), s_v])
        big_p = sparse.triu(sparse.kron(sparse.eye(3), sparse.csc_matrix(hessian)), format="csc")
        big_a = sparse.kron(sparse.eye(3), sparse.csc_matrix(constraint), format="csc")
        self._solver = osqp.OSQP()
        self._solver.setup(
            big_p,
            np.zeros(3 * n),
            big_a,
            -np.ones(6 * n),
            np.ones(6 * n),
            verbose=False,
            polishing=False,
            warm_starting=True,
            eps_abs=p.solver_tolerance,
            eps_rel=p.solver_tolerance,
            max_iter=p.max_iterations,
            check_termination=CHECK_TERMINATION,
            adaptive_rho=False,
        )
        # The compiled workspace under the osqp.OSQP interface: its update_data_vec,
        # warm_start and solve take the vectors as they are (the interface's own update and
        # solve copy them and build a result object on every call).
        self._workspace = self._solver._solver

    def constants(self) -> np.ndarray:
        """The constant vector of the kernels (offsets MOVE_*)."""
        return self._constants

    def qp_vectors(
        self, p0: np.ndarray, v0: np.ndarray, x_r: np.ndarray, xd_eq: np.ndarray, xdd_eq: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """:func:`qp_vectors` for the desired state (p0, v0): q, l, u and the starting x."""
        n = self.horizon
        q, lower, upper, start = np.empty(3 * n), np.empty(6 * n), np.empty(6 * n), np.empty(3 * n)
        qp_vectors(
            self._constants,
            self._matrices,
            MACRO_TARGET.pack(x_ad=p0, xd_ad=v0),
            np.asarray(x_r, dtype=float),
            np.asarray(xd_eq, dtype=float),
            np.asarray(xdd_eq, dtype=float),
            np.empty(2 * n),
            q,
            lower,
            upper,
            start,
        )
        return q, lower, upper, start

    def _run_osqp(self, q, lower, upper, start):
        """Loads q, l, u and the start (x, y = 0) into the OSQP workspace and solves; returns
        the workspace (``solution.x`` axis-major, ``info.iter`` the iterations used).

        Raises:
          RuntimeError: if OSQP reports neither a solution nor the iteration cap (the problem
            is always feasible, since a = 0 keeps |v| <= v_max, so this means a numerical
            failure).
        """
        workspace = self._workspace
        workspace.update_data_vec(q, lower, upper)  # (q, l, u): positional, no keyword parsing
        workspace.warm_start(start, self._y0)
        workspace.solve()
        if workspace.info.status_val not in _ACCEPTED:
            raise RuntimeError(f"macro trajectory QP: OSQP status {workspace.info.status!r}")
        return workspace

    def solve_qp(
        self, p0: np.ndarray, v0: np.ndarray, x_r: np.ndarray, xd_eq: np.ndarray, xdd_eq: np.ndarray
    ) -> QpResult:
        """Runs OSQP on the QP for these data from the start of :func:`qp_vectors`.

        Raises:
          RuntimeError: as :meth:`_run_osqp`.
        """
        workspace = self._run_osqp(*self.qp_vectors(p0, v0, x_r, xd_eq, xdd_eq))
        return QpResult(x=np.array(workspace.solution.x), iterations=int(workspace.info.iter))

    def solve(
        self, p0: np.ndarray, v0: np.ndarray, x_r: np.ndarray, xd_eq: np.ndarray, xdd_eq: np.ndarray
    ) -> np.ndarray:
        """The accelerations of :meth:`solve_qp` as a (3, N) array (axis, step), m/s^2."""
        return self.solve_qp(p0, v0, x_r, xd_eq, xdd_eq).x.reshape(3, self.horizon)

    def project(self, a0: np.ndarray, v0: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:func:`project_move`: the projected first move a_0, v_1 and the limit flags."""
        a0 = np.array(a0, dtype=float)
        v1, limits = np.empty(3), np.empty(2)
        project_move(self._constants, a0, np.asarray(v0, dtype=float), v1, limits)
        return a0, v1, limits

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        target = discrete_state.get_mutable_value(self._target_state)
        q, lower, upper, start = self._q, self._lower, self._upper, self._start
        ok = self._prepare(
            self._constants,
            self._matrices,
            target,
            self._x_i.Eval(context),
            self._macro_state.Eval(context),
            self._targets.Eval(context),
            self._rotation,
            self._x_r,
            self._work,
            q,
            lower,
            upper,
            start,
        )
        solution = self._run_osqp(q, lower, upper, start).solution.x if ok else start
        self._apply_move(
            self._constants,
            solution,
            self.horizon,
            ok,
            target,
            discrete_state.get_mutable_value(self._xdd_ad_state),
            discrete_state.get_mutable_value(self._limit_state),
            discrete_state.get_mutable_value(self._fault_state),
        )
