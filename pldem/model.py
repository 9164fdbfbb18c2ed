"""The model: reference state assembled from particles, pairs, pair law and constraints.

Contract
--------
:class:`Model` is a frozen bundle of reference data; it does no I/O and holds
no evolving state (that is :class:`pldem.state.State`).  Per-pair constants
are plain arrays of shape ``[m]`` derived once by :func:`build_model`:

* cohesive law: ``R`` (well distance), ``r0 = L - R`` (hard core), ``s_d``
  (peak, Eq. 13), so every bond is stress-free at its reference length ``L``,
  and ``s_break``, where a bond breaks for good: ``s_d`` under the paper's
  brittle rule, the end ``s_f`` of the softening branch otherwise;
* granular contact (Eqs. 9-10) for broken or never-bonded pairs: contact at
  ``r = min(r_i + r_j, L)`` (the particles touch; a pair that starts closer is
  in contact from its reference distance on), hard core ``r0c``, ``s_c``,
  coefficient ``c`` with ``K(s_c) = K0``, and the reference gap
  ``g0 = L - min(r_i + r_j, L) >= 0``: a pair is in contact while its gap
  ``g = (r - L) + g0`` is negative, and its shifted distance is ``s = s_c + g``,
  both free of round-off at rest (``r - L = 0`` exactly there).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .bonds import PairTable
from .constraints import DirichletSet, DofLayout, dof_layout
from .friction import Friction
from .loads import ExternalLoads
from .many_body import VolumetricTerm, build_volumetric
from .pair_laws import LennardJonesLaw, contact_coefficient, peak_ratio
from .particles import Particles

Array = NDArray[np.float64]

TOUCHING = 1e-9
"""Relative distance within which two particles of a granular assembly touch exactly."""


@dataclass(frozen=True)
class PairConstants:
    """Per-pair constants, each of shape [m] (lengths in mm, c in N mm^n).

    ``offset`` [m, dim] is the reference vector ``X_j - X_i``: kept so that the
    elongation ``r - L`` is computed from displacement differences without the
    round-off of subtracting large coordinates.
    """

    offset: Array
    R: Array
    r0: Array
    s_d: Array
    contact_r0: Array
    contact_s: Array
    contact_c: Array
    contact_gap: Array
    s_break: Array


@dataclass(frozen=True)
class Model:
    """Reference state of a particle model.

    Attributes
    ----------
    particles : Particles
    pairs : PairTable
    law : LennardJonesLaw
    constraints : tuple of DirichletSet
    constants : PairConstants
    layout : DofLayout
    contact : bool
        Whether broken/never-bonded pairs repel through the granular law.
    volumetric : VolumetricTerm or None
        The many-body term of Eq. 8 (:mod:`pldem.many_body`); None: pairs only.
    loads : ExternalLoads or None
        Prescribed forces (:mod:`pldem.loads`); None: displacements only.
    friction : Friction or None
        Coulomb friction of rigid-body contacts (:mod:`pldem.friction`), taken by the
        explicit run only; None: central contact forces only.
    closed_at_touch : bool
        A granular assembly (``potential.bonds = false``): contact pairs that
        touch (gap exactly 0, at rest) carry the contact stiffness ``K0`` (and no
        force), so that a packing at rest has a tangent; otherwise a contact
        closes only once its gap is negative.
    """

    particles: Particles
    pairs: PairTable
    law: LennardJonesLaw
    constraints: tuple[DirichletSet, ...]
    constants: PairConstants
    layout: DofLayout
    contact: bool = True
    volumetric: VolumetricTerm | None = None
    loads: ExternalLoads | None = None
    friction: Friction | None = None
    closed_at_touch: bool = False

    @property
    def dim(self) -> int:
        """Spatial dimension."""
        return self.particles.dim

    @property
    def n_dofs(self) -> int:
        """Number of degrees of freedom ``n * dim``."""
        return self.particles.count * self.particles.dim

    @property
    def force_scale(self) -> float:
        """Characteristic pair force (N): the peak force of a nearest-neighbour bond."""
        from .pair_laws import lj_peak_force

        L = self.particles.spacing
        return float(lj_peak_force(self.law.well_distance(L), self.law.K0, self.law.n))

    def prescribed_displacement(self, load_factor: float) -> Array:
        """Displacement of the prescribed DOFs at ``load_factor`` (mm), shape [c]."""
        return load_factor * self.layout.prescribed_values

    def external_force(self, load_factor: float) -> Array | None:
        """Prescribed forces ``f_ext`` [n * dim] (N) at ``load_factor``; None without any."""
        return None if self.loads is None else self.loads.at(load_factor)


def pair_constants(
    particles: Particles, pairs: PairTable, law: LennardJonesLaw, closed_at_touch: bool = False
) -> PairConstants:
    """The per-pair constants of ``pairs`` (module contract), each computed pair by pair.

    ``closed_at_touch``: a granular assembly (:attr:`Model.closed_at_touch`); pairs
    within ``TOUCHING`` (relative) of ``r_i + r_j`` then touch exactly (gap 0).
    """
    L = pairs.length
    R = law.well_distance(L)
    rho = peak_ratio(law.n)
    # Contact where the surfaces touch, or at the reference distance for a pair that starts
    # closer (irregular mesh-cell neighbours): no contact-only pair pushes at rest.
    touch = np.minimum(particles.radii[pairs.i] + particles.radii[pairs.j], L)
    if closed_at_touch:  # a packing's touching discs are at r_i + r_j only to round-off
        touch = np.where(touch >= L * (1.0 - TOUCHING), L, touch)
    # Contact hard core placed like the cohesive one of a touching pair: the same
    # compressive response whether a nearest bond is intact or broken (docs/model.md).
    contact_s = touch * law.critical_strain / (rho - 1.0)
    return PairConstants(
        offset=particles.positions[pairs.j] - particles.positions[pairs.i],
        R=R,
        r0=L - R,
        s_d=rho * R,
        contact_r0=touch - contact_s,
        contact_s=contact_s,
        contact_c=contact_coefficient(law.K0, contact_s, law.contact_exponent),
        contact_gap=L - touch,
        s_break=law.break_ratio * R,
    )


def build_model(
    particles: Particles,
    pairs: PairTable,
    law: LennardJonesLaw,
    constraints: tuple[DirichletSet, ...] | list[DirichletSet],
    contact: bool = True,
    volumetric_modulus: float = 0.0,
    reference_weight: float | None = None,
    loads: ExternalLoads | None = None,
    closed_at_touch: bool = False,
) -> Model:
    """Derive per-pair constants and the DOF layout and bundle them into a :class:`Model`.

    ``volumetric_modulus`` (MPa): ``kappa`` of the many-body term of Eq. 8
    (:func:`pldem.many_body.build_volumetric`); 0 is the pair potential alone.
    ``reference_weight`` (mm^2): its bulk ``W_ref`` (None: the largest ``W_i``).
    ``loads``: prescribed forces, rows [n, dim] per term (:mod:`pldem.loads`).
    ``closed_at_touch``: a granular assembly (:attr:`Model.closed_at_touch`); pairs
    within ``TOUCHING`` (relative) of ``r_i + r_j`` then touch exactly (gap 0).
    """
    constraints = tuple(constraints)
    for s in constraints:
        if s.indices.size and (s.indices.max() >= particles.count or s.indices.min() < 0):
            raise ValueError(f"constraint set {s.name!r} names particles outside 0..n-1")
    constants = pair_constants(particles, pairs, law, closed_at_touch=closed_at_touch)
    layout = dof_layout(constraints, particles.count, particles.dim)
    volumetric = None
    if volumetric_modulus != 0.0:
        volumetric = build_volumetric(
            particles.volumes, pairs.i, pairs.j, pairs.length, pairs.bonded, volumetric_modulus,
            reference_weight,
        )  # fmt: skip
    if loads is not None:
        for t in loads.terms:
            if t.forces.shape != (particles.count, particles.dim):
                raise ValueError(f"force {t.name!r} has shape {t.forces.shape}, not [n, dim]")
    return Model(
        particles, pairs, law, constraints, constants, layout, contact, volumetric, loads,
        closed_at_touch=closed_at_touch,
    )  # fmt: skip
