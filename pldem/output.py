"""Files of a run's output directory, each written atomically.

Contract
--------
The output directory of ``pldem run`` holds (see ``docs/output.md``)::

    case.toml               the case text as run
    run.log                 log of the run (case, solver, every step, stop reason)
    history.csv             one row per converged state, step 0 (undeformed) first
    removals.csv            one row per removed bond
    history.json            unit and meaning of every column of the two CSV files
    force_displacement.png  reaction against displacement of the loaded set
    result.pvd              ParaView collection, timestep = load factor
    vtu/step_NNNNN.vtu      particles (vertex cells) and intact bonds (line cells), points at
                            the reference positions X (displacement u as point data)
    broken.pvd              ParaView collection of the broken bonds
    vtu/broken_NNNNN.vtu    bonds broken so far (line cells, their state at breaking)
    exodus/step_NNNNN.e     the step's particles and bonds as Exodus II (output.format)
    checkpoint.npz          resume point (:mod:`pldem.checkpoint`)

Every file is written through :func:`atomic_path`: into a temporary file in
the same directory, flushed and fsync'ed, then moved over the target with
:func:`os.replace`.  A reader (ParaView, ``pldem plot``, a crash) therefore
sees either the previous complete file or the new complete file, never a torn
one.  Floats go to CSV with ``repr`` (shortest exact round-trip), so a file
written twice from the same numbers is byte-identical.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import logging
import math
import os
import shutil
import tempfile
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .assembly import internal_force, pair_response
from .bonds import CutCause
from .case_schema import printable
from .loading import Removal
from .model import Model
from .state import State
from .stress import particle_stress, voigt_components

Array = NDArray[np.float64]

HISTORY_LEAD = (
    "step",
    "load_factor",
    "displacement",
    "reaction",
    "newton_iterations",
    "broken_bonds",
    "energy",
)
"""First columns of ``history.csv``; the rest of :meth:`StepRecord.row` follows."""

REMOVAL_COLUMNS = ("step", "bond", "i", "j", "load_factor", "stretch_ratio", "strain_ratio")
VTU_DIR = "vtu"
EXODUS_DIR = "exodus"
FORMATS = ("vtu", "exodus")
"""Mesh formats of ``output.format``."""
POINTS_NOTE = (
    "points are the reference positions X (mm); the point array displacement is u, so the "
    "deformed shape is X + u (ParaView: Warp By Vector on displacement, scale factor 1)"
)
"""What the points of the VTU files are: written into every VTU file as an XML comment."""
COLUMNS_NAME = "history.json"
"""The sidecar of ``history.csv`` and ``removals.csv``: the unit and meaning of every column."""


# The unit and meaning of every column, one row a column: ``name | unit | meaning`` (a row
# may go on over indented lines).  The unit is a dimension ("length", "force", "energy")
# filled from the case's [units], or a fixed text ("-" for ratios and counts).
def _meanings(table: str) -> dict[str, tuple[str, str]]:
    rows: list[str] = []
    for line in table.strip().splitlines():
        if line.startswith("        ") and rows:
            rows[-1] += " " + line.strip()
        else:
            rows.append(line.strip())
    cells = [[c.strip() for c in row.split("|", 2)] for row in rows]
    return {name: (unit, text) for name, unit, text in cells}


_HISTORY_MEANINGS: dict[str, tuple[str, str]] = _meanings(
    """
    step | - | converged state number; 0 is the undeformed start state
    load_factor | - | load parameter: prescribed displacements are load_factor times the values
        of the supports (under opening control: the fraction of the final opening)
    displacement | length | prescribed displacement of the loaded set along its loading
        component (load_factor times its value); under load control (forces drive the run),
        the displacement work-conjugate to the proportional forces, w = f_p . u / P: their
        force-weighted mean displacement along them
    reaction | force | reaction of the loaded set along its loading component, at equilibrium
        after the step's fracture rounds: the force the support exerts on the body, positive
        along +axis (a set pushed towards -axis, as a beam pressed down, has negative values);
        under load control the applied load, load_factor times P = sum of the magnitudes of
        the proportional forces; the peak load is the entry of largest magnitude
    newton_iterations | - | Newton iterations of the step, over all its solves
    broken_bonds | - | bonds broken so far (cumulative; pairs never bonded, as across a
        pre-crack, not counted)
    energy | energy | stored energy of the converged state: the sum of pair energies from the
        stress-free state
    fracture_rounds | - | bond-removal and re-equilibration rounds of the step (0 when no bond
        broke)
    broken_now | - | bonds broken in this step
    external_work | energy | work of the prescribed displacements and forces so far
        (trapezoidal rule, cumulative)
    dissipated | energy | energy taken by fracture so far: stored energy of removed bonds and
        the damage of softening bonds (cumulative)
    released | energy | energy lost at fixed load when bonds break, the kinetic energy a dynamic
        run would radiate (cumulative); external_work = energy + dissipated + released
    cutbacks | - | halvings of the load increment needed to reach the step
    free_fragments | - | pieces broken free of the supports (frozen)
    reaction_before_fracture | force | reaction of the loaded set at the step's converged state
        before its bond removals (the load that broke them); its largest-magnitude entry is the
        peak before fracture rounds
    linear_iterations | - | iterations of the linear solver in the step (CG; 0 if direct)
    not_positive_definite | - | tangent matrices of the step that did not factorise
    negative_pivots | - | largest number of negative eigenvalues of a tangent in the step (with
        solver.newton.inertia; 0 otherwise)
    opening | length | controlled opening under opening control (the conjugate displacement w
        under load control past its switch); 0 otherwise
    time | s | explicit run ([dynamics]): simulated time of the record
    kinetic_energy | energy | explicit run: kinetic energy of the free particles; external_work
        = energy + kinetic_energy + dissipated + damped
    damped | energy | explicit run: energy taken by viscous and local damping so far
        (cumulative)
    crack_length | length | length of the crack grown so far, from the broken nearest bonds: the
        extent of their reference midpoints along their principal direction plus half a
        particle spacing (pre-cracks not counted; pldem.crack)
    crack_area | area | crack area: crack_length x thickness in 2D; in 3D the extents plus half
        a spacing along the two principal directions multiplied
    crack_tip_x | length | x of the crack tip: the end of the grown crack farthest from where it
        started (0 before the crack)
    crack_tip_y | length | y of the crack tip
    crack_tip_z | length | z of the crack tip (3D)
    energy_release_rate | energy/area | dissipated / crack_area: energy taken by fracture per unit
        crack area, the mean G over the grown crack (0 before the crack)
    """
)
"""Unit and meaning of the ``history.csv`` columns (docs/output.md)."""
_REACTION_OF_SET = (
    "force",
    "reaction of support set {set} along {axis}: the force the support exerts on the body "
    "(the sum over the set), positive along +{axis}",
)
_REMOVAL_MEANINGS: dict[str, tuple[str, str]] = _meanings(
    """
    step | - | step (history.csv) in which the bond was removed
    bond | - | 0-based index of the pair in the model's pair list (pldem.model.Model.pairs, the
        same for every run of the case); not the index of a VTU line cell
    i | - | 0-based index of the first particle: the point index in the VTU files
    j | - | 0-based index of the second particle: the point index in the VTU files
    load_factor | - | load factor at the removal
    stretch_ratio | - | s / s_break when removed: the shifted distance s = r - r0 of the pair law
        over its breaking value (s_d, the peak, for brittle bonds; > 1 at removal; 1/rho, about
        0.78, at rest)
    strain_ratio | - | (r - L) / (s_break - R) when removed: the bond's elongation over its
        elongation at breaking (0 at rest, 1 at breaking), as the VTU cell array
    """
)
"""Unit and meaning of the ``removals.csv`` columns."""
REMOVALS_INDEXING = (
    "bond, i and j are 0-based: bond indexes the model's pair list (Model.pairs), i and j the "
    "particles (the point order of the VTU files, the order of pldem.particles)"
)
UNDOCUMENTED = "(undocumented)"


def _unit(kind: str, units: Mapping[str, str]) -> str:
    length, force = units.get("length", "mm"), units.get("force", "N")
    named = {"length": length, "force": force, "energy": f"{force} {length}"}
    named |= {"area": f"{length}^2", "energy/area": f"{force}/{length}"}
    return named.get(kind, kind)


def column_meaning(name: str, units: Mapping[str, str]) -> dict[str, str]:
    """``{"unit": ..., "meaning": ...}`` of a ``history.csv`` column (units from ``[units]``)."""
    kind, text = _HISTORY_MEANINGS.get(name, ("", UNDOCUMENTED))
    if name not in _HISTORY_MEANINGS and name.startswith("reaction_"):
        support, _, axis = name[len("reaction_") :].rpartition("_")
        if support and axis in ("x", "y", "z"):
            kind, text = _REACTION_OF_SET
            text = text.format(set=support, axis=axis)
    return {"unit": _unit(kind, units), "meaning": text}


def columns_text(history_columns: Sequence[str], units: Mapping[str, str]) -> str:
    """JSON text of :data:`COLUMNS_NAME`: unit and meaning of every column of both CSVs."""
    u = {"length": "mm", "force": "N", "stress": "MPa", **dict(units)}
    removals = {c: {"unit": _unit(k, u), "meaning": t} for c, (k, t) in _REMOVAL_MEANINGS.items()}
    data = {
        "description": "units and meanings of the columns of history.csv and removals.csv "
        "(docs/output.md); units as in the case's [units]",
        "units": u,
        "history.csv": {
            "rows": "one per converged state, step 0 (the undeformed state) first",
            "columns": {c: column_meaning(c, u) for c in history_columns},
        },
        "removals.csv": {
            "rows": "one per removed bond, in the order of removal",
            "indexing": REMOVALS_INDEXING,
            "columns": removals,
        },
    }
    return json.dumps(data, indent=2) + "\n"


def peak_index(values: ArrayLike) -> int:
    """Index of the peak of a non-empty load column: its entry of largest magnitude."""
    return int(np.argmax(np.abs(np.asarray(values, dtype=float))))


def peak_load(values: ArrayLike) -> float:
    """The peak of a load column: its entry of largest magnitude, with its sign (0 if empty).

    Applied to ``reaction`` this is *the* peak load of a run (summary, ``run.log``,
    plot); applied to ``reaction_before_fracture``, the peak before fracture rounds.
    """
    F = np.asarray(values, dtype=float)
    return float(F[peak_index(F)]) if F.size else 0.0


# -- atomic writes --------------------------------------------------------------
def _fsync_dir(directory: Path) -> None:
    """Make the rename durable (best effort: not every platform opens directories)."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _keep_as(target: Path, previous: Path) -> None:
    """Make ``previous`` a copy of ``target`` without a moment where ``target`` is missing."""
    if not target.exists():
        return
    fd, tmp = tempfile.mkstemp(prefix=f".{previous.name}.", suffix=".tmp", dir=previous.parent)
    os.close(fd)
    os.unlink(tmp)
    try:
        try:
            os.link(target, tmp)  # a second name for the same complete file
        except OSError:  # file systems without hard links: copy it
            shutil.copyfile(target, tmp)
        os.replace(tmp, previous)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


@contextlib.contextmanager
def atomic_path(
    path: str | os.PathLike, suffix: str = "", previous: str | os.PathLike | None = None
) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; on success fsync it and move it there.

    The body writes the temporary file by name (for writers that want a path,
    such as meshio); on an exception the temporary file is removed and the
    target is left untouched.  With ``previous``, the old ``path`` becomes
    ``previous`` just before the new file replaces it (the checkpoint keeps the
    one before it); at every moment ``path`` is a complete file.
    """
    target = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=suffix + ".tmp", dir=target.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        with open(tmp_path, "rb+") as fh:
            os.fsync(fh.fileno())
        # mkstemp creates 0600 files; give outputs the usual umask-derived mode
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp_path, 0o666 & ~umask)
        if previous is not None:
            _keep_as(target, Path(previous))
        os.replace(tmp_path, target)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp_path.unlink()
        raise
    _fsync_dir(target.parent)


def atomic_write(path: str | os.PathLike, data: str | bytes) -> None:
    """Write ``data`` (text as UTF-8) to ``path`` atomically."""
    raw = data.encode("utf-8") if isinstance(data, str) else data
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(raw)
            fh.flush()


# -- nothing non-finite is written ------------------------------------------------
class NonFiniteError(ValueError):
    """A value about to be written is NaN or infinite (a bug upstream: refuse to write it)."""


def check_finite_row(row: Mapping[str, object], what: str = "row") -> None:
    """Raise :class:`NonFiniteError` naming the first NaN/inf field of ``row``."""
    for key, value in row.items():
        if isinstance(value, (float, np.floating)) and not math.isfinite(value):
            raise NonFiniteError(f"{what}: {key} = {float(value)!r} is not finite; not written")


def check_finite_arrays(arrays: Mapping[str, ArrayLike], what: str) -> None:
    """Raise :class:`NonFiniteError` naming the first float array holding NaN/inf."""
    for key, value in arrays.items():
        a = np.asarray(value)
        if a.dtype.kind in "fc" and not np.all(np.isfinite(a)):
            bad = int(np.count_nonzero(~np.isfinite(a)))
            raise NonFiniteError(f"{what}: {key} holds {bad} non-finite values; not written")


# -- CSV ------------------------------------------------------------------------
def _cell(value: object) -> str:
    if isinstance(value, (bool, np.bool_)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        return repr(float(value))
    return str(value)


def history_columns(row: Mapping[str, object]) -> list[str]:
    """Column order of ``history.csv`` for rows like ``row``: :data:`HISTORY_LEAD` first."""
    return list(HISTORY_LEAD) + [k for k in row if k not in HISTORY_LEAD]


def csv_text(rows: Sequence[Mapping[str, object]], columns: Sequence[str]) -> str:
    """CSV text (header + rows); floats with ``repr`` so values round-trip exactly."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(columns)
    for k, row in enumerate(rows):
        check_finite_row(row, f"CSV row {k}")
        writer.writerow([_cell(row.get(c, "")) for c in columns])
    return buf.getvalue()


def history_text(rows: Sequence[Mapping[str, object]]) -> str:
    """``history.csv`` text for :meth:`StepRecord.row` dicts (``[]`` gives the lead header)."""
    columns = history_columns(rows[0]) if rows else list(HISTORY_LEAD)
    return csv_text(rows, columns)


def strain_ratio(model: Model, bonds: ArrayLike, stretch_ratio: ArrayLike) -> Array:
    """``(r - L) / (s_break - R)`` [k] of ``bonds`` from their ``s / s_break`` (0 at rest).

    ``s = r - r0`` and ``r0 = L - R``, so ``s - R = r - L``: the elongation over the
    elongation at breaking.
    """
    b = np.asarray(bonds, dtype=np.int64)
    R, s_b = model.constants.R[b], model.constants.s_break[b]
    return (np.asarray(stretch_ratio, dtype=float) * s_b - R) / (s_b - R)


def removals_text(removals: Sequence[Removal], model: Model | None = None) -> str:
    """``removals.csv`` text, one row per removed bond (``strain_ratio`` needs ``model``)."""
    rows = [{c: getattr(r, c) for c in REMOVAL_COLUMNS[:-1]} for r in removals]
    if model is not None and rows:
        ratios = strain_ratio(
            model, [r.bond for r in removals], [r.stretch_ratio for r in removals]
        )
        for row, q in zip(rows, ratios):
            row["strain_ratio"] = float(q)
    return csv_text(rows, REMOVAL_COLUMNS if model is not None else REMOVAL_COLUMNS[:-1])


def read_csv_rows(path: str | os.PathLike) -> tuple[dict[str, Array], int]:
    """The complete rows of a numeric CSV as float columns, and the number of rows skipped.

    A row is complete when it has a cell for every header column and every cell
    reads as a finite float; a file cut short while being copied (or written by
    another tool) ends in a torn row, which is skipped rather than failing.
    """
    with open(path, newline="", encoding="utf-8", errors="replace") as fh:
        reader = csv.reader(fh)
        try:
            header = next(reader)
        except StopIteration:
            return {}, 0
        data, skipped = [], 0
        for row in reader:
            if not row:
                continue
            try:
                values = [float(c) for c in row] if len(row) == len(header) else None
            except ValueError:
                values = None
            if values is None or not all(math.isfinite(v) for v in values):
                skipped += 1
            else:
                data.append(values)
    table = np.array(data, dtype=float).reshape(len(data), len(header))
    return {name: table[:, k] for k, name in enumerate(header)}, skipped


def read_csv_columns(path: str | os.PathLike) -> dict[str, Array]:
    """Read a numeric CSV (``history.csv``, ``removals.csv``) into float columns [rows].

    Raises
    ------
    ValueError
        If a row is incomplete (see :func:`read_csv_rows` to skip such rows).
    """
    cols, skipped = read_csv_rows(path)
    if skipped:
        raise ValueError(f"{path}: {skipped} incomplete or non-numeric rows")
    return cols


# -- VTU / PVD ------------------------------------------------------------------
def vtu_name(step: int) -> str:
    """Path of a step's VTU file relative to the output directory."""
    return f"{VTU_DIR}/step_{step:05d}.vtu"


def _pad3(a: Array) -> Array:
    """Pad vectors [n, dim] to [n, 3] (ParaView wants 3-component vectors)."""
    out = np.zeros((a.shape[0], 3))
    out[:, : a.shape[1]] = a
    return out


def _response_and_force(model: Model, state: State):
    resp, f = state.response, state.internal_force
    if resp is None or f is None:
        resp = pair_response(model, state.u, state.intact, True, state.max_elongation)
        f = internal_force(model, resp)
    return resp, np.asarray(f).reshape(model.particles.count, model.dim)


def particle_damage(model: Model, intact: NDArray[np.bool_]) -> Array:
    """Fraction [n] of each particle's bonds that are broken or cut by a pre-crack (0..1).

    A pair cut by a pre-crack (``CutCause.CRACK``) counts as a broken bond, so a
    pre-crack shows as damage like a grown crack; pairs cut by holes, notches or the
    outline are not bonds of the material and count neither way.
    """
    n = model.particles.count
    pairs = model.pairs
    cracked = pairs.cut_by == CutCause.CRACK
    bonded = (pairs.bonded | cracked).astype(float)
    broken = ((pairs.bonded & ~intact) | cracked).astype(float)
    total = np.bincount(pairs.i, bonded, n) + np.bincount(pairs.j, bonded, n)
    lost = np.bincount(pairs.i, broken, n) + np.bincount(pairs.j, broken, n)
    return np.divide(lost, total, out=np.zeros(n), where=total > 0)


def state_mesh(model: Model, state: State):
    """The :class:`meshio.Mesh` of a state (all arrays built without Python loops).

    Points are the reference positions ``X`` padded to 3D (mm), the displacement
    ``u`` a point array (:data:`POINTS_NOTE`: ParaView's Warp By Vector on it
    gives the deformed shape, as for Peridigm and MOOSE output).  Cell blocks:
    ``vertex`` (one per particle) and ``line`` (one per intact bond).  Point
    data: ``displacement`` [n, 3] (mm), ``force`` [n, 3] (internal force, N),
    ``reaction`` [n, 3] (internal less prescribed force on prescribed DOFs, 0 elsewhere, N),
    ``external_force`` [n, 3] (the prescribed forces at the state's load factor, N),
    ``damage`` [n], ``fragment`` [n] (int), ``active`` [n] (int), ``radius``
    [n] (mm) and ``stress_<ij>`` [n] (virial stress, MPa).  Cell data:
    ``strain_ratio`` (``(r - L) / (s_break - R)``: 0 at rest, 1 at breaking) and
    ``force`` (pair force, N) on lines, zeros on vertices (meshio needs a value per
    cell of every block).
    """
    import meshio

    n, dim = model.particles.count, model.dim
    resp, f = _response_and_force(model, state)
    reaction = np.zeros(n * dim)
    prescribed = model.layout.prescribed
    f_ext = model.external_force(state.load_factor)
    residual = f.reshape(-1) if f_ext is None else f.reshape(-1) - f_ext
    reaction[prescribed] = residual[prescribed]
    point_data: dict[str, Array] = {
        "displacement": _pad3(state.u),
        "force": _pad3(f),
        "reaction": _pad3(reaction.reshape(n, dim)),
        "external_force": _pad3(np.zeros((n, dim)) if f_ext is None else f_ext.reshape(n, dim)),
        "damage": particle_damage(model, state.intact),
        "fragment": np.asarray(state.fragment, dtype=np.int64),
        "active": state.active.astype(np.int64),
        "radius": np.asarray(model.particles.radii, dtype=float),
    }
    for name, values in voigt_components(particle_stress(model, resp)).items():
        point_data[f"stress_{name}"] = values
    c = model.constants
    bonds = np.flatnonzero(state.intact)
    lines = np.stack([model.pairs.i[bonds], model.pairs.j[bonds]], axis=1)
    cells = [("vertex", np.arange(n, dtype=np.int64)[:, None]), ("line", lines)]
    cell_data = {
        "strain_ratio": [
            np.zeros(n),
            (resp.s[bonds] - c.R[bonds]) / (c.s_break[bonds] - c.R[bonds]),
        ],
        "force": [np.zeros(n), resp.F[bonds]],
    }
    points = _pad3(model.particles.positions)
    return meshio.Mesh(points, cells, point_data=point_data, cell_data=cell_data)


def broken_mesh(model: Model, state: State, removals: Sequence[Removal]):
    """The :class:`meshio.Mesh` of the bonds broken up to ``state``: their state at breaking.

    Points and ``displacement`` as in :func:`state_mesh` (reference positions, the
    same point order).  Cell blocks: ``vertex`` (one per particle, so that the file
    is valid before any bond broke) and, once a bond broke, ``line`` (one per
    removal of a step up to ``state.step``, in removal order).  Cell data on the
    lines: ``broken_step`` (the step of the removal), ``broken_load_factor``,
    ``stretch_ratio`` and ``strain_ratio`` at the removal (``removals.csv``) and
    ``bond`` (index in ``Model.pairs``); on the vertices ``broken_step`` and
    ``bond`` are -1, the others 0.  The crack trace is the lines' midpoints
    (ParaView: Cell Centers).
    """
    import meshio

    n = model.particles.count
    done = [r for r in removals if r.step <= state.step]
    bond = np.array([r.bond for r in done], dtype=np.int64)
    stretch = np.array([r.stretch_ratio for r in done], dtype=float)
    per_line = {
        "broken_step": np.array([r.step for r in done], dtype=np.int64),
        "broken_load_factor": np.array([r.load_factor for r in done], dtype=float),
        "stretch_ratio": stretch,
        "strain_ratio": strain_ratio(model, bond, stretch),
        "bond": bond,
    }
    on_vertex = {"broken_step": -1, "bond": -1}
    cells = [("vertex", np.arange(n, dtype=np.int64)[:, None])]
    cell_data = {k: [np.full(n, on_vertex.get(k, 0), dtype=v.dtype)] for k, v in per_line.items()}
    if done:
        lines = np.stack([model.pairs.i[bond], model.pairs.j[bond]], axis=1).astype(np.int64)
        cells.append(("line", lines))
        for k, v in per_line.items():
            cell_data[k].append(v)
    return meshio.Mesh(
        _pad3(model.particles.positions),
        cells,
        point_data={"displacement": _pad3(state.u)},
        cell_data=cell_data,
    )


def broken_vtu_name(step: int) -> str:
    """Path of a step's broken-bond VTU file relative to the output directory."""
    return f"{VTU_DIR}/broken_{step:05d}.vtu"


def exodus_name(step: int) -> str:
    """Path of a step's Exodus II file relative to the output directory."""
    return f"{EXODUS_DIR}/step_{step:05d}.e"


def _check_mesh(mesh, what: str) -> None:
    check_finite_arrays({"points": mesh.points, **mesh.point_data}, what)
    for name, blocks in mesh.cell_data.items():
        if blocks and sum(np.size(b) for b in blocks):
            check_finite_arrays({name: np.concatenate([np.ravel(b) for b in blocks])}, what)


def write_vtu(path: str | os.PathLike, mesh) -> None:
    """Write a mesh as VTU (binary, compressed) atomically, noting what its points are."""
    import meshio

    _check_mesh(mesh, f"VTU {path}")
    with atomic_path(path, suffix=".vtu") as tmp:
        meshio.write(tmp, mesh, file_format="vtu")
        raw = tmp.read_bytes()
        note = f"<!--pldem: {POINTS_NOTE}-->\n".encode()
        head = raw.find(b"<UnstructuredGrid")
        tmp.write_bytes(raw[:head] + note + raw[head:] if head >= 0 else raw)


def write_exodus(path: str | os.PathLike, mesh) -> None:
    """Write a mesh as Exodus II atomically (point data and cell blocks; needs netCDF4).

    meshio's Exodus writer keeps the points, the cell blocks and the point data
    (vectors as vectors); cell data is not written.
    """
    import meshio

    _check_mesh(mesh, f"Exodus {path}")
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    plain = meshio.Mesh(mesh.points, mesh.cells, point_data=mesh.point_data)
    with atomic_path(path, suffix=".e") as tmp:
        meshio.write(tmp, plain, file_format="exodus")


class BackgroundWriter:
    """Run file writes on one worker thread, in order, overlapping the next solve.

    VTU writing is mostly zlib compression, which releases the GIL, so on a
    multi-core machine it costs the run almost nothing.  :meth:`wait` blocks
    until every submitted write is on disk and re-raises the first error; call
    it before writing anything that refers to those files (``result.pvd``, the
    checkpoint).

    Parameters
    ----------
    max_pending : int
        Submitting more waits for the oldest write (bounds the memory held).
    """

    def __init__(self, max_pending: int = 2) -> None:
        from concurrent.futures import ThreadPoolExecutor

        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="pldem-writer")
        self._pending: list = []
        self.max_pending = max(1, max_pending)

    def submit(self, fn, *args) -> None:
        """Queue ``fn(*args)``."""
        while len(self._pending) >= self.max_pending:
            self._pending.pop(0).result()
        self._pending.append(self._pool.submit(fn, *args))

    def wait(self) -> None:
        """Block until every queued write finished; re-raise the first failure."""
        while self._pending:
            self._pending.pop(0).result()

    def close(self) -> None:
        """Finish the queued writes and stop the thread."""
        try:
            self.wait()
        finally:
            self._pool.shutdown(wait=True)


@dataclass(frozen=True)
class PvdEntry:
    """One dataset of ``result.pvd``: step, load factor (the PVD timestep), relative file."""

    step: int
    load_factor: float
    file: str


def pvd_text(entries: Sequence[PvdEntry]) -> str:
    """ParaView collection XML listing ``entries`` (timestep = load factor)."""
    lines = [
        '<?xml version="1.0"?>',
        '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">',
        "  <Collection>",
    ]
    for e in entries:
        check_finite_row({"timestep": e.load_factor}, f"PVD entry {e.file}")
    lines += [
        f'    <DataSet timestep="{e.load_factor!r}" group="" part="0" file={quoteattr(e.file)}/>'
        for e in entries
    ]
    lines += ["  </Collection>", "</VTKFile>", ""]
    return "\n".join(lines)


def read_pvd(path: str | os.PathLike) -> list[tuple[float, str]]:
    """``(timestep, file)`` of every dataset of a PVD file, in file order."""
    import xml.etree.ElementTree as ET

    root = ET.parse(path).getroot()
    return [(float(d.get("timestep", "nan")), d.get("file", "")) for d in root.iter("DataSet")]


# -- force-displacement plot ----------------------------------------------------
def read_reference_curve(path: str | os.PathLike) -> tuple[Array, Array]:
    """A measured load-displacement curve: the first two columns of a CSV with a header.

    Returns ``(displacement [k] (mm), load [k] (N))``.

    Raises
    ------
    ValueError
        One line: fewer than two columns, no rows, or a value that is not a finite number.
    OSError
        The file cannot be read.
    """
    try:
        cols = read_csv_columns(path)
    except ValueError as exc:
        raise ValueError(f"{path} is not a numeric CSV with a header ({exc})") from None
    names = list(cols)
    if len(names) < 2 or cols[names[0]].size == 0:
        raise ValueError(f"{path} needs a header and rows of two columns: displacement, load")
    d, F = cols[names[0]], cols[names[1]]
    if not (np.all(np.isfinite(d)) and np.all(np.isfinite(F))):
        raise ValueError(f"{path} holds a value that is not a finite number")
    return d, F


def plot_force_displacement(
    history: Mapping[str, Array],
    path: str | os.PathLike,
    title: str = "",
    reference: tuple[Array, Array] | None = None,
    reference_label: str = "measured",
    units: Mapping[str, str] | None = None,
) -> None:
    """Reaction against displacement of the loaded set, as a PNG at ``path``.

    The load is drawn positive in the loading direction (a beam pushed down plots in
    the first quadrant), with a measured ``reference`` curve (displacement [k], load
    [k]) if given, and the peaks; labels in the case's ``units``.  One run of
    :func:`pldem.plotting.force_displacement_figure`, whose contract this follows.
    """
    from .plotting import RUN_LABEL, plot_runs

    plot_runs([(RUN_LABEL, history)], path, title, reference, reference_label, units)


CRACK_COLUMNS = ("crack_length", "energy_release_rate")
"""The ``history.csv`` columns :func:`plot_crack` draws (:mod:`pldem.crack`)."""


def plot_crack(history: Mapping[str, Array], path: str | os.PathLike, title: str = "") -> None:
    """Crack length (mm) and energy release rate (N/mm) against displacement, as a PNG.

    Two panels sharing the displacement axis: ``crack_length`` above,
    ``energy_release_rate`` below (``history.csv`` columns, :mod:`pldem.crack`).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    d = np.asarray(history["displacement"], dtype=float)
    fig = Figure(figsize=(6.0, 5.6), dpi=120)
    FigureCanvasAgg(fig)
    top, bottom = fig.subplots(2, 1, sharex=True)
    top.plot(d, np.asarray(history["crack_length"], dtype=float), "-o", ms=2.5, lw=1.2)
    top.set_ylabel("crack length (mm)")
    top.set_title(title or "crack growth")
    G = np.asarray(history["energy_release_rate"], dtype=float)
    bottom.plot(d, G, "-o", ms=2.5, lw=1.2, color="tab:red")
    bottom.set_ylabel("G = dissipated / crack area (N/mm)")
    bottom.set_xlabel("displacement (mm)")
    for ax in (top, bottom):
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, format="png")


# -- run.log --------------------------------------------------------------------
class _OneLineFormatter(logging.Formatter):
    """Log lines with the message on one printable line.

    A case title holding ANSI escapes or line breaks is shown escaped, never copied raw into
    ``run.log`` (tracebacks, which the formatter appends itself, keep their lines).
    """

    def __init__(self, fmt: str) -> None:
        super().__init__(fmt, "%Y-%m-%d %H:%M:%S")

    def formatMessage(self, record: logging.LogRecord) -> str:  # noqa: N802 (logging's name)
        record.message = printable(record.message)
        return super().formatMessage(record)


class AtomicLogHandler(logging.Handler):
    """Logging handler that keeps the log text and rewrites the file atomically.

    An appended log would be torn at its last line while being written; this
    one is rewritten on :meth:`flush` (called by the run at every output flush
    and at the end), so ``run.log`` always ends with a complete line.

    Parameters
    ----------
    path : path-like
        The log file; existing content is kept (a resumed run appends).
    """

    def __init__(self, path: str | os.PathLike) -> None:
        super().__init__(logging.INFO)
        self.path = Path(path)
        self._chunks: list[str] = []
        if self.path.exists():
            old = self.path.read_text(encoding="utf-8", errors="replace")
            self._chunks.append(old if old.endswith("\n") or not old else old + "\n")
        self._dirty = True
        self.setFormatter(_OneLineFormatter("%(asctime)s %(levelname)-7s %(message)s"))

    def emit(self, record: logging.LogRecord) -> None:
        """Keep the formatted record for the next flush."""
        try:
            self._chunks.append(self.format(record) + "\n")
            self._dirty = True
        except Exception:  # logging must never break the run
            self.handleError(record)

    def flush(self) -> None:
        """Rewrite the log file atomically with every record so far."""
        if not self._dirty:
            return
        if len(self._chunks) > 1:  # keep the join linear over a long run
            self._chunks = ["".join(self._chunks)]
        atomic_write(self.path, self._chunks[0] if self._chunks else "")
        self._dirty = False

    def close(self) -> None:
        """Flush and release the handler."""
        with contextlib.suppress(OSError):
            self.flush()
        super().close()


def elapsed(t0: float) -> str:
    """Wall time since ``t0`` (``time.perf_counter``) as ``h:mm:ss``."""
    s = int(time.perf_counter() - t0)
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"
