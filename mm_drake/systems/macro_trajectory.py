"""The macro trajectory generator of Figure 9: uses the redundancy to keep the micro centred."""

from __future__ import annotations

import copy

import numpy as np
import osqp
import scipy.linalg
import scipy.sparse as sparse
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from mm_drake.dynamics.rotation import ROTATION_TOLERANCE, rotation_check
from mm_drake.layouts import (
    MACRO_STATE,
    MACRO_STATE_SIZE,
    MACRO_TARGET,
    PLANNER_TARGETS,
    PLANNER_TARGETS_SIZE,
)
from mm_drake.params.base import validate
from mm_drake.params.macro_control import MacroTrajectoryParams

ACTIVE_FRACTION = 1.0 - 1e-6  # a move within this fraction of a limit is put on the limit
CHECK_TERMINATION = 25  # OSQP checks its residuals every 25 iterations (its default)
_ACCEPTED = (
    osqp.SolverStatus.OSQP_SOLVED,
    osqp.SolverStatus.OSQP_SOLVED_INACCURATE,
    osqp.SolverStatus.OSQP_MAX_ITER_REACHED,
)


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
    multiplies per axis) made feasible step by step (:meth:`warm_start`) and y = 0. While no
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
    discrete state.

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
        self._free_gain = -np.linalg.inv(hessian)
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

    def qp_vectors(
        self, p0: np.ndarray, v0: np.ndarray, x_r: np.ndarray, xd_eq: np.ndarray, xdd_eq: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The QP's linear cost q and bounds l, u (axis-major) for the given desired state
        (p0, v0), tool position X_R and feed-forward; the Hessian is fixed at set-up."""
        n, h = self.horizon, self.period
        t = h * np.arange(1, n + 1)
        q_parts, l_parts, u_parts = [], [], []
        for axis in range(3):
            # Free-response errors of position and velocity against the extrapolated tool.
            target_p = x_r[axis] + t * xd_eq[axis] + 0.5 * t**2 * xdd_eq[axis]
            target_v = xd_eq[axis] + t * xdd_eq[axis]
            err_p = p0[axis] + t * v0[axis] - target_p
            err_v = v0[axis] - target_v
            grad_p = self._w_pp * err_p + self._w_pv * err_v
            grad_v = self._w_vv * err_v + self._w_pv * err_p
            q_parts.append(
                self._s_p.T @ grad_p
                + self._s_v.T @ grad_v
                - self._params.weight_effort * xdd_eq[axis]
            )
            l_parts.append(
                np.concatenate([np.full(n, -self.a_max), np.full(n, -self.v_max - v0[axis])])
            )
            u_parts.append(
                np.concatenate([np.full(n, self.a_max), np.full(n, self.v_max - v0[axis])])
            )
        return np.concatenate(q_parts), np.concatenate(l_parts), np.concatenate(u_parts)

    def warm_start(self, q: np.ndarray, v0: np.ndarray) -> np.ndarray:
        """The starting x (axis-major, like q): per axis the unconstrained optimum -P^-1 q,
        made feasible step by step: a_k clipped to [max(-a_max, (-v_max - v_k) / h),
        min(a_max, (v_max - v_k) / h)] with v_k+1 = v_k + h a_k from v_0."""
        n, h = self.horizon, self.period
        parts = []
        for axis in range(3):
            free = self._free_gain @ q[axis * n : (axis + 1) * n]
            v = v0[axis]
            start = []
            for a in free:
                low = max(-self.a_max, (-self.v_max - v) / h)
                high = min(self.a_max, (self.v_max - v) / h)
                a = min(max(a, low), high)
                v = v + h * a
                start.append(a)
            parts.append(start)
        return np.concatenate(parts)

    def solve_qp(
        self, p0: np.ndarray, v0: np.ndarray, x_r: np.ndarray, xd_eq: np.ndarray, xdd_eq: np.ndarray
    ):
        """Runs OSQP on the QP for these data from :meth:`warm_start`; returns its result
        (``x`` axis-major, ``info.iter`` the iterations used).

        Raises:
          RuntimeError: if OSQP reports neither a solution nor the iteration cap (the problem
            is always feasible, since a = 0 keeps |v| <= v_max, so this means a numerical
            failure).
        """
        q, lower, upper = self.qp_vectors(p0, v0, x_r, xd_eq, xdd_eq)
        self._solver.update(q=q, l=lower, u=upper)
        self._solver.warm_start(x=self.warm_start(q, v0), y=np.zeros(6 * self.horizon))
        result = self._solver.solve(raise_error=False)
        if result.info.status_val not in _ACCEPTED:
            raise RuntimeError(f"macro trajectory QP: OSQP status {result.info.status!r}")
        return result

    def solve(
        self, p0: np.ndarray, v0: np.ndarray, x_r: np.ndarray, xd_eq: np.ndarray, xdd_eq: np.ndarray
    ) -> np.ndarray:
        """The accelerations of :meth:`solve_qp` as a (3, N) array (axis, step), m/s^2."""
        return self.solve_qp(p0, v0, x_r, xd_eq, xdd_eq).x.reshape(3, self.horizon)

    def _project(
        self, a0: np.ndarray, v0: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, list[float]]:
        """Puts the first move inside (and, within ACTIVE_FRACTION, onto) the feasible interval
        max(-a_max, (-v_max - v_0)/h) <= a_0 <= min(a_max, (v_max - v_0)/h); returns a_0, v_1
        and the flags [acceleration limit active, velocity limit active]."""
        h, margin = self.period, (1.0 - ACTIVE_FRACTION) * self.a_max
        v_low, v_high = (-self.v_max - v0) / h, (self.v_max - v0) / h
        low, high = np.maximum(-self.a_max, v_low), np.minimum(self.a_max, v_high)
        a0 = np.clip(a0, low, high)
        a0 = np.where(a0 >= high - margin, high, np.where(a0 <= low + margin, low, a0))
        on_speed = ((a0 == high) & (high == v_high)) | ((a0 == low) & (low == v_low))
        v1 = np.clip(v0 + h * a0, -self.v_max, self.v_max)
        v1 = np.where(on_speed, np.sign(v1) * self.v_max, v1)
        limits = [float(np.any(np.abs(a0) == self.a_max)), float(np.any(on_speed))]
        return a0, v1, limits

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        target = discrete_state.get_mutable_value(self._target_state)
        p0 = target[MACRO_TARGET.slice("x_ad")].copy()
        v0 = target[MACRO_TARGET.slice("xd_ad")].copy()
        x_i = self._x_i.Eval(context)
        macro = self._macro_state.Eval(context)
        targets = self._targets.Eval(context)
        rotation = macro[MACRO_STATE.slice("R_WM")]
        x_a = macro[MACRO_STATE.slice("x_a")]
        xd_eq = targets[PLANNER_TARGETS.slice("xd_eq")]
        xdd_eq = targets[PLANNER_TARGETS.slice("xdd_eq")]
        values = np.concatenate([x_i, x_a, xd_eq, xdd_eq])
        R_WM = np.empty(9)
        fault = not np.all(np.isfinite(values)) or not rotation_check(
            rotation, ROTATION_TOLERANCE, R_WM
        )
        if fault:
            a0 = np.clip(-v0 / self.period, -self.a_max, self.a_max)
        else:
            x_r = x_a + R_WM.reshape(3, 3) @ x_i
            a0 = self.solve(p0, v0, x_r, xd_eq, xdd_eq)[:, 0]
        a0, v1, limits = self._project(a0, v0)
        target[MACRO_TARGET.slice("x_ad")] = p0 + self.period * v0 + 0.5 * self.period**2 * a0
        target[MACRO_TARGET.slice("xd_ad")] = v1
        discrete_state.get_mutable_value(self._xdd_ad_state)[:] = a0
        discrete_state.get_mutable_value(self._limit_state)[:] = limits
        discrete_state.get_mutable_value(self._fault_state)[0] = float(fault)
