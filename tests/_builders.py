"""Small model builders shared by the core tests (not part of the package API)."""

from __future__ import annotations

import numpy as np

from pldem import (
    DirichletSet,
    LennardJonesLaw,
    build_model,
    calibrate,
    find_pairs,
    lattice_box,
)

E, FT = 2.0e4, 5.0


def tension_plate(
    arrangement: str = "square",
    width: float = 10.0,
    height: float = 20.0,
    spacing: float = 1.0,
    strain: float = 1e-6,
    cracks: list | None = None,
    rollers: bool = True,
    horizon: float = 5.0,
):
    """Plate pulled in y: bottom edge y = 0 (rollers + one x pin) or clamped, top edge moved.

    Returns (model, calibration, prescribed top displacement in mm).
    """
    particles = lattice_box(arrangement, (0.0, 0.0), (width, height), spacing)
    cal = calibrate(E, FT, arrangement, spacing, horizon, axis=1)
    law = LennardJonesLaw(cal.K0, cal.n, cal.critical_strain)
    pairs = find_pairs(particles, horizon, cracks)
    x, y = particles.positions.T
    bottom = np.flatnonzero(y < 1e-9)
    top = np.flatnonzero(y > y.max() - 1e-9)
    delta = strain * y.max()
    if rollers:
        pin = bottom[np.argmin(x[bottom])]
        sets = [
            DirichletSet("bottom", bottom, (1,), (0.0,)),
            DirichletSet("pin", [pin], (0,), (0.0,)),
            DirichletSet("top", top, (1,), (delta,)),
        ]
    else:
        sets = [
            DirichletSet("bottom", bottom, (0, 1), (0.0, 0.0)),
            DirichletSet("top", top, (0, 1), (0.0, delta)),
        ]
    return build_model(particles, pairs, law, sets), cal, delta
