"""Cost of the micro's approximate (paper §1.1) versus exact forward kinematics.

Counts: each kernel of ``mm_drake.kinematics.micro_approx`` (for each number of passes in
PASSES) and ``micro_exact`` is run as counted, ``count(interpreted(kernel), ...)`` on
``mm_drake.compute.flops.Counted`` inputs (the kernel's own code; known zeros and ones of the
geometry are free, as in hand-written DSP code): the tip alone, ``tip_rates`` (tip, J theta_dot,
J_dot theta_dot: what the impedance force group needs), ``jacobian`` (tip and J: the position
group) and ``evaluate`` (tip, J theta_dot, J, J_dot). ``flops_arithmetic`` is add + mul + div.

Times: wall clock per call of the compiled kernels, of the validating module function
``evaluate`` for one configuration, and of the tip per configuration of a batch of 10000 (a
Python loop over the kernel); they vary with the machine's load.

Run: ``.venv/bin/python benchmarks/kinematics_cost.py``
"""

from __future__ import annotations

import json
import timeit

import numpy as np

from mm_drake.compute import flops
from mm_drake.jit import interpreted
from mm_drake.kinematics import micro_approx, micro_exact
from mm_drake.kinematics.micro_geometry import MicroGeometry
from mm_drake.params import MicroParams

PASSES = (1, 2, 3, 4)
THETA = np.array([0.12, -0.08, 0.1])
THETA_DOT = np.array([1.0, -2.0, 0.5])


def _objects(*sizes: int) -> list[np.ndarray]:
    return [np.empty(n, dtype=object) for n in sizes]


def _counts(kernel, *args) -> dict:
    """Operation counts of one call of ``kernel`` as counted (theta and theta_dot, the arrays
    of 3 among ``args`` after the geometry, become Counted)."""
    arguments = [
        flops.counted(a) if isinstance(a, np.ndarray) and a.shape == (3,) else a for a in args
    ]
    ops, ok = flops.count(interpreted(kernel), *arguments)
    if not ok:
        raise RuntimeError(f"{kernel.__name__} failed at theta = {THETA.tolist()}")
    counts = ops.as_dict()
    return dict(counts, flops_arithmetic=counts["add"] + counts["mul"] + counts["div"])


def _per_call_us(statement, number: int) -> float:
    statement()
    return min(timeit.repeat(statement, number=number, repeat=5)) / number * 1e6


def _kernel_calls(geometry: MicroGeometry, passes: int | None) -> dict:
    """name -> (kernel, arguments) of the four kernels of one method (passes None: exact)."""
    g, theta, theta_dot = geometry.vector, THETA, THETA_DOT
    if passes is None:
        return dict(
            tip=(micro_exact.exact_tip, (g, theta, *_objects(3))),
            tip_rates=(micro_exact.exact_tip_rates, (g, theta, theta_dot, *_objects(3, 3, 3))),
            jacobian=(micro_exact.exact_jacobian, (g, theta, *_objects(3, 9))),
            evaluate=(micro_exact.exact_evaluate, (g, theta, theta_dot, *_objects(3, 3, 9, 9))),
        )
    return dict(
        tip=(micro_approx.approx_tip, (g, theta, passes, *_objects(3))),
        tip_rates=(
            micro_approx.approx_tip_rates,
            (g, theta, theta_dot, passes, *_objects(3, 3, 3)),
        ),
        jacobian=(micro_approx.approx_jacobian, (g, theta, passes, *_objects(3, 9))),
        evaluate=(
            micro_approx.approx_evaluate,
            (g, theta, theta_dot, passes, *_objects(3, 3, 9, 9)),
        ),
    )


def _compiled_us(kernel, args) -> float:
    floats = [
        np.empty(a.shape) if isinstance(a, np.ndarray) and a.dtype == object else a for a in args
    ]
    return _per_call_us(lambda: kernel(*floats), 20000)


def measure(passes: tuple[int, ...] = PASSES) -> dict:
    """FLOP counts and times of the approximate kinematics for each number of passes and of the
    exact kinematics (module docstring)."""
    geometry = MicroGeometry.from_params(MicroParams())
    batch = np.random.default_rng(0).uniform(-0.2, 0.2, (10000, 3))
    methods = {f"approx_{n}_pass": n for n in passes}
    methods["exact"] = None
    results = {}
    for name, n in methods.items():
        calls = _kernel_calls(geometry, n)
        kinematics = (
            micro_exact.ExactMicroKinematics(geometry)
            if n is None
            else micro_approx.ApproxMicroKinematics(geometry, n)
        )
        results[name] = dict(
            counts={kind: _counts(kernel, *args) for kind, (kernel, args) in calls.items()},
            times=dict(
                **{
                    f"{kind}_kernel_us": _compiled_us(kernel, args)
                    for kind, (kernel, args) in calls.items()
                },
                evaluate_function_us=_per_call_us(
                    lambda k=kinematics: k.evaluate(THETA, THETA_DOT), 2000
                ),
                tip_batch_us_per_config=_per_call_us(lambda k=kinematics: k.tip(batch), 2)
                / len(batch),
            ),
        )
    return results


if __name__ == "__main__":
    print(json.dumps(measure(), indent=2))
