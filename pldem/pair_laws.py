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

Softening branch past the peak (strength and fracture energy, docs/model.md
section 3), in ``x = (s - R)/R``, ``x_d = s_d/R - 1``, ``y = x - x_d`` and the
tail length ``tau = (s_f - s_d)/R``::

    F_env(s) = F_LJ(s)                 x <= x_d    (Eq. 11 up to the peak)
    F_env(s) = F_d g(y)                x >  x_d,   g(0) = 1, g(tau) = 0
      "linear":         g = 1 - y/tau                    (zero force at s_f)
      "exponential":    g = (exp(-b y/tau) - exp(-b)) / (1 - exp(-b)),  b = 5
                                                         (shifted to zero force at s_f)
      "lennard_jones":  g = F_LJ(s)/F_d                  (Eq. 11 itself, cut at s_f)
      "bilinear":       g = 1 - (1 - g1) y/y1  (y < y1),  g1 (tau - y)/(tau - y1) after,
                        g1 = 1/3, y1 = 2/9 tau            (Petersson's law for concrete)
      "bilinear_fib":   the same with g1 = 1/5, y1 = tau/5 (fib Model Code 2010)

Irreversible bonds (damage) unload towards the stress-free point ``s = R``:
with the largest stretch ``kappa`` reached (``x`` units, at least ``x_d``) the
force is ``(1 - d(kappa)) F_e(s)`` for ``R < s < kappa``, where ``F_e`` is
Eq. 11 up to ``s_d`` continued by the secant through ``(R, 0)`` and the peak,
and ``1 - d(kappa) = F_env(kappa) / F_e(kappa)``; compression (``s < R``)
is Eq. 11, undamaged.  The energy returned is the incremental potential at
fixed ``kappa`` (its ``s``-derivative is the force), which is the stored
energy ``(1 - d) Phi_e`` once ``kappa`` has been updated.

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


def lj_stiffness_derivative(s: ArrayLike, R: ArrayLike, K0: ArrayLike, n: float) -> Array:
    """``dK/ds`` of Eq. 11 (N/mm^2), shape ``[m]``.

    ``2nD/s^3 ((n+1)(n+2) q - 2(n+1)(2n+1) q^2)`` with ``q = (R/s)^n``.
    """
    s = np.asarray(s, dtype=float)
    q = (np.asarray(R) / s) ** n
    d = 2.0 * n * well_depth(K0, R, n) / s**3
    return d * ((n + 1.0) * (n + 2.0) * q - 2.0 * (n + 1.0) * (2.0 * n + 1.0) * q * q)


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
    c = np.asarray(c, dtype=float)
    inside = s < sc
    ss = np.where(inside, s, sc)
    # Phi = c/(n-1) (s^(1-n) - sc^(1-n)) - c sc^-n (sc - s): zero value and slope at contact.
    phi = c / (n - 1.0) * (ss ** (1.0 - n) - sc ** (1.0 - n)) - c * sc ** (-n) * (sc - ss)
    return np.where(inside, phi, 0.0)


def contact_force(s: ArrayLike, s_contact: ArrayLike, c: ArrayLike, n: float) -> Array:
    """Repulsive contact force (N, <= 0), Eq. 10 shifted to vanish at contact."""
    s = np.asarray(s, dtype=float)
    sc = np.asarray(s_contact, dtype=float)
    c = np.asarray(c, dtype=float)
    ss = np.where(s < sc, s, sc)
    return np.where(s < sc, -c * (ss ** (-n) - sc ** (-n)), 0.0)


def contact_stiffness(s: ArrayLike, s_contact: ArrayLike, c: ArrayLike, n: float) -> Array:
    """Contact stiffness ``dF/ds = n c s^-(n+1)`` inside contact (N/mm, >= 0)."""
    s = np.asarray(s, dtype=float)
    sc = np.asarray(s_contact, dtype=float)
    c = np.asarray(c, dtype=float)
    ss = np.where(s < sc, s, sc)
    return np.where(s < sc, n * c * ss ** (-n - 1.0), 0.0)


SOFTENING_SHAPES = ("none", "linear", "lennard_jones", "exponential", "bilinear", "bilinear_fib")
"""Post-peak branches: ``"none"`` breaks at ``s_d`` (the paper's brittle rule);
``"linear"`` falls linearly to zero force at ``s_f``; ``"lennard_jones"`` is
Eq. 11 itself up to ``s_f``, where the bond breaks with the force it has left;
``"exponential"`` decays like ``exp(-5 y / tau)``, shifted to reach zero at ``s_f``
(twice the initial slope of the linear branch of the same work); ``"bilinear"`` is
Petersson's bilinear softening law of concrete in the bond's units and
``"bilinear_fib"`` that of the fib Model Code 2010 (:data:`BILINEAR_KINKS`)."""
EXPONENTIAL_DECAYS = 5.0
"""``b``: decay lengths of the exponential branch between ``s_d`` and ``s_f``
(``exp(-5) = 0.7 %`` of the peak force is taken off by the shift to zero at ``s_f``)."""
BILINEAR_KINKS = {"bilinear": (1.0 / 3.0, 2.0 / 9.0), "bilinear_fib": (0.2, 0.2)}
"""``(g1, y1 / tau)``: force over the peak force at the kink and where it lies.

Petersson (1981): ``sigma = f_t/3`` at ``w1 = 0.8 G_f/f_t``, zero at ``w_c = 3.6
G_f/f_t`` (``w1/w_c = 2/9``); fib Model Code 2010: ``0.2 f_t`` at ``G_f/f_t``,
zero at ``5 G_f/f_t``.  Both enclose ``G_f``: the area ``(1 + g1) y1/2 + g1 (tau -
y1)/2`` is ``tau/3.6`` and ``tau/5``, the laws' ``G_f / (f_t w_c)``."""
ZERO_FORCE_BRANCHES = ("linear", "exponential", "bilinear", "bilinear_fib")
"""Branches that end at zero force at ``s_f`` (a bond breaks there without a force drop)."""


def tail_area_coefficient(softening: str) -> float:
    """``int_0^tau g(y) dy / tau`` of a branch that ends at zero force (1/2 linear)."""
    if softening == "linear":
        return 0.5
    if softening == "exponential":
        b = EXPONENTIAL_DECAYS
        return float(1.0 / b - np.exp(-b) / (1.0 - np.exp(-b)))
    if softening in BILINEAR_KINKS:
        g1, r1 = BILINEAR_KINKS[softening]
        return 0.5 * ((1.0 + g1) * r1 + g1 * (1.0 - r1))
    raise ValueError(f"no tail area for softening {softening!r}")


SHAPE_CODES = {name: k for k, name in enumerate(SOFTENING_SHAPES)}
LOADING_TOLERANCE = 1e-10
"""A bond within this relative distance below its damage threshold is loading: the
history is stored from ``s - R``, which differs from the elongation by round-off, and the
next step should start on the loading branch's (softening) tangent."""


def peak_force_coefficient(n: float) -> float:
    """``F(s_d) / (K0 R)`` of Eq. 11: ``q_d (1 - q_d) / (n s_d/R)``, ``q_d = (n+1)/(2n+1)``.

    0.09295 for ``n = 2``.
    """
    q = (n + 1.0) / (2.0 * n + 1.0)
    return float(q * (1.0 - q) / (n * peak_ratio(n)))


def peak_work_coefficient(n: float) -> float:
    """``(Phi(s_d) - Phi(R)) / (K0 R^2) = 1 / (2 (2n+1)^2)``: work of Eq. 11 to its peak."""
    return 1.0 / (2.0 * (2.0 * n + 1.0) ** 2)


def work_ratio(softening: str, tail: float, n: float) -> float:
    """Work of a bond to ``s_f`` over its work to ``s_d``: ``W(s_f) / W(s_d)`` (>= 1).

    ``"linear"``: ``1 + F_d tau R / (2 W_d) = 1 + (2n+1)^2 f_d tau``;
    ``"exponential"``, ``"bilinear"``, ``"bilinear_fib"``: ``1 + 2 (2n+1)^2 f_d tau c``
    with ``c`` the branch's area over ``tau`` (:func:`tail_area_coefficient`, 0.193,
    1/3.6 and 1/5);
    ``"lennard_jones"``: ``(1 - (R/s_f)^n)^2 (2n+1)^2 / n^2``, which tends to
    ``(2n+1)^2 / n^2`` (6.25 for ``n = 2``) as ``s_f`` goes to infinity;
    ``"none"``: 1.
    """
    if softening == "none":
        return 1.0
    if softening in ZERO_FORCE_BRANCHES:
        c = tail_area_coefficient(softening)
        return 1.0 + peak_force_coefficient(n) * tail * c / peak_work_coefficient(n)
    if softening == "lennard_jones":
        q = (peak_ratio(n) + tail) ** (-n)
        return float((1.0 - q) ** 2 * (2.0 * n + 1.0) ** 2 / n**2)
    raise ValueError(f"softening must be one of {SOFTENING_SHAPES}, got {softening!r}")


def tail_for_work_ratio(softening: str, ratio: float, n: float) -> float:
    """Inverse of :func:`work_ratio`: the tail ``tau`` whose bond work is ``ratio`` x ``W(s_d)``.

    Returns ``inf`` when ``"lennard_jones"`` cannot reach ``ratio`` (>= (2n+1)^2/n^2)
    and 0 for ``ratio <= 1``.
    """
    if ratio <= 1.0:
        return 0.0
    if softening in ZERO_FORCE_BRANCHES:
        c = tail_area_coefficient(softening)
        return (ratio - 1.0) * peak_work_coefficient(n) / (c * peak_force_coefficient(n))
    if softening == "lennard_jones":
        w = np.sqrt(ratio) * n / (2.0 * n + 1.0)  # 1 - (R/s_f)^n
        if w >= 1.0:
            return float("inf")
        return float((1.0 - w) ** (-1.0 / n) - peak_ratio(n))
    raise ValueError(f"softening must be one of {SOFTENING_SHAPES[1:]}, got {softening!r}")


def _envelope(
    x: Array, R: Array, K0: float, n: float, softening: str, tail: float
) -> tuple[Array, Array, Array]:
    """The loading envelope past the peak (``x >= x_d``), each [m].

    Force (N), stiffness (N/mm) and work from ``R`` (N mm) of the branch
    ``softening`` with tail ``tail``.
    """
    xd = peak_ratio(n) - 1.0
    Fd = peak_force_coefficient(n) * K0 * R
    Wd = peak_work_coefficient(n) * K0 * R * R
    y = x - xd
    inside = y < tail
    if softening == "linear":
        g = np.where(inside, 1.0 - y / tail, 0.0)
        dg = np.where(inside, -1.0 / tail, 0.0)
        G = np.where(inside, y - 0.5 * y * y / tail, 0.5 * tail)
        return Fd * g, Fd * dg / R, Wd + Fd * R * G
    if softening == "exponential":
        b = EXPONENTIAL_DECAYS
        ell, floor, norm = tail / b, np.exp(-b), 1.0 - np.exp(-b)
        yy = np.minimum(y, tail)
        ex = np.exp(-yy / ell)
        g = np.where(inside, (ex - floor) / norm, 0.0)
        dg = np.where(inside, -ex / (ell * norm), 0.0)
        G = (ell * (1.0 - ex) - yy * floor) / norm
        return Fd * g, Fd * dg / R, Wd + Fd * R * G
    if softening in BILINEAR_KINKS:
        g1, r1 = BILINEAR_KINKS[softening]
        y1 = r1 * tail
        yy = np.minimum(y, tail)
        first = yy < y1
        z = yy - y1  # along the second segment
        g = np.where(first, 1.0 - (1.0 - g1) * yy / y1, g1 * (tail - yy) / (tail - y1))
        dg = np.where(first, -(1.0 - g1) / y1, -g1 / (tail - y1))
        G = np.where(
            first,
            yy - 0.5 * (1.0 - g1) * yy * yy / y1,
            0.5 * (1.0 + g1) * y1 + g1 * z - 0.5 * g1 * z * z / (tail - y1),
        )
        return Fd * np.where(inside, g, 0.0), Fd * np.where(inside, dg, 0.0) / R, Wd + Fd * R * G
    return lj_response(R * (1.0 + x), R, K0, n)


def cohesive_response(
    s: ArrayLike,
    R: ArrayLike,
    K0: float,
    n: float,
    softening: str = "none",
    tail: float = 0.0,
    max_elongation: ArrayLike | None = None,
    stretch: ArrayLike | None = None,
) -> tuple[Array, Array, Array]:
    """Force (N), exact stiffness (N/mm) and energy (N mm) of a bond, each ``[m]``.

    Parameters
    ----------
    s : array_like, shape [m]
        Shifted distance ``r - r0`` (mm).
    R : array_like, shape [m]
        Well distances (mm).
    K0, n : float
        Law constants (N/mm, exponent).
    softening : str
        One of :data:`SOFTENING_SHAPES`; ``"none"`` is Eq. 11 everywhere.
    tail : float
        ``(s_f - s_d) / R`` (-).
    max_elongation : array_like, shape [m], optional
        Largest ``s - R`` (mm) each bond reached at a converged state (the
        damage history); None for reversible bonds (a pure potential).
    stretch : array_like, shape [m], optional
        ``s - R`` given exactly (full precision at tiny strains).

    Returns
    -------
    F, K, energy
        ``energy`` is measured from the stress-free state; with a history it is
        the incremental potential at fixed history (see the module docstring).
    """
    s = np.asarray(s, dtype=float)
    R = np.asarray(R, dtype=float)
    stretch = None if stretch is None else np.asarray(stretch, dtype=float)
    F, K, W = lj_response(s, R, K0, n, stretch)
    if softening == "none":
        return F, K, W
    if softening not in SHAPE_CODES:
        raise ValueError(f"softening must be one of {SOFTENING_SHAPES}, got {softening!r}")
    R = np.broadcast_to(np.asarray(R, dtype=float), s.shape)
    x = (s - R if stretch is None else np.asarray(stretch, dtype=float)) / R
    xd = peak_ratio(n) - 1.0
    Fd = peak_force_coefficient(n) * K0 * R
    Wd = peak_work_coefficient(n) * K0 * R * R
    if max_elongation is None:
        kap = np.full(s.shape, xd)
    else:
        kap = np.maximum(np.asarray(max_elongation, dtype=float) / R, xd)

    F_env, K_env, W_env = _envelope(np.maximum(x, xd), R, K0, n, softening, tail)
    F_kap, _, W_kap = _envelope(kap, R, K0, n, softening, tail)
    keep = F_kap * xd / (Fd * kap)  # 1 - d(kappa)
    beyond = x > xd  # the secant continuation of the elastic law
    F_e = np.where(beyond, Fd * x / xd, F)
    K_e = np.where(beyond, Fd / (xd * R), K)
    W_e = np.where(beyond, Wd + 0.5 * Fd * R * (x * x - xd * xd) / xd, W)
    W_e_kap = Wd + 0.5 * Fd * R * (kap * kap - xd * xd) / xd
    # A bond that was loading ends its step exactly at its threshold: within round-off of
    # it, it keeps the loading branch (the forces of both branches agree there)
    loading = x >= kap * (1.0 - LOADING_TOLERANCE)
    unloading = (x > 0.0) & ~loading
    F_out = np.where(loading, F_env, np.where(unloading, keep * F_e, F))
    K_out = np.where(loading, K_env, np.where(unloading, keep * K_e, K))
    W_out = np.where(loading, keep * W_e_kap + W_env - W_kap, np.where(unloading, keep * W_e, W))
    return F_out, K_out, W_out


def dilatation_force(
    s: ArrayLike, R: ArrayLike, K0: float, n: float, softening: str = "none",
    tail: float = 0.0, stretch: ArrayLike | None = None,
) -> tuple[Array, Array, Array]:  # fmt: skip
    """The force the many-body term measures a bond by, with its two ``s``-derivatives, [m].

    Arguments as in :func:`cohesive_response`.  Eq. 11 up to the peak ``s_d``,
    where its stiffness is zero.  A branch that
    ends at zero force at ``s_f`` (:data:`ZERO_FORCE_BRANCHES`) is followed
    by a smooth step down, ``F_d (1 - 3 u^2 + 2 u^3)`` with ``u = (s - s_d) /
    (s_f - s_d)``, zero past ``s_f``; Eq. 11 itself otherwise (``"none"``,
    ``"lennard_jones"``).  Units N, N/mm, N/mm^2.

    Why not the bond's own force: the term's tension on a bond is proportional
    to the measured force's slope (:mod:`pldem.many_body`), and the softening
    branches start with a kink at ``s_d`` (the slope jumps from 0), so that
    tension would jump there and Newton could not converge with a bond at its
    peak; a damaged bond's secant has a kink where it rejoins its envelope.
    The smooth step has a continuous slope at ``s_d`` and at ``s_f``, so the
    term's forces are continuous and vanish, with the bond's, at ``s_f``: a
    spent bond leaves without a jump, and the term dissipates nothing.  It
    depends on the bond's length alone (no damage): the term stays elastic.
    """
    s = np.asarray(s, dtype=float)
    R = np.broadcast_to(np.asarray(R, dtype=float), s.shape)
    F, K, _ = lj_response(s, R, K0, n, None if stretch is None else np.asarray(stretch, float))
    dK = lj_stiffness_derivative(s, R, K0, n)
    if softening not in ZERO_FORCE_BRANCHES:
        return F, K, dK
    x = (s - R if stretch is None else np.asarray(stretch, dtype=float)) / R
    u = np.clip((x - (peak_ratio(n) - 1.0)) / tail, 0.0, 1.0)
    Fd = peak_force_coefficient(n) * K0 * R
    past = u > 0.0
    width = tail * R  # s_f - s_d (mm)
    return (
        np.where(past, Fd * (1.0 - u * u * (3.0 - 2.0 * u)), F),
        np.where(past, Fd * 6.0 * u * (u - 1.0) / width, K),
        np.where(past, np.where(u < 1.0, Fd * (12.0 * u - 6.0) / width**2, 0.0), dK),
    )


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
    softening : str
        Post-peak branch, one of :data:`SOFTENING_SHAPES`; ``"none"`` (the
        paper's brittle rule) breaks bonds at ``s_d``.
    tail : float
        ``(s_f - s_d) / R`` of the softening branch (> 0 unless ``"none"``).
    irreversible : bool
        Softened bonds unload towards the stress-free point and keep their
        damage (a per-bond history); False makes the law a pure potential
        that a closing bond climbs back up.
    """

    K0: float
    n: float = 2.0
    critical_strain: float = 1e-3
    contact_exponent: float = 3.0
    softening: str = "none"
    tail: float = 0.0
    irreversible: bool = True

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
        if self.softening not in SOFTENING_SHAPES:
            raise ValueError(f"softening must be one of {SOFTENING_SHAPES}, got {self.softening!r}")
        if self.softening != "none" and not (np.isfinite(self.tail) and self.tail > 0):
            raise ValueError(f"tail must be a positive number, got {self.tail!r}")

    @property
    def softens(self) -> bool:
        """Whether bonds soften past ``s_d`` and break at ``s_f`` (else they break at ``s_d``)."""
        return self.softening != "none"

    @property
    def break_ratio(self) -> float:
        """``s_break / R``: ``s_d / R`` (brittle) or ``s_f / R = s_d / R + tail``."""
        return peak_ratio(self.n) + (self.tail if self.softens else 0.0)

    @property
    def history(self) -> bool:
        """Whether the response depends on each bond's largest elongation (damage)."""
        return self.softens and self.irreversible

    def well_distance(self, length: ArrayLike) -> Array:
        """Return ``R`` (mm) for bonds of reference length ``length`` [m]."""
        return np.asarray(length, dtype=float) * self.critical_strain / (peak_ratio(self.n) - 1.0)

    def hard_core(self, length: ArrayLike) -> Array:
        """Return ``r0 = L - R`` (mm): the distance at which the repulsion is infinite."""
        length = np.asarray(length, dtype=float)
        return length - self.well_distance(length)
