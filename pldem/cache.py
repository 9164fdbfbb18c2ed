"""A persistent cache of pure, deterministic results that are slow to compute.

Contract
--------
:func:`persistent` wraps a function of hashable plain arguments (str, int,
float, bool, tuples of them) whose result is JSON-able through a codec (a pair
``encode, decode``).  The result is kept in a file under :func:`cache_dir`,
named by a hash of the function's name, its arguments and the source of the
modules it depends on, so an edited model never reads a stale value.  A value
read back is the one computed, bit for bit (JSON keeps a float's shortest
round-trip repr).  Used by :mod:`pldem.homogenisation`: the samples' constants
of an irregular set take minutes (a peak search per sample with softening
bonds) and are the same for every body of that set, at any spacing.

``PLDEM_CACHE_DIR`` names the folder (default ``$XDG_CACHE_HOME/pldem``, else
``~/.cache/pldem``); ``PLDEM_CACHE_DIR=off`` (or empty) turns the cache off.  A
folder that cannot be written is skipped silently: the cache only saves time.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

T = TypeVar("T")

_PACKAGE = Path(__file__).resolve().parent


def cache_dir() -> Path | None:
    """The cache folder, or None when the cache is off."""
    value = os.environ.get("PLDEM_CACHE_DIR")
    if value is not None:
        return None if value.strip() in ("", "off") else Path(value)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "pldem"


@functools.cache
def source_digest(modules: tuple[str, ...]) -> str:
    """SHA-256 of the source files ``modules`` (names of files in ``pldem/``)."""
    h = hashlib.sha256()
    for name in modules:
        h.update(name.encode())
        h.update((_PACKAGE / name).read_bytes())
    return h.hexdigest()


def persistent(
    modules: tuple[str, ...],
    encode: Callable[[Any], Any] = lambda v: v,
    decode: Callable[[Any], Any] = lambda v: v,
) -> Callable[[Callable[..., T]], Callable[..., T]]:
    """Decorator: keep the function's results on disk, keyed by arguments and ``modules``.

    Parameters
    ----------
    modules : tuple of str
        Files of ``pldem/`` whose source the result depends on (the key changes
        with any edit to them).
    encode, decode : callable
        The result to a JSON-able value and back.
    """

    def wrap(func: Callable[..., T]) -> Callable[..., T]:
        @functools.wraps(func)
        def cached(*args: Any) -> T:
            folder = cache_dir()
            if folder is None:
                return func(*args)
            key = json.dumps([func.__qualname__, repr(args), source_digest(modules)])
            path = folder / f"{func.__name__}-{hashlib.sha256(key.encode()).hexdigest()[:32]}.json"
            try:
                stored = json.loads(path.read_text())
                if stored["key"] == key:
                    return decode(stored["value"])
            except (OSError, ValueError, KeyError):
                pass  # absent, unreadable or from another key: compute
            value = func(*args)
            try:
                folder.mkdir(parents=True, exist_ok=True)
                with tempfile.NamedTemporaryFile(
                    "w", dir=folder, suffix=".tmp", delete=False
                ) as tmp:
                    json.dump({"key": key, "value": encode(value)}, tmp)
                os.replace(tmp.name, path)  # atomic: a reader sees all of it or nothing
            except OSError:
                pass
            return value

        return cached

    return wrap
