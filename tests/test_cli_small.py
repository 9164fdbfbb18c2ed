"""Small CLI manners: a closed pipe, defaults in --help, usage messages without internal names."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from pldem.cli import main

ROOT = Path(__file__).resolve().parents[1]
CALIBRATE = ["calibrate", "--E", "2e4", "--ft", "5"]


def _start(argv: list[str]) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen(
        [sys.executable, "-m", "pldem", *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=env,
        cwd=ROOT,
    )


@pytest.mark.parametrize(
    "argv", [["info"], CALIBRATE, [*CALIBRATE, "--json"]], ids=["info", "calibrate", "json"]
)
@pytest.mark.parametrize("read", [0, 1], ids=["closed-at-once", "after-a-line"])
def test_a_reader_that_closes_early_gets_no_traceback(argv, read):
    """`pldem ... | head`: exit 0 (all written before) or 141 (SIGPIPE), stderr clean."""
    proc = _start(argv)
    assert proc.stdout is not None and proc.stderr is not None
    if read:
        proc.stdout.readline()
    proc.stdout.close()  # every later write of the command meets a closed pipe
    err = proc.stderr.read().decode()
    code = proc.wait(timeout=120)
    assert code in (0, 141), err
    assert "Traceback" not in err and "BrokenPipe" not in err and "Exception ignored" not in err


def test_calibrate_help_shows_defaults(capsys):
    assert main(["calibrate", "--help"]) == 0
    out = " ".join(capsys.readouterr().out.split())
    for shown in ("(default: square)", "(default: 1.0)", "(default: 5.0)", "(default: linear)"):
        assert shown in out
    assert "default: None" not in out and "default: False" not in out


@pytest.mark.parametrize(
    "argv",
    [[], ["plot"], ["calibrate"], ["run", "--bogus"], ["info", "a.toml", "b.toml"], ["bogus"]],
)
def test_usage_messages_name_no_internals(argv, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "error" in err
    assert not re.search(r"\b(args|options|ns|argv)\b(?!\])", err), err


def test_missing_command_says_what_to_give(capsys):
    assert main([]) == 2
    err = capsys.readouterr().err
    assert "usage: pldem [-h] [--version] command [options]" in err
    assert "pldem: error: give a command: run, sweep, info, plot, calibrate" in err
