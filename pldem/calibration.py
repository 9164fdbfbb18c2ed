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

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq, root

from .pair_laws import lj_force, lj_peak_force, peak_ratio
from .particles import lattice_offsets

Array = NDArray[np.float64]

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
    kmax = int(np.ceil(reach / (spacing * 0.5))) + 2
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


def _virial_stress(strain: Array, offsets: Array, K0: float, volume: float, ec: float, n: float):
    """Stress ``[dim, dim]`` (MPa) of the LJ lattice under affine small ``strain``."""
    L = np.linalg.norm(offsets, axis=1)
    p = offsets / L[:, None]
    stretch = np.einsum("bi,ij,bj->b", p, strain, p)  # bond strain
    R = L * ec / (peak_ratio(n) - 1.0)
    F = lj_force(R + L * stretch, R, K0, n)
    return np.einsum("b,b,bi,bj->ij", F, L, p, p) / (2.0 * volume), stretch


def uniaxial_strength_ratio(offsets: Array, volume: float, n: float, axis: int = 0) -> float:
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
            sig, _ = _virial_stress(e, offsets, K0, volume, ec, n)
            return sig[lateral, lateral]

        sol = root(lateral_stress, -0.3 * eps_axial * np.ones(len(lateral)), tol=1e-14)
        e = np.zeros((dim, dim))
        e[axis, axis] = eps_axial
        e[lateral, lateral] = sol.x
        return _virial_stress(e, offsets, K0, volume, ec, n)

    def excess(eps_axial: float) -> float:
        return float(state(eps_axial)[1].max() / ec - 1.0)

    eps_peak = brentq(excess, 0.2 * ec, 1.0 * ec * (1 + 1e-9), xtol=1e-16 * ec, rtol=1e-13)
    sig, _ = state(eps_peak)
    return float(sig[axis, axis] / (K0 * ec))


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

    def as_dict(self) -> dict[str, float | int | str]:
        """Plain dict for printing and JSON/TOML output."""
        return dict(self.__dict__)


def calibrate(
    youngs_modulus: float,
    tensile_strength: float,
    arrangement: str,
    spacing: float,
    horizon: float = 5.0,
    n: float = 2.0,
    thickness: float = 1.0,
    axis: int = 0,
) -> Calibration:
    """Fit ``K0`` to ``E`` and the peak stretch to ``f_t`` for a lattice and horizon.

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
    """
    for name, value in (
        ("youngs_modulus", youngs_modulus),
        ("tensile_strength", tensile_strength),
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
    unit = elastic_constants(elasticity_tensor(offsets, 1.0, volume), axis)
    if not np.isfinite(unit.youngs_modulus) or unit.youngs_modulus <= 0:
        raise ValueError(
            f"horizon {horizon!r} mean radii gives a lattice without stiffness; increase it"
        )
    K0 = youngs_modulus / unit.youngs_modulus
    ratio = uniaxial_strength_ratio(offsets, volume, n, axis)
    ec = tensile_strength / (K0 * ratio)
    if not ec < peak_ratio(n) - 1.0:
        raise ValueError(
            f"tensile_strength {tensile_strength!r} is too high for E {youngs_modulus!r}: "
            f"bonds would need a peak strain {ec:.3g}"
        )
    R_nn = spacing * ec / (peak_ratio(n) - 1.0)
    return Calibration(
        K0=float(K0),
        critical_strain=float(ec),
        n=float(n),
        youngs_modulus=float(youngs_modulus),
        poisson_ratio=unit.poisson_ratio,
        constrained_modulus=unit.constrained_modulus * K0,
        anisotropy=unit.anisotropy,
        tensile_strength=float(tensile_strength),
        peak_force_nearest=float(lj_peak_force(R_nn, K0, n)),
        bonds_per_particle=int(offsets.shape[0]),
        arrangement=arrangement,
        spacing=float(spacing),
        horizon=float(horizon),
    )
