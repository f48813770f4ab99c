"""The one check of a rotation matrix input (R_WM of the macro motion estimate).

``rotation_check`` accepts R (9 row-major entries) when every entry is finite,
max |R^T R - I| <= tolerance and det(R) > 0, and writes the nearest rotation (the orthogonal
polar factor of R, U V^T of its SVD) to ``out``: R itself when max |R^T R - I| is below
``ROTATION_EXACT``, else two Newton steps of the polar iteration

    X_0 = R,   X_(k+1) = (X_k + X_k^-T) / 2,

which converge quadratically to the polar factor: from an error e of R^T R - I the error after
one step is about e^2 / 4, so two steps reach rounding from any accepted R (e <= 1e-6).
"""

from __future__ import annotations

import numpy as np

from mm_drake.dynamics.linalg3 import det3, inverse3
from mm_drake.jit import kernel

ROTATION_TOLERANCE = 1e-6
"""Largest max |R^T R - I| accepted as a rotation (an estimator's rounding is ~1e-15; 1e-6
lets a slightly drifted estimate through, projected)."""
ROTATION_EXACT = 1e-12
"""Below this max |R^T R - I| the input is used as it is (no projection)."""
POLAR_STEPS = 2
"""Newton steps of the polar iteration (module docstring)."""


@kernel
def rotation_check(R, tolerance, out) -> bool:
    """Writes the rotation nearest R to ``out`` and returns True, or returns False (``out``
    untouched) if R is not finite, max |R^T R - I| > ``tolerance`` or det(R) <= 0."""
    for k in range(9):
        if not np.isfinite(R[k]):
            return False
    error = 0.0
    for i in range(3):
        for j in range(i, 3):
            gram = R[i] * R[j] + R[3 + i] * R[3 + j] + R[6 + i] * R[6 + j]
            if i == j:
                gram = gram - 1.0
            error = max(error, abs(gram))
    if not error <= tolerance or not det3(R) > 0.0:
        return False
    for k in range(9):
        out[k] = R[k]
    if error < ROTATION_EXACT:
        return True
    inverse = np.empty_like(out)
    for _ in range(POLAR_STEPS):
        inverse3(out, 0.0, inverse)
        for i in range(3):
            for j in range(3):
                out[3 * i + j] = 0.5 * (out[3 * i + j] + inverse[3 * j + i])
    return True
