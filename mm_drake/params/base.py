"""Typed, documented, validated parameters.

Every physical or controller number of the model is a field declared with :func:`param`, which
records its unit, its provenance (a paper section or an assumption with its reason) and the range
it must lie in. :func:`validate` walks a (nested) parameter dataclass and raises a
:class:`ValueError` naming the dotted field path and the allowed range for the first bad value.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import math
import types
import typing
from collections.abc import Mapping, Sequence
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


@functools.cache
def field_types(cls: type) -> dict[str, Any]:
    """The resolved type annotation of every field of the dataclass ``cls``."""
    hints = typing.get_type_hints(cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(cls)}


def _type_name(annotation) -> str:
    origin = typing.get_origin(annotation)
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_type_name(arg) for arg in typing.get_args(annotation))
    if annotation is type(None):
        return "null"
    if origin is list:
        (item,) = typing.get_args(annotation)
        return f"a list of ({_type_name(item)})"
    if dataclasses.is_dataclass(annotation):
        return f"a mapping of {annotation.__name__}'s fields"
    return {float: "a number", int: "an integer", str: "a string", bool: "true or false"}.get(
        annotation, getattr(annotation, "__name__", str(annotation))
    )


def _is_number_text(value: str) -> bool:
    try:
        float(value)
    except ValueError:
        return False
    return True


def check_type(path: str, value: Any, annotation: Any, *, data: bool = False) -> None:
    """Checks ``value`` against the type ``annotation`` of the field at ``path``, recursively.

    With ``data`` (plain YAML data), a dataclass is a mapping of its field names (unknown keys
    are refused with a did-you-mean) and a number may be written as text ("1e-3", as YAML 1.1
    reads it); otherwise a dataclass must be an instance. A float field takes any number, an
    int field only integers, and a bool is never a number.

    Raises:
      ValueError: starting with the dotted ``path`` of the first value of the wrong type.
    """
    origin = typing.get_origin(annotation)
    expected = _type_name(annotation)
    if origin in (typing.Union, types.UnionType):
        for arg in typing.get_args(annotation):
            try:
                check_type(path, value, arg, data=data)
            except ValueError:
                continue
            return
        raise ValueError(f"{path}: must be {expected}, got {value!r}")
    if annotation is type(None):
        if value is not None:
            raise ValueError(f"{path}: must be null, got {value!r}")
        return
    if dataclasses.is_dataclass(annotation):
        if not data:
            if not isinstance(value, annotation):
                raise ValueError(f"{path}: must be a {annotation.__name__}, got {value!r}")
            return
        if not isinstance(value, Mapping):
            raise ValueError(f"{path}: must be {expected}, got {value!r}")
        check_data(annotation, value, prefix=f"{path}.")
        return
    if origin is list:
        (item,) = typing.get_args(annotation)
        allowed = (list,) if data else (list, tuple, np.ndarray)
        if not isinstance(value, allowed):
            raise ValueError(f"{path}: must be {expected}, got {value!r}")
        for i, element in enumerate(value):
            check_type(f"{path}[{i}]", element, item, data=data)
        return
    if annotation is float:
        if isinstance(value, bool) or not (
            isinstance(value, int | float | np.integer | np.floating)
            or (data and isinstance(value, str) and _is_number_text(value))
        ):
            raise ValueError(f"{path}: must be a number, got {value!r}")
    elif annotation is int:
        if isinstance(value, bool) or not isinstance(value, int | np.integer):
            raise ValueError(f"{path}: must be an integer, got {value!r}")
    elif annotation is bool:
        if not isinstance(value, bool | np.bool_):
            raise ValueError(f"{path}: must be true or false, got {value!r}")
    elif annotation is str:
        if not isinstance(value, str):
            raise ValueError(f"{path}: must be a string (quote it in YAML), got {value!r}")


def unknown_key_message(path: str, key: Any, allowed: Sequence[str]) -> str:
    """'<path>: unknown key; did you mean 'x'? allowed: ...' for a key not among ``allowed``."""
    close = difflib.get_close_matches(str(key), list(allowed), n=1, cutoff=0.6)
    hint = f"did you mean {close[0]!r}? " if close else ""
    return f"{path}: unknown key; {hint}allowed: {', '.join(allowed)}"


def check_data(cls: type, data: Mapping, prefix: str = "") -> None:
    """Checks plain data (a YAML mapping) against the dataclass ``cls``: every key must be one
    of its fields (an unknown key is named by its full dotted path, with the nearest field
    name) and every value of the field's type (see :func:`check_type`), recursively.

    Raises:
      ValueError: starting with the dotted path of the first unknown key or mistyped value.
    """
    fields = field_types(cls)
    for key, value in data.items():
        if key not in fields:
            raise ValueError(unknown_key_message(f"{prefix}{key}", key, list(fields)))
        check_type(f"{prefix}{key}", value, fields[key], data=True)


def validate(params: Any, prefix: str = "") -> None:
    """Checks every field of ``params`` (recursively) against its type and every :func:`param`
    field against its declared range; dataclasses in lists are validated too.

    Also calls a dataclass's own ``_validate_extra(prefix)`` if it has one, for cross-field rules.

    Raises:
      TypeError: if ``params`` is not a dataclass instance.
      ValueError: naming the dotted path of the first offending field and its allowed range.
    """
    if not dataclasses.is_dataclass(params) or isinstance(params, type):
        raise TypeError(
            f"{prefix.rstrip('.') or 'params'}: must be a parameter dataclass, got {params!r}"
        )
    annotations = field_types(type(params))
    for f in dataclasses.fields(params):
        value = getattr(params, f.name)
        path = f"{prefix}{f.name}"
        check_type(path, value, annotations[f.name])
        if dataclasses.is_dataclass(value):
            validate(value, prefix=f"{path}.")
        elif "check" in f.metadata:
            _check_value(path, value, f.metadata)
        elif isinstance(value, list):
            for i, item in enumerate(value):
                if dataclasses.is_dataclass(item):
                    validate(item, prefix=f"{path}[{i}].")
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
