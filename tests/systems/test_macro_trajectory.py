"""Tests of the macro trajectory generator (mm_drake.systems.macro_trajectory)."""

import dataclasses

import numpy as np
import pytest
import scipy.linalg
from hypothesis import example, given, settings
from hypothesis import strategies as st
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem

from mm_drake.layouts import MACRO_STATE, MACRO_TARGET, PLANNER_TARGETS
from mm_drake.params.macro_control import MacroTrajectoryParams
from mm_drake.params.robot import MicroParams
from mm_drake.systems.macro_trajectory import MacroTrajectoryGenerator

PARAMS = MacroTrajectoryParams()
H = PARAMS.period
IDENTITY = np.eye(3).ravel()


def _fix(dut, context, x_i, x_a, xd_eq=(0, 0, 0), xdd_eq=(0, 0, 0), R_WM=IDENTITY):
    dut.GetInputPort("x_i").FixValue(context, np.asarray(x_i, dtype=float))
    dut.GetInputPort("macro_state").FixValue(context, MACRO_STATE.pack(x_a=x_a, R_WM=R_WM))
    dut.GetInputPort("targets").FixValue(context, PLANNER_TARGETS.pack(xd_eq=xd_eq, xdd_eq=xdd_eq))


def _set_desired(dut, context, p0, v0):
    context.SetDiscreteState(0, MACRO_TARGET.pack(x_ad=p0, xd_ad=v0))


def _groups(update):
    """x_ad, xd_ad, xdd_ad, limit_active, fault of a discrete update, in that order."""
    target = MACRO_TARGET.unpack(update.get_vector(0).get_value())
    rest = [update.get_vector(k).get_value() for k in (1, 2, 3)]
    return [target["x_ad"], target["xd_ad"], *rest]


def test_structure():
    dut = MacroTrajectoryGenerator(np.zeros(3))
    inputs = {dut.get_input_port(i).get_name(): dut.get_input_port(i).size() for i in range(3)}
    assert inputs == {"x_i": 3, "macro_state": 24, "targets": 18}
    outputs = {
        dut.get_output_port(i).get_name(): dut.get_output_port(i).size()
        for i in range(dut.num_output_ports())
    }
    assert outputs == {
        "macro_target": 6,
        "xdd_ad": 3,
        "limit_active": 2,
        "fault": 1,
        "x_ad": 3,
        "xd_ad": 3,
    }
    assert dut.num_discrete_state_groups() == 4
    assert not dut.HasAnyDirectFeedthrough()
    context = dut.CreateDefaultContext()
    np.testing.assert_array_equal(dut.GetOutputPort("x_ad").Eval(context), np.zeros(3))


def _horizon_least_squares(p0, v0, x_r, xd0, xdd0):
    """The unconstrained horizon problem of one axis, built by rolling the double integrator
    forward with numpy and solved by least squares (independent of the system's matrices)."""
    n = PARAMS.horizon
    a_mat = np.array([[1.0, H], [0.0, 1.0]])
    b_mat = np.array([0.5 * H**2, H])
    q = np.diag([PARAMS.weight_offset, PARAMS.weight_velocity])
    r = PARAMS.weight_effort
    s = scipy.linalg.solve_discrete_are(a_mat, b_mat[:, None], q, np.array([[r]]))
    # Error state e_k = (p_k - T_k, v_k - Td_k) obeys e_k+1 = A e_k + B (a_k - Xdd_0).
    rows, rhs = [], []
    for k in range(1, n + 1):
        weight = scipy.linalg.sqrtm(s if k == n else q).real
        free = np.linalg.matrix_power(a_mat, k) @ np.array([p0 - x_r, v0 - xd0])
        forced = np.zeros((2, n))
        for j in range(k):
            forced[:, j] = np.linalg.matrix_power(a_mat, k - 1 - j) @ b_mat
        rows.append(weight @ forced)
        rhs.append(-weight @ free)
    rows.append(np.sqrt(r) * np.eye(n))
    rhs.append(np.zeros(n))
    u, *_ = np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)
    return u + xdd0, s


def test_limits_inactive_matches_least_squares_and_lq():
    dut = MacroTrajectoryGenerator(np.zeros(3))
    p0 = np.array([0.50, -0.10, 0.30])
    v0 = np.array([0.05, 0.0, -0.02])
    x_r = p0 + np.array([0.002, -0.001, 0.0005])
    xd0 = np.array([0.06, 0.01, -0.02])
    xdd0 = np.array([0.1, 0.0, -0.05])
    a = dut.solve(p0, v0, x_r, xd0, xdd0)
    for axis in range(3):
        expected, s = _horizon_least_squares(p0[axis], v0[axis], x_r[axis], xd0[axis], xdd0[axis])
        np.testing.assert_allclose(a[axis], expected, atol=1e-6)
        # First move = infinite-horizon discrete LQ law, gain from the Riccati solution.
        b = np.array([[0.5 * H**2], [H]])
        gain = np.linalg.solve(PARAMS.weight_effort + b.T @ s @ b, b.T @ s @ [[1, H], [0, 1]])
        e0 = np.array([p0[axis] - x_r[axis], v0[axis] - xd0[axis]])
        assert a[axis, 0] == pytest.approx(xdd0[axis] - (gain @ e0)[0], abs=1e-6)


def test_step_update_by_hand():
    """The discrete update integrates the first move: the known-answer case of a small offset
    (no limit active), the first move from the LQ law."""
    dut = MacroTrajectoryGenerator(np.zeros(3))
    context = dut.CreateDefaultContext()
    p0, v0 = np.array([0.5, 0.0, 0.3]), np.array([0.01, -0.02, 0.0])
    x_a = np.array([0.499, 0.0, 0.3])  # the macro lags its desired tip by 1 mm
    x_i = np.array([0.001, 0.002, -0.001])
    _set_desired(dut, context, p0, v0)
    _fix(dut, context, x_i, x_a)
    update = dut.EvalUniquePeriodicDiscreteUpdate(context)
    a0 = dut.solve(p0, v0, x_a + x_i, np.zeros(3), np.zeros(3))[:, 0]
    np.testing.assert_allclose(_groups(update)[2], a0, atol=1e-12)
    np.testing.assert_allclose(_groups(update)[1], v0 + H * a0, atol=1e-12)
    np.testing.assert_allclose(_groups(update)[0], p0 + H * v0 + 0.5 * H**2 * a0, atol=1e-12)
    np.testing.assert_array_equal(_groups(update)[3], [0.0, 0.0])
    assert _groups(update)[4][0] == 0.0


def test_rotation_maps_the_offset_into_world():
    """X_R = x_a + R x_i: a micro offset along x_M with M turned 90 deg about z_W is a tool
    offset along y_W, so the macro accelerates along +y_W only."""
    dut = MacroTrajectoryGenerator(np.zeros(3))
    context = dut.CreateDefaultContext()
    rotation = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    _fix(dut, context, [0.001, 0.0, 0.0], [0.0, 0.0, 0.0], R_WM=rotation.ravel())
    a0 = _groups(dut.EvalUniquePeriodicDiscreteUpdate(context))[2]
    assert a0[1] > 0.01
    assert a0[0] == pytest.approx(0.0, abs=1e-8)
    assert a0[2] == pytest.approx(0.0, abs=1e-8)


def test_large_offset_saturates_acceleration_exactly():
    dut = MacroTrajectoryGenerator(np.zeros(3))
    context = dut.CreateDefaultContext()
    # The macro lags 3 cm behind its desired tip and the micro is out by 2 cm: 5 cm in all.
    _fix(dut, context, [0.02, -0.02, 0.0], [0.03, -0.03, 0.0])
    update = dut.EvalUniquePeriodicDiscreteUpdate(context)
    a0 = _groups(update)[2]
    assert a0[0] == PARAMS.acceleration_limit
    assert a0[1] == -PARAMS.acceleration_limit
    assert a0[2] == pytest.approx(0.0, abs=1e-8)
    np.testing.assert_array_equal(_groups(update)[3], [1.0, 0.0])


def test_velocity_limit_holds_exactly_and_is_reported():
    dut = MacroTrajectoryGenerator(np.zeros(3))
    context = dut.CreateDefaultContext()
    v0 = np.array([PARAMS.velocity_limit - 0.001, 0.0, 0.0])
    _set_desired(dut, context, np.zeros(3), v0)
    _fix(dut, context, [0.02, 0.0, 0.0], np.zeros(3), xd_eq=[0.5, 0.0, 0.0])
    update = dut.EvalUniquePeriodicDiscreteUpdate(context)
    v1 = _groups(update)[1]
    assert v1[0] <= PARAMS.velocity_limit
    assert v1[0] == pytest.approx(PARAMS.velocity_limit, abs=1e-12)
    assert _groups(update)[3][1] == 1.0


finite = st.floats(-1.0, 1.0, allow_nan=False)
vec3 = st.lists(finite, min_size=3, max_size=3).map(np.array)


@settings(max_examples=40, deadline=None)
@given(v_fraction=vec3, offset=vec3, xd_eq=vec3, xdd_eq=vec3)
def test_limits_never_violated(v_fraction, offset, xd_eq, xdd_eq):
    dut = MacroTrajectoryGenerator(np.zeros(3))
    context = dut.CreateDefaultContext()
    v0 = v_fraction * PARAMS.velocity_limit
    _set_desired(dut, context, np.zeros(3), v0)
    _fix(dut, context, 0.05 * offset, np.zeros(3), xd_eq=2 * xd_eq, xdd_eq=10 * xdd_eq)
    update = dut.EvalUniquePeriodicDiscreteUpdate(context)
    assert np.all(np.abs(_groups(update)[2]) <= PARAMS.acceleration_limit)
    assert np.all(np.abs(_groups(update)[1]) <= PARAMS.velocity_limit)


@pytest.mark.parametrize(
    "port, layout, field",
    [
        ("x_i", None, None),
        ("macro_state", MACRO_STATE, "R_WM"),
        ("macro_state", MACRO_STATE, "x_a"),
        ("targets", PLANNER_TARGETS, "xd_eq"),
        ("targets", PLANNER_TARGETS, "xdd_eq"),
    ],
)
def test_nan_input_is_a_fault_and_brakes(port, layout, field):
    dut = MacroTrajectoryGenerator(np.zeros(3))
    context = dut.CreateDefaultContext()
    v0 = np.array([0.3, -0.001, 0.0])
    _set_desired(dut, context, np.zeros(3), v0)
    _fix(dut, context, [0.01, 0.0, 0.0], np.zeros(3))
    bad = np.array(dut.GetInputPort(port).Eval(context), dtype=float)
    bad[0 if layout is None else layout.offset(field)] = np.nan
    dut.GetInputPort(port).FixValue(context, bad)
    update = dut.EvalUniquePeriodicDiscreteUpdate(context)
    a0 = _groups(update)[2]
    # Brake: the largest deceleration allowed, or exactly to rest within one period.
    np.testing.assert_allclose(a0, [-PARAMS.acceleration_limit, 0.001 / H, 0.0])
    assert _groups(update)[4][0] == 1.0
    for group in _groups(update):
        assert np.all(np.isfinite(group))


@pytest.mark.parametrize(
    "matrix",
    [2.0 * np.eye(3), np.diag([1.0, 1.0, -1.0]), -np.eye(3)],
    ids=["scaled", "reflection", "inversion"],
)
def test_non_rotation_is_a_fault(matrix):
    """A scaled matrix and the two orthogonal matrices of determinant -1 (a mirror, the point
    inversion) are refused; only a proper rotation drives the macro."""
    dut = MacroTrajectoryGenerator(np.zeros(3))
    context = dut.CreateDefaultContext()
    _fix(dut, context, [0.01, 0.0, 0.0], np.zeros(3), R_WM=matrix.ravel())
    assert _groups(dut.EvalUniquePeriodicDiscreteUpdate(context))[4][0] == 1.0


@pytest.mark.parametrize(
    "field, bad",
    [
        ("period", 0.0),
        ("horizon", 0),
        ("horizon", 2.5),
        ("velocity_limit", -0.5),
        ("acceleration_limit", float("nan")),
        ("weight_effort", 0.0),
        ("max_iterations", 0),
        ("max_iterations", 2.5),
    ],
)
def test_bad_parameters_rejected(field, bad):
    with pytest.raises(ValueError, match=f"trajectory.{field}"):
        MacroTrajectoryGenerator(np.zeros(3), dataclasses.replace(PARAMS, **{field: bad}))


def test_bad_initial_position_rejected():
    with pytest.raises(ValueError, match="x_ad0"):
        MacroTrajectoryGenerator(np.array([0.0, np.nan, 0.0]))
    with pytest.raises(ValueError, match="x_ad0"):
        MacroTrajectoryGenerator(np.zeros(2))


class _MacroAndMicro(LeafSystem):
    """Test plant: the macro tip is a double integrator per axis that its servo drives with
    x_a'' = xdd_ad + w^2 (x_ad - x_a) + 2 zeta w (xd_ad - xd_a) (an 8 Hz, zeta = 0.9 servo,
    explicit Euler at 1 ms); the micro holds the tool at X_0 (ideal impedance in free space),
    so the micro offset is x_i = X_0 - x_a with R = I. X_0 moves 0.3 m along x at 0.2 m/s,
    starting at 0.2 s, with acceleration ``acceleration`` (inf: a velocity step)."""

    STEP = 1e-3

    def __init__(self, acceleration):
        super().__init__()
        self.acceleration = acceleration
        self._x_ad = self.DeclareVectorInputPort("x_ad", 3)
        self._xd_ad = self.DeclareVectorInputPort("xd_ad", 3)
        self._xdd_ad = self.DeclareVectorInputPort("xdd_ad", 3)
        self._state = self.DeclareDiscreteState(6)
        self.DeclarePeriodicDiscreteUpdateEvent(self.STEP, 0.0, self._update)
        self.DeclareVectorOutputPort("macro_state", MACRO_STATE.size, self._calc_macro_state)
        self.DeclareVectorOutputPort("x_i", 3, self._calc_x_i)
        self.DeclareVectorOutputPort("targets", PLANNER_TARGETS.size, self._calc_targets)

    def stop_time(self):
        return 0.2 + 0.3 / 0.2 + (0.2 / self.acceleration if np.isfinite(self.acceleration) else 0)

    def x0(self, context):
        """X_0 and its derivatives at the context's time (a trapezoidal velocity profile)."""
        v, acc = 0.2, self.acceleration
        ramp = v / acc
        cruise = 0.3 / v - ramp
        s = context.get_time() - 0.2
        if s <= 0.0:
            x, xd, xdd = 0.0, 0.0, 0.0
        elif s < ramp:
            x, xd, xdd = 0.5 * acc * s**2, acc * s, acc
        elif s < ramp + cruise:
            x, xd, xdd = 0.5 * v * ramp + v * (s - ramp), v, 0.0
        elif s < 2 * ramp + cruise:
            r = 2 * ramp + cruise - s
            x, xd, xdd = 0.3 - 0.5 * acc * r**2, acc * r, -acc
        else:
            x, xd, xdd = 0.3, 0.0, 0.0
        return np.array([x, 0, 0]), np.array([xd, 0, 0]), np.array([xdd, 0, 0])

    def _update(self, context, discrete_state):
        x = context.get_discrete_state(self._state).get_value()
        x_a, v_a = x[:3], x[3:]
        w, zeta = 2 * np.pi * 8.0, 0.9
        accel = (
            self._xdd_ad.Eval(context)
            + w**2 * (self._x_ad.Eval(context) - x_a)
            + 2 * zeta * w * (self._xd_ad.Eval(context) - v_a)
        )
        v_next = v_a + self.STEP * accel
        discrete_state.get_mutable_vector(self._state).SetFromVector(
            np.concatenate([x_a + self.STEP * v_next, v_next])
        )

    def _calc_macro_state(self, context, output: BasicVector):
        x_a = context.get_discrete_state(self._state).get_value()[:3]
        output.SetFromVector(MACRO_STATE.pack(x_a=x_a, R_WM=IDENTITY))

    def _calc_targets(self, context, output: BasicVector):
        _, xd_eq, xdd_eq = self.x0(context)
        output.SetFromVector(PLANNER_TARGETS.pack(xd_eq=xd_eq, xdd_eq=xdd_eq))

    def _calc_x_i(self, context, output: BasicVector):
        x_a = context.get_discrete_state(self._state).get_value()[:3]
        output.SetFromVector(self.x0(context)[0] - x_a)


@pytest.mark.parametrize("acceleration", [1.0, np.inf])
def test_closed_loop_centring(acceleration):
    """Centring works: the offset stays inside half the micro workspace and returns
    within 1 mm of the centre in under 1 s after X_0 stops; the limits are never violated."""
    builder = DiagramBuilder()
    dut = builder.AddSystem(MacroTrajectoryGenerator(np.zeros(3)))
    plant = builder.AddSystem(_MacroAndMicro(acceleration))
    for name in ("x_ad", "xd_ad", "xdd_ad"):
        builder.Connect(dut.GetOutputPort(name), plant.GetInputPort(name))
    for name in ("macro_state", "x_i", "targets"):
        builder.Connect(plant.GetOutputPort(name), dut.GetInputPort(name))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    dut_context = dut.GetMyContextFromRoot(context)
    plant_context = plant.GetMyContextFromRoot(context)
    stop = plant.stop_time()
    times, offsets, speeds, accels = [], [], [], []
    t = 0.0
    while t < stop + 1.5:
        t += 0.005
        simulator.AdvanceTo(t)
        times.append(t)
        offsets.append(np.linalg.norm(plant.GetOutputPort("x_i").Eval(plant_context)))
        speeds.append(np.max(np.abs(dut.GetOutputPort("xd_ad").Eval(dut_context))))
        accels.append(np.max(np.abs(dut.GetOutputPort("xdd_ad").Eval(dut_context))))
    times, offsets = np.array(times), np.array(offsets)
    assert offsets.max() < MicroParams().workspace_half_width / 2
    assert np.max(speeds) <= PARAMS.velocity_limit
    assert np.max(accels) <= PARAMS.acceleration_limit
    late = times[offsets > 1e-3]
    settle = max(late.max() - stop, 0.0) if late.size else 0.0
    assert settle < 1.0
    assert offsets[times > stop + 1.0].max() < 1e-3


def test_update_is_a_function_of_inputs_and_state_only():
    """The OSQP workspace is a cache: the same tick after an unrelated saturated solve gives
    bit-identical results."""
    dut = MacroTrajectoryGenerator(np.zeros(3))
    context = dut.CreateDefaultContext()
    _set_desired(dut, context, np.zeros(3), [0.3, -0.2, 0.1])
    _fix(dut, context, [0.03, -0.01, 0.02], np.zeros(3), xd_eq=[0.4, 0.0, -0.3])
    first = [v.copy() for v in _update_values(dut, context)]
    dut.solve(np.zeros(3), -0.4 * np.ones(3), np.full(3, -0.05), np.zeros(3), np.full(3, -3.0))
    again = _update_values(dut, context)
    for a, b in zip(first, again, strict=True):
        np.testing.assert_array_equal(a, b)


def _update_values(dut, context):
    update = dut.EvalUniquePeriodicDiscreteUpdate(context)
    return [group.copy() for group in _groups(update)]


CONVERGED = MacroTrajectoryGenerator(
    np.zeros(3), dataclasses.replace(PARAMS, max_iterations=100000, solver_tolerance=1e-11)
)


@settings(max_examples=40, deadline=None)
@given(v_fraction=vec3, offset=vec3, xd_eq=vec3, xdd_eq=vec3)
@example(
    v_fraction=np.array([0.0, 0.96875, 0.0]),
    offset=np.array([0.0, 1.0, 0.0]),
    xd_eq=np.array([0.0, 1.0, 0.0]),
    xdd_eq=np.zeros(3),
)
@example(
    v_fraction=np.array([0.0, 0.0, 0.90625]),
    offset=np.array([0.0, 0.0, 1.0]),
    xd_eq=np.array([0.0, 0.0, 1.0]),
    xdd_eq=np.array([0.0, 0.0, 1.0]),
)
def test_iteration_cap_costs_little_optimality(v_fraction, offset, xd_eq, xdd_eq):
    """At most ``max_iterations`` iterations; the applied (projected) first move within
    0.1 m/s^2 (5 % of the acceleration limit) of the converged QP's, also when limits are
    active. The cap's cost has no analytic bound: the worst cases hypothesis found (the
    examples above, limits active near the speed limit) are 0.0209 and 0.0522 m/s^2 (1.0 and
    2.6 %); the 1 % once claimed here does not hold."""
    dut = MacroTrajectoryGenerator(np.zeros(3))
    v0 = v_fraction * PARAMS.velocity_limit
    data = (np.zeros(3), v0, 0.05 * offset, 0.4 * xd_eq, 3.0 * xdd_eq)
    result = dut.solve_qp(*data)
    assert result.iterations <= PARAMS.max_iterations
    capped, _, _ = dut.project(result.x.reshape(3, -1)[:, 0], v0)
    converged, _, _ = CONVERGED.project(CONVERGED.solve(*data)[:, 0], v0)
    np.testing.assert_allclose(capped, converged, atol=0.1)


def test_without_active_limits_the_warm_start_is_the_answer():
    """A small offset: OSQP stops at its first termination check (iteration 25) on the
    unconstrained optimum, built independently by least squares, to 1e-9 m/s^2."""
    dut = MacroTrajectoryGenerator(np.zeros(3))
    p0, v0 = np.zeros(3), np.array([0.01, 0.0, -0.02])
    x_r, xd0, xdd0 = np.array([1e-3, -2e-3, 5e-4]), np.array([0.05, 0.0, 0.0]), np.zeros(3)
    result = dut.solve_qp(p0, v0, x_r, xd0, xdd0)
    assert result.iterations == 25
    for axis in range(3):
        expected, _ = _horizon_least_squares(p0[axis], v0[axis], x_r[axis], xd0[axis], 0.0)
        np.testing.assert_allclose(result.x.reshape(3, -1)[axis], expected, atol=1e-9)
