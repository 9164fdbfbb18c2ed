"""Pair laws: pure, vectorised functions of the shifted pair distance.

Contract
--------
Every function takes the shifted distance ``s = r - r0`` (mm) as an array of
shape ``[m]`` (one entry per pair) together with per-pair or scalar parameters
broadcastable to ``[m]``, and returns an array of shape ``[m]``.  Nothing here
knows about particles, bonds or sparse matrices; lifting a law to a system is
done in :mod:`pldem.assembly`.

Sign convention: the scalar force ``F = dPhi/ds`` is positive in tension (the
pair pulls its particles together) and negative in compression.

Laws
----
Lennard-Jones-like cohesive law (paper Eqs. 11-13)::

    Phi(s) = D [ (R/s)^(2n) - 2 (R/s)^n ],     D = K0 R^2 / (2 n^2)
    F(s)   = (2 n D / s) [ (R/s)^n - (R/s)^(2n) ]
    K(s)   = (2 n D / s^2) [ (2n+1)(R/s)^(2n) - (n+1)(R/s)^n ]
    s_d    = R ((2n+1)/(n+1))^(1/n)            (peak force, K(s_d) = 0)

Repulsive granular contact law (paper Eqs. 9-10), shifted so that it vanishes
at contact ``s = s_c`` (``c`` chosen so that ``K(s_c) = K0``)::

    F(s) = -c (s^-n - s_c^-n)        for s < s_c, 0 otherwise
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]


def peak_ratio(n: float) -> float:
    """Return ``s_d / R`` of the Lennard-Jones-like law (Eq. 13)."""
    return float(((2.0 * n + 1.0) / (n + 1.0)) ** (1.0 / n))


def well_depth(K0: ArrayLike, R: ArrayLike, n: float) -> Array:
    """Return the well depth ``D = K0 R^2 / (2 n^2)`` (Eq. 12), in N mm."""
    return np.asarray(K0) * np.asarray(R) ** 2 / (2.0 * n * n)


def _one_minus_q(s: Array, R: ArrayLike, n: float, stretch: ArrayLike | None) -> Array:
    """``1 - (R/s)^n`` without cancellation near ``s = R``.

    With ``stretch = s - R`` given exactly (the assembly knows it from the
    elongation) it is ``-expm1(-n log1p(stretch / R))``: full relative precision
    even at strains of 1e-10, where ``1 - q`` formed from ``q`` keeps none.
    """
    if stretch is None:
        stretch = s - np.asarray(R)
    return -np.expm1(-n * np.log1p(np.asarray(stretch) / np.asarray(R)))


def lj_energy(
    s: ArrayLike, R: ArrayLike, K0: ArrayLike, n: float, stretch: ArrayLike | None = None
) -> Array:
    """Pair energy ``Phi(s)`` of Eq. 11 (N mm), shape ``[m]``; minimum ``-D`` at ``s = R``."""
    return lj_energy_above_minimum(s, R, K0, n, stretch) - well_depth(K0, R, n)


def lj_energy_above_minimum(
    s: ArrayLike, R: ArrayLike, K0: ArrayLike, n: float, stretch: ArrayLike | None = None
) -> Array:
    """``Phi(s) + D = D (1 - (R/s)^n)^2`` (N mm): the energy stored in the bond.

    ``stretch = s - R`` (mm), when known exactly, removes all cancellation.
    """
    s = np.asarray(s, dtype=float)
    w = _one_minus_q(s, R, n, stretch)
    return well_depth(K0, R, n) * w * w


def lj_force(
    s: ArrayLike, R: ArrayLike, K0: ArrayLike, n: float, stretch: ArrayLike | None = None
) -> Array:
    """Scalar pair force ``F = dPhi/ds = (2nD/s) q (1 - q)`` (N), positive in tension, [m]."""
    s = np.asarray(s, dtype=float)
    q = (np.asarray(R) / s) ** n
    return 2.0 * n * well_depth(K0, R, n) / s * q * _one_minus_q(s, R, n, stretch)


def lj_stiffness(s: ArrayLike, R: ArrayLike, K0: ArrayLike, n: float) -> Array:
    """Exact pair stiffness ``K = dF/ds`` (N/mm), shape ``[m]``; negative past ``s_d``."""
    s = np.asarray(s, dtype=float)
    q = (np.asarray(R) / s) ** n
    return 2.0 * n * well_depth(K0, R, n) / (s * s) * ((2.0 * n + 1.0) * q * q - (n + 1.0) * q)


def lj_response(
    s: Array, R: Array, K0: float, n: float, stretch: Array | None = None
) -> tuple[Array, Array, Array]:
    """Force (N), exact stiffness (N/mm) and stored energy ``Phi + D`` (N mm), each [m].

    The same values as :func:`lj_force`, :func:`lj_stiffness` and
    :func:`lj_energy_above_minimum`, sharing ``q = (R/s)^n`` and ``1 - q``: the
    assembly needs all three at every Newton iteration.
    """
    s = np.asarray(s, dtype=float)
    D = well_depth(K0, R, n)
    q = (np.asarray(R) / s) ** n
    w = _one_minus_q(s, R, n, stretch)
    c = (2.0 * n) * D / s
    F = c * q * w
    K = c / s * q * ((2.0 * n + 1.0) * q - (n + 1.0))
    return F, K, D * w * w


def lj_tangent_stiffness(s: ArrayLike, R: ArrayLike, K0: ArrayLike, n: float) -> Array:
    """Stiffness used in the tangent: ``max(K(s), 0)`` (paper, Fig. 3b thick dotted line)."""
    return np.maximum(lj_stiffness(s, R, K0, n), 0.0)


def lj_peak_force(R: ArrayLike, K0: ArrayLike, n: float) -> Array:
    """Peak force ``F(s_d)`` (N) of the Lennard-Jones-like law."""
    R = np.asarray(R, dtype=float)
    return lj_force(peak_ratio(n) * R, R, K0, n)


def contact_coefficient(K0: ArrayLike, s_contact: ArrayLike, n: float) -> Array:
    """Return ``c`` of Eq. 10 such that ``K(s_contact) = K0``: ``c = K0 s_c^(n+1) / n``."""
    return np.asarray(K0) * np.asarray(s_contact) ** (n + 1.0) / n


def contact_energy(s: ArrayLike, s_contact: ArrayLike, c: ArrayLike, n: float) -> Array:
    """Energy of the shifted repulsive law (Eq. 9 minus its linear part at contact), N mm."""
    s = np.asarray(s, dtype=float)
    sc = np.asarray(s_contact, dtype=float)
    inside = s < sc
    ss = np.where(inside, s, sc)
    # Phi = c/(n-1) (s^(1-n) - sc^(1-n)) - c sc^-n (sc - s): zero value and slope at contact.
    phi = c / (n - 1.0) * (ss ** (1.0 - n) - sc ** (1.0 - n)) - c * sc ** (-n) * (sc - ss)
    return np.where(inside, phi, 0.0)


def contact_force(s: ArrayLike, s_contact: ArrayLike, c: ArrayLike, n: float) -> Array:
    """Repulsive contact force (N, <= 0), Eq. 10 shifted to vanish at contact."""
    s = np.asarray(s, dtype=float)
    sc = np.asarray(s_contact, dtype=float)
    ss = np.where(s < sc, s, sc)
    return np.where(s < sc, -c * (ss ** (-n) - sc ** (-n)), 0.0)


def contact_stiffness(s: ArrayLike, s_contact: ArrayLike, c: ArrayLike, n: float) -> Array:
    """Contact stiffness ``dF/ds = n c s^-(n+1)`` inside contact (N/mm, >= 0)."""
    s = np.asarray(s, dtype=float)
    sc = np.asarray(s_contact, dtype=float)
    ss = np.where(s < sc, s, sc)
    return np.where(s < sc, n * c * ss ** (-n - 1.0), 0.0)


@dataclass(frozen=True)
class LennardJonesLaw:
    """Parameters of the cohesive pair law shared by all bonds.

    Parameters
    ----------
    K0 : float
        Pair stiffness at the stress-free distance ``s = R`` (N/mm).
    n : float
        Exponent of Eq. 11 (the paper uses 2).
    critical_strain : float
        Bond strain ``(s_d - R) / L`` at peak force, with ``L`` the bond's
        reference length; fixes ``R = L * critical_strain / (s_d/R - 1)``.
    contact_exponent : float
        Exponent of the granular law (Eq. 9-10), > 2 as in the paper.
    """

    K0: float
    n: float = 2.0
    critical_strain: float = 1e-3
    contact_exponent: float = 3.0

    def __post_init__(self) -> None:
        if not self.K0 > 0:
            raise ValueError(f"K0 must be > 0, got {self.K0!r}")
        if not self.n > 0:
            raise ValueError(f"n must be > 0, got {self.n!r}")
        if not 0 < self.critical_strain < peak_ratio(self.n) - 1.0:
            raise ValueError(
                f"critical_strain must be in (0, {peak_ratio(self.n) - 1.0:.3f}), "
                f"got {self.critical_strain!r}"
            )
        if not self.contact_exponent > 1:
            raise ValueError(f"contact_exponent must be > 1, got {self.contact_exponent!r}")

    def well_distance(self, length: ArrayLike) -> Array:
        """Return ``R`` (mm) for bonds of reference length ``length`` [m]."""
        return np.asarray(length, dtype=float) * self.critical_strain / (peak_ratio(self.n) - 1.0)

    def hard_core(self, length: ArrayLike) -> Array:
        """Return ``r0 = L - R`` (mm): the distance at which the repulsion is infinite."""
        length = np.asarray(length, dtype=float)
        return length - self.well_distance(length)
