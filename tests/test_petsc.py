"""The serial `petsc` linear solver: same answers as CHOLMOD, options, failures."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from _builders import tension_plate
from _petsc import require_petsc

require_petsc()

from pldem import LoadHistoryRunner, make_linear_solver  # noqa: E402
from pldem.assembly import pair_blocks, pair_response  # noqa: E402
from pldem.equilibrium import EquilibriumSolver  # noqa: E402
from pldem.linear_solvers import (  # noqa: E402
    LinearSolveError,
    NotPositiveDefiniteError,
    cholmod_available,
)
from pldem.petsc_solver import PetscSolver, has_mumps  # noqa: E402
from pldem.state import initial_state  # noqa: E402

REFERENCE = "cholmod" if cholmod_available() else "splu"
DIRECT = ("petsc", {"ksp_type": "preonly", "pc_type": "cholesky"})


@pytest.fixture(scope="module")
def plate():
    """A 11 x 21 plate pulled by 1e-4 strain: (model, reference displacement)."""
    model, _, _ = tension_plate(width=10.0, height=20.0, strain=1e-4)
    rep = EquilibriumSolver(model, REFERENCE).solve(initial_state(model), 1.0)
    assert rep.converged
    return model, rep.state.u


@pytest.mark.parametrize(
    "spec", ["petsc", DIRECT, ("petsc", {"options": {"pc_gamg_threshold": 0.01}})]
)
def test_same_displacements_as_cholmod(plate, spec):
    model, u_ref = plate
    eq = EquilibriumSolver(model, spec)
    rep = eq.solve(initial_state(model), 1.0)
    assert rep.converged
    err = np.abs(rep.state.u - u_ref).max() / np.abs(u_ref).max()
    assert err < 1e-9, err
    assert eq.linear_solver.stats["solves"] >= rep.iterations


def test_mumps_is_available():
    assert has_mumps(), "the Debian PETSc build should have MUMPS"


def tangent(model):
    st = initial_state(model)
    resp = pair_response(model, st.u, st.intact)
    return EquilibriumSolver(model, "splu").pattern.assemble(pair_blocks(resp))


def test_one_solve_matches_scipy(plate):
    model, _ = plate
    A = tangent(model)
    b = np.random.default_rng(0).standard_normal(A.shape[0])
    x = make_linear_solver(DIRECT)(A, b)
    assert np.linalg.norm(A @ x - b) <= 1e-10 * np.linalg.norm(b)


@pytest.mark.parametrize(
    ("spec", "factor"),
    [
        ("petsc", 2.0),
        (("petsc", {"pc_type": "none"}), 2.0),
        (("petsc", {"pc_type": "none"}), 0.5),
        (DIRECT, 2.0),
        (DIRECT, 0.5),
    ],
)
def test_indefinite_matrix_is_reported(plate, spec, factor):
    """CG meeting negative curvature, or negative pivots of the Cholesky factor, are reported
    as NotPositiveDefiniteError (the Newton solver then clips or shifts the tangent)."""
    model, _ = plate
    A = tangent(model)
    shift = factor * abs(A.diagonal()).max() * sp.eye(A.shape[0])
    b = np.ones(A.shape[0])
    with pytest.raises(NotPositiveDefiniteError):
        make_linear_solver(spec)(sp.csc_matrix(A - shift), b)


def test_options_reach_the_petsc_database(plate):
    model, _ = plate
    A = tangent(model)
    solver = make_linear_solver(("petsc", {"pc_type": "jacobi", "options": {"ksp_max_it": 2}}))
    assert solver.ksp.getTolerances()[3] == 2
    with pytest.raises(LinearSolveError):
        solver(A, np.ones(A.shape[0]))
    other = PetscSolver()  # a second solver does not see the first one's options
    assert other.ksp.getTolerances()[3] == 2000


def test_bad_options_are_value_errors():
    with pytest.raises(ValueError, match="ksp_type"):
        make_linear_solver(("petsc", {"ksp_type": "nope"}))
    with pytest.raises(ValueError, match="bad option"):
        make_linear_solver(("petsc", {"tolerance": 1e-3}))


def test_load_history_with_bond_breaking_matches_cholmod():
    """The serial runner with `petsc`: the same reactions and removals as the reference."""
    crack = [np.array([[-1.0, 9.0], [5.0, 11.0]])]
    model, _, _ = tension_plate(width=14.0, height=20.0, strain=4e-4, cracks=crack, rollers=False)
    targets = np.linspace(0, 1, 5)[1:]
    runs = {}
    for spec in (REFERENCE, DIRECT):
        runner = LoadHistoryRunner(model, targets, spec)
        runs[str(spec)] = (runner.run(), [r.bond for r in runner.removals])
    (h_ref, b_ref), (h, b) = runs.values()
    assert b == b_ref and len(b) > 0
    F_ref = np.array([r.reaction for r in h_ref])
    F = np.array([r.reaction for r in h])
    assert np.allclose(F, F_ref, rtol=1e-6, atol=1e-6 * np.abs(F_ref).max())
