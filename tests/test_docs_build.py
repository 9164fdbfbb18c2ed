"""The Sphinx documentation (docs/) builds with warnings as errors, and covers every module.

``python3 -m sphinx -W --keep-going -b html docs OUT`` is what this runs: a docstring
that docutils cannot read, a broken cross-reference in the Markdown pages or an API page
for a module that does not import fails it.  Sphinx and MyST come from the ``docs``
extra (``scripts/install.sh --test`` installs it); CI must not skip this test.
"""

from __future__ import annotations

import importlib.util
import os
import pkgutil
import re
import subprocess
import sys
from pathlib import Path

import pytest

import pldem

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"


def public_modules() -> list[str]:
    """Every module of the package without a private (``_``) part in its name."""
    names = ["pldem"]
    for info in pkgutil.walk_packages(pldem.__path__, "pldem."):
        if not any(part.startswith("_") for part in info.name.split(".")):
            names.append(info.name)
    return sorted(names)


def test_every_public_module_has_an_api_page_in_the_index():
    index = (DOCS / "api" / "index.rst").read_text(encoding="utf-8")
    listed = set(re.findall(r"^   (pldem[\w.]*)$", index, re.M))
    pages = {p.stem for p in (DOCS / "api").glob("pldem*.rst")}
    modules = set(public_modules())
    assert modules - pages == set(), "add docs/api/<module>.rst for these modules"
    assert pages - modules == set(), "these API pages name no module"
    assert modules - listed == set(), "list these pages in docs/api/index.rst"
    for name in modules - {"pldem"}:
        assert f".. automodule:: {name}\n" in (DOCS / "api" / f"{name}.rst").read_text()


@pytest.mark.slow  # still run in CI
def test_sphinx_builds_the_docs_without_warnings(tmp_path: Path):
    if any(importlib.util.find_spec(name) is None for name in ("sphinx", "myst_parser")):
        if os.environ.get("CI"):
            pytest.fail("sphinx/myst-parser missing: scripts/install.sh --test installs .[docs]")
        pytest.skip('sphinx or myst-parser not installed (pip install -e ".[docs]")')
    out = tmp_path / "html"
    cmd = [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html"]
    cmd += ["-d", str(tmp_path / "doctrees"), str(DOCS), str(out)]
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    assert "WARNING" not in res.stderr and "ERROR" not in res.stderr, res.stderr
    # the pages are there, and the API pages hold the docstrings (autodoc imported them)
    session = (out / "api" / "pldem.session.html").read_text(encoding="utf-8")
    assert "RunSession" in session and "exit code" in session
    case = (out / "api" / "pldem.case.html").read_text(encoding="utf-8")
    assert "make_runner" in case and "LoadHistoryRunner" in case
    guide = (out / "guide.html").read_text(encoding="utf-8")
    assert "pldem sweep" in guide and "make_runner" in guide
    for name in public_modules():
        assert (out / "api" / f"{name}.html").is_file(), name


def test_readme_links_resolve_and_it_keeps_the_set_up_commands():
    """Every relative link of the two READMEs names a file; the README gives the commands."""
    for readme in (ROOT / "README.md", ROOT / "benchmarks" / "README.md"):
        text = readme.read_text(encoding="utf-8")
        for link in re.findall(r"\]\(([^)#\s]+)", text):
            if not link.startswith(("http://", "https://")):
                assert (readme.parent / link).exists(), f"{readme.name}: {link}"
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    for command in ("bash scripts/run-paper-case.sh", "bash scripts/test.sh"):
        assert f"\n    {command}\n" in readme, command  # as a code line of its own
        assert (ROOT / command.split()[1]).is_file()
    assert "bash scripts/test.sh" in (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    assert "benchmarks/README.md" in readme


def test_readme_python_example_names_the_api_the_guide_runs():
    """The README's Python block (the paper's case, too long to run here) compiles and uses
    names that exist; docs/guide.md runs the same calls on a small case."""
    from _doc_examples import blocks

    from pldem.case import Setup

    readme = [b for b in blocks((ROOT / "README.md").read_text()) if b.language == "python"]
    assert readme
    guide = (DOCS / "guide.md").read_text(encoding="utf-8")
    for block in readme:
        compile(block.text, "README.md", "exec")
        for name in re.findall(r"\bpldem\.(\w+)", block.text):
            assert hasattr(pldem, name), name
            assert f"pldem.{name}(" in guide, name
        assert "make_runner()" in block.text and hasattr(Setup, "make_runner")
