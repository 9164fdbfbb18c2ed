"""Validation cases (cases/validation/): the coarse variants run to the end of their tests.

What is asserted is what docs/validation.md states for these variants: the load path is
followed to the end, the energy balance closes, the dissipation is G_f times the crack
area that has formed, the crack runs where the experiment's did, and the peaks are the
tabulated ones (the comparison with the measurements, including what misses its target,
is in docs/validation.md).
"""

import sys
from pathlib import Path

import numpy as np
import pytest

from pldem.case import build_setup, load_case

CASES = Path(__file__).parent.parent / "cases" / "validation"
MEASURED = Path("/work/shared/experiments/winkler_l_panel_series_a.csv")


def _run(name):
    setup = build_setup(load_case(CASES / name))
    runner = setup.make_runner()
    hist = runner.run()
    assert not runner.stopped_reason, runner.stopped_reason
    return setup, runner, hist


def _broken_midpoints(setup, state):
    model = setup.model
    x = model.particles.positions
    broken = model.pairs.bonded & ~state.intact
    return 0.5 * (x[model.pairs.i[broken]] + x[model.pairs.j[broken]])


def _bond_dissipation(setup, state):
    """Energy each bond has dissipated [m] (N mm), recomputed from its history: the whole
    work to s_f for a broken bond, W_env(kappa) - psi(kappa) for a softened intact one."""
    from pldem import pair_laws as pl

    model = setup.model
    law, R = model.law, model.constants.R
    kappa = np.maximum(state.max_elongation / R, pl.peak_ratio(law.n) - 1.0)
    s = R * (1.0 + kappa)
    _, _, envelope = pl.cohesive_response(s, R, law.K0, law.n, law.softening, law.tail)
    _, _, stored = pl.cohesive_response(s, R, law.K0, law.n, law.softening, law.tail, kappa * R)
    w_f = pl.work_ratio(law.softening, law.tail, law.n) * pl.peak_work_coefficient(law.n)
    broken = model.pairs.bonded & ~state.intact
    return np.where(broken, w_f * law.K0 * R**2, np.where(state.intact, envelope - stored, 0.0))


def _energy_left(hist):
    W = np.array([h.external_work for h in hist])
    left = np.array([h.external_work - h.energy - h.dissipated - h.released for h in hist])
    return np.abs(left).max() / W[-1]


def test_petersson_beam_coarse():
    setup, runner, hist = _run("petersson_beam_coarse.toml")
    d = -np.array([h.displacement for h in hist])
    F = -np.array([h.reaction for h in hist])
    assert d[-1] == pytest.approx(1.0)  # the whole curve to 1 mm
    assert _energy_left(hist) < 5e-4
    k = int(np.argmax(F))
    assert F[k] == pytest.approx(1049.0, rel=0.01) and d[k] == pytest.approx(0.40, abs=0.011)
    assert F[-1] < 0.25 * F[k]  # well into the softening branch
    # the crack grows from the notch tip up the mid-span plane, and has not reached the
    # compressed top: it dissipated G_f b times the ligament it cut, i.e. less than
    # G_f b (D - a0) = 620 N mm
    mid = _broken_midpoints(setup, runner.state)
    assert np.all(np.abs(mid[:, 0] - 1055.0) < 30.0) and np.all(mid[:, 1] > 95.0)
    height = mid[:, 1].max() - 100.0
    # the dissipation, bond by bond, is the run's, and nearly all of it crosses the plane
    per_bond = _bond_dissipation(setup, runner.state)
    assert per_bond.sum() == pytest.approx(hist[-1].dissipated, rel=1e-9)
    x = setup.model.particles.positions
    i, j = setup.model.pairs.i, setup.model.pairs.j
    crossing = (x[i, 0] - 1055.0) * (x[j, 0] - 1055.0) < 0
    assert per_bond[crossing].sum() > 0.9 * per_bond.sum()
    G_f, b = 0.124, 50.0
    assert 0.6 * 620.0 < hist[-1].dissipated < 620.0
    assert hist[-1].dissipated < 1.1 * G_f * b * (height + 25.0)  # cut ligament + one horizon


def test_winkler_l_panel_coarse():
    setup, runner, hist = _run("winkler_l_panel_coarse.toml")
    d = np.array([h.displacement for h in hist])
    F = np.array([h.reaction for h in hist])
    assert d[-1] == pytest.approx(1.0)
    assert _energy_left(hist) < 1e-3
    k = int(np.argmax(F))
    assert F[k] == pytest.approx(8719.0, rel=0.01)  # 1.21 x the measured 7219 N
    # the crack: from the re-entrant corner (250, 250) to the left edge, roughly level
    mid = _broken_midpoints(setup, runner.state)
    assert mid[:, 0].max() > 240.0 and mid[:, 0].min() < 40.0
    assert np.all(np.abs(mid[:, 1] - 250.0) < 30.0)
    # across the whole leg: G_f x (250 mm x 100 mm) = 2225 N mm, nearly all spent by 1 mm
    assert 0.85 * 2225.0 < hist[-1].dissipated < 1.05 * 2225.0
    if MEASURED.exists():
        dm, Fm = np.loadtxt(MEASURED, delimiter=",", skiprows=1).T
        assert F[k] / Fm.max() == pytest.approx(1.21, abs=0.02)


def _plane_stress_fe_stiffness(h, E, nu, t, clamp, plate):
    """Load-point stiffness (N/mm) of the L-panel by linear triangles of size ``h`` (mm).

    An independent check of the lattice: the body [0, 500]^2 minus [250, 500] x [0, 250],
    clamped for y <= ``clamp``, the nodes of the lower arm face in ``plate`` (x range)
    moved up together.
    """
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    xs = np.arange(0.0, 500.0 + h / 2, h)
    n = xs.size
    X, Y = np.meshgrid(xs, xs, indexing="ij")
    inside = ~((X > 250 + 1e-9) & (Y < 250 - 1e-9))
    index = -np.ones((n, n), dtype=int)
    index[inside] = np.arange(np.count_nonzero(inside))
    pts = np.c_[X[inside], Y[inside]]
    ii, jj = np.meshgrid(np.arange(n - 1), np.arange(n - 1), indexing="ij")
    ii, jj = ii.ravel(), jj.ravel()
    keep = ~((xs[ii] + h / 2 > 250) & (xs[jj] + h / 2 < 250))
    ii, jj = ii[keep], jj[keep]
    q = np.c_[index[ii, jj], index[ii + 1, jj], index[ii + 1, jj + 1], index[ii, jj + 1]]
    tri = np.r_[q[:, [0, 1, 2]], q[:, [0, 2, 3]]]
    xy = pts[tri]  # [e, 3, 2]
    nxt, prv = xy[:, [1, 2, 0]], xy[:, [2, 0, 1]]  # the other two corners of each corner
    b = nxt[:, :, 1] - prv[:, :, 1]
    c = prv[:, :, 0] - nxt[:, :, 0]
    area2 = b[:, 0] * c[:, 1] - b[:, 1] * c[:, 0]
    B = np.zeros((tri.shape[0], 3, 6))
    B[:, 0, 0::2], B[:, 1, 1::2], B[:, 2, 0::2], B[:, 2, 1::2] = b, c, c, b
    B /= area2[:, None, None]
    D = E / (1 - nu**2) * np.array([[1, nu, 0], [nu, 1, 0], [0, 0, (1 - nu) / 2]])
    ke = t * 0.5 * area2[:, None, None] * np.einsum("eai,ab,ebj->eij", B, D, B)
    dofs = np.stack([2 * tri, 2 * tri + 1], axis=2).reshape(-1, 6)
    rows = np.repeat(dofs, 6, axis=1).ravel()
    cols = np.tile(dofs, (1, 6)).ravel()
    m = 2 * pts.shape[0]
    K = sp.csr_matrix((ke.ravel(), (rows, cols)), shape=(m, m))
    fixed = np.flatnonzero(pts[:, 1] <= clamp + 1e-9)
    on_plate = (np.abs(pts[:, 1] - 250.0) < 1e-9) & (pts[:, 0] >= plate[0] - 1e-9)
    load = np.flatnonzero(on_plate & (pts[:, 0] <= plate[1] + 1e-9))
    prescribed = np.r_[2 * fixed, 2 * fixed + 1, 2 * load + 1]
    value = np.r_[np.zeros(2 * fixed.size), np.ones(load.size)]
    free = np.setdiff1d(np.arange(m), prescribed)
    u = np.zeros(m)
    u[prescribed] = value
    u[free] = spla.spsolve(K[free][:, free].tocsc(), -(K[free][:, prescribed] @ value))
    return float((K @ u)[2 * load + 1].sum())


def test_l_panel_elastic_stiffness_matches_plane_stress_fe():
    """The lattice's elastic load-point stiffness is that of the specified specimen.

    docs/validation.md: the lattice at 5 mm and plane-stress FE of the same geometry,
    supports and load plate agree (65-68 kN/mm); the measured curve's initial slope is
    40 kN/mm, so the specimen as specified is stiffer than the test was."""
    setup = build_setup(load_case(CASES / "winkler_l_panel.toml"))
    cal = setup.calibration
    runner = setup.make_runner()
    runner.targets = np.array([1e-5])  # 1e-5 mm: linear
    rec = runner.run()[-1]
    lattice = rec.reaction / rec.displacement
    fe = _plane_stress_fe_stiffness(2.5, cal.youngs_modulus, cal.poisson_ratio, 100.0, 25.0,
                                    (460.0, 480.0))  # fmt: skip
    assert lattice == pytest.approx(fe, rel=0.04)
    assert 6.4e4 < lattice < 6.9e4 and 6.4e4 < fe < 6.9e4


def _seeds_script():
    import importlib.util

    path = Path(__file__).parent.parent / "scripts" / "l_panel_seeds.py"
    spec = importlib.util.spec_from_file_location("l_panel_seeds", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclass looks its module up
    spec.loader.exec_module(module)
    return module


def test_l_panel_irregular_case_builds_with_the_many_body_term():
    """The shipped case: many-body term on, nu = 0.18, f_t and G_f honoured by softening
    bonds, regions select particles."""
    from pldem.calibration import fracture_properties

    setup = build_setup(load_case(CASES / "winkler_l_panel_irregular.toml"))
    assert setup.model.volumetric is not None
    cal = setup.calibration
    assert cal.poisson_ratio == pytest.approx(0.18, abs=1e-3)
    assert cal.softening == "exponential" and setup.model.law.history
    assert fracture_properties(cal).fracture_energy == pytest.approx(0.089, rel=1e-6)
    sets = {s.name: s.indices.size for s in setup.model.constraints}
    # 26 columns x 3 rows below y = 25; under the plate two rows, the face row half empty
    assert sets["base"] > 60 and 4 <= sets["load"] <= 6


@pytest.mark.slow
def test_l_panel_irregular_crack_path_and_peak():
    """The shipped case (nu = 0.18, f_t and G_f, perturbed square set of seed 1, 10 mm):
    the numbers of docs/validation.md, "L-panel with Poisson's ratio 0.18 on irregular
    sets".  The crack starts at the re-entrant corner and runs across the leg towards the
    left edge, rising; the load has fallen to about 5 % of its peak at 1 mm.  A few CPU
    minutes (the calibration's samples, then 200 steps)."""
    script = _seeds_script()
    r = script.run_seed(script.case_text(seed=1), seed=1)
    assert not r.stopped, r.stopped
    peak, at = r.peak()
    assert peak == pytest.approx(8429.0, rel=0.01) and at == pytest.approx(0.165)
    assert r.reaction[-1] < 0.06 * peak
    mid = r.midpoints
    # the first bond to break is at the corner (250, 250): within two spacings
    assert np.hypot(*(mid[0] - np.array([250.0, 250.0]))) < 20.0
    # broken bonds within 50 mm of the left edge, above the corner and below 360 mm
    left = mid[mid[:, 0] < 50.0]
    assert left.size and np.all((250.0 < left[:, 1]) & (left[:, 1] < 360.0))


def test_bilinear_branch_on_the_coarse_cases():
    """Petersson's bilinear law as the bonds' branch (docs/validation.md, "Bilinear
    softening"): the coarse panel and beam with ``potential.softening = "bilinear"`` run to
    1 mm, close their energy balance, and peak where the table says, below the
    exponential branch's (8719 and 1049 N); the panel's load at 0.368 mm stays half the
    measured one."""
    peaks = {}
    for name, sign in (("winkler_l_panel_coarse.toml", 1.0), ("petersson_beam_coarse.toml", -1.0)):
        setup = build_setup(load_case(CASES / name, {"potential.softening": "bilinear"}))
        assert setup.model.law.softening == "bilinear"
        runner = setup.make_runner()
        hist = runner.run()
        assert not runner.stopped_reason, runner.stopped_reason
        d = sign * np.array([h.displacement for h in hist])
        F = sign * np.array([h.reaction for h in hist])
        assert d[-1] == pytest.approx(1.0) and _energy_left(hist) < 1e-3
        peaks[name] = (float(F.max()), float(d[np.argmax(F)]), float(np.interp(0.368, d, F)))
    peak, at, after = peaks["winkler_l_panel_coarse.toml"]
    assert peak == pytest.approx(8506.0, rel=0.01) and at == pytest.approx(0.16, abs=0.011)
    assert peak < 8719.0 and after == pytest.approx(1995.0, rel=0.03)  # measured: 4022 N
    peak, at, _ = peaks["petersson_beam_coarse.toml"]
    assert peak == pytest.approx(1030.0, rel=0.01) and at == pytest.approx(0.39, abs=0.011)
    assert peak < 1049.0
