"""The output directory: one run at a time (a lock), and --force removes only pldem's files."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from _runs import write_case

from pldem import outdir
from pldem.cli import run as run_cli
from pldem.output import read_csv_columns, read_pvd

ROOT = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONUNBUFFERED="1")


def _pldem(*args: str) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "pldem", "run", *args, "--quiet"]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV)


def _rows(path: Path) -> int:
    try:
        return path.read_text().count("\n") - 1
    except FileNotFoundError:
        return -1


def _wait_rows(proc: subprocess.Popen, history: Path, rows: int) -> None:
    end = time.monotonic() + 120
    while _rows(history) < rows:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < end, "run did not make progress"
        time.sleep(0.02)


def _assert_consistent(out: Path, case: Path, steps: int) -> None:
    """The directory holds one complete run of ``case``: nothing of another run mixed in."""
    assert (out / "case.toml").read_text() == case.read_text()
    h = read_csv_columns(out / "history.csv")
    assert h["step"].tolist() == list(range(steps + 1))
    listed = sorted(f for _, f in read_pvd(out / "result.pvd"))
    on_disk = sorted(p.relative_to(out).as_posix() for p in (out / "vtu").glob("step_*.vtu"))
    assert listed == on_disk
    assert not (out / outdir.LOCK_NAME).exists()  # released at exit


# -- the lock ----------------------------------------------------------------------
def test_lock_is_exclusive_and_released(tmp_path):
    lock = outdir.lock_directory(tmp_path)
    assert (tmp_path / outdir.LOCK_NAME).read_text().strip() == str(os.getpid())
    with pytest.raises(outdir.DirectoryInUseError, match=f"pid {os.getpid()}"):
        outdir.lock_directory(tmp_path)
    lock.release()
    lock.release()  # idempotent
    assert not (tmp_path / outdir.LOCK_NAME).exists()
    again = outdir.lock_directory(tmp_path)
    assert again.held and again.stale_pid is None
    again.release()


def test_stale_lock_of_a_killed_run_is_taken_over(tmp_path):
    code = (
        "import sys, time; from pldem import outdir; "
        f"outdir.lock_directory({str(tmp_path)!r}); print('locked', flush=True); time.sleep(60)"
    )
    holder = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, env=ENV)
    try:
        assert holder.stdout.readline().strip() == b"locked"
        with pytest.raises(outdir.DirectoryInUseError, match=f"pid {holder.pid}"):
            outdir.lock_directory(tmp_path)
        holder.send_signal(signal.SIGKILL)
        holder.wait(timeout=30)
    finally:
        if holder.poll() is None:
            holder.kill()
    # the file is left behind with a dead pid: stale, taken over
    assert (tmp_path / outdir.LOCK_NAME).read_text().strip() == str(holder.pid)
    lock = outdir.lock_directory(tmp_path)
    assert lock.stale_pid == holder.pid
    lock.release()


# -- two runs into one directory ----------------------------------------------------
def test_second_run_into_a_running_directory_is_refused(tmp_path):
    case_a = write_case(tmp_path, "a.toml", steps=300, every=5)
    case_b = write_case(tmp_path, "b.toml", steps=3)
    out = tmp_path / "out"
    a = _pldem(str(case_a), "-o", str(out))
    try:
        _wait_rows(a, out / "history.csv", 3)
        # --force into it (the case's text would replace A's), --resume of it, and a plain run
        others = [_pldem(str(case_b), "-o", str(out), *extra) for extra in (["--force"], [])]
        others.append(_pldem("-o", str(out), "--resume"))
        for b in others:
            _, err = b.communicate(timeout=120)
            lines = err.strip().splitlines()
            assert b.returncode == 2, (b.args, err)
            assert len(lines) == 1 and "is in use by another pldem run" in lines[0], lines
            assert f"pid {a.pid}" in lines[0]
        assert a.poll() is None, "the first run must still be running for this test"
        _, err = a.communicate(timeout=300)
        assert a.returncode == 0, err
    finally:
        if a.poll() is None:
            a.kill()
    _assert_consistent(out, case_a, 300)


def test_two_force_runs_started_together_never_mix(tmp_path):
    cases = [write_case(tmp_path, "a.toml", steps=120), write_case(tmp_path, "b.toml", steps=90)]
    out = tmp_path / "out"
    procs = [_pldem(str(c), "-o", str(out), "--force") for c in cases]
    results = [p.communicate(timeout=300) for p in procs]
    codes = [p.returncode for p in procs]
    assert sorted(codes) == [0, 2], (codes, results)
    loser = codes.index(2)
    lines = results[loser][1].strip().splitlines()
    assert len(lines) == 1 and "is in use by another pldem run" in lines[0]
    winner = 1 - loser
    _assert_consistent(out, cases[winner], (120, 90)[winner])


# -- --force and foreign files ------------------------------------------------------
def test_force_refuses_a_directory_with_foreign_files(tmp_path, capsys):
    case = write_case(tmp_path, steps=2)
    out = tmp_path / "thesis"
    (out / "sub").mkdir(parents=True)
    (out / "thesis.tex").write_text("\\documentclass{article}")
    (out / "run.log").write_text("my own notes")
    (out / "sub" / "data.txt").write_text("1 2 3")
    assert run_cli.main([str(case), "-o", str(out), "-q", "--force"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pldem did not write" in err[0] and "thesis.tex" in err[0]
    assert (out / "thesis.tex").read_text() == "\\documentclass{article}"
    assert (out / "run.log").read_text() == "my own notes"
    assert (out / "sub" / "data.txt").read_text() == "1 2 3"
    assert sorted(p.name for p in out.iterdir()) == ["run.log", "sub", "thesis.tex"]


def test_force_removes_only_what_pldem_wrote(tmp_path, capsys):
    case = write_case(tmp_path, steps=3)
    out = tmp_path / "out"
    assert run_cli.main([str(case), "-o", str(out), "-q"]) == 0
    assert (out / outdir.MANIFEST_NAME).is_file()
    (out / "notes.md").write_text("keep")
    (out / "sub").mkdir()
    (out / "sub" / "run.log").write_text("keep too")
    (out / "vtu" / "my_picture.png").write_bytes(b"png")
    (out / "vtu" / "step_00099.vtu").write_text("stale")
    case2 = write_case(tmp_path, "two.toml", steps=2)
    assert run_cli.main([str(case2), "-o", str(out), "-q", "--force"]) == 0
    assert "kept what pldem did not write" in capsys.readouterr().err
    assert (out / "notes.md").read_text() == "keep"
    assert (out / "sub" / "run.log").read_text() == "keep too"
    assert (out / "vtu" / "my_picture.png").read_bytes() == b"png"
    assert not (out / "vtu" / "step_00099.vtu").exists()
    assert read_csv_columns(out / "history.csv")["step"].tolist() == [0, 1, 2]
    assert (out / "case.toml").read_text() == case2.read_text()


def test_clear_outputs_never_follows_symlinks(tmp_path):
    target = tmp_path / "elsewhere"
    target.mkdir()
    (target / "history.csv").write_text("precious")
    out = tmp_path / "out"
    out.mkdir()
    (out / "vtu").symlink_to(target)
    (out / "history.csv").symlink_to(target / "history.csv")
    assert outdir.foreign_entries(out) == ["history.csv", "vtu"]
    outdir.clear_outputs(out)
    assert (target / "history.csv").read_text() == "precious"
