"""Explicit dynamics and dynamic relaxation: the explicit counterpart of the Newton solver.

Contract
--------
The same model, pair law (:func:`pldem.assembly.pair_response` /
:func:`~pldem.assembly.internal_force`), prescribed DOFs (``model.layout``) and
breaking rule (:func:`pldem.fracture.bonds_to_break`) as the implicit path;
only the equation solved differs::

    M a = -f_int(u) - f_damp(v)        on the free DOFs,
    u_c(t) = lambda(t) * values        on the prescribed DOFs.

Units (mm, N, MPa, s): a mass in tonnes (t) makes ``N = t mm / s^2``, so the
density is in **t/mm^3**: ``rho[t/mm^3] = rho[kg/m^3] * 1e-12`` (concrete,
2400 kg/m^3, is 2.4e-9 t/mm^3).  Particle masses are ``rho * V_i`` with ``V_i``
the particle volume (area x thickness in 2D).  Times are in seconds.

Integrator
----------
Velocity Verlet (kick-drift-kick), with mass-proportional viscous damping
``f = c M v`` (``c`` in 1/s) treated implicitly in the second half-kick (so it
never limits the time step) and/or Cundall's local damping
``f = alpha |f_unbalanced| sign(v)`` per DOF.  The stable step is estimated
from the current pair stiffness with a Gershgorin bound on the largest
eigenvalue of ``M^-1 K``::

    lambda_max <= max_k  sum_l |K_kl| / m_k,     dt = safety * 2 / sqrt(lambda_max)

using the exact (unclipped) pair blocks ``K p p^T + F/r (I - p p^T)`` in
absolute value; it is recomputed every ``dt_update_every`` steps if asked,
since compressed contacts stiffen.

Bonds whose ``s`` exceeds ``s_break`` (``s_d``, or ``s_f`` of softening bonds)
are removed every step (strategy ``"all"``: in time, each bond breaks when it
gets there); their energy at removal is booked as ``dissipated``, exactly as in
the quasi-static runner.  Softening bonds follow their envelope here (no damage
history: the law is the reversible potential).

Dynamic relaxation
------------------
:func:`relax` finds the static equilibrium at a fixed load factor with
*kinetic damping*: undamped Verlet from rest, and whenever the kinetic energy
falls (a peak has been passed) the velocities are zeroed and the step that
would pass the peak is not taken, so the restart is from the last position
(within one step of the kinetic-energy peak, where the potential energy is
lowest).  Fictitious masses ``m_k = (dt/2)^2 sum_l |K_kl| / safety^2``
(Underwood) make ``dt = 1`` stable and equalise the DOFs' frequencies; the
equilibrium does not depend on the masses.  Converged when the free residual
satisfies the same test as Newton:
``|r_f| <= rtol * max(|f_c|, F_ref)``.

No Python loop runs over particles or bonds: every step is a handful of
vectorised array operations.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import numpy as np
from numpy.typing import NDArray

from .assembly import internal_force, pair_blocks, pair_response
from .contact_search import NeighbourList
from .fracture import bonds_to_break, find_fragments
from .friction import tangential_force, tangential_step
from .loading import loaded_set
from .model import Model
from .particles import Particles
from .share import Share, serial_share
from .state import State

Array = NDArray[np.float64]

CONCRETE_DENSITY = 2.4e-9
"""Density of concrete, 2400 kg/m^3, in t/mm^3."""


def kg_per_m3(density: float) -> float:
    """Convert a density in kg/m^3 to the t/mm^3 of the mm-N-MPa-s system (x 1e-12)."""
    return float(density) * 1e-12


# -- masses and time step ---------------------------------------------------------------
def particle_masses(particles: Particles, density: float) -> Array:
    """Masses ``rho * V_i`` [n] (t) for a density in t/mm^3."""
    if not density > 0:
        raise ValueError(f"density must be > 0 (t/mm^3), got {density!r}")
    return density * particles.volumes


def dof_masses(model: Model, density: float) -> Array:
    """Lumped mass of every DOF [n * dim] (t)."""
    return np.repeat(particle_masses(model.particles, density), model.dim)


def stiffness_row_sums(model: Model, u: Array, intact: NDArray[np.bool_]) -> Array:
    """Gershgorin row sums ``sum_l |K_kl|`` [n * dim] (N/mm) of the full tangent at ``u``.

    A pair block ``k_e`` enters its two particles' rows on the diagonal and with
    the opposite sign off the diagonal, so each contributes ``2 sum_c |k_e[a, c]|``
    to row ``a`` of both particles.
    """
    resp = pair_response(model, u, intact, clip=False)
    row = 2.0 * np.abs(pair_blocks(resp)).sum(axis=2)  # [m, dim]
    n, dim = model.particles.count, model.dim
    out = np.zeros((n, dim))
    for d in range(dim):  # dim <= 3 vectorised bincounts
        out[:, d] = np.bincount(model.pairs.i, row[:, d], n) + np.bincount(
            model.pairs.j, row[:, d], n
        )
    fr = model.friction
    if fr is not None:  # a tangential spring K_t (I - p p^T), bounded by K_t I: 2 K_t a row
        for end in (model.pairs.i[fr.pairs], model.pairs.j[fr.pairs]):
            out += np.bincount(end, 2.0 * fr.stiffness, n)[:, None]
    return out.ravel()


def stable_time_step(
    model: Model,
    u: Array,
    intact: NDArray[np.bool_],
    masses: Array,
    safety: float = 0.8,
    dofs: NDArray[np.int64] | None = None,
) -> float:
    """Stable Verlet step ``safety * 2 / sqrt(lambda_max)`` (s) from a Gershgorin bound.

    Parameters
    ----------
    model : Model
    u : ndarray, shape [n, dim]
        Current displacements (mm).
    intact : ndarray of bool, shape [m]
    masses : ndarray, shape [n * dim]
        DOF masses (t).
    safety : float
        Factor < 1 on the bound (the bound itself is already conservative).
    dofs : ndarray of int, optional
        DOFs that move (default the free DOFs of the layout).
    """
    dofs = model.layout.free if dofs is None else dofs
    if dofs.size == 0:
        return np.inf
    lam = float(np.max(stiffness_row_sums(model, u, intact)[dofs] / masses[dofs]))
    return safety * 2.0 / np.sqrt(lam) if lam > 0 else np.inf


# -- explicit integration ---------------------------------------------------------------
@dataclass(frozen=True)
class DynamicsOptions:
    """Settings of :func:`integrate`.

    Parameters
    ----------
    density : float
        Mass density (t/mm^3); see :func:`kg_per_m3`.
    viscous_damping : float
        Mass-proportional damping coefficient ``c`` (1/s): ``f = c m v``.
    local_damping : float
        Cundall's local damping coefficient ``alpha`` in ``[0, 1)``.
    break_bonds : bool
        Remove bonds past ``s_d`` every step.
    record_every : int
        Steps between records (the last step is always recorded).
    dt_update_every : int
        With an automatic step (``dt=None``), re-estimate it from the current
        stiffness every so many steps (0: never); compressed contacts stiffen.
    """

    density: float = CONCRETE_DENSITY
    viscous_damping: float = 0.0
    local_damping: float = 0.0
    break_bonds: bool = True
    record_every: int = 1
    dt_update_every: int = 0

    def __post_init__(self) -> None:
        if not self.density > 0:
            raise ValueError(f"density must be > 0 (t/mm^3), got {self.density!r}")
        if self.viscous_damping < 0:
            raise ValueError(f"viscous_damping must be >= 0, got {self.viscous_damping!r}")
        if not 0 <= self.local_damping < 1:
            raise ValueError(f"local_damping must be in [0, 1), got {self.local_damping!r}")
        if self.record_every < 1:
            raise ValueError(f"record_every must be >= 1, got {self.record_every!r}")


@dataclass(frozen=True)
class DynamicRecord:
    """One recorded time step.

    The fields shared with :class:`pldem.loading.StepRecord` mean the same (energies in
    N mm, ``reaction`` on the loaded set, N).

    ``kinetic`` is the kinetic energy of the free DOFs, ``damped`` the energy
    taken by damping so far; the balance is
    ``external_work = energy + kinetic + dissipated + damped``, to O(dt^2)
    while no bond breaks and to O(dt) across removals (the force jumps within a
    step; measured: 1.1 % at half the stable step, 0.5 % at a quarter, for a
    plate torn apart in 40 wave transits).
    """

    step: int
    time: float
    load_factor: float
    displacement: float
    reaction: float
    broken_now: int
    broken_bonds: int
    energy: float
    kinetic: float
    external_work: float
    dissipated: float
    damped: float
    free_fragments: int

    def row(self) -> dict[str, float | int]:
        """Flat dict for CSV output."""
        return asdict(self)


@dataclass
class DynamicsResult:
    """Outcome of :func:`integrate`.

    Final state and velocity [n, dim] (mm/s), records, time reached and step (s), the energy
    taken by damping so far (N mm) and the friction springs' history.
    """

    state: State
    velocity: Array
    time: float
    dt: float
    records: list[DynamicRecord] = field(default_factory=list)
    damped: float = 0.0
    model: Model | None = None
    """The model the run ended with: the one passed, or it grown by the contact search."""
    tangential: Array | None = None
    """The friction springs' history [k, dim] (mm, :mod:`pldem.friction`); None without."""


def _load_path(load: float | Callable[[float], float], lam0: float) -> Callable[[float], float]:
    if callable(load):
        return load
    rate = float(load)
    return lambda t: lam0 + rate * t


def integrate(
    model: Model,
    state: State,
    dt: float | None,
    n_steps: int,
    load: float | Callable[[float], float] = 0.0,
    options: DynamicsOptions | None = None,
    velocity: Array | None = None,
    safety: float = 0.8,
    callback: Callable[[DynamicRecord], None] | None = None,
    damped: float = 0.0,
    removed: list[tuple[int, int, float, float]] | None = None,
    search: NeighbourList | None = None,
    tangential: Array | None = None,
    share: Share | None = None,
    exchange: Callable[[Array], None] | None = None,
) -> DynamicsResult:
    """Integrate the equations of motion with velocity Verlet.

    Parameters
    ----------
    model : Model
    state : State
        Start state (not modified); its ``load_factor`` is the load at ``t = 0``.
    dt : float or None
        Time step (s); ``None`` uses :func:`stable_time_step` with ``safety``.
    n_steps : int
        Number of steps.
    load : float or callable
        Load rate (load factor per second, prescribed DOFs move at
        ``rate * values`` mm/s), or a function ``lambda(t)`` of the time (s).
    options : DynamicsOptions, optional
    velocity : ndarray, shape [n, dim], optional
        Initial velocity (mm/s); default at rest (prescribed DOFs get the load rate).
    safety : float
        Safety factor of the automatic time step.
    callback : callable, optional
        Called with every :class:`DynamicRecord`.
    damped : float
        Energy taken by damping before ``state`` (N mm), when continuing a run.
    removed : list, optional
        Appended with ``(step, bond, load_factor, s / s_break)`` for every bond removed
        (global bond ids, ascending within a step).
    search : NeighbourList, optional
        The contact search for new neighbours (:mod:`pldem.contact_search`): checked
        after every drift, built when a particle has moved half its margin; the grown
        model is ``DynamicsResult.model`` and the state's pair arrays grow with it.
        Serial only (a distributed ``share`` refuses it).
    tangential : ndarray, shape [k, dim], optional
        History of the friction springs of ``model.friction`` (mm) at ``state``
        (default zero: none stretched), when continuing a run (the local springs with
        ``share``).
    share : Share, optional
        This process's share of the model (:mod:`pldem.share`); ``model`` is then
        ``share.model``, the local one, ``state.u`` and ``velocity`` are local
        ``[n_local, dim]`` and the bond states of ``state`` global.  Default: the
        whole model (:func:`pldem.share.serial_share`).
    exchange : callable, optional
        ``exchange(u)`` writes the owners' values into the ghost free DOFs of the
        flat local displacement ``u`` [n_local * dim], in place
        (:class:`pldem.parallel.exchange.GhostExchange`); needed when ``share`` is
        distributed.

    Each process moves the free DOFs of the particles it owns, then takes its
    ghosts' displacements from their owners; every global number (energies,
    kinetic energy, reaction, work, which bonds break) is a reduction of the
    share, so the serial run is the one-process case of the distributed one.
    The owned forces are summed pair by pair in the same order as serially, so
    the trajectory and the removals do not depend on the number of processes;
    the reduced numbers differ by the order of their sums only.

    The Coulomb friction of ``model.friction`` (:mod:`pldem.friction`) adds its
    tangential forces to the internal force; its work (elastic and slip,
    trapezoidal rule over every DOF) is booked as ``dissipated``.  Pairs the
    contact search adds carry no friction spring (their indices follow the
    friction pairs'), only the central contact force.

    The prescribed forces of ``model.loads`` (:mod:`pldem.loads`) act on the free DOFs at
    the load factor of the path, ``M a = f_ext(lambda) - f_int - f_damp``; their work
    on the free DOFs (trapezoidal rule) is part of ``external_work`` and the reaction
    is ``f_int - f_ext`` on the loaded set, as in the quasi-static runner.

    Returns
    -------
    DynamicsResult
    """
    opts = options or DynamicsOptions()
    share = serial_share(model) if share is None else share
    if share.model is not model:
        raise ValueError("integrate: model must be share.model (the local model)")
    if share.distributed and exchange is None:
        raise ValueError("integrate: a distributed share needs a ghost exchange")
    if share.distributed and search is not None:
        raise ValueError("the contact search (contact.search) is serial only")
    comm, ref = share.comm, share.reference
    lay = model.layout
    new = state.copy()
    u = new.u.reshape(-1)  # view
    m = dof_masses(model, opts.density)
    free, pres = lay.free, lay.prescribed
    # the DOFs this process moves and counts: its own particles' (the ghosts' come from
    # their owners through `exchange`)
    mov = free if share.free_owned is None else free[share.free_owned]
    pres_own = pres if share.prescribed_owned is None else pres[share.prescribed_owned]
    auto_dt = dt is None

    def stable() -> float:
        assert share is not None  # set above; the contact search rebinds it (serial only)
        own = stable_time_step(model, new.u, share.local_pairs(new.intact), m, safety, mov)
        return -comm.max(-own)  # the smallest over the processes

    if dt is None:
        dt = stable()
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"time step must be a positive number, got {dt!r}")
    path = _load_path(load, new.load_factor)
    v = np.zeros(model.n_dofs) if velocity is None else np.asarray(velocity, float).ravel().copy()
    values = lay.prescribed_values
    # the prescribed DOFs follow the path from its value at t = 0
    u[pres] = path(0.0) * values
    new.load_factor = float(path(0.0))
    set_name, comp, comp_value = loaded_set(ref)
    loaded = next((s for s in ref.constraints if s.name == set_name), None)
    loaded_dofs = None
    if loaded is not None:
        loaded_dofs = share.owned_particles(loaded.indices) * model.dim + comp

    def external(lam: float) -> Array:
        f_ext = model.external_force(lam)
        return np.zeros(model.n_dofs) if f_ext is None else f_ext

    def grow(model: Model, share: Share, ref: Model) -> tuple[Model, Share, Model]:
        """Build the neighbour list if due; the state's pair arrays follow the table."""
        if search is None or not search.due(new.u):
            return model, share, ref
        m_old = model.pairs.count
        model = search.build(model, new.u)
        added = model.pairs.count - m_old
        if not added:
            return model, share, ref
        new.intact = np.concatenate([new.intact, np.zeros(added, dtype=bool)])
        if new.max_elongation is not None:
            new.max_elongation = np.concatenate([new.max_elongation, np.zeros(added)])
        share = serial_share(model)  # serial only: the whole (grown) model
        return model, share, share.reference

    p_ext = external(new.load_factor)
    model, share, ref = grow(model, share, ref)
    intact = share.local_pairs(new.intact)
    resp = pair_response(model, new.u, intact)
    f = internal_force(model, resp)
    fr = model.friction
    xi: Array | None = None
    if fr is not None:
        fi, fj = model.pairs.i[fr.pairs], model.pairs.j[fr.pairs]
        xi = np.zeros((fr.pairs.size, model.dim)) if tangential is None else tangential.copy()
        f_fr = tangential_force(fr, fi, fj, xi, model.particles.count)
        f = f + f_fr
    c = opts.viscous_damping
    alpha = opts.local_damping
    records: list[DynamicRecord] = []
    damped = float(damped)
    broken_since = 0
    n_free_frag = 0
    t = 0.0

    def record(step: int) -> None:
        assert share is not None  # set above; the contact search rebinds it (serial only)
        kinetic = 0.5 * comm.sum(float(np.dot(m[mov] * v[mov], v[mov])))
        reaction = 0.0
        if loaded_dofs is not None:
            reaction = comm.sum(float((f - p_ext)[loaded_dofs].sum()))
        rec = DynamicRecord(
            step=new.step,
            time=float(t),
            load_factor=new.load_factor,
            displacement=new.load_factor * comp_value,
            reaction=reaction,
            broken_now=broken_since,
            broken_bonds=int(np.count_nonzero(ref.pairs.bonded & ~new.intact)),
            energy=share.pair_total(resp.energy),
            kinetic=kinetic,
            external_work=new.external_work,
            dissipated=new.dissipated,
            damped=float(damped),
            free_fragments=n_free_frag,
        )
        records.append(rec)
        if callback:
            callback(rec)

    for k in range(1, n_steps + 1):
        if auto_dt and opts.dt_update_every and k % opts.dt_update_every == 0:
            dt = stable()
        # first half kick with the damping force d1 of v_n, then drift
        v_n = v[mov].copy()
        g = p_ext[mov] - f[mov]  # unbalanced force
        d1 = c * m[mov] * v_n
        if alpha:
            d1 += alpha * np.abs(g) * np.sign(v_n)
        v_half = v_n + 0.5 * dt * (g - d1) / m[mov]
        f_c_old = f[pres_own].copy()
        u_c_old = u[pres].copy()
        u_c_own_old = u[pres_own].copy()
        p_old = p_ext[mov]
        du_free = dt * v_half
        u_start = u.copy() if fr is not None else u
        u[mov] += du_free
        if exchange is not None:
            exchange(u)
        t += dt
        lam = float(path(t))
        u[pres] = lam * values
        v[pres] = (u[pres] - u_c_old) / dt
        new.load_factor = lam
        p_ext = external(lam)
        if search is not None:
            model, share, ref = grow(model, share, ref)
            intact = share.local_pairs(new.intact)
        resp = pair_response(model, new.u, intact)
        if opts.break_bonds:
            s_break = model.constants.s_break
            over = bonds_to_break(resp.s, s_break, intact, "all", owned=share.pair_owned)
            # whether any process breaks a bond: one reduction a step, the bonds themselves
            # (every process's, in ascending global ids) only when some break
            if share.any(over.size > 0):
                idx, ratio = share.gather_pairs(over, resp.s[over] / s_break[over])
                if removed is not None:
                    removed.extend(
                        (new.step + 1, int(b), lam, float(q)) for b, q in zip(idx, ratio)
                    )
                new.dissipated += share.pair_total(resp.bond_energy, over)
                new.intact[idx] = False
                intact = share.local_pairs(new.intact)
                broken_since += idx.size
                new.fragment, new.active = find_fragments(ref, new.intact)
                n_free_frag = int(np.unique(new.fragment[~new.active]).size)
                resp = pair_response(model, new.u, intact)
        f = internal_force(model, resp)
        if fr is not None and xi is not None:
            du = (u - u_start).reshape(-1, model.dim)
            xi, _ = tangential_step(
                fr, fi, fj, du, resp.p[fr.pairs], resp.F[fr.pairs], resp.in_contact[fr.pairs], xi
            )
            f_fr_new = tangential_force(fr, fi, fj, xi, model.particles.count)
            new.dissipated += 0.5 * share.dot(f_fr + f_fr_new, du.ravel(), share.dof_owned)
            f_fr = f_fr_new
            f = f + f_fr
        # second half kick; the viscous part of d2 is implicit in v_{n+1} (so it never
        # limits dt), the local part uses the sign of v_{n+1/2}
        g = p_ext[mov] - f[mov]
        local = alpha * np.abs(g) * np.sign(v_half) if alpha else 0.0
        v_new = (v_half + 0.5 * dt * (g - local) / m[mov]) / (1.0 + 0.5 * c * dt)
        d2 = c * m[mov] * v_new + local
        # the step's work of the supports and of the prescribed forces (trapezoidal), and of
        # damping (each half-kick impulse times the mean velocity across it): one reduction
        damping = np.dot(d1, v_n + v_half) + np.dot(d2, v_half + v_new) if c or alpha else 0.0
        work = comm.sums(
            np.array(
                [
                    np.dot(f_c_old + f[pres_own], u[pres_own] - u_c_own_old),
                    np.dot(p_old + p_ext[mov], du_free),
                    damping,
                ]
            )
        )
        new.external_work += 0.5 * float(work[0]) + 0.5 * float(work[1])
        if c or alpha:
            damped += 0.25 * dt * float(work[2])
        v[mov] = v_new
        new.step += 1
        if k % opts.record_every == 0 or k == n_steps:
            record(k)
            broken_since = 0
    new.response = resp
    new.internal_force = f
    v_out = v.reshape(-1, model.dim)
    return DynamicsResult(
        new, v_out, t, float(dt), records, float(damped), model=model, tangential=xi
    )


# -- dynamic relaxation -----------------------------------------------------------------
@dataclass(frozen=True)
class RelaxOptions:
    """Settings of :func:`relax`.

    Parameters
    ----------
    rtol : float
        Residual tolerance, relative to ``max(|f_c|, F_ref)`` as in Newton.
    max_steps : int
        Steps before giving up.
    safety : float
        Safety factor of the fictitious masses (``< 1``): the highest mode
        then has ``dt omega <= 2 safety``.  Near 1 (0.9 and up) that mode
        oscillates with a period of about two steps, the kinetic energy
        "peaks" every other step and the restarts stall the slow modes;
        0.7 converged in ~1200 steps on a 21 x 31 plate where 0.9 did not in
        2e5.
    mass_update_every : int
        Recompute the fictitious masses from the current stiffness every so
        many kinetic-energy peaks (0: never).
    ramp_steps : int
        Steps over which the prescribed DOFs move linearly from where they
        are to the target.  A jump would stretch the bonds next to the moved
        edge far past ``s_d`` (the well width ``R`` is only ``~L eps_c``) or
        into the hard core before the rest of the body can follow.
    """

    rtol: float = 1e-10
    max_steps: int = 200_000
    safety: float = 0.7
    mass_update_every: int = 0
    ramp_steps: int = 200


@dataclass(frozen=True)
class RelaxInfo:
    """Outcome of :func:`relax`: convergence, steps, kinetic-energy peaks, final residual."""

    converged: bool
    steps: int
    peaks: int
    residual: float
    reason: str = ""


def _fictitious_masses(model: Model, u: Array, intact: NDArray[np.bool_], safety: float) -> Array:
    rows = stiffness_row_sums(model, u, intact)
    # dt = 1 is stable when m >= (dt/2)^2 lambda-bound; floor avoids zero masses of
    # particles without pairs
    floor = max(float(rows.max()), 1.0) * 1e-12
    return np.maximum(rows, floor) / (4.0 * safety**2)


def relax(
    model: Model,
    state: State,
    load_factor: float,
    tol: float | None = None,
    max_steps: int | None = None,
    options: RelaxOptions | None = None,
) -> tuple[State, RelaxInfo]:
    """Static equilibrium at ``load_factor`` by dynamic relaxation with kinetic damping.

    Parameters
    ----------
    model : Model
    state : State
        Start state (not modified).  Its inactive particles (free fragments) stay
        frozen, as in Newton; a model without constraints has no active
        particle (:func:`pldem.state.initial_state`) and nothing to relax.
    load_factor : float
        Target load factor; the prescribed DOFs jump there at once.
    tol, max_steps : optional
        Override ``options.rtol`` and ``options.max_steps``.
    options : RelaxOptions, optional

    Returns
    -------
    (State, RelaxInfo)
        The relaxed state (with ``response`` and ``internal_force`` like a Newton
        solve) and what happened.  Bonds are not broken here.
    """
    if model.friction is not None:
        raise ValueError("dynamic relaxation does not take friction; use the explicit run")
    opts = options or RelaxOptions()
    rtol = opts.rtol if tol is None else tol
    max_steps = opts.max_steps if max_steps is None else max_steps
    lay = model.layout
    new = state.copy()
    u = new.u.reshape(-1)
    u_c0 = u[lay.prescribed].copy()
    u_c1 = model.prescribed_displacement(load_factor)
    ramp = max(int(opts.ramp_steps), 1) if np.any(u_c1 != u_c0) else 0
    ramped = 0  # drift steps taken along the ramp (peak restarts do not advance it)
    new.load_factor = float(load_factor)
    moving = lay.free[np.repeat(new.active, model.dim)[lay.free]]
    m = _fictitious_masses(model, new.u, new.intact, opts.safety)[moving]
    f_ref = model.force_scale
    dt = 1.0  # the fictitious masses are scaled for a unit step

    resp = pair_response(model, new.u, new.intact)
    f = internal_force(model, resp)
    v = np.zeros(moving.size)
    ke_prev = 0.0
    peaks = 0
    reason = ""
    converged = False
    rnorm = np.inf
    step = 0
    while True:
        rnorm = float(np.linalg.norm(f[moving]))
        scale = max(float(np.linalg.norm(f[lay.prescribed])), f_ref)
        if ramped >= ramp and rnorm <= rtol * scale:
            converged = True
            break
        if step >= max_steps:
            reason = f"no convergence in {max_steps} steps (residual {rnorm / scale:.2e})"
            break
        if not np.isfinite(rnorm):
            reason = "non-finite residual"
            break
        step += 1
        # leapfrog: v_{n+1/2} = v_{n-1/2} + dt a_n ; u_{n+1} = u_n + dt v_{n+1/2}
        v += dt * (-f[moving] / m)
        ke = 0.5 * float(np.dot(m * v, v))
        if ke < ke_prev:
            # kinetic energy peaked between the last two positions: restart from rest
            # at u_n (the peak, to O(dt)) instead of drifting past it
            v[:] = 0.0
            ke_prev = 0.0
            peaks += 1
            if opts.mass_update_every and peaks % opts.mass_update_every == 0:
                m = _fictitious_masses(model, new.u, new.intact, opts.safety)[moving]
            continue
        ke_prev = ke
        u[moving] += dt * v
        if ramped < ramp:
            ramped += 1
            u[lay.prescribed] = u_c0 + (u_c1 - u_c0) * (ramped / ramp)
        trial = pair_response(model, new.u, new.intact)
        if not _feasible(model, trial.s, new.intact):
            reason = "a pair distance reached the hard core (s <= 0)"
            u[moving] -= dt * v
            break
        resp = trial
        f = internal_force(model, resp)
    new.response = resp
    new.internal_force = f
    scale = max(float(np.linalg.norm(f[lay.prescribed])), f_ref)
    return new, RelaxInfo(converged, step, peaks, rnorm / scale, reason)


def _feasible(model: Model, s: Array, intact: NDArray[np.bool_]) -> bool:
    """Whether every relevant pair has ``s > 0`` [m] (the potentials are singular at 0)."""
    relevant = intact | (s < model.constants.contact_s)
    return bool(np.all(s[relevant] > 0))


class RelaxationSolver:
    """Dynamic relaxation behind the interface of :class:`pldem.equilibrium.EquilibriumSolver`.

    Pass it as ``LoadHistoryRunner(model, load_factors, equilibrium=RelaxationSolver(model))``
    to run the quasi-static load history, bond breaking and records
    (:class:`pldem.loading.StepRecord`) of the implicit path with
    :func:`relax` in place of Newton; ``StepRecord.newton_iterations`` then
    counts relaxation steps.

    Parameters
    ----------
    model : Model
    options : RelaxOptions, optional
    """

    def __init__(self, model: Model, options: RelaxOptions | None = None) -> None:
        from .share import serial_share

        if model.loads is not None:
            raise ValueError("dynamic relaxation does not take prescribed forces yet; use Newton")
        self.model = model
        self.share = serial_share(model)  # serial only
        self.options = options or RelaxOptions()
        self.total_iterations = 0

    def describe(self) -> str:
        """Name for logs."""
        return "none (dynamic relaxation)"

    def solve(self, state: State, load_factor: float, guess=None):
        """Relax ``state`` at ``load_factor``; returns a :class:`pldem.equilibrium.NewtonReport`.

        ``guess`` is ignored: relaxation starts from ``state``.
        """
        from .equilibrium import NewtonReport  # keep dynamics importable without the solver

        new, info = relax(self.model, state, load_factor, options=self.options)
        self.total_iterations += info.steps
        return NewtonReport(
            converged=info.converged,
            state=new,
            iterations=info.steps,
            residuals=[info.residual],
            reason=info.reason,
        )

    def snapshot(self) -> dict:
        """Nothing is kept between solves."""
        return {}

    def restore(self, snapshot: dict) -> None:
        """Nothing to rebuild."""

    def solve_opening(self, state: State, control, target: float):
        """Not available: dynamic relaxation follows the load factor only."""
        raise NotImplementedError(
            "RelaxationSolver supports load-factor control only, not opening control"
        )
