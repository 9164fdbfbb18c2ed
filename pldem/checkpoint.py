"""Checkpoints: everything needed to continue a run to the same history.

Contract
--------
A checkpoint is one ``.npz`` file (written atomically, loaded without pickle)
holding the :class:`~pldem.state.State` arrays ``u`` [n, dim], ``intact``
[m], ``active`` [n], ``fragment`` [n], the removal table (one column per
:class:`~pldem.loading.Removal` field) and a JSON ``meta`` string with the
scalars (load factor, step, energies, ``released``), the history rows so far,
the VTU files written so far, the index of the next target load factor, the
run status, a fingerprint of the model and load history, and the equilibrium
solver's snapshot (``solver_*`` arrays: the matrix last factorised and the
modifications since, from which the kept factor is rebuilt).

A checkpoint is only ever taken at a state whose load factor is one of the
targets (a *target boundary*).  There :class:`~pldem.loading.LoadHistoryRunner`
carries nothing over from the previous step but the state itself (the
cut-back increment restarts at every target) and the solver's kept factor,
which the snapshot rebuilds, so a runner rebuilt from the checkpoint computes
bit for bit what the uninterrupted runner would have.
Floats survive exactly: arrays as float64, scalars through JSON (``repr``).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .files import UnusableFileError, check_regular
from .loading import Removal
from .model import Model
from .output import (
    NonFiniteError,
    PvdEntry,
    atomic_path,
    check_finite_arrays,
    check_finite_row,
    vtu_name,
)
from .state import State

FORMAT_VERSION = 2
STATUSES = ("running", "interrupted", "finished", "stopped")


class CheckpointError(ValueError):
    """A checkpoint that cannot be read or does not belong to the case."""


def fingerprint(model: Model, load_factors: NDArray[np.float64], options: str = "") -> str:
    """SHA-256 over everything that fixes the computed history of ``model``.

    Covers particles, pair table, pair-law constants, constraints, prescribed forces, the target
    load factors and ``options`` (the repr of the solver, fracture, stepping and
    control settings), so a case edited after the checkpoint is detected even
    when it has the same particle and pair counts.
    """
    h = hashlib.sha256()

    def add(a) -> None:
        a = np.ascontiguousarray(a)
        h.update(f"{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes())

    p, pairs, law = model.particles, model.pairs, model.law
    for a in (p.positions, p.radii, p.volumes, pairs.i, pairs.j, pairs.length, pairs.bonded):
        add(a)
    add(np.array([law.K0, law.n, law.critical_strain, law.contact_exponent, float(model.contact)]))
    add(model.layout.prescribed)
    add(model.layout.prescribed_values)
    if model.loads is not None:  # prescribed forces: their fields and how they scale
        for t in model.loads.terms:
            add(t.forces)
            add(np.array([float(t.proportional), t.ramp]))
    add(np.asarray(load_factors, dtype=float))
    h.update(options.encode())
    return h.hexdigest()


@dataclass(frozen=True)
class Checkpoint:
    """Resume point of a run.

    Attributes
    ----------
    state : State
        The converged state at a target boundary, in global numbering.
    removals : list of Removal
        Every removal up to ``state``.
    history : list of dict
        ``history.csv`` rows up to ``state`` (step 0 first).
    vtu : list of PvdEntry
        VTU files written up to ``state``.
    next_target : int
        Index of the first target load factor not yet reached.
    fingerprint : str
        :func:`fingerprint` of the model and targets.
    status : {"running", "interrupted", "finished", "stopped"}
    stopped_reason : str
        Why the solver gave up (status ``"stopped"``).
    info : dict
        Free-form provenance (pldem version, case file).
    solver : dict of ndarray
        :meth:`pldem.equilibrium.EquilibriumSolver.snapshot` at ``state``.
    """

    state: State
    removals: list[Removal]
    history: list[dict]
    vtu: list[PvdEntry]
    next_target: int
    fingerprint: str
    status: str = "running"
    stopped_reason: str = ""
    info: dict = field(default_factory=dict)
    solver: dict = field(default_factory=dict)


_REMOVAL_INT = ("step", "bond", "i", "j")
_REMOVAL_FLOAT = ("load_factor", "stretch_ratio")


def previous_path(path: str | os.PathLike) -> Path:
    """Where :func:`save_checkpoint` keeps the checkpoint before ``path``: ``NAME.prev.npz``."""
    path = Path(path)
    return path.with_name(f"{path.stem}.prev{path.suffix}")


def save_checkpoint(path: str | os.PathLike, ck: Checkpoint, rotate: bool = True) -> None:
    """Write ``ck`` to ``path`` atomically (``.npz``), keeping the old one as :func:`previous_path`.

    With ``rotate=False`` the old file is replaced without being kept: a rewrite
    of the same resume point (only its status changed) must not push the last
    distinct resume point out of :func:`previous_path`.

    Raises
    ------
    ValueError
        For an unknown status, or (:class:`~pldem.output.NonFiniteError`) a NaN
        or inf anywhere in it: nothing non-finite is written.
    """
    if ck.status not in STATUSES:
        raise ValueError(f"checkpoint status must be one of {STATUSES}, got {ck.status!r}")
    st = ck.state
    meta = {
        "format": FORMAT_VERSION,
        "load_factor": float(st.load_factor),
        "step": int(st.step),
        "external_work": float(st.external_work),
        "dissipated": float(st.dissipated),
        "released": float(st.released),
        "history": ck.history,
        "vtu": [[e.step, e.load_factor, e.file] for e in ck.vtu],
        "next_target": int(ck.next_target),
        "fingerprint": ck.fingerprint,
        "status": ck.status,
        "stopped_reason": ck.stopped_reason,
        "info": ck.info,
    }
    arrays = {
        "u": np.asarray(st.u, dtype=float),
        "intact": np.asarray(st.intact, dtype=bool),
        "active": np.asarray(st.active, dtype=bool),
        "fragment": np.asarray(st.fragment, dtype=np.int64),
    }
    if st.max_elongation is not None:
        arrays["max_elongation"] = np.asarray(st.max_elongation, dtype=float)
    for name in _REMOVAL_INT:
        arrays[f"removal_{name}"] = np.array([getattr(r, name) for r in ck.removals], np.int64)
    for name in _REMOVAL_FLOAT:
        arrays[f"removal_{name}"] = np.array([getattr(r, name) for r in ck.removals], float)
    for name, value in ck.solver.items():
        arrays[f"solver_{name}"] = np.asarray(value)
    check_finite_arrays(arrays, f"checkpoint {path}")
    for k, row in enumerate(ck.history):
        check_finite_row(row, f"checkpoint {path}: history row {k}")
    try:
        arrays["meta"] = np.array(json.dumps(meta, allow_nan=False))
    except ValueError:
        raise NonFiniteError(f"checkpoint {path}: a scalar is not finite; not written") from None
    previous = previous_path(path) if rotate else None
    with atomic_path(path, suffix=".npz", previous=previous) as tmp:
        with open(tmp, "wb") as fh:  # a file object: np.savez would append ".npz" to a name
            np.savez(fh, **arrays)  # type: ignore[arg-type]  # numpy's stub takes the name


_ZIP_MAGIC = (b"PK\x03\x04", b"PK\x05\x06")  # a zip with members / an empty zip
_REQUIRED = ("u", "intact", "active", "fragment", "meta") + tuple(
    f"removal_{c}" for c in _REMOVAL_INT + _REMOVAL_FLOAT
)


def _read_arrays(path: Path) -> dict[str, np.ndarray]:
    """Every array of the ``.npz`` at ``path``; CheckpointError (one line) for any damage."""
    try:
        size = check_regular(path)
    except UnusableFileError as exc:
        raise CheckpointError(f"checkpoint {path} {exc.reason}") from None
    if size == 0:
        raise CheckpointError(f"checkpoint {path} is empty (0 bytes)")
    try:
        with open(path, "rb") as fh:
            head = fh.read(4)
    except OSError as exc:
        raise CheckpointError(f"cannot read checkpoint {path}: {exc.strerror or exc}") from None
    if head not in _ZIP_MAGIC:  # np.load would try it as a pickle and say so
        raise CheckpointError(f"checkpoint {path} is not an .npz archive (no zip header)")
    try:
        with np.load(path, allow_pickle=False) as z:
            names = list(z.files)
            for name in _REQUIRED:
                if name not in names:
                    raise CheckpointError(f"checkpoint {path} lacks the array {name!r}")
            return {k: z[k] for k in names}
    except CheckpointError:
        raise
    except OSError as exc:
        raise CheckpointError(f"cannot read checkpoint {path}: {exc.strerror or exc}") from None
    except (zipfile.BadZipFile, zlib.error) as exc:
        raise CheckpointError(f"checkpoint {path} is damaged or truncated: {exc}") from None
    except EOFError:
        raise CheckpointError(f"checkpoint {path} is truncated") from None
    except ValueError as exc:
        what = "an object array" if "pickle" in str(exc) else str(exc).splitlines()[0]
        raise CheckpointError(f"checkpoint {path} holds {what}, not plain numbers") from None
    except Exception as exc:  # any other sign of a damaged archive
        raise CheckpointError(f"checkpoint {path} is damaged ({type(exc).__name__})") from None


def _number(meta: dict, key: str, kind: type = float, low: float | None = None) -> Any:
    value: Any = meta.get(key)
    ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    if kind is int:
        ok = isinstance(value, int) and not isinstance(value, bool)
    if not ok or not math.isfinite(value) or (low is not None and value < low):
        want = "an integer" if kind is int else "a finite number"
        bound = f" >= {low:g}" if low is not None else ""
        raise ValueError(f"meta.{key} = {value!r} is not {want}{bound}")
    return kind(value)


def _validate(data: dict[str, np.ndarray], meta: object) -> None:
    """Raise ValueError (one line) unless the arrays and metadata are a consistent checkpoint."""
    if not isinstance(meta, dict):
        raise ValueError("the metadata is not a JSON object")
    u = data["u"]
    if u.dtype.kind != "f" or u.ndim != 2 or u.shape[1] not in (2, 3):
        raise ValueError(f"u has dtype {u.dtype} and shape {u.shape}, not floats [n, 2 or 3]")
    n = u.shape[0]
    for name, kind, length in (("intact", "b", None), ("active", "b", n), ("fragment", "iu", n)):
        a = data[name]
        if a.dtype.kind not in kind or a.ndim != 1 or (length is not None and a.size != length):
            raise ValueError(f"{name} has dtype {a.dtype} and shape {a.shape}")
    columns = [data[f"removal_{c}"] for c in _REMOVAL_INT + _REMOVAL_FLOAT]
    if any(c.ndim != 1 or c.size != columns[0].size for c in columns):
        raise ValueError("the removal columns differ in length")
    if any(c.dtype.kind not in "iu" for c in columns[: len(_REMOVAL_INT)]):
        raise ValueError("a removal index column is not integer")
    if any(c.dtype.kind != "f" for c in columns[len(_REMOVAL_INT) :]):
        raise ValueError("a removal value column is not float")
    for name, a in data.items():
        if a.dtype.kind in "fc" and not np.all(np.isfinite(a)):
            raise ValueError(f"{name} holds NaN or inf")
        if a.dtype.kind == "O":
            raise ValueError(f"{name} is an object array")
    step = _number(meta, "step", int, 0)
    if columns[0].size and (columns[0].min() < 0 or columns[0].max() > step):
        raise ValueError(f"removal steps are outside 0..{step}")
    if any(c.size and c.min() < 0 for c in columns[1 : len(_REMOVAL_INT)]):
        raise ValueError("a removal index is negative")
    for key in ("load_factor", "external_work", "dissipated", "released"):
        _number(meta, key)
    _number(meta, "next_target", int, 0)
    if meta.get("format") != FORMAT_VERSION:
        raise ValueError(f"format {meta.get('format')!r}, expected {FORMAT_VERSION}")
    if meta.get("status") not in STATUSES:
        raise ValueError(f"status {meta.get('status')!r} is not one of {', '.join(STATUSES)}")
    fp = meta.get("fingerprint")
    if not (isinstance(fp, str) and len(fp) == 64 and all(c in "0123456789abcdef" for c in fp)):
        raise ValueError("the fingerprint is not a SHA-256 hex digest")
    if not isinstance(meta.get("stopped_reason", ""), str):
        raise ValueError("stopped_reason is not a string")
    if not isinstance(meta.get("info", {}), dict):
        raise ValueError("info is not a table")
    history = meta.get("history")
    if not isinstance(history, list) or not history:
        raise ValueError("the history is missing or empty")
    last = -1
    for k, row in enumerate(history):
        if not isinstance(row, dict) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            for v in row.values()
        ):
            raise ValueError(f"history row {k} is not a table of finite numbers")
        row_step = row.get("step")
        if not isinstance(row_step, int) or isinstance(row_step, bool) or row_step <= last:
            raise ValueError(f"history row {k} has step {row_step!r} after step {last}")
        last = row_step
    if history[0]["step"] != 0 or last != step:
        raise ValueError(f"the history runs over steps {history[0]['step']}..{last}, not 0..{step}")
    vtu = meta.get("vtu")
    if not isinstance(vtu, list):
        raise ValueError("the VTU list is missing")
    last = -1
    for entry in vtu:
        ok = isinstance(entry, list) and len(entry) == 3
        s_, t_, f_ = entry if ok else (-1, None, None)
        ok = (
            ok
            and isinstance(s_, int)
            and not isinstance(s_, bool)
            and last < s_ <= step
            and isinstance(t_, (int, float))
            and not isinstance(t_, bool)
            and math.isfinite(t_)
            and f_ == vtu_name(s_)  # never a path outside vtu/ (a crafted file name)
        )
        if not ok:
            raise ValueError(f"VTU entry {entry!r} is not a step after {last} up to {step}")
        last = s_


def load_checkpoint(path: str | os.PathLike) -> Checkpoint:
    """Read and validate a checkpoint written by :func:`save_checkpoint`.

    Raises
    ------
    CheckpointError
        One line naming the file and what is wrong: missing, not a regular
        file, empty, not an ``.npz``, truncated, a bad CRC, a missing array,
        another format version, NaN/inf, or inconsistent metadata (a negative
        step, a history that does not end at the state, VTU names outside
        ``vtu/``, ...).
    """
    path = Path(path)
    data = _read_arrays(path)
    try:
        meta = json.loads(str(data["meta"]))
    except (ValueError, RecursionError):
        raise CheckpointError(f"checkpoint {path} has unreadable metadata (not JSON)") from None
    if isinstance(meta, dict) and meta.get("format") != FORMAT_VERSION:
        raise CheckpointError(
            f"checkpoint {path} has format {meta.get('format')!r}, expected {FORMAT_VERSION}"
        )
    try:
        _validate(data, meta)
    except ValueError as exc:
        raise CheckpointError(f"checkpoint {path} is inconsistent: {exc}") from None
    state = State(
        u=data["u"].astype(float),
        intact=data["intact"].astype(bool),
        active=data["active"].astype(bool),
        fragment=data["fragment"].astype(np.int64),
        load_factor=float(meta["load_factor"]),
        step=int(meta["step"]),
        external_work=float(meta["external_work"]),
        dissipated=float(meta["dissipated"]),
        released=float(meta["released"]),
        max_elongation=data["max_elongation"].astype(float) if "max_elongation" in data else None,
    )
    columns = [data[f"removal_{c}"] for c in _REMOVAL_INT + _REMOVAL_FLOAT]
    removals = [
        Removal(int(s), int(b), int(i), int(j), float(lf), float(q))
        for s, b, i, j, lf, q in zip(*columns)
    ]
    return Checkpoint(
        state=state,
        removals=removals,
        history=list(meta["history"]),
        vtu=[PvdEntry(int(s), float(t), str(f)) for s, t, f in meta["vtu"]],
        next_target=int(meta["next_target"]),
        fingerprint=str(meta["fingerprint"]),
        status=str(meta["status"]),
        stopped_reason=str(meta.get("stopped_reason", "")),
        info=dict(meta.get("info", {})),
        solver={k[len("solver_") :]: v for k, v in data.items() if k.startswith("solver_")},
    )


def load_latest_checkpoint(path: str | os.PathLike) -> tuple[Checkpoint, str]:
    """The checkpoint at ``path``, or the one before it when that one is unusable.

    Returns
    -------
    checkpoint : Checkpoint
    fallback : str
        ``""`` when ``path`` was read; otherwise why it was not (the
        checkpoint returned is then :func:`previous_path`'s).

    Raises
    ------
    CheckpointError
        The error of ``path`` when there is no usable previous checkpoint either.
    """
    try:
        return load_checkpoint(path), ""
    except CheckpointError as newest:
        prev = previous_path(path)
        if not prev.exists():
            raise
        try:
            return load_checkpoint(prev), str(newest)
        except CheckpointError:
            raise CheckpointError(f"{newest} (and {prev.name} is unusable too)") from None


def check_matches(
    ck: Checkpoint, model: Model, load_factors: NDArray[np.float64], options: str = ""
) -> None:
    """Raise :class:`CheckpointError` unless ``ck`` belongs to ``model`` and ``load_factors``.

    Pairs the contact search appended (``solver["contact_pairs"]``) count with the model's.
    """
    n, m = model.particles.count, model.pairs.count
    m += int(np.asarray(ck.solver.get("contact_pairs", np.zeros((0, 2)))).size // 2)
    if ck.state.u.shape != (n, model.dim) or ck.state.intact.shape != (m,):
        raise CheckpointError(
            f"checkpoint has {ck.state.u.shape[0]} particles and {ck.state.intact.size} pairs, "
            f"the case builds {n} and {m}"
        )
    if ck.fingerprint != fingerprint(model, load_factors, options):
        raise CheckpointError(
            "checkpoint does not match the case (model or load factors changed since it was "
            "written)"
        )
    # the fingerprint matches: anything else out of range is damage, not another case
    problem = ""
    if not ck.next_target <= len(load_factors):
        problem = f"next target {ck.next_target} of {len(load_factors)}"
    elif ck.state.active.shape != (n,) or ck.state.fragment.shape != (n,):
        problem = "active/fragment arrays of the wrong length"
    elif (ck.state.max_elongation is None) != (not model.law.history) or (
        ck.state.max_elongation is not None and ck.state.max_elongation.shape != (m,)
    ):
        problem = "a damage history (max_elongation) that does not fit the bond law"
    elif ck.removals and (
        max(r.bond for r in ck.removals) >= m or max(max(r.i, r.j) for r in ck.removals) >= n
    ):
        problem = "a removal names a bond or particle the model does not have"
    else:
        path_u: Any = ck.solver.get("path_u")
        path_lf: Any = ck.solver.get("path_load_factor")
        if (
            (path_u is None) != (path_lf is None)
            or (
                path_u is not None
                and path_u.size + path_lf.size > 0  # an empty path is saved as two empty arrays
                and (
                    path_u.ndim != 3
                    or path_u.shape[1:] != (n, model.dim)
                    or path_lf.shape != (len(path_u),)
                )
            )
        ):
            problem = "a load path of the wrong shape"
        for name, size in (("factor_intact", m), ("factor_active", n)):
            a = ck.solver.get(name)
            if a is not None and a.shape != (size,):
                problem = f"{name} of shape {a.shape}, not ({size},)"
    if problem:
        raise CheckpointError(f"checkpoint is inconsistent with its case: {problem}")
