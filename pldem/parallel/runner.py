"""Distributed load history: the serial load loop with bond breaking agreed over all ranks.

Contract
--------
:class:`DistributedRunner` is :class:`pldem.loading.LoadHistoryRunner` for
``mpirun -n N``: the same targets, cutbacks, bond-removal rounds and
:class:`~pldem.loading.StepRecord` / :class:`~pldem.loading.Removal` records,
identical on every rank.  Each rank holds a :class:`DistributedState`: the
local :class:`~pldem.state.State` of its particles and pairs plus the
replicated global bond states (``m`` booleans) and fragment labels.

Bond breaking is consistent by construction: each rank computes ``s / s_d``
of the pairs it owns, the critical ratio is the global maximum
(``MPI_Allreduce``), the selected pairs are all-gathered (global ids in
ascending order, as :func:`pldem.fracture.bonds_to_break` returns them) and
every rank applies the same removals to its replicated and local bond
states.  Free fragments are labelled from the replicated bond states (a
connected-components pass per removal round, on every rank).

Supported: ``stepping.mode = "fixed"``, no opening control, no resume.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..assembly import internal_force, pair_response
from ..equilibrium import NewtonOptions, NewtonReport
from ..fracture import STRATEGIES, find_fragments
from ..loading import (
    FractureOptions,
    Removal,
    SteppingOptions,
    StepRecord,
    loaded_set,
    merge_diagnostics,
)
from ..model import Model
from ..state import State
from .decomposition import Decomposition
from .equilibrium import DistributedEquilibrium

Array = NDArray[np.float64]
log = logging.getLogger("pldem.parallel")


@dataclass
class DistributedState:
    """One rank's state: the local :class:`State` and the replicated global bond data.

    Attributes
    ----------
    local : State
        On the decomposition's local model.
    intact : ndarray of bool, shape [m]
        Global bond states (the same on every rank).
    fragment : ndarray of int, shape [n]
    active : ndarray of bool, shape [n]
    released : float
        Cumulative energy released by bond removals (N mm), as ``State.extra["released"]``.
    """

    local: State
    intact: NDArray[np.bool_]
    fragment: NDArray[np.int64]
    active: NDArray[np.bool_]
    released: float = 0.0

    def copy(self) -> DistributedState:
        """Deep copy of the arrays."""
        return DistributedState(
            self.local.copy(),
            self.intact.copy(),
            self.fragment.copy(),
            self.active.copy(),
            self.released,
        )


class DistributedRunner:
    """Run a load history over the ranks of the decomposition's communicator.

    Parameters
    ----------
    model : Model
        The global (replicated) model.
    dec : Decomposition
    equilibrium : DistributedEquilibrium
    load_factors : sequence of float
    fracture, stepping : option dataclasses
    loaded : (name, component, value), optional
        The loaded set as :func:`pldem.loading.loaded_set` returns it.
    """

    def __init__(
        self,
        model: Model,
        dec: Decomposition,
        equilibrium: DistributedEquilibrium,
        load_factors: Sequence[float] | Array,
        fracture: FractureOptions | None = None,
        stepping: SteppingOptions | None = None,
        loaded: tuple[str, int, float] | None = None,
    ) -> None:
        self.model = model
        self.dec = dec
        self.equilibrium = equilibrium
        self.system = equilibrium.system
        self.targets = np.asarray(load_factors, dtype=float)
        self.fracture = fracture or FractureOptions()
        self.stepping = stepping or SteppingOptions()
        if self.stepping.mode != "fixed":
            raise ValueError("the distributed runner supports stepping.mode = 'fixed' only")
        if self.fracture.strategy not in STRATEGIES:
            raise ValueError(f"unknown fracture strategy {self.fracture.strategy!r}")
        self.loaded = loaded or loaded_set(model)
        self.removals: list[Removal] = []
        self.stopped_reason = ""
        self.failure = ""
        dim = model.dim
        to_local = np.full(model.particles.count, -1, dtype=np.int64)
        to_local[dec.particles[: dec.n_owned]] = np.arange(dec.n_owned)
        # local DOFs [k, dim] of the owned particles of every constraint set (for reactions)
        self._set_dofs = {}
        for s in model.constraints:
            loc = to_local[s.indices]
            loc = loc[loc >= 0]
            self._set_dofs[s.name] = loc[:, None] * dim + np.arange(dim)[None, :]
        self._pair_local = np.full(model.pairs.count, -1, dtype=np.int64)
        self._pair_local[dec.pairs] = np.arange(dec.pairs.size)
        lay = dec.local.layout
        self._owned_prescribed = equilibrium.owned_prescribed
        self._prescribed = lay.prescribed
        self.state = self.initial_state()

    # -- state ------------------------------------------------------------------
    def initial_state(self) -> DistributedState:
        """Undeformed state; pieces cut free by pre-cracks are deactivated (as serially)."""
        model, dec = self.model, self.dec
        intact = model.pairs.bonded.copy()
        fragment, active = find_fragments(model, intact)
        n_local = dec.particles.size
        local = State(
            u=np.zeros((n_local, model.dim)),
            intact=intact[dec.pairs].copy(),
            active=active[dec.particles].copy(),
            fragment=fragment[dec.particles].copy(),
        )
        return DistributedState(local, intact, fragment, active)

    # -- records ------------------------------------------------------------------
    def _forces(self, state: DistributedState) -> tuple[Array, Array]:
        st = state.local
        resp = st.extra.get("response")
        if resp is None:
            resp = pair_response(self.dec.local, st.u, st.intact)
            st.extra["response"] = resp
            st.extra["internal_force"] = internal_force(self.dec.local, resp)
        return resp.energy, st.extra["internal_force"]

    def reactions(self, state: DistributedState) -> dict[str, list[float]]:
        """Reaction vector (N) of every constraint set, summed over the ranks."""
        _, f = self._forces(state)
        names = list(self._set_dofs)
        local = np.array([f[self._set_dofs[k]].sum(axis=0) for k in names]).reshape(
            len(names), self.model.dim
        )
        total = self.system.sums(local)
        return {k: total[a].tolist() for a, k in enumerate(names)}

    def record(
        self,
        state: DistributedState,
        iterations: int,
        rounds: int,
        broken_now: int,
        cutbacks: int,
        diagnostics: dict | None = None,
    ) -> StepRecord:
        """The :class:`StepRecord` of a converged state (the same on every rank)."""
        diag = diagnostics or {}
        energy, _ = self._forces(state)
        reactions = self.reactions(state)
        name, comp, value = self.loaded
        reaction = reactions[name][comp] if name else 0.0
        st = state.local
        return StepRecord(
            step=st.step,
            load_factor=st.load_factor,
            displacement=st.load_factor * value,
            reaction=float(reaction),
            newton_iterations=iterations,
            fracture_rounds=rounds,
            broken_now=broken_now,
            broken_bonds=int(np.count_nonzero(self.model.pairs.bonded & ~state.intact)),
            energy=self.equilibrium.energy(energy),
            external_work=st.external_work,
            dissipated=st.dissipated,
            released=state.released,
            cutbacks=cutbacks,
            free_fragments=int(np.unique(state.fragment[~state.active]).size),
            reaction_before_fracture=float(diag.get("reaction_before_fracture", reaction)),
            linear_iterations=int(diag.get("linear_iterations", 0)),
            not_positive_definite=int(diag.get("not_positive_definite", 0)),
            negative_pivots=int(diag.get("negative_pivots", 0)),
            reactions=reactions,
        )

    def _work_increment(self, old: DistributedState, new: DistributedState) -> float:
        _, f_old = self._forces(old)
        _, f_new = self._forces(new)
        p, mine = self._prescribed, self._owned_prescribed
        du = (new.local.u.reshape(-1)[p] - old.local.u.reshape(-1)[p])[mine]
        return 0.5 * self.system.sum(float(np.dot((f_old[p] + f_new[p])[mine], du)))

    # -- fracture ---------------------------------------------------------------
    def bonds_to_break(self, state: DistributedState) -> tuple[NDArray[np.int64], Array]:
        """Global ids (ascending) and ``s / s_d`` of the bonds to remove now, on every rank.

        :func:`pldem.fracture.bonds_to_break` with the critical ratio reduced
        over the ranks; each rank proposes only the pairs it owns.
        """
        st = state.local
        resp = st.extra["response"]
        s_d = self.dec.local.constants.s_d
        ratio = np.where(st.intact & self.dec.pair_owned, resp.s / s_d, 0.0)
        over = np.flatnonzero(ratio > 1.0)
        if self.fracture.strategy == "critical":
            top = self.system.max(float(ratio[over].max()) if over.size else 0.0)
            over = over[ratio[over] >= top * (1.0 - self.fracture.batch_tolerance)]
        ids = self.system.allgather(self.dec.pairs[over].astype(np.int64))
        ratios = self.system.allgather(ratio[over].astype(float))
        order = np.argsort(ids, kind="stable")
        return ids[order], ratios[order]

    def _solve(
        self, state: DistributedState, target: float
    ) -> tuple[NewtonReport, DistributedState]:
        rep = self.equilibrium.solve(state.local, target)
        new = DistributedState(
            rep.state,
            state.intact.copy(),
            state.fragment.copy(),
            state.active.copy(),
            state.released,
        )
        return rep, new

    def _break_bonds(
        self, state: DistributedState, diag: dict
    ) -> tuple[DistributedState, bool, int, int, int]:
        """Remove bonds and re-equilibrate until none is past ``s_d`` (serial semantics)."""
        rounds = broken = iterations = 0
        hold = state.local.load_factor
        while True:
            idx, ratio = self.bonds_to_break(state)
            if idx.size == 0:
                return state, True, rounds, broken, iterations
            if rounds >= self.fracture.max_rounds:
                self.failure = (
                    f"more than {self.fracture.max_rounds} bond-removal rounds at load factor "
                    f"{state.local.load_factor:.6g}"
                )
                return state, False, rounds, broken, iterations
            resp = state.local.extra["response"]
            e_before = self.equilibrium.energy(resp.energy)
            loc = self._pair_local[idx]
            loc = loc[loc >= 0]
            mine = loc[self.dec.pair_owned[loc]]
            removed_energy = self.system.sum(float(resp.energy[mine].sum()))
            trial = state.copy()
            trial.intact[idx] = False
            trial.local.intact[loc] = False
            trial.local.dissipated += removed_energy
            trial.fragment, trial.active = find_fragments(self.model, trial.intact)
            trial.local.fragment = trial.fragment[self.dec.particles]
            trial.local.active = trial.active[self.dec.particles]
            rep, new = self._solve(trial, hold)
            merge_diagnostics(diag, rep)
            iterations += rep.iterations
            if not rep.converged:
                self.failure = (
                    f"re-equilibration after removing {idx.size} bond(s) at load factor "
                    f"{state.local.load_factor:.6g} failed: {rep.reason}"
                )
                return state, False, rounds, broken, iterations
            e_after = self.equilibrium.energy(new.local.extra["response"].energy)
            new.released = state.released + (e_before - removed_energy - e_after)
            self.removals.extend(
                Removal(
                    new.local.step,
                    int(b),
                    int(self.model.pairs.i[b]),
                    int(self.model.pairs.j[b]),
                    new.local.load_factor,
                    float(q),
                )
                for b, q in zip(idx, ratio)
            )
            broken += idx.size
            rounds += 1
            state = new

    # -- the loop -----------------------------------------------------------------
    def steps(self) -> Iterator[tuple[StepRecord, DistributedState]]:
        """Advance through the targets, yielding ``(record, state)`` per converged state."""
        self._forces(self.state)
        for target in self.targets:
            if target <= self.state.local.load_factor + 1e-15:
                continue
            self.equilibrium.linear_solver.reset()
            increment = target - self.state.local.load_factor
            cutbacks = 0
            while self.state.local.load_factor < target - 1e-15:
                goal = min(target, self.state.local.load_factor + increment)
                diag: dict = {}
                rep, new = self._solve(self.state, goal)
                merge_diagnostics(diag, rep)
                failure = "" if rep.converged else rep.reason
                rounds = broken = 0
                iterations = diag.get("newton_iterations", 0)
                if not failure:
                    new.local.step = self.state.local.step + 1
                    new.local.external_work = self.state.local.external_work + (
                        self._work_increment(self.state, new)
                    )
                    name, comp, _ = self.loaded
                    if name:
                        diag["reaction_before_fracture"] = self.reactions(new)[name][comp]
                    if self.fracture.enabled:
                        self.failure = ""
                        done, final, rounds, broken, _ = self._break_bonds(new, diag)
                        iterations = diag.get("newton_iterations", 0)
                        if final:
                            new = done
                        else:
                            failure = self.failure
                            step = new.local.step
                            self.removals = [r for r in self.removals if r.step != step]
                if failure:
                    cutbacks += 1
                    if cutbacks > self.stepping.max_cutbacks:
                        self.stopped_reason = (
                            f"at {goal:.6g}: {failure} (after {cutbacks - 1} cutbacks)"
                        )
                        return
                    increment *= 0.5
                    continue
                self.state = new
                yield self.record(new, iterations, rounds, broken, cutbacks, diag), new

    def run(self) -> list[StepRecord]:
        """Run to the end (or until Newton gives up); return the history."""
        return [rec for rec, _ in self.steps()]


def make_runner(
    model: Model,
    load_factors: Sequence[float] | Array,
    comm,
    linear_solver: str | tuple = "auto",
    newton: NewtonOptions | None = None,
    fracture: FractureOptions | None = None,
    stepping: SteppingOptions | None = None,
    loaded: tuple[str, int, float] | None = None,
    partition: str = "auto",
) -> DistributedRunner:
    """Partition ``model`` over ``comm`` and build the rank's :class:`DistributedRunner`.

    ``linear_solver``: a ``("petsc", {...})`` spec is used as given; any
    other name (``auto``, ``cholmod``, ``splu``) becomes the distributed
    direct solver (MUMPS ``L D L^T``, whose inertia flags indefinite tangents
    as CHOLMOD does) and ``amg`` becomes CG + GAMG.
    """
    from ..petsc_solver import PetscSolver, has_mumps
    from .decomposition import decompose
    from .partition import partition_particles
    from .system import DistributedSystem

    owner = partition_particles(model, comm, partition)
    dec: Decomposition = decompose(model, owner, comm.getRank(), comm.getSize())
    system = DistributedSystem(dec, comm)
    options = petsc_options(linear_solver, has_mumps())
    solver = PetscSolver(**options, comm=comm)
    eq = DistributedEquilibrium(dec, system, solver, newton, model.force_scale)
    return DistributedRunner(model, dec, eq, load_factors, fracture, stepping, loaded)


def petsc_options(spec: str | tuple | list, mumps: bool) -> dict:
    """PETSc solver options for a serial linear-solver spec (see :func:`make_runner`)."""
    if isinstance(spec, (tuple, list)) and len(spec) == 2 and spec[0] == "petsc":
        return dict(spec[1])
    name = spec if isinstance(spec, str) else spec[0]
    if name == "petsc":
        return {}
    if name == "amg" or not mumps:
        return {"ksp_type": "cg", "pc_type": "gamg"}
    return {"ksp_type": "preonly", "pc_type": "cholesky"}
