"""The linear-solver interface: the base class and its errors.

Contract
--------
A :class:`LinearSolver` is a callable ``solve(A, b, near_nullspace=None,
rtol=None) -> x`` for a square sparse matrix ``A`` [f, f] and right-hand side
``b`` [f], with work counters in ``stats``; it may keep what it can reuse
between calls (a factor, a hierarchy) and save it with :meth:`~LinearSolver.snapshot`.
A solver implements ``_solve``; the call, with its defaults, is the base class's.
A matrix that is not positive definite raises :class:`NotPositiveDefiniteError`,
any other failure :class:`LinearSolveError`.

The solvers themselves live in :mod:`pldem.linear_solvers` (CHOLMOD, AMG,
SuperLU, and the factory :func:`~pldem.linear_solvers.make_linear_solver`) and
:mod:`pldem.petsc_solver` (PETSc); both build on this module, which imports
neither.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

Array = NDArray[np.float64]


class LinearSolveError(RuntimeError):
    """The linear solver could not solve the system."""


class NotPositiveDefiniteError(LinearSolveError):
    """The matrix handed to a Cholesky solver is not positive definite."""


class LinearSolver:
    """Base class: a callable ``solve(A, b, near_nullspace=None, rtol=None) -> x`` with ``stats``.

    ``rtol`` is the relative residual ``|A x - b| <= rtol |b|`` the caller needs
    (an inexact Newton method asks for little far from the solution); ``None``
    asks for the solver's best.  Direct solvers ignore it.
    """

    name = "base"

    def __init__(self) -> None:
        self.stats: dict[str, float] = {
            "factorizations": 0,
            "solves": 0,
            "iterations": 0,
            "factor_time": 0.0,
            "solve_time": 0.0,
        }

    def __call__(
        self,
        A: sp.spmatrix,
        b: Array,
        near_nullspace: Array | None = None,
        rtol: float | None = None,
    ) -> Array:
        """Solve ``A x = b`` to the relative residual ``rtol`` (None: the solver's best).

        ``near_nullspace`` [f, k]: the rigid-body modes, for the solvers that
        use them (AMG, PETSc's GAMG); the others ignore it.
        """
        return self._solve(A, b, near_nullspace, rtol)

    def _solve(self, A: sp.spmatrix, b: Array, modes: Array | None, rtol: float | None) -> Array:
        """The call's work, which each solver implements (``modes``: the ``near_nullspace``)."""
        raise NotImplementedError

    def describe(self) -> str:
        """One-line description for logs."""
        return self.name

    def _count_solve(self, factor_time: float, solve_time: float, iterations: int = 0) -> None:
        """Add one solve to ``stats``: its set-up and solve times (s) and its iterations."""
        self.stats["solves"] += 1
        self.stats["factor_time"] += factor_time
        self.stats["solve_time"] += solve_time
        self.stats["iterations"] += iterations

    def reset(self) -> None:
        """Forget what is reused between calls (factors, hierarchies), keeping the analysis."""

    def modify(self, C: sp.csc_matrix, subtract: bool) -> bool:
        """Change the reused factor to that of ``A + C C^T`` (``A - C C^T`` with ``subtract``).

        ``C`` [f, k] is sparse.  Returns whether the solver did it; solvers
        without a modifiable factor return False and keep what they have.
        """
        return False

    def snapshot(self) -> dict[str, Array]:
        """Arrays from which :meth:`restore` rebuilds what is reused, bit for bit.

        A checkpoint stores them so that a resumed run computes what the
        uninterrupted one did; empty when nothing is reused between calls.  The
        arrays may be the solver's own (it replaces them, never writes into
        them), so taking a snapshot is cheap; callers must not modify them.
        """
        return {}

    def restore(self, snapshot: dict[str, Array], pattern: sp.csc_matrix) -> None:
        """Rebuild from :meth:`snapshot`; ``pattern`` gives the matrix structure."""
        self.reset()
