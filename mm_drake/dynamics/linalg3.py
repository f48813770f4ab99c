"""3-vector and 3x3 kernels for the per-tick laws (a 3x3 matrix is 9 row-major entries).

Written out entry by entry: on 3 entries numba's loops and numpy's general routines cost more
than the arithmetic, and the operation counter counts exactly these operations.
"""

from __future__ import annotations

from mm_drake.jit import kernel


@kernel
def mat_vec3(M, v, out) -> None:
    """out = M v."""
    v0, v1, v2 = v[0], v[1], v[2]
    for i in range(3):
        out[i] = M[3 * i] * v0 + M[3 * i + 1] * v1 + M[3 * i + 2] * v2


@kernel
def mat_t_vec3(M, v, out) -> None:
    """out = M^T v."""
    v0, v1, v2 = v[0], v[1], v[2]
    for i in range(3):
        out[i] = M[i] * v0 + M[3 + i] * v1 + M[6 + i] * v2


@kernel
def cross3(a, b, out) -> None:
    """out = a x b (``out`` must not be ``a`` or ``b``)."""
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@kernel
def det3(M):
    """det(M) by cofactors of the first row."""
    return (
        M[0] * (M[4] * M[8] - M[5] * M[7])
        + M[1] * (M[5] * M[6] - M[3] * M[8])
        + M[2] * (M[3] * M[7] - M[4] * M[6])
    )


@kernel
def inverse3(M, singular, out) -> bool:
    """out = M^-1 by cofactors, M^-1 = adj(M) / det(M); False (``out`` untouched) when
    |det(M)| <= ``singular`` (0.0: only an exactly singular M, or a NaN determinant)."""
    a, b, c, d, e, f, g, h, i = M[0], M[1], M[2], M[3], M[4], M[5], M[6], M[7], M[8]
    co_a = e * i - f * h
    co_b = f * g - d * i
    co_c = d * h - e * g
    determinant = a * co_a + b * co_b + c * co_c
    if not abs(determinant) > singular:
        return False
    s = 1.0 / determinant
    out[0] = co_a * s
    out[1] = (c * h - b * i) * s
    out[2] = (b * f - c * e) * s
    out[3] = co_b * s
    out[4] = (a * i - c * g) * s
    out[5] = (c * d - a * f) * s
    out[6] = co_c * s
    out[7] = (b * g - a * h) * s
    out[8] = (a * e - b * d) * s
    return True
