"""Lattice bias (issue 18): a Mode I crack at 30 degrees to x under remote tension normal to it.

A 40 x 40 mm plate (spacing 1 mm, E = 2e4 MPa, f_t = 5 MPa, horizon 5, n = 2, brittle
law) with a central pre-crack of 8 spacings at 30 degrees; every particle within 2
spacings of the boundary is moved by ``u = lambda eps0 (n . (x - c)) n`` (n the crack
normal, c the plate centre), the interior is free; event stepping, fracture on, until
both tips have grown at least 10 spacings.  The crack direction is the principal
direction of the midpoints of the bonds broken beyond the pre-crack tips, within 10
spacings of them.

Measured (this code, spacing 1 mm, perturbed_square disorder 0.3, poisson_disc):

=====================  ========  ========  =============================
particles              tip +     tip -     both tips (whole new crack)
=====================  ========  ========  =============================
square lattice         26.4      26.4      28.0
perturbed, seed 1      26.5      30.1      29.4
perturbed, seed 2      37.3      46.1      37.4
perturbed, seed 3      17.3      41.7      31.0
Poisson disc, seed 1   27.9      21.5      27.1
Poisson disc, seed 2   25.9      23.9      27.2
Poisson disc, seed 3   27.1      47.1      30.3
=====================  ========  ========  =============================

On the Poisson-disc set (no lattice behind it) the whole new crack keeps its direction
within 5 degrees on each of three seeds (27.1, 27.2, 30.3), the issue's target; per tip it
does not (21.5 to 27.9 degrees, and 47.1 at one tip of seed 3, which kinks).

On the perturbed square lattice the target (each seed within 5 degrees of 30) is NOT
reached.  The square lattice turns its crack towards the lattice axis x by about 3.6
degrees per tip (a systematic, symmetric bias), while on the perturbed lattice the crack
wanders by up to 16 degrees at one tip and 7.4 degrees over the whole crack (seed 2), at
random in sign.  Averaged
over the three seeds the whole-crack direction is 32.6 degrees: no systematic bias, but
a scatter larger than the target.  The bounds below are what was measured, with margin.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from _builders import tension_supports

from pldem.case import build_setup, parse_case
from pldem.constraints import DirichletSet
from pldem.loading import LoadHistoryRunner, SteppingOptions
from pldem.model import build_model

SIZE = 40.0  # mm, plate side (40 spacings)
ANGLE = 30.0  # degrees, crack to the x axis
HALF = 4.0  # mm, half-length of the central pre-crack (8 spacings)
GROWTH = 10.0  # mm, growth measured beyond each tip (10 spacings)
BAND = 2.0  # mm, boundary band of prescribed particles
EPS0 = 1e-3  # remote normal strain at load factor 1 (the crack grows near 0.2)
SEEDS = (1, 2, 3)

CENTRE = np.array([SIZE / 2, SIZE / 2])
TANGENT = np.array([math.cos(math.radians(ANGLE)), math.sin(math.radians(ANGLE))])
NORMAL = np.array([-TANGENT[1], TANGENT[0]])


def case_text(arrangement: str, seed: int) -> str:
    a, b = CENTRE - HALF * TANGENT, CENTRE + HALF * TANGENT
    irregular = {"square": "", "poisson_disc": f"seed = {seed}\n"}.get(
        arrangement, f"seed = {seed}\ndisorder = 0.3\n"
    )
    # The supports only make the case valid (and set the calibration axis, y); the
    # model is rebuilt below with the remote-tension boundary band.
    return f"""
[material]
E = 2.0e4
tensile_strength = 5.0

[particles]
arrangement = "{arrangement}"
spacing = 1.0
{irregular}
[geometry]
width = {SIZE}
height = {SIZE}

[[geometry.cracks]]
start = [{float(a[0])!r}, {float(a[1])!r}]
end = [{float(b[0])!r}, {float(b[1])!r}]

[potential]
n = 2
horizon = 5.0
{tension_supports(0.1)}
[loading]
steps = 20
mode = "event"
"""


def broken_midpoints(model, runner) -> np.ndarray:
    """Midpoints of the removed bonds, relative to the plate centre [k, 2]."""
    bonds = np.array([r.bond for r in runner.removals], dtype=np.int64)
    x = model.particles.positions
    return 0.5 * (x[model.pairs.i[bonds]] + x[model.pairs.j[bonds]]) - CENTRE


def growth(points: np.ndarray) -> tuple[float, float]:
    """How far the crack reaches beyond the + and - tips (mm, along the pre-crack)."""
    t = points @ TANGENT
    if t.size == 0:
        return 0.0, 0.0
    return max(0.0, t.max() - HALF), max(0.0, -t.min() - HALF)


def direction(points: np.ndarray) -> float:
    """Principal direction of a point cloud, degrees in [0, 180)."""
    q = points - points.mean(axis=0)
    d = np.linalg.eigh(q.T @ q)[1][:, -1]
    return math.degrees(math.atan2(d[1], d[0])) % 180.0


def crack_angles(arrangement: str, seed: int) -> dict[str, float]:
    """Grow the crack until both tips have advanced GROWTH; its directions (degrees)."""
    setup = build_setup(parse_case(case_text(arrangement, seed)))
    m = setup.model
    x = m.particles.positions
    lo, hi = x.min(axis=0), x.max(axis=0)
    band = np.flatnonzero(np.any((x < lo + BAND) | (x > hi - BAND), axis=1))
    u = EPS0 * ((x[band] - CENTRE) @ NORMAL)[:, None] * NORMAL[None, :]
    constraints = [
        DirichletSet(f"b{k}", np.array([p]), (0, 1), (float(u[k, 0]), float(u[k, 1])))
        for k, p in enumerate(band)
    ]
    model = build_model(
        m.particles,
        m.pairs,
        m.law,
        constraints,
        volumetric_modulus=setup.calibration.volumetric_modulus,
    )
    runner = LoadHistoryRunner(
        model, np.linspace(0.0, 1.0, 21)[1:], stepping=SteppingOptions(mode="event")
    )
    for record, _ in runner.steps():
        if record.broken_bonds and min(growth(broken_midpoints(model, runner))) >= GROWTH:
            break
    assert not runner.stopped_reason, runner.stopped_reason
    p = broken_midpoints(model, runner)
    reach = growth(p)
    assert min(reach) >= GROWTH, reach  # both tips grew 10 spacings
    t = p @ TANGENT
    out = {}
    for name, sign in (("tip+", 1.0), ("tip-", -1.0)):
        tip = sign * HALF * TANGENT
        near = (sign * t > HALF) & (np.linalg.norm(p - tip, axis=1) <= GROWTH)
        out[name] = direction(p[near])
    beyond = (np.abs(t) > HALF) & (np.abs(t) <= HALF + GROWTH)
    out["both"] = direction(p[beyond])
    return out


@pytest.fixture(scope="module")
def angles():
    """Crack directions of the square lattice, three perturbed_square and three
    poisson_disc seeds (keys ``seed`` and ``("poisson_disc", seed)``)."""
    result: dict = {"square": crack_angles("square", 0)}
    for seed in SEEDS:
        result[seed] = crack_angles("perturbed_square", seed)
        result["poisson_disc", seed] = crack_angles("poisson_disc", seed)
    print({k: {n: round(a, 2) for n, a in v.items()} for k, v in result.items()})
    return result


@pytest.mark.slow
def test_square_lattice_turns_the_crack_towards_its_axis(angles):
    """Measured 26.4 degrees at both tips (symmetric), 28.0 over the whole crack."""
    sq = angles["square"]
    assert sq["tip+"] == pytest.approx(sq["tip-"], abs=0.5)  # point symmetry
    for name in ("tip+", "tip-"):
        assert 24.0 < sq[name] < 29.0  # turned towards x by 1 to 6 degrees (measured 3.6)


@pytest.mark.slow
def test_perturbed_lattice_has_no_systematic_bias(angles):
    """The 5-degree target holds for the seed mean, not for each seed (see module doc).

    Measured whole-crack directions 29.4, 37.4, 31.0 (mean 32.6); per tip 17.3 to 46.1.
    """
    whole = [angles[s]["both"] for s in SEEDS]
    assert abs(np.mean(whole) - ANGLE) < 5.0  # measured 2.6
    for s in SEEDS:
        assert abs(angles[s]["both"] - ANGLE) < 10.0  # measured at most 7.4 (seed 2)
        for name in ("tip+", "tip-"):
            assert abs(angles[s][name] - ANGLE) < 20.0  # measured at most 16.1 (seed 2)


@pytest.mark.slow
def test_poisson_disc_keeps_the_crack_direction_on_every_seed(angles):
    """The issue's target, over the whole new crack: within 5 degrees of 30 on each of three
    seeds of the Poisson-disc set (measured 27.1, 27.2, 30.3).  Per tip it is not reached
    (measured 21.5 to 47.1: one tip of seed 3 kinks)."""
    for s in SEEDS:
        assert abs(angles["poisson_disc", s]["both"] - ANGLE) < 5.0, s
