"""Cost of the micro's approximate (paper §1.1) versus exact forward kinematics.

Two counts. (1) The tip alone: scalar re-implementations of the two methods (the same formulas
as ``mm_drake.kinematics.micro_approx``, for each number of passes in PASSES, and
``micro_exact``, written for one configuration as a DSP would run them) on a local ``Counted``
number type that tallies every +, -, *, / and every call of sqrt, sin and cos. Constant geometry
(A_k, L_k, r_k, C_k and their products) is precomputed, as on the controller, and not counted;
products with the zero entries of r_k and e_k are skipped, as hand-written code would.
(2) The full evaluation the control law uses (tip, J theta_dot, J, J_dot): the project's own
``evaluate`` run unchanged on ``mm_drake.compute.flops.Counted`` arrays (its rules: known zeros
and ones are free). The times are wall-clock per call of the vectorised numpy functions (tip
for one configuration and per configuration in a batch, evaluate for one configuration) and of
the scalar tip re-implementation; they vary with the machine's load.

Run: ``.venv/bin/python benchmarks/kinematics_cost.py``
"""

from __future__ import annotations

import collections
import json
import math
import timeit

import numpy as np

from mm_drake.compute import flops
from mm_drake.kinematics import micro_approx, micro_exact
from mm_drake.kinematics.micro_geometry import MicroGeometry
from mm_drake.params import MicroParams

COUNTS: collections.Counter = collections.Counter()
PASSES = (1, 2, 3, 4)


class Counted:
    """A float that counts the arithmetic done with it."""

    __slots__ = ("v",)

    def __init__(self, v: float):
        self.v = float(v)

    @staticmethod
    def _value(x):
        return x.v if isinstance(x, Counted) else float(x)

    def _op(self, other, name, f):
        COUNTS[name] += 1
        return Counted(f(self.v, self._value(other)))

    def __add__(self, o):
        return self._op(o, "add", lambda a, b: a + b)

    def __radd__(self, o):
        return self._op(o, "add", lambda a, b: b + a)

    def __sub__(self, o):
        return self._op(o, "add", lambda a, b: a - b)

    def __rsub__(self, o):
        return self._op(o, "add", lambda a, b: b - a)

    def __mul__(self, o):
        return self._op(o, "mul", lambda a, b: a * b)

    def __rmul__(self, o):
        return self._op(o, "mul", lambda a, b: b * a)

    def __truediv__(self, o):
        return self._op(o, "div", lambda a, b: a / b)

    def __rtruediv__(self, o):
        return self._op(o, "div", lambda a, b: b / a)

    def __neg__(self):
        return Counted(-self.v)


def _call(name, f, x):
    COUNTS[name] += 1
    return Counted(f(x.v))


def sqrt(x):
    return _call("sqrt", math.sqrt, x)


def sin(x):
    return _call("sin", math.sin, x)


def cos(x):
    return _call("cos", math.cos, x)


def _nonzero(vector):
    return [(j, float(c)) for j, c in enumerate(vector) if c != 0.0]


def approx_tip(g: MicroGeometry, theta, passes: int = micro_approx.APPROXIMATION_PASSES):
    """Paper §1.1, ``passes`` passes of the link-angle recipe (see micro_approx)."""
    s = [sin(t) for t in theta]
    c = [cos(t) for t in theta]
    first_order = [g.A[j] * s[j] for j in range(3)]
    drop = [g.A[k] - g.A[k] * c[k] for k in range(3)]  # A_k (1 - c_k)
    tip = first_order
    for _ in range(passes):
        new_tip = []
        for k in range(3):
            total = None
            for j in range(3):
                if j == k:
                    continue
                numerator = tip[j] + drop[k] * g.r[k, j] if g.r[k, j] else tip[j]
                sigma = numerator * (1.0 / g.L[k])
                term = 1.0 - sqrt(1.0 - sigma * sigma)
                total = term if total is None else total + term
            new_tip.append(first_order[k] - g.L[k] * total)
        tip = new_tip
    return tip


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _arm_end(g, k, s, c):
    """P_k = C_k + A_k (s e_k + c r_k), skipping the zero entries of e_k, r_k."""
    point = []
    for i in range(3):
        value = Counted(g.pivot[k, i])
        if g.e[k, i]:
            value = value + (g.A[k] * g.e[k, i]) * s
        if g.r[k, i]:
            value = value + (g.A[k] * g.r[k, i]) * c
        point.append(value)
    return point


def exact_tip(g: MicroGeometry, theta):
    """Closed-form trilateration (see micro_exact)."""
    s = [sin(t) for t in theta]
    c = [cos(t) for t in theta]
    P = [_arm_end(g, k, s[k], c[k]) for k in range(3)]
    u = [P[1][i] - P[0][i] for i in range(3)]
    v = [P[2][i] - P[0][i] for i in range(3)]
    uu, vv, uv = _dot(u, u), _dot(v, v), _dot(u, v)
    d1 = (uu + (g.L[0] ** 2 - g.L[1] ** 2)) * 0.5
    d2 = (vv + (g.L[0] ** 2 - g.L[2] ** 2)) * 0.5
    gram = uu * vv - uv * uv
    inv_gram = 1.0 / gram
    a = (vv * d1 - uv * d2) * inv_gram
    b = (uu * d2 - uv * d1) * inv_gram
    w = [a * u[i] + b * v[i] for i in range(3)]
    n = [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]]
    t = sqrt((g.L[0] ** 2 - _dot(w, w)) * inv_gram)
    return [P[0][i] + w[i] + t * n[i] for i in range(3)]


def _count(function, *args):
    COUNTS.clear()
    result = function(*args)
    counts = dict(COUNTS)
    flops = counts.get("add", 0) + counts.get("mul", 0) + counts.get("div", 0)
    return [x.v for x in result], dict(counts, flops_arithmetic=flops)


def _per_call_us(statement, number: int) -> float:
    return min(timeit.repeat(statement, number=number, repeat=5)) / number * 1e6


def _evaluate_counts(function, *args) -> dict:
    """Operation counts of a full ``evaluate`` (tip, J theta_dot, J, J_dot) as the project's
    code runs it on arrays of ``mm_drake.compute.flops.Counted``."""
    ops, _ = flops.count(function, *[flops.counted(a) for a in args])
    counts = ops.as_dict()
    return dict(counts, flops_arithmetic=counts["add"] + counts["mul"] + counts["div"])


def measure(passes: tuple[int, ...] = PASSES) -> dict:
    """FLOP counts and times of the approximate kinematics for each number of passes and of the
    exact kinematics: the tip alone (scalar count) and the full evaluation (tip, J, J_dot)."""
    geometry = MicroGeometry.from_params(MicroParams())
    theta = np.array([0.12, -0.08, 0.1])
    theta_dot = np.array([1.0, -2.0, 0.5])
    counted = [Counted(t) for t in theta]
    batch = np.random.default_rng(0).uniform(-0.2, 0.2, (10000, 3))

    def timings(tip, evaluate, scalar) -> dict:
        return dict(
            tip_single_us=_per_call_us(lambda: tip(theta), 2000),
            tip_batch_us_per_config=_per_call_us(lambda: tip(batch), 20) / len(batch),
            evaluate_single_us=_per_call_us(lambda: evaluate(theta, theta_dot), 1000),
            tip_scalar_python_us=_per_call_us(lambda: scalar(counted), 500),
        )

    results = {}
    for n in passes:
        value, tip_counts = _count(approx_tip, geometry, counted, n)
        np.testing.assert_allclose(value, micro_approx.forward_kinematics(geometry, theta, n))
        kinematics = micro_approx.ApproxMicroKinematics(geometry, n)
        results[f"approx_{n}_pass"] = dict(
            tip=tip_counts,
            evaluate=_evaluate_counts(kinematics.evaluate, theta, theta_dot),
            times=timings(
                kinematics.tip,
                kinematics.evaluate,
                lambda t, n=n: approx_tip(geometry, t, n),
            ),
        )
    value, tip_counts = _count(exact_tip, geometry, counted)
    np.testing.assert_allclose(value, micro_exact.forward_kinematics(geometry, theta))
    exact = micro_exact.ExactMicroKinematics(geometry)
    results["exact"] = dict(
        tip=tip_counts,
        evaluate=_evaluate_counts(exact.evaluate, theta, theta_dot),
        times=timings(exact.tip, exact.evaluate, lambda t: exact_tip(geometry, t)),
    )
    return results


if __name__ == "__main__":
    print(json.dumps(measure(), indent=2))
