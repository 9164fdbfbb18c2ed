"""Lattices, pre-cracks, holes and notches, pair search."""

import numpy as np
import pytest

from pldem import find_pairs, lattice_box
from pldem.geometry import inside_circle, inside_polygon, segments_cross


@pytest.mark.parametrize(
    "arrangement, upper, neighbours",
    [
        ("square", (10.0, 10.0), 20),
        ("triangular", (10.0, 10.0), 18),
        ("simple_cubic", (6.0, 6.0, 6.0), 80),
        ("fcc", (6.0, 6.0, 6.0), 86),
    ],
)
def test_lattices_and_bulk_coordination(arrangement, upper, neighbours):
    p = lattice_box(arrangement, tuple(0.0 for _ in upper), upper, 1.0)
    pairs = find_pairs(p, 5.0)
    counts = np.bincount(pairs.i, minlength=p.count) + np.bincount(pairs.j, minlength=p.count)
    centre = np.argmin(np.linalg.norm(p.positions - np.asarray(upper) / 2, axis=1))
    assert counts[centre] == neighbours
    assert pairs.length.min() == pytest.approx(1.0)
    assert np.all(pairs.i < pairs.j)
    # volumes are the Voronoi cells: the number density of the bulk times the cell volume is 1
    inner = np.all((p.positions > 1.5) & (p.positions < np.asarray(upper) - 1.5), axis=1)
    box = np.prod(np.asarray(upper) - 3.0)
    assert inner.sum() * p.volumes[0] / box == pytest.approx(1.0, rel=0.25)


def test_square_grid_of_the_paper_case():
    p = lattice_box("square", (0.0, 0.0), (40.0, 60.0), 1.0)
    assert p.count == 2501  # 41 x 61


def test_crack_cuts_exactly_the_crossing_bonds():
    p = lattice_box("square", (0.0, 0.0), (10.0, 10.0), 1.0)
    crack = np.array([[-1.0, 4.5], [5.2, 4.5]])
    pairs = find_pairs(p, 5.0, [crack])
    xi, xj = p.positions[pairs.i], p.positions[pairs.j]
    below_above = (np.minimum(xi[:, 1], xj[:, 1]) < 4.5) & (np.maximum(xi[:, 1], xj[:, 1]) > 4.5)
    t = (4.5 - xi[:, 1]) / np.where(xj[:, 1] != xi[:, 1], xj[:, 1] - xi[:, 1], 1.0)
    x_cross = xi[:, 0] + t * (xj[:, 0] - xi[:, 0])
    expected_cut = below_above & (x_cross <= 5.2)
    np.testing.assert_array_equal(~pairs.bonded, expected_cut)
    assert (~pairs.bonded).sum() > 0


def test_segment_crossing_and_shapes():
    p = np.array([[0.0, 0.0], [0.0, 0.0], [2.0, 2.0]])
    q = np.array([[1.0, 1.0], [1.0, -1.0], [3.0, 3.0]])
    np.testing.assert_array_equal(
        segments_cross(p, q, [0.0, 1.0], [1.0, 0.0]), [True, False, False]
    )
    pts = np.array([[0.0, 0.0], [2.0, 0.0], [0.5, 0.5]])
    np.testing.assert_array_equal(inside_circle(pts, [0, 0], 1.0), [True, False, True])
    tri = [[0.0, -1.0], [1.0, -1.0], [0.0, 1.0]]
    np.testing.assert_array_equal(inside_polygon(pts, tri), [True, False, False])


def test_hole_removes_particles():
    p = lattice_box("triangular", (0.0, 0.0), (20.0, 20.0), 0.5)
    keep = ~inside_circle(p.positions, (10.0, 10.0), 3.0)
    q = p.subset(keep)
    assert q.count < p.count
    assert np.all(np.linalg.norm(q.positions - 10.0, axis=1) >= 3.0)
