"""Newton runs with numpy's hugepage advice off; the setting is restored after; the user's
NUMPY_MADVISE_HUGEPAGE wins."""

import os
import subprocess
import sys

import numpy as np
from _builders import tension_plate

from pldem import EquilibriumSolver, initial_state
from pldem.runtime import hugepage_advice

SETTER = np._core.multiarray._set_madvise_hugepage


def _current() -> bool:
    previous = SETTER(False)  # returns the setting it replaces
    SETTER(previous)
    return bool(previous)


def test_advice_is_set_inside_and_restored_after():
    before = _current()
    with hugepage_advice(not before):
        assert _current() is (not before)
    assert _current() is before


def test_newton_runs_with_the_advice_off(monkeypatch):
    model, _, _ = tension_plate("square", 4.0, 4.0, 1.0, strain=1e-6)
    eq = EquilibriumSolver(model, "splu")
    seen = []
    iterate = eq._iterate

    def spy(*args, **kwargs):
        seen.append(_current())
        return iterate(*args, **kwargs)

    monkeypatch.setattr(eq, "_iterate", spy)
    SETTER(True)
    assert eq.solve(initial_state(model), 1.0).converged
    assert seen == [False] and _current() is True


def test_the_users_choice_wins():
    code = (
        "import numpy as np\nfrom pldem.runtime import hugepage_advice\n"
        "s = np._core.multiarray._set_madvise_hugepage\n"
        "with hugepage_advice(False):\n    p = s(True); s(p); print(p)"
    )
    env = dict(os.environ, NUMPY_MADVISE_HUGEPAGE="1")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "True"
