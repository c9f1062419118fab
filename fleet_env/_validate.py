"""Argument checks shared by the modules; each error names the parameter.

Configuration fields are declared once, with their type and range: ``n_beams: int = declared(32, int, 1,
1024)`` puts a :class:`Bound` in the field's metadata, the class's ``__post_init__`` calls
:func:`check_declared` first (which checks and coerces every declared field; only cross-field checks stay
hand-written), :func:`declared_fields` walks the declarations (nested sections included) for tests and
docs, and :func:`documented` appends the ranges to the class docstring.

The rules of a :class:`Bound`: a bool is never a number and a string never a number; a float is not an
integer (``1e8`` for an integer field is rejected); NaN and infinities are rejected; an int for a float field
is converted, numpy scalars become Python ones, lists and arrays for tuple fields become tuples.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import numpy as np


class UsageError(ValueError):
    """Bad input from the user of a command (a name, an option, a missing file), found before any work
    starts: the command line prints it as one line and exits with 2; other errors keep their traceback."""


_KINDS = (float, int, bool, str, tuple)
_REAL = (int, float, np.integer, np.floating)


def _fmt(x: float) -> str:
    """A bound for a message: 1000, 0.001, 1.5708, 1e9."""
    if float(x).is_integer() and abs(x) < 1e6:
        return str(int(x))
    if 1e-3 <= abs(x) < 1e6:
        return f"{x:.6g}"
    mantissa, exponent = f"{x:.6e}".split("e")
    return f"{mantissa.rstrip('0').rstrip('.')}e{int(exponent)}"


@dataclass(frozen=True)
class Bound:
    """The type and range of a value.

    Attributes:
        kind: ``float``, ``int``, ``bool``, ``str`` or ``tuple``.
        low, high: the range of a number (None: unbounded on that side, though always finite); of a tuple:
            see ``item``.
        open_low, open_high: whether ``low`` / ``high`` themselves are excluded.
        optional: None is allowed too.
        item: a tuple's items' bound; ``size`` (min, max) its length.
        choices: the allowed strings (empty: any string).
        unit: the unit, for messages and docs ("m", "s", ...).
        note: a hint added to the message.
    """

    kind: type
    low: float | None = None
    high: float | None = None
    open_low: bool = False
    open_high: bool = False
    optional: bool = False
    item: Bound | None = None
    size: tuple[int, int] = (0, 0)
    choices: tuple[str, ...] = ()
    unit: str = ""
    note: str = ""

    def __post_init__(self) -> None:
        if self.kind not in _KINDS:
            raise TypeError(f"Bound.kind must be one of {[k.__name__ for k in _KINDS]}, got {self.kind!r}")
        if self.kind is tuple and self.item is None:
            raise TypeError("a tuple Bound needs an item Bound")

    def describe(self) -> str:
        """The allowed values in words: "an integer in [1, 1024]", "a number in (0, 1000] [m]"."""
        unit = f" [{self.unit}]" if self.unit and self.kind is not tuple else ""
        if self.kind is bool:
            text = "True or False"
        elif self.kind is str:
            text = f"one of {list(self.choices)}" if self.choices else "a string"
        elif self.kind is tuple:
            lo, hi = self.size
            count = f"{lo}" if lo == hi else f"{lo} to {hi}"
            text = f"a tuple of {count} items, each {self.item.describe()}"
        elif self.low is not None and self.low == self.high:
            text = _fmt(self.low) + unit
        else:
            text = ("an integer" if self.kind is int else "a number") + self._interval() + unit
        return text + (", or None" if self.optional else "") + (f" ({self.note})" if self.note else "")

    def _interval(self) -> str:
        if self.low is None and self.high is None:
            return " (finite)" if self.kind is float else ""
        lo = "-inf" if self.low is None else _fmt(self.low)
        hi = "inf" if self.high is None else _fmt(self.high)
        return f" in {'(' if self.open_low or self.low is None else '['}{lo}, {hi}{')' if self.open_high or self.high is None else ']'}"

    def error(self, name: str, value) -> ValueError:
        shown = repr(value)
        if len(shown) > 120:
            shown = shown[:100] + "..."
        return ValueError(f"{name} must be {self.describe()}, got {shown}")

    def check(self, name: str, value):
        """``value`` coerced (an int to a float for a float field, numpy scalars to Python, a list to a
        tuple), or ValueError naming ``name`` and the allowed values."""
        if value is None:
            if self.optional:
                return None
            raise self.error(name, value)
        out = self._coerce(value)
        if out is None:
            raise self.error(name, value)
        return out

    def _coerce(self, value):
        """The value as stored, or None if it is not allowed."""
        kind = self.kind
        if kind is bool:
            return bool(value) if isinstance(value, (bool, np.bool_)) else None
        if kind is str:
            ok = isinstance(value, str) and (not self.choices or value in self.choices)
            return str(value) if ok else None
        if kind is tuple:
            return self._coerce_tuple(value)
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, _REAL):
            return None
        if kind is int:
            if not isinstance(value, (int, np.integer)):
                return None
            value = int(value)
        else:
            try:
                value = float(value)
            except OverflowError:  # an int beyond the floats
                return None
            if not math.isfinite(value):
                return None
        if self.low is not None and (value < self.low or (self.open_low and value == self.low)):
            return None
        if self.high is not None and (value > self.high or (self.open_high and value == self.high)):
            return None
        return value

    def _coerce_tuple(self, value):
        if isinstance(value, np.ndarray):
            value = value.tolist() if value.ndim else None
        if not isinstance(value, (tuple, list)) or not self.size[0] <= len(value) <= self.size[1]:
            return None
        items = tuple(self.item._coerce(v) for v in value)
        return None if any(v is None for v in items) else items


def declared(default, kind: type | Bound, low: float | None = None, high: float | None = None, **options) -> dataclasses.Field:
    """A dataclass field with its :class:`Bound` (``kind``, ``low``, ``high`` and ``options`` as the
    Bound's, or ``kind`` a Bound itself) in the field's metadata; the default must lie inside."""
    bound = kind if isinstance(kind, Bound) else Bound(kind, low, high, **options)
    default = bound.check("the default", default)
    return dataclasses.field(default=default, metadata={"bound": bound})


def required(kind: type, low: float | None = None, high: float | None = None, **options) -> dataclasses.Field:
    """A dataclass field without a default, with its :class:`Bound` (as :func:`declared`)."""
    return dataclasses.field(metadata={"bound": Bound(kind, low, high, **options)})


def section(cls, factory=None) -> dataclasses.Field:
    """A dataclass field holding a nested config section of class ``cls`` (default ``factory()``, else
    ``cls()``); :func:`check_declared` checks its type, :func:`declared_fields` recurses into it."""
    return dataclasses.field(default_factory=factory or cls, metadata={"section": cls})


@functools.lru_cache(maxsize=None)
def _declarations(cls) -> tuple:
    return tuple((f.name, f.metadata.get("bound"), f.metadata.get("section"))
                 for f in dataclasses.fields(cls) if "bound" in f.metadata or "section" in f.metadata)


def check_declared(obj, section_name: str) -> None:
    """Check and coerce every declared field of the (frozen) dataclass ``obj``; errors name the field as
    ``section_name.field`` (just ``field`` for an empty ``section_name``)."""
    prefix = f"{section_name}." if section_name else ""
    for name, bound, cls in _declarations(type(obj)):
        value = getattr(obj, name)
        if bound is not None:
            object.__setattr__(obj, name, bound.check(prefix + name, value))
        elif not isinstance(value, cls):
            raise ValueError(f"{prefix}{name} must be a {cls.__name__} or a dict of its fields, got {type(value).__name__}")


def declared_fields(cls, prefix: str = "") -> list[tuple[str, Bound]]:
    """Every declared field of ``cls`` as (path, Bound), nested sections' fields as ``section.field``
    (the keys ``merge`` takes), in declaration order."""
    out = []
    for name, bound, sub in _declarations(cls):
        path = f"{prefix}{name}"
        out += [(path, bound)] if bound is not None else declared_fields(sub, f"{path}.")
    return out


def documented(cls):
    """Class decorator: append each declared field's allowed values to the class docstring."""
    lines = [f"        {path}: {bound.describe()}" for path, bound in declared_fields(cls)]
    if lines:
        doc = (cls.__doc__ or "").rstrip()
        cls.__doc__ = doc + "\n\n    Allowed values (checked at construction):\n\n" + "\n".join(lines) + "\n"
    return cls


_POSITIVE = Bound(float, 0.0, None, open_low=True)


def positive(name: str, value) -> float:
    """``value`` as a float, or ValueError naming ``name`` unless it is a finite number > 0 (not a bool or
    a string)."""
    return _POSITIVE.check(name, value)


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
