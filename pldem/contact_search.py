"""Contact search for new neighbours: a skin neighbour list that grows the pair table.

Contract
--------
The pair table of :func:`pldem.bonds.find_pairs` holds the pairs within the
horizon in the reference state.  Pieces that move into *new* neighbours would
pass through each other; :class:`NeighbourList` finds those neighbours as the
geometry changes and appends them to the table as contact-only pairs
(``bonded = False``, ``cut_by = CutCause.CONTACT``) with the granular law of
Eqs. 9-10 (docs/model.md, "Contact search for new neighbours").

* A *build* at displacements ``u`` [n, dim] (mm) finds, with
  ``scipy.spatial.cKDTree`` on the current positions ``x = X + u``, every pair
  ``i < j`` with ``|x_j - x_i| <= r_i + r_j + margin`` (``margin`` = the skin,
  mm); those not yet in the table are appended (:func:`extend_model`, in
  ``(i, j)`` order).  The table only grows: existing pair indices, bond states
  and removals keep their meaning.
* A build is *due* when some particle has moved more than ``margin / 2`` since
  the last build (:meth:`NeighbourList.due`): until then no pair that is not in
  the table can have come within contact (each end moved less than half the
  margin), so one ``max |u - u_build|`` per step is the whole cost of a step
  without a build.
* The implicit run builds after a load step at the step's start with the
  margin widened by twice the step's largest displacement, and solves the step
  again when a new pair came within contact on the way (:func:`approached`).
* A new pair gets the constants a broken bond between the same two particles
  gets from :func:`pldem.model.build_model`: contact at
  ``r_c = min(r_i + r_j, L)`` with ``L = |X_j - X_i|`` its reference distance
  (so ``r_i + r_j`` for every pair beyond the horizon), the case's ``K0`` at
  first contact, ``s_c = r_c eps_c / (s_d/R - 1)`` and the exponent ``n_c``.

Serial only: the distributed runs refuse the search (one line, exit 2).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from .bonds import CutCause, PairTable
from .model import Model, PairConstants, pair_constants
from .options import Options, option
from .specs import Boolean, Number
from .state import State

Array = NDArray[np.float64]
IndexArray = NDArray[np.int64]


def near_pairs(positions: Array, radii: Array, margin: float, sort: bool = True) -> IndexArray:
    """Every pair ``(i, j)``, ``i < j``, with ``|x_j - x_i| <= r_i + r_j + margin``.

    Parameters
    ----------
    positions : ndarray, shape [n, dim]
        Current positions (mm).
    radii : ndarray, shape [n]
        Particle radii (mm).
    margin : float
        Distance beyond touching (mm), >= 0.
    sort : bool
        Return the pairs in lexicographic order (independent of the tree); False
        leaves them in the tree's order (a build sorts only the new ones).

    Returns
    -------
    ndarray of int, shape [k, 2]
    """
    tree = cKDTree(positions)
    cut = 2.0 * float(radii.max()) + margin
    pairs = tree.query_pairs(cut, output_type="ndarray").astype(np.int64)
    if pairs.size == 0:
        return np.zeros((0, 2), dtype=np.int64)
    pairs.sort(axis=1)
    i, j = pairs[:, 0], pairs[:, 1]
    d = positions[j] - positions[i]
    dist = np.sqrt(np.einsum("kd,kd->k", d, d))
    keep = dist <= radii[i] + radii[j] + margin
    pairs = pairs[keep]
    return pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))] if sort else pairs


def pair_keys(table: PairTable, n: int) -> IndexArray:
    """Sorted keys ``i n + j`` [m] of the pairs of ``table`` (for :func:`new_pairs`)."""
    return np.sort(table.i * n + table.j)


def new_pairs(
    table: PairTable, candidates: IndexArray, n: int, known: IndexArray | None = None
) -> IndexArray:
    """The rows of ``candidates`` [k, 2] (``i < j``) that are not in ``table``; [k', 2].

    ``known`` is :func:`pair_keys` of ``table`` when the caller keeps it.
    """
    if candidates.shape[0] == 0:
        return candidates
    if known is None:
        known = pair_keys(table, n)
    keys = candidates[:, 0] * n + candidates[:, 1]
    pos = np.searchsorted(known, keys)
    found = np.zeros(keys.shape, dtype=bool)
    inside = pos < known.size
    found[inside] = known[pos[inside]] == keys[inside]
    return candidates[~found]


def extend_model(model: Model, added: IndexArray) -> Model:
    """``model`` with the pairs ``added`` [k, 2] appended as contact-only pairs.

    Their constants are exactly those :func:`pldem.model.build_model` gives the
    same pairs (:func:`pldem.model.pair_constants`, elementwise), so a
    model extended in two stages equals one extended once.  With the many-body
    term, each particle's energy share ``1 / (pairs of i)`` counts the new
    pairs (they carry no bond, so ``W_i`` and the term's stiffness are unchanged).
    """
    if added.shape[0] == 0:
        return model
    p = model.pairs
    i, j = added[:, 0].astype(np.int64), added[:, 1].astype(np.int64)
    x = model.particles.positions
    length = np.linalg.norm(x[j] - x[i], axis=1)
    bonded = np.zeros(i.size, dtype=bool)
    cut = np.full(i.size, CutCause.CONTACT, dtype=np.int8)
    extra = PairTable(i, j, length, bonded, cut)
    e = pair_constants(model.particles, extra, model.law, closed_at_touch=model.closed_at_touch)
    c = model.constants
    constants = PairConstants(
        **{f: np.concatenate([getattr(c, f), getattr(e, f)]) for f in c.__dataclass_fields__}
    )
    pairs = PairTable(
        np.concatenate([p.i, i]),
        np.concatenate([p.j, j]),
        np.concatenate([p.length, length]),
        np.concatenate([p.bonded, bonded]),
        np.concatenate([p.cut_by, cut]),
    )
    volumetric = model.volumetric
    if volumetric is not None:
        n = model.particles.count
        count = np.bincount(pairs.i, minlength=n) + np.bincount(pairs.j, minlength=n)
        share = np.where(count > 0, 1.0 / np.maximum(count, 1), 0.0).astype(float)
        volumetric = replace(volumetric, share=share)
    return replace(model, pairs=pairs, constants=constants, volumetric=volumetric)


def extend_state(state: State, added: int) -> State:
    """``state`` with ``added`` contact-only pairs appended (``intact`` False, no history).

    The caches (response, internal force) are dropped: they have the old pair count.
    """
    st = state.copy()
    st.intact = np.concatenate([st.intact, np.zeros(added, dtype=bool)])
    if st.max_elongation is not None:
        st.max_elongation = np.concatenate([st.max_elongation, np.zeros(added)])
    st.response = None
    st.internal_force = None
    return st


@dataclass(frozen=True)
class ContactOptions(Options):
    """``[contact]``: the search for new neighbours (docs/model.md, "Contact search")."""

    search: bool = option(
        False,
        Boolean(),
        "",
        "search for new neighbours during the run (serial only): pieces that move into "
        "particles beyond their reference horizon touch them through the granular law "
        "(Eqs. 9-10) instead of passing through",
    )
    skin: float = option(
        0.5,
        Number(0.0, open_low=True),
        "spacings",
        "margin of the neighbour list beyond touching; the list is rebuilt once a particle "
        "has moved half of it",
    )

    def search_options(self, spacing: float) -> SearchOptions | None:
        """The :class:`SearchOptions` on a lattice of ``spacing`` (mm); None when off."""
        return SearchOptions(self.skin * spacing) if self.search else None


@dataclass(frozen=True)
class SearchOptions:
    """``[contact]``: the search for new neighbours.

    Parameters
    ----------
    skin : float
        The list's margin beyond touching (mm): pairs within ``r_i + r_j + skin``
        are listed; a build is due once a particle has moved ``skin / 2``.
    """

    skin: float

    def __post_init__(self) -> None:
        if not (np.isfinite(self.skin) and self.skin > 0):
            raise ValueError(f"contact skin must be > 0 (mm), got {self.skin!r}")


class NeighbourList:
    """The skin neighbour list of one run: when to build, and the pairs it added.

    Parameters
    ----------
    options : SearchOptions
    base_pairs : int
        Pairs of the table before any search (the case's own).

    Attributes
    ----------
    builds : int
        Builds so far (the first, at the start state, included).
    build_u : ndarray, shape [n, dim], or None
        Displacements (mm) of the last build.
    margin : float
        Margin (mm) of the last build: ``skin``, or more after a load step that
        moved particles farther than the skin allowed (:meth:`build`).
    """

    def __init__(self, options: SearchOptions, base_pairs: int) -> None:
        self.options = options
        self.base_pairs = int(base_pairs)
        self.builds = 0
        self.build_u: Array | None = None
        self.margin = float(options.skin)
        self._known: IndexArray | None = None  # pair_keys of the table of the last build
        self._known_count = -1

    def moved(self, u: Array) -> float:
        """Largest particle displacement since the last build (mm); inf before the first."""
        if self.build_u is None:
            return float("inf")
        d = u - self.build_u
        return float(np.sqrt(np.max(np.einsum("nd,nd->n", d, d)))) if d.size else 0.0

    def due(self, u: Array) -> bool:
        """Whether some particle moved more than half the margin since the last build."""
        return self.moved(u) > 0.5 * self.margin

    def build(self, model: Model, u: Array, margin: float | None = None) -> Model:
        """Build the list at ``u`` [n, dim] (mm); return ``model`` with its new pairs appended.

        ``margin`` (mm, at least the skin) widens the list for one build: the
        implicit run passes ``skin + 2 d`` when a load step moved particles up to
        ``d`` beyond what the last list covered.
        """
        m = self.options.skin if margin is None else max(float(margin), self.options.skin)
        n = model.particles.count
        if self._known is None or self._known_count != model.pairs.count:
            self._known = pair_keys(model.pairs, n)
        cand = near_pairs(model.particles.positions + u, model.particles.radii, m, sort=False)
        added = new_pairs(model.pairs, cand, n, self._known)
        added = added[np.lexsort((added[:, 1], added[:, 0]))]
        self.builds += 1
        self.build_u = np.array(u, dtype=float)
        self.margin = m
        grown = extend_model(model, added)
        if added.shape[0]:
            self._known = np.sort(np.concatenate([self._known, added[:, 0] * n + added[:, 1]]))
        self._known_count = grown.pairs.count
        return grown

    def added_pairs(self, model: Model) -> IndexArray:
        """The pairs the searches appended to ``model`` [k, 2] (what a checkpoint keeps)."""
        return np.stack([model.pairs.i[self.base_pairs :], model.pairs.j[self.base_pairs :]], 1)

    def snapshot(self, model: Model) -> dict[str, Array]:
        """Arrays from which :meth:`restore` rebuilds the list and the grown table, bit for bit."""
        return {
            "contact_pairs": self.added_pairs(model).astype(np.int64),
            "contact_build_u": np.zeros((0,)) if self.build_u is None else self.build_u.copy(),
            "contact_builds": np.array(self.builds, dtype=np.int64),
            "contact_margin": np.array(self.margin),
        }

    def restore(self, model: Model, snapshot: dict[str, Array]) -> Model:
        """Take up :meth:`snapshot`; return the base ``model`` with the saved pairs appended."""
        if "contact_pairs" not in snapshot:
            return model
        added = np.asarray(snapshot["contact_pairs"], dtype=np.int64).reshape(-1, 2)
        bu = np.asarray(snapshot["contact_build_u"], dtype=float)
        self.build_u = bu.copy() if bu.size else None
        self.builds = int(snapshot["contact_builds"])
        self.margin = float(snapshot["contact_margin"])
        return extend_model(model, added)


def approached(model: Model, u0: Array, u1: Array, first: int) -> int:
    """Pairs from index ``first`` on that came within contact on the way from ``u0`` to ``u1``.

    Each pair's relative position is taken to move on the straight line between its
    values at ``u0`` and ``u1`` [n, dim] (mm); counted are the pairs whose closest
    approach on it is below contact (``r < r_c = L - g0``): overlapping at ``u1``, or
    carried through each other and out during the step.
    """
    if first >= model.pairs.count:
        return 0
    k = np.arange(first, model.pairs.count)
    i, j = model.pairs.i[k], model.pairs.j[k]
    d0 = model.constants.offset[k] + (u0[j] - u0[i])
    step = (u1[j] - u1[i]) - (u0[j] - u0[i])
    a = np.einsum("kd,kd->k", step, step)
    t = np.clip(-np.einsum("kd,kd->k", d0, step) / np.where(a > 0, a, 1.0), 0.0, 1.0)
    closest = d0 + t[:, None] * step
    r_min = np.sqrt(np.einsum("kd,kd->k", closest, closest))
    touch = model.pairs.length[k] - model.constants.contact_gap[k]
    return int(np.count_nonzero(r_min < touch))
