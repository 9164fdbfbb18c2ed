"""Particles and lattice generators.

Contract
--------
A :class:`Particles` holds reference positions ``[n, dim]`` (mm), radii ``[n]``
(mm) and volumes ``[n]`` (mm^3; in 2D the area times the thickness) plus the
lattice ``arrangement`` name, which calibration needs to build lattice sums.
Generators fill a box ``[lower, upper]`` with a lattice of spacing ``a``; radii
are ``a / 2`` (neighbours touch), volumes are the Voronoi cell of the lattice.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

ARRANGEMENTS = ("square", "triangular", "simple_cubic", "fcc")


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
        Lattice name (one of ``ARRANGEMENTS``) or ``"custom"``.
    spacing : float
        Lattice nearest-neighbour spacing (mm).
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
    if lower_a.shape != (dim,) or upper_a.shape != (dim,):
        raise ValueError(f"{arrangement} lattice needs {dim}D box bounds")
    if not spacing > 0:
        raise ValueError(f"spacing must be > 0, got {spacing!r}")
    if np.any(upper_a <= lower_a):
        raise ValueError("box upper corner must exceed lower corner in every direction")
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
