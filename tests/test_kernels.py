"""The compiled pair loops (pldem.kernels) equal their numpy references in pldem.assembly."""

import numpy as np
import pytest

from pldem import DirichletSet, LennardJonesLaw, build_model, find_pairs, lattice_box
from pldem import kernels as kn
from pldem.assembly import (
    TangentPattern,
    apply_blocks,
    apply_tangent,
    internal_force,
    pair_blocks,
    pair_response,
)
from pldem.pair_laws import lj_force, lj_stiffness

pytestmark = pytest.mark.skipif(not kn.HAVE_NUMBA, reason="numba missing (a dependency)")

CASES = [
    ("square", (6.0, 4.0), 2.0),
    ("triangular", (6.0, 4.0), 2.0),
    ("simple_cubic", (3.0, 2.0, 2.0), 2.0),
    ("square", (6.0, 4.0), 2.5),  # non-integer exponent: the log1p/expm1 branch
    ("square", (6.0, 4.0), 3.0),
]


def _state(arrangement, upper, n, seed=7):
    particles = lattice_box(arrangement, tuple(0.0 for _ in upper), upper, 1.0)
    law = LennardJonesLaw(K0=1000.0, n=n, critical_strain=0.05)
    pairs = find_pairs(particles, 5.0)
    x = particles.positions
    bottom = np.flatnonzero(x[:, 1] < 1e-9)
    top = np.flatnonzero(x[:, 1] > x[:, 1].max() - 1e-9)
    dim = particles.dim
    sets = [
        DirichletSet("bottom", bottom, tuple(range(dim)), (0.0,) * dim),
        DirichletSet("top", top, (1,), (0.01,)),
    ]
    model = build_model(particles, pairs, law, sets)
    rng = np.random.default_rng(seed)
    u = rng.normal(scale=0.03, size=x.shape)  # some bonds past the peak (strain 0.05)
    intact = pairs.bonded.copy()
    intact[rng.random(intact.size) < 0.2] = False  # broken ones: contact where compressed
    return model, u, intact


def _both(monkeypatch, fn):
    """``fn()`` with the compiled kernels and with the numpy reference."""
    monkeypatch.setattr(kn, "ENABLED", True)
    compiled = fn()
    monkeypatch.setattr(kn, "ENABLED", False)
    reference = fn()
    return compiled, reference


@pytest.mark.parametrize("arrangement, upper, n", CASES)
@pytest.mark.parametrize("clip", [True, False])
def test_pair_response_matches_numpy(monkeypatch, arrangement, upper, n, clip):
    model, u, intact = _state(arrangement, upper, n)
    got, ref = _both(monkeypatch, lambda: pair_response(model, u, intact, clip))
    assert np.any(ref.in_contact), "the contact law should be exercised"
    assert np.any(ref.K < 0) != clip, "past-peak bonds: K < 0 unless clipped"
    for name in ("F", "K", "s", "r", "p", "energy"):
        a, b = getattr(got, name), getattr(ref, name)
        scale = np.abs(b).max()
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-14 * scale, err_msg=name)
    np.testing.assert_array_equal(got.in_contact, ref.in_contact)


@pytest.mark.parametrize("arrangement, upper, n", CASES[:3])
def test_force_tangent_and_product_match_numpy(monkeypatch, arrangement, upper, n):
    model, u, intact = _state(arrangement, upper, n)
    resp = pair_response(model, u, intact, clip=False)
    pattern = TangentPattern(model)
    monkeypatch.setattr(kn, "ENABLED", True)
    f, f_ref = _both(monkeypatch, lambda: internal_force(model, resp))
    np.testing.assert_allclose(f, f_ref, rtol=0, atol=1e-13 * np.abs(f_ref).max())
    active = np.ones(model.layout.free.size, dtype=bool)
    active[:3] = False  # identity rows of a free fragment
    A = pattern.assemble_response(resp, active)
    B = pattern.assemble(pair_blocks(resp), active)
    # same operations in the same order: the compiled assembly is bit-identical
    np.testing.assert_array_equal(A.data, B.data)
    np.testing.assert_array_equal(A.indices, B.indices)
    # the pattern claims sorted rows in every column (no check pass): it must be true
    rows_step = np.diff(A.indices.astype(np.int64))
    starts = A.indptr[1:-1]
    assert np.all(np.delete(rows_step, starts[(starts > 0) & (starts < A.nnz)] - 1) > 0)
    # into a reused buffer (the Newton solver's): every slot is rewritten, none kept
    buffer = np.full(pattern.nnz, np.nan)
    C = pattern.assemble_response(resp, active, buffer)
    assert np.shares_memory(C.data, buffer)
    np.testing.assert_array_equal(C.data, B.data)
    v = np.random.default_rng(1).normal(size=model.n_dofs)
    w = apply_tangent(model, resp, v)
    w_ref = apply_blocks(model, pair_blocks(resp), v)
    np.testing.assert_allclose(w, w_ref, rtol=0, atol=1e-12 * np.abs(w_ref).max())


@pytest.mark.parametrize("n", [2.0, 2.5])
def test_law_keeps_precision_at_tiny_strain(n):
    """At a strain of 1e-11 the force is the linear K0 e to 1e-9, and agrees with the laws."""
    particles = lattice_box("square", (0.0, 0.0), (1.0, 1.0), 1.0)
    law = LennardJonesLaw(K0=1000.0, n=n, critical_strain=0.05)
    model = build_model(particles, find_pairs(particles, 2.5), law, [])  # nearest pairs
    e = 1e-11
    u = np.zeros((4, 2))
    x = particles.positions
    moved = np.flatnonzero((x[:, 0] > 0.5) & (x[:, 1] < 0.5))[0]
    u[moved, 0] = e
    k = np.flatnonzero((model.pairs.j == moved) & (x[model.pairs.i, 1] < 0.5))[0]
    resp = pair_response(model, u, model.pairs.bonded.copy(), clip=False)
    assert resp.F[k] == pytest.approx(law.K0 * e, rel=1e-9)
    R = model.constants.R[k]
    s = R + e
    assert resp.K[k] == pytest.approx(float(lj_stiffness(s, R, law.K0, n)), rel=1e-12)
    assert resp.F[k] == pytest.approx(float(lj_force(s, R, law.K0, n, e)), rel=1e-12)
