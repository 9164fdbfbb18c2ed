"""PETSc linear solver: KSP conjugate gradients with GAMG, or a MUMPS Cholesky factorisation.

Contract
--------
:class:`PetscSolver` is a :class:`~pldem.linear_solvers.LinearSolver` (so the
serial runner uses it by name, ``"petsc"`` or ``("petsc", {...})``) and also
the solver of the distributed runner (:mod:`pldem.parallel`), which hands it
PETSc ``MPIAIJ`` matrices and vectors directly through :meth:`solve_petsc`.

* ``ksp_type="cg", pc_type="gamg"`` (default): conjugate gradients
  preconditioned by PETSc's smoothed-aggregation AMG with the rigid-body
  modes (:func:`~pldem.linear_solvers.rigid_body_modes`) as near-nullspace.
* ``pc_type="cholesky"`` (with ``ksp_type="preonly"``): a direct
  ``L D L^T`` factorisation by MUMPS where the PETSc build has it (else
  PETSc's own, serial only).  Its inertia tells a tangent that is not
  positive definite, like CHOLMOD.
* ``options``: further PETSc options database entries (``{"pc_gamg_threshold":
  0.02}``, ``{"mat_mumps_icntl_14": 80}``), set under a prefix private to the
  solver instance so two solvers do not see each other's options.

A tangent that is not positive definite (CG meets negative curvature, or the
Cholesky inertia has negative pivots) raises
:class:`~pldem.linear_solvers.NotPositiveDefiniteError`, any other failure
(divergence, iteration limit, a PETSc error) :class:`LinearSolveError`; the
Newton solver then applies its documented fallback.

``"petsc"`` is registered in :data:`pldem.linear_solvers.SOLVERS`, which
imports this module only when the solver is made; petsc4py is imported then
too, so pldem imports without PETSc.  This module builds on the interface of
:mod:`pldem.solver_interface` and does not import :mod:`pldem.linear_solvers`.
"""

from __future__ import annotations

import itertools
import time
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from .solver_interface import LinearSolveError, LinearSolver, NotPositiveDefiniteError

Array = NDArray[np.float64]

KSP_TYPES = ("cg", "preonly", "minres", "gmres", "fgmres", "bcgs")
PC_TYPES = ("gamg", "cholesky", "lu", "jacobi", "bjacobi", "sor", "hypre", "none", "icc")
_instances = itertools.count()


class PetscUnavailableError(ImportError):
    """petsc4py cannot be imported."""


def import_petsc() -> Any:
    """Import and initialise petsc4py; returns the ``PETSc`` module.

    Raises
    ------
    PetscUnavailableError
        With the install command, when petsc4py is missing.
    """
    try:
        import petsc4py

        petsc4py.init()
        from petsc4py import PETSc
    except ImportError as exc:
        raise PetscUnavailableError(
            "petsc4py is not installed: run `bash scripts/install.sh --petsc` "
            "(Debian petsc-dev + petsc4py built against it)"
        ) from exc
    return PETSc


def petsc_available() -> bool:
    """Whether petsc4py imports."""
    try:
        import_petsc()
    except PetscUnavailableError:
        return False
    return True


def has_mumps() -> bool:
    """Whether the PETSc build has MUMPS (parallel sparse direct solver)."""
    return bool(import_petsc().Sys.hasExternalPackage("mumps"))


def orthonormal_vectors(vectors: list[Any]) -> list[Any]:
    """Orthonormalise PETSc vectors in place (modified Gram-Schmidt, global dot products).

    PETSc's near-nullspace wants orthonormal vectors; the rigid-body modes
    restricted to the free DOFs are not.  Vectors that are (numerically)
    dependent on the earlier ones are dropped.
    """
    out: list[Any] = []
    for v in vectors:
        for q in out:
            v.axpy(-v.dot(q), q)
        norm = v.norm()
        if norm > 1e-12 * max(1.0, v.getSize() ** 0.5):
            v.scale(1.0 / norm)
            out.append(v)
    return out


class PetscSolver(LinearSolver):
    """PETSc KSP (CG + GAMG by default, or MUMPS Cholesky) for the symmetric tangent.

    Parameters
    ----------
    ksp_type : str
        PETSc Krylov method (``"cg"``; ``"preonly"`` for a direct solve).
    pc_type : str
        Preconditioner (``"gamg"``; ``"cholesky"`` for MUMPS ``L D L^T``).
    rtol : float
        Relative residual tolerance of the Krylov method.
    max_it : int
        Krylov iteration limit; exceeding it raises :class:`LinearSolveError`.
    factor_solver : str, optional
        Package of a ``cholesky``/``lu`` factorisation (default ``"mumps"``
        when the build has it, else ``"petsc"``).
    options : dict, optional
        Extra entries of the PETSc options database (keys without the
        leading ``-``), applied with this solver's private prefix.
    comm : petsc4py Comm, optional
        Communicator (default ``PETSc.COMM_SELF``: the serial use; the
        distributed runner passes ``COMM_WORLD``).
    """

    name = "petsc"

    def __init__(
        self,
        ksp_type: str = "cg",
        pc_type: str = "gamg",
        rtol: float = 1e-10,
        max_it: int = 2000,
        factor_solver: str | None = None,
        options: dict[str, Any] | None = None,
        comm: Any = None,
    ) -> None:
        super().__init__()
        PETSc = import_petsc()
        if ksp_type not in KSP_TYPES:
            raise ValueError(f"petsc ksp_type {ksp_type!r} unknown; choose one of {KSP_TYPES}")
        if pc_type not in PC_TYPES:
            raise ValueError(f"petsc pc_type {pc_type!r} unknown; choose one of {PC_TYPES}")
        if not 0 < rtol < 1:
            raise ValueError(f"petsc rtol must be in (0, 1), got {rtol!r}")
        self._PETSc = PETSc
        self.comm = comm if comm is not None else PETSc.COMM_SELF
        self.ksp_type, self.pc_type = ksp_type, pc_type
        self.direct = pc_type in ("cholesky", "lu")
        if factor_solver is None:
            factor_solver = "mumps" if has_mumps() else "petsc"
        if factor_solver == "petsc" and self.direct and self.comm.getSize() > 1:
            raise ValueError("PETSc's own factorisation is serial: install MUMPS for parallel")
        self.factor_solver = factor_solver
        self.rtol, self.max_it = float(rtol), int(max_it)
        self.prefix = f"pldem{next(_instances)}_"
        opts = PETSc.Options()
        extra = dict(options or {})
        if pc_type == "cholesky" and factor_solver == "mumps":
            # MUMPS reports the inertia only with null-pivot detection (ICNTL(24) = 1) and,
            # for a distributed factor, with ScaLAPACK off for the root node (ICNTL(13) = 1)
            extra.setdefault("mat_mumps_icntl_24", 1)
            if self.comm.getSize() > 1:
                extra.setdefault("mat_mumps_icntl_13", 1)
        for key, value in extra.items():
            key = str(key).lstrip("-")
            opts[self.prefix + key] = "" if value is None else str(value)
        self.options = extra
        self.ksp = PETSc.KSP().create(comm=self.comm)
        self.ksp.setOptionsPrefix(self.prefix)
        self.ksp.setType(ksp_type)
        self.ksp.setTolerances(rtol=self.rtol, atol=0.0, max_it=self.max_it)
        pc = self.ksp.getPC()
        pc.setType(pc_type)
        if self.direct:
            pc.setFactorSolverType(factor_solver)
        self.ksp.setFromOptions()
        self._mat: Any = None
        self._pattern: tuple[Array, Array] | None = None
        self._x: Any = None
        self._b: Any = None

    # -- PETSc objects ------------------------------------------------------------
    def near_nullspace(self, A: Any, vectors: Array | list[Any] | None) -> None:
        """Attach rigid-body modes (``[f_local, k]`` array or PETSc vectors) to ``A`` for GAMG."""
        if vectors is None or self.pc_type != "gamg":
            return
        PETSc = self._PETSc
        if isinstance(vectors, np.ndarray):
            vecs = []
            for k in range(vectors.shape[1]):
                v = A.createVecRight()
                v.getArray()[:] = vectors[:, k]
                vecs.append(v)
        else:
            vecs = [v.copy() for v in vectors]
        ns = PETSc.NullSpace().create(vectors=orthonormal_vectors(vecs), comm=self.comm)
        A.setNearNullSpace(ns)

    def solve_petsc(self, A: Any, b: Any, x: Any, rtol: float | None = None) -> int:
        """Solve ``A x = b`` for PETSc objects (any communicator); returns the iterations.

        ``rtol``: the relative residual the caller needs (an inexact Newton step
        asks for little), never below the solver's own ``rtol``; None: its own.

        Raises
        ------
        NotPositiveDefiniteError
            CG met negative curvature, or the Cholesky factor has negative pivots.
        LinearSolveError
            Any other failure.
        """
        PETSc = self._PETSc
        R = PETSc.KSP.ConvergedReason
        t0 = time.perf_counter()
        tol = self.rtol if rtol is None else max(float(rtol), self.rtol)
        try:
            _, atol, divtol, max_it = self.ksp.getTolerances()  # as the options set them
            self.ksp.setTolerances(rtol=tol, atol=atol, divtol=divtol, max_it=max_it)
            self.ksp.setOperators(A)
            self.ksp.setUp()
            if self.direct and self.pc_type == "cholesky":
                nneg, nzero, _ = self.ksp.getPC().getFactorMatrix().getInertia()
                if nneg > 0 or nzero > 0:
                    raise NotPositiveDefiniteError(
                        f"PETSc {self.factor_solver} Cholesky: {nneg} negative and "
                        f"{nzero} zero pivots"
                    )
            t1 = time.perf_counter()
            self.ksp.solve(b, x)
        except PETSc.Error as exc:
            raise LinearSolveError(f"PETSc {self.describe()}: {exc}") from exc
        finally:
            self.stats["factorizations"] += 1
        t2 = time.perf_counter()
        its = int(self.ksp.getIterationNumber())
        self._count_solve(t1 - t0, t2 - t1, its)
        reason = self.ksp.getConvergedReason()
        if reason in (R.DIVERGED_INDEFINITE_PC, R.DIVERGED_INDEFINITE_MAT):
            raise NotPositiveDefiniteError(f"PETSc {self.ksp_type}: indefinite (reason {reason})")
        if not self.direct and reason >= 0 and b.dot(x) <= 0.0 and b.norm() > 0.0:
            # PETSc's CG flags only a *change* of sign of the curvature; b.x = b.A^-1 b <= 0
            # certifies that A is not positive definite (a negative definite A, for one)
            raise NotPositiveDefiniteError(f"PETSc {self.ksp_type}: b.x <= 0 (not definite)")
        if reason < 0:
            raise LinearSolveError(
                f"PETSc {self.describe()} did not converge (reason {reason}, {its} iterations)"
            )
        return its

    def _serial_matrix(self, A: sp.spmatrix) -> Any:
        """A PETSc SeqAIJ copy of ``A``, reusing the previous one when the pattern is the same."""
        PETSc = self._PETSc
        csr = sp.csr_matrix(A)
        csr.sort_indices()
        indptr = csr.indptr.astype(PETSc.IntType)
        indices = csr.indices.astype(PETSc.IntType)
        same = (
            self._pattern is not None
            and np.array_equal(self._pattern[0], indptr)
            and np.array_equal(self._pattern[1], indices)
        )
        if not same:
            n = csr.shape[0]
            csr_arrays = (indptr, indices, csr.data)
            self._mat = PETSc.Mat().createAIJ((n, n), csr=csr_arrays, comm=self.comm)
            self._mat.setOption(PETSc.Mat.Option.SYMMETRIC, True)
            self._pattern = (indptr, indices)
            self._x, self._b = self._mat.createVecs()
        else:
            self._mat.zeroEntries()
            self._mat.setValuesCSR(indptr, indices, csr.data)
            self._mat.assemble()
        return self._mat

    # -- LinearSolver interface ---------------------------------------------------
    def _solve(self, A: sp.spmatrix, b: Array, modes: Array | None, rtol: float | None) -> Array:
        """Solve the SciPy system ``A x = b`` on one process (a SeqAIJ copy of ``A``)."""
        if self.comm.getSize() != 1:
            raise LinearSolveError("a scipy matrix is a serial system: use COMM_SELF")
        mat = self._serial_matrix(A)
        self.near_nullspace(mat, modes)
        self._b.getArray()[:] = b
        self._x.set(0.0)
        self.solve_petsc(mat, self._b, self._x, rtol)
        x = self._x.getArray().copy()
        if not np.all(np.isfinite(x)):
            raise LinearSolveError("PETSc returned a non-finite solution")
        return x

    def describe(self) -> str:
        """One line for the run log."""
        if self.direct:
            return f"petsc ({self.ksp_type} + {self.factor_solver} {self.pc_type})"
        return f"petsc ({self.ksp_type} + {self.pc_type}, rtol {self.rtol:g})"
