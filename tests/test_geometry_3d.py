"""3D geometry: crack polygons, boxes and convex notches, closed surfaces, 2D holes."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from pldem import find_pairs, lattice_box
from pldem.geometry import (
    box_halfspaces,
    convex_halfspaces,
    crosses_any,
    inside_box,
    inside_convex,
    inside_rings,
    inside_segments,
    inside_surface,
    polygon_plane,
    segment_point_distance,
    segments_cross_convex,
    segments_cross_polygon,
)

SQUARE = np.array([[0.0, 0.0, 0.5], [1.0, 0.0, 0.5], [1.0, 1.0, 0.5], [0.0, 1.0, 0.5]])


# -- crack polygons ----------------------------------------------------------------
def test_polygon_plane_of_an_inclined_polygon():
    c, n, basis = polygon_plane([[0, 0, 0], [1, 0, 1], [1, 1, 1], [0, 1, 0]])
    assert np.allclose(np.abs(n), np.array([1, 0, 1]) / np.sqrt(2))
    assert np.allclose(basis @ n, 0) and np.allclose(basis @ basis.T, np.eye(2))
    assert np.allclose(c, [0.5, 0.5, 0.5])


@pytest.mark.parametrize(
    ("vertices", "message"),
    [
        ([[0, 0, 0], [1, 0, 0], [1, 1, 0.1], [0, 1, 0]], "not planar"),
        ([[0, 0, 0], [1, 1, 1], [2, 2, 2]], "collinear"),
        ([[0, 0, 0], [0, 0, 0], [0, 0, 0]], "collinear"),
        ([[0, 0], [1, 0], [1, 1]], "3 points"),
    ],
)
def test_polygon_plane_refuses_bad_polygons(vertices, message):
    with pytest.raises(ValueError, match=message):
        polygon_plane(vertices)


def test_segments_cross_polygon_cases():
    p = np.array(
        [
            [0.5, 0.5, 0.0],  # straight through the middle
            [1.5, 0.5, 0.0],  # beside the polygon
            [0.5, 0.5, 0.0],  # stops short of the plane
            [0.2, 0.2, 0.5],  # lies in the plane: along the crack, not through it
            [0.5, 0.5, 0.5],  # starts on the crack (touching counts)
            [0.9, 0.9, 1.0],  # oblique, meets the plane at (0.5, 0.5)
        ]
    )
    q = np.array(
        [
            [0.5, 0.5, 1.0],
            [1.5, 0.5, 1.0],
            [0.5, 0.5, 0.4],
            [0.8, 0.8, 0.5],
            [0.5, 0.5, 1.0],
            [0.1, 0.1, 0.0],
        ]
    )
    hit = segments_cross_polygon(p, q, SQUARE)
    np.testing.assert_array_equal(hit, [True, False, False, False, True, True])


def test_non_convex_crack_polygon_uses_the_even_odd_rule():
    # an L-shaped crack: the notch of the L (x, y > 0.5) is not cracked
    ell = [[0, 0, 0], [1, 0, 0], [1, 0.5, 0], [0.5, 0.5, 0], [0.5, 1, 0], [0, 1, 0]]
    p = np.array([[0.25, 0.25, -1], [0.75, 0.75, -1], [0.25, 0.75, -1]], dtype=float)
    q = p + [0, 0, 2]
    np.testing.assert_array_equal(segments_cross_polygon(p, q, ell), [True, False, True])


def test_3d_crack_cuts_exactly_the_bonds_through_it():
    """A crack across the full section at y = 2.5 cuts every bond between y < 2.5 and y > 2.5,
    and a half-width crack only those whose crossing point has x < 2.5."""
    lat = lattice_box("simple_cubic", (0, 0, 0), (5, 5, 3), 1.0)
    x = lat.positions
    full = np.array([[-1, 2.5, -1], [6, 2.5, -1], [6, 2.5, 4], [-1, 2.5, 4]], dtype=float)
    pairs = find_pairs(lat, 5.0, [full])
    below = x[pairs.i, 1] < 2.5
    across = below != (x[pairs.j, 1] < 2.5)
    np.testing.assert_array_equal(pairs.bonded, ~across)
    half = full.copy()
    half[1:3, 0] = 2.5
    pairs = find_pairs(lat, 5.0, [half])
    p, q = x[pairs.i], x[pairs.j]
    t = (2.5 - p[:, 1]) / np.where(across, q[:, 1] - p[:, 1], 1.0)
    x_cross = p[:, 0] + t * (q[:, 0] - p[:, 0])
    np.testing.assert_array_equal(pairs.bonded, ~(across & (x_cross <= 2.5)))


def test_crosses_any_checks_the_crack_shape():
    p = np.zeros((1, 3))
    with pytest.raises(ValueError, match="3 coordinates"):
        crosses_any(p, p + 1, [np.array([[0.0, 0.0], [1.0, 1.0]])])
    with pytest.raises(ValueError, match="segment"):
        crosses_any(np.zeros((1, 2)), np.ones((1, 2)), [np.zeros((3, 2))])


def test_2d_find_pairs_with_cracks_is_unchanged():
    lat = lattice_box("square", (0, 0), (10, 10), 1.0)
    crack = np.array([[-1.0, 4.5], [5.0, 4.5]])
    pairs = find_pairs(lat, 5.0, [crack])
    x = lat.positions
    across = (x[pairs.i, 1] < 4.5) != (x[pairs.j, 1] < 4.5)
    t = (4.5 - x[pairs.i, 1]) / np.where(across, x[pairs.j, 1] - x[pairs.i, 1], 1.0)
    xc = x[pairs.i, 0] + t * (x[pairs.j, 0] - x[pairs.i, 0])
    np.testing.assert_array_equal(pairs.bonded, ~(across & (xc <= 5.0)))


# -- boxes and convex notches ----------------------------------------------------------
def test_box_and_convex_inside_agree_with_analytic_tests():
    rng = np.random.default_rng(0)
    pts = rng.uniform(-1, 2, size=(5000, 3))
    box = inside_box(pts, (0, 0, 0), (1, 1, 1))
    np.testing.assert_array_equal(box, np.all((pts > 0) & (pts < 1), axis=1))
    np.testing.assert_array_equal(inside_convex(pts, box_halfspaces((0, 0, 0), (1, 1, 1))), box)
    # a tetrahedron against its barycentric coordinates
    tet = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float)
    inside = inside_convex(pts, convex_halfspaces(tet))
    np.testing.assert_array_equal(inside, np.all(pts > 0, axis=1) & (pts.sum(axis=1) < 1))


def test_convex_halfspaces_refuses_a_flat_body():
    with pytest.raises(ValueError, match="span no 3D convex body"):
        convex_halfspaces([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]])


def test_segments_cross_convex_cases():
    hs = box_halfspaces((0, 0, 0), (1, 1, 1))
    p = np.array(
        [
            [-1, 0.5, 0.5],  # through
            [-1, 2.0, 0.5],  # passes beside
            [0.5, 0.5, 0.5],  # starts inside
            [-1, 1.0, 0.5],  # grazes the top face: not through
            [-1, -1, 0.5],  # diagonal through the corner region
            [-2, 0.5, 0.5],  # stops short
        ],
        dtype=float,
    )
    q = np.array(
        [[2, 0.5, 0.5], [2, 2.0, 0.5], [0.6, 0.5, 0.5], [2, 1.0, 0.5], [2, 2, 0.5], [-1, 0.5, 0.5]],
        dtype=float,
    )
    np.testing.assert_array_equal(
        segments_cross_convex(p, q, hs), [True, False, True, False, True, False]
    )
    # 2D boxes work the same way
    hs2 = box_halfspaces((0, 0), (1, 1))
    assert segments_cross_convex(np.array([[-1.0, 0.5]]), np.array([[2.0, 0.5]]), hs2)[0]


def test_segment_point_distance_in_3d():
    p = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    q = np.array([[2.0, 0.0, 0.0], [0.0, 0.0, 0.0]])  # second segment degenerate
    d = segment_point_distance(p, q, [1.0, 1.0, 1.0])
    np.testing.assert_allclose(d, [np.sqrt(2.0), np.sqrt(3.0)])


# -- closed surfaces and polygons with holes ---------------------------------------------
def _sphere_surface(n: int = 400) -> np.ndarray:
    rng = np.random.default_rng(1)
    v = rng.normal(size=(n, 3))
    v /= np.linalg.norm(v, axis=1)[:, None]
    return v[ConvexHull(v).simplices]


def test_inside_surface_of_a_cube_and_a_sphere():
    rng = np.random.default_rng(2)
    cube = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], dtype=float)
    tri = cube[ConvexHull(cube).simplices]  # Qhull's triangles are not consistently oriented
    pts = rng.uniform(-0.5, 1.5, size=(20000, 3))
    np.testing.assert_array_equal(inside_surface(pts, tri), np.all((pts > 0) & (pts < 1), axis=1))
    sphere = _sphere_surface()
    pts = rng.uniform(-1.2, 1.2, size=(20000, 3))
    r = np.linalg.norm(pts, axis=1)
    got = inside_surface(pts, sphere)
    # the inscribed polyhedron lies between radius ~0.9 and 1: test away from that band
    clear = (r < 0.85) | (r > 1.0)
    np.testing.assert_array_equal(got[clear], r[clear] < 0.85)


def test_inside_surface_ignores_triangle_orientation():
    sphere = _sphere_surface()
    flipped = sphere.copy()
    flipped[::2] = flipped[::2, ::-1]  # reverse every other triangle
    pts = np.random.default_rng(3).uniform(-1.2, 1.2, size=(5000, 3))
    np.testing.assert_array_equal(inside_surface(pts, sphere), inside_surface(pts, flipped))


def test_inside_rings_polygon_with_a_hole():
    outer = [[0, 0], [10, 0], [10, 10], [0, 10]]
    hole = [[3, 3], [3, 7], [7, 7], [7, 3]]  # opposite orientation: no matter
    pts = np.random.default_rng(4).uniform(-1, 11, size=(5000, 2))
    got = inside_rings(pts, [outer, hole])
    in_outer = np.all((pts > 0) & (pts < 10), axis=1)
    in_hole = np.all((pts > 3) & (pts < 7), axis=1)
    np.testing.assert_array_equal(got, in_outer & ~in_hole)
    # the same boundary as loose, shuffled segments
    a = np.array(outer + hole, dtype=float)
    b = np.array(outer[1:] + outer[:1] + hole[1:] + hole[:1], dtype=float)
    order = np.random.default_rng(5).permutation(len(a))
    np.testing.assert_array_equal(inside_segments(pts, a[order], b[order]), got)
