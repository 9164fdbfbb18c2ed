"""The distributed linear system: MPIAIJ tangent rows of owned DOFs, ghosted vectors, reductions.

Contract
--------
:class:`DistributedSystem` owns, for one :class:`~pldem.parallel.decomposition.Decomposition`:

* a preallocated PETSc ``MPIAIJ`` matrix [f, f] whose rows on this rank are
  the owned free DOFs.  Its values come from the serial
  :class:`~pldem.assembly.TangentPattern` of the local model: the tangent is
  symmetric, so CSC *column* ``k`` of the local matrix is row ``k``, and the
  columns of owned DOFs are complete (every pair touching an owned particle
  is local).  The CSR-with-global-columns pattern and the permutation that
  sorts it are computed once; :meth:`assemble` is then one gather;
* a ghosted solution vector whose local form is ``[owned free, ghost free]``
  in local free-DOF order, so a solve followed by :meth:`ghost_values`
  gives the increment of every local free DOF;
* global reductions over the communicator (sum, max, logical and), each one
  ``MPI_Allreduce``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..assembly import TangentPattern
from .decomposition import Decomposition

Array = NDArray[np.float64]


class DistributedSystem:
    """PETSc objects and reductions of one rank.

    Parameters
    ----------
    dec : Decomposition
    comm : petsc4py Comm
    """

    def __init__(self, dec: Decomposition, comm: Any) -> None:
        from ..petsc_solver import import_petsc

        PETSc = import_petsc()
        self.PETSc = PETSc
        self.dec = dec
        self.comm = comm
        self.mpi = comm.tompi4py()
        self.pattern = TangentPattern(dec.local)
        pat = self.pattern
        k = dec.n_owned_free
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
            ((k, n), (k, n)), csr=(self._indptr, self._cols, np.zeros(nnz)), comm=comm
        )
        self.A.setOption(PETSc.Mat.Option.SYMMETRIC, True)
        self.A.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, True)
        ghosts = dec.free_global[k:].astype(PETSc.IntType)
        self.x = PETSc.Vec().createGhost(ghosts, size=(k, n), comm=comm)
        self.b = self.A.createVecLeft()

    # -- reductions -------------------------------------------------------------
    def reduce(
        self, sums: Sequence[float], flags: Sequence[bool]
    ) -> tuple[list[float], list[bool]]:
        """Global sums of ``sums`` and logical ands of ``flags`` in one ``MPI_Allreduce``."""
        from mpi4py import MPI

        local = np.array([float(v) for v in sums] + [0.0 if f else 1.0 for f in flags])
        out = np.empty_like(local)
        self.mpi.Allreduce(local, out, op=MPI.SUM)
        n = len(sums)
        return out[:n].tolist(), [bool(v == 0.0) for v in out[n:]]

    def sum(self, value: float) -> float:
        """Global sum of a float."""
        from mpi4py import MPI

        return float(self.mpi.allreduce(float(value), op=MPI.SUM))

    def sums(self, values: Array) -> Array:
        """Global element-wise sum of an array (same shape on every rank)."""
        from mpi4py import MPI

        values = np.ascontiguousarray(values, dtype=float)
        out = np.empty_like(values)
        self.mpi.Allreduce(values, out, op=MPI.SUM)
        return out

    def max(self, value: float) -> float:
        """Global maximum of a float."""
        from mpi4py import MPI

        return float(self.mpi.allreduce(float(value), op=MPI.MAX))

    def all(self, flag: bool) -> bool:
        """Global logical and."""
        from mpi4py import MPI

        return bool(self.mpi.allreduce(bool(flag), op=MPI.LAND))

    def allgather(self, values: NDArray) -> NDArray:
        """Concatenation over ranks (in rank order) of 1D arrays."""
        return np.concatenate(self.mpi.allgather(np.asarray(values)))

    # -- assembly and solution --------------------------------------------------
    def assemble(self, blocks: Array, active: NDArray[np.bool_] | None, shift: Array | None = None):
        """Set the owned rows of the tangent from the local pair blocks [m_local, dim, dim].

        ``active`` [f_local] as in :meth:`TangentPattern.assemble`; ``shift``
        [n_owned_free] is added to the owned diagonal (the Levenberg fallback).
        """
        csc = self.pattern.assemble(blocks, active)
        data = csc.data
        if shift is not None:
            data = data.copy()
            data[self.pattern.diag_slot[: self.dec.n_owned_free]] += shift
        self.A.setValuesCSR(self._indptr, self._cols, data[: self._nnz][self._perm])
        self.A.assemble()
        return csc

    def owned_diagonal(self, csc) -> Array:
        """Diagonal [n_owned_free] of the owned rows of a local CSC tangent."""
        return csc.data[self.pattern.diag_slot[: self.dec.n_owned_free]]

    def set_rhs(self, owned: Array) -> None:
        """Right-hand side from its owned entries [n_owned_free]."""
        self.b.getArray()[:] = owned

    def ghost_values(self) -> Array:
        """Solution at every local free DOF [f_local] (owned, then ghosts)."""
        PETSc = self.PETSc
        self.x.ghostUpdate(PETSc.InsertMode.INSERT, PETSc.ScatterMode.FORWARD)
        with self.x.localForm() as lf:
            return lf.getArray().copy()
