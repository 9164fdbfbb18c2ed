"""Verification suite: the lattice against elasticity, LEFM, invariance and energy balance.

Run ``python scripts/verification.py --write docs/verification.md`` to regenerate the
report (and ``docs/images/mesh_convergence.png``); ``--quick`` uses the coarse
settings of ``tests/test_verification.py``.  This is a tool, not part of the
package: it builds its cases from :mod:`pldem`'s public modules, and the tests
import its case functions to assert the numbers it reports.  Every case is a function returning
a plain dict of the numbers it measured, so the tests assert exactly what the
report prints.

Cases
-----
``uniaxial``      E and nu measured in the bulk of a plate under 1e-6 strain.
``hole``          Plate with a circular hole, exact Kirsch displacements on an outer
                  layer one horizon thick: stress concentration and displacement error.
``sent``          Single-edge-cracked tension plate, ends rigid but free to rotate
                  (zero end moment): reaction ratio P/P0 against the LEFM compliance
                  from Tada's K_I.
``rotation``      The paper's plate rotated by 30 degrees: same reaction magnitude.
``energy``        External work = stored + dissipated + released, every step.
``mesh``          Peak load of the paper's plate over three spacings, calibrated to
                  f_t and to G_c.
``wave``          Longitudinal wave speed of a periodic lattice against sqrt(C11/rho).
``relaxation``    Dynamic relaxation against the Newton equilibrium.
"""

from __future__ import annotations

import argparse
import string
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from scipy.integrate import quad
from scipy.spatial import cKDTree

from pldem.assembly import (
    TangentPattern,
    apply_blocks,
    internal_force,
    pair_blocks,
    pair_response,
)
from pldem.bonds import PairTable, find_pairs
from pldem.calibration import (
    calibrate,
    calibrate_fracture_energy,
    fracture_properties,
    lattice_elasticity,
)
from pldem.constraints import DirichletSet
from pldem.dynamics import (
    CONCRETE_DENSITY,
    DynamicsOptions,
    RelaxationSolver,
    RelaxOptions,
    dof_masses,
    integrate,
    relax,
    stable_time_step,
)
from pldem.equilibrium import EquilibriumSolver, NewtonOptions
from pldem.geometry import inside_circle
from pldem.linear_solvers import make_linear_solver
from pldem.loading import FractureOptions, LoadHistoryRunner, SteppingOptions
from pldem.model import Model, build_model
from pldem.pair_laws import LennardJonesLaw
from pldem.particles import Particles, lattice_box
from pldem.state import State, initial_state
from pldem.stress import particle_stress

Array = NDArray[np.float64]

E_PAPER, FT_PAPER = 2.0e4, 5.0  # MPa, the paper's brittle plate
TIGHT = NewtonOptions(rtol=1e-12, utol=1e-12, max_iterations=60)
PAPER_CRACK = np.array([[-1.0, 27.3], [14.0, 32.7]])


# -- builders -------------------------------------------------------------------------
def law_of(cal) -> LennardJonesLaw:
    """The pair law of a :class:`~pldem.calibration.Calibration`."""
    return LennardJonesLaw(cal.K0, cal.n, cal.critical_strain)


def per_particle_sets(prefix: str, indices: Array, values: Array) -> list[DirichletSet]:
    """One :class:`DirichletSet` per particle, prescribing both components to ``values`` [k, 2].

    The core's sets carry one value per component; a displacement *field* on a
    boundary layer (Kirsch, an end rotation) therefore needs one set per particle.
    """
    return [
        DirichletSet(f"{prefix}{int(i)}", np.array([i]), tuple(range(len(v))), tuple(map(float, v)))
        for i, v in zip(indices, values)
    ]


def periodic_lattice_model(
    arrangement: str,
    counts: tuple[int, int],
    spacing: float,
    law: LennardJonesLaw,
    horizon: float = 5.0,
    periodic: tuple[bool, bool] = (True, True),
    thickness: float = 1.0,
) -> tuple[Model, Array]:
    """A 2D lattice model with periodic pairs (minimum-image offsets) along chosen axes.

    The box holds ``counts`` lattice periods along x and y (``spacing`` and
    ``spacing sqrt(3)/2`` rows for the triangular lattice, whose row count must
    be even).  A periodic axis must be longer than twice the cut-off so that no
    pair is counted twice.  The model's per-pair ``offset`` is replaced by the
    minimum-image vector; every other constant depends only on the length, so
    the assembly works unchanged.

    Returns
    -------
    (Model, box)
        The model (no constraints) and the box lengths [2] (mm).
    """
    row = spacing * (np.sqrt(3.0) / 2.0 if arrangement == "triangular" else 1.0)
    box = np.array([counts[0] * spacing, counts[1] * row])
    upper = tuple(box - 1e-6 * spacing)  # the far face is the image of the near one
    particles = lattice_box(arrangement, (0.0, 0.0), upper, spacing, thickness)
    cut = horizon * spacing / 2.0
    for axis in range(2):
        if periodic[axis] and box[axis] <= 2.0 * cut:
            raise ValueError(f"periodic box {box[axis]:g} mm must exceed twice the cut-off {cut:g}")
    x = particles.positions
    # a non-periodic axis gets a box so large that nothing wraps
    tree_box = np.where(periodic, box, 4.0 * box.max() + 4.0 * cut)
    tree = cKDTree(x, boxsize=tree_box)
    found = tree.query_pairs(cut * (1.0 + 1e-9), output_type="ndarray").astype(np.int64)
    found.sort(axis=1)
    found = found[np.lexsort((found[:, 1], found[:, 0]))]
    i, j = found[:, 0], found[:, 1]
    d = x[j] - x[i]
    d -= np.where(periodic, box, np.inf) * np.round(d / np.where(periodic, box, np.inf))
    pairs = PairTable(i, j, np.linalg.norm(d, axis=1), np.ones(i.size, dtype=bool))
    model = build_model(particles, pairs, law, [])
    return replace(model, constants=replace(model.constants, offset=d)), box


def paper_plate(
    spacing: float,
    calibration=None,
    displacement: float = 0.1,
    rotation_deg: float = 0.0,
) -> Model:
    """The paper's plate (40 x 60 mm, inclined edge crack, bottom fixed, top pulled in y).

    ``rotation_deg`` rotates the whole problem (particles, crack, load direction)
    about the origin.
    """
    cal = calibration or calibrate(E_PAPER, FT_PAPER, "square", spacing, 5.0, axis=1)
    base = lattice_box("square", (0.0, 0.0), (40.0, 60.0), spacing)
    y = base.positions[:, 1]
    bottom = np.flatnonzero(y < 1e-9)
    top = np.flatnonzero(y > y.max() - 1e-9)
    c, s = np.cos(np.radians(rotation_deg)), np.sin(np.radians(rotation_deg))
    rot = np.array([[c, -s], [s, c]])
    particles = Particles(
        base.positions @ rot.T, base.radii, base.volumes, base.arrangement, base.spacing
    )
    pairs = find_pairs(particles, 5.0, [PAPER_CRACK @ rot.T])
    load = rot @ np.array([0.0, displacement])
    sets = [
        DirichletSet("bottom", bottom, (0, 1), (0.0, 0.0)),
        DirichletSet("top", top, (0, 1), (float(load[0]), float(load[1]))),
    ]
    return build_model(particles, pairs, law_of(cal), sets)


# -- analytical references ------------------------------------------------------------
def kirsch_displacement(points: Array, radius: float, stress: float, E: float, nu: float) -> Array:
    """Kirsch's plane-stress displacement [n, 2] (mm) around a hole at the origin.

    Infinite plate, remote uniaxial stress ``stress`` (MPa) along x, hole of
    ``radius`` (mm); rigid-body modes fixed by symmetry.
    """
    mu = E / (2.0 * (1.0 + nu))
    kappa = (3.0 - nu) / (1.0 + nu)
    r = np.hypot(points[:, 0], points[:, 1])
    th = np.arctan2(points[:, 1], points[:, 0])
    q = radius / r
    f = stress * radius / (8.0 * mu)
    ux = f * (
        (kappa + 1.0) * np.cos(th) / q
        + 2.0 * q * ((1.0 + kappa) * np.cos(th) + np.cos(3 * th))
        - 2.0 * q**3 * np.cos(3 * th)
    )
    uy = f * (
        (kappa - 3.0) * np.sin(th) / q
        + 2.0 * q * ((1.0 - kappa) * np.sin(th) + np.sin(3 * th))
        - 2.0 * q**3 * np.sin(3 * th)
    )
    return np.stack([ux, uy], axis=1)


def tada_sent(alpha: float | Array) -> Array:
    """Tada's geometry factor ``F(a/W)`` of a single-edge-cracked strip in uniform tension.

    ``K_I = sigma sqrt(pi a) F``; accurate to 0.5 % for any ``a/W`` (Tada, Paris &
    Irwin, The Stress Analysis of Cracks Handbook), for ends free to rotate.
    """
    x = np.asarray(alpha, dtype=float)
    b = np.pi * x / 2.0
    return np.sqrt(np.tan(b) / b) * (0.752 + 2.02 * x + 0.37 * (1.0 - np.sin(b)) ** 3) / np.cos(b)


def sent_compliance_increase(alpha: float, E: float, thickness: float = 1.0) -> float:
    """LEFM compliance added by an edge crack ``a = alpha W`` (mm/N).

    From ``G = K^2 / E = (P^2 / 2t) dC/da`` (plane stress) and
    ``K = P / (W t) sqrt(pi a) F(a/W)``::

        Delta C = 2 pi / (E t) * int_0^alpha x F(x)^2 dx
    """
    integral, _ = quad(lambda x: x * float(tada_sent(x)) ** 2, 0.0, alpha)
    return 2.0 * np.pi / (E * thickness) * integral


# -- cases ------------------------------------------------------------------------------
def _solve(model: Model, load_factor: float = 1.0) -> tuple[State, float]:
    """Small-strain equilibrium: one linear solve with the reference tangent.

    The linear cases run at strains of 1e-8, the small-strain limit of the
    lattice, so the reference tangent (``K0 p p^T`` per bond, from the core's
    assembly) gives the answer; the nonlinear residual left at the solution is
    returned with the state (|r_f| / |f_c|, ~1e-5).  Newton
    is not used here on purpose: its energy line search needs pair energies to
    more digits than they have at such strains (see the report of this case).
    """
    st = initial_state(model)
    lay = model.layout
    blocks = pair_blocks(pair_response(model, st.u, st.intact))
    K = TangentPattern(model).assemble(blocks)
    v = np.zeros(model.n_dofs)
    v[lay.prescribed] = model.prescribed_displacement(load_factor)
    rhs = -apply_blocks(model, blocks, v)[lay.free]
    v[lay.free] = make_linear_solver("cholmod")(K, rhs)
    st.u = v.reshape(-1, model.dim)
    st.load_factor = float(load_factor)
    resp = pair_response(model, st.u, st.intact)
    f = internal_force(model, resp)
    st.response = resp
    st.internal_force = f
    ratio = float(np.linalg.norm(f[lay.free]) / max(np.linalg.norm(f[lay.prescribed]), 1e-300))
    return st, ratio


def _affine_fit(points: Array, u: Array) -> Array:
    """Displacement gradient ``[dim, dim]`` of the least-squares affine fit of ``u`` [k, dim]."""
    A = np.hstack([np.ones((points.shape[0], 1)), points])
    coef, *_ = np.linalg.lstsq(A, u, rcond=None)
    return coef[1:].T  # grad[i, j] = d u_i / d x_j


def uniaxial_case(
    arrangement: str = "square",
    spacing: float = 1.0,
    width: float = 40.0,
    height: float = 80.0,
    strain: float = 1e-8,
) -> dict:
    """E and nu measured in the bulk of a plate pulled in y (rollers top and bottom).

    The default strain is 1e-8: the Lennard-Jones well is only ``~L eps_c`` wide,
    so already at 1e-6 the secant modulus is 0.15 % below the tangent one
    (measured: -0.155 % in tension, +0.163 % in compression at 1e-6; 2e-5 at 1e-8).

    Strain from an affine fit of the displacements of the central region
    (half the width and half the height), stress as the mean virial stress there.
    """
    particles = lattice_box(arrangement, (0.0, 0.0), (width, height), spacing)
    cal = calibrate(E_PAPER, FT_PAPER, arrangement, spacing, 5.0, axis=1)
    x, y = particles.positions.T
    bottom = np.flatnonzero(y < 1e-9)
    top = np.flatnonzero(y > y.max() - 1e-9)
    pin = bottom[np.argmin(np.abs(x[bottom] - x.mean()))]
    sets = [
        DirichletSet("bottom", bottom, (1,), (0.0,)),
        DirichletSet("pin", [pin], (0,), (0.0,)),
        DirichletSet("top", top, (1,), (strain * y.max(),)),
    ]
    model = build_model(particles, find_pairs(particles, 5.0), law_of(cal), sets)
    st, residual_ratio = _solve(model)
    xc, yc = x.mean(), y.mean()
    central = (np.abs(x - xc) <= width / 4.0) & (np.abs(y - yc) <= height / 4.0)
    grad = _affine_fit(particles.positions[central], st.u[central])
    sigma = particle_stress(model, st.response)[central].mean(axis=0)
    eps_xx, eps_yy = grad[0, 0], grad[1, 1]
    E_meas = sigma[1, 1] / eps_yy
    nu_meas = -eps_xx / eps_yy
    return {
        "arrangement": arrangement,
        "spacing": spacing,
        "particles": particles.count,
        "E_target": cal.youngs_modulus,
        "E_measured": float(E_meas),
        "E_error": float(E_meas / cal.youngs_modulus - 1.0),
        "nu_lattice": cal.poisson_ratio,
        "nu_measured": float(nu_meas),
        "nu_error": float(nu_meas / cal.poisson_ratio - 1.0),
        "sxx_over_syy": float(sigma[0, 0] / sigma[1, 1]),
        "residual_ratio": residual_ratio,
    }


def hole_case(
    spacing: float = 1.0,
    radius: float = 10.0,
    half_size: float = 40.0,
    arrangement: str = "triangular",
    strain: float = 1e-8,
) -> dict:
    """Plate with a circular hole under remote x tension, Kirsch displacements on the outside.

    The triangular lattice is isotropic (nu = 1/3), as Kirsch's solution assumes.
    Every particle within one horizon (``2.5 spacing``) of the outer boundary is
    prescribed the exact Kirsch displacement, so the plate behaves as a window
    of the infinite one and the only differences are the lattice's own.

    Measured: the virial ``sigma_xx`` of the edge particles at the top and
    bottom of the hole (theta = +-90 deg) over the remote stress (``scf_edge``;
    Kirsch: 3), its largest value within two spacings of the edge (``scf_max``),
    the bulk profile along the x = 0 line (``r >= R + 2.5 spacings``) fitted by
    Kirsch's form ``1 + c1 (R/r)^2 + c2 (R/r)^4`` and evaluated at ``r = R``
    (``scf_fit``), and the displacement error relative to Kirsch for
    ``r >= 1.5 R`` (``u_error``: of the field; ``u_error_perturbation``: of the
    part the hole adds to the uniform field).
    """
    cal = calibrate(E_PAPER, FT_PAPER, arrangement, spacing, 5.0, axis=0)
    E, nu = cal.youngs_modulus, cal.poisson_ratio
    stress = strain * E
    box = lattice_box(arrangement, (-half_size, -half_size), (half_size, half_size), spacing)
    centre = box.positions.mean(axis=0)
    shifted = Particles(
        box.positions - centre, box.radii, box.volumes, box.arrangement, box.spacing
    )
    particles = shifted.subset(~inside_circle(shifted.positions, (0.0, 0.0), radius))
    X = particles.positions
    cut = 5.0 * spacing / 2.0
    reach = np.abs(X).max(axis=0)
    outer = np.flatnonzero(np.any(np.abs(X) > reach - cut - 1e-9, axis=1))
    uK = kirsch_displacement(X, radius, stress, E, nu)
    sets = per_particle_sets("k", outer, uK[outer])
    model = build_model(particles, find_pairs(particles, 5.0), law_of(cal), sets)
    st, _ = _solve(model)
    sig = particle_stress(model, st.response)[:, 0, 0] / stress
    r = np.hypot(X[:, 0], X[:, 1])
    first_ring = r < radius + 0.9 * spacing
    # the edge particles nearest theta = +-90 deg
    top_p = np.flatnonzero(first_ring & (X[:, 1] > 0))
    bot_p = np.flatnonzero(first_ring & (X[:, 1] < 0))
    edge = [top_p[np.argmin(np.abs(X[top_p, 0]))], bot_p[np.argmin(np.abs(X[bot_p, 0]))]]
    near = r < radius + 2.0 * spacing
    # Kirsch's form along theta = 90 deg with the remote value fixed at 1 (the outer
    # layer imposes it exactly): sigma/sigma_inf = 1 + c1 (R/r)^2 + c2 (R/r)^4
    line = (np.abs(X[:, 0]) <= 0.5 * spacing + 1e-9) & (r >= radius + cut) & (r <= 2.5 * radius)
    q = (radius / r[line]) ** 2
    coef, *_ = np.linalg.lstsq(np.stack([q, q * q], axis=1), sig[line] - 1.0, rcond=None)
    free = np.ones(particles.count, dtype=bool)
    free[outer] = False
    far = free & (r >= 1.5 * radius)
    diff = st.u[far] - uK[far]
    uniform = np.stack([stress / E * X[far, 0], -nu * stress / E * X[far, 1]], axis=1)
    return {
        "spacing": spacing,
        "radius_over_spacing": radius / spacing,
        "particles": particles.count,
        "scf_edge": float(np.mean(sig[edge])),
        "scf_max": float(sig[near].max()),
        "scf_fit": float(1.0 + coef.sum()),
        "u_error": float(np.linalg.norm(diff) / np.linalg.norm(uK[far])),
        "u_error_perturbation": float(np.linalg.norm(diff) / np.linalg.norm(uK[far] - uniform)),
    }


def sent_case(
    alphas: tuple[float, ...] = (0.2, 0.3, 0.4, 0.5),
    spacing: float = 1.0,
    width: float = 40.0,
    height_ratio: float = 3.0,
    strain: float = 1e-8,
) -> dict:
    """Single-edge-cracked tension plate: stiffness ratio P/P0 against LEFM.

    End conditions: the top and bottom rows are rigid, free to slide in x and
    free to rotate (zero resultant moment about the mid-width), which by
    Saint-Venant matches Tada's uniform-tension strip for ``H/W >= 3``.  The
    runs are linear (strain 1e-8, contact off so crack faces never touch), so
    the free-rotation response is the superposition of a pure stretch and a
    pure end rotation with the rotation that cancels the moment.

    The continuum plate is the union of the particle cells: width
    ``W_c = (columns) x spacing``, crack length ``a`` from the cell edge to the
    middle between the last cut and the first intact column.  ``P0`` is the
    same lattice without the crack, so lattice surface layers cancel.
    """
    cal = calibrate(E_PAPER, FT_PAPER, "square", spacing, 5.0, axis=1)
    # gauge length (between the loaded rows) at least height_ratio x the cell width
    height = np.ceil(height_ratio * (width + spacing) / spacing) * spacing
    particles = lattice_box("square", (0.0, 0.0), (width, height), spacing)
    x, y = particles.positions.T
    Wc = (np.unique(np.round(x / spacing)).size) * spacing
    xc = x.mean()
    bottom = np.flatnonzero(y < 1e-9)
    top = np.flatnonzero(y > y.max() - 1e-9)
    pin = top[np.argmin(np.abs(x[top] - xc))]
    gauge = y.max() - y.min()
    y_crack = (np.floor(y.mean() / spacing) + 0.5) * spacing

    def stiffness(cracks) -> float:
        pairs = find_pairs(particles, 5.0, cracks)
        results = []
        for stretch, rot in ((strain * gauge, 0.0), (0.0, strain * gauge / width)):
            vt = stretch / 2.0 + rot * (x[top] - xc)
            vb = -(stretch / 2.0 + rot * (x[bottom] - xc))
            sets = per_particle_sets("t", top, vt[:, None]) + per_particle_sets(
                "b", bottom, vb[:, None]
            )
            # components (1,) only: rows slide freely in x; one pin stops translation
            sets = [replace(s, components=(1,)) for s in sets]
            sets.append(DirichletSet("pin", np.array([pin]), (0,), (0.0,)))
            model = build_model(particles, pairs, law_of(cal), sets, contact=False)
            st, _ = _solve(model)
            f = st.internal_force.reshape(-1, 2)
            P = f[top, 1].sum()
            M = (f[top, 1] * (x[top] - xc)).sum()
            results.append((stretch, rot, P, M))
        (d1, _, P1, M1), (_, t2, P2, M2) = results
        # P = d p1 + th p2, M = d m1 + th m2, M = 0  =>  k = p1 - p2 m1 / m2
        p1, m1, p2, m2 = P1 / d1, M1 / d1, P2 / t2, M2 / t2
        return p1 - p2 * m1 / m2

    k0 = stiffness(None)
    rows = []
    for alpha in alphas:
        # tip midway between columns, just short of the crossing points of diagonal bonds
        k_cols = int(np.round(alpha * Wc / spacing)) - 1
        x_tip = (k_cols + 0.5) * spacing - 1e-6 * spacing
        a_c = (k_cols + 1) * spacing
        crack = np.array([[-spacing, y_crack], [x_tip, y_crack]])
        k = stiffness([crack])
        alpha_c = a_c / Wc
        dC = sent_compliance_increase(alpha_c, cal.youngs_modulus)
        lefm = (1.0 / k0) / (1.0 / k0 + dC)
        rows.append(
            {
                "a_over_W": float(alpha_c),
                "P_over_P0": float(k / k0),
                "lefm": float(lefm),
                "error": float((k / k0) / lefm - 1.0),
            }
        )
    return {
        "spacing": spacing,
        "width": float(Wc),
        "height_over_width": float(gauge / Wc),
        "rows": rows,
    }


def rotation_case(spacing: float = 2.0, steps: int = 24, displacement: float = 0.012) -> dict:
    """The paper's plate and the same plate rotated by 30 degrees: reaction magnitudes.

    Runs the full nonlinear loop with bond breaking; returns the largest
    relative difference of the top reaction magnitude over the steps.
    """
    lams = np.linspace(0.0, 1.0, steps + 1)[1:]
    frac = FractureOptions(max_rounds=200)
    out = []
    for deg in (0.0, 30.0):
        model = paper_plate(spacing, displacement=displacement, rotation_deg=deg)
        runner = LoadHistoryRunner(model, lams, "cholmod", TIGHT, frac)
        out.append([(np.hypot(*r.reactions["top"]), r.broken_bonds) for r in runner.run()])
    n = min(len(out[0]), len(out[1]))
    a = np.array([o[0] for o in out[0][:n]])
    b = np.array([o[0] for o in out[1][:n]])
    peak = float(a.max())
    return {
        "spacing": spacing,
        "steps": n,
        "peak_reaction": peak,
        "max_relative_difference": float(np.max(np.abs(a - b)) / peak),
        "same_broken_bonds": bool([o[1] for o in out[0][:n]] == [o[1] for o in out[1][:n]]),
        "broken_bonds": int(out[0][n - 1][1]),
    }


def energy_case(spacing: float = 2.0, steps: int = 400, displacement: float = 0.02) -> dict:
    """Energy closure ``W_ext = E + D + released`` of the paper's plate, every step.

    Reported: the largest closure gap relative to the external work (over the
    steps with ``W_ext`` above 1 % of its final value), and the final
    dissipated and released energies relative to ``W_ext``.
    """
    model = paper_plate(spacing, displacement=displacement)
    lams = np.linspace(0.0, 1.0, steps + 1)[1:]
    runner = LoadHistoryRunner(model, lams, "cholmod", TIGHT, FractureOptions(max_rounds=5000))
    recs = runner.run()
    W = np.array([r.external_work for r in recs])
    gap = W - np.array([r.energy + r.dissipated + r.released for r in recs])
    ok = W > 0.01 * W[-1]
    last = recs[-1]
    return {
        "spacing": spacing,
        "steps": len(recs),
        "external_work": float(W[-1]),
        "max_closure_error": float(np.max(np.abs(gap[ok]) / W[ok])),
        "final_closure_error": float(abs(gap[-1]) / W[-1]),
        "stored": float(last.energy),
        "dissipated": float(last.dissipated),
        "released": float(last.released),
        "released_over_work": float(last.released / W[-1]),
        "released_over_dissipated": float(last.released / last.dissipated)
        if last.dissipated
        else 0.0,
        "broken_bonds": int(last.broken_bonds),
        "stopped": runner.stopped_reason,
    }


def peak_load(model: Model, displacement_step: float, max_displacement: float) -> float:
    """Largest top reaction (N) of a run in steps of ``displacement_step`` (mm).

    The run stops once the reaction has fallen below half the peak, or when a
    single step needs more than 40 removal rounds (the unstable cascade after
    the peak), so only the pre-peak and peak steps are paid for.
    """
    n = int(round(max_displacement / displacement_step))
    top_value = max(abs(v) for s in model.constraints for v in s.values)
    lams = np.arange(1, n + 1) * displacement_step / top_value
    # no cutbacks: a step whose removal cascade outlasts 40 rounds ends the run
    runner = LoadHistoryRunner(
        model,
        lams,
        "cholmod",
        None,
        FractureOptions(max_rounds=40),
        SteppingOptions(max_cutbacks=0),
    )
    peak = 0.0
    for rec, _ in runner.steps():
        peak = max(peak, rec.reaction)
        if rec.reaction < 0.5 * peak:
            break
    return peak


def mesh_case(
    spacings: tuple[float, ...] = (2.0, 4.0 / 3.0, 1.0),
    displacement_step: float = 2e-4,
    max_displacement: float = 0.02,
    reference_spacing: float = 1.0,
) -> dict:
    """Peak load of the paper's plate over spacings, for two calibrations.

    ``ft``: f_t = 5 MPa at every spacing (the paper's choice); G_c then scales
    with the spacing.  ``Gc``: G_c fixed at the value f_t = 5 MPa implies at
    ``reference_spacing``; f_t then scales as ``spacing^-1/2``.
    """
    ref_cal = calibrate(E_PAPER, FT_PAPER, "square", reference_spacing, 5.0, axis=1)
    ref = fracture_properties(ref_cal, axis=1)
    rows = []
    for a in spacings:
        cal_ft = calibrate(E_PAPER, FT_PAPER, "square", a, 5.0, axis=1)
        cal_gc = calibrate_fracture_energy(E_PAPER, ref.fracture_energy, "square", a, 5.0, axis=1)
        rows.append(
            {
                "spacing": float(a),
                "particles": paper_plate(a, cal_ft).particles.count,
                "peak_ft": peak_load(paper_plate(a, cal_ft), displacement_step, max_displacement),
                "Gc_of_ft": fracture_properties(cal_ft, axis=1).fracture_energy,
                "peak_Gc": peak_load(paper_plate(a, cal_gc), displacement_step, max_displacement),
                "ft_of_Gc": cal_gc.tensile_strength,
            }
        )
    return {"reference_Gc": ref.fracture_energy, "rows": rows}


def wave_case(
    arrangement: str = "square",
    spacing: float = 1.0,
    periods: int = 100,
    density: float = 2.4e-9,
) -> dict:
    """Longitudinal wave speed of a lattice, periodic in x and y, against sqrt(C11/rho).

    A standing plane wave ``u_x = A sin(k x)`` (k = 2 pi / L, strain amplitude
    1e-6) is an exact normal mode of the periodic lattice; its frequency comes
    from the first zero of the modal amplitude (a quarter period, linearly
    interpolated between steps) and ``c = omega / k``.  ``C11 = C_xxxx`` is the
    modulus of a plane wave in the unbounded lattice; ``sqrt(E/rho)`` (thin bar)
    is reported for contrast.
    """
    cal = calibrate(E_PAPER, FT_PAPER, arrangement, spacing, 5.0)
    rows = 6 if arrangement == "square" else 8
    model, box = periodic_lattice_model(arrangement, (periods, rows), spacing, law_of(cal))
    el = lattice_elasticity(arrangement, spacing, 5.0, cal.K0)
    c_ref = float(np.sqrt(el.constrained_moduli[0] / density))
    k = 2.0 * np.pi / box[0]
    X = model.particles.positions[:, 0]
    st = initial_state(model)
    mode = np.sin(k * X)
    st.u[:, 0] = 1e-6 / k * mode
    dt = stable_time_step(model, st.u, st.intact, dof_masses(model, density), 0.5)
    n = int(0.35 * 2.0 * np.pi / (c_ref * k) / dt) + 2
    amp = [1.0]
    opts = DynamicsOptions(density=density, break_bonds=False)
    cur, vel = st, None
    for _ in range(n):  # one step at a time to sample the modal amplitude
        res = integrate(model, cur, dt, 1, options=opts, velocity=vel)
        cur, vel = res.state, res.velocity
        amp.append(float(np.dot(cur.u[:, 0], mode) / np.dot(st.u[:, 0], mode)))
    amp_a = np.array(amp)
    z = int(np.flatnonzero((amp_a[:-1] > 0) & (amp_a[1:] <= 0))[0])
    t_zero = dt * (z + amp_a[z] / (amp_a[z] - amp_a[z + 1]))
    c = float(np.pi / 2.0 / t_zero / k)
    return {
        "arrangement": arrangement,
        "wavelength_over_spacing": float(box[0] / spacing),
        "c_measured": c,
        "c_C11": c_ref,
        "c_E": float(np.sqrt(el.youngs_moduli[0] / density)),
        "error": c / c_ref - 1.0,
        "dt": float(dt),
    }


def relaxation_case(spacing: float = 2.0, displacement: float = 0.004) -> dict:
    """Dynamic relaxation against Newton on the paper's plate (21 x 31 at spacing 2).

    The load (top displacement 0.004 mm) is below the first bond failure.
    """
    model = paper_plate(spacing, displacement=displacement)
    st0 = initial_state(model)
    rep = EquilibriumSolver(model, "cholmod", TIGHT).solve(st0, 1.0)
    if not rep.converged:
        raise RuntimeError(f"Newton did not converge: {rep.reason}")
    newton = rep.state
    t0 = time.perf_counter()
    dr, info = relax(model, st0, 1.0, tol=1e-11)
    elapsed = time.perf_counter() - t0
    s = newton.response.s / model.constants.s_d
    return {
        "particles": model.particles.count,
        "converged": info.converged,
        "steps": info.steps,
        "peaks": info.peaks,
        "max_stretch_ratio": float(np.max(np.where(newton.intact, s, 0.0))),
        "relative_difference": float(np.linalg.norm(dr.u - newton.u) / np.linalg.norm(newton.u)),
        "seconds": elapsed,
    }


def relaxation_history_case(
    spacing: float = 4.0, displacement: float = 0.0135, steps: int = 9
) -> dict:
    """The load history with bond breaking, Newton against dynamic relaxation.

    The same :class:`~pldem.loading.LoadHistoryRunner` with
    :class:`~pldem.dynamics.RelaxationSolver` in place of Newton: same steps,
    same breaking rule, same records.
    """
    model = paper_plate(spacing, displacement=displacement)
    lams = np.linspace(0.0, 1.0, steps + 1)[1:]
    frac = FractureOptions(max_rounds=200)
    newton = LoadHistoryRunner(model, lams, "cholmod", TIGHT, frac).run()
    solver = RelaxationSolver(model, RelaxOptions(rtol=1e-11))
    dr = LoadHistoryRunner(model, lams, fracture=frac, equilibrium=solver).run()
    n = min(len(newton), len(dr))
    a = np.array([r.reaction for r in newton[:n]])
    b = np.array([r.reaction for r in dr[:n]])
    return {
        "spacing": spacing,
        "particles": model.particles.count,
        "steps": n,
        "complete": len(newton) == len(dr) == steps,
        "broken_bonds": int(newton[n - 1].broken_bonds),
        "same_broken_bonds": [r.broken_bonds for r in newton[:n]]
        == [r.broken_bonds for r in dr[:n]],
        "max_reaction_difference": float(np.max(np.abs(a - b)) / np.max(np.abs(a))),
        "relaxation_steps": int(solver.total_iterations),
    }


def dynamic_pull_case(
    spacing: float = 4.0, displacement: float = 0.02, transits: float = 40.0, safety: float = 0.5
) -> dict:
    """Explicit dynamics of the paper's plate pulled apart in ``transits`` wave transit times.

    Viscous damping ``c = 0.5 / t_transit``; reports the energy balance
    ``W_ext = E + K + D_bonds + D_damping`` and the peak reaction against the
    quasi-static one (same steps of load factor).
    """
    density = CONCRETE_DENSITY
    model = paper_plate(spacing, displacement=displacement)
    st = initial_state(model)
    el = lattice_elasticity("square", spacing, 5.0, model.law.K0)
    transit = 60.0 / float(np.sqrt(el.constrained_moduli[1] / density))
    dt = stable_time_step(model, st.u, st.intact, dof_masses(model, density), safety)
    n = int(transits * transit / dt)
    opts = DynamicsOptions(density=density, viscous_damping=0.5 / transit, record_every=10)
    res = integrate(model, st, dt, n, load=1.0 / (n * dt), options=opts)
    last = res.records[-1]
    balance = last.energy + last.kinetic + last.dissipated + last.damped
    static = peak_load(model, displacement / 100.0, displacement)
    return {
        "spacing": spacing,
        "steps": n,
        "dt": float(dt),
        "transit_time": float(transit),
        "broken_bonds": int(last.broken_bonds),
        "energy_balance_error": float(balance / last.external_work - 1.0),
        "dissipated_over_work": float(last.dissipated / last.external_work),
        "damped_over_work": float(last.damped / last.external_work),
        "peak_dynamic": float(max(r.reaction for r in res.records)),
        "peak_static": float(static),
    }


# -- report -------------------------------------------------------------------------------
QUICK = {
    "uniaxial": {"spacing": 2.0, "width": 40.0, "height": 80.0},
    "hole": [{"spacing": 2.0}, {"spacing": 1.0}],
    "sent": {"spacing": 2.0, "width": 40.0},
    "rotation": {"spacing": 2.0, "steps": 24, "displacement": 0.012},
    "energy": {"spacing": 2.0, "steps": 60, "displacement": 0.012},
    "mesh": {"spacings": (4.0, 2.0), "displacement_step": 5e-4},
}
FULL = {
    "uniaxial": {"spacing": 1.0, "width": 40.0, "height": 80.0},
    "hole": [{"spacing": 2.0}, {"spacing": 1.0}, {"spacing": 0.5}, {"spacing": 0.25}],
    "sent": {"spacing": 0.5, "width": 40.0},
    "rotation": {"spacing": 2.0, "steps": 40, "displacement": 0.02},
    "energy": {"spacing": 2.0, "steps": 400, "displacement": 0.02},
    "mesh": {"spacings": (2.0, 4.0 / 3.0, 1.0, 0.8, 2.0 / 3.0), "displacement_step": 2e-4},
}


def run_all(quick: bool = False, log=print) -> dict:
    """Run every case with the quick or full settings; returns ``{case: result}``."""
    cfg = QUICK if quick else FULL
    out: dict = {}

    def timed(name, fn):
        t0 = time.perf_counter()
        out[name] = fn()
        log(f"{name}: {time.perf_counter() - t0:.1f} s")

    timed(
        "uniaxial",
        lambda: [uniaxial_case(arr, **cfg["uniaxial"]) for arr in ("square", "triangular")],
    )
    timed("hole", lambda: [hole_case(**kw) for kw in cfg["hole"]])
    timed("sent", lambda: sent_case(**cfg["sent"]))
    timed("rotation", lambda: rotation_case(**cfg["rotation"]))
    timed("energy", lambda: energy_case(**cfg["energy"]))
    timed("wave", lambda: [wave_case(arr) for arr in ("square", "triangular")])
    timed("relaxation", relaxation_case)
    timed("relaxation_history", relaxation_history_case)
    timed("dynamic_pull", dynamic_pull_case)
    timed("mesh", lambda: mesh_case(**cfg["mesh"]))
    timed("calibration", calibration_table)
    return out


def calibration_table() -> list[dict]:
    """Lattice constants of every shipped arrangement at horizon 5 (E = 2e4 MPa, f_t = 5 MPa)."""
    rows = []
    for arr in ("square", "triangular", "simple_cubic", "fcc"):
        cal = calibrate(E_PAPER, FT_PAPER, arr, 1.0, 5.0)
        fp = fracture_properties(cal)
        rows.append(
            {
                "arrangement": arr,
                "neighbours": cal.bonds_per_particle,
                "nu": cal.poisson_ratio,
                "zener": cal.anisotropy,
                "K0": cal.K0,
                "critical_strain": cal.critical_strain,
                "Gc": fp.fracture_energy,
                "l_ch_over_spacing": fp.characteristic_length,
            }
        )
    return rows


class _Cells(string.Formatter):
    """``str.format`` with one more spec, ``pct``: a fraction as a signed percentage."""

    def format_field(self, value, format_spec: str) -> str:
        if format_spec == "pct":
            return f"{100.0 * value:+.3f} %"
        return super().format_field(value, format_spec)


def _table(rows: list[dict], header: str, row: str) -> str:
    """A Markdown table: ``header`` the column names and ``row`` a row's format, `` | `` apart.

    ``row`` is a :meth:`str.format` string of the keys of each of ``rows`` (``{key:.4g}``;
    ``{key:pct}``: the fraction in per cent).
    """
    names = header.split(" | ")
    lines = ["| " + header + " |", "|" + "|".join("---" for _ in names) + "|"]
    lines += ["| " + _Cells().vformat(row, (), r) + " |" for r in rows]
    return "\n".join(lines)


def plot_mesh(result: dict, path: Path) -> None:
    """Peak load against spacing for both calibrations (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = result["rows"]
    a = [r["spacing"] for r in rows]
    fig, ax = plt.subplots(figsize=(5.0, 3.6))
    ax.plot(a, [r["peak_ft"] for r in rows], "o-", label="calibrated to $f_t$ = 5 MPa")
    ax.plot(
        a,
        [r["peak_Gc"] for r in rows],
        "s-",
        label=f"calibrated to $G_c$ = {result['reference_Gc']:.4g} N/mm",
    )
    ax.set_xlabel("spacing (mm)")
    ax.set_ylabel("peak reaction (N)")
    ax.set_xlim(0, max(a) * 1.1)
    ax.set_title("Paper's cracked plate: peak load vs spacing")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def render(results: dict, quick: bool, image: str | None) -> str:
    """The Markdown report of :func:`run_all` results."""
    g = f"{{:.{4}g}}".format
    mode = "quick (coarse)" if quick else "full"
    mesh_step = (QUICK if quick else FULL)["mesh"]["displacement_step"]
    energy = results["energy"]
    out = [
        "# Verification",
        "",
        "<!-- GENERATED by `python scripts/verification.py --write docs/verification.md`; "
        "do not edit by hand. -->",
        "",
        f"Settings: {mode}. Units mm, N, MPa, s. Material of the paper: E = 2e4 MPa, "
        "f_t = 5 MPa, n = 2, horizon 5 mean radii (2.5 spacings). Linear cases use strains "
        "of 1e-8: the Lennard-Jones well is only ~L eps_c wide, and at 1e-6 the secant "
        "modulus is already 0.15 % below the tangent one (-0.155 % in tension, +0.163 % in "
        "compression, measured on the uniaxial plate). They are solved by one linear solve "
        "with the core's reference tangent (the small-strain limit; the nonlinear residual "
        "left is ~1e-5 of the reactions). "
        "Every number below is computed by `scripts/verification.py`; "
        "`tests/test_verification.py` asserts the same quantities on the quick settings.",
        "",
        "## Lattice constants (calibration)",
        "",
        "Central pair forces fix the Poisson ratio (Cauchy relations): it is a property of the "
        "lattice and horizon. The triangular lattice is isotropic (nu = 1/3 exactly, plane "
        "stress); square, simple cubic and fcc are cubic (Zener ratio != 1) and nu is along an "
        "axis. `pldem calibrate --nu` warns when the requested value differs.",
        "",
        _table(
            results["calibration"],
            "lattice | neighbours | nu | Zener | K0 (N/mm) | bond strain | G_c (N/mm) | l_ch (mm)",
            "{arrangement} | {neighbours} | {nu:.4g} | {zener:.4g} | {K0:.4g} | "
            "{critical_strain:.4g} | {Gc:.4g} | {l_ch_over_spacing:.4g}",
        ),
        "",
        "(spacing 1 mm; G_c and l_ch are proportional to the spacing at fixed f_t.)",
        "",
        "### Fracture energy of the lattice",
        "",
        "A bond of length L breaks at s = s_d (Eq. 13) holding Phi(s_d) - Phi(R) = "
        "D (1 - (R/s_d)^n)^2 = K0 R^2 / (2 (2n+1)^2), with R = L eps_c / (s_d/R - 1); that is "
        "the energy the runner books as `dissipated` (the softening branch past s_d is never "
        "travelled, and the contact law is inactive in tension). A plane of normal N is crossed "
        "per unit area by |d.N|/V bonds of each offset d (V: volume per site, area x thickness "
        "in 2D), so G_c = sum_b |d_b.N| w(L_b) / (2V), independent of the plane's position and "
        "of the thickness. Since w is proportional to (L eps_c)^2 and eps_c is fixed by f_t, "
        "G_c is proportional to the spacing: l_ch = E G_c / f_t^2 is a fixed number of "
        "spacings (5.4 for the square lattice at horizon 5). `calibrate_fracture_energy` "
        "inverts this (G_c -> eps_c -> implied f_t); `fracture_properties` reports G_c, "
        "K_Ic = sqrt(E G_c) and l_ch for any calibration.",
        "",
        "## Uniaxial plate: E and nu in the bulk",
        "",
        "Plate 40 x 80 mm pulled in y (rollers at both ends, one pin), strain 1e-8. Strain from "
        "an affine fit of the displacements of the central quarter, stress as the mean virial "
        "stress there.",
        "",
        _table(
            results["uniaxial"],
            "lattice | spacing | particles | E measured | E error | nu lattice | nu measured | "
            "nu error | sxx/syy",
            "{arrangement} | {spacing:.4g} | {particles} | {E_measured:.6g} | {E_error:pct} | "
            "{nu_lattice:.4g} | {nu_measured:.5f} | {nu_error:pct} | {sxx_over_syy:.2e}",
        ),
        "",
        "## Plate with a circular hole (Kirsch)",
        "",
        "Triangular lattice (isotropic), hole radius R = 10 mm in an 80 x 80 mm window whose "
        "outer layer (one horizon thick) is prescribed Kirsch's plane-stress displacement for "
        "a remote stress along x. `SCF edge`: virial sigma_xx of the edge particles at "
        "theta = +-90 deg over the remote stress; `SCF max`: the largest within two spacings "
        "of the edge; `SCF fit`: Kirsch's form 1 + c1 (R/r)^2 + c2 (R/r)^4 fitted to the bulk "
        "particles (r >= R + 2.5 spacings) on the x = 0 line and evaluated at r = R. Kirsch: "
        "3. Displacement errors for r >= 1.5 R (free particles), relative to the Kirsch field "
        "and to the part of it the hole adds.",
        "",
        _table(
            results["hole"],
            "spacing | R/spacing | particles | SCF edge | SCF max | SCF fit | u error | "
            "u error (hole part)",
            "{spacing:.4g} | {radius_over_spacing:.4g} | {particles} | {scf_edge:.3f} | "
            "{scf_max:.3f} | {scf_fit:.3f} | {u_error:pct} | {u_error_perturbation:pct}",
        ),
        "",
        "The virial stress of a surface particle divides the forces of a half-empty "
        "neighbourhood by a full cell volume, so the edge value sits below the continuum "
        "3; the bulk profile extrapolated to the edge is the continuum-comparable number.",
        "",
        "## Single-edge-cracked tension plate (SENT)",
        "",
        f"Square lattice, spacing {g(results['sent']['spacing'])} mm, W = "
        f"{g(results['sent']['width'])} mm, H/W = {g(results['sent']['height_over_width'])}. "
        "Ends: rigid rows, free to slide in x and **free to rotate** (zero end moment, built "
        "by superposing a stretch and an end rotation in the linear range), i.e. Tada's "
        "uniform-tension strip by Saint-Venant. LEFM: C = C0 + 2 pi/(E t) int_0^(a/W) "
        "x F(x)^2 dx with Tada's F(a/W) = sqrt(tan(b)/b) [0.752 + 2.02 a/W + "
        "0.37 (1 - sin b)^3] / cos b, b = pi a / 2W; P/P0 = C0 / C under fixed "
        "displacement, C0 the lattice's own uncracked compliance.",
        "",
        _table(
            results["sent"]["rows"],
            "a/W | P/P0 lattice | P/P0 LEFM | error",
            "{a_over_W:.3f} | {P_over_P0:.4f} | {lefm:.4f} | {error:pct}",
        ),
        "",
        "## Rigid-body invariance",
        "",
        f"The paper's plate (spacing {g(results['rotation']['spacing'])} mm) and the same plate "
        f"rotated by 30 deg, {results['rotation']['steps']} steps of the full nonlinear loop "
        f"with bond breaking ({results['rotation']['broken_bonds']} bonds broken): largest "
        "relative difference of the top reaction magnitude "
        f"{results['rotation']['max_relative_difference']:.2e}; same broken-bond counts at "
        f"every step: {results['rotation']['same_broken_bonds']}.",
        "",
        "## Energy balance",
        "",
        "External work (trapezoidal rule on the prescribed DOFs) = stored energy + dissipated "
        "(bond energies at removal) + released (the drop of stored energy beyond the removed "
        "bonds' own when the body re-equilibrates at fixed load: in a dynamic run, kinetic "
        "energy that damping would take).",
        "",
        _table(
            [{**energy, "dissipated_over_work": energy["dissipated"] / energy["external_work"]}],
            "spacing | steps | W_ext (N mm) | max closure error | final closure error | "
            "dissipated/W | released/W | released/dissipated | broken bonds",
            "{spacing:.4g} | {steps} | {external_work:.4g} | {max_closure_error:.2e} | "
            "{final_closure_error:.2e} | {dissipated_over_work:.4g} | {released_over_work:.4g} | "
            "{released_over_dissipated:.4g} | {broken_bonds}",
        ),
        "",
        "## Explicit dynamics",
        "",
        "Standing plane wave in a lattice periodic in x and y (wavelength 100 spacings, strain "
        "amplitude 1e-6, density 2.4e-9 t/mm^3 = 2400 kg/m^3), velocity Verlet at half the "
        "Gershgorin-stable step. A plane longitudinal wave in the unbounded lattice travels at "
        "sqrt(C11/rho); the thin-bar speed sqrt(E/rho) is shown for contrast.",
        "",
        _table(
            results["wave"],
            "lattice | c measured (mm/s) | sqrt(C11/rho) | error | sqrt(E/rho)",
            "{arrangement} | {c_measured:.6g} | {c_C11:.6g} | {error:pct} | {c_E:.6g}",
        ),
        "",
        "Dynamic relaxation (kinetic damping, fictitious Gershgorin masses) against Newton on "
        f"the paper's plate at spacing 2 ({results['relaxation']['particles']} particles), top "
        "displacement 0.004 mm (largest bond stretch s/s_d = "
        f"{results['relaxation']['max_stretch_ratio']:.3f}, no bond breaks): "
        f"{results['relaxation']['steps']} steps, {results['relaxation']['peaks']} kinetic "
        f"energy peaks, relative displacement difference "
        f"{results['relaxation']['relative_difference']:.2e}.",
        "",
        _relaxation_history_text(results["relaxation_history"]),
        "",
        _dynamic_pull_text(results["dynamic_pull"]),
        "",
        "## Mesh convergence of the paper's plate",
        "",
        "Peak top reaction of the paper's plate (40 x 60 mm, inclined edge crack, bottom "
        "fixed), top displacement in steps of "
        f"{g(mesh_step)}"
        " mm. Calibrated to f_t = 5 MPa at every spacing (the paper) and to the fixed G_c = "
        f"{results['mesh']['reference_Gc']:.4g} N/mm (the value f_t = 5 MPa implies at "
        "spacing 1).",
        "",
        _table(
            results["mesh"]["rows"],
            "spacing | particles | peak (f_t) | G_c implied | peak (G_c) | f_t implied",
            "{spacing:.4g} | {particles} | {peak_ft:.4g} | {Gc_of_ft:.4g} | {peak_Gc:.4g} | "
            "{ft_of_Gc:.4g}",
        ),
        "",
        "With f_t fixed the lattice's G_c, hence its toughness, falls with the spacing "
        "(G_c ~ spacing, K_Ic ~ spacing^1/2): the peak load of the cracked plate falls with "
        "it and has no finite limit. With G_c fixed the peak rises instead, by a decreasing "
        "amount per refinement, but it has not converged over these spacings either: the pair "
        "law has two constants (K0, eps_c) for E and one of f_t, G_c, so "
        "l_ch = E G_c / f_t^2 is a fixed number of spacings (5.4 for the square lattice, "
        "horizon 5, n = 2). Refining at fixed G_c shrinks the process zone with the spacing "
        "and moves the plate towards its LEFM limit (a size effect), which it reaches only "
        "as the spacing goes to zero. A lattice represents a material with both f_t and "
        "G_c only at the spacing l_ch / 5.4 (`pldem calibrate --ft ... --Gc ...` prints "
        "it); the paper's f_t = 5 MPa at spacing 1 mm implies G_c = 6.75 J/m^2.",
    ]
    if image:
        out += ["", f"![peak load vs spacing]({image})"]
    return "\n".join(out) + "\n"


def _relaxation_history_text(r: dict) -> str:
    return (
        "The quasi-static load history with bond breaking, run by the same `LoadHistoryRunner` "
        "with `RelaxationSolver` (dynamic relaxation) in place of Newton: the paper's plate at "
        f"spacing {r['spacing']:g} ({r['particles']} particles), {r['steps']} steps, "
        f"{r['broken_bonds']} bonds broken; same broken-bond counts at every step: "
        f"{r['same_broken_bonds']}; largest reaction difference "
        f"{r['max_reaction_difference']:.1e} of the peak ({r['relaxation_steps']} relaxation "
        "steps in all)."
    )


def _dynamic_pull_text(r: dict) -> str:
    return (
        f"Explicit dynamics: the paper's plate at spacing {r['spacing']:g} pulled to 0.02 mm in "
        f"40 longitudinal wave transits ({r['steps']} steps of {r['dt']:.3g} s, half the "
        "Gershgorin step; viscous damping 0.5 / transit time): "
        f"{r['broken_bonds']} bonds broken, energy balance W = E + K + D_bonds + D_damping "
        f"closes to {100 * r['energy_balance_error']:+.2f} % (first order in dt across bond "
        "removals, where the force jumps within a step), bond dissipation "
        f"{r['dissipated_over_work']:.3f} W, damping {r['damped_over_work']:.3f} W; peak "
        f"reaction {r['peak_dynamic']:.4g} N against the quasi-static {r['peak_static']:.4g} N."
    )


def main(argv: list[str] | None = None) -> int:
    """``python scripts/verification.py [--quick] [--write PATH]``."""
    p = argparse.ArgumentParser(prog="python scripts/verification.py")
    p.add_argument("--quick", action="store_true", help="coarse settings (as the tests)")
    p.add_argument("--write", type=Path, help="write the Markdown report here")
    args = p.parse_args(argv)
    results = run_all(args.quick, log=lambda m: print(m, file=sys.stderr))
    image = None
    if args.write is not None:
        png = args.write.parent / "images" / "mesh_convergence.png"
        plot_mesh(results["mesh"], png)
        image = str(png.relative_to(args.write.parent))
    text = render(results, args.quick, image)
    if args.write is not None:
        args.write.parent.mkdir(parents=True, exist_ok=True)
        args.write.write_text(text)
    else:
        print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
