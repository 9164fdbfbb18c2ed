"""Rigid bodies: plane platens that push on the body through the granular contact law.

Contract
--------
A :class:`RigidPlane` (one ``[[rigid_bodies]]`` table) is a flat platen: in 2D a
segment of length ``width`` centred at ``point``, in 3D a square of side ``width``,
with the unit ``normal`` pointing into the body.  :func:`attach_planes` lines each
platen with a row (2D) or a square grid (3D) of *wall particles* at the body's
spacing, radius half of it, their centres one radius behind the contact surface
(so the surface through ``point`` is where their surfaces are), and returns

* the body's particles followed by the wall particles (the body's indices are
  unchanged, so supports and forces built on the body stay valid),
* the pair table with the pairs between a body particle and a wall particle
  within the horizon appended as *contact-only* pairs
  (:attr:`pldem.bonds.CutCause.RIGID`; wall-wall pairs are not made), and
* one :class:`pldem.constraints.DirichletSet` per platen prescribing every
  component of its wall particles to move by ``displacement`` x the load factor.

The platen therefore touches the body exactly as two particles whose bond is
broken do (Eqs. 9-10, ``docs/model.md`` section 3): no force until the
surfaces meet, then the stiffness ``K0`` of a bond at first contact, rising.
Everything downstream (the tangent, Newton, reactions per set, work, MPI,
explicit dynamics, output) treats the wall particles as prescribed particles;
the platen's reaction is that of its set.  A row of touching particles is a
slightly rough surface: the contact forces are central between particles, so
it resists tangential sliding only through its bumps (no friction law).
Contact carries no stiffness before it closes, so the supports of the body
must hold its rigid modes by themselves (a symmetry support, say).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from .bonds import CutCause, PairTable
from .constraints import DirichletSet
from .particles import Particles

Array = NDArray[np.float64]


@dataclass(frozen=True)
class RigidPlane:
    """One ``[[rigid_bodies]]`` table of ``type = "plane"``.

    Attributes
    ----------
    name : str
        The set name: the reactions are reported by it.
    point : tuple of float, [dim]
        A point of the contact surface, the platen's centre (mm).
    normal : tuple of float, [dim]
        Unit normal pointing from the platen into the body.
    width : float
        Length (2D) or side (3D) of the platen (mm).
    displacement : tuple of float, [dim]
        The platen's displacement at load factor 1 (mm); zeros hold it.
    """

    name: str
    point: tuple[float, ...]
    normal: tuple[float, ...]
    width: float
    displacement: tuple[float, ...]


def _tangents(normal: Array) -> Array:
    """Unit tangents [dim - 1, dim] of the plane with unit ``normal`` [dim]."""
    if normal.size == 2:
        return np.array([[-normal[1], normal[0]]])
    helper = np.eye(3)[int(np.argmin(np.abs(normal)))]
    t1 = np.cross(normal, helper)
    t1 /= np.linalg.norm(t1)
    return np.stack([t1, np.cross(normal, t1)])


def wall_positions(plane: RigidPlane, spacing: float) -> Array:
    """Centres [k, dim] (mm) of a platen's wall particles, at ``spacing`` along it."""
    n = np.asarray(plane.normal, dtype=float)  # unit (the case normalises it)
    count = max(int(math.floor(plane.width / spacing + 1e-9)) + 1, 1)
    along = spacing * (np.arange(count) - 0.5 * (count - 1))
    tangents = _tangents(n)
    grids = np.meshgrid(*([along] * tangents.shape[0]), indexing="ij")
    offsets = np.stack([g.ravel() for g in grids], axis=1) @ tangents
    return np.asarray(plane.point, dtype=float) - 0.5 * spacing * n + offsets


def attach_planes(
    particles: Particles,
    pairs: PairTable,
    planes: tuple[RigidPlane, ...],
    horizon: float,
) -> tuple[Particles, PairTable, tuple[DirichletSet, ...]]:
    """The body with its platens' wall particles, their contact pairs and their sets.

    Parameters
    ----------
    particles : Particles
        The body, ``n`` particles.
    pairs : PairTable
        The body's pairs.
    planes : tuple of RigidPlane
        The platens.
    horizon : float
        Pair cut-off in mean radii (as :func:`pldem.bonds.find_pairs`).

    Returns
    -------
    Particles, PairTable, tuple of DirichletSet
        ``n + k`` particles (the body's first), the pairs with the body-wall
        pairs appended (contact-only), and one prescribed set per platen.
    """
    if not planes:
        return particles, pairs, ()
    a, dim = particles.spacing, particles.dim
    x, r = particles.positions, particles.radii
    tree = cKDTree(x)
    volume = a**3 if dim == 3 else a**2 * particles.thickness  # a wall particle's (mm^3)
    positions, sets = [], []
    first = particles.count
    for plane in planes:
        w = wall_positions(plane, a)
        idx = np.arange(first, first + w.shape[0], dtype=np.int64)
        comps = tuple(range(dim))
        sets.append(DirichletSet(plane.name, idx, comps, tuple(plane.displacement)))
        positions.append(w)
        first += w.shape[0]
    walls = np.concatenate(positions)
    wall_radius = 0.5 * a
    # each body-wall pair within the horizon of its two radii, as find_pairs would keep it
    reach = horizon * 0.5 * (float(r.max()) + wall_radius) * (1.0 + 1e-9)
    near = tree.query_ball_point(walls, reach)
    j = np.repeat(np.arange(walls.shape[0]), [len(v) for v in near]) + particles.count
    i = np.concatenate([np.asarray(v, dtype=np.int64) for v in near])
    length = np.linalg.norm(walls[j - particles.count] - x[i], axis=1)
    keep = length <= horizon * 0.5 * (r[i] + wall_radius) * (1.0 + 1e-9)
    i, j, length = i[keep], j[keep], length[keep]
    order = np.lexsort((j, i))
    i, j, length = i[order], j[order], length[order]
    if i.size == 0:
        raise ValueError("no wall particle lies within the horizon of the body")
    all_particles = Particles(
        np.concatenate([x, walls]),
        np.concatenate([r, np.full(walls.shape[0], wall_radius)]),
        np.concatenate([particles.volumes, np.full(walls.shape[0], volume)]),
        particles.arrangement,
        particles.spacing,
        particles.thickness,
    )
    table = PairTable(
        np.concatenate([pairs.i, i]),
        np.concatenate([pairs.j, j]),
        np.concatenate([pairs.length, length]),
        np.concatenate([pairs.bonded, np.zeros(i.size, dtype=bool)]),
        np.concatenate([pairs.cut_by, np.full(i.size, CutCause.RIGID, dtype=np.int8)]),
    )
    return all_particles, table, tuple(sets)
