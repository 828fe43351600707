"""Small validation helpers: every check names the field, the value and what to change."""

from __future__ import annotations

import math

from ehss.errors import ParameterError


def finite(name: str, value, unit: str = "") -> float:
    """``value`` as a finite float; a quantity string (``'1 us'``) is converted to the SI
    ``unit`` first (:func:`ehss.core.units.convert`) when the field has one."""
    if isinstance(value, str) and unit:
        from ehss.core.units import convert

        value = convert(value, unit, name)
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(
            f"{name} must be a number, got {value!r}", field=name, value=value
        ) from None
    if not math.isfinite(v):
        raise ParameterError(f"{name} must be finite, got {value!r}", field=name, value=value)
    return v


def positive(name: str, value, unit: str = "") -> float:
    v = finite(name, value, unit)
    if v <= 0.0:
        u = f" {unit}" if unit else ""
        raise ParameterError(
            f"{name} must be > 0{u}, got {value!r}; use a positive value", field=name, value=value
        )
    return v


def nonnegative(name: str, value, unit: str = "") -> float:
    v = finite(name, value, unit)
    if v < 0.0:
        u = f" {unit}" if unit else ""
        raise ParameterError(
            f"{name} must be >= 0{u}, got {value!r}; use zero or a positive value",
            field=name,
            value=value,
        )
    return v


def choice(name: str, value, options) -> str:
    if value not in options:
        raise ParameterError(
            f"{name} must be one of {', '.join(map(repr, options))}; got {value!r}",
            field=name,
            value=value,
        )
    return value
