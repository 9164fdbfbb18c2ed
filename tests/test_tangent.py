"""The assembled sparse tangent equals finite differences of the internal force (2D and 3D)."""

import numpy as np
import pytest

from pldem import LennardJonesLaw, build_model, find_pairs, lattice_box
from pldem.assembly import TangentPattern, internal_force, pair_blocks, pair_response


def _random_state(arrangement, upper, spacing, seed):
    particles = lattice_box(arrangement, tuple(0.0 for _ in upper), upper, spacing)
    law = LennardJonesLaw(K0=1000.0, n=2.0, critical_strain=0.05)
    pairs = find_pairs(particles, 5.0)
    model = build_model(particles, pairs, law, [])
    rng = np.random.default_rng(seed)
    # displacements of a few percent of the bond strain range: bonds in tension and compression
    u = rng.normal(scale=0.01 * spacing, size=particles.positions.shape)
    intact = pairs.bonded.copy()
    intact[rng.random(intact.size) < 0.2] = False  # some broken: contact law where compressed
    return model, u, intact


@pytest.mark.parametrize(
    "arrangement, upper",
    [
        ("square", (4.0, 3.0)),
        ("triangular", (4.0, 3.0)),
        ("simple_cubic", (2.0, 2.0, 2.0)),
        ("fcc", (2.0, 2.0, 2.0)),
    ],
)
def test_tangent_matches_finite_differences(arrangement, upper):
    model, u, intact = _random_state(arrangement, upper, 1.0, seed=3)
    resp = pair_response(model, u, intact, clip=False)
    assert np.any(resp.in_contact), "test should exercise the contact law"
    A = TangentPattern(model).assemble(pair_blocks(resp)).toarray()
    n = model.n_dofs
    h = 1e-7
    fd = np.empty((n, n))
    for k in range(n):  # small system: a dense FD Jacobian column by column
        e = np.zeros(n)
        e[k] = h
        fp = internal_force(model, pair_response(model, u + e.reshape(u.shape), intact))
        fm = internal_force(model, pair_response(model, u - e.reshape(u.shape), intact))
        fd[:, k] = (fp - fm) / (2 * h)
    err = np.linalg.norm(A - fd) / np.linalg.norm(fd)
    assert err < 1e-6
    np.testing.assert_allclose(A, A.T, atol=1e-10 * np.abs(A).max())


def test_residual_is_gradient_of_energy():
    model, u, intact = _random_state("triangular", (4.0, 3.0), 1.0, seed=5)
    f = internal_force(model, pair_response(model, u, intact))
    rng = np.random.default_rng(0)
    v = rng.normal(size=u.shape)
    h = 1e-7
    ep = pair_response(model, u + h * v, intact).energy.sum()
    em = pair_response(model, u - h * v, intact).energy.sum()
    assert (ep - em) / (2 * h) == pytest.approx(f @ v.ravel(), rel=1e-6)


def test_rigid_motion_gives_no_force():
    model, u, intact = _random_state("square", (4.0, 3.0), 1.0, seed=7)
    X = model.particles.positions
    th = 0.3
    Q = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    moved = X @ Q.T + np.array([2.0, -1.0]) - X
    f0 = internal_force(model, pair_response(model, np.zeros_like(X), model.pairs.bonded))
    f1 = internal_force(model, pair_response(model, moved, model.pairs.bonded))
    assert np.abs(f0).max() < 1e-9 and np.abs(f1).max() < 1e-8
