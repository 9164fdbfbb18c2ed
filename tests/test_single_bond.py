"""A single bond and a chain: force peaks at F_max at s_d and the bond breaks there."""

import numpy as np
import pytest

from pldem import (
    DirichletSet,
    FractureOptions,
    LennardJonesLaw,
    LoadHistoryRunner,
    Particles,
    build_model,
    find_pairs,
)
from pldem.pair_laws import lj_peak_force, peak_ratio


def _chain(n_particles, spacing=1.0, stretch_to=2.0):
    x = np.c_[np.arange(n_particles) * spacing, np.zeros(n_particles)]
    particles = Particles(x, spacing / 2, spacing**2, "custom", spacing)
    law = LennardJonesLaw(K0=100.0, n=2.0, critical_strain=1e-3)
    pairs = find_pairs(particles, horizon=2.5)  # nearest neighbours only (2.5 r = 1.25 a)
    end = n_particles - 1
    total = stretch_to * law.critical_strain * spacing * (n_particles - 1)
    sets = [
        DirichletSet("left", [0], (0, 1), (0.0, 0.0)),
        DirichletSet("right", [end], (0, 1), (total, 0.0)),
    ]
    if n_particles > 2:
        sets.append(DirichletSet("y", np.arange(1, end), (1,), (0.0,)))
    return build_model(particles, pairs, law, sets), law


@pytest.mark.parametrize("n_particles", [2, 5])
def test_chain_peaks_at_fmax_and_breaks_past_sd(n_particles):
    model, law = _chain(n_particles)
    R = law.well_distance(1.0)
    fmax = float(lj_peak_force(R, law.K0, law.n))
    runner = LoadHistoryRunner(
        model, np.linspace(0, 1, 401)[1:], "splu", fracture=FractureOptions()
    )
    hist = runner.run()
    assert not runner.stopped_reason
    F = np.array([h.reaction for h in hist])
    k = int(np.argmax(F))
    assert F[k] == pytest.approx(fmax, rel=1e-4)  # 400 steps resolve the flat peak
    # the bond breaks in the step right after its stretch passes s_d
    s_peak = peak_ratio(law.n) * R
    broke = next(i for i, h in enumerate(hist) if h.broken_bonds)
    strain_at_break = hist[broke].displacement / (n_particles - 1)
    strain_before = hist[broke - 1].displacement / (n_particles - 1)
    e_d = s_peak - R  # breaking strain; a step landing exactly on it may go either way
    assert strain_before <= e_d * (1 + 1e-9) and strain_at_break >= e_d * (1 - 1e-9)
    assert hist[-1].reaction == pytest.approx(0.0, abs=1e-12)
    # a uniform chain's links tie, so the batch takes them together; nothing breaks later
    assert hist[-1].broken_bonds == hist[broke].broken_bonds >= 1
    assert all(r.stretch_ratio > 1.0 and r.step == hist[broke].step for r in runner.removals)
