"""Particles and lattice generators.

Contract
--------
A :class:`Particles` holds reference positions ``[n, dim]`` (mm), radii ``[n]``
(mm) and volumes ``[n]`` (mm^3; in 2D the area times the thickness) plus the
lattice ``arrangement`` name, which calibration needs to build lattice sums.
Generators fill a box ``[lower, upper]`` with a lattice of spacing ``a``; radii
are ``a / 2`` (neighbours touch), volumes are the Voronoi cell of the lattice.

Irregular sets (:data:`IRREGULAR`, docs/model.md "Irregular particle sets") are
seeded: :func:`perturbed_lattice` moves every site of a lattice by a random
offset of at most ``disorder * a``; :func:`poisson_disc` throws darts at a
minimum distance ``POISSON_MIN_DISTANCE[dim] * a``, so that the mean nearest-neighbour
distance is ``a``.  Their radii are polydisperse, half the mean distance to the
``2 dim`` nearest neighbours (:func:`nearest_distances`); their volumes are
uniform, the box volume divided by the count (the lattice cell for a perturbed
lattice).  The same seed gives the
same positions, bit for bit (``numpy.random.default_rng(seed)``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

ARRANGEMENTS = ("square", "triangular", "simple_cubic", "fcc")
IRREGULAR = {
    2: ("perturbed_square", "perturbed_triangular", "poisson_disc"),
    3: ("perturbed_simple_cubic", "perturbed_fcc", "poisson_disc"),
}
"""Seeded irregular arrangements per dimension (``poisson_disc`` exists in both)."""
MAX_DISORDER = 0.45
"""Largest disorder of a perturbed lattice (sites stay at least ``0.1 a`` apart)."""
POISSON_MIN_DISTANCE = {2: 1.0 / 1.080, 3: 1.0 / 1.052}
"""Minimum distance of Poisson-disc points in spacings, per dimension: the mean
nearest distance of :func:`dart_throwing` is 1.080 (2D) and 1.052 (3D) times its
minimum distance (measured on periodic boxes of about 2300 points)."""
POISSON_ROUNDS = 24
"""Dart-throwing rounds of :func:`poisson_disc` (each throws as many darts as the
expected count; the set is then within a few per cent of saturation)."""


@dataclass(frozen=True)
class Particles:
    """Reference state of a particle assembly.

    Parameters
    ----------
    positions : ndarray, shape [n, dim]
        Reference centres (mm).
    radii : ndarray, shape [n]
        Radii (mm).
    volumes : ndarray, shape [n]
        Particle volumes (mm^3); for 2D models area times thickness.
    arrangement : str
        Lattice name (one of ``ARRANGEMENTS``), an irregular set (``IRREGULAR``)
        or ``"custom"``.
    spacing : float
        Lattice nearest-neighbour spacing (mm); the base lattice's for a
        perturbed lattice, the mean nearest distance for a Poisson-disc set.
    thickness : float
        Out-of-plane thickness for 2D models (mm); 1 in 3D.
    """

    positions: Array
    radii: Array
    volumes: Array
    arrangement: str = "custom"
    spacing: float = 1.0
    thickness: float = 1.0
    tags: dict = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        pos = np.ascontiguousarray(self.positions, dtype=float)
        if pos.ndim != 2 or pos.shape[1] not in (2, 3):
            raise ValueError(f"positions must have shape [n, 2|3], got {pos.shape}")
        n = pos.shape[0]
        radii = np.broadcast_to(np.asarray(self.radii, dtype=float), (n,)).copy()
        volumes = np.broadcast_to(np.asarray(self.volumes, dtype=float), (n,)).copy()
        for a in (pos, radii, volumes):
            a.setflags(write=False)
        object.__setattr__(self, "positions", pos)
        object.__setattr__(self, "radii", radii)
        object.__setattr__(self, "volumes", volumes)

    @property
    def count(self) -> int:
        """Number of particles."""
        return self.positions.shape[0]

    @property
    def dim(self) -> int:
        """Spatial dimension (2 or 3)."""
        return self.positions.shape[1]

    def subset(self, keep: NDArray[np.bool_]) -> Particles:
        """Return the particles where ``keep`` [n] is true."""
        return Particles(
            self.positions[keep],
            self.radii[keep],
            self.volumes[keep],
            self.arrangement,
            self.spacing,
            self.thickness,
        )


def _grid(lower: Array, upper: Array, steps: Array) -> Array:
    """Points ``lower + k * steps`` inside the box, shape [n, dim] (C order, x fastest)."""
    counts = np.floor((upper - lower) / steps + 1e-9).astype(int) + 1
    axes = [lower[d] + steps[d] * np.arange(counts[d]) for d in range(len(lower))]
    mesh = np.meshgrid(*axes, indexing="ij")
    return np.stack([m.ravel(order="F") for m in mesh], axis=1)


def lattice_offsets(arrangement: str) -> tuple[Array, float]:
    """Basis of a lattice with unit spacing: (basis vectors [k, dim], cell volume per site).

    The cell volume is the area (2D) or volume (3D) per site for spacing 1.
    """
    if arrangement == "square":
        return np.eye(2), 1.0
    if arrangement == "triangular":
        return np.array([[1.0, 0.0], [0.5, np.sqrt(3.0) / 2.0]]), np.sqrt(3.0) / 2.0
    if arrangement == "simple_cubic":
        return np.eye(3), 1.0
    if arrangement == "fcc":
        h = 1.0 / np.sqrt(2.0)
        return np.array([[h, h, 0.0], [h, 0.0, h], [0.0, h, h]]), 1.0 / np.sqrt(2.0)
    raise ValueError(
        f"unknown arrangement {arrangement!r}; choose one of {', '.join(ARRANGEMENTS)}"
    )


def lattice_box(
    arrangement: str,
    lower: tuple[float, ...],
    upper: tuple[float, ...],
    spacing: float,
    thickness: float = 1.0,
) -> Particles:
    """Fill the box ``[lower, upper]`` (mm) with a lattice of nearest spacing ``spacing`` (mm).

    Parameters
    ----------
    arrangement : {"square", "triangular", "simple_cubic", "fcc"}
        Lattice type; 2D names need 2D bounds, 3D names 3D bounds.
    lower, upper : tuple of float, length dim
        Box corners (mm).
    spacing : float
        Nearest-neighbour distance (mm).
    thickness : float
        Out-of-plane thickness for 2D lattices (mm).

    Returns
    -------
    Particles
        Sites inside the box; the first site is at ``lower``.
    """
    lower_a = np.asarray(lower, dtype=float)
    upper_a = np.asarray(upper, dtype=float)
    basis, cell = lattice_offsets(arrangement)
    dim = basis.shape[1]
    _check_box(lower_a, upper_a, dim, spacing, f"{arrangement} lattice")
    if arrangement in ("square", "simple_cubic"):
        pos = _grid(lower_a, upper_a, np.full(dim, spacing))
    elif arrangement == "triangular":
        dy = spacing * np.sqrt(3.0) / 2.0
        rows = _grid(lower_a, upper_a, np.array([spacing / 2.0, dy]))
        # keep every other x on alternating rows: (ix + iy) even
        ix = np.rint((rows[:, 0] - lower_a[0]) / (spacing / 2.0)).astype(int)
        iy = np.rint((rows[:, 1] - lower_a[1]) / dy).astype(int)
        pos = rows[(ix + iy) % 2 == 0]
    else:  # fcc: cubic cell of side a*sqrt(2) with a 4-site basis
        side = spacing * np.sqrt(2.0)
        corners = _grid(lower_a, upper_a, np.full(3, side / 2.0))
        ijk = np.rint((corners - lower_a) / (side / 2.0)).astype(int)
        pos = corners[ijk.sum(axis=1) % 2 == 0]
    volume = cell * spacing**dim * (thickness if dim == 2 else 1.0)
    n = pos.shape[0]
    return Particles(
        pos,
        np.full(n, spacing / 2.0),
        np.full(n, volume),
        arrangement,
        float(spacing),
        float(thickness) if dim == 2 else 1.0,
    )


def is_irregular(arrangement: str) -> bool:
    """Whether ``arrangement`` names a seeded irregular set (:data:`IRREGULAR`)."""
    return arrangement in IRREGULAR[2] + IRREGULAR[3]


def base_lattice(arrangement: str, dim: int) -> str:
    """The lattice an arrangement is estimated as (counts, memory): itself, or its base.

    ``perturbed_<lattice>`` is ``<lattice>``; ``poisson_disc`` is the square
    (2D) or simple cubic (3D) lattice of the same mean spacing.
    """
    if arrangement.startswith("perturbed_"):
        return arrangement[len("perturbed_") :]
    if arrangement == "poisson_disc":
        return "square" if dim == 2 else "simple_cubic"
    return arrangement


def nearest_distances(positions: Array, box: Array | None = None) -> Array:
    """Mean distance [n] (mm) from each point to its ``2 dim`` nearest others (periodic in ``box``).

    The radius rule of irregular sets is half of it: on a square or simple cubic
    lattice it is the spacing, so their radii are ``a / 2`` as on the lattices;
    averaging over ``2 dim`` neighbours keeps a particle with one close
    neighbour from losing most of its bonds to the horizon.
    """
    from scipy.spatial import cKDTree

    n, dim = positions.shape
    k = min(2 * dim, n - 1)
    if k < 1:
        return np.full(n, np.inf)
    dist, _ = cKDTree(positions, boxsize=box).query(positions, k=k + 1)
    return dist[:, 1:].mean(axis=1)


def _check_box(lower: Array, upper: Array, dim: int, spacing: float, what: str) -> None:
    """Refuse box corners that are not ``dim``-D (``what`` names the arrangement) or inverted."""
    if lower.shape != (dim,) or upper.shape != (dim,):
        raise ValueError(f"{what} needs {dim}D box bounds")
    if not spacing > 0:
        raise ValueError(f"spacing must be > 0, got {spacing!r}")
    if np.any(upper <= lower):
        raise ValueError("box upper corner must exceed lower corner in every direction")


def perturbed_positions(sites: Array, step: float, disorder: float, seed: int) -> Array:
    """Sites ``[n, dim]`` (mm) moved by seeded offsets uniform in a ball of radius ``disorder a``.

    Parameters
    ----------
    sites : ndarray, shape [n, dim]
        Lattice sites (mm).
    step : float
        Lattice spacing (mm).
    disorder : float
        Largest offset in spacings, in ``[0, MAX_DISORDER]``.
    seed : int
        Seed of ``numpy.random.default_rng``.

    Returns
    -------
    ndarray, shape [n, dim]
        The moved sites (mm).
    """
    if not 0.0 <= disorder <= MAX_DISORDER:
        raise ValueError(f"disorder must be in [0, {MAX_DISORDER}], got {disorder!r}")
    rng = np.random.default_rng(seed)
    n, dim = sites.shape
    direction = rng.standard_normal((n, dim))
    direction /= np.maximum(np.linalg.norm(direction, axis=1), 1e-300)[:, None]
    radius = disorder * step * rng.random(n) ** (1.0 / dim)  # uniform in the ball
    return sites + direction * radius[:, None]


def perturbed_lattice(
    lattice: str,
    lower: tuple[float, ...],
    upper: tuple[float, ...],
    spacing: float,
    disorder: float,
    seed: int,
    thickness: float = 1.0,
) -> Particles:
    """A lattice over the box ``[lower, upper]`` (mm) whose sites are moved at random.

    Every site of :func:`lattice_box` moves by an offset uniform in a ball of
    radius ``disorder * spacing`` (:func:`perturbed_positions`); sites moved out
    of the box are put back on its faces (clipped), so the faces stay flat.

    Parameters
    ----------
    lattice : {"square", "triangular", "simple_cubic", "fcc"}
        The lattice that is perturbed.
    lower, upper : tuple of float, length dim
        Box corners (mm).
    spacing : float
        Nearest-neighbour distance of the lattice (mm).
    disorder : float
        Largest offset in spacings, ``0 <= disorder <= 0.45``.
    seed : int
        Seed of the offsets.
    thickness : float
        Out-of-plane thickness for 2D sets (mm).

    Returns
    -------
    Particles
        ``arrangement = "perturbed_<lattice>"``; radii [n] half the mean
        distance to the ``2 dim`` nearest others (mm), volumes [n] the lattice cell (mm^3).
    """
    base = lattice_box(lattice, lower, upper, spacing, thickness)
    lo, hi = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    pos = np.clip(perturbed_positions(base.positions, spacing, disorder, seed), lo, hi)
    return Particles(
        pos,
        0.5 * nearest_distances(pos),
        base.volumes,
        f"perturbed_{lattice}",
        float(spacing),
        base.thickness,
    )


def dart_throwing(
    size: Array, min_distance: float, seed: int, periodic: bool = False, rounds: int | None = None
) -> Array:
    """Random points ``[n, dim]`` (mm) in the box ``[0, size]`` at least ``min_distance`` apart.

    Random sequential adsorption in rounds: each round throws as many uniform
    darts as the box would hold at the density of a square lattice of spacing
    ``min_distance``, drops those within ``min_distance`` of a kept point and,
    of two new darts that conflict, the later one.  Vectorised per round
    (``cKDTree``); ``periodic`` measures distances across the faces.

    Parameters
    ----------
    size : ndarray, shape [dim]
        Box extent (mm).
    min_distance : float
        Smallest distance between two points (mm).
    seed : int
        Seed of ``numpy.random.default_rng``.
    periodic : bool
        Whether the box is periodic.
    rounds : int, optional
        Number of rounds, default :data:`POISSON_ROUNDS`.
    """
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(seed)
    dim = size.shape[0]
    box = size if periodic else None
    batch = max(int(np.ceil(np.prod(size / min_distance))), 8)
    pts = np.zeros((0, dim))
    for _ in range(POISSON_ROUNDS if rounds is None else rounds):
        darts = rng.random((batch, dim)) * size
        if periodic:
            darts = np.minimum(darts, np.nextafter(size, 0.0))  # [0, size) for the tree
        if pts.shape[0]:
            d, _ = cKDTree(pts, boxsize=box).query(
                darts, distance_upper_bound=min_distance, workers=-1
            )
            darts = darts[~(d < min_distance)]
        if darts.shape[0] > 1:
            close = cKDTree(darts, boxsize=box).query_pairs(
                min_distance * (1.0 - 1e-12), output_type="ndarray"
            )
            keep = np.ones(darts.shape[0], dtype=bool)
            keep[np.maximum(close[:, 0], close[:, 1])] = False
            darts = darts[keep]
        pts = np.concatenate([pts, darts])
    return pts


def poisson_disc(
    lower: tuple[float, ...],
    upper: tuple[float, ...],
    spacing: float,
    seed: int,
    thickness: float = 1.0,
) -> Particles:
    """Poisson-disc points in the box ``[lower, upper]`` (mm), mean nearest distance ``spacing``.

    :func:`dart_throwing` in the box at the minimum distance
    ``POISSON_MIN_DISTANCE[dim] * spacing``.  The points do not lie on the faces:
    the outermost layer is within about half a spacing of them.

    Parameters
    ----------
    lower, upper : tuple of float, length 2 or 3
        Box corners (mm).
    spacing : float
        Mean nearest-neighbour distance (mm).
    seed : int
        Seed of the darts.
    thickness : float
        Out-of-plane thickness for 2D sets (mm).

    Returns
    -------
    Particles
        ``arrangement = "poisson_disc"``; radii [n] half the mean distance
        to the ``2 dim`` nearest others (mm), volumes [n] the box volume over the count (mm^3).
    """
    lo, hi = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    dim = lo.shape[0]
    if dim not in (2, 3):
        raise ValueError(f"a poisson_disc set needs 2D or 3D box bounds, got {dim}D")
    _check_box(lo, hi, dim, spacing, f"a {dim}D arrangement")
    pts = lo + dart_throwing(hi - lo, POISSON_MIN_DISTANCE[dim] * spacing, seed)
    t = float(thickness) if dim == 2 else 1.0
    n = pts.shape[0]
    volume = float(np.prod(hi - lo)) * t / max(n, 1)
    return Particles(
        pts, 0.5 * nearest_distances(pts), np.full(n, volume), "poisson_disc", float(spacing), t
    )


@dataclass(frozen=True)
class SiteLayout:
    """How the particle sites of a body are laid out, whatever its shape.

    Attributes
    ----------
    arrangement : str
        A lattice (:data:`ARRANGEMENTS`) or an irregular set (:data:`IRREGULAR`).
    spacing : float
        Nearest spacing (mm).
    thickness : float
        Out-of-plane thickness of 2D sets (mm).
    seed : int
        Seed of an irregular set (unused for a lattice).
    disorder : float
        Largest offset of a perturbed lattice's sites, in spacings (:func:`perturbed_lattice`).
    """

    arrangement: str
    spacing: float
    thickness: float = 1.0
    seed: int = 0
    disorder: float = 0.0

    def box(self, lower: tuple[float, ...], upper: tuple[float, ...]) -> Particles:
        """The sites over the box ``[lower, upper]`` (mm).

        A lattice (:func:`lattice_box`), ``perturbed_<lattice>``
        (:func:`perturbed_lattice`) or ``poisson_disc`` (:func:`poisson_disc`).
        """
        a, step, t = self.arrangement, self.spacing, self.thickness
        if a == "poisson_disc":
            return poisson_disc(lower, upper, step, self.seed, t)
        if a.startswith("perturbed_") and a[10:] in ARRANGEMENTS:
            return perturbed_lattice(a[10:], lower, upper, step, self.disorder, self.seed, t)
        return lattice_box(a, lower, upper, step, t)


def refit_radii(particles: Particles) -> Particles:
    """An irregular set with its radii refitted to its own points (after a subset); else itself."""
    if not is_irregular(particles.arrangement) or particles.count < 2:
        return particles
    return Particles(
        particles.positions,
        0.5 * nearest_distances(particles.positions),
        particles.volumes,
        particles.arrangement,
        particles.spacing,
        particles.thickness,
    )
