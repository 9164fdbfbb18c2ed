"""Bonds with strength and fracture energy: the softening law, its calibration and its runs.

The law (docs/model.md, section 3): Eq. 11 up to the peak s_d, a softening branch to zero
force at s_f, and damage (unloading towards the stress-free point).  The calibration
(section 4): the uniform lattice fails at f_t and separating it across a plane dissipates
G_f, at any spacing the law can honour.
"""

import functools

import numpy as np
import pytest
from scipy.optimize import brentq, minimize_scalar

from pldem import (
    DirichletSet,
    LennardJonesLaw,
    LoadHistoryRunner,
    Particles,
    build_model,
    find_pairs,
    lattice_box,
)
from pldem import pair_laws as pl
from pldem.assembly import TangentPattern, internal_force, pair_blocks, pair_response
from pldem.calibration import (
    calibrate,
    calibrate_softening,
    fracture_properties,
    neighbour_offsets,
    plane_traction,
    site_volume,
    uniaxial_peak_ratio,
)
from pldem.fracture import update_damage
from pldem.stress import particle_stress

SHAPES = ("linear", "exponential", "lennard_jones", "bilinear", "bilinear_fib")
ZERO_FORCE = ("linear", "exponential", "bilinear", "bilinear_fib")  # end at zero force at s_f
CONCRETE = (30000.0, 3.33, 0.124)  # Petersson's E (MPa), f_t (MPa), G_f (N/mm)
XD = pl.peak_ratio(2.0) - 1.0


def _law(shape, tail=6.0, irreversible=True):
    return LennardJonesLaw(1000.0, 2.0, 0.05, 3.0, shape, tail, irreversible)


# -- the law --------------------------------------------------------------------------------
@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("kappa", [None, 0.1, 2.0, 5.0])
def test_force_is_the_energy_slope_and_stiffness_the_force_slope(shape, kappa):
    """Central differences at fixed history, away from the kinks (s_d, s_f, kappa)."""
    K0, R, tail = 1000.0, 1e-3, 4.0
    x = np.linspace(-0.2, 8.0, 3001)
    kinks = [XD, XD + tail] + ([kappa] if kappa is not None else [])
    if shape in pl.BILINEAR_KINKS:  # and the kink of the bilinear branches
        kinks.append(XD + pl.BILINEAR_KINKS[shape][1] * tail)
    x = x[np.all(np.abs(x[:, None] - np.array(kinks)[None, :]) > 1e-3, axis=1)]
    s = R * (1.0 + x)
    hist = None if kappa is None else np.full(s.shape, kappa * R)
    F, K, W = pl.cohesive_response(s, R, K0, 2.0, shape, tail, hist)
    h = 1e-7 * R
    Fp, _, Wp = pl.cohesive_response(s + h, R, K0, 2.0, shape, tail, hist)
    Fm, _, Wm = pl.cohesive_response(s - h, R, K0, 2.0, shape, tail, hist)
    np.testing.assert_allclose((Wp - Wm) / (2 * h), F, rtol=0, atol=1e-7 * np.abs(F).max())
    np.testing.assert_allclose((Fp - Fm) / (2 * h), K, rtol=0, atol=1e-6 * np.abs(K).max())
    # up to the peak it is Eq. 11, history or not (damage starts past s_d)
    below = x <= XD
    F_lj, K_lj, W_lj = pl.lj_response(s[below], R, K0, 2.0)
    if kappa is None or kappa <= XD:
        np.testing.assert_allclose(F[below], F_lj, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(W[below], W_lj, rtol=1e-12, atol=1e-18)


@pytest.mark.parametrize("shape", ZERO_FORCE)
def test_branch_falls_to_zero_force_at_s_f(shape):
    K0, R, tail = 1000.0, 1e-3, 4.0
    s = R * (1.0 + np.array([XD, XD + 0.5 * tail, XD + tail * (1 - 1e-12), XD + tail, 2 * tail]))
    F, K, _ = pl.cohesive_response(s, R, K0, 2.0, shape, tail)
    Fd = pl.peak_force_coefficient(2.0) * K0 * R
    assert F[0] == pytest.approx(Fd, rel=1e-12)
    assert 0 < F[1] < Fd and F[2] == pytest.approx(0.0, abs=1e-9 * Fd)
    np.testing.assert_array_equal(F[3:], 0.0)
    np.testing.assert_array_equal(K[3:], 0.0)
    # the exponential branch starts about twice as steep as the linear one of the same work:
    # 2 b c / (1 - exp(-b)) = 1.945 with b = 5 decay lengths and c its area over tau
    if shape == "exponential":
        tail_same_work = pl.tail_for_work_ratio("linear", pl.work_ratio(shape, tail, 2.0), 2.0)
        _, K_lin, _ = pl.cohesive_response(s[:1], R, K0, 2.0, "linear", tail_same_work)
        b, c = pl.EXPONENTIAL_DECAYS, pl.tail_area_coefficient(shape)
        assert K[0] / K_lin[0] == pytest.approx(2 * b * c / (1 - np.exp(-b)), rel=1e-9)


@pytest.mark.parametrize(("shape", "kink", "w_kink", "w_c"), [
    ("bilinear", 1.0 / 3.0, 0.8, 3.6),  # Petersson: f_t/3 at 0.8 G_f/f_t, zero at 3.6 G_f/f_t
    ("bilinear_fib", 0.2, 1.0, 5.0),  # fib Model Code 2010: 0.2 f_t at G_f/f_t, zero at 5
])  # fmt: skip
def test_bilinear_branch_is_the_published_law_in_bond_units(shape, kink, w_kink, w_c):
    """Past s_d the bond's force over its peak force is the published bilinear law, with
    F_d for f_t and the tail for w_c: the kink at (w1/w_c) tau, the two straight
    segments, and the area under it G_f / (f_t w_c) tau (the work the calibration uses)."""
    K0, R, tail = 1000.0, 1e-3, 4.0
    Fd = pl.peak_force_coefficient(2.0) * K0 * R
    y = np.linspace(0.0, tail, 3601)
    F, _, W = pl.cohesive_response(R * (1.0 + XD + y), R, K0, 2.0, shape, tail)
    published = np.interp(y / tail * w_c, [0.0, w_kink, w_c], [1.0, kink, 0.0])
    np.testing.assert_allclose(F / Fd, published, rtol=0, atol=1e-12)
    area = (W[-1] - W[0]) / (Fd * R * tail)
    assert area == pytest.approx(1.0 / w_c, rel=1e-12) == pl.tail_area_coefficient(shape)
    assert pl.work_ratio(shape, tail, 2.0) == pytest.approx(W[-1] / W[0], rel=1e-12)


@pytest.mark.parametrize("shape", SHAPES)
def test_damaged_bond_unloads_towards_the_stress_free_point(shape):
    """Damage: unload along (1 - d) x the elastic law, reload on the same path; compression
    is Eq. 11; the reversible law climbs back up its envelope instead."""
    K0, R, tail = 1000.0, 1e-3, 4.0
    kappa = XD + 0.5 * tail  # largest stretch reached, x units
    hist = np.full(5, kappa * R)
    x = np.array([kappa, 0.7 * kappa, 0.5 * XD, 0.0, -0.3])
    s = R * (1.0 + x)
    F, K, W = pl.cohesive_response(s, R, K0, 2.0, shape, tail, hist)
    F_env, _, _ = pl.cohesive_response(s, R, K0, 2.0, shape, tail)  # reversible
    F_lj, K_lj, W_lj = pl.lj_response(s, R, K0, 2.0)
    Fd = pl.peak_force_coefficient(2.0) * K0 * R
    keep = F_env[0] * XD / (Fd * kappa)  # 1 - d(kappa)
    assert F[0] == pytest.approx(F_env[0], rel=1e-12)  # at kappa: on the envelope
    assert F[1] == pytest.approx(keep * Fd * x[1] / XD, rel=1e-12)  # the secant continuation
    assert F[2] == pytest.approx(keep * F_lj[2], rel=1e-12)  # scaled Eq. 11 below s_d
    assert F[3] == 0.0 and W[3] == 0.0  # stress-free at s = R
    assert F[4] == F_lj[4] and K[4] == K_lj[4] and W[4] == W_lj[4]  # compression undamaged
    assert np.all(K[1:4] > 0)  # unloading is stiff, the envelope is not
    assert F_env[1] > F_env[0]  # reversible: a closing softened bond regains force


@pytest.mark.parametrize("shape", ZERO_FORCE)
def test_damage_update_books_the_drop_to_the_stored_energy(shape):
    """At a converged state the history rises to the stretch, the incremental potential
    becomes the stored energy (1 - d) Phi_e, and the difference is dissipated."""
    particles = Particles(np.array([[0.0, 0.0], [1.0, 0.0]]), 0.5, 1.0, "custom", 1.0)
    law = _law(shape)
    model = build_model(particles, find_pairs(particles, 2.5), law, [])
    R = float(model.constants.R[0])
    from pldem.state import initial_state

    state = initial_state(model)
    total = 0.0
    for x in (0.5 * XD, 2.0, 4.0, 3.0, 7.0):  # a bond loaded, unloaded, reloaded past s_f
        state.u[1, 0] = x * R
        resp = pair_response(model, state.u, state.intact, True, state.max_elongation)
        hist, resp_new, lost_pairs = update_damage(model, state.intact, state.max_elongation, resp)
        lost = 0.0 if lost_pairs is None else float(lost_pairs.sum())
        assert lost_pairs is None or np.all(lost_pairs >= 0.0)
        total += lost
        state.max_elongation = hist
        stored = float(resp_new.energy[0])
        work = pl.cohesive_response(np.array([R * (1 + x)]), R, law.K0, 2.0, shape, 6.0)[2][0]
        if x >= 4.0 and x != 3.0:  # on the envelope: work done = stored + dissipated
            assert stored + total == pytest.approx(work, rel=1e-10)
    # past s_f nothing is stored and the whole work to s_f was dissipated
    w_f = pl.work_ratio(shape, 6.0, 2.0) * pl.peak_work_coefficient(2.0) * law.K0 * R**2
    assert stored == pytest.approx(0.0, abs=1e-12 * w_f) and total == pytest.approx(w_f, 1e-10)


# -- system level: tangent and compiled twin ------------------------------------------------
def _damaged_state(arrangement="square", shape="linear", seed=3, scale=0.03):
    upper = (4.0, 3.0) if arrangement in ("square", "triangular") else (2.0, 2.0, 2.0)
    particles = lattice_box(arrangement, tuple(0.0 for _ in upper), upper, 1.0)
    law = _law(shape, tail=4.0)
    pairs = find_pairs(particles, 5.0)
    model = build_model(particles, pairs, law, [])
    rng = np.random.default_rng(seed)
    R = model.constants.R
    u = rng.normal(scale=scale, size=particles.positions.shape)  # strains ~0.05: past s_d
    intact = pairs.bonded.copy()
    intact[rng.random(intact.size) < 0.1] = False
    e = pair_response(model, u, intact, False).s - R
    # history: some bonds damaged beyond their current stretch, some exactly at it
    hist = np.where(rng.random(e.size) < 0.5, np.abs(e) + rng.random(e.size) * 2 * R, 0.0)
    return model, u, intact, hist


def _tangent_error(model, u, intact, hist, resp) -> float:
    """Relative Frobenius distance of the assembled tangent of ``resp`` from central
    differences of the internal force (step 1e-7 mm, damage history ``hist`` fixed)."""
    A = TangentPattern(model).assemble(pair_blocks(resp)).toarray()
    n, h = model.n_dofs, 1e-7
    fd = np.empty((n, n))
    for k in range(n):
        d = np.zeros(n)
        d[k] = h
        fp = internal_force(model, pair_response(model, u + d.reshape(u.shape), intact, True, hist))
        fm = internal_force(model, pair_response(model, u - d.reshape(u.shape), intact, True, hist))
        fd[:, k] = (fp - fm) / (2 * h)
    return float(np.linalg.norm(A - fd) / np.linalg.norm(fd))


@pytest.mark.parametrize("arrangement", ["square", "triangular", "simple_cubic"])
@pytest.mark.parametrize("shape", SHAPES)
def test_softening_tangent_matches_finite_differences(arrangement, shape):
    model, u, intact, hist = _damaged_state(arrangement, shape)
    resp = pair_response(model, u, intact, False, hist)
    e = resp.s - model.constants.R
    assert np.any(resp.K[intact] < 0) and np.any(intact & (hist > e) & (e > XD * model.constants.R))
    assert _tangent_error(model, u, intact, hist, resp) < 1e-6


@pytest.mark.parametrize("shape", ["bilinear", "bilinear_fib"])
def test_bilinear_tangent_matches_finite_differences_on_both_segments(shape):
    """Bonds stretched far enough that loading bonds lie on each segment of the bilinear
    branch: the assembled tangent is the force's derivative on both."""
    model, u, intact, hist = _damaged_state("square", shape, seed=5, scale=0.25)
    resp = pair_response(model, u, intact, False, hist)
    R = model.constants.R
    y = (resp.s - R) / R - XD  # past the peak (bond units)
    y1 = pl.BILINEAR_KINKS[shape][1] * 4.0
    loading = intact & (hist <= resp.s - R)
    for lo, hi in ((0.0, y1), (y1, 4.0)):  # the first segment, the second
        assert np.count_nonzero(loading & (y > lo) & (y < hi)) >= 3
    assert _tangent_error(model, u, intact, hist, resp) < 1e-6


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("irreversible", [True, False])
def test_compiled_softening_law_matches_numpy(monkeypatch, shape, irreversible):
    from pldem import kernels as kn

    if not kn.HAVE_NUMBA:
        pytest.skip("numba missing (a dependency)")
    model, u, intact, hist = _damaged_state("square", shape)
    if not irreversible:
        model = build_model(model.particles, model.pairs, _law(shape, 4.0, irreversible=False), [])
    out = {}
    for enabled in (True, False):
        monkeypatch.setattr(kn, "ENABLED", enabled)
        out[enabled] = pair_response(model, u, intact, False, hist)
    for name in ("F", "K", "s", "energy"):
        a, b = getattr(out[True], name), getattr(out[False], name)
        np.testing.assert_allclose(a, b, rtol=1e-11, atol=1e-14 * np.abs(b).max(), err_msg=name)


# -- calibration ----------------------------------------------------------------------------
@pytest.mark.parametrize("shape", ZERO_FORCE)
@pytest.mark.parametrize("spacing", [1.0, 2.5, 10.0])
def test_calibration_honours_both_strength_and_fracture_energy(shape, spacing):
    E, ft, Gf = CONCRETE
    cal = calibrate_softening(E, ft, Gf, "square", spacing, 5.0, 2.0, 50.0, 1, shape)
    fp = fracture_properties(cal)
    assert fp.fracture_energy == pytest.approx(Gf, rel=1e-9)
    assert fp.characteristic_length == pytest.approx(E * Gf / ft**2, rel=1e-9)
    offsets = neighbour_offsets("square", spacing, 5.0)
    P = uniaxial_peak_ratio(offsets, site_volume("square", spacing, 50.0), 2.0, shape, cal.tail, 1)
    assert P * cal.K0 * cal.critical_strain == pytest.approx(ft, rel=1e-9)
    # the brittle calibration of the same f_t stores less than G_f: the tail carries the rest
    brittle = fracture_properties(calibrate(E, ft, "square", spacing, 5.0, 2.0, 50.0, 1))
    assert brittle.fracture_energy < Gf


@pytest.mark.parametrize(
    ("shape", "E", "poisson"),
    [
        ("linear", 2.0e4, None),
        ("linear", 2.0e5, None),
        ("exponential", 2.0e4, None),
        ("exponential", 2.0e5, None),
        ("exponential", 2.0e4, 0.18),  # with the many-body term of Eq. 8
        ("linear", 2.0e4, 0.4),
        ("bilinear", 2.0e4, None),
        ("bilinear", 2.0e5, None),
        ("bilinear_fib", 2.0e4, None),
    ],
)
def test_uniform_lattice_fails_at_ft(shape, E, poisson):
    """The assembled model, strained uniformly with zero lateral stress, peaks at f_t.

    The calibration's lattice sums linearise the kinematics (bond strain L p.eps.p, the
    reference geometry in the virial); the model does not.  The difference is of the order
    of the strain: at E = 2e4 and 2e5 MPa (peak strains 9e-4 and 9e-5) it is 1.1e-3 and
    1.1e-4.  With the many-body term the body is wider: the term couples the neighbours of
    a neighbour, so the centre's stress needs two horizons of lattice around it.
    """
    ft, Gf = 5.0, 0.05 * 2.0e4 / E
    cal = calibrate_softening(
        E, ft, Gf, "square", 1.0, 5.0, 2.0, 1.0, 1, shape, poisson_ratio=poisson
    )
    law = LennardJonesLaw(cal.K0, cal.n, cal.critical_strain, 3.0, cal.softening, cal.tail)
    side = 8.0 if poisson is None else 12.0
    particles = lattice_box("square", (0.0, 0.0), (side, side), 1.0)
    model = build_model(particles, find_pairs(particles, 5.0), law, [],
                        volumetric_modulus=cal.volumetric_modulus)  # fmt: skip
    X = particles.positions
    centre = int(np.argmin(np.linalg.norm(X - side / 2, axis=1)))  # a full neighbourhood
    intact = model.pairs.bonded.copy()

    def stress(eps_y, eps_x):
        u = X * np.array([eps_x, eps_y])
        return particle_stress(model, pair_response(model, u, intact))[centre]

    def axial(eps_y):
        lateral = brentq(lambda ex: stress(eps_y, ex)[0, 0], -eps_y, 0.0, xtol=1e-16)
        return stress(eps_y, lateral)[1, 1]

    ec = cal.critical_strain
    grid = np.linspace(0.5 * ec, 3.0 * ec, 26)
    k = int(np.argmax([axial(e) for e in grid]))
    peak = minimize_scalar(
        lambda e: -axial(e), bounds=(grid[k - 1], grid[k + 1]), method="bounded",
        options={"xatol": 1e-12},
    )  # fmt: skip
    assert -peak.fun == pytest.approx(ft, rel=2.0 * peak.x)
    assert peak.x > 1.05 * ec  # the first bonds peak (and soften) before the lattice does


@functools.cache
def _plane_law(branch, spacing):
    """Petersson's concrete on the square lattice: the plane's law past its peak, with the
    largest slope increase over 0.1 G_f / f_t on either side between 0.3 and 3 G_f / f_t.

    Returns the area under the law (N/mm), its peak over f_t, the opening past the
    peak (G_f / f_t), traction (f_t) and size of that slope increase, and the opening
    past the peak where the traction reaches zero (G_f / f_t)."""
    E, ft, Gf = CONCRETE
    unit = Gf / ft  # mm
    w = np.linspace(0.0, 12.0 * unit, 12001)
    cal = calibrate_softening(E, ft, Gf, "square", spacing, 5.0, 2.0, 50.0, 0, branch)
    T = plane_traction(cal, w) / ft
    k = int(np.argmax(T))
    x = (w - w[k]) / unit
    h = 100  # 0.1 G_f / f_t
    j = np.arange(k + h, w.size - h)
    jump = (T[j + h] - 2.0 * T[j] + T[j - h]) / (x[h] - x[0])  # slope increase
    jump[(x[j] < 0.3) | (x[j] > 3.0)] = -np.inf  # past the peak's own rounding
    q = j[int(np.argmax(jump))]
    end = x[k + int(np.argmax(T[k:] <= 1e-9))]  # where the last bond reaches s_f
    return np.trapezoid(T, w) * ft, T[k], x[q], T[q], float(jump.max()), end


@pytest.mark.parametrize(("shape", "kink", "w_kink"), [("bilinear", 1 / 3, 0.8),
                                                     ("bilinear_fib", 0.2, 1.0)])  # fmt: skip
@pytest.mark.parametrize("spacing", [2.5, 10.0])
def test_plane_of_bilinear_bonds_gives_a_bilinear_law(shape, kink, w_kink, spacing):
    """A plane of the square lattice opened rigidly (docs/model.md, "Which macroscopic law"):
    its traction-opening law encloses G_f, peaks 5-10 % above f_t (no lateral
    contraction) and has one sharp kink where the bond families' kinks pile up, 0.03-0.07
    of the peak above the published law's kink stress and at 0.7-1 times its opening past
    the peak.  The exponential branch's plane has no such kink (its slope changes
    gradually) and the linear one's lies near zero traction."""
    area, peak, x_kink, T_kink, jump, end = _plane_law(shape, spacing)
    assert area == pytest.approx(CONCRETE[2], rel=1e-4)
    assert 1.05 < peak < 1.10
    assert kink + 0.03 < T_kink / peak < kink + 0.07 and 0.7 < x_kink / w_kink < 1.0
    assert jump > 0.4  # Petersson's law's: 0.71 (slope -0.83 then -0.12)
    if shape == "bilinear":  # the longest bonds reach s_f past Petersson's w_c = 3.6
        assert 5.0 < end < 7.0
    for other in ("exponential", "linear"):
        _, _, _, T_other, jump_other, _ = _plane_law(other, spacing)
        assert jump_other < 0.2 or T_other < 0.1


@pytest.mark.parametrize(
    ("args", "needle", "works"),
    [
        ((2.7, 0.001, 5.0, "linear"), "use spacing < ", lambda a: a * 0.99),
        ((2.7, 0.089, 5.0, "lennard_jones"), "use spacing > ", lambda a: a * 1.01),
        ((2.7, 0.089, 0.05, "linear"), "use spacing > ", lambda a: a * 1.01),
    ],
)
def test_impossible_combination_is_refused_naming_a_spacing_that_works(args, needle, works):
    ft, Gf, spacing, shape = args
    with pytest.raises(ValueError) as err:
        calibrate_softening(25850.0, ft, Gf, "square", spacing, 5.0, 2.0, 100.0, 1, shape)
    message = str(err.value)
    assert "\n" not in message and needle in message
    suggested = float(message.split(needle)[1].split()[0])
    cal = calibrate_softening(
        25850.0, ft, Gf, "square", works(suggested), 5.0, 2.0, 100.0, 1, shape
    )
    assert fracture_properties(cal).fracture_energy == pytest.approx(Gf, rel=1e-9)


# -- runs -----------------------------------------------------------------------------------
@pytest.mark.parametrize("shape", ZERO_FORCE)
def test_single_bond_work_to_s_f_equals_the_calibrated_value(shape):
    """Two particles pulled apart through the runner: everything done on the bond to s_f is
    dissipated, and it is the work the calibration assigns to a bond of that length."""
    E, ft, Gf = CONCRETE
    cal = calibrate_softening(E, ft, Gf, "square", 5.0, 5.0, 2.0, 50.0, 1, shape)
    law = LennardJonesLaw(cal.K0, cal.n, cal.critical_strain, 3.0, cal.softening, cal.tail)
    L = 5.0
    particles = Particles(np.array([[0.0, 0.0], [L, 0.0]]), L / 2, L * L * 50.0, "custom", L)
    end = 1.2 * cal.final_strain * L
    sets = [
        DirichletSet("left", [0], (0, 1), (0.0, 0.0)),
        DirichletSet("right", [1], (0, 1), (end, 0.0)),
    ]
    model = build_model(particles, find_pairs(particles, 2.5), law, sets)
    runner = LoadHistoryRunner(model, np.linspace(0, 1, 1201)[1:], "splu")
    hist = runner.run()
    assert not runner.stopped_reason
    R = float(model.constants.R[0])
    expected = pl.work_ratio(shape, cal.tail, 2.0) * pl.peak_work_coefficient(2.0) * law.K0 * R**2
    assert hist[-1].broken_bonds == 1 and hist[-1].reaction == 0.0
    assert hist[-1].dissipated == pytest.approx(expected, rel=1e-9)
    assert hist[-1].external_work == pytest.approx(expected, rel=2e-4)  # trapezoidal rule
    F = np.array([h.reaction for h in hist])
    # the path is sampled every 1/1200 of it, and the branch starts steeply past s_d
    assert cal.peak_force_nearest * (1 - 1e-3) < F.max() <= cal.peak_force_nearest * (1 + 1e-12)


def _dent(
    spacing, E=2.0e4, ft=5.0, Gf=0.0125, W=40.0, lig=20.0, rows=10, shape="exponential",
    poisson=None,
):  # fmt: skip
    """Double-edge-notched strip: ligament ``lig`` between the notch tips, which lie inside
    the lattice (no free edge on the ligament, so its crossing bonds have the bulk density);
    rollers on horizon-thick grips ``rows`` spacings apart; ``poisson``: the many-body term
    fitted to it."""
    grip = 2.5 * spacing
    H = 2 * grip + (rows + 1) * spacing
    particles = lattice_box("square", (0.0, 0.0), (W, H), spacing)
    y_c = (round(0.5 * H / spacing) - 0.5) * spacing  # the plane between two rows, mid-height
    c1 = 0.5 * (W - lig) + 0.1 * spacing  # tips off the crossing points of every bond family
    cracks = [np.array([[-1.0, y_c], [c1, y_c]]), np.array([[c1 + lig, y_c], [W + 1.0, y_c]])]
    cal = calibrate_softening(
        E, ft, Gf, "square", spacing, 5.0, 2.0, 1.0, 1, shape, poisson_ratio=poisson
    )
    law = LennardJonesLaw(cal.K0, cal.n, cal.critical_strain, 3.0, cal.softening, cal.tail)
    x, y = particles.positions.T
    bottom = np.flatnonzero(y < grip * (1 + 1e-9))
    top = np.flatnonzero(y > H - grip * (1 + 1e-9))
    sets = [
        DirichletSet("bottom", bottom, (1,), (0.0,)),
        DirichletSet("pin", [bottom[np.argmin(x[bottom])]], (0,), (0.0,)),
        DirichletSet("top", top, (1,), (1.0,)),
    ]
    pairs = find_pairs(particles, 5.0, cracks)
    model = build_model(particles, pairs, law, sets, volumetric_modulus=cal.volumetric_modulus)
    return model, cal


@pytest.mark.parametrize(
    ("spacing", "shape"),
    [(a, "exponential") for a in (1.0, 0.8, 0.625, 0.5)]
    + [(a, "bilinear") for a in (0.8, 0.625, 0.5)]
    + [(a, "bilinear_fib") for a in (0.625, 0.5)],
)
def test_strip_in_tension_dissipates_gf_per_crack_area(spacing, shape):
    """A double-edge-notched strip (l_ch = 10 mm, ligament 20 mm, so the crack stays in the
    notch plane) pulled to complete separation under displacement control dissipates G_f
    per unit ligament area within 2 %.  It snaps (the load path needs a path-following
    method to be followed), but dissipation is booked bond by bond whatever the path.
    The spacings divide the ligament, so each bond family crosses it exactly
    ``ligament / spacing`` times per row pair.  At 0.25 mm
    (tail 7.5 R) the excess grows to 3.5-5 %: bonds beside the plane soften before the
    crack localises (docs/model.md, "Where the energy goes").  The bilinear branches do
    the same from 0.8 mm (Petersson's) and 0.625 mm (fib's) down; at 1 mm (tails 0.66
    and 0.92 R) they dissipate 3.1 and 9.2 % more, and fib's 7.0 % more at 0.8 mm (tail
    1.4 R): a short tail whose first segment drops steeply to a low kink."""
    model, cal = _dent(spacing, rows=6, shape=shape)
    final = 4.0 * cal.final_strain * 2.5 * spacing  # past s_f of the longest crossing bond
    runner = LoadHistoryRunner(model, np.linspace(0, final, 301)[1:], "cholmod")
    hist = runner.run()
    assert not runner.stopped_reason
    assert abs(hist[-1].reaction) < 2e-3 * max(abs(h.reaction) for h in hist)  # separated
    assert hist[-1].dissipated == pytest.approx(0.0125 * 20.0 * 1.0, rel=0.02)


STRIP_WITH_THE_TERM = {  # (spacing mm, nu): dissipated / (G_f x ligament), model.md sec. 10
    (1.0, 0.18): 1.173, (0.8, 0.18): 1.004, (0.625, 0.18): 1.008, (0.5, 0.18): 1.156,
    (1.0, 0.4): 1.030, (1.0, 0.3): 1.031, (0.625, 0.3): 1.006, (0.8, 0.0): 1.005,
}  # fmt: skip


@pytest.mark.parametrize(("case", "measured"), STRIP_WITH_THE_TERM.items())
def test_strip_with_the_term_dissipates_as_documented(case, measured):
    """The strip above with the many-body term: the dissipation per ligament area over
    G_f that docs/model.md section 10 reports (within 1 %): G_f where the crack stays one
    row of bonds wide, up to 17 % more where the negative term widens it."""
    spacing, poisson = case
    model, cal = _dent(spacing, rows=6, poisson=poisson)
    final = 4.0 * cal.final_strain * 2.5 * spacing
    runner = LoadHistoryRunner(model, np.linspace(0, final, 301)[1:], "cholmod")
    hist = runner.run()
    assert not runner.stopped_reason
    assert abs(hist[-1].reaction) < 2e-3 * max(abs(h.reaction) for h in hist)  # separated
    assert hist[-1].dissipated / (0.0125 * 20.0) == pytest.approx(measured, rel=0.01)


@pytest.mark.parametrize("poisson", [None, 0.18])
def test_energy_balance_closes_through_softening(poisson):
    """W = E + D + released on a concrete strip: what is left is the trapezoidal rule's
    error on the work, second order in the step, so nothing else leaks (with the
    many-body term too)."""
    model, cal = _dent(1.0, E=25850.0, ft=2.7, Gf=0.089, W=20.0, lig=10.0, rows=6,
                       poisson=poisson)  # fmt: skip
    final = 3.0 * cal.final_strain * 2.5
    errors = []
    for steps in (200, 400, 800):
        runner = LoadHistoryRunner(model, np.linspace(0, final, steps + 1)[1:], "cholmod")
        hist = runner.run()
        assert not runner.stopped_reason and hist[-1].dissipated > 0.9 * 0.089 * 10.0
        W = np.array([h.external_work for h in hist])
        left = np.array([h.external_work - h.energy - h.dissipated - h.released for h in hist])
        errors.append(np.abs(left).max() / W[-1])
    assert 3.0 < errors[0] / errors[1] < 5.0 and 3.0 < errors[1] / errors[2] < 5.0
    assert errors[-1] < 2e-3
