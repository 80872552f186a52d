"""Checks of user-supplied numbers; every message names the field and what it must be."""

from __future__ import annotations

import math


class FlexlinkWarning(UserWarning):
    """Input that is accepted but probably wrong; the CLI prints it as one line."""


def _unit(unit: str) -> str:
    return f" ({unit})" if unit else ""


def finite(field: str, value: float, unit: str = "") -> float:
    """``value`` as a float, or ``ValueError`` naming ``field`` if it is not finite."""
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{field} must be a number{_unit(unit)}, got {value!r}") from None
    if not math.isfinite(value):
        raise ValueError(f"{field} must be a finite number{_unit(unit)}, got {value!r}")
    return value


def positive(field: str, value: float, unit: str = "") -> float:
    value = finite(field, value, unit)
    if value <= 0.0:
        raise ValueError(f"{field} must be a positive finite number{_unit(unit)}, got {value!r}")
    return value


def non_negative(field: str, value: float, unit: str = "") -> float:
    value = finite(field, value, unit)
    if value < 0.0:
        raise ValueError(f"{field} must be a non-negative finite number{_unit(unit)}, got {value!r}")
    return value
