"""The paper's brittle rule made exact: a bond breaks where it reaches s_d, never past it.

A bond's force vanishes past ``s_d`` (the paper); removing bonds and re-solving at
fixed load used to let the rest relax far past ``s_d`` in a cascade (up to 1.84 s_d
in the paper's plate), so that the dissipation booked was the energy of overstretched
bonds.  Now every event is located: no converged state the run reports holds an
intact bond past ``s_d (1 + event_tolerance)``, every removal is within that band,
and the dissipation is the work of the broken bonds up to ``s_d``.
"""

from __future__ import annotations

import numpy as np
import pytest
from _runs import coarse_case_text

from pldem.calibration import bond_break_energy
from pldem.case import build_setup, parse_case

TOL = 1e-3  # SteppingOptions().event_tolerance


@pytest.fixture(scope="module", params=["fixed", "event"])
def paper_plate(request):
    """The paper's plate at 2.5 mm spacing, 40 steps, to complete failure."""
    text = coarse_case_text(steps=40)
    if request.param == "event":
        text = text.replace("\n[loading]\n", '\n[loading]\nmode = "event"\n', 1)
    setup = build_setup(parse_case(text))
    runner = setup.make_runner()
    history = runner.run(keep_states=True)
    assert not runner.stopped_reason, runner.stopped_reason
    return setup, runner, history


def test_every_bond_breaks_within_the_event_band(paper_plate):
    setup, runner, history = paper_plate
    assert history[-1].broken_bonds > 50
    ratios = np.array([r.stretch_ratio for r in runner.removals])
    assert ratios.size == history[-1].broken_bonds
    assert np.all(ratios > 1.0) and np.all(ratios <= 1.0 + TOL)


def test_no_reported_state_holds_a_bond_past_s_d(paper_plate):
    setup, runner, _ = paper_plate
    model = setup.model
    for state in runner.states:
        s = state.response.s
        ratio = np.where(state.intact, s / model.constants.s_d, 0.0)
        assert ratio.max() <= 1.0 + TOL


def test_dissipation_is_the_work_of_the_broken_bonds_up_to_s_d(paper_plate):
    setup, runner, history = paper_plate
    model, cal = setup.model, setup.calibration
    broken = np.array([r.bond for r in runner.removals])
    work_to_peak = bond_break_energy(model.pairs.length[broken], cal.K0, cal.critical_strain, cal.n)
    # at s_d (1 + d), d <= tol, a bond stores w (1 + 6 d) for n = 2 (F_peak s_d = 6 w):
    # between its peak work and 1.006 times it
    assert work_to_peak.sum() < history[-1].dissipated < (1 + 6 * TOL) * work_to_peak.sum()


def test_energy_balance_closes_every_step(paper_plate):
    _, _, history = paper_plate
    work = np.array([h.external_work for h in history])
    rest = np.array([h.energy + h.dissipated + h.released for h in history])
    # the trapezoidal rule of the load increments is the only error left: 3.8e-3 with
    # these 40 steps, 4.7e-5 with 400 (measured; the square of the step)
    assert np.abs(work - rest).max() <= 5e-3 * work.max()
    assert all(h.released >= -1e-12 * work.max() for h in history)


def test_event_prediction_saves_trial_solves(monkeypatch):
    """Lowering the load to the event predicted on the tangent: same run, fewer solves.

    docs/model.md section 7: scaling the load by ``1/q`` (the old first try, still
    the fallback) needs several trial solves per lowering near a crack; the tangent's
    prediction lands inside the tolerance in about one.  Measured on this 2.5 mm
    plate (40 steps, 135 bonds): 93 trial solves instead of 381, 1469 Newton
    iterations instead of 2346, the same removals in the same order.
    """
    from pldem.loading import LoadHistoryRunner

    def run(predict: bool):
        if not predict:
            monkeypatch.setattr(LoadHistoryRunner, "_tangent_event", lambda self, s, g: None)
        solves = {"lowering": 0}
        below = LoadHistoryRunner._below_event
        solve = LoadHistoryRunner._solve

        def counted_solve(self, state, target):
            if self._lowering:
                solves["lowering"] += 1
            return solve(self, state, target)

        def counted_below(self, hi, diag):
            self._lowering = True
            try:
                return below(self, hi, diag)
            finally:
                self._lowering = False

        monkeypatch.setattr(LoadHistoryRunner, "_lowering", False, raising=False)
        monkeypatch.setattr(LoadHistoryRunner, "_solve", counted_solve)
        monkeypatch.setattr(LoadHistoryRunner, "_below_event", counted_below)
        runner = build_setup(parse_case(coarse_case_text(steps=40))).make_runner()
        history = runner.run()
        monkeypatch.undo()
        assert not runner.stopped_reason, runner.stopped_reason
        return runner, history, solves["lowering"]

    new, h_new, n_new = run(True)
    old, h_old, n_old = run(False)
    assert [r.bond for r in new.removals] == [r.bond for r in old.removals]
    ratios = np.array([r.stretch_ratio for r in new.removals])
    assert np.all(ratios > 1.0) and np.all(ratios <= 1.0 + TOL)
    peak_new = max(abs(h.reaction) for h in h_new)
    peak_old = max(abs(h.reaction) for h in h_old)
    assert peak_new == pytest.approx(peak_old, rel=1e-9)
    assert n_new * 3 < n_old, (n_new, n_old)
    assert sum(h.newton_iterations for h in h_new) < 0.8 * sum(h.newton_iterations for h in h_old)
