"""Dynamics as a run: the ``[dynamics]`` section and the explicit counterpart of the load loop.

Contract
--------
A case with a ``[dynamics]`` table runs explicitly (:func:`pldem.dynamics.integrate`:
velocity Verlet with viscous and/or local damping) instead of by Newton: the same
particles, bonds, laws, supports and prescribed forces, loaded along the load
factor ``lambda(t) = t / duration`` (or ``velocity * t / |u_1|``, with ``u_1`` the
loaded set's displacement at load factor 1), with every bond past ``s_break`` removed
in the step it gets there.

:class:`DynamicRunner` is a :class:`~pldem.loading.LoadHistoryRunner`: it yields
``(record, state)`` pairs at the output interval, the "converged states" that
:class:`pldem.session.RunSession` writes (history rows, VTUs, checkpoints) exactly as
for a quasi-static run.  Its targets are the step numbers of the records, so every
record is a resume point; the velocity and the damped energy travel in the
checkpoint's solver snapshot, so ``--resume`` continues bit for bit.  The time step
is fixed for the run (set from the undeformed stiffness), and so are the record
steps: a resumed run takes exactly the steps of the uninterrupted one.

Under ``mpirun -n N`` the same runner runs on every rank over the rank's
:class:`~pldem.share.Share` (:func:`make_explicit`: the partition and
decomposition of the quasi-static run, and a ghost exchange instead of a
tangent): each rank integrates the particles it owns, takes its ghosts'
displacements from their owners every step, and reduces every global number;
the checkpoint holds the global velocity, so a run may be resumed on another
number of ranks.  With ``[contact] search = true`` the neighbour list is checked
after every step (:mod:`pldem.contact_search`; serial only, ``mpirun`` refuses it).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, fields

import numpy as np
from numpy.typing import NDArray

from .contact_search import SearchOptions
from .dynamics import DynamicsOptions, dof_masses, integrate, stable_time_step
from .loading import FractureOptions, LoadHistoryRunner, Removal, StepDiagnostics, StepRecord
from .model import Model
from .options import Options, option
from .share import Comm, Share, serial_share
from .specs import REQUIRED, CaseError, Number
from .state import State, initial_state

Array = NDArray[np.float64]
log = logging.getLogger("pldem.dynamics")

POSITIVE = Number(0.0, open_low=True)
MAX_STEPS = 50_000_000
"""Refuse a run of more explicit steps than this (a stray exponent in ``duration``)."""


@dataclass(frozen=True)
class DynamicRunOptions(Options):
    """``[dynamics]``: run the case explicitly in time (docs/model.md, section 13)."""

    density: float = option(
        REQUIRED,
        POSITIVE,
        "t/mm^3",
        "mass density (mm-N-s units: 2400 kg/m^3 is 2.4e-9 t/mm^3); particle masses are "
        "density x particle volume",
    )
    duration: float = option(
        REQUIRED,
        POSITIVE,
        "s",
        "simulated time; the load factor grows as t / duration (1 at the end) unless "
        "`velocity` is given",
    )
    time_step: float | None = option(
        None,
        POSITIVE,
        "s",
        "explicit time step, at most the stable step (rounded down so that a whole number of "
        "steps fills `duration`)",
        default_text="`safety` x the stable step",
    )
    safety: float = option(
        0.5,
        Number(0.0, 1.0, open_low=True),
        "-",
        "without `time_step`: fraction of the stable step 2 / sqrt(lambda_max(M^-1 K)) "
        "(Gershgorin bound at the undeformed state)",
    )
    viscous_damping: float = option(
        0.0, Number(0.0), "1/s", "mass-proportional viscous damping c: force c m v"
    )
    local_damping: float = option(
        0.0,
        Number(0.0, 1.0, open_high=True),
        "-",
        "Cundall's local damping alpha: force alpha |unbalanced force| sign(v) per DOF",
    )
    output_interval: float | None = option(
        None,
        POSITIVE,
        "s",
        "time between history rows (and checkpoints; VTUs every `output.every` rows); "
        "rounded to whole steps",
        default_text="`duration` / 100",
    )
    velocity: float | None = option(
        None,
        POSITIVE,
        "mm/s",
        "instead of the ramp to load factor 1 over `duration`: the loaded set moves at this "
        "speed along its prescribed displacement (the other supports and forces follow the same "
        "load factor)",
    )


@dataclass(frozen=True)
class DynamicRun:
    """A validated explicit run: options, the fixed time step and the record steps.

    Attributes
    ----------
    options : DynamicRunOptions
    dt : float
        Time step (s).
    n_steps : int
        Steps to ``duration``.
    record_every : int
        Steps between records.
    rate : float
        Load factor per second.
    """

    options: DynamicRunOptions
    dt: float
    n_steps: int
    record_every: int
    rate: float

    @property
    def record_steps(self) -> Array:
        """Step numbers of the records [k] (floats: the runner's targets), ending at ``n_steps``."""
        steps = np.arange(self.record_every, self.n_steps, self.record_every)
        return np.append(steps, self.n_steps).astype(float)

    def load_factor(self, time: float) -> float:
        """``lambda(t)`` at ``time`` (s)."""
        return self.rate * time


def plan_run(model: Model, options: DynamicRunOptions, loaded_value: float) -> DynamicRun:
    """The time step, step count and record interval of ``options`` on ``model``.

    Parameters
    ----------
    model : Model
    options : DynamicRunOptions
    loaded_value : float
        Displacement (mm) of the loaded set at load factor 1 (for ``velocity``).

    Raises
    ------
    CaseError
        Naming the ``dynamics`` key and value of a run that cannot be planned.
    """
    o = options
    masses = dof_masses(model, o.density)
    st = initial_state(model)
    stable = stable_time_step(model, st.u, st.intact, masses, 1.0)
    if o.time_step is not None:
        if o.time_step > stable:
            raise CaseError(
                f"above the stable step {stable:.4g} s of the undeformed body (Gershgorin bound)",
                "dynamics.time_step",
                o.time_step,
            )
        dt = o.time_step
    else:
        dt = o.safety * stable
        if not math.isfinite(dt):
            raise CaseError("no free DOF has stiffness", "dynamics.safety", o.safety)
    n_steps = max(1, math.ceil(o.duration / dt * (1.0 - 1e-12)))
    if n_steps > MAX_STEPS:
        raise CaseError(
            f"{n_steps} steps of {dt:.3g} s, more than {MAX_STEPS}", "dynamics.duration", o.duration
        )
    dt = o.duration / n_steps
    interval = o.output_interval if o.output_interval is not None else o.duration / 100
    record_every = min(max(1, round(interval / dt)), n_steps)
    if o.velocity is not None:
        if loaded_value == 0.0:
            raise CaseError(
                "the run has no prescribed displacement to move", "dynamics.velocity", o.velocity
            )
        rate = o.velocity / abs(loaded_value)
    else:
        rate = 1.0 / o.duration
    return DynamicRun(o, float(dt), int(n_steps), int(record_every), float(rate))


@dataclass(frozen=True)
class DynamicStepRecord(StepRecord):
    """A :class:`~pldem.loading.StepRecord` of an explicit run, with time and kinetic energy.

    ``time`` (s), ``kinetic_energy`` of the free DOFs and ``damped``, the energy taken
    by damping so far (N mm): ``external_work = energy + kinetic_energy + dissipated +
    damped`` (to O(dt) across bond removals).  The Newton counters are 0.
    """

    time: float = 0.0
    kinetic_energy: float = 0.0
    damped: float = 0.0


class ExplicitSolver:
    """What the session asks of an equilibrium solver, for a run that solves none.

    Parameters
    ----------
    model : Model
        The whole model.
    share : Share, optional
        This process's share (default the whole model, :func:`~pldem.share.serial_share`).
    exchange : callable, optional
        The ghost exchange of a distributed share (:func:`pldem.dynamics.integrate`).
    """

    def __init__(
        self,
        model: Model,
        share: Share | None = None,
        exchange: Callable[[Array], None] | None = None,
    ) -> None:
        self.model = model
        self.share = serial_share(model) if share is None else share
        self.exchange = exchange
        self.total_iterations = 0

    def describe(self) -> str:
        """Name for logs."""
        return "none (explicit dynamics)"

    def snapshot(self) -> dict:
        """Nothing is kept."""
        return {}

    def restore(self, snapshot: dict) -> None:
        """Nothing to rebuild."""


def make_explicit(
    model: Model, comm: Comm | None = None, partition: str = "auto"
) -> ExplicitSolver:
    """The :class:`ExplicitSolver` of ``model`` on the processes of ``comm``.

    One process: the whole model.  More: this rank's share of the partition
    (:func:`pldem.parallel.distribute_explicit`) and its ghost exchange.
    """
    if comm is None or comm.size == 1:
        return ExplicitSolver(model)
    from .parallel import distribute_explicit  # PETSc and MPI only when a run is distributed

    share, exchange = distribute_explicit(model, comm, partition)
    return ExplicitSolver(model, share, exchange)


def _shifted(path: Callable[[float], float], t0: float) -> Callable[[float], float]:
    """``path`` seen from ``t0``: the load of a chunk of steps that starts there."""
    return lambda t: path(t0 + t)


class DynamicRunner(LoadHistoryRunner):
    """The explicit run of a case; iterate :meth:`steps` for ``(record, state)`` per record.

    Parameters
    ----------
    model : Model
    run : DynamicRun
    record_steps : sequence of float, optional
        Step numbers of the records (default ``run.record_steps``; a prefix runs part).
    fracture : FractureOptions, optional
        ``enabled`` decides whether bonds break (the strategy is moot: in time, each
        bond breaks in the step it passes ``s_break``).
    state, removals : optional
        Start state and removals before it (a checkpoint's, global numbering).
    loaded : str, optional
        The loaded constraint set.
    contact : SearchOptions, optional
        The contact search for new neighbours, checked after every step (serial only).
    equilibrium : ExplicitSolver, optional
        Where the run is (:func:`make_explicit`); default the whole model on one process.
    """

    def __init__(
        self,
        model: Model,
        run: DynamicRun,
        record_steps: Sequence[float] | Array | None = None,
        fracture: FractureOptions | None = None,
        state: State | None = None,
        removals: list[Removal] | None = None,
        loaded: str | None = None,
        contact: SearchOptions | None = None,
        equilibrium: ExplicitSolver | None = None,
    ) -> None:
        steps = run.record_steps if record_steps is None else record_steps
        explicit = equilibrium or ExplicitSolver(model)
        super().__init__(
            model,
            steps,
            fracture=fracture,
            state=state,
            removals=removals,
            equilibrium=explicit,  # type: ignore[arg-type]
            loaded=loaded,
            contact=contact,
        )
        self.exchange = explicit.exchange
        local = self.model  # this process's particles (the whole model serially)
        self.masses = dof_masses(local, run.options.density)
        self.velocity = np.zeros((local.particles.count, local.dim))
        self.plan = run
        self.damped = 0.0
        self.tangential: Array | None = None  # the friction springs' (pldem.friction)

    # -- what the session asks ---------------------------------------------------
    def progress(self, state: State) -> float:
        """The step number: the targets are record steps."""
        return float(state.step)

    def time(self, state: State) -> float:
        """Time (s) of ``state``."""
        return state.step * self.plan.dt

    def snapshot(self) -> dict[str, Array]:
        """Velocity [n, dim], damped energy and friction history [k, dim], global (collective).

        The checkpoint's solver arrays; with the contact search, also its list and
        the pairs it added.
        """
        out = {
            "dynamics_velocity": self.share.global_u(self.velocity).copy(),
            "dynamics_damped": np.array(self.damped),
        }
        if self.tangential is not None:
            out["dynamics_tangential"] = self._global_springs(self.tangential)
        if self.search is not None:
            out.update(self.search.snapshot(self.model))
        return out

    def restore(self, snapshot: dict[str, Array]) -> None:
        """Continue from :meth:`snapshot`."""
        if self.search is not None and "contact_pairs" in snapshot:
            self._adopt(self.search.restore(self.reference, snapshot))
        if "dynamics_velocity" in snapshot:
            v = np.asarray(snapshot["dynamics_velocity"], dtype=float)
            whole = (self.reference.particles.count, self.reference.dim)
            if v.shape != whole:
                raise ValueError(f"checkpoint velocity of shape {v.shape}")
            self.velocity = np.array(self.share.local_particles(v), dtype=float)
            self.damped = float(snapshot["dynamics_damped"])
            if "dynamics_tangential" in snapshot:
                xi = np.asarray(snapshot["dynamics_tangential"], dtype=float)
                self.tangential = xi[self._spring_ids()].copy()

    def _spring_ids(self) -> NDArray[np.int64]:
        """Index in the whole model's friction springs of each local one [k_local]."""
        local, whole = self.model.friction, self.reference.friction
        assert local is not None and whole is not None
        position = np.full(self.reference.pairs.count, -1, dtype=np.int64)
        position[whole.pairs] = np.arange(whole.pairs.size)
        return position[self.share.global_pair_ids(local.pairs)]

    def _global_springs(self, xi: Array) -> Array:
        """The whole model's friction history [k, dim] from every process's owned springs."""
        share = self.share
        if not share.distributed:
            return xi.copy()
        local, whole = self.model.friction, self.reference.friction
        assert local is not None and whole is not None and share.pair_owned is not None
        own = share.pair_owned[local.pairs]
        ids = share.comm.allgather(self._spring_ids()[own])
        rows = share.comm.allgather(xi[own].reshape(-1)).reshape(-1, xi.shape[1])
        out = np.zeros((whole.pairs.size, xi.shape[1]))
        out[ids] = rows
        return out

    def kinetic_energy(self) -> float:
        """Kinetic energy (N mm) of the free DOFs at the current velocity (collective)."""
        share = self.share
        free = self.model.layout.free
        v = self.velocity.reshape(-1)[free]
        return 0.5 * share.dot(self.masses[free] * v, v, share.free_owned)

    def record(
        self,
        state: State,
        iterations: int,
        rounds: int,
        broken_now: int,
        cutbacks: int,
        diagnostics: StepDiagnostics | None = None,
    ) -> DynamicStepRecord:
        """The :class:`DynamicStepRecord` of ``state`` (the runner's current one)."""
        base = super().record(state, 0, 0, broken_now, 0)
        values = {f.name: getattr(base, f.name) for f in fields(StepRecord)}
        return DynamicStepRecord(
            **values,
            time=self.time(state),
            kinetic_energy=self.kinetic_energy(),
            damped=self.damped,
        )

    # -- the loop ---------------------------------------------------------------
    def steps(
        self, callback: Callable[[str, dict], None] | None = None
    ) -> Iterator[tuple[StepRecord, State]]:
        """Integrate to every record step in turn, yielding ``(record, state)``.

        A non-finite displacement (a step past the stability limit, or particles
        driven into the hard core) stops the run with ``stopped_reason`` set and keeps
        the last record.
        """
        run, o = self.plan, self.plan.options
        opts = DynamicsOptions(
            density=o.density,
            viscous_damping=o.viscous_damping,
            local_damping=o.local_damping,
            break_bonds=self.fracture.enabled,
            record_every=MAX_STEPS,  # the chunk's last step only: the records are the runner's
        )
        if self.search is not None and self.search.build_u is None:
            self._adopt(self.search.build(self.model, self.state.u))
        self._forces(self.state)
        log.info(
            "explicit dynamics: time step %.6g s, %d steps to %.6g s, a record every %d steps; "
            "density %.6g t/mm^3, viscous damping %.6g 1/s, local damping %.6g; "
            "load factor rate %.6g 1/s",
            run.dt,
            run.n_steps,
            run.n_steps * run.dt,
            run.record_every,
            o.density,
            o.viscous_damping,
            o.local_damping,
            run.rate,
        )
        for target in self.targets:
            end = int(target)
            if end <= self.state.step:
                continue
            n = end - self.state.step
            t0 = self.time(self.state)
            removed: list[tuple[int, int, float, float]] = []
            res = integrate(
                self.model,
                self.state,
                run.dt,
                n,
                load=_shifted(run.load_factor, t0),
                options=opts,
                velocity=self.velocity,
                damped=self.damped,
                removed=removed,
                search=self.search,
                tangential=self.tangential,
                share=self.share,
                exchange=self.exchange,
            )
            if res.model is not None and res.model is not self.model:
                self._adopt(res.model)
            new = res.state
            finite = bool(np.all(np.isfinite(new.u)) and np.all(np.isfinite(res.velocity)))
            if not self.share.comm.all(finite):
                self.stopped_reason = (
                    f"non-finite displacement between steps {self.state.step} and {end} "
                    f"(time step {run.dt:.3g} s): reduce dynamics.time_step or dynamics.safety"
                )
                return
            pairs = self.reference.pairs  # global bond ids (grown by the contact search)
            self.removals.extend(
                Removal(step, bond, int(pairs.i[bond]), int(pairs.j[bond]), lf, q)
                for step, bond, lf, q in removed
            )
            self.state, self.velocity, self.damped = new, res.velocity, res.damped
            self.tangential = res.tangential
            yield self.record(new, 0, 0, len(removed), 0), new
