"""The ghost exchange of an explicit run: owners' displacements into the ghosts' rows.

Contract
--------
:class:`GhostExchange` is the ``exchange`` of :func:`pldem.dynamics.integrate` on
a rank of a distributed run: after the rank has moved the free DOFs of the
particles it owns, ``exchange(u)`` writes the values their owners computed into
its ghosts' free DOFs (a PETSc ghosted vector over the free DOFs in the PETSc
numbering of :func:`~pldem.parallel.decomposition.decompose`: the owned block,
then the ghosts).  The prescribed DOFs are not exchanged: every rank sets its
own from the load path.  One forward scatter per step; nothing is reduced.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..petsc_solver import import_petsc
from .comm import MPIComm
from .decomposition import Decomposition

Array = NDArray[np.float64]


class GhostExchange:
    """Copy owned free DOFs to the ranks that hold them as ghosts.

    Parameters
    ----------
    dec : Decomposition
        This rank's share and PETSc numbering.
    comm : MPIComm
    """

    def __init__(self, dec: Decomposition, comm: MPIComm) -> None:
        PETSc = import_petsc()
        self._insert = PETSc.InsertMode.INSERT
        self._forward = PETSc.ScatterMode.FORWARD
        self.k = dec.n_owned_free
        ghosts = dec.free_global[self.k :].astype(PETSc.IntType)
        self.x = PETSc.Vec().createGhost(ghosts, size=(self.k, dec.n_free), comm=comm.petsc)
        self.free = dec.share.model.layout.free  # local free DOFs [f_local], owned first

    def __call__(self, u: Array) -> None:
        """Fill the ghost free DOFs of the flat local displacement ``u`` [n_local * dim]."""
        free, k = self.free, self.k
        with self.x.localForm() as lf:
            lf.getArray()[:k] = u[free[:k]]
        self.x.ghostUpdate(self._insert, self._forward)
        with self.x.localForm() as lf:
            u[free[k:]] = lf.getArray()[k:]
