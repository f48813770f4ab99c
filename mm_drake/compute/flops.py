"""Counting the floating-point operations of the project's own math.

Method: a counting scalar. :class:`Counted` wraps a float; every arithmetic operator and every
numpy math function applied to it (numpy object arrays dispatch ``+ - * /`` to the Python
operators and ``np.sin``, ``np.sqrt`` ... to methods of the same name) adds one operation of
its kind to the active :class:`OpCounts`. The project's functions are then run unchanged on
arrays of ``Counted``, so the count is the work they do as written.

Constants are free where a compiler would fold them: an operation between two known constants
(plain numbers, or ``Counted`` marked ``known``) costs nothing and gives a known constant;
multiplying by a known 0 gives a known 0, multiplying or dividing by a known 1 or adding a known
0 returns the other operand, a negation is free (the C31 folds it into the next add). So
``np.eye(3) * x`` costs 3 multiplies, not 9, as a hand-coded loop on the DSP would. Parameters
(gains, lengths, masses) are known constants but multiplying by them costs a multiply.

Inside :func:`counting` numpy functions that cannot take object arrays are replaced by counted
equivalents (``np.linalg.inv``/``solve`` by Gauss-Jordan / Gaussian elimination with partial
pivoting, ``np.linalg.det`` by the cofactor rule for 3x3 and elimination otherwise,
``np.isfinite`` by one compare per element, ``np.zeros`` by known zeros), and the input
validators of the numpy-era wrappers are not patched: the kernels take flat arrays and the
callers count their validation compares as formulas.

Kernels (``mm_drake.jit``) are counted as ``count(interpreted(kernel), ...)`` with inputs from
:func:`counted` and outputs as object arrays (``np.empty(n, dtype=object)``): the kernel's own
code runs on the counting scalars.
"""

import contextlib
import dataclasses
import functools
import math
from collections.abc import Callable, Iterator

import numpy as np
from numba.core.registry import cpu_target

KINDS = ("add", "mul", "div", "sqrt", "trig", "cmp")
"""Operation kinds: add (add, subtract, abs, floor), mul, div, sqrt, trig (sin, cos, tan, atan, exp,
log, pow with a non-integer exponent), cmp (compare, min, max)."""


@dataclasses.dataclass
class OpCounts:
    """Operation counts by kind (see KINDS)."""

    add: float = 0.0
    mul: float = 0.0
    div: float = 0.0
    sqrt: float = 0.0
    trig: float = 0.0
    cmp: float = 0.0

    def __add__(self, other: "OpCounts") -> "OpCounts":
        return OpCounts(**{k: getattr(self, k) + getattr(other, k) for k in KINDS})

    def scaled(self, factor: float) -> "OpCounts":
        """Every count times ``factor`` (e.g. iterations of a loop)."""
        return OpCounts(**{k: getattr(self, k) * factor for k in KINDS})

    def total(self) -> float:
        """Number of operations, every kind counting 1."""
        return sum(getattr(self, k) for k in KINDS)

    def weighted(self, divide: float, sqrt: float, trig: float, compare: float) -> float:
        """Flop-equivalents: add and mul 1 each, the others at the given weights."""
        return (
            self.add
            + self.mul
            + divide * self.div
            + sqrt * self.sqrt
            + trig * self.trig
            + compare * self.cmp
        )

    def as_dict(self) -> dict[str, float]:
        return {k: getattr(self, k) for k in KINDS}


_ACTIVE: list[OpCounts] = []


def _tally(kind: str, n: float = 1.0) -> None:
    if _ACTIVE:
        counts = _ACTIVE[-1]
        setattr(counts, kind, getattr(counts, kind) + n)


def _value(x) -> float:
    return x.value if isinstance(x, Counted) else x


def _is_known(x) -> bool:
    return not isinstance(x, Counted) or x.known


class Counted:
    """A float that counts the operations done with it (see the module docstring).

    ``known`` marks a compile-time constant (free to combine with other constants)."""

    __slots__ = ("value", "known")

    def __init__(self, value: float, known: bool = False) -> None:
        self.value = float(_value(value))
        self.known = known

    def __repr__(self) -> str:
        return f"Counted({self.value!r}{', known' if self.known else ''})"

    def __float__(self) -> float:
        return self.value

    # Arithmetic -------------------------------------------------------------------------------

    @staticmethod
    def _binary(a, b, kind: str, op: Callable[[float, float], float]) -> "Counted":
        if _is_known(a) and _is_known(b):
            return Counted(op(_value(a), _value(b)), known=True)
        _tally(kind)
        return Counted(op(_value(a), _value(b)))

    def __add__(self, other):
        if isinstance(other, np.ndarray):
            return NotImplemented
        if _is_known(other) and _value(other) == 0.0:
            return self
        if self.known and self.value == 0.0:
            return other if isinstance(other, Counted) else Counted(other, known=True)
        return Counted._binary(self, other, "add", lambda a, b: a + b)

    __radd__ = __add__

    def __sub__(self, other):
        if isinstance(other, np.ndarray):
            return NotImplemented
        if _is_known(other) and _value(other) == 0.0:
            return self
        if self.known and self.value == 0.0:
            return -other if isinstance(other, Counted) else Counted(-other, known=True)
        return Counted._binary(self, other, "add", lambda a, b: a - b)

    def __rsub__(self, other):
        if isinstance(other, np.ndarray):
            return NotImplemented
        return Counted(other, known=True) - self

    def __mul__(self, other):
        if isinstance(other, np.ndarray):
            return NotImplemented
        for a, b in ((self, other), (other, self)):
            if _is_known(a):
                if _value(a) == 0.0:
                    return Counted(0.0, known=True)
                if _value(a) == 1.0:
                    return b if isinstance(b, Counted) else Counted(b, known=True)
                if _value(a) == -1.0:
                    return -b if isinstance(b, Counted) else Counted(-b, known=True)
        return Counted._binary(self, other, "mul", lambda a, b: a * b)

    __rmul__ = __mul__

    def __truediv__(self, other):
        if isinstance(other, np.ndarray):
            return NotImplemented
        if _is_known(other) and _value(other) == 1.0:
            return self
        if self.known and self.value == 0.0:
            return Counted(0.0, known=True)
        return Counted._binary(self, other, "div", lambda a, b: a / b)

    def __rtruediv__(self, other):
        if isinstance(other, np.ndarray):
            return NotImplemented
        return Counted(other, known=True) / self

    def __neg__(self):
        return Counted(-self.value, known=self.known)

    def __pos__(self):
        return self

    def __abs__(self):
        if not self.known:
            _tally("add")
        return Counted(abs(self.value), known=self.known)

    def __pow__(self, exponent):
        if isinstance(exponent, Counted) or not float(exponent).is_integer() or exponent < 0:
            if not (self.known and _is_known(exponent)):
                _tally("trig")
            return Counted(self.value ** _value(exponent), known=self.known)
        n = int(exponent)
        if n == 0:
            return Counted(1.0, known=True)
        if not self.known:
            # Square-and-multiply: floor(log2 n) squarings plus one multiply per extra 1 bit.
            _tally("mul", n.bit_length() - 1 + bin(n).count("1") - 1)
        return Counted(self.value**n, known=self.known)

    def __rpow__(self, base):
        return Counted(base, known=True) ** self

    # Comparisons: one compare each; the result is a plain bool (control flow) --------------

    def _compare(self, other, op: Callable[[float, float], bool]) -> bool:
        if not (self.known and _is_known(other)):
            _tally("cmp")
        return op(self.value, _value(other))

    def __lt__(self, other):
        return self._compare(other, lambda a, b: a < b)

    def __le__(self, other):
        return self._compare(other, lambda a, b: a <= b)

    def __gt__(self, other):
        return self._compare(other, lambda a, b: a > b)

    def __ge__(self, other):
        return self._compare(other, lambda a, b: a >= b)

    def __eq__(self, other):
        return self._compare(other, lambda a, b: a == b)

    def __ne__(self, other):
        return self._compare(other, lambda a, b: a != b)

    __hash__ = None

    # numpy math (object arrays call these methods) ------------------------------------------

    def _unary(self, kind: str, fn: Callable[[float], float]) -> "Counted":
        if not self.known:
            _tally(kind)
        return Counted(fn(self.value), known=self.known)

    def sqrt(self):
        return self._unary("sqrt", math.sqrt)

    def sin(self):
        return self._unary("trig", math.sin)

    def cos(self):
        return self._unary("trig", math.cos)

    def tan(self):
        return self._unary("trig", math.tan)

    def arctan(self):
        return self._unary("trig", math.atan)

    def exp(self):
        return self._unary("trig", math.exp)

    def log(self):
        return self._unary("trig", math.log)

    def arctan2(self, other):
        if not (self.known and _is_known(other)):
            _tally("trig")
        return Counted(math.atan2(self.value, _value(other)), known=self.known and _is_known(other))

    def conjugate(self):
        return self

    def __floor__(self):
        """Rounding down to an integer (numpy's floor on an object calls ``math.floor``): one
        operation of the "add" kind (a float-to-integer conversion on the ALU)."""
        return self._unary("add", math.floor)


def counted(values, known: bool = False) -> np.ndarray:
    """An object array of :class:`Counted` with the shape and values of ``values``."""
    array = np.asarray(values, dtype=float)
    out = np.empty(array.shape, dtype=object)
    for index in np.ndindex(array.shape):
        out[index] = Counted(array[index], known=known)
    return out


def values(array) -> np.ndarray:
    """The float values of an array (or scalar) of :class:`Counted`."""
    return np.vectorize(_value, otypes=[float])(np.asarray(array, dtype=object))


# Counted replacements of numpy functions that refuse object arrays ----------------------------


def _counted_solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Gaussian elimination with partial pivoting (one compare per candidate pivot), one
    reciprocal per pivot and multiplies by it (what a DSP's library would do)."""
    a = np.array(a, dtype=object)
    b = np.array(b, dtype=object)
    vector = b.ndim == 1
    if vector:
        b = b[:, None]
    n = a.shape[0]
    inverse_pivots = []
    for col in range(n):
        pivot = col
        for row in range(col + 1, n):
            if abs(a[row, col]) > abs(a[pivot, col]):
                pivot = row
        if pivot != col:
            a[[col, pivot]] = a[[pivot, col]]
            b[[col, pivot]] = b[[pivot, col]]
        inverse_pivot = 1.0 / a[col, col]
        inverse_pivots.append(inverse_pivot)
        for row in range(col + 1, n):
            factor = a[row, col] * inverse_pivot
            a[row, col + 1 :] = a[row, col + 1 :] - factor * a[col, col + 1 :]
            b[row] = b[row] - factor * b[col]
    x = np.empty(b.shape, dtype=object)
    for row in reversed(range(n)):
        rest = b[row]
        for k in range(row + 1, n):
            rest = rest - a[row, k] * x[k]
        x[row] = rest * inverse_pivots[row]
    return x[:, 0] if vector else x


def _counted_inv(a: np.ndarray) -> np.ndarray:
    n = np.asarray(a).shape[0]
    identity = np.array([[Counted(float(i == j), known=True) for j in range(n)] for i in range(n)])
    return _counted_solve(a, identity)


def _counted_det(a: np.ndarray):
    a = np.asarray(a, dtype=object)
    if a.shape == (3, 3):
        return (
            a[0, 0] * (a[1, 1] * a[2, 2] - a[1, 2] * a[2, 1])
            - a[0, 1] * (a[1, 0] * a[2, 2] - a[1, 2] * a[2, 0])
            + a[0, 2] * (a[1, 0] * a[2, 1] - a[1, 1] * a[2, 0])
        )
    raise ValueError(f"counted det: only 3x3 is implemented, got {a.shape}")


def _object_aware(original: Callable, replacement: Callable) -> Callable:
    def dispatch(*args, **kwargs):
        if any(isinstance(a, np.ndarray) and a.dtype == object for a in args):
            return replacement(*args, **kwargs)
        return original(*args, **kwargs)

    return dispatch


def _counted_isfinite(x):
    array = np.asarray(x)
    if array.dtype != object:
        return _ORIGINAL_ISFINITE(x)
    for element in array.flat:
        if not _is_known(element):
            _tally("cmp")
    return np.vectorize(lambda e: math.isfinite(_value(e)), otypes=[bool])(array)


def _known_zeros(shape, dtype=float, **kwargs):
    if dtype not in (float, None, np.float64):
        return _ORIGINAL_ZEROS(shape, dtype=dtype, **kwargs)
    return counted(_ORIGINAL_ZEROS(shape), known=True)


_ORIGINAL_ISFINITE = np.isfinite
_ORIGINAL_ZEROS = np.zeros


@functools.cache
def _load_numba_target() -> None:
    """Loads numba's CPU target once: numba registers numpy's ufuncs when it first loads (at
    the first compile or cache load of a kernel), which must happen before :func:`counting`
    replaces ``np.isfinite``."""
    cpu_target.target_context.refresh()


@contextlib.contextmanager
def counting() -> Iterator[OpCounts]:
    """Counts the operations done on :class:`Counted` values inside the block.

    Yields the :class:`OpCounts` being filled. Not thread-safe (it patches numpy functions for
    the duration of the block).
    """
    _load_numba_target()
    patches = [
        (np.linalg, "inv", _object_aware(np.linalg.inv, _counted_inv)),
        (np.linalg, "solve", _object_aware(np.linalg.solve, _counted_solve)),
        (np.linalg, "det", _object_aware(np.linalg.det, _counted_det)),
        (np, "isfinite", _counted_isfinite),
        (np, "zeros", _known_zeros),
    ]
    saved = [(owner, name, getattr(owner, name)) for owner, name, _ in patches]
    counts = OpCounts()
    _ACTIVE.append(counts)
    try:
        for owner, name, replacement in patches:
            setattr(owner, name, replacement)
        yield counts
    finally:
        for owner, name, original in saved:
            setattr(owner, name, original)
        _ACTIVE.pop()


def count(function: Callable, *args, **kwargs) -> tuple[OpCounts, object]:
    """Runs ``function(*args, **kwargs)`` inside :func:`counting`; returns (counts, result)."""
    with counting() as counts:
        result = function(*args, **kwargs)
    return OpCounts(**counts.as_dict()), result
