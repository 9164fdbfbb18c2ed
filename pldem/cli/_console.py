"""The rich console of the commands that print tables (``pldem info``, ``pldem calibrate``).

rich ends the process with status 1 when stdout's reader goes away
(``pldem info | head``); this console raises :class:`BrokenPipeError` instead,
which :func:`pldem.cli.main` turns into a quiet end with status 141, as for a
plain ``print``.
"""

from __future__ import annotations

import errno

from rich.console import Console


class PipeConsole(Console):
    """A :class:`rich.console.Console` that reports a closed stdout as :class:`BrokenPipeError`."""

    def on_broken_pipe(self) -> None:
        """Stop printing and let :func:`pldem.cli.main` end the command quietly."""
        self.quiet = True
        raise BrokenPipeError(errno.EPIPE, "stdout closed by its reader")
