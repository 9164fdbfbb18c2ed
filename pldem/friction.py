"""Coulomb friction of rigid-body contacts in the explicit run (Cundall-Strack spring and slider).

Contract
--------
A :class:`Friction` lists the contact-only pairs between the body and a rigid body
(:mod:`pldem.rigid`) whose table gives ``friction = mu > 0``: their indices
``pairs`` [k], coefficients ``mu`` [k] and the tangential stiffness ``stiffness``
[k] (N/mm), ``K0``, the normal stiffness of a contact at first touch.

Each such pair carries, besides its central contact force, a tangential spring
with a slider (Cundall and Strack 1979).  Its history ``xi`` [k, dim] (mm) is the
elastic tangential relative displacement ``u_j - u_i`` of the pair, updated
incrementally by :func:`tangential_step`: rotated into the current tangent plane
(the component along the pair's unit vector ``p`` removed), increased by the
tangential part of the step's relative displacement, and, where the trial force
``K_t |xi|`` exceeds ``mu F_n`` (``F_n = -F >= 0`` the contact's compressive
force), scaled back onto that limit: the pair slips.  A pair out of contact
forgets its history.  The force is ``+K_t xi`` on ``j`` and ``-K_t xi`` on ``i``
in the internal-force convention of :func:`pldem.assembly.internal_force`
(``M a = f_ext - f_int``).

The law is history dependent and its slip branch is non-associated, so it has
no potential: :func:`pldem.dynamics.integrate` books its work (elastic and slip,
trapezoidal rule) as ``dissipated``.  The implicit Newton run does not take it
(docs/model.md, section 14).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .bonds import PairTable
from .constraints import DirichletSet

Array = NDArray[np.float64]
IndexArray = NDArray[np.int64]


@dataclass(frozen=True)
class Friction:
    """The frictional contact pairs: indices [k], coefficients [k] (-), stiffness [k] (N/mm)."""

    pairs: IndexArray
    mu: Array
    stiffness: Array


def rigid_friction(
    pairs: PairTable,
    sets: Sequence[DirichletSet],
    coefficients: Sequence[float],
    stiffness: float,
) -> Friction | None:
    """The frictional pairs of the rigid bodies' wall particles.

    Parameters
    ----------
    pairs : PairTable
        All pairs, the body-wall ones among them.
    sets : sequence of DirichletSet
        Each rigid body's set of wall particles.
    coefficients : sequence of float
        Its Coulomb coefficient ``mu`` (0: no friction).
    stiffness : float
        Tangential stiffness ``K_t`` (N/mm) of every frictional pair.

    Returns
    -------
    Friction or None
        None when no coefficient is positive.
    """
    mu = np.zeros(pairs.count)
    for s, coefficient in zip(sets, coefficients):
        if coefficient > 0.0:
            walls = np.isin(pairs.j, s.indices) | np.isin(pairs.i, s.indices)
            mu[walls] = coefficient
    chosen = np.flatnonzero(mu > 0.0)
    if chosen.size == 0:
        return None
    return Friction(chosen.astype(np.int64), mu[chosen], np.full(chosen.size, float(stiffness)))


def tangential_force(friction: Friction, i: IndexArray, j: IndexArray, xi: Array, n: int) -> Array:
    """Internal force [n * dim] (N) of the tangential springs ``K_t xi`` [k, dim]."""
    dim = xi.shape[1]
    fp = friction.stiffness[:, None] * xi
    f = np.zeros((n, dim))
    for d in range(dim):  # dim <= 3 vectorised bincounts
        f[:, d] = np.bincount(j, fp[:, d], n) - np.bincount(i, fp[:, d], n)
    return f.ravel()


def tangential_step(
    friction: Friction,
    i: IndexArray,
    j: IndexArray,
    du: Array,
    p: Array,
    normal_force: Array,
    in_contact: NDArray[np.bool_],
    xi: Array,
) -> tuple[Array, Array]:
    """Advance the springs' history over one step; return ``(xi_new, slipped)``.

    Parameters
    ----------
    friction : Friction
    i, j : ndarray of int, shape [k]
        The frictional pairs' particles.
    du : ndarray, shape [n, dim]
        The step's displacement increment (mm).
    p : ndarray, shape [k, dim]
        The pairs' current unit vectors from ``i`` to ``j``.
    normal_force : ndarray, shape [k]
        Their central force ``F`` (N, negative in compression).
    in_contact : ndarray of bool, shape [k]
    xi : ndarray, shape [k, dim]
        History at the start of the step (mm); not modified.

    Returns
    -------
    xi_new : ndarray, shape [k, dim]
    slipped : ndarray of bool, shape [k]
        The pairs whose trial force passed ``mu F_n`` (now on the limit).
    """
    d = du[j] - du[i]
    rotated = xi - np.einsum("kd,kd->k", xi, p)[:, None] * p
    trial = rotated + d - np.einsum("kd,kd->k", d, p)[:, None] * p
    limit = friction.mu * np.maximum(-normal_force, 0.0) / friction.stiffness  # mm
    size = np.linalg.norm(trial, axis=1)
    slipped = size > limit
    scale = np.where(slipped, limit / np.where(size > 0.0, size, 1.0), 1.0)
    new = trial * scale[:, None]
    new[~in_contact] = 0.0
    return new, slipped & in_contact
