"""Process-wide settings that pldem's hot loops depend on, applied once at import.

Contract
--------
:func:`configure_numpy_allocations` turns off numpy's ``madvise(MADV_HUGEPAGE)``
on large arrays unless the user chose with ``NUMPY_MADVISE_HUGEPAGE``.  A Newton
iteration allocates a dozen pair arrays of ``8 m`` bytes each (``m`` pairs); on
Linux with transparent hugepages in ``defrag = madvise`` mode (Debian's
default) every first touch of such an array may enter direct memory
compaction, and after a CHOLMOD factorisation has churned memory that made
the work around the linear solver 2.5x slower at 1.6e5 particles (1.37 s ->
0.55 s per re-equilibration; pair sweep 107 -> 29 ms, the admissibility test
58 -> 10 ms).  :data:`HUGEPAGES_OFF` records whether the setting was applied.
"""

from __future__ import annotations

import os

import numpy as np

HUGEPAGES_OFF = False


def configure_numpy_allocations() -> bool:
    """Disable numpy's hugepage advice (unless ``NUMPY_MADVISE_HUGEPAGE`` is set); returns
    whether it is now off."""
    global HUGEPAGES_OFF
    if "NUMPY_MADVISE_HUGEPAGE" in os.environ:  # the user decided (numpy reads it itself)
        HUGEPAGES_OFF = os.environ["NUMPY_MADVISE_HUGEPAGE"] == "0"
        return HUGEPAGES_OFF
    # numpy's own switch; the environment variable only works before numpy is imported
    setter = getattr(getattr(np, "_core", np.core).multiarray, "_set_madvise_hugepage", None)
    if setter is not None:
        setter(False)
        HUGEPAGES_OFF = True
    return HUGEPAGES_OFF
