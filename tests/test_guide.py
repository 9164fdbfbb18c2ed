"""docs/guide.md: every example runs, in order, and prints what the page shows.

The blocks are run by ``tests/_doc_examples.py`` (its docstring gives the markers); a
guide sentence that quotes a number quotes one of the outputs checked here.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from _doc_examples import ROOT, blocks, run_page

GUIDE = ROOT / "docs" / "guide.md"


@pytest.mark.slow  # still run in CI
def test_guide_examples_run_and_print_what_the_guide_shows(tmp_path: Path):
    done = run_page(GUIDE, tmp_path)
    languages = {b.language for b in done}
    assert {"python", "console", "toml"} <= languages
    assert (tmp_path / "study" / "sweep.csv").is_file()
    assert (tmp_path / "out" / "python" / "final.vtu").is_file()


def test_every_guide_block_is_run_or_says_why_not():
    # the guide says: every example after the install commands is run
    skipped = [b for b in blocks(GUIDE.read_text(encoding="utf-8")) if b.marker == "not run"]
    assert len(skipped) == 1 and "scripts/run-paper-case.sh" in skipped[0].text
    for block in blocks(GUIDE.read_text(encoding="utf-8")):
        where = f"guide.md:{block.line}"
        assert block.language in {"python", "console"} or block.marker, where
        if block.marker == "not run":
            assert block.argument, where
