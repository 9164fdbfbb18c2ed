"""Rigid bodies: platens and cylinders that push on the body through the contact law.

Contract
--------
A :class:`RigidPlane` (one ``[[rigid_bodies]]`` table, ``type = "plane"``) is a flat
platen: in 2D a segment of length ``width`` centred at ``point``, in 3D a square of
side ``width``, with the unit ``normal`` pointing into the body.  A
:class:`RigidCylinder` (``type = "cylinder"``) is, in 2D, a circle of ``radius``
about ``center`` (a roller support or an indenter; optionally only the arc between
two angles), in 3D a cylinder of ``radius`` and ``length`` about the unit ``axis``
through ``center``.  :func:`attach_rigid_bodies` lines each body with *wall
particles* at the body's spacing, radius half of it, whose surfaces lie on the
body's surface (a platen's centres one radius behind its plane, a cylinder's one
radius inside its mantle, on rings of radius ``radius - spacing / 2``), and returns

* the body's particles followed by the wall particles (the body's indices are
  unchanged, so supports and forces built on the body stay valid),
* the pair table with the pairs between a body particle and a wall particle
  within the horizon appended as *contact-only* pairs
  (:attr:`pldem.bonds.CutCause.RIGID`; wall-wall pairs are not made), and
* one :class:`pldem.constraints.DirichletSet` per rigid body prescribing every
  component of its wall particles to move by ``displacement`` x the load factor.

The rigid body therefore touches the body exactly as two particles whose bond is
broken do (Eqs. 9-10, ``docs/model.md`` section 3): no force until the
surfaces meet, then the stiffness ``K0`` of a bond at first contact, rising.
Everything downstream (the tangent, Newton, reactions per set, work, MPI,
explicit dynamics, output) treats the wall particles as prescribed particles;
the body's reaction is that of its set.  A row of touching particles is a
slightly rough surface: the contact forces are central between particles, so
it resists tangential sliding only through its bumps, unless a Coulomb
``friction`` coefficient is given (:mod:`pldem.friction`, explicit runs only).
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
    friction: float = 0.0
    """Coulomb coefficient ``mu`` of its contacts (0: central forces only)."""


@dataclass(frozen=True)
class RigidCylinder:
    """One ``[[rigid_bodies]]`` table of ``type = "cylinder"``.

    Attributes
    ----------
    name : str
        The set name: the reactions are reported by it.
    center : tuple of float, [dim]
        Centre of the circle (2D) or mid-point of the axis (3D) (mm).
    radius : float
        Radius of the contact surface (mm), more than half the spacing.
    displacement : tuple of float, [dim]
        The cylinder's displacement at load factor 1 (mm); zeros hold it.
    axis : tuple of float or None, [3]
        Unit axis (3D); None in 2D.
    length : float
        Length along the axis (3D, mm); unused in 2D.
    arc : tuple of float or None
        2D: the arc ``(start, end)`` in degrees counter-clockwise from +x that
        carries wall particles (``end > start``); None: the whole circle.
    friction : float
        Coulomb coefficient ``mu`` of its contacts (0: central forces only).
    """

    name: str
    center: tuple[float, ...]
    radius: float
    displacement: tuple[float, ...]
    axis: tuple[float, ...] | None = None
    length: float = 0.0
    arc: tuple[float, float] | None = None
    friction: float = 0.0


RigidBody = RigidPlane | RigidCylinder
"""A ``[[rigid_bodies]]`` table of either type."""


def _tangents(normal: Array) -> Array:
    """Unit tangents [dim - 1, dim] of the plane with unit ``normal`` [dim]."""
    if normal.size == 2:
        return np.array([[-normal[1], normal[0]]])
    helper = np.eye(3)[int(np.argmin(np.abs(normal)))]
    t1 = np.cross(normal, helper)
    t1 /= np.linalg.norm(t1)
    return np.stack([t1, np.cross(normal, t1)])


def _angles(span: float, ring: float, spacing: float, closed: bool) -> Array:
    """Angles [k] (rad) from 0 to ``span`` of centres at most ``spacing`` apart on a ring."""
    if closed:
        count = max(math.ceil(span * ring / spacing - 1e-9), 3)
        return span * np.arange(count) / count
    count = max(math.ceil(span * ring / spacing - 1e-9), 1) + 1
    return span * np.arange(count) / (count - 1)


def cylinder_positions(cylinder: RigidCylinder, spacing: float) -> Array:
    """Centres [k, dim] (mm) of a cylinder's wall particles, ``spacing / 2`` inside its mantle.

    2D: one ring (or arc) of radius ``radius - spacing / 2``, the centres at most
    ``spacing`` apart along it; 3D: such rings at ``spacing`` along the axis, as
    many as fit in ``length`` (centred on ``center``).
    """
    ring = cylinder.radius - 0.5 * spacing
    if not ring > 0.0:
        raise ValueError(
            f"radius {cylinder.radius!r} must exceed half the particle spacing {spacing!r}"
        )
    centre = np.asarray(cylinder.center, dtype=float)
    if cylinder.axis is None:
        start, end = (0.0, 360.0) if cylinder.arc is None else cylinder.arc
        span = math.radians(end - start)
        closed = cylinder.arc is None or end - start >= 360.0
        theta = math.radians(start) + _angles(min(span, 2 * math.pi), ring, spacing, closed)
        return centre + ring * np.stack([np.cos(theta), np.sin(theta)], axis=1)
    e = np.asarray(cylinder.axis, dtype=float)  # unit (the case normalises it)
    t1, t2 = _tangents(e)
    theta = _angles(2 * math.pi, ring, spacing, True)
    count = max(int(math.floor(cylinder.length / spacing + 1e-9)) + 1, 1)
    along = spacing * (np.arange(count) - 0.5 * (count - 1))
    rings = ring * (np.cos(theta)[:, None] * t1 + np.sin(theta)[:, None] * t2)  # [k, 3]
    return (centre + along[:, None, None] * e + rings[None, :, :]).reshape(-1, 3)


def inside_cylinder(cylinder: RigidCylinder, points: Array, tolerance: float) -> NDArray[np.bool_]:
    """Whether each of ``points`` [k, dim] lies more than ``tolerance`` (mm) inside the surface."""
    offset = points - np.asarray(cylinder.center, dtype=float)
    if cylinder.axis is None:
        return np.linalg.norm(offset, axis=1) < cylinder.radius - tolerance
    e = np.asarray(cylinder.axis, dtype=float)
    along = offset @ e
    radial = np.linalg.norm(offset - along[:, None] * e, axis=1)
    return (radial < cylinder.radius - tolerance) & (
        np.abs(along) < 0.5 * cylinder.length - tolerance
    )


def wall_positions(body: RigidBody, spacing: float) -> Array:
    """Centres [k, dim] (mm) of a rigid body's wall particles, at ``spacing`` along it."""
    if isinstance(body, RigidCylinder):
        return cylinder_positions(body, spacing)
    plane = body
    n = np.asarray(plane.normal, dtype=float)  # unit (the case normalises it)
    count = max(int(math.floor(plane.width / spacing + 1e-9)) + 1, 1)
    along = spacing * (np.arange(count) - 0.5 * (count - 1))
    tangents = _tangents(n)
    grids = np.meshgrid(*([along] * tangents.shape[0]), indexing="ij")
    offsets = np.stack([g.ravel() for g in grids], axis=1) @ tangents
    return np.asarray(plane.point, dtype=float) - 0.5 * spacing * n + offsets


def attach_rigid_bodies(
    particles: Particles,
    pairs: PairTable,
    planes: tuple[RigidBody, ...],
    horizon: float,
) -> tuple[Particles, PairTable, tuple[DirichletSet, ...]]:
    """The body with its rigid bodies' wall particles, their contact pairs and their sets.

    Parameters
    ----------
    particles : Particles
        The body, ``n`` particles.
    pairs : PairTable
        The body's pairs.
    planes : tuple of RigidPlane or RigidCylinder
        The rigid bodies.
    horizon : float
        Pair cut-off in mean radii (as :func:`pldem.bonds.find_pairs`).

    Returns
    -------
    Particles, PairTable, tuple of DirichletSet
        ``n + k`` particles (the body's first), the pairs with the body-wall
        pairs appended (contact-only), and one prescribed set per rigid body.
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
