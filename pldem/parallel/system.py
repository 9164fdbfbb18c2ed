"""The distributed tangent system: MPIAIJ rows of the owned DOFs, ghost exchange, PETSc solves.

Contract
--------
:class:`DistributedSystem` is the :class:`~pldem.linear_system.TangentSystem` of
one rank of a distributed run, for a
:class:`~pldem.parallel.decomposition.Decomposition`:

* a preallocated PETSc ``MPIAIJ`` matrix [f, f] whose rows on this rank are the
  owned free DOFs.  Its values come from the :class:`~pldem.assembly.TangentPattern`
  of the local model: the tangent is symmetric, so CSC *column* ``k`` of the
  local matrix is row ``k``, and the columns of owned DOFs are complete (every
  pair touching an owned particle is local).  The CSR-with-global-columns
  pattern and the permutation that sorts it are computed once; an assembly is
  then one compiled pass and one gather;
* a ghosted solution vector whose local form is ``[owned free, ghost free]`` in
  local free-DOF order, so a solve returns the increment of every local free DOF
  (the ghost exchange);
* a :class:`~pldem.petsc_solver.PetscSolver` over the ranks (MUMPS ``L D L^T``
  by default, CG + GAMG with the rigid-body near-nullspace for ``"amg"``), and
  MUMPS LU as the direct fallback.

Nothing is kept between Newton solves (no factor to downdate), so
:meth:`~DistributedSystem.snapshot` is empty and a checkpoint of a distributed
run holds only the state.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from ..assembly import PairResponse, TangentPattern
from ..linear_solvers import rigid_body_modes
from ..linear_system import (
    MANY_BODY_PRECONDITIONER_RTOL,
    WholeTangent,
    flexible_cg,
    flexible_gmres,
    many_body_operator,
    shift_scale,
)
from ..petsc_solver import PetscSolver, has_mumps, import_petsc
from .comm import MPIComm
from .decomposition import Decomposition

Array = NDArray[np.float64]


def petsc_options(spec: Any, mumps: bool) -> dict:
    """PETSc solver options for a linear-solver spec of the case.

    A ``("petsc", {...})`` spec is used as given; ``"amg"`` becomes CG + GAMG; any
    other name (``auto``, ``cholmod``, ``splu``) the distributed direct solver
    (MUMPS ``L D L^T``, whose inertia flags indefinite tangents as CHOLMOD does).
    """
    if isinstance(spec, (tuple, list)) and len(spec) == 2 and spec[0] == "petsc":
        return dict(spec[1])
    name = spec if isinstance(spec, str) else spec[0]
    if name == "petsc":
        return {}
    if name == "amg" or not mumps:
        return {"ksp_type": "cg", "pc_type": "gamg"}
    return {"ksp_type": "preonly", "pc_type": "cholesky"}


class DistributedSystem:
    """The tangent system of one rank (see the module contract).

    Parameters
    ----------
    dec : Decomposition
    comm : MPIComm
    linear_solver : str or (str, dict)
        The case's linear-solver spec (mapped by :func:`petsc_options`).
    """

    def __init__(self, dec: Decomposition, comm: MPIComm, linear_solver: Any = "auto") -> None:
        PETSc = import_petsc()
        self.PETSc = PETSc
        self.dec = dec
        self.comm = comm
        local = dec.share.model
        self.pattern = TangentPattern(local)
        pat = self.pattern
        k = dec.n_owned_free
        self.k = k
        nnz = int(pat.indptr[k])
        rows = np.repeat(np.arange(k), np.diff(pat.indptr[: k + 1]))
        cols = dec.free_global[pat.indices[:nnz]]
        # CSR rows of owned DOFs with sorted global columns (PETSc's CSR preallocation)
        self._perm = np.lexsort((cols, rows))
        self._indptr = pat.indptr[: k + 1].astype(PETSc.IntType)
        self._cols = cols[self._perm].astype(PETSc.IntType)
        self._nnz = nnz
        n = dec.n_free
        self.A = PETSc.Mat().createAIJ(
            ((k, n), (k, n)), csr=(self._indptr, self._cols, np.zeros(nnz)), comm=comm.petsc
        )
        self.A.setOption(PETSc.Mat.Option.SYMMETRIC, True)
        self.A.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, True)
        ghosts = dec.free_global[k:].astype(PETSc.IntType)
        self.x = PETSc.Vec().createGhost(ghosts, size=(k, n), comm=comm.petsc)
        self.b = self.A.createVecLeft()
        options = petsc_options(linear_solver, has_mumps())
        self.linear_solver = PetscSolver(**options, comm=comm.petsc)
        modes = rigid_body_modes(local.particles.positions, local.layout.free)[:k]
        self.linear_solver.near_nullspace(self.A, modes)
        self._fallback: PetscSolver | None = None
        self._values: Array | None = None
        self._data: Array | None = None
        self._resp: PairResponse | None = None
        self._active: NDArray[np.bool_] | None = None
        self._scale: Array | None = None
        self._shifted = False

    def describe(self) -> str:
        """The PETSc solver and the number of ranks."""
        return f"{self.linear_solver.describe()} on {self.comm.size} ranks"

    def begin(
        self,
        u: Array,
        intact: NDArray[np.bool_],
        active: NDArray[np.bool_],
        max_elongation: Array | None = None,
    ) -> None:
        """Nothing is kept between solves."""

    def _set(self, shift: float) -> None:
        """Owned rows of the assembled tangent (plus ``shift`` times the positive diagonal)."""
        assert self._values is not None, "assemble() first"
        data = self._values
        if shift:
            slots = self.pattern.diag_slot[: self.k]
            if self._scale is None:
                diag = data[slots]
                self._scale = shift_scale(diag, self.comm.max(float(np.abs(diag).max(initial=0))))
            data = data.copy()
            data[slots] += shift * self._scale
        self.A.setValuesCSR(self._indptr, self._cols, data[: self._nnz][self._perm])
        self.A.assemble()
        self._shifted = bool(shift)
        self._data = data

    def assemble(self, resp: PairResponse, active: NDArray[np.bool_]) -> None:
        """Assemble the local tangent of ``resp`` and set the owned rows."""
        if self._values is None or self._values.size != self.pattern.nnz:
            self._values = np.empty(self.pattern.nnz)
        self.pattern.assemble_response(resp, active, self._values)
        self._scale = None
        self._resp, self._active = resp, active
        self._set(0.0)

    def _solve(self, rhs: Array, solver: PetscSolver, rtol: float | None) -> Array:
        self.b.getArray()[:] = rhs[: self.k]
        self.x.set(0.0)
        solver.solve_petsc(self.A, self.b, self.x, rtol)
        PETSc = self.PETSc
        self.x.ghostUpdate(PETSc.InsertMode.INSERT, PETSc.ScatterMode.FORWARD)
        with self.x.localForm() as lf:
            return lf.getArray().copy()

    def solve(self, rhs: Array, rtol: float | None = None, shift: float = 0.0) -> Array:
        """Solve with the (shifted) tangent; returns every local free DOF [f_local]."""
        if shift or self._shifted:
            self._set(shift)
        if self.dec.share.model.volumetric is not None:
            return self._solve_many_body(rhs, rtol)
        return self._solve(rhs, self.linear_solver, rtol)

    def _whole_tangent(self, precondition: Callable[[Array], Array]) -> WholeTangent:
        """The whole tangent (the set pair matrix plus the many-body term) over the ranks.

        Its product uses the local CSC matrix of the set values: its rows of owned
        DOFs are complete, and so is the many-body part there, given the ghost
        values of the argument (the second ghost ring,
        :mod:`pldem.parallel.decomposition`).
        """
        assert self._data is not None and self._resp is not None, "assemble() first"
        pat = self.pattern
        A = sp.csc_matrix((self._data, pat.indices, pat.indptr), shape=(pat.n, pat.n))
        share = self.dec.share
        product = many_body_operator(share.model, A, self._resp, self._active)
        return WholeTangent(product, precondition, share, share.free_owned)

    def _solve_many_body(self, rhs: Array, rtol: float | None) -> Array:
        """:func:`~pldem.linear_system.flexible_cg` over the ranks.

        The PETSc solver of the pair tangent is the preconditioner; its solutions
        carry the ghost values the product needs.
        """

        def precondition(r: Array) -> Array:
            return self._solve(r, self.linear_solver, MANY_BODY_PRECONDITIONER_RTOL)

        return flexible_cg(self._whole_tangent(precondition), rhs, rtol, self.linear_solver.stats)

    def solve_direct(self, rhs: Array) -> Array:
        """MUMPS LU of the unshifted tangent (the counterpart of the serial SuperLU).

        With the many-body term: :func:`~pldem.linear_system.flexible_gmres` on the
        whole tangent, that LU of the pair part as its preconditioner.
        """
        if self._shifted:
            self._set(0.0)
        if self._fallback is None:
            self._fallback = PetscSolver("preonly", "lu", comm=self.comm.petsc)
        fallback = self._fallback
        if self.dec.share.model.volumetric is None:
            return self._solve(rhs, fallback, None)

        def precondition(r: Array) -> Array:
            return self._solve(r, fallback, None)

        return flexible_gmres(self._whole_tangent(precondition), rhs)

    def negative_pivots(self) -> int:
        """Not counted in distributed runs (-1)."""
        return -1

    def snapshot(self) -> dict[str, Array]:
        """Empty: nothing is kept between solves."""
        return {}

    def restore(self, snapshot: dict[str, Any]) -> None:
        """Nothing to rebuild (a serial run's factor in ``snapshot`` is ignored)."""
