"""Cost of the micro's approximate (paper §1.1) versus exact forward kinematics.

FLOPs are counted by running scalar re-implementations of the two methods (the same formulas as
``mm_drake.kinematics.micro_approx`` and ``micro_exact``, written for one configuration as a
DSP would run them) on a ``Counted`` number type that tallies every +, -, *, / and every call
of sqrt, sin and cos. Constant geometry (A_k, L_k, r_k, C_k and their products) is
precomputed, as on the controller, and not counted; products with the zero entries of r_k and
e_k are skipped, as hand-written code would. The times are wall-clock per call of the
vectorised numpy functions, for one configuration and per configuration in a batch.

Run: ``.venv/bin/python benchmarks/kinematics_cost.py``
"""

from __future__ import annotations

import collections
import json
import math
import timeit

import numpy as np

from mm_drake.kinematics import micro_approx, micro_exact
from mm_drake.kinematics.micro_geometry import MicroGeometry
from mm_drake.params import MicroParams

COUNTS: collections.Counter = collections.Counter()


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


def approx_tip(g: MicroGeometry, theta):
    """Paper §1.1, one pass (see micro_approx)."""
    s = [sin(t) for t in theta]
    c = [cos(t) for t in theta]
    first_order = [g.A[j] * s[j] for j in range(3)]
    tip = []
    for k in range(3):
        drop = g.A[k] - g.A[k] * c[k]  # A_k (1 - c_k)
        total = None
        for j in range(3):
            if j == k:
                continue
            numerator = first_order[j] + drop * g.r[k, j] if g.r[k, j] else first_order[j]
            sigma = numerator * (1.0 / g.L[k])
            term = 1.0 - sqrt(1.0 - sigma * sigma)
            total = term if total is None else total + term
        tip.append(first_order[k] - g.L[k] * total)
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


def measure() -> dict:
    """FLOP counts and times of the two forward kinematics (tip only)."""
    geometry = MicroGeometry.from_params(MicroParams())
    theta = np.array([0.12, -0.08, 0.1])
    counted = [Counted(t) for t in theta]
    approx_value, approx_counts = _count(approx_tip, geometry, counted)
    exact_value, exact_counts = _count(exact_tip, geometry, counted)
    np.testing.assert_allclose(approx_value, micro_approx.forward_kinematics(geometry, theta))
    np.testing.assert_allclose(exact_value, micro_exact.forward_kinematics(geometry, theta))

    def per_call(statement, number):
        return min(timeit.repeat(statement, number=number, repeat=5)) / number

    batch = np.random.default_rng(0).uniform(-0.2, 0.2, (10000, 3))
    times = dict(
        approx_single_us=per_call(lambda: micro_approx.forward_kinematics(geometry, theta), 2000)
        * 1e6,
        exact_single_us=per_call(lambda: micro_exact.forward_kinematics(geometry, theta), 2000)
        * 1e6,
        approx_batch_us_per_config=per_call(
            lambda: micro_approx.forward_kinematics(geometry, batch), 20
        )
        / len(batch)
        * 1e6,
        exact_batch_us_per_config=per_call(
            lambda: micro_exact.forward_kinematics(geometry, batch), 20
        )
        / len(batch)
        * 1e6,
        approx_scalar_python_us=per_call(lambda: approx_tip(geometry, counted), 500) * 1e6,
        exact_scalar_python_us=per_call(lambda: exact_tip(geometry, counted), 500) * 1e6,
    )
    return dict(approx=approx_counts, exact=exact_counts, times=times)


if __name__ == "__main__":
    print(json.dumps(measure(), indent=2))
