"""Extending a run with ``--resume`` and a longer load history (docs/output.md, pldem.extension).

The paper plate at spacing 5 mm (9 x 13 particles) keeps them fast.  A run of N steps to
displacement d, extended to cN steps to cd, is the straight run of the extended case: bit
for bit when c is a power of two (dividing a load factor by c is then exact), to round-off
otherwise.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from _runs import write_case

from pldem.checkpoint import load_checkpoint
from pldem.cli import run as run_cli
from pldem.output import read_csv_columns

FILES = ("history.csv", "removals.csv", "result.pvd")


def _case(directory: Path, steps: int, uy: str) -> Path:
    """The paper case at spacing 5 mm, ``steps`` steps to a top displacement of ``uy`` mm."""
    path = write_case(directory, steps=steps, every=2)
    text = path.read_text().replace("spacing = 2.5", "spacing = 5.0")
    assert "displacement = { y = 0.1 }" in text and "spacing = 5.0" in text
    path.write_text(text.replace("displacement = { y = 0.1 }", f"displacement = {{ y = {uy} }}"))
    return path


def _extend(steps: int, uy: float) -> list[str]:
    return ["--set", f"loading.steps={steps}", "--set", f"supports[1].displacement.y={uy!r}"]


@pytest.mark.parametrize(("steps", "uy", "c"), [(4, "0.025", 4), (2, "0.03333333333333333", 3)])
def test_extended_run_is_the_straight_run(tmp_path, capsys, steps, uy, c):
    case = _case(tmp_path, steps, uy)
    ext, straight = tmp_path / "ext", tmp_path / "straight"
    assert run_cli.main([str(case), "-o", str(ext), "-q"]) == 0
    assert load_checkpoint(ext / "checkpoint.npz").status == "finished"
    capsys.readouterr()
    assert run_cli.main(["-o", str(ext), "-q", "--resume", *_extend(c * steps, 0.1)]) == 0
    assert "extended the load history" in capsys.readouterr().err
    assert run_cli.main([str(case), "-o", str(straight), "-q", *_extend(c * steps, 0.1)]) == 0
    removals = read_csv_columns(ext / "removals.csv")
    assert np.count_nonzero(removals["step"] > steps) > 0  # the crack grows after the extension
    a, b = read_csv_columns(ext / "history.csv"), read_csv_columns(straight / "history.csv")
    assert a["step"].size == c * steps + 1 and a.keys() == b.keys()
    if c & (c - 1) == 0:  # a power of two: the same bits
        for name in FILES:
            assert (ext / name).read_text() == (straight / name).read_text(), name
    else:
        for key in a:
            scale = max(1.0, float(np.max(np.abs(b[key]))))
            np.testing.assert_allclose(a[key], b[key], rtol=0, atol=1e-12 * scale, err_msg=key)
        np.testing.assert_array_equal(
            removals["bond"], read_csv_columns(straight / "removals.csv")["bond"]
        )
    # the output's case.toml is the extended case: a plain resume now has nothing to do
    assert load_checkpoint(ext / "checkpoint.npz").status == "finished"
    assert run_cli.main(["-o", str(ext), "-q", "--resume"]) == 0


@pytest.fixture(scope="module")
def stopped(tmp_path_factory) -> tuple[Path, Path]:
    """A run of 6 steps interrupted after step 2: (case, output)."""
    base = tmp_path_factory.mktemp("extend")
    case = _case(base, 6, "0.06")
    out = base / "out"

    def stop(rec, state):
        if rec.step == 2:
            raise KeyboardInterrupt

    assert run_cli.main([str(case), "-o", str(out), "-q"], step_hook=stop) == 130
    return case, out


@pytest.mark.parametrize(
    ("sets", "names"),
    [
        (["--set", "material.E=3e4"], "material.E differs from"),
        (["--set", "particles.spacing=2.0"], "particles.spacing differs from"),
        (["--set", "loading.max_cutbacks=3"], "loading.max_cutbacks differs from"),
        (["--set", "loading.steps=7"], "loading.steps: the new load history does not pass"),
        (_extend(12, 0.1), "loading.steps: the new load history does not pass"),  # c = 5/3
        (["--set", "supports[1].displacement.y=-0.06"], "supports[1].displacement.y: an extended"),
    ],
)
def test_resume_refuses_what_an_extension_may_not_change(stopped, capsys, sets, names):
    case, out = stopped
    before = (out / "case.toml").read_text(), (out / "checkpoint.npz").read_bytes()
    capsys.readouterr()
    for argv in (
        ["-o", str(out), "-q", "--resume", *sets],
        [str(case), *sets, "-o", str(out), "-q", "--resume"],
    ):
        assert run_cli.main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and names in err[0], err
        assert err[0].startswith("pldem: error: ") and "Traceback" not in err[0]
    assert ((out / "case.toml").read_text(), (out / "checkpoint.npz").read_bytes()) == before


def test_an_interrupted_run_extends_too(tmp_path):
    """Interrupted at step 2 of 6 (to 0.06 mm), continued as 10 steps to 0.1 mm."""
    case = _case(tmp_path, 6, "0.06")
    out = tmp_path / "out"

    def stop(rec, state):
        if rec.step == 2:
            raise KeyboardInterrupt

    assert run_cli.main([str(case), "-o", str(out), "-q"], step_hook=stop) == 130
    assert run_cli.main(["-o", str(out), "-q", "--resume", *_extend(10, 0.1)]) == 0
    h = read_csv_columns(out / "history.csv")
    np.testing.assert_allclose(h["load_factor"], np.arange(11) / 10, rtol=1e-15, atol=0)
    np.testing.assert_allclose(h["displacement"], np.arange(11) / 100, rtol=1e-12, atol=0)
    assert (
        "displacement = { y = 0.1 }" in (out / "case.toml").read_text()
        or "y = 0.1" in (out / "case.toml").read_text()
    )
