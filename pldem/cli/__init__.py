"""Command-line interface: ``pldem <command> [options]``.

Contract
--------
:func:`main` dispatches to ``pldem.cli.<command>.main(argv) -> int`` and
returns its exit code.  Command modules are imported only when chosen, so
``pldem --help`` is fast and a command whose module is missing (or cannot be
imported) fails with one ``pldem: error:`` line and exit code 2 instead of a
traceback; an interrupt (Ctrl-C) while a command starts is one line and exit
code 130.  A reader that closes stdout early (``pldem info | head``) ends the
command quietly with exit code 141 (128 + SIGPIPE, what a shell reports for a
writer killed by the closed pipe), without a traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import sys
from collections.abc import Sequence

COMMANDS: dict[str, str] = {
    "run": "run a case: solve the load history and write the output directory",
    "sweep": "run a case for a grid of --set values and tabulate the peak loads",
    "info": "validate a case and describe the model it builds, without solving",
    "plot": "plot the force-displacement curves of output directories (overlaid)",
    "calibrate": "fit the pair-law constants to a material and lattice",
}


def _parser() -> argparse.ArgumentParser:
    from .. import __version__

    listing = "\n".join(f"  {name:<10} {text}" for name, text in COMMANDS.items())
    p = argparse.ArgumentParser(
        prog="pldem",
        usage="%(prog)s [-h] [--version] command [options]",
        description="Implicit quasi-static potential-based particle method for failure of solids.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=f"commands:\n{listing}\n\nRun `pldem <command> --help` for a command's options.",
    )
    p.add_argument("--version", action="version", version=f"pldem {__version__}")
    # optional to argparse, so that its "required" message cannot name the hidden
    # remainder ("args"); a missing command is reported by _dispatch
    p.add_argument(
        "command", nargs="?", metavar="command", choices=list(COMMANDS), help="one of: %(choices)s"
    )
    p.add_argument("options", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    return p


class DefaultsHelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """``--help`` with ``(default: ...)`` after options that have a default (not None/False)."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        if action.default is None or action.default is False:
            return action.help
        return super()._get_help_string(action)


EXIT_INTERRUPTED = 130
EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE


def _stdout_closed() -> int:
    """Stdout's reader went away: send what is still buffered to /dev/null, return 141."""
    with contextlib.suppress(OSError, ValueError):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # the exit flush must not fail again
        os.close(devnull)
    return EXIT_BROKEN_PIPE


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``pldem`` script; returns the exit code.

    A Ctrl-C before a command installs its own handling (while numpy and scipy
    are imported, say) ends with one line and exit code 130, not a traceback.
    """
    try:
        code = _dispatch(argv)
        sys.stdout.flush()  # here, not at exit, where a closed pipe could not be handled
    except KeyboardInterrupt:
        print("pldem: interrupted", file=sys.stderr)
        code = EXIT_INTERRUPTED
    except BrokenPipeError:  # `pldem info | head`: the reader has all it wanted
        code = _stdout_closed()
    if code == EXIT_INTERRUPTED and argv is None:
        # As the `pldem` script, exit with 130 now: CPython would otherwise kill itself with
        # SIGINT at exit whenever the interrupt had crossed an exec() of a string (a flag set
        # by PyRun_String, as in scipy's imports), however the interrupt was handled.
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    return code


def _dispatch(argv: Sequence[str] | None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = _parser()
    try:
        ns = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version, usage errors
        return int(exc.code or 0) if isinstance(exc.code, int) else 2
    if ns.command is None:
        parser.print_usage(sys.stderr)
        print(f"pldem: error: give a command: {', '.join(COMMANDS)}", file=sys.stderr)
        return 2
    module_name = f"{__name__}.{ns.command}"
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        if isinstance(exc, ModuleNotFoundError) and exc.name == module_name:
            reason = "is not available in this installation"
        else:
            reason = f"cannot be loaded ({exc})"
        print(f"pldem: error: command {ns.command!r} {reason}", file=sys.stderr)
        return 2
    return int(module.main(ns.options) or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
