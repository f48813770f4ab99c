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
ROTATION_PROJECTION = OpCounts(add=27.0 * 9.0 + 18.0, mul=27.0 * 12.0 + 27.0, cmp=9.0, sqrt=3.0)
"""``impedance._rotation_or_none``'s SVD of a 3x3 R and U V^T: Golub-Reinsch SVD with U and V,
4 m^2 n + 8 m n^2 + 9 n^3 = 21 n^3 = 567 flops for m = n = 3 (Golub & Van Loan, Matrix
Computations, 4th ed., Fig. 8.6.1), split here into 324 mul + 243 add, 3 square roots for the
rotations' norms and 9 compares for the convergence tests; then U V^T (27 mul + 18 add)."""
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


# --- the impedance law (mm_drake.systems.impedance) --------------------------------------------


def _representative_impedance_inputs():
    from mm_drake.systems.impedance import macro_state_vector

    theta = np.array([0.02, -0.03, 0.01])
    macro = macro_state_vector(
        x_a=[0.6, 0.0, 0.4],
        xd_a=[0.02, 0.01, -0.01],
        xdd_a=[0.1, -0.1, 0.05],
        omega_WM=[0.01, 0.02, 0.03],
        omegadot_WM=[0.1, 0.2, -0.1],
    )
    signals = dict(
        x_eq=np.array([0.6, 0.0, 0.39]),
        xd_eq=np.array([0.05, 0.0, 0.0]),
        xdd_eq=np.array([0.1, 0.0, 0.0]),
        theta=theta,
        theta_dot=np.array([0.1, -0.2, 0.05]),
        macro_state=macro,
    )
    return signals, np.eye(3), np.array([1.0, -2.0, 10.0])


def impedance_position_cost(controller) -> TaskCost:
    """The position group (``ImpedanceController.position_update``): the R_WM check and
    projection (formulas), then ``_position_terms`` instrumented (J, det, J^-1, M(theta),
    K_F theta - J^T M_T R^T g)."""
    signals, R_WM, _ = _representative_impedance_inputs()
    ops, _ = count(controller._position_terms, counted(signals["theta"]), counted(R_WM))
    ops = ops + ROTATION_CHECK + ROTATION_PROJECTION + _validation(3 + 9)
    return TaskCost(ops, 0.0, "instrumented _position_terms + formulas (R check, SVD)")


def impedance_force_cost(controller) -> TaskCost:
    """The force group (``ImpedanceController.force_update``): the gain filter g + a (g_in - g)
    and the gain checks (instrumented), ``_impedance_torque`` instrumented, and R_WM's check
    and projection (formulas) charged to every update: the code checks R_WM once per estimator
    sample (``_rotation`` remembers the last input) and the tick that meets a new sample is the
    worst case, which response-time analysis needs; on its own unit the force group cannot
    reuse the position group's check. Amortised over the 4 force ticks of an estimator sample
    the load would be lower by 3/4 of this check."""
    from mm_drake.systems.impedance import MACRO_STATE_SIZE

    signals, R_WM, f_tip = _representative_impedance_inputs()
    gains = np.concatenate(
        [controller.params.mass, controller.params.damping, controller.params.stiffness]
    )
    position = controller._position_terms(signals["theta"], R_WM)
    law, _ = count(
        controller._impedance_torque,
        {name: counted(value) for name, value in signals.items()},
        counted(R_WM),
        counted(f_tip),
        counted(gains),
        counted(position),
    )
    alpha = controller._gain_alpha
    requested = counted(gains * 1.01)
    held = counted(gains)

    def gain_filter():
        valid = bool(np.all(np.isfinite(requested))) and all(g > 0.0 for g in requested)
        return valid, held + alpha * (requested - held)

    gain_ops, _ = count(gain_filter)
    inputs = 9 + 3 + 3 + MACRO_STATE_SIZE + 10
    ops = (
        law
        + gain_ops
        + ROTATION_CHECK
        + ROTATION_PROJECTION
        + _validation(inputs)
        + OpCounts(cmp=3.0 + 3.0)
    )
    return TaskCost(ops, 0.0, "instrumented _impedance_torque and gain filter + formulas")


# --- the macro side ---------------------------------------------------------------------------


def joint_servo_cost(servo) -> TaskCost:
    """``JointServos.control_law`` instrumented (PID, clip, anti-windup)."""
    q = np.array([0.1, -0.4, 0.8, 0.0, 0.3])
    ops, _ = count(
        servo.control_law,
        counted(q + 1e-3),
        counted(np.full(5, 0.01)),
        counted(q),
        counted(np.full(5, 0.02)),
        counted(np.full(5, 1e-4)),
    )
    return TaskCost(ops, 0.0, "instrumented JointServos.control_law")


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
    """``MacroTrajectoryGenerator._update``: input checks (formula), X_R = x_a + R x_i, the QP
    vectors ``qp_vectors`` and the warm start ``warm_start`` (instrumented), OSQP at its
    iteration cap ``max_iterations`` (:func:`osqp_iteration_flops` each, plus
    :func:`osqp_check_flops` every ``CHECK_TERMINATION`` iterations and at the last; adaptive
    rho is off, so no refactorisation), the move projection ``_project`` and the state update
    (instrumented)."""
    from mm_drake.systems.macro_trajectory import CHECK_TERMINATION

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

    x_i, x_a = counted([1e-3, -2e-3, 5e-4]), counted([0.6, 0.0, 0.4])
    rotation = counted(np.eye(3))
    p0, v0 = counted([0.6, 0.0, 0.4]), counted([0.01, 0.0, 0.0])
    xd_eq, xdd_eq = counted([0.05, 0.0, 0.0]), counted([0.1, 0.0, 0.0])

    def vectors_and_move():
        x_r = x_a + rotation @ x_i
        q, _, _ = generator.qp_vectors(p0, v0, x_r, xd_eq, xdd_eq)
        generator.warm_start(q, v0)
        a0, v1, _ = generator._project(counted([0.1, -0.1, 0.05]), v0)
        return p0 + generator.period * v0 + 0.5 * generator.period**2 * a0, v1

    around, _ = count(vectors_and_move)
    ops = around + solver + ROTATION_CHECK + _validation(21)
    method = (
        f"instrumented qp_vectors/warm_start/_project + OSQP formula x {iterations} iterations "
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
    """The closed-form update (``MacroKinematics.ik_closed_form`` and
    ``joint_rates_closed_form``) instrumented at the pose FK(q): the eight branches, the
    wrap/limit check and nearest-branch choice, the joint rates; plus o_d's normalisation
    (norm: 3 mul, 2 add, 1 sqrt; 1 reciprocal and 3 mul) and the 9 finiteness compares
    (formula). The work does not depend on the pose except at the singularities (cheaper)."""
    from mm_drake.kinematics.macro import (
        closed_form_branches,
        closed_form_rates,
        nearest_branch,
    )

    x_a, rotation = kinematics.fk(q)
    geometry = kinematics.puma

    def update():
        target, axis, near = counted(x_a), counted(rotation[:, 2]), counted(q)
        branches, _ = closed_form_branches(geometry, target, axis, near)
        q_d, _ = nearest_branch(branches, near, kinematics.lower, kinematics.upper)
        return closed_form_rates(geometry, np.array(q_d, dtype=object), counted([0.1, 0.0, 0.0]))

    ops, _ = count(update)
    ops = ops + OpCounts(mul=6.0, add=2.0, sqrt=1.0, div=1.0) + _validation(9)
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


def macro_state_cost() -> TaskCost:
    """``MacroKinematics.motion``: Pinocchio's position, velocity and acceleration passes
    (formula) and the R', R'' products with ``skew`` (instrumented)."""
    from mm_drake.kinematics.macro import skew

    omega, omega_dot = counted([0.1, 0.2, 0.3]), counted([0.3, 0.2, 0.1])
    rotation = counted(np.eye(3) * 0.5 + 0.1)

    def products():
        return skew(omega) @ rotation, (skew(omega_dot) + skew(omega) @ skew(omega)) @ rotation

    skews, _ = count(products)
    return TaskCost(pinocchio_motion_flops(5) + skews, 0.0, "formula (Pinocchio) + instrumented")


def planner_cost(planner, period: float) -> TaskCost:
    """``TrajectoryPlanner.sample`` instrumented at every planner instant of its scenario; the
    worst instant is used."""
    from mm_drake.compute.flops import Counted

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
    from mm_drake.hardware.strain_gauge_adc import SENSED_ROWS, gauge_matrix, gauge_reading
    from mm_drake.jit import interpreted
    from mm_drake.layouts import FORCE_READING, GAUGE_CODES, GAUGE_CODES_COUNTS
    from mm_drake.params.hardware import GAUGE_CHANNELS, StrainGaugeParams

    if channels != GAUGE_CHANNELS:
        raise ValueError(f"adc_read_cost: channels = {channels}: the gauges have {GAUGE_CHANNELS}")
    params = StrainGaugeParams()
    gauge = gauge_matrix(params)
    calibration = np.linalg.inv(gauge[:, SENSED_ROWS]).ravel()
    codes = np.ones(GAUGE_CODES.size, dtype=object)
    codes[GAUGE_CODES_COUNTS : GAUGE_CODES_COUNTS + channels] = counted(
        [120.0, -340.0, 56.0, 800.0, -20.0]
    )
    reading = np.zeros(FORCE_READING.size, dtype=object)
    lsb = params.full_scale / 2.0 ** (params.adc_bits - 1)
    ops, _ = count(
        interpreted(gauge_reading),
        counted(lsb, known=True),
        Counted(-2048.0, known=True),
        Counted(2047.0, known=True),
        counted(calibration, known=True),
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
    from mm_drake.hardware.dac_amplifier import dac_write
    from mm_drake.jit import interpreted

    tau = np.zeros(channels, dtype=object)
    ops, _ = count(
        interpreted(dac_write),
        counted(np.linspace(-1.0, 1.0, channels)),
        np.zeros(channels),
        counted(np.full(channels, 1.0e-3), known=True),
        Counted(-2048.0, known=True),
        Counted(2047.0, known=True),
        tau,
        np.zeros(channels),
        np.zeros(channels),
    )
    return TaskCost(ops, channels * io_word_time, f"instrumented dac_write, {channels} channels")
