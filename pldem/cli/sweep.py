"""``pldem sweep CASE --set KEY=V1,V2,... [--set ...] -o DIR``: run a grid of overrides.

Contract
--------
1. Each ``--set KEY=V1,V2,...`` gives one key and its values (TOML values
   separated by commas outside brackets, braces and quotes; one value is
   allowed).  The grid is every combination, the first ``--set`` varying
   slowest.  Every point of the grid is validated (the case read with its
   overrides, :func:`pldem.case.read_case`) before anything runs: a bad key or
   value is one ``pldem: error:`` line and exit code 2, and nothing is written.
2. Point ``k`` runs as ``pldem run CASE --set ... -o DIR/runNNN`` (in this
   process, one after another), so each subdirectory is a complete output
   directory whose ``case.toml`` is the effective case.
3. ``DIR/sweep.csv`` has one row per run, rewritten after each: ``run``, the
   override values (one column per key), ``status`` (``finished``,
   ``stopped``, ``error``, ``output error``, ``interrupted``), ``exit_code``,
   ``peak_reaction`` (the peak load, :func:`pldem.output.peak_load` of
   ``reaction``, as in the run's summary), ``peak_displacement`` (the displacement there) and
   ``broken_bonds`` (at the end).
4. Exit codes: 0 every run finished; 1 some run did not (the others still
   ran); 2 usage or case error, or an output directory that exists (without
   ``--force``); 130 interrupted (the sweep stops after the interrupted run).
"""

from __future__ import annotations

import argparse
import csv
import io
import itertools
import sys
from collections.abc import Sequence
from pathlib import Path

from ..session import EXIT_INTERRUPTED, EXIT_OUTPUT, EXIT_USAGE

__all__ = ["build_parser", "grid", "main", "split_values"]

STATUS = {0: "finished", 1: "stopped", EXIT_USAGE: "error", EXIT_OUTPUT: "output error"}
STATUS[EXIT_INTERRUPTED] = "interrupted"
COLUMNS = ("status", "exit_code", "peak_reaction", "peak_displacement", "broken_bonds")


def build_parser() -> argparse.ArgumentParser:
    """Argument parser of ``pldem sweep``."""
    p = argparse.ArgumentParser(
        prog="pldem sweep",
        description="Run a case for every combination of override values, one output "
        "directory each (DIR/run000, ...), and collect the peak loads in DIR/sweep.csv.",
    )
    p.add_argument(
        "case", nargs="?", metavar="CASE", help="case file (TOML); default: the embedded paper case"
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=V1,V2,...",
        dest="set",
        help="a case key and its values (TOML, comma-separated), e.g. --set material.E=2e4,3e4; "
        "repeatable: the grid is every combination",
    )
    p.add_argument("-o", "--output", metavar="DIR", required=True, help="directory of the study")
    p.add_argument("--force", action="store_true", help="overwrite existing run directories")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress display of the runs")
    return p


def split_values(text: str) -> list[str]:
    """The comma-separated TOML values of ``text``; commas inside ``[]``, ``{}`` or quotes stay."""
    parts, depth, quote, start = [], 0, "", 0
    for k, ch in enumerate(text):
        if quote:
            if ch == quote and text[k - 1] != "\\":
                quote = ""
        elif ch in "\"'":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == "," and depth == 0:
            parts.append(text[start:k].strip())
            start = k + 1
    parts.append(text[start:].strip())
    return parts


def grid(settings: Sequence[str]) -> list[list[str]]:
    """Every combination of ``KEY=V1,V2`` settings, as lists of ``KEY=VALUE`` (first slowest)."""
    axes = []
    for setting in settings:
        key, eq, values = setting.partition("=")
        if not eq:
            axes.append([setting])  # reported by the override parser
            continue
        axes.append([f"{key.strip()}={v}" for v in split_values(values)])
    return [list(point) for point in itertools.product(*axes)]


def _summary(out: Path) -> tuple[str, str, str]:
    """(peak reaction, its displacement, final broken bonds) of a run's history.csv."""
    from ..output import peak_index, read_csv_columns

    try:
        h = read_csv_columns(out / "history.csv")
    except (OSError, ValueError):
        return "", "", ""
    f = h["reaction"]
    if not f.size:
        return "", "", ""
    k = peak_index(f)
    return repr(float(f[k])), repr(float(h["displacement"][k])), str(int(h["broken_bonds"][-1]))


def _csv(keys: list[str], rows: list[list[str]]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["run", *keys, *COLUMNS])
    w.writerows(rows)
    return buf.getvalue()


def main(argv: Sequence[str] | None = None) -> int:
    """``pldem sweep``; returns the exit code (see the module docstring)."""
    from ..case import CaseError, read_case
    from ..output import atomic_write
    from ..overrides import parse_overrides, toml_value
    from . import run as run_cli

    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:
        return int(exc.code) if isinstance(exc.code, int) else EXIT_USAGE
    if not args.set:
        print("pldem: error: give at least one --set KEY=V1,V2,...", file=sys.stderr)
        return EXIT_USAGE
    points = grid(args.set)
    keys = [s.partition("=")[0].strip() for s in args.set]
    try:
        for point in points:  # validate the whole grid before running any of it
            read_case(args.case, parse_overrides(point))
    except CaseError as exc:
        print(f"pldem: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    root = Path(args.output)
    names = [f"run{k:03d}" for k in range(len(points))]
    if not args.force:
        taken = [n for n in names if (root / n).exists()]
        if taken or (root / "sweep.csv").exists():
            print(
                f"pldem: error: {root} already holds a sweep ({(taken or ['sweep.csv'])[0]}); "
                "use --force to overwrite it or choose another directory with -o",
                file=sys.stderr,
            )
            return EXIT_USAGE
    try:
        root.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        print(f"pldem: error: cannot write {root}: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_USAGE
    rows: list[list[str]] = []
    worst = 0
    for name, point in zip(names, points, strict=True):
        out = root / name
        sets = [a for s in point for a in ("--set", s)]
        extra = ["--force"] * args.force + ["-q"] * args.quiet
        cmd = [args.case] if args.case else []
        code = run_cli.main([*cmd, "-o", str(out), *sets, *extra])
        values = [v if isinstance(v, str) else toml_value(v) for _, v in parse_overrides(point)]
        status = STATUS.get(code, f"exit {code}")
        rows.append([name, *values, status, str(code), *_summary(out)])
        atomic_write(root / "sweep.csv", _csv(keys, rows))
        print(f"pldem sweep: {name} ({' '.join(point)}): {status}", file=sys.stderr)
        if code == EXIT_INTERRUPTED:
            return EXIT_INTERRUPTED
        if code != 0:
            worst = 1
    return worst
