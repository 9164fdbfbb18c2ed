"""Dirichlet constraints: prescribed displacement components on particle sets.

Contract
--------
A :class:`DirichletSet` prescribes, on the particles ``indices`` [k], the
displacement components ``components`` (tuple of axis numbers) to
``load_factor * values`` (mm), ``values`` shape [len(components)].  A fixed
support has ``values = 0``; the moved edge of a tension test has, e.g.,
``components = (1,)`` and ``values = (delta,)``.

:func:`dof_layout` turns a tuple of sets into the global degree-of-freedom
split: DOF ``dim * p + c`` belongs to particle ``p``, component ``c``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
IndexArray = NDArray[np.int64]


@dataclass(frozen=True)
class DirichletSet:
    """Prescribed displacement components on a named set of particles.

    Along axis ``components[c]`` every particle of the set moves by
    ``load_factor * values[c]``.

    Parameters
    ----------
    name : str
        Set name, used for reaction output.
    indices : ndarray of int, shape [k]
        Particle indices.
    components : tuple of int
        Constrained axes (0 = x, 1 = y, 2 = z).
    values : tuple of float
        Prescribed displacement at load factor 1 for each component (mm).
    """

    name: str
    indices: IndexArray
    components: tuple[int, ...]
    values: tuple[float, ...]

    def __post_init__(self) -> None:
        idx = np.unique(np.asarray(self.indices, dtype=np.int64))
        object.__setattr__(self, "indices", idx)
        if len(self.components) != len(self.values):
            raise ValueError(f"set {self.name!r}: components and values differ in length")
        if idx.size == 0:
            raise ValueError(f"constraint set {self.name!r} selects no particle")


@dataclass(frozen=True)
class DofLayout:
    """Split of the ``n * dim`` degrees of freedom into free and prescribed.

    Attributes
    ----------
    prescribed : ndarray of int, shape [c]
        Prescribed DOFs (sorted, unique).
    prescribed_values : ndarray, shape [c]
        Their displacement at load factor 1 (mm).
    free : ndarray of int, shape [f]
        The other DOFs (sorted).
    free_index : ndarray of int, shape [n * dim]
        Position of each DOF in ``free``, -1 for prescribed DOFs.
    """

    prescribed: IndexArray
    prescribed_values: Array
    free: IndexArray
    free_index: IndexArray


def dof_layout(sets: tuple[DirichletSet, ...], n: int, dim: int) -> DofLayout:
    """Build the DOF split; a DOF named by two sets must get the same value from both."""
    value = np.full(n * dim, np.nan)
    for s in sets:
        for c, v in zip(s.components, s.values):
            if not 0 <= c < dim:
                raise ValueError(f"set {s.name!r}: component {c} outside 0..{dim - 1}")
            dofs = s.indices * dim + c
            clash = ~np.isnan(value[dofs]) & (value[dofs] != v)
            if np.any(clash):
                raise ValueError(
                    f"set {s.name!r} prescribes {v} where another set prescribes "
                    f"{value[dofs][clash][0]} (particle {dofs[clash][0] // dim})"
                )
            value[dofs] = v
    prescribed = np.flatnonzero(~np.isnan(value))
    free = np.flatnonzero(np.isnan(value))
    free_index = np.full(n * dim, -1, dtype=np.int64)
    free_index[free] = np.arange(free.size)
    return DofLayout(prescribed, value[prescribed], free, free_index)
