"""``pldem run [CASE] [-o DIR] [--set KEY=VALUE ...] [--resume] [--force] [--quiet]``: run a case.

Contract
--------
1. Validation first: the case is read and the model built
   (:func:`pldem.case.load_case`, :func:`pldem.case.build_setup`) before the
   output directory is touched.  ``--set KEY=VALUE`` (repeatable) overrides a
   key of the case before validation (:mod:`pldem.overrides`); the output's
   ``case.toml`` is then the effective case.  A bad case, an existing output directory
   (without ``--force``/``--resume``) or one that cannot be written gives one
   ``pldem: error:`` line on stderr and exit code 2, and nothing is written.
2. The load history runs with a progress display on stderr and a ``run.log``;
   the files of :mod:`pldem.output` are (re)written atomically as it goes.
3. Exit codes: 0 finished; 1 the solver gave up or crashed (results so far
   kept, reason logged and printed); 2 usage, case or directory error (also a
   directory another run is using: the output directory is locked); 74 writing
   the output failed during the run (``EX_IOERR``: a full disk, ...); 130
   interrupted (SIGINT/SIGTERM): the write in progress is completed, a
   checkpoint is written, and ``pldem run --resume -o DIR`` continues to the
   same history as an uninterrupted run.  ``--resume`` with a longer load
   history (``--set loading.steps=...``, a larger displacement) extends a
   finished or interrupted run from its checkpoint (:mod:`pldem.extension`).
4. Under ``mpirun -n N`` (N > 1) the same session runs on every rank over
   PETSc (:mod:`pldem.parallel`); rank 0 locks the directory, writes and prints.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from ..overrides import add_set_option
from ..session import (
    EXIT_INTERRUPTED,
    EXIT_USAGE,
    RunError,
    RunSession,
    StepHook,
    prepare,
)

__all__ = ["build_parser", "main", "prepare"]


# -- argument parsing -----------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    """Argument parser of ``pldem run``."""
    p = argparse.ArgumentParser(
        prog="pldem run",
        description="Run a case: solve its load history and write the output directory "
        "(case.toml, run.log, history.csv, removals.csv, history.json, force_displacement.png, "
        "result.pvd, vtu/, checkpoint.npz).",
    )
    p.add_argument(
        "case", nargs="?", metavar="CASE", help="case file (TOML); default: the embedded paper case"
    )
    p.add_argument("-o", "--output", metavar="DIR", help="output directory (default: from case)")
    g = p.add_mutually_exclusive_group()
    g.add_argument(
        "--resume",
        action="store_true",
        help="continue from DIR/checkpoint.npz (a longer load history extends the run)",
    )
    g.add_argument(
        "--force", action="store_true", help="wipe an existing output directory and restart"
    )
    add_set_option(p)
    p.add_argument("-q", "--quiet", action="store_true", help="no progress display")
    p.add_argument(
        "--partition",
        choices=("auto", "ptscotch", "parmetis", "rcb"),
        default="auto",
        help="how particles are split over the ranks under mpirun (default: %(default)s)",
    )
    return p


def main(argv: Sequence[str] | None = None, *, step_hook: StepHook | None = None) -> int:
    """``pldem run``; returns the exit code (see the module docstring).

    ``step_hook(record, state)`` is called after each converged step is written
    (a test hook: raising KeyboardInterrupt there acts like Ctrl-C).
    """
    from ..case import CaseError
    from ..parallel import launched_ranks
    from ..share import SERIAL, Comm

    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code) if isinstance(exc.code, int) else EXIT_USAGE
    comm: Comm = SERIAL
    if launched_ranks() > 1:  # `mpirun -n N pldem run ...`: every rank runs the session
        from ..parallel import world

        try:
            comm = world()
        except ImportError as exc:
            print(f"pldem: error: a run under mpirun needs PETSc: {exc}", file=sys.stderr)
            return EXIT_USAGE
    try:
        job = prepare(args, comm)
    except (CaseError, RunError) as exc:
        if comm.rank == 0:
            print(f"pldem: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:  # while building the model: nothing written yet
        print("pldem: interrupted before the run started", file=sys.stderr)
        return EXIT_INTERRUPTED
    if comm.rank == 0:
        for note in job.notes:
            print(f"pldem: warning: {note}", file=sys.stderr)
    session = RunSession(
        job, quiet=args.quiet, step_hook=step_hook, comm=comm, partition=args.partition
    )
    try:
        return session.execute()
    finally:
        job.release()  # execute() releases it after its last write; this covers its set-up
