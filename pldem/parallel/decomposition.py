"""Domain decomposition: each rank's owned particles, ghosts, local pairs and DOF maps.

Contract
--------
:func:`decompose` splits the (replicated) :class:`~pldem.model.Model` by the
``owner`` array of :func:`~pldem.parallel.partition.partition_particles` into
rank ``rank``'s :class:`Decomposition`:

* ``share``: the rank's :class:`~pldem.share.Share` -- local particles (the owned
  ones sorted by global index, then the ghosts: the other ends of pairs that
  touch an owned particle, sorted), local pairs (every pair with an owned end, so
  the internal force and the tangent *rows* of owned particles are complete
  locally; pairs cut by the partition are evaluated on both ranks), a local
  :class:`~pldem.model.Model` on which the kernels of :mod:`pldem.assembly` run
  unchanged, and the ownership masks: a pair is counted by the owner of its first
  particle, a DOF by the owner of its particle;
* with the many-body term of Eq. 8 (:mod:`pldem.many_body`) a second ghost ring:
  the force of a bond ``(i, j)`` needs ``g_j``, hence ``S_j``, a sum over *every*
  bond of ``j``, and the tangent product at an owned row needs ``S``'s
  derivative at the first ring too.  So the local pairs are every pair with an
  end owned *or in the first ring*, their other ends are ghosts as well, and the
  local term (:func:`~pldem.many_body.restrict_volumetric`) keeps ``W_i`` and the
  energy shares of the whole body and gives the second ring zero stiffness (its
  ``S_i`` is incomplete; no owned row needs its ``g_i``).  Forces, energies of
  owned pairs and tangent products at owned DOFs are then those of the whole
  model;
* the PETSc numbering of the free DOFs: rank ``r`` owns the contiguous block of
  its owned particles' free DOFs; ``free_global`` [f_local] maps local free DOFs
  (owned first, then ghosts) to it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..bonds import PairTable
from ..constraints import DofLayout
from ..friction import Friction
from ..loads import restrict_loads
from ..many_body import restrict_volumetric
from ..model import Model, PairConstants
from ..particles import Particles
from ..share import SERIAL, Comm, Share

IndexArray = NDArray[np.int64]


@dataclass(frozen=True)
class Decomposition:
    """One rank's share of the model and its PETSc numbering.

    Made by :func:`decompose`; the module contract gives the local numbering.

    Attributes
    ----------
    share : Share
    free_global : ndarray of int, shape [f_local]
        PETSc index of each local free DOF; the first ``n_owned_free`` are owned.
    n_owned_free : int
    n_free : int
        Global number of free DOFs.
    """

    share: Share
    free_global: IndexArray
    n_owned_free: int
    n_free: int


def petsc_numbering(model: Model, owner: IndexArray) -> tuple[IndexArray, IndexArray]:
    """PETSc index [n * dim] of every DOF (-1 if prescribed) and free DOFs per rank [size]."""
    dim = model.dim
    fi = model.layout.free_index
    free = model.layout.free
    rank_of_free = owner[free // dim]
    order = np.argsort(rank_of_free, kind="stable")  # by rank, then global DOF
    index = np.full(fi.size, -1, dtype=np.int64)
    index[free[order]] = np.arange(free.size)
    counts = np.bincount(rank_of_free, minlength=int(owner.max()) + 1)
    return index, counts


def decompose(
    model: Model, owner: IndexArray, rank: int, size: int, comm: Comm = SERIAL
) -> Decomposition:
    """Rank ``rank``'s :class:`Decomposition` of ``model`` for partition ``owner`` [n]."""
    n, dim = model.particles.count, model.dim
    pi, pj = model.pairs.i, model.pairs.j
    mine = owner == rank
    # complete: the particles all of whose pairs are local (the owned ones, and with the
    # many-body term also the first ghost ring, so that its S_i is a sum over all its bonds)
    complete = mine
    pairs = np.flatnonzero(mine[pi] | mine[pj])
    if model.volumetric is not None:
        complete = mine.copy()
        complete[pi[pairs]] = True
        complete[pj[pairs]] = True
        pairs = np.flatnonzero(complete[pi] | complete[pj])
    owned = np.flatnonzero(mine)
    ends = np.concatenate([pi[pairs], pj[pairs]])
    ghosts = np.unique(ends[~mine[ends]])
    particles = np.concatenate([owned, ghosts])
    to_local = np.full(n, -1, dtype=np.int64)
    to_local[particles] = np.arange(particles.size)
    pair_local = np.full(model.pairs.count, -1, dtype=np.int64)
    pair_local[pairs] = np.arange(pairs.size)

    p = model.particles
    lp = Particles(
        p.positions[particles],
        p.radii[particles],
        p.volumes[particles],
        p.arrangement,
        p.spacing,
        p.thickness,
    )
    tab = model.pairs
    lt = PairTable(
        to_local[pi[pairs]],
        to_local[pj[pairs]],
        tab.length[pairs],
        tab.bonded[pairs],
        tab.cut_by[pairs],
    )
    c = model.constants
    lc = PairConstants(*(getattr(c, f)[pairs] for f in PairConstants.__dataclass_fields__))
    # local DOF layout: the global one restricted to the local particles
    gdofs = (particles[:, None] * dim + np.arange(dim)[None, :]).reshape(-1)
    gfi = model.layout.free_index[gdofs]
    value = np.full(n * dim, np.nan)
    value[model.layout.prescribed] = model.layout.prescribed_values
    lfree = np.flatnonzero(gfi >= 0)
    lpres = np.flatnonzero(gfi < 0)
    lfi = np.full(gdofs.size, -1, dtype=np.int64)
    lfi[lfree] = np.arange(lfree.size)
    layout = DofLayout(lpres, value[gdofs[lpres]], lfree, lfi)
    volumetric = None
    if model.volumetric is not None:
        volumetric = restrict_volumetric(model.volumetric, particles, complete[particles])
    loads = restrict_loads(model.loads, particles)
    friction = None
    if model.friction is not None:  # the local frictional pairs (every one with an owned end)
        fr = model.friction
        kept = pair_local[fr.pairs] >= 0
        friction = Friction(pair_local[fr.pairs[kept]], fr.mu[kept], fr.stiffness[kept])
    local = Model(
        lp, lt, model.law, (), lc, layout, model.contact, volumetric, loads,
        closed_at_touch=model.closed_at_touch, friction=friction,
    )  # fmt: skip

    index, counts = petsc_numbering(model, owner)
    dof_owned = np.zeros(gdofs.size, dtype=bool)
    dof_owned[: owned.size * dim] = True
    share = Share(
        model=local,
        reference=model,
        comm=comm,
        particles=particles,
        pairs=pairs,
        n_owned=int(owned.size),
        pair_owned=owner[pi[pairs]] == rank,
        free_owned=dof_owned[lfree],
        prescribed_owned=dof_owned[lpres],
        dof_owned=dof_owned,
        _pair_local=pair_local,
        _particle_local=to_local,
    )
    return Decomposition(
        share=share,
        free_global=index[gdofs[lfree]],
        n_owned_free=int(counts[rank]) if rank < counts.size else 0,
        n_free=int(model.layout.free.size),
    )
