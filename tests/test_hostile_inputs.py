"""What a hostile user tries besides malformed case text (issue 22): non-regular and huge
case files, cases that do not fit in memory, empty -o, control characters in the title,
a full disk, Ctrl-C during start-up, torn history files, non-finite values mid-run."""

from __future__ import annotations

import errno
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from _runs import coarse_case_text, write_case

import pldem.case as case_module
import pldem.session as session
from pldem.case import CaseError, build_setup, load_case, parse_case
from pldem.checkpoint import load_checkpoint
from pldem.cli import plot as plot_cli
from pldem.cli import run as run_cli
from pldem.linear_solvers import make_linear_solver
from pldem.loading import StepRecord
from pldem.memory import available_memory, estimate_memory
from pldem.output import NonFiniteError, history_text, read_csv_columns

ROOT = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONUNBUFFERED="1")


def _cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "pldem", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=ENV,
        check=False,
    )


def _one_error_line(res: subprocess.CompletedProcess, code: int = 2) -> str:
    lines = res.stderr.strip().splitlines()
    assert res.returncode == code, res.stderr
    assert len(lines) == 1 and lines[0].startswith("pldem: "), res.stderr
    return lines[0]


# -- 1. calibration overflow: refused before anything is written ------------------
def test_calibration_overflow_is_refused_with_no_output_and_no_warnings(tmp_path):
    text = (ROOT / "cases" / "edge_crack_tension.toml").read_text()
    for old, new in [  # the others of the issue are in tests/bad_cases (E_*.toml)
        ("E = 2.0e4", "E = 1e18"),
        ("tensile_strength = 5.0", "fracture_energy = 1e-300"),
    ]:
        case = tmp_path / "case.toml"
        case.write_text(text.replace(old, new))
        out = tmp_path / "out"
        line = _one_error_line(_cli("run", str(case), "-o", str(out), "-q"))
        assert "calibration failed" in line and "Warning" not in line
        assert not out.exists()


def test_history_is_invariant_under_stiffness_scaling_down_to_the_strain_limit():
    """E x k with the displacement / k gives the same reactions while the critical strain
    stays above MIN_CRITICAL_STRAIN = 1e-10 (docs/model.md); below it the case is refused.

    Pre-peak (no bond breaks): the reactions at strain 6e-8 (k = 1e4) and 1.2e-10
    (k = 5e6) agree to 4e-8; the round-off of the stretch is eps / strain ~ 2e-6 of s.
    """
    base = coarse_case_text(steps=5)
    reactions = {}
    for k in (1e4, 5e6):
        text = base.replace("E = 2.0e4", f"E = {2.0e4 * k!r}")
        assert text != base
        scaled = text.replace(
            "displacement = { y = 0.1 }", f"displacement = {{ y = {0.008 / k!r} }}"
        )
        assert scaled != text
        setup = build_setup(parse_case(scaled, "scaled.toml"))
        assert setup.calibration.critical_strain > 1e-10
        history = setup.make_runner().run()
        assert history[-1].broken_bonds == 0
        reactions[k] = np.array([h.reaction for h in history])
    assert reactions[1e4].min() > 10.0  # N
    np.testing.assert_allclose(reactions[5e6], reactions[1e4], rtol=1e-6)
    with pytest.raises(CaseError, match="below the 1e-10"):
        build_setup(parse_case(base.replace("E = 2.0e4", "E = 4e11"), "too_stiff.toml"))


def test_nan_mid_run_is_never_written(tmp_path, monkeypatch, capsys):
    real = StepRecord.row

    def poisoned(self):
        row = real(self)
        if self.step == 3:
            row["reaction"] = float("nan")
        return row

    monkeypatch.setattr(StepRecord, "row", poisoned)
    case = write_case(tmp_path, steps=6)
    out = tmp_path / "out"
    assert run_cli.main([str(case), "-o", str(out), "-q"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "reaction = nan is not finite" in err[0]
    h = read_csv_columns(out / "history.csv")  # every cell finite (the reader checks)
    assert h["step"].tolist() == [0, 1, 2]
    assert all(
        np.isfinite(v).all() for v in load_checkpoint(out / "checkpoint.npz").solver.values()
    )


def test_writers_refuse_non_finite_values(tmp_path):
    with pytest.raises(NonFiniteError, match="energy = inf"):
        history_text([{"step": 0, "energy": float("inf")}])
    import meshio

    from pldem.output import write_vtu

    mesh = meshio.Mesh(np.array([[0.0, 0.0, 0.0], [np.nan, 0, 0]]), [("vertex", [[0], [1]])])
    with pytest.raises(NonFiniteError, match="points"):
        write_vtu(tmp_path / "x.vtu", mesh)
    assert not list(tmp_path.iterdir())


# -- 5. unbounded or blocking reads ---------------------------------------------------
@pytest.mark.parametrize("command", ["run", "info"])
def test_case_file_that_is_dev_zero_or_a_fifo_is_refused(tmp_path, command):
    zero = tmp_path / "zero.toml"
    zero.symlink_to("/dev/zero")
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    for path, what in ((zero, "character device"), (fifo, "FIFO")):
        args = [command, str(path)] + (
            ["-o", str(tmp_path / "out"), "-q"] if command == "run" else []
        )
        line = _one_error_line(_cli(*args, timeout=60))
        assert what in line and str(path) in line


def test_case_file_over_the_size_limit_is_refused(tmp_path):
    big = tmp_path / "big.toml"
    text = coarse_case_text(steps=2)
    big.write_text(text + ("# padding\n" * (11 * 1024 * 1024 // 10)))
    with pytest.raises(CaseError, match="more than 10 MiB"):
        load_case(big)


def test_resume_reads_case_toml_with_the_same_limits(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "case.toml").symlink_to("/dev/zero")
    assert run_cli.main(["-o", str(out), "-q", "--resume"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "character device" in err[0]


# -- 6. memory ----------------------------------------------------------------------
def test_case_that_does_not_fit_in_memory_is_refused_before_building(monkeypatch):
    case = parse_case(coarse_case_text(steps=2), "coarse.toml")
    monkeypatch.setattr(case_module, "available_memory", lambda: 1e5)
    with pytest.raises(CaseError, match=r"particles.spacing = 2.5: needs about .* more than"):
        build_setup(case)
    monkeypatch.setattr(case_module, "available_memory", lambda: None)  # unknown: not refused
    setup = build_setup(case)
    # the check and `pldem info` use one estimate: from estimated counts it bounds the exact one
    exact = estimate_memory(
        setup.model.particles.count, setup.model.pairs.count, 2, setup.model.layout.free.size
    )
    from pldem.memory import model_memory

    assert model_memory(setup.model).total <= exact.total


def test_available_memory_is_known_here():
    free = available_memory()
    assert free is not None and free > 1e6


# -- 7. smaller holes -----------------------------------------------------------------
def test_empty_output_option_is_refused(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    case = write_case(tmp_path, steps=2)
    for value in ("", "  "):
        assert run_cli.main([str(case), "-o", value, "-q"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "-o/--output is empty" in err[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["coarse.toml"]


def test_control_characters_in_the_title_are_not_copied_raw(tmp_path, monkeypatch):
    text = coarse_case_text(steps=2).replace(
        'title = "', 'title = "\\u001b[31mred\\u001b[0m\\r\\nfake line\\u0007 ', 1
    )
    case = tmp_path / "t.toml"
    case.write_text(text)
    titles = []
    import pldem.output as output

    real = output.plot_force_displacement

    def spy(h, p, t="", **kw):
        titles.append(t)
        real(h, p, t, **kw)

    monkeypatch.setattr(session, "plot_force_displacement", spy)
    out = tmp_path / "out"
    assert run_cli.main([str(case), "-o", str(out), "-q"]) == 0
    log = (out / "run.log").read_text()
    assert "\x1b" not in log and "\x07" not in log and "\r" not in log
    assert "\\x1b[31mred" in log
    assert all(line[:4].isdigit() for line in log.splitlines())  # no injected line
    assert titles and all(t.isprintable() for t in titles)
    assert plot_cli._title(out).isprintable()


def test_amg_count_options_are_checked():
    for bad in (-1, 0, 2.5, True, "10"):
        with pytest.raises(ValueError, match="amg maxiter must be an integer >= 1"):
            make_linear_solver(("amg", {"maxiter": bad}))
    assert make_linear_solver(("amg", {"maxiter": 7})).maxiter == 7


def test_support_names_differing_by_white_space_are_refused():
    text = coarse_case_text(steps=2)
    assert 'name = "top"' in text
    with pytest.raises(CaseError, match="must not begin or end with white space"):
        parse_case(text.replace('name = "top"', 'name = "top "', 1), "spaces.toml")


def test_full_disk_mid_run_exits_74_and_keeps_a_resumable_output(tmp_path, monkeypatch, capsys):
    case = write_case(tmp_path, steps=8)
    ref = tmp_path / "ref"
    assert run_cli.main([str(case), "-o", str(ref), "-q"]) == 0
    real = session.atomic_write
    state = {"step": 0}

    def full_disk(path, data):
        if state["step"] >= 4 and Path(path).name == "history.csv":
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        return real(path, data)

    def hook(rec, st):
        state["step"] = rec.step

    monkeypatch.setattr(session, "atomic_write", full_disk)
    monkeypatch.setattr(session, "FLUSH_SECONDS", 0.0)  # flush every step
    out = tmp_path / "out"
    code = run_cli.main([str(case), "-o", str(out), "-q"], step_hook=hook)
    assert code == session.EXIT_OUTPUT == 74
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "writing output failed" in err[0] and "No space left" in err[0]
    h = read_csv_columns(out / "history.csv")  # the last complete file, readable
    assert h["step"].tolist() == list(range(int(h["step"][-1]) + 1))
    monkeypatch.undo()  # the disk has room again: the run resumes to the same history
    assert run_cli.main(["-o", str(out), "-q", "--resume"]) == 0
    for name in ("history.csv", "removals.csv", "result.pvd"):
        assert (out / name).read_text() == (ref / name).read_text()


@pytest.mark.parametrize("delay", [0.3, 0.6, 1.0])
def test_ctrl_c_during_start_up_is_one_line(tmp_path, delay):
    case = write_case(tmp_path, steps=400)
    proc = subprocess.Popen(
        [sys.executable, "-m", "pldem", "run", str(case), "-o", str(tmp_path / "o"), "-q"],
        stderr=subprocess.PIPE,
        text=True,
        env=ENV,
    )
    time.sleep(delay)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    lines = err.strip().splitlines()
    assert proc.returncode == 130, err
    assert len(lines) == 1 and lines[0].startswith("pldem: interrupted"), err
    assert "Traceback" not in err


def test_plot_of_a_torn_history_plots_the_complete_rows(tmp_path, monkeypatch, capsys):
    case = write_case(tmp_path, steps=6)
    out = tmp_path / "out"
    assert run_cli.main([str(case), "-o", str(out), "-q"]) == 0
    text = (out / "history.csv").read_text()
    torn = text[: text.rindex("\n", 0, len(text) - 1) + 15]  # the last row cut short
    (out / "history.csv").write_text(torn)
    plotted = []
    real = plot_cli.plot_force_displacement
    monkeypatch.setattr(
        plot_cli,
        "plot_force_displacement",
        lambda c, p, t="", r=None, **kw: plotted.append(c) or real(c, p, t, r, **kw),
    )
    png = tmp_path / "fd.png"
    capsys.readouterr()
    assert plot_cli.main([str(out), "-o", str(png)]) == 0
    err = capsys.readouterr().err
    assert "skipped 1 incomplete row" in err
    assert plotted[0]["reaction"].size == 6  # steps 0..5 of 0..6
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_below_the_strain_limit_the_stretch_is_lost_to_round_off():
    """Why MIN_CRITICAL_STRAIN exists: at eps_c = 1.2e-17 (E = 1e18, f_t = 5) the stretch of a
    bond at rest is 0 in float64 and its force is not finite."""
    from pldem.pair_laws import LennardJonesLaw

    law = LennardJonesLaw(8.8e16, 2.0, 1.2e-17)
    L = np.array([1.0, 1.5, 2.0])
    R = law.well_distance(L)
    s = L - law.hard_core(L)  # the stretch of a bond at rest, as the assembly computes it
    assert np.all(s == 0.0) and np.all(R > 0)
    with np.errstate(all="ignore"):
        from pldem.pair_laws import lj_force

        assert not np.all(np.isfinite(lj_force(s, R, law.K0, law.n)))


def test_warnings_during_a_run_go_to_run_log_not_stderr(tmp_path, capsys):
    import warnings

    def noisy(rec, st):
        warnings.warn(f"probe warning at step {rec.step}", RuntimeWarning, stacklevel=1)

    case = write_case(tmp_path, steps=3)
    out = tmp_path / "out"
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        assert run_cli.main([str(case), "-o", str(out), "-q"], step_hook=noisy) == 0
    assert capsys.readouterr().err == ""
    log = (out / "run.log").read_text()
    assert "probe warning at step 1" in log and "probe warning at step 3" in log
