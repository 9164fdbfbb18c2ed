"""3D verification: a uniaxial bar and a thin plate against the lattice values and 2D.

Built through the case format (``geometry.dim = 3``), so the 3D supports, faces,
corners and the calibration along the loading axis are exercised as well.
Strains are 1e-6, 250 times below the strain at the tensile strength: the
response is linear to ~1e-6 relative.
"""

from __future__ import annotations

import numpy as np
import pytest
from _builders import supports_3d

from pldem.assembly import pair_response
from pldem.calibration import lattice_elasticity
from pldem.case import Setup, build_setup, parse_case
from pldem.loading import LoadHistoryRunner
from pldem.stress import particle_stress

STRAIN = 1e-6
E = 2.0e4

COMMON = """
[material]
E = 2.0e4
tensile_strength = 5.0
thickness = {thickness}

[particles]
arrangement = "{arrangement}"
spacing = 1.0

[loading]
steps = 1

[fracture]
enabled = false
"""


def case_3d(arrangement: str, upper: tuple[float, float, float]) -> str:
    return (
        COMMON.format(thickness=1.0, arrangement=arrangement)
        + f"\n[geometry]\ndim = 3\nlower = [0.0, 0.0, 0.0]\nupper = {list(upper)}\n"
        + supports_3d(STRAIN * upper[1])
    )


def case_2d(width: float, height: float, thickness: float) -> str:
    return (
        COMMON.format(thickness=thickness, arrangement="square")
        + f"\n[geometry]\nlower = [0.0, 0.0]\nupper = [{width}, {height}]\n"
        + '\n[[supports]]\nname = "rollers"\nregion = "bottom"\nfixed = ["y"]\n'
        + '\n[[supports]]\nname = "pin"\nregion = "bottom_left"\nfixed = ["x", "y"]\n'
        + '\n[[supports]]\nname = "top"\nregion = "top"\n'
        + f"displacement = {{ y = {STRAIN * height} }}\n"
    )


def solve(text: str) -> tuple[Setup, LoadHistoryRunner]:
    setup = build_setup(parse_case(text))
    runner = setup.make_runner()
    records = runner.run()
    assert len(records) == 1, runner.stopped_reason
    return setup, runner


@pytest.mark.parametrize(
    ("arrangement", "upper"),
    [("simple_cubic", (10.0, 20.0, 10.0)), ("fcc", (8.0, 16.0, 8.0))],
)
def test_uniaxial_bar_gives_the_lattice_young_and_poisson_in_the_bulk(arrangement, upper):
    """Bulk strain (linear fit of u) and virial stress give E, nu within 2% of the lattice's.

    Measured (spacing 1, horizon 5): simple cubic E -0.6%, nu -0.4%; fcc E -0.4%,
    nu -0.9%.  The bulk is every particle farther than the horizon (2.5 spacings)
    from every face, so no particle of it has lost a bond to a surface.
    """
    setup, runner = solve(case_3d(arrangement, upper))
    model = setup.model
    assert model.dim == 3 and setup.loaded_component == 1
    x, u = model.particles.positions, runner.state.u
    lo, hi = x.min(axis=0), x.max(axis=0)
    reach = 2.5 * model.particles.spacing * (1 + 1e-9)
    bulk = np.all((x > lo + reach) & (x < hi - reach), axis=1)
    assert bulk.sum() > 50
    eps = np.array([np.polyfit(x[bulk, d], u[bulk, d], 1)[0] for d in range(3)])
    sigma = particle_stress(model, pair_response(model, u, runner.state.intact))[bulk].mean(0)
    lattice = lattice_elasticity(arrangement, 1.0, 5.0, setup.calibration.K0)
    E_bulk = sigma[1, 1] / eps[1]
    nu_bulk = -0.5 * (eps[0] + eps[2]) / eps[1]
    assert lattice.youngs_moduli[1] == pytest.approx(E, rel=1e-9)  # calibrated along y
    assert E_bulk == pytest.approx(lattice.youngs_moduli[1], rel=0.02)
    assert nu_bulk == pytest.approx(lattice.poisson_ratios[1], rel=0.02)
    # lateral contraction is free (rollers): the lateral bulk stresses are ~0
    assert abs(sigma[0, 0]) < 0.01 * sigma[1, 1] and abs(sigma[2, 2]) < 0.01 * sigma[1, 1]
    # cubic symmetry: x and z contract alike
    assert eps[0] == pytest.approx(eps[2], rel=0.02)


def _top_reaction_by_layer(setup: Setup, runner: LoadHistoryRunner) -> np.ndarray:
    """y reaction of the top face summed per z layer, shape [layers] (N)."""
    _, f = runner._forces(runner.state)
    f = np.asarray(f).reshape(-1, 3)
    top = next(c for c in setup.model.constraints if c.name == "top").indices
    z = setup.model.particles.positions[top, 2]
    return np.bincount(np.rint(z / setup.model.particles.spacing).astype(int), f[top, 1])


def test_thin_plate_2d_and_3d_agree_per_unit_thickness():
    """2D square-lattice plate (plane stress) vs 3D simple-cubic plates, rollers, strain 1e-6.

    Per unit thickness (2D: reaction / t; 3D: per particle layer of thickness a = 1 mm):

    * the interior layers of a 3D plate carry what the 2D plate carries within 3%
      (measured +2.7% for the middle of 5 layers, -0.5% for its neighbours);
    * each of the two surface layers carries about 1/3 less (-33%): a surface
      particle has lost half its out-of-plane neighbours.  So the whole 3D plate
      is softer by ~0.65 layers' worth, a deficit proportional to 1/n_z (measured
      -21%, -16%, -11% for 3, 4, 6 layers): a few-particle-thick 3D plate cannot
      match the 2D plate to a few percent overall, and no tolerance on the raw
      totals below ~20% (3 layers) would be honest;
    * removing that surface term by extrapolating in 1/n_z from 4 and 6 layers
      gives the 2D value within 2% (measured +0.2%).
    """
    W, H = 20.0, 40.0
    _, runner2 = solve(case_2d(W, H, thickness=1.0))
    f2 = runner2.reactions(runner2.state)["top"][1]  # N per mm of thickness
    assert f2 == pytest.approx(E * STRAIN * (W + 1.0), rel=0.1)  # in-plane edges softer

    setup5, runner5 = solve(case_3d("simple_cubic", (W, H, 4.0)))
    per_layer = _top_reaction_by_layer(setup5, runner5)
    assert per_layer.size == 5
    np.testing.assert_allclose(per_layer[1:4], f2, rtol=0.03)
    assert per_layer[0] == pytest.approx(per_layer[-1], rel=1e-6)  # symmetric in z
    assert 0.55 < per_layer[0] / f2 < 0.8  # the softer surface layers

    totals = {}
    for layers in (4, 6):
        setup, runner = solve(case_3d("simple_cubic", (W, H, layers - 1.0)))
        totals[layers] = _top_reaction_by_layer(setup, runner).sum() / layers
    deficit = {n: 1.0 - totals[n] / f2 for n in totals}
    assert 0.1 < deficit[4] < 0.25 and 0.05 < deficit[6] < 0.17
    # a surface effect: deficit x n_z is about the same for both thicknesses
    assert deficit[4] * 4 == pytest.approx(deficit[6] * 6, rel=0.1)
    a, b = 4.0, 6.0  # totals = F_inf + c / n  ->  F_inf from two thicknesses
    f_inf = (b * totals[6] - a * totals[4]) / (b - a)
    assert f_inf == pytest.approx(f2, rel=0.02)
