"""Fracture between load steps: which bonds break, and which pieces fall free.

Contract
--------
* :func:`bonds_to_break` picks, among intact bonds past their breaking
  distance ``s_break`` (``s_d`` of Eq. 13 under the paper's brittle rule, the
  end ``s_f`` of the softening branch otherwise), the ones to remove now:
  ``"all"`` of them, or the ``"critical"`` one (largest ``s / s_break``)
  together with those within ``batch_tolerance`` of it.
* :func:`spent_bonds` are softened bonds past ``s_f`` of a law whose force is
  zero there (``pldem.pair_laws.ZERO_FORCE_BRANCHES``: linear, exponential,
  bilinear): removing them changes no force, so they go all at once without
  re-equilibration.
* :func:`update_damage` raises the damage history of the softening bonds to
  the converged state and books the energy it dissipates.
* :func:`find_fragments` labels connected components of the intact-bond graph
  (``scipy.sparse.csgraph``) and marks those holding no prescribed DOF as free:
  their particles leave the linear system so rigid-body modes never reach a
  factorisation.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.sparse.csgraph import connected_components

from .assembly import PairResponse, bond_law
from .model import Model
from .pair_laws import ZERO_FORCE_BRANCHES, peak_ratio
from .share import SERIAL, Comm

STRATEGIES = ("all", "critical")


def spent_bonds(model: Model, resp: PairResponse, intact: NDArray[np.bool_]) -> NDArray[np.int64]:
    """Intact bonds past ``s_f`` whose law has no force left there (``ZERO_FORCE_BRANCHES``).

    Their force and stiffness are exactly zero, so breaking them leaves the
    equilibrium unchanged (their stored energy, zero once the damage history
    has reached them, goes to ``dissipated``).  Empty for other laws.
    """
    if model.law.softening not in ZERO_FORCE_BRANCHES:
        return np.zeros(0, dtype=np.int64)
    return np.flatnonzero(intact & (resp.s >= model.constants.s_break))


def update_damage(
    model: Model,
    intact: NDArray[np.bool_],
    max_elongation: NDArray[np.float64] | None,
    resp: PairResponse,
) -> tuple[NDArray[np.float64] | None, PairResponse, NDArray[np.float64] | None]:
    """Raise the damage history to a converged state and find what the growth dissipates.

    Called once per accepted equilibrium (a load step or a re-equilibration
    after bond removal), never inside Newton iterations: during a solve the
    history is that of the last converged state, so the law is a function of
    the displacements and its energy an incremental potential (Newton's line
    search relies on it).

    Parameters
    ----------
    model : Model
        The (local) model of the pairs below.
    intact : ndarray of bool, shape [m]
        Bond states of the converged state.
    max_elongation : ndarray, shape [m], or None
        The history before the update (mm); None for a law without one.
    resp : PairResponse
        The converged state's pair response, evaluated with that history.

    Returns
    -------
    max_elongation : ndarray, shape [m], or None
        The new history (mm): ``max(old, r - L)`` on intact bonds past the peak.
    resp : PairResponse
        The response with the energies of the updated bonds now the stored
        (free) energy ``(1 - d) Phi_e``; forces and stiffnesses are unchanged.
    dissipated : ndarray, shape [m], or None
        Energy each pair's damage growth dissipated (N mm, >= 0): the drop of
        the incremental potential to the stored energy at the same
        displacement; zeros when no history grew, None only for a law without
        a history (so that every process of a distributed run sums it).
    """
    old = max_elongation
    if not model.law.history or old is None:
        return old, resp, None
    R = model.constants.R
    e = resp.s - R  # s - R is the elongation of an intact bond
    # below the peak the history does not enter the law (damage starts at s_d)
    grow = np.flatnonzero(intact & (e > old) & (e > (peak_ratio(model.law.n) - 1.0) * R))
    if grow.size == 0:
        return old, resp, np.zeros_like(resp.energy)
    new = old.copy()
    new[grow] = e[grow]
    _, _, stored = bond_law(model, resp.s[grow], e[grow], grow, new)
    energy = resp.energy.copy()
    lost = np.zeros_like(energy)
    # the pair law's part only: the force, hence the many-body term's energy, is the same
    # on both sides of the update (the bond is on its loading branch)
    lost[grow] = resp.bond_energy[grow] - stored
    energy[grow] -= lost[grow]
    return new, replace(resp, energy=energy), lost


def bonds_to_break(
    s: NDArray[np.float64],
    s_d: NDArray[np.float64],
    intact: NDArray[np.bool_],
    strategy: str = "critical",
    batch_tolerance: float = 0.01,
    owned: NDArray[np.bool_] | None = None,
    comm: Comm = SERIAL,
) -> NDArray[np.int64]:
    """Indices of the bonds to remove now.

    Parameters
    ----------
    s, s_d : ndarray, shape [m]
        Shifted distance and breaking distance (``s_break``) of every pair (mm).
    intact : ndarray of bool, shape [m]
        Current bond states.
    strategy : {"all", "critical"}
        Remove every bond past ``s_d``, or the most critical one plus those whose
        ``s / s_d`` is within ``batch_tolerance`` (relative) of the largest.
    batch_tolerance : float
        Relative band for the ``"critical"`` strategy.
    owned : ndarray of bool, shape [m], optional
        In a distributed run, the pairs this process proposes (each pair is owned
        by one process); the largest ratio is then the maximum over ``comm``.
    comm : Comm
        The processes (default: one).
    """
    if strategy not in STRATEGIES:
        raise ValueError(f"unknown fracture strategy {strategy!r}; choose one of {STRATEGIES}")
    ratio = np.where(intact if owned is None else intact & owned, s / s_d, 0.0)
    over = np.flatnonzero(ratio > 1.0)
    if strategy == "all":
        return over
    top = comm.max(float(ratio[over].max()) if over.size else 0.0)
    return over[ratio[over] >= top * (1.0 - batch_tolerance)]


def find_fragments(
    model: Model, intact: NDArray[np.bool_]
) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
    """Label connected pieces and find the free ones.

    Pieces are joined by intact bonds, and in a granular assembly
    (:attr:`pldem.model.Model.closed_at_touch`) by the contacts touching at rest too.

    Returns
    -------
    fragment : ndarray of int, shape [n]
        Component label per particle, 0 for the largest constrained piece,
        then by first particle index.
    active : ndarray of bool, shape [n]
        ``False`` for particles in a piece with no prescribed DOF.
    """
    n = model.particles.count
    if model.closed_at_touch:  # a granular assembly: touching particles hold each other
        b = np.flatnonzero(intact | (model.constants.contact_gap == 0.0))
    else:
        b = np.flatnonzero(intact)
    graph = sp.coo_matrix(
        (np.ones(b.size), (model.pairs.i[b], model.pairs.j[b])), shape=(n, n)
    ).tocsr()
    ncomp, labels = connected_components(graph, directed=False)
    held = np.zeros(ncomp, dtype=bool)
    constrained = np.unique(model.layout.prescribed // model.dim)
    held[labels[constrained]] = True
    sizes = np.bincount(labels, minlength=ncomp)
    # relabel deterministically: largest held piece first, then by first particle
    first = np.full(ncomp, n, dtype=np.int64)
    np.minimum.at(first, labels, np.arange(n))
    main = np.argmax(np.where(held, sizes, -1)) if held.any() else 0
    order = np.argsort(np.where(np.arange(ncomp) == main, -1, first), kind="stable")
    relabel = np.empty(ncomp, dtype=np.int64)
    relabel[order] = np.arange(ncomp)
    return relabel[labels], held[labels]
