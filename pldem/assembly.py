"""Lifting the pair laws to the system: pair response, internal force, sparse tangent.

Contract
--------
* :func:`pair_response` evaluates every pair of a :class:`~pldem.model.Model`
  at displacements ``u`` [n, dim] (mm) with bond states ``intact`` [m]:
  intact bonds follow the cohesive law (Eqs. 11-13), the others the repulsive
  contact law (Eqs. 9-10).  Returns forces ``F`` [m] (N, + in tension),
  tangent stiffness ``K`` [m] (N/mm, clipped at 0 for the cohesive law),
  shifted distances ``s`` [m], lengths ``r`` [m], unit vectors ``p`` [m, dim]
  and energies ``energy`` [m] (N mm, zero at the reference state).
* :func:`internal_force` sums pair forces to particles: ``f`` [n * dim] with
  ``f = dPhi/du`` (so equilibrium is ``f = f_ext``).
* :class:`TangentPattern` caches, once per model, the CSC sparsity pattern of
  the free-free block of the tangent and the scatter indices from pair blocks
  ``k_e = K p p^T + F / r (I - p p^T)`` into it.  Broken bonds keep their slots
  (explicit zeros), so a symbolic factorisation stays valid for the whole run.
  Deactivated DOFs (free fragments) get identity rows, again without changing
  the pattern.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from . import kernels as kn
from . import many_body as mb
from . import pair_laws as pl
from .model import Model

Array = NDArray[np.float64]


@dataclass(frozen=True)
class PairResponse:
    """Response of every pair, arrays of shape [m] (``p``: [m, dim])."""

    F: Array
    K: Array
    s: Array
    r: Array
    p: Array
    energy: Array
    in_contact: NDArray[np.bool_]
    volumetric_weight: Array | None = None
    """``L K / K0`` [m] (mm): the many-body term's ``G`` (:mod:`pldem.many_body`), or None."""
    volumetric_energy: Array | None = None
    """The many-body term's energy shares [m] (N mm), included in ``energy``, or None."""

    @property
    def bond_energy(self) -> Array:
        """The pair law's part of ``energy`` [m] (N mm): what a bond takes with it at removal.

        The many-body term's shares belong to the particles, whose energy stays
        (through their other pairs) when one of their bonds breaks.
        """
        if self.volumetric_energy is None:
            return self.energy
        return self.energy - self.volumetric_energy


def pair_geometry(
    model: Model, u: Array, pairs: NDArray[np.int64] | None = None
) -> tuple[Array, Array, Array]:
    """Current lengths ``r`` [m], elongations ``r - L`` [m] (mm) and unit vectors ``p`` [m, dim].

    The elongation is formed as ``(d0 + d).du / (r + L)`` (``d = d0 + du``)
    from the reference offset ``d0`` and the relative displacement ``du``,
    which keeps full relative precision even for strains of 1e-9 in a large
    body.  ``pairs`` [k] restricts the evaluation to those pairs.
    """
    i, j, d0, L = model.pairs.i, model.pairs.j, model.constants.offset, model.pairs.length
    if pairs is not None:
        i, j, d0, L = i[pairs], j[pairs], d0[pairs], L[pairs]
    du = u[j] - u[i]
    d = d0 + du
    r = np.sqrt(np.einsum("md,md->m", d, d))
    e = np.einsum("md,md->m", d0 + d, du) / (r + L)
    return r, e, d / r[:, None]


def shifted_distance(model: Model, e: Array, intact: NDArray[np.bool_]) -> Array:
    """``s = r - r0`` from the elongation ``e = r - L`` [m] (cohesive or contact hard core).

    Contact: ``s = s_c + g`` with the gap ``g = e + g0`` (``PairConstants.contact_gap``),
    so a contact-only pair at rest (``e = 0``) sits exactly at ``s = s_c``.
    """
    c = model.constants
    return np.where(intact, e + (model.pairs.length - c.r0), c.contact_s + (e + c.contact_gap))


def bond_law(
    model: Model,
    s: Array,
    e: Array,
    bonds: NDArray[np.int64] | None = None,
    max_elongation: Array | None = None,
) -> tuple[Array, Array, Array]:
    """Cohesive force, exact stiffness and energy of intact bonds (all, or ``bonds`` [k]).

    ``s`` and ``e`` are the shifted distances and elongations of those bonds
    (mm); ``max_elongation`` [m] is the damage history of every pair (ignored
    by a law without history).  The one place the law's options are read.
    """
    c, law = model.constants, model.law
    R = c.R if bonds is None else c.R[bonds]
    hist = None
    if law.history and max_elongation is not None:
        hist = max_elongation if bonds is None else max_elongation[bonds]
    return pl.cohesive_response(s, R, law.K0, law.n, law.softening, law.tail, hist, e)


def _cohesive_response(
    model: Model,
    u: Array,
    intact: NDArray[np.bool_],
    clip: bool,
    max_elongation: Array | None = None,
) -> tuple[Array, Array, Array, Array, Array, Array, Array]:
    """Numpy twin of :func:`pldem.kernels.pair_sweep`: ``F, K, energy, s, e, r, p``."""
    r, e, p = pair_geometry(model, u)
    s = shifted_distance(model, e, intact)
    F = np.zeros_like(r)
    K = np.zeros_like(r)
    energy = np.zeros_like(r)
    b = np.flatnonzero(intact)
    if b.size:
        # for an intact bond s - R is exactly the elongation: pass it so that force and
        # energy keep full precision at the tiny strains of linear-elastic checks
        every = b.size == intact.size  # no gathers while no bond has broken
        sb, eb = (s, e) if every else (s[b], e[b])
        # energy measured from the stress-free state (Phi + D)
        Fb, Kb, Eb = bond_law(model, sb, eb, None if every else b, max_elongation)
        if clip:
            np.maximum(Kb, 0.0, out=Kb)
        if every:
            F, K, energy = Fb, Kb, Eb
        else:
            F[b], K[b], energy[b] = Fb, Kb, Eb
    return F, K, energy, s, e, r, p


def pair_response(
    model: Model,
    u: Array,
    intact: NDArray[np.bool_],
    clip: bool = True,
    max_elongation: Array | None = None,
) -> PairResponse:
    """Evaluate all pairs at displacement ``u`` [n, dim] with bond states ``intact`` [m].

    ``clip=False`` returns the exact (possibly negative) cohesive stiffness instead
    of the paper's ``max(K, 0)``.  ``max_elongation`` [m] (mm) is the damage
    history of the bonds (:attr:`pldem.state.State.max_elongation`); None is an
    undamaged body, and a law without history ignores it.
    """
    c = model.constants
    law = model.law
    if kn.ENABLED:
        m, dim = c.offset.shape
        r, e, s, F, K, energy = (np.empty(m) for _ in range(6))
        p = np.empty((m, dim))
        if law.history and max_elongation is not None:
            e_max = np.ascontiguousarray(max_elongation, dtype=float)
        else:
            e_max = np.zeros(m)
        kn.pair_sweep(
            np.ascontiguousarray(u, dtype=float), model.pairs.i, model.pairs.j, c.offset,
            model.pairs.length, c.r0, c.contact_s, c.contact_gap,
            c.R, intact, float(law.K0), float(law.n), kn.integer_exponent(law.n), clip,
            pl.SHAPE_CODES[law.softening], float(law.tail), e_max,
            r, e, s, p, F, K, energy,
        )  # fmt: skip
    else:
        F, K, energy, s, e, r, p = _cohesive_response(model, u, intact, clip, max_elongation)
    in_contact = np.zeros_like(intact)
    if model.contact:
        q = np.flatnonzero(~intact)
        # contact while the gap e + g0 is negative: exact, whereas s < s_c would depend on
        # the round-off of s_c + gap (a pair at rest would touch or not by chance)
        gap = e[q] + c.contact_gap[q]
        # a granular assembly's touching pairs (gap 0) carry K0 and no force (Model)
        touching = gap == 0.0 if model.closed_at_touch else np.zeros(q.size, dtype=bool)
        closed = (gap < 0.0) | touching
        q, touching = q[closed], touching[closed]
        if q.size:
            in_contact[q] = True
            sq, sc, cc, nc = s[q], c.contact_s[q], c.contact_c[q], law.contact_exponent
            F[q] = pl.contact_force(sq, sc, cc, nc)
            K[q] = np.where(touching, law.K0, pl.contact_stiffness(sq, sc, cc, nc))
            energy[q] = pl.contact_energy(sq, sc, cc, nc)
    weight = energy_mb = None
    if model.volumetric is not None:  # Eq. 8: extra tension along the intact bonds
        pairs, law = model.pairs, model.law
        b = np.flatnonzero(intact)
        m, dm, ddm = (np.zeros_like(e) for _ in range(3))
        m[b], dm[b], ddm[b] = pl.dilatation_force(
            s[b], c.R[b], law.K0, law.n, law.softening, law.tail, e[b]
        )
        F_pair, K_pair, dK = mb.measured_force(e, law.K0, m, dm, ddm)
        F_pair, K_pair = np.where(intact, F_pair, 0.0), np.where(intact, K_pair, 0.0)
        F_mb, K_mb, energy_mb, weight = mb.volumetric_response(
            model.volumetric, pairs.i, pairs.j, pairs.length, law.K0, F_pair, K_pair, dK
        )
        F, energy = F + F_mb, energy + energy_mb
        K = K + K_mb if not clip else np.maximum(K + K_mb, 0.0)
    return PairResponse(F, K, s, r, p, energy, in_contact, weight, energy_mb)


def internal_force(model: Model, resp: PairResponse) -> Array:
    """Internal force vector ``f = dPhi/du`` [n * dim] (N)."""
    n, dim = model.particles.count, model.dim
    if kn.ENABLED:
        return kn.scatter_force(model.pairs.i, model.pairs.j, resp.F, resp.p, n).ravel()
    fp = resp.F[:, None] * resp.p  # force on j is -F p, on i +F p ... as dPhi/dx_j = F p
    f = np.zeros((n, dim))
    for d in range(dim):  # dim <= 3 iterations, each vectorised over pairs
        f[:, d] = np.bincount(model.pairs.j, fp[:, d], n) - np.bincount(model.pairs.i, fp[:, d], n)
    return f.ravel()


def pair_blocks(resp: PairResponse) -> Array:
    """Pair stiffness blocks ``k_e = K p p^T + F/r (I - p p^T)``, shape [m, dim, dim]."""
    dim = resp.p.shape[1]
    g = resp.F / resp.r
    # (K - g) p p^T + g I: one product and a diagonal add instead of two full products
    blocks = (resp.K - g)[:, None, None] * (resp.p[:, :, None] * resp.p[:, None, :])
    d = np.arange(dim)
    blocks[:, d, d] += g[:, None]
    return blocks


def apply_blocks(model: Model, blocks: Array, v: Array) -> Array:
    """Matrix-free product of the full tangent with ``v`` [n * dim]; returns [n * dim]."""
    n, dim = model.particles.count, model.dim
    vv = v.reshape(n, dim)
    t = np.einsum("mab,mb->ma", blocks, vv[model.pairs.j] - vv[model.pairs.i])
    out = np.zeros((n, dim))
    for d in range(dim):
        out[:, d] = np.bincount(model.pairs.j, t[:, d], n) - np.bincount(model.pairs.i, t[:, d], n)
    return out.ravel()


def apply_tangent(model: Model, resp: PairResponse, v: Array) -> Array:
    """Full tangent of ``resp`` times ``v`` [n * dim], without forming blocks; [n * dim].

    With the many-body term this includes its part beyond the pair blocks.
    """
    if not kn.ENABLED:
        out = apply_blocks(model, pair_blocks(resp), v)
    else:
        n, dim = model.particles.count, model.dim
        vv = np.ascontiguousarray(v, dtype=float).reshape(n, dim)
        i, j = model.pairs.i, model.pairs.j
        out = kn.tangent_product(i, j, resp.F, resp.K, resp.r, resp.p, vv).ravel()
    if model.volumetric is None:
        return out
    return out + many_body_product(model, resp, v)


def many_body_product(model: Model, resp: PairResponse, v: Array) -> Array:
    """The many-body part of the tangent (beyond the pair blocks) times ``v``; [n * dim].

    Zero without the term.
    """
    if model.volumetric is None:
        return np.zeros(model.n_dofs)
    assert resp.volumetric_weight is not None, "a response of pair_response carries it"
    pairs = model.pairs
    return mb.volumetric_product(
        model.volumetric, pairs.i, pairs.j, resp.volumetric_weight, resp.p, v
    )


def many_body_matrix(model: Model, resp: PairResponse) -> sp.csc_matrix:
    """The many-body part of the tangent assembled on the free DOFs, ``G^T D G`` [f, f].

    What :func:`many_body_product` applies matrix-free.  It couples the neighbours
    of a neighbour (about 3x the entries of the pair pattern), so the linear
    systems do not assemble it; ``benchmarks/many_body.py`` measures that
    alternative with it.
    """
    assert model.volumetric is not None and resp.volumetric_weight is not None
    pairs, free = model.pairs, model.layout.free
    G = mb.dilatation_jacobian(
        model.particles.count, pairs.i, pairs.j, resp.volumetric_weight, resp.p
    )[:, free]
    return (G.T @ sp.diags(model.volumetric.stiffness) @ G).tocsc()


class TangentPattern:
    """Cached CSC pattern and scatter map of the free-free tangent block.

    Built once per model from the *node* graph (pairs plus diagonal, ``2m + n``
    entries, one small sort) expanded analytically to degrees of freedom, so
    no sort over the ``4 m dim^2`` block entries is needed.  :meth:`assemble`
    then costs one sparse product for the diagonal node blocks and one gather
    (int32 indices) writing the values in CSC order.

    Parameters
    ----------
    model : Model
    """

    def __init__(self, model: Model) -> None:
        dim = model.dim
        n = model.particles.count
        m = model.pairs.count
        fi = model.layout.free_index
        nf = model.layout.free.size
        pi, pj = model.pairs.i, model.pairs.j
        # node-level entries (row I, col J): pairs both ways plus the diagonal, in CSC order
        rows_n = np.concatenate([pi, pj, np.arange(n)])
        cols_n = np.concatenate([pj, pi, np.arange(n)])
        order = np.lexsort((rows_n, cols_n))
        Is, Js = rows_n[order], cols_n[order]
        entry = np.empty_like(order)
        entry[order] = np.arange(order.size)
        e_ij, e_ji, e_diag = entry[:m], entry[m : 2 * m], entry[2 * m :]
        # free components per node and the rank of each free component within its node
        free = (fi >= 0).reshape(n, dim)
        nfree = free.sum(axis=1)
        rank: NDArray[np.int64] = np.cumsum(free, axis=1) - free
        # within-column offset of each node entry: exclusive cumsum of its rows' free counts
        weight = nfree[Is]
        csum = np.concatenate([[0], np.cumsum(weight)])
        col_start = np.searchsorted(Js, np.arange(n))  # first entry of each node column
        offset = csum[:-1] - csum[col_start[Js]]
        col_nnz = np.add.reduceat(weight, col_start) if Is.size else np.zeros(n, np.int64)
        free_nodes = model.layout.free // dim
        self.indptr = np.concatenate([[0], np.cumsum(col_nnz[free_nodes])]).astype(np.int64)
        self.nnz = int(self.indptr[-1])
        self.n = nf
        a = np.arange(dim)

        def slots(e: NDArray[np.int64]) -> NDArray[np.int64]:
            """Slot [len(e), dim, dim] of block entry (a, b) of node entries e; -1 if not free."""
            rows, cols = Is[e], Js[e]
            row_ok = free[rows][:, :, None]
            col_dof = fi[cols[:, None] * dim + a[None, :]]  # [k, dim] free index of column dofs
            col_ok = (col_dof >= 0)[:, None, :]
            start = self.indptr[np.maximum(col_dof, 0)][:, None, :]
            s = start + offset[e][:, None, None] + rank[rows][:, :, None]
            return np.where(row_ok & col_ok, s, -1)

        indices = np.empty(self.nnz, dtype=np.int64)
        row_dof = fi.reshape(n, dim)
        index_type = np.int32 if self.nnz < 2**31 - 1 else np.int64
        slot: dict[str, NDArray[np.integer]] = {}
        for name, e in (("ij", e_ij), ("ji", e_ji), ("diag", e_diag)):
            s = slots(e)
            r = np.broadcast_to(row_dof[Is[e]][:, :, None], s.shape)
            ok = s >= 0
            indices[s[ok]] = r[ok]
            slot[name] = s.astype(index_type)
        self.indices = indices.astype(np.int32)
        # slot of every block entry: [m, dim, dim] for (i, j) and (j, i), [n, dim, dim] for
        # the diagonal blocks (e_diag is in node order); -1 where a DOF is prescribed
        self._slot_ij, self._slot_ji, self._slot_diag = slot["ij"], slot["ji"], slot["diag"]
        dd = self._slot_diag[:, a, a]  # [n, dim]
        self.diag_slot = np.empty(nf, dtype=np.int64)
        okd = dd >= 0
        self.diag_slot[fi.reshape(n, dim)[okd]] = dd[okd]
        self._indptr32 = self.indptr.astype(np.int32)
        self._pairs = (pi, pj)
        self._n, self._dim, self._m = n, dim, m
        self._gather: NDArray[np.integer] | None = None  # numpy path, built on first use
        self._incidence: sp.csr_matrix | None = None
        self._active_key: NDArray[np.bool_] | None = None
        self._masked: NDArray[np.int64] = np.zeros(0, dtype=np.int64)

    def _numpy_maps(self) -> tuple[NDArray[np.integer], sp.csr_matrix]:
        """Gather map and node-pair incidence of the numpy assembly, built once."""
        if self._gather is None:
            m, n, dim2 = self._m, self._n, self._dim * self._dim
            # slot k takes ext[gather[k]] from ext = [-blocks.flat (off-diagonal), diagonal
            # node blocks.flat, 0]; each off-diagonal slot has exactly one pair
            m_flat, n_flat = m * dim2, n * dim2
            gather = np.full(self.nnz, m_flat + n_flat, dtype=np.int64)
            src = np.arange(m_flat)
            for s in (self._slot_ij.reshape(-1), self._slot_ji.reshape(-1)):
                gather[s[s >= 0]] = src[s >= 0]
            s_d = self._slot_diag.reshape(-1)
            gather[s_d[s_d >= 0]] = m_flat + np.flatnonzero(s_d >= 0)
            index_type = np.int32 if m_flat + n_flat < 2**31 - 1 else np.int64
            self._gather = gather.astype(index_type)
            # diagonal blocks = incidence [n, m] @ blocks.reshape(m, dim^2)
            pi, pj = self._pairs
            self._incidence = sp.csr_matrix(
                (np.ones(2 * m), (np.concatenate([pi, pj]), np.tile(np.arange(m), 2))),
                shape=(n, m),
            )
        return self._gather, self._incidence

    def _mask_for(self, active: NDArray[np.bool_]) -> NDArray[np.int64]:
        """Slots coupling an inactive DOF (zeroed), cached until ``active`` changes."""
        if self._active_key is None or not np.array_equal(active, self._active_key):
            cols = np.repeat(np.arange(self.n), np.diff(self.indptr))
            keep = active[self.indices] & active[cols]
            self._masked = np.flatnonzero(~keep)
            self._active_key = active.copy()
        return self._masked

    def assemble(self, blocks: Array, active: NDArray[np.bool_] | None = None) -> sp.csc_matrix:
        """Assemble the free-free tangent from pair blocks [m, dim, dim].

        Parameters
        ----------
        blocks : ndarray, shape [m, dim, dim]
            Pair stiffness blocks (N/mm); symmetric, so the (j, i) block equals (i, j).
        active : ndarray of bool, shape [f], optional
            Free DOFs that take part in the solve; inactive ones get identity
            rows and columns scaled to the mean diagonal.
        """
        dim2 = self._dim * self._dim
        gather, incidence = self._numpy_maps()
        bm = blocks.reshape(self._m, dim2)
        ext = np.empty(self._m * dim2 + self._n * dim2 + 1)
        np.negative(bm.reshape(-1), out=ext[: self._m * dim2])
        ext[self._m * dim2 : -1] = (incidence @ bm).reshape(-1)
        ext[-1] = 0.0
        return self._finish(np.take(ext, gather), active)

    def assemble_response(
        self,
        resp: PairResponse,
        active: NDArray[np.bool_] | None = None,
        out: Array | None = None,
    ) -> sp.csc_matrix:
        """Assemble the free-free tangent straight from a pair response (no block array).

        The same matrix as ``assemble(pair_blocks(resp), active)``, in one compiled
        pass over the pairs when :mod:`pldem.kernels` is enabled.  ``out`` [nnz]
        receives the values (and is the returned matrix's ``data``): a caller
        that reuses one buffer must be done with the previous matrix.
        """
        if not kn.ENABLED:
            A = self.assemble(pair_blocks(resp), active)
            if out is not None:
                out[:] = A.data
                A.data = out
            return A
        data = np.empty(self.nnz) if out is None else out
        pi, pj = self._pairs
        kn.tangent_values(
            pi, pj, resp.F, resp.K, resp.r, resp.p,
            self._slot_ij, self._slot_ji, self._slot_diag, data,
        )  # fmt: skip
        return self._finish(data, active)

    def _finish(self, data: Array, active: NDArray[np.bool_] | None) -> sp.csc_matrix:
        """Identity rows for inactive DOFs, then the CSC matrix on the cached pattern."""
        if active is not None and not np.all(active):
            data[self._mask_for(active)] = 0.0
            scale = np.mean(data[self.diag_slot][active]) if np.any(active) else 1.0
            data[self.diag_slot[~active]] = scale
        A = sp.csc_matrix((data, self.indices, self._indptr32), shape=(self.n, self.n))
        # rows ascend within every column by construction: spare CHOLMOD's check (a pass)
        A.has_sorted_indices = True
        return A
