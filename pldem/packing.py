"""Granular packings: regular packings of equal discs/spheres and a seeded gravity deposition.

Contract
--------
Pure functions returning centres ``[n, dim]`` (mm) and radii ``[n]`` (mm) of
touching, non-overlapping discs (2D) or spheres (3D); nothing is random unless
a ``seed`` is given, and the same seed gives the same packing bit for bit
(``numpy.random.default_rng(seed)``).

* :func:`hexagonal_packing` and :func:`square_packing`: equal discs of radius
  ``r`` in rows along x, the first centre at ``origin``; hexagonal rows are
  ``sqrt(3) r`` apart and every odd row is shifted by ``r`` (it is pldem's
  triangular lattice at spacing ``2 r``, :func:`pldem.particles.lattice_box`).
  :func:`cubic_packing` and :func:`fcc_packing` are the 3D counterparts.
* :func:`deposit_discs`: a geometric gravity deposition after Visscher and
  Bolsterli (Nature 239, 1972): each disc is dropped at a random x in a
  container of width ``width`` (side walls at x = 0 and x = width, floor at
  y = 0), falls straight down to its first contact, then rolls (without
  sliding or bouncing) over the disc it rests on until it touches a second
  disc on the other side of its centre, the floor or a wall, where it stops
  for good; a disc that rolls past the equator of its support falls again.
  Radii are equal, or drawn uniformly from ``[r_min, r_max]`` (polydisperse).
* :func:`packing_fraction`: the fraction of a window covered by discs,
  integrated disc by disc over the chords inside the window.
* :func:`overlaps`: the largest relative overlap ``1 - d / (r_i + r_j)`` of
  any two discs (0 when none overlap).

Every pair of touching discs of these packings is at ``r_i + r_j`` to
round-off, so that a cohesionless body (``potential.bonds = false``,
docs/model.md "Granular assemblies") built on them starts in contact and
unstressed.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

Array = NDArray[np.float64]

TOUCH_TOLERANCE = 1e-12
"""Relative distance below contact at which a rolling disc counts as touching another."""


def _rows(radius: float, columns: int, rows: int, shift: float, pitch: float) -> Array:
    """Centres of ``rows`` rows of ``columns`` discs, odd rows shifted by ``shift`` (mm)."""
    if not (radius > 0 and math.isfinite(radius)):
        raise ValueError(f"radius must be a positive number, got {radius!r}")
    if columns < 1 or rows < 1:
        raise ValueError(f"columns and rows must be >= 1, got {columns!r} x {rows!r}")
    iy, ix = np.divmod(np.arange(columns * rows), columns)
    x = 2.0 * radius * ix + shift * (iy % 2)
    return np.stack([x, pitch * iy], axis=1).astype(float)


def hexagonal_packing(
    radius: float, columns: int, rows: int, origin: tuple[float, float] = (0.0, 0.0)
) -> tuple[Array, Array]:
    """Hexagonal (close) packing of equal discs: ``rows`` rows of ``columns`` discs.

    Parameters
    ----------
    radius : float
        Disc radius ``r`` (mm).
    columns, rows : int
        Discs per row and number of rows; odd rows are shifted by ``+r``.
    origin : tuple of float
        Centre of the first disc (mm).

    Returns
    -------
    centres : ndarray, shape [columns * rows, 2]
        Row by row, x fastest (mm); rows ``sqrt(3) r`` apart.
    radii : ndarray, shape [columns * rows]
        All ``r`` (mm).
    """
    x = _rows(radius, columns, rows, radius, math.sqrt(3.0) * radius)
    return x + np.asarray(origin, dtype=float), np.full(x.shape[0], float(radius))


def square_packing(
    radius: float, columns: int, rows: int, origin: tuple[float, float] = (0.0, 0.0)
) -> tuple[Array, Array]:
    """Square packing of equal discs, centres ``2 r`` apart along x and y.

    Parameters and returns as :func:`hexagonal_packing`.
    """
    x = _rows(radius, columns, rows, 0.0, 2.0 * radius)
    return x + np.asarray(origin, dtype=float), np.full(x.shape[0], float(radius))


def cubic_packing(radius: float, counts: tuple[int, int, int]) -> tuple[Array, Array]:
    """Simple-cubic packing of equal spheres, ``counts`` along x, y, z, the first at the origin.

    Returns centres [n, 3] (mm, x fastest) and radii [n] (mm).
    """
    if not (radius > 0 and math.isfinite(radius)) or min(counts) < 1:
        raise ValueError(f"need radius > 0 and counts >= 1, got {radius!r}, {counts!r}")
    grid = np.stack(np.meshgrid(*[np.arange(c) for c in counts], indexing="ij"), axis=-1)
    x = 2.0 * radius * grid.transpose(2, 1, 0, 3).reshape(-1, 3).astype(float)
    return x, np.full(x.shape[0], float(radius))


def fcc_packing(radius: float, cells: tuple[int, int, int]) -> tuple[Array, Array]:
    """Face-centred cubic packing of equal spheres: ``cells`` cubic cells of side ``2 sqrt(2) r``.

    Every sphere touches its 12 nearest neighbours (``2 r`` apart).  Returns
    centres [n, 3] (mm, the 4-site basis of each cell, sites inside the closed
    box of the cells) and radii [n] (mm).
    """
    if not (radius > 0 and math.isfinite(radius)) or min(cells) < 1:
        raise ValueError(f"need radius > 0 and cells >= 1, got {radius!r}, {cells!r}")
    half = math.sqrt(2.0) * radius  # half the cell side
    grid = np.stack(np.meshgrid(*[np.arange(2 * c + 1) for c in cells], indexing="ij"), axis=-1)
    ijk = grid.transpose(2, 1, 0, 3).reshape(-1, 3)
    ijk = ijk[ijk.sum(axis=1) % 2 == 0]
    x = half * ijk.astype(float)
    return x, np.full(x.shape[0], float(radius))


def _fall(x0: float, top: float, r: float, c: Array, rad: Array, exclude: int) -> tuple[float, int]:
    """Height of the centre where a disc falling at ``x0`` from ``top`` first touches.

    Returns the height and the index of the disc it lands on (-1: the floor);
    disc ``exclude`` (the one it just rolled off, -1: none) is not landed on.
    """
    reach = r + rad
    dx = x0 - c[:, 0]
    under = np.abs(dx) < reach
    if exclude >= 0:
        under[exclude] = False
    best, hit = r, -1
    if under.any():
        k = np.flatnonzero(under)
        y = c[k, 1] + np.sqrt(np.maximum(reach[k] ** 2 - dx[k] ** 2, 0.0))
        y = np.where(y <= top * (1.0 + 1e-12) + 1e-12, y, -np.inf)  # only discs below it
        m = int(np.argmax(y))
        if y[m] > best:
            best, hit = float(y[m]), int(k[m])
    return best, hit


def _roll(p: Array, k: int, r: float, c: Array, rad: Array, width: float) -> tuple[Array, str, int]:
    """Roll the disc at ``p`` (touching disc ``k``) downhill around ``k`` to its next event.

    Returns the new centre and what stops it: ``"disc"`` (with the index of the
    disc touched), ``"floor"``, ``"wall"`` or ``"free"`` (it passed the equator
    of ``k`` and falls again).
    """
    ck, rho = c[k], r + rad[k]
    theta0 = math.atan2(p[1] - ck[1], p[0] - ck[0])
    if theta0 <= 0.0 or theta0 >= math.pi:  # at or below its equator: it falls off
        return p, "free", -1
    if abs(math.cos(theta0)) < 1e-15:  # balanced on top: tip over to the right
        theta0 -= 1e-12
    sense = -1.0 if math.cos(theta0) > 0 else 1.0  # towards the equator on its side
    end = 0.0 if sense < 0 else math.pi
    span = abs(end - theta0)  # angle still to roll (<= pi/2)

    def at(t: float) -> Array:
        th = theta0 + sense * t
        return ck + rho * np.array([math.cos(th), math.sin(th)])

    velocity = sense * np.array([-math.sin(theta0), math.cos(theta0)])
    if (p[0] >= width - r * (1.0 + 1e-12) and velocity[0] > 0) or (
        p[0] <= r * (1.0 + 1e-12) and velocity[0] < 0
    ):
        return p, "wall", -1  # against the wall it rolls towards: it rests there
    best, what, other = span, "free", -1
    # floor: centre height r
    s = (r - ck[1]) / rho
    if -1.0 <= s <= 1.0:
        for th in (math.asin(s), math.pi - math.asin(s)):
            t = (th - theta0) * sense
            if 0.0 < t < best:
                best, what = t, "floor"
    # walls: centre at x = r or width - r
    for xw in (r, width - r):
        s = (xw - ck[0]) / rho
        if -1.0 <= s <= 1.0:
            a = math.acos(s)
            for th in (a, -a):
                t = (th - theta0) * sense
                if 0.0 < t < best and at(t)[1] > ck[1] - 1e-12:
                    best, what = t, "wall"
    # other discs: circle of radius rho about ck meets circle of radius r + r_j about c_j
    d = c - ck
    dist = np.hypot(d[:, 0], d[:, 1])
    rj = r + rad
    near = (dist < rho + rj) & (dist > abs(rho - rj)) & (np.arange(c.shape[0]) != k)
    for j in np.flatnonzero(near):
        a = (rho**2 - rj[j] ** 2 + dist[j] ** 2) / (2.0 * dist[j])
        phi = math.atan2(d[j, 1], d[j, 0])
        half = math.acos(max(-1.0, min(1.0, a / rho)))
        for th in (phi + half, phi - half):
            t = ((th - theta0) * sense) % (2.0 * math.pi)
            if t > 2.0 * math.pi - 1e-9:
                t -= 2.0 * math.pi
            if abs(t) <= 1e-9:  # touching it already: an event now if rolling into it
                if float(np.dot(p - c[j], velocity)) < 0.0 and 0.0 < best:
                    best, what, other = 0.0, "disc", int(j)
            elif t < best:
                best, what, other = t, "disc", int(j)
    return at(best), what, other


def _pivot(p: Array, k: int, j: int, c: Array) -> int:
    """The support (``k`` or ``j``) to roll over from ``p``, both on one side of it; -1: none.

    Rolling downhill over one support must move the disc away from the other.
    """
    for s, o in ((j, k), (k, j)) if c[j, 1] < c[k, 1] else ((k, j), (j, k)):
        arm = p - c[s]
        down = np.array([arm[1], -arm[0]]) if arm[0] > 0 else np.array([-arm[1], arm[0]])
        if float(np.dot(p - c[o], down)) >= 0.0:
            return int(s)
    return -1


def deposit_discs(
    count: int,
    width: float,
    radius: float | tuple[float, float],
    seed: int = 0,
) -> tuple[Array, Array]:
    """Drop ``count`` discs one by one into a container of ``width`` (mm): a random packing.

    Each disc starts at a random x (uniform in ``[r, width - r]``) above
    everything, falls to its first contact and rolls over its support until
    it rests on two discs astride its centre, on the floor or against a wall
    (see the module docstring).  Discs never overlap: every rest position
    touches its supports exactly (to round-off).

    Parameters
    ----------
    count : int
        Number of discs.
    width : float
        Container width (mm); side walls at x = 0 and x = width, floor at y = 0.
    radius : float or (r_min, r_max)
        Equal radii, or radii drawn uniformly from ``[r_min, r_max]`` (mm).
    seed : int
        Seed of ``numpy.random.default_rng``: the same seed, the same packing.

    Returns
    -------
    centres : ndarray, shape [count, 2]
        In the order dropped (mm).
    radii : ndarray, shape [count]
        (mm).

    Raises
    ------
    ValueError
        For a count below 1, a non-positive radius, or a width below one diameter.
    """
    if isinstance(radius, tuple):
        lo, hi = float(radius[0]), float(radius[1])
    else:
        lo = hi = float(radius)
    if count < 1 or not (0 < lo <= hi and math.isfinite(hi)):
        raise ValueError(f"need count >= 1 and 0 < r_min <= r_max, got {count!r}, {radius!r}")
    if not width >= 2.0 * hi:
        raise ValueError(f"width {width!r} is below one diameter {2.0 * hi!r}")
    rng = np.random.default_rng(seed)
    radii = np.full(count, lo) if lo == hi else rng.uniform(lo, hi, count)
    drops = rng.uniform(0.0, 1.0, count)
    centres = np.zeros((count, 2))
    for n in range(count):
        r = float(radii[n])
        c, rad = centres[:n], radii[:n]
        x0 = r + (width - 2.0 * r) * float(drops[n])
        top, off = math.inf, -1
        for _ in range(4 * count + 16):  # each fall or roll moves the disc down
            y, k = _fall(x0, top, r, c, rad, off)
            p = np.array([x0, y])
            if k < 0:
                break
            what = ""
            for _ in range(4 * count + 16):
                p, what, j = _roll(p, k, r, c, rad, width)
                if what != "disc":
                    break
                if min(c[k, 0], c[j, 0]) <= p[0] <= max(c[k, 0], c[j, 0]):
                    what = "rest"  # two supports astride its centre
                    break
                k = _pivot(p, k, j, c)
                if k < 0:
                    what = "rest"  # wedged: neither support lets it roll down
                    break
            if what != "free":
                break
            x0, top, off = float(p[0]), float(p[1]), k
        centres[n] = p
    return centres, radii


def packing_fraction(
    centres: Array, radii: Array, lower: tuple[float, float], upper: tuple[float, float],
    nodes: int = 256,
) -> float:  # fmt: skip
    """Fraction of the window ``[lower, upper]`` (mm) covered by non-overlapping discs.

    The area of every disc inside the window is integrated over its chords,
    ``x = x_c + r sin(phi)``, by the midpoint rule with ``nodes`` points (each
    chord clipped to the window; about 1e-5 relative for a disc the window cuts).
    """
    (x0, y0), (x1, y1) = lower, upper
    xc, yc, r = centres[:, 0], centres[:, 1], radii
    lo = np.arcsin(np.clip((x0 - xc) / r, -1.0, 1.0))
    hi = np.arcsin(np.clip((x1 - xc) / r, -1.0, 1.0))
    t = (np.arange(nodes) + 0.5) / nodes
    phi = lo[:, None] + (hi - lo)[:, None] * t[None, :]  # [n, nodes]
    half = r[:, None] * np.cos(phi)
    chord = np.clip(yc[:, None] + half, y0, y1) - np.clip(yc[:, None] - half, y0, y1)
    area = np.sum(chord * half, axis=1) * (hi - lo) / nodes
    return float(np.sum(area) / ((x1 - x0) * (y1 - y0)))


def overlaps(centres: Array, radii: Array) -> float:
    """Largest relative overlap ``1 - |x_i - x_j| / (r_i + r_j)`` of any pair (0: none overlap)."""
    tree = cKDTree(centres)
    pairs = tree.query_pairs(2.0 * float(radii.max()), output_type="ndarray")
    if pairs.size == 0:
        return 0.0
    i, j = pairs[:, 0], pairs[:, 1]
    d = np.linalg.norm(centres[i] - centres[j], axis=1)
    return float(max(0.0, np.max(1.0 - d / (radii[i] + radii[j]))))
