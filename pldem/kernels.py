"""Compiled pair loops: the hot passes of :mod:`pldem.assembly`, one sweep over the pairs each.

Contract
--------
Each kernel is the compiled twin of a numpy expression in :mod:`pldem.assembly`
(which stays the readable reference and the fallback) and returns the same
values; ``tests/test_kernels.py`` checks that they agree.  A numpy pass over
``m`` pairs streams every temporary through memory; at 1e5-1e6 particles the
Newton iteration is bound by that traffic, not by arithmetic, so one loop that
keeps a pair in registers is several times faster.

* :func:`pair_sweep` -- lengths ``r`` [m], elongations ``e`` [m], shifted
  distances ``s`` [m], unit vectors ``p`` [m, dim] and, for intact bonds, the
  Lennard-Jones force, stiffness and stored energy (Eqs. 11-13) with its
  softening branch (:func:`pldem.pair_laws.cohesive_response`), written into
  caller-owned arrays.
* :func:`scatter_force` -- ``f = dPhi/du`` [n, dim] from ``F p``.
* :func:`tangent_values` -- the CSC values of the free-free tangent straight
  from ``(F, K, r, p)``, through the slot maps of
  :class:`~pldem.assembly.TangentPattern` (no [m, dim, dim] block array).
* :func:`tangent_product` -- the matrix-free product of the full tangent.

Loops run in pair order and sum each node's contributions in increasing pair
index, as the numpy path does, so results do not depend on thread counts and
runs stay bit-identical.  numba compiles them on first use and caches the
machine code next to this file.  Without numba (or with ``PLDEM_KERNELS=numpy``)
:data:`ENABLED` is false and :mod:`pldem.assembly` uses its numpy passes.
"""

from __future__ import annotations

import math
import os

import numpy as np

# numba colours its compiler messages with colorama when that is installed, and
# colorama's exit handler then writes an escape sequence to stdout (seen under mpirun)
os.environ.setdefault("NUMBA_DISABLE_ERROR_MESSAGE_HIGHLIGHTING", "1")

try:  # numba is a dependency; a platform without a wheel keeps the numpy passes
    import numba

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - exercised only where numba cannot install
    numba = None  # type: ignore[assignment]
    HAVE_NUMBA = False

ENABLED = HAVE_NUMBA and os.environ.get("PLDEM_KERNELS", "numba").lower() != "numpy"


def _jit(fn):
    """``numba.njit`` with the on-disk cache; the plain function when numba is absent."""
    if not HAVE_NUMBA:
        return fn
    # error_model="numpy": x / 0 gives inf or nan (rejected by the line search), as in numpy
    return numba.njit(cache=True, nogil=True, error_model="numpy")(fn)


@_jit
def _envelope(xx, Rk, K0, n, xd, Fd, Wd, shape, tail):
    """Softening envelope past the peak (``xx >= xd``): force, stiffness, work from R.

    Twin of the ``envelope`` closure of :func:`pldem.pair_laws.cohesive_response`.
    """
    if shape == 1:  # linear to zero force at s_f
        y = xx - xd
        if y < tail:
            return Fd * (1.0 - y / tail), -Fd / (tail * Rk), Wd + Fd * Rk * (y - 0.5 * y * y / tail)
        return 0.0, 0.0, Wd + Fd * Rk * 0.5 * tail
    if shape == 3:  # exponential, shifted to zero force at s_f (EXPONENTIAL_DECAYS = 5)
        b = 5.0
        ell = tail / b
        floor = math.exp(-b)
        norm = 1.0 - floor
        y = min(xx - xd, tail)
        ex = math.exp(-y / ell)
        W = Wd + Fd * Rk * (ell * (1.0 - ex) - y * floor) / norm
        if xx - xd < tail:
            return Fd * (ex - floor) / norm, -Fd * ex / (ell * norm * Rk), W
        return 0.0, 0.0, W
    if shape == 4 or shape == 5:  # bilinear: Petersson's, fib Model Code 2010 (BILINEAR_KINKS)
        g1, r1 = (1.0 / 3.0, 2.0 / 9.0) if shape == 4 else (0.2, 0.2)
        y1 = r1 * tail
        y = min(xx - xd, tail)
        if y < y1:
            G = y - 0.5 * (1.0 - g1) * y * y / y1
            return Fd * (1.0 - (1.0 - g1) * y / y1), -Fd * (1.0 - g1) / (y1 * Rk), Wd + Fd * Rk * G
        z = y - y1
        G = 0.5 * (1.0 + g1) * y1 + g1 * z - 0.5 * g1 * z * z / (tail - y1)
        if xx - xd < tail:
            F = Fd * g1 * (tail - y) / (tail - y1)
            return F, -Fd * g1 / ((tail - y1) * Rk), Wd + Fd * Rk * G
        return 0.0, 0.0, Wd + Fd * Rk * G
    # Eq. 11 itself (shape 2)
    sk = Rk * (1.0 + xx)
    q = (Rk / sk) ** n
    w = 1.0 - q
    D = K0 * Rk * Rk / (2.0 * n * n)
    cf = (2.0 * n) * D / sk
    return cf * q * w, cf / sk * q * ((2.0 * n + 1.0) * q - (n + 1.0)), D * w * w


@_jit
def _soften(x, Rk, e_max, K0, n, shape, tail, F_lj, K_lj, W_lj):
    """Force, stiffness and energy of a softening bond (twin of ``cohesive_response``)."""
    xd = ((2.0 * n + 1.0) / (n + 1.0)) ** (1.0 / n) - 1.0
    qd = (n + 1.0) / (2.0 * n + 1.0)
    Fd = qd * (1.0 - qd) / (n * (1.0 + xd)) * K0 * Rk
    Wd = K0 * Rk * Rk / (2.0 * (2.0 * n + 1.0) ** 2)
    kap = max(e_max / Rk, xd)
    if x >= kap * (1.0 - 1e-10):  # loading along the envelope (LOADING_TOLERANCE)
        F_env, K_env, W_env = _envelope(x, Rk, K0, n, xd, Fd, Wd, shape, tail)
        F_kap, _, W_kap = _envelope(kap, Rk, K0, n, xd, Fd, Wd, shape, tail)
        keep = F_kap * xd / (Fd * kap)
        W_e_kap = Wd + 0.5 * Fd * Rk * (kap * kap - xd * xd) / xd
        return F_env, K_env, keep * W_e_kap + W_env - W_kap
    if x <= 0.0:  # compression: Eq. 11, undamaged
        return F_lj, K_lj, W_lj
    F_kap, _, _ = _envelope(kap, Rk, K0, n, xd, Fd, Wd, shape, tail)
    keep = F_kap * xd / (Fd * kap)
    if x > xd:  # the secant continuation of the elastic law
        return (keep * (Fd * x / xd), keep * (Fd / (xd * Rk)),
                keep * (Wd + 0.5 * Fd * Rk * (x * x - xd * xd) / xd))  # fmt: skip
    return keep * F_lj, keep * K_lj, keep * W_lj


@_jit
def pair_sweep(u, i, j, d0, L, r0, contact_s, contact_gap, R, intact, K0, n, n_int, clip,
               shape, tail, e_max, r, e, s, p, F, K, energy):  # fmt: skip
    """Geometry of every pair and the cohesive law of the intact ones, in one loop.

    Parameters
    ----------
    u : ndarray, shape [n, dim]
        Displacements (mm).
    i, j : ndarray of int, shape [m]
    d0 : ndarray, shape [m, dim]
        Reference offsets ``X_j - X_i`` (mm).
    L, r0, contact_s, contact_gap, R : ndarray, shape [m]
        Reference lengths, hard cores of the bonds, contact distances ``s_c`` and
        reference gaps ``g0`` of the contact law, and well distances ``R`` (mm):
        ``s = e + (L - r0)`` for intact bonds, ``s = s_c + (e + g0)`` for the others.
    intact : ndarray of bool, shape [m]
    K0, n : float
        Law parameters (N/mm, exponent).
    n_int : int
        ``n`` when it is a positive integer (rational evaluation), else 0.
    clip : bool
        Replace ``K`` by ``max(K, 0)`` (the paper's tangent).
    shape : int
        Softening branch, ``pldem.pair_laws.SHAPE_CODES`` (0: Eq. 11 everywhere).
    tail : float
        ``(s_f - s_d) / R`` of the softening branch.
    e_max : ndarray, shape [m]
        Largest elongation ``s - R`` of each bond at a converged state (mm);
        zeros for reversible bonds.
    r, e, s, F, K, energy : ndarray, shape [m]; p : ndarray, shape [m, dim]
        Outputs (mm, mm, mm, N, N/mm, N mm); ``F, K, energy`` are 0 off intact bonds.
    """
    m, dim = d0.shape
    for k in range(m):
        a, b = i[k], j[k]
        rr = 0.0
        dot = 0.0
        for c in range(dim):
            du = u[b, c] - u[a, c]
            dc = d0[k, c] + du
            rr += dc * dc
            dot += (d0[k, c] + dc) * du
            p[k, c] = dc
        rr = math.sqrt(rr)
        # r - L as (d0 + d).du / (r + L): full precision at tiny strains
        ek = dot / (rr + L[k])
        r[k] = rr
        e[k] = ek
        for c in range(dim):
            p[k, c] /= rr
        if not intact[k]:
            s[k] = contact_s[k] + (ek + contact_gap[k])
            F[k] = 0.0
            K[k] = 0.0
            energy[k] = 0.0
            continue
        sk = ek + (L[k] - r0[k])
        s[k] = sk
        Rk = R[k]
        x = ek / Rk  # s = R (1 + x) for a bond: the elongation is s - R exactly
        if n_int > 0:
            # q = (R/s)^n = (1+x)^-n and 1 - q = x sum_{l<n} (1+x)^l / (1+x)^n: no cancellation
            y = 1.0 + x
            yn = 1.0
            geo = 0.0
            for _ in range(n_int):
                geo += yn
                yn *= y
            q = 1.0 / yn
            w = x * geo * q
        else:
            t = -n * math.log1p(x)
            q = math.exp(t)
            w = -math.expm1(t)
        D = K0 * Rk * Rk / (2.0 * n * n)
        cf = (2.0 * n) * D / sk
        fk = cf * q * w
        kk = cf / sk * q * ((2.0 * n + 1.0) * q - (n + 1.0))
        wk = D * w * w
        if shape != 0:
            fk, kk, wk = _soften(x, Rk, e_max[k], K0, n, shape, tail, fk, kk, wk)
        F[k] = fk
        K[k] = max(kk, 0.0) if clip else kk
        energy[k] = wk


@_jit
def scatter_force(i, j, F, p, n):
    """Internal force ``f`` [n, dim] (N): ``+F p`` on ``j``, ``-F p`` on ``i`` of each pair."""
    m, dim = p.shape
    f = np.zeros((n, dim))
    for k in range(m):
        Fk = F[k]
        if Fk == 0.0:
            continue
        for c in range(dim):
            t = Fk * p[k, c]
            f[j[k], c] += t
            f[i[k], c] -= t
    return f


@_jit
def tangent_values(i, j, F, K, r, p, slot_ij, slot_ji, slot_diag, data):
    """CSC values of the free-free tangent from the pair blocks ``K p p^T + F/r (I - p p^T)``.

    ``slot_ij[k, a, b]`` is the slot of (row ``(i_k, a)``, column ``(j_k, b)``),
    ``slot_ji`` the transposed position and ``slot_diag[v, a, b]`` node ``v``'s
    diagonal block; -1 marks a prescribed DOF.  Off-diagonal slots take
    ``-k_e`` (each belongs to exactly one pair), diagonal ones sum ``k_e`` over
    the node's pairs.  Every slot of the pattern is written, so ``data`` [nnz]
    needs no initialisation: a reused buffer saves the page faults of a fresh
    array, which cost as much as the loop itself.
    """
    m, dim = p.shape
    for v in range(slot_diag.shape[0]):
        for a in range(dim):
            for b in range(dim):
                t = slot_diag[v, a, b]
                if t >= 0:
                    data[t] = 0.0
    for k in range(m):
        g = F[k] / r[k]
        kg = K[k] - g
        a_node, b_node = i[k], j[k]
        for a in range(dim):
            for b in range(dim):
                v = kg * (p[k, a] * p[k, b])
                if a == b:
                    v += g
                t = slot_ij[k, a, b]
                if t >= 0:
                    data[t] = -v
                t = slot_ji[k, a, b]
                if t >= 0:
                    data[t] = -v
                t = slot_diag[a_node, a, b]
                if t >= 0:
                    data[t] += v
                t = slot_diag[b_node, a, b]
                if t >= 0:
                    data[t] += v


@_jit
def tangent_product(i, j, F, K, r, p, v):
    """Full tangent times ``v`` [n, dim] without forming it; returns [n, dim]."""
    m, dim = p.shape
    out = np.zeros(v.shape)
    t = np.empty(dim)
    for k in range(m):
        a_node, b_node = i[k], j[k]
        g = F[k] / r[k]
        kg = K[k] - g
        proj = 0.0
        for c in range(dim):
            proj += p[k, c] * (v[b_node, c] - v[a_node, c])
        for c in range(dim):
            t[c] = kg * p[k, c] * proj + g * (v[b_node, c] - v[a_node, c])
            out[b_node, c] += t[c]
            out[a_node, c] -= t[c]
    return out


def integer_exponent(n: float) -> int:
    """``n`` as an int when it is a small positive integer (the rational path), else 0."""
    return int(n) if float(n).is_integer() and 1 <= n <= 16 else 0
