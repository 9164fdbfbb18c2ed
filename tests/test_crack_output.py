"""Crack output (pldem.crack, docs/output.md "Crack output"): length, tip and G from broken bonds.

A straight crack cut through a square or triangular lattice measures its length and its tip
within half a spacing of the true ones (measured: 0.46 and 0.47 spacings at worst); a
softening strip pulled apart has the ligament's length and G = dissipated / crack area close
to the calibrated G_f (measured: 19.999 mm of 20, G = 1.004 G_f).
"""

from __future__ import annotations

import numpy as np
import pytest

from pldem import (
    DirichletSet,
    LennardJonesLaw,
    LoadHistoryRunner,
    build_model,
    find_pairs,
    lattice_box,
)
from pldem.calibration import calibrate_softening
from pldem.crack import crack_columns
from pldem.geometry import crosses_any


def _lattice_model(arrangement: str, spacing: float = 1.0):
    particles = lattice_box(arrangement, (0.0, 0.0), (30.0, 20.0), spacing)
    law = LennardJonesLaw(1.0, 2.0, 1e-3)
    return build_model(particles, find_pairs(particles, 5.0), law, [])


def _cut(model, start, end):
    """Pair indices of the bonds crossing the segment start-end, nearest the start first."""
    x, p = model.particles.positions, model.pairs
    seg = np.array([start, end], dtype=float)
    crossing = np.flatnonzero(crosses_any(x[p.i], x[p.j], [seg]))
    mid = 0.5 * (x[p.i[crossing]] + x[p.j[crossing]])
    direction = (seg[1] - seg[0]) / np.linalg.norm(seg[1] - seg[0])
    return crossing[np.argsort((mid - seg[0]) @ direction, kind="stable")]


@pytest.mark.parametrize("arrangement", ["square", "triangular"])
@pytest.mark.parametrize("length", [3.3, 10.0, 17.6])
@pytest.mark.parametrize("angle", [0.0, 30.0])
def test_straight_crack_length_and_tip_within_half_a_spacing(arrangement, length, angle):
    model = _lattice_model(arrangement)
    h = model.particles.spacing
    start = np.array([6.1, 9.73])
    direction = np.array([np.cos(np.radians(angle)), np.sin(np.radians(angle))])
    end = start + length * direction
    cols = crack_columns(model, _cut(model, start, end), dissipated=2.0)
    assert abs(cols["crack_length"] - length) <= 0.5 * h, cols
    tip = np.array([cols["crack_tip_x"], cols["crack_tip_y"]])
    assert np.linalg.norm(tip - end) <= 0.5 * h, (tip, end)
    assert cols["crack_area"] == pytest.approx(cols["crack_length"] * model.particles.thickness)
    assert cols["energy_release_rate"] == pytest.approx(2.0 / cols["crack_area"])


def test_crack_grown_the_other_way_has_its_tip_at_the_far_end():
    model = _lattice_model("square")
    start, end = np.array([24.1, 9.5]), np.array([12.3, 9.5])
    cols = crack_columns(model, _cut(model, start, end), dissipated=1.0)
    assert abs(cols["crack_length"] - 11.8) <= 0.5
    assert abs(cols["crack_tip_x"] - 12.3) <= 0.5 and abs(cols["crack_tip_y"] - 9.5) <= 0.5


def test_no_broken_bond_is_no_crack():
    model = _lattice_model("square")
    cols = crack_columns(model, np.zeros(0, dtype=np.int64), dissipated=0.0)
    assert cols == {
        "crack_length": 0.0,
        "crack_area": 0.0,
        "crack_tip_x": 0.0,
        "crack_tip_y": 0.0,
        "energy_release_rate": 0.0,
    }


def _notched_strip(spacing=1.0, W=40.0, lig=20.0, rows=6, Gf=0.0125):
    """A double-edge-notched softening strip (tests/test_softening.py's ``_dent``)."""
    grip = 2.5 * spacing
    H = 2 * grip + (rows + 1) * spacing
    particles = lattice_box("square", (0.0, 0.0), (W, H), spacing)
    y_c = (round(0.5 * H / spacing) - 0.5) * spacing
    c1 = 0.5 * (W - lig) + 0.1 * spacing
    cracks = [np.array([[-1.0, y_c], [c1, y_c]]), np.array([[c1 + lig, y_c], [W + 1.0, y_c]])]
    cal = calibrate_softening(2.0e4, 5.0, Gf, "square", spacing, 5.0, 2.0, 1.0, 1, "exponential")
    law = LennardJonesLaw(cal.K0, cal.n, cal.critical_strain, 3.0, cal.softening, cal.tail)
    x, y = particles.positions.T
    bottom = np.flatnonzero(y < grip * (1 + 1e-9))
    top = np.flatnonzero(y > H - grip * (1 + 1e-9))
    sets = [
        DirichletSet("bottom", bottom, (1,), (0.0,)),
        DirichletSet("pin", [bottom[np.argmin(x[bottom])]], (0,), (0.0,)),
        DirichletSet("top", top, (1,), (1.0,)),
    ]
    model = build_model(particles, find_pairs(particles, 5.0, cracks), law, sets)
    return model, cal, (c1, c1 + lig, y_c)


def test_softening_strip_gives_g_close_to_gf_and_the_ligament_length():
    """Pulled apart, the strip's crack spans the 20 mm ligament (within half a spacing) and
    G = dissipated / crack area comes within 3 % of G_f (the dissipation itself is within
    2 % of G_f x ligament, tests/test_softening.py)."""
    model, cal, (x0, x1, y_c) = _notched_strip()
    final = 4.0 * cal.final_strain * 2.5 * model.particles.spacing
    runner = LoadHistoryRunner(model, np.linspace(0, final, 151)[1:], "cholmod")
    hist = runner.run()
    assert not runner.stopped_reason
    bonds = np.array([r.bond for r in runner.removals], dtype=np.int64)
    cols = crack_columns(model, bonds, hist[-1].dissipated)
    assert abs(cols["crack_length"] - (x1 - x0)) <= 0.5 * model.particles.spacing, cols
    assert abs(cols["crack_tip_y"] - y_c) <= 0.5 * model.particles.spacing
    assert cols["energy_release_rate"] == pytest.approx(0.0125, rel=0.03)


@pytest.mark.parametrize(("a", "b"), [(6.0, 5.0), (8.3, 3.4)])
def test_planar_3d_crack_area_within_half_a_spacing_of_each_side(a, b):
    """A rectangular a x b crack cut through a simple cubic lattice (spacing 1): the area
    within (a + b) h / 2 of a b (measured: 32.3 for 30, 29.9 for 28.2)."""
    particles = lattice_box("simple_cubic", (0.0, 0.0, 0.0), (12.0, 12.0, 12.0), 1.0)
    law = LennardJonesLaw(1.0, 2.0, 1e-3)
    model = build_model(particles, find_pairs(particles, 5.0), law, [])
    z = 5.73
    poly = np.array([[3.1, 3.1, z], [3.1 + a, 3.1, z], [3.1 + a, 3.1 + b, z], [3.1, 3.1 + b, z]])
    x, p = particles.positions, model.pairs
    cut = np.flatnonzero(crosses_any(x[p.i], x[p.j], [poly]))
    cols = crack_columns(model, cut, dissipated=1.0)
    assert abs(cols["crack_area"] - a * b) <= 0.5 * (a + b), cols
    assert abs(cols["crack_tip_z"] - z) <= 0.5
