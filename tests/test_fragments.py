"""Free fragments leave the linear system: a plate cut in three, middle piece free."""

import numpy as np
from _builders import tension_plate

from pldem import LoadHistoryRunner, initial_state


def test_free_middle_piece_solves_without_singular_matrix():
    cuts = [np.array([[-1.0, 3.5], [11.0, 3.5]]), np.array([[-1.0, 6.5], [11.0, 6.5]])]
    model, _, delta = tension_plate(
        "square", 10.0, 10.0, 1.0, strain=1e-3, cracks=cuts, rollers=False
    )
    state = initial_state(model)
    y = model.particles.positions[:, 1]
    middle = (y > 3.5) & (y < 6.5)
    assert np.all(~state.active[middle]) and np.all(state.active[~middle])
    assert np.unique(state.fragment).size == 3
    for solver in ("cholmod", "splu", "amg"):
        runner = LoadHistoryRunner(model, [0.5, 1.0], solver)
        hist = runner.run()
        assert not runner.stopped_reason, runner.stopped_reason
        assert hist[-1].free_fragments == 1
        # nothing connects top and bottom: no reaction, top piece moved rigidly, middle frozen
        assert abs(hist[-1].reaction) < 1e-9
        u = runner.state.u
        top = y > 6.5
        np.testing.assert_allclose(u[top, 1], delta, rtol=1e-9)
        np.testing.assert_array_equal(u[middle], 0.0)
