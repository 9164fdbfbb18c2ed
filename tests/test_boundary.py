"""Bodies from outlines and meshes keep the bonds of their boundary particles (issue 15).

The rule (pldem.boundary, docs/model.md "Boundaries"): a bond is cut only where its
segment passes through the body's exterior (outside the outline or mesh surface, inside
a hole or notch) or meets a zero-width slit; particles on the boundary keep their bonds.
Each body kind is checked against the same body built as a rectangle/box, the L-panel
against an independent plane-stress FE solution, and contact-only pairs at rest carry
exactly nothing.
"""

from __future__ import annotations

import re
from pathlib import Path

import meshio
import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spl
from _builders import SOLID_3D, grid2, grid3, support, supports_3d, tension_supports

from pldem import cli
from pldem import kernels as kn
from pldem.assembly import pair_response
from pldem.bonds import CutCause, find_pairs
from pldem.boundary import ON_BOUNDARY, bonds_leaving, in_body, ring_region
from pldem.calibration import calibrate
from pldem.case import build_body, build_setup, parse_case
from pldem.model import build_model
from pldem.pair_laws import LennardJonesLaw
from pldem.particles import Particles, SiteLayout, lattice_box

KUHN = np.array(
    [[0, 1, 2, 6], [0, 2, 3, 6], [0, 3, 7, 6], [0, 7, 4, 6], [0, 4, 5, 6], [0, 5, 1, 6]]
)

PLATE_2D = """[material]
E = 2.0e4
tensile_strength = 5.0
thickness = 1.0
[particles]
spacing = 1.0
[geometry]
"""


def one_step(body: str, supports: str, loading: str = 'loaded_set = "top"\n') -> str:
    """Case text: ``body`` ([material] to [geometry]), ``supports``, one step, no fracture."""
    return f"\n{body}\n{supports}[loading]\nsteps = 1\n{loading}[fracture]\nenabled = false\n"


def uniaxial_2d(geometry: str) -> str:
    """A plate of ``geometry`` on rollers and a pin, its top pulled in y by 1e-5."""
    rollers = support("rollers", "y", region="bottom") + support("pin", "x", region="bottom_left")
    return one_step(PLATE_2D + geometry, rollers + support("top", uy="1e-5"))


def uniaxial_3d(geometry: str) -> str:
    """A simple cubic solid of ``geometry`` on :func:`supports_3d`, its top pulled by 1e-5."""
    return one_step(SOLID_3D + geometry, supports_3d("1e-5"))


# -- structured meshes ---------------------------------------------------------------------
def keep_cells(pts, cells, drop) -> np.ndarray:
    """Cells whose centroid is not selected by ``drop(centroid [c, dim]) -> bool [c]``."""
    return cells[~drop(pts[cells].mean(axis=1))]


def slit_body(tmp_path: Path, case, pts, cells, cell_type: str, x0: float, y0: float):
    """The body of ``case(geometry)`` from a mesh with a zero-width slit at x = x0, y >= y0.

    The nodes on the slit above ``y0`` (its tip is shared) are duplicated for the cells
    to its right, so that the two sides do not share them.
    """
    dup = np.flatnonzero((pts[:, 0] == x0) & (pts[:, 1] > y0))
    copy = np.arange(pts.shape[0])
    copy[dup] = pts.shape[0] + np.arange(dup.size)
    cells = cells.copy()
    centroid = pts[cells].mean(axis=1)
    sel = (centroid[:, 0] > x0) & (centroid[:, 1] > y0)
    cells[sel] = copy[cells[sel]]
    name = write(tmp_path / "slit.vtu", np.concatenate([pts, pts[dup]]), [(cell_type, cells)])
    return body(case(f'mesh = "{name}"'), str(tmp_path / "c.toml"))


def lattice_order(pts, cells) -> np.ndarray:
    """Cells sorted as the lattice sites at their centroids (x fastest, then y, then z)."""
    c = pts[cells].mean(axis=1)
    return cells[np.lexsort(tuple(c[:, d] for d in range(c.shape[1])))]


def write(path: Path, pts, cells: list) -> str:
    meshio.write(path, meshio.Mesh(pts, cells))
    return path.name


def body(text: str, source: str = "<case>"):
    return build_body(parse_case(text, source))


def stiffness(text: str, source: str = "<case>"):
    setup = build_setup(parse_case(text, source))
    runner = setup.make_runner()
    records = runner.run()
    assert len(records) == setup.load_factors.size, runner.stopped_reason
    return setup, records[-1].reaction / records[-1].displacement


def bonds_per_particle(particles, pairs) -> np.ndarray:
    b = pairs.bonded
    return np.bincount(np.concatenate([pairs.i[b], pairs.j[b]]), minlength=particles.count)


# -- every body kind: the same stiffness as the rectangle/box it equals ---------------------
def kinds_2d(tmp: Path) -> dict[str, tuple[str, str]]:
    """Body kind -> (geometry, geometry of the equivalent rectangle), 8 x 12 mm, lattice rows."""
    rect = "lower = [0.0, 0.0]\nupper = [8.0, 12.0]"
    notch = rect + "\n[[geometry.notches]]\nlower = [2.0, 4.0]\nupper = [6.0, 8.0]"
    outline = "[[geometry.outline]]\nvertices = [[0, 0], [4, 0], [8, 0], [8, 6], [8, 12], [0, 12]]"
    pts, quads = grid2(np.arange(9), np.arange(13))
    tris = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    loop = np.array([[0, 104], [104, 116], [116, 12], [12, 0]])  # the corner nodes
    holed = keep_cells(pts, quads, lambda c: np.all((c[:, :2] > [2, 4]) & (c[:, :2] < [6, 8]), 1))
    vpts, vquads = grid2(np.arange(10) - 0.5, np.arange(14) - 0.5)  # the lattice's own cells
    m = {
        "quads": write(tmp / "quads.vtu", pts, [("quad", quads)]),
        "tris": write(tmp / "tris.vtu", pts, [("triangle", tris)]),
        "lines": write(tmp / "lines.vtu", pts, [("line", loop)]),
        "holed": write(tmp / "holed.vtu", pts, [("quad", holed)]),
        "cells": write(tmp / "cells.vtu", vpts, [("quad", lattice_order(vpts, vquads))]),
    }
    return {
        "outline": (outline, rect),
        "outline with a hole": (
            outline + "\n[[geometry.outline]]\nvertices = [[2, 4], [6, 4], [6, 8], [2, 8]]",
            notch,
        ),
        "mesh fill (quads)": (f'mesh = "{m["quads"]}"', rect),
        "mesh fill (triangles)": (f'mesh = "{m["tris"]}"', rect),
        "mesh fill (boundary lines)": (f'mesh = "{m["lines"]}"', rect),
        "mesh fill with a hole": (f'mesh = "{m["holed"]}"', notch),
        "mesh cells": (f'mesh = "{m["cells"]}"\nmesh_mode = "cells"', rect),
    }


def kinds_3d(tmp: Path) -> dict[str, tuple[str, str]]:
    """Body kind -> (geometry, geometry of the equivalent box), 4 x 6 x 3 mm, lattice planes."""
    box = "lower = [0.0, 0.0, 0.0]\nupper = [4.0, 6.0, 3.0]"
    notch = box + "\n[[geometry.notches]]\nlower = [2.0, 3.0, -1.0]\nupper = [5.0, 7.0, 4.0]"
    pts, hexes = grid3(np.arange(5), np.arange(7), np.arange(4))
    from scipy.spatial import ConvexHull

    hull = ConvexHull(pts).simplices.astype(np.int64)
    vpts, vhex = grid3(np.arange(6) - 0.5, np.arange(8) - 0.5, np.arange(5) - 0.5)
    ell = keep_cells(pts, hexes, lambda c: (c[:, 0] > 2) & (c[:, 1] > 3))
    mixed = [("hexahedron", hexes[:1]), ("tetra", hexes[1:, KUHN].reshape(-1, 4))]
    m = {
        "hex": write(tmp / "hex.vtu", pts, [("hexahedron", hexes)]),
        "tet": write(tmp / "tet.vtu", pts, [("tetra", hexes[:, KUHN].reshape(-1, 4))]),
        "mixed": write(tmp / "mixed.vtu", pts, mixed),
        "surface": write(tmp / "surface.vtu", pts, [("triangle", hull)]),
        "ell": write(tmp / "ell.vtu", pts, [("hexahedron", ell)]),
        "cells": write(tmp / "cells3.vtu", vpts, [("hexahedron", lattice_order(vpts, vhex))]),
    }
    return {
        "3D mesh fill (hexahedra)": (f'mesh = "{m["hex"]}"', box),
        "3D mesh fill (tetrahedra)": (f'mesh = "{m["tet"]}"', box),
        "3D mesh fill (hexahedra next to tetrahedra)": (f'mesh = "{m["mixed"]}"', box),
        "3D mesh fill (surface triangles)": (f'mesh = "{m["surface"]}"', box),
        "3D mesh fill, L-shaped": (f'mesh = "{m["ell"]}"', notch),
        "3D mesh cells": (f'mesh = "{m["cells"]}"\nmesh_mode = "cells"', box),
    }


@pytest.mark.parametrize("dim", [2, 3])
def test_every_body_kind_has_the_stiffness_of_its_rectangle(tmp_path, dim):
    """Outline, outline with a hole, mesh fills and mesh cells (2D), mesh fills and cells (3D)
    on lattice rows: the same particles, bonds and uniaxial stiffness as the rectangle/box."""
    case = uniaxial_2d if dim == 2 else uniaxial_3d
    source = str(tmp_path / "case.toml")  # meshes are found next to it
    kinds = kinds_2d(tmp_path) if dim == 2 else kinds_3d(tmp_path)
    reference: dict[str, tuple] = {}
    for name, (geometry, equivalent) in kinds.items():
        if equivalent not in reference:
            text = case(equivalent)
            reference[equivalent] = (body(text), stiffness(text)[1])
        (parts_ref, pairs_ref), k_ref = reference[equivalent]
        text = case(geometry)
        if "cells" in geometry:  # the cells are the particles: no lattice spacing
            text = text.replace("spacing = 1.0\n", "")
        particles, pairs = body(text, source)
        assert particles.count == parts_ref.count, name
        np.testing.assert_allclose(
            particles.positions, parts_ref.positions, atol=1e-9, err_msg=name
        )
        np.testing.assert_array_equal(pairs.i, pairs_ref.i, err_msg=name)
        np.testing.assert_array_equal(pairs.bonded, pairs_ref.bonded, err_msg=name)
        assert bonds_per_particle(particles, pairs).min() > 0, name
        _, k = stiffness(text, source)
        assert k == pytest.approx(k_ref, rel=5e-3), name
        if "hole" not in name and "L-shaped" not in name:
            assert pairs.bonded.all(), name  # no crack, hole or re-entrant corner: no cut


# -- the L-panel of the issue --------------------------------------------------------------
L_PANEL = """
[material]
E = 25850.0
tensile_strength = 2.7
thickness = 100.0
[particles]
spacing = {h}
[geometry]
{geometry}
[[supports]]
name = "bottom"
region = {{ ymax = {low} }}
fixed = ["x", "y"]
[[supports]]
name = "load"
region = {{ xmin = 459.0, xmax = 481.0, ymin = {below}, ymax = {above} }}
displacement = {{ y = 0.001 }}
[loading]
steps = 1
loaded_set = "load"
[fracture]
enabled = false
"""
L_OUTLINE = (
    "[[geometry.outline]]\n"
    "vertices = [[0.0, 0.0], [250.0, 0.0], [250.0, 250.0], [500.0, 250.0], [500.0, 500.0], "
    "[0.0, 500.0]]"
)


def l_notch(offset: float) -> str:
    """The L as the square minus a box notch whose corner is ``offset`` inside the quadrant."""
    return (
        "lower = [0.0, 0.0]\nupper = [500.0, 500.0]\n[[geometry.notches]]\n"
        f"lower = [{250.0 + offset}, -1.0]\nupper = [501.0, {250.0 - offset}]"
    )


def l_panel(h: float, geometry: str):
    text = L_PANEL.format(h=h, geometry=geometry, low=0.1 * h, below=250 - 0.1 * h, above=250.1)
    setup = build_setup(parse_case(text))
    runner = setup.make_runner()
    records = runner.run()
    assert len(records) == 1 and runner.stopped_reason == "", runner.stopped_reason
    return setup, records[-1].reaction / records[-1].displacement


def plane_stress_q4(h: float, E: float, nu: float, t: float) -> float:
    """Stiffness (N/mm) at the load patch of the L-panel by bilinear plane-stress FE.

    The grid's nodes are the lattice sites (spacing ``h``); the bottom of the leg is
    fixed, the patch nodes (x = 460..480 on y = 250) are moved up, the others are free.
    """
    n = round(500.0 / h)
    X, Y = np.meshgrid(np.arange(n + 1) * h, np.arange(n + 1) * h, indexing="ij")
    inside = ~((X > 250.0 + 1e-9) & (Y < 250.0 - 1e-9))
    node = np.full(X.shape, -1)
    node[inside] = np.arange(inside.sum())
    xy = np.stack([X[inside], Y[inside]], axis=1)
    i, j = (a.ravel() for a in np.meshgrid(np.arange(n), np.arange(n), indexing="ij"))
    keep = ~(((i + 0.5) * h > 250.0) & ((j + 0.5) * h < 250.0))
    i, j = i[keep], j[keep]
    quads = np.stack([node[i, j], node[i + 1, j], node[i + 1, j + 1], node[i, j + 1]], axis=1)
    D = E / (1 - nu**2) * np.array([[1, nu, 0], [nu, 1, 0], [0, 0, (1 - nu) / 2]])
    ke = np.zeros((8, 8))
    corners = np.array([[0, 0], [h, 0], [h, h], [0, h]])
    for xi in (-1 / np.sqrt(3), 1 / np.sqrt(3)):  # 2 x 2 Gauss points
        for eta in (-1 / np.sqrt(3), 1 / np.sqrt(3)):
            dN = 0.25 * np.array(
                [[-(1 - eta), 1 - eta, 1 + eta, -(1 + eta)], [-(1 - xi), -(1 + xi), 1 + xi, 1 - xi]]
            )
            J = dN @ corners
            dx = np.linalg.solve(J, dN)
            B = np.zeros((3, 8))
            B[0, 0::2], B[1, 1::2], B[2, 0::2], B[2, 1::2] = dx[0], dx[1], dx[1], dx[0]
            ke += B.T @ D @ B * np.linalg.det(J) * t
    dofs = (quads[:, :, None] * 2 + np.arange(2)).reshape(-1, 8)
    rows, cols = np.repeat(dofs, 8, axis=1).ravel(), np.tile(dofs, (1, 8)).ravel()
    K = sp.csr_matrix((np.tile(ke.ravel(), len(quads)), (rows, cols)), shape=(2 * len(xy),) * 2)
    fixed = np.flatnonzero(xy[:, 1] == 0.0)
    patch = np.flatnonzero((xy[:, 1] == 250.0) & (xy[:, 0] >= 460.0) & (xy[:, 0] <= 480.0))
    given = np.concatenate([2 * fixed, 2 * fixed + 1, 2 * patch + 1])
    u = np.zeros(2 * len(xy))
    u[2 * patch + 1] = 1.0
    free = np.setdiff1d(np.arange(2 * len(xy)), given)
    u[free] = spl.spsolve(K[free][:, free].tocsc(), -(K[free][:, given] @ u[given]))
    return float((K @ u)[2 * patch + 1].sum())


def test_l_panel_outline_equals_the_notched_square_and_an_fe_solution():
    """The issue's L-panel (500 mm, 5 mm lattice): the outline cuts only the bonds across
    the re-entrant corner, equals the square minus a notch on the same lattice rows,
    converges in one Newton step, and is within 3% of a plane-stress FE solution; a
    notch half a spacing into the quadrant is the same panel to first order in h."""
    setup, k_outline = l_panel(5.0, L_OUTLINE)
    m = setup.model
    x, pairs = m.particles.positions, m.pairs
    assert pairs.contact_only_by_cause() == {
        CutCause.CRACK: 0,
        CutCause.HOLE: 0,
        CutCause.NOTCH: 0,
        CutCause.BOUNDARY: 5,
        CutCause.RIGID: 0,
        CutCause.COHESIONLESS: 0,
        CutCause.CONTACT: 0,
    }
    assert bonds_per_particle(m.particles, pairs).min() >= 5

    def bonded(a, b):
        k = np.flatnonzero(np.all(x[pairs.i] == a, axis=1) & np.all(x[pairs.j] == b, axis=1))
        assert k.size == 1
        return bool(pairs.bonded[k[0]])

    assert not bonded((250, 245), (255, 250))  # the corner's diagonal runs outside
    assert bonded((245, 250), (255, 250)) and bonded((250, 245), (250, 255))  # via the corner
    assert bonded((0, 0), (5, 5)) and bonded((460, 250), (470, 250))  # on the outline

    setup_n, k_notch = l_panel(5.0, l_notch(0.0))
    np.testing.assert_array_equal(setup_n.model.pairs.bonded, pairs.bonded)
    assert k_outline == pytest.approx(k_notch, rel=1e-9)

    fe = plane_stress_q4(5.0, 25850.0, setup.calibration.poisson_ratio, 100.0)
    assert setup.calibration.poisson_ratio == pytest.approx(0.328, abs=1e-3)
    assert k_outline == pytest.approx(fe, rel=0.03)

    # a notch whose corner is half a spacing inside: the first-order difference halves with h
    _, k_half = l_panel(5.0, l_notch(2.5))
    assert k_half == pytest.approx(fe, rel=0.03)
    _, k10 = l_panel(10.0, L_OUTLINE)
    _, k10_half = l_panel(10.0, l_notch(5.0))
    d5, d10 = abs(k_half / k_outline - 1), abs(k10_half / k10 - 1)
    assert d5 < 0.01 and 0.35 < d5 / d10 < 0.65


# -- no bondless particles, and info's counts -------------------------------------------
def disc_case(vertices: list) -> str:
    """Case text of a plate with the outline ``vertices``, pulled in y by one step."""
    outline = f"[[geometry.outline]]\nvertices = {vertices}"
    return one_step(PLATE_2D + outline, tension_supports("-1e-4"), loading="")


def test_a_polygonal_disc_with_vertices_on_lattice_sites_keeps_every_bond(tmp_path, capsys):
    """The Brazilian disc: a 64-gon of radius 20 (vertices at (20, 0), (0, 20), ... on sites)."""
    angle = np.linspace(0.0, 2.0 * np.pi, 65)[:-1]
    vertices = np.round(20.0 * np.stack([np.cos(angle), np.sin(angle)], axis=1), 12)
    path = tmp_path / "disc.toml"
    path.write_text(disc_case(vertices.tolist()))
    particles, pairs = build_body(parse_case(path.read_text(), str(path)))
    x = particles.positions
    assert np.any(np.all(x == [20.0, 0.0], axis=1)) and np.any(np.all(x == [0.0, -20.0], axis=1))
    assert pairs.bonded.all() and bonds_per_particle(particles, pairs).min() > 0
    assert cli.main(["info", str(path)]) == 0
    out = capsys.readouterr().out
    assert re.search(r"contact-only +0\s", out) and re.search(r"\n +outline +0\s", out)


def test_info_counts_contact_only_pairs_by_cause(tmp_path, capsys):
    """An L-shaped outline with a crack, a hole and a notch: each cause counted apart."""
    text = uniaxial_2d(
        "[[geometry.outline]]\n"
        "vertices = [[0, 0], [10, 0], [10, 10], [20, 10], [20, 30], [0, 30]]\n"
        "[[geometry.cracks]]\nstart = [-1.0, 20.5]\nend = [4.5, 20.5]\n"
        "[[geometry.holes]]\ncenter = [14.5, 25.5]\nradius = 1.5\n"
        "[[geometry.notches]]\nvertices = [[3.0, 3.0], [6.0, 3.0], [6.0, 6.0], [3.0, 6.0]]\n"
    )
    path = tmp_path / "causes.toml"
    path.write_text(text)
    particles, pairs = build_body(parse_case(text))
    counts = pairs.contact_only_by_cause()
    others = (CutCause.NONE, CutCause.RIGID, CutCause.COHESIONLESS, CutCause.CONTACT)
    assert all(counts[c] > 0 for c in CutCause if c not in others), counts
    assert counts[CutCause.RIGID] == counts[CutCause.COHESIONLESS] == 0  # no platen; bonds
    assert counts[CutCause.CONTACT] == 0  # the contact search adds pairs during a run only
    assert sum(counts.values()) == int((~pairs.bonded).sum())
    x, i, j = particles.positions, pairs.i, pairs.j
    # the crack's pairs are the ones crossing it; the outline's those across the corner
    from pldem.geometry import segments_cross

    crack = segments_cross(x[i], x[j], [-1.0, 20.5], [4.5, 20.5])
    np.testing.assert_array_equal(pairs.cut_by == CutCause.CRACK, crack)
    corner = bonds_leaving(
        ring_region([[[0, 0], [10, 0], [10, 10], [20, 10], [20, 30], [0, 30]]]), x, i, j, 1.0
    )
    np.testing.assert_array_equal(pairs.cut_by == CutCause.BOUNDARY, corner & ~crack)
    assert cli.main(["info", str(path)]) == 0
    out = capsys.readouterr().out
    for cause, count in counts.items():
        if cause is CutCause.RIGID:
            assert "platen" not in out  # shown only with platens
            continue
        if cause is CutCause.COHESIONLESS:
            assert "cohesionless" not in out  # shown only for a granular body
            continue
        if cause is CutCause.CONTACT:
            continue  # added during a run: pldem info shows the case's table
        name = "outline" if cause is CutCause.BOUNDARY else cause.name.lower()
        assert re.search(rf"\n    {name} +{count}\s", out), (name, count)


def test_a_polygon_notch_on_lattice_rows_equals_the_box_notch():
    """Bonds along a notch's edges or from particles on them stay (they used to be cut)."""
    square = uniaxial_2d("lower = [0.0, 0.0]\nupper = [10.0, 10.0]\n{notch}")
    poly = "[[geometry.notches]]\nvertices = [[2.0, 2.0], [6.0, 2.0], [6.0, 6.0], [2.0, 6.0]]"
    box = "[[geometry.notches]]\nlower = [2.0, 2.0]\nupper = [6.0, 6.0]"
    p_poly, pairs_poly = body(square.replace("{notch}", poly))
    p_box, pairs_box = body(square.replace("{notch}", box))
    np.testing.assert_array_equal(p_poly.positions, p_box.positions)
    np.testing.assert_array_equal(pairs_poly.bonded, pairs_box.bonded)
    x, b = p_box.positions, pairs_box.bonded
    along = (x[pairs_box.i, 1] == 2.0) & (x[pairs_box.j, 1] == 2.0)
    assert along.any() and b[along].all()
    through = (x[pairs_box.i] == [3.0, 2.0]).all(1) & (x[pairs_box.j] == [2.0, 3.0]).all(1)
    assert through.sum() == 1 and not b[through].any()  # the diagonal across the notch


# -- zero-width slits act as cracks ----------------------------------------------------------
def test_a_zero_width_slit_of_an_outline_or_a_mesh_is_a_crack(tmp_path):
    """A slit at x = 5.5 from the top down to y = 5: as a ring traversed there and back
    (with a vertex on a bond's line), and as a quad mesh with duplicated nodes; both equal
    the square with the crack (5.5, 11) -> (5.5, 5), mouth and tip included."""
    crack = body(
        uniaxial_2d(
            "lower = [0.0, 0.0]\nupper = [10.0, 10.0]\n"
            "[[geometry.cracks]]\nstart = [5.5, 11.0]\nend = [5.5, 5.0]"
        )
    )
    ring = "[[0, 0], [10, 0], [10, 10], [5.5, 10], [5.5, 7], [5.5, 5], [5.5, 10], [0, 10]]"
    outline = body(uniaxial_2d(f"[[geometry.outline]]\nvertices = {ring}"))
    pts, quads = grid2(np.r_[np.arange(6), 5.5, np.arange(6, 11)], np.arange(11))
    mesh = slit_body(tmp_path, uniaxial_2d, pts, quads, "quad", 5.5, 5.0)
    for particles, pairs in (outline, mesh):
        np.testing.assert_array_equal(particles.positions, crack[0].positions)
        np.testing.assert_array_equal(pairs.bonded, crack[1].bonded)
        assert (pairs.cut_by == CutCause.BOUNDARY).sum() == (~crack[1].bonded).sum()
    x, bonded = crack[0].positions, crack[1].bonded
    mouth = (x[crack[1].i] == [5.0, 10.0]).all(1) & (x[crack[1].j] == [6.0, 10.0]).all(1)
    tip = (x[crack[1].i] == [5.0, 5.0]).all(1) & (x[crack[1].j] == [6.0, 5.0]).all(1)
    below = (x[crack[1].i] == [5.0, 4.0]).all(1) & (x[crack[1].j] == [6.0, 4.0]).all(1)
    assert not bonded[mouth].any() and not bonded[tip].any() and bonded[below].all()


def test_a_3d_mesh_slit_of_duplicated_nodes_is_a_crack(tmp_path):
    """Hexahedra with duplicated nodes on x = 2.5, y >= 3 equal the box with that crack."""

    def case(geometry: str) -> str:
        return uniaxial_3d(geometry).replace('"bottom_right_back"', '"bottom_right_front"')

    crack = body(
        case(
            "lower = [0.0, 0.0, 0.0]\nupper = [6.0, 6.0, 2.0]\n[[geometry.cracks]]\n"
            "vertices = [[2.5, 3.0, -1.0], [2.5, 7.0, -1.0], [2.5, 7.0, 3.0], [2.5, 3.0, 3.0]]"
        )
    )
    pts, hexes = grid3(np.r_[0, 1, 2, 2.5, 3, 4, 5, 6], np.arange(7), np.arange(3))
    particles, pairs = slit_body(tmp_path, case, pts, hexes, "hexahedron", 2.5, 3.0)
    np.testing.assert_array_equal(particles.positions, crack[0].positions)
    assert (~crack[1].bonded).sum() > 0
    np.testing.assert_array_equal(pairs.bonded, crack[1].bonded)


def test_a_thin_ring_and_a_hole_ring_are_not_bridged():
    """Sites on the rings belong to the body; bonds across the 0.2 mm ring and the hole are cut."""
    rings = [
        [[0, 0], [10, 0], [10, 10], [0, 10]],
        [[3.5, 3.5], [6.5, 3.5], [6.5, 6.5], [3.5, 6.5]],
        [[-1, 8.4], [5.5, 8.4], [5.5, 8.6], [-1, 8.6]],
    ]
    region = ring_region(rings)
    lattice = lattice_box("square", (0.0, 0.0), (10.0, 10.0), 1.0)
    particles = lattice.subset(in_body(region, lattice.positions, 1.0))
    assert particles.count == 121 - 9
    pairs = find_pairs(particles, 5.0)
    x = particles.positions
    cut = bonds_leaving(region, x, pairs.i, pairs.j, 1.0)
    p, q = x[pairs.i], x[pairs.j]
    across = ((p[:, 1] < 8.5) != (q[:, 1] < 8.5)) & (np.maximum(p[:, 0], q[:, 0]) < 5.0)
    assert across.any() and cut[across].all()
    # a bond that only touches the hole's ring (from a corner site along an edge) is kept
    along = (p == [3.0, 3.0]).all(1) & (q == [4.0, 3.0]).all(1)
    assert along.sum() == 1 and not cut[along].any()


def test_on_boundary_tolerance_is_relative_to_the_spacing():
    """Sites within ON_BOUNDARY spacings outside an outline belong to it; farther ones do not."""
    ring = [[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]]
    for spacing in (1e-3, 1.0, 1e3):
        region = ring_region([(np.asarray(ring) * spacing).tolist()])
        tol = ON_BOUNDARY * spacing
        pts = np.array([[0.0, -0.5], [0.0, -2.0], [-0.6, -0.6], [-0.8, -0.8]]) * tol
        pts[:2, 0] = 5.0 * spacing  # off the bottom edge; then off the corner (0, 0)
        np.testing.assert_array_equal(in_body(region, pts, spacing), [True, False, True, False])


def brute_force_cuts(x, pairs, inside, elements, samples=400, depth=1e-4):
    """Bonds with a sample point outside the body deeper than ``depth`` (independent check)."""
    from pldem.boundary import _frames, _point_element_distance

    a, b = x[pairs.i], x[pairs.j]
    t = np.linspace(0.0, 1.0, samples + 1)[1:-1]
    pts = (a[:, None, :] + t[None, :, None] * (b - a)[:, None, :]).reshape(-1, x.shape[1])
    out = np.flatnonzero(~inside(pts))
    fr = _frames(elements)
    gap = np.full(out.size, np.inf)
    for e in range(fr.count):  # a few hundred elements at most, each vectorised
        gap = np.minimum(gap, _point_element_distance(pts[out], fr, np.full(out.size, e)))
    deep = np.zeros(pts.shape[0], dtype=bool)
    deep[out[gap > depth]] = True
    return deep.reshape(len(a), -1).any(axis=1)


@pytest.mark.parametrize("seed", range(4))
def test_the_cut_rule_matches_brute_force_sampling(seed):
    """Random polygons (vertices on the half-lattice for even seeds: touching lattice sites
    and bonds) and random voxel bodies of hexahedra (re-entrant edges, cells touching at an
    edge): the exact rule cuts exactly the bonds that sampling finds outside."""
    from pldem.mesh_particles import MeshBody, fill_mesh, inside_simplices, mesh_region, simplices

    rng = np.random.default_rng(seed)
    k = int(rng.integers(5, 14))
    angle = np.sort(rng.uniform(0.0, 2.0 * np.pi, k))
    v = 12.0 + rng.uniform(3.0, 12.0, k)[:, None] * np.stack([np.cos(angle), np.sin(angle)], 1)
    if seed % 2 == 0:
        v = np.round(2.0 * v) / 2.0
    region = ring_region([v])
    lattice = lattice_box("square", (0.0, 0.0), (24.0, 24.0), 1.0)
    particles = lattice.subset(in_body(region, lattice.positions, 1.0))
    pairs = find_pairs(particles, 5.0)
    x = particles.positions
    cut = bonds_leaving(region, x, pairs.i, pairs.j, 1.0)
    from pldem.geometry import inside_rings

    brute = brute_force_cuts(x, pairs, lambda p: inside_rings(p, [v]), region.elements)
    assert brute.any() and np.array_equal(cut, brute)

    spacing = (1.0, 0.5)[seed % 2]
    n = 5 if spacing == 1.0 else 3
    pts, hexes = grid3(np.arange(n), np.arange(n), np.arange(n - 1))
    mesh = MeshBody(pts, (("hexahedron", hexes[rng.random(hexes.shape[0]) < 0.7]),), ())
    region = mesh_region(mesh)
    particles = fill_mesh(mesh, SiteLayout("simple_cubic", spacing))
    pairs = find_pairs(particles, 5.0)
    x = particles.positions
    cut = bonds_leaving(region, x, pairs.i, pairs.j, spacing)
    cells, _ = simplices(mesh.points, mesh.volume_cells)
    brute = brute_force_cuts(x, pairs, lambda p: inside_simplices(p, cells), region.elements, 100)
    assert brute.any() and np.array_equal(cut, brute)


# -- contact-only pairs at rest carry nothing ---------------------------------------------------
@pytest.mark.parametrize("compiled", [False, True])
def test_contact_only_pairs_at_rest_carry_no_force_and_no_stiffness(monkeypatch, compiled):
    """The issue's calibration (E = 25850, f_t = 2.7, spacing 5): at rest, where the old rule
    s < s_c put pairs in contact by round-off (K = K0), every contact-only pair carries
    exactly 0; pushed 1e-9 spacings closer, the nearest ones carry K0 (first contact)."""
    if compiled and not kn.HAVE_NUMBA:
        pytest.skip("numba missing (a dependency)")
    monkeypatch.setattr(kn, "ENABLED", compiled)
    particles = lattice_box("square", (100.0, 200.0), (150.0, 240.0), 5.0, 100.0)
    pairs = find_pairs(particles, 5.0, [np.array([[90.0, 222.5], [160.0, 222.5]])])
    cal = calibrate(25850.0, 2.7, "square", 5.0, 5.0, 2.0, 100.0, 1)
    law = LennardJonesLaw(cal.K0, 2.0, cal.critical_strain)
    model = build_model(particles, pairs, law, [])
    free = ~pairs.bonded
    rest = pair_response(model, np.zeros((particles.count, 2)), pairs.bonded)
    assert free.sum() > 20 and not rest.in_contact.any()
    assert np.all(rest.F[free] == 0.0) and np.all(rest.K[free] == 0.0)
    nearest = free & (np.abs(pairs.length - 5.0) < 1e-12)  # touching at rest
    assert nearest.sum() > 5 and np.all(rest.s[nearest] == model.constants.contact_s[nearest])
    u = np.zeros((particles.count, 2))
    u[particles.positions[:, 1] > 222.5, 1] = -5e-9
    pushed = pair_response(model, u, pairs.bonded)
    assert pushed.in_contact[nearest].all()
    np.testing.assert_allclose(pushed.K[nearest], law.K0, rtol=1e-4)
    np.testing.assert_allclose(pushed.F[nearest], -law.K0 * 5e-9, rtol=1e-4)


def test_a_pair_that_starts_closer_than_touching_is_unstressed_at_rest():
    """Irregular (mesh-cell) neighbours may start closer than r_i + r_j: contact begins at
    the reference distance instead, so no contact-only pair pushes at rest."""
    x = np.array([[0.0, 0.0], [1.0, 0.0]])
    particles = Particles(x, 0.6, 1.0, "custom", 1.0)
    pairs = find_pairs(particles, 2.5, [np.array([[0.5, -1.0], [0.5, 1.0]])])
    law = LennardJonesLaw(K0=100.0, n=2.0, critical_strain=1e-3)
    model = build_model(particles, pairs, law, [])
    assert model.constants.contact_gap[0] == 0.0
    rest = pair_response(model, np.zeros((2, 2)), pairs.bonded)
    assert rest.F[0] == 0.0 and rest.K[0] == 0.0 and not rest.in_contact[0]
    pushed = pair_response(model, np.array([[0.0, 0.0], [-1e-9, 0.0]]), pairs.bonded)
    assert pushed.in_contact[0] and pushed.K[0] == pytest.approx(100.0, rel=1e-4)
