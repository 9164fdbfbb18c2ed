"""Regression against the linear-elastic plate: uniaxial tension with roller supports.

A plate W x H pulled by delta carries P = E W delta / H per unit thickness and
contracts laterally with the lattice's Poisson ratio.  Particles near free
surfaces have fewer neighbours, so the discrete plate is slightly softer; that
error is a boundary layer of a few spacings and must shrink with refinement.
"""

import numpy as np
import pytest
from _builders import E, tension_plate

from pldem import LoadHistoryRunner


def _measure(arrangement, spacing):
    model, cal, delta = tension_plate(arrangement, 10.0, 20.0, spacing, strain=1e-6)
    runner = LoadHistoryRunner(model, [1.0], "cholmod")
    hist = runner.run()
    x, y = model.particles.positions.T
    H = y.max()
    width = 10.0 + spacing if arrangement == "square" else x.max() - x.min() + spacing / 2
    P_exact = E * width * delta / H
    # bulk strains from a linear fit of u over the central region
    u = runner.state.u
    c = (np.abs(x - 5.0) < 2.5) & (np.abs(y - 10.0) < 5.0)
    A = np.c_[x[c], y[c], np.ones(c.sum())]
    exx = np.linalg.lstsq(A, u[c, 0], rcond=None)[0][0]
    eyy = np.linalg.lstsq(A, u[c, 1], rcond=None)[0][1]
    return hist[-1].reaction / P_exact, -exx / eyy, cal.poisson_ratio


@pytest.mark.parametrize("arrangement", ["square", "triangular"])
def test_reaction_converges_to_e_w_delta_over_h(arrangement):
    errors = []
    for spacing in (1.0, 0.5, 0.25):
        ratio, nu, nu_lattice = _measure(arrangement, spacing)
        errors.append(abs(ratio - 1.0))
        assert nu == pytest.approx(nu_lattice, rel=0.02)
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < 0.05
    # first-order boundary layer: halving the spacing roughly halves the error
    assert errors[1] / errors[2] == pytest.approx(2.0, rel=0.25)


def test_lattice_poisson_ratio():
    _, nu, nu_lattice = _measure("triangular", 0.25)
    assert nu_lattice == pytest.approx(1.0 / 3.0, rel=1e-12)
    assert nu == pytest.approx(nu_lattice, rel=0.01)
