"""PETSc availability for the PETSc/MPI tests: fail loudly, unless explicitly allowed to skip.

CI installs PETSc (``scripts/install.sh --test``), so a missing petsc4py there is an
installation bug, not a reason to skip.  ``PLDEM_ALLOW_NO_PETSC=1`` turns the failure
into a skip for machines that deliberately run without PETSc.
"""

from __future__ import annotations

import os
import shutil

import pytest

from pldem.petsc_solver import petsc_available

MISSING = (
    "petsc4py is not importable: run `bash scripts/install.sh --petsc` "
    "(or set PLDEM_ALLOW_NO_PETSC=1 to skip the PETSc tests)"
)


def require_petsc(mpi: bool = False) -> None:
    """Fail (or, with PLDEM_ALLOW_NO_PETSC=1, skip) the calling test module without PETSc."""
    missing = []
    if not petsc_available():
        missing.append("petsc4py")
    if mpi:
        try:
            import mpi4py  # noqa: F401
        except ImportError:
            missing.append("mpi4py")
        if shutil.which("mpirun") is None:
            missing.append("mpirun")
    if not missing:
        return
    text = f"{', '.join(missing)} missing. {MISSING}"
    if os.environ.get("PLDEM_ALLOW_NO_PETSC") == "1":
        pytest.skip(text, allow_module_level=True)
    pytest.fail(text, pytrace=False)
