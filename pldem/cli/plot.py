"""``pldem plot DIR [DIR ...] [-o PNG] [--reference CSV]``: force-displacement curves.

The load is drawn positive in the loading direction (:mod:`pldem.plotting`).
Several directories are overlaid on one set of axes with a legend (each run
labelled by its directory); ``-o`` is then required (no run's own plot is
overwritten).  Axis labels take the units of the first run's ``[units]``.
Works on a finished or a running output (``history.csv`` is always a complete
file, see :mod:`pldem.output`); rows of a file cut short (a partial copy) are
skipped with a warning and the complete rows plotted.  ``--reference`` overlays
a measured curve (a CSV with a header whose first two columns are displacement
in mm and load in N, e.g. ``../shared/experiments/winkler_l_panel_series_a.csv``);
the run is then drawn in the curve's sign convention.  ``--crack`` plots crack
length and energy release rate instead (``DIR/crack.png``).  Exit 0 when the PNG is
written, 2 with one ``pldem: error:`` line when ``DIR`` holds no usable history
or the reference cannot be read.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from ..files import UnusableFileError, check_regular
from ..output import (
    CRACK_COLUMNS,
    plot_crack,
    plot_force_displacement,
    read_csv_rows,
    read_reference_curve,
)
from ..plotting import plot_runs


def build_parser() -> argparse.ArgumentParser:
    """Argument parser of ``pldem plot``."""
    p = argparse.ArgumentParser(
        prog="pldem plot",
        description="Plot reaction against displacement from DIR/history.csv (the load "
        "positive in the loading direction); several DIRs are overlaid with a legend.",
    )
    p.add_argument("directories", nargs="+", metavar="DIR", help="output directory of `pldem run`")
    p.add_argument(
        "-o",
        "--output",
        metavar="PNG",
        help="image to write (default DIR/force_displacement.png; required with several DIRs)",
    )
    p.add_argument(
        "--reference",
        metavar="CSV",
        help="measured curve to overlay: CSV with a header, columns displacement (mm), load (N)",
    )
    p.add_argument(
        "--crack",
        action="store_true",
        help="plot crack length and energy release rate against displacement "
        "(default PNG DIR/crack.png)",
    )
    return p


def _case_data(directory: Path) -> dict:
    """``DIR/case.toml`` as a document, or ``{}`` when it cannot be read."""
    from .._toml import tomllib
    from ..files import read_text

    try:
        data = tomllib.loads(read_text(directory / "case.toml"))
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def _title(directory: Path) -> str:
    """The case title from ``DIR/case.toml`` when it parses, else the directory name."""
    from ..case_schema import printable

    try:
        title = _case_data(directory).get("case", {}).get("title", "")
        return printable(title if isinstance(title, str) else "") or printable(directory.name)
    except AttributeError:
        return printable(directory.name)


def _units(directory: Path) -> dict[str, str]:
    """The ``[units]`` of ``DIR/case.toml`` (strings only; ``{}`` when absent)."""
    from ..case_schema import printable

    units = _case_data(directory).get("units", {})
    if not isinstance(units, dict):
        return {}
    return {k: printable(v) for k, v in units.items() if isinstance(v, str)}


def _read_history(directory: Path) -> dict | None:
    """The complete rows of ``DIR/history.csv`` (warns of skipped ones), or None after an error."""
    history = directory / "history.csv"
    try:
        check_regular(history)
        cols, skipped = read_csv_rows(history)
    except UnusableFileError as exc:
        if exc.missing:
            print(
                f"pldem: error: {directory} has no history.csv (not a pldem output?)",
                file=sys.stderr,
            )
        else:
            print(f"pldem: error: {history} {exc.reason}", file=sys.stderr)
        return None
    except (OSError, ValueError) as exc:
        print(f"pldem: error: cannot read {history}: {exc}", file=sys.stderr)
        return None
    if "displacement" not in cols or "reaction" not in cols or cols["reaction"].size == 0:
        print(f"pldem: error: {history} holds no rows", file=sys.stderr)
        return None
    if skipped:  # a copy cut short, or another writer: plot the complete rows
        print(f"pldem: warning: skipped {skipped} incomplete row(s) of {history}", file=sys.stderr)
    return cols


def _labels(directories: list[Path]) -> list[str]:
    """Legend labels: the directory names, or the paths when names repeat."""
    from ..case_schema import printable

    names = [d.name or str(d) for d in directories]
    if len(set(names)) < len(names):
        names = [str(d) for d in directories]
    return [printable(n) for n in names]


def main(argv: Sequence[str] | None = None) -> int:
    """``pldem plot``; returns the exit code."""
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:
        return int(exc.code) if isinstance(exc.code, int) else 2
    directories = [Path(d) for d in args.directories]
    if len(directories) > 1 and not args.output:
        print("pldem: error: give -o PNG to overlay several directories", file=sys.stderr)
        return 2
    runs = []
    for directory in directories:
        read = _read_history(directory)
        if read is None:
            return 2
        runs.append(read)
    directory, cols = directories[0], runs[0]
    reference = None
    if args.reference:
        try:
            reference = read_reference_curve(args.reference)
        except FileNotFoundError:
            print(f"pldem: error: --reference {args.reference}: no such file", file=sys.stderr)
            return 2
        except (OSError, ValueError) as exc:
            message = " ".join(str(getattr(exc, "strerror", None) or exc).split())
            print(f"pldem: error: --reference {args.reference}: {message}", file=sys.stderr)
            return 2
    if args.crack and not all(c in cols for c in CRACK_COLUMNS):
        print(
            f"pldem: error: {directory / 'history.csv'} has no crack columns (an older pldem?)",
            file=sys.stderr,
        )
        return 2
    default = "crack.png" if args.crack else "force_displacement.png"
    png = Path(args.output) if args.output else directory / default
    try:
        if args.crack:
            plot_crack(cols, png, _title(directory))
        elif len(runs) == 1:
            plot_force_displacement(
                cols, png, _title(directory), reference, units=_units(directory)
            )
        else:
            titles = {_title(d) for d in directories}
            title = titles.pop() if len(titles) == 1 else "force-displacement"
            labelled = list(zip(_labels(directories), runs))
            plot_runs(labelled, png, title, reference, units=_units(directory))
    except OSError as exc:
        print(f"pldem: error: cannot write {png}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    print(png)
    return 0
