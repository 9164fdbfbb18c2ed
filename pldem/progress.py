"""Progress display of a run on stderr.

Contract
--------
:class:`RunProgress` shows a rich progress bar when stderr is a terminal, plain
status lines every ``plain_every`` steps (or ``plain_seconds``) otherwise, and
nothing when ``quiet``.  It is fed by the run loop: :meth:`solve` after every
Newton solve and :meth:`round` after every bond-removal round (so a step with
hundreds of rounds still shows life: the rounds and bonds broken so far in the
step and the reaction after the last round), :meth:`step` after every converged
step.

The bar's fields, most important first (:data:`FIELDS`): step, targets
reached, reaction ``F``, the current step's rounds and bonds broken so far
(``round 12 +40``), all broken bonds, the bar itself, remaining time, load
factor, Newton iterations, residual, peak reaction so far, elapsed time.  Each field has a
fixed width; those that do not fit the console's width (``COLUMNS``) are left
out from the least important, so a narrow terminal shows fewer fields, each one
whole.  A plain line carries the step, reaction, rounds and bonds of the step,
and the peak so far with its step (``peak 60.2 N at step 23``).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import Any, TextIO

from .output import peak_index

FIELDS: tuple[tuple[str, str, int], ...] = (
    ("step", "step {task.fields[step]}", 9),
    ("targets", "", 10),
    ("reaction", "F={task.fields[reaction]}", 13),
    ("rounds", "round {task.fields[rounds]} +{task.fields[now]}", 14),
    ("broken", "broken={task.fields[broken]}", 12),
    ("bar", "", 13),
    ("remaining", "", 8),
    ("lf", "λ={task.fields[lf]:.3g}", 11),
    ("it", "it={task.fields[it]}", 7),
    ("res", "res={task.fields[res]}", 12),
    ("peak", "peak={task.fields[peak]}", 16),
    ("elapsed", "", 8),
)
"""The bar's fields, most important first: (name, rich format, width in characters
including the separating space)."""


def fitting_fields(width: int) -> list[str]:
    """Names of the :data:`FIELDS` that fit ``width`` characters, in display order."""
    kept: set[str] = set()
    used = 0
    for name, _, w in FIELDS:
        if used + w > width:
            break
        kept.add(name)
        used += w
    order = ("step", "bar", "targets", "lf", "it", "res", "reaction", "peak", "broken",
             "rounds", "elapsed", "remaining")  # fmt: skip
    return [name for name in order if name in kept]


class RunProgress:
    """Progress reporter.

    Parameters
    ----------
    total : int
        Number of target load factors of the run.
    done : int
        Targets already reached (resumed runs).
    quiet : bool
        Show nothing.
    stream : file, optional
        Where to write (default ``sys.stderr``).
    plain_every : int
        Plain mode: a line every this many steps ...
    plain_seconds : float
        ... or when this many seconds passed since the last line.
    force_unit : str
        The force unit of the case's ``[units]``, in the labels.
    """

    def __init__(
        self,
        total: int,
        done: int = 0,
        quiet: bool = False,
        stream: TextIO | None = None,
        plain_every: int = 10,
        plain_seconds: float = 10.0,
        force_unit: str = "N",
    ) -> None:
        self.stream = stream or sys.stderr
        self.unit = force_unit
        self.total = total
        self.done = done
        self.quiet = quiet
        self.plain_every = max(1, plain_every)
        self.plain_seconds = plain_seconds
        isatty = getattr(self.stream, "isatty", None)
        self.rich = not quiet and bool(isatty and isatty())
        self._bar: Any = None  # a rich Progress while shown
        self._task: Any = None
        self._last_line = time.perf_counter()
        self._fields: dict[str, Any] = {
            "step": 0,
            "lf": 0.0,
            "it": 0,
            "res": "-",
            "broken": 0,
            "rounds": 0,
            "now": 0,
            "reaction": "-",
            "peak": "-",
        }
        self._broken_before = 0  # broken bonds at the start of the current step
        self.peak = 0.0
        self.peak_step = 0
        self._steps: list[int] = []
        self._reactions: list[float] = []

    # -- lifecycle --------------------------------------------------------------
    def __enter__(self) -> RunProgress:
        if self.rich:
            from rich.console import Console
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeElapsedColumn,
                TimeRemainingColumn,
            )

            console = Console(file=self.stream)
            formats = {name: fmt for name, fmt, _ in FIELDS}
            made: dict[str, Callable[[], Any]] = {
                "bar": lambda: BarColumn(bar_width=12),
                "targets": MofNCompleteColumn,
                "elapsed": TimeElapsedColumn,
                "remaining": TimeRemainingColumn,
            }
            columns = [
                made[name]() if name in made else TextColumn(formats[name])
                for name in fitting_fields(console.width)
            ]
            self._bar = Progress(*columns, console=console, transient=False)
            self._bar.start()
            self._task = self._bar.add_task(
                "run", total=self.total, completed=self.done, **self._fields
            )
        return self

    def __exit__(self, *exc) -> None:
        if self._bar is not None:
            self._bar.stop()
            self._bar = None

    # -- updates ----------------------------------------------------------------
    def _force(self, value: float) -> str:
        return f"{value:.4g} {self.unit}"

    def _refresh(self) -> None:
        if self._bar is not None:
            self._bar.update(self._task, completed=self.done, **self._fields)

    def solve(self, iterations: int, residual: float | None) -> None:
        """After a Newton solve: its iterations and final relative residual."""
        self._fields["it"] = iterations
        self._fields["res"] = "-" if residual is None else f"{residual:.1e}"
        self._refresh()

    def seen(self, step: int, reaction: float) -> None:
        """Count the reaction (N) of ``step`` in the peak (also the rows of a resumed run)."""
        self._steps.append(step)
        self._reactions.append(reaction)
        k = peak_index(self._reactions)
        self.peak, self.peak_step = self._reactions[k], self._steps[k]

    def round(self, rounds: int, broken: int, reaction: float) -> None:
        """After a bond-removal round: the step's rounds and bonds so far, the reaction (N)."""
        self._fields.update(
            rounds=rounds,
            now=broken,
            broken=self._broken_before + broken,
            reaction=self._force(reaction),
        )
        self._refresh()

    def step(
        self,
        step: int,
        load_factor: float,
        done: int,
        iterations: int,
        broken: int,
        reaction: float,
        rounds: int = 0,
        broken_now: int = 0,
    ) -> None:
        """After a converged step (``done`` targets reached so far).

        ``broken`` is the total of broken bonds, ``reaction`` (N) the step's;
        ``rounds`` and ``broken_now`` the step's bond-removal rounds and bonds.
        """
        self.done = done
        self.seen(step, reaction)
        self._fields.update(
            step=step,
            lf=load_factor,
            it=iterations,
            broken=broken,
            rounds=rounds,
            now=broken_now,
            reaction=self._force(reaction),
            peak=self._force(self.peak),
        )
        self._broken_before = broken
        if self.rich:
            self._refresh()
            return
        if self.quiet:
            return
        now = time.perf_counter()
        if step % self.plain_every == 0 or now - self._last_line >= self.plain_seconds:
            self._last_line = now
            self.message(
                f"step {step} ({done}/{self.total}) load factor {load_factor:.6g} "
                f"reaction {reaction:.6g} {self.unit} newton {iterations} rounds {rounds} "
                f"broken {broken} (+{broken_now}); "
                f"peak {self.peak:.6g} {self.unit} at step {self.peak_step}"
            )

    def message(self, text: str) -> None:
        """A line above the bar (or a plain line); suppressed when quiet."""
        if self.quiet:
            return
        if self._bar is not None:
            self._bar.console.print(text, highlight=False, markup=False)
        else:
            print(f"pldem: {text}", file=self.stream, flush=True)
