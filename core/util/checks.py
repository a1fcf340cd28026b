"""Checking one value a reader got from a file, with a message that names where it is.

Every reader (constraint sets, cameras, sessions, keypoint files, ...) refuses a bad
value with its area's error type (:mod:`core.errors`) and a message of one readable
line: ``"{where}: expected a number, got 'abc'"``. The rules and the wording live
here once; ``where`` is the caller's ("constraints[3]: point2d c4: field 'sigma'",
"camera field 'fx'"), ``error`` its error type.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

#: Longest value quoted in a message (``repr`` cut with ``...``).
SHORT = 60


def short(value: Any, n: int = SHORT) -> str:
    """``repr(value)`` cut to ``n`` characters: a message about a 10 MB string or a
    list of a million numbers must stay one readable line."""
    r = repr(value)
    return r if len(r) <= n else r[: n - 3] + "..."


def is_number(v: Any) -> bool:
    """A real number as JSON or numpy gives it (``True`` / ``False`` are not)."""
    return not isinstance(v, (bool, np.bool_)) and isinstance(v, (int, float, np.number))


def number(
    value: Any, where: str, error: type[Exception], *, strings: bool = True, what: str = "a number"
) -> float:
    """``value`` as a float (a bool is refused; a numeric string such as ``"0.5"`` is
    taken unless ``strings`` is False); else ``error`` naming ``where``. NaN and
    infinity pass: :func:`finite` and :func:`positive` refuse them."""
    if isinstance(value, (bool, np.bool_)) or not strings and isinstance(value, (str, bytes)):
        raise error(f"{where}: expected {what}, got {short(value)}")
    try:
        return float(value)
    except (TypeError, ValueError, OverflowError):
        raise error(f"{where}: expected {what}, got {short(value)}") from None


def finite(value: Any, where: str, error: type[Exception], *, strings: bool = True) -> float:
    """A finite number (see :func:`number`)."""
    v = number(value, where, error, strings=strings)
    if not math.isfinite(v):
        raise error(f"{where}: must be finite, got {short(value)}")
    return v


def positive(value: Any, where: str, error: type[Exception], *, strings: bool = True) -> float:
    """A finite number > 0 (see :func:`number`): a sigma, a focal length, a distance."""
    v = number(value, where, error, strings=strings)
    if not math.isfinite(v) or v <= 0:
        raise error(f"{where}: must be positive and finite, got {short(value)}")
    return v


def nonnegative(value: Any, where: str, error: type[Exception], bound: float = math.inf) -> float:
    """A finite number in [0, ``bound``] (see :func:`number`): a weight, a distance."""
    v = number(value, where, error)
    if not math.isfinite(v) or v < 0:
        raise error(f"{where}: must be >= 0 and finite, got {short(value)}")
    if v > bound:
        raise error(f"{where}: must be at most {bound:g}, got {short(value)}")
    return v
