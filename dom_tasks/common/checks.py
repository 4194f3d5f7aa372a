"""Option checks shared by every layer (the task options, trial and study settings, the collection): each invalid
value raises a ValueError naming the option, the value and what is allowed (``num_points must be a positive
integer, got 0``). Booleans are not numbers here; numpy scalars are."""

from __future__ import annotations

import math
import numbers
from typing import Any


def require(name: str, value: Any, valid: bool, allowed: str, owner: str | None = None) -> None:
    """ValueError ``"{name} must be {allowed}, got {value!r}"`` (prefixed ``"{owner}: "`` when given) unless
    ``valid``."""
    if not valid:
        raise ValueError(f"{owner + ': ' if owner else ''}{name} must be {allowed}, got {value!r}")


def require_integer(name: str, value: Any, minimum: int, owner: str | None = None) -> None:
    """:func:`require` that ``value`` is an integer >= ``minimum`` (``"{name} must be an integer >= {minimum},
    got {value!r}"``)."""
    require(name, value, is_integer(value) and value >= minimum, f"an integer >= {minimum}", owner)


def is_real(value: Any) -> bool:
    """Whether ``value`` is a real number (int, float, numpy scalar; not a bool)."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def is_integer(value: Any) -> bool:
    """Whether ``value`` is an integer (int, numpy integer; not a bool)."""
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def is_positive(value: Any) -> bool:
    """Whether ``value`` is a finite real number > 0."""
    return is_real(value) and math.isfinite(value) and value > 0


def is_finite(value: Any) -> bool:
    """Whether ``value`` is a finite real number."""
    return is_real(value) and math.isfinite(value)
