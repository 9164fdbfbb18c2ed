"""Distributed Newton: the serial algorithm of :mod:`pldem.equilibrium` on one rank's share.

Contract
--------
:class:`DistributedEquilibrium` equilibrates a *local* :class:`~pldem.state.State`
(displacements and bond states of the local particles and pairs of a
:class:`~pldem.parallel.decomposition.Decomposition`) at a load factor.  It is
the serial :meth:`EquilibriumSolver._newton` step for step -- consistent
predictor, Newton with the ``s > 0`` / Armijo line search, the same
convergence test, exact tangent with the clipped one as fallback, diagonal
shifts, then a direct LU -- with every norm, dot product, energy and
feasibility test reduced over the ranks, so every rank takes the same
decisions.  Pair evaluation and assembly are local (owned rows only), the
solve is PETSc's.  Opening control (the bordered system) is not supported.
"""

from __future__ import annotations

import logging
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from ..assembly import PairResponse, apply_blocks, internal_force, pair_blocks, pair_response
from ..equilibrium import NewtonOptions, NewtonReport
from ..linear_solvers import LinearSolveError, NotPositiveDefiniteError, rigid_body_modes
from ..pair_laws import well_depth
from ..petsc_solver import PetscSolver
from ..state import State
from .decomposition import Decomposition
from .system import DistributedSystem

Array = NDArray[np.float64]
log = logging.getLogger("pldem.parallel")


class DistributedEquilibrium:
    """Newton solver of one rank.

    Parameters
    ----------
    dec : Decomposition
    system : DistributedSystem
    solver : PetscSolver
        On the system's communicator.
    options : NewtonOptions, optional
    force_scale : float
        The global model's characteristic pair force (N), for the residual test.
    """

    def __init__(
        self,
        dec: Decomposition,
        system: DistributedSystem,
        solver: PetscSolver,
        options: NewtonOptions | None,
        force_scale: float,
    ) -> None:
        self.dec = dec
        self.model = dec.local
        self.system = system
        self.linear_solver = solver
        self.options = options or NewtonOptions()
        self.force_scale = float(force_scale)
        self.total_iterations = 0
        k = dec.n_owned_free
        lay = self.model.layout
        self.k = k
        # owned prescribed DOFs: the ones whose reactions this rank sums
        self.owned_prescribed = dec.owned_dofs[lay.prescribed]
        modes = rigid_body_modes(self.model.particles.positions, lay.free)[:k]
        solver.near_nullspace(system.A, modes)
        self._fallback: PetscSolver | None = None

    # -- reductions over owned entries -------------------------------------------
    def energy(self, energy: Array) -> float:
        """Global sum of pair energies [m_local] (N mm), each pair counted once."""
        return self.system.sum(float(energy[self.dec.pair_owned].sum()))

    def active_dofs(self, state: State) -> NDArray[np.bool_]:
        """Local free DOFs [f_local] of active particles."""
        return np.repeat(state.active, self.model.dim)[self.model.layout.free]

    def admissible(self, resp: PairResponse, intact: NDArray[np.bool_]) -> bool:
        """Whether every interacting local pair has ``s > 0`` and finite energy (no reduction)."""
        relevant = intact | (resp.s < self.model.constants.contact_s)
        s = resp.s[relevant]
        return bool(np.all(s > 0) and np.all(np.isfinite(resp.energy[relevant])))

    def _energy_floor(self, intact: NDArray[np.bool_]) -> float:
        keep = intact & self.dec.pair_owned
        R = self.model.constants.R[keep]
        return self.system.sum(float(well_depth(self.model.law.K0, R, self.model.law.n).sum()))

    # -- linear solves ------------------------------------------------------------
    def _solve(
        self,
        blocks: Array,
        active: NDArray[np.bool_],
        rhs: Array,
        shift: Array | None = None,
        solver: PetscSolver | None = None,
    ) -> Array:
        """Assemble, solve, and return the increment of every local free DOF [f_local]."""
        sysm = self.system
        sysm.assemble(blocks, active, shift)
        sysm.set_rhs(rhs[: self.k])
        sysm.x.set(0.0)
        (solver or self.linear_solver).solve_petsc(sysm.A, sysm.b, sysm.x)
        return sysm.ghost_values()

    def fallback(self) -> PetscSolver:
        """Direct LU (MUMPS): the distributed counterpart of the serial SuperLU fallback."""
        if self._fallback is None:
            self._fallback = PetscSolver("preonly", "lu", comm=self.system.comm)
        return self._fallback

    def linear_solve(
        self, blocks: Array, active: NDArray[np.bool_], rhs: Array, report: NewtonReport
    ) -> Array:
        """Solve with the documented fallback for indefinite tangents (diagonal shifts, LU)."""
        try:
            return self._solve(blocks, active, rhs)
        except LinearSolveError as first:
            csc = self.system.pattern.assemble(blocks, active)
            diag = self.system.owned_diagonal(csc)
            big = self.system.max(float(np.max(np.abs(diag), initial=0.0))) or 1.0
            scale = np.where(diag > 0, diag, big)
            for mu in (1e-10, 1e-8, 1e-6, 1e-4):
                report.shifts += 1
                try:
                    return self._solve(blocks, active, rhs, shift=mu * scale)
                except LinearSolveError:
                    continue
            log.warning("tangent not positive definite (%s); using LU", first)
            return self._solve(blocks, active, rhs, solver=self.fallback())

    def tangent_solve(
        self,
        resp: PairResponse,
        blocks: Array,
        active: NDArray[np.bool_],
        rhs: Array,
        report: NewtonReport,
        nonnegative: bool,
    ) -> Array:
        """Exact tangent first; the clipped one when it is not positive definite.

        ``nonnegative``: whether every pair stiffness of every rank is >= 0.
        """
        if nonnegative:
            return self.linear_solve(blocks, active, rhs, report)
        try:
            return self._solve(blocks, active, rhs)
        except NotPositiveDefiniteError:
            report.clipped += 1
            clipped = replace(resp, K=np.maximum(resp.K, 0.0))
            return self.linear_solve(pair_blocks(clipped), active, rhs, report)

    # -- Newton -------------------------------------------------------------------
    def solve(self, state: State, load_factor: float) -> NewtonReport:
        """Equilibrate the local ``state`` at ``load_factor`` (collective over the ranks).

        Each iteration costs three reductions (state measures, slope, and one
        per line-search trial) besides the solver's own: the serial test's
        norms, energies and flags are fused into one ``MPI_Allreduce`` each.
        """
        model, opts, k, sysm = self.model, self.options, self.k, self.system
        lay = model.layout
        own = self.dec.pair_owned
        new = state.copy()
        u = new.u.reshape(-1)
        active = self.active_dofs(new)
        report = NewtonReport(False, new, 0)
        clip = opts.tangent == "clipped"
        iterations_before = self.linear_solver.stats.get("iterations", 0)
        resp = pair_response(model, new.u, new.intact, clip)
        blocks = pair_blocks(resp)
        f = internal_force(model, resp)
        du_c = model.prescribed_displacement(load_factor) - u[lay.prescribed]
        any_du_c = not sysm.all(not np.any(du_c))
        u_scale_floor = model.particles.spacing * model.law.critical_strain
        floor = self._energy_floor(new.intact)  # bond states are fixed during the solve
        first = True
        step = np.zeros(0)
        while True:
            r_free = f[lay.free]
            r_free[~active] = 0.0
            fc = f[lay.prescribed][self.owned_prescribed]
            uf = u[lay.free][:k]
            (rr, cc, energy0, abs_energy, uu, dd), (finite, k_ok) = sysm.reduce(
                [
                    r_free[:k] @ r_free[:k],
                    fc @ fc,
                    resp.energy[own].sum(),
                    np.abs(resp.energy[own]).sum(),
                    uf @ uf,
                    step @ step,
                ],
                [np.all(np.isfinite(u)) and np.all(np.isfinite(f)), np.all(resp.K >= 0)],
            )
            rnorm = float(np.sqrt(rr))
            scale = max(float(np.sqrt(cc)), self.force_scale)
            if not first:
                u_ref = max(float(np.sqrt(uu)), u_scale_floor)
                report.increments.append(float(np.sqrt(dd)) / u_ref)
                report.residuals.append(rnorm / scale)
                if not (np.isfinite(rnorm) and finite):
                    report.reason = "non-finite residual or displacement"
                    return report
                increment = report.increments[-1]
                if rnorm <= opts.rtol * scale and increment <= opts.utol:
                    report.converged = True
                    break
                if report.iterations >= opts.max_iterations:
                    report.reason = (
                        f"no convergence in {opts.max_iterations} Newton iterations "
                        f"(residual {rnorm / scale:.2e})"
                    )
                    return report
            if first and any_du_c:
                v = np.zeros(model.n_dofs)
                v[lay.prescribed] = du_c
                rhs = -(f + apply_blocks(model, blocks, v))[lay.free]  # consistent predictor
            else:
                rhs = -r_free
            rhs[~active] = 0.0
            try:
                du_f = self.tangent_solve(resp, blocks, active, rhs, report, k_ok)
            except LinearSolveError as exc:
                report.reason = f"linear solver failed: {exc}"
                return report
            du_f[~active] = 0.0
            fixed_load = not (first and any_du_c)
            (slope,), (finite_step,) = sysm.reduce(
                [f[lay.free][:k] @ du_f[:k] if fixed_load else 0.0], [np.all(np.isfinite(du_f))]
            )
            if not finite_step:
                report.reason = "non-finite Newton increment"
                return report
            noise = 1e-12 * (floor + abs_energy)
            check_energy = slope < 0.0 and abs(slope) > noise
            alpha = 1.0
            base = u.copy()
            for _ in range(opts.max_line_search):
                u[:] = base
                u[lay.free] += alpha * du_f
                if first:
                    u[lay.prescribed] += du_c
                with np.errstate(all="ignore"):  # s <= 0 gives inf/nan: rejected just below
                    trial = pair_response(model, new.u, new.intact, clip)
                (e_trial,), (ok,) = sysm.reduce(
                    [trial.energy[own].sum()], [self.admissible(trial, new.intact)]
                )
                if ok and (not check_energy or e_trial <= energy0 + 1e-4 * alpha * slope + noise):
                    break
                alpha *= 0.5
            else:
                u[:] = base
                report.reason = "line search found no admissible step (s > 0, energy decrease)"
                return report
            first = False
            report.iterations += 1
            self.total_iterations += 1
            step = alpha * du_f[:k]
            resp = trial  # the line search evaluated the accepted point
            blocks = pair_blocks(resp)
            f = internal_force(model, resp)
        new.load_factor = float(load_factor)
        new.extra["response"] = resp if not clip else pair_response(model, new.u, new.intact)
        new.extra["internal_force"] = f
        report.linear_iterations = int(
            self.linear_solver.stats.get("iterations", 0) - iterations_before
        )
        return report
