"""What the outputs mean: one definition of the peak load, and the sidecar of the CSV columns.

* The peak load of the summary line and of ``run.log`` is the largest-magnitude entry of
  ``history.csv``'s ``reaction``; ``reaction_before_fracture``'s is the *peak before fracture
  rounds*, named as such; docs/output.md states the same definition.
* ``history.json`` gives the unit (from ``[units]``) and meaning of every column of
  ``history.csv`` and ``removals.csv``; docs/output.md has a row for every column; a resumed
  run keeps the sidecar; ``--force`` knows it as pldem's.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from _runs import coarse_case_text

from pldem.cli import run as run_cli
from pldem.outdir import is_output
from pldem.output import COLUMNS_NAME, UNDOCUMENTED, peak_load, read_csv_columns

STEPS = 30  # the coarse plate breaks within these (about 135 bonds)
DOC = Path(__file__).resolve().parents[1] / "docs" / "output.md"


def _case(directory: Path, length: str = "mm") -> Path:
    text = coarse_case_text(steps=STEPS, every=10)
    if length != "mm":
        text, count = re.subn(r'(?m)^length = "mm"', f'length = "{length}"', text)
        assert count == 1
    path = directory / "case.toml"
    path.write_text(text, encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A finished coarse run (units: length "m") and its stderr."""
    base = tmp_path_factory.mktemp("meanings")
    case = _case(base, length="m")
    out = base / "out"
    assert run_cli.main([str(case), "-o", str(out), "-q"]) == 0
    return case, out


def _doc_rows() -> set[str]:
    """Names in the first cell of every table row of docs/output.md."""
    names: set[str] = set()
    for line in DOC.read_text(encoding="utf-8").splitlines():
        m = re.match(r"\|\s*(`[^|]*`)\s*\|", line)
        if m:
            names.update(re.findall(r"`([^`]+)`", m.group(1)))
    return names


def test_peak_is_the_largest_reaction_of_the_history(run):
    _, out = run
    hist = read_csv_columns(out / "history.csv")
    log = (out / "run.log").read_text(encoding="utf-8")
    summary = [line for line in log.splitlines() if "finished after step" in line][-1]
    peak = float(re.search(r"peak reaction (\S+) N", summary).group(1))
    before = float(re.search(r"peak before fracture rounds (\S+) N", summary).group(1))
    F = hist["reaction"]
    assert np.all(F >= 0) and peak == pytest.approx(F.max(), rel=1e-5)  # a pulled plate
    assert peak == pytest.approx(peak_load(F), rel=1e-5)
    assert before == pytest.approx(hist["reaction_before_fracture"].max(), rel=1e-5)
    assert before > peak  # the two differ in a brittle run: the names matter


def test_summary_line_gives_the_same_peak(tmp_path, capsys):
    case = _case(tmp_path)
    out = tmp_path / "out"
    assert run_cli.main([str(case), "-o", str(out)]) == 0
    err = capsys.readouterr().err
    line = [x for x in err.splitlines() if "peak reaction" in x][-1]
    peak = float(re.search(r"peak reaction (\S+) N", line).group(1))
    assert peak == pytest.approx(read_csv_columns(out / "history.csv")["reaction"].max(), rel=1e-5)


def test_peak_load_keeps_the_sign_of_pushed_sets():
    assert peak_load([0.0, -3.0, -5.0, 4.0]) == -5.0
    assert peak_load([]) == 0.0


def test_docs_define_the_peak_as_the_largest_reaction():
    text = " ".join(DOC.read_text(encoding="utf-8").split())
    assert "The **peak load**" in text
    assert "is the entry of `reaction` of largest magnitude" in text
    assert "**peak before fracture rounds**" in text
    assert "the peak load is the maximum of this column" not in text


def test_sidecar_explains_every_column(run):
    _, out = run
    header = (out / "history.csv").read_text(encoding="utf-8").splitlines()[0].split(",")
    meta = json.loads((out / COLUMNS_NAME).read_text(encoding="utf-8"))
    cols = meta["history.csv"]["columns"]
    assert list(cols) == header
    for name, entry in cols.items():
        assert entry["meaning"] and entry["meaning"] != UNDOCUMENTED, name
        assert entry["unit"], name
    # units come from the case's [units] (length "m" here)
    assert meta["units"]["length"] == "m"
    assert cols["displacement"]["unit"] == "m"
    assert cols["reaction"]["unit"] == "N"
    assert cols["energy"]["unit"] == "N m"
    assert cols["step"]["unit"] == "-"
    assert any(c.startswith("reaction_") and c.endswith("_y") for c in header)
    removals = (out / "removals.csv").read_text(encoding="utf-8").splitlines()[0].split(",")
    assert list(meta["removals.csv"]["columns"]) == removals
    assert "0-based" in meta["removals.csv"]["indexing"]


def test_docs_have_a_row_for_every_column(run):
    _, out = run
    rows = _doc_rows()
    header = (out / "history.csv").read_text(encoding="utf-8").splitlines()[0].split(",")
    for name in header:
        if re.fullmatch(r"reaction_.+_[xyz]", name) and name != "reaction_before_fracture":
            assert "reaction_<set>_<axis>" in rows
        else:
            assert name in rows, name
    removals = (out / "removals.csv").read_text(encoding="utf-8").splitlines()[0].split(",")
    for name in removals:
        assert name in rows, name
    text = DOC.read_text(encoding="utf-8")
    assert "**0-based**" in text and "`history.json`" in text


def test_resume_keeps_the_sidecar(run, tmp_path):
    case, ref = run
    out = tmp_path / "out"

    def hook(rec, state):
        if rec.step == 12:
            raise KeyboardInterrupt

    assert run_cli.main([str(case), "-o", str(out), "-q"], step_hook=hook) == 130
    (out / COLUMNS_NAME).unlink()  # lost, say, in a copy: the resumed run writes it again
    assert run_cli.main(["--resume", "-o", str(out), "-q"]) == 0
    assert (out / COLUMNS_NAME).read_text() == (ref / COLUMNS_NAME).read_text()
    assert (out / "history.csv").read_text() == (ref / "history.csv").read_text()


def test_force_knows_the_sidecar(run, tmp_path, capsys):
    case, ref = run
    assert is_output(COLUMNS_NAME)
    out = tmp_path / "out"
    out.mkdir()
    for name in ("case.toml", "history.csv", COLUMNS_NAME):  # no manifest: names decide
        (out / name).write_bytes((ref / name).read_bytes())
    assert run_cli.main([str(case), "-o", str(out), "-q", "--force"]) == 0
    assert "kept what pldem did not write" not in capsys.readouterr().err
    assert json.loads((out / COLUMNS_NAME).read_text())["units"]["length"] == "m"
