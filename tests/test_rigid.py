"""Rigid platens (``[[rigid_bodies]]``, :mod:`pldem.rigid`): a row of prescribed wall
particles touching the body through the contact law of Eqs. 9-10.

What is asserted: at first contact the platen is a spring of ``K0`` per touching
particle in series with the body (the same body loaded by its top row); the platen's
reaction balances the support's; the energy balance closes as the steps shrink;
a held platen stops a body pushed onto it; bad tables fail with one line.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from _builders import SOLID_3D

from pldem.bonds import CutCause
from pldem.case import build_setup, parse_case
from pldem.cli import main

BODY = """
[material]
E = 2.0e4
tensile_strength = 5.0
[particles]
spacing = 1.0
[geometry]
width = 10.0
height = 10.0
[potential]
horizon = 5.0
"""
BLOCK = (
    BODY
    + """[[supports]]
name = "bottom"
region = "bottom"
fixed = ["x", "y"]
"""
)
PLATEN = """
[[rigid_bodies]]
name = "platen"
point = [5.0, 10.5]          # the top row's surface (particles of radius 0.5 at y = 10)
normal = [0.0, -1.0]
width = 20.0
displacement = { y = DISP }
"""
TOP = """
[[supports]]
name = "top"
region = "top"
displacement = { y = DISP }
"""


def run(text: str, disp: float, loading: str):
    setup = build_setup(parse_case(BLOCK + text.replace("DISP", repr(disp)) + loading))
    records = setup.make_runner().run()
    assert len(records) == setup.load_factors.size
    return setup, records


def test_wall_particles_touch_and_bond_to_nothing():
    setup = build_setup(parse_case(BLOCK + PLATEN.replace("DISP", "-0.001")))
    model = setup.model
    n_body = 11 * 11
    assert model.particles.count == n_body + 21  # 20 mm of platen at 1 mm
    walls = model.constraints[-1]
    assert walls.name == "platen" and walls.indices.min() == n_body and walls.components == (0, 1)
    rigid = model.pairs.cut_by == CutCause.RIGID
    assert rigid.any() and not model.pairs.bonded[rigid].any()
    assert np.all(model.pairs.i[rigid] < n_body) and np.all(model.pairs.j[rigid] >= n_body)
    assert not np.any((model.pairs.i >= n_body) & (model.pairs.j >= n_body))  # no wall-wall pair
    # at rest every pair carries no force: the touching ones sit exactly at contact
    gap = model.constants.contact_gap[rigid]
    assert np.count_nonzero(gap == 0.0) == 11  # the top row, one wall particle each


def test_first_contact_is_k0_per_particle_in_series_with_the_body():
    """1 / k = 1 / k_body + 1 / (11 K0) at a displacement of 1e-6 mm, ``k_body`` the
    block's with its top row moved uniformly.  That series value is an upper bound:
    under the platen the top row is free to move unevenly, which only softens.
    Measured: 0.31 % below it, the same at 1e-7 and 1e-8 mm (not the contact's
    stiffening, which would raise ``k``)."""
    d = -1e-6
    setup, rec = run(PLATEN, d, "[loading]\nsteps = 1\n")
    k = rec[-1].reaction / rec[-1].displacement
    _, rec_top = run(TOP, d, "[loading]\nsteps = 1\n")
    k_body = rec_top[-1].reaction / rec_top[-1].displacement
    k_contact = 11 * setup.model.law.K0
    expected = 1.0 / (1.0 / k_body + 1.0 / k_contact)
    print(k, k_body, k_contact, expected)
    assert expected * (1 - 0.01) < k < expected
    assert k < 0.9 * k_body  # the contact is a real compliance here, not round-off


def test_reaction_balances_the_support_and_the_energy_balance_closes():
    """The platen's reaction is the support's to round-off; the trapezoidal work's error
    falls at second order with the step (the contact law is strongly convex)."""
    errors = []
    for steps in (10, 20):
        _, rec = run(PLATEN, -0.004, f"[loading]\nsteps = {steps}\n")
        for r in rec:
            top, bottom = r.reactions["platen"][1], r.reactions["bottom"][1]
            assert top == pytest.approx(-bottom, rel=1e-7, abs=1e-9)
        last = rec[-1]
        assert last.broken_bonds == 0
        errors.append(abs(last.external_work - last.energy) / last.energy)
    print(errors)
    assert errors[1] < 0.3 * errors[0] and errors[1] < 5e-3


def test_a_held_platen_stops_the_body():
    """The block pushed down by its top row onto a held platen under it (the top row
    holds the rigid modes): the platen takes the load, without it nothing would."""
    text = (
        BODY
        + """[[supports]]
name = "top"
region = "top"
fixed = ["x"]
displacement = { y = -0.002 }
[[rigid_bodies]]
name = "base"
point = [5.0, -0.5]
normal = [0.0, 1.0]
width = 20.0
[loading]
load_factors = [1e-4, 1.0]
"""
    )
    setup = build_setup(parse_case(text))
    rec = setup.make_runner().run()
    top, base = rec[-1].reactions["top"][1], rec[-1].reactions["base"][1]
    assert top < 0 < base and base == pytest.approx(-top, rel=1e-7)


@pytest.mark.parametrize(
    ("change", "key"),
    [
        (('name = "platen"', 'name = "bottom"'), "rigid_bodies[0].name"),
        (("normal = [0.0, -1.0]", "normal = [0.0, 0.0]"), "rigid_bodies[0].normal"),
        (("point = [5.0, 10.5]", "point = [5.0, 10.5, 0.0]"), "rigid_bodies[0].point"),
        (("width = 20.0", "width = 0.0"), "rigid_bodies[0].width"),
        (
            ("displacement = { y = DISP }", "displacement = { z = 0.1 }"),
            "rigid_bodies[0].displacement.z",
        ),
        (('name = "platen"', 'name = "platen"\ntype = "cylinder"'), "rigid_bodies[0].type"),
    ],
)
def test_bad_rigid_bodies_name_key_and_value(tmp_path, capsys, change, key):
    case = tmp_path / "bad.toml"
    case.write_text(BLOCK + PLATEN.replace(*change).replace("DISP", "-0.001"))
    assert main(["run", str(case), "-o", str(tmp_path / "out"), "-q"]) == 2
    err = capsys.readouterr().err
    assert key in err and err.count("\n") == 1 and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_brazilian_disc_splits_along_the_loaded_diameter(tmp_path):
    """``cases/brazilian_disc.toml`` as shipped (about 15 s): the first bond breaks at the
    centre at 2 P / (pi D t) = 1.207 f_t (1.08 f_t at the centre by Hondros' solution for
    the 32.5-degree loading arc), and one cascade splits the disc along the diameter."""
    import csv
    import math

    from pldem.output import read_csv_columns

    case = Path(__file__).resolve().parent.parent / "cases" / "brazilian_disc.toml"
    assert main(["run", str(case), "-o", str(tmp_path / "out"), "-q"]) == 0
    h = read_csv_columns(tmp_path / "out" / "history.csv")
    first = int(np.flatnonzero(h["broken_bonds"] > 0)[0])
    P = abs(h["reaction_before_fracture"][first])
    D, t, ft = 50.0, 1.0, 3.0
    ratio = 2 * P / (math.pi * D * t) / ft
    alpha = math.asin(7.0 / 25.0)
    hondros = ratio * (math.sin(2 * alpha) - alpha) / alpha
    print(P, ratio, hondros)
    assert 1.1 < ratio < 1.3  # measured 1.207
    assert abs(hondros - 1.0) < 0.1  # measured 1.08
    # the platens' reactions balance; the symmetry support carries nothing
    np.testing.assert_allclose(
        h["reaction_top_platen_y"], -h["reaction_bottom_platen_y"], atol=1e-8
    )
    assert np.abs(h["reaction_centre_y"]).max() < 1e-9 * P
    setup = build_setup(parse_case(case.read_text()))
    x = setup.model.particles.positions
    with open(tmp_path / "out" / "removals.csv") as f:
        rows = [r for r in csv.DictReader(f) if int(r["step"]) == int(h["step"][first])]
    i = np.array([int(r["i"]) for r in rows])
    j = np.array([int(r["j"]) for r in rows])
    mid = 0.5 * (x[i] + x[j])
    assert np.linalg.norm(mid[0]) <= 1.0  # the first bond: at the centre
    assert np.abs(mid[:, 0]).max() <= 2.5  # the crack: along the loaded diameter
    assert mid[:, 1].min() < -14 and mid[:, 1].max() > 14  # measured -16 .. 16


def test_a_3d_platen_is_a_square_grid_that_balances_the_support():
    """3D: a 4 mm cube (simple cubic, spacing 1) pressed by a square platen of side 6 mm:
    7 x 7 wall particles on the plane z = 4.5, contact with the 25 particles of the top
    face only, and the platen's reaction is the support's."""
    text = (
        SOLID_3D
        + """lower = [0.0, 0.0, 0.0]
upper = [4.0, 4.0, 4.0]
[potential]
horizon = 5.0
[[supports]]
name = "bottom"
region = "back"
fixed = ["x", "y", "z"]
[[rigid_bodies]]
name = "platen"
point = [2.0, 2.0, 4.5]
normal = [0.0, 0.0, -1.0]
width = 6.0
displacement = { z = -1e-4 }
[loading]
steps = 2
"""
    )
    setup = build_setup(parse_case(text))
    model = setup.model
    walls = model.constraints[-1]
    assert walls.indices.size == 49
    w = model.particles.positions[walls.indices]
    np.testing.assert_allclose(w[:, 2], 5.0)  # centres a radius behind the surface
    rigid = model.pairs.cut_by == CutCause.RIGID
    touching = rigid & (model.constants.contact_gap == 0.0)
    assert np.count_nonzero(touching) == 25
    rec = setup.make_runner().run()
    top, bottom = rec[-1].reactions["platen"][2], rec[-1].reactions["bottom"][2]
    assert top > 0 > bottom or top < 0 < bottom
    assert top == pytest.approx(-bottom, rel=1e-7)
