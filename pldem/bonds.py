"""Pair search: every pair of particles within the horizon.

Contract
--------
:func:`find_pairs` returns a :class:`PairTable` of ``m`` pairs ``(i, j)`` with
``i < j`` whose reference distance is at most ``horizon * (r_i + r_j) / 2``
(the paper's "five times the average radius" for ``horizon = 5``).  Pairs whose
connecting segment crosses a pre-crack are kept as *contact-only* pairs
(``bonded = False``): they carry no cohesive bond but can still push on each
other through the granular law (2D cracks are segments, 3D cracks planar
polygons, see :func:`pldem.geometry.crosses_any`).  ``PairTable.cut_by`` names
why each contact-only pair has no bond (:class:`CutCause`); :mod:`pldem.case`
adds holes, notches and the body's boundary (:mod:`pldem.boundary`).  The
search uses ``scipy.spatial.cKDTree``; no O(n^2) loop.

The pair list is fixed for a whole run (quasi-static, small displacements):
it is the sparsity pattern of the tangent; only the contact search of
:mod:`pldem.contact_search` (``[contact] search = true``) appends new
contact-only pairs during a run.  Broken bonds flip ``bonded`` to
false in the *state*, never in this reference table.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from .geometry import crosses_any
from .particles import Particles

Array = NDArray[np.float64]
IndexArray = NDArray[np.int64]


class CutCause(IntEnum):
    """Why a pair starts without a bond (``PairTable.cut_by``); the first that applies."""

    NONE = 0
    """Bonded."""
    CRACK = 1
    """Its segment crosses a pre-crack."""
    HOLE = 2
    """It passes through a hole."""
    NOTCH = 3
    """It passes through a notch."""
    BOUNDARY = 4
    """It leaves the body through its outline or mesh surface (or crosses a zero-width slit)."""
    RIGID = 5
    """It joins the body to a rigid body's wall particle (:mod:`pldem.rigid`): contact only."""
    COHESIONLESS = 6
    """The body is cohesionless (``potential.bonds = false``): every pair is contact only."""
    CONTACT = 7
    """Added during the run by the search for new neighbours (:mod:`pldem.contact_search`)."""


@dataclass(frozen=True)
class PairTable:
    """Reference pair list.

    Parameters
    ----------
    i, j : ndarray of int, shape [m]
        Particle indices, ``i < j``.
    length : ndarray, shape [m]
        Reference distance ``|X_j - X_i|`` (mm): every bond is stress-free there.
    bonded : ndarray of bool, shape [m]
        Whether the pair starts with a cohesive bond (false across pre-cracks).
    cut_by : ndarray of int8, shape [m], optional
        :class:`CutCause` of every pair (``NONE`` exactly where ``bonded``).  When
        omitted, contact-only pairs count as cut by a crack (the only cause
        :func:`find_pairs` knows).
    """

    i: IndexArray
    j: IndexArray
    length: Array
    bonded: NDArray[np.bool_]
    cut_by: NDArray[np.int8] = field(default_factory=lambda: np.zeros(0, dtype=np.int8))

    def __post_init__(self) -> None:
        if self.cut_by.size == 0 and self.bonded.size:  # not given: pre-cracks cut them
            cause = np.where(self.bonded, CutCause.NONE, CutCause.CRACK).astype(np.int8)
            object.__setattr__(self, "cut_by", cause)
        elif self.cut_by.shape != self.bonded.shape or np.any(
            (self.cut_by == CutCause.NONE) != self.bonded
        ):
            raise ValueError("cut_by must be NONE exactly where a pair is bonded")

    @property
    def count(self) -> int:
        """Number of pairs ``m``."""
        return int(self.i.shape[0])

    def contact_only_by_cause(self) -> dict[CutCause, int]:
        """Number of contact-only pairs per cause (every cause but ``NONE``, zeros included)."""
        counts = np.bincount(self.cut_by, minlength=len(CutCause))
        return {c: int(counts[c]) for c in CutCause if c is not CutCause.NONE}


def find_pairs(
    particles: Particles, horizon: float = 5.0, cracks: list[Array] | None = None
) -> PairTable:
    """Find every pair within ``horizon`` mean radii of each other.

    Parameters
    ----------
    particles : Particles
        The assembly.
    horizon : float
        Pair cut-off in mean radii: pairs with ``|X_i - X_j| <= horizon (r_i + r_j)/2``.
    cracks : list of ndarray, optional
        Pre-cracks (mm): segments ``[2, 2]`` in 2D, planar polygons ``[k, 3]``
        (k >= 3 corners in order) in 3D; pairs crossing one are contact-only.

    Raises
    ------
    ValueError
        For a non-positive horizon, or a crack of the wrong shape or a 3D crack
        polygon that is not planar.

    Returns
    -------
    PairTable
    """
    if not horizon > 0:
        raise ValueError(f"horizon must be > 0, got {horizon!r}")
    x = particles.positions
    r = particles.radii
    tree = cKDTree(x)
    # Slightly inflated radius so lattice shells exactly at the horizon are not lost to round-off.
    cut = horizon * float(r.max()) * (1.0 + 1e-9)
    pairs = tree.query_pairs(cut, output_type="ndarray").astype(np.int64)
    if pairs.size == 0:
        pairs = np.zeros((0, 2), dtype=np.int64)
    pairs.sort(axis=1)
    i, j = pairs[:, 0], pairs[:, 1]
    length = np.linalg.norm(x[j] - x[i], axis=1)
    keep = length <= horizon * 0.5 * (r[i] + r[j]) * (1.0 + 1e-9)
    i, j, length = i[keep], j[keep], length[keep]
    order = np.lexsort((j, i))  # deterministic order independent of the tree
    i, j, length = i[order], j[order], length[order]
    bonded = np.ones(i.shape[0], dtype=bool)
    if cracks:
        bonded &= ~crosses_any(x[i], x[j], cracks)
    return PairTable(i, j, length, bonded)
