"""Prescribed forces: point loads, tractions and body forces on particle sets, and their control.

Contract
--------
An :class:`ExternalLoads` is a tuple of :class:`LoadTerm` s, each a force field
``forces`` [n, dim] (N, the value at full load) with a scaling: *proportional*
terms are ``lambda x forces`` at load factor ``lambda``; *constant* terms are
``ramp_factor(lambda) x forces`` with ``ramp_factor = min(lambda / ramp, 1)``
(``ramp = 0``: the full force from the first load step, ``lambda > 0``).
:meth:`ExternalLoads.at` is the sum ``f_ext(lambda)`` [n * dim] (flat, like the
internal force of :func:`pldem.assembly.internal_force`), and
:meth:`ExternalLoads.rate` its derivative ``d f_ext / d lambda`` (the right-hand
side of the bordered Newton step of a path control).  Equilibrium is
``f_int(u) = f_ext(lambda)`` on the free degrees of freedom (docs/model.md,
section 12, Eq. F1); the residual of a prescribed DOF is its support's reaction.

The per-particle distribution of a load given per set, per area or per volume
is made by :func:`point_forces` (a total force shared equally),
:func:`traction_forces` (a force per area spread by tributary area) and
:func:`body_forces` (a force per volume, times each particle's volume).

:class:`LoadControl` is the path control that takes over from force control
past a limit point: the displacement work-conjugate to the proportional forces,
``w = f_p . u / P`` with ``P = sum_i |f_p,i|`` (the force-weighted mean
displacement of the loaded particles along their forces), prescribed so that
the load factor becomes an unknown (the bordered Newton of
:meth:`pldem.equilibrium.EquilibriumSolver.solve_opening`).

Shapes: ``n`` particles, ``dim`` 2 or 3; a distributed run holds the rows of its
local particles (:func:`restrict_loads`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:  # the model imports this module
    from .share import Share

Array = NDArray[np.float64]
IndexArray = NDArray[np.int64]

SCALINGS = ("proportional", "constant")
"""How a force follows the load factor: ``lambda x F``, or ``F`` (ramped) whatever ``lambda``."""


@dataclass(frozen=True)
class LoadTerm:
    """One prescribed force field.

    Parameters
    ----------
    name : str
        The ``[[forces]]`` name.
    forces : ndarray, shape [n, dim]
        Force on every particle at full load (N); zero rows off the set.
    proportional : bool
        ``lambda x forces`` (True) or constant ``forces`` (ramped, False).
    ramp : float
        Constant terms: the load factor at which the force is fully applied (0: at once).
    """

    name: str
    forces: Array
    proportional: bool = True
    ramp: float = 0.0

    def factor(self, load_factor: float) -> float:
        """Scale of ``forces`` at ``load_factor`` (-)."""
        lam = float(load_factor)
        if self.proportional:
            return lam
        if lam <= 0.0:
            return 0.0
        return 1.0 if self.ramp <= 0.0 else min(lam / self.ramp, 1.0)

    def rate(self, load_factor: float) -> float:
        """Derivative of :meth:`factor` with respect to the load factor (-)."""
        if self.proportional:
            return 1.0
        lam = float(load_factor)
        return 1.0 / self.ramp if 0.0 < lam < self.ramp else 0.0


@dataclass(frozen=True)
class ExternalLoads:
    """The prescribed forces of a model: a sum of :class:`LoadTerm` s."""

    terms: tuple[LoadTerm, ...]

    def at(self, load_factor: float) -> Array:
        """``f_ext`` [n * dim] (N) at ``load_factor``."""
        out = np.zeros(self.terms[0].forces.size)
        for t in self.terms:  # a handful of terms, each a vector operation
            k = t.factor(load_factor)
            if k != 0.0:
                out += k * t.forces.reshape(-1)
        return out

    def rate(self, load_factor: float) -> Array:
        """``d f_ext / d lambda`` [n * dim] (N) at ``load_factor``."""
        out = np.zeros(self.terms[0].forces.size)
        for t in self.terms:
            k = t.rate(load_factor)
            if k != 0.0:
                out += k * t.forces.reshape(-1)
        return out

    @property
    def proportional(self) -> Array:
        """Sum of the proportional terms [n * dim] (N at load factor 1)."""
        out = np.zeros(self.terms[0].forces.size)
        for t in self.terms:
            if t.proportional:
                out += t.forces.reshape(-1)
        return out

    @property
    def drives(self) -> bool:
        """Whether a proportional term exists (the load factor scales a force)."""
        return any(t.proportional and np.any(t.forces) for t in self.terms)

    def magnitude(self) -> float:
        """``P = sum_i |f_p,i|`` (N): the size of the proportional load at load factor 1."""
        f = self.proportional.reshape(self.terms[0].forces.shape)
        return float(np.linalg.norm(f, axis=1).sum())

    def totals(self) -> dict[str, Array]:
        """Resultant [dim] (N, at full load) of every term, by name."""
        return {t.name: t.forces.sum(axis=0) for t in self.terms}


def restrict_loads(loads: ExternalLoads | None, particles: IndexArray) -> ExternalLoads | None:
    """The rows of ``loads`` of the local ``particles`` [n_local] (global ids) of a share."""
    if loads is None:
        return None
    terms = tuple(
        LoadTerm(t.name, t.forces[particles], t.proportional, t.ramp) for t in loads.terms
    )
    return ExternalLoads(terms)


# -- distributions -------------------------------------------------------------
def point_forces(n: int, indices: IndexArray, total: Array) -> Array:
    """A total force ``total`` [dim] (N) shared equally by ``indices`` [k]; returns [n, dim]."""
    total = np.asarray(total, dtype=float)
    out = np.zeros((n, total.size))
    out[indices] = total / indices.size
    return out


def body_forces(volumes: Array, indices: IndexArray, density: Array) -> Array:
    """A force per volume ``density`` [dim] (N/mm^3) on ``indices``: ``V_i x density`` [n, dim].

    ``volumes`` [n] (mm^3) are the particle volumes (cell area x thickness in 2D):
    gravity is ``density = rho g``.
    """
    density = np.asarray(density, dtype=float)
    out = np.zeros((volumes.size, density.size))
    out[indices] = volumes[indices, None] * density[None, :]
    return out


def tributary_areas(
    positions: Array, radii: Array, indices: IndexArray, axis: int, thickness: float
) -> Array:
    """Area (mm^2) of the face normal to ``axis`` that each particle of ``indices`` [k] carries.

    The face particles are projected onto the face, which spans them (from the
    first particle centre to the last, as the body's outline does on a lattice):
    in 2D (a line) each carries half the distance to its neighbours along the
    face, times ``thickness``; in 3D, per tangential axis, the same half
    distances along its row of the face layer, multiplied.  The shares add up to
    the face's length x thickness (area); on a square or cubic lattice an
    interior face particle carries ``spacing x thickness`` (``spacing^2``), an
    end (edge) particle half of that, a 3D corner a quarter, like the consistent
    nodal loads of linear finite elements: a corner has about half the bonds.
    Returns [k].
    """
    x = positions[indices]
    dim = positions.shape[1]
    tangential = [d for d in range(dim) if d != axis]
    if dim == 2:
        t = x[:, tangential[0]]
        order = np.argsort(t, kind="stable")
        ts = t[order]
        gaps = np.diff(ts)
        left = np.concatenate([[0.0], 0.5 * gaps])
        right = np.concatenate([0.5 * gaps, [0.0]])
        share = np.empty(indices.size)
        share[order] = left + right
        return share * thickness
    # 3D: per in-face coordinate, the extent of the particle's strip (as in 2D) along each
    # tangential axis among the face particles on its row (same other coordinate)
    a, b = tangential
    spacing = 2.0 * float(np.median(radii[indices]))
    tol = 0.25 * spacing
    ext = np.ones(indices.size)
    for along, across in ((a, b), (b, a)):
        rows = np.round(x[:, across] / tol).astype(np.int64)
        order = np.lexsort((x[:, along], rows))
        rs, ts = rows[order], x[order, along]
        same = rs[1:] == rs[:-1]
        half = np.where(same, 0.5 * np.diff(ts), 0.0)  # a row's ends carry one half gap
        left = np.concatenate([[0.0], half])
        right = np.concatenate([half, [0.0]])
        width = np.empty(indices.size)
        width[order] = left + right
        ext *= width
    return ext


def traction_forces(
    positions: Array,
    radii: Array,
    indices: IndexArray,
    axis: int,
    traction: Array,
    thickness: float,
) -> Array:
    """A traction ``traction`` [dim] (MPa = N/mm^2) on the face normal to ``axis``; [n, dim].

    Each particle of ``indices`` gets ``traction x`` its :func:`tributary_areas` share.
    """
    traction = np.asarray(traction, dtype=float)
    area = tributary_areas(positions, radii, indices, axis, thickness)
    out = np.zeros((positions.shape[0], traction.size))
    out[indices] = area[:, None] * traction[None, :]
    return out


# -- the path control past a limit point ----------------------------------------
@dataclass(frozen=True)
class LoadControl:
    """The displacement ``w = dot(f_p, u) / P`` work-conjugate to the proportional forces.

    Prescribing ``w`` (mm) makes the load factor an unknown, as the opening of
    :class:`~pldem.equilibrium.OpeningControl` does: force control turns into
    displacement control of the loaded particles' force-weighted mean
    displacement (docs/model.md, section 12, Eq. F4).  It has the same
    interface (``vector``, ``opening``) so that the bordered Newton and the load
    loop take either.
    """

    def vector(self, share: Share) -> Array:
        """Coefficients ``c = f_p / P`` [n_local * dim] (local rows), such that ``w = c . u``."""
        loads = share.model.loads
        ref = share.reference.loads
        if loads is None or ref is None:
            raise ValueError("load control needs prescribed proportional forces")
        return loads.proportional / ref.magnitude()

    def opening(self, share: Share, u: Array) -> float:
        """Current ``w`` (mm) for local displacements ``u`` [n_local, dim]."""
        return share.dot(self.vector(share), u.reshape(-1), share.dof_owned)
