"""Calibration of the pair law from macroscopic constants (Cauchy-Born lattice sums).

Contract
--------
For a lattice ``arrangement`` with nearest spacing ``a`` and a horizon of
``horizon`` mean radii, a bulk particle of volume ``V`` (area x thickness in
2D) sees neighbours at offsets ``L_b p_b``.  Under a uniform small strain
``eps`` each bond stretches by ``L_b p_b.eps.p_b``; equating the stored energy
per particle, ``1/2 sum_b 1/2 K0 (L_b p.eps.p)^2``, with ``V/2 eps:C:eps``
gives the effective elasticity tensor::

    C_ijkl = K0 / (2 V) * sum_b L_b^2 p_i p_j p_k p_l

(the paper equates energies under uniaxial *strain*, which fixes the
constrained modulus ``C_1111``; we fix Young's modulus ``E = 1/S_1111`` of the
same tensor instead and report both, see ``docs/model.md``).  Central pair
forces satisfy the Cauchy relations, so the Poisson ratio is a property of the
lattice, not a free parameter.

The breaking stretch is set so that the lattice's own strength under uniform
uniaxial *stress* equals ``f_t``: the load is raised until the most stretched
bond reaches the peak force at ``s_d`` (Eq. 13).  With ``R`` proportional to
``critical_strain`` the homogenised response is self-similar, so one
nonlinear evaluation gives the ratio ``f_t / (K0 critical_strain)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import brentq, minimize_scalar, root

from .pair_laws import (
    SOFTENING_SHAPES,
    cohesive_response,
    dilatation_force,
    lj_peak_force,
    peak_ratio,
    tail_for_work_ratio,
    work_ratio,
)
from .particles import lattice_offsets

Array = NDArray[np.float64]

MIN_CRITICAL_STRAIN = 1e-10
"""Smallest critical bond strain: the stretch ``s = r - r0`` is a difference of
lengths, known to ``2.2e-16 L``; at ``1e-10`` forces keep 6 significant digits
(below ``1e-16`` they are 0/0)."""
SCALE_RANGE = (1e-100, 1e100)
"""Allowed range of the pair stiffness, bond force and bond energy scales."""

# Voigt index pairs for dim 2 and 3
_VOIGT = {
    2: [(0, 0), (1, 1), (0, 1)],
    3: [(0, 0), (1, 1), (2, 2), (1, 2), (0, 2), (0, 1)],
}


def neighbour_offsets(arrangement: str, spacing: float, horizon: float) -> Array:
    """Offsets ``[k, dim]`` (mm) from a bulk site to every site within the horizon.

    The horizon is ``horizon`` mean radii with radius ``spacing / 2``.
    """
    basis, _ = lattice_offsets(arrangement)
    dim = basis.shape[1]
    reach = horizon * spacing / 2.0
    kmax = int(np.ceil(horizon)) + 2  # reach / (spacing / 2), without overflowing
    rng = np.arange(-kmax, kmax + 1)
    grid = np.stack(np.meshgrid(*([rng] * dim), indexing="ij"), axis=-1).reshape(-1, dim)
    offsets = grid @ (basis * spacing)
    dist = np.linalg.norm(offsets, axis=1)
    keep = (dist > 1e-9 * spacing) & (dist <= reach * (1.0 + 1e-9))
    off = offsets[keep]
    return off[np.lexsort(off.T[::-1])]


def site_volume(arrangement: str, spacing: float, thickness: float = 1.0) -> float:
    """Volume per site (mm^3): cell area x thickness in 2D, cell volume in 3D."""
    basis, cell = lattice_offsets(arrangement)
    dim = basis.shape[1]
    return cell * spacing**dim * (thickness if dim == 2 else 1.0)


def elasticity_tensor(offsets: Array, K0: float, volume: float) -> Array:
    """Effective elasticity tensor ``C[dim, dim, dim, dim]`` (MPa) of pair springs ``K0``.

    Parameters
    ----------
    offsets : ndarray, shape [k, dim]
        Neighbour offsets of one bulk particle (mm).
    K0 : float
        Pair stiffness (N/mm).
    volume : float
        Volume per particle (mm^3).
    """
    L = np.linalg.norm(offsets, axis=1)
    p = offsets / L[:, None]
    return K0 / (2.0 * volume) * np.einsum("b,bi,bj,bk,bl->ijkl", L**2, p, p, p, p)


def voigt(C: Array) -> Array:
    """Voigt matrix ``[3, 3]`` (2D) or ``[6, 6]`` (3D) of a fourth-order tensor."""
    idx = _VOIGT[C.shape[0]]
    return np.array([[C[a + b] for b in idx] for a in idx])


@dataclass(frozen=True)
class ElasticConstants:
    """Engineering constants of a lattice for loading along ``axis``.

    ``youngs_modulus`` and ``poisson_ratio`` are for uniaxial stress (plane
    stress in 2D); ``constrained_modulus`` is ``C_aaaa`` (uniaxial strain);
    ``anisotropy`` is Zener's ratio ``2 C_66 / (C_11 - C_12)`` (1 = isotropic).
    """

    youngs_modulus: float
    poisson_ratio: float
    constrained_modulus: float
    anisotropy: float
    voigt: Array


def elastic_constants(C: Array, axis: int = 0) -> ElasticConstants:
    """Young's modulus, Poisson ratio and constrained modulus of ``C`` along ``axis``."""
    dim = C.shape[0]
    V = voigt(C)
    S = np.linalg.inv(V)
    other = (axis + 1) % dim
    E = 1.0 / S[axis, axis]
    nu = -S[axis, other] / S[axis, axis]
    shear = V[-1, -1]
    c11, c12 = V[0, 0], V[0, 1]
    zener = 2.0 * shear / (c11 - c12) if abs(c11 - c12) > 0 else np.inf
    return ElasticConstants(float(E), float(nu), float(V[axis, axis]), float(zener), V)


def _virial_stress(
    strain: Array,
    offsets: Array,
    K0: float,
    volume: float,
    ec: float,
    n: float,
    softening: str = "none",
    tail: float = 0.0,
    volumetric: float = 0.0,
):
    """Stress ``[dim, dim]`` (MPa) of the lattice under affine small ``strain``.

    ``softening``/``tail``: the post-peak branch (followed monotonically, as in
    a uniform lattice loaded to its peak); ``"none"`` is Eq. 11 everywhere.
    ``volumetric``: ``kappa / K0`` (1/mm) of the many-body term of Eq. 8
    (:mod:`pldem.many_body`), whose stress is ``kappa n sum L^2 p p^T / W``.
    """
    L = np.linalg.norm(offsets, axis=1)
    p = offsets / L[:, None]
    stretch = np.einsum("bi,ij,bj->b", p, strain, p)  # bond strain
    R = L * ec / (peak_ratio(n) - 1.0)
    e = L * stretch
    F, K, _ = cohesive_response(R + e, R, K0, n, softening, tail, None, e)
    sig = np.einsum("b,b,bi,bj->ij", F, L, p, p) / (2.0 * volume)
    if volumetric:  # n = sum L F / (K0 W), dn/deps = sum L^2 K p p / (K0 W)
        from .many_body import measured_force

        W = float(np.sum(L**2))
        Fm, Km, _ = measured_force(e, K0, *dilatation_force(R + e, R, K0, n, softening, tail, e))
        n_i = float(L @ Fm) / (K0 * W)
        sig = sig + volumetric * n_i * np.einsum("b,bi,bj->ij", L**2 * Km, p, p) / W
    return sig, stretch


def uniaxial_strength_ratio(
    offsets: Array, volume: float, n: float, axis: int = 0, volumetric: float = 0.0
) -> float:
    """Return ``f_t / (K0 * critical_strain)`` for uniaxial stress along ``axis``.

    The load is raised (lateral normal stresses kept zero) until the most
    stretched bond reaches ``s_d``; the axial stress there is the strength.
    """
    dim = offsets.shape[1]
    K0, ec = 1.0, 1e-4  # response is self-similar in both
    lateral = [d for d in range(dim) if d != axis]

    def state(eps_axial: float) -> tuple[Array, Array]:
        def lateral_stress(lat: Array) -> Array:
            e = np.zeros((dim, dim))
            e[axis, axis] = eps_axial
            e[lateral, lateral] = lat
            sig, _ = _virial_stress(e, offsets, K0, volume, ec, n, volumetric=volumetric)
            return sig[lateral, lateral]

        sol = root(lateral_stress, -0.3 * eps_axial * np.ones(len(lateral)), tol=1e-14)
        e = np.zeros((dim, dim))
        e[axis, axis] = eps_axial
        e[lateral, lateral] = sol.x
        return _virial_stress(e, offsets, K0, volume, ec, n, volumetric=volumetric)

    def excess(eps_axial: float) -> float:
        return float(state(eps_axial)[1].max() / ec - 1.0)

    eps_peak = brentq(excess, 0.2 * ec, 1.0 * ec * (1 + 1e-9), xtol=1e-16 * ec, rtol=1e-13)
    sig, _ = state(eps_peak)
    return float(sig[axis, axis] / (K0 * ec))


def _uniaxial_state(
    eps_axial: float,
    offsets: Array,
    volume: float,
    n: float,
    axis: int,
    ec: float,
    softening: str = "none",
    tail: float = 0.0,
    guess: Array | None = None,
    volumetric: float = 0.0,
) -> tuple[Array, Array, Array]:
    """Stress [dim, dim], bond strains [k] and lateral strains at axial strain ``eps_axial``.

    The lateral strains make the lateral stresses zero (``guess``: a start for them);
    ``volumetric`` as in :func:`_virial_stress`.
    """
    dim = offsets.shape[1]
    lateral = [d for d in range(dim) if d != axis]

    def strain(lat: Array) -> Array:
        e = np.zeros((dim, dim))
        e[axis, axis] = eps_axial
        e[lateral, lateral] = lat
        return e

    def lateral_stress(lat: Array) -> Array:
        sig, _ = _virial_stress(
            strain(lat), offsets, 1.0, volume, ec, n, softening, tail, volumetric
        )
        return sig[lateral, lateral]

    start = -0.3 * eps_axial * np.ones(len(lateral)) if guess is None else guess
    sol = root(lateral_stress, start, tol=1e-14)
    sig, stretch = _virial_stress(
        strain(sol.x), offsets, 1.0, volume, ec, n, softening, tail, volumetric
    )
    return sig, stretch, sol.x


def uniaxial_peak_ratio(
    offsets: Array,
    volume: float,
    n: float,
    softening: str,
    tail: float,
    axis: int = 0,
    volumetric: float = 0.0,
) -> float:
    """Return ``f_t / (K0 critical_strain)``: the peak of uniform uniaxial stress.

    With a softening branch the first bonds to reach ``s_d`` (those along the
    load) keep most of their force while the oblique ones still harden, so the
    lattice's stress peaks later and higher than at the first ``s_d``: the
    maximum of the axial stress along the uniform path (lateral stresses
    zero, every bond on its envelope) is the strength.  ``"none"`` is
    :func:`uniaxial_strength_ratio`.  ``volumetric``: ``kappa / K0`` (1/mm) of
    the many-body term (:func:`_virial_stress`).
    """
    if softening == "none":
        return uniaxial_strength_ratio(offsets, volume, n, axis, volumetric)
    ec = 1e-4  # the response is self-similar in ec (and K0)
    xd = peak_ratio(n) - 1.0

    last: list = [None]  # lateral strain of the previous evaluation: a close start

    def stress(t: float) -> float:
        with np.errstate(invalid="ignore", divide="ignore"):
            sig, _, lat = _uniaxial_state(
                t * ec, offsets, volume, n, axis, ec, softening, tail, last[0], volumetric
            )
        value = float(sig[axis, axis])
        if not np.isfinite(value):  # lateral bonds at their hard core
            last[0] = None
            return -np.inf
        last[0] = lat * (1.0 + 1e-3)
        return value

    # The peak lies past the first bond peak (t = 1) and before the end of the axial
    # bonds' branch; beyond t ~ 3 the lateral contraction approaches the hard core
    # (compressive strain R/L = ec / x_d), and the oblique bonds have peaked by then.
    grid = np.linspace(0.5, min(1.0 + 1.5 * tail / xd, 4.0), 36)
    values = np.array([stress(t) for t in grid])
    k = int(np.argmax(values))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
    best = minimize_scalar(
        lambda t: -stress(t), bounds=(lo, hi), method="bounded", options={"xatol": 1e-10}
    )
    return float(max(-best.fun, values[k]) / ec)


@dataclass(frozen=True)
class Calibration:
    """Pair-law constants fitted to a material, with what the lattice then gives.

    Attributes
    ----------
    K0 : float
        Pair stiffness at the stress-free distance (N/mm).
    critical_strain : float
        Bond strain at peak force (-), ``(s_d - R) / L``.
    youngs_modulus, poisson_ratio, constrained_modulus, anisotropy : float
        Lattice constants along ``axis`` (MPa, -, MPa, -).
    tensile_strength : float
        Uniaxial-stress strength of the uniform lattice (MPa).
    peak_force_nearest : float
        Peak force of a nearest-neighbour bond (N).
    softening, tail : str, float
        Post-peak branch of the bonds and its length ``(s_f - s_d) / R``
        (``"none"``, 0: the paper's brittle rule, break at ``s_d``).
    volumetric_modulus : float
        ``kappa`` (MPa) of the many-body term of Eq. 8 that sets Poisson's
        ratio (0: pairs alone, the lattice's own ratio).
    reference_weight : float
        The term's bulk ``W_ref`` (mm^2) for an irregular set: the mean ``W_i``
        of the homogenisation samples; 0 for a lattice (the body's largest
        ``W_i``, :func:`pldem.many_body.build_volumetric`).
    method : str
        ``"lattice sums"``, or ``"homogenisation"`` for irregular sets
        (:mod:`pldem.homogenisation`: constants measured on periodic samples).
    disorder : float
        Disorder of a perturbed lattice (spacings); 0 otherwise.
    samples : int
        Number of homogenisation samples (0 for lattice sums).
    dim : int
        Dimension of the homogenisation samples (0 for lattice sums).
    """

    K0: float
    critical_strain: float
    n: float
    youngs_modulus: float
    poisson_ratio: float
    constrained_modulus: float
    anisotropy: float
    tensile_strength: float
    peak_force_nearest: float
    bonds_per_particle: int
    arrangement: str
    spacing: float
    horizon: float
    axis: int = 0
    thickness: float = 1.0
    softening: str = "none"
    tail: float = 0.0
    volumetric_modulus: float = 0.0
    reference_weight: float = 0.0
    method: str = "lattice sums"
    disorder: float = 0.0
    samples: int = 0
    dim: int = 0

    def as_dict(self) -> dict[str, float | int | str]:
        """Plain dict for printing and JSON/TOML output."""
        return dict(self.__dict__)

    @property
    def final_strain(self) -> float:
        """Strain ``(s_break - R) / L`` at which a bond breaks for good (-)."""
        xd = peak_ratio(self.n) - 1.0
        return self.critical_strain * (xd + self.tail) / xd


def _stiffness_fit(
    youngs_modulus: float,
    breaking: tuple[str, float],
    arrangement: str,
    spacing: float,
    horizon: float,
    thickness: float,
    axis: int,
) -> tuple[Array, float, float]:
    """Validate the inputs and fit ``K0`` to ``E``: returns (offsets, site volume, K0)."""
    for name, value in (
        ("youngs_modulus", youngs_modulus),
        breaking,
        ("spacing", spacing),
        ("horizon", horizon),
        ("thickness", thickness),
    ):
        if not (np.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a positive number, got {value!r}")
    offsets = neighbour_offsets(arrangement, spacing, horizon)
    if offsets.shape[0] == 0:
        raise ValueError(f"horizon {horizon!r} mean radii contains no neighbour")
    volume = site_volume(arrangement, spacing, thickness)
    if not SCALE_RANGE[0] <= volume <= SCALE_RANGE[1]:
        raise ValueError(
            f"thickness {thickness!r} with spacing {spacing!r} gives a site volume {volume:.3g}: "
            f"outside {SCALE_RANGE[0]:g}..{SCALE_RANGE[1]:g}, where float64 arithmetic stays exact"
        )
    unit = elastic_constants(elasticity_tensor(offsets, 1.0, volume), axis)
    if not unit.youngs_modulus > 0:
        raise ValueError(
            f"horizon {horizon!r} mean radii gives a lattice without stiffness; increase it"
        )
    K0 = youngs_modulus / unit.youngs_modulus
    # the solver sums and squares forces ~ K0 L and energies ~ K0 L^2: keep them far from
    # the ends of float64 (1e+-308), whatever the unit system
    scales = (K0, K0 * spacing, K0 * spacing**2)
    if not all(SCALE_RANGE[0] <= x <= SCALE_RANGE[1] for x in scales):
        raise ValueError(
            f"youngs_modulus {youngs_modulus!r} with spacing {spacing!r} and thickness "
            f"{thickness!r} gives a pair stiffness K0 = {K0:.3g} N/mm, forces K0 L = "
            f"{scales[1]:.3g} N and energies K0 L^2 = {scales[2]:.3g} N mm: outside "
            f"{SCALE_RANGE[0]:g}..{SCALE_RANGE[1]:g}, where float64 arithmetic stays exact"
        )
    return offsets, volume, K0


def check_peak_strain(ec: float, tensile_strength: float, youngs_modulus: float, n: float) -> None:
    """Refuse a critical strain at or past the peak of Eq. 11 (``peak_ratio(n) - 1``).

    Parameters
    ----------
    ec : float
        Critical bond strain a calibration asks for.
    tensile_strength, youngs_modulus : float
        f_t and E (MPa) the strain was fitted to, for the message.
    n : float
        Exponent of Eq. 11.

    Raises
    ------
    ValueError
        When ``ec`` is not below ``peak_ratio(n) - 1`` (or is not a number).
    """
    if not ec < peak_ratio(n) - 1.0:
        raise ValueError(
            f"tensile_strength {tensile_strength!r} is too high for E {youngs_modulus!r}: "
            f"bonds would need a peak strain {ec:.3g}"
        )


def peak_calibration(
    K0: float, ec: float, n: float, youngs_modulus: float, tensile_strength: float,
    arrangement: str, spacing: float, horizon: float, axis: int, thickness: float,
    **fields: Any,
) -> Calibration:  # fmt: skip
    """The :class:`Calibration` of a fitted ``K0`` and critical strain ``ec``.

    Computes the peak force of a nearest bond (length ``spacing``) and stores
    the fit's inputs as floats (``axis`` as an int).

    Parameters
    ----------
    K0, ec, n : float
        Pair stiffness (N/mm), critical strain and exponent of Eq. 11.
    youngs_modulus, tensile_strength : float
        E and f_t (MPa).
    arrangement, spacing, horizon, axis, thickness
        As in :func:`calibrate`.
    **fields
        The other fields of :class:`Calibration` (``poisson_ratio``,
        ``constrained_modulus``, ``anisotropy``, ``bonds_per_particle``, ...).

    Returns
    -------
    Calibration
    """
    R_nn = spacing * ec / (peak_ratio(n) - 1.0)
    return Calibration(
        K0=float(K0),
        critical_strain=float(ec),
        n=float(n),
        youngs_modulus=float(youngs_modulus),
        tensile_strength=float(tensile_strength),
        peak_force_nearest=float(lj_peak_force(R_nn, K0, n)),
        arrangement=arrangement,
        spacing=float(spacing),
        horizon=float(horizon),
        axis=int(axis),
        thickness=float(thickness),
        **fields,
    )


def _check_resolved(ec: float, name: str, value: float, youngs_modulus: float) -> None:
    """Refuse a critical strain the bond stretch cannot resolve in float64 (docs/model.md)."""
    if not ec >= MIN_CRITICAL_STRAIN:
        raise ValueError(
            f"{name} {value!r} is too low for E {youngs_modulus!r}: bonds would break at a "
            f"strain {ec:.3g}, below the {MIN_CRITICAL_STRAIN:g} that float64 resolves on a "
            "bond's length"
        )


def calibrate(
    youngs_modulus: float,
    tensile_strength: float,
    arrangement: str,
    spacing: float,
    horizon: float = 5.0,
    n: float = 2.0,
    thickness: float = 1.0,
    axis: int = 0,
    poisson_ratio: float | None = None,
    plane: str = "stress",
) -> Calibration:
    """Fit ``K0`` to ``E`` and the peak stretch to ``f_t`` for a lattice and horizon.

    With ``poisson_ratio``, the many-body term of Eq. 8 (:mod:`pldem.many_body`)
    joins the pairs: ``K0`` is fitted to the shear modulus ``E / (2 (1 + nu))``
    and ``kappa`` to the rest of the bulk modulus, and the strength is that of
    pairs plus term.

    Parameters
    ----------
    youngs_modulus : float
        Target Young's modulus (MPa), uniaxial stress (plane stress in 2D).
    tensile_strength : float
        Target tensile strength (MPa).
    arrangement : str
        Lattice name (see :data:`pldem.particles.ARRANGEMENTS`).
    spacing : float
        Nearest spacing (mm).
    horizon : float
        Horizon in mean radii.
    n : float
        Exponent of Eq. 11.
    thickness : float
        Plate thickness for 2D lattices (mm).
    axis : int
        Loading axis used for ``E`` and ``f_t`` (matters only for anisotropic lattices).
    poisson_ratio : float, optional
        Target Poisson ratio in :data:`POISSON_RANGE`; None keeps the lattice's own.
    plane : {"stress", "strain"}
        How a 2D lattice stands for the body with ``poisson_ratio``: a thin
        plate (plane stress: ``E`` and ``nu`` are the lattice's in-plane
        constants) or a slice of a long body (plane strain: the lattice is fitted
        to ``E / (1 - nu^2)`` and ``nu / (1 - nu)``, and the returned constants
        are those in-plane ones).
    """
    offsets, volume, K0 = _stiffness_fit(
        youngs_modulus,
        ("tensile_strength", tensile_strength),
        arrangement,
        spacing,
        horizon,
        thickness,
        axis,
    )
    unit = elastic_constants(elasticity_tensor(offsets, 1.0, volume), axis)
    kappa = 0.0
    dim = offsets.shape[1]
    fit_modulus, fit_ratio = in_plane_target(youngs_modulus, poisson_ratio, plane, dim)
    if fit_ratio is not None:
        youngs_modulus = fit_modulus
        K0, kappa = _many_body_fit(fit_modulus, fit_ratio, unit, dim)
    ratio = uniaxial_strength_ratio(offsets, volume, n, axis, kappa / K0)
    ec = tensile_strength / (K0 * ratio)
    check_peak_strain(ec, tensile_strength, youngs_modulus, n)
    _check_resolved(ec, "tensile_strength", tensile_strength, youngs_modulus)
    whole = elastic_constants(with_volumetric(elasticity_tensor(offsets, K0, volume), kappa), axis)
    return peak_calibration(
        K0, ec, n, youngs_modulus, tensile_strength, arrangement, spacing, horizon, axis,
        thickness,
        poisson_ratio=whole.poisson_ratio,
        constrained_modulus=whole.constrained_modulus,
        anisotropy=unit.anisotropy,
        bonds_per_particle=int(offsets.shape[0]),
        volumetric_modulus=float(kappa),
    )  # fmt: skip


POISSON_RANGE = (0.0, 0.45)
"""Poisson ratios the many-body term is calibrated for (uniaxial stress, 2D and 3D)."""


def in_plane_target(
    youngs_modulus: float, poisson_ratio: float | None, plane: str, dim: int
) -> tuple[float, float | None]:
    """The ``(E, nu)`` a model of dimension ``dim`` is fitted to for a material and ``plane``.

    Checks ``poisson_ratio`` against :data:`POISSON_RANGE` (None: the
    arrangement's own ratio, plane stress only).  A 2D model of a slice of a
    long body (``plane = "strain"``) is fitted to ``E / (1 - nu^2)`` and
    ``nu / (1 - nu)``; plane stress and 3D keep ``(E, nu)``.
    """
    if plane not in ("stress", "strain"):
        raise ValueError(f"plane {plane!r} unknown; choose stress or strain")
    if poisson_ratio is None:
        if plane != "stress":
            raise ValueError("plane strain needs a poisson_ratio (the many-body term)")
        return youngs_modulus, None
    lo, hi = POISSON_RANGE
    if not (np.isfinite(poisson_ratio) and lo <= poisson_ratio <= hi):
        raise ValueError(f"poisson {poisson_ratio!r} must lie in {lo:g}..{hi:g}")
    if plane == "strain" and dim == 2:
        return youngs_modulus / (1.0 - poisson_ratio**2), poisson_ratio / (1.0 - poisson_ratio)
    return youngs_modulus, poisson_ratio


def with_volumetric(C: Array, kappa: float) -> Array:
    """``C`` plus the many-body term's ``kappa / dim^2 delta_ij delta_kl`` (MPa)."""
    dim = C.shape[0]
    eye = np.eye(dim)
    return C + kappa / dim**2 * np.einsum("ij,kl->ijkl", eye, eye)


def _many_body_fit(
    youngs_modulus: float, poisson_ratio: float, unit: ElasticConstants, dim: int
) -> tuple[float, float]:
    """``(K0, kappa)`` for ``E`` and ``nu`` from the pair lattice's Voigt constants (K0 = 1)."""
    from .many_body import volumetric_modulus

    c11, c12 = float(unit.voigt[0, 0]), float(unit.voigt[0, 1])
    return volumetric_modulus(youngs_modulus, poisson_ratio, c11, c12, dim)


# --------------------------------------------------------------------------------------
# Effective elasticity of any lattice and horizon (2D and 3D, anisotropic)
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class LatticeElasticity:
    """Homogenised linear elasticity of a lattice of pair springs.

    Attributes
    ----------
    tensor : ndarray, shape [dim, dim, dim, dim]
        Elasticity tensor ``C_ijkl`` (MPa).
    voigt : ndarray, shape [3, 3] (2D) or [6, 6] (3D)
        Voigt matrix of ``tensor`` (MPa).
    youngs_moduli : ndarray, shape [dim]
        Young's modulus for uniaxial stress along each axis (MPa; plane stress in 2D).
    poisson_ratios : ndarray, shape [dim]
        ``nu_a = -eps_{a+1} / eps_a`` under uniaxial stress along axis ``a`` (-).
    constrained_moduli : ndarray, shape [dim]
        ``C_aaaa`` (MPa): the modulus of a plane longitudinal wave along ``a``
        (``c_L = sqrt(C_aaaa / rho)``).
    shear_modulus : float
        ``C_xyxy`` (MPa).
    anisotropy : float
        Zener ratio ``2 C_66 / (C_11 - C_12)``; 1 for an isotropic lattice.
    """

    tensor: Array
    voigt: Array
    youngs_moduli: Array
    poisson_ratios: Array
    constrained_moduli: Array
    shear_modulus: float
    anisotropy: float

    @property
    def isotropic(self) -> bool:
        """Whether the tensor is isotropic (Zener ratio 1 to 1e-9)."""
        return bool(abs(self.anisotropy - 1.0) < 1e-9)


def lattice_elasticity(
    arrangement: str,
    spacing: float,
    horizon: float = 5.0,
    K0: float = 1.0,
    thickness: float = 1.0,
) -> LatticeElasticity:
    """Effective elasticity of ``arrangement`` with pair stiffness ``K0`` (N/mm).

    Central pair forces obey the Cauchy relations (``C_1122 = C_1212``), so the
    Poisson ratio depends on the lattice and horizon only: exactly 1/3 for the
    triangular lattice (isotropic, plane stress), 1/4 for an isotropic 3D
    assembly; the square, simple cubic and fcc lattices are cubic-anisotropic
    and their values along the axes are computed, not assumed.

    Parameters
    ----------
    arrangement : str
        Lattice name (see :data:`pldem.particles.ARRANGEMENTS`).
    spacing : float
        Nearest spacing (mm).
    horizon : float
        Horizon in mean radii (radius ``spacing / 2``).
    K0 : float
        Pair stiffness (N/mm); every modulus is proportional to it.
    thickness : float
        Plate thickness for 2D lattices (mm).
    """
    offsets = neighbour_offsets(arrangement, spacing, horizon)
    if offsets.shape[0] == 0:
        raise ValueError(f"horizon {horizon!r} mean radii contains no neighbour")
    C = elasticity_tensor(offsets, K0, site_volume(arrangement, spacing, thickness))
    dim = C.shape[0]
    per_axis = [elastic_constants(C, a) for a in range(dim)]
    return LatticeElasticity(
        tensor=C,
        voigt=voigt(C),
        youngs_moduli=np.array([e.youngs_modulus for e in per_axis]),
        poisson_ratios=np.array([e.poisson_ratio for e in per_axis]),
        constrained_moduli=np.array([e.constrained_modulus for e in per_axis]),
        shear_modulus=float(voigt(C)[-1, -1]),
        anisotropy=per_axis[0].anisotropy,
    )


# --------------------------------------------------------------------------------------
# Fracture energy
# --------------------------------------------------------------------------------------
#
# Derivation (documented in docs/verification.md and docs of fracture_energy_ratio).
# A bond of reference length L has R = L ec / (rho - 1), rho = s_d / R (Eq. 13).  It is
# removed when s reaches s_d; its energy then, Phi(s_d) - Phi(R), is what the run books
# as ``dissipated``.  With q = (R/s_d)^n = (n+1)/(2n+1):
#
#     w(L) = D [q^2 - 2 q + 1] = D (1 - q)^2 = K0 R^2 / (2 n^2) * n^2 / (2n+1)^2
#          = K0 L^2 ec^2 / (2 (2n+1)^2 (rho-1)^2)                              (N mm)
#
# (only the work of the cohesive law up to its peak: the softening branch beyond s_d is
# never travelled, because the breaking rule removes the bond there, and the granular
# contact law that takes over is inactive in tension).  A plane with unit normal N is
# crossed, per unit area, by |d.N| / V bonds of every offset d (V = volume per site, area
# x thickness in 2D), counting each bond once over the half of the offsets with d.N > 0:
#
#     G_c = (1 / (2 V)) sum_b |d_b . N| w(L_b)                                 (N/mm)
#
# It is the energy to separate two half-lattices, independent of where the plane lies
# between lattice planes, and of the thickness (K0 is proportional to it).  With ec fixed
# by f_t, G_c is proportional to the spacing: a lattice calibrated to f_t gets more
# brittle as it is refined (l_ch = E G_c / f_t^2 is a fixed number of spacings).


def bond_break_energy(length: ArrayLike, K0: float, critical_strain: float, n: float) -> Array:
    """Energy ``Phi(s_d) - Phi(R)`` (N mm) stored in a bond of length ``length`` [m] at breaking.

    Equals ``K0 R^2 / (2 (2n+1)^2)`` with ``R = L ec / (s_d/R - 1)``.
    """
    R = np.asarray(length, dtype=float) * critical_strain / (peak_ratio(n) - 1.0)
    return K0 * R**2 / (2.0 * (2.0 * n + 1.0) ** 2)


def fracture_energy_ratio(
    offsets: Array, volume: float, n: float, normal: ArrayLike | None = None
) -> float:
    """Return the dimensionless ``G_c / (K0 critical_strain^2)`` of a lattice.

    Parameters
    ----------
    offsets : ndarray, shape [k, dim]
        Neighbour offsets of a bulk site (mm), e.g. :func:`neighbour_offsets`.
    volume : float
        Volume per site (mm^3).
    n : float
        Exponent of Eq. 11.
    normal : array_like, shape [dim], optional
        Crack-plane normal, any length (default the y axis).

    Returns
    -------
    float
        ``G_c / (K0 ec^2)``: ``G_c`` in N/mm for ``K0`` in N/mm.
    """
    dim = offsets.shape[1]
    N = np.zeros(dim) if normal is None else np.asarray(normal, dtype=float)
    if normal is None:
        N[1] = 1.0
    N = N / np.linalg.norm(N)
    L = np.linalg.norm(offsets, axis=1)
    w = bond_break_energy(L, 1.0, 1.0, n)
    return float(np.sum(np.abs(offsets @ N) * w) / (2.0 * volume))


@dataclass(frozen=True)
class FractureProperties:
    """Fracture quantities implied by a calibrated lattice.

    Attributes
    ----------
    youngs_modulus : float
        E (MPa).
    tensile_strength : float
        f_t (MPa), uniaxial-stress strength of the uniform lattice.
    fracture_energy : float
        G_c (N/mm; 1 N/mm = 1000 J/m^2), energy to separate a unit area of lattice.
    toughness : float
        K_Ic = sqrt(E G_c) (MPa sqrt(mm)), plane stress.
    characteristic_length : float
        Hillerborg's l_ch = E G_c / f_t^2 (mm).
    spacing : float
        Lattice spacing (mm), for ``l_ch / spacing``.
    """

    youngs_modulus: float
    tensile_strength: float
    fracture_energy: float
    toughness: float
    characteristic_length: float
    spacing: float

    def as_dict(self) -> dict[str, float]:
        """Plain dict for printing and JSON output."""
        return dict(self.__dict__)


def _unit_normal(dim: int, axis: int) -> Array:
    N = np.zeros(dim)
    N[axis] = 1.0
    return N


def fracture_properties(
    cal: Calibration, thickness: float | None = None, axis: int | None = None
) -> FractureProperties:
    """G_c, K_Ic and l_ch implied by a :class:`Calibration`.

    Parameters
    ----------
    cal : Calibration
        From :func:`calibrate` or :func:`calibrate_fracture_energy`.
    thickness : float, optional
        The thickness (mm) the calibration was made with (``K0`` is proportional
        to it); default ``cal.thickness``.
    axis : int, optional
        Loading axis, as passed to :func:`calibrate`; the crack plane is normal
        to it.  It matters even for the isotropic triangular lattice: elasticity
        is isotropic there, the bond count across a plane is not.  Default ``cal.axis``.
    """
    thickness = cal.thickness if thickness is None else thickness
    axis = cal.axis if axis is None else axis
    if cal.method == "homogenisation":  # an irregular set: bonds cut per area of its samples
        from .homogenisation import irregular_fracture_ratio

        ratio = irregular_fracture_ratio(cal, thickness, axis)
    else:
        offsets = neighbour_offsets(cal.arrangement, cal.spacing, cal.horizon)
        volume = site_volume(cal.arrangement, cal.spacing, thickness)
        ratio = fracture_energy_ratio(offsets, volume, cal.n, _unit_normal(offsets.shape[1], axis))
    Gc = ratio * cal.K0 * cal.critical_strain**2 * work_ratio(cal.softening, cal.tail, cal.n)
    E, ft = cal.youngs_modulus, cal.tensile_strength
    return FractureProperties(
        youngs_modulus=float(E),
        tensile_strength=float(ft),
        fracture_energy=float(Gc),
        toughness=float(np.sqrt(E * Gc)),
        characteristic_length=float(E * Gc / ft**2),
        spacing=cal.spacing,
    )


def plane_traction(cal: Calibration, openings: ArrayLike, axis: int | None = None) -> Array:
    """Traction (MPa) across one lattice plane opened rigidly by ``openings`` (mm), [w].

    The macroscopic softening law a plane of bonds gives (docs/model.md section 4,
    "Which macroscopic law"): opening the plane normal to ``axis`` by ``w`` with
    the lattice on either side rigid stretches each crossing bond by ``w |p.N|``,
    so the traction is ``sum_b F_b(w |p_b.N|) |p_b.N| |d_b.N| / (2V)`` over the
    offsets ``d_b`` of a bulk site (each bond counted once), every bond on its
    envelope.  Its integral to complete separation is the calibrated ``G_f``.

    Parameters
    ----------
    cal : Calibration
        A lattice calibration (lattice sums), with or without softening.
    openings : array_like, shape [w]
        Openings ``w >= 0`` (mm).
    axis : int, optional
        Normal of the plane; default ``cal.axis``.
    """
    axis = cal.axis if axis is None else axis
    offsets = neighbour_offsets(cal.arrangement, cal.spacing, cal.horizon)
    volume = site_volume(cal.arrangement, cal.spacing, cal.thickness)
    normal = np.abs(offsets @ _unit_normal(offsets.shape[1], axis))  # |d.N| (mm)
    crossing = normal > 0.0
    L = np.linalg.norm(offsets[crossing], axis=1)
    cos = normal[crossing] / L
    R = L * cal.critical_strain / (peak_ratio(cal.n) - 1.0)
    w = np.asarray(openings, dtype=float).reshape(-1)
    stretch = w[:, None] * cos[None, :]  # [w, b] bond elongations s - R (mm)
    Rb = np.broadcast_to(R, stretch.shape)
    F, _, _ = cohesive_response(
        (Rb + stretch).ravel(), Rb.ravel(), cal.K0, cal.n, cal.softening, cal.tail,
        None, stretch.ravel(),
    )  # fmt: skip
    return F.reshape(stretch.shape) @ (cos * normal[crossing]) / (2.0 * volume)


def calibrate_fracture_energy(
    youngs_modulus: float,
    fracture_energy: float,
    arrangement: str,
    spacing: float,
    horizon: float = 5.0,
    n: float = 2.0,
    thickness: float = 1.0,
    axis: int = 0,
) -> Calibration:
    """Fit ``K0`` to ``E`` and the peak stretch to a fracture energy ``G_c`` (N/mm).

    ``G_c = ratio * K0 * ec^2`` (:func:`fracture_energy_ratio`, crack plane
    normal to ``axis``) gives the critical bond strain; the tensile strength it
    implies is then the lattice's uniaxial strength for that strain, and the
    returned :class:`Calibration` is exactly ``calibrate(E, f_t_implied, ...)``.

    Parameters
    ----------
    youngs_modulus : float
        Target Young's modulus (MPa).
    fracture_energy : float
        Target fracture energy G_c (N/mm).
    arrangement, spacing, horizon, n, thickness, axis
        As in :func:`calibrate`.
    """
    offsets, volume, K0 = _stiffness_fit(
        youngs_modulus,
        ("fracture_energy", fracture_energy),
        arrangement,
        spacing,
        horizon,
        thickness,
        axis,
    )
    g = fracture_energy_ratio(offsets, volume, n, _unit_normal(offsets.shape[1], axis))
    ec = float(np.sqrt(fracture_energy / (K0 * g)))
    if not ec < peak_ratio(n) - 1.0:
        raise ValueError(
            f"fracture_energy {fracture_energy!r} is too high for E {youngs_modulus!r} at "
            f"spacing {spacing!r}: bonds would need a peak strain {ec:.3g}"
        )
    _check_resolved(ec, "fracture_energy", fracture_energy, youngs_modulus)
    ft = uniaxial_strength_ratio(offsets, volume, n, axis) * K0 * ec
    return calibrate(youngs_modulus, ft, arrangement, spacing, horizon, n, thickness, axis)


# --------------------------------------------------------------------------------------
# Strength and fracture energy together: the softening branch
# --------------------------------------------------------------------------------------
#
# Derivation in docs/model.md (section 4, "Strength and fracture energy").  Every bond
# follows Eq. 11 to its peak and a softening branch of length tau R past it, the same in
# units of its own R for all bonds, so a bond of length L does W(L) = gamma(tau) w(L)
# work to s_f (w: work to s_d, pldem.pair_laws.work_ratio).  Separating the lattice
# across a plane then costs G = gamma(tau) g K0 ec^2, with g = fracture_energy_ratio.
# The strength is the peak of uniform uniaxial stress, f_t = P(tau) K0 ec
# (uniaxial_peak_ratio).  Eliminating ec:
#
#     G(tau) = g f_t^2 gamma(tau) / (K0 P(tau)^2) = G_f                                (*)
#
# At tau -> 0 the branch is a vertical drop: gamma = 1, P = the brittle ratio, and G is
# the brittle lattice's G_d, proportional to the spacing.  G(tau) grows without bound
# (gamma is linear in tau, P is bounded), so (*) has a root iff G_f > G_d: the spacing
# must be below a G_f / G_d.  The other bound is geometric: the pair list is built once
# in the reference state, so a bond must break before it has stretched by a sizeable
# fraction of its length (MAX_FINAL_STRAIN).

MAX_FINAL_STRAIN = 0.25
"""Largest bond strain at ``s_f`` a calibration accepts: pairs and contacts are found once
in the reference state (docs/model.md, small displacements)."""


def _softening_fit(
    ft: float, Gf: float, offsets: Array, volume: float, K0: float, n: float,
    softening: str, axis: int, volumetric: float = 0.0,
) -> tuple[float, float] | None:  # fmt: skip
    """Root ``(tau, ec)`` of (*) for the branch ``softening``; None when it has none.

    ``volumetric``: ``kappa / K0`` of the many-body term, which changes the
    strength ratio ``P`` but not ``g``: the term's energy is a function of the
    bond forces, zero at rest and again once the crossing bonds are at ``s_f``
    (docs/model.md, section 10), so it dissipates nothing across a crack.
    """
    g = fracture_energy_ratio(offsets, volume, n, _unit_normal(offsets.shape[1], axis))

    def tail_for(P: float) -> float:
        """The tail that satisfies (*) with the peak ratio held at ``P``."""
        return tail_for_work_ratio(softening, Gf * K0 * P**2 / (g * ft**2), n)

    # Fixed point tau = tail_for(P(tau)): P varies slowly with tau (a few % over the
    # whole range), so it converges in a few evaluations of P; brentq on (*) if not.
    P = uniaxial_strength_ratio(offsets, volume, n, axis, volumetric)
    tau = tail_for(P)
    for _ in range(30):
        if not 0.0 < tau < 1e7:
            return None
        P = uniaxial_peak_ratio(offsets, volume, n, softening, tau, axis, volumetric)
        new = tail_for(P)
        if abs(new - tau) <= 1e-10 * tau:
            return float(new), float(ft / (K0 * P))
        tau = new

    def excess(t: float) -> float:
        P = uniaxial_peak_ratio(offsets, volume, n, softening, t, axis, volumetric)
        return g * ft**2 * work_ratio(softening, t, n) / (K0 * P**2) - Gf

    lo, hi = 1e-6, 1.0
    if excess(lo) >= 0.0:
        return None
    while excess(hi) < 0.0:
        hi *= 2.0
        if hi > 1e7:
            return None
    tau = brentq(excess, lo, hi, xtol=1e-12, rtol=1e-10)
    P = uniaxial_peak_ratio(offsets, volume, n, softening, tau, axis, volumetric)
    return float(tau), float(ft / (K0 * P))


def too_brittle_message(Gf: float, G_d: float, ft: float, spacing: float, l_ch: float) -> str:
    """The refusal of a ``G_f`` below what bonds of strength ``ft`` store to their peak."""
    return (
        f"fracture_energy {Gf:g} is below the {G_d:.4g} N/mm that bonds of strength {ft:g} "
        f"store up to their peak at spacing {spacing:g} (l_ch = {l_ch:.4g}); use spacing < "
        f"{spacing * Gf / G_d:.4g}"
    )


def calibrate_softening(
    youngs_modulus: float,
    tensile_strength: float,
    fracture_energy: float,
    arrangement: str,
    spacing: float,
    horizon: float = 5.0,
    n: float = 2.0,
    thickness: float = 1.0,
    axis: int = 0,
    softening: str = "linear",
    check_final_strain: bool = True,
    poisson_ratio: float | None = None,
    plane: str = "stress",
) -> Calibration:
    """Fit ``K0`` to ``E``, the peak stretch to ``f_t`` and the softening branch to ``G_f``.

    The uniform lattice then fails at ``f_t`` (peak of uniaxial stress, with
    the softening branch) and breaking every bond across a unit area of a plane
    normal to ``axis`` dissipates ``G_f``, at any spacing the law can honour.
    With ``poisson_ratio`` the many-body term joins the pairs as in
    :func:`calibrate`; it changes the strength ratio, not the energy a crack
    costs (:func:`_softening_fit`).

    Parameters
    ----------
    youngs_modulus, tensile_strength : float
        E and f_t (MPa).
    fracture_energy : float
        G_f (N/mm).
    arrangement, spacing, horizon, n, thickness, axis
        As in :func:`calibrate`.
    softening : {"linear", "exponential", "lennard_jones", "bilinear", "bilinear_fib"}
        Shape of the branch past the peak (:data:`pldem.pair_laws.SOFTENING_SHAPES`).
    check_final_strain : bool
        Refuse bonds that would stretch past :data:`MAX_FINAL_STRAIN` before breaking.
    poisson_ratio, plane
        As in :func:`calibrate`.

    Raises
    ------
    ValueError
        One line naming the spacing that would work when ``(f_t, G_f, spacing)``
        cannot be honoured: ``G_f`` below what the bonds store up to the peak
        (spacing too coarse), beyond what Eq. 11 can carry (``"lennard_jones"``),
        or bonds that would stretch past ``MAX_FINAL_STRAIN`` (spacing too fine).
    """
    if softening not in SOFTENING_SHAPES[1:]:
        raise ValueError(f"softening must be one of {SOFTENING_SHAPES[1:]}, got {softening!r}")
    offsets, volume, K0 = _stiffness_fit(
        youngs_modulus,
        ("tensile_strength", tensile_strength),
        arrangement,
        spacing,
        horizon,
        thickness,
        axis,
    )
    if not (np.isfinite(fracture_energy) and fracture_energy > 0):
        raise ValueError(f"fracture_energy must be a positive number, got {fracture_energy!r}")
    brittle = calibrate(
        youngs_modulus, tensile_strength, arrangement, spacing, horizon, n, thickness, axis,
        poisson_ratio, plane,
    )  # fmt: skip
    G_d = fracture_properties(brittle, thickness, axis).fracture_energy
    l_ch = youngs_modulus * fracture_energy / tensile_strength**2
    unit = elastic_constants(elasticity_tensor(offsets, 1.0, volume), axis)
    kappa = brittle.volumetric_modulus
    K0, E_fit = brittle.K0, brittle.youngs_modulus  # the term's (and plane strain's) fit
    fit = _softening_fit(
        tensile_strength, fracture_energy, offsets, volume, K0, n, softening, axis, kappa / K0
    )
    if fit is None and fracture_energy <= G_d:
        raise ValueError(too_brittle_message(fracture_energy, G_d, tensile_strength, spacing, l_ch))
    if fit is None:  # lennard_jones: Eq. 11 to infinity is (2n+1)^2/n^2 times the peak work
        # the most it carries: the whole of Eq. 11, with the strength fitted to that law;
        # proportional to the spacing like G_d
        g = fracture_energy_ratio(offsets, volume, n, _unit_normal(offsets.shape[1], axis))
        P = uniaxial_peak_ratio(offsets, volume, n, softening, 1e9, axis, kappa / K0)
        G_max = g * tensile_strength**2 * work_ratio(softening, 1e9, n) / (K0 * P**2)
        raise ValueError(
            f"fracture_energy {fracture_energy:g} is beyond the {G_max:.4g} N/mm that Eq. 11 "
            f"carries to infinity at spacing {spacing:g} (l_ch = {l_ch:.4g}); use spacing > "
            f"{spacing * fracture_energy / G_max:.5g} or softening = 'linear'"
        )
    tau, ec = fit
    check_peak_strain(ec, tensile_strength, E_fit, n)
    cal = peak_calibration(
        K0, ec, n, E_fit, tensile_strength, arrangement, spacing, horizon, axis,
        thickness,
        poisson_ratio=brittle.poisson_ratio,
        constrained_modulus=brittle.constrained_modulus,
        anisotropy=unit.anisotropy,
        bonds_per_particle=int(offsets.shape[0]),
        softening=softening,
        tail=tau,
        volumetric_modulus=float(kappa),
    )  # fmt: skip
    if cal.final_strain > MAX_FINAL_STRAIN and check_final_strain:
        # the final strain grows about like 1 / spacing (G_d is proportional to the
        # spacing); two corrections of that estimate bring it within a per cent
        coarser = spacing * cal.final_strain / MAX_FINAL_STRAIN
        for _ in range(2):
            trial = calibrate_softening(
                youngs_modulus, tensile_strength, fracture_energy, arrangement, coarser,
                horizon, n, thickness, axis, softening, False, poisson_ratio, plane,
            )  # fmt: skip
            coarser *= trial.final_strain / MAX_FINAL_STRAIN
        raise ValueError(
            f"spacing {spacing:g} would make bonds stretch by {cal.final_strain:.3g} before "
            f"breaking (at most {MAX_FINAL_STRAIN:g}: pairs are found in the reference "
            f"state; l_ch = {l_ch:.4g}); use spacing > {coarser:.4g}"
        )
    return cal
