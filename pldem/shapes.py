"""Shape primitives of a body: discs and boxes in 2D, spheres, cylinders and boxes in 3D.

Contract
--------
* A body given as ``[[geometry.bodies]]`` is the union of its primitives
  (:class:`Primitive`): ``disc`` (2D) / ``sphere`` (3D) with ``center`` and
  ``radius``; ``box`` with ``lower`` and ``upper``; ``cylinder`` (3D) from
  ``start`` to ``end`` (the axis' end points) with ``radius``.  Lengths in mm.
* The boundary belongs to the body, as everywhere in :mod:`pldem.boundary`:
  a site within ``tol`` of a primitive is in it (:func:`inside_union`).
* Bonds: a bond is cut iff its segment passes through the exterior of the
  union farther than ``tol`` from it (:func:`segments_leave_union`).  Each
  primitive is convex, so it holds one interval ``[t_in, t_out]`` of a segment
  ``p + t (q - p)``; the bond stays when the intervals of the primitives grown
  by ``tol`` cover ``[0, 1]``.  A single primitive never cuts a bond between
  two of its own sites (convexity); a union of several can (a re-entrant corner
  of two boxes, the waist between two discs).
* With a 2D outline too, the body is the union of the outline and the primitives
  (:func:`bonds_leaving_with_bodies`): the stretches of a bond outside every
  primitive must stay in the outline, by the rule of :mod:`pldem.boundary`.

Everything is vectorised over points ``[n, dim]`` or segments ``[m, dim]``; the
only loops run over the few primitives of a body.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .boundary import ON_BOUNDARY, Region, bonds_leaving, in_body, on_boundary

Array = NDArray[np.float64]
Mask = NDArray[np.bool_]

SHAPES = {2: ("disc", "box"), 3: ("sphere", "cylinder", "box")}
"""The primitives of each dimension."""
CURVED = ("disc", "sphere", "cylinder")
"""Primitives with a curved boundary (named face regions mean little on them)."""


@dataclass(frozen=True)
class Primitive:
    """One convex primitive.

    Attributes
    ----------
    shape : {"disc", "sphere", "box", "cylinder"}
        Its kind.
    a, b : tuple of float, length dim
        ``disc``/``sphere``: ``a`` the centre (``b`` empty); ``box``: the lower and
        upper corners; ``cylinder``: the two end points of the axis (mm).
    radius : float
        Radius of a disc, sphere or cylinder (mm); 0 for a box.
    """

    shape: str
    a: tuple[float, ...]
    b: tuple[float, ...] = ()
    radius: float = 0.0

    @property
    def dim(self) -> int:
        """Spatial dimension."""
        return len(self.a)

    @property
    def anchor(self) -> tuple[float, ...]:
        """The point the lattice is laid from (mm): centre, box's lower corner, cylinder's start."""
        return self.a

    def bounds(self) -> tuple[Array, Array]:
        """Axis-aligned bounding box ``(lower [dim], upper [dim])`` (mm)."""
        a = np.asarray(self.a, dtype=float)
        if self.shape in ("disc", "sphere"):
            return a - self.radius, a + self.radius
        b = np.asarray(self.b, dtype=float)
        if self.shape == "box":
            return a, b
        # cylinder: the end discs' extent along each axis is r sqrt(1 - n_d^2)
        n = (b - a) / np.linalg.norm(b - a)
        reach = self.radius * np.sqrt(np.clip(1.0 - n**2, 0.0, 1.0))
        return np.minimum(a, b) - reach, np.maximum(a, b) + reach

    def measure(self) -> float:
        """Area (2D, mm^2) or volume (3D, mm^3)."""
        if self.shape == "disc":
            return math.pi * self.radius**2
        if self.shape == "sphere":
            return 4.0 / 3.0 * math.pi * self.radius**3
        if self.shape == "box":
            return math.prod(u - lo for lo, u in zip(self.a, self.b))
        length = math.dist(self.a, self.b)
        return math.pi * self.radius**2 * length

    def inside(self, points: Array, tol: float = 0.0) -> Mask:
        """Whether points [n, dim] lie in the primitive or within ``tol`` (mm) of it."""
        a = np.asarray(self.a, dtype=float)
        if self.shape in ("disc", "sphere"):
            return np.sum((points - a) ** 2, axis=1) <= (self.radius + tol) ** 2
        b = np.asarray(self.b, dtype=float)
        if self.shape == "box":
            return np.all((points >= a - tol) & (points <= b + tol), axis=1)
        axis = b - a
        length = float(np.linalg.norm(axis))
        n = axis / length
        s = (points - a) @ n
        perp = points - a - s[:, None] * n
        radial = np.einsum("nd,nd->n", perp, perp)
        return (s >= -tol) & (s <= length + tol) & (radial <= (self.radius + tol) ** 2)

    def clip(self, p: Array, q: Array, tol: float = 0.0) -> tuple[Array, Array]:
        """The interval ``[t_in, t_out]`` ([m] each) of segments ``p + t (q - p)`` inside.

        The primitive is grown by ``tol`` (mm); ``t_in > t_out`` when a segment
        misses it.  ``t`` is not clipped to ``[0, 1]``.
        """
        a = np.asarray(self.a, dtype=float)
        d = q - p
        m = p.shape[0]
        if self.shape in ("disc", "sphere"):
            return _ball_interval(p - a, d, self.radius + tol)
        b = np.asarray(self.b, dtype=float)
        if self.shape == "box":
            return _slab_interval(p, d, a - tol, b + tol)
        axis = b - a
        length = float(np.linalg.norm(axis))
        n = axis / length
        s0 = (p - a) @ n
        ds = d @ n
        lo, hi = _slab_interval(
            s0[:, None], ds[:, None], np.array([-tol]), np.array([length + tol])
        )
        perp0 = p - a - s0[:, None] * n
        dperp = d - ds[:, None] * n
        r_in, r_out = _ball_interval(perp0, dperp, self.radius + tol)
        assert lo.shape == (m,)
        return np.maximum(lo, r_in), np.minimum(hi, r_out)


def _ball_interval(p: Array, d: Array, radius: float) -> tuple[Array, Array]:
    """Interval of ``t`` where ``|p + t d| <= radius`` ([m] each; empty as lo > hi)."""
    aa = np.einsum("md,md->m", d, d)
    bb = np.einsum("md,md->m", p, d)
    cc = np.einsum("md,md->m", p, p) - radius**2
    moving = aa > 0.0
    disc = bb**2 - aa * cc
    root = np.sqrt(np.maximum(disc, 0.0))
    safe = np.where(moving, aa, 1.0)
    lo = np.where(moving, (-bb - root) / safe, np.where(cc <= 0.0, -np.inf, np.inf))
    hi = np.where(moving, (-bb + root) / safe, np.where(cc <= 0.0, np.inf, -np.inf))
    miss = moving & (disc < 0.0)
    return np.where(miss, np.inf, lo), np.where(miss, -np.inf, hi)


def _slab_interval(p: Array, d: Array, lower: Array, upper: Array) -> tuple[Array, Array]:
    """Interval of ``t`` where ``lower <= p + t d <= upper`` in every coordinate ([m] each)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (lower - p) / d
        t2 = (upper - p) / d
    moving = d != 0.0
    inside = (p >= lower) & (p <= upper)
    lo = np.where(moving, np.minimum(t1, t2), np.where(inside, -np.inf, np.inf))
    hi = np.where(moving, np.maximum(t1, t2), np.where(inside, np.inf, -np.inf))
    return lo.max(axis=1), hi.min(axis=1)


def union_bounds(bodies: tuple[Primitive, ...]) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Bounding box ``(lower, upper)`` of a union of primitives (mm)."""
    lows, highs = zip(*(body.bounds() for body in bodies))
    lower = np.min(np.stack(lows), axis=0)
    upper = np.max(np.stack(highs), axis=0)
    return tuple(map(float, lower)), tuple(map(float, upper))


def anchored_lower(
    lower: tuple[float, ...], anchor: tuple[float, ...], period: tuple[float, ...]
) -> tuple[float, ...]:
    """The corner at or below ``lower`` from which a lattice of ``period`` hits ``anchor`` (mm).

    A lattice laid from the returned corner has a site at ``anchor`` (it repeats
    every ``period`` along each axis), so a disc's particles are symmetric about its
    centre whatever its radius.
    """
    return tuple(a - math.ceil((a - lo) / p - 1e-9) * p for lo, a, p in zip(lower, anchor, period))


def inside_union(bodies: tuple[Primitive, ...], points: Array, tol: float) -> Mask:
    """Whether points [n, dim] lie in any primitive or within ``tol`` (mm) of one."""
    out = np.zeros(points.shape[0], dtype=bool)
    for body in bodies:  # a few primitives
        out |= body.inside(points, tol)
    return out


def segments_leave_union(bodies: tuple[Primitive, ...], p: Array, q: Array, tol: float) -> Mask:
    """Whether segments ``p[k] -> q[k]`` ([m, dim]) pass outside the union grown by ``tol``.

    The segment stays inside when the primitives' intervals (:meth:`Primitive.clip`)
    chain from ``t = 0`` to ``t = 1``: each pass over the primitives extends the
    covered stretch ``[0, reach]`` by every interval that starts within it, and
    ``len(bodies)`` passes reach as far as any chain can.
    """
    m = p.shape[0]
    if len(bodies) < 2 or m == 0:
        return np.zeros(m, dtype=bool)  # a convex body holds every segment between its points
    intervals = [body.clip(p, q, tol) for body in bodies]
    eps = 1e-12
    reach = np.zeros(m)
    for _ in range(len(bodies)):
        for lo, hi in intervals:
            extends = (lo <= reach + eps) & (hi > reach)
            reach = np.where(extends, hi, reach)
    return reach < 1.0 - eps


def uncovered(
    bodies: tuple[Primitive, ...], p: Array, q: Array, tol: float
) -> tuple[NDArray[np.int64], Array, Array]:
    """The stretches of segments ``p[k] -> q[k]`` ([m, dim]) outside every grown primitive.

    Returns ``(segment [g], t_start [g], t_end [g])``: stretch ``g`` of segment
    ``segment[g]`` runs over ``t in [t_start, t_end]`` of ``p + t (q - p)``.
    """
    m = p.shape[0]
    lo = np.empty((m, len(bodies)))
    hi = np.empty((m, len(bodies)))
    for c, body in enumerate(bodies):  # a few primitives
        lo[:, c], hi[:, c] = body.clip(p, q, tol)
    lo, hi = np.clip(lo, 0.0, 1.0), np.clip(hi, 0.0, 1.0)
    empty = lo >= hi
    lo[empty], hi[empty] = 2.0, 2.0  # sorted last, past the segment
    order = np.argsort(lo, axis=1)
    lo, hi = np.take_along_axis(lo, order, 1), np.take_along_axis(hi, order, 1)
    rows, starts, ends = [], [], []
    reach = np.zeros(m)
    for c in range(len(bodies) + 1):  # sweep the intervals in order of their start
        last = c == len(bodies)
        start = np.ones(m) if last else lo[:, c]
        gap = (start > reach) & (start <= 1.0)  # (an empty interval starts at 2)
        rows.append(np.flatnonzero(gap))
        starts.append(reach[gap])
        ends.append(start[gap])
        if not last:
            reach = np.maximum(reach, np.where(start <= 1.0, hi[:, c], reach))
    return np.concatenate(rows), np.concatenate(starts), np.concatenate(ends)


def bonds_leaving_with_bodies(
    region: Region,
    bodies: tuple[Primitive, ...],
    x: Array,
    i: NDArray[np.int64],
    j: NDArray[np.int64],
    spacing: float,
) -> Mask:
    """Bonds ``x[i] -> x[j]`` that leave the union of a 2D outline ``region`` and ``bodies``.

    A bond between two particles of the outline that stays in it
    (:func:`pldem.boundary.bonds_leaving`) stays.  Of the others, the stretches outside
    every primitive grown by ``tol`` (:func:`uncovered`) are split where they cross the
    outline's edges, and the bond is cut when the midpoint of a piece longer than
    ``2 tol`` lies outside the outline, farther than ``tol`` from it.
    """
    tol = ON_BOUNDARY * spacing
    in_outline = in_body(region, x, spacing)
    both = in_outline[i] & in_outline[j]
    leave = np.zeros(i.shape[0], dtype=bool)
    k = np.flatnonzero(both)
    leave[k] = bonds_leaving(region, x, i[k], j[k], spacing)
    k = np.flatnonzero(leave | ~both)
    leave[k] = False
    if k.size == 0:
        return leave
    p, q = x[i[k]], x[j[k]]
    rows, start, end = uncovered(bodies, p, q, tol)
    d = q[rows] - p[rows]
    long = (end - start) * np.linalg.norm(d, axis=1) > 2.0 * tol
    rows, start, end, d = rows[long], start[long], end[long], d[long]
    a = p[rows] + start[:, None] * d
    b = p[rows] + end[:, None] * d
    out_of = _stretches_outside(region, a, b, spacing)
    leave[k[rows[out_of]]] = True
    return leave


MAX_CROSSINGS = 8
"""Outline edges a stretch of a bond is split at (bonds are a few spacings long)."""


def _stretches_outside(region: Region, a: Array, b: Array, spacing: float) -> Mask:
    """Whether the segments ``a -> b`` ([g, 2]) have a point outside the 2D ``region``.

    "Outside": farther than ``ON_BOUNDARY * spacing`` from the region and not in it.
    """
    tol = ON_BOUNDARY * spacing
    e0, e1 = region.elements[:, 0], region.elements[:, 1]
    out = np.zeros(a.shape[0], dtype=bool)
    chunk = max(1, 4_000_000 // max(e0.shape[0], 1))
    for lo in range(0, a.shape[0], chunk):  # chunks bound the [g, e] temporaries
        p, d = a[lo : lo + chunk], b[lo : lo + chunk] - a[lo : lo + chunk]
        e = e1 - e0
        denom = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]
        ap = e0[None, :, :] - p[:, None, :]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (ap[..., 0] * e[None, :, 1] - ap[..., 1] * e[None, :, 0]) / denom
            u = (ap[..., 0] * d[:, None, 1] - ap[..., 1] * d[:, None, 0]) / denom
        hit = (np.abs(denom) > 0.0) & (t > 0.0) & (t < 1.0) & (u >= 0.0) & (u <= 1.0)
        t = np.sort(np.where(hit, t, np.inf), axis=1)[:, :MAX_CROSSINGS]
        cuts = np.concatenate([np.zeros((p.shape[0], 1)), t, np.ones((p.shape[0], 1))], axis=1)
        cuts = np.minimum(cuts, 1.0)
        mid_t = 0.5 * (cuts[:, 1:] + cuts[:, :-1])  # [g, pieces]
        piece = (cuts[:, 1:] - cuts[:, :-1]) * np.linalg.norm(d, axis=1)[:, None] > 2.0 * tol
        g, c = np.nonzero(piece)
        mid = p[g] + mid_t[g, c][:, None] * d[g]
        outside = ~region.inside(mid)
        if outside.any():
            outside[outside] = ~on_boundary(region, mid[outside], spacing)
        out[lo + g[outside]] = True
    return out
