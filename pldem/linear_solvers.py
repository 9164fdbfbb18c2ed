"""Linear solvers for the symmetric tangent, made by small factories.

Contract
--------
:func:`make_linear_solver` takes a name or a ``(name, {options})`` pair (as
PyAMG does) and returns a :class:`LinearSolver`: a callable
``solve(A, b, near_nullspace=None) -> x`` for a square CSC matrix ``A``
[f, f] and right-hand side ``b`` [f].  Solvers keep what they can between
calls (CHOLMOD's symbolic analysis, an AMG hierarchy) and count their work in
``stats``.

Names
-----
``cholmod``
    CHOLMOD supernodal Cholesky (scikit-sparse), analysed once with a
    fill-reducing ordering (``ordering="nesdis"``: nested dissection),
    refactorised in place for every new tangent with the same pattern.

``amg``
    PyAMG smoothed aggregation with the rigid-body near-nullspace,
    used as a preconditioner for conjugate gradients.

``splu``
    SciPy's SuperLU (works on indefinite matrices too).

``auto``
    ``cholmod`` when scikit-sparse imports, else ``splu`` below
    ``amg_above`` unknowns and ``amg`` above (the fallback is logged).

``petsc``
    PETSc KSP (CG + GAMG with the rigid-body near-nullspace, or a MUMPS
    Cholesky), see :mod:`pldem.petsc_solver`; needs petsc4py.

A tangent that is not positive definite makes ``cholmod`` raise
:class:`NotPositiveDefiniteError` and ``amg`` raise :class:`LinearSolveError`
when CG fails; the Newton solver then applies its documented fallback
(diagonal shift, then SuperLU).
"""

from __future__ import annotations

import contextlib
import logging
import time
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray

from .solver_interface import LinearSolveError, LinearSolver, NotPositiveDefiniteError

Array = NDArray[np.float64]
log = logging.getLogger("pldem.linear_solvers")

__all__ = [
    "SOLVERS",
    "AMGSolver",
    "CholmodSolver",
    "LinearSolveError",
    "LinearSolver",
    "NotPositiveDefiniteError",
    "SuperLUSolver",
    "make_linear_solver",
    "negative_pivots",
    "preconditioned_cg",
    "rigid_body_modes",
]


_controller = None


def blas_threads(limit: int | None):
    """Context limiting BLAS threads (threadpoolctl); ``None`` leaves them alone."""
    global _controller
    if limit is None:
        return contextlib.nullcontext()
    try:
        from threadpoolctl import ThreadpoolController
    except ImportError:  # optional speed-up only
        return contextlib.nullcontext()
    if _controller is None:
        _controller = ThreadpoolController()
    return _controller.limit(limits=limit, user_api="blas")


def cholmod_available() -> bool:
    """Whether scikit-sparse's CHOLMOD can be imported."""
    try:
        import sksparse.cholmod  # noqa: F401
    except ImportError:
        return False
    return True


_warned_fallback = False


def _warn_fallback(reason: str) -> None:
    global _warned_fallback
    if not _warned_fallback:
        msg = (
            f"CHOLMOD unavailable ({reason}); falling back to pyamg/SuperLU. "
            "Install libsuitesparse-dev and `pip install 'pldem[cholmod]'` for the fast path."
        )
        warnings.warn(msg, RuntimeWarning, stacklevel=3)
        log.warning(msg)
        _warned_fallback = True


def preconditioned_cg(
    A: sp.spmatrix, b: Array, precondition: Callable[[Array], Array], rtol: float, maxiter: int
) -> tuple[Array, int, bool]:
    """Conjugate gradients preconditioned by ``precondition``; stops on negative curvature.

    Returns ``(x, iterations, converged)``; on failure ``iterations < maxiter``
    means negative curvature was met (the matrix is not positive definite).
    """
    x = np.zeros_like(b)
    r = b.copy()
    bnorm = float(np.linalg.norm(b))
    if bnorm == 0.0:
        return x, 0, True
    z = precondition(r)
    p = z.copy()
    rz = float(r @ z)
    for k in range(1, maxiter + 1):
        Ap = A @ p
        curvature = float(p @ Ap)
        if curvature <= 0.0:  # not positive definite along p: let the caller refactor
            return x, k, False
        alpha = rz / curvature
        x += alpha * p
        r -= alpha * Ap
        if np.linalg.norm(r) <= rtol * bnorm:
            return x, k, True
        z = precondition(r)
        rz_new = float(r @ z)
        p = z + (rz_new / rz) * p
        rz = rz_new
    return x, maxiter, False


def _same_memory(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether ``a`` and ``b`` view the same memory the same way (so equal, without a pass).

    scipy wraps the arrays handed to ``csc_matrix`` in new views, so identity
    fails; the caller keeps ``b`` alive, so its address cannot be reused.
    """
    return (
        a.__array_interface__["data"][0] == b.__array_interface__["data"][0]
        and a.shape == b.shape
        and a.dtype == b.dtype
        and a.strides == b.strides
    )


class CholmodSolver(LinearSolver):
    """CHOLMOD Cholesky: symbolic analysis once per pattern, numeric refactor in place.

    Parameters
    ----------
    ordering : str
        Fill-reducing ordering (``"nesdis"``: CHOLMOD's nested dissection on METIS).
    mode : {"supernodal", "simplicial", "auto"}
    reuse : bool
        Solve by conjugate gradients preconditioned by the factor of an earlier
        matrix (tangents change little between Newton iterations, load steps
        and bond removals) and refactorise only when that stops paying: when CG
        does not reach the requested tolerance within ``reuse_max_iterations``.
    reuse_rtol : float
        Relative residual of a reused-factor solve when the caller asks for
        none (``rtol=None``); also the floor of what a caller may ask.
    reuse_max_iterations : int
        CG iterations allowed on the old factor before refactorising (a
        supernodal factorisation of a 2D lattice costs about 25 solves, so 12
        keeps a failed attempt cheaper than the factorisation it tries to save).
    refresh_iterations : int
        A reused-factor solve that needed more than this many CG iterations per
        three digits of residual reduction marks the factor stale: the next call
        refactorises instead of trying CG first.

    The factor is kept across calls until CG on it fails; :meth:`modify`
    updates or downdates it in place when bonds break (a rank-``dim`` change
    per bond), on a simplicial copy so that the supernodal analysis stays for
    the next refactorisation.  Every decision depends on iteration counts, not
    on timings, so runs are deterministic, and :meth:`snapshot` (the matrix
    last factorised plus the modifications since) lets a resumed run rebuild
    the same factor.

    update_max_nnz : int
        Up/downdates (:meth:`modify`) only for tangents with at most this many
        stored entries.  The update works on a copy of the factor (to keep the
        supernodal analysis), which doubles the factor's memory: at 1e6
        particles (8e7 entries) the copy took the peak to 23.0 GiB.  Above the
        limit the bonds broken since the factorisation stay in it and the
        reused-factor CG absorbs them (or refactorises).
    threads_above : int
        Factorisations of matrices with at most this many stored entries run
        on one BLAS thread (measured: equal speed at 2e5 entries, 1.7x slower
        with two threads on a busy machine at 8e5); larger ones use all threads
        (1.8x faster at 3.2e6 entries, 2D, on 2 cores; 3D tangents are far
        denser per unknown, hence entries rather than unknowns).

    Triangular solves (and the reused-factor CG built on them) run on one BLAS
    thread: they are memory-bound, and on a loaded machine thread contention
    made them up to 5x slower.
    """

    name = "cholmod"

    def __init__(
        self,
        ordering: str = "nesdis",
        mode: str = "supernodal",
        reuse: bool = True,
        reuse_rtol: float = 1e-11,
        reuse_max_iterations: int = 12,
        refresh_iterations: int = 6,
        threads_above: int = 1_000_000,
        update_max_nnz: int = 40_000_000,
    ) -> None:
        super().__init__()
        self.update_max_nnz = int(update_max_nnz)
        self.reuse = bool(reuse)
        self.refresh_iterations = int(refresh_iterations)
        self.threads_above = int(threads_above)
        self._stale = False
        self.reuse_rtol = float(reuse_rtol)
        self.reuse_max_iterations = int(reuse_max_iterations)
        self.stats["reused"] = 0
        self.stats["analyses"] = 0
        self.stats["modifications"] = 0
        from sksparse import cholmod

        choices = ("natural", "amd", "metis", "nesdis", "colamd", "default", "best")
        if ordering not in choices:
            raise ValueError(f"cholmod ordering {ordering!r} unknown; choose one of {choices}")
        if mode not in ("supernodal", "simplicial", "auto"):
            raise ValueError(f"cholmod mode {mode!r} unknown; choose supernodal/simplicial/auto")
        self._cholmod = cholmod
        self.ordering = ordering
        self.mode = mode
        self._analysis: Any = None  # symbolic analysis; its numeric part is refactorised in place
        self._pattern: tuple[Array, Array] | None = None
        self._pattern_seen: tuple[Any, Any] = (None, None)  # arrays it was read from
        self.factor: Any = None  # the factor in use (a modified copy after modify())
        self._source: Array | None = None  # values of the matrix last factorised
        self._mods: list[tuple[sp.csc_matrix, bool]] = []

    def _same_pattern(self, A: sp.csc_matrix) -> bool:
        if self._pattern is None:
            return False
        indptr, indices = self._pattern
        if _same_memory(A.indices, self._pattern_seen[1]) and _same_memory(
            A.indptr, self._pattern_seen[0]
        ):
            return True  # the cached pattern's own arrays (every TangentPattern.assemble)
        return (
            indptr.shape == A.indptr.shape
            and indices.shape == A.indices.shape
            and np.array_equal(indptr, A.indptr)
            and np.array_equal(indices, A.indices)
        )

    def _threads(self, A: sp.csc_matrix) -> int | None:
        """BLAS threads of a factorisation of ``A``: one up to ``threads_above`` entries.

        Small factorisations gain nothing from threads and lose a lot to a busy
        machine; large ones gain (1.6e5 particles: 5.1 -> 2.9 s on 2 cores).
        Triangular solves always run on one thread: alone they were 15% faster
        on two (0.127 -> 0.108 s at 1.6e5), but OpenBLAS's threads keep spinning
        after each call and took the cores from the CG and pair loops around
        them, which made load steps at 4e4 up to 3x slower.  The choice depends
        on the size only, so runs stay deterministic.
        """
        return 1 if A.nnz <= self.threads_above else None

    def factorize(self, A: sp.csc_matrix) -> Any:
        """Numeric factorisation of ``A`` (analysing its pattern if new); returns the factor."""
        A = sp.csc_matrix(A)
        t0 = time.perf_counter()
        self.factor, self._source, self._mods, self._stale = None, None, [], False
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", self._cholmod.CholmodTypeConversionWarning)
            if not self._same_pattern(A):
                self._analysis = self._cholmod.analyze(
                    A, mode=self.mode, ordering_method=self.ordering
                )
                self._pattern = (A.indptr.copy(), A.indices.copy())
                self._pattern_seen = (A.indptr, A.indices)
                self.stats["analyses"] += 1
            try:
                with blas_threads(self._threads(A)):
                    self._analysis.cholesky_inplace(A)
            except self._cholmod.CholmodNotPositiveDefiniteError as exc:
                raise NotPositiveDefiniteError(str(exc)) from exc
        self.stats["factorizations"] += 1
        self.stats["factor_time"] += time.perf_counter() - t0
        self.factor = self._analysis
        self._source = A.data.copy()
        return self.factor

    def modify(self, C: sp.csc_matrix, subtract: bool) -> bool:
        """Rank-k update (``subtract=False``) or downdate of the kept factor; see the base class.

        Returns False, and forgets the factor, when there is none or the
        modified matrix is not positive definite.
        """
        if self.factor is None or C.shape[1] == 0:
            return self.factor is not None
        if self._source is not None and self._source.size > self.update_max_nnz:
            return False  # keep the factor as it is: a copy would not fit comfortably
        C = sp.csc_matrix(C)
        t0 = time.perf_counter()
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                if self.factor is self._analysis:  # keep the supernodal analysis intact
                    self.factor = self._analysis.copy()
                self.factor.update_inplace(C, subtract=subtract)
            ok = bool(np.all(self.factor.D() > 0))
        except self._cholmod.CholmodError:
            ok = False
        self.stats["factor_time"] += time.perf_counter() - t0
        if not ok:
            self.reset()
            return False
        self._mods.append((C.copy(), bool(subtract)))
        self.stats["modifications"] += 1
        return True

    def _try_reuse(self, A: sp.csc_matrix, b: Array, rtol: float | None) -> Array | None:
        """CG preconditioned by the kept factor; None when it does not reach ``rtol`` in budget."""
        if not (self.reuse and self.factor is not None and self._same_pattern(A)):
            return None
        if self._stale:
            return None
        tol = self.reuse_rtol if rtol is None else max(float(rtol), self.reuse_rtol)
        t0 = time.perf_counter()
        with blas_threads(1):  # see _threads: solves stay on one thread
            x, its, ok = preconditioned_cg(
                A, b, self.factor.solve_A, tol, self.reuse_max_iterations
            )
        self.stats["solve_time"] += time.perf_counter() - t0
        self.stats["iterations"] += its
        if not ok:
            return None
        # converged, but slowly: the factor is going stale; refactorise at the next call.
        # "slowly" is per digit gained, so tight final Newton solves are not penalised
        digits = max(-np.log10(tol), 1.0)
        self._stale = its > self.refresh_iterations * digits / 3.0
        self.stats["reused"] += 1
        self.stats["solves"] += 1
        return x

    def reset(self) -> None:
        """Forget the kept factor or hierarchy."""
        self.factor, self._source, self._mods, self._stale = None, None, [], False

    def snapshot(self) -> dict[str, Array]:
        """The arrays that rebuild what is kept (see :meth:`LinearSolver.snapshot`)."""
        if self.factor is None or self._source is None:
            return {}
        # _source is replaced at every factorisation, never written in place: a reference
        # is a valid snapshot, and the session takes one at every load target
        snap: dict[str, Array] = {"source": self._source, "stale": np.array(self._stale)}
        if self._mods:
            snap["mod_subtract"] = np.array([sub for _, sub in self._mods], dtype=bool)
            snap["mod_columns"] = np.array([C.shape[1] for C, _ in self._mods], dtype=np.int64)
            offsets = np.cumsum([0] + [C.nnz for C, _ in self._mods])
            snap["mod_indptr"] = np.concatenate(
                [C.indptr[1:] + off for (C, _), off in zip(self._mods, offsets)]
            ).astype(np.int64)
            snap["mod_indices"] = np.concatenate([C.indices for C, _ in self._mods])
            snap["mod_data"] = np.concatenate([C.data for C, _ in self._mods])
        return snap

    def restore(self, snapshot: dict[str, Array], pattern: sp.csc_matrix) -> None:
        """Rebuild what :meth:`snapshot` saved, on the matrix structure ``pattern``."""
        self.reset()
        if "source" not in snapshot:
            return
        A = sp.csc_matrix(
            (np.asarray(snapshot["source"], float), pattern.indices, pattern.indptr),
            shape=pattern.shape,
        )
        self.factorize(A)
        self.stats["factorizations"] -= 1  # a rebuild, not work of the run
        stale = bool(snapshot.get("stale", False))
        if "mod_subtract" not in snapshot:
            self._stale = stale
            return
        indptr_all, indices, data = (
            snapshot["mod_indptr"],
            snapshot["mod_indices"],
            snapshot["mod_data"],
        )
        col, start = 0, 0
        for sub, k in zip(snapshot["mod_subtract"], snapshot["mod_columns"]):
            ends = indptr_all[col : col + k]
            lo, hi = start, int(ends[-1]) if k else start
            ptr = np.concatenate([[0], ends - start]).astype(np.int64)
            C = sp.csc_matrix((data[lo:hi], indices[lo:hi], ptr), shape=(pattern.shape[0], k))
            self.modify(C, bool(sub))
            self.stats["modifications"] -= 1
            col, start = col + k, hi
        self._stale = stale

    def _solve(self, A: sp.spmatrix, b: Array, modes: Array | None, rtol: float | None) -> Array:
        A = sp.csc_matrix(A)
        x = self._try_reuse(A, b, rtol)
        if x is not None:
            return x
        factor = self.factorize(A)
        t0 = time.perf_counter()
        with blas_threads(1):
            x = factor.solve_A(b)
        self._count_solve(0.0, time.perf_counter() - t0)
        return np.asarray(x).ravel()

    def describe(self) -> str:
        """One line for the run log."""
        return f"cholmod ({self.mode}, ordering {self.ordering})"


class SuperLUSolver(LinearSolver):
    """SciPy SuperLU with COLAMD ordering; handles indefinite matrices."""

    name = "splu"

    def __init__(self, permc_spec: str = "COLAMD") -> None:
        super().__init__()
        choices = ("NATURAL", "MMD_ATA", "MMD_AT_PLUS_A", "COLAMD")
        if permc_spec not in choices:
            raise ValueError(f"splu permc_spec {permc_spec!r} unknown; choose one of {choices}")
        self.permc_spec = permc_spec

    def _solve(self, A: sp.spmatrix, b: Array, modes: Array | None, rtol: float | None) -> Array:
        t0 = time.perf_counter()
        try:
            lu = spla.splu(sp.csc_matrix(A), permc_spec=self.permc_spec)
        except RuntimeError as exc:  # exactly singular
            raise LinearSolveError(f"SuperLU: {exc}") from exc
        t1 = time.perf_counter()
        x = lu.solve(b)
        self.stats["factorizations"] += 1
        self._count_solve(t1 - t0, time.perf_counter() - t1)
        if not np.all(np.isfinite(x)):
            raise LinearSolveError("SuperLU returned a non-finite solution (singular matrix)")
        return x


def _count_option(name: str, value: Any, low: int = 1) -> int:
    """An integer option >= ``low`` (a bool, a float or -1 is refused, not rounded or clipped)."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


class AMGSolver(LinearSolver):
    """Smoothed-aggregation AMG (pyamg) preconditioning conjugate gradients.

    Parameters
    ----------
    tol : float
        Relative residual tolerance of CG when the caller asks for none
        (``rtol=None``), and the floor of what a caller may ask.
    maxiter : int
        CG iteration limit; exceeding it raises :class:`LinearSolveError`.
    rebuild_every : int
        Rebuild the AMG hierarchy every this many solves (1 = always); between
        rebuilds the old hierarchy preconditions the new matrix.
    """

    name = "amg"

    def __init__(self, tol: float = 1e-10, maxiter: int = 300, rebuild_every: int = 1) -> None:
        super().__init__()
        import pyamg  # noqa: F401  (fail early if missing)

        if not 0 < tol < 1:
            raise ValueError(f"amg tol must be in (0, 1), got {tol!r}")
        self.tol = float(tol)
        self.maxiter = _count_option("amg maxiter", maxiter)
        self.rebuild_every = _count_option("amg rebuild_every", rebuild_every)
        self._ml: Any = None
        self._age = 0
        self._source: tuple[Array, Array] | None = None  # (values, near-nullspace) of _ml

    def _solve(self, A: sp.spmatrix, b: Array, modes: Array | None, rtol: float | None) -> Array:
        import pyamg

        A = sp.csr_matrix(A)
        t0 = time.perf_counter()
        stale = self._ml is None or self._age >= self.rebuild_every
        if stale or self._ml.levels[0].A.shape != A.shape:
            B = modes if modes is not None else np.ones((A.shape[0], 1))
            self._ml = pyamg.smoothed_aggregation_solver(A, B=B, symmetry="symmetric")
            self._age = 0
            if self.rebuild_every > 1:  # a kept hierarchy must be rebuildable on resume
                self._source = (A.tocsc().data.copy(), np.asarray(B, float).copy())
            self.stats["factorizations"] += 1
        self._age += 1
        t1 = time.perf_counter()
        M = self._ml.aspreconditioner(cycle="V")
        # our CG, not scipy's: it stops at negative curvature, so an indefinite exact
        # tangent is reported at once (and replaced by the clipped one) instead of
        # iterating to maxiter
        tol = self.tol if rtol is None else max(float(rtol), self.tol)
        x, its, ok = preconditioned_cg(A, b, M.matvec, tol, self.maxiter)
        self._count_solve(t1 - t0, time.perf_counter() - t1, its)
        if not ok and its < self.maxiter:
            raise NotPositiveDefiniteError(f"AMG-CG met negative curvature ({its} iterations)")
        if not ok or not np.all(np.isfinite(x)):
            raise LinearSolveError(f"AMG-CG did not converge in {its} iterations")
        return x

    def reset(self) -> None:
        """Forget the kept factor or hierarchy."""
        self._ml, self._age, self._source = None, 0, None

    def snapshot(self) -> dict[str, Array]:
        """The arrays that rebuild what is kept (see :meth:`LinearSolver.snapshot`)."""
        if self._ml is None or self._source is None or self._age >= self.rebuild_every:
            return {}
        values, B = self._source
        # replaced at every rebuild, never written in place: references suffice
        return {"source": values, "near_nullspace": B, "age": np.array(self._age)}

    def restore(self, snapshot: dict[str, Array], pattern: sp.csc_matrix) -> None:
        """Rebuild what :meth:`snapshot` saved, on the matrix structure ``pattern``."""
        import pyamg

        self.reset()
        if "source" not in snapshot:
            return
        values = np.asarray(snapshot["source"], float)
        A = sp.csc_matrix((values, pattern.indices, pattern.indptr), shape=pattern.shape)
        B = np.asarray(snapshot["near_nullspace"], float)
        self._ml = pyamg.smoothed_aggregation_solver(A.tocsr(), B=B, symmetry="symmetric")
        self._source = (values.copy(), B)
        self._age = int(snapshot["age"])

    def describe(self) -> str:
        """One line for the run log."""
        return f"amg (smoothed aggregation + CG, tol {self.tol:g})"


def _make_auto(amg_above: int = 200_000, **kwargs: Any) -> LinearSolver:
    if cholmod_available():
        return CholmodSolver(**kwargs)
    _warn_fallback("scikit-sparse not importable")
    return _AutoFallback(amg_above)


class _AutoFallback(LinearSolver):
    """SuperLU for small systems, AMG for large ones (used when CHOLMOD is missing)."""

    name = "auto"

    def __init__(self, amg_above: int) -> None:
        super().__init__()
        self.amg_above = amg_above
        self._lu = SuperLUSolver()
        self._amg: AMGSolver | None = None
        self.stats = self._lu.stats

    def _solve(self, A: sp.spmatrix, b: Array, modes: Array | None, rtol: float | None) -> Array:
        if A.shape[0] <= self.amg_above:
            return self._lu(A, b)
        if self._amg is None:
            self._amg = AMGSolver()
            self.stats = self._amg.stats
        return self._amg(A, b, modes, rtol)

    def describe(self) -> str:
        return f"auto fallback (splu up to {self.amg_above} unknowns, amg above)"


def _make_cholmod(**kwargs: Any) -> LinearSolver:
    if not cholmod_available():
        _warn_fallback("scikit-sparse not importable, 'cholmod' requested")
        return _AutoFallback(200_000)
    return CholmodSolver(**kwargs)


def _make_petsc(**kwargs: Any) -> LinearSolver:
    from .petsc_solver import PetscSolver  # petsc4py is imported only when "petsc" is chosen

    return PetscSolver(**kwargs)


SOLVERS: dict[str, Callable[..., LinearSolver]] = {
    "cholmod": _make_cholmod,
    "amg": AMGSolver,
    "splu": SuperLUSolver,
    "auto": _make_auto,
    "petsc": _make_petsc,
}


def make_linear_solver(
    spec: str | tuple[str, dict[str, Any]] | LinearSolver = "auto",
) -> LinearSolver:
    """Make a linear solver from a name or a ``(name, {options})`` pair.

    Raises
    ------
    ValueError
        For an unknown name (listing the choices) or an unknown option.
    """
    if isinstance(spec, LinearSolver):
        return spec
    if isinstance(spec, str):
        name, options = spec, {}
    elif isinstance(spec, (tuple, list)) and len(spec) == 2 and isinstance(spec[1], dict):
        name, options = spec[0], dict(spec[1])
    else:
        raise ValueError(f"linear solver must be a name or (name, {{options}}), got {spec!r}")
    if name not in SOLVERS:
        raise ValueError(f"unknown linear solver {name!r}; choose one of {', '.join(SOLVERS)}")
    try:
        return SOLVERS[name](**options)
    except TypeError as exc:
        raise ValueError(f"linear solver {name!r}: bad option ({exc})") from exc
    except ImportError as exc:  # "petsc" without petsc4py: a case error, not a traceback
        raise ValueError(f"linear solver {name!r} is not available: {exc}") from exc


def negative_pivots(A: sp.spmatrix) -> int:
    """Number of negative eigenvalues of symmetric ``A`` from the pivots of ``A = L D L^T``.

    Uses CHOLMOD's simplicial LDL^T (no pivoting, fill-reducing order), which
    factorises indefinite matrices; by Sylvester's law of inertia the count of
    negative entries of ``D`` is the number of negative eigenvalues.  Returns
    -1 where CHOLMOD is unavailable or the factorisation breaks down.
    """
    if not cholmod_available():
        return -1
    from sksparse import cholmod

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            factor = cholmod.cholesky(sp.csc_matrix(A), mode="simplicial")
            return int(np.count_nonzero(factor.D() < 0))
    except cholmod.CholmodError:
        return -1


def rigid_body_modes(positions: Array, free: NDArray[np.int64]) -> Array:
    """Rigid-body modes [f, 3 (2D) or 6 (3D)] restricted to the free DOFs ``free``."""
    n, dim = positions.shape
    x = positions - positions.mean(axis=0)
    modes = []
    for d in range(dim):
        m = np.zeros((n, dim))
        m[:, d] = 1.0
        modes.append(m)
    rot_axes = [(0, 1)] if dim == 2 else [(0, 1), (1, 2), (0, 2)]
    for a, b in rot_axes:
        m = np.zeros((n, dim))
        m[:, a], m[:, b] = -x[:, b], x[:, a]
        modes.append(m)
    B = np.stack([m.ravel()[free] for m in modes], axis=1)
    return B
