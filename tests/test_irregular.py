"""Irregular particle sets: seeded generators, calibration on unseen seeds, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from pldem.homogenisation import (
    CALIBRATION_SEEDS,
    STRENGTH_QUANTILE,
    calibrate_irregular,
    linear_bond_strains,
    measure,
    periodic_sample,
)
from pldem.particles import (
    MAX_DISORDER,
    perturbed_lattice,
    poisson_disc,
)

UNSEEN = (100, 101, 102, 103)  # the first four seeds after the calibration's; not chosen
E, FT = 2.0e4, 5.0
NU = {"perturbed_square": 0.327, "poisson_disc": 0.333}  # docs/model.md section 11


def test_first_bond_scatters_much_more_than_the_quantile():
    """Why f_t is set by 1 % of the bonds: the first bond's strain is an extreme value."""
    first, quantile = [], []
    for seed in range(6):
        e = linear_bond_strains(periodic_sample("perturbed_square", seed, 0.3, cells=20))
        first.append(e.max())
        quantile.append(np.quantile(e, STRENGTH_QUANTILE))
    scatter_first = np.std(first) / np.mean(first)
    scatter_quantile = np.std(quantile) / np.mean(quantile)
    assert scatter_first > 0.04 and scatter_quantile < 0.015


def test_perturbed_lattice_moves_sites_by_at_most_the_disorder():
    base = perturbed_lattice("square", (0.0, 0.0), (10.0, 8.0), 1.0, 0.0, seed=1)
    p = perturbed_lattice("square", (0.0, 0.0), (10.0, 8.0), 1.0, 0.3, seed=1)
    move = np.linalg.norm(p.positions - base.positions, axis=1)
    assert move.max() <= 0.3 + 1e-12 and move.mean() > 0.1
    assert np.all(p.positions >= 0.0) and np.all(p.positions <= [10.0, 8.0])
    x = base.positions
    inner = np.all((x > 0.5) & (x < [9.5, 7.5]), axis=1)
    np.testing.assert_allclose(base.radii[inner], 0.5)  # the lattice's radii at disorder 0
    assert p.arrangement == "perturbed_square" and p.radii.std() > 0  # polydisperse
    with pytest.raises(ValueError, match="disorder"):
        perturbed_lattice("square", (0.0, 0.0), (10.0, 8.0), 1.0, MAX_DISORDER + 0.01, seed=1)


def test_poisson_disc_mean_spacing_and_minimum_distance():
    p = poisson_disc((0.0, 0.0), (40.0, 30.0), 1.0, seed=4)
    s = periodic_sample("poisson_disc", 4, cells=40)
    d = np.linalg.norm(s.offset, axis=1)
    assert d.min() >= 1.0 / 1.080 * (1 - 1e-12)
    from scipy.spatial import cKDTree

    from pldem.particles import nearest_distances

    nn = cKDTree(s.positions, boxsize=s.box).query(s.positions, k=2)[0][:, 1]
    assert nn.mean() == pytest.approx(1.0, rel=0.02)  # mean nearest distance = spacing
    assert p.volumes.sum() == pytest.approx(40.0 * 30.0)
    s3 = periodic_sample("poisson_disc", 4, cells=10, dim=3)
    nn3 = cKDTree(s3.positions, boxsize=s3.box).query(s3.positions, k=2)[0][:, 1]
    assert nn3.mean() == pytest.approx(1.0, rel=0.03)  # 3D: min distance 1 / 1.052
    assert np.all(p.radii == 0.5 * nearest_distances(p.positions))


def test_same_seed_same_positions_other_seed_other_positions():
    for make in (
        lambda seed: perturbed_lattice("triangular", (0, 0), (12, 9), 1.0, 0.25, seed),
        lambda seed: poisson_disc((0, 0), (12, 9), 1.0, seed),
        lambda seed: poisson_disc((0, 0, 0), (4, 4, 4), 1.0, seed),
    ):
        a, b, c = make(7), make(7), make(8)
        assert a.positions.tobytes() == b.positions.tobytes()
        assert a.radii.tobytes() == b.radii.tobytes()
        assert a.positions.shape != c.positions.shape or not np.array_equal(
            a.positions, c.positions
        )


@pytest.mark.parametrize(
    ("arrangement", "disorder", "cells"),
    [("perturbed_square", 0.3, 32), ("poisson_disc", 0.0, 48)],
)
def test_calibration_holds_on_seeds_it_never_saw(arrangement, disorder, cells):
    """E and f_t measured on fresh samples of unseen seeds are within 3 % of the request.

    The fresh samples hold about 1000 (perturbed square, 32 spacings a side) and 1700
    (Poisson disc, 48 spacings: 0.74 particles per square spacing) particles.
    """
    assert not set(UNSEEN) & set(CALIBRATION_SEEDS)
    cal = calibrate_irregular(E, FT, arrangement, 1.0, disorder=disorder)
    assert cal.method == "homogenisation" and cal.samples == len(CALIBRATION_SEEDS)
    for seed in UNSEEN:
        m = measure(cal, seed, cells=cells)
        print(arrangement, seed, m)
        assert m.youngs_modulus == pytest.approx(E, rel=0.03), seed
        assert m.tensile_strength == pytest.approx(FT, rel=0.03), seed
        # central forces: about 1/3 (reported, not fitted; docs/model.md section 11)
        assert m.poisson_ratio == pytest.approx(NU[arrangement], abs=0.005)
    assert cal.poisson_ratio == pytest.approx(NU[arrangement], abs=0.003)


@pytest.mark.parametrize(
    ("arrangement", "disorder", "nu"),
    [("perturbed_simple_cubic", 0.3, 0.241), ("poisson_disc", 0.0, 0.250)],
)
def test_3d_calibration_holds_on_a_seed_it_never_saw(arrangement, disorder, nu):
    """3D: E and f_t of a fresh sample (seed 100, 12 spacings a side, about 1700
    particles) within 3 % of the request.  Measured 2026-12-20: perturbed simple cubic
    E +0.02 %, f_t +0.16 % (seed 101: +0.16, +0.19 %); Poisson disc -0.86, -0.53 %
    (seed 101: -0.15, +0.28 %); central forces give nu 0.24-0.25 in 3D."""
    cal = calibrate_irregular(E, FT, arrangement, 1.0, disorder=disorder, dim=3)
    assert cal.dim == 3 and cal.samples == len(CALIBRATION_SEEDS)
    m = measure(cal, UNSEEN[0], dim=3, cells=12)
    assert m.youngs_modulus == pytest.approx(E, rel=0.03)
    assert m.tensile_strength == pytest.approx(FT, rel=0.03)
    assert m.poisson_ratio == pytest.approx(nu, abs=0.005)
    assert cal.poisson_ratio == pytest.approx(nu, abs=0.005)


def test_calibration_scales_with_spacing_and_thickness():
    """The constants measured at spacing 2.5 mm and thickness 3 mm meet the request too."""
    cal = calibrate_irregular(E, FT, "perturbed_square", 2.5, thickness=3.0, disorder=0.3)
    m = measure(cal, UNSEEN[0])
    assert m.youngs_modulus == pytest.approx(E, rel=0.03)
    assert m.tensile_strength == pytest.approx(FT, rel=0.03)


SMALL = """
[material]
E = 2.0e4
tensile_strength = 5.0

[particles]
arrangement = "poisson_disc"
spacing = 2.0
seed = {seed}

[geometry]
width = 30.0
height = 20.0

[[geometry.cracks]]
start = [15.0, -1.0]
end = [15.0, 8.0]

[[supports]]
name = "left"
region = "left"
fixed = ["x", "y"]

[[supports]]
name = "right"
region = "right"
fixed = ["y"]
displacement = {{ x = 0.05 }}

[loading]
steps = 6

[output]
every = 6
"""


def test_same_seed_gives_a_bit_identical_run_and_the_seed_is_recorded(tmp_path, capsys):
    from pldem.cli import info as info_cli
    from pldem.cli import run as run_cli

    case = tmp_path / "irregular.toml"
    case.write_text(SMALL.format(seed=5))
    a, b = tmp_path / "a", tmp_path / "b"
    assert run_cli.main([str(case), "-o", str(a), "-q"]) == 0
    assert run_cli.main([str(case), "-o", str(b), "-q"]) == 0
    assert (a / "history.csv").read_bytes() == (b / "history.csv").read_bytes()
    assert "seed = 5" in (a / "case.toml").read_text()
    log = (a / "run.log").read_text()
    assert "poisson_disc, seed 5" in log and "homogenisation" in log
    capsys.readouterr()
    assert info_cli.main([str(case)]) == 0
    out = capsys.readouterr().out
    assert "seed" in out and "homogenisation" in out


def test_another_seed_gives_other_particles():
    from pldem.case import build_setup, parse_case

    one = build_setup(parse_case(SMALL.format(seed=5))).model.particles
    again = build_setup(parse_case(SMALL.format(seed=5))).model.particles
    other = build_setup(parse_case(SMALL.format(seed=6))).model.particles
    assert one.positions.tobytes() == again.positions.tobytes()
    assert one.positions.shape != other.positions.shape or not np.array_equal(
        one.positions, other.positions
    )


@pytest.mark.parametrize(
    ("change", "key"),
    [
        ('arrangement = "hexagonal"', "particles.arrangement"),
        ("seed = -1", "particles.seed"),
        ("seed = 1.5", "particles.seed"),
        ("disorder = 0.2", "particles.disorder"),  # not a perturbed lattice
        ('arrangement = "perturbed_square"\ndisorder = 0.5', "particles.disorder"),
    ],
)
def test_bad_irregular_keys_name_key_and_value(change, key):
    from pldem.case import CaseError, parse_case

    text = SMALL.format(seed=5)
    if change.startswith("seed"):
        text = text.replace("seed = 5", change)
    elif change.startswith("arrangement"):
        text = text.replace('arrangement = "poisson_disc"', change)
    else:
        text = text.replace("seed = 5", "seed = 5\n" + change)
    with pytest.raises(CaseError) as exc:
        parse_case(text)
    message = str(exc.value)
    assert key in message and "\n" not in message


def test_irregular_arrangement_needs_a_seed():
    from pldem.case import CaseError, parse_case

    with pytest.raises(CaseError, match="particles.seed"):
        parse_case(SMALL.format(seed=5).replace("seed = 5\n", ""))


def test_calibrate_command_reports_the_homogenisation(capsys):
    import json

    from pldem.cli import calibrate as calibrate_cli

    argv = ["--E", "2e4", "--ft", "5", "--lattice", "poisson_disc", "--json"]
    assert calibrate_cli.main(argv) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["method"] == "homogenisation" and data["samples"] == len(CALIBRATION_SEEDS)
    assert data["youngs_modulus"] == pytest.approx(E) and 0.30 < data["poisson_ratio"] < 0.36
    bare = ["--E", "2e4", "--Gc", "0.1", "--lattice", "poisson_disc"]  # no --ft
    assert calibrate_cli.main(bare) == 2
    assert "--Gc alone is not calibrated" in capsys.readouterr().err


# -- the many-body term of Eq. 8 on irregular sets ----------------------------------------------
@pytest.mark.parametrize("nu", [0.18, 0.3])
def test_sample_of_disorder_zero_is_the_lattice_with_the_term(nu):
    """One material two ways: a square lattice "perturbed" by 0, homogenised with the term,
    has the E, nu and f_t of the lattice sums (``calibrate``; no fluctuation is left)."""
    from pldem.calibration import calibrate
    from pldem.homogenisation import (
        elastic_response,
        mean_weight,
        sample_term,
        uniaxial_strength,
        voigt_constants,
    )

    cal = calibrate(E, FT, "square", 1.0, poisson_ratio=nu)
    s = periodic_sample("perturbed_square", 0, 0.0, cells=16)
    term = sample_term(s, cal.volumetric_modulus, mean_weight(s))
    el = voigt_constants(elastic_response(s, cal.K0, term), 0)
    assert el.youngs_modulus == pytest.approx(E, rel=1e-9)
    assert el.poisson_ratio == pytest.approx(nu, rel=1e-9)
    ft = uniaxial_strength(s, cal.K0, cal.critical_strain, cal.n, 0, term)
    assert ft == pytest.approx(FT, rel=1e-9)


@pytest.mark.parametrize(
    ("arrangement", "disorder", "cells", "nu"),
    [
        ("perturbed_square", 0.3, 32, 0.18),
        ("perturbed_square", 0.3, 32, 0.3),
        ("poisson_disc", 0.0, 48, 0.18),
    ],
)
def test_many_body_calibration_holds_on_seeds_it_never_saw(arrangement, disorder, cells, nu):
    """With the term fitted to nu, E, nu and f_t of fresh samples are within 3 % of the request."""
    cal = calibrate_irregular(E, FT, arrangement, 1.0, disorder=disorder, poisson_ratio=nu)
    assert cal.volumetric_modulus < 0 and cal.reference_weight > 0  # nu below the pairs' 1/3
    assert cal.poisson_ratio == pytest.approx(nu, abs=1e-7)
    for seed in UNSEEN:
        m = measure(cal, seed, cells=cells)
        print(arrangement, nu, seed, m)
        assert m.youngs_modulus == pytest.approx(E, rel=0.03), seed
        assert m.poisson_ratio == pytest.approx(nu, rel=0.03), seed
        assert m.tensile_strength == pytest.approx(FT, rel=0.03), seed


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_irregular_block_with_the_term_has_the_requested_poisson_ratio(seed):
    """The body, not a sample: nu = 0.18 in the bulk of a 60 x 60 perturbed block under
    uniaxial stress (the term's W_ref comes from the calibration), within 3 %."""
    from _poisson_block import measure as measure_block

    nu, youngs = measure_block("perturbed_square", 60, 0.18, 5.0, seed=seed)
    assert nu == pytest.approx(0.18, rel=0.03)
    assert youngs == pytest.approx(1.0e4, rel=0.05)  # reaction over the core's strain


def test_the_term_on_an_irregular_set_builds_from_the_case():
    from pldem.case import build_setup, parse_case

    text = SMALL.format(seed=5).replace(
        "tensile_strength = 5.0\n", "tensile_strength = 5.0\npoisson = 0.18\n"
    )
    setup = build_setup(parse_case(text + "\n[potential]\nmany_body = true\n"))
    term, cal = setup.model.volumetric, setup.calibration
    assert term is not None and cal.method == "homogenisation"
    assert term.modulus == cal.volumetric_modulus < 0
    # spacing 2: W_ref is the samples' mean at spacing 1 times 4; the bulk is not weakened
    W_bulk = term.normaliser >= cal.reference_weight
    V = setup.model.particles.volumes
    np.testing.assert_allclose(
        term.stiffness[W_bulk], term.modulus * V[W_bulk] / term.normaliser[W_bulk] ** 2
    )
    assert 0.2 < W_bulk.mean() < 0.8


# -- bonds with strength and fracture energy on irregular sets -----------------------------------
GF = 0.05  # N/mm: l_ch = E G_f / f_t^2 = 40 mm, 40 spacings


@pytest.mark.parametrize("nu", [None, 0.18])
def test_softening_calibration_holds_on_seeds_it_never_saw(nu):
    """f_t and G_f together (and nu with the term): the samples' bonds cut per area
    dissipate G_f, and E, nu and the peak stress of fresh samples (48 spacings a side:
    the peak scatters more than the quantile, docs/model.md section 11) within 3 %."""
    from pldem.calibration import fracture_properties

    cal = calibrate_irregular(E, FT, "perturbed_square", 1.0, disorder=0.3, poisson_ratio=nu,
                              fracture_energy=GF, softening="exponential")  # fmt: skip
    assert cal.softening == "exponential" and cal.tail > 0
    assert fracture_properties(cal).fracture_energy == pytest.approx(GF, rel=1e-6)
    for seed in UNSEEN if nu is None else UNSEEN[:2]:
        m = measure(cal, seed, cells=48)
        print(nu, seed, m)
        assert m.youngs_modulus == pytest.approx(E, rel=0.03), seed
        assert m.tensile_strength == pytest.approx(FT, rel=0.03), seed
        if nu is not None:
            assert m.poisson_ratio == pytest.approx(nu, rel=0.03), seed


def test_softening_sample_peaks_above_its_quantile_stress_and_is_resolved(monkeypatch):
    """With softening bonds the strength is the sample's peak stress, past the 1 % point
    (bonds past s_d keep part of their force), and the peak search's 2 % steps with its
    parabola resolve it to 1e-4 of a search with steps four times finer."""
    import pldem.homogenisation as h

    s = periodic_sample("perturbed_square", 0, 0.3, cells=16)
    quantile = h.uniaxial_strength(s, 1.0, 1e-4, 2.0, 0)
    peak = h.uniaxial_strength(s, 1.0, 1e-4, 2.0, 0, None, "exponential", 10.0)
    assert 1.05 * quantile < peak < 1.3 * quantile
    monkeypatch.setattr(h, "PEAK_STEP", h.PEAK_STEP / 4)
    fine = h.uniaxial_strength(s, 1.0, 1e-4, 2.0, 0, None, "exponential", 10.0)
    assert peak == pytest.approx(fine, rel=1e-4)


def _irregular_strip(spacing, seed, W=40.0, lig=20.0, rows=6):
    """The double-edge-notched strip of tests/test_softening.py on a perturbed square set:
    ligament ``lig`` between notch tips inside the set, grips ``rows`` spacings apart."""
    from pldem import DirichletSet, LennardJonesLaw, build_model, find_pairs

    grip = 2.5 * spacing
    H = 2 * grip + (rows + 1) * spacing
    particles = perturbed_lattice("square", (0.0, 0.0), (W, H), spacing, 0.3, seed=seed)
    y_c, c1 = 0.5 * H, 0.5 * (W - lig)
    cracks = [np.array([[-1.0, y_c], [c1, y_c]]), np.array([[c1 + lig, y_c], [W + 1.0, y_c]])]
    cal = calibrate_irregular(E, FT, "perturbed_square", spacing, axis=1, disorder=0.3,
                              fracture_energy=GF, softening="exponential")  # fmt: skip
    law = LennardJonesLaw(cal.K0, cal.n, cal.critical_strain, 3.0, cal.softening, cal.tail)
    x, y = particles.positions.T
    bottom, top = np.flatnonzero(y < grip), np.flatnonzero(y > H - grip)
    sets = [
        DirichletSet("bottom", bottom, (1,), (0.0,)),
        DirichletSet("pin", [bottom[np.argmin(x[bottom])]], (0,), (0.0,)),
        DirichletSet("top", top, (1,), (1.0,)),
    ]
    return build_model(particles, find_pairs(particles, 5.0, cracks), law, sets), cal


@pytest.mark.parametrize(
    ("spacing", "seed", "measured"), [(1.0, 1, 1.067), (1.0, 2, 1.208), (0.625, 1, 1.028),
                                      (0.625, 2, 1.347)],
)  # fmt: skip
def test_irregular_strip_dissipates_as_documented(spacing, seed, measured):
    """Pulled apart, the strip on an irregular set dissipates G_f per ligament area times
    the factor docs/model.md section 11 reports (to 1 %): more than G_f, by 3 to 35 %
    with the seed, because the crack is rough and bonds beside it soften too."""
    from pldem import LoadHistoryRunner

    model, cal = _irregular_strip(spacing, seed)
    final = 4.0 * cal.final_strain * 2.5 * spacing
    runner = LoadHistoryRunner(model, np.linspace(0, final, 301)[1:], "cholmod")
    hist = runner.run()
    assert not runner.stopped_reason
    assert abs(hist[-1].reaction) < 6e-3 * max(abs(h.reaction) for h in hist)  # separated
    assert hist[-1].dissipated / (GF * 20.0) == pytest.approx(measured, rel=0.01)
