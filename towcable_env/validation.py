"""Checks at the door: one way to accept a number, everywhere the project takes one.

A real number of any numeric type is accepted (``int``, ``float``, ``np.float32``,
``np.int64``); strings and booleans are not, whatever they would convert to. Each
check raises ``ValueError`` naming the field and what is allowed.
"""
from __future__ import annotations

import math
import numbers

__all__ = ["real_number", "integer", "real_pair"]


def real_number(value, name: str, *, minimum: float | None = None, maximum: float | None = None,
                above: float | None = None) -> float:
    """``value`` as a finite ``float``; ``minimum``/``maximum`` inclusive, ``above`` exclusive."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise ValueError(f"{name} must be a finite real number{_range_text(minimum, maximum, above)}, got {value!r}")
    value = float(value)
    if (minimum is not None and value < minimum) or (maximum is not None and value > maximum) \
            or (above is not None and value <= above):
        raise ValueError(f"{name} must be a finite real number{_range_text(minimum, maximum, above)}, got {value!r}")
    return value


def integer(value, name: str, *, minimum: int | None = None) -> int:
    """``value`` as an ``int`` (any integer type, not a bool), at least ``minimum``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or (minimum is not None and value < minimum):
        at_least = "" if minimum is None else f" >= {minimum}"
        raise ValueError(f"{name} must be an integer{at_least}, got {value!r}")
    return int(value)


def real_pair(value, name: str, *, minimum: float | None = None, maximum: float | None = None,
              ordered: bool = True) -> tuple[float, float]:
    """``value`` as ``(low, high)``, both finite reals within ``[minimum, maximum]``, ``low <= high`` if ``ordered``."""
    try:
        low, high = value
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a pair (low, high) of real numbers, got {value!r}") from None
    low = real_number(low, f"{name}[0]", minimum=minimum, maximum=maximum)
    high = real_number(high, f"{name}[1]", minimum=minimum, maximum=maximum)
    if ordered and low > high:
        raise ValueError(f"{name} must have low <= high, got {value!r}")
    return low, high


def _range_text(minimum, maximum, above) -> str:
    parts = []
    if above is not None:
        parts.append(f"> {above:g}")
    if minimum is not None:
        parts.append(f">= {minimum:g}")
    if maximum is not None:
        parts.append(f"<= {maximum:g}")
    return (" " + " and ".join(parts)) if parts else ""
