"""Shape primitives (``[[geometry.bodies]]``): what they fill, what they cut, how they load.

Discs and boxes in 2D, spheres, cylinders and boxes in 3D (:mod:`pldem.shapes`):
the particle count against the area/volume, the disc's boundary layer at its
radius, the same body built two ways (primitive and polygon outline; a union of
boxes and the L-shaped outline), cracks and notches inside a disc, and a small
diametral load.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree

from pldem.bonds import CutCause
from pldem.case import build_body, build_setup, load_case
from pldem.geometry import segments_cross
from pldem.shapes import Primitive, inside_union, segments_leave_union, union_bounds

HEAD = """
[material]
E = 2.0e4
tensile_strength = 5.0
[particles]
arrangement = "{arrangement}"
spacing = {spacing}
[geometry]
dim = {dim}
"""
SUPPORTS_2D = """
[[supports]]
name = "bottom"
region = {{ ymax = {ylow} }}
fixed = ["x", "y"]
[[supports]]
name = "top"
region = {{ ymin = {yhigh} }}
fixed = ["x"]
displacement = {{ y = -0.001 }}
"""
SUPPORTS_3D = """
[[supports]]
name = "bottom"
region = { zmax = -100.0 }
fixed = ["x", "y", "z"]
[[supports]]
name = "top"
region = { zmin = 100.0 }
displacement = { z = 0.001 }
"""


def disc_text(
    radius: float,
    center=(0.0, 0.0),
    spacing: float = 1.0,
    arrangement: str = "square",
    extra: str = "",
) -> str:
    cx, cy = center
    return (
        HEAD.format(arrangement=arrangement, spacing=spacing, dim=2)
        + f'[[geometry.bodies]]\nshape = "disc"\ncenter = [{cx}, {cy}]\nradius = {radius}\n'
        + extra
        + SUPPORTS_2D.format(ylow=cy - radius + 1.5 * spacing, yhigh=cy + radius - 1.5 * spacing)
    )


def body(text: str):
    return build_body(load_case(text))


# -- areas and volumes -------------------------------------------------------------------
@pytest.mark.parametrize(
    "arrangement, cell", [("square", 1.0), ("triangular", math.sqrt(3.0) / 2.0)]
)
def test_disc_particle_count_is_its_area_over_the_cell_area(arrangement, cell):
    """N x cell area = pi R^2 to within a boundary layer (perimeter x a quarter spacing)."""
    radius, spacing = 20.0, 1.0
    particles, _ = body(disc_text(radius, (3.0, -2.0), spacing, arrangement))
    area = particles.count * cell * spacing**2
    assert abs(area - math.pi * radius**2) < 0.25 * 2.0 * math.pi * radius * spacing
    # and the particle volumes add up to the same (thickness 1 mm)
    assert particles.volumes.sum() == pytest.approx(area)


def test_disc_particles_lie_inside_and_its_boundary_layer_at_the_radius():
    radius, spacing, centre = 12.3, 1.0, np.array([5.0, 7.0])
    particles, _ = body(disc_text(radius, tuple(centre), spacing))
    r = np.linalg.norm(particles.positions - centre, axis=1)
    assert r.max() <= radius * (1.0 + 1e-12)
    # the lattice is laid from the centre: a particle sits on it, and the set is symmetric
    assert r.min() < 1e-12
    mirrored = 2.0 * centre - particles.positions
    dist, _ = cKDTree(particles.positions).query(mirrored)
    assert dist.max() < 1e-9
    # boundary particles (missing one of their 4 nearest neighbours) are within a spacing of R
    n_near = (
        np.array(
            [
                len(v)
                for v in cKDTree(particles.positions).query_ball_point(
                    particles.positions, 1.01 * spacing
                )
            ]
        )
        - 1
    )
    boundary = n_near < 4
    assert boundary.sum() > 2.0 * math.pi * radius / (2.0 * spacing)
    assert np.all(r[boundary] > radius - spacing)
    assert np.median(r[boundary]) > radius - 0.5 * spacing
    # and they go all the way round: every 10 degree sector holds one
    angle = np.degrees(np.arctan2(*(particles.positions[boundary] - centre).T[::-1]))
    assert np.unique(np.floor((angle + 180.0) / 10.0) % 36).size == 36


def test_sphere_particle_count_is_its_volume():
    """N x spacing^3 = 4/3 pi R^3 to within the surface area x a quarter spacing."""
    radius = 6.0
    text = (
        HEAD.format(arrangement="simple_cubic", spacing=1.0, dim=3)
        + f'[[geometry.bodies]]\nshape = "sphere"\ncenter = [1.0, 2.0, 3.0]\nradius = {radius}\n'
        + SUPPORTS_3D.replace("-100.0", "-1.5").replace("100.0", "7.5")
    )
    particles, _ = body(text)
    volume = 4.0 / 3.0 * math.pi * radius**3
    assert abs(particles.count - volume) < 0.25 * 4.0 * math.pi * radius**2
    assert np.linalg.norm(particles.positions - [1.0, 2.0, 3.0], axis=1).max() <= radius


def cylinder_text(axis_keys: str, zlow: float, zhigh: float) -> str:
    return (
        HEAD.format(arrangement="simple_cubic", spacing=1.0, dim=3)
        + f'[[geometry.bodies]]\nshape = "cylinder"\nradius = 3.5\n{axis_keys}\n'
        + SUPPORTS_3D.replace("-100.0", str(zlow)).replace("100.0", str(zhigh))
    )


def test_oblique_cylinder_count_is_its_volume_and_its_two_forms_agree():
    """An oblique cylinder: N = pi r^2 L to a boundary layer; start/end = center/axis/length."""
    start, end, radius = np.array([0.0, 0.0, 0.0]), np.array([8.0, 4.0, 6.0]), 3.5
    length = float(np.linalg.norm(end - start))
    a, _ = body(cylinder_text("start = [0.0, 0.0, 0.0]\nend = [8.0, 4.0, 6.0]", 0.5, 5.5))
    volume = math.pi * radius**2 * length
    area = 2.0 * math.pi * radius * length + 2.0 * math.pi * radius**2
    assert abs(a.count - volume) < 0.25 * area
    # every particle within the radius of the axis and between the end faces
    n = (end - start) / length
    s = (a.positions - start) @ n
    perp = np.linalg.norm(a.positions - start - s[:, None] * n, axis=1)
    assert s.min() >= -1e-9 and s.max() <= length + 1e-9 and perp.max() <= radius + 1e-9
    # the same cylinder by its centre, axis (not normalised) and length
    b, _ = body(
        cylinder_text(
            f"center = [4.0, 2.0, 3.0]\naxis = [4.0, 2.0, 3.0]\nlength = {length!r}", 0.5, 5.5
        )
    )
    assert b.count == a.count
    np.testing.assert_allclose(np.sort(b.positions, axis=0), np.sort(a.positions, axis=0))


def test_axis_aligned_cylinder_keeps_its_end_face_names():
    """A cylinder along z has flat end faces: "back"/"front" select them."""
    text = (
        HEAD.format(arrangement="simple_cubic", spacing=1.0, dim=3)
        + '[[geometry.bodies]]\nshape = "cylinder"\nradius = 3.0\n'
        + "start = [0.0, 0.0, 0.0]\nend = [0.0, 0.0, 6.0]\n"
        + '[[supports]]\nname = "base"\nregion = "back"\nfixed = ["x", "y", "z"]\n'
        + '[[supports]]\nname = "cap"\nregion = "front"\ndisplacement = { z = 0.001 }\n'
    )
    setup = build_setup(load_case(text))
    sets = {c.name: c for c in setup.model.constraints}
    x = setup.model.particles.positions
    disc_sites = int(np.count_nonzero(x[:, 2] == 0.0))
    assert disc_sites == np.count_nonzero(np.sum(x[:, :2] ** 2, axis=1) <= 9.0) // 7
    assert sets["base"].indices.size == disc_sites
    assert np.all(x[sets["cap"].indices, 2] == 6.0)


# -- the same body built two ways ---------------------------------------------------------
def test_disc_primitive_and_fine_polygon_outline_give_the_same_body():
    """R = 11 spacings: no lattice site but the 4 poles lies on the circle or near a chord."""
    radius, centre, sides = 11.0, (2.0, -3.0), 720
    a, pa = body(disc_text(radius, centre))
    t = 2.0 * np.pi * np.arange(sides) / sides
    ring = np.stack([centre[0] + radius * np.cos(t), centre[1] + radius * np.sin(t)], axis=1)
    vertices = ", ".join(f"[{float(x)!r}, {float(y)!r}]" for x, y in ring)
    outline = disc_text(radius, centre).replace(
        f'[[geometry.bodies]]\nshape = "disc"\ncenter = [{centre[0]}, {centre[1]}]\n'
        f"radius = {radius}\n",
        f"[[geometry.outline]]\nvertices = [{vertices}]\n",
    )
    assert "bodies" not in outline
    b, pb = body(outline)
    assert a.count == b.count
    np.testing.assert_allclose(b.positions, a.positions, atol=1e-12)
    np.testing.assert_array_equal(pa.i, pb.i)
    np.testing.assert_array_equal(pa.j, pb.j)
    np.testing.assert_array_equal(pa.bonded, pb.bonded)
    assert pa.bonded.all()  # a convex body cuts no bond


def test_union_of_two_boxes_is_the_l_shaped_outline():
    """Two boxes make an L: same particles, and the bonds across the re-entrant corner cut."""
    head = HEAD.format(arrangement="square", spacing=1.0, dim=2)
    sup = SUPPORTS_2D.format(ylow=0.0, yhigh=12.0)
    union = head + (
        '[[geometry.bodies]]\nshape = "box"\nlower = [0.0, 0.0]\nupper = [12.0, 6.0]\n'
        '[[geometry.bodies]]\nshape = "box"\nlower = [0.0, 0.0]\nupper = [6.0, 12.0]\n'
    )
    outline = head + (
        "[[geometry.outline]]\nvertices = [[0.0, 0.0], [12.0, 0.0], [12.0, 6.0], [6.0, 6.0], "
        "[6.0, 12.0], [0.0, 12.0]]\n"
    )
    a, pa = body(union + sup)
    b, pb = body(outline + sup)
    assert a.count == b.count == 13 * 7 + 6 * 7
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(pa.bonded, pb.bonded)
    cut = ~pa.bonded
    assert cut.any() and np.all(pa.cut_by[cut] == CutCause.BOUNDARY)
    # every cut bond passes through the missing quadrant x > 6, y > 6; no kept one does
    t = np.linspace(0.0, 1.0, 101)[None, :, None]
    p, q = a.positions[pa.i][:, None, :], a.positions[pa.j][:, None, :]
    along = p + t * (q - p)
    through = np.any((along[..., 0] > 6.0 + 1e-9) & (along[..., 1] > 6.0 + 1e-9), axis=1)
    np.testing.assert_array_equal(cut, through)


def test_one_box_primitive_is_the_rectangle():
    head = HEAD.format(arrangement="triangular", spacing=1.0, dim=2)
    sup = SUPPORTS_2D.format(ylow=0.0, yhigh=10.0)
    a, pa = body(head + "width = 8.0\nheight = 10.0\norigin = [1.0, 0.0]\n" + sup)
    b, pb = body(
        head + '[[geometry.bodies]]\nshape = "box"\nlower = [1.0, 0.0]\nupper = [9.0, 10.0]\n' + sup
    )
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(pa.bonded, pb.bonded)


# -- holes, notches and cracks in a disc -------------------------------------------------
def test_central_crack_in_a_disc_cuts_exactly_the_bonds_it_crosses():
    crack = "[[geometry.cracks]]\nstart = [-4.0, 0.5]\nend = [4.0, 0.5]\n"
    particles, pairs = body(disc_text(10.0, extra=crack))
    x = particles.positions
    crosses = segments_cross(x[pairs.i], x[pairs.j], [-4.0, 0.5], [4.0, 0.5])
    assert crosses.sum() > 8 * 2  # several bonds for each of the 9 columns it passes
    np.testing.assert_array_equal(pairs.cut_by == CutCause.CRACK, crosses)
    np.testing.assert_array_equal(pairs.bonded, ~crosses)


def test_notch_and_hole_in_a_disc_remove_their_particles_and_cut_their_bonds():
    extra = (
        "[[geometry.notches]]\nlower = [-5.0, -0.5]\nupper = [5.0, 0.5]\n"
        "[[geometry.holes]]\ncenter = [0.0, 5.0]\nradius = 2.0\n"
    )
    plain, _ = body(disc_text(10.0))
    particles, pairs = body(disc_text(10.0, extra=extra))
    x = particles.positions
    in_notch = (np.abs(plain.positions[:, 0]) < 5.0) & (np.abs(plain.positions[:, 1]) < 0.5)
    in_hole = np.linalg.norm(plain.positions - [0.0, 5.0], axis=1) < 2.0
    assert particles.count == plain.count - in_notch.sum() - in_hole.sum()
    assert not np.any((np.abs(x[:, 0]) < 5.0) & (np.abs(x[:, 1]) < 0.5))
    # no bond bridges the slot: every bond between rows y = -1 and y = 1 with |x| < 4 is cut
    p, q = x[pairs.i], x[pairs.j]
    through = (np.minimum(p[:, 1], q[:, 1]) < 0.0) & (np.maximum(p[:, 1], q[:, 1]) > 0.0)
    through &= np.abs(0.5 * (p[:, 0] + q[:, 0])) < 4.0
    assert through.any() and not pairs.bonded[through].any()
    assert np.count_nonzero(pairs.cut_by == CutCause.HOLE) > 0


# -- a diametral load --------------------------------------------------------------------
def test_small_diametral_load_is_finite_and_symmetric():
    """Caps moved by 1e-3 mm: reactions equal and opposite, the field mirror-symmetric."""
    radius = 6.0
    setup = build_setup(load_case(disc_text(radius) + "[loading]\nsteps = 1\n"))
    runner = setup.make_runner()
    history = runner.run(keep_states=True)
    assert not runner.stopped_reason
    top = np.asarray(history[-1].reactions["top"])
    bottom = np.asarray(history[-1].reactions["bottom"])
    assert np.all(np.isfinite(top)) and top[1] < 0.0  # the top cap pushes down: compression
    np.testing.assert_allclose(bottom, -top, atol=1e-9 * abs(top[1]))
    assert abs(top[0]) < 1e-9 * abs(top[1])
    x = setup.model.particles.positions
    u = runner.states[-1].u.reshape(-1, 2)
    assert np.all(np.isfinite(u))
    _, mirror = cKDTree(x).query(x * [-1.0, 1.0])  # the particle at (-x, y)
    np.testing.assert_allclose(u[mirror, 0], -u[:, 0], atol=1e-9 * 1e-3)
    np.testing.assert_allclose(u[mirror, 1], u[:, 1], atol=1e-9 * 1e-3)
    # the disc widens under the diametral squeeze (Poisson-like lateral expansion)
    equator = np.abs(x[:, 1]) < 0.5
    assert u[equator & (x[:, 0] > radius - 1.0), 0].min() > 0.0


SHIPPED = Path(__file__).parent.parent / "cases" / "disc_diametral.toml"


def test_shipped_disc_meets_the_brazilian_centre_stress():
    """cases/disc_diametral.toml: the centre stresses against the elastic disc solution.

    Loads spread over arcs of half-angle alpha (the caps' 6 mm width, sin alpha = 3 / 25)
    give sigma_xx = (sin 2a / a - 1) and sigma_yy = -(sin 2a / a + 1) times 2P / (pi D t)
    at the centre (Hondros; 1 and -3 for point loads).  Measured: 0.955 and -3.02.
    """
    from pldem.stress import particle_stress

    setup = build_setup(load_case(SHIPPED))
    runner = setup.make_runner()
    history = runner.run(keep_states=True)
    assert not runner.stopped_reason
    force = abs(history[-1].reactions["top"][1])
    unit = 2.0 * force / (math.pi * 50.0 * 1.0)
    alpha = math.asin(3.0 / 25.0)
    xx, yy = math.sin(2 * alpha) / alpha - 1.0, -(math.sin(2 * alpha) / alpha + 1.0)
    sigma = particle_stress(setup.model, runner.states[-1].response)
    centre = np.linalg.norm(setup.model.particles.positions, axis=1) < 2.5
    assert sigma[centre, 0, 0].mean() / unit == pytest.approx(xx, abs=0.04)
    assert sigma[centre, 1, 1].mean() / unit == pytest.approx(yy, abs=0.06)


def test_shipped_disc_diametral_case_runs_coarse(tmp_path):
    """The shipped case through the CLI at spacing 2.5 mm: equal, opposite, linear reactions."""
    from pldem.cli import main
    from pldem.output import read_csv_columns

    out = tmp_path / "out"
    assert main(["run", str(SHIPPED), "-o", str(out), "-q", "--set", "particles.spacing=2.5"]) == 0
    h = read_csv_columns(out / "history.csv")
    load = np.abs(np.asarray(h["reaction"]))
    assert np.all(np.isfinite(load)) and load[-1] > 0.0
    top, bottom = np.asarray(h["reaction_top_y"]), np.asarray(h["reaction_bottom_y"])
    np.testing.assert_allclose(bottom, -top, atol=1e-9 * load.max())
    # 5e-5 mm is deep in the linear range: the reaction grows with the load factor
    factor = np.asarray(h["load_factor"])[1:]
    np.testing.assert_allclose(load[1:] / factor, load[-1], rtol=5e-3)


def test_info_names_the_primitives(capsys):
    from pldem.cli import info

    assert info.main([str(SHIPPED)]) == 0
    out = capsys.readouterr().out
    assert "50 x 50 mm bounding box of disc" in out
    # the lattice laid from the centre: the integer points (i, j) with i^2 + j^2 <= 25^2
    k = np.arange(-25, 26)
    gauss = int(np.count_nonzero(k[:, None] ** 2 + k[None, :] ** 2 <= 625))
    assert gauss == 1961 and f"{gauss} (square, spacing 1)" in out


def test_irregular_set_fills_a_sphere_with_a_planar_crack():
    """A seeded Poisson-disc set fills a sphere; a 3D crack polygon cuts what it crosses."""
    from pldem.geometry import segments_cross_polygon

    crack = [[-2.0, -2.0, 0.25], [2.0, -2.0, 0.25], [2.0, 2.0, 0.25], [-2.0, 2.0, 0.25]]
    text = (
        HEAD.format(arrangement="poisson_disc", spacing=1.0, dim=3).replace(
            "[geometry]", "seed = 3\n[geometry]"
        )
        + '[[geometry.bodies]]\nshape = "sphere"\ncenter = [0.0, 0.0, 0.0]\nradius = 4.0\n'
        + f"[[geometry.cracks]]\nvertices = {crack}\n"
        + SUPPORTS_3D.replace("-100.0", "-3.0").replace("100.0", "3.0")
    )
    particles, pairs = body(text)
    x = particles.positions
    assert np.linalg.norm(x, axis=1).max() <= 4.0 + 1e-6
    assert particles.count > 0.5 * 4.0 / 3.0 * math.pi * 4.0**3  # a Poisson-disc set is sparser
    crosses = segments_cross_polygon(x[pairs.i], x[pairs.j], np.array(crack))
    assert crosses.any()
    np.testing.assert_array_equal(pairs.cut_by == CutCause.CRACK, crosses)


@pytest.mark.parametrize(
    "bodies",
    [
        (Primitive("disc", (0.0, 0.0), (), 3.0), Primitive("disc", (4.0, 1.0), (), 2.5)),
        (Primitive("disc", (0.0, 0.0), (), 3.0), Primitive("box", (1.0, -1.0), (7.0, 1.0))),
        (
            Primitive("cylinder", (0.0, 0.0, 0.0), (6.0, 2.0, 1.0), 1.5),
            Primitive("sphere", (6.0, 2.0, 1.0), (), 2.5),
            Primitive("box", (-2.0, -2.0, -2.0), (0.5, 2.0, 2.0)),
        ),
    ],
    ids=["two_discs", "disc_and_box", "cylinder_sphere_box"],
)
def test_union_cuts_a_segment_iff_a_point_of_it_lies_outside(bodies):
    """segments_leave_union against samples along random segments between inside points."""
    rng = np.random.default_rng(7)
    lower, upper = (np.asarray(b) for b in union_bounds(bodies))
    pts = rng.uniform(lower, upper, size=(6000, len(lower)))
    pts = pts[inside_union(bodies, pts, 0.0)]
    p, q = pts[: len(pts) // 2], pts[len(pts) // 2 : 2 * (len(pts) // 2)]
    cut = segments_leave_union(bodies, p, q, 1e-9)
    t = np.linspace(0.0, 1.0, 2001)
    outside = np.zeros(len(p), dtype=bool)
    for tk in t:  # 2001 vectorised inside tests
        outside |= ~inside_union(bodies, p + tk * (q - p), 1e-9)
    assert 0.02 < cut.mean() < 0.98  # both kinds are represented
    # a sampled exit is a real one; an exit between samples (narrower than 1/2000 of the
    # segment, at the seam of two primitives) shows in 1e5 samples of that segment
    assert not np.any(outside & ~cut)
    for k in np.flatnonzero(cut & ~outside):
        fine = np.linspace(0.0, 1.0, 100001)[:, None]
        assert not inside_union(bodies, p[k] + fine * (q[k] - p[k]), 1e-9).all()


def test_outline_and_box_primitive_together_are_the_l_shaped_outline():
    """An outline and a primitive combine: a 6 x 12 outline and a 12 x 6 box are the L."""
    head = HEAD.format(arrangement="square", spacing=1.0, dim=2)
    sup = SUPPORTS_2D.format(ylow=0.0, yhigh=12.0)
    mixed = head + (
        "[[geometry.outline]]\nvertices = [[0.0, 0.0], [6.0, 0.0], [6.0, 12.0], [0.0, 12.0]]\n"
        '[[geometry.bodies]]\nshape = "box"\nlower = [0.0, 0.0]\nupper = [12.0, 6.0]\n'
    )
    outline = head + (
        "[[geometry.outline]]\nvertices = [[0.0, 0.0], [12.0, 0.0], [12.0, 6.0], [6.0, 6.0], "
        "[6.0, 12.0], [0.0, 12.0]]\n"
    )
    a, pa = body(mixed + sup)
    b, pb = body(outline + sup)
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(pa.bonded, pb.bonded)
    assert (~pa.bonded).sum() > 0  # the bonds across the re-entrant corner


def test_disc_on_an_outline_cuts_only_what_leaves_both():
    """A square outline with a disc bulging out of its right side (a knob): bonds that leave
    both the square and the disc are cut, and only those (dense samples along each)."""
    from pldem.boundary import in_body, ring_region

    head = HEAD.format(arrangement="triangular", spacing=1.0, dim=2)
    square = [[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]]
    text = head + (
        f"[[geometry.outline]]\nvertices = {square}\n"
        '[[geometry.bodies]]\nshape = "disc"\ncenter = [11.0, 5.0]\nradius = 3.0\n'
    )
    particles, pairs = body(text + SUPPORTS_2D.format(ylow=0.0, yhigh=10.0))
    x = particles.positions
    assert x[:, 0].max() > 13.5  # the knob's particles are there
    disc = (Primitive("disc", (11.0, 5.0), (), 3.0),)
    region = ring_region([square])
    tol = 1e-6
    outside = np.zeros(pairs.count, dtype=bool)
    for t in np.linspace(0.0, 1.0, 401):
        pts = x[pairs.i] + t * (x[pairs.j] - x[pairs.i])
        outside |= ~(in_body(region, pts, 1.0) | inside_union(disc, pts, tol))
    cut = pairs.cut_by == CutCause.BOUNDARY
    assert outside.sum() > 5
    np.testing.assert_array_equal(cut, outside)


def test_disc_between_rigid_platens_is_squeezed_symmetrically():
    """[[rigid_bodies]] platens on a disc primitive: equal and opposite platen reactions."""
    radius = 6.0
    text = (
        HEAD.format(arrangement="square", spacing=1.0, dim=2)
        + f'[[geometry.bodies]]\nshape = "disc"\ncenter = [0.0, 0.0]\nradius = {radius}\n'
        + '[[supports]]\nname = "axis"\nregion = { xmin = -0.1, xmax = 0.1 }\nfixed = ["x"]\n'
        + '[[supports]]\nname = "centre"\nregion = { xmin = -0.1, xmax = 0.1, ymin = -0.1, '
        + 'ymax = 0.1 }\nfixed = ["y"]\n'
        + '[[rigid_bodies]]\nname = "upper"\npoint = [0.0, 6.5]\nnormal = [0.0, -1.0]\n'
        + "width = 4.0\ndisplacement = { y = -0.002 }\n"
        + '[[rigid_bodies]]\nname = "lower"\npoint = [0.0, -6.5]\nnormal = [0.0, 1.0]\n'
        + "width = 4.0\ndisplacement = { y = 0.002 }\n"
        + '[loading]\nsteps = 2\nloaded_set = "upper"\n[fracture]\nenabled = false\n'
    )
    setup = build_setup(load_case(text))
    runner = setup.make_runner()
    history = runner.run(keep_states=True)
    assert not runner.stopped_reason
    upper = np.asarray(history[-1].reactions["upper"])
    lower = np.asarray(history[-1].reactions["lower"])
    assert upper[1] < 0.0 < lower[1]  # both platens push on the disc
    np.testing.assert_allclose(lower, -upper, rtol=1e-6, atol=1e-9 * abs(upper[1]))
