"""The crack grown by a run, measured from its broken bonds.

Contract
--------
:func:`crack_columns` gives the ``history.csv`` crack columns of a state from
the bonds removed so far (pre-cracks are not counted: they are the case's, not
the run's).  The crack is traced by the reference midpoints of the broken
*nearest* bonds (reference length at most :data:`NEAREST` particle spacings:
on a square lattice the sides and diagonals of the cells), which lie on the
crack where it crosses them.  The crossings of the bond families interleave at
about half a spacing ``h`` along a crack, so each midpoint stands for a piece of
crack ``h / 2`` long:

* ``crack_length`` (2D) is the extent of the midpoints along their principal
  direction (the largest-variance axis) plus ``h / 2``: a straight crack of
  length ``a`` on a lattice measures ``a`` within a spacing (within half a
  spacing on the square and triangular lattices, ``tests/test_crack_output.py``),
  a curved one its length projected on its mean direction (less than its arc
  length);
* ``crack_area`` is ``crack_length x thickness`` in 2D and, in 3D, the
  product of the extents plus ``h / 2`` along the two principal directions (a
  planar crack's bounding rectangle in its plane);
* the tip is the end of the crack farthest from where it started: the extreme
  midpoint along the principal direction on the far side of the first broken
  nearest bond, moved ``h / 4`` further along that direction;
* ``energy_release_rate`` is ``dissipated / crack_area``: the energy taken by
  fracture per unit crack area (N/mm for mm and N), 0 before the crack.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .model import Model

Array = NDArray[np.float64]

NEAREST = 1.5
"""Broken bonds at most this many particle spacings long (reference) trace the crack."""


def crack_midpoints(model: Model, bonds: NDArray[np.int64]) -> Array:
    """Reference midpoints [k, dim] (mm) of the nearest bonds among ``bonds``, in their order."""
    bonds = np.asarray(bonds, dtype=np.int64)
    pairs, x = model.pairs, model.particles.positions
    near = bonds[pairs.length[bonds] <= NEAREST * model.particles.spacing * (1 + 1e-9)]
    return 0.5 * (x[pairs.i[near]] + x[pairs.j[near]])


def crack_geometry(points: Array, spacing: float, thickness: float = 1.0) -> dict[str, float]:
    """Length (mm), area (mm^2) and tip (mm) of the crack traced by ``points`` [k, dim].

    ``points`` in the order the bonds broke (the first is where the crack
    started); see the module docstring for the definitions.  No point: length,
    area and tip 0.
    """
    dim = points.shape[1]
    tip = np.zeros(dim)
    if points.shape[0] == 0:
        return {"crack_length": 0.0, "crack_area": 0.0, **_tip(tip)}
    centre = points.mean(axis=0)
    offsets = points - centre
    # principal directions: right singular vectors, largest variance first
    _, _, axes = np.linalg.svd(offsets, full_matrices=True)
    along = offsets @ axes[0]
    piece = 0.5 * spacing  # the crack length one crossing stands for
    extent = float(along.max() - along.min()) + piece
    lo, hi = int(np.argmin(along)), int(np.argmax(along))
    # the end away from the crack's start (the first point); ties go to +direction
    far, sign = (hi, 1.0) if along[0] - along[lo] <= along[hi] - along[0] else (lo, -1.0)
    tip = points[far] + sign * 0.5 * piece * axes[0]
    if dim == 2:
        area = extent * thickness
    else:
        across = offsets @ axes[1]
        area = extent * (float(across.max() - across.min()) + piece)
    return {"crack_length": extent, "crack_area": area, **_tip(tip)}


def _tip(tip: Array) -> dict[str, float]:
    return {f"crack_tip_{axis}": float(v) for axis, v in zip("xyz", tip)}


def crack_columns(model: Model, broken: NDArray[np.int64], dissipated: float) -> dict[str, float]:
    """The crack columns of ``history.csv`` for the bonds ``broken`` so far (in removal order).

    Parameters
    ----------
    model : Model
        The model (reference positions, pair lengths, spacing, thickness).
    broken : ndarray of int, shape [k]
        Pair indices of the removed bonds, first removed first.
    dissipated : float
        Energy taken by fracture so far (N mm).

    Returns
    -------
    dict
        ``crack_length`` (mm), ``crack_area`` (mm^2), ``crack_tip_x``, ``crack_tip_y``
        (``crack_tip_z`` in 3D) (mm) and ``energy_release_rate`` (N/mm).
    """
    p = model.particles
    cols = crack_geometry(crack_midpoints(model, broken), p.spacing, p.thickness)
    area = cols["crack_area"]
    cols["energy_release_rate"] = float(dissipated) / area if area > 0 else 0.0
    return cols
