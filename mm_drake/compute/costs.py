"""The cost of one update of each task, measured on the project's own code.

Three methods, each named in the :class:`TaskCost` it returns:

* ``instrumented``: the task's update function runs on :class:`~mm_drake.compute.flops.Counted`
  inputs (planner, both impedance groups, joint servos, the QP's vectors and the move
  projection of the macro trajectory generator, the skew products of the macro motion);
* ``formula``: counts written from the operations of code we cannot instrument (Pinocchio's
  C++ passes, OSQP's C iterations, LAPACK's SVD) as formulas below, each next to the code path
  it counts; the SE(3) product formula they build on is cross-checked by instrumentation in the
  tests;
* iteration bounds: OSQP in the macro trajectory generator runs at most
  ``MacroTrajectoryParams.max_iterations`` iterations (a bound by construction, used as the
  worst case); the numeric IK (``MacroIkParams.method = "numeric"``) is run on the
  ``approach_slide_leave`` trajectory and its worst evaluation count is used (a real-time
  budget needs the worst case, not the mean). The default closed-form IK is instrumented.
"""

import dataclasses

import numpy as np
import scipy.optimize

from mm_drake.compute.flops import Counted, OpCounts, count, counted

SE3_PRODUCT = OpCounts(add=27.0, mul=36.0)
"""X_AC = X_AB X_BC: R_AB R_BC (27 mul + 18 add) and R_AB p_BC + p_AB (9 mul + 9 add)."""
MOTION_TRANSFORM = OpCounts(add=21.0, mul=24.0)
"""A spatial motion (w, v) seen in another frame, X (w, v) = (R w, R v + p x R w):
two 3x3 mat-vecs (18 mul + 12 add), a cross product (6 mul + 3 add), an add (3)."""
ROTATION_CHECK = OpCounts(add=18.0 + 3.0 + 9.0 + 5.0, mul=27.0 + 9.0, cmp=8.0 + 1.0 + 9.0)
"""``|R^T R - I|.max() <= tol`` and ``det(R) > 0`` on 9 inputs: R^T R (27 mul + 18 add), minus
the diagonal (3), abs (9), max (8 cmp), compare (1); det by cofactors (9 mul + 5 add), its sign
(1 cmp... counted with the 9 finiteness compares)."""


def svd_flops(m: int, n: int) -> OpCounts:
    """Golub-Reinsch SVD of an m x n matrix (m >= n) with U and V: 4 m^2 n + 8 m n^2 + 9 n^3
    flops (Golub & Van Loan, Fig. 8.6.1), half multiplies and half adds, plus n square roots."""
    flops = 4 * m * m * n + 8 * m * n * n + 9 * n**3
    return OpCounts(add=flops / 2.0, mul=flops / 2.0, sqrt=float(n))


def pinocchio_fk_flops(joints: int) -> OpCounts:
    """``pin.framesForwardKinematics`` on a chain of revolute joints: per joint the joint
    rotation (sin, cos), the joint placement times the joint motion and the parent's pose times
    that (two SE(3) products), then one more SE(3) product for the frame (upper bound: the
    revolute joint's product is dense here)."""
    per_joint = SE3_PRODUCT.scaled(2.0) + OpCounts(trig=2.0)
    return per_joint.scaled(joints) + SE3_PRODUCT


def pinocchio_jacobian_flops(joints: int) -> OpCounts:
    """``pin.computeFrameJacobian`` (LOCAL_WORLD_ALIGNED): a forward pass (as
    :func:`pinocchio_fk_flops`), then per column the joint axis in W (free, a column of oMi)
    and its lever, axis x (p_frame - p_joint) (3 add + 6 mul + 3 add)."""
    return pinocchio_fk_flops(joints) + OpCounts(add=6.0, mul=6.0).scaled(joints)


def pinocchio_motion_flops(joints: int) -> OpCounts:
    """``pin.forwardKinematics(q, v, a)`` + frame velocity and classical acceleration: per joint
    the placement (as FK), v_i = X^-1 v_parent + S qd (motion transform + 1 add), a_i = X^-1
    a_parent + S qdd + v_i x S qd (motion transform + 1 add + 4 mul + 2 add); the frame's
    velocity (motion transform) and classical acceleration (motion transform + w x v, 6 mul +
    6 add)."""
    per_joint = (
        MOTION_TRANSFORM.scaled(2.0) + OpCounts(add=4.0, mul=4.0) + SE3_PRODUCT.scaled(2.0)
    ) + OpCounts(trig=2.0)
    frame = SE3_PRODUCT + MOTION_TRANSFORM.scaled(2.0) + OpCounts(add=6.0, mul=6.0)
    return per_joint.scaled(joints) + frame


@dataclasses.dataclass(frozen=True)
class TaskCost:
    """Cost of one update of a task: operation counts, I/O time outside the CPU's arithmetic
    (register accesses and A/D conversion waits, s) and how the count was obtained."""

    ops: OpCounts
    io_time: float
    method: str


def _validation(n_values: int) -> OpCounts:
    """One finiteness compare per input scalar."""
    return OpCounts(cmp=float(n_values))


# --- the impedance law (mm_drake.dynamics.impedance_law) --------------------------------------

REPRESENTATIVE_DRIFT = 1e-9
"""Drift added to R_WM of the representative inputs (entry 0, 1), so that the rotation check
takes its projection branch: the worst case a response-time analysis needs."""


def _representative_impedance_inputs() -> dict[str, np.ndarray]:
    """The message vectors of one impedance update at a moving base: targets, micro_sensors,
    force_reading and macro_state (R_WM slightly off a rotation, see REPRESENTATIVE_DRIFT)."""
    from mm_drake.layouts import FORCE_READING, MACRO_STATE, MICRO_SENSORS, PLANNER_TARGETS

    R_WM = np.eye(3)
    R_WM[0, 1] += REPRESENTATIVE_DRIFT
    return dict(
        targets=PLANNER_TARGETS.pack(
            x_eq=[0.6, 0.0, 0.39],
            xd_eq=[0.05, 0.0, 0.0],
            xdd_eq=[0.1, 0.0, 0.0],
            Ms=[0.505, 0.505, 0.505],
            Cs=[44.44, 44.44, 44.44],
            Ks=[2020.0, 2020.0, 2020.0],
        ),
        micro_sensors=MICRO_SENSORS.pack(theta=[0.02, -0.03, 0.01], theta_dot=[0.1, -0.2, 0.05]),
        force_reading=FORCE_READING.pack(f=[1.0, -2.0, 10.0, 0.0, 0.0], f_valid=np.ones(5)),
        macro_state=MACRO_STATE.pack(
            x_a=[0.6, 0.0, 0.4],
            xd_a=[0.02, 0.01, -0.01],
            xdd_a=[0.1, -0.1, 0.05],
            R_WM=R_WM,
            omega_WM=[0.01, 0.02, 0.03],
            omegadot_WM=[0.1, 0.2, -0.1],
        ),
    )


def _objects(n: int) -> np.ndarray:
    return np.empty(n, dtype=object)


def impedance_position_cost(position) -> TaskCost:
    """One update of the position group (``ImpedancePositionGroup``): its kernel
    ``impedance_law.position_group`` interpreted on counting inputs (theta check, R_WM check
    and projection, the kinematics' J, J^-1 by cofactors, M(theta), the static torque)."""
    from mm_drake.dynamics.impedance_law import position_group
    from mm_drake.jit import interpreted
    from mm_drake.layouts import POSITION_GROUP

    inputs = _representative_impedance_inputs()
    ops, _ = count(
        interpreted(position_group),
        *position.kernel_arguments(),
        counted(inputs["micro_sensors"]),
        counted(inputs["macro_state"]),
        _objects(POSITION_GROUP.size),
    )
    return TaskCost(ops, 0.0, "instrumented kernel position_group")


def impedance_force_cost(force) -> TaskCost:
    """One update of the force group (``ImpedanceForceGroup``): its kernel
    ``impedance_law.force_group`` interpreted on counting inputs (gain checks and filter,
    validity checks, R_WM's check and projection, the kinematics' tip and J' theta', the law,
    the base-motion torque). The R_WM check and projection are charged to every update: on its
    own unit the force group cannot reuse the position group's check."""
    from mm_drake.dynamics.impedance_law import force_group
    from mm_drake.jit import interpreted
    from mm_drake.layouts import IMPEDANCE_FAULT

    inputs = _representative_impedance_inputs()
    position = force.position_group_system.terms(inputs["micro_sensors"], inputs["macro_state"])
    params = force.params
    gains = np.concatenate([params.mass, params.damping, params.stiffness])
    ops, _ = count(
        interpreted(force_group),
        *force.kernel_arguments(),
        counted(inputs["targets"]),
        counted(inputs["micro_sensors"]),
        counted(inputs["force_reading"]),
        counted(inputs["macro_state"]),
        counted(position),
        _objects(3),
        _objects(3),
        _objects(3),
        counted(gains),
        counted(gains),
        _objects(IMPEDANCE_FAULT.size),
    )
    return TaskCost(ops, 0.0, "instrumented kernel force_group")


def safety_monitor_cost(monitor) -> TaskCost:
    """One tick of the safety monitor (``SafetyMonitor``): its kernel
    ``safety_law.safety_update`` interpreted on counting inputs (the flags of the 8 encoder and
    velocity channels and the 5 gauges, |f|, the contact-loss test, the stuck test of the three
    micro arms' momentum residual observer: the checks of the macro state and R_WM, the static
    torque, the base-motion torque, M theta, J^T F_tip and its filters), on a tick in run with
    every check evaluated (the observer started and settled). Its memory
    (timers, held commands) is plain floats: their few updates are not counted, nor are the
    gate's settings the tick copies from it (``gate_settings``) or the flag test per element
    with which the D/A writes and the servos apply them (``apply_gate``)."""
    from mm_drake.dynamics.safety_law import safety_update
    from mm_drake.jit import interpreted
    from mm_drake.layouts import MICRO_SENSORS, POSITION_GROUP, SAFETY_MEMORY

    inputs = _representative_impedance_inputs()
    position = POSITION_GROUP.pack(
        theta=inputs["micro_sensors"][MICRO_SENSORS.slice("theta")],
        J=np.eye(3).ravel() * 0.1,
        J_inv=np.eye(3).ravel() * 10.0,
        mass_matrix=np.eye(3).ravel() * 3e-3,
        tau_static=[0.1, 0.2, 0.3],
    )
    ops, _ = count(
        interpreted(safety_update),
        monitor.config,
        counted(np.ones(8)),
        counted(np.ones(8)),
        counted(inputs["force_reading"]),
        counted(inputs["micro_sensors"]),
        counted(np.array([0.0, 0.0, 10.0])),
        counted(position),
        counted(inputs["macro_state"]),
        counted(np.array([0.0, 0.0, 0.15])),
        counted(np.array([0.5, -0.4, 0.3])),
        counted(np.zeros(5)),
        counted(np.zeros(10)),
        SAFETY_MEMORY.pack(source=-1.0, contact_made=1.0, observer_time=1.0),
    )
    return TaskCost(ops, 0.0, "instrumented kernel safety_update")


# --- the macro side ---------------------------------------------------------------------------


def joint_servo_cost(servo) -> TaskCost:
    """``joint_servo.servo_tick`` instrumented (interpreted on counting scalars): the input
    checks, the velocity filter, the setpoint extrapolation, PID, clip and anti-windup, on a
    tick that keeps the last setpoint (the filter and the extrapolation both run)."""
    from mm_drake.jit import interpreted
    from mm_drake.layouts import JOINT_TARGET, MACRO_SENSORS, SERVO_MEMORY
    from mm_drake.systems.joint_servo import servo_tick

    q = np.array([0.1, -0.4, 0.8, 0.0, 0.3])
    q_d = q + 1e-3
    memory = SERVO_MEMORY.pack(
        integral=np.full(5, 1e-4),
        velocity=np.full(5, 0.015),
        velocity_ready=1.0,
        setpoint=q_d,
        setpoint_time=0.0,
    )
    ops, _ = count(
        interpreted(servo_tick),
        counted(JOINT_TARGET.pack(q_d=q_d, qd_d=np.full(5, 0.01))),
        counted(MACRO_SENSORS.pack(q=q, q_dot=np.full(5, 0.02))),
        Counted(servo.period),
        servo.constants,
        counted(memory),
        np.empty(5, dtype=object),
    )
    return TaskCost(ops, 0.0, "instrumented joint_servo.servo_tick")


_CACHE: dict[tuple[str, str], tuple] = {}


def _cached(kind: str, key: str, compute):
    if (kind, key) not in _CACHE:
        _CACHE[(kind, key)] = compute()
    return _CACHE[(kind, key)]


def kkt_factor_nonzeros(generator) -> tuple[int, float]:
    """(nnz of L, numeric LDL^T flops) of OSQP's KKT matrix [[P + sigma I, A^T], [A, -I/rho]]
    for one axis (the problem is three identical axes), ordered duals first: eliminating the
    diagonal dual block leaves the columns of A in L, then the dense Schur complement
    P + sigma I + rho A^T A is factored (n^2 - n)/2 entries. OSQP's AMD ordering can only do as
    well, so this is an upper bound. Flops of the numeric factorisation: sum over columns of
    c_j (c_j + 3) with c_j the entries below the diagonal of column j."""
    n = generator.horizon
    constraint = np.vstack([np.eye(n), generator._s_v])
    column_counts = [np.count_nonzero(constraint[j]) for j in range(2 * n)]
    schur_counts = [n - 1 - j for j in range(n)]
    counts_all = column_counts + schur_counts
    nnz = int(sum(counts_all))
    flops = float(sum(c * (c + 3) for c in counts_all))
    return nnz, flops


def osqp_iteration_flops(n: int, m: int, nnz_l: int) -> OpCounts:
    """One ADMM iteration of OSQP (Stellato et al. 2020, Algorithm 1) on n variables and m
    constraints: right-hand side sigma x - q, z - y / rho (2n + 2m); the KKT solve with the
    factor, L and L^T substitutions (2 nnz(L) mul + 2 nnz(L) add) and D^-1 (n + m mul);
    z~ = z + (nu - y)/rho (3m); relaxation of x and z (3n + 3m); z's projection onto [l, u]
    (2m cmp + 2m add for the y / rho term); the y update (4m)."""
    mul = 2 * nnz_l + (n + m) + n + m + 2 * n + 2 * m + 2 * m
    add = 2 * nnz_l + n + 2 * m + 2 * m + n + m + 2 * m + 2 * m
    return OpCounts(add=float(add), mul=float(mul), cmp=float(2 * m))


def osqp_check_flops(n: int, m: int, nnz_p: int, nnz_a: int) -> OpCounts:
    """One termination check of OSQP: the residuals A x - z, P x + q + A^T y (A x, P x, A^T y:
    2 nnz(A) + 2 nnz(P) + 2 nnz(A) mul and add, with P stored as its upper triangle counted
    twice), their infinity norms and the tolerances eps_abs + eps_rel max(...) (2 (n + m) cmp,
    a few mul/add, a divide and two square roots of the scaled norms)."""
    mul = 2 * nnz_p + 4 * nnz_a + (n + m) + 4
    add = 2 * nnz_p + 4 * nnz_a + (n + m) + 4
    return OpCounts(add=float(add), mul=float(mul), div=1.0, sqrt=2.0, cmp=float(2 * (n + m) + 4))


def macro_trajectory_cost(generator) -> TaskCost:
    """``MacroTrajectoryGenerator._update``: the kernels ``prepare`` (input checks, the
    rotation check, X_R = x_a + R x_i, the QP's vectors and the warm start) and ``apply_move``
    (the move projection and the state update) instrumented, and OSQP at its iteration cap
    ``max_iterations`` (:func:`osqp_iteration_flops` each, plus :func:`osqp_check_flops` every
    ``CHECK_TERMINATION`` iterations and at the last; adaptive rho is off, so no
    refactorisation)."""
    from mm_drake.jit import interpreted
    from mm_drake.layouts import MACRO_STATE, MACRO_TARGET, PLANNER_TARGETS
    from mm_drake.systems.macro_trajectory import CHECK_TERMINATION, apply_move, prepare

    n_axis = generator.horizon
    n, m = 3 * n_axis, 6 * n_axis
    iterations = generator._params.max_iterations
    checks = -(-iterations // CHECK_TERMINATION)
    nnz_l_axis, _ = kkt_factor_nonzeros(generator)
    nnz_p = 3 * n_axis * (n_axis + 1) // 2
    nnz_a = 3 * (n_axis + int(np.count_nonzero(generator._s_v)))
    solver = osqp_iteration_flops(n, m, 3 * nnz_l_axis).scaled(iterations) + osqp_check_flops(
        n, m, nnz_p, nnz_a
    ).scaled(checks)

    target = counted(MACRO_TARGET.pack(x_ad=[0.6, 0.0, 0.4], xd_ad=[0.01, 0.0, 0.0]))
    macro_state = counted(
        MACRO_STATE.pack(
            x_a=[0.6, 0.0, 0.4], R_WM=[[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
        )
    )
    targets = counted(PLANNER_TARGETS.pack(xd_eq=[0.05, 0.0, 0.0], xdd_eq=[0.1, 0.0, 0.0]))
    constants = generator.constants()
    prepared, ok = count(
        interpreted(prepare),
        constants,
        generator._matrices,
        target,
        counted([1e-3, -2e-3, 5e-4]),
        macro_state,
        targets,
        _objects(9),
        _objects(3),
        _objects(2 * n_axis),
        _objects(n),
        _objects(m),
        _objects(m),
        _objects(n),
    )
    solution = counted(np.tile([0.1, -0.1, 0.05], (n_axis, 1)).T.reshape(-1))
    moved, _ = count(
        interpreted(apply_move),
        constants,
        solution,
        n_axis,
        ok,
        target,
        _objects(3),
        _objects(2),
        _objects(1),
    )
    ops = prepared + moved + solver
    method = (
        f"instrumented prepare/apply_move + OSQP formula x {iterations} iterations "
        f"(the cap) and {checks} termination check(s), nnz(L) = {3 * nnz_l_axis}"
    )
    return TaskCost(ops, 0.0, method)


def _ik_evaluations(ik_params, trajectory_period: float) -> tuple[int, int]:
    """Worst (function, Jacobian) evaluations of one IK update along the approach_slide_leave
    plan's X_0 path (warm started from the previous solution, as ``MacroInverseKinematics``)."""
    from mm_drake.kinematics.macro import MacroKinematics
    from mm_drake.plan import EquilibriumPlan
    from mm_drake.scenario import load_scenario

    scenario = load_scenario("approach_slide_leave")
    plan = EquilibriumPlan(scenario)
    kinematics = MacroKinematics.from_params(scenario.robot)
    original = scipy.optimize.least_squares
    evaluations: list[tuple[int, int]] = []

    def recording(*args, **kwargs):
        result = original(*args, **kwargs)
        evaluations.append((result.nfev, result.njev))
        return result

    q = None
    scipy.optimize.least_squares = recording
    try:
        for t in np.arange(0.0, scenario.duration_s, trajectory_period * 10):
            sample = plan.evaluate(t)
            x_a = sample.x
            if q is None:
                q = kinematics.ik(x_a, sample.o_d, np.zeros(5), max_restarts=ik_params.max_restarts)
            start = len(evaluations)
            q = kinematics.ik(
                x_a,
                sample.o_d,
                q,
                position_tolerance=ik_params.position_tolerance,
                angle_tolerance=ik_params.angle_tolerance,
                max_restarts=ik_params.max_restarts,
            )
            nfev = sum(e[0] for e in evaluations[start:])
            njev = sum(e[1] for e in evaluations[start:])
            evaluations.append((-nfev, -njev))
    finally:
        scipy.optimize.least_squares = original
    per_update = [(-f, -j) for f, j in evaluations if f < 0]
    return max(f for f, _ in per_update), max(j for _, j in per_update)


def macro_ik_closed_form_cost(kinematics, q: np.ndarray) -> TaskCost:
    """The closed-form update (``macro_ik.closed_form_update``) instrumented at the pose
    FK(q): the finiteness checks, o_d's normalisation, the eight branches, the wrap/limit
    check and nearest-branch choice, the joint rates. The work does not depend on the pose
    except at the singularities (cheaper)."""
    from mm_drake.jit import interpreted
    from mm_drake.layouts import JOINT_TARGET, MACRO_TARGET
    from mm_drake.systems.macro_ik import IK_WORK_SIZE, closed_form_update

    x_a, rotation = kinematics.fk(q)
    constants = np.concatenate(
        [kinematics.puma.vector(), kinematics.lower, kinematics.upper, [1e-9]]
    )
    ops, _ = count(
        interpreted(closed_form_update),
        constants,
        counted(MACRO_TARGET.pack(x_ad=x_a, xd_ad=[0.1, 0.0, 0.0])),
        counted(rotation[:, 2]),
        counted(JOINT_TARGET.pack(q_d=q)),
        _objects(IK_WORK_SIZE),
        _objects(1),
    )
    return TaskCost(ops, 0.0, "instrumented closed-form IK (8 branches) and joint rates")


def macro_ik_cost(ik_params, trajectory_period: float, kinematics=None, q=None) -> TaskCost:
    """``MacroInverseKinematics._update``. Closed form (default method):
    :func:`macro_ik_closed_form_cost` at q (default: the default robot's home pose). Numeric:
    the bounded least squares (scipy 'trf') with the worst measured evaluations: nfev
    residuals (FK + 6 subtractions), njev Jacobians (Pinocchio Jacobian + the -[z]x J_w product,
    5 x (6 mul + 3 add)), one trust-region step per Jacobian (SVD of the 6x5 scaled Jacobian,
    Golub-Reinsch, plus 6 x 5 scaling and products, ~4 m n), the pose check (FK, a cross
    product, two norms, atan2), then the joint rates (a Jacobian and a 6x5 pseudo-inverse by
    SVD and its product)."""
    if ik_params.method == "closed_form":
        from mm_drake.kinematics.macro import MacroKinematics
        from mm_drake.models import home_configuration
        from mm_drake.params import RobotParams

        kinematics = MacroKinematics() if kinematics is None else kinematics
        q = home_configuration(RobotParams()) if q is None else q
        return macro_ik_closed_form_cost(kinematics, q)
    nfev, njev = _cached(
        "ik",
        repr((ik_params, trajectory_period)),
        lambda: _ik_evaluations(ik_params, trajectory_period),
    )
    fk = pinocchio_fk_flops(5)
    jac = pinocchio_jacobian_flops(5)
    residual = fk + OpCounts(add=6.0)
    residual_jacobian = jac + OpCounts(add=15.0, mul=30.0)
    step = svd_flops(6, 5) + OpCounts(add=120.0, mul=120.0, div=5.0, cmp=10.0)
    pose_check = fk + OpCounts(add=3.0 + 6.0 + 4.0, mul=6.0 + 6.0 + 3.0, sqrt=2.0, trig=1.0, cmp=2)
    rates = jac + fk + svd_flops(6, 5) + OpCounts(add=25.0 + 30.0, mul=30.0 + 30.0, div=5.0)
    ops = (
        residual.scaled(nfev)
        + (residual_jacobian + step).scaled(njev)
        + pose_check
        + rates
        + _validation(9)
    )
    method = f"formulas (Pinocchio, SVD) x worst measured {nfev} residuals, {njev} Jacobians"
    return TaskCost(ops, 0.0, method)


def pinocchio_joint_jacobian_flops(joints: int) -> OpCounts:
    """``pin.computeJointJacobians`` after a forward pass, then ``pin.getFrameJacobian``
    (LOCAL_WORLD_ALIGNED): per column the joint axis in W (a column of oMi, free) and its
    linear part p_i x axis (6 mul + 3 add), shifted to the frame's origin by
    (p_frame - p_i) x axis (3 add + 6 mul + 3 add)."""
    return OpCounts(add=9.0, mul=12.0).scaled(joints)


def macro_state_cost() -> TaskCost:
    """``MacroStateEstimator.estimate``: Pinocchio's position, velocity and acceleration passes
    and the joint Jacobians from the same placements (formulas), then the kernel
    ``macro_state_estimator.estimate_state`` instrumented (the input checks and the base
    acceleration: the task matrix, the 5x5 normal equations, their Cholesky solution,
    J q'' + J' q')."""
    from mm_drake.jit import interpreted
    from mm_drake.kinematics.macro import MacroKinematics
    from mm_drake.layouts import MACRO_SENSORS, MACRO_STATE_SIZE
    from mm_drake.models import home_configuration
    from mm_drake.params import RobotParams
    from mm_drake.systems.macro_state_estimator import ESTIMATE_WORK_SIZE, estimate_state

    kinematics = MacroKinematics()
    q, q_dot = home_configuration(RobotParams()), np.full(5, 0.1)
    placement, velocity, bias, jacobian = kinematics.velocity_terms(q, q_dot)
    kernel_ops, _ = count(
        interpreted(estimate_state),
        counted(MACRO_SENSORS.pack(q=q, q_dot=q_dot)),
        counted([0.1, -0.1, 0.05]),
        counted(placement.translation),
        counted(placement.rotation),
        counted(velocity.vector),
        counted(bias.vector),
        counted(jacobian),
        _objects(ESTIMATE_WORK_SIZE),
        _objects(MACRO_STATE_SIZE),
    )
    ops = pinocchio_motion_flops(5) + pinocchio_joint_jacobian_flops(5) + kernel_ops
    return TaskCost(ops, 0.0, "formula (Pinocchio) + instrumented estimate_state")


def planner_cost(planner, period: float) -> TaskCost:
    """``TrajectoryPlanner.sample`` instrumented at every planner instant of its scenario; the
    worst instant is used."""
    worst = OpCounts()
    duration = planner.plan.duration
    for t in np.arange(0.0, duration, max(period, duration / 400.0)):
        ops, _ = count(planner.sample, Counted(float(t)))
        if ops.total() > worst.total():
            worst = ops
    return TaskCost(worst, 0.0, "instrumented TrajectoryPlanner.sample, worst instant")


# --- sensors and actuators (hardware units of §2.0, read and written by a compute unit) ----------


def encoder_read_cost(channels: int, io_word_time: float) -> TaskCost:
    """Per channel: read the position and the velocity registers (two I/O words), then what the
    controller computes from them, counted on the kernels that run in the simulation: the
    angle ``register_angle`` and the velocity ``dual_mode_velocity`` in its costliest branch
    (the timer's f / (kappa P))."""
    from mm_drake.hardware.quadrature_encoder import register_angle
    from mm_drake.hardware.velocity_estimator import dual_mode_velocity
    from mm_drake.jit import interpreted

    angle = np.empty(channels, dtype=object)
    positions, angles = count(
        interpreted(register_angle),
        counted(np.full(channels, 1234.0)),
        counted(np.full(channels, 1.0e4), known=True),
        np.ones(channels),
        angle,
    )
    velocity, _ = count(
        interpreted(dual_mode_velocity),
        Counted(1.0),
        Counted(20.0),
        Counted(1.0),
        Counted(1.0e4, known=True),
        Counted(1.0e5, known=True),
        Counted(5.0, known=True),
        Counted(7.5, known=True),
        Counted(1023.0, known=True),
    )
    ops = positions + velocity.scaled(channels)
    return TaskCost(
        ops,
        2.0 * channels * io_word_time,
        f"instrumented register_angle and dual_mode_velocity (timer branch), {channels} channels",
    )


def adc_read_cost(channels: int, io_word_time: float) -> TaskCost:
    """The gauge reading: one I/O read per channel (the multiplexed conversion runs
    continuously and asynchronously in the A/D unit, §2.0: the controller never waits for it;
    its scan ages are a latency of the reading, not CPU time), then ``gauge_reading``
    instrumented: the range check of every code and the calibration f = q C code."""
    from mm_drake.hardware.strain_gauge_adc import StrainGaugeADC, gauge_reading
    from mm_drake.jit import interpreted
    from mm_drake.layouts import FORCE_READING, GAUGE_CODES, GAUGE_CODES_COUNTS
    from mm_drake.params.hardware import GAUGE_CHANNELS

    if channels != GAUGE_CHANNELS:
        raise ValueError(f"adc_read_cost: channels = {channels}: the gauges have {GAUGE_CHANNELS}")
    adc = StrainGaugeADC()
    codes = np.ones(GAUGE_CODES.size, dtype=object)
    codes[GAUGE_CODES_COUNTS : GAUGE_CODES_COUNTS + channels] = counted(
        [120.0, -340.0, 56.0, 800.0, -20.0]
    )
    reading = np.zeros(FORCE_READING.size, dtype=object)
    ops, _ = count(
        interpreted(gauge_reading),
        counted(adc.lsb, known=True),
        Counted(adc.code_min, known=True),
        Counted(adc.code_max, known=True),
        counted(adc.calibration.ravel(), known=True),
        codes,
        reading,
    )
    return TaskCost(
        ops, channels * io_word_time, f"instrumented gauge_reading, {channels} channels"
    )


def dac_write_cost(channels: int, io_word_time: float) -> TaskCost:
    """Per channel one I/O write, and ``dac_write`` instrumented: the finiteness check, torque
    to code (a divide by the LSB and a rounding), the clip to the rails and the code's
    torque."""
    from mm_drake.hardware.dac_amplifier import DacAmplifier, dac_write
    from mm_drake.jit import interpreted

    dac = DacAmplifier()
    tau = np.zeros(channels, dtype=object)
    ops, _ = count(
        interpreted(dac_write),
        counted(np.linspace(-1.0, 1.0, channels)),
        np.zeros(channels),
        counted(dac.lsb[:channels], known=True),
        Counted(dac.code_min, known=True),
        Counted(dac.code_max, known=True),
        tau,
        np.zeros(channels),
        np.zeros(channels),
    )
    return TaskCost(ops, channels * io_word_time, f"instrumented dac_write, {channels} channels")
