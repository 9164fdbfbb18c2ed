"""Fracture loop: both strategies take a small cracked plate to complete failure."""

import numpy as np
import pytest
from _builders import tension_plate

from pldem import FractureOptions, LoadHistoryRunner
from pldem.fracture import bonds_to_break


def test_bonds_to_break_strategies():
    s = np.array([1.0, 1.2, 1.195, 0.9, 1.5])
    s_d = np.ones(5)
    intact = np.array([True, True, True, True, False])
    assert list(bonds_to_break(s, s_d, intact, "all")) == [1, 2]
    assert list(bonds_to_break(s, s_d, intact, "critical", 0.01)) == [1, 2]
    assert list(bonds_to_break(s, s_d, intact, "critical", 0.001)) == [1]
    with pytest.raises(ValueError, match="critical"):
        bonds_to_break(s, s_d, intact, "random")


@pytest.mark.parametrize("strategy", ["critical", "all"])
def test_cracked_plate_fails_completely(strategy):
    crack = [np.array([[-1.0, 9.6], [4.0, 10.4]])]
    model, cal, _ = tension_plate(
        "square", 10.0, 20.0, 1.0, strain=1.0, cracks=crack, rollers=False
    )
    final = 4.0 * cal.critical_strain  # well past the peak
    runner = LoadHistoryRunner(
        model, np.linspace(0, final, 41)[1:], "cholmod", fracture=FractureOptions(strategy=strategy)
    )
    hist = runner.run()
    assert not runner.stopped_reason, runner.stopped_reason
    R = np.array([h.reaction for h in hist])
    assert R.max() > 0 and abs(R[-1]) < 0.05 * R.max()
    assert hist[-1].broken_bonds == len(runner.removals) > 0
    assert all(r.stretch_ratio > 1.0 for r in runner.removals)
    # removals happen at or after the load peak's step, never before any load
    assert min(r.load_factor for r in runner.removals) > 0
