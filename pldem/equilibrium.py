"""Newton's method for static equilibrium under prescribed displacements.

Contract
--------
:class:`EquilibriumSolver` (one per model and run) owns the cached
:class:`~pldem.assembly.TangentPattern` and a linear solver.  Its
:meth:`~EquilibriumSolver.solve` moves a :class:`~pldem.state.State` from its
load factor to a new one (or re-equilibrates at the same one after bond
removal) and returns a :class:`NewtonReport`; the input state is not modified.

Algorithm (per increment)
-------------------------
1. Consistent predictor: the prescribed increment ``du_c`` enters through the
   tangent, ``K_ff du_f = -(r_f + K_fc du_c)``.
2. Newton iterations ``K_ff du_f = -r_f`` with a line search that halves the
   step until every shifted distance ``s`` stays positive (the potentials are
   singular at ``s = 0``) and, along descent directions, the potential energy
   decreases by Armijo's rule (this carries Newton through unstable crack
   growth at fixed load).
3. Converged when ``|r_f| <= rtol * max(|f_c|, F_ref)`` (``f_c`` the reaction
   vector, ``F_ref`` a nearest-bond peak force) and
   ``|du_f| <= utol * max(|u_f|, L eps_c)``.
4. If the linear solver reports a tangent that is not positive definite
   (compressed contacts, geometric term, mechanisms), the diagonal is shifted
   by ``mu * diag`` with ``mu`` = 1e-10, 1e-8, ..., 1e-4 (a Levenberg step: the
   residual stays exact, so the equilibrium found is unchanged); when that
   fails too, SuperLU solves the unshifted system.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field, replace

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from .assembly import (
    TangentPattern,
    apply_blocks,
    internal_force,
    pair_blocks,
    pair_geometry,
    pair_response,
    shifted_distance,
)
from .linear_solvers import (
    LinearSolveError,
    LinearSolver,
    NotPositiveDefiniteError,
    SuperLUSolver,
    make_linear_solver,
    rigid_body_modes,
)
from .model import Model
from .state import State

Array = NDArray[np.float64]
log = logging.getLogger("pldem.equilibrium")


@dataclass(frozen=True)
class NewtonOptions:
    """Newton settings.

    Parameters
    ----------
    rtol : float
        Residual tolerance relative to the reaction scale.
    utol : float
        Increment tolerance relative to the displacement scale.
    max_iterations : int
        Iterations per increment before giving up.
    max_line_search : int
        Step halvings allowed to keep every ``s > 0``.
    tangent : {"clipped", "exact"}
        ``"clipped"`` uses the paper's ``max(K(s), 0)`` for every bond;
        ``"exact"`` uses the true ``K(s)`` (negative past ``s_d``) whenever the
        resulting tangent factorises, and the clipped one otherwise.  The
        residual, hence the equilibrium found, is the same; ``"exact"`` keeps
        Newton quadratic while over-stretched bonds wait for removal.
    """

    rtol: float = 1e-8
    utol: float = 1e-6
    max_iterations: int = 100
    max_line_search: int = 30
    tangent: str = "exact"

    def __post_init__(self) -> None:
        if self.tangent not in ("clipped", "exact"):
            raise ValueError(f"tangent must be 'clipped' or 'exact', got {self.tangent!r}")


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
    linear_iterations: int = 0


class EquilibriumSolver:
    """Newton solver for one model.

    Parameters
    ----------
    model : Model
    linear_solver : str, (str, dict) or LinearSolver
        See :func:`pldem.linear_solvers.make_linear_solver`.
    options : NewtonOptions, optional
    """

    def __init__(
        self,
        model: Model,
        linear_solver: str | tuple | LinearSolver = "auto",
        options: NewtonOptions | None = None,
    ) -> None:
        self.model = model
        self.pattern = TangentPattern(model)
        self.linear_solver = make_linear_solver(linear_solver)
        self.options = options or NewtonOptions()
        self._near_nullspace: Array | None = None
        self._fallback = SuperLUSolver()
        self.total_iterations = 0

    # -- pieces -----------------------------------------------------------------
    def near_nullspace(self) -> Array:
        """Rigid-body modes on the free DOFs (for AMG), computed once."""
        if self._near_nullspace is None:
            self._near_nullspace = rigid_body_modes(
                self.model.particles.positions, self.model.layout.free
            )
        return self._near_nullspace

    def active_dofs(self, state: State) -> NDArray[np.bool_]:
        """Free DOFs [f] that belong to active (not free-fragment) particles."""
        return np.repeat(state.active, self.model.dim)[self.model.layout.free]

    def linear_solve(self, A: sp.csc_matrix, b: Array, report: NewtonReport) -> Array:
        """Solve ``A x = b`` with the documented fallback for indefinite tangents."""
        try:
            return self.linear_solver(A, b, self.near_nullspace())
        except LinearSolveError as first:
            diag = A.diagonal()
            scale = np.where(diag > 0, diag, np.max(np.abs(diag)) or 1.0)
            for mu in (1e-10, 1e-8, 1e-6, 1e-4):
                report.shifts += 1
                shifted = (A + sp.diags(mu * scale)).tocsc()
                shifted.sort_indices()
                try:
                    if shifted.nnz == A.nnz:
                        return self.linear_solver(shifted, b, self.near_nullspace())
                    return self._fallback(shifted, b)
                except LinearSolveError:
                    continue
            log.warning("tangent not positive definite (%s); using SuperLU", first)
            return self._fallback(A, b)

    def tangent_solve(
        self, resp, blocks: Array, active: NDArray[np.bool_], rhs: Array, report: NewtonReport
    ) -> Array:
        """Solve with the tangent of ``blocks``; an exact tangent that does not
        factorise is replaced by the paper's clipped one before any shift."""
        A = self.pattern.assemble(blocks, active)
        if np.all(resp.K >= 0):
            return self.linear_solve(A, rhs, report)
        try:
            return self.linear_solver(A, rhs, self.near_nullspace())
        except NotPositiveDefiniteError:
            report.clipped += 1
            clipped = replace(resp, K=np.maximum(resp.K, 0.0))
            return self.linear_solve(
                self.pattern.assemble(pair_blocks(clipped), active), rhs, report
            )

    def feasible(self, u: Array, intact: NDArray[np.bool_]) -> bool:
        """Whether every pair has ``s > 0`` at displacements ``u`` [n, dim]."""
        _, e, _ = pair_geometry(self.model, u)
        s = shifted_distance(self.model, e, intact)
        relevant = intact | (s < self.model.constants.contact_s)
        return bool(np.all(s[relevant] > 0))

    # -- Newton -----------------------------------------------------------------
    def solve(self, state: State, load_factor: float) -> NewtonReport:
        """Equilibrate ``state`` at ``load_factor``; returns a report with the new state."""
        model, opts = self.model, self.options
        lay = model.layout
        new = state.copy()
        u = new.u.reshape(-1)  # view: updates go into new.u
        active = self.active_dofs(new)
        report = NewtonReport(False, new, 0)
        clip = opts.tangent == "clipped"

        du_c = model.prescribed_displacement(load_factor) - u[lay.prescribed]
        resp = pair_response(model, new.u, new.intact, clip)
        blocks = pair_blocks(resp)
        f = internal_force(model, resp)
        if np.any(du_c):
            v = np.zeros(model.n_dofs)
            v[lay.prescribed] = du_c
            rhs = -(f + apply_blocks(model, blocks, v))[lay.free]
        else:
            rhs = -f[lay.free]
        rhs[~active] = 0.0
        u_scale_floor = model.particles.spacing * model.law.critical_strain
        f_ref = model.force_scale
        first = True
        while True:
            if not first:
                r_free = f[lay.free]
                r_free[~active] = 0.0
                rnorm = float(np.linalg.norm(r_free))
                scale = max(float(np.linalg.norm(f[lay.prescribed])), f_ref)
                report.residuals.append(rnorm / scale)
                if not np.isfinite(rnorm):
                    report.reason = "non-finite residual"
                    return report
                if rnorm <= opts.rtol * scale and report.increments[-1] <= opts.utol:
                    report.converged = True
                    break
                if report.iterations >= opts.max_iterations:
                    report.reason = (
                        f"no convergence in {opts.max_iterations} Newton iterations "
                        f"(residual {rnorm / scale:.2e})"
                    )
                    return report
                rhs = -r_free
            try:
                du_f = self.tangent_solve(resp, blocks, active, rhs, report)
            except LinearSolveError as exc:
                report.reason = f"linear solver failed: {exc}"
                return report
            if not np.all(np.isfinite(du_f)):
                report.reason = "non-finite Newton increment"
                return report
            du_f[~active] = 0.0
            # line search: keep every s > 0 (prescribed part applied in full), and after
            # the predictor require an Armijo decrease of the potential energy along a
            # descent direction: it globalises Newton through the snap of a crack.
            energy0 = float(resp.energy.sum())
            slope = float(f[lay.free] @ du_f) if not first else 0.0
            check_energy = slope < 0.0 and abs(slope) > 1e-12 * max(
                float(np.abs(resp.energy).sum()), 1e-300
            )
            alpha = 1.0
            base = u.copy()
            for _ in range(opts.max_line_search):
                u[:] = base
                u[lay.free] += alpha * du_f
                if first:
                    u[lay.prescribed] += du_c
                if self.feasible(new.u, new.intact):
                    if not check_energy:
                        break
                    trial = pair_response(model, new.u, new.intact, clip)
                    if float(trial.energy.sum()) <= energy0 + 1e-4 * alpha * slope:
                        break
                alpha *= 0.5
            else:
                u[:] = base
                report.reason = "line search found no admissible step (s > 0, energy decrease)"
                return report
            first = False
            report.iterations += 1
            self.total_iterations += 1
            u_ref = max(float(np.linalg.norm(u[lay.free])), u_scale_floor)
            report.increments.append(alpha * float(np.linalg.norm(du_f)) / u_ref)
            resp = pair_response(model, new.u, new.intact, clip)
            blocks = pair_blocks(resp)
            f = internal_force(model, resp)
        new.load_factor = float(load_factor)
        new.extra["response"] = resp
        new.extra["internal_force"] = f
        return report
