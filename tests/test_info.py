"""``pldem info``: describes a case without solving it."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from pldem.case import build_setup, default_case
from pldem.cli import info

ROOT = Path(__file__).resolve().parents[1]


def test_info_on_default_case(capsys):
    assert info.main([]) == 0
    out, err = capsys.readouterr()
    assert err == ""
    assert "2501" in out
    assert "Poisson ratio" in out and "0.3281" in out
    for word in ("K0", "critical strain", "peak force", "constrained modulus", "anisotropy"):
        assert word in out
    assert "23728" in out  # bonded pairs of the paper's plate
    assert "free" in out and "4838" in out  # free DOFs
    assert "Memory estimate" in out and "Load stepping" in out


def test_info_on_case_file(capsys):
    path = ROOT / "cases" / "plate_with_hole.toml"
    assert info.main([str(path)]) == 0
    out, _ = capsys.readouterr()
    assert "Plate with a central hole" in out and "cracks / holes / notches" in out


def test_info_missing_file(tmp_path, capsys):
    assert info.main([str(tmp_path / "missing.toml")]) == 2
    _, err = capsys.readouterr()
    assert err.count("\n") == 1 and err.startswith("pldem: error: ") and "not found" in err


def test_info_bad_usage_is_one_line(capsys):
    assert info.main(["--bogus"]) == 2
    _, err = capsys.readouterr()
    assert err.count("\n") == 1 and err.startswith("pldem: error: ")


def test_info_help(capsys):
    assert info.main(["--help"]) == 0
    assert "usage" in capsys.readouterr().out


def test_memory_estimate_parts():
    setup = build_setup(default_case())
    mem = info.estimate_memory(setup)
    assert mem.tangent == mem.tangent_nnz * info.BYTES_PER_ENTRY
    assert mem.factor_nnz >= mem.tangent_nnz
    assert mem.total == mem.tangent + mem.factor + mem.pairs
    assert info.factor_fill(10) == 1.0 and info.factor_fill(300_000) > 6


def test_info_runs_as_module():
    res = subprocess.run(
        [sys.executable, "-m", "pldem.cli.info", str(ROOT / "cases" / "uniaxial_plate.toml")],
        capture_output=True,
        text=True,
        check=False,
    )
    assert res.returncode == 0, res.stderr
    assert "861" in res.stdout


def test_info_module_bad_case_exit_code(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[material]\nE = -1\n")
    res = subprocess.run(
        [sys.executable, "-m", "pldem.cli.info", str(bad)], capture_output=True, text=True
    )
    assert res.returncode == 2
    assert res.stderr.count("\n") == 1 and "Traceback" not in res.stderr


def test_info_prints_user_text_verbatim(tmp_path, capsys):
    """Brackets in titles and names are text, not rich markup."""
    case = tmp_path / "markup.toml"
    text = (ROOT / "cases" / "uniaxial_plate.toml").read_text()
    text = text.replace(
        'title = "Uniaxial plate (linear regression)"', 'title = "Plate [bold] [v2]"'
    )
    case.write_text(text.replace('name = "pin"', 'name = "[red]pin"'))
    assert info.main([str(case)]) == 0
    out = capsys.readouterr().out
    assert "Plate [bold] [v2]" in out and "[red]pin" in out
