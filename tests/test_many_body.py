"""The many-body term of Eq. 8 (pldem.many_body): exact force and tangent, invariance,
and the Poisson ratio it sets, measured in the bulk of a loaded block."""

import numpy as np
import pytest
from _builders import tension_plate
from _poisson_block import case_text, measure
from _runs import coarse_case_text

from pldem import LennardJonesLaw, build_model, find_pairs, lattice_box
from pldem import pair_laws as pl
from pldem.assembly import (
    TangentPattern,
    apply_tangent,
    internal_force,
    many_body_matrix,
    many_body_product,
    pair_blocks,
    pair_response,
)
from pldem.case import build_setup, parse_case
from pldem.linear_system import SerialSystem
from pldem.particles import perturbed_lattice

CASES = [
    ("square", (4.0, 3.0), -2.0e4),
    ("triangular", (4.0, 3.0), 3.0e4),
    ("simple_cubic", (2.0, 2.0, 2.0), -1.5e4),
    ("fcc", (2.0, 2.0, 2.0), 2.0e4),
    ("perturbed_square", (4.0, 3.0), -2.0e4),  # irregular: W_ref below some W_i
]


def _random_state(arrangement, upper, kappa, seed):
    lower = tuple(0.0 for _ in upper)
    if arrangement.startswith("perturbed_"):
        particles = perturbed_lattice("square", lower, upper, 1.0, 0.3, seed=4)
    else:
        particles = lattice_box(arrangement, lower, upper, 1.0)
    law = LennardJonesLaw(K0=1000.0, n=2.0, critical_strain=0.05)
    pairs = find_pairs(particles, 5.0 if len(upper) == 2 else 3.0)
    W = np.bincount(pairs.i, pairs.length**2, particles.count)
    W += np.bincount(pairs.j, pairs.length**2, particles.count)
    reference = float(np.median(W)) if arrangement.startswith("perturbed_") else None
    model = build_model(particles, pairs, law, [], volumetric_modulus=kappa,
                        reference_weight=reference)  # fmt: skip
    rng = np.random.default_rng(seed)
    u = rng.normal(scale=0.01, size=particles.positions.shape)
    intact = pairs.bonded.copy()
    intact[rng.random(intact.size) < 0.2] = False  # some broken: their terms leave n_i
    return model, u, intact


def _dense_tangent(model, resp):
    A = TangentPattern(model).assemble(pair_blocks(resp)).toarray()
    eye = np.eye(model.n_dofs)
    return A + np.stack([many_body_product(model, resp, eye[k]) for k in range(model.n_dofs)], 1)


def _fd_tangent(model, u, intact, h, max_elongation=None):
    """Central differences of the internal force, column by column [n_dofs, n_dofs]."""
    n = model.n_dofs
    fd = np.empty((n, n))
    for k in range(n):
        e = np.zeros(n)
        e[k] = h
        f = [
            internal_force(
                model,
                pair_response(
                    model, u + sign * e.reshape(u.shape), intact, max_elongation=max_elongation
                ),
            )  # fmt: skip
            for sign in (1.0, -1.0)
        ]
        fd[:, k] = (f[0] - f[1]) / (2 * h)
    return fd


@pytest.mark.parametrize("arrangement, upper, kappa", CASES)
def test_tangent_matches_finite_differences(arrangement, upper, kappa):
    model, u, intact = _random_state(arrangement, upper, kappa, seed=3)
    resp = pair_response(model, u, intact, clip=False)
    A = _dense_tangent(model, resp)
    n = model.n_dofs
    fd = _fd_tangent(model, u, intact, 1e-7)
    assert np.linalg.norm(A - fd) / np.linalg.norm(fd) < 1e-6
    np.testing.assert_allclose(A, A.T, atol=1e-10 * np.abs(A).max())
    v = np.random.default_rng(1).normal(size=n)  # the matrix-free product is the same operator
    np.testing.assert_allclose(apply_tangent(model, resp, v), A @ v, rtol=1e-9, atol=1e-9)
    assembled = TangentPattern(model).assemble(pair_blocks(resp)) + many_body_matrix(model, resp)
    np.testing.assert_allclose(assembled.toarray(), A, rtol=1e-12, atol=1e-9 * np.abs(A).max())


@pytest.mark.parametrize("arrangement, upper, kappa", CASES)
def test_force_is_gradient_of_energy(arrangement, upper, kappa):
    model, u, intact = _random_state(arrangement, upper, kappa, seed=5)
    f = internal_force(model, pair_response(model, u, intact))
    v = np.random.default_rng(0).normal(size=u.shape)
    h = 1e-7
    ep = pair_response(model, u + h * v, intact).energy.sum()
    em = pair_response(model, u - h * v, intact).energy.sum()
    assert (ep - em) / (2 * h) == pytest.approx(f @ v.ravel(), rel=1e-6)


def test_broken_bonds_carry_no_force_and_the_term_is_local():
    """A crack face is traction-free: the term's tension lives on intact bonds only."""
    model, u, intact = _random_state("square", (4.0, 3.0), -2.0e4, seed=9)
    plain = build_model(model.particles, model.pairs, model.law, [])
    with_term = pair_response(model, u, intact)
    pairs_only = pair_response(plain, u, intact)
    extra = with_term.F - pairs_only.F
    assert np.all(extra[~intact] == 0.0) and np.abs(extra[intact]).max() > 0


@pytest.mark.parametrize("dim", [2, 3])
def test_rigid_motion_gives_no_force(dim):
    arrangement, upper, kappa = CASES[0] if dim == 2 else CASES[2]
    model, _, _ = _random_state(arrangement, upper, kappa, seed=7)
    X = model.particles.positions
    th = 0.3
    c, s = np.cos(th), np.sin(th)
    Q = np.array([[c, -s], [s, c]]) if dim == 2 else np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    moved = X @ Q.T + 0.5 - X
    resp = pair_response(model, moved, model.pairs.bonded)
    assert np.abs(internal_force(model, resp)).max() < 1e-8
    assert np.abs(resp.energy).sum() < 1e-10


# -- the Poisson ratio it sets, measured in the bulk of a block under uniaxial stress ------------
@pytest.mark.parametrize("nu", [0.0, 0.18, 0.3, 0.45])
def test_bulk_poisson_ratio_2d_plane_stress(nu):
    measured, _ = measure("square", 60, nu, 5.0)
    assert measured == pytest.approx(nu, rel=0.01, abs=0.003)


def test_bulk_poisson_ratio_2d_plane_strain():
    """Plane strain: the lattice carries nu / (1 - nu) in its plane."""
    measured, _ = measure("square", 60, 0.3, 5.0, "strain")
    assert measured == pytest.approx(0.3 / 0.7, rel=0.01)


@pytest.mark.parametrize("nu", [0.0, 0.18, 0.3, 0.45])
def test_bulk_poisson_ratio_3d(nu):
    measured, _ = measure("simple_cubic", 16, nu, 3.0)
    assert measured == pytest.approx(nu, rel=0.01, abs=0.003)


def test_pairs_alone_keep_the_lattice_ratio():
    """The same measurement without the term gives the Cauchy value of the lattice (0.328)."""
    text = case_text("square", 60, 0.3, 5.0).replace("many_body = true", "many_body = false")
    text = text.replace('plane = "stress"\n', "")
    setup = build_setup(parse_case(text))
    runner = setup.make_runner()
    runner.run()
    assert setup.model.volumetric is None
    X, u = setup.model.particles.positions, runner.state.u
    core = np.all((X > 18) & (X < 42), axis=1)
    grad = np.linalg.lstsq(np.c_[X[core], np.ones(core.sum())], u[core], rcond=None)[0][:2].T
    assert -grad[1, 1] / grad[0, 0] == pytest.approx(0.328, abs=0.003)


# -- with breaking: the paper's plate, coarse, nu = 0.18 -------------------------------------
@pytest.fixture(scope="module")
def plate_poisson():
    text = coarse_case_text(steps=40).replace(
        "\n[potential]\n", "\n[potential]\nmany_body = true\n", 1
    )
    text = text.replace("\n[material]\n", "\n[material]\npoisson = 0.18\n", 1)
    setup = build_setup(parse_case(text))
    assert setup.model.volumetric is not None
    runner = setup.make_runner()
    history = runner.run()
    assert not runner.stopped_reason, runner.stopped_reason
    return setup, runner, history


def test_plate_with_the_term_breaks_through_and_balances_energy(plate_poisson):
    """Work = stored + dissipated + released, every step, with the term's energy dropping
    at each break (booked with the pair energy)."""
    _, runner, history = plate_poisson
    peak = max(h.reaction for h in history)
    assert history[-1].reaction < 0.05 * peak and history[-1].broken_bonds > 50
    work = np.array([h.external_work for h in history])
    rest = np.array([h.energy + h.dissipated + h.released for h in history])
    assert np.abs(work - rest).max() <= 5e-3 * work.max()
    ratios = np.array([r.stretch_ratio for r in runner.removals])
    assert np.all(ratios <= 1.0 + 1e-3)  # the brittle rule: every bond breaks at s_d


def test_calibrate_cli_fits_poisson(capsys):
    from pldem.cli import main

    assert main(["calibrate", "--E", "30000", "--ft", "3", "--poisson", "0.18", "--json"]) == 0
    import json

    out = json.loads(capsys.readouterr().out)
    assert out["poisson_ratio"] == pytest.approx(0.18, abs=1e-12)
    assert out["volumetric_modulus"] < 0  # below the lattice's 0.328: a negative kappa
    assert main(["calibrate", "--E", "30000", "--ft", "3", "--poisson", "0.6"]) == 2
    assert "--poisson 0.6 must lie in 0..0.45" in capsys.readouterr().err


def test_case_keys_are_checked():
    base = coarse_case_text(steps=2).replace("\n[potential]\n", "\n[potential]\nmany_body = true\n")
    with pytest.raises(Exception, match="material.poisson"):
        parse_case(base)
    with pytest.raises(Exception, match="material.plane"):
        parse_case(
            coarse_case_text(steps=2).replace("\n[material]\n", '\n[material]\nplane = "strain"\n')
        )


def test_direct_fallback_and_flexible_cg_solve_the_whole_tangent():
    """``solve_direct`` (flexible GMRES preconditioned by SuperLU of the pair part) and
    ``solve`` (flexible CG preconditioned by the pair solver) solve with the whole tangent,
    pair blocks plus the many-body part, to 1e-10."""
    plate, _, _ = tension_plate(width=6.0, height=8.0, rollers=False)
    model = build_model(
        plate.particles, plate.pairs, plate.law, plate.constraints, volumetric_modulus=-8.0e3
    )
    rng = np.random.default_rng(3)
    u = 1e-5 * rng.standard_normal((model.particles.count, model.dim))
    intact = model.pairs.bonded.copy()
    resp = pair_response(model, u, intact, clip=False)
    free = model.layout.free
    system = SerialSystem(model, "splu")
    system.begin(u, intact, np.ones(model.particles.count, dtype=bool))
    system.assemble(resp, np.ones(free.size, dtype=bool))
    rhs = rng.standard_normal(free.size)
    for x in (system.solve_direct(rhs), system.solve(rhs)):
        full = np.zeros(model.n_dofs)
        full[free] = x
        residual = apply_tangent(model, resp, full)[free] - rhs
        assert np.linalg.norm(residual) <= 1e-10 * np.linalg.norm(rhs)


def test_compressed_bonds_keep_the_tangent_positive_definite():
    """A negative kappa (nu = 0, the most negative) on a block squeezed uniformly until
    its nearest bonds shorten by 0.4 R (their stiffness 42 K0) stays stable: the term
    measures compressed bonds linearly (many_body.measured_force), so it cannot outgrow
    the pairs, which stiffen without bound (Eq. 11).  Measured by the bond force, as in
    tension, its K^2 growth made this tangent indefinite (fourth eigenvalue -3.2e7 N/mm,
    against +1.0e5 now)."""
    from pldem.calibration import calibrate
    from pldem.many_body import measured_force
    from pldem.pair_laws import peak_ratio

    cal = calibrate(2.0e4, 5.0, "square", 1.0, poisson_ratio=0.0)
    particles = lattice_box("square", (0.0, 0.0), (6.0, 6.0), 1.0)
    law = LennardJonesLaw(K0=cal.K0, n=2.0, critical_strain=cal.critical_strain)
    pairs = find_pairs(particles, 5.0)
    model = build_model(particles, pairs, law, [], volumetric_modulus=cal.volumetric_modulus)
    shortening = 0.4 * cal.critical_strain / (peak_ratio(2.0) - 1.0)  # 0.4 R / L
    u = -shortening * (particles.positions - particles.positions.mean(axis=0))
    resp = pair_response(model, u, pairs.bonded, clip=False)
    A = (
        TangentPattern(model).assemble(pair_blocks(resp)) + many_body_matrix(model, resp)
    ).toarray()
    eig = np.linalg.eigvalsh(0.5 * (A + A.T))
    # three rigid modes: two translations (zero) and the rotation, whose curvature under
    # a uniform pre-stress is -sigma-like and tiny (-42 N/mm against 1.4e6)
    assert abs(eig[0]) < 1e-4 * eig.max()
    assert eig[3] > 0.05 * eig.max()
    # the rule itself: compressed bonds are measured linearly, stretched ones by their force
    e = np.array([-0.2, 0.0, 0.1])
    F, K, dK = measured_force(e, 10.0, np.array([-9.0, 0.0, 0.8]), np.array([30.0, 10.0, 7.0]),
                              np.array([1.0, 2.0, 3.0]))  # fmt: skip
    np.testing.assert_array_equal(F, [-2.0, 0.0, 0.8])
    np.testing.assert_array_equal(K, [10.0, 10.0, 7.0])
    np.testing.assert_array_equal(dK, [0.0, 2.0, 3.0])


@pytest.mark.parametrize("softening", ["linear", "exponential"])
@pytest.mark.parametrize("damaged", [False, True])
def test_tangent_with_softening_bonds_matches_finite_differences(softening, damaged):
    """Bonds past their peak (and damaged ones, unloading along their secant) in the term:
    it measures the dilatation by the softening force, so it needs that law's dK/ds."""
    particles = perturbed_lattice("square", (0.0, 0.0), (4.0, 3.0), 1.0, 0.3, seed=4)
    law = LennardJonesLaw(K0=1000.0, n=2.0, critical_strain=0.01, softening=softening, tail=0.4)
    pairs = find_pairs(particles, 5.0)
    model = build_model(particles, pairs, law, [], volumetric_modulus=-2.0e4,
                        reference_weight=30.0)  # fmt: skip
    rng = np.random.default_rng(7)
    u = rng.normal(scale=0.01, size=particles.positions.shape)
    intact = pairs.bonded.copy()
    intact[rng.random(intact.size) < 0.1] = False
    resp0 = pair_response(model, u, intact, clip=False)
    e0 = resp0.s - model.constants.R
    x = e0 / model.constants.R
    past = intact & (x > pl.peak_ratio(2.0) - 1.0)
    assert past.sum() >= 5  # the branch is exercised
    hist = None
    if damaged:  # a history above the present stretch for some bonds: they unload
        hist = np.where(rng.random(x.size) < 0.5, 1.3 * np.abs(e0), 0.0)
    resp = pair_response(model, u, intact, clip=False, max_elongation=hist)
    A = _dense_tangent(model, resp)
    fd = _fd_tangent(model, u, intact, 1e-8, hist)
    assert np.linalg.norm(A - fd) / np.linalg.norm(fd) < 1e-6
    np.testing.assert_allclose(A, A.T, atol=1e-10 * np.abs(A).max())
