"""Every linear solver gives the same displacements; options follow PyAMG's (name, kwargs)."""

import warnings

import numpy as np
import pytest
from _builders import tension_plate

from pldem import LoadHistoryRunner, linear_solvers
from pldem.linear_solvers import make_linear_solver


def test_all_solvers_agree_on_a_cracked_plate():
    crack = [np.array([[-1.0, 9.7], [4.2, 10.3]])]
    model, cal, _ = tension_plate("triangular", 10.0, 20.0, 0.5, strain=1.0, cracks=crack)
    lam = 0.3 * cal.critical_strain
    results = {}
    for spec in (
        "cholmod",
        ("cholmod", {"ordering": "amd"}),
        "splu",
        ("amg", {"tol": 1e-12}),
        "auto",
    ):
        runner = LoadHistoryRunner(model, [0.5 * lam, lam], spec)
        runner.run()
        assert not runner.stopped_reason
        results[str(spec)] = runner.state.u
    ref = results["cholmod"]
    for name, u in results.items():
        assert np.abs(u - ref).max() <= 1e-8 * np.abs(ref).max(), name


def test_unknown_names_and_options_fail_listing_choices():
    with pytest.raises(ValueError, match="cholmod, amg, splu, auto"):
        make_linear_solver("mumps")
    with pytest.raises(ValueError, match="bad option"):
        make_linear_solver(("amg", {"colour": "red"}))
    with pytest.raises(ValueError, match="ordering"):
        make_linear_solver(("cholmod", {"ordering": "random"}))


def test_missing_cholmod_falls_back_loudly(monkeypatch):
    monkeypatch.setattr(linear_solvers, "cholmod_available", lambda: False)
    monkeypatch.setattr(linear_solvers, "_warned_fallback", False)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        solver = make_linear_solver("cholmod")
    assert any("falling back" in str(w.message) for w in caught)
    model, _, _ = tension_plate("square", 4.0, 4.0, 1.0)
    runner = LoadHistoryRunner(model, [1.0], solver)
    runner.run()
    assert not runner.stopped_reason


def test_cholmod_reuses_symbolic_analysis():
    model, cal, _ = tension_plate("square", 6.0, 6.0, 1.0, strain=1.0)
    solver = make_linear_solver("cholmod")
    LoadHistoryRunner(model, np.linspace(0, 0.5 * cal.critical_strain, 4)[1:], solver).run()
    # analysed once; every new tangent is refactorised in place or served by the old factor
    assert solver.stats["analyses"] == 1
    assert solver.stats["factorizations"] + solver.stats["reused"] >= 6
