"""Process-wide settings that pldem's hot loops depend on.

Contract
--------
:func:`hugepage_advice` is a context manager that sets numpy's
``madvise(MADV_HUGEPAGE)`` on large new arrays for its duration and restores
the previous setting after; it does nothing when the user chose with the
``NUMPY_MADVISE_HUGEPAGE`` environment variable.  The serial Newton solver
(:class:`pldem.equilibrium.EquilibriumSolver`) runs with the advice off;
dynamic relaxation keeps numpy's default (on).

Why: a Newton iteration allocates a dozen pair arrays of ``8 m`` bytes each
(``m`` pairs).  On Linux with transparent hugepages in ``defrag = madvise``
mode (Debian's default) the first touch of such an array may enter direct
memory compaction, and after a CHOLMOD factorisation has churned memory that
made the work around the linear solver 2.5x slower at 1.6e5 particles (1.37 s
-> 0.55 s per re-equilibration; pair sweep 107 -> 29 ms, the admissibility
test 58 -> 10 ms).  Dynamic relaxation factorises nothing, and there hugepages
make its per-step allocations cheaper (35 ms per step with them, 52 ms without,
at 1.6e5 particles).
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np

_SETTER = getattr(getattr(np, "_core", None), "multiarray", None)
_SETTER = getattr(_SETTER, "_set_madvise_hugepage", None)  # numpy's own switch


def user_decides() -> bool:
    """Whether ``NUMPY_MADVISE_HUGEPAGE`` is set (numpy then follows it, and so do we)."""
    return "NUMPY_MADVISE_HUGEPAGE" in os.environ


@contextmanager
def hugepage_advice(enabled: bool) -> Iterator[None]:
    """Set numpy's hugepage advice to ``enabled`` inside the block, then restore it."""
    if _SETTER is None or user_decides():
        yield
        return
    previous = _SETTER(bool(enabled))
    try:
        yield
    finally:
        _SETTER(previous)
