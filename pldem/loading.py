"""Incremental displacement-control loop with bond breaking between load steps.

Contract
--------
:class:`LoadHistoryRunner` drives a :class:`~pldem.model.Model` through a
sequence of target load factors ``[k]`` (prescribed displacement = load factor
x constraint values).  For every target it

1. solves the increment with Newton (:class:`~pldem.equilibrium.EquilibriumSolver`),
   halving the increment on failure up to ``max_cutbacks`` times;
2. removes bonds past ``s_d`` (:func:`~pldem.fracture.bonds_to_break`), tags
   free fragments, and re-solves at the same load until no bond exceeds
   ``s_d`` (at most ``max_rounds`` rounds);
3. yields a :class:`StepRecord` and the converged :class:`~pldem.state.State`.

When Newton gives up, the runner stops, keeps the last converged state and
sets ``stopped_reason``.  Every removal is recorded in ``removals``.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .assembly import internal_force, pair_response
from .contact_search import NeighbourList, SearchOptions, approached, extend_state
from .equilibrium import (
    EquilibriumBackend,
    NewtonOptions,
    NewtonReport,
    PathControl,
    make_equilibrium,
)
from .fracture import bonds_to_break, find_fragments, spent_bonds, update_damage
from .linear_solvers import LinearSolver
from .linear_system import SerialSystem
from .loads import LoadControl
from .model import Model
from .options import Options, option
from .share import Comm, serial_share
from .specs import TOLERANCE, Boolean, Integer, Number, String
from .state import State, initial_state

Array = NDArray[np.float64]
log = logging.getLogger("pldem.loading")


MAX_CONTACT_REDOS = 10
"""Re-solves of one load step for new contacts before the run stops (docs/model.md)."""


@dataclass(frozen=True)
class FractureOptions(Options):
    """Bond-removal settings: the ``[fracture]`` keys of a case.

    Each field is declared once with its spec, unit and meaning
    (:func:`pldem.options.option`); the strategies are those of
    :func:`pldem.fracture.bonds_to_break`.
    """

    enabled: bool = option(
        True, Boolean(), "", "break bonds stretched past the peak distance s_d (Eq. 13)"
    )
    strategy: str = option(
        "critical",
        String(("critical", "all")),
        "",
        "per round remove the most stretched bond and those within `batch_tolerance` of it, "
        "or every bond past s_d",
    )
    batch_tolerance: float = option(
        0.01, Number(0.0, 1.0, open_high=True), "-", "relative band of the critical strategy"
    )
    max_rounds: int = option(
        2000, Integer(1), "-", "removal and re-equilibration rounds allowed per load step"
    )


STEPPING_MODES = ("fixed", "event", "path")
FORCE_CASCADE_ROUNDS = 50
"""Removal rounds a cascade at fixed force may take before force control hands over to
load control (docs/model.md, section 12): both follow the same equilibria, so switching
early costs nothing, and a crack that runs at fixed force would otherwise be followed
round by round until the body is cut through."""


@dataclass(frozen=True)
class SteppingOptions(Options):
    """Load-stepping settings: the stepping keys of a case's ``[loading]`` table.

    Each case field is declared once with its spec, unit and meaning
    (:func:`pldem.options.option`).  ``max_event_iterations`` (load-factor
    corrections allowed to locate one event) is set from Python only.
    """

    max_cutbacks: int = option(
        8, Integer(0, 60), "-", "halvings of a failed increment before the run stops"
    )
    mode: str = option(
        "fixed",
        String(STEPPING_MODES),
        "",
        "`fixed`: the targets are the load steps; `event`: an increment that would carry a "
        "bond past `s_d` is shortened so that the most stretched bond ends within "
        "`event_tolerance` of `s_d`: bonds break one event at a time and peak load and crack "
        "path no longer depend on `steps`; `path`: as `event`, and every removal is a record "
        "too, at the load where the next bond reaches `s_d`: the load may fall (snap-back) "
        "and the history is the saw-tooth path of sequentially linear analysis",
    )
    event_tolerance: float = option(
        1e-3, TOLERANCE, "-", "event mode: accepted overshoot of `s/s_d` above 1"
    )
    max_event_iterations: int = 40


@dataclass(frozen=True)
class StepRecord:
    """One converged state of the run (one row of ``history.csv``).

    ``displacement`` (mm) and ``reaction`` (N) are for the loaded constraint
    set along its loading component; ``reactions`` holds every set's reaction
    vector.  ``reaction_before_fracture`` is the reaction of the converged
    state of this step *before* its bond removals (the load that broke them;
    its largest-magnitude entry is the *peak before fracture rounds*, while the
    peak load is that of ``reaction``: docs/output.md).  ``opening`` is the
    controlled opening (mm) under opening control, 0 otherwise (no NaN is ever
    written).  Energies in N mm.
    """

    step: int
    load_factor: float
    displacement: float
    reaction: float
    newton_iterations: int
    fracture_rounds: int
    broken_now: int
    broken_bonds: int
    energy: float
    external_work: float
    dissipated: float
    released: float
    cutbacks: int
    free_fragments: int
    reaction_before_fracture: float = 0.0
    linear_iterations: int = 0
    not_positive_definite: int = 0
    negative_pivots: int = 0
    opening: float = 0.0
    reactions: dict[str, list[float]] = field(default_factory=dict)

    def row(self) -> dict[str, float | int]:
        """Flat dict for CSV output (reactions expanded to ``reaction_<set>_<axis>``)."""
        d = asdict(self)
        reactions = d.pop("reactions")
        for name, vec in reactions.items():
            for axis, value in zip("xyz", vec):
                d[f"reaction_{name}_{axis}"] = value
        return d


@dataclass(frozen=True)
class Removal:
    """A bond removal: load step, pair index, particles, load factor, ``s / s_break``."""

    step: int
    bond: int
    i: int
    j: int
    load_factor: float
    stretch_ratio: float


@dataclass
class StepDiagnostics:
    """Counters of one load step, summed over its Newton solves (history.csv columns).

    ``reaction_before_fracture`` (N) is the load of the converged state before
    the step's bond removals (None until known).
    """

    newton_iterations: int = 0
    linear_iterations: int = 0
    not_positive_definite: int = 0
    negative_pivots: int = 0
    reaction_before_fracture: float | None = None

    def add(self, rep: NewtonReport) -> None:
        """Accumulate a Newton report's counters."""
        self.newton_iterations += rep.iterations
        self.linear_iterations += rep.linear_iterations
        self.not_positive_definite += rep.clipped + (rep.shifts > 0)
        self.negative_pivots = max(self.negative_pivots, rep.negative_pivots)


def loaded_set(model: Model, name: str | None = None) -> tuple[str, int, float]:
    """Name, component and value (mm at load factor 1) of the set that drives the load.

    By default the set and component with the largest prescribed value; with
    ``name``, the largest component of that set.
    """
    best = ("", 0, 0.0)
    for s in model.constraints:
        if name is not None and s.name != name:
            continue
        for c, v in zip(s.components, s.values):
            if abs(v) > abs(best[2]) or best[0] == "":
                best = (s.name, c, v)
    if name is not None and best[0] != name:
        raise ValueError(f"no constraint set named {name!r}")
    return best


class LoadHistoryRunner:
    """Run a load history; iterate :meth:`steps` to get records as they converge.

    The same loop runs a serial run and every rank of a distributed one: it sees
    the model through the equilibrium solver's :class:`~pldem.share.Share`, takes
    every decision from reduced (global) quantities, and applies the same
    removals to the replicated bond states on every process.

    Parameters
    ----------
    model : Model
        The whole model (replicated on every process of a distributed run).
    load_factors : sequence of float
        Increasing target load factors, e.g. ``np.linspace(0, 1, 101)[1:]``.
    linear_solver : str, (str, dict) or LinearSolver
    newton, fracture, stepping : option dataclasses
    state : State, optional
        Start state in global numbering (a checkpoint's); default the undeformed state.
    removals : list of Removal, optional
        Removals before ``state`` (when resuming).
    equilibrium : EquilibriumBackend, optional
        The equilibrium solver; default Newton (:func:`~pldem.equilibrium.make_equilibrium`
        on ``comm``), or e.g. :class:`pldem.dynamics.RelaxationSolver` for dynamic relaxation.
    control : OpeningControl or LoadControl, optional
        Indirect displacement control: the targets are then openings (mm) of
        this control and the load factor is solved for (it may decrease: snap-back).
    loaded : str, optional
        Name of the constraint set whose displacement and reaction are reported as the load
        (default: the one with the largest prescribed value).
    comm : Comm, optional
        The processes of a distributed run (:func:`pldem.parallel.world`); default serial.
    partition : str
        Partition method of a distributed run (see :mod:`pldem.parallel.partition`).
    contact : SearchOptions, optional
        The contact search for new neighbours (:mod:`pldem.contact_search`, serial
        only): built at the start and after every load step that moved a particle
        more than half the list's margin; a step during which new pairs came into
        contact is solved again with them (docs/model.md, "Contact search").
    """

    def __init__(
        self,
        model: Model,
        load_factors: Sequence[float] | Array,
        linear_solver: str | tuple | LinearSolver = "auto",
        newton: NewtonOptions | None = None,
        fracture: FractureOptions | None = None,
        stepping: SteppingOptions | None = None,
        state: State | None = None,
        removals: list[Removal] | None = None,
        equilibrium: EquilibriumBackend | None = None,
        loaded: str | None = None,
        control: PathControl | None = None,
        comm: Comm | None = None,
        partition: str = "auto",
        contact: SearchOptions | None = None,
    ) -> None:
        self.targets = np.asarray(load_factors, dtype=float)
        self.equilibrium = equilibrium or make_equilibrium(
            model, linear_solver, newton, comm=comm, partition=partition
        )
        self.share = self.equilibrium.share
        self.model = self.share.model  # the local model (the whole one in a serial run)
        self.reference = model
        self.fracture = fracture or FractureOptions()
        self.stepping = stepping or SteppingOptions()
        if state is None:
            self.state = initial_state(self.share)
        else:
            self.state = state.copy()
            self.state.u = np.array(self.share.local_particles(state.u), dtype=float)
            if state.max_elongation is not None:
                self.state.max_elongation = np.array(
                    self.share.local_pairs(state.max_elongation), dtype=float
                )
            self.state.response = self.state.internal_force = None
        self.removals: list[Removal] = list(removals or [])
        self.stopped_reason = ""
        self.failure = ""
        self.control = control
        self.loaded = loaded_set(model, loaded)
        # load control: a proportional force and no prescribed displacement drive the run
        loads = model.loads
        self.force_driven = (
            loads is not None and loads.drives and not np.any(model.layout.prescribed_values)
        )
        self.load_magnitude = loads.magnitude() if loads is not None else 0.0
        self.switched: tuple[float, str] | None = None
        # called as on_round(rounds, broken, state) after each bond-removal round of a step
        # (the progress display; every process calls it at the same point)
        self.on_round: Callable[[int, int, State], None] | None = None
        self.separated = False  # a removal cut the loaded particles free of the supports
        """(load factor, reason) where force control gave way to :class:`LoadControl`."""
        # converged (load factor, u) since the last bond removal, for the extrapolated guess
        self._path: list[tuple[float, Array]] = [(self.state.load_factor, self.state.u.copy())]
        self.search: NeighbourList | None = None
        if contact is not None:
            if self.share.distributed:
                raise ValueError("the contact search (contact.search) is serial only")
            if self.fracture.enabled and self.stepping.mode == "path":
                raise ValueError(
                    "the contact search (contact.search) needs loading.mode "
                    "'fixed' or 'event', not 'path'"
                )
            self.search = NeighbourList(contact, model.pairs.count)
        dim = model.dim
        # local DOFs [k, dim] of the owned particles of every constraint set (for reactions)
        self._set_dofs = {
            s.name: self.share.owned_particles(s.indices)[:, None] * dim + np.arange(dim)[None, :]
            for s in model.constraints
        }

    # -- records ----------------------------------------------------------------
    def _forces(self, state: State) -> tuple[Array, Array]:
        if state.response is None or state.internal_force is None:
            intact = self.share.local_pairs(state.intact)
            state.response = pair_response(self.model, state.u, intact, True, state.max_elongation)
            state.internal_force = internal_force(self.model, state.response)
        return state.response.energy, state.internal_force

    def _residual(self, state: State) -> Array:
        """``f_int - f_ext`` [n_local * dim] (N): the supports' reactions on prescribed DOFs."""
        _, f = self._forces(state)
        f_ext = self.model.external_force(state.load_factor)
        return f if f_ext is None else f - f_ext

    def reactions(self, state: State) -> dict[str, list[float]]:
        """Reaction force vector (N) of every constraint set, by name.

        The force the support exerts on the body: internal less prescribed force,
        summed over the set (a prescribed force on a supported particle goes to the support).
        """
        g = self._residual(state)
        sums = self.share.comm.sums
        return {name: sums(g[dofs].sum(axis=0)).tolist() for name, dofs in self._set_dofs.items()}

    def load(self, state: State) -> tuple[float, float]:
        """The load of ``state``: (displacement (mm), force (N)) of the history columns.

        Under displacement loading, the loaded set's prescribed displacement and
        reaction along its loading component.  Under load control (proportional
        forces drive the run), the displacement work-conjugate to the forces,
        ``w = f_p . u / P``, and the applied load ``lambda P`` (docs/model.md, Eq. F4).
        """
        if self.force_driven:
            assert self.model.loads is not None
            w = LoadControl().opening(self.share, state.u)
            return w, state.load_factor * self.load_magnitude
        name, comp, value = self.loaded
        reaction = self.reactions(state)[name][comp] if name else 0.0
        return state.load_factor * value, float(reaction)

    def record(
        self,
        state: State,
        iterations: int,
        rounds: int,
        broken_now: int,
        cutbacks: int,
        diagnostics: StepDiagnostics | None = None,
    ) -> StepRecord:
        """Build the :class:`StepRecord` of a converged state (the same on every process)."""
        diag = diagnostics or StepDiagnostics()
        energy, _ = self._forces(state)
        reactions = self.reactions(state)
        displacement, reaction = self.load(state)
        before = diag.reaction_before_fracture
        n_free = int(np.unique(state.fragment[~state.active]).size)
        return StepRecord(
            step=state.step,
            load_factor=state.load_factor,
            displacement=float(displacement),
            reaction=float(reaction),
            newton_iterations=iterations,
            fracture_rounds=rounds,
            broken_now=broken_now,
            broken_bonds=int(np.count_nonzero(self.reference.pairs.bonded & ~state.intact)),
            energy=self.share.pair_total(energy),
            external_work=state.external_work,
            dissipated=state.dissipated,
            released=float(state.released),
            cutbacks=cutbacks,
            free_fragments=n_free,
            reaction_before_fracture=float(reaction if before is None else before),
            linear_iterations=int(diag.linear_iterations),
            not_positive_definite=int(diag.not_positive_definite),
            negative_pivots=int(diag.negative_pivots),
            opening=0.0 if self.control is None else self.progress(state),
            reactions=reactions,
        )

    def _work_increment(self, old: State, new: State) -> float:
        """External work (N mm) from ``old`` to ``new``, by the trapezoidal rule.

        The supports' forces on the prescribed DOFs (the internal force there, which
        includes any prescribed force on them) and the prescribed forces on the free
        DOFs: ``sum 0.5 (F_old + F_new) . du``.
        """
        lay, share = self.model.layout, self.share
        _, f_old = self._forces(old)
        _, f_new = self._forces(new)
        du_all = new.u.reshape(-1) - old.u.reshape(-1)
        du = du_all[lay.prescribed]
        f_sum = f_old[lay.prescribed] + f_new[lay.prescribed]
        work = 0.5 * share.dot(f_sum, du, share.prescribed_owned)
        loads = self.model.loads
        if loads is not None:
            p_sum = loads.at(old.load_factor) + loads.at(new.load_factor)
            work += 0.5 * share.dot(p_sum[lay.free], du_all[lay.free], share.free_owned)
        return work

    def global_state(self, state: State) -> State:
        """``state`` with global displacements [n, dim] (collective; serially ``state``)."""
        if not self.share.distributed:
            return state
        out = state.without_caches()
        out.u = self.share.global_u(state.u)
        if state.max_elongation is not None:
            out.max_elongation = self.share.global_pair_values(state.max_elongation)
        return out

    # -- the loop ---------------------------------------------------------------
    def _solve(self, state: State, target: float) -> NewtonReport:
        """Equilibrate at ``target``: a load factor, or an opening under opening control.

        From the last state of the load path, Newton starts at the extrapolation
        of the path (see :meth:`extrapolate`); the solver falls back to the
        consistent predictor when that start does not converge.
        """
        if self.control is not None:
            return self.equilibrium.solve_opening(state, self.control, target)
        guess = None
        on_path = bool(self._path) and np.array_equal(state.u, self._path[-1][1])
        if self.share.comm.all(on_path):
            guess = self.extrapolate(target)
        return self.equilibrium.solve(state, target, guess)

    def extrapolate(self, target: float) -> Array | None:
        """Lagrange extrapolation of ``u`` [n_local, dim] along the load path to ``target``.

        Quadratic through the last three converged states with the current bond
        set, linear through two; None with fewer, or when ``target`` lies more
        than two of the last steps ahead (the error grows like a power of that
        ratio).  Displacement fields are smooth in the load between bond
        removals, so the quadratic guess is O(h^3) where the consistent
        (tangent) predictor is O(h^2): at 4e4 particles it saves one of four
        Newton solves per step.
        """
        pts = self._path[-3:]
        if len(pts) < 2:
            return None
        lf = [p[0] for p in pts]
        t = float(target)
        if any(b <= a for a, b in zip(lf, lf[1:])) or t <= lf[-1]:
            return None
        if t - lf[-1] > 2.0 * (1.0 + 1e-9) * (lf[-1] - lf[-2]):
            return None
        guess = np.zeros_like(pts[-1][1])
        for k, (lk, uk) in enumerate(pts):
            w = 1.0
            for m, (lm, _) in enumerate(pts):
                if m != k:
                    w *= (t - lm) / (lk - lm)
            guess += w * uk
        return guess

    def _extend_path(self, state: State, broken: int) -> None:
        """Record a converged state; bond removals restart the path (u is not smooth there)."""
        if broken or (self._path and self._path[-1][0] >= state.load_factor):
            self._path = []
        self._path = (self._path + [(float(state.load_factor), state.u.copy())])[-3:]

    def snapshot(self) -> dict[str, Array]:
        """What a resumed run needs besides the state: the solver's and the path's (arrays).

        Collective in a distributed run (the path is gathered to global numbering).
        """
        snap = dict(self.equilibrium.snapshot())
        snap["path_load_factor"] = np.array([lf for lf, _ in self._path], dtype=float)
        snap["path_u"] = np.array([self.share.global_u(u) for _, u in self._path], dtype=float)
        if self.search is not None:
            snap.update(self.search.snapshot(self.model))
        return snap

    def restore(self, snapshot: dict[str, Array]) -> None:
        """Continue from :meth:`snapshot` (taken when ``self.state`` was current)."""
        if self.search is not None and "contact_pairs" in snapshot:
            self._adopt(self.search.restore(self.reference, snapshot))
        solver = {k: v for k, v in snapshot.items() if not k.startswith(("path_", "contact_"))}
        self.equilibrium.restore(solver)
        if "path_load_factor" in snapshot:
            lf, us = snapshot["path_load_factor"], snapshot["path_u"]
            self._path = [
                (float(a), self.share.local_particles(np.array(b, dtype=float)))
                for a, b in zip(lf, us)
            ]

    def progress(self, state: State) -> float:
        """The controlled quantity of ``state``: load factor, or opening (mm)."""
        if self.control is None:
            return state.load_factor
        return self.control.opening(self.share, state.u)

    def max_stretch_ratio(self, state: State) -> float:
        """Largest ``s / s_break`` over intact bonds (0 when none is left)."""
        self._forces(state)
        assert state.response is not None
        intact = self.share.local_pairs(state.intact)
        ratio = np.where(intact, state.response.s / self.model.constants.s_break, 0.0)
        return self.share.pair_max(ratio)

    def _accept(self, state: State) -> None:
        """Raise the damage history to a converged state, in place (no-op without one)."""
        self._forces(state)
        assert state.response is not None
        intact = self.share.local_pairs(state.intact)
        hist, resp, lost = update_damage(self.model, intact, state.max_elongation, state.response)
        state.max_elongation = hist
        state.response = resp
        if lost is not None:  # the same on every process: a collective
            state.dissipated += self.share.pair_total(lost)

    def _load_lost(self, state: State) -> bool:
        """Whether every particle the proportional forces act on is in a free fragment."""
        loads = self.reference.loads
        if loads is None:
            return False
        f = loads.proportional.reshape(-1, self.reference.dim)
        loaded = np.any(f != 0.0, axis=1)
        return bool(loaded.any() and not np.any(state.active[loaded]))

    def _drop_spent(self, state: State) -> State:
        """Break the bonds past ``s_f`` that carry no force (no re-equilibration needed)."""
        share = self.share
        self._forces(state)
        resp = state.response
        assert resp is not None
        spent = spent_bonds(self.model, resp, share.local_pairs(state.intact))
        if share.pair_owned is not None:
            spent = spent[share.pair_owned[spent]]
        s_b = self.model.constants.s_break
        idx, ratio = share.gather_pairs(spent, resp.s[spent] / s_b[spent])
        if idx.size == 0:
            return state
        new = state.copy()
        new.intact[idx] = False
        new.dissipated += share.pair_total(resp.bond_energy, spent)
        local = share.pair_index(idx)
        local = local[local >= 0]
        energy = resp.energy.copy()
        energy[local] -= resp.bond_energy[local]  # the many-body term's shares stay
        new.response = replace(resp, energy=energy)
        new.fragment, new.active = find_fragments(self.reference, new.intact)
        pairs = self.reference.pairs
        self.removals.extend(
            Removal(new.step, int(b), int(pairs.i[b]), int(pairs.j[b]), new.load_factor, float(q))
            for b, q in zip(idx, ratio)
        )
        return new

    def _segment_work(self, old: State, new: State) -> float:
        """External work (N mm) between two equilibria of the same bonds within a cascade.

        Without a damage history the bonds are hyperelastic and nothing breaks in
        between, so the work equals the change of stored energy exactly; the
        trapezoidal rule of :meth:`_work_increment` would add an error of order
        the square of the (large) load change of such a segment.  With a history
        (damage grows on the way) the trapezoidal rule is used.
        """
        if self.model.law.history:
            return self._work_increment(old, new)
        share = self.share
        return share.pair_total(self._forces(new)[0]) - share.pair_total(self._forces(old)[0])

    def _breaks_with_force(self) -> bool:
        """Whether bonds break while they still carry force (the brittle rule, Eq. 11 cut).

        Such a bond must break where it reaches ``s_break``: a re-equilibration that
        carries it past (and past ``s_break (1 + event_tolerance)``) is located back
        to the event.  Linear and exponential softening branches end at zero force,
        where breaking changes nothing.
        """
        return self.model.law.softening in ("none", "lennard_jones")

    def _below_event(
        self, hi: NewtonReport, diag: StepDiagnostics
    ) -> tuple[State | None, NewtonReport]:
        """From a state past an event (``q > 1 + tol``), a state of lower load below it.

        Each try lowers the load (or opening) to where, on the tangent of the last
        state past the event, its bonds past ``s_break`` come back to it
        (:meth:`_tangent_event`): Newton's method on the largest stretch ratio,
        which approaches the event from above where the stretch is convex in the
        load.  Without a usable tangent the load is scaled by ``1 / q``, as for a
        response proportional to it.  Returns ``(state below or None,
        report of the last solve)``; the report is already within ``(1, 1 + tol]``
        when a try lands there.
        """
        tol = self.stepping.event_tolerance
        t_hi, q = self.progress(hi.state), self.max_stretch_ratio(hi.state)
        start = hi.state
        rep = hi
        for _ in range(self.stepping.max_event_iterations):
            t = self._tangent_event(start, 1.0 + 0.5 * tol)
            if t is None or not (t < t_hi and abs(t - t_hi) < abs(t_hi)):
                t = t_hi / q  # no usable tangent: as for a response proportional to t
            rep = self._solve(start, t)
            diag.add(rep)
            if not rep.converged:
                return None, rep
            q = self.max_stretch_ratio(rep.state)
            if q <= 1.0:
                return rep.state, rep
            if q <= 1.0 + tol:
                return None, rep
            t_hi, start = t, rep.state
        return None, rep

    def _tangent_event(self, state: State, goal: float) -> float | None:
        """Where the largest ``s / s_break`` reaches ``goal`` on the tangent of ``state``.

        With ``du/dt`` of the converged ``state`` (:meth:`EquilibriumSolver.load_rate`)
        each intact bond's ratio is linear in the controlled ``t``,
        ``q_b + (t - t0) dq_b/dt``; the largest ``t`` at which none exceeds ``goal``
        is the least ``t0 + (goal - q_b) / (dq_b/dt)`` over bonds with
        ``dq_b/dt > 0``: from below the event, the first bond to reach it; from
        above, where the last bond past it comes back.  One solve with the kept
        factor, where a trial Newton solve costs several.  None when the solver
        has no tangent (dynamic relaxation) or no bond stretches with ``t``.
        """
        load_rate = getattr(self.equilibrium, "load_rate", None)
        if load_rate is None:
            return None
        rate = load_rate(state, self.control)
        if rate is None:
            return None
        self._forces(state)
        resp = state.response
        assert resp is not None
        model = self.model
        s_break = model.constants.s_break
        dq = np.einsum("md,md->m", resp.p, rate[model.pairs.j] - rate[model.pairs.i]) / s_break
        intact = self.share.local_pairs(state.intact)
        rising = intact & (dq > 0.0)
        t0 = self.progress(state)
        with np.errstate(divide="ignore", invalid="ignore"):
            t_b = np.where(rising, (goal - resp.s / s_break) / dq, np.inf)
        first = -self.share.pair_max(-t_b, initial=-np.inf)
        return t0 + first if np.isfinite(first) else None

    def _locate_back(self, hi: NewtonReport, diag: StepDiagnostics) -> NewtonReport:
        """The state where the first bond past ``s_break`` in ``hi`` reaches it, at a lower load.

        ``hi`` is a converged re-equilibration whose most stretched bond went past
        ``s_break (1 + tol)``: under the brittle rule it would have broken on the
        way.  Returns a converged report with ``q`` in ``(1, 1 + tol]`` (or the
        best :meth:`_locate_event` found, logged), or a failed one.
        """
        lo, rep = self._below_event(hi, diag)
        if not rep.converged or lo is None:
            return rep
        return self._locate_event(lo, hi, diag)

    def _critical(self, state: State) -> tuple[NDArray[np.int64], NDArray[np.int64], Array]:
        """Bonds to remove now: local indices (owned), global ids and ``s / s_break``."""
        share = self.share
        s_d = self.model.constants.s_break
        self._forces(state)
        resp = state.response
        assert resp is not None
        local = bonds_to_break(
            resp.s,
            s_d,
            share.local_pairs(state.intact),
            self.fracture.strategy,
            self.fracture.batch_tolerance,
            owned=share.pair_owned,
            comm=share.comm,
        )
        idx, ratio = share.gather_pairs(local, resp.s[local] / s_d[local])
        return local, idx, ratio

    def _remove_once(
        self, state: State, hold: float, diag: StepDiagnostics
    ) -> tuple[State | None, int, int]:
        """One removal round at load (or opening) ``hold``: remove the critical bonds, re-solve.

        With bonds that break with force, a re-equilibration that carries others past
        ``s_break (1 + tol)`` is located back to the event where the first of them
        reaches it, at a lower load (see :meth:`_break_bonds`).  Returns the new state
        (None on failure, with ``self.failure`` set), the bonds removed and the Newton
        iterations.
        """
        share = self.share
        pairs = self.reference.pairs
        tol = self.stepping.event_tolerance
        local, idx, ratio = self._critical(state)
        resp = state.response
        assert resp is not None
        trial = state.copy()
        e_before = share.pair_total(resp.energy)
        removed_energy = share.pair_total(resp.bond_energy, local)
        trial.intact[idx] = False
        trial.dissipated += removed_energy
        trial.fragment, trial.active = find_fragments(self.reference, trial.intact)
        if self.force_driven and self._load_lost(trial):
            self.separated = True
            self.failure = (
                f"removing {idx.size} bond(s) at load factor {state.load_factor:.6g} cuts the "
                "loaded particles free of the supports"
            )
            return None, 0, 0
        rep = self._solve(trial, hold)
        diag.add(rep)
        iterations = rep.iterations
        relaxed = None
        if (
            rep.converged
            and self._breaks_with_force()
            and self.max_stretch_ratio(rep.state) > 1.0 + tol
        ):
            # a bond relaxed past s_break: under the brittle rule it broke on the way
            relaxed = rep.state
            rep = self._locate_back(rep, diag)
            iterations += rep.iterations
        if not rep.converged:
            self.failure = (
                f"re-equilibration after removing {idx.size} bond(s) at load factor "
                f"{state.load_factor:.6g} failed: {rep.reason}"
            )
            return None, 0, iterations
        new = rep.state
        if relaxed is None:
            work = self._work_increment(state, new)  # non-zero under opening control
        else:  # relaxed at the load of the removal, then unloaded to the event
            work = self._work_increment(state, relaxed) + self._segment_work(relaxed, new)
        new.external_work = state.external_work + work
        e_after = share.pair_total(self._forces(new)[0])
        new.released = state.released + (e_before - removed_energy + work - e_after)
        self.removals.extend(
            Removal(new.step, int(b), int(pairs.i[b]), int(pairs.j[b]), new.load_factor, float(q))
            for b, q in zip(idx, ratio)
        )
        self._accept(new)
        return new, int(idx.size), iterations

    def _break_bonds(
        self, state: State, diag: StepDiagnostics, target: float | None = None
    ) -> tuple[State, bool, int, int, int]:
        """Remove bonds and re-equilibrate until none is past s_break, ending at ``target``.

        Returns the last converged state, whether it is final (no bond past
        ``s_break``), and the counts of rounds, broken bonds and Newton iterations.
        ``target`` is the load (or opening) the step ends at (default: that of ``state``).

        With bonds that break while they carry force (the paper's brittle rule),
        every bond breaks at ``s_break`` within ``event_tolerance``: when removing
        bonds lets others relax past that, the load (or opening) is lowered to the
        event where the first of them reaches ``s_break``; they break there, and
        once the cascade has stopped the load climbs back to the step's target, with
        the same location of any event on the way.  The states in between are not
        records; the one returned sits at the target.
        """
        rounds = broken = iterations = 0
        hold = self.progress(state)  # re-equilibrate at the same load (or opening)
        target = hold if target is None else target
        tol = self.stepping.event_tolerance
        while True:
            before = int(np.count_nonzero(state.intact))
            state = self._drop_spent(state)
            broken += before - int(np.count_nonzero(state.intact))
            _, idx, _ = self._critical(state)
            if idx.size == 0:
                if hold >= target - 1e-15 * max(abs(target), 1.0):
                    return state, True, rounds, broken, iterations
                # the cascade stopped below the target: climb back, breaking on the way
                rep = self._solve(state, target)
                diag.add(rep)
                iterations += rep.iterations
                if rep.converged and self.max_stretch_ratio(rep.state) > 1.0 + tol:
                    rep = self._locate_event(state, rep, diag)
                if not rep.converged:
                    self.failure = (
                        f"climbing back to {target:.6g} after a cascade failed: {rep.reason}"
                    )
                    return state, False, rounds, broken, iterations
                up = rep.state
                up.external_work = state.external_work + self._segment_work(state, up)
                up.released = state.released
                self._accept(up)
                state, hold = up, self.progress(up)
                continue
            limit = self.fracture.max_rounds
            if self._can_switch():  # at fixed force: a cascade this long is the crack running
                limit = min(limit, FORCE_CASCADE_ROUNDS)
            if rounds >= limit:
                self.failure = (
                    f"more than {limit} bond-removal rounds at load factor {state.load_factor:.6g}"
                )
                return state, False, rounds, broken, iterations
            new, removed, its = self._remove_once(state, hold, diag)
            iterations += its
            if new is None:
                return state, False, rounds, broken, iterations
            broken += removed
            rounds += 1
            state, hold = new, self.progress(new)
            if self.on_round is not None:
                self.on_round(rounds, broken, state)

    def _locate_event(self, start: State, rep: NewtonReport, diag: StepDiagnostics) -> NewtonReport:
        """Shorten a converged increment so the most stretched bond ends just past ``s_d``.

        Regula falsi (Illinois) on ``q(t) = max s/s_d`` between the start state
        (``q < 1``) and the converged trial (``q > 1 + tol``); every trial is a
        Newton solve from the last state known to be below the event.
        """
        tol = self.stepping.event_tolerance
        hi_t, hi_q = self.progress(rep.state), self.max_stretch_ratio(rep.state)
        if hi_q <= 1.0 + tol:
            return rep
        lo, lo_t, lo_q = start, self.progress(start), self.max_stretch_ratio(start)
        goal = 1.0 + 0.5 * tol
        best = rep
        side = 0
        for _ in range(self.stepping.max_event_iterations):
            t = lo_t + (goal - lo_q) * (hi_t - lo_t) / (hi_q - lo_q)
            t = min(max(t, lo_t + 1e-3 * (hi_t - lo_t)), hi_t - 1e-3 * (hi_t - lo_t))
            trial = self._solve(lo, t)
            diag.add(trial)
            if not trial.converged:
                hi_t, hi_q = t, max(hi_q, 1.0 + 2 * tol)  # treat as past the event
                continue
            q = self.max_stretch_ratio(trial.state)
            if 1.0 < q <= 1.0 + tol:
                return trial
            if q <= 1.0:
                lo, lo_t, lo_q = trial.state, t, q
                if side == -1:
                    hi_q = 1.0 + (hi_q - 1.0) / 2  # Illinois: keep the far end moving
                side = -1
            else:
                hi_t, hi_q, best = t, q, trial
                if side == 1:
                    lo_q = 1.0 - (1.0 - lo_q) / 2
                side = 1
        log.info(
            "event not located within %d corrections; accepting q = %.6g",
            self.stepping.max_event_iterations,
            self.max_stretch_ratio(best.state),
        )
        return best

    def steps(
        self, callback: Callable[[str, dict], None] | None = None
    ) -> Iterator[tuple[StepRecord, State]]:
        """Advance through the targets, yielding ``(record, state)`` per converged state.

        A failed increment, or a failed re-equilibration after bond removal, is
        retried from the last converged state with half the increment, at most
        ``stepping.max_cutbacks`` times per target; then the run stops with
        ``stopped_reason`` set and keeps the last converged state.
        """
        if self.search is not None and self.search.build_u is None:
            self._adopt(self.search.build(self.model, self.state.u))
        self._forces(self.state)
        while True:
            if self.fracture.enabled and self.stepping.mode == "path":
                yield from self._path_steps(callback)
            else:
                yield from self._target_steps(callback)
            if not self.stopped_reason:
                return
            if self.separated and self.control is not None and self.force_driven:
                log.info("the body is cut through: the loaded particles are free of the supports")
                self.stopped_reason = ""
                return
            if not self._switch(callback):
                return

    def _can_switch(self) -> bool:
        """Whether a failure may hand force control over to :class:`LoadControl`."""
        return self.force_driven and self.control is None

    def _switch(self, callback: Callable[[str, dict], None] | None = None) -> bool:
        """Hand force control over to load control past a limit point (docs/model.md, Eq. F4).

        Force control cannot pass the peak of the load: where an increment (or the
        re-equilibration after bond removal at fixed force) fails, the run goes on
        from the last converged state with the conjugate displacement ``w`` of
        :class:`LoadControl` prescribed and the load factor solved for.  The new
        targets are steps of ``w`` equal to its mean increment so far, as many as
        the steps taken (or the force targets left, if more).  Says so in one line.
        """
        if not self._can_switch():
            return False
        lam = self.state.load_factor
        reason = self.stopped_reason
        self.control = LoadControl()
        w0 = self.progress(self.state)
        if not w0 > 0.0:
            self.control = None
            return False
        done = max(int(self.state.step), 1)
        left = int(np.count_nonzero(self.targets > lam + 1e-15))
        dw = w0 / done
        self.targets = w0 + dw * np.arange(1, max(left, done) + 1)
        self.switched = (float(lam), reason)
        self.separated = False
        self.stopped_reason = ""
        self.failure = ""
        self._path = []
        text = (
            f"force control cannot pass the limit point at load factor {lam:.6g} ({reason}); "
            f"switching to control of the loaded particles' mean displacement w = "
            f"{w0:.6g} mm (docs/model.md, Eq. F4)"
        )
        if callback:  # the run log's one line
            callback("switch", {"load_factor": lam, "reason": text})
        else:
            log.warning("%s", text)
        return True

    def _target_steps(
        self, callback: Callable[[str, dict], None] | None = None
    ) -> Iterator[tuple[StepRecord, State]]:
        """The fixed and event stepping of :meth:`steps` through ``self.targets``."""
        event = self.fracture.enabled and self.stepping.mode == "event"
        # the brittle rule: the first bond of a step breaks where it reaches s_break too
        locate = event or (self.fracture.enabled and self._breaks_with_force())
        for target in self.targets:
            if target <= self.progress(self.state) + 1e-15:
                continue
            increment = target - self.progress(self.state)
            cutbacks = redos = 0
            while self.progress(self.state) < target - 1e-15:
                goal = min(target, self.progress(self.state) + increment)
                diag = StepDiagnostics()
                rep = self._solve(self.state, goal)
                diag.add(rep)
                failure = "" if rep.converged else rep.reason
                if rep.converged and locate:
                    rep = self._locate_event(self.state, rep, diag)
                new, rounds, broken = rep.state, 0, 0
                iterations = diag.newton_iterations
                if not failure:
                    new.step = self.state.step + 1
                    new.external_work = self.state.external_work + self._work_increment(
                        self.state, new
                    )
                    new.released = self.state.released
                    self._accept(new)
                    if self.loaded[0] or self.force_driven:
                        diag.reaction_before_fracture = self.load(new)[1]
                    if self.fracture.enabled:
                        self.failure = ""
                        # fixed stepping ends at its goal; event stepping at the event
                        end = self.progress(new) if event else goal
                        done, final, rounds, broken, _ = self._break_bonds(new, diag, end)
                        iterations = diag.newton_iterations
                        if final:
                            new = done
                        else:
                            failure = self.failure
                            # forget the removals of the abandoned attempt
                            self.removals = [r for r in self.removals if r.step != new.step]
                if failure:
                    cutbacks += 1
                    if self.separated or (rep.converged and locate and self._can_switch()):
                        # the increment ended at the event: a smaller one ends there too,
                        # and the cascade at fixed force fails again: pass the peak now
                        self.stopped_reason = f"at {goal:.6g}: {failure}"
                        return
                    if not self._cut_back(goal, failure, cutbacks, callback):
                        return
                    increment *= 0.5
                    continue
                if self.search is not None:
                    new, redo = self._search_step(new)
                    if redo:
                        self.removals = [r for r in self.removals if r.step != new.step]
                        redos += 1
                        if redos > MAX_CONTACT_REDOS:
                            self.stopped_reason = (
                                f"at {goal:.6g}: new contacts after {redos - 1} re-solves "
                                "(lower the load step or raise contact.skin)"
                            )
                            return
                        continue
                    redos = 0
                self.state = new
                self._extend_path(new, broken)
                yield self.record(new, iterations, rounds, broken, cutbacks, diag), new

    # -- the contact search -------------------------------------------------------
    def _adopt(self, model: Model) -> None:
        """Run on ``model`` (the grown table) from now on: a new pattern, no kept factor.

        The state's pair arrays are extended; the solver's tangent pattern is
        rebuilt from the new table and its kept factor forgotten (refactorised at
        the next solve), since both are tied to the pairs.
        """
        added = model.pairs.count - self.model.pairs.count
        if added == 0 and model is self.model:
            return
        share = serial_share(model)
        self.share, self.model, self.reference = share, model, model
        eq: Any = self.equilibrium
        if hasattr(eq, "system") and isinstance(eq.system, SerialSystem):
            eq.system = SerialSystem(model, eq.system.linear_solver)
            eq.system.restore({})
        for name in ("share", "model"):
            if hasattr(eq, name):
                setattr(eq, name, share if name == "share" else model)
        short = model.pairs.count - self.state.intact.size  # a resumed state has them already
        if short > 0:
            self.state = extend_state(self.state, short)

    def _search_step(self, new: State) -> tuple[State, bool]:
        """Build the list after the step ``self.state -> new`` if it is due.

        The build is at the step's start with the margin ``skin + 2 d`` (``d`` the
        step's largest displacement), so that every pair that could have come
        within contact during the step is listed.  Returns ``new`` (extended to
        the grown table) and whether the step must be solved again: some new
        pair overlaps at ``new``.
        """
        assert self.search is not None
        if not self.search.due(new.u):
            return new, False
        step = new.u - self.state.u
        d = float(np.sqrt(np.max(np.einsum("nd,nd->n", step, step)))) if step.size else 0.0
        first = self.model.pairs.count
        self._adopt(self.search.build(self.model, self.state.u, self.search.options.skin + 2 * d))
        added = self.model.pairs.count - first
        if added == 0:
            return new, False
        new = extend_state(new, added)
        return new, approached(self.model, self.state.u, new.u, first) > 0

    def _cut_back(
        self,
        goal: float,
        reason: str,
        cutbacks: int,
        callback: Callable[[str, dict], None] | None,
    ) -> bool:
        """Whether the failed step to ``goal`` may be cut back once more (its ``cutbacks``-th).

        Past ``max_cutbacks`` the run stops (``stopped_reason`` names ``reason``);
        otherwise ``callback`` hears of the cutback.
        """
        if cutbacks > self.stepping.max_cutbacks:
            self.stopped_reason = f"at {goal:.6g}: {reason} (after {cutbacks - 1} cutbacks)"
            return False
        if callback:
            callback("cutback", {"load_factor": goal, "reason": reason})
        return True

    def _path_steps(
        self, callback: Callable[[str, dict], None] | None = None
    ) -> Iterator[tuple[StepRecord, State]]:
        """Every breaking event a record: the path through snap-back (``mode = "path"``).

        A record is either a load increment that ends at the next event (the most
        stretched bond within ``event_tolerance`` of ``s_break``) or one removal
        round, which leaves the load where the next bond reaches ``s_break``
        (lowered in a cascade, :meth:`_remove_once`): the saw-tooth path of
        sequentially linear analysis, whose envelope follows snap-back without a
        control variable to choose.  Failed increments are cut back as in
        :meth:`steps`.
        """
        for target in self.targets:
            increment = target - self.progress(self.state)
            cutbacks = 0
            while True:
                diag = StepDiagnostics()
                start = self.state.copy()
                start.step += 1
                start = self._drop_spent(start)
                spent = int(np.count_nonzero(self.state.intact & ~start.intact))
                _, idx, _ = self._critical(start)
                if idx.size:
                    new, removed, _ = self._remove_once(start, self.progress(start), diag)
                    if new is None:
                        self.stopped_reason = self.failure
                        return
                    rounds, broken = 1, removed + spent
                elif spent:
                    new, rounds, broken = start, 0, spent
                else:
                    if self.progress(self.state) >= target - 1e-15:
                        break
                    goal = min(target, self.progress(self.state) + increment)
                    rep = self._solve(self.state, goal)
                    diag.add(rep)
                    if rep.converged:
                        rep = self._locate_event(self.state, rep, diag)
                    if not rep.converged:
                        cutbacks += 1
                        if not self._cut_back(goal, rep.reason, cutbacks, callback):
                            return
                        increment *= 0.5
                        continue
                    new = rep.state
                    new.step = self.state.step + 1
                    new.external_work = self.state.external_work + self._work_increment(
                        self.state, new
                    )
                    new.released = self.state.released
                    self._accept(new)
                    rounds = broken = 0
                if self.loaded[0] or self.force_driven:
                    diag.reaction_before_fracture = self.load(new)[1]
                self.state = new
                self._extend_path(new, broken)
                yield self.record(new, diag.newton_iterations, rounds, broken, cutbacks, diag), new

    def run(self, keep_states: bool = False) -> list[StepRecord]:
        """Run to the end (or until Newton gives up); return the history.

        With ``keep_states`` every converged :class:`State` is kept in ``self.states``.
        """
        history = []
        self.states: list[State] = []
        for rec, state in self.steps():
            history.append(rec)
            if keep_states:
                self.states.append(state)
        return history
