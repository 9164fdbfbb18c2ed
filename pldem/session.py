"""A run session: validation, the output directory, the load loop, checkpoints.

Contract
--------
:func:`prepare` validates a case and its output directory (nothing is
written on failure; :class:`RunError` carries the one-line message).
:class:`RunSession` then drives a :class:`~pldem.loading.LoadHistoryRunner`,
writes the files of :mod:`pldem.output` atomically as it goes, checkpoints at
load targets, and maps the outcome to an exit code (``EXIT_*``).  The CLI
(:mod:`pldem.cli.run`) is a thin layer over this module.

The same session runs a serial run and every rank of ``mpirun -n N pldem run``
(``comm``, a :class:`pldem.share.Comm`): every rank builds the case once and
runs the same load loop; rank 0 prepares the directory and writes every file
(the VTU and the checkpoint hold the gathered global state, so they are the
files of a serial run and a checkpoint resumes with any number of ranks).  All
gathers happen at points every rank reaches in the same order (each step, each
target boundary), and an interrupt is agreed at the end of a step.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import logging
import re
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from . import __version__
from ._toml import tomllib
from .case_schema import printable
from .checkpoint import (
    Checkpoint,
    CheckpointError,
    check_matches,
    fingerprint,
    load_latest_checkpoint,
    previous_path,
    save_checkpoint,
)
from .crack import crack_columns
from .dynamic_run import make_explicit
from .equilibrium import NewtonReport, make_equilibrium
from .files import UnusableFileError, read_text
from .loading import LoadHistoryRunner, StepRecord
from .model import Model
from .outdir import (
    MANIFEST_NAME,
    DirectoryInUseError,
    OutputLock,
    clear_outputs,
    foreign_entries,
    has_manifest,
    is_empty,
    lock_directory,
    write_manifest,
)
from .output import (
    COLUMNS_NAME,
    EXODUS_DIR,
    VTU_DIR,
    AtomicLogHandler,
    BackgroundWriter,
    PvdEntry,
    atomic_write,
    broken_mesh,
    broken_vtu_name,
    check_finite_row,
    columns_text,
    exodus_name,
    history_columns,
    history_text,
    peak_index,
    peak_load,
    plot_force_displacement,
    pvd_text,
    removals_text,
    state_mesh,
    vtu_name,
    write_exodus,
    write_vtu,
)
from .overrides import parse_overrides
from .progress import RunProgress
from .share import SERIAL, Comm
from .state import State

if TYPE_CHECKING:  # the case module is imported when a run is prepared
    from .case import Case, Setup

log = logging.getLogger("pldem.run")

EXIT_OK, EXIT_STOPPED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130
EXIT_OUTPUT = 74
"""Writing the output failed during the run (a full disk, a directory made read-only):
``EX_IOERR`` of ``sysexits.h``, distinct from 1 (the solver gave up)."""
FLUSH_SECONDS = 1.0
"""Text files and the checkpoint are rewritten at most this often (and at the end):
each rewrite is a whole file, so per-step rewrites would cost O(steps^2)."""

StepHook = Callable[[StepRecord, State], None]


def run_options(setup) -> str:
    """The settings besides the model that fix a history, as text for the fingerprint."""
    options = (setup.linear_solver, setup.newton, setup.fracture, setup.stepping, setup.control)
    dynamics = getattr(setup, "dynamics", None)  # an explicit run: its options and step too
    return repr(options if dynamics is None else (*options, dynamics))


class RunError(Exception):
    """A problem reported as one ``pldem: error:`` line with exit code 2."""


# -- preparation: validation and the output directory ---------------------------
@dataclass(frozen=True)
class Job:
    """A validated run: setup, case, output directory and optional checkpoint.

    ``lock`` is the held lock of the output directory (:mod:`pldem.outdir`);
    :meth:`release` it when the run's last write is done.  ``notes`` are
    warnings for the run log (a stale lock taken over, a checkpoint fallen
    back to).
    """

    setup: Setup
    case: Case
    outdir: Path
    checkpoint: Checkpoint | None
    lock: OutputLock | None = None
    notes: tuple[str, ...] = ()

    def release(self) -> None:
        """Release the output directory's lock (idempotent)."""
        if self.lock is not None:
            self.lock.release()


def _same_effective(case: Case, saved_text: str) -> bool:
    """Whether the overridden ``case`` is the document of ``saved_text`` (comments aside)."""
    if not case.overrides:
        return False
    try:
        return tomllib.loads(case.text) == tomllib.loads(saved_text)
    except tomllib.TOMLDecodeError:
        return False


def _same_document(a: str, b: str) -> bool:
    try:
        return tomllib.loads(a) == tomllib.loads(b)
    except tomllib.TOMLDecodeError:
        return False


def _make_directory(outdir: Path) -> bool:
    """Create ``outdir`` if needed; whether it was created here."""
    if outdir.exists() or outdir.is_symlink():
        if not outdir.is_dir():
            raise RunError(f"output path {outdir} exists and is not a directory")
        return False
    try:
        outdir.mkdir(parents=True)
    except FileExistsError:  # another run created it meanwhile: the lock decides
        return False
    except OSError as exc:
        raise RunError(f"cannot write output directory {outdir}: {exc.strerror or exc}") from None
    return True


def _lock(outdir: Path) -> OutputLock:
    try:
        return lock_directory(outdir)
    except DirectoryInUseError as exc:
        raise RunError(str(exc)) from None
    except OSError as exc:
        raise RunError(f"cannot lock output directory {outdir}: {exc.strerror or exc}") from None


def _lock_notes(lock: OutputLock) -> tuple[str, ...]:
    if lock.stale_pid is None:
        return ()
    return (f"took over the stale lock of pid {lock.stale_pid} (that run had died)",)


def _list(names: list[str], limit: int = 3) -> str:
    more = f" and {len(names) - limit} more" if len(names) > limit else ""
    return ", ".join(names[:limit]) + more


def _prepare_fresh(outdir: Path, force: bool, text: str) -> tuple[str, ...]:
    """Check, and with ``force`` clear, the locked ``outdir``; then write the manifest and case.

    Returns notes for the log (foreign files ``--force`` left in place).
    """
    notes: tuple[str, ...] = ()
    if not is_empty(outdir):
        if not force:
            raise RunError(
                f"output directory {outdir} exists; use --force to overwrite it "
                "or --resume to continue it"
            )
        if not has_manifest(outdir):
            # no manifest (an older pldem, or not pldem): wipe only if nothing else is there
            foreign = foreign_entries(outdir)
            if foreign:
                raise RunError(
                    f"output directory {outdir} holds files pldem did not write "
                    f"({_list(foreign)}); refusing to wipe it"
                )
            if not (outdir / "case.toml").is_file():
                raise RunError(
                    f"output directory {outdir} is not empty and holds no pldem output; "
                    "refusing to wipe it"
                )
        try:
            kept = clear_outputs(outdir)  # pldem's files only: foreign ones stay
        except OSError as exc:
            raise RunError(f"cannot wipe output directory {outdir}: {exc}") from None
        if kept:
            notes = (f"--force kept what pldem did not write: {_list(kept, 10)}",)
    try:
        write_manifest(outdir, __version__)
        (outdir / VTU_DIR).mkdir(exist_ok=True)
        atomic_write(outdir / "case.toml", text)
    except OSError as exc:
        raise RunError(f"cannot write output directory {outdir}: {exc.strerror or exc}") from None
    return notes


def _undo_fresh(outdir: Path) -> None:
    """Remove what a failed preparation wrote into a directory it had created."""
    with contextlib.suppress(OSError):
        clear_outputs(outdir)
        (outdir / MANIFEST_NAME).unlink(missing_ok=True)
        outdir.rmdir()


def _prepare_resume(args: argparse.Namespace, case, outdir: Path, writes: bool) -> tuple:
    """(setup, case, checkpoint, notes) of a resume from the locked ``outdir``.

    A case (``CASE`` or ``--set``) that differs from the saved one only in its load
    history past the checkpoint extends the run (:mod:`pldem.extension`): the saved
    ``case.toml`` is then replaced by the extended case.
    """
    from .case import build_setup, parse_case

    saved = outdir / "case.toml"
    try:
        text = read_text(saved)
    except UnusableFileError as exc:
        if exc.missing:
            raise RunError(f"nothing to resume: {saved} not found") from None
        raise RunError(f"cannot resume: {saved} {exc.reason}") from None
    overrides = parse_overrides(getattr(args, "set", None))
    new_case = None
    if args.case is not None and case.text != text and not _same_effective(case, text):
        new_case = case
    if args.case is None and overrides:
        new_case = parse_case(text, str(saved), overrides)
    if new_case is not None and _same_document(new_case.text, text):
        new_case = None  # comments aside, or overrides that repeat the saved values
    extended = None
    if new_case is not None:
        extended = _extension_keys(text, new_case, saved)
    case = parse_case(text, str(saved))
    setup = build_setup(case)
    notes: tuple[str, ...] = ()
    try:
        ck, fallback = load_latest_checkpoint(outdir / "checkpoint.npz")
        check_matches(ck, setup.model, setup.load_factors, run_options(setup))
        if new_case is not None:
            from .extension import extend_checkpoint

            new_setup = build_setup(new_case)
            options = run_options(new_setup)
            if options != run_options(setup):
                raise RunError(
                    f"{_key_list(extended)}: changes the solver, fracture or stepping settings; "
                    "resume uses the case it started with"
                )
            ck = extend_checkpoint(ck, setup, new_setup, new_case.data, options, extended or ())
            check_matches(ck, new_setup.model, new_setup.load_factors, options)
            old_end = setup.load_factors[-1] if setup.load_factors.size else 0.0
            notes = (
                f"extended the load history ({_key_list(extended)}): {setup.load_factors.size} "
                f"targets to {new_setup.load_factors.size}, continuing from step {ck.state.step} "
                f"(load factor {ck.state.load_factor:.6g}, {old_end:.6g} of the saved case)",
            )
            case, setup = new_case, new_setup
    except CheckpointError as exc:
        raise RunError(str(exc)) from None
    if fallback:
        notes += (
            f"{fallback}; resuming from the previous checkpoint "
            f"{previous_path(outdir / 'checkpoint.npz').name} (step {ck.state.step})",
        )
    if writes and not has_manifest(outdir):  # an output of an older pldem: mark it as pldem's
        with contextlib.suppress(OSError):
            write_manifest(outdir, __version__)
    if writes and new_case is not None:  # the output's case.toml is the case its files follow
        try:
            atomic_write(saved, case.text)
        except OSError as exc:
            raise RunError(f"cannot write {saved}: {exc.strerror or exc}") from None
    return setup, case, ck, notes


def _serial_only(setup: Setup, distributed: bool) -> None:
    if distributed and setup.contact is not None:  # implicit or explicit: the pair table grows
        raise RunError("contact.search = true is serial only for now; run it without mpirun")


def _key_list(keys: Sequence[str] | None) -> str:
    return ", ".join(keys or ()) or "the load history"


def _extension_keys(text: str, new_case, saved: Path) -> list[str]:
    """The keys ``new_case`` changes in the saved case; refuses those an extension may not."""
    from .extension import changed_keys, refused_key

    keys = changed_keys(tomllib.loads(text), tomllib.loads(new_case.text))
    bad = refused_key(keys)
    if bad is not None:
        raise RunError(
            f"{bad} differs from {saved}; a resumed run may change only its load history "
            "(loading.steps, loading.load_factors, supports[i].displacement) and output.*"
        )
    return keys


def _prepare(args: argparse.Namespace, writes: bool, distributed: bool = False) -> Job:
    """Build the job; only with ``writes`` is the output directory locked and prepared.

    The directory is locked (:func:`pldem.outdir.lock_directory`) before it is
    inspected, so two runs never share it; on any failure the lock is released
    and nothing is left behind.
    """
    from .case import build_setup, read_case

    overrides = parse_overrides(getattr(args, "set", None))
    # resuming without CASE: the overrides are checked against the saved case instead
    case = read_case(args.case, () if args.resume and args.case is None else overrides)
    if args.output is not None and not str(args.output).strip():
        raise RunError(
            f"-o/--output is empty ({args.output!r}); give a directory, or leave -o out "
            "to use the case's output.directory"
        )
    outdir = Path(args.output or str(case.output.directory))  # a parsed case always has one
    if args.resume:
        if not outdir.is_dir():
            raise RunError(f"nothing to resume: {outdir / 'case.toml'} not found")
        lock = _lock(outdir) if writes else None
        try:
            setup, case, ck, notes = _prepare_resume(args, case, outdir, writes)
            _serial_only(setup, distributed)
        except BaseException:
            if lock is not None:
                lock.release()
            raise
        held = _lock_notes(lock) if lock is not None else ()
        return Job(setup, case, outdir, ck, lock, held + notes)
    setup = build_setup(case)
    _serial_only(setup, distributed)
    if not writes:
        return Job(setup, case, outdir, None)
    created = _make_directory(outdir)
    lock = _lock(outdir)
    try:
        notes = _prepare_fresh(outdir, args.force, case.text)
    except BaseException:
        if created:
            _undo_fresh(outdir)
        lock.release()
        raise
    return Job(setup, case, outdir, None, lock, _lock_notes(lock) + notes)


def prepare(args: argparse.Namespace, comm: Comm = SERIAL) -> Job:
    """Validate the case and the output directory; raises :class:`RunError` or CaseError.

    Every rank of ``comm`` builds the case (once); rank 0 alone prepares the
    directory.  A problem on any rank is raised on every rank, as rank 0's (or
    the first rank's) one-line message, before anything is written.
    """
    if comm.size == 1:
        return _with_case_notes(_prepare(args, writes=True))
    from .case import CaseError

    job, error = None, ""
    try:
        job = _prepare(args, writes=comm.rank == 0, distributed=True)
    except (CaseError, RunError) as exc:
        error = str(exc)
    errors = comm.gather(error)
    first = comm.bcast(next((e for e in errors if e), "") if errors is not None else "")
    if first:
        raise RunError(first)
    assert job is not None
    return _with_case_notes(job)


def _with_case_notes(job: Job) -> Job:
    """``job`` with the warnings about its case (:attr:`pldem.case.Setup.notes`) first."""
    if not job.setup.notes:
        return job
    return dataclasses.replace(job, notes=tuple(job.setup.notes) + job.notes)


# -- interrupts -----------------------------------------------------------------
class InterruptGuard:
    """SIGINT/SIGTERM become KeyboardInterrupt, but never in the middle of a write.

    Outside :meth:`critical` a signal raises at once (a long Newton solve is
    abandoned; the run resumes from its last checkpoint).  Inside, it is
    remembered and raised when the outermost critical section ends.

    ``deferred`` (distributed runs): a signal is only remembered, and
    :meth:`agreed` tells every rank at once, at the end of a step, that one of
    them was interrupted (a rank that stopped alone would leave the others
    waiting in a reduction).
    """

    def __init__(self, deferred: bool = False) -> None:
        self.deferred = deferred
        self.depth = 0
        self.pending = False
        self.signum: int | None = None
        self._previous: dict[int, Any] = {}

    def _handler(self, signum: int, frame) -> None:
        self.signum = signum
        if self.depth or self.deferred:
            self.pending = True
            return
        raise KeyboardInterrupt

    def install(self) -> None:
        """Install the handlers (main thread only)."""
        if threading.current_thread() is not threading.main_thread():
            return  # signal handlers can only be set from the main thread
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._previous[sig] = signal.signal(sig, self._handler)

    def restore(self) -> None:
        """Put the previous handlers back."""
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous.clear()

    def agreed(self, comm: Comm) -> bool:
        """Whether any rank was interrupted (collective in deferred mode)."""
        if not self.deferred:
            return False
        return not comm.all(not self.pending)

    @contextlib.contextmanager
    def critical(self) -> Iterator[None]:
        """A section that a signal does not interrupt (it is raised at its end)."""
        self.depth += 1
        try:
            yield
        finally:
            self.depth -= 1
        if self.depth == 0 and self.pending and not self.deferred:
            self.pending = False
            raise KeyboardInterrupt


# -- the run ----------------------------------------------------------------------
@dataclass
class ResumePoint:
    """The latest converged state at a target boundary and the outputs up to it."""

    state: State
    n_rows: int
    n_removals: int
    n_vtu: int
    next_target: int
    solver: dict = field(default_factory=dict)


class RunSession:
    """One execution of a :class:`Job` (fresh or resumed); :meth:`execute` returns the exit code.

    Parameters
    ----------
    job : Job
    quiet : bool
        No progress display and no summary line.
    step_hook : callable, optional
        Called as ``step_hook(record, state)`` after each converged step has
        been written (tests raise KeyboardInterrupt from it).
    comm : Comm
        The ranks of a distributed run (default: one process).
    partition : str
        Partition method of a distributed run.
    """

    def __init__(
        self,
        job: Job,
        quiet: bool = False,
        step_hook: StepHook | None = None,
        comm: Comm = SERIAL,
        partition: str = "auto",
    ) -> None:
        self.job = job
        self.setup = job.setup
        self.targets = np.asarray(job.setup.load_factors, dtype=float)
        self.out = job.outdir
        self.comm = comm
        self.root = comm.rank == 0  # the rank that writes
        self.partition = partition
        self.quiet = quiet or not self.root
        self.display = not quiet  # the same on every rank (collective reactions for the bar)
        self.step_hook = step_hook
        self.guard = InterruptGuard(deferred=comm.size > 1)
        self.fingerprint = fingerprint(self.model, self.targets, run_options(job.setup))
        self.rows: list[dict] = []
        self.vtu: list[PvdEntry] = []
        self.formats = job.case.output.formats
        self._broken: list[int] = []  # pair indices of the removals, in order (crack columns)
        self.last_written_step = -1
        self.resume_point: ResumePoint | None = None
        self._saved_point: ResumePoint | None = None
        self._last_flush = 0.0
        self._columns_written = ""
        self.case_units: dict[str, str] = dict(job.case.data.get("units", {}))
        # the units of the case's [units] in every printed and logged label
        self.mm = printable(self.case_units.get("length", "mm"))
        self.N = printable(self.case_units.get("force", "N"))
        self.MPa = printable(self.case_units.get("stress", "MPa"))
        # ... and as they go into a logging format string
        self.log_mm, self.log_N, self.log_MPa = (
            u.replace("%", "%%") for u in (self.mm, self.N, self.MPa)
        )
        self.t0 = time.perf_counter()
        self._step_started = self.t0

    @property
    def model(self) -> Model:
        """The whole model: the case's, or the runner's once the contact search grew its table."""
        runner = getattr(self, "runner", None)
        return self.setup.model if runner is None else runner.reference

    # -- bookkeeping ----------------------------------------------------------
    def next_target(self, load_factor: float) -> int:
        """Number of targets reached at ``load_factor`` (the runner's 1e-15 tolerance).

        Under opening control the targets, and the value passed, are openings.
        """
        return int(np.searchsorted(self.targets, load_factor + 1e-15, side="right"))

    def targets_done(self, state: State) -> int:
        """Targets reached at ``state``, for the progress display.

        Past a switch from force to load control (docs/model.md, section 12) the runner's
        targets are values of ``w``: the count is of those left, from the end.
        """
        p = self.runner.progress(state)
        if self.runner.switched is None:
            return self.next_target(p)
        left = int(np.count_nonzero(self.runner.targets > p + 1e-15))
        return max(0, self.targets.size - left)

    def at_boundary(self, load_factor: float) -> bool:
        """Whether ``load_factor`` is one of the targets (or the start, 0)."""
        k = self.next_target(load_factor)
        return load_factor == 0.0 or (k > 0 and abs(self.targets[k - 1] - load_factor) <= 1e-15)

    def mark(self, state: State) -> None:
        """Remember ``state`` as the resume point if it sits at a target boundary.

        Collective: every rank passes every step here; at a boundary the state
        and the load path are gathered (rank 0 keeps them).
        """
        progress = self.runner.progress(state)
        if self.runner.switched is not None:
            return  # past the switch to load control a resume redoes it from the last mark
        if self.at_boundary(progress):
            st = self.runner.global_state(state).without_caches()
            self.resume_point = ResumePoint(
                st,
                len(self.rows),
                len(self.runner.removals),
                len(self.vtu),
                self.next_target(progress),
                self.runner.snapshot(),
            )

    def checkpoint(self, status: str, reason: str = "") -> Checkpoint:
        """The :class:`~pldem.checkpoint.Checkpoint` of the resume point, with ``status``."""
        rp = self.resume_point
        assert rp is not None
        return Checkpoint(
            state=rp.state,
            removals=self.runner.removals[: rp.n_removals],
            history=self.rows[: rp.n_rows],
            vtu=self.vtu[: rp.n_vtu],
            next_target=rp.next_target,
            fingerprint=self.fingerprint,
            status=status,
            stopped_reason=reason,
            info={"pldem": __version__, "case": self.job.case.source},
            solver=rp.solver,
        )

    def crack_row(self, state: State) -> dict[str, float]:
        """The crack columns of ``state``'s history row (:func:`pldem.crack.crack_columns`)."""
        removals = self.runner.removals
        self._broken.extend(r.bond for r in removals[len(self._broken) :])
        bonds = np.asarray(self._broken[: len(removals)], dtype=np.int64)
        return crack_columns(self.model, bonds, state.dissipated)

    # -- writes ---------------------------------------------------------------
    def write_vtu(self, state: State) -> None:
        """Queue the VTU of ``state`` (gathered: collective); :meth:`flush` waits for it."""
        gstate = self.runner.global_state(state)
        name = vtu_name(state.step)
        if self.root:
            mesh = state_mesh(self.model, gstate)
            if self.owners is not None:  # distributed: which rank computed each particle
                mesh.point_data["rank"] = self.owners
            if "vtu" in self.formats:
                self.writer.submit(write_vtu, self.out / name, mesh)
                broken = broken_mesh(self.model, gstate, self.runner.removals)
                self.writer.submit(write_vtu, self.out / broken_vtu_name(state.step), broken)
            if "exodus" in self.formats:
                self.writer.submit(write_exodus, self.out / exodus_name(state.step), mesh)
        self.vtu.append(PvdEntry(state.step, float(state.load_factor), name))
        self.last_written_step = state.step

    def flush(self, status: str = "running", reason: str = "", force: bool = False) -> None:
        """Rewrite the text files (and the checkpoint, if the resume point moved); rank 0 only."""
        now = time.perf_counter()
        if not self.root or (not force and now - self._last_flush < FLUSH_SECONDS):
            return
        self.writer.wait()  # the PVD and the checkpoint list only VTUs already on disk
        atomic_write(self.out / "history.csv", history_text(self.rows))
        columns = columns_text(history_columns(self.rows[0] if self.rows else {}), self.case_units)
        if columns != self._columns_written:  # the sidecar changes only with the columns
            atomic_write(self.out / COLUMNS_NAME, columns)
            self._columns_written = columns
        # removals of converged steps only: a step cut short by an interrupt has appended some
        atomic_write(
            self.out / "removals.csv",
            removals_text(self.runner.removals[: self.n_removals], self.model),
        )
        if "vtu" in self.formats:
            atomic_write(self.out / "result.pvd", pvd_text(self.vtu))
            broken = [PvdEntry(e.step, e.load_factor, broken_vtu_name(e.step)) for e in self.vtu]
            atomic_write(self.out / "broken.pvd", pvd_text(broken))
        moved = self.resume_point is not self._saved_point
        if force or moved:
            # an unmoved point is rewritten in place (status only): the previous file
            # must stay the last *other* resume point, the one a torn write falls back to
            save_checkpoint(
                self.out / "checkpoint.npz", self.checkpoint(status, reason), rotate=moved
            )
            self._saved_point = self.resume_point
        if self.log_handler is not None:
            self.log_handler.flush()
        self._last_flush = time.perf_counter()

    def write_plot(self) -> None:
        """Write force_displacement.png (rank 0)."""
        if not self.root:
            return
        cols = {k: np.array([float(r[k]) for r in self.rows]) for k in ("displacement", "reaction")}
        png = self.out / "force_displacement.png"
        plot_force_displacement(cols, png, self.job.case.title, units=self.case_units)

    # -- logging --------------------------------------------------------------
    def log_header(self) -> None:
        """Log the model, calibration, solver and loading of the run."""
        s, m = self.setup, self.model
        case = self.job.case
        log.info("pldem %s run: case %s (%s)", __version__, case.source, case.title or "untitled")
        log.info(
            "model: %d particles (%dD), %d pairs, %d bonded; %d prescribed DOFs",
            m.particles.count,
            m.dim,
            m.pairs.count,
            int(np.count_nonzero(m.pairs.bonded)),
            m.layout.prescribed.size,
        )
        ps = case.particles
        if ps.irregular:
            log.info(
                f"particles: %s, seed %d, disorder %g spacings (spacing %.6g {self.log_mm})",
                ps.arrangement,
                ps.seed,
                ps.disorder,
                m.particles.spacing,
            )
        cal = s.calibration
        if cal.method == "homogenisation":
            log.info("calibration measured by homogenisation on %d periodic samples", cal.samples)
        log.info(
            f"calibration: K0 %.6g {self.log_N}/{self.log_mm}, critical strain %.6g, "
            f"E %.6g {self.log_MPa}, f_t %.6g {self.log_MPa}",
            cal.K0,
            cal.critical_strain,
            cal.youngs_modulus,
            cal.tensile_strength,
        )
        if self.comm.size > 1:
            owned = self.comm.gather(self.runner.share.n_owned)
            log.info("distributed over %d ranks (%s partition): owned particles %s",
                     self.comm.size, self.partition, owned)  # fmt: skip
        log.info("linear solver: %s", self.runner.equilibrium.describe())
        log.info("newton: %s", s.newton)
        log.info("fracture: %s", s.fracture)
        log.info("stepping: %s", s.stepping)
        name, comp, value = self.runner.loaded
        log.info(
            "loading: %d targets in (%.6g, %.6g]; loaded set %r, axis %s, "
            f"%.6g {self.log_mm} at load 1",
            self.targets.size,
            0.0,
            self.targets[-1] if self.targets.size else 0.0,
            name,
            "xyz"[comp],
            value,
        )
        log.info("output: %s (VTU every %d steps)", self.out, s.output.every)

    def log_step(self, rec: StepRecord) -> None:
        """Log one converged step with its wall time."""
        now = time.perf_counter()
        log.info(
            f"step %d: load factor %.6g, displacement %.6g {self.log_mm}, "
            f"reaction %.6g {self.log_N}, newton %d, rounds %d, broken %d (+%d), cutbacks %d, "
            "free fragments %d (%.3f s)",
            rec.step,
            rec.load_factor,
            rec.displacement,
            rec.reaction,
            rec.newton_iterations,
            rec.fracture_rounds,
            rec.broken_bonds,
            rec.broken_now,
            rec.cutbacks,
            rec.free_fragments,
            now - self._step_started,
        )
        self._step_started = now

    # -- driver ---------------------------------------------------------------
    def make_runner(self, progress: RunProgress) -> LoadHistoryRunner:
        """The load loop of the job on this process's share (restored from a checkpoint)."""
        s = self.setup
        ck = self.job.checkpoint

        def on_solve(rep: NewtonReport) -> None:
            progress.solve(rep.iterations, rep.residuals[-1] if rep.residuals else None)

        if s.dynamics is not None:  # an explicit run: the share and ghost exchange, no solver
            eq: Any = make_explicit(self.model, self.comm, self.partition)
        else:
            eq = make_equilibrium(
                self.model, s.linear_solver, s.newton, self.comm, self.partition, on_solve
            )
        runner = s.make_runner(
            self.targets,
            equilibrium=eq,
            state=ck.state if ck else None,
            removals=ck.removals if ck else None,
        )
        if ck is not None:
            runner.restore(ck.solver)  # the factor and load path the uninterrupted run had

        def on_round(rounds: int, broken: int, state: State) -> None:
            progress.round(rounds, broken, runner.load(state)[1])

        if self.display:  # the reaction is a reduction: every rank or none computes it
            runner.on_round = on_round
        return runner

    def start(self) -> None:
        """Write the start state (fresh) or take up the checkpoint's (resumed)."""
        ck = self.job.checkpoint
        if ck is None:
            st = self.runner.state
            self.rows = [self.runner.record(st, 0, 0, 0, 0).row() | self.crack_row(st)]
            self.write_vtu(st)
            self.mark(st)
            return
        self.rows = list(ck.history)
        self.vtu = list(ck.vtu)
        self.last_written_step = self.vtu[-1].step if self.vtu else -1
        self.mark(self.runner.state)
        self._saved_point = None
        if self.root:
            # VTUs past the checkpoint (and temporaries of a killed write) are recomputed
            pattern = re.compile(r"(?:step|broken)_(\d+)\.(?:vtu|e)$")
            for d in (self.out, self.out / VTU_DIR, self.out / EXODUS_DIR):
                for f in d.glob(".*.tmp"):
                    f.unlink(missing_ok=True)
            stale = [*(self.out / VTU_DIR).glob("*_*.vtu"), *(self.out / EXODUS_DIR).glob("*.e")]
            for f in stale:
                mt = pattern.search(f.name)
                if mt and int(mt.group(1)) > ck.state.step:
                    f.unlink(missing_ok=True)
        log.info(
            "resumed from checkpoint (%s) at step %d, load factor %.6g, next target %d of %d",
            ck.status,
            ck.state.step,
            ck.state.load_factor,
            ck.next_target + 1,
            self.targets.size,
        )

    def execute(self) -> int:
        """Run to the end; returns the exit code (the same on every rank)."""
        pkg_log = logging.getLogger("pldem")
        saved = (pkg_log.level, pkg_log.propagate)
        self.log_handler = AtomicLogHandler(self.out / "run.log") if self.root else None
        self.writer = BackgroundWriter()
        if self.log_handler is not None:
            pkg_log.addHandler(self.log_handler)
        pkg_log.setLevel(logging.INFO if self.root else logging.CRITICAL)
        pkg_log.propagate = False  # the progress display owns stderr during the run
        # numpy's RuntimeWarnings of rejected trial states go to run.log, not over the display
        warn_log = logging.getLogger("py.warnings")
        warn_saved = warn_log.propagate
        if self.log_handler is not None:
            warn_log.addHandler(self.log_handler)
        warn_log.propagate = False
        logging.captureWarnings(True)
        self.guard.install()
        try:
            return self._execute()
        except OSError as exc:
            print(f"pldem: error: writing output failed: {printable(str(exc))}", file=sys.stderr)
            log.error("writing output failed: %s", exc)
            self.abort_others(EXIT_OUTPUT)
            return EXIT_OUTPUT
        finally:
            with contextlib.suppress(OSError):
                self.writer.close()
            self.guard.restore()
            logging.captureWarnings(False)
            warn_log.propagate = warn_saved
            if self.log_handler is not None:
                warn_log.removeHandler(self.log_handler)
                pkg_log.removeHandler(self.log_handler)
                with contextlib.suppress(OSError):
                    self.log_handler.close()
            pkg_log.setLevel(saved[0])
            pkg_log.propagate = saved[1]
            self.job.release()  # after the last write: the directory is free for the next run

    def abort_others(self, code: int = EXIT_STOPPED) -> None:
        """A failure on one rank that the others cannot follow ends them all."""
        abort = getattr(self.comm, "abort", None)
        if self.comm.size > 1 and abort is not None:
            sys.stderr.flush()
            abort(code)

    def _execute(self) -> int:
        ck = self.job.checkpoint
        if ck is not None and ck.status == "finished":
            self.say(f"{self.out}: run already finished; nothing to resume")
            return EXIT_OK
        every = max(1, int(self.setup.output.every))
        done = ck.next_target if ck else 0
        plain_every = max(1, round(self.targets.size / 20))
        progress = RunProgress(
            self.targets.size, done, self.quiet, plain_every=plain_every, force_unit=self.N
        )
        self.progress = progress
        interrupted = False
        last: State | None = None
        try:
            with self.guard.critical():
                self.runner = self.make_runner(progress)
                share = self.runner.share
                self.owners = share.owners() if share.distributed else None
                self.n_removals = len(self.runner.removals)
                self.log_header()
                for note in self.job.notes:
                    log.warning("%s", note)
                self.start()
                for row in self.rows:  # the peak so far, of a resumed run too
                    progress.seen(int(row["step"]), float(row["reaction"]))
                self.flush(force=True)
            last = self.runner.state
            self._step_started = time.perf_counter()
            with progress:

                def on_event(kind: str, info: dict) -> None:
                    text = f"{kind} at load factor {info['load_factor']:.6g}: {info['reason']}"
                    log.info("%s", text)
                    progress.message(text)

                for rec, st in self.runner.steps(on_event):
                    with self.guard.critical():
                        row = rec.row() | self.crack_row(st)
                        check_finite_row(row, f"step {rec.step}")  # a NaN is never written
                        last = st
                        self.rows.append(row)
                        self.n_removals = len(self.runner.removals)
                        self.log_step(rec)
                        if st.step % every == 0:
                            self.write_vtu(st)
                        self.mark(st)
                        self.flush()
                    progress.step(
                        st.step,
                        st.load_factor,
                        self.targets_done(st),
                        rec.newton_iterations,
                        rec.broken_bonds,
                        rec.reaction,
                        rec.fracture_rounds,
                        rec.broken_now,
                    )
                    if self.step_hook is not None:
                        self.step_hook(rec, st)
                    if self.guard.agreed(self.comm):
                        raise KeyboardInterrupt
        except KeyboardInterrupt:
            interrupted = True
        except OSError:
            raise  # output trouble: reported by execute()
        except Exception as exc:  # a crash in the solver: keep what converged, say why
            self.guard.depth += 1
            return self.finish_crashed(exc)
        self.guard.depth += 1  # from here on signals wait: the final writes must complete
        if interrupted:
            return self.finish_interrupted()
        reason = self.runner.stopped_reason
        if last is not None and last.step != self.last_written_step:
            self.write_vtu(last)
        assert last is not None  # the start state at least
        if not reason:
            self.mark(last)
        status = "stopped" if reason else "finished"
        if reason:
            log.error("solver gave up: %s", reason)
        self.log_summary(status)
        self.flush(status, reason, force=True)
        self.write_plot()
        if reason:
            if self.root:
                print(f"pldem: solver gave up: {reason}", file=sys.stderr)
            self.say(f"results up to step {last.step} kept in {self.out}")
            return EXIT_STOPPED
        self.say(self.summary_line())
        return EXIT_OK

    def finish_interrupted(self) -> int:
        """Write the checkpoint of an interrupted run and say how to resume it."""
        names = {int(signal.SIGTERM): "SIGTERM", int(signal.SIGINT): "SIGINT"}
        name = names.get(self.guard.signum or 0, "")
        rp = self.resume_point
        assert rp is not None  # marked at the start
        log.warning(
            "interrupted%s after step %d; checkpoint at step %d (load factor %.6g)",
            f" by {name}" if name else "",
            self.rows[-1]["step"] if self.rows else 0,
            rp.state.step,
            rp.state.load_factor,
        )
        self.flush("interrupted", force=True)
        with contextlib.suppress(Exception):
            self.write_plot()
        if self.root:
            print(
                f"pldem: interrupted; checkpoint at step {rp.state.step}. "
                f"Continue with: pldem run --resume -o {self.out}",
                file=sys.stderr,
            )
        return EXIT_INTERRUPTED

    def finish_crashed(self, exc: Exception) -> int:
        """Keep what converged after an unexpected error and say where the traceback is."""
        log.error("run failed", exc_info=exc)
        if self.resume_point is not None and getattr(self, "runner", None) is not None:
            with contextlib.suppress(Exception):
                self.flush("interrupted", force=True)
        print(
            f"pldem: error: run failed: {type(exc).__name__}: {exc} (traceback in "
            f"{self.out / 'run.log'}; results and checkpoint up to the last converged step kept)",
            file=sys.stderr,
        )
        self.abort_others()
        return EXIT_STOPPED

    # -- summaries ------------------------------------------------------------
    def stats(self) -> tuple[float, float, int, int]:
        """Peak reaction (N), final reaction (N), broken bonds and steps of the history.

        The peak is :func:`~pldem.output.peak_load` of ``reaction`` (largest in magnitude:
        beams are pushed, with negative reactions), the definition of docs/output.md.
        """
        F = [float(r["reaction"]) for r in self.rows]
        broken = int(self.rows[-1]["broken_bonds"]) if self.rows else 0
        steps = int(self.rows[-1]["step"]) if self.rows else 0
        return (peak_load(F), F[-1] if F else 0.0, broken, steps)

    def peak_step(self) -> int:
        """The step of the peak reaction (its first row of largest magnitude; 0 if none)."""
        F = [float(r["reaction"]) for r in self.rows]
        return int(self.rows[peak_index(F)]["step"]) if F else 0

    def summary_line(self) -> str:
        """The one line printed at the end of a finished run."""
        peak, final, broken, steps = self.stats()
        return (
            f"finished {steps} steps in {time.perf_counter() - self.t0:.1f} s: peak reaction "
            f"{peak:.6g} {self.N} at step {self.peak_step()}, final {final:.6g} {self.N}, "
            f"{broken} broken bonds; "
            f"output in {self.out}"
        )

    def log_summary(self, status: str) -> None:
        """Log how the run ended."""
        peak, final, broken, steps = self.stats()
        before = peak_load([float(r.get("reaction_before_fracture", 0.0)) for r in self.rows])
        log.info(
            f"%s after step %d (%.1f s wall): peak reaction %.6g {self.log_N}, final reaction "
            f"%.6g {self.log_N}, peak before fracture rounds %.6g {self.log_N}, %d broken bonds, "
            "%d Newton iterations in this session",
            status,
            steps,
            time.perf_counter() - self.t0,
            peak,
            final,
            before,
            broken,
            self.runner.equilibrium.total_iterations,
        )

    def say(self, text: str) -> None:
        """Print a ``pldem:`` line on stderr (rank 0, unless quiet)."""
        if not self.quiet and self.root:
            print(f"pldem: {text}", file=sys.stderr)
