"""Importing pldem turns numpy's hugepage advice off, unless the user chose."""

import os
import subprocess
import sys

import numpy as np

import pldem.runtime


def _current_advice() -> bool:
    setter = np._core.multiarray._set_madvise_hugepage
    previous = setter(False)  # returns the setting it replaces
    setter(previous)
    return bool(previous)


def test_import_turns_hugepage_advice_off():
    assert pldem.runtime.HUGEPAGES_OFF
    assert _current_advice() is False


def test_the_users_choice_wins():
    code = "import pldem.runtime as r, numpy as np; print(r.HUGEPAGES_OFF)"
    env = dict(os.environ, NUMPY_MADVISE_HUGEPAGE="1")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"
