"""Typed, documented, validated parameters.

Every physical or controller number of the model is a field declared with :func:`param`, which
records its unit, its provenance (a paper section or an assumption with its reason) and the range
it must lie in. :func:`validate` walks a (nested) parameter dataclass and raises a
:class:`ValueError` naming the dotted field path and the allowed range for the first bad value.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

POSITIVE = "positive"
NONNEGATIVE = "nonnegative"
FINITE = "finite"


def param(
    default: Any,
    *,
    unit: str,
    source: str,
    check: str = POSITIVE,
    size: int | None = None,
    upper: float | None = None,
) -> Any:
    """Declares a parameter field.

    Args:
      default: the default value; a list is copied for each instance.
      unit: SI unit of the value ("m", "kg", "N*m/rad", "-" for dimensionless, ...).
      source: provenance, "paper §x.y: ..." or "assumption: ... because ...".
      check: POSITIVE (> 0), NONNEGATIVE (>= 0) or FINITE (any finite value).
      size: for vector fields, the required length.
      upper: optional inclusive upper bound on every element.
    """
    metadata = dict(unit=unit, source=source, check=check, size=size, upper=upper)
    if isinstance(default, list):
        copy = list(default)
        return dataclasses.field(default_factory=lambda: list(copy), metadata=metadata)
    return dataclasses.field(default=default, metadata=metadata)


def _range_text(check: str, upper: float | None, unit: str) -> str:
    lower = {POSITIVE: "(0", NONNEGATIVE: "[0", FINITE: "(-inf"}[check]
    top = f"{upper}]" if upper is not None else "inf)"
    return f"{lower}, {top} {unit}".rstrip()


def _check_value(path: str, value: Any, meta: dict) -> None:
    check, size, upper, unit = meta["check"], meta["size"], meta["upper"], meta["unit"]
    allowed = _range_text(check, upper, unit)
    if size is not None:
        if isinstance(value, str) or not isinstance(value, Sequence | np.ndarray):
            raise ValueError(f"{path}: expected a vector of {size} numbers, got {value!r}")
        if len(value) != size:
            raise ValueError(f"{path}: expected {size} values, got {len(value)} ({list(value)!r})")
        elements = list(value)
    else:
        elements = [value]
    for element in elements:
        if isinstance(element, bool) or not isinstance(element, int | float | np.floating):
            raise ValueError(f"{path}: {element!r} is not a number; allowed range {allowed}")
        if not math.isfinite(element):
            raise ValueError(f"{path} = {value!r}: must be finite, in {allowed}")
        if check == POSITIVE and not element > 0:
            raise ValueError(f"{path} = {value!r}: must be > 0, in {allowed}")
        if check == NONNEGATIVE and not element >= 0:
            raise ValueError(f"{path} = {value!r}: must be >= 0, in {allowed}")
        if upper is not None and element > upper:
            raise ValueError(f"{path} = {value!r}: must be <= {upper}, in {allowed}")


def validate(params: Any, prefix: str = "") -> None:
    """Checks every :func:`param` field of ``params`` (recursively) against its declared range.

    Also calls a dataclass's own ``_validate_extra(prefix)`` if it has one, for cross-field rules.

    Raises:
      ValueError: naming the dotted path of the first offending field and its allowed range.
    """
    if not dataclasses.is_dataclass(params):
        raise TypeError(f"{prefix or 'params'} is not a parameter dataclass")
    for f in dataclasses.fields(params):
        value = getattr(params, f.name)
        path = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(value):
            validate(value, prefix=f"{path}.")
        elif "check" in f.metadata:
            _check_value(path, value, f.metadata)
    extra = getattr(params, "_validate_extra", None)
    if extra is not None:
        extra(prefix)


def provenance(params: Any, prefix: str = "") -> list[tuple[str, Any, str, str]]:
    """Lists (dotted name, value, unit, source) for every parameter, recursively."""
    rows = []
    for f in dataclasses.fields(params):
        value = getattr(params, f.name)
        path = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(value):
            rows.extend(provenance(value, prefix=f"{path}."))
        elif "source" in f.metadata:
            rows.append((path, value, f.metadata["unit"], f.metadata["source"]))
    return rows
