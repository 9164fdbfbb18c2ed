"""Granular assemblies: cohesionless bodies (``potential.bonds = false``) and ``pldem.packing``.

What is asserted: a cohesionless body has no bond and carries no force at rest; the
hexagonal packing of ``cases/granular_packing_compression.toml`` between nesting platens
follows the analytic response of its contact chains (the nonlinear law of Eq. 10 on 20
contacts, geometry included) to round-off, with the side walls' reaction that the chains'
thrust implies; the regular packings are the lattices they claim to be; the gravity
deposition is seeded, bit for bit, leaves no two discs overlapping, rests every disc, and
fills 0.80-0.85 of the plane for equal discs (Visscher-Bolsterli-type deposition, about
0.82); bad keys fail with one line.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from pldem import pair_laws as pl
from pldem.bonds import CutCause
from pldem.case import build_setup, read_case
from pldem.cli import main
from pldem.packing import (
    cubic_packing,
    deposit_discs,
    fcc_packing,
    hexagonal_packing,
    overlaps,
    packing_fraction,
    square_packing,
)
from pldem.particles import lattice_box

CASE = Path(__file__).resolve().parent.parent / "cases" / "granular_packing_compression.toml"
H = math.sqrt(3.0) / 2.0  # row pitch of the packing (mm)


def analytic_platen_force(model, closing: float) -> tuple[float, float]:
    """Platen force (N) and one side wall's (N) of the affinely compressed hexagonal packing.

    The 8 contacts of every inclined chain from platen to platen shorten alike: each row
    closes by ``d = closing / 8``, an inclined contact has length
    ``r = sqrt(1/4 + (H - d)^2)`` and pushes with ``|F(r - 1)|`` of Eq. 10; the top
    platen bears on 20 contacts, each side wall on the 4 end discs of the even rows,
    each pushed by two contacts.
    """
    law = model.law
    s_c = law.critical_strain / (pl.peak_ratio(law.n) - 1.0)  # touching length 1 mm
    c = pl.contact_coefficient(law.K0, s_c, law.contact_exponent)
    d = closing / 8.0
    r = math.sqrt(0.25 + (H - d) ** 2)
    force = abs(float(pl.contact_force(s_c + (r - 1.0), s_c, c, law.contact_exponent)))
    return 20.0 * force * (H - d) / r, 4.0 * 2.0 * force * 0.5 / r


def test_cohesionless_body_has_no_bond_and_no_force_at_rest():
    setup = build_setup(read_case(str(CASE)))
    model = setup.model
    body = model.particles.count - 20  # two platens of 10 wall particles
    assert body == 74 and model.closed_at_touch
    # the bonded lattice's calibration (E = 1e4 MPa, f_t = 2 MPa): K0 and the hard core
    assert model.law.K0 == pytest.approx(1082.53, rel=1e-5)
    assert np.all(model.constants.contact_s == pytest.approx(1.620e-3, rel=1e-3))
    assert not model.pairs.bonded.any()
    inner = model.pairs.j < body
    assert np.all(model.pairs.cut_by[inner] == CutCause.COHESIONLESS)
    assert np.all(model.pairs.cut_by[~inner] == CutCause.RIGID)
    # every touching pair sits exactly at contact: 67 in rows, 6 x 20 between them, 2 x 20
    # with the platens
    touching = np.flatnonzero(model.constants.contact_gap == 0.0)
    assert touching.size == 67 + 120 + 40
    from pldem.assembly import internal_force, pair_response
    from pldem.state import initial_state

    state = initial_state(model)
    response = pair_response(model, state.u, state.intact)
    assert np.all(internal_force(model, response) == 0.0)
    # and the touching pairs carry K0, so the packing at rest has a tangent
    assert np.all(response.K[touching] == pytest.approx(model.law.K0))


def test_hexagonal_packing_between_platens_matches_its_contact_chains():
    """The case as shipped: 10 steps to a closing of 6 um (the contacts shorten by 40 % of
    their hard-core distance, the secant stiffness triples); the platen force is the
    analytic one within 1e-9, the side walls' too, the symmetry support carries nothing."""
    setup = build_setup(read_case(str(CASE)))
    records = setup.make_runner().run()
    assert len(records) == 10
    for rec in records:
        closing = -2.0 * rec.displacement
        platen, wall = analytic_platen_force(setup.model, closing)
        assert -rec.reaction == pytest.approx(platen, rel=1e-9)
        assert rec.reactions["bottom_platen"][1] == pytest.approx(platen, rel=1e-9)
        assert rec.reactions["left"][0] == pytest.approx(wall, rel=1e-9)
        assert abs(rec.reactions["centre"][1]) < 1e-9 * platen
    # the law stiffens: the last secant is about 3 x the initial slope 20 (3/4) K0 / 8
    slope = 20.0 * 0.75 * setup.model.law.K0 / 8.0
    secant = -records[-1].reaction / 0.006
    assert 2.8 < secant / slope < 3.2


def test_regular_packings_are_the_lattices():
    x, r = hexagonal_packing(0.5, 11, 7)
    lattice = lattice_box("triangular", (0.0, 0.0), (10.5, 5.2), 1.0)
    assert np.allclose(np.sort(x, axis=0), np.sort(lattice.positions, axis=0), atol=1e-12)
    assert overlaps(x, r) < 1e-12
    # windows of whole periods: exactly pi / (2 sqrt 3) and pi / 4; any window: within 1 %
    hexagonal, square = hexagonal_packing(0.5, 40, 46), square_packing(0.5, 40, 40)
    dense, loose = math.pi / (2.0 * math.sqrt(3.0)), math.pi / 4.0
    assert packing_fraction(*hexagonal, (5.0, 4 * H), (30.0, 32 * H)) == pytest.approx(dense)
    assert packing_fraction(*square, (5.0, 5.0), (30.0, 30.0)) == pytest.approx(loose)
    assert packing_fraction(*hexagonal, (5.1, 4.3), (30.0, 30.0)) == pytest.approx(dense, 0.01)
    assert packing_fraction(*square, (5.2, 5.3), (30.1, 30.0)) == pytest.approx(loose, 0.01)
    for centres, radii, count in (
        (*cubic_packing(0.5, (3, 4, 5)), 60),
        (*fcc_packing(0.5, (2, 2, 2)), 63),
    ):
        assert centres.shape == (count, 3) and overlaps(centres, radii) < 1e-12
        d = np.linalg.norm(centres[:, None] - centres[None], axis=2)
        np.fill_diagonal(d, np.inf)
        assert d.min(axis=1) == pytest.approx(1.0)  # every sphere touches a neighbour


@pytest.mark.parametrize("radius", [0.5, (0.4, 0.6)])
def test_deposition_is_seeded_rests_every_disc_and_overlaps_none(radius):
    a = deposit_discs(300, 15.0, radius, seed=7)
    b = deposit_discs(300, 15.0, radius, seed=7)
    assert all(np.array_equal(u, v) for u, v in zip(a, b))  # bit for bit
    assert not np.array_equal(a[0], deposit_discs(300, 15.0, radius, seed=8)[0])
    centres, radii = a
    assert overlaps(centres, radii) < 1e-12
    assert np.all(centres[:, 1] >= radii * (1.0 - 1e-12))  # above the floor
    assert np.all((centres[:, 0] >= radii * (1 - 1e-12)) & (centres[:, 0] <= 15.0 - radii + 1e-12))
    # every disc rests: on the floor, or touching at least one disc below its centre
    d = np.linalg.norm(centres[:, None] - centres[None], axis=2)
    touch = np.abs(d - (radii[:, None] + radii[None])) < 1e-9
    below = touch & (centres[None, :, 1] < centres[:, None, 1])
    on_floor = np.abs(centres[:, 1] - radii) < 1e-9
    assert np.all(on_floor | below.any(axis=1))


@pytest.mark.parametrize(("radius", "band"), [(0.5, (0.80, 0.85)), ((0.4, 0.6), (0.79, 0.84))])
def test_deposited_packing_fraction(radius, band):
    """Away from the floor, the walls and the loose top: about 0.82 for equal discs."""
    fractions = []
    for seed in (1, 2, 3):
        centres, radii = deposit_discs(500, 20.0, radius, seed=seed)
        top = float(centres[:, 1].max())
        fractions.append(packing_fraction(centres, radii, (2.0, 2.0), (18.0, top - 5.0)))
    assert band[0] < float(np.mean(fractions)) < band[1]


@pytest.mark.parametrize(
    ("change", "key"),
    [
        ("bonds = false\nmany_body = true", "potential.many_body"),
        ("bonds = false\ncontact = false", "potential.contact"),
        ('bonds = "no"', "potential.bonds"),
    ],
)
def test_bad_granular_keys_fail_with_one_line(tmp_path, capsys, change, key):
    case = tmp_path / "bad.toml"
    old = "bonds = false               # cohesionless: a granular assembly"
    case.write_text(CASE.read_text().replace(old, change))
    assert main(["run", str(case), "-o", str(tmp_path / "out"), "-q"]) == 2
    err = capsys.readouterr().err
    assert key in err and err.count("\n") == 1 and "Traceback" not in err


def isotropic_compression(centres, radii, width, strain, margin=1.5):
    """Compress a packing by moving its outer shell affinely (``u = strain (x - x0)``).

    The discs within ``margin`` (mm) of the floor, the walls (x = 0, ``width``) or
    within ``2 margin`` of the top are prescribed, the others free; every pair is
    contact-only (``closed_at_touch``), K0 = 1000 N/mm, critical strain 5e-4.
    Returns the model, the records of 10 equal steps, the runner and the energy (N mm)
    of the affine field at full strain (an upper bound of the equilibrium's: the
    affine field is admissible and equilibrium minimises the energy).
    """
    from pldem.bonds import PairTable, find_pairs
    from pldem.constraints import DirichletSet
    from pldem.loading import LoadHistoryRunner
    from pldem.model import build_model
    from pldem.pair_laws import LennardJonesLaw
    from pldem.particles import Particles

    top = float(centres[:, 1].max())
    particles = Particles(centres, radii, math.pi * radii**2, "custom", 1.0, 1.0)
    found = find_pairs(particles, 2.5)
    pairs = PairTable(
        found.i, found.j, found.length, np.zeros(found.count, dtype=bool),
        np.full(found.count, CutCause.COHESIONLESS, dtype=np.int8),
    )  # fmt: skip
    x, y = centres[:, 0], centres[:, 1]
    inner = (x > margin) & (x < width - margin) & (y > margin) & (y < top - 2.0 * margin)
    centre = np.array([0.5 * width, 0.5 * top])
    sets = tuple(
        DirichletSet(f"s{k}", np.array([k]), (0, 1), tuple(strain * (centres[k] - centre)))
        for k in np.flatnonzero(~inner)
    )
    law = LennardJonesLaw(1000.0, 2.0, 5e-4)
    model = build_model(particles, pairs, law, sets, closed_at_touch=True)
    runner = LoadHistoryRunner(model, np.linspace(0.1, 1.0, 10), loaded=sets[-1].name)
    records = runner.run()
    c = model.constants
    gap = np.linalg.norm(c.offset * (1.0 + strain), axis=1) - pairs.length + c.contact_gap
    q = gap < 0.0
    affine = pl.contact_energy(c.contact_s[q] + gap[q], c.contact_s[q], c.contact_c[q], 3.0)
    return model, records, runner, float(affine.sum())


def test_compression_of_the_packings_against_the_affine_bound():
    """Isotropic compression (strain 2e-4, 12 % of the contacts' hard core) through an
    affinely moved shell: the hexagonal packing deforms affinely (its energy is the affine
    one to 1e-9); the deposited one relaxes below that bound, to 0.82 of it (Voigt's
    bound, by the minimum of the potential energy; seed 3, 150 equal discs).  Both
    energies match the work of the shell (trapezoidal rule, 0.2 %)."""
    hexagonal = hexagonal_packing(0.5, 11, 13)
    _, records, _, affine = isotropic_compression(*hexagonal, 10.0, -2e-4)
    assert len(records) == 10
    assert records[-1].energy == pytest.approx(affine, rel=1e-9)
    centres, radii = deposit_discs(150, 10.0, 0.5, seed=3)
    _, records, runner, affine = isotropic_compression(centres, radii, 10.0, -2e-4)
    assert len(records) == 10 and not runner.stopped_reason
    energy = records[-1].energy
    assert 0.75 * affine < energy < affine
    assert records[-1].external_work == pytest.approx(energy, rel=2e-3)


def test_info_counts_the_cohesionless_pairs(capsys):
    import re

    assert main(["info", str(CASE)]) == 0
    out = capsys.readouterr().out
    assert re.search(r"\n  bonded +0\s", out) and re.search(r"\n    cohesionless +504\s", out)
    assert re.search(r"\n    rigid bodies +132\s", out)


def test_touching_contacts_join_the_pieces_and_a_rattler_is_frozen():
    """Section 7's pieces of a granular body are joined by touching contacts: a disc that
    touches nothing (0.33 mm off the packing) is a free fragment, the rest is held."""
    from pldem.bonds import PairTable, find_pairs
    from pldem.constraints import DirichletSet
    from pldem.model import build_model
    from pldem.pair_laws import LennardJonesLaw
    from pldem.particles import Particles
    from pldem.state import initial_state

    centres, radii = hexagonal_packing(0.5, 4, 3)
    centres = np.vstack([centres, [[4.6, 0.0]]])  # 0.33 mm from the nearest disc (3.5, 0.87)
    radii = np.append(radii, 0.5)
    particles = Particles(centres, radii, math.pi * radii**2, "custom", 1.0, 1.0)
    found = find_pairs(particles, 5.0)
    pairs = PairTable(
        found.i, found.j, found.length, np.zeros(found.count, dtype=bool),
        np.full(found.count, CutCause.COHESIONLESS, dtype=np.int8),
    )  # fmt: skip
    law = LennardJonesLaw(1000.0, 2.0, 5e-4)
    held = (DirichletSet("floor", np.arange(4), (0, 1), (0.0, 0.0)),)
    granular = build_model(particles, pairs, law, held, closed_at_touch=True)
    active = initial_state(granular).active
    assert active[:12].all() and not active[12]
    # without the granular rule nothing but the held row would be active
    assert initial_state(build_model(particles, pairs, law, held)).active.sum() == 4
