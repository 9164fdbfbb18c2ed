"""Geometry edits: pre-cracks, holes and notches.

Contract
--------
* A 2D pre-crack is a segment ``[[x0, y0], [x1, y1]]`` (mm); no bond is created
  between two particles whose connecting segment crosses it
  (:func:`crosses_any`).
* Holes (circles/spheres) and notches (polygons, 2D) remove the particles whose
  centres lie inside them (:func:`inside_circle`, :func:`inside_polygon`).

All predicates are vectorised over particles ``[n, dim]`` or pairs ``[m, dim]``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]


def _cross2(a: Array, b: Array) -> Array:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def segments_cross(p: Array, q: Array, a: ArrayLike, b: ArrayLike) -> NDArray[np.bool_]:
    """Whether segments ``p[k] -> q[k]`` ([m, 2]) cross the segment ``a -> b`` ([2]).

    Touching at an end point counts as crossing, so a crack that ends exactly on
    a particle centre still cuts the bonds through that centre's far side.
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    d = q - p
    e = b - a
    denom = _cross2(d, e[None, :])
    ap = a[None, :] - p
    with np.errstate(divide="ignore", invalid="ignore"):
        t = _cross2(ap, e[None, :]) / denom
        u = _cross2(ap, d) / denom
    eps = 1e-12
    return (np.abs(denom) > eps) & (t >= -eps) & (t <= 1 + eps) & (u >= -eps) & (u <= 1 + eps)


def crosses_any(p: Array, q: Array, cracks: list[Array]) -> NDArray[np.bool_]:
    """Whether each pair segment ``p[k] -> q[k]`` crosses any crack segment, shape [m]."""
    cut = np.zeros(p.shape[0], dtype=bool)
    for crack in cracks:  # a handful of cracks, each test vectorised over all pairs
        crack = np.asarray(crack, dtype=float)
        if p.shape[1] != 2:
            raise NotImplementedError("pre-cracks are implemented for 2D models")
        cut |= segments_cross(p, q, crack[0], crack[1])
    return cut


def inside_circle(points: Array, center: ArrayLike, radius: float) -> NDArray[np.bool_]:
    """Whether points [n, dim] lie strictly inside the circle/sphere."""
    c = np.asarray(center, dtype=float)
    return np.sum((points - c) ** 2, axis=1) < radius**2


def inside_polygon(points: Array, vertices: ArrayLike) -> NDArray[np.bool_]:
    """Whether 2D points [n, 2] lie inside the polygon ``vertices`` [k, 2] (even-odd rule)."""
    v = np.asarray(vertices, dtype=float)
    x, y = points[:, 0][:, None], points[:, 1][:, None]
    x0, y0 = v[:, 0][None, :], v[:, 1][None, :]
    v1 = np.roll(v, -1, axis=0)
    x1, y1 = v1[:, 0][None, :], v1[:, 1][None, :]
    straddles = (y0 > y) != (y1 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_at = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
    hits = straddles & (x < x_at)
    return np.count_nonzero(hits, axis=1) % 2 == 1
