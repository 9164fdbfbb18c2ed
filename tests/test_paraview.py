"""ParaView reads the output directory: `tests/paraview_check.py` under pvpython + Xvfb.

This must not silently skip in CI (which installs paraview and xvfb): without
``pvpython``/``xvfb-run`` the test fails, unless ``PLDEM_ALLOW_NO_PARAVIEW=1``.
"""

from __future__ import annotations

import os
import random
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from _runs import COARSE_PARTICLES, write_case

from pldem.cli import run as run_cli

CHECK = Path(__file__).with_name("paraview_check.py")
STEPS = 30


def paraview_command() -> list[str]:
    missing = [tool for tool in ("pvpython", "xvfb-run") if shutil.which(tool) is None]
    if missing:
        message = (
            f"{' and '.join(missing)} not found: install Debian's paraview and xvfb "
            "(apt-get install paraview xvfb), or set PLDEM_ALLOW_NO_PARAVIEW=1 to skip"
        )
        if os.environ.get("PLDEM_ALLOW_NO_PARAVIEW") == "1":
            pytest.skip(message)
        pytest.fail(message)
    # a random first display number: `xvfb-run -a` alone races with concurrent xvfb-runs
    # (every one of them tries :99 first)
    server = str(random.randint(100, 30000))
    return ["xvfb-run", "-a", "-n", server, "pvpython", str(CHECK)]


@pytest.fixture(scope="module")
def output(tmp_path_factory) -> Path:
    paraview_command()  # fail (or skip) before spending time on the run
    base = tmp_path_factory.mktemp("paraview")
    case = write_case(base, steps=STEPS, every=1)
    out = base / "out"
    assert run_cli.main([str(case), "-o", str(out), "-q"]) == 0
    return out


def run_check(output: Path, png: Path, *extra: str) -> subprocess.CompletedProcess:
    for _ in range(3):  # retry only when the X server itself failed, never on a check
        cmd = paraview_command() + [str(output), str(png), "--size", "500", "600", *extra]
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
        if "bad X server connection" not in res.stdout + res.stderr:
            break
    return res


def test_paraview_reads_and_renders(output, tmp_path):
    png = tmp_path / "last.png"
    res = run_check(output, png, "--steps", str(STEPS + 1), "--points", str(COARSE_PARTICLES))
    assert res.returncode == 0, res.stdout + res.stderr
    assert "paraview_check: OK" in res.stdout
    assert png.is_file() and png.stat().st_size > 5000
    import matplotlib.image as mpimg

    img = mpimg.imread(png)
    assert img.shape[:2] == (600, 500)
    # non-trivial: more than background + one colour (damage is coloured)
    colours = np.unique((img[..., :3] * 255).astype(np.uint8).reshape(-1, 3), axis=0)
    assert len(colours) > 20


def test_paraview_check_catches_a_mismatch(output, tmp_path):
    res = run_check(output, tmp_path / "x.png", "--steps", str(STEPS + 2))
    assert res.returncode != 0
    assert "FAILED" in res.stderr and "time steps" in res.stderr
