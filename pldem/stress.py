"""Per-particle (virial) stress.

Contract
--------
:func:`particle_stress` returns ``sigma`` [n, dim, dim] (MPa, tension
positive): each pair force ``F`` along ``p`` at length ``r`` contributes
``F r p p^T / 2`` to both of its particles, divided by the particle volume
``V_i`` (area x thickness in 2D).  For a uniform bulk strain it equals the
homogenised stress of :mod:`pldem.calibration`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .assembly import PairResponse
from .model import Model

Array = NDArray[np.float64]


def particle_stress(model: Model, resp: PairResponse) -> Array:
    """Virial stress of every particle, shape [n, dim, dim] (MPa)."""
    n, dim = model.particles.count, model.dim
    w = 0.5 * resp.F * resp.r
    out = np.zeros((n, dim, dim))
    for a in range(dim):  # dim^2 <= 9 vectorised bincounts
        for b in range(a, dim):
            v = w * resp.p[:, a] * resp.p[:, b]
            s = np.bincount(model.pairs.i, v, n) + np.bincount(model.pairs.j, v, n)
            out[:, a, b] = out[:, b, a] = s
    return out / model.particles.volumes[:, None, None]


def voigt_components(sigma: Array) -> dict[str, Array]:
    """Named components (``xx, yy, xy`` in 2D; six in 3D) of ``sigma`` [n, dim, dim]."""
    names = {2: ["xx", "yy", "xy"], 3: ["xx", "yy", "zz", "yz", "xz", "xy"]}[sigma.shape[1]]
    axis = {"x": 0, "y": 1, "z": 2}
    return {k: sigma[:, axis[k[0]], axis[k[1]]] for k in names}
