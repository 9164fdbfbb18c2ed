"""Partition the particles over MPI ranks: a graph partition of the pair network.

Contract
--------
:func:`partition_particles` returns ``owner`` [n], the rank owning each
particle, identical on every rank.  Methods:

``ptscotch`` / ``parmetis``
    PETSc ``MatPartitioning`` of the pair graph (every
    pair, bonded or contact-only, is an edge: the tangent couples
    them all, so the edge cut is the halo exchanged per iteration).
    The graph is handed over distributed, each rank giving a
    contiguous block of particle rows.

``rcb``
    Recursive coordinate bisection (the fallback without a graph
    partitioner): split along the longest extent, counts
    proportional to the number of parts on each side.

``auto``
    ``ptscotch`` if the PETSc build has it, else ``parmetis``, else ``rcb``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from ..model import Model

IndexArray = NDArray[np.int64]
METHODS = ("auto", "ptscotch", "parmetis", "rcb")


def resolve_method(method: str) -> str:
    """The concrete method ``auto`` stands for in this PETSc build."""
    if method not in METHODS:
        raise ValueError(f"partition method {method!r} unknown; choose one of {METHODS}")
    if method != "auto":
        return method
    from ..petsc_solver import import_petsc

    PETSc = import_petsc()
    for name in ("ptscotch", "parmetis"):
        if PETSc.Sys.hasExternalPackage(name):
            return name
    return "rcb"


def recursive_bisection(positions: NDArray[np.float64], nparts: int) -> IndexArray:
    """Part [n] of every point from recursive coordinate bisection into ``nparts`` parts.

    The loop runs over parts (``2 nparts - 1`` splits), never over points.
    """
    n = positions.shape[0]
    part = np.zeros(n, dtype=np.int64)
    todo = [(np.arange(n), 0, nparts)]
    while todo:
        idx, first, k = todo.pop()
        if k == 1 or idx.size == 0:
            part[idx] = first
            continue
        x = positions[idx]
        axis = int(np.argmax(x.max(axis=0) - x.min(axis=0)))
        k_lo = k // 2
        cut = int(round(idx.size * k_lo / k))
        # stable sort on (coordinate, index): the same split on every rank
        order = np.lexsort((idx, x[:, axis]))
        todo.append((idx[order[:cut]], first, k_lo))
        todo.append((idx[order[cut:]], first + k_lo, k - k_lo))
    return part


def pair_graph(model: Model) -> sp.csr_matrix:
    """Symmetric particle adjacency [n, n] of every pair (no diagonal)."""
    n = model.particles.count
    i, j = model.pairs.i, model.pairs.j
    data = np.ones(2 * i.size, dtype=np.int8)
    g = sp.csr_matrix((data, (np.concatenate([i, j]), np.concatenate([j, i]))), shape=(n, n))
    g.sum_duplicates()
    g.sort_indices()
    return g


def _graph_partition(model: Model, comm: Any, method: str) -> IndexArray:
    """PETSc MatPartitioning of the pair graph; every rank passes a block of rows."""
    from ..petsc_solver import import_petsc

    PETSc = import_petsc()
    size, rank = comm.getSize(), comm.getRank()
    n = model.particles.count
    g = pair_graph(model)
    bounds = np.linspace(0, n, size + 1).round().astype(np.int64)
    lo, hi = int(bounds[rank]), int(bounds[rank + 1])
    indptr = (g.indptr[lo : hi + 1] - g.indptr[lo]).astype(PETSc.IntType)
    indices = g.indices[g.indptr[lo] : g.indptr[hi]].astype(PETSc.IntType)
    adj = PETSc.Mat().createAIJ(((hi - lo, n), (hi - lo, n)), csr=(indptr, indices), comm=comm)
    adj.assemble()
    mp = PETSc.MatPartitioning().create(comm=comm)
    mp.setType(method)
    mp.setAdjacency(adj)
    mp.setFromOptions()
    is_ = PETSc.IS()
    mp.apply(is_)
    local = np.asarray(is_.getIndices(), dtype=np.int64)
    owner = np.concatenate(comm.tompi4py().allgather(local))
    mp.destroy()
    adj.destroy()
    return owner


def partition_particles(model: Model, comm: Any, method: str = "auto") -> IndexArray:
    """Rank [n] owning each particle; the same array on every rank of ``comm``.

    Parameters
    ----------
    model : Model
        The (replicated) reference model.
    comm : petsc4py Comm
    method : {"auto", "ptscotch", "parmetis", "rcb"}

    Raises
    ------
    ValueError
        When a part ends up empty (more ranks than the model can feed).
    """
    size = comm.getSize()
    n = model.particles.count
    if size == 1:
        return np.zeros(n, dtype=np.int64)
    method = resolve_method(method)
    if method == "rcb":
        owner = recursive_bisection(model.particles.positions, size)
    else:
        owner = _graph_partition(model, comm, method)
    counts = np.bincount(owner, minlength=size)
    if np.any(counts == 0):
        raise ValueError(f"partition of {n} particles over {size} ranks leaves a rank empty")
    return owner
