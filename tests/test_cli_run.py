"""`pldem run` / `pldem plot` / the dispatcher, called in-process."""

from __future__ import annotations

import csv

import numpy as np
import pytest
from _runs import COARSE_PARTICLES, write_case

import pldem
from pldem import cli
from pldem.case import default_case_text
from pldem.cli import run as run_cli
from pldem.output import HISTORY_LEAD, REMOVAL_COLUMNS, read_csv_columns, read_pvd

CONTRACT = (
    "case.toml",
    "run.log",
    "history.csv",
    "removals.csv",
    "force_displacement.png",
    "result.pvd",
    "checkpoint.npz",
)


@pytest.fixture(scope="module")
def coarse_run(tmp_path_factory):
    """The coarse paper case run once through `pldem run` (100 steps)."""
    base = tmp_path_factory.mktemp("coarse")
    case = write_case(base)
    out = base / "out"
    code = cli.main(["run", str(case), "-o", str(out), "--quiet"])
    return code, case, out


def test_run_writes_the_contract(coarse_run):
    code, case, out = coarse_run
    assert code == 0
    for name in CONTRACT:
        assert (out / name).is_file(), name
        assert (out / name).stat().st_size > 0, name
    assert (out / "case.toml").read_text() == case.read_text()
    assert not list(out.glob(".*.tmp")) and not list((out / "vtu").glob(".*.tmp"))


def test_history_has_every_step_and_reaches_failure(coarse_run):
    _, _, out = coarse_run
    with open(out / "history.csv", newline="") as fh:
        header = next(csv.reader(fh))
    assert tuple(header[: len(HISTORY_LEAD)]) == HISTORY_LEAD
    h = read_csv_columns(out / "history.csv")
    np.testing.assert_array_equal(h["step"], np.arange(101))
    assert h["load_factor"][0] == 0.0 and h["load_factor"][-1] == 1.0
    assert np.all(np.diff(h["load_factor"]) > 0)
    peak = h["reaction"].max()
    assert peak > 10.0  # N: the plate carries load before it breaks
    assert abs(h["reaction"][-1]) < 0.05 * peak  # complete failure
    assert h["broken_bonds"][-1] > 0 and np.all(np.diff(h["broken_bonds"]) >= 0)


def test_removals_match_history(coarse_run):
    _, _, out = coarse_run
    with open(out / "removals.csv", newline="") as fh:
        assert tuple(next(csv.reader(fh))) == REMOVAL_COLUMNS
    r = read_csv_columns(out / "removals.csv")
    h = read_csv_columns(out / "history.csv")
    assert r["step"].size == h["broken_bonds"][-1]
    assert np.all(r["stretch_ratio"] > 1.0)  # only bonds past s_d are removed
    assert np.all(r["i"] < r["j"])
    per_step = np.bincount(r["step"].astype(int), minlength=h["step"].size)
    np.testing.assert_array_equal(per_step, h["broken_now"])


def test_pvd_lists_every_vtu_with_increasing_times(coarse_run):
    _, _, out = coarse_run
    entries = read_pvd(out / "result.pvd")
    files = sorted(p.relative_to(out).as_posix() for p in (out / "vtu").glob("step_*.vtu"))
    assert [f for _, f in entries] == files
    assert len(entries) == 101  # every = 1: steps 0..100
    times = np.array([t for t, _ in entries])
    assert times[0] == 0.0 and np.all(np.diff(times) > 0)
    h = read_csv_columns(out / "history.csv")
    np.testing.assert_array_equal(times, h["load_factor"])


def test_run_log_tells_the_story(coarse_run):
    _, _, out = coarse_run
    log = (out / "run.log").read_text()
    assert f"{COARSE_PARTICLES} particles" in log
    assert "linear solver:" in log
    assert "step 100:" in log
    assert "finished after step 100" in log


def test_plot_writes_png(coarse_run, tmp_path):
    _, _, out = coarse_run
    png = tmp_path / "fd.png"
    assert cli.main(["plot", str(out), "-o", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert png.stat().st_size > 5000


def test_plot_overlays_a_reference_curve(coarse_run, tmp_path):
    _, _, out = coarse_run
    ref = tmp_path / "measured.csv"
    ref.write_text("displacement_mm,load_N\n0,0\n0.002,30\n0.004,20\n")
    png = tmp_path / "ref.png"
    assert cli.main(["plot", str(out), "-o", str(png), "--reference", str(ref)]) == 0
    plain = tmp_path / "plain.png"
    assert cli.main(["plot", str(out), "-o", str(plain)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert png.read_bytes() != plain.read_bytes()  # the curve is drawn


@pytest.mark.parametrize(
    "text", [None, "displacement_mm\n0\n1\n", "displacement_mm,load_N\n", "d,F\n0,nan\n"]
)
def test_plot_with_a_bad_reference_is_one_line(coarse_run, tmp_path, capsys, text):
    _, _, out = coarse_run
    ref = tmp_path / "measured.csv"
    if text is not None:
        ref.write_text(text)
    png = tmp_path / "ref.png"
    png.write_bytes(b"kept")
    assert cli.main(["plot", str(out), "-o", str(png), "--reference", str(ref)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("pldem: error: --reference")
    assert png.read_bytes() == b"kept"  # nothing already written is lost


def test_plot_without_history_is_an_error(tmp_path, capsys):
    assert cli.main(["plot", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("pldem: error:")


def test_existing_directory_needs_force(coarse_run, tmp_path, capsys):
    _, case, _ = coarse_run
    out = tmp_path / "out"
    out.mkdir()
    (out / "history.csv").write_text("stale\n")
    assert run_cli.main([str(case), "-o", str(out), "-q"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--force" in err[0]
    assert (out / "history.csv").read_text() == "stale\n"  # untouched


def test_force_refuses_to_wipe_a_foreign_directory(coarse_run, tmp_path, capsys):
    _, case, _ = coarse_run
    (tmp_path / "precious.txt").write_text("keep me")
    assert run_cli.main([str(case), "-o", str(tmp_path), "-q", "--force"]) == 2
    assert (tmp_path / "precious.txt").read_text() == "keep me"
    assert "refusing" in capsys.readouterr().err


def test_bad_case_exits_2_and_writes_nothing(tmp_path, capsys):
    case = write_case(tmp_path)
    case.write_text(case.read_text().replace("E = 2.0e4", "E = -5.0"))
    out = tmp_path / "out"
    assert run_cli.main([str(case), "-o", str(out), "-q"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("pldem: error:") and "material.E" in err[0]
    assert not out.exists()


def test_missing_case_file_exits_2(tmp_path, capsys):
    assert cli.main(["run", str(tmp_path / "nope.toml"), "-o", str(tmp_path / "o")]) == 2
    assert capsys.readouterr().err.startswith("pldem: error:")


def test_unwritable_output_exits_2(tmp_path, capsys):
    case = write_case(tmp_path)
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert run_cli.main([str(case), "-o", str(blocker / "out"), "-q"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("pldem: error: cannot write output directory")


def test_solver_giving_up_exits_1_and_keeps_results(tmp_path, capsys):
    case = write_case(tmp_path, steps=10, newton={"max_iterations": 1, "rtol": 1e-14})
    out = tmp_path / "out"
    assert run_cli.main([str(case), "-o", str(out), "-q"]) == 1
    err = capsys.readouterr().err
    assert "solver gave up" in err
    h = read_csv_columns(out / "history.csv")
    assert h["step"][0] == 0  # the initial state is kept
    assert "solver gave up" in (out / "run.log").read_text()
    assert (out / "force_displacement.png").is_file()
    assert read_pvd(out / "result.pvd")  # the last converged state is in the PVD


def test_dispatcher_help_version_and_unknown(capsys):
    assert cli.main(["--version"]) == 0
    assert pldem.__version__ in capsys.readouterr().out
    assert cli.main(["--help"]) == 0
    out = capsys.readouterr().out
    for name in cli.COMMANDS:
        assert name in out
    assert cli.main(["frobnicate"]) == 2
    assert cli.main(["run", "--help"]) == 0
    assert "--resume" in capsys.readouterr().out


def test_dispatcher_missing_module_is_a_clean_error(monkeypatch, capsys):
    monkeypatch.setitem(cli.COMMANDS, "ghost", "a command whose module does not exist")
    assert cli.main(["ghost"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["pldem: error: command 'ghost' is not available in this installation"]


def test_python_dash_m_entry_point():
    import subprocess
    import sys

    res = subprocess.run(
        [sys.executable, "-m", "pldem", "--version"], capture_output=True, text=True, timeout=60
    )
    assert res.returncode == 0 and pldem.__version__ in res.stdout


def test_force_wipes_a_previous_output(tmp_path, capsys):
    case = write_case(tmp_path, steps=4)
    out = tmp_path / "out"
    assert run_cli.main([str(case), "-o", str(out)]) == 0
    err = capsys.readouterr().err
    assert "pldem: step 4 (4/4)" in err and "pldem: finished 4 steps" in err  # plain progress
    (out / "vtu" / "step_00099.vtu").write_text("stale")
    assert run_cli.main([str(case), "-o", str(out), "-q", "--force"]) == 0
    assert not (out / "vtu" / "step_00099.vtu").exists()
    assert read_csv_columns(out / "history.csv")["step"].tolist() == [0, 1, 2, 3, 4]


def test_empty_existing_directory_is_used(tmp_path):
    case = write_case(tmp_path, steps=2)
    out = tmp_path / "empty"
    out.mkdir()
    assert run_cli.main([str(case), "-o", str(out), "-q"]) == 0
    assert (out / "history.csv").is_file()


def test_default_case_is_the_paper_plate(tmp_path):
    args = run_cli.build_parser().parse_args(["-o", str(tmp_path / "o")])
    job = run_cli.prepare(args)
    assert job.setup.model.particles.count == 2501
    assert (tmp_path / "o" / "case.toml").read_text() == default_case_text()


def test_rich_progress_on_a_terminal():
    import io

    from pldem.progress import RunProgress

    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

    stream = Terminal()
    with RunProgress(3, stream=stream) as p:
        assert p.rich
        p.solve(4, 1e-9)
        p.step(1, 0.5, 1, 4, 2, 10.0)
        p.message("a cutback")
    text = stream.getvalue()
    assert "a cutback" in text and "broken=2" in text


def test_crash_keeps_results_and_can_resume(tmp_path, capsys):
    case = write_case(tmp_path, steps=6)
    out = tmp_path / "out"

    def boom(rec, state):
        if rec.step == 3:
            raise RuntimeError("simulated solver crash")

    assert run_cli.main([str(case), "-o", str(out), "-q"], step_hook=boom) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "simulated solver crash" in err[0]
    assert "Traceback" in (out / "run.log").read_text()
    assert read_csv_columns(out / "history.csv")["step"].tolist() == [0, 1, 2, 3]
    assert run_cli.main([str(case), "-o", str(out), "-q", "--resume"]) == 0
    assert read_csv_columns(out / "history.csv")["step"].tolist() == list(range(7))
