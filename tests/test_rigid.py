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
INDENTER = """
[[rigid_bodies]]
name = "indenter"
type = "cylinder"
center = [5.0, 13.5]         # its lowest wall particle touches the top row's middle one
radius = 3.0
displacement = { y = -0.001 }
"""
TOP = """
[[supports]]
name = "top"
region = "top"
displacement = { y = DISP }
"""


CUBE_3D = (
    SOLID_3D
    + """lower = [0.0, 0.0, 0.0]
upper = [4.0, 4.0, 4.0]
[potential]
horizon = 5.0
[[supports]]
name = "bottom"
region = "back"
fixed = ["x", "y", "z"]
"""
)
"""A 4 mm cube (simple cubic, spacing 1 mm) clamped on its back face, z = 0."""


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
        (('name = "platen"', 'name = "platen"\ntype = "sphere"'), "rigid_bodies[0].type"),
        (('name = "platen"', 'name = "platen"\ntype = "cylinder"'), "rigid_bodies[0].point"),
        (("width = 20.0", "width = 20.0\nfriction = -0.1"), "rigid_bodies[0].friction"),
        (("width = 20.0", "width = 20.0\nfriction = 0.3"), "rigid_bodies[0].friction"),
        (("width = 20.0", "width = 20.0\nradius = 3.0"), "rigid_bodies[0].radius"),
        ((INDENTER, INDENTER.replace("radius = 3.0\n", "")), "rigid_bodies[0].radius"),
        ((INDENTER, INDENTER.replace("radius = 3.0", "radius = 0.4")), "rigid_bodies[0].radius"),
        ((INDENTER, INDENTER.replace("radius = 3.0", "radius = 0.0")), "rigid_bodies[0].radius"),
        ((INDENTER, INDENTER + "arc = [90.0, 90.0]\n"), "rigid_bodies[0].arc"),
        ((INDENTER, INDENTER + "arc = [0.0, 400.0]\n"), "rigid_bodies[0].arc"),
        ((INDENTER, INDENTER + "arc = [0.0]\n"), "rigid_bodies[0].arc"),
        ((INDENTER, INDENTER + "axis = [0.0, 0.0, 1.0]\n"), "rigid_bodies[0].axis"),
        ((INDENTER, INDENTER + "length = 2.0\n"), "rigid_bodies[0].length"),
        ((INDENTER, INDENTER + "width = 2.0\n"), "rigid_bodies[0].width"),
        ((INDENTER, INDENTER.replace("[5.0, 13.5]", "[5.0, 13.5, 0.0]")), "rigid_bodies[0].center"),
        ((INDENTER, INDENTER.replace("[5.0, 13.5]", "[5.0, 40.0]")), "rigid_bodies"),
        ((INDENTER, INDENTER.replace("[5.0, 13.5]", "[5.0, 12.0]")), "rigid_bodies[0].center"),
    ],
)
def test_bad_rigid_bodies_name_key_and_value(tmp_path, capsys, change, key):
    """The platen's table, or the indenter's in place of it (INDENTER replaced), broken
    one key at a time; a friction on an implicit run is refused (explicit runs only)."""
    case = tmp_path / "bad.toml"
    text = PLATEN if change[0] != INDENTER else INDENTER
    case.write_text(BLOCK + text.replace(*change).replace("DISP", "-0.001"))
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
        CUBE_3D
        + """[[rigid_bodies]]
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


# -- cylinders -----------------------------------------------------------------------------
BEAM = """
[material]
E = 2.0e4
tensile_strength = 50.0
[particles]
spacing = 1.0
[geometry]
width = 40.0
height = 6.0
[potential]
horizon = 5.0
[[supports]]
name = "load"
region = { xmin = 18.9, xmax = 21.1, ymin = 5.9, ymax = 6.1 }
fixed = ["x"]
displacement = { y = -1e-5 }
[loading]
steps = 1
loaded_set = "load"
"""
POINT_SUPPORTS = """
[[supports]]
name = "left"
region = { xmin = 1.9, xmax = 2.1, ymin = -0.1, ymax = 0.1 }
fixed = ["y"]
[[supports]]
name = "right"
region = { xmin = 37.9, xmax = 38.1, ymin = -0.1, ymax = 0.1 }
fixed = ["y"]
"""
ROLLERS = """
[[rigid_bodies]]
name = "left"
type = "cylinder"
center = [2.0, -3.5]        # its top at y = -0.5, the bottom row's surface
radius = 3.0
arc = [0.0, 180.0]          # the half facing the beam
[[rigid_bodies]]
name = "right"
type = "cylinder"
center = [38.0, -3.5]
radius = 3.0
arc = [0.0, 180.0]
"""


def test_three_point_bending_on_rollers_is_the_point_supported_beam_in_series_with_k0():
    """A 40 x 6 mm beam (41 x 7 particles) bent by its three top-middle particles over a
    span of 36 mm.  On two held rollers (radius 3 mm, upper half-circles) each roller
    touches the one particle above its crest, so the beam is the point-supported one in
    series with two contact springs of ``K0`` carrying half the load each:
    ``1 / k = 1 / k_points + 1 / (2 K0)``.  Measured: 1.0e-5 relative (the contact law's
    stiffening over the 10 nm step), the rollers 10.5 % softer than the points; each
    roller carries half the load and their sum is the loader's."""
    points = build_setup(parse_case(BEAM + POINT_SUPPORTS)).make_runner().run()[-1]
    setup = build_setup(parse_case(BEAM + ROLLERS))
    model = setup.model
    rigid = model.pairs.cut_by == CutCause.RIGID
    assert np.count_nonzero(rigid & (model.constants.contact_gap == 0.0)) == 2
    rollers = setup.make_runner().run()[-1]
    k_points = points.reaction / points.displacement
    k = rollers.reaction / rollers.displacement
    expected = 1.0 / (1.0 / k_points + 1.0 / (2.0 * model.law.K0))
    print(k_points, k, expected)
    assert k == pytest.approx(expected, rel=1e-4)
    assert k < 0.95 * k_points  # the contacts are a real compliance here
    load = rollers.reactions["load"][1]
    left, right = rollers.reactions["left"][1], rollers.reactions["right"][1]
    assert left == pytest.approx(right, rel=1e-7) and left + right == pytest.approx(-load, rel=1e-7)


def test_cylinder_wall_particles_lie_on_the_circle_and_the_arc():
    """2D: the wall particles' outer surfaces are on the circle (to 1e-12 mm), at most a
    spacing apart; an arc keeps only its angles, both ends included."""
    from pldem.rigid import RigidCylinder, cylinder_positions

    full = RigidCylinder("c", (1.0, -2.0), 3.0, (0.0, 0.0))
    w = cylinder_positions(full, 1.0)
    radius = np.linalg.norm(w - [1.0, -2.0], axis=1) + 0.5
    np.testing.assert_allclose(radius, 3.0, rtol=0, atol=1e-12)
    assert w.shape[0] == 16  # ceil(2 pi 2.5 / 1)
    gaps = np.linalg.norm(w - np.roll(w, 1, axis=0), axis=1)
    assert gaps.max() <= 1.0 and gaps.min() > 0.95
    arc = cylinder_positions(RigidCylinder("c", (0.0, 0.0), 3.0, (0.0, 0.0), arc=(0.0, 180.0)), 1.0)
    angle = np.degrees(np.arctan2(arc[:, 1], arc[:, 0]))
    assert angle.min() == pytest.approx(0.0, abs=1e-12) and angle.max() == pytest.approx(180.0)
    assert np.all(arc[:, 1] >= -1e-12)


def test_a_2d_indenter_is_k0_in_series_with_a_point_load_and_stiffens():
    """A circular indenter (radius 3 mm) pushed into the 10 x 10 mm block: at first contact
    (1 nm) it touches the top row's middle particle only, so it is one contact of ``K0`` in
    series with the block loaded by that particle: ``1 / k = 1 / k_point + 1 / K0``
    (measured: 4.6e-4 above it); pushed in to 2 um it stiffens (more particles meet the circle and
    each contact stiffens: the secant stiffness 2.9 times the first, no bond broken), its
    reaction is the support's at every step, and Newton needs at most 2 more iterations a
    step than with the top row pushed."""
    first = run(INDENTER.replace("-0.001", "-1e-6"), 0.0, "[loading]\nsteps = 1\n")
    setup, (rec,) = first
    point = """
[[supports]]
name = "middle"
region = { xmin = 4.9, xmax = 5.1, ymin = 9.9, ymax = 10.1 }
displacement = { y = -1e-6 }
"""
    _, (ref,) = run(point, 0.0, "[loading]\nsteps = 1\n")
    k0 = rec.reactions["indenter"][1] / -1e-6
    k_point = ref.reactions["middle"][1] / -1e-6
    expected = 1.0 / (1.0 / k_point + 1.0 / setup.model.law.K0)
    print(k0, k_point, expected)
    assert k0 == pytest.approx(expected, rel=1e-3)
    _, recs = run(INDENTER.replace("-0.001", "-0.002"), 0.0, "[loading]\nsteps = 4\n")
    for r in recs:
        top, bottom = r.reactions["indenter"][1], r.reactions["bottom"][1]
        assert top == pytest.approx(-bottom, rel=1e-7, abs=1e-9)
    assert recs[-1].broken_bonds == 0
    k_end = recs[-1].reactions["indenter"][1] / -0.002
    print(k_end / k0)
    assert k_end > 2.0 * k0
    # the contact's switch and stiffening cost Newton little: measured 5, 4, 3, 3 iterations
    # against 4, 3, 3, 3 for the block pushed by its top row
    _, by_top = run(TOP, -0.002, "[loading]\nsteps = 4\n")
    for r, t in zip(recs, by_top):
        assert r.newton_iterations <= t.newton_iterations + 2


def test_a_3d_cylinder_lies_on_the_cube_along_a_line_and_balances_the_support():
    """3D: a cylinder of radius 2 mm and length 4 mm along y, on the 4 mm cube's top: rings
    of 10 wall particles at 5 positions along the axis, their surfaces on the mantle (to
    1e-12 mm), touching the 5 top particles under its lowest line; its reaction is the
    support's."""
    text = (
        CUBE_3D
        + """[[rigid_bodies]]
name = "roller"
type = "cylinder"
center = [2.0, 2.0, 6.5]
axis = [0.0, 2.0, 0.0]
radius = 2.0
length = 4.0
displacement = { z = -1e-4 }
[loading]
steps = 2
"""
    )
    setup = build_setup(parse_case(text))
    model = setup.model
    walls = model.constraints[-1]
    assert walls.indices.size == 50
    w = model.particles.positions[walls.indices]
    off_axis = np.linalg.norm((w - [2.0, 2.0, 6.5])[:, [0, 2]], axis=1)
    np.testing.assert_allclose(off_axis + 0.5, 2.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.unique(w[:, 1]), [0.0, 1.0, 2.0, 3.0, 4.0], atol=1e-12)
    rigid = model.pairs.cut_by == CutCause.RIGID
    assert np.count_nonzero(rigid & (model.constants.contact_gap == 0.0)) == 5
    rec = setup.make_runner().run()
    top, bottom = rec[-1].reactions["roller"][2], rec[-1].reactions["bottom"][2]
    assert top < 0 < bottom and top == pytest.approx(-bottom, rel=1e-7)
