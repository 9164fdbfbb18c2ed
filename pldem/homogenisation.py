"""Calibration of irregular particle sets by virtual tests on periodic samples.

Contract
--------
An irregular set (:data:`pldem.particles.IRREGULAR`) has no lattice sums, so its
constants are measured (numerical homogenisation, docs/model.md "Irregular
particle sets"):

* :func:`periodic_sample` builds a representative sample: a periodic box of
  about ``cells`` spacings per side filled by the same generator as the body
  (perturbed lattice or dart throwing, seeded), radii half the (periodic)
  mean distance to the ``2 dim`` nearest neighbours, pairs within the horizon by the same rule as
  :func:`pldem.bonds.find_pairs` (minimum image), every bond stress-free at
  its reference length.
* :func:`elastic_response`: the displacement is the macroscopic strain plus a
  periodic fluctuation (one particle held against translation); the
  fluctuation minimises the energy of the bonds (stiffness ``K0`` at rest), a
  sparse linear solve per strain component.  The effective Voigt matrix is
  ``C = Delta^T Delta K0 / V`` with ``Delta [m, nv]`` the bond elongations per
  unit strain component; ``E = 1 / S_aa`` and ``nu = -S_ab / S_aa`` (plane
  stress in 2D).
* :func:`uniaxial_strength`: the same sample under uniaxial stress along
  ``axis`` (the other macroscopic stresses zero) with the nonlinear pair law
  of Eq. 11 (Newton on the fluctuation and the free strains, small-strain
  kinematics: elongation ``p . (eps d + w_j - w_i)``), loaded until the first
  bond reaches its peak ``s_d``; the axial stress there is ``f_t``.
* :func:`calibrate_irregular` averages the sample constants over the
  calibration seeds :data:`CALIBRATION_SEEDS` (never the body's seed) and
  scales ``K0`` (stiffness is linear in it) and the critical strain
  (the response is self-similar in it) so that the mean sample meets ``E``
  and ``f_t``.  The dimensionless sample constants are cached per
  (arrangement, disorder, horizon, n, axis).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache, partial

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.sparse.linalg import splu
from scipy.spatial import cKDTree

from .cache import persistent
from .calibration import (
    MAX_FINAL_STRAIN,
    MIN_CRITICAL_STRAIN,
    SCALE_RANGE,
    Calibration,
    ElasticConstants,
    bond_break_energy,
    check_peak_strain,
    elastic_constants,
    in_plane_target,
    peak_calibration,
    too_brittle_message,
)
from .linear_solvers import cholmod_available
from .many_body import (
    VolumetricTerm,
    build_volumetric,
    measured_force,
    volumetric_modulus,
    volumetric_response,
)
from .pair_laws import (
    cohesive_response,
    dilatation_force,
    peak_ratio,
    tail_for_work_ratio,
)
from .particles import (
    MAX_DISORDER,
    POISSON_MIN_DISTANCE,
    dart_throwing,
    is_irregular,
    lattice_box,
    nearest_distances,
    perturbed_positions,
)

Array = NDArray[np.float64]
IndexArray = NDArray[np.int64]

CALIBRATION_SEEDS = (0, 1, 2, 3, 4, 5)
"""Seeds of the calibration samples (independent of a body's seed)."""
SAMPLE_CELLS = 32
"""Sample size in spacings per side (2D)."""
PEAK_STEP = 0.02
"""Strain steps (of the strain at the quantile point) of the peak search with softening bonds."""
SAMPLE_CELLS_3D = 10
"""Sample size in spacings per side in 3D (about 1000 particles; accuracy not tested)."""


def default_cells(dim: int) -> int:
    """Calibration sample size in spacings per side for dimension ``dim``."""
    return SAMPLE_CELLS if dim == 2 else SAMPLE_CELLS_3D


STRENGTH_QUANTILE = 0.99
"""The strength is the axial stress when this quantile of the bond strains reaches the
critical strain (one bond in a hundred at its peak)."""

_VOIGT = {
    2: [(0, 0), (1, 1), (0, 1)],
    3: [(0, 0), (1, 1), (2, 2), (1, 2), (0, 2), (0, 1)],
}


@dataclass(frozen=True)
class Sample:
    """A periodic representative sample.

    Attributes
    ----------
    positions : ndarray, shape [n, dim]
        Reference positions in ``[0, box)`` (mm).
    box : ndarray, shape [dim]
        Periodic box (mm).
    radii : ndarray, shape [n]
        Half the nearest (periodic) distance (mm).
    i, j : ndarray of int, shape [m]
        Bonded pairs, ``i < j``.
    offset : ndarray, shape [m, dim]
        Minimum-image reference vectors ``X_j - X_i`` (mm).
    volume : float
        Box volume (mm^3; area x thickness in 2D).
    """

    positions: Array
    box: Array
    radii: Array
    i: IndexArray
    j: IndexArray
    offset: Array
    volume: float

    @property
    def length(self) -> Array:
        """Reference bond lengths [m] (mm)."""
        return np.linalg.norm(self.offset, axis=1)

    @property
    def dim(self) -> int:
        """Spatial dimension."""
        return int(self.positions.shape[1])


def periodic_sample(
    arrangement: str,
    seed: int,
    disorder: float = 0.0,
    cells: int = SAMPLE_CELLS,
    spacing: float = 1.0,
    thickness: float = 1.0,
    horizon: float = 5.0,
    dim: int = 2,
) -> Sample:
    """A periodic sample of the irregular set ``arrangement`` (about ``cells`` spacings a side).

    Parameters
    ----------
    arrangement : str
        ``"perturbed_<lattice>"`` or ``"poisson_disc"``.
    seed : int
        Seed of the generator.
    disorder : float
        Largest offset of a perturbed lattice in spacings.
    cells : int
        Spacings per side.
    spacing : float
        Spacing (mm).
    thickness : float
        Out-of-plane thickness in 2D (mm).
    horizon : float
        Pair cut-off in mean radii (as :func:`pldem.bonds.find_pairs`).
    dim : int
        Dimension (used by ``poisson_disc``; a lattice knows its own).
    """
    if not is_irregular(arrangement):
        raise ValueError(f"{arrangement!r} is not an irregular arrangement")
    a = float(spacing)
    if arrangement == "poisson_disc":
        box = np.full(dim, cells * a)
        pos = dart_throwing(box, POISSON_MIN_DISTANCE[dim] * a, seed, periodic=True)
    else:
        lattice = arrangement[len("perturbed_") :]
        if lattice == "triangular":
            rows = 2 * max(1, round(cells / np.sqrt(3.0)))  # an even number of rows
            box = np.array([cells * a, rows * a * np.sqrt(3.0) / 2.0])
        elif lattice == "fcc":
            box = np.full(3, max(1, round(cells / np.sqrt(2.0))) * a * np.sqrt(2.0))
        else:
            box = np.full(2 if lattice == "square" else 3, cells * a)
        sites = lattice_box(lattice, tuple(0.0 * box), tuple(box - 0.1 * a), a).positions
        pos = np.mod(perturbed_positions(sites, a, disorder, seed), box)
        pos = np.minimum(pos, np.nextafter(box, 0.0))
    dim = box.shape[0]
    radii = 0.5 * nearest_distances(pos, box)
    reach = horizon * float(radii.max()) * (1.0 + 1e-9)
    if not 2.0 * reach < box.min():
        raise ValueError(f"sample of {cells} spacings is too small for horizon {horizon!r}")
    pairs = cKDTree(pos, boxsize=box).query_pairs(reach, output_type="ndarray").astype(np.int64)
    pairs.sort(axis=1)
    i, j = pairs[:, 0], pairs[:, 1]
    d = pos[j] - pos[i]
    d -= box * np.rint(d / box)
    L = np.linalg.norm(d, axis=1)
    keep = L <= horizon * 0.5 * (radii[i] + radii[j]) * (1.0 + 1e-9)
    order = np.lexsort((j[keep], i[keep]))
    volume = float(np.prod(box)) * (thickness if dim == 2 else 1.0)
    return Sample(pos, box, radii, i[keep][order], j[keep][order], d[keep][order], volume)


def _kinematics(sample: Sample) -> tuple[sp.csr_matrix, Array]:
    """Bond elongations per fluctuation DOF ``G [m, (n-1) dim]`` and per strain ``A [m, nv]``.

    Particle 0 is held (its DOFs are left out); shear components are engineering strains.
    """
    n, dim = sample.positions.shape
    m = sample.i.size
    d = sample.offset
    p = d / np.linalg.norm(d, axis=1)[:, None]
    rows = np.repeat(np.arange(m), 2 * dim)
    cols = np.concatenate(
        [sample.i[:, None] * dim + np.arange(dim), sample.j[:, None] * dim + np.arange(dim)],
        axis=1,
    ).ravel()
    vals = np.concatenate([-p, p], axis=1).ravel()
    G = sp.csr_matrix((vals, (rows, cols)), shape=(m, n * dim))[:, dim:]
    A = np.stack(
        [
            d[:, k] * p[:, k] if k == m_ else d[:, k] * p[:, m_] + d[:, m_] * p[:, k]
            for k, m_ in _VOIGT[dim]
        ],
        axis=1,
    )
    A[:, dim:] *= 0.5  # p . eps . d with eps_kl = eps_lk = gamma / 2
    return G, A


def sample_term(sample: Sample, modulus: float, reference_weight: float) -> VolumetricTerm | None:
    """The many-body term of Eq. 8 on ``sample`` (None for ``modulus = 0``).

    As :func:`pldem.many_body.build_volumetric` builds it on a body: every
    sample bond is a bond, volumes are the box volume over the count (the
    volumes of an irregular body), ``reference_weight`` (mm^2) the bulk ``W_ref``.
    """
    if modulus == 0.0:
        return None
    n = sample.positions.shape[0]
    volumes = np.full(n, sample.volume / n)
    bonded = np.ones(sample.i.size, dtype=bool)
    return build_volumetric(
        volumes, sample.i, sample.j, sample.length, bonded, modulus, reference_weight
    )


def mean_weight(sample: Sample) -> float:
    """Mean over the particles of ``W_i = sum L_b^2`` over their bonds (mm^2)."""
    return float(2.0 * np.sum(sample.length**2) / sample.positions.shape[0])


def _star(sample: Sample, weight: Array) -> sp.csr_matrix:
    """``P [n, m]``: ``P_ib = weight_b`` for the two ends ``i`` of bond ``b`` (``dS/d delta``)."""
    n, m = sample.positions.shape[0], sample.i.size
    rows = np.concatenate([sample.i, sample.j])
    cols = np.tile(np.arange(m), 2)
    return sp.csr_matrix((np.tile(weight, 2), (rows, cols)), shape=(n, m))


def _energy_hessian(
    X: sp.spmatrix | Array, Y: sp.spmatrix | Array, K: Array, star: sp.csr_matrix | None,
    stiffness: Array | None,
) -> sp.spmatrix | Array:  # fmt: skip
    """``X^T (diag(K) + P^T diag(stiffness) P) Y`` for bond-elongation maps ``X, Y`` [m, .].

    The second derivative of pairs plus many-body term in elongations (``P``:
    :func:`_star`); without the term (``star`` None) the pair part alone.
    """
    out = X.T @ (sp.diags(K) @ Y)
    if star is not None and stiffness is not None:
        PX, PY = star @ X, star @ Y
        out = out + PX.T @ (sp.diags(stiffness) @ PY)
    return out


def _symmetric_solver(H: sp.spmatrix | Array) -> Callable[[Array], Array]:
    """``b -> H^-1 b`` for a symmetric sparse ``H`` (b [k] or [k, c]).

    CHOLMOD where it imports and ``H`` is positive definite, else SuperLU with
    a symmetric ordering: the many-body term's Hessian couples neighbours of
    neighbours (3x the entries of the pairs'), where SuperLU's unsymmetric
    factor took 5x longer; on the pairs' Hessian SuperLU's default took 0.11 s
    a factor for a sample of 1,024 particles.
    """
    H = sp.csc_matrix(H)
    if cholmod_available():
        from sksparse.cholmod import CholmodNotPositiveDefiniteError, cholesky

        try:
            factor = cholesky(H)
            return lambda b: np.asarray(factor(b))
        except CholmodNotPositiveDefiniteError:
            pass
    return splu(H, permc_spec="MMD_AT_PLUS_A").solve  # a symmetric pattern's ordering


def elastic_response(sample: Sample, K0: float = 1.0, term: VolumetricTerm | None = None) -> Array:
    """Effective Voigt matrix ``C [nv, nv]`` (MPa) of the sample with bond stiffness ``K0`` (N/mm).

    The fluctuation that minimises the energy of the bonds (and of the
    many-body ``term``, linearised: ``S_i = sum L_b delta_b``) is solved for
    every unit strain component (shear as engineering strain).
    """
    G, A = _kinematics(sample)
    if term is None:
        H = (G.T @ G).tocsc()
        W = splu(H).solve(-(G.T @ A))
        D = G @ W + A
        return K0 * (D.T @ D) / sample.volume
    K = np.full(sample.i.size, float(K0))
    star = _star(sample, sample.length)
    H = _energy_hessian(G, G, K, star, term.stiffness)
    W = _symmetric_solver(H)(-np.asarray(_energy_hessian(G, A, K, star, term.stiffness)))
    D = G @ W + A
    return np.asarray(_energy_hessian(D, D, K, star, term.stiffness)) / sample.volume


def linear_bond_strains(sample: Sample, axis: int = 0) -> Array:
    """Bond strains [m] (-) per unit axial strain of linear uniaxial stress along ``axis``.

    The linear response (bond stiffness at rest) with the other macroscopic
    stresses zero: the quantity whose maximum (first bond) or quantile
    (:data:`STRENGTH_QUANTILE`) sets the strength.
    """
    G, A = _kinematics(sample)
    free = [c for c in range(A.shape[1]) if c != axis]
    J = sp.hstack([G, sp.csr_matrix(A[:, free])]).tocsc()
    z = splu((J.T @ J).tocsc()).solve(-(J.T @ A[:, axis]))
    return (J @ z + A[:, axis]) / sample.length


def uniaxial_strength(
    sample: Sample, K0: float, critical_strain: float, n: float = 2.0, axis: int = 0,
    term: VolumetricTerm | None = None, softening: str = "none", tail: float = 0.0,
) -> float:  # fmt: skip
    """The strength (MPa) of the sample under uniaxial stress along ``axis``.

    Newton on the periodic fluctuation and the free macroscopic strains (their
    stresses zero) with the pair law of Eq. 11, ``R = L ec / (s_d/R - 1)``, and
    the many-body ``term`` of Eq. 8 if given (its force-measured ``S_i``,
    :func:`pldem.many_body.volumetric_response`).  With the brittle law
    (``softening = "none"``) the strength is the axial stress when
    :data:`STRENGTH_QUANTILE` of the bonds reach ``s_d`` (root finding on that
    quantile of the bond strains): past it the bonds break.  With a softening
    branch (``softening``, ``tail``: :func:`pldem.pair_laws.cohesive_response`,
    followed monotonically) the bonds past ``s_d`` keep part of their force and
    the stress still rises: the strength is the peak of the axial stress along
    the path, found by stepping on from that point (:func:`_peak_along`).
    """
    G, A = _kinematics(sample)
    free = [c for c in range(A.shape[1]) if c != axis]
    Af = A[:, free]
    J = sp.hstack([G, sp.csr_matrix(Af)]).tocsr()
    a = A[:, axis]
    L = sample.length
    ec = critical_strain
    R = L * ec / (peak_ratio(n) - 1.0)
    GT = G.T.tocsr()
    nw = G.shape[1]

    stiff = None if term is None else term.stiffness  # the term's S-stiffness per particle

    def factor(K: Array, weight: Array | None = None):
        """Solver of ``J^T H J dz = -g`` for the elongation Hessian ``H`` (:func:`_energy_hessian`).

        ``K`` [m] its diagonal, ``weight`` [m] the many-body term's ``G`` entries
        (None: pairs alone).  Sparse LU of the fluctuation block, Schur
        complement for the few free strains (they couple every bond).
        """
        star = None if weight is None else _star(sample, weight)
        if star is None:
            solve = _symmetric_solver(GT @ sp.diags(K) @ G)
            Hwe = GT @ (K[:, None] * Af)
            S = Af.T @ (K[:, None] * Af)
        else:
            solve = _symmetric_solver(_energy_hessian(G, G, K, star, stiff))
            Hwe = np.asarray(_energy_hessian(G, Af, K, star, stiff))
            S = np.asarray(_energy_hessian(Af, Af, K, star, stiff))
        X = solve(Hwe)
        S = S - Hwe.T @ X

        def step(g: Array) -> Array:
            y = solve(g[:nw])
            de = np.linalg.solve(S, -g[nw:] + Hwe.T @ y)
            return np.concatenate([-y - X @ de, de])

        return step

    # linear response to a unit axial strain: J^T H (J z + a) = 0
    K_rest = np.full(L.size, float(K0))
    star_rest = None if term is None else _star(sample, L)
    load = np.asarray(_energy_hessian(J, a[:, None], K_rest, star_rest, stiff))[:, 0]
    z_unit = factor(K_rest, None if term is None else L)(load)
    t_lin = ec / float(np.quantile((J @ z_unit + a) / L, STRENGTH_QUANTILE))
    tol = 1e-8 * K0 * ec * float(L.mean())  # residual force (N): 1e-8 of a bond's peak

    law = (K0, n, softening, tail)

    def bond_response(delta: Array) -> tuple[Array, Array, Array | None]:
        """Bond force ``dE/d delta`` [m] (N), the Hessian's diagonal [m] (N/mm), ``G`` weights."""
        with np.errstate(invalid="ignore", divide="ignore"):
            F, K, _ = cohesive_response(R + delta, R, *law, None, delta)
            if term is None:
                return F, K, None
            m = dilatation_force(R + delta, R, *law, delta)
        Fm, Km, dKm = measured_force(delta, K0, *m)
        F_mb, K_mb, _, weight = volumetric_response(term, sample.i, sample.j, L, K0, Fm, Km, dKm)
        return F + F_mb, K + K_mb, weight

    peak_elongation = (peak_ratio(n) - 1.0) * R  # [m] (mm): where a softening branch starts

    def solve(t: float, z: Array) -> Array:
        """Equilibrium at axial strain ``t`` by Newton from ``z``.

        The exact tangent (the few bonds past their peak soften; the network around
        them keeps it positive definite), refactored unless the residual fell
        tenfold; a step that does not reduce the residual is halved, and the
        tangent is then clipped at 1e-3 K0 (positive definite) for good.  A
        softening branch starts with a kink at ``s_d``: a bond that crossed it in
        the last step gets the chord of its force across the kink, else Newton
        can cycle from one side to the other (the samples of a spacing with a
        short tail stalled at a residual 1e5 times the tolerance).
        """
        step, last, clip = None, np.inf, False
        delta = J @ z + a * t
        F, K, weight = bond_response(delta)
        g = J.T @ F
        previous: tuple[Array, Array] | None = None
        for _ in range(100):
            size = float(np.abs(g).max())
            if size <= tol:
                return z
            if step is None or size > 0.1 * last:
                K_used = K
                if previous is not None and softening != "none":
                    d0, F0 = previous
                    crossed = (d0 > peak_elongation) != (delta > peak_elongation)
                    crossed &= delta != d0
                    if crossed.any():
                        K_used = K.copy()
                        K_used[crossed] = (F - F0)[crossed] / (delta - d0)[crossed]
                step = factor(np.maximum(K_used, 1e-3 * K0) if clip else K_used, weight)
            last = size
            dz = step(g)
            for _ in range(12):
                d_trial = J @ (z + dz) + a * t
                F_trial, K_trial, w_trial = bond_response(d_trial)
                trial = J.T @ F_trial
                if np.all(np.isfinite(trial)) and np.abs(trial).max() < size:
                    break
                dz, clip, step = 0.5 * dz, True, None
            else:
                if softening != "none":  # no step of 1/4096 of Newton's helps: the path
                    break  # has snapped (brittle bonds: keep on, as before)
            previous = (delta, F)
            z, g, delta, F, K, weight = z + dz, trial, d_trial, F_trial, K_trial, w_trial
        raise ArithmeticError(f"sample equilibrium at axial strain {t:.6g} did not converge")

    def stress(t: float, z: Array) -> float:
        return float(bond_response(J @ z + a * t)[0] @ a / sample.volume)

    def excess(z: Array, t: float) -> float:
        return float(np.quantile((J @ z + a * t) / L, STRENGTH_QUANTILE) / ec - 1.0)

    # continuation along the loading path (from 0.6 of the linear estimate), then
    # regula falsi inside the bracket, every solve starting from its low end
    t_lo = 0.6 * t_lin
    z_lo = solve(t_lo, t_lo * z_unit)
    f_lo = excess(z_lo, t_lo)
    increment = 0.1 * t_lin
    while True:
        t_hi = t_lo + increment
        try:
            z_hi = solve(t_hi, z_lo * (t_hi / t_lo))
        except ArithmeticError:
            if increment < 1e-3 * t_lin:
                if softening != "none":  # the path snaps before 1 % of the bonds peak:
                    return stress(t_lo, z_lo)  # its peak is the last equilibrium
                raise
            increment *= 0.25  # past a local instability: smaller steps
            continue
        f_hi = excess(z_hi, t_hi)
        if f_hi >= 0.0:
            break
        if t_hi > 3.0 * t_lin:
            raise ArithmeticError("the sample's bonds do not reach their peak")
        t_lo, z_lo, f_lo = t_hi, z_hi, f_hi
        increment = min(increment, max(-f_hi, 0.01) * t_hi)  # about the remaining distance
    base_t, base_z = t_lo, z_lo
    t_new, z_new = t_hi, z_hi
    # with softening bonds the quantile point only starts the search for the peak
    root_tolerance = 1e-9 if softening == "none" else 1e-3
    for _ in range(40):  # Illinois variant of regula falsi
        t_new = t_hi - f_hi * (t_hi - t_lo) / (f_hi - f_lo)
        z_new = solve(t_new, base_z * (t_new / base_t))
        f_new = excess(z_new, t_new)
        if abs(f_new) <= root_tolerance or (t_hi - t_lo) <= 1e-10 * t_lin:
            break
        if f_new < 0.0:
            t_lo, f_lo, f_hi = t_new, f_new, 0.5 * f_hi
            base_t, base_z = t_new, z_new
        else:
            t_hi, f_hi, f_lo = t_new, f_new, 0.5 * f_lo

    if softening == "none":
        return stress(t_new, z_new)
    return _peak_along(solve, stress, t_new, z_new, PEAK_STEP * t_new)


def _peak_along(
    solve: Callable[[float, Array], Array],
    stress: Callable[[float, Array], float],
    t: float,
    z: Array,
    increment: float,
) -> float:
    """Largest ``stress`` along the equilibrium path from ``(t, z)`` on (MPa).

    Steps of ``increment`` while the stress rises (each solve from the last
    state, scaled); then the vertex of the parabola through the three best
    states, twice.  The peak is flat: with steps of 2 % of the strain the
    vertex is within 1e-4 of it (tested against a bounded scalar search).  A
    solve that fails (the path snaps past the peak) ends the stepping.
    """
    states = [(t, z, stress(t, z))]
    for _ in range(200):
        t_last, z_last, _ = states[-1]
        t_next = t_last + increment
        try:
            z_next = solve(t_next, z_last * (t_next / t_last))
        except ArithmeticError:
            break
        states.append((t_next, z_next, stress(t_next, z_next)))
        if states[-1][2] < states[-2][2]:
            break
    else:
        raise ArithmeticError("the sample's stress does not peak")
    for _ in range(2):
        if len(states) < 3 or max(states, key=lambda st: st[2]) is states[0]:
            break  # the peak lies at the start (the quantile point) or is not bracketed
        (t0, _, f0), (t1, z1, f1), (t2, _, f2) = sorted(
            sorted(states, key=lambda st: -st[2])[:3], key=lambda st: st[0]
        )
        den = (t1 - t0) * (f1 - f2) - (t1 - t2) * (f1 - f0)
        if den == 0.0:
            break
        tv = t1 - 0.5 * ((t1 - t0) ** 2 * (f1 - f2) - (t1 - t2) ** 2 * (f1 - f0)) / den
        if not t0 < tv < t2:
            break
        try:
            zv = solve(tv, z1 * (tv / t1))
        except ArithmeticError:
            break
        states.append((tv, zv, stress(tv, zv)))
    return float(max(st[2] for st in states))


def fracture_energy_ratio(sample: Sample, n: float, axis: int = 1) -> float:
    """``G_c / (K0 ec^2)`` of the sample across planes normal to ``axis`` (bonds cut per area)."""
    w = bond_break_energy(sample.length, 1.0, 1.0, n)
    return float(np.sum(np.abs(sample.offset[:, axis]) * w) / sample.volume)


@dataclass(frozen=True)
class SampleConstants:
    """Dimensionless constants of one sample at spacing 1, thickness 1, ``K0 = 1``.

    ``voigt`` [nv, nv] (C / K0), ``youngs_modulus`` and ``poisson_ratio`` along
    the axis, ``strength_ratio`` ``f_t / (K0 ec)``, ``fracture_ratio``
    ``G_c / (K0 ec^2)``, ``bonds_per_particle`` (mean).
    """

    voigt: Array
    youngs_modulus: float
    poisson_ratio: float
    strength_ratio: float
    fracture_ratio: float
    bonds_per_particle: float


def voigt_constants(C: Array, axis: int) -> ElasticConstants:
    """:func:`pldem.calibration.elastic_constants` of a Voigt matrix ``C`` [nv, nv]."""
    dim = 2 if C.shape[0] == 3 else 3
    full = np.zeros((dim,) * 4)
    for a_, (i, j) in enumerate(_VOIGT[dim]):
        for b_, (k, m_) in enumerate(_VOIGT[dim]):
            for p, q in {(i, j), (j, i)}:
                for r, t in {(k, m_), (m_, k)}:
                    full[p, q, r, t] = C[a_, b_]
    return elastic_constants(full, axis)


@lru_cache(maxsize=32)
def _unit_sample(
    arrangement: str, seed: int, disorder: float, horizon: float, dim: int, cells: int
) -> Sample:
    """The sample of ``seed`` at spacing 1, thickness 1 (kept: a calibration revisits it)."""
    return periodic_sample(arrangement, seed, disorder, cells, 1.0, 1.0, horizon, dim)


def sample_constants(
    arrangement: str, seed: int, disorder: float, horizon: float, n: float, axis: int, dim: int,
    cells: int = SAMPLE_CELLS, modulus_ratio: float = 0.0, reference_weight: float = 1.0,
) -> SampleConstants:  # fmt: skip
    """The :class:`SampleConstants` of the sample of ``seed`` (spacing 1, thickness 1).

    ``modulus_ratio`` is the many-body term's ``kappa / K0`` (MPa per N/mm; 0:
    pairs alone) and ``reference_weight`` its ``W_ref`` at spacing 1 (mm^2).
    """
    s = _unit_sample(arrangement, seed, disorder, horizon, dim, cells)
    term = sample_term(s, modulus_ratio, reference_weight)
    C = elastic_response(s, 1.0, term)
    el = voigt_constants(C, axis)
    P = uniaxial_strength(s, 1.0, 1e-4, n, axis, term) / 1e-4
    g = fracture_energy_ratio(s, n, axis)  # planes normal to the loading axis
    return SampleConstants(
        C, el.youngs_modulus, el.poisson_ratio, P, g, 2.0 * s.i.size / s.positions.shape[0]
    )


_SOURCES = ("homogenisation.py", "calibration.py", "pair_laws.py", "many_body.py", "particles.py")
"""The modules the samples' constants depend on: the key of :func:`pldem.cache.persistent`."""


def _encode_constants(consts: tuple[SampleConstants, ...]) -> list[dict]:
    return [{**c.__dict__, "voigt": c.voigt.tolist()} for c in consts]


def _decode_constants(data: list[dict]) -> tuple[SampleConstants, ...]:
    return tuple(SampleConstants(**{**d, "voigt": np.array(d["voigt"])}) for d in data)


@lru_cache(maxsize=64)
@persistent(_SOURCES, _encode_constants, _decode_constants)
def _mean_constants(
    arrangement: str, disorder: float, horizon: float, n: float, axis: int, dim: int,
    seeds: tuple[int, ...], cells: int, modulus_ratio: float = 0.0, reference_weight: float = 1.0,
) -> tuple[SampleConstants, ...]:  # fmt: skip
    return tuple(
        sample_constants(
            arrangement,
            s,
            disorder,
            horizon,
            n,
            axis,
            dim,
            cells,
            modulus_ratio,
            reference_weight,
        )  # fmt: skip
        for s in seeds
    )


def _fit_modulus_ratio(
    poisson_ratio: float, samples: list[Sample], reference_weight: float, axis: int
) -> float:
    """``kappa / K0`` for which the samples' mean Poisson ratio (linear) is ``poisson_ratio``.

    Secant iterations from the lattice-sum estimate of the samples' mean pair
    Voigt matrix (:func:`pldem.many_body.volumetric_modulus`); the mean ratio
    grows monotonically with ``kappa``.
    """
    dim = samples[0].dim

    def mean_ratio(r: float) -> float:
        return float(
            np.mean(
                [
                    voigt_constants(
                        elastic_response(s, 1.0, sample_term(s, r, reference_weight)), axis
                    ).poisson_ratio
                    for s in samples
                ]
            )
        )

    pair = np.mean([elastic_response(s, 1.0) for s in samples], axis=0)
    K0, kappa = volumetric_modulus(1.0, poisson_ratio, float(pair[0, 0]), float(pair[0, 1]), dim)
    r0 = kappa / K0
    r1 = r0 + 0.02 * float(pair[0, 0])
    f0, f1 = mean_ratio(r0) - poisson_ratio, mean_ratio(r1) - poisson_ratio
    for _ in range(30):
        if abs(f1) <= 1e-8 or f1 == f0:
            return r1
        r0, r1, f0 = r1, r1 - f1 * (r1 - r0) / (f1 - f0), f1
        f1 = mean_ratio(r1) - poisson_ratio
    raise ArithmeticError(f"no many-body modulus gives the samples poisson {poisson_ratio!r}")


def _scale(dim: int, spacing: float, thickness: float) -> float:
    """Factor ``a^(2-dim) / t`` of E and f_t / ec from spacing 1, thickness 1 to these."""
    return spacing ** (2 - dim) / (thickness if dim == 2 else 1.0)


def calibrate_irregular(
    youngs_modulus: float,
    tensile_strength: float,
    arrangement: str,
    spacing: float,
    horizon: float = 5.0,
    n: float = 2.0,
    thickness: float = 1.0,
    axis: int = 0,
    disorder: float = 0.0,
    dim: int = 2,
    seeds: tuple[int, ...] = CALIBRATION_SEEDS,
    cells: int | None = None,
    poisson_ratio: float | None = None,
    plane: str = "stress",
    fracture_energy: float | None = None,
    softening: str = "exponential",
) -> Calibration:
    """Fit ``K0`` to ``E`` and the critical strain to ``f_t`` on periodic samples.

    With ``poisson_ratio``, the many-body term of Eq. 8 joins the pairs: its
    ``kappa / K0`` is fitted first to the samples' mean Poisson ratio, then
    ``K0`` to ``E`` and the critical strain to ``f_t`` with the term.  With
    ``fracture_energy`` the bonds soften past their peak (``softening``) and
    the tail is fitted so that the samples' bonds cut per area dissipate
    ``G_f`` (:func:`_softening_tail`); ``f_t`` is then the samples' peak stress.

    Parameters
    ----------
    youngs_modulus, tensile_strength : float
        Requested E and f_t (MPa): uniaxial stress along ``axis`` (plane stress in 2D).
    arrangement : str
        Irregular arrangement (:data:`pldem.particles.IRREGULAR`).
    spacing : float
        Spacing (mm).
    horizon, n, thickness, axis
        As in :func:`pldem.calibration.calibrate`.
    disorder : float
        Disorder of a perturbed lattice (spacings).
    dim : int
        Dimension.
    seeds : tuple of int
        Seeds of the calibration samples.
    cells : int, optional
        Sample size in spacings per side; default :func:`default_cells`.
    poisson_ratio : float, optional
        Target Poisson ratio in :data:`pldem.calibration.POISSON_RANGE`; None
        keeps the set's own (pairs alone).
    plane : {"stress", "strain"}
        As in :func:`pldem.calibration.calibrate`.
    fracture_energy : float, optional
        ``G_f`` (N/mm); None: brittle bonds (Eq. 11 to ``s_d``).
    softening : str
        The branch past the peak with ``fracture_energy``
        (:data:`pldem.pair_laws.SOFTENING_SHAPES`).

    Returns
    -------
    Calibration
        ``method = "homogenisation"``; ``poisson_ratio``, ``constrained_modulus``,
        ``anisotropy`` and ``bonds_per_particle`` are the samples' means;
        with the term, ``volumetric_modulus`` and ``reference_weight`` (the
        samples' mean ``W_i`` at this spacing).
    """
    for name, value in (
        ("youngs_modulus", youngs_modulus),
        ("tensile_strength", tensile_strength),
        ("spacing", spacing),
        ("horizon", horizon),
        ("thickness", thickness),
    ):
        if not (np.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a positive number, got {value!r}")
    if not 0.0 <= disorder <= MAX_DISORDER:
        raise ValueError(f"disorder must be in [0, {MAX_DISORDER}], got {disorder!r}")
    cells = default_cells(dim) if cells is None else cells
    fit_modulus, fit_ratio = in_plane_target(youngs_modulus, poisson_ratio, plane, dim)
    ratio, W_ref = 0.0, 1.0
    if fit_ratio is not None:
        youngs_modulus = fit_modulus
        samples = [
            _unit_sample(arrangement, s, float(disorder), float(horizon), dim, int(cells))
            for s in seeds
        ]
        W_ref = float(np.mean([mean_weight(s) for s in samples]))
        ratio = _fit_modulus_ratio(fit_ratio, samples, W_ref, int(axis))
    consts = _mean_constants(
        arrangement, float(disorder), float(horizon), float(n), int(axis), dim,
        tuple(seeds), int(cells), ratio, W_ref,
    )  # fmt: skip
    scale = _scale(dim, spacing, thickness)
    E1 = float(np.mean([c.youngs_modulus for c in consts])) * scale
    P1 = float(np.mean([c.strength_ratio for c in consts])) * scale
    V = np.mean([c.voigt for c in consts], axis=0) * scale
    nu = float(np.mean([c.poisson_ratio for c in consts]))
    K0 = youngs_modulus / E1
    if not all(SCALE_RANGE[0] <= x <= SCALE_RANGE[1] for x in (K0, K0 * spacing)):
        raise ValueError(
            f"youngs_modulus {youngs_modulus!r} with spacing {spacing!r} gives a pair "
            f"stiffness K0 = {K0:.3g} N/mm outside {SCALE_RANGE[0]:g}..{SCALE_RANGE[1]:g}"
        )
    ec = tensile_strength / (K0 * P1)
    tail = 0.0
    if fracture_energy is not None:
        g = float(np.mean([c.fracture_ratio for c in consts])) * spacing * scale
        over = [
            partial(
                _peak_over_quantile,
                arrangement,
                float(disorder),
                float(horizon),
                float(n),
                int(axis),
                dim,
                int(seed),
                int(cells),
                ratio,
                W_ref,
                softening,
            )  # fmt: skip
            for seed in seeds
        ]
        tail, ec = _softening_tail(
            tensile_strength, fracture_energy, g, K0, float(n), softening,
            lambda t: P1 * float(np.mean([f(t) for f in over])) if t > 0.0 else P1,
            spacing, youngs_modulus,
        )  # fmt: skip
    check_peak_strain(ec, tensile_strength, youngs_modulus, n)
    if not ec >= MIN_CRITICAL_STRAIN:
        raise ValueError(
            f"tensile_strength {tensile_strength!r} is too low for E {youngs_modulus!r}: "
            f"bonds would break at a strain {ec:.3g}, below {MIN_CRITICAL_STRAIN:g}"
        )
    shear = V[-1, -1]
    zener = 2.0 * shear / (V[0, 0] - V[0, 1]) if abs(V[0, 0] - V[0, 1]) > 0 else np.inf
    cal = peak_calibration(
        K0, ec, n, youngs_modulus, tensile_strength, arrangement, spacing, horizon, axis,
        thickness,
        poisson_ratio=nu,
        constrained_modulus=float(V[axis, axis] * K0),
        anisotropy=float(zener),
        bonds_per_particle=int(round(np.mean([c.bonds_per_particle for c in consts]))),
        method="homogenisation",
        disorder=float(disorder),
        samples=len(consts),
        dim=int(dim),
        volumetric_modulus=float(ratio * K0 * scale),
        reference_weight=float(W_ref * spacing**2) if ratio else 0.0,
        softening=softening if fracture_energy is not None else "none",
        tail=float(tail),
    )  # fmt: skip
    if cal.final_strain > MAX_FINAL_STRAIN:
        # the final strain grows about like 1 / spacing (G_d is proportional to it)
        raise ValueError(
            f"spacing {spacing:g} would make bonds stretch by {cal.final_strain:.3g} before "
            f"breaking (at most {MAX_FINAL_STRAIN:g}: pairs are found in the reference "
            f"state); use spacing > about {spacing * cal.final_strain / MAX_FINAL_STRAIN:.4g}"
        )
    return cal


@lru_cache(maxsize=64)
@persistent(_SOURCES)
def _peak_over_quantile(
    arrangement: str, disorder: float, horizon: float, n: float, axis: int, dim: int,
    seed: int, cells: int, modulus_ratio: float, reference_weight: float,
    softening: str, tail: float,
) -> float:  # fmt: skip
    """Peak stress with the softening branch ``tail`` over the (brittle) quantile stress.

    Of the sample of ``seed`` with ``cells`` spacings a side.  The ratio is a bulk
    property only on average: it scatters more than the quantile between samples
    (1.039 to 1.054 over the six calibration samples of 32 spacings, perturbed
    square, exponential tail 5.3 R; 1.021 to 1.055 over eight of 48), so the
    calibration takes the mean over all its samples.
    """
    s = _unit_sample(arrangement, seed, disorder, horizon, dim, cells)
    term = sample_term(s, modulus_ratio, reference_weight)
    quantile = uniaxial_strength(s, 1.0, 1e-4, n, axis, term)
    return float(uniaxial_strength(s, 1.0, 1e-4, n, axis, term, softening, tail) / quantile)


def _softening_tail(
    ft: float, Gf: float, g: float, K0: float, n: float, softening: str,
    strength_ratio: Callable[[float], float], spacing: float, youngs_modulus: float,
) -> tuple[float, float]:  # fmt: skip
    """The tail ``tau`` and critical strain ``ec`` that honour ``f_t`` and ``G_f`` together.

    As for the lattices (:func:`pldem.calibration.calibrate_softening`, docs/model.md
    section 4): a bond's work to ``s_f`` is ``gamma(tau)`` times its work to ``s_d``,
    so a crack costs ``G = gamma(tau) g K0 ec^2`` with ``g`` the samples' brittle
    ``G_c / (K0 ec^2)`` at this spacing, and ``ec = f_t / (K0 P(tau))`` with
    ``P = strength_ratio(tau)`` (MPa per N/mm at this spacing; ``tau = 0``: brittle).  The root of
    ``tau = gamma^-1(G_f K0 P(tau)^2 / (g f_t^2))`` by secant iterations on the
    fixed point (``P`` changes by a few per cent over the whole range of ``tau``).
    """
    l_ch = youngs_modulus * Gf / ft**2

    def tail_for(P: float) -> float:
        return tail_for_work_ratio(softening, Gf * K0 * P**2 / (g * ft**2), n)

    P_brittle = strength_ratio(0.0)
    G_d = g * ft**2 / (K0 * P_brittle**2)
    if Gf <= G_d:
        raise ValueError(too_brittle_message(Gf, G_d, ft, spacing, l_ch))

    def residual(tau: float) -> float:
        tau_next = tail_for(strength_ratio(tau))
        if not np.isfinite(tau_next):
            raise ValueError(
                f"fracture_energy {Gf:g} is beyond what the {softening} branch carries at "
                f"spacing {spacing:g} (l_ch = {l_ch:.4g}); use a coarser spacing or "
                "softening = 'linear'"
            )
        return tau_next - tau

    t0 = tail_for(P_brittle)
    if not np.isfinite(t0):
        residual(0.0)  # raises
    f0 = residual(t0)
    t1 = t0 + f0
    f1 = residual(t1)
    for _ in range(20):
        if abs(f1) <= 1e-6 * t1 or f1 == f0:
            break
        t0, t1, f0 = t1, t1 - f1 * (t1 - t0) / (f1 - f0), f1
        f1 = residual(t1)
    else:
        raise ArithmeticError("no softening tail honours tensile_strength and fracture_energy")
    return float(t1), float(ft / (K0 * strength_ratio(t1)))


def irregular_fracture_ratio(cal: Calibration, thickness: float, axis: int) -> float:
    """``G_c / (K0 ec^2)`` of a homogenised calibration at its spacing and ``thickness``.

    The mean over its samples of the bonds cut per area of a plane normal to
    ``cal.axis`` (the samples measured only that axis; ``axis`` must be it).
    """
    if axis != cal.axis:
        raise ValueError(f"the samples were measured along axis {cal.axis}, not {axis}")
    g = float(
        np.mean(
            [
                fracture_energy_ratio(
                    _unit_sample(
                        cal.arrangement,
                        seed,
                        cal.disorder,
                        cal.horizon,
                        cal.dim,
                        default_cells(cal.dim),
                    ),  # fmt: skip
                    cal.n,
                    int(cal.axis),
                )
                for seed in CALIBRATION_SEEDS[: cal.samples]
            ]
        )
    )
    return g * cal.spacing ** (3 - cal.dim) / (thickness if cal.dim == 2 else 1.0)


@dataclass(frozen=True)
class Measurement:
    """E (MPa), Poisson ratio (-) and f_t (MPa) measured on one sample."""

    youngs_modulus: float
    poisson_ratio: float
    tensile_strength: float


def measure(cal: Calibration, seed: int, dim: int = 2, cells: int = SAMPLE_CELLS) -> Measurement:
    """E, nu and f_t of a fresh sample of ``seed`` with the calibrated ``K0`` and critical strain.

    The sample is built at the calibration's spacing and thickness, so the
    scaling of the constants with them is measured too.
    """
    s = periodic_sample(
        cal.arrangement, seed, cal.disorder, cells, cal.spacing, cal.thickness, cal.horizon, dim
    )
    term = sample_term(s, cal.volumetric_modulus, cal.reference_weight)
    C = elastic_response(s, cal.K0, term)
    S = np.linalg.inv(C)
    other = (cal.axis + 1) % s.dim
    E = 1.0 / S[cal.axis, cal.axis]
    nu = -S[cal.axis, other] / S[cal.axis, cal.axis]
    ft = uniaxial_strength(
        s, cal.K0, cal.critical_strain, cal.n, cal.axis, term, cal.softening, cal.tail
    )
    return Measurement(float(E), float(nu), float(ft))
