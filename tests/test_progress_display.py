"""The progress display during a fracture cascade (pldem.progress): fields, peak step, width."""

from __future__ import annotations

import io
import re

import numpy as np
from _runs import write_case

from pldem.cli import run as run_cli
from pldem.output import read_csv_columns
from pldem.progress import FIELDS, RunProgress, fitting_fields

ANSI = re.compile(r"\x1b\[[0-9;?]*[A-Za-z]")


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def _lines(text: str) -> list[str]:
    """The visible lines of a rich live display (escape codes and carriage returns removed)."""
    text = ANSI.sub("", text)
    return [part for line in text.split("\n") for part in line.split("\r") if part.strip()]


def test_narrow_terminal_keeps_whole_fields(monkeypatch):
    monkeypatch.setenv("COLUMNS", "60")
    stream = Terminal()
    with RunProgress(400, stream=stream) as p:
        assert p.rich
        p.step(117, 0.2925, 117, 3, 120, -58.1234, 0, 0)
        p.round(14, 37, -41.98765)  # a cascade under way in step 118
    lines = _lines(stream.getvalue())
    assert lines and all(len(line) <= 60 for line in lines), lines
    last = lines[-1]
    assert "…" not in last
    assert "step 117" in last and "117/400" in last, last
    assert "F=-41.99 N" in last and "broken=157" in last and "round 14 +37" in last, last
    shown = fitting_fields(60)
    assert sum(w for name, _, w in FIELDS if name in shown) <= 60
    assert "bar" not in shown and "remaining" not in shown


def test_wide_terminal_shows_every_field():
    widths = sum(w for _, _, w in FIELDS)
    assert set(fitting_fields(widths)) == {name for name, _, _ in FIELDS}
    assert len(fitting_fields(widths - 1)) == len(FIELDS) - 1


def test_plain_lines_carry_the_step_peak():
    stream = io.StringIO()
    reactions = [-10.0, -55.0, -60.5, -20.0, -5.0]
    with RunProgress(5, stream=stream, plain_every=1) as p:
        assert not p.rich
        for k, f in enumerate(reactions, start=1):
            p.step(k, k / 5, k, 2, 10 * k, f, k, 3)
    lines = stream.getvalue().splitlines()
    assert len(lines) == 5
    assert lines[-1].endswith("rounds 5 broken 50 (+3); peak -60.5 N at step 3"), lines[-1]
    assert lines[1].endswith("peak -55 N at step 2"), lines[1]


def test_a_run_prints_rounds_and_the_peak_step(tmp_path, capsys, monkeypatch):
    case = write_case(tmp_path, steps=10)
    case.write_text(case.read_text().replace("spacing = 2.5", "spacing = 5.0"))
    out = tmp_path / "out"
    rounds_seen = []
    real_round = RunProgress.round

    def spy(self, rounds, broken, reaction):
        rounds_seen.append((rounds, broken, reaction))
        real_round(self, rounds, broken, reaction)

    monkeypatch.setattr(RunProgress, "round", spy)
    assert run_cli.main([str(case), "-o", str(out)]) == 0  # stderr is not a terminal here
    err = capsys.readouterr().err.splitlines()
    h = read_csv_columns(out / "history.csv")
    steps = [line for line in err if line.startswith("pldem: step ")]
    assert len(steps) == 10
    for line in steps:
        k = int(line.split()[2])
        rounds = int(re.search(r"rounds (\d+)", line).group(1))
        now = int(re.search(r"\(\+(\d+)\)", line).group(1))
        assert rounds == h["fracture_rounds"][k] and now == h["broken_now"][k], line
    assert np.any(h["fracture_rounds"] > 0)  # a cascade happened
    # the display heard of every round inside the steps, with the reaction after it
    assert len(rounds_seen) >= h["fracture_rounds"].sum()
    assert max(r for r, _, _ in rounds_seen) == h["fracture_rounds"].max()
    assert all(np.isfinite(f) for _, _, f in rounds_seen)
    peak_step = int(h["step"][np.argmax(np.abs(h["reaction"]))])
    assert steps[-1].endswith(f"at step {peak_step}"), steps[-1]
    summary = err[-1]
    assert f"N at step {peak_step}, final" in summary, summary
