"""Small 3-vector helpers for the per-tick code of the systems (numpy's general versions cost
tens of microseconds a call, which adds up at kilohertz rates)."""

import numpy as np


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b for two 3-vectors (np.cross costs ~35 us a call here; this ~2 us)."""
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )
