"""Newton: quadratic convergence, consistent predictor, line search, bad tangents."""

import numpy as np
import pytest
from _builders import tension_plate

from pldem import EquilibriumSolver, NewtonOptions, initial_state


def test_quadratic_convergence_on_a_nonlinear_step():
    # one big step to ~70% of the bonds' peak strain: strongly nonlinear (LJ softening)
    model, cal, _ = tension_plate("triangular", 8.0, 8.0, 1.0, strain=1.0)
    lam = 0.7 * cal.critical_strain / 1.0
    solver = EquilibriumSolver(
        model, "cholmod", NewtonOptions(rtol=1e-13, utol=1e-13, forcing="exact")
    )
    rep = solver.solve(initial_state(model), lam)
    assert rep.converged, rep.reason
    r = np.array(rep.residuals)
    r = r[r > 1e-13]  # above round-off
    assert r.size >= 3
    orders = np.log(r[2:] / r[1:-1]) / np.log(r[1:-1] / r[:-2])
    assert orders.max() > 1.8, (r, orders)


def test_predictor_makes_a_linear_step_exact():
    # in the linear range one predictor solve is already the answer
    model, _, _ = tension_plate("square", 6.0, 6.0, 1.0, strain=1e-9)
    rep = EquilibriumSolver(model, "cholmod").solve(initial_state(model), 1.0)
    assert rep.converged and rep.iterations <= 2
    assert rep.residuals[0] < 1e-6


def test_line_search_keeps_pairs_apart_under_huge_compression():
    # a compressive step of 5x the hard-core distance: the line search must keep s > 0
    model, cal, _ = tension_plate("square", 4.0, 4.0, 1.0, strain=-1.0)
    solver = EquilibriumSolver(model, "cholmod", NewtonOptions(max_iterations=60))
    rep = solver.solve(initial_state(model), 5 * cal.critical_strain)
    if rep.converged:
        assert solver.feasible(rep.state.u, rep.state.intact)
    else:  # a clean failure is allowed (the loop cuts back), a crash is not
        assert rep.reason


def test_singular_tangent_is_handled_by_the_documented_fallback():
    # a straight chain at rest: the middle particle has no transverse stiffness (F/r = 0)
    from pldem import DirichletSet, LennardJonesLaw, Particles, build_model, find_pairs

    x = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    particles = Particles(x, 0.5, 1.0, "custom", 1.0)
    law = LennardJonesLaw(K0=100.0, critical_strain=1e-3)
    sets = [
        DirichletSet("left", [0], (0, 1), (0.0, 0.0)),
        DirichletSet("right", [2], (0, 1), (1e-3, 0.0)),
    ]
    model = build_model(particles, find_pairs(particles, 2.5), law, sets)
    for name in ("cholmod", "splu", "amg"):
        rep = EquilibriumSolver(model, name).solve(initial_state(model), 1.0)
        assert rep.converged, (name, rep.reason)
        if name == "cholmod":  # CHOLMOD detects the zero pivot; the shift then solves it
            assert rep.shifts > 0
        np.testing.assert_allclose(rep.state.u[1], [0.5e-3, 0.0], atol=1e-12)


def test_predictor_that_closes_a_contact_is_cut_with_its_load():
    """A-B bonded, B-C across a crack, touching. Pushing A by 1.5 times the contact's range:
    the linear predictor (no contact stiffness yet) drives B into C (s < 0), so it is cut
    together with A's motion, and the next predictor, which sees the contact, finishes."""
    from pldem import DirichletSet, LennardJonesLaw, Particles, build_model, find_pairs
    from pldem.assembly import pair_response

    x = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    particles = Particles(x, 0.5, 1.0, "custom", 1.0)
    law = LennardJonesLaw(K0=100.0, n=2.0, critical_strain=1e-3)
    pairs = find_pairs(particles, 2.5, [np.array([[1.5, -1.0], [1.5, 1.0]])])
    assert pairs.count == 2 and pairs.bonded.tolist() == [True, False]
    model0 = build_model(particles, pairs, law, [])
    push = 1.5 * float(model0.constants.contact_s[1])  # the contact's range to s = 0 is s_c
    sets = [
        DirichletSet("A", [0], (0, 1), (push, 0.0)),
        DirichletSet("B", [1], (1,), (0.0,)),
        DirichletSet("C", [2], (0, 1), (0.0, 0.0)),
    ]
    model = build_model(particles, pairs, law, sets)
    rep = EquilibriumSolver(model, "splu").solve(initial_state(model), 1.0)
    assert rep.converged, rep.reason
    resp = pair_response(model, rep.state.u, rep.state.intact)
    assert resp.in_contact[1] and np.all(resp.s > 0)
    # B in equilibrium: the compressed bond pushes exactly as hard as the contact resists
    assert resp.F[0] < 0 and resp.F[0] == pytest.approx(resp.F[1], rel=1e-8)
    assert rep.state.u[0, 0] == push


def test_a_given_pattern_is_used_not_rebuilt():
    from pldem.assembly import TangentPattern

    model, _, _ = tension_plate(strain=1e-4)
    pattern = TangentPattern(model)
    shared = EquilibriumSolver(model, "splu", pattern=pattern)
    assert shared.pattern is pattern
    own = EquilibriumSolver(model, "splu")
    u_shared = shared.solve(initial_state(model), 1.0).state.u
    u_own = own.solve(initial_state(model), 1.0).state.u
    assert np.array_equal(u_shared, u_own)
