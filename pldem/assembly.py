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


def pair_geometry(model: Model, u: Array) -> tuple[Array, Array, Array]:
    """Current lengths ``r`` [m], elongations ``r - L`` [m] (mm) and unit vectors ``p`` [m, dim].

    The elongation is formed as ``(2 d0.du + du.du) / (r + L)`` from the
    reference offset ``d0`` and the relative displacement ``du``, which keeps
    full relative precision even for strains of 1e-9 in a large body.
    """
    du = u[model.pairs.j] - u[model.pairs.i]
    d0 = model.constants.offset
    d = d0 + du
    r = np.sqrt(np.einsum("md,md->m", d, d))
    L = model.pairs.length
    e = np.einsum("md,md->m", 2.0 * d0 + du, du) / (r + L)
    return r, e, d / r[:, None]


def shifted_distance(model: Model, e: Array, intact: NDArray[np.bool_]) -> Array:
    """``s = r - r0`` from the elongation ``e = r - L`` [m] (cohesive or contact hard core)."""
    c = model.constants
    return e + np.where(intact, model.pairs.length - c.r0, model.pairs.length - c.contact_r0)


def pair_response(
    model: Model, u: Array, intact: NDArray[np.bool_], clip: bool = True
) -> PairResponse:
    """Evaluate all pairs at displacement ``u`` [n, dim] with bond states ``intact`` [m].

    ``clip=False`` returns the exact (possibly negative) cohesive stiffness instead
    of the paper's ``max(K, 0)``.
    """
    c = model.constants
    law = model.law
    r, e, p = pair_geometry(model, u)
    s = shifted_distance(model, e, intact)
    F = np.zeros_like(r)
    K = np.zeros_like(r)
    energy = np.zeros_like(r)
    b = np.flatnonzero(intact)
    if b.size:
        sb, Rb = s[b], c.R[b]
        F[b] = pl.lj_force(sb, Rb, law.K0, law.n)
        K[b] = (pl.lj_tangent_stiffness if clip else pl.lj_stiffness)(sb, Rb, law.K0, law.n)
        # reference energy -D removed so that energy is zero at the stress-free state
        energy[b] = pl.lj_energy(sb, Rb, law.K0, law.n) + pl.well_depth(law.K0, Rb, law.n)
    in_contact = np.zeros_like(intact)
    if model.contact:
        q = np.flatnonzero(~intact)
        q = q[s[q] < c.contact_s[q]]
        if q.size:
            in_contact[q] = True
            sq, sc, cc, nc = s[q], c.contact_s[q], c.contact_c[q], law.contact_exponent
            F[q] = pl.contact_force(sq, sc, cc, nc)
            K[q] = pl.contact_stiffness(sq, sc, cc, nc)
            energy[q] = pl.contact_energy(sq, sc, cc, nc)
    return PairResponse(F, K, s, r, p, energy, in_contact)


def internal_force(model: Model, resp: PairResponse) -> Array:
    """Internal force vector ``f = dPhi/du`` [n * dim] (N)."""
    n, dim = model.particles.count, model.dim
    fp = resp.F[:, None] * resp.p  # force on j is -F p, on i +F p ... as dPhi/dx_j = F p
    f = np.zeros((n, dim))
    for d in range(dim):  # dim <= 3 iterations, each vectorised over pairs
        f[:, d] = np.bincount(model.pairs.j, fp[:, d], n) - np.bincount(model.pairs.i, fp[:, d], n)
    return f.ravel()


def pair_blocks(resp: PairResponse) -> Array:
    """Pair stiffness blocks ``k_e = K p p^T + F/r (I - p p^T)``, shape [m, dim, dim]."""
    ppT = resp.p[:, :, None] * resp.p[:, None, :]
    dim = resp.p.shape[1]
    geo = (resp.F / resp.r)[:, None, None]
    return resp.K[:, None, None] * ppT + geo * (np.eye(dim)[None] - ppT)


def apply_blocks(model: Model, blocks: Array, v: Array) -> Array:
    """Matrix-free product of the full tangent with ``v`` [n * dim]; returns [n * dim]."""
    n, dim = model.particles.count, model.dim
    vv = v.reshape(n, dim)
    t = np.einsum("mab,mb->ma", blocks, vv[model.pairs.j] - vv[model.pairs.i])
    out = np.zeros((n, dim))
    for d in range(dim):
        out[:, d] = np.bincount(model.pairs.j, t[:, d], n) - np.bincount(model.pairs.i, t[:, d], n)
    return out.ravel()


class TangentPattern:
    """Cached CSC pattern and scatter map of the free-free tangent block.

    Built once per model (O(m) vectorised work); :meth:`assemble` then costs a
    gather and a ``bincount``.

    Parameters
    ----------
    model : Model
    """

    def __init__(self, model: Model) -> None:
        dim = model.dim
        m = model.pairs.count
        fi = model.layout.free_index
        nf = model.layout.free.size
        a = np.arange(dim)
        # block order: (i,i) +, (j,j) +, (i,j) -, (j,i) -
        pa = np.stack([model.pairs.i, model.pairs.j, model.pairs.i, model.pairs.j])
        pb = np.stack([model.pairs.i, model.pairs.j, model.pairs.j, model.pairs.i])
        rows = (pa[:, :, None, None] * dim + a[None, None, :, None]).repeat(dim, axis=3)
        cols = (pb[:, :, None, None] * dim + a[None, None, None, :]).repeat(dim, axis=2)
        rows, cols = fi[rows.ravel()], fi[cols.ravel()]
        # value index into the flattened [m, dim, dim] block array, and sign
        local = np.arange(m * dim * dim)
        value_index = np.tile(local, 4)
        sign = np.repeat(np.array([1.0, 1.0, -1.0, -1.0]), m * dim * dim)
        keep = (rows >= 0) & (cols >= 0)
        rows, cols = rows[keep], cols[keep]
        self.value_index = value_index[keep]
        self.sign = sign[keep]
        # every free DOF gets a diagonal slot (used by fragment rows and shifts)
        diag = np.arange(nf)
        all_rows = np.concatenate([rows, diag])
        all_cols = np.concatenate([cols, diag])
        keys = all_cols.astype(np.int64) * nf + all_rows  # CSC order: by column, then row
        uniq, inverse = np.unique(keys, return_inverse=True)
        self.slot = inverse[: rows.size]
        self.diag_slot = inverse[rows.size :]
        self.nnz = uniq.size
        self.indices = (uniq % nf).astype(np.int32)
        col_of = uniq // nf
        self.indptr = np.searchsorted(col_of, np.arange(nf + 1)).astype(np.int32)
        self.row_of_slot = self.indices.astype(np.int64)
        self.col_of_slot = col_of
        self.n = nf

    def assemble(self, blocks: Array, active: NDArray[np.bool_] | None = None) -> sp.csc_matrix:
        """Assemble the free-free tangent from pair blocks [m, dim, dim].

        Parameters
        ----------
        blocks : ndarray, shape [m, dim, dim]
            Pair stiffness blocks (N/mm).
        active : ndarray of bool, shape [f], optional
            Free DOFs that take part in the solve; inactive ones get identity
            rows and columns scaled to the mean diagonal.
        """
        data = np.bincount(
            self.slot, weights=self.sign * blocks.reshape(-1)[self.value_index], minlength=self.nnz
        )
        if active is not None and not np.all(active):
            data *= active[self.row_of_slot] & active[self.col_of_slot]
            scale = np.mean(data[self.diag_slot][active]) if np.any(active) else 1.0
            data[self.diag_slot[~active]] = scale
        return sp.csc_matrix((data, self.indices, self.indptr), shape=(self.n, self.n))
