"""Value specifications: what a configuration value may be, and the one-line error if it is not.

Contract
--------
A :class:`Spec` checks one value: ``spec.check(value, key)`` returns the
normalised value (integers given for floats become floats) or raises
:class:`CaseError` naming ``key`` (a dotted path such as ``material.E`` or
``supports[1].region``; array indices count from 0) and the value.
``spec.describe()`` is the value's type as the case-format documentation
states it (``float > 0``, ``integer in [0, 60]``, ``"fill" | "cells"``).

:class:`Table` checks a table against its :class:`Key` s (unknown keys are
errors with the nearest valid name, required keys must be given, defaults are
filled in) and applies a cross-key ``rule``.

This module imports nothing of pldem, so the engine modules can declare their
options with these specs (:mod:`pldem.options`) and the case schema
(:mod:`pldem.case_schema`) can be built from those declarations without an
import cycle.
"""

from __future__ import annotations

import difflib
import math
import numbers
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any


def printable(text: str) -> str:
    r"""``text`` on one printable line.

    Line breaks and tabs become spaces, other non-printable characters their escapes
    (``str.splitlines`` also breaks at \x1c-\x1e, \x85, \u2028, ...), runs of spaces collapse.
    """
    text = text.replace("\r", " ").replace("\n", " ").replace("\t", " ")
    text = "".join(ch if ch.isprintable() else repr(ch)[1:-1] for ch in text)
    return " ".join(text.split())


class CaseError(ValueError):
    """Bad case input.

    ``str(err)`` is one line: ``<source>: <key> = <value>: <reason>`` (or
    ``<source>: <reason>`` when no single key is at fault, e.g. a TOML syntax
    error).

    Parameters
    ----------
    reason : str
        What is wrong, one line.
    key : str, optional
        Dotted path of the offending key (``material.E``, ``supports[0].region``).
    value : Any, optional
        The offending value (shown with :func:`show`).
    source : str, optional
        Name of the case file.
    """

    _NO_VALUE = object()

    def __init__(
        self,
        reason: str,
        key: str | None = None,
        value: Any = _NO_VALUE,
        source: str | None = None,
    ) -> None:
        self.reason = printable(str(reason))  # one line, always
        self.key = key
        self.value = value
        self.source = source
        super().__init__(self._format())

    @property
    def has_value(self) -> bool:
        """Whether an offending value was given."""
        return self.value is not CaseError._NO_VALUE

    def _format(self) -> str:
        head = f"{printable(self.source)}: " if self.source else ""
        key = printable(self.key) if self.key is not None else None
        if key is None or (not self.has_value and f"'{key}'" in self.reason):
            return f"{head}{self.reason}"
        if self.has_value:
            return f"{head}{key} = {printable(show(self.value))}: {self.reason}"
        return f"{head}{key}: {self.reason}"

    def with_source(self, source: str) -> CaseError:
        """Copy of this error attributed to the case file ``source``."""
        return CaseError(self.reason, self.key, self.value, source)

    def within(self, prefix: str) -> CaseError:
        """Copy of this error with its key inside the table ``prefix``.

        ``rtol`` -> ``solver.newton.rtol``.
        """
        key = join(prefix, self.key) if self.key else prefix or None
        return CaseError(self.reason, key, self.value, self.source)


def show(value: Any, limit: int = 60) -> str:
    """Short one-line, TOML-like rendering of a value for error messages."""
    if isinstance(value, bool):
        text = "true" if value else "false"
    elif isinstance(value, float):
        text = "nan" if math.isnan(value) else repr(value)
    elif isinstance(value, str):
        text = repr(value)
    elif isinstance(value, dict):
        text = "{" + ", ".join(f"{k} = {show(v, limit)}" for k, v in value.items()) + "}"
    elif isinstance(value, list):
        text = "[" + ", ".join(show(v, limit) for v in value) + "]"
    else:
        text = repr(value)
    text = " ".join(text.split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


_TOML_TYPES = (
    (bool, "a boolean"),  # before int: a bool is an int to isinstance
    (int, "an integer"),
    (float, "a float"),
    (str, "a string"),
    (dict, "a table"),
    (list, "an array"),
)


def type_name(value: Any) -> str:
    """TOML name of the type of a parsed value, with its article ("an integer")."""
    for python_type, name in _TOML_TYPES:
        if isinstance(value, python_type):
            return name
    return "a " + type(value).__name__  # dates and times


class _Marker:
    """A named default marker (its repr is its name, for signatures and docs)."""

    def __init__(self, name: str) -> None:
        self.name = name

    def __repr__(self) -> str:
        return self.name


INT64_MAX = 2**63 - 1
"""Largest integer a case may give (numpy's int64)."""

REQUIRED: Any = _Marker("REQUIRED")
"""Default marker: the key must be given."""
ABSENT: Any = _Marker("ABSENT")
"""Default marker: the key is optional and stays absent when not given."""


def _bound(x: float) -> str:
    """A range bound as written in the docs: ``0.5``, ``12``, ``1000000``."""
    return str(int(x)) if float(x).is_integer() else f"{x:g}"


# -- value specifications ------------------------------------------------------
class Spec:
    """A value specification: ``check(value, key)`` returns the normalised value."""

    kind = "value"

    def check(self, value: Any, key: str) -> Any:
        """Return the value normalised, or raise :class:`CaseError` naming ``key``."""
        raise NotImplementedError

    def describe(self) -> str:
        """Type description for documentation (Markdown: choices in backticks)."""
        return self.kind


def _range(kind: str, low: Any, high: Any, open_low: bool, open_high: bool) -> str:
    """``kind`` with its bounds: ``float > 0``, ``float in (0, 1]``, ``integer >= 1``."""
    if low is not None and high is not None:
        left, right = "(" if open_low else "[", ")" if open_high else "]"
        return f"{kind} in {left}{_bound(low)}, {_bound(high)}{right}"
    if low is not None:
        return f"{kind} {'>' if open_low else '>='} {_bound(low)}"
    if high is not None:
        return f"{kind} {'<' if open_high else '<='} {_bound(high)}"
    return kind


def _of_type(value: Any, types: type | tuple[type, ...], what: str, key: str) -> Any:
    """``value`` when it is a ``types``; else raise "expected ``what``, got <its TOML type>"."""
    if not isinstance(value, types):
        raise CaseError(f"expected {what}, got {type_name(value)}", key, value)
    return value


def _choices(choices: tuple[str, ...]) -> str:
    return " | ".join(f'`"{c}"`' for c in choices)


@dataclass(frozen=True)
class Number(Spec):
    """A finite number (integers are accepted and turned into floats).

    ``low``/``high`` bound it; ``open_low``/``open_high`` make the bound strict.
    ``allow_inf`` admits ``inf``/``-inf`` (region boxes); NaN is never valid.
    """

    low: float | None = None
    high: float | None = None
    open_low: bool = False
    open_high: bool = False
    allow_inf: bool = False
    kind = "float"

    def check(self, value: Any, key: str) -> float:
        """Return the value normalised, or raise :class:`CaseError` naming ``key``."""
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise CaseError(f"expected a number, got {type_name(value)}", key, value)
        try:
            x = float(value)
        except OverflowError:  # a TOML integer beyond the float range (|x| > 1.8e308)
            raise CaseError(
                "must be finite (an integer beyond the float range)", key, value
            ) from None
        if math.isnan(x):
            raise CaseError("must be a number, got NaN", key, value)
        if math.isinf(x) and not self.allow_inf:
            raise CaseError("must be finite", key, value)
        if self.low is not None and (x < self.low or (self.open_low and x == self.low)):
            raise CaseError(f"must be {'>' if self.open_low else '>='} {self.low:g}", key, value)
        if self.high is not None and (x > self.high or (self.open_high and x == self.high)):
            raise CaseError(f"must be {'<' if self.open_high else '<='} {self.high:g}", key, value)
        return x

    def describe(self) -> str:
        """The type column of the documentation tables."""
        text = _range("float", self.low, self.high, self.open_low, self.open_high)
        return text + (", `-inf` and `inf` allowed" if self.allow_inf else "")


TOLERANCE = Number(0.0, 1.0, open_low=True, open_high=True)
"""A relative tolerance: a number strictly between 0 and 1."""


@dataclass(frozen=True)
class Integer(Spec):
    """An integer (a float is refused: a step count of 2.5 is a mistake).

    Without ``high`` it must still fit a 64-bit integer (TOML integers are
    unbounded in Python, numpy's are not).
    """

    low: int | None = None
    high: int | None = None
    kind = "integer"

    def check(self, value: Any, key: str) -> int:
        """Return the value normalised, or raise :class:`CaseError` naming ``key``."""
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            raise CaseError(f"expected an integer, got {type_name(value)}", key, value)
        value = int(value)
        if self.low is not None and value < self.low:
            raise CaseError(f"must be >= {self.low}", key, value)
        high = INT64_MAX if self.high is None else self.high
        if value > high:
            raise CaseError(f"must be <= {high}", key, value)
        if value < -INT64_MAX - 1:
            raise CaseError(f"must be >= {-INT64_MAX - 1}", key, value)
        return int(value)

    def describe(self) -> str:
        """The type column of the documentation tables."""
        if self.low is not None and self.high == self.low + 1:
            return f"integer {self.low} or {self.high}"
        return _range("integer", self.low, self.high, False, False)


@dataclass(frozen=True)
class Boolean(Spec):
    """``true`` or ``false``."""

    kind = "boolean"

    def check(self, value: Any, key: str) -> bool:
        """Return the value normalised, or raise :class:`CaseError` naming ``key``."""
        return _of_type(value, bool, "true or false", key)


@dataclass(frozen=True)
class String(Spec):
    """A string, optionally one of ``choices``; ``nonempty`` refuses ``""``."""

    choices: tuple[str, ...] | None = None
    nonempty: bool = False
    kind = "string"

    def check(self, value: Any, key: str) -> str:
        """Return the value normalised, or raise :class:`CaseError` naming ``key``."""
        _of_type(value, str, "a string", key)
        if self.nonempty and not value.strip():
            raise CaseError("must not be empty", key, value)
        if self.choices is not None and value not in self.choices:
            raise CaseError(f"unknown value; choose one of {', '.join(self.choices)}", key, value)
        return value

    def describe(self) -> str:
        """The type column of the documentation tables."""
        if self.choices:
            return _choices(self.choices)
        return "non-empty string" if self.nonempty else "string"


@dataclass(frozen=True)
class Point(Spec):
    """A point ``[x, y]`` or ``[x, y, z]`` of finite numbers (mm).

    Whether it has the model's dimension (``geometry.dim``) is checked by the
    geometry rule, which knows the dimension.
    """

    kind = "array [x, y] or [x, y, z]"

    def check(self, value: Any, key: str) -> list[float]:
        """Return the value normalised, or raise :class:`CaseError` naming ``key``."""
        if not isinstance(value, list) or len(value) not in (2, 3):
            raise CaseError("expected a point [x, y] (or [x, y, z] in 3D) of numbers", key, value)
        return [Number().check(v, f"{key}[{k}]") for k, v in enumerate(value)]

    def describe(self) -> str:
        """The type column of the documentation tables."""
        return "`[x, y]` or `[x, y, z]`"


@dataclass(frozen=True)
class Polygon(Spec):
    """At least ``min_points`` points ``[[x, y], ...]`` or ``[[x, y, z], ...]`` (mm)."""

    min_points: int = 3
    kind = "array of points (>= 3)"

    def check(self, value: Any, key: str) -> list[list[float]]:
        """Return the value normalised, or raise :class:`CaseError` naming ``key``."""
        if not isinstance(value, list) or len(value) < self.min_points:
            raise CaseError(
                f"expected a polygon [[x, y], ...] of at least {self.min_points} points",
                key,
                value,
            )
        points = [Point().check(v, f"{key}[{k}]") for k, v in enumerate(value)]
        if len({len(v) for v in points}) > 1:
            raise CaseError("mixes 2D and 3D points", key, value)
        return points

    def describe(self) -> str:
        """The type column of the documentation tables."""
        return f"array of points, >= {self.min_points}"


@dataclass(frozen=True)
class NumberList(Spec):
    """A non-empty array of numbers, each checked by ``item``."""

    item: Number = field(default_factory=Number)
    kind = "array of float"

    def check(self, value: Any, key: str) -> list[float]:
        """Return the value normalised, or raise :class:`CaseError` naming ``key``."""
        if not isinstance(value, list) or not value:
            raise CaseError("expected a non-empty array of numbers", key, value)
        return [self.item.check(v, f"{key}[{k}]") for k, v in enumerate(value)]

    def describe(self) -> str:
        """The type column of the documentation tables."""
        return "non-empty array of " + self.item.describe()


@dataclass(frozen=True)
class StringList(Spec):
    """An array of distinct strings from ``choices``."""

    choices: tuple[str, ...] = ()
    kind = "array of string"

    def check(self, value: Any, key: str) -> list[str]:
        """Return the value normalised, or raise :class:`CaseError` naming ``key``."""
        _of_type(value, list, "an array of strings", key)
        out = [String(self.choices).check(v, f"{key}[{k}]") for k, v in enumerate(value)]
        if len(set(out)) != len(out):
            raise CaseError("names a component twice", key, value)
        return out

    def describe(self) -> str:
        """The type column of the documentation tables."""
        return "array of distinct " + _choices(self.choices)


@dataclass(frozen=True)
class AnyTable(Spec):
    """A table with arbitrary keys, returned as a copy.

    For the solver options, which each solver checks itself.
    """

    kind = "table"

    def check(self, value: Any, key: str) -> dict:
        """Return a copy of the table, or raise :class:`CaseError` naming ``key``."""
        return dict(_of_type(value, dict, "a table", key))


@dataclass(frozen=True)
class Key:
    """One key of a table: its value spec, default, unit and meaning.

    ``default`` is a value, :data:`REQUIRED` or :data:`ABSENT`.  ``type_text``
    and ``default_text`` replace ``spec.describe()`` and the rendered default in
    the documentation where words say more (``"required unless
    `fracture_energy`"``).
    """

    spec: Spec
    default: Any = ABSENT
    unit: str = ""
    doc: str = ""
    type_text: str | None = None
    default_text: str | None = None


@dataclass(frozen=True)
class Table(Spec):
    """A table with a fixed set of keys; unknown keys are errors with a suggestion."""

    keys: dict[str, Key] = field(default_factory=dict)
    rule: Callable[[dict, dict, str], None] | None = None
    kind = "table"

    def check(self, value: Any, key: str) -> dict:
        """Return the value normalised, or raise :class:`CaseError` naming ``key``."""
        _of_type(value, dict, "a table", key or "(top level)")
        for name in value:
            if name not in self.keys:
                raise unknown_key(name, key, list(self.keys))
        out: dict[str, Any] = {}
        for name, k in self.keys.items():
            path = join(key, name)
            if name in value:
                out[name] = k.spec.check(value[name], path)
            elif k.default is REQUIRED:
                raise CaseError("required key is missing", path)
            elif k.default is not ABSENT:
                # re-check defaults so nested tables get their own defaults filled in
                out[name] = k.spec.check(_copy(k.default), path)
        if self.rule is not None:
            self.rule(value, out, key)
        return out


@dataclass(frozen=True)
class TableArray(Spec):
    """An array of tables (``[[supports]]``), each checked by ``table``."""

    table: Table = field(default_factory=Table)
    min_items: int = 0
    kind = "array of tables"

    def check(self, value: Any, key: str) -> list[dict]:
        """Return the value normalised, or raise :class:`CaseError` naming ``key``."""
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            raise CaseError(f"expected an array of tables [[{key}]]", key, value)
        if len(value) < self.min_items:
            raise CaseError(f"needs at least {self.min_items} [[{key}]] table(s)", key, value)
        return [self.table.check(v, f"{key}[{k}]") for k, v in enumerate(value)]

    def describe(self) -> str:
        """The type column of the documentation tables."""
        return "array of tables" + (f" (>= {self.min_items})" if self.min_items else "")


@dataclass(frozen=True)
class OneOf(Spec):
    """The first of ``options`` whose kind matches the value's TOML type."""

    options: tuple[Spec, ...] = ()
    kind = "one of"

    def check(self, value: Any, key: str) -> Any:
        """Return the value normalised, or raise :class:`CaseError` naming ``key``."""
        for opt in self.options:
            if (
                (isinstance(opt, String) and isinstance(value, str))
                or (isinstance(opt, Table) and isinstance(value, dict))
                or (isinstance(opt, StringList) and isinstance(value, list))
            ):
                return opt.check(value, key)
        kinds = " or ".join(o.kind for o in self.options)
        raise CaseError(f"expected a {kinds}, got {type_name(value)}", key, value)

    def describe(self) -> str:
        """The type column of the documentation tables."""
        return " or ".join(o.describe() for o in self.options)


def join(prefix: str, name: str) -> str:
    """Dotted path of ``name`` inside ``prefix``."""
    return f"{prefix}.{name}" if prefix else name


def unknown_key(name: str, prefix: str, valid: list[str]) -> CaseError:
    """Error for an unknown key, suggesting the nearest valid one (difflib)."""
    path = join(prefix, name)
    where = f"in [{prefix}]" if prefix else "at the top level"
    close = difflib.get_close_matches(name, valid, n=1, cutoff=0.6)
    if close:
        hint = f"did you mean '{join(prefix, close[0])}'?"
    else:
        hint = f"valid keys: {', '.join(valid)}"
    return CaseError(f"unknown key '{path}' {where}; {hint}", path)


def _copy(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _copy(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_copy(v) for v in value]
    return value
