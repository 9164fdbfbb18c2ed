"""Case overrides (``pldem run case.toml --set material.E=3e4``) and TOML output of a case.

Contract
--------
* An override is a dotted key and a value.  The key names a place in the raw
  TOML document the way error messages do (``material.E``,
  ``solver.newton.rtol``, ``supports[1].displacement.y``; array indices count
  from 0 and must exist); missing tables on the way are created, so an
  override can add an optional key or table the file leaves out.
* On the command line the value is TOML (:func:`parse_assignment` reads
  ``KEY=VALUE`` as the TOML line ``x = VALUE``); a bare word that is not valid
  TOML (``triangular``, ``out/run1``) is taken as a string.
* :func:`apply_overrides` returns a new document; the original is not
  changed.  Overrides are applied *before* validation, so an overridden value
  is validated exactly like one in the file.  A key that cannot be placed (an
  index out of range, a path through a value that is not a table) is a
  :class:`~pldem.specs.CaseError` from ``--set`` naming the key and value.
* :func:`toml_document` writes a document back as TOML text that
  ``tomllib.loads`` reads as the same document (the effective case recorded
  as ``case.toml`` in an output directory).
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import re
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from ._toml import tomllib
from .specs import CaseError, printable

__all__ = [
    "SOURCE",
    "Override",
    "add_set_option",
    "parse_overrides",
    "apply_overrides",
    "effective_text",
    "override_items",
    "override_text",
    "parse_assignment",
    "toml_document",
    "toml_key",
    "toml_value",
]

SOURCE = "--set"
"""The source named in errors about an override itself (not about its value)."""

Override = tuple[str, Any]

_SEGMENT = re.compile(r"([A-Za-z0-9_-]+)((?:\[\d+\])*)")
_INDEX = re.compile(r"\[(\d+)\]")
_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def _path(key: str, value: Any) -> list[str | int]:
    """The steps of the dotted ``key``: table names and array indices."""
    steps: list[str | int] = []
    for part in key.split("."):
        m = _SEGMENT.fullmatch(part)
        if m is None:
            raise CaseError(
                "not a dotted key (names of letters, digits, _ and -, joined by '.', "
                "with array indices as in supports[0].name)",
                key,
                value,
                SOURCE,
            )
        steps.append(m[1])
        steps.extend(int(i) for i in _INDEX.findall(m[2]))
    return steps


def _where(steps: list[str | int]) -> str:
    text = ""
    for s in steps:
        text += f"[{s}]" if isinstance(s, int) else (f".{s}" if text else s)
    return text


def _check_value(key: str, value: Any) -> None:
    if isinstance(value, bool | int | float | str):
        return
    if isinstance(value, list):
        for v in value:
            _check_value(key, v)
        return
    if isinstance(value, dict) and all(isinstance(k, str) for k in value):
        for v in value.values():
            _check_value(key, v)
        return
    raise CaseError(
        f"is not a TOML value (a {type(value).__name__}; use bool, int, float, str, list or dict)",
        key,
        str(value),
        SOURCE,
    )


def _set(document: dict, key: str, value: Any) -> None:
    steps = _path(key, value)
    node: Any = document
    for k, step in enumerate(steps):
        last = k == len(steps) - 1
        here = _where(steps[: k + 1])
        if isinstance(step, int):
            if not isinstance(node, list):
                raise CaseError(f"{_where(steps[:k])} is not an array", key, value, SOURCE)
            if step >= len(node):
                count = f"indices 0 to {len(node) - 1}" if node else "it is empty"
                raise CaseError(
                    f"{_where(steps[:k])} has {len(node)} entries ({count})", key, value, SOURCE
                )
            if last:
                node[step] = value
            else:
                node = node[step]
            continue
        if isinstance(node, list):
            raise CaseError(
                f"{_where(steps[:k])} is an array of tables; index it, as in "
                f"{_where(steps[:k])}[0].{step}",
                key,
                value,
                SOURCE,
            )
        if not isinstance(node, dict):
            raise CaseError(
                f"{_where(steps[:k])} is not a table (it is {json.dumps(node)})",
                key,
                value,
                SOURCE,
            )
        if last:
            node[step] = value
        elif step in node:
            node = node[step]
        elif isinstance(steps[k + 1], int):
            raise CaseError(f"the case has no array {here}", key, value, SOURCE)
        else:
            node = node.setdefault(step, {})


def override_items(
    overrides: Mapping[str, Any] | Iterable[Override] | None,
) -> tuple[Override, ...]:
    """``overrides`` (a mapping or ``(key, value)`` pairs) as a tuple of pairs."""
    if overrides is None:
        return ()
    items = overrides.items() if isinstance(overrides, Mapping) else overrides
    pairs = []
    for item in items:
        key, value = item
        if not isinstance(key, str):
            raise CaseError("an override key must be a string", str(key), value, SOURCE)
        _check_value(key, value)
        pairs.append((key, value))
    return tuple(pairs)


def apply_overrides(
    document: dict, overrides: Mapping[str, Any] | Iterable[Override] | None
) -> dict:
    """A copy of the raw TOML ``document`` with each ``key: value`` of ``overrides`` set, in order.

    Raises
    ------
    CaseError
        When a key is malformed or cannot be placed in the document.
    """
    new = copy.deepcopy(document)
    for key, value in override_items(overrides):
        _set(new, key, copy.deepcopy(value))
    return new


def parse_assignment(text: str) -> Override:
    """``(key, value)`` of one command-line override ``KEY=VALUE`` (the value is TOML).

    ``material.E=3e4`` gives ``("material.E", 30000.0)``, ``solver.linear="amg"``
    and ``solver.linear=amg`` both ``("solver.linear", "amg")`` (a bare word that
    is not TOML is a string).

    Raises
    ------
    CaseError
        Without ``=``, with an empty key, or with a value that is not TOML
        (and not a bare word).
    """
    key, eq, raw = text.partition("=")
    key = key.strip()
    raw = raw.strip()
    if not eq or not key:
        raise CaseError(f"expected KEY=VALUE (as in material.E=3e4), got {text!r}", source=SOURCE)
    _path(key, raw)
    if not raw:
        raise CaseError("has no value (give one after '=')", key, raw, SOURCE)
    try:
        parsed = tomllib.loads(f"x = {raw}")
    except tomllib.TOMLDecodeError as exc:
        if "\n" in raw or "\r" in raw or raw[0] in "\"'[{":
            raise CaseError(f"is not a TOML value ({exc})", key, raw, SOURCE) from None
        return key, raw  # a bare word: a string
    if list(parsed) != ["x"]:
        raise CaseError("is not one TOML value", key, raw, SOURCE)
    return key, parsed["x"]


SET_HELP = (
    "override a case key before validation, e.g. --set material.E=3e4 or "
    "--set supports[1].displacement.y=0.2 (VALUE is TOML; a bare word is a string); repeatable"
)


def add_set_option(parser: argparse.ArgumentParser) -> None:
    """Add the repeatable ``--set KEY=VALUE`` case override to ``parser``."""
    parser.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", dest="set", help=SET_HELP
    )


def parse_overrides(texts: Sequence[str] | None) -> tuple[Override, ...]:
    """The ``(key, value)`` pairs of ``--set`` arguments; raises CaseError for a bad one."""
    return tuple(parse_assignment(t) for t in texts or ())


# -- TOML output ----------------------------------------------------------------
def toml_key(name: str) -> str:
    """A TOML key: bare when possible, else a quoted basic string."""
    return name if _BARE_KEY.fullmatch(name) else json.dumps(name, ensure_ascii=False)


def toml_value(value: Any) -> str:
    """Inline TOML of a plain TOML value (``1e-8``, ``"auto"``, ``[1, 2]``, ``-inf``).

    Tables are inline tables, so any nesting round-trips through ``tomllib``.

    Raises
    ------
    TypeError
        For a value of another type.
    """
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return re.sub(r"e([+-])0*(\d)", lambda m: f"e{m[1].replace('+', '')}{m[2]}", repr(value))
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)  # JSON escapes are valid TOML escapes
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        if not value:
            return "{}"
        return "{ " + ", ".join(f"{toml_key(k)} = {toml_value(v)}" for k, v in value.items()) + " }"
    raise TypeError(f"not a TOML value: {value!r}")


def _is_table_array(value: Any) -> bool:
    return isinstance(value, list) and bool(value) and all(isinstance(v, dict) for v in value)


def _table(lines: list[str], table: dict, path: str) -> None:
    """Append ``table``'s keys, then its sub-tables and arrays of tables, to ``lines``."""
    nested = {}
    for name, value in table.items():
        if isinstance(value, dict) and value or _is_table_array(value):
            nested[name] = value
        else:
            lines.append(f"{toml_key(name)} = {toml_value(value)}")
    for name, value in nested.items():
        sub = f"{path}.{toml_key(name)}" if path else toml_key(name)
        if isinstance(value, dict):
            lines.extend(["", f"[{sub}]"])
            _table(lines, value, sub)
        else:
            for item in value:
                lines.extend(["", f"[[{sub}]]"])
                _table(lines, item, sub)


def toml_document(document: dict) -> str:
    """TOML text of ``document`` (plain TOML types); ``tomllib.loads`` of it gives it back."""
    lines: list[str] = []
    _table(lines, document, "")
    return "\n".join(lines).lstrip("\n") + "\n"


def override_text(overrides: Iterable[Override]) -> str:
    """The command-line form of ``overrides``: ``--set material.E=30000.0 --set ...``."""
    return " ".join(f"--set {key}={toml_value(value)}" for key, value in overrides)


def effective_text(document: dict, source: str, overrides: Iterable[Override]) -> str:
    """The effective case: a comment naming ``source`` and the overrides, then the document."""
    head = (
        f"# effective case: {printable(source)} with {printable(override_text(overrides))}\n"
        "# (written by pldem; `pldem run` of this file repeats the run)\n\n"
    )
    return head + toml_document(document)
