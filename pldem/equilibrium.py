"""Newton's method for static equilibrium under prescribed displacements.

Contract
--------
:class:`EquilibriumSolver` is the one Newton solver of serial and distributed
runs.  It works on a :class:`~pldem.share.Share` (the local model, its
numbering and the reductions over processes) and a
:class:`~pldem.linear_system.TangentSystem` (assembly and linear solves: serial
CHOLMOD/AMG/SuperLU, or PETSc over MPI ranks).  Every norm, dot product, energy
and flag that decides the iteration is reduced over the processes, so every
process takes the same decisions; a serial share reduces nothing and evaluates
the plain numpy expressions.  :meth:`~EquilibriumSolver.solve` moves a
:class:`~pldem.state.State` (local ``u`` [n_local, dim], global bond states) from
its load factor to a new one (or re-equilibrates at the same one after bond
removal) and returns a :class:`NewtonReport`; the input state is not modified.

Algorithm (per increment)
-------------------------
1. Start: a caller's ``guess`` (the load runner passes the extrapolation of
   its load path), or the consistent predictor: the prescribed increment
   ``du_c`` enters through the tangent, ``K_ff du_f = -(r_f + K_fc du_c)``.
2. Newton iterations ``K_ff du_f = -r_f``, each solved only to the relative
   residual of :func:`forcing_term` (inexact Newton), with a line search that halves the
   step until every shifted distance ``s`` stays positive (the potentials are
   singular at ``s = 0``) and, along descent directions, the potential energy
   decreases by Armijo's rule (this carries Newton through unstable crack
   growth at fixed load).
3. Converged when ``|r_f| <= rtol * max(|f_c|, F_ref)`` (``f_c`` the reaction
   vector, ``F_ref`` a nearest-bond peak force) and
   ``|du_f| <= utol * max(|u_f|, L eps_c)``.
4. If the linear solver reports a tangent that is not positive definite
   (compressed contacts, geometric term, mechanisms), the exact tangent is
   replaced by the paper's clipped one, and if that fails too the diagonal is
   shifted by ``mu * diag`` with ``mu`` = 1e-10, 1e-8, ..., 1e-4 (a Levenberg
   step: the residual stays exact, so the equilibrium found is unchanged);
   when that fails too, a direct LU solves the unshifted system.
5. The tangent system keeps what it can between solves (CHOLMOD's factor, with
   broken bonds downdated out of it); :meth:`EquilibriumSolver.snapshot` lets a
   resumed run rebuild it.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from .assembly import PairResponse, TangentPattern, apply_tangent, internal_force, pair_response
from .linear_solvers import LinearSolveError, LinearSolver, NotPositiveDefiniteError
from .linear_system import SerialSystem, TangentSystem
from .model import Model
from .options import Options, option
from .pair_laws import well_depth
from .runtime import hugepage_advice
from .share import Comm, Share, serial_share
from .specs import TOLERANCE, Boolean, Integer, String
from .state import State

Array = NDArray[np.float64]
log = logging.getLogger("pldem.equilibrium")


@dataclass(frozen=True)
class NewtonOptions(Options):
    """Newton settings: the ``[solver.newton]`` keys of a case.

    Each field is declared once with its spec, unit and meaning
    (:func:`pldem.options.option`); a bad value raises
    :class:`~pldem.specs.CaseError` naming the field.

    Notes
    -----
    ``tangent``: ``"clipped"`` uses the paper's ``max(K(s), 0)`` for every bond;
    ``"exact"`` uses the true ``K(s)`` (negative past ``s_d``) whenever the
    resulting tangent factorises, and the clipped one otherwise.  The residual,
    hence the equilibrium found, is the same; ``"exact"`` keeps Newton quadratic
    while over-stretched bonds wait for removal.

    ``forcing``: ``"adaptive"`` is inexact Newton with Eisenstat and Walker's
    choice 2: the relative linear residual ``eta_k = 0.9 (|r_k| / |r_k-1|)^2``,
    at most 0.1 and never tighter than the Newton tolerance needs, so
    reused-factor and AMG solves stop early far from equilibrium while
    convergence stays superlinear; ``"exact"`` asks every solve for the
    solver's best (Newton's quadratic rate).
    """

    rtol: float = option(1e-8, TOLERANCE, "-", "residual tolerance relative to the reaction scale")
    utol: float = option(
        1e-6, TOLERANCE, "-", "increment tolerance relative to the displacement scale"
    )
    max_iterations: int = option(
        100, Integer(1, 100_000), "-", "Newton iterations per increment before giving up"
    )
    max_line_search: int = option(
        30, Integer(0, 200), "-", "step halvings allowed to keep every shifted distance s > 0"
    )
    tangent: str = option(
        "exact",
        String(("exact", "clipped")),
        "",
        "exact K(s) (negative past s_d) when it factorises, or the paper's max(K(s), 0)",
    )
    inertia: bool = option(
        False,
        Boolean(),
        "",
        "when a tangent is not positive definite, count its negative pivots (an extra LDL^T "
        "factorisation; Sylvester's law of inertia gives the number of negative eigenvalues) "
        "into the history column `negative_pivots`",
    )
    forcing: str = option(
        "adaptive",
        String(("adaptive", "exact")),
        "",
        "accuracy asked of each linear solve: inexact Newton (Eisenstat-Walker choice 2, "
        "relative residual at most 0.1 and no tighter than the tolerance needs; reused-factor "
        "and AMG solves stop early) or the solver's best (quadratic Newton)",
    )


FORCING_MAX = 0.1
"""Largest relative linear residual an adaptive Newton step accepts."""
FORCING_FIRST = 1e-2
"""Relative linear residual of the first solve of an increment: tighter than
FORCING_MAX because the start (extrapolated or predicted) is already close;
1e-3 and 1e-4 cost more CG iterations than they save on the 4e4-particle plate."""
FORCING_GAMMA = 0.9
"""Eisenstat-Walker choice 2 factor."""
FORCING_FLOOR = 0.5
"""A linear solve is never asked for a residual below this fraction of the
Newton tolerance: asking for less is over-solving.  With 0.1 the last solve of
an increment left a residual 14x under the tolerance; 0.5 saves 4 of 71 CG
iterations over six steps of the 4e4-particle plate, with the same Newton
iterations (1180 against 1182 for the paper's plate to failure)."""
GUESS_MAX_ITERATIONS = 20
"""Newton iterations allowed from an extrapolated guess before the caller falls back."""


def forcing_term(
    rnorm: float,
    rnorm_prev: float | None,
    eta_prev: float | None,
    rhs_norm: float,
    tol_abs: float,
) -> float:
    """Relative linear residual for the next Newton solve (Eisenstat-Walker choice 2).

    Parameters
    ----------
    rnorm, rnorm_prev : float
        Residual norms (N) now and at the previous iteration (None at the first).
    eta_prev : float or None
        The previous forcing term.
    rhs_norm : float
        Norm of the right-hand side about to be solved (N).
    tol_abs : float
        Residual norm at which Newton stops (N): asking the linear solve for
        much less than that is over-solving.
    """
    if rnorm_prev is None or eta_prev is None or rnorm_prev <= 0.0:
        eta = FORCING_FIRST
    else:
        eta = FORCING_GAMMA * (rnorm / rnorm_prev) ** 2
        floor = FORCING_GAMMA * eta_prev**2
        if floor > 0.1:  # safeguard against a sudden drop of eta (EW 1996)
            eta = max(eta, floor)
        eta = min(eta, FORCING_MAX)
    if rhs_norm > 0.0:
        eta = max(eta, FORCING_FLOOR * tol_abs / rhs_norm)
    return float(min(eta, FORCING_MAX))


@dataclass
class NewtonReport:
    """Outcome of one equilibrium solve."""

    converged: bool
    state: State
    iterations: int
    residuals: list[float] = field(default_factory=list)
    increments: list[float] = field(default_factory=list)
    reason: str = ""
    shifts: int = 0
    clipped: int = 0
    negative_pivots: int = 0
    linear_iterations: int = 0


RATE_RTOL = 1e-6
"""Relative residual of the solve of :meth:`EquilibriumSolver.load_rate` (a prediction)."""

SHIFTS = (1e-10, 1e-8, 1e-6, 1e-4)
"""Levenberg shifts ``mu`` (relative to the diagonal) tried on a tangent that fails."""


class PathControl(Protocol):
    """A controlled displacement ``c . u`` (mm), prescribed so that the load factor is an unknown.

    :class:`OpeningControl` (a crack opening) or :class:`pldem.loads.LoadControl` (the
    displacement work-conjugate to the prescribed forces).
    """

    def vector(self, share: Share) -> Array:
        """Coefficients ``c`` [n_local * dim] of the controlled quantity."""
        ...

    def opening(self, share: Share, u: Array) -> float:
        """The controlled quantity (mm) at local displacements ``u`` [n_local, dim]."""
        ...


class EquilibriumBackend(Protocol):
    """What the load loop needs from an equilibrium solver.

    :class:`EquilibriumSolver` (Newton) and
    :class:`pldem.dynamics.RelaxationSolver` (dynamic relaxation) implement it.
    What a solver keeps between solves (a factor) is saved by :meth:`snapshot`
    with every checkpoint and rebuilt by :meth:`restore` on resume.
    """

    share: Share
    total_iterations: int

    def describe(self) -> str:
        """One line for the run log."""
        ...

    def solve(self, state: State, load_factor: float, guess: NDArray | None = None) -> NewtonReport:
        """Equilibrate ``state`` at ``load_factor`` (from ``guess`` when given)."""
        ...

    def solve_opening(self, state: State, control: PathControl, opening: float) -> NewtonReport:
        """Equilibrate with the load factor solved for so that ``control`` reads ``opening``."""
        ...

    def snapshot(self) -> dict[str, NDArray]:
        """What :meth:`restore` needs to rebuild what the solver keeps (arrays)."""
        ...

    def restore(self, snapshot: dict[str, NDArray]) -> None:
        """Rebuild what :meth:`snapshot` saved."""
        ...


class EquilibriumSolver:
    """Newton solver for one model (or one process's share of it).

    Parameters
    ----------
    model : Model
        The model of a serial run (ignored when ``share`` is given).
    linear_solver : str, (str, dict) or LinearSolver
        See :func:`pldem.linear_solvers.make_linear_solver` (serial runs).
    options : NewtonOptions, optional
    pattern : TangentPattern, optional
        The model's cached sparsity pattern, when the caller has built it
        already (it is the costliest part of the set-up at 1e6 particles).
    share : Share, optional
        This process's share of the model (default: the whole ``model``).
    system : TangentSystem, optional
        The linear system (default: :class:`~pldem.linear_system.SerialSystem`).
    on_solve : callable, optional
        Called with every :class:`NewtonReport` (progress displays).
    """

    def __init__(
        self,
        model: Model | None = None,
        linear_solver: str | tuple | LinearSolver = "auto",
        options: NewtonOptions | None = None,
        pattern: TangentPattern | None = None,
        *,
        share: Share | None = None,
        system: TangentSystem | None = None,
        on_solve: Callable[[NewtonReport], None] | None = None,
    ) -> None:
        if share is None:
            if model is None:
                raise ValueError("EquilibriumSolver needs a model or a share")
            share = serial_share(model)
        self.share = share
        self.model = share.model
        self.system: TangentSystem = (
            system if system is not None else SerialSystem(self.model, linear_solver, pattern)
        )
        self.options = options or NewtonOptions()
        self.on_solve = on_solve
        self.total_iterations = 0

    # -- pieces -----------------------------------------------------------------
    @property
    def linear_solver(self) -> LinearSolver:
        """The linear solver of the tangent system (its ``stats`` count the work)."""
        return self.system.linear_solver

    @property
    def pattern(self) -> TangentPattern:
        """The cached tangent pattern of a serial system."""
        return self.system.pattern  # type: ignore[attr-defined]

    def describe(self) -> str:
        """The linear solver, for the run log."""
        return self.system.describe()

    def active_dofs(self, state: State) -> NDArray[np.bool_]:
        """Local free DOFs [f_local] that belong to active (not free-fragment) particles."""
        active = self.share.local_particles(state.active)
        return np.repeat(active, self.model.dim)[self.model.layout.free]

    def linear_solve(self, rhs: Array, report: NewtonReport, rtol: float | None = None) -> Array:
        """Solve with the assembled tangent, with the documented fallback for indefinite ones.

        ``rtol`` is the relative residual asked of the linear solver (None: its best).
        """
        try:
            return self.system.solve(rhs, rtol)
        except LinearSolveError as first:
            for mu in SHIFTS:
                report.shifts += 1
                try:
                    return self.system.solve(rhs, rtol, shift=mu)
                except LinearSolveError:
                    continue
            log.warning("tangent not positive definite (%s); using a direct LU", first)
            return self.system.solve_direct(rhs)

    def tangent_solve(
        self,
        resp: PairResponse,
        active: NDArray[np.bool_],
        rhs: Array,
        report: NewtonReport,
        rtol: float | None = None,
    ) -> Array:
        """Solve with the tangent of ``resp``.

        An exact tangent that does not factorise is replaced by the paper's clipped one
        before any shift.
        """
        self.system.assemble(resp, active)
        if self.share.pair_all(resp.K >= 0):
            return self.linear_solve(rhs, report, rtol)
        try:
            return self.system.solve(rhs, rtol)
        except NotPositiveDefiniteError:
            report.clipped += 1
            if self.options.inertia:
                report.negative_pivots = max(report.negative_pivots, self.system.negative_pivots())
            self.system.assemble(replace(resp, K=np.maximum(resp.K, 0.0)), active)
            return self.linear_solve(rhs, report, rtol)

    def _load_rate_rhs(
        self, resp: PairResponse, v_bar: Array, load_factor: float, active: NDArray[np.bool_]
    ) -> Array:
        """Right-hand side [f_local] of the tangent response to a unit load factor.

        The prescribed motion ``v_bar`` [n_dofs] through the tangent, plus the
        prescribed forces' growth with the load factor; zero on inactive DOFs.
        """
        model = self.model
        rhs = -apply_tangent(model, resp, v_bar)[model.layout.free]
        if model.loads is not None:
            rhs += model.loads.rate(load_factor)[model.layout.free]
        rhs[~active] = 0.0
        return rhs

    def load_rate(self, state: State, control: PathControl | None = None) -> Array | None:
        """The tangent response ``du/dt`` [n_local, dim] of the converged ``state``.

        ``t`` is the load factor (``control`` None; mm per unit load factor) or the
        opening read by ``control`` (mm per mm): the first-order change of the
        equilibrium when ``t`` grows with the bond states of ``state`` fixed, from
        one solve with its tangent (the kept factor, to a relative residual of
        1e-6).  The load loop predicts from it where the next bond reaches
        ``s_break`` (docs/model.md section 7).  None when the solve fails or the
        opening does not respond to the load.
        """
        model, share = self.model, self.share
        lay = model.layout
        intact = share.local_pairs(state.intact)
        active = self.active_dofs(state)
        hist = state.max_elongation
        self.system.begin(state.u, intact, share.local_particles(state.active), hist)
        resp = pair_response(model, state.u, intact, self.options.tangent == "clipped", hist)
        rate = np.zeros(model.n_dofs)
        rate[lay.prescribed] = lay.prescribed_values
        rhs = self._load_rate_rhs(resp, rate, state.load_factor, active)
        report = NewtonReport(False, state, 0)
        try:
            du_f = self.tangent_solve(resp, active, rhs, report, RATE_RTOL)
        except LinearSolveError:
            return None
        if not share.comm.all(bool(np.all(np.isfinite(du_f)))):
            return None
        du_f[~active] = 0.0
        rate[lay.free] = du_f
        if control is not None:
            per_unit = share.dot(control.vector(share), rate, share.dof_owned)
            if not abs(per_unit) > 1e-300:
                return None
            rate /= per_unit
        return rate.reshape(state.u.shape)

    def snapshot(self) -> dict[str, Array]:
        """What a resumed run needs to continue with the same kept factor (arrays)."""
        return self.system.snapshot()

    def restore(self, snapshot: dict[str, Array]) -> None:
        """Rebuild the kept factor from :meth:`snapshot` (an empty dict forgets it)."""
        self.system.restore(snapshot)

    def _energy_floor(self, intact: NDArray[np.bool_]) -> float:
        """Sum of the well depths of intact bonds (N mm): the scale of energy round-off."""
        law = self.model.law
        return self.share.pair_total(well_depth(law.K0, self.model.constants.R, law.n), intact)

    def _admissible(self, resp: PairResponse, intact: NDArray[np.bool_]) -> bool:
        """Whether every interacting pair of ``resp`` has ``s > 0`` and finite energy."""
        relevant = intact | (resp.s < self.model.constants.contact_s)
        s = resp.s[relevant]
        ok = bool(np.all(s > 0) and np.all(np.isfinite(resp.energy[relevant])))
        return self.share.comm.all(ok)

    def feasible(self, u: Array, intact: NDArray[np.bool_]) -> bool:
        """Whether every interacting pair has ``s > 0`` at local ``u`` [n_local, dim].

        ``intact`` [m] are the global bond states.
        """
        with np.errstate(all="ignore"):
            resp = pair_response(self.model, u, self.share.local_pairs(intact))
        return self._admissible(resp, self.share.local_pairs(intact))

    def _external(self, load_factor: float) -> Array | None:
        """Local prescribed forces [n_local * dim] (N) at ``load_factor``; None without any."""
        return self.model.external_force(load_factor)

    def _potential(self, resp: PairResponse, u: Array, f_ext: Array | None) -> float:
        """Total potential energy (N mm): stored energy less the work of fixed forces ``f_ext``.

        ``u`` is the flat local displacement [n_local * dim]; the forces' potential
        ``-f_ext . u`` makes the Armijo test of the line search valid under load control.
        """
        energy = self.share.pair_total(resp.energy)
        if f_ext is None:
            return energy
        return energy - self.share.dot(f_ext, u, self.share.dof_owned)

    # -- Newton -----------------------------------------------------------------
    def solve(self, state: State, load_factor: float, guess: Array | None = None) -> NewtonReport:
        """Equilibrate ``state`` at ``load_factor``; returns a report with the new state.

        ``guess`` [n_local, dim] (mm), e.g. extrapolated along the load path,
        replaces the consistent predictor as the first iterate; its prescribed
        components are set to their values at ``load_factor``.  A guess that
        puts a pair at ``s <= 0``, or from which Newton does not converge in
        ``GUESS_MAX_ITERATIONS``, is abandoned for the predictor (the
        iterations spent on it are counted in the report).
        """
        if guess is None:
            rep = self._newton(state, load_factor=load_factor)
        else:
            lay = self.model.layout
            g = np.array(guess, dtype=float).reshape(-1)
            g[lay.prescribed] = self.model.prescribed_displacement(load_factor)
            start = replace(state.copy(), u=g.reshape(state.u.shape))
            cap = min(self.options.max_iterations, GUESS_MAX_ITERATIONS)
            first = self._newton(start, load_factor, max_iterations=cap, admissible_start=True)
            if first.converged:
                rep = first
            else:
                rep = self._newton(state, load_factor=load_factor)
                rep.iterations += first.iterations
                rep.linear_iterations += first.linear_iterations
        if self.on_solve is not None:
            self.on_solve(rep)
        return rep

    def solve_opening(self, state: State, control: PathControl, opening: float) -> NewtonReport:
        """Equilibrate with the load factor as unknown so that ``control`` reads ``opening`` (mm).

        Indirect displacement control: the prescribed DOFs move with the load
        factor, ``u_c = lambda u_bar``, and the extra equation
        ``n . (u_b - u_a) = opening`` fixes ``lambda``.  Each iteration solves
        the bordered system with two solves of the same tangent, so the load may
        decrease (snap-back) while the opening grows.
        """
        rep = self._newton(state, control=control, opening=opening)
        if self.on_solve is not None:
            self.on_solve(rep)
        return rep

    def _newton(self, state: State, *args, **kwargs) -> NewtonReport:
        """:meth:`_iterate` with numpy's hugepage advice off (see :mod:`pldem.runtime`)."""
        with hugepage_advice(False):
            return self._iterate(state, *args, **kwargs)

    def _iterate(
        self,
        state: State,
        load_factor: float | None = None,
        control: PathControl | None = None,
        opening: float | None = None,
        max_iterations: int | None = None,
        admissible_start: bool = False,
    ) -> NewtonReport:
        model, opts, share = self.model, self.options, self.share
        comm = share.comm
        free_owned, pres_owned = share.free_owned, share.prescribed_owned
        max_iterations = opts.max_iterations if max_iterations is None else max_iterations
        lay = model.layout
        new = state.copy()
        u = new.u.reshape(-1)  # view: updates go into new.u
        intact = share.local_pairs(new.intact)  # bond states are fixed during the solve
        active = self.active_dofs(new)
        report = NewtonReport(False, new, 0)
        clip = opts.tangent == "clipped"
        iterations_before = self.linear_solver.stats.get("iterations", 0)
        lam = float(state.load_factor)
        ubar = lay.prescribed_values
        v_bar = np.zeros(model.n_dofs)
        v_bar[lay.prescribed] = ubar
        loads = model.loads  # prescribed forces: the residual is f_int - f_ext (model.md Eq. F1)
        if control is not None:
            assert opening is not None
            c_full = control.vector(share)
            c_free = c_full[lay.free]
            c_pres = share.dot(c_full[lay.prescribed], ubar, pres_owned)
            w_scale = max(abs(opening), model.particles.spacing * model.law.critical_strain)

        hist = new.max_elongation  # the damage history of the last converged state
        self.system.begin(new.u, intact, share.local_particles(new.active), hist)
        energy_floor = self._energy_floor(intact)
        with np.errstate(all="ignore"):  # an inadmissible start is rejected just below
            resp = pair_response(model, new.u, intact, clip, hist)
        if admissible_start and not self._admissible(resp, intact):
            report.reason = "start not admissible (a pair at s <= 0)"
            return report
        f = internal_force(model, resp)
        du_c = np.zeros(lay.prescribed.size)
        adaptive = opts.forcing == "adaptive" and control is None
        rnorm_prev: float | None = None
        eta: float | None = None
        target = lam if load_factor is None else load_factor  # the load of a load-factor solve
        f_ext = self._external(target if control is None else lam)
        g = f if f_ext is None else f - f_ext  # the residual: internal minus external force
        if control is None:
            du_c = model.prescribed_displacement(target) - u[lay.prescribed]
        predicting = share.any(bool(np.any(du_c)))
        u_scale_floor = model.particles.spacing * model.law.critical_strain
        f_ref = model.force_scale
        first = True
        while True:
            r_free = g[lay.free]
            r_free[~active] = 0.0
            rnorm = share.norm(r_free, free_owned)
            scale = max(share.norm(g[lay.prescribed], pres_owned), f_ref)
            if f_ext is not None:
                scale = max(scale, share.norm(f_ext, share.dof_owned))
            gap = 0.0 if opening is None else opening - share.dot(c_full, u, share.dof_owned)
            if not first or control is not None:
                report.residuals.append(rnorm / scale)
                if not (np.isfinite(rnorm) and comm.all(bool(np.all(np.isfinite(u))))):
                    # never hand on NaN/inf: the caller cuts back or stops cleanly
                    report.reason = "non-finite residual or displacement"
                    return report
                increment = report.increments[-1] if report.increments else 0.0
                gap_ok = control is None or abs(gap) <= opts.rtol * w_scale
                load_ok = control is not None or not predicting  # a partial predictor
                if rnorm <= opts.rtol * scale and increment <= opts.utol and gap_ok and load_ok:
                    report.converged = True
                    break
                if report.iterations >= max_iterations:
                    report.reason = (
                        f"no convergence in {max_iterations} Newton iterations "
                        f"(residual {rnorm / scale:.2e})"
                    )
                    return report
            if control is None and predicting:
                v = np.zeros(model.n_dofs)
                v[lay.prescribed] = du_c
                rhs = -(g + apply_tangent(model, resp, v))[lay.free]  # consistent predictor
            else:
                rhs = -r_free
            rhs[~active] = 0.0
            lin_rtol = None
            if adaptive:
                eta = forcing_term(
                    rnorm, rnorm_prev, eta, share.norm(rhs, free_owned), opts.rtol * scale
                )
                lin_rtol = eta
            rnorm_prev = rnorm
            try:
                du_f = self.tangent_solve(resp, active, rhs, report, lin_rtol)
                dlam = 0.0
                if control is not None:
                    # bordering: du_f = a + b dlam, with b the response to a unit load factor
                    rhs_b = self._load_rate_rhs(resp, v_bar, lam, active)
                    b = self.tangent_solve(resp, active, rhs_b, report)
                    denom = share.dot(c_free, b, free_owned) + c_pres
                    if abs(denom) < 1e-300:
                        report.reason = "the controlled opening does not respond to the load"
                        return report
                    dlam = (gap - share.dot(c_free, du_f, free_owned)) / denom
                    du_f = du_f + dlam * b
            except LinearSolveError as exc:
                report.reason = f"linear solver failed: {exc}"
                return report
            if not (comm.all(bool(np.all(np.isfinite(du_f)))) and np.isfinite(dlam)):
                report.reason = "non-finite Newton increment"
                return report
            du_f[~active] = 0.0
            if control is not None:
                du_c = dlam * ubar
            # line search: keep every s > 0 (a predictor is cut together with its
            # prescribed part), and along a descent direction at fixed load require an
            # Armijo decrease of the potential energy: it globalises Newton through the
            # snap of a crack.
            energy0 = self._potential(resp, u, f_ext)
            fixed_load = control is None and not predicting
            slope = share.dot(g[lay.free], du_f, free_owned) if fixed_load else 0.0
            # pair energies are Phi + D with D >> Phi near rest: their round-off is ~eps * sum D
            noise = 1e-12 * (energy_floor + share.pair_total(np.abs(resp.energy)))
            check_energy = slope < 0.0 and abs(slope) > noise
            alpha = 1.0
            base = u.copy()
            for _ in range(opts.max_line_search):
                u[:] = base
                u[lay.free] += alpha * du_f
                u[lay.prescribed] += alpha * du_c
                with np.errstate(all="ignore"):  # s <= 0 gives inf/nan: rejected just below
                    trial = pair_response(model, new.u, intact, clip, hist)
                if self._admissible(trial, intact) and (
                    not check_energy
                    or self._potential(trial, u, f_ext) <= energy0 + 1e-4 * alpha * slope + noise
                ):
                    break
                alpha *= 0.5
            else:
                u[:] = base
                report.reason = "line search found no admissible step (s > 0, energy decrease)"
                return report
            if control is not None:
                lam += alpha * dlam
            elif alpha == 1.0:
                du_c = np.zeros_like(du_c)  # the predictor applied the whole load increment
                predicting = False
            else:
                # a cut predictor applied part of the load (free and prescribed parts
                # together, so no boundary layer is overstretched); the next iteration
                # predicts the rest from this state, whose tangent knows the new contacts
                du_c = model.prescribed_displacement(target) - u[lay.prescribed]
                predicting = share.any(bool(np.any(du_c)))
            first = False
            report.iterations += 1
            self.total_iterations += 1
            u_ref = max(share.norm(u[lay.free], free_owned), u_scale_floor)
            report.increments.append(alpha * share.norm(du_f, free_owned) / u_ref)
            resp = trial  # the line search evaluated the accepted point
            f = internal_force(model, resp)
            if control is not None and loads is not None:
                f_ext = self._external(lam)
            g = f if f_ext is None else f - f_ext
        new.load_factor = float(target) if control is None else lam
        new.response = resp if not clip else pair_response(model, new.u, intact, True, hist)
        new.internal_force = f
        report.linear_iterations = int(
            self.linear_solver.stats.get("iterations", 0) - iterations_before
        )
        return report


def make_equilibrium(
    model: Model,
    linear_solver: str | tuple | LinearSolver = "auto",
    options: NewtonOptions | None = None,
    comm: Comm | None = None,
    partition: str = "auto",
    on_solve: Callable[[NewtonReport], None] | None = None,
) -> EquilibriumSolver:
    """The Newton solver of ``model`` on the processes of ``comm``.

    One process (``comm`` None or of size 1): the whole model and a
    :class:`~pldem.linear_system.SerialSystem`.  More: this rank's share of a
    partition of the model and PETSc's distributed system
    (:func:`pldem.parallel.distribute`; ``linear_solver`` is mapped to a PETSc
    solver there).
    """
    if comm is None or comm.size == 1:
        return EquilibriumSolver(model, linear_solver, options, on_solve=on_solve)
    from .parallel import distribute  # PETSc and MPI only when a run is distributed

    share, system = distribute(model, comm, linear_solver, partition)
    return EquilibriumSolver(share=share, system=system, options=options, on_solve=on_solve)


@dataclass(frozen=True)
class OpeningControl:
    """An opening ``dot(n, u_b - u_a)`` between two particles, used as control variable.

    Parameters
    ----------
    a, b : int
        Particle indices (e.g. the two faces of a crack mouth), global numbering.
    direction : tuple of float
        Unit-normalised measuring direction ``n`` (e.g. ``(0, 1)``).
    """

    a: int
    b: int
    direction: tuple[float, ...]

    def vector(self, share: Share | Model) -> Array:
        """Coefficients ``c`` [n_local * dim] such that the opening is ``c . u``.

        On a distributed share the entries of ``a`` and ``b`` appear wherever the
        particle is local (owned or ghost); sums over owned DOFs count them once.
        """
        if isinstance(share, Model):
            share = serial_share(share)
        n = np.asarray(self.direction, dtype=float)
        n = n / np.linalg.norm(n)
        model = share.model
        c = np.zeros((model.particles.count, model.dim))
        ends = np.array([self.b, self.a], dtype=np.int64)
        local = share.particle_index(ends)
        for k, sign in zip(local, (1.0, -1.0)):
            if k >= 0:
                c[k] += sign * n
        return c.ravel()

    def opening(self, share: Share | Model, u: Array) -> float:
        """Current opening (mm) for local displacements ``u`` [n_local, dim]."""
        if isinstance(share, Model):
            share = serial_share(share)
        return share.dot(self.vector(share), u.reshape(-1), share.dof_owned)
