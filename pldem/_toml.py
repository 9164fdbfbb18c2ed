"""The TOML reader: the standard library's ``tomllib``, or its backport ``tomli`` on Python 3.10.

The one place that knows the backport; modules that read TOML take ``tomllib``
from here (``tomllib.loads``, ``tomllib.TOMLDecodeError``).
"""

from __future__ import annotations

import sys

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10 needs the tomli backport
    import tomli as tomllib

__all__ = ["tomllib"]
