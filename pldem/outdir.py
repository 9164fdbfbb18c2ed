"""The output directory of a run: one run at a time, and only pldem's files are wiped.

Contract
--------
*Lock.*  :func:`lock_directory` takes ``DIR/.pldem.lock``: it opens (or
creates) the file, takes an exclusive non-blocking ``flock`` on it and writes
its pid.  A second run into the same directory fails at once with
:class:`DirectoryInUseError` naming the holder's pid.  The kernel drops the
``flock`` when its process dies, however it dies, so a lock file left by a
killed run is *stale*: the next run takes it (and says so in its log).
:meth:`OutputLock.release` removes the file and drops the lock; a run that
finds the file replaced between its ``open`` and its ``flock`` retries, so a
release racing a new run never lets two runs hold it.

*Manifest.*  ``DIR/.pldem-manifest`` (written when a run starts) marks the
directory as pldem's and lists what pldem writes in it, :data:`OUTPUTS`:
fixed names, ``vtu/step_*``, ``vtu/broken_*`` and ``exodus/step_*`` files and the
temporaries of atomic writes.
:func:`clear_outputs` (``--force``) removes exactly the entries that match
those patterns and leaves everything else (a ``thesis.tex``, a ``sub/``
directory) where it is.  A directory without a manifest (written by an older
pldem, or not by pldem at all) is cleared only if every entry in it matches;
otherwise :func:`foreign_entries` names what would have been lost and the run
is refused.  Symbolic links are never followed or removed.
"""

from __future__ import annotations

import contextlib
import errno
import fnmatch
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

try:
    import fcntl
except ImportError:  # pragma: no cover - not on Linux
    fcntl = None  # type: ignore[assignment]

LOCK_NAME = ".pldem.lock"
MANIFEST_NAME = ".pldem-manifest"
OUTPUTS = (
    "case.toml",
    "run.log",
    "history.csv",
    "removals.csv",
    "history.json",
    "force_displacement.png",
    "result.pvd",
    "checkpoint.npz",
    "checkpoint.prev.npz",
    ".*.tmp",
    "vtu/step_*.vtu",
    "vtu/step_*.pvtu",
    "vtu/.*.tmp",
    "broken.pvd",
    "vtu/broken_*.vtu",
    "exodus/step_*.e",
    "exodus/.*.tmp",
    "crack.png",
)
"""Relative paths (fnmatch patterns) of everything pldem writes in an output directory."""
_OWN = (LOCK_NAME, MANIFEST_NAME)
_SUBDIRS = ("vtu", "exodus")


class DirectoryInUseError(Exception):
    """Another process holds the output directory's lock (one-line message)."""


@dataclass
class OutputLock:
    """The held lock of an output directory (release it once the run's last write is done).

    Attributes
    ----------
    path : Path
        The lock file.
    stale_pid : int or None
        The pid found in a lock file whose run had died (reported in the log).
    """

    path: Path
    fd: int | None
    stale_pid: int | None = None
    _inode: tuple[int, int] = field(default=(0, 0), repr=False)

    @property
    def held(self) -> bool:
        """Whether this lock is still held."""
        return self.fd is not None

    def release(self) -> None:
        """Remove the lock file (if it is still ours) and drop the lock; idempotent."""
        if self.fd is None:
            return
        with contextlib.suppress(OSError):
            st = os.stat(self.path)
            if (st.st_dev, st.st_ino) == self._inode:
                os.unlink(self.path)  # while still locked: a waiting run then retries
        with contextlib.suppress(OSError):
            os.close(self.fd)
        self.fd = None


def _read_pid(fd: int) -> int | None:
    try:
        text = os.pread(fd, 64, 0).decode("ascii", "replace").strip()
        return int(text) if text.isdigit() else None
    except (OSError, ValueError):
        return None


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _try_flock(fd: int) -> bool:
    """Take the exclusive lock without waiting; False if another process holds it."""
    if fcntl is None:
        return True
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        return True
    except BlockingIOError:
        return False
    except OSError as exc:
        if exc.errno in (errno.EAGAIN, errno.EACCES):
            return False
        if exc.errno in (errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOSYS, errno.EINVAL):
            # no flock on this file system: fall back on the pid in the file
            pid = _read_pid(fd)
            return pid is None or pid == os.getpid() or not _pid_alive(pid)
        raise


def lock_directory(directory: str | os.PathLike) -> OutputLock:
    """Take the lock of the existing directory ``directory``.

    Raises
    ------
    DirectoryInUseError
        When another run holds it.
    OSError
        When the lock file cannot be created (a read-only directory, ...).
    """
    path = Path(directory) / LOCK_NAME
    flags = os.O_RDWR | os.O_CREAT | getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_NOFOLLOW", 0)
    for _ in range(20):
        fd = os.open(path, flags, 0o644)
        try:
            if not _try_flock(fd):
                pid = _read_pid(fd)
                who = f"pid {pid}" if pid is not None else "another process"
                raise DirectoryInUseError(
                    f"output directory {directory} is in use by another pldem run ({who}); "
                    "wait for it to end or choose another directory with -o"
                )
            fst = os.fstat(fd)
            try:
                st = os.stat(path)
            except FileNotFoundError:
                st = None
            if st is None or (st.st_dev, st.st_ino) != (fst.st_dev, fst.st_ino):
                os.close(fd)  # released and removed by its holder meanwhile: try again
                continue
            stale = _read_pid(fd)
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
            stale = stale if stale != os.getpid() else None
            return OutputLock(path, fd, stale, (fst.st_dev, fst.st_ino))
        except BaseException:
            with contextlib.suppress(OSError):
                os.close(fd)
            raise
    raise DirectoryInUseError(f"output directory {directory}: cannot take its lock (contended)")


# -- the manifest ------------------------------------------------------------------
def is_output(relative: str) -> bool:
    """Whether the relative posix path ``relative`` is one pldem writes (see :data:`OUTPUTS`)."""
    return any(fnmatch.fnmatchcase(relative, pattern) for pattern in OUTPUTS)


def has_manifest(directory: str | os.PathLike) -> bool:
    """Whether ``directory`` carries pldem's manifest (a regular file, not a link)."""
    p = Path(directory) / MANIFEST_NAME
    return p.is_file() and not p.is_symlink()


def write_manifest(directory: str | os.PathLike, version: str) -> None:
    """Mark ``directory`` as a pldem output directory (atomically)."""
    from .output import atomic_write

    text = json.dumps({"format": 1, "pldem": version, "outputs": list(OUTPUTS)}, indent=1)
    atomic_write(Path(directory) / MANIFEST_NAME, text + "\n")


def _entries(directory: Path) -> tuple[list[Path], list[str]]:
    """(pldem's files, foreign entries as relative names) of ``directory``."""
    ours: list[Path] = []
    foreign: list[str] = []
    for entry in sorted(directory.iterdir()):
        name = entry.name
        if name in _OWN:
            continue
        if name in _SUBDIRS and entry.is_dir() and not entry.is_symlink():
            for sub in sorted(entry.iterdir()):
                rel = f"{name}/{sub.name}"
                if is_output(rel) and sub.is_file() and not sub.is_symlink():
                    ours.append(sub)
                else:
                    foreign.append(rel)
        elif is_output(name) and entry.is_file() and not entry.is_symlink():
            ours.append(entry)
        else:
            foreign.append(name + ("/" if entry.is_dir() and not entry.is_symlink() else ""))
    return ours, foreign


def foreign_entries(directory: str | os.PathLike) -> list[str]:
    """Entries of ``directory`` that pldem does not write (relative names, sorted)."""
    return _entries(Path(directory))[1]


def is_empty(directory: str | os.PathLike) -> bool:
    """Whether ``directory`` holds nothing but (possibly) pldem's lock and manifest."""
    return all(e.name in _OWN for e in Path(directory).iterdir())


def clear_outputs(directory: str | os.PathLike) -> list[str]:
    """Remove pldem's files from ``directory``; returns the foreign entries left in place."""
    directory = Path(directory)
    ours, foreign = _entries(directory)
    for f in ours:
        f.unlink(missing_ok=True)
    for name in _SUBDIRS:
        sub = directory / name
        if sub.is_dir() and not sub.is_symlink():
            with contextlib.suppress(OSError):
                sub.rmdir()  # kept when it holds foreign files
    return foreign
