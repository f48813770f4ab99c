"""Small 3-vector helpers for the per-tick code of the systems (numpy's general versions cost
tens of microseconds a call, which adds up at kilohertz rates). The ``*_floats`` and
``*vec3`` helpers take and return Python sequences of floats (a 3x3 matrix as 3 rows): no numpy
call at all, for code that runs entirely in floats."""

import numpy as np


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b for two 3-vectors (np.cross costs ~35 us a call here; this ~2 us)."""
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def cross3_floats(a, b) -> list[float]:
    """a x b for two sequences of 3 floats."""
    a0, a1, a2 = a
    b0, b1, b2 = b
    return [a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0]


def mat_vec3(rows, v) -> list[float]:
    """M v for M given as 3 rows of 3 floats and v 3 floats (each sum from the left)."""
    v0, v1, v2 = v
    return [row[0] * v0 + row[1] * v1 + row[2] * v2 for row in rows]


def mat_t_vec3(rows, v) -> list[float]:
    """M^T v for M given as 3 rows of 3 floats and v 3 floats."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = rows
    v0, v1, v2 = v
    return [
        m00 * v0 + m10 * v1 + m20 * v2,
        m01 * v0 + m11 * v1 + m21 * v2,
        m02 * v0 + m12 * v1 + m22 * v2,
    ]
