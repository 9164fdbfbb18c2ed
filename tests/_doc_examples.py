"""The fenced code blocks of a Markdown page, read as examples to run.

A page's blocks run in order, in one working directory and one Python namespace:

* a block preceded by ``<!-- file: NAME -->`` is written to ``NAME`` (not run);
* a ``python`` block runs as a doctest when it has ``>>>`` prompts (its printed
  output must match, with ``...`` for elided text and whitespace normalised),
  else it is executed;
* a ``console`` block runs every ``$ COMMAND`` line (``pldem`` is this tree's
  ``python -m pldem``), which must exit 0 (or N, for a line ending in
  ``# exit status N``); every other non-empty line except
  ``...`` must appear in the commands' output (whitespace normalised, ``...``
  in a line standing for any text);
  (a program that is not installed, such as ``pvpython``, fails the block, unless
  ``PLDEM_ALLOW_NO_PARAVIEW=1`` as for ``tests/test_paraview.py``);
* a block preceded by ``<!-- not run: REASON -->`` is not run, and says why.

Any other block (``toml``, ``sh``, ...) without one of the two markers is an error:
every example of the page is either run or says why not.
"""

from __future__ import annotations

import doctest
import os
import re
import shlex
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FENCE = re.compile(r"^(?P<fence>```+)(?P<info>[^\n`]*)\n(?P<body>.*?)^(?P=fence)\s*$", re.M | re.S)
MARKER = re.compile(r"<!--\s*(file|not run):\s*(.*?)\s*-->\s*$")


@dataclass(frozen=True)
class Block:
    """One fenced block: its language, text, line number and marker."""

    language: str
    text: str
    line: int
    marker: str = ""  # "file" or "not run"
    argument: str = ""  # the file name or the reason


def blocks(markdown: str) -> list[Block]:
    """The fenced blocks of ``markdown`` with the marker on the line before each."""
    out = []
    for m in FENCE.finditer(markdown):
        before = markdown[: m.start()].rstrip("\n").rsplit("\n", 1)[-1]
        marker = MARKER.search(before)
        out.append(
            Block(
                m.group("info").strip().split(" ")[0].strip("{}"),
                m.group("body"),
                markdown.count("\n", 0, m.start()) + 1,
                marker.group(1) if marker else "",
                marker.group(2) if marker else "",
            )
        )
    return out


def _normalise(text: str) -> str:
    return " ".join(text.split())


def _environment() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    env["COLUMNS"] = "100"
    return env


def run_console(block: Block, cwd: Path, where: str) -> None:
    """Run the ``$`` lines of a console block; the other lines must be in their output."""
    output = []
    expected = []
    for line in block.text.splitlines():
        if line.startswith("$ "):
            status = re.search(r"#\s*exit status (\d+)\s*$", line)
            argv = shlex.split(line[2:], comments=True)
            if argv[0] == "pldem":
                argv = [sys.executable, "-m", "pldem", *argv[1:]]
            elif shutil.which(argv[0]) is None and os.environ.get("PLDEM_ALLOW_NO_PARAVIEW") == "1":
                return  # as in tests/test_paraview.py: CI installs ParaView, so it runs there
            res = subprocess.run(
                argv, cwd=cwd, env=_environment(), capture_output=True, text=True, timeout=300
            )
            want = int(status.group(1)) if status else 0
            assert res.returncode == want, f"{where}: {line} exited {res.returncode}\n{res.stderr}"
            output.append(res.stdout + res.stderr)
        elif line.strip() and line.strip() != "...":
            expected.append(line)
    text = _normalise("\n".join(output))
    for line in expected:
        # "..." inside a line stands for any text
        pattern = ".*?".join(re.escape(part.strip()) for part in _normalise(line).split("..."))
        assert re.search(pattern, text), f"{where}: {line!r} not in the output:\n{output}"


def run_python(block: Block, namespace: dict, where: str) -> None:
    """Run a python block: as a doctest when it has prompts, else with ``exec``."""
    if ">>>" not in block.text:
        exec(compile(block.text, where, "exec"), namespace)
        return
    test = doctest.DocTestParser().get_doctest(block.text, namespace, where, where, block.line)
    flags = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE
    runner = doctest.DocTestRunner(optionflags=flags)
    messages: list[str] = []
    runner.run(test, out=messages.append, clear_globs=False)
    namespace.update(test.globs)  # a DocTest runs in a copy of the namespace it is given
    assert runner.failures == 0, "".join(messages)


def run_page(path: Path, cwd: Path, skip_languages: tuple[str, ...] = ()) -> list[Block]:
    """Run every block of the page ``path`` in ``cwd``; return the blocks run or written."""
    done = []
    namespace: dict = {"__name__": "__doc_example__"}
    previous = Path.cwd()
    os.chdir(cwd)
    try:
        for block in blocks(path.read_text(encoding="utf-8")):
            where = f"{path.name}:{block.line}"
            if block.marker == "not run":
                assert block.argument, f"{where}: say why the block is not run"
                continue
            if block.marker == "file":
                (cwd / block.argument).write_text(block.text, encoding="utf-8")
            elif block.language in skip_languages:
                continue
            elif block.language == "python":
                run_python(block, namespace, where)
            elif block.language == "console":
                run_console(block, cwd, where)
            else:
                raise AssertionError(f"{where}: a {block.language!r} block must be marked")
            done.append(block)
    finally:
        os.chdir(previous)
    return done
