"""The counting scalar against operation counts worked out by hand."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from mm_drake.compute import costs
from mm_drake.compute.flops import Counted, OpCounts, count, counted, values

finite = st.floats(-10.0, 10.0, allow_nan=False)


def test_matvec_3x3_is_15_flops():
    A = np.arange(2.0, 11.0).reshape(3, 3)  # no 0 or 1 entries (those would be free)
    ops, y = count(lambda: A @ counted([1.0, 2.0, 3.0]))
    assert (ops.mul, ops.add, ops.total()) == (9.0, 6.0, 15.0)
    np.testing.assert_allclose(values(y), A @ [1.0, 2.0, 3.0])


def test_structural_constants_are_free():
    x = counted([1.0, 2.0, 3.0])
    ops, _ = count(lambda: np.eye(3) * x[:, None])
    assert ops.total() == 0.0  # multiplying by known 0 and 1
    ops, _ = count(lambda: 2.0 * x + 0.0)
    assert ops == OpCounts(mul=3.0)


def test_integer_power_by_square_and_multiply():
    ops, _ = count(lambda: Counted(1.5) ** 5)  # x^2, x^4, x^4 * x
    assert ops == OpCounts(mul=3.0)


def test_se3_product_formula_matches_instrumented_count():
    rng = np.random.default_rng(0)
    R1, R2 = counted(rng.normal(size=(3, 3))), counted(rng.normal(size=(3, 3)))
    p1, p2 = counted(rng.normal(size=3)), counted(rng.normal(size=3))
    ops, _ = count(lambda: (R1 @ R2, R1 @ p2 + p1))
    assert ops == costs.SE3_PRODUCT


@settings(max_examples=25, deadline=None)
@given(st.lists(finite, min_size=9, max_size=9))
def test_counted_inverse_and_det_agree_with_numpy(entries):
    a = np.array(entries).reshape(3, 3) + 5.0 * np.eye(3)
    ops, inverse = count(lambda: np.linalg.inv(counted(a)))
    np.testing.assert_allclose(values(inverse), np.linalg.inv(a), rtol=1e-9, atol=1e-12)
    assert ops.div == 3.0  # one reciprocal per pivot
    _, det = count(lambda: np.linalg.det(counted(a)))
    np.testing.assert_allclose(det.value, np.linalg.det(a), rtol=1e-9)


def test_counting_runs_the_impedance_kernels_unchanged():
    """The interpreted force kernel on counting scalars computes the compiled kernel's tau, and
    counts at least the 3x3 products the law writes out."""
    from mm_drake.dynamics.impedance_law import force_group
    from mm_drake.jit import interpreted
    from mm_drake.params import RobotParams
    from mm_drake.systems.impedance_force import ImpedanceForceGroup

    force = ImpedanceForceGroup(RobotParams())
    inputs = costs._representative_impedance_inputs()
    position = force.position_group_system.terms(inputs["micro_sensors"], inputs["macro_state"])
    gains = np.concatenate([[0.5] * 3, [44.0] * 3, [2000.0] * 3])
    names = ("targets", "micro_sensors", "force_reading", "macro_state")

    def run(law, wrap, state):
        tau = state(3)
        law(*force.kernel_arguments(), *(wrap(inputs[n]) for n in names), wrap(position), tau,
            state(3), state(3), wrap(gains), wrap(gains), state(4))  # fmt: skip
        return tau

    expected = run(force_group, np.array, np.zeros)
    ops, tau = count(run, interpreted(force_group), counted, lambda n: np.empty(n, dtype=object))
    np.testing.assert_allclose(values(tau), expected, rtol=1e-12, atol=1e-15)
    assert ops.mul >= 5 * 9 and ops.add >= 5 * 6
    assert np.linalg.inv is not None and not isinstance(np.zeros(2)[0], Counted)
