"""One process's share of a model, and how its numbers add up over all processes.

Contract
--------
The engine (:mod:`pldem.equilibrium`, :mod:`pldem.loading`) is written once,
against a :class:`Share`:

* ``model``: the *local* :class:`~pldem.model.Model` this process evaluates and
  assembles: its particles ``[n_local]`` (the ones it owns first, then ghosts: the
  other ends of pairs that touch an owned particle), every pair with an owned end
  ``[m_local]``, and the local DOF layout (free DOFs ``[f_local]``, owned first);
  with the many-body term also a second ghost ring, whose pairs' responses are
  not exact: per-pair reductions read owned pairs only (``pair_owned``);
* ``reference``: the whole model, replicated on every process (positions, pair
  table, constants): bond states, fragments and removals are global and use it;
* the numbering: ``particles`` [n_local] and ``pairs`` [m_local] are the global ids
  of the local ones, and the ``*_owned`` masks mark the entries this process
  counts in global sums, so that every particle, pair and DOF counts once;
* ``comm``: a :class:`Comm` that adds up, takes maxima and gathers over processes.

A serial run is the one-process case of the same code: :func:`serial_share`
wraps the whole model, the numbering is the identity (``None``), every entry is
owned and :class:`SerialComm` returns its argument.  The reductions of a serial
share evaluate exactly the numpy expressions a code without the seam would
(``np.linalg.norm(v)``, ``float(a @ b)``, ``float(v.sum())``), so serial runs are
bit-identical to it.  A distributed share comes from
:func:`pldem.parallel.decomposition.decompose`.

Array conventions: local ``u`` is ``[n_local, dim]`` (mm); global bond states
``intact`` ``[m]``, particle flags ``active``/``fragment`` ``[n]``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from .model import Model

Array = NDArray[np.float64]
IndexArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


class Comm(Protocol):
    """Reductions over the processes of a run (MPI's, or the identity of one process)."""

    rank: int
    size: int

    def sum(self, value: float) -> float:
        """Sum of a float over processes."""
        ...

    def sums(self, values: Array) -> Array:
        """Element-wise sum of an array of the same shape on every process."""
        ...

    def max(self, value: float) -> float:
        """Maximum of a float over processes."""
        ...

    def all(self, flag: bool) -> bool:
        """Logical and over processes."""
        ...

    def allgather(self, values: NDArray) -> NDArray:
        """Concatenation, in process order, of 1D arrays."""
        ...

    def gather(self, value: Any) -> list[Any] | None:
        """The values of every process on process 0 (None elsewhere)."""
        ...

    def bcast(self, value: Any) -> Any:
        """Process 0's value, on every process."""
        ...


class SerialComm:
    """The reductions of one process: every one returns its argument."""

    rank = 0
    size = 1

    def sum(self, value: float) -> float:
        """``value``."""
        return value

    def sums(self, values: Array) -> Array:
        """``values``."""
        return values

    def max(self, value: float) -> float:
        """``value``."""
        return value

    def all(self, flag: bool) -> bool:
        """``flag``."""
        return flag

    def allgather(self, values: NDArray) -> NDArray:
        """``values``."""
        return values

    def gather(self, value: Any) -> list[Any] | None:
        """``[value]``."""
        return [value]

    def bcast(self, value: Any) -> Any:
        """``value``."""
        return value


SERIAL = SerialComm()
"""The one-process communicator."""


@dataclass(frozen=True)
class Share:
    """What one process holds of a model.

    Attributes
    ----------
    model : Model
        Local model (particles ``[n_local]``, pairs ``[m_local]``).
    reference : Model
        The whole model (replicated).
    comm : Comm
    particles : ndarray of int, shape [n_local], or None
        Global id of each local particle (owned first); None: the identity.
    pairs : ndarray of int, shape [m_local], or None
        Global id of each local pair; None: the identity.
    n_owned : int
        Number of owned particles (the first ``n_owned`` local ones).
    pair_owned : ndarray of bool, shape [m_local], or None
        Pairs counted by this process in global sums (None: all).
    free_owned : ndarray of bool, shape [f_local], or None
        Local free DOFs of owned particles (None: all).
    prescribed_owned : ndarray of bool, shape [c_local], or None
        Local prescribed DOFs of owned particles (None: all).
    dof_owned : ndarray of bool, shape [n_local * dim], or None
        Local DOFs of owned particles (None: all).
    """

    model: Model
    reference: Model
    comm: Comm = SERIAL
    particles: IndexArray | None = None
    pairs: IndexArray | None = None
    n_owned: int = 0
    pair_owned: BoolArray | None = None
    free_owned: BoolArray | None = None
    prescribed_owned: BoolArray | None = None
    dof_owned: BoolArray | None = None
    _pair_local: IndexArray | None = field(default=None, repr=False, compare=False)
    _particle_local: IndexArray | None = field(default=None, repr=False, compare=False)

    @property
    def distributed(self) -> bool:
        """Whether the model is split over more than one process."""
        return self.particles is not None

    # -- numbering --------------------------------------------------------------
    def local_pairs(self, values: NDArray) -> NDArray:
        """A global per-pair array ``[m, ...]`` restricted to the local pairs ``[m_local, ...]``."""
        return values if self.pairs is None else values[self.pairs]

    def local_particles(self, values: NDArray) -> NDArray:
        """A global per-particle array ``[n, ...]`` restricted to the local particles."""
        return values if self.particles is None else values[self.particles]

    def pair_index(self, global_ids: IndexArray) -> IndexArray:
        """Local index of each global pair id (-1 where the pair is not local)."""
        if self._pair_local is None:
            return global_ids
        return self._pair_local[global_ids]

    def particle_index(self, global_ids: IndexArray) -> IndexArray:
        """Local index of each global particle id (-1 where the particle is not local)."""
        if self._particle_local is None:
            return global_ids
        return self._particle_local[global_ids]

    def owned_particles(self, global_ids: IndexArray) -> IndexArray:
        """Local indices of those of ``global_ids`` that this process owns (in their order)."""
        if self._particle_local is None:
            return global_ids
        loc = self._particle_local[global_ids]
        return loc[(loc >= 0) & (loc < self.n_owned)]

    def global_pair_ids(self, local: IndexArray) -> IndexArray:
        """Global ids of local pairs."""
        return local if self.pairs is None else self.pairs[local]

    # -- reductions ---------------------------------------------------------------
    def norm(self, v: Array, owned: BoolArray | None) -> float:
        """Euclidean norm over processes of the owned entries of ``v``."""
        if owned is None:
            return float(np.linalg.norm(v))
        w = v[owned]
        return float(np.sqrt(self.comm.sum(float(w @ w))))

    def dot(self, a: Array, b: Array, owned: BoolArray | None) -> float:
        """Dot product over processes of the owned entries of ``a`` and ``b``."""
        if owned is None:
            return float(np.dot(a, b))
        return self.comm.sum(float(np.dot(a[owned], b[owned])))

    def total(self, values: Array, owned: BoolArray | None) -> float:
        """Sum over processes of the owned entries of ``values``."""
        if owned is None:
            return float(values.sum())
        return self.comm.sum(float(values[owned].sum()))

    def pair_total(self, values: Array, where: NDArray | None = None) -> float:
        """Global sum of a per-pair quantity ``values`` [m_local] (each pair once).

        ``where`` (a bool mask or local indices) selects the pairs summed.
        """
        sub = values if where is None else values[where]
        if self.pair_owned is None:
            return float(sub.sum())
        owned = self.pair_owned if where is None else self.pair_owned[where]
        return self.comm.sum(float(sub[owned].sum()))

    def pair_max(self, values: Array, initial: float = 0.0) -> float:
        """Global maximum of a per-pair quantity over owned pairs (``initial`` if none)."""
        v = values if self.pair_owned is None else values[self.pair_owned]
        return self.comm.max(float(v.max()) if v.size else initial)

    def pair_all(self, flags: BoolArray) -> bool:
        """Whether ``flags`` [m_local] holds on every owned pair of every process.

        Only owned pairs count: a distributed rank may hold pairs whose response
        it does not know exactly (the second ghost ring of the many-body term).
        """
        own = flags if self.pair_owned is None else flags[self.pair_owned]
        return self.comm.all(bool(np.all(own)))

    def any(self, flag: bool) -> bool:
        """Logical or over processes."""
        return not self.comm.all(not flag)

    # -- gathers ----------------------------------------------------------------
    def gather_pairs(self, local: IndexArray, values: Array) -> tuple[IndexArray, Array]:
        """Global ids (ascending) and values of local pairs chosen on every process.

        Each process passes the local indices of pairs it owns; every process gets
        the union.  Serially: ``(local, values)``.
        """
        if self.pairs is None:
            return local, values
        ids = self.comm.allgather(self.pairs[local].astype(np.int64))
        vals = self.comm.allgather(np.asarray(values, dtype=float))
        order = np.argsort(ids, kind="stable")
        return ids[order], vals[order]

    def owners(self) -> IndexArray:
        """Rank owning each particle [n] (collective; zeros serially)."""
        if self.particles is None:
            return np.zeros(self.reference.particles.count, dtype=np.int64)
        own = self.particles[: self.n_owned]
        ids = self.comm.allgather(own)
        ranks = self.comm.allgather(np.full(own.size, self.comm.rank, dtype=np.int64))
        out = np.empty(self.reference.particles.count, dtype=np.int64)
        out[ids] = ranks
        return out

    def global_pair_values(self, values: Array) -> Array:
        """A per-pair array [m] from every process's owned local pairs (collective)."""
        if self.pairs is None or self.pair_owned is None:
            return values
        own = self.pair_owned
        ids = self.comm.allgather(self.pairs[own])
        vals = self.comm.allgather(np.asarray(values, dtype=float)[own])
        out = np.zeros(self.reference.pairs.count)
        out[ids] = vals
        return out

    def global_u(self, u: Array) -> Array:
        """Global displacements [n, dim] from every process's owned rows (collective)."""
        if self.particles is None:
            return u
        own = self.particles[: self.n_owned]
        ids = self.comm.allgather(own)
        rows = self.comm.allgather(u[: self.n_owned].reshape(-1)).reshape(-1, u.shape[1])
        out = np.empty((self.reference.particles.count, u.shape[1]))
        out[ids] = rows
        return out


def serial_share(model: Model) -> Share:
    """The share of a one-process run: the whole model, every entry owned."""
    return Share(model=model, reference=model, n_owned=model.particles.count)
