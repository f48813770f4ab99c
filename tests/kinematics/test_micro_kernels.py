"""The micro kinematics kernels as the control laws and the operation counter use them."""

from __future__ import annotations

import numba
import numpy as np
import pytest

from mm_drake.compute.flops import count, counted, counting, values
from mm_drake.jit import interpreted, is_kernel
from mm_drake.kinematics import micro_approx, micro_exact, micro_geometry, micro_ik, micro_kinds
from mm_drake.kinematics.micro_geometry import MicroGeometry
from mm_drake.layouts import MICRO_GEOMETRY
from mm_drake.params import MicroParams

GEOMETRY = MicroGeometry.from_params(MicroParams())
THETA = np.array([0.12, -0.08, 0.1])
THETA_DOT = np.array([1.0, -2.0, 0.5])
MODULES = (micro_geometry, micro_exact, micro_approx, micro_ik, micro_kinds)


def test_the_geometry_vector_follows_its_layout():
    fields = MICRO_GEOMETRY.unpack(GEOMETRY.vector)
    for name in ("A", "L", "e", "r", "axis", "pivot"):
        np.testing.assert_array_equal(fields[name], np.ravel(getattr(GEOMETRY, name)))


@pytest.mark.parametrize(
    "k", [value for module in MODULES for value in vars(module).values() if is_kernel(value)]
)
def test_the_counted_form_is_the_compiled_kernels_code(k):
    assert interpreted(k).__code__ is k.py_func.__code__


def _objects(*sizes):
    return [np.empty(n, dtype=object) for n in sizes]


@pytest.mark.parametrize("passes", [1, 4])
def test_approx_kernels_count_on_counted_arrays(passes):
    g = GEOMETRY.vector
    outputs = _objects(3, 3, 3)
    ops, ok = count(
        interpreted(micro_approx.approx_tip_rates),
        g,
        counted(THETA),
        counted(THETA_DOT),
        passes,
        *outputs,
    )
    assert ok
    compiled = np.empty((3, 3))
    assert micro_approx.approx_tip_rates(g, THETA, THETA_DOT, passes, *compiled)
    np.testing.assert_allclose([values(o) for o in outputs], compiled, rtol=1e-15, atol=1e-18)
    # per pass 6 square roots, each guarded by a compare, and 6 divides; sin, cos once
    assert (ops.sqrt, ops.cmp, ops.div, ops.trig) == (6 * passes, 6 * passes, 6 * passes, 6)
    jacobian_ops, ok = count(
        interpreted(micro_approx.approx_jacobian), g, counted(THETA), passes, *_objects(3, 9)
    )
    assert ok and jacobian_ops.sqrt == 6 * passes and jacobian_ops.div == 6 * passes
    # J theta_dot and J_dot theta_dot need more work than J alone, less than J and J_dot
    evaluate_ops, _ = count(
        interpreted(micro_approx.approx_evaluate),
        g,
        counted(THETA),
        counted(THETA_DOT),
        passes,
        *_objects(3, 3, 9, 9),
    )
    assert jacobian_ops.total() < ops.total() < evaluate_ops.total()


def test_exact_kernels_count_on_counted_arrays():
    g = GEOMETRY.vector
    outputs = _objects(3, 3, 3)
    ops, ok = count(
        interpreted(micro_exact.exact_tip_rates), g, counted(THETA), counted(THETA_DOT), *outputs
    )
    assert ok
    state = micro_exact.evaluate(GEOMETRY, THETA, THETA_DOT)
    np.testing.assert_allclose(values(outputs[1]), state.tip_dot, rtol=1e-14)
    np.testing.assert_allclose(values(outputs[2]), state.J_dot @ THETA_DOT, rtol=1e-13)
    # one square root (the trilateration), two reciprocals (Gram and det D), sin and cos once
    assert (ops.sqrt, ops.div, ops.trig) == (1, 2, 6)
    jacobian_ops, ok = count(
        interpreted(micro_exact.exact_jacobian), g, counted(THETA), *_objects(3, 9)
    )
    assert ok and jacobian_ops.total() < ops.total()


@pytest.mark.parametrize("form", ["compiled", "interpreted"])
@pytest.mark.parametrize(
    "theta", [np.full(3, 1.5), np.array([np.nan, 0.0, 0.0]), np.array([0.0, np.inf, 0.0])]
)
def test_kernels_report_a_failure_instead_of_raising(form, theta):
    # theta = 1.5 rad: a link sine beyond 1 for the approximation, the spheres still meet;
    # non-finite theta fails both
    g, out = GEOMETRY.vector, np.empty((4, 9))

    def run(k, *args):
        if form == "compiled":
            return k(*args)
        with np.errstate(invalid="ignore"):  # numpy's warning for sin(inf), interpreted only
            return interpreted(k)(*args)

    finite = bool(np.all(np.isfinite(theta)))
    for passes in (1, 4):
        assert not run(micro_approx.approx_tip, g, theta, passes, out[0, :3])
        assert not run(micro_approx.approx_tip_rates, g, theta, THETA_DOT, passes, *out[:3, :3])
        assert not run(micro_approx.approx_jacobian, g, theta, passes, out[0, :3], out[1])
    assert run(micro_exact.exact_tip_rates, g, theta, THETA_DOT, *out[:3, :3]) == finite
    assert run(micro_exact.exact_jacobian, g, theta, out[0, :3], out[1]) == finite
    assert not run(micro_exact.exact_tip_rates, g, np.full(3, -1.5), THETA_DOT, *out[:3, :3])


@pytest.mark.parametrize(
    ("kind", "direct"),
    [
        (micro_kinds.APPROX, micro_approx.ApproxMicroKinematics(GEOMETRY, 3)),
        (micro_kinds.EXACT, micro_exact.ExactMicroKinematics(GEOMETRY)),
    ],
)
def test_kind_dispatch(kind, direct):
    out = np.empty((3, 3))
    assert micro_kinds.tip_rates(kind, GEOMETRY.vector, THETA, THETA_DOT, 3, *out)
    np.testing.assert_array_equal(out, direct.tip_rates(THETA, THETA_DOT))
    tip, J = np.empty(3), np.empty(9)
    assert micro_kinds.jacobian(kind, GEOMETRY.vector, THETA, 3, tip, J)
    np.testing.assert_array_equal(J.reshape(3, 3), direct.jacobian(THETA))
    np.testing.assert_array_equal(tip, direct.tip(THETA))
    assert not micro_kinds.tip_rates(2, GEOMETRY.vector, THETA, THETA_DOT, 3, *out)
    assert not micro_kinds.jacobian(-1, GEOMETRY.vector, THETA, 3, tip, J)


@pytest.mark.parametrize("kind", [micro_kinds.APPROX, micro_kinds.EXACT])
def test_counting_through_the_dispatch_counts_the_chosen_kernel(kind):
    g, theta, theta_dot = GEOMETRY.vector, counted(THETA), counted(THETA_DOT)
    dispatched, _ = count(
        interpreted(micro_kinds.tip_rates), kind, g, theta, theta_dot, 4, *_objects(3, 3, 3)
    )
    if kind == micro_kinds.APPROX:
        direct, _ = count(
            interpreted(micro_approx.approx_tip_rates), g, theta, theta_dot, 4, *_objects(3, 3, 3)
        )
    else:
        direct, _ = count(
            interpreted(micro_exact.exact_tip_rates), g, theta, theta_dot, *_objects(3, 3, 3)
        )
    assert dispatched == direct


def test_kind_names():
    assert micro_kinds.kind_of("approx") == micro_kinds.APPROX
    assert micro_kinds.kind_of("exact") == micro_kinds.EXACT
    with pytest.raises(ValueError, match="kinematics"):
        micro_kinds.kind_of("paper")


def test_kernels_compile_and_run_while_the_counter_counts():
    # the operation counter replaces np.zeros and np.isfinite while it counts; a kernel first
    # compiled then (its first call inside a cost computation) must not depend on them
    g = GEOMETRY.vector
    calls = [
        (micro_approx.approx_tip_rates, (g, THETA, THETA_DOT, 4, *np.empty((3, 3)))),
        (
            micro_approx.approx_evaluate,
            (g, THETA, THETA_DOT, 4, *np.empty((2, 3)), *np.empty((2, 9))),
        ),
        (micro_approx.approx_jacobian, (g, THETA, 4, np.empty(3), np.empty(9))),
        (micro_exact.exact_tip_rates, (g, THETA, THETA_DOT, *np.empty((3, 3)))),
        (micro_exact.exact_evaluate, (g, THETA, THETA_DOT, *np.empty((2, 3)), *np.empty((2, 9)))),
        (micro_kinds.tip_rates, (micro_kinds.EXACT, g, THETA, THETA_DOT, 4, *np.empty((3, 3)))),
        (micro_ik.micro_ik, (g, np.zeros(3), np.empty(3))),
    ]
    with counting():
        geometry = MicroGeometry.from_params(MicroParams())
        assert geometry.vector.dtype == np.float64
        for k, args in calls:
            assert numba.njit(k.py_func)(*args)
