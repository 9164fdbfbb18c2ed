"""The many-body term of Eq. 8: a volumetric energy per particle that frees Poisson's ratio.

Central pair forces obey the Cauchy relation (the paper, before Eq. 8): a lattice
of pair springs has the Poisson ratio of its geometry (0.328 for the square
lattice with horizon 5, 1/3 triangular, 1/4 in 3D).  Eq. 8 adds
``sum_i U(n_i)`` to the pair energy; here

* the local quantity is a dilatation of particle ``i``'s neighbourhood: a
  stiffness-weighted mean over its *intact* bonds ``b`` of the bond strain
  measured by the bond's own force, ``phi_b = F_b / (K0 L_b)`` (equal to the
  strain ``(r_b - L_b) / L_b`` while the bond is linear), with the weights
  ``L_b^2`` of the pair springs and a normaliser fixed at rest::

      n_i = S_i / W_i,   S_i = sum_b L_b F_b / K0,   W_i = sum_{b of i at rest} L_b^2;

  under a uniform strain ``eps`` of a lattice whose bond stars have square or
  cubic symmetry ``sum_b L_b^2 p_b p_b^T = W_i I / dim``, so ``n_i = tr(eps) / dim``
  and the term leaves the shear modulus alone.  Measuring the strain by the
  force makes the term follow the bond's nonlinearity: at the peak force
  (``s_d``, Eq. 13) a bond stops stiffening ``n_i`` as it stops carrying more
  force, so the material's peak stays at the bonds' peak (with the plain strain
  instead, ``kappa < 0`` put the peak of uniaxial tension at 0.4 ``s_d`` for
  ``nu = 0``);
* the embedding function is quadratic, ``U_i = 1/2 kappa V_i n_i^2`` (``kappa``
  in MPa, ``V_i`` the particle volume): in the linear range it adds
  ``kappa / dim^2`` to Lame's ``lambda``.  ``kappa < 0`` lowers Poisson's ratio,
  ``kappa > 0`` raises it; by Cauchy-Schwarz the linearised energy stays
  positive for ``kappa > -dim^2 K_pair`` (the term can remove at most the pair
  springs' own dilatational stiffness), which covers 0 <= nu <= 0.45.

``n_i`` depends on bond lengths only, so its forces act along the bonds: bond
``b = (i, j)`` carries the extra tension
``F_b^mb = (L_b K_b / K0) (g_i + g_j)`` with ``g_i = kappa V_i S_i / W_i^2`` in the bulk, and a
crack face (broken bonds) stays traction-free.  A broken bond leaves the sum
(``W_i`` does not change): the energy of the term drops at the break like the
pair energy does, and the load loop books the drop as released energy.
Contact-only pairs never enter.  Defined for the brittle bond law (Eq. 11 up
to ``s_d``); bonds with a softening branch and damage are refused.

The exact tangent is the pair blocks with the total bond force (geometric part
``F / r (I - p p^T)``) and the axial stiffness ``K_b + (L_b K'_b / K0)(g_i + g_j)``,
plus ``G^T diag(kappa V / W^2) G`` with the rows ``G_i = dS_i/du``, which couples
the neighbours of a neighbour.  :func:`volumetric_product` applies that part
matrix-free; the linear systems precondition it with the factor of the pair
tangent (``docs/model.md``, section 10).

Arrays: ``i, j`` [m] pair ends, ``length`` [m] rest lengths ``L`` (mm),
``F, K, dK`` [m] the pair law's force (N), exact stiffness (N/mm) and its
derivative (N/mm^2) on intact bonds (zero elsewhere), ``p`` [m, dim] unit
vectors, ``v`` [n * dim].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

Array = NDArray[np.float64]
IndexArray = NDArray[np.int64]


@dataclass(frozen=True)
class VolumetricTerm:
    """Constants of the volumetric many-body term (reference state).

    Attributes
    ----------
    modulus : float
        ``kappa`` (MPa): the energy density is ``1/2 kappa n^2``.
    stiffness : ndarray, shape [n]
        ``kappa V_i / (W_i max(W_i, W_ref))`` per particle (N/mm^3):
        ``U_i = 1/2 stiffness_i S_i^2``.  In the bulk (``W_i >= W_ref``) that is
        ``1/2 kappa V_i n_i^2``; a particle with part of its neighbourhood missing
        (a face, an edge, a crack tip) has a term weakened in proportion
        (``W_i / W_ref``), so that the bound on a negative ``kappa`` holds there
        too (a corner's full-strength term made the 3D tangent indefinite at
        ``nu = 0``).
    normaliser : ndarray, shape [n]
        ``W_i = sum L_b^2`` over the bonds of ``i`` at rest (mm^2); 1 for a
        particle without bonds (its ``n_i`` is then 0).
    share : ndarray, shape [n]
        ``1 / (pairs of i)`` (0 without pairs): the part of ``U_i`` booked on each
        of its pairs, so that pair energies still sum to the total.
    """

    modulus: float
    stiffness: Array
    normaliser: Array
    share: Array


def build_volumetric(
    volumes: Array,
    i: NDArray[np.int64],
    j: NDArray[np.int64],
    length: Array,
    bonded: NDArray[np.bool_],
    modulus: float,
    reference_weight: float | None = None,
) -> VolumetricTerm:
    """The term for particles of ``volumes`` [n] (mm^3) and pairs ``i, j, length`` [m].

    ``bonded`` [m] marks the pairs that are bonds at rest (contact-only pairs
    do not count in ``W_i``); ``modulus`` is ``kappa`` (MPa);
    ``reference_weight`` is the bulk ``W_ref`` (mm^2; default the largest
    ``W_i``, the bulk value of a lattice).  An irregular set passes the mean
    ``W_i`` of its calibration samples (:mod:`pldem.homogenisation`): its bulk
    ``W_i`` scatter, and the largest of them grows with the body.
    """
    n = volumes.shape[0]
    w = np.where(bonded, length**2, 0.0)
    W_raw = np.bincount(i, w, n) + np.bincount(j, w, n)
    W: Array = np.where(W_raw > 0.0, W_raw, 1.0).astype(float)
    count = np.bincount(i, minlength=n) + np.bincount(j, minlength=n)
    share: Array = np.where(count > 0, 1.0 / np.maximum(count, 1), 0.0).astype(float)
    W_ref = float(W.max()) if reference_weight is None else float(reference_weight)
    stiffness = modulus * volumes / (W * np.maximum(W, W_ref))
    return VolumetricTerm(float(modulus), stiffness, W, share)


def restrict_volumetric(
    term: VolumetricTerm, particles: NDArray[np.int64], complete: NDArray[np.bool_]
) -> VolumetricTerm:
    """The term of a part of the body: the local particles ``particles`` [k] (global ids).

    ``W_i``, the energy shares and the stiffness come from the whole body's
    ``term`` (a local pair table misses bonds of its outer particles).
    ``complete`` [k] marks the particles whose bonds are all local: the others
    get zero stiffness, so their (incomplete) ``S_i`` puts no ``g_i`` on a bond
    and no energy in a pair (``pldem.parallel.decomposition``: the second ghost
    ring of a distributed run).
    """
    stiffness = np.where(complete, term.stiffness[particles], 0.0)
    return VolumetricTerm(
        term.modulus, stiffness, term.normaliser[particles], term.share[particles]
    )


def measured_force(
    elongation: Array, K0: float, F: Array, K: Array, dK: Array
) -> tuple[Array, Array, Array]:
    """The bond force the term measures ``S_i`` by, with its first two derivatives [m].

    In tension the bond's own force ``F`` (so that the term follows the pair law
    to its peak); in compression the linear ``K0 * elongation`` (mm, N/mm): the
    pair law stiffens there without bound (Eq. 11), and a term measured by it
    grew as ``K^2`` against the pairs' ``K``, which made the tangent of a
    negative ``kappa`` indefinite where a broken plate's pieces press on each
    other.  Both branches agree to first order at rest (``K(L) = K0``).
    """
    tension = elongation >= 0.0
    return (
        np.where(tension, F, K0 * elongation),
        np.where(tension, K, K0),
        np.where(tension, dK, 0.0),
    )


def volumetric_response(
    term: VolumetricTerm,
    i: NDArray[np.int64],
    j: NDArray[np.int64],
    length: Array,
    K0: float,
    F: Array,
    K: Array,
    dK: Array,
) -> tuple[Array, Array, Array, Array]:
    """The term's extra tension, axial stiffness, energy and ``G`` weights per pair.

    Returns ``F_mb`` [m] (N), ``K_mb`` [m] (N/mm), ``energy`` [m] (N mm: the
    energy ``1/2 kappa V_i n_i^2`` of each particle split evenly over its pairs)
    and ``weight`` [m] (mm) ``= L K / K0``, the entries of ``G``.  Pairs with
    zero ``F, K, dK`` (broken, contact-only) get zeros.
    """
    n = term.stiffness.shape[0]
    t = length * F / K0
    S = np.bincount(i, t, n) + np.bincount(j, t, n)
    g = term.stiffness * S  # dU_i/dS_i (N/mm)
    gij = g[i] + g[j]
    weight = length * K / K0
    U = 0.5 * term.stiffness * S**2
    energy = U[i] * term.share[i] + U[j] * term.share[j]
    return weight * gij, length * dK / K0 * gij, energy, weight


def volumetric_product(
    term: VolumetricTerm, i: IndexArray, j: IndexArray, weight: Array, p: Array, v: Array
) -> Array:
    """``G^T diag(stiffness) G v`` [n * dim]: the part of the tangent beyond the pair blocks.

    ``G`` [n, n * dim] has the rows ``dS_i/du = sum_b weight_b p_b^T (e_j - e_i)``.
    """
    n = term.stiffness.shape[0]
    dim = p.shape[1]
    vv = v.reshape(n, dim)
    t = weight * np.einsum("md,md->m", p, vv[j] - vv[i])
    y = term.stiffness * (np.bincount(i, t, n) + np.bincount(j, t, n))
    fp = (weight * (y[i] + y[j]))[:, None] * p
    out = np.zeros((n, dim))
    for d in range(dim):  # dim <= 3 passes, each vectorised over pairs
        out[:, d] = np.bincount(j, fp[:, d], n) - np.bincount(i, fp[:, d], n)
    return out.ravel()


def dilatation_jacobian(
    n: int, i: NDArray[np.int64], j: NDArray[np.int64], weight: Array, p: Array
) -> sp.csr_matrix:
    """``G = dS/du`` [n, n * dim] as a sparse matrix: rows ``weight_b p_b^T (e_j - e_i)``.

    The matrix behind :func:`volumetric_product` (``G^T diag(stiffness) G``),
    for the assembled tangent of the direct fallback; ``weight`` [m] (mm) are
    ``L K / K0`` (zero on broken and contact-only pairs).
    """
    dim = p.shape[1]
    wp = weight[:, None] * p  # [m, dim]: dS_i/du_j = +wp, dS_i/du_i = -wp (and S_j alike)
    rows = np.concatenate([np.repeat(i, 2 * dim), np.repeat(j, 2 * dim)])
    cols_b = np.concatenate(
        [j[:, None] * dim + np.arange(dim), i[:, None] * dim + np.arange(dim)], 1
    )
    vals_b = np.concatenate([wp, -wp], axis=1)
    cols = np.concatenate([cols_b.ravel(), cols_b.ravel()])
    vals = np.concatenate([vals_b.ravel(), vals_b.ravel()])
    return sp.csr_matrix((vals, (rows, cols)), shape=(n, n * dim))


def lame_increment(modulus: float, dim: int) -> float:
    """What the term adds to Lame's ``lambda`` of a symmetric lattice (MPa)."""
    return modulus / dim**2


def volumetric_modulus(
    youngs_modulus: float, poisson_ratio: float, c11: float, c12: float, dim: int
) -> tuple[float, float]:
    """``(K0, kappa)`` that give ``E`` (MPa) and ``nu`` with pair Voigt constants per unit ``K0``.

    ``c11, c12`` (MPa per N/mm) are the pair lattice's ``C_11``, ``C_12`` for
    ``K0 = 1``.  The term adds ``a = kappa / dim^2`` to both; with ``A = C_11``
    of the sum, uniaxial stress gives in 2D ``E = A (1 - nu^2)``, ``nu = C_12/C_11``
    and in 3D ``E = A (1 + nu)(1 - 2 nu)/(1 - nu)``, ``nu = C_12/(C_11 + C_12)``;
    in both ``K0 (c11 - c12) = E / (1 + nu)`` (the shear is the pairs' alone).
    """
    E, nu = float(youngs_modulus), float(poisson_ratio)
    if dim == 2:
        A = E / (1.0 - nu**2)
    else:
        A = E * (1.0 - nu) / ((1.0 + nu) * (1.0 - 2.0 * nu))
    K0 = E / ((1.0 + nu) * (c11 - c12))
    a = A - K0 * c11
    return K0, a * dim**2
