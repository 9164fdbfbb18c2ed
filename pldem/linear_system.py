"""The tangent system of a Newton iteration: assemble it, solve with it, keep its factor.

Contract
--------
:class:`TangentSystem` is the seam between the one Newton solver
(:mod:`pldem.equilibrium`) and where its linear algebra lives.  Per Newton solve
the solver calls :meth:`~TangentSystem.begin` (the bond states are fixed for the
solve), then per iteration :meth:`~TangentSystem.assemble` (the free-free tangent
of a pair response) and one or more of :meth:`~TangentSystem.solve` (with an
optional Levenberg shift ``A + mu diag``), :meth:`~TangentSystem.solve_direct`
(an LU of the unshifted matrix, any sign) and
:meth:`~TangentSystem.negative_pivots`.  Vectors are the local free DOFs
``[f_local]``: right-hand sides are read on the owned ones, solutions are
returned on all (owned, then ghosts).

* :class:`SerialSystem` (this module): the cached
  :class:`~pldem.assembly.TangentPattern` of the whole model and a
  :class:`~pldem.linear_solvers.LinearSolver` made by
  :func:`~pldem.linear_solvers.make_linear_solver` (CHOLMOD, AMG, SuperLU, PETSc on
  one process); SciPy's SuperLU is the direct fallback.  CHOLMOD's factor is kept
  across iterations, steps and bond removals, and bonds broken since it was
  computed are downdated out of it at :meth:`SerialSystem.begin`.
* :class:`pldem.parallel.system.DistributedSystem`: the ``MPIAIJ`` rows of the
  owned DOFs and a PETSc solver over the ranks.

Errors: a tangent that is not positive definite raises
:class:`~pldem.linear_solvers.NotPositiveDefiniteError`, any other failure
:class:`~pldem.linear_solvers.LinearSolveError`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from .assembly import PairResponse, TangentPattern, bond_law, pair_blocks, pair_geometry
from .linear_solvers import SuperLUSolver, make_linear_solver, negative_pivots, rigid_body_modes
from .model import Model
from .share import Share, serial_share
from .solver_interface import LinearSolveError, LinearSolver, NotPositiveDefiniteError

Array = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


MANY_BODY_MAX_ITERATIONS = 60
"""Flexible-CG iterations allowed on the whole tangent with the many-body term."""

MANY_BODY_PRECONDITIONER_RTOL = 1e-4
"""Relative residual asked of the pair tangent's solver as the many-body preconditioner."""


class TangentSystem(Protocol):
    """What the Newton solver needs of a linear system (see the module contract)."""

    @property
    def linear_solver(self) -> LinearSolver:
        """The linear solver (its ``stats`` count the work)."""
        ...

    def describe(self) -> str:
        """One line for the run log."""
        ...

    def begin(
        self, u: Array, intact: BoolArray, active: BoolArray, max_elongation: Array | None = None
    ) -> None:
        """A Newton solve starts at local ``u`` [n_local, dim].

        With the local bond states ``intact`` [m_local], particle flags ``active``
        [n_local] and damage history ``max_elongation`` [m_local] (None without one).
        """
        ...

    def assemble(self, resp: PairResponse, active: BoolArray) -> None:
        """Assemble the free-free tangent of ``resp`` for the solves that follow."""
        ...

    def solve(self, rhs: Array, rtol: float | None = None, shift: float = 0.0) -> Array:
        """Solve with the tangent (plus ``shift`` times its positive diagonal)."""
        ...

    def solve_direct(self, rhs: Array) -> Array:
        """Solve with an LU factorisation of the unshifted tangent."""
        ...

    def negative_pivots(self) -> int:
        """Negative eigenvalues of the tangent (-1 where not available)."""
        ...

    def snapshot(self) -> dict[str, NDArray[Any]]:
        """Arrays from which :meth:`restore` rebuilds what is kept, bit for bit."""
        ...

    def restore(self, snapshot: dict[str, Array]) -> None:
        """Rebuild from :meth:`snapshot` (an empty dict forgets what is kept)."""
        ...


def shift_scale(diagonal: Array, largest: float) -> Array:
    """Levenberg scale of each row: its diagonal where positive, else ``largest`` (or 1)."""
    return np.where(diagonal > 0, diagonal, largest or 1.0)


def many_body_operator(
    model: Model, A: sp.csc_matrix, resp: PairResponse, active: BoolArray | None
) -> Callable[[Array], Array]:
    """Product of free-DOF vectors with the whole tangent: pair matrix ``A`` plus the term.

    ``A`` [f, f] is the assembled (possibly shifted) pair tangent of ``model``,
    ``resp`` the pair response it came from (with the many-body ``G`` weights),
    ``active`` [f] the free DOFs taking part (None: all); the many-body part
    (:func:`pldem.assembly.many_body_product`) is applied matrix-free.  On a
    distributed rank the entries of owned DOFs are exact when the argument
    holds the ghost values too (:mod:`pldem.parallel.decomposition`).
    """
    from .assembly import many_body_product

    free, n_dofs = model.layout.free, model.n_dofs

    def product(x: Array) -> Array:
        full = np.zeros(n_dofs)
        full[free] = x if active is None else np.where(active, x, 0.0)
        extra = many_body_product(model, resp, full)[free]
        if active is not None:
            extra = np.where(active, extra, 0.0)
        return A @ x + extra

    return product


@dataclass(frozen=True)
class WholeTangent:
    """The tangent with the many-body term, as the flexible Krylov methods use it.

    For :func:`flexible_cg` and :func:`flexible_gmres`, on vectors ``[f_local]``;
    the serial and the distributed systems both build one.

    Attributes
    ----------
    product : callable
        ``v [f_local] -> A v`` with the whole tangent; read on the owned entries.
    precondition : callable
        ``r [f_local] -> z [f_local]``: an approximate solve with the pair tangent
        that reads ``r`` on the owned entries and returns ``z`` on every local
        entry (owned and ghost), so the search directions, and the solution,
        carry their ghost values and ``product`` needs no exchange of its own.
    share : Share
        The reductions (:meth:`~pldem.share.Share.dot`,
        :meth:`~pldem.share.Share.norm`): a serial share's are the plain numpy ones.
    owned : ndarray of bool, shape [f_local], or None
        The entries this process counts (``Share.free_owned``; None: all).
    """

    product: Callable[[Array], Array]
    precondition: Callable[[Array], Array]
    share: Share
    owned: BoolArray | None


def flexible_cg(
    tangent: WholeTangent, rhs: Array, rtol: float | None, stats: dict[str, Any]
) -> Array:
    """Flexible (Polak-Ribiere) preconditioned CG for the tangent with the many-body term.

    The pair tangent is the whole one minus ``G^T D G`` (:mod:`pldem.many_body`),
    a perturbation of relative size ``|kappa| / (dim^2 K_pair)``, so a few
    iterations suffice; the preconditioner is the pair tangent's own solver,
    asked for a loose tolerance, hence the flexible form.

    Parameters
    ----------
    tangent : WholeTangent
    rhs : ndarray, shape [f_local]
        Read on the owned entries.
    rtol : float or None
        Relative residual asked (None: 1e-11), never below 1e-14.
    stats : dict
        The linear solver's counters: ``many_body_cg`` grows by the iterations.

    Returns
    -------
    ndarray, shape [f_local]

    Raises
    ------
    NotPositiveDefiniteError
        A direction of non-positive curvature (as a failed Cholesky would).
    LinearSolveError
        No convergence in :data:`MANY_BODY_MAX_ITERATIONS`.
    """
    product, precondition = tangent.product, tangent.precondition
    share, owned = tangent.share, tangent.owned
    tol = (1e-11 if rtol is None else max(rtol, 1e-14)) * share.norm(rhs, owned)
    x = np.zeros_like(rhs)
    r = rhs.copy()
    z = precondition(r)
    p = z.copy()
    rz = share.dot(r, z, owned)
    for it in range(MANY_BODY_MAX_ITERATIONS):
        if share.norm(r, owned) <= tol:
            stats["many_body_cg"] = stats.get("many_body_cg", 0) + it
            return x
        Ap = product(p)
        curvature = share.dot(p, Ap, owned)
        if not curvature > 0.0:
            raise NotPositiveDefiniteError("many-body tangent: non-positive curvature")
        alpha = rz / curvature
        x += alpha * p
        r_old_z = z
        r -= alpha * Ap
        z = precondition(r)
        beta = share.dot(r, z - r_old_z, owned) / rz
        rz = share.dot(r, z, owned)
        p = z + beta * p
    raise LinearSolveError(
        f"many-body CG did not reach {tol:.3g} in {MANY_BODY_MAX_ITERATIONS} iterations"
    )


def flexible_gmres(
    tangent: WholeTangent, rhs: Array, rtol: float = 1e-12, restart: int = 50, cycles: int = 2
) -> Array:
    """Right-preconditioned restarted GMRES (flexible): the direct fallback with the term.

    For a tangent of any sign (the last resort of the Newton solver), its
    ``precondition`` an LU of the pair tangent; ``rhs`` as in :func:`flexible_cg`.
    The preconditioned directions ``z_k`` carry their ghost values, so the
    solution does.  Stops when the residual is ``rtol`` of ``|rhs|`` or after
    ``cycles`` restarts of ``restart`` iterations, and returns the last iterate
    [f_local] either way (the caller's line search judges it).  The pair part's LU leaves a
    perturbation of relative size ``|kappa| / (dim^2 C11)`` (section 10 of
    docs/model.md), so a solve that converges does so in tens of iterations;
    past 100 the pair tangent is near singular and more iterations (20 cycles
    once) only made a failed Newton step cost minutes.
    """
    product, precondition = tangent.product, tangent.precondition
    share, owned = tangent.share, tangent.owned
    x = np.zeros_like(rhs)
    tol = rtol * share.norm(rhs, owned)
    for _ in range(cycles):
        r = rhs - product(x) if x.any() else rhs.copy()
        beta = share.norm(r, owned)
        if not beta > tol:
            return x
        V, Z = [r / beta], []
        H = np.zeros((restart + 1, restart))
        k = 0
        for k in range(restart):
            Z.append(precondition(V[k]))
            w = product(Z[k])
            for m in range(k + 1):  # modified Gram-Schmidt
                H[m, k] = share.dot(w, V[m], owned)
                w = w - H[m, k] * V[m]
            H[k + 1, k] = share.norm(w, owned)
            e1 = np.zeros(k + 2)
            e1[0] = beta
            y = np.linalg.lstsq(H[: k + 2, : k + 1], e1, rcond=None)[0]
            residual = float(np.linalg.norm(H[: k + 2, : k + 1] @ y - e1))
            if residual <= tol or not H[k + 1, k] > 0.0:
                break
            V.append(w / H[k + 1, k])
        x = x + np.column_stack(Z) @ y
    return x


class SerialSystem:
    """The tangent system of a one-process run (see the module contract).

    Parameters
    ----------
    model : Model
    linear_solver : str, (str, dict) or LinearSolver
        See :func:`pldem.linear_solvers.make_linear_solver`.
    pattern : TangentPattern, optional
        The model's cached pattern, when the caller has built it already (it is
        the costliest part of the set-up at 1e6 particles).
    """

    def __init__(
        self,
        model: Model,
        linear_solver: str | tuple | LinearSolver = "auto",
        pattern: TangentPattern | None = None,
    ) -> None:
        self.model = model
        self._share = serial_share(model)
        self.pattern = TangentPattern(model) if pattern is None else pattern
        self.linear_solver = make_linear_solver(linear_solver)
        self._fallback = SuperLUSolver()
        self._near_nullspace: Array | None = None
        self._values: Array | None = None
        self._A: sp.csc_matrix | None = None
        self._resp: PairResponse | None = None
        self._active_dofs: BoolArray | None = None
        self._scale: Array | None = None
        self._intact: BoolArray | None = None
        self._active_particles: BoolArray | None = None
        # bond and particle states of the matrix the linear solver last factorised, so
        # that bonds broken since can be downdated out of its kept factor
        self.factor_intact: BoolArray | None = None
        self.factor_active: BoolArray | None = None

    def describe(self) -> str:
        """The linear solver's description."""
        return self.linear_solver.describe()

    def near_nullspace(self) -> Array:
        """Rigid-body modes on the free DOFs (for AMG), computed once."""
        if self._near_nullspace is None:
            self._near_nullspace = rigid_body_modes(
                self.model.particles.positions, self.model.layout.free
            )
        return self._near_nullspace

    # -- the kept factor --------------------------------------------------------
    def begin(
        self, u: Array, intact: BoolArray, active: BoolArray, max_elongation: Array | None = None
    ) -> None:
        """Take the bonds broken since the last factorisation out of the kept factor.

        The tangent then differs from the factored one only by the (small)
        changes of the remaining bonds, so the reused-factor CG still converges
        in a few iterations instead of forcing a refactorisation.  When
        fragments were deactivated meanwhile (identity rows), or the solver
        keeps no modifiable factor, nothing is done.  ``intact`` [m] and
        ``active`` [n] (per particle) are fixed for the Newton solve that starts.
        """
        self._intact, self._active_particles = intact, active
        if self.factor_intact is None or self.factor_intact.shape != intact.shape:
            return
        gone = np.flatnonzero(self.factor_intact & ~intact)
        if gone.size == 0:
            return
        self.factor_intact = self.factor_intact & intact
        if self.factor_active is None or not np.array_equal(self.factor_active, active):
            return
        plus, minus = self.removal_factors(u, gone, max_elongation)
        # removing k = C+ C+^T - C- C-^T: add C- C-^T first so the matrix stays positive definite
        if self.linear_solver.modify(minus, subtract=False):
            self.linear_solver.modify(plus, subtract=True)

    def removal_factors(
        self, u: Array, bonds: NDArray[np.int64], max_elongation: Array | None = None
    ) -> tuple[Array, Array]:
        """Low-rank factors of the tangent of ``bonds`` at ``u``: ``k = C+ C+^T - C- C-^T``.

        Each bond block ``K p p^T + F/r (I - p p^T)`` [dim, dim] is split by its
        eigenvalues; a positive one ``w`` along ``v`` gives the column
        ``sqrt(w) (e_j - e_i) (x) v`` of ``C+``, a negative one a column of
        ``C-``.  Returns two CSC matrices [f, k+] and [f, k-].
        """
        model = self.model
        dim, fi, nf = model.dim, model.layout.free_index, model.layout.free.size
        c = model.constants
        i, j = model.pairs.i[bonds], model.pairs.j[bonds]
        r, e, p = pair_geometry(model, u, bonds)
        sb = e + (model.pairs.length[bonds] - c.r0[bonds])  # as shifted_distance
        F, K, energy = bond_law(model, sb, e, bonds, max_elongation)
        none = np.zeros(bonds.size, dtype=bool)
        blocks = pair_blocks(PairResponse(F, K, sb, r, p, energy, none))
        w, V = np.linalg.eigh(blocks)  # [k, dim], [k, dim(component), dim(mode)]
        mats = []
        for sign in (1.0, -1.0):
            keep = sign * w > 0  # [k, dim]
            bond_idx, mode = np.nonzero(keep)
            col_vec = np.sqrt(sign * w[bond_idx, mode])[:, None] * V[bond_idx, :, mode]
            ncol = bond_idx.size
            rows, cols, vals = [], [], []
            for node, sgn in ((j, 1.0), (i, -1.0)):
                dof = fi[node[bond_idx][:, None] * dim + np.arange(dim)[None, :]]  # [ncol, dim]
                ok = dof >= 0
                rows.append(dof[ok])
                cols.append(np.broadcast_to(np.arange(ncol)[:, None], dof.shape)[ok])
                vals.append(sgn * col_vec[ok])
            C = sp.csc_matrix(
                (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                shape=(nf, ncol),
            )
            C.sum_duplicates()
            C.sort_indices()
            mats.append(C)
        return mats[0], mats[1]

    # -- assembly and solves ----------------------------------------------------
    def assemble(self, resp: PairResponse, active: BoolArray) -> None:
        """Assemble the tangent of ``resp`` into one reused buffer.

        A matrix lives until the next assembly (the linear solvers copy what they
        keep), and a fresh 1e7-entry array would cost page faults every time.
        """
        if self._values is None or self._values.size != self.pattern.nnz:
            self._values = np.empty(self.pattern.nnz)
        self._A = self.pattern.assemble_response(resp, active, self._values)
        self._scale = None
        self._resp, self._active_dofs = resp, active

    def _solved(self, before: float) -> None:
        """Remember the bond states of a factorisation that happened in the last solve."""
        if self.linear_solver.stats.get("factorizations", 0) != before:
            assert self._intact is not None and self._active_particles is not None
            self.factor_intact = self._intact.copy()
            self.factor_active = self._active_particles.copy()

    def solve(self, rhs: Array, rtol: float | None = None, shift: float = 0.0) -> Array:
        """Solve ``(A + shift diag) x = rhs``.

        A shifted matrix whose pattern grew goes to SuperLU.  ``rtol``: the relative
        residual asked (None: the solver's best).
        """
        A = self._A
        assert A is not None, "assemble() first"
        if self.model.volumetric is not None:
            return self._solve_many_body(rhs, rtol, shift)
        before = self.linear_solver.stats.get("factorizations", 0)
        try:
            if shift == 0.0:
                return self.linear_solver(A, rhs, self.near_nullspace(), rtol)
            shifted = self._shifted(shift)
            if shifted.nnz == A.nnz:
                return self.linear_solver(shifted, rhs, self.near_nullspace(), rtol)
            return self._fallback(shifted, rhs)
        finally:
            self._solved(before)

    def _shifted(self, shift: float) -> sp.csc_matrix:
        """``A + shift diag`` of the assembled pair tangent (same pattern when possible)."""
        A = self._A
        assert A is not None
        if shift == 0.0:
            return A
        if self._scale is None:
            diag = A.diagonal()
            self._scale = shift_scale(diag, float(np.max(np.abs(diag))))
        shifted = (A + sp.diags(shift * self._scale)).tocsc()
        shifted.sort_indices()
        return shifted

    def _many_body_product(self, shift: float) -> tuple[sp.csc_matrix, Callable[[Array], Array]]:
        """The (shifted) pair matrix and the product with the whole tangent."""
        A = self._shifted(shift)
        assert self._resp is not None
        return A, many_body_operator(self.model, A, self._resp, self._active_dofs)

    def _solve_many_body(self, rhs: Array, rtol: float | None, shift: float) -> Array:
        """:func:`flexible_cg` on the whole tangent, preconditioned by the pair tangent's solver.

        The preconditioner is the linear solver itself (its kept factor), asked
        for :data:`MANY_BODY_PRECONDITIONER_RTOL`.
        """
        A, product = self._many_body_product(shift)
        modes = self.near_nullspace()

        def precondition(r: Array) -> Array:
            return self.linear_solver(A, r, modes, MANY_BODY_PRECONDITIONER_RTOL)

        before = self.linear_solver.stats.get("factorizations", 0)
        try:
            tangent = WholeTangent(product, precondition, self._share, None)
            return flexible_cg(tangent, rhs, rtol, self.linear_solver.stats)
        finally:
            self._solved(before)

    def solve_direct(self, rhs: Array) -> Array:
        """SuperLU of the unshifted tangent (indefinite matrices too).

        With the many-body term: :func:`flexible_gmres` on the whole tangent,
        SuperLU of the pair part as its preconditioner (as on a distributed
        rank, with the rank's pair solver).
        """
        assert self._A is not None, "assemble() first"
        if self.model.volumetric is None:
            return self._fallback(self._A, rhs)
        import scipy.sparse.linalg as spla

        A, product = self._many_body_product(0.0)
        lu = spla.splu(A.tocsc())
        return flexible_gmres(WholeTangent(product, lu.solve, self._share, None), rhs)

    def negative_pivots(self) -> int:
        """Negative eigenvalues of the last assembled tangent (LDL^T, Sylvester)."""
        assert self._A is not None, "assemble() first"
        return negative_pivots(self._A)

    # -- resume -----------------------------------------------------------------
    def snapshot(self) -> dict[str, NDArray[Any]]:
        """The linear solver's snapshot (``ls_*``) and the bond states it was factorised at."""
        snap: dict[str, NDArray[Any]] = {
            f"ls_{k}": v for k, v in self.linear_solver.snapshot().items()
        }
        if snap and self.factor_intact is not None and self.factor_active is not None:
            snap["factor_intact"] = self.factor_intact.copy()
            snap["factor_active"] = self.factor_active.copy()
        return snap

    def restore(self, snapshot: dict[str, Any]) -> None:
        """Rebuild the kept factor from :meth:`snapshot` (an empty dict forgets it)."""
        pat = self.pattern
        empty = sp.csc_matrix(
            (np.zeros(pat.nnz), pat.indices, pat.indptr.astype(np.int32)), shape=(pat.n, pat.n)
        )
        ls = {k[3:]: v for k, v in snapshot.items() if k.startswith("ls_")}
        self.linear_solver.restore(ls, empty)
        self.factor_intact = None
        self.factor_active = None
        if "factor_intact" in snapshot:
            self.factor_intact = np.asarray(snapshot["factor_intact"], bool).copy()
            self.factor_active = np.asarray(snapshot["factor_active"], bool).copy()
