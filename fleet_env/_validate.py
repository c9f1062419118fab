"""Small argument checks shared by the modules: each error names the parameter."""

from __future__ import annotations

import math

import numpy as np


class UsageError(ValueError):
    """Bad input from the user of a command (a name, an option, a missing file), found before any work
    starts: the command line prints it as one line and exits with 2; other errors keep their traceback."""


def positive(name: str, value) -> float:
    """``value`` as a float, or ValueError naming ``name`` unless it is finite and > 0."""
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a positive number, got {value!r}") from None
    if not math.isfinite(value) or value <= 0.0:
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return value


def non_negative(name: str, value) -> float:
    """``value`` as a float, or ValueError naming ``name`` unless it is finite and >= 0."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
    value = float(value)
    if not math.isfinite(value) or value < 0.0:
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
    return value


def integer(name: str, value, minimum: int | None = None) -> int:
    """``value`` as an int (Python or numpy integers alike; never a bool), or ValueError naming ``name``
    unless it is an integer >= ``minimum``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be an integer{'' if minimum is None else f' >= {minimum}'}, got {value!r}")
    value = int(value)
    if minimum is not None and value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return value


def boolean(name: str, value) -> bool:
    """``value`` as a bool (Python or numpy), or ValueError naming ``name`` (a string such as "False" is
    not a boolean)."""
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be True or False, got {value!r}")
    return bool(value)


def point(name: str, value) -> tuple[float, float]:
    """``value`` as a finite (x, y) pair, or ValueError naming ``name``."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        arr = np.zeros(0)
    if arr.shape != (2,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be a finite (x, y) pair, got {value!r}")
    return float(arr[0]), float(arr[1])


def all_finite(a: np.ndarray) -> bool:
    """True if every entry of the (small) array ``a`` is finite. One sum: it is finite unless an entry is
    NaN or infinite, or finite entries overflow (then the element-wise test decides)."""
    return math.isfinite(sum(a.ravel().tolist())) or bool(np.isfinite(a).all())


def finite_floats(values: list) -> bool:
    """True if every entry of the list of numbers ``values`` is finite (one sum, as :func:`all_finite`);
    False for anything that is not a list of numbers."""
    try:
        total = sum(values)
    except TypeError:
        return False
    return math.isfinite(total) or all(math.isfinite(x) for x in values)
