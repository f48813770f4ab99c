"""Kernels: every law of the model written once, compiled for the simulation.

A kernel is a plain Python function on flat float64 arrays and scalars, decorated with
:func:`kernel` (numba's ``njit(cache=True)``). The simulation's LeafSystems call the compiled
dispatcher; everything else that needs the same law calls the same dispatcher (Figure 10, the
tutorials, the tests). The operation counter (``mm_drake.compute.costs``) needs the law in
interpreted Python, to run it on counting scalars: :func:`interpreted` gives the kernel's own
Python function (``dispatcher.py_func``, the same code object) with every kernel it calls
replaced by that kernel's interpreted form, so nested kernels are counted too.

Rules a kernel follows so that both forms run it:

* arguments are float64 arrays (1-D, flat, the layouts of ``mm_drake.layouts``), ints, floats
  and bools; results are written into output arrays passed in (no allocation per call), or
  returned as a scalar or a tuple of scalars;
* elementary functions are numpy's (``np.sqrt``, ``np.sin``, ``np.arctan2``, ...): numba
  compiles them, and on a counting scalar numpy calls the scalar's method of the same name;
* a temporary array is made with ``np.empty_like``/``np.zeros_like`` of an argument, so that it
  holds counting scalars when the kernel is counted.

Set ``NUMBA_DISABLE_JIT=1`` to run every kernel interpreted (for a debugger).

The compiled kernels are cached on disk in a folder named after a fingerprint of the package's
source (every ``.py`` file of mm_drake) and numba's version, below ``$NUMBA_CACHE_DIR`` when that
is set, else ``$XDG_CACHE_HOME/mm_drake/kernels`` (``~/.cache/...``). numba's own cache checks
only the file that defines a kernel, so a kernel would keep a stale copy of a layout offset or
of another module's kernel it calls; with the fingerprint any change to the package's source
starts a fresh cache, and an installed package whose folder is read-only caches too.
"""

from __future__ import annotations

import hashlib
import os
import types
from collections.abc import Callable
from pathlib import Path

import numba
from numba.core.registry import CPUDispatcher


def source_fingerprint() -> str:
    """A digest of every ``.py`` file of the package (paths and contents) and numba's version."""
    package = Path(__file__).resolve().parent
    digest = hashlib.sha256(numba.__version__.encode())
    for path in sorted(package.rglob("*.py")):
        digest.update(path.relative_to(package).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def cache_directory() -> Path:
    """Where the compiled kernels of this source are cached (module docstring)."""
    base = os.environ.get("NUMBA_CACHE_DIR")
    if not base:
        home = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        base = os.path.join(home, "mm_drake", "kernels")
    return Path(base) / source_fingerprint()


numba.config.CACHE_DIR = str(cache_directory())


def kernel(function: Callable) -> Callable:
    """Compiles ``function`` as a kernel (numba ``njit``, cached on disk, IEEE semantics: no
    fast-math, so the compiled and the interpreted forms agree to rounding)."""
    return numba.njit(cache=True)(function)


def is_kernel(function: object) -> bool:
    """Whether ``function`` is a compiled kernel (a numba CPU dispatcher)."""
    return isinstance(function, CPUDispatcher)


def bind(owner: object, attribute: str, function: Callable) -> None:
    """Sets ``owner.<attribute>`` to the kernel ``function``, to be called at a hot call site
    (a system's event or output, thousands of times a simulated second).

    The first call goes through numba's dispatcher, which compiles (or loads) the
    specialisation for the call's argument types; the attribute is then replaced by that
    specialisation's compiled entry point (``function.overloads[types].entry_point``), the very
    machine code the dispatcher would run, without its per-call resolution of the argument
    types: inside a running simulation, with its caches cold after the plant's step, that
    resolution costs 1 to 2 us a call. The call site must pass arguments of the same types at
    every call (the layouts' flat float64 arrays, ints, floats, bools do); the attribute stays
    the dispatcher when the types found no compiled specialisation, and is the plain function
    when the kernels are not compiled (``NUMBA_DISABLE_JIT=1``)."""
    if not is_kernel(function):
        setattr(owner, attribute, function)
        return

    def first_call(*args):
        result = function(*args)
        argument_types = tuple(numba.typeof(argument) for argument in args)
        compiled = function.overloads.get(argument_types)
        setattr(owner, attribute, function if compiled is None else compiled.entry_point)
        return result

    setattr(owner, attribute, first_call)


_INTERPRETED: dict[int, types.FunctionType] = {}


def interpreted(function: Callable) -> types.FunctionType:
    """The kernel ``function`` as interpreted Python: its own ``py_func`` code object, run with
    globals in which every kernel it refers to is itself interpreted (recursively).

    Used by the operation counter, whose counting scalars numba cannot compile. The code object
    is the compiled kernel's (``interpreted(k).__code__ is k.py_func.__code__``): what is counted
    is what runs.
    """
    if not is_kernel(function):
        raise TypeError(f"{function!r} is not a kernel (decorate it with mm_drake.jit.kernel)")
    key = id(function)
    if key in _INTERPRETED:
        return _INTERPRETED[key]
    py_func = function.py_func
    namespace = dict(py_func.__globals__)
    result = types.FunctionType(
        py_func.__code__, namespace, py_func.__name__, py_func.__defaults__, py_func.__closure__
    )
    result.__kwdefaults__ = py_func.__kwdefaults__
    result.__doc__ = py_func.__doc__
    result.__wrapped_kernel__ = function
    _INTERPRETED[key] = result
    for name in py_func.__code__.co_names:
        value = namespace.get(name)
        if is_kernel(value):
            namespace[name] = interpreted(value)
    return result
