"""Case files: parse and validate a TOML case, then build a ready-to-run setup from it.

Contract
--------
* :func:`parse_case` (text) and :func:`load_case` (path, text or dict) return a frozen
  :class:`Case`: the validated data with defaults filled in (``Case.data``,
  plain TOML types), the original text and typed sections.  Parsing
  validates and builds nothing: everything that can be checked without the
  mesh or the particles is checked here, before any work.  Both take
  overrides (``{"material.E": 3e4}``, :mod:`pldem.overrides`) applied to the
  raw document before validation; ``Case.text`` is then the effective case.
* :func:`build_setup` turns a :class:`Case` into a :class:`Setup` (model,
  calibration, load factors, solver and option objects).  Building happens
  here, once: the mesh file is read and the body's particles and pairs made
  (:func:`build_body`).  It checks what needs them: the mesh itself (cell
  types, volume cells for ``mesh_mode = "cells"``, the particle-count estimate
  and round-off of a mesh body), a crack outside the body, an empty body, a
  support region that selects nothing, supports that leave a rigid-body
  motion free.
* 2D and 3D (``geometry.dim``): the body is a rectangle/box, a 2D polygon
  outline with holes, or a mesh file (filled with the lattice, or one particle
  per cell, :mod:`pldem.mesh_particles`).  A missing mesh file is reported
  while parsing; an unreadable one or an unsupported cell type when building,
  both as a CaseError at ``geometry.mesh``.
* Every problem is a :class:`CaseError` whose message is one line naming the
  key (dotted path, ``material.E``, ``supports[0].region``) and its value.
  ``ValueError`` raised by the core constructors is re-raised as such.

The format is documented key by key in ``docs/case-format.md``, whose key
tables are generated from the schema, :data:`pldem.case_schema.SCHEMA`.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._toml import tomllib
from .bonds import CutCause, PairTable, find_pairs
from .boundary import ON_BOUNDARY, bonds_leaving, in_body, ring_region
from .calibration import (
    Calibration,
    calibrate,
    calibrate_fracture_energy,
    calibrate_softening,
    elasticity_tensor,
    neighbour_offsets,
    site_volume,
    voigt,
)
from .case_schema import (
    COMPONENTS,
    CaseError,
    Material,
    OutputOptions,
    Potential,
    force_kind,
    printable,
    validate,
)
from .constraints import DirichletSet
from .contact_search import ContactOptions, SearchOptions
from .dynamic_run import DynamicRun, DynamicRunner, DynamicRunOptions, ExplicitSolver, plan_run
from .equilibrium import NewtonOptions, OpeningControl
from .files import MAX_CASE_BYTES, UnusableFileError, check_regular, read_text
from .friction import rigid_friction
from .geometry import (
    box_halfspaces,
    convex_halfspaces,
    inside_circle,
    inside_convex,
    offset_halfspaces,
    polygon_plane,
    segment_point_distance,
    segments_cross,
    segments_cross_convex,
    segments_cross_polygon,
)
from .homogenisation import calibrate_irregular
from .linear_solvers import make_linear_solver, rigid_body_modes
from .loading import FractureOptions, LoadHistoryRunner, SteppingOptions, loaded_set
from .loads import (
    ExternalLoads,
    LoadControl,
    LoadTerm,
    body_forces,
    point_forces,
    traction_forces,
)
from .memory import available_memory, estimate_memory, format_bytes, keeps_factor
from .mesh_particles import (
    MeshBody,
    cell_particles,
    fill_mesh,
    fill_polygon,
    mesh_region,
    read_mesh,
)
from .model import Model, build_model
from .overrides import (
    Override,
    apply_overrides,
    effective_text,
    override_items,
    toml_document,
)
from .pair_laws import LennardJonesLaw
from .particles import (
    Particles,
    SiteLayout,
    base_lattice,
    is_irregular,
    lattice_box,
    lattice_offsets,
    refit_radii,
)
from .rigid import (
    RigidBody,
    RigidCylinder,
    RigidPlane,
    attach_rigid_bodies,
    inside_cylinder,
)
from .shapes import (
    CURVED,
    Primitive,
    anchored_lower,
    bonds_leaving_with_bodies,
    inside_union,
    segments_leave_union,
    union_bounds,
)

__all__ = [
    "Case",
    "CaseError",
    "Crack",
    "Force",
    "Geometry",
    "Hole",
    "Loading",
    "Material",
    "Notch",
    "OutputOptions",
    "ParticleSpec",
    "Potential",
    "Setup",
    "Solver",
    "Support",
    "build_body",
    "build_setup",
    "default_case",
    "default_case_text",
    "load_case",
    "parse_case",
    "read_case",
]

Array = NDArray[np.float64]
IndexArray = NDArray[np.int64]
DEFAULT_CASE = "cracked_plate.toml"


# -- typed sections ------------------------------------------------------------
@dataclass(frozen=True)
class ParticleSpec:
    """``[particles]``: ``arrangement``, ``spacing`` (mm), counts, ``seed``, ``disorder``.

    ``spacing`` is the given one or the one ``count`` gives for a body whose size
    the case states; it is None where only the mesh tells it (``count`` with a
    mesh, or mesh cells): :func:`build_setup` resolves it (``Setup.model.particles``).
    ``seed`` and ``disorder`` (spacings) are those of an irregular arrangement
    (None and 0 for a lattice).
    """

    arrangement: str
    spacing: float | None
    max_count: int
    count: int | None = None
    seed: int | None = None
    disorder: float = 0.0

    @property
    def irregular(self) -> bool:
        """Whether the arrangement is a seeded irregular set."""
        return is_irregular(self.arrangement)


@dataclass(frozen=True)
class Crack:
    """A pre-crack.

    The segment ``start`` -> ``end`` (2D, mm) or the planar polygon ``vertices`` (3D, mm; then
    ``start``/``end`` are None).
    """

    start: tuple[float, ...] | None
    end: tuple[float, ...] | None
    vertices: tuple[tuple[float, ...], ...] = ()

    def points(self) -> Array:
        """The crack as an array: ``[2, 2]`` segment or ``[k, 3]`` polygon (mm)."""
        if self.vertices:
            return np.asarray(self.vertices, dtype=float)
        return np.asarray([self.start, self.end], dtype=float)

    def as_dict(self) -> dict:
        """The TOML table it came from (for error messages)."""
        if self.vertices:
            return {"vertices": [list(v) for v in self.vertices]}
        return {"start": list(self.start or ()), "end": list(self.end or ())}


@dataclass(frozen=True)
class Hole:
    """A circular (2D) or spherical (3D) hole: ``center`` (mm), ``radius`` (mm)."""

    center: tuple[float, ...]
    radius: float


@dataclass(frozen=True)
class Notch:
    """A cut-out.

    Polygon corners ``vertices`` (2D), convex-hull points (3D), or the box ``lower``..``upper`` (mm;
    then ``vertices`` is empty).
    """

    vertices: tuple[tuple[float, ...], ...]
    lower: tuple[float, ...] | None = None
    upper: tuple[float, ...] | None = None

    @property
    def is_box(self) -> bool:
        """Whether the notch is an axis-aligned box."""
        return self.lower is not None

    def key(self, k: int) -> tuple[str, Any]:
        """Case key and value naming this notch in error messages."""
        if self.is_box:
            return f"geometry.notches[{k}]", {
                "lower": list(self.lower or ()),
                "upper": list(self.upper or ()),
            }
        return f"geometry.notches[{k}].vertices", [list(v) for v in self.vertices]


@dataclass(frozen=True)
class Geometry:
    """``[geometry]``: the body's bounding box ``lower``..``upper`` (mm) and its edits.

    The body is the box itself (``outline``, ``bodies`` and ``mesh_path`` empty), the
    union of the shape primitives ``bodies`` (``lower``/``upper`` their bounding box),
    the 2D polygon with holes ``outline`` (rings, even-odd rule), or the mesh in the
    file ``mesh_path`` (``mesh_mode`` ``"fill"`` or ``"cells"``).  The mesh is
    read when the case is built, so a mesh body's ``lower``/``upper`` (and
    ``size``) are empty here; ``Setup.bounds`` holds them.
    """

    lower: tuple[float, ...]
    upper: tuple[float, ...]
    cracks: tuple[Crack, ...]
    holes: tuple[Hole, ...]
    notches: tuple[Notch, ...]
    dim: int = 2
    outline: tuple[tuple[tuple[float, ...], ...], ...] = ()
    mesh_path: str | None = None
    mesh_mode: str = "fill"
    bodies: tuple[Primitive, ...] = ()

    @property
    def size(self) -> tuple[float, ...]:
        """Extent along each axis (mm): width, height (and depth in 3D); empty for a mesh."""
        return tuple(u - lo for lo, u in zip(self.lower, self.upper))


@dataclass(frozen=True)
class Support:
    """One ``[[supports]]`` table.

    ``region`` is a face/edge/corner name or a box ``(xmin, xmax, ymin, ymax)``
    (2D) / ``(xmin, xmax, ymin, ymax, zmin, zmax)`` (3D) (mm); ``components``
    the prescribed axes (0 = x, 1 = y, 2 = z) and ``values`` their displacement
    at load factor 1 (mm), fixed components having 0.
    """

    name: str
    region: str | tuple[float, ...]
    components: tuple[int, ...]
    values: tuple[float, ...]
    rigid: RigidBody | None = None
    """A ``[[rigid_bodies]]`` platen or cylinder: its wall particles are the set."""

    @property
    def max_value(self) -> float:
        """Largest prescribed displacement magnitude (mm)."""
        return max((abs(v) for v in self.values), default=0.0)


@dataclass(frozen=True)
class Force:
    """One ``[[forces]]`` table.

    ``region`` is ``"all"``, a face/edge/corner name or a box (as :class:`Support`);
    ``kind`` one of ``force`` (N, total), ``traction`` (MPa), ``body`` (N/mm^3) and
    ``gravity`` (mm/s^2, with ``density`` t/mm^3); ``vector`` [dim] its value at full
    load; ``proportional`` the scaling; ``ramp`` the load factor by which a constant
    force is fully applied; ``normal`` the face axis of a traction (0 = x, 1 = y, 2 = z).
    """

    name: str
    region: str | tuple[float, ...]
    kind: str
    vector: tuple[float, ...]
    proportional: bool = True
    ramp: float = 0.0
    density: float | None = None
    normal: int | None = None


@dataclass(frozen=True)
class OpeningSpec:
    """``[loading.control]``: points ``a``, ``b`` (mm), ``direction``, final ``opening`` (mm).

    ``type`` ``"load"``: the conjugate displacement of the forces (no points), final ``opening``.
    """

    a: tuple[float, ...]
    b: tuple[float, ...]
    direction: tuple[float, ...]
    opening: float
    type: str = "opening"


@dataclass(frozen=True)
class Loading:
    """``[loading]``: the load stepping.

    Target ``load_factors`` in (0, 1], ``loaded_set``, the ``stepping`` options (``max_cutbacks``,
    ``mode``, ``event_tolerance``), optional opening ``control``.
    """

    load_factors: tuple[float, ...]
    loaded_set: str | None
    stepping: SteppingOptions
    control: OpeningSpec | None = None


@dataclass(frozen=True)
class Solver:
    """``[solver]``: the linear solver spec (name or ``(name, options)``) and Newton options."""

    linear: str | tuple[str, dict]
    newton: NewtonOptions


@dataclass(frozen=True)
class Case:
    """A validated case.

    Made by :func:`load_case` (a file, TOML text or a dict) or :func:`parse_case` (text).

    Attributes
    ----------
    data : dict
        The validated document with defaults filled in (plain TOML types).
    text : str
        The original text (written as ``case.toml`` next to the results).
    source : str
        Where the text came from (file path or ``"<case>"``).
    title : str
    material, particles, geometry, potential, supports, loading, fracture, solver, output
        Typed sections.
    dynamics : DynamicRunOptions or None
        The ``[dynamics]`` section: the case runs explicitly in time.
    overrides : tuple of (str, value)
        The overrides applied to the source (``pldem run --set``), in order;
        ``text`` is then the effective case.
    """

    data: dict
    text: str
    source: str
    title: str
    material: Material
    particles: ParticleSpec
    geometry: Geometry
    potential: Potential
    supports: tuple[Support, ...]
    loading: Loading
    fracture: FractureOptions
    solver: Solver
    output: OutputOptions
    overrides: tuple[Override, ...] = ()
    forces: tuple[Force, ...] = ()
    dynamics: DynamicRunOptions | None = None


@dataclass(frozen=True)
class Setup:
    """Everything a run needs, built from a :class:`Case` without solving.

    Run it with ``setup.make_runner().run()``.

    Attributes
    ----------
    model : Model
    calibration : Calibration
    load_factors : ndarray, shape [k]
        Increasing target load factors in (0, 1].
    linear_solver : str or (str, dict)
    newton : NewtonOptions
    fracture : FractureOptions
    stepping : SteppingOptions
    output : OutputOptions
    loaded_set : str
        Support set whose displacement/reaction is "the" load.
    loaded_component : int
        Its loading axis (0 = x, 1 = y); the calibration axis.
    control : OpeningControl, LoadControl or None
        Opening or load control (``[loading.control]``): then ``load_factors`` holds the
        target openings (mm) and the runner solves for the load factor.
    bounds : (tuple, tuple)
        Bounding box ``(lower, upper)`` of the body as given (mm): the
        rectangle/box, the outline's or the mesh's.
    dynamics : DynamicRun or None
        An explicit run (``[dynamics]``): then ``load_factors`` holds the step numbers of
        its records and ``output.every`` counts steps.
    contact : SearchOptions or None
        The contact search for new neighbours (``[contact] search = true``), skin in mm.
    notes : tuple of str
        Warnings about the case that do not stop it (``pldem run``/``info`` print them
        as ``pldem: warning:`` lines): a pre-crack through particle centres.
    """

    model: Model
    calibration: Calibration
    load_factors: Array
    linear_solver: str | tuple[str, dict]
    newton: NewtonOptions
    fracture: FractureOptions
    stepping: SteppingOptions
    output: OutputOptions
    loaded_set: str
    loaded_component: int = 0
    control: OpeningControl | LoadControl | None = None
    bounds: tuple[tuple[float, ...], tuple[float, ...]] = ((), ())
    dynamics: DynamicRun | None = None
    notes: tuple[str, ...] = ()
    contact: SearchOptions | None = None

    def make_runner(self, load_factors: Array | None = None, **overrides) -> LoadHistoryRunner:
        """The :class:`~pldem.loading.LoadHistoryRunner` of this setup.

        ``load_factors`` replaces the targets (e.g. the first few); ``overrides``
        go to the runner (``equilibrium``, ``state``, ``removals``, ...).  With
        ``dynamics``, a :class:`~pldem.dynamic_run.DynamicRunner` (``equilibrium`` is then
        an :class:`~pldem.dynamic_run.ExplicitSolver`, :func:`~pldem.dynamic_run.make_explicit`:
        where the run is).
        """
        if self.dynamics is not None:
            eq = overrides.get("equilibrium")
            if eq is not None and not isinstance(eq, ExplicitSolver):
                raise TypeError("a [dynamics] run takes an ExplicitSolver (make_explicit)")
            return DynamicRunner(
                self.model,
                self.dynamics,
                load_factors,
                fracture=self.fracture,
                state=overrides.get("state"),
                removals=overrides.get("removals"),
                loaded=self.loaded_set,
                contact=self.contact,
                equilibrium=eq,
            )
        kwargs: dict[str, Any] = dict(
            linear_solver=self.linear_solver,
            newton=self.newton,
            fracture=self.fracture,
            stepping=self.stepping,
            control=self.control,
            loaded=self.loaded_set,
            contact=self.contact,
        )
        kwargs.update(overrides)
        targets = self.load_factors if load_factors is None else load_factors
        return LoadHistoryRunner(self.model, targets, **kwargs)


# -- parsing -------------------------------------------------------------------
def _stem(source: str) -> str:
    if source.startswith("<"):
        return "case"
    return Path(source).stem or "case"


def parse_case(
    text: str,
    source: str = "<case>",
    overrides: Mapping[str, Any] | Iterable[Override] | None = None,
) -> Case:
    """Parse and validate case text, with optional overrides.

    Parameters
    ----------
    text : str
        TOML text.
    source : str
        Name used in error messages and for the default output directory.
    overrides : mapping or iterable of (key, value), optional
        Values set in the raw document before validation, by dotted key
        (``{"material.E": 3e4, "supports[1].displacement.y": 0.2}``,
        :func:`pldem.overrides.apply_overrides`).  With overrides,
        ``Case.text`` is the effective case (:func:`pldem.overrides.effective_text`).

    Raises
    ------
    CaseError
        For a TOML syntax error (with its line and column), an override that
        cannot be placed, or invalid content.
    """
    if not isinstance(text, str):
        raise CaseError(f"case text must be a string, got {type(text).__name__}", source=source)
    try:
        document = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CaseError(f"TOML syntax error: {exc}", source=source) from None
    items = override_items(overrides)
    if items:
        document = apply_overrides(document, items)
    try:
        data = validate(document)
        if "directory" not in data["output"]:
            data["output"]["directory"] = f"out/{_stem(source)}"
        if items:
            text = effective_text(document, source, items)
        case = _sections(data, text, source)
    except CaseError as exc:
        raise exc.with_source(source) from None
    return replace(case, overrides=items) if items else case


def _is_case_text(source: str) -> bool:
    """Whether the string ``source`` of :func:`load_case` is TOML text rather than a path."""
    if "\n" in source:
        return True
    return "=" in source and not Path(source).is_file()


def load_case(
    source: str | os.PathLike | Mapping[str, Any],
    overrides: Mapping[str, Any] | Iterable[Override] | None = None,
) -> Case:
    """Read and validate a case from a file, a TOML string or a dict, with optional overrides.

    Parameters
    ----------
    source : path, str or dict
        A case file (``str`` or path-like); TOML text (a ``str`` with a line
        break, or with ``=`` that names no file); or the parsed TOML document
        (a ``dict`` of plain TOML types, not changed).
    overrides : mapping or iterable of (key, value), optional
        Values set by dotted key before validation, as ``pldem run --set``
        does (``{"material.E": 3e4, "loading.steps": 200}``).

    Returns
    -------
    Case
        The validated case, as :func:`parse_case` returns it.  ``Case.text`` is
        the file's text, or with overrides (or from a dict) the effective case
        as TOML.

    Raises
    ------
    CaseError
        When the file is missing or unreadable, an override cannot be placed,
        or the content is invalid (one line naming the key and value).

    Examples
    --------
    >>> from pldem import load_case
    >>> case = load_case("cases/cracked_plate.toml", {"material.E": 3e4})  # doctest: +SKIP
    >>> case.material.E  # doctest: +SKIP
    30000.0
    >>> same = load_case(case.text)  # the effective case as TOML text  # doctest: +SKIP
    >>> same.material == case.material  # doctest: +SKIP
    True
    """
    if isinstance(source, Mapping):
        try:
            text = toml_document(dict(source))
        except TypeError as exc:
            raise CaseError(
                f"the case dict is not a TOML document ({exc})", source="<dict>"
            ) from None
        return parse_case(text, "<dict>", overrides)
    if isinstance(source, str) and _is_case_text(source):
        return parse_case(source, "<case>", overrides)
    p = Path(source)
    try:
        # regular files of at most 10 MiB only: a FIFO would block, /dev/zero never end
        text = read_text(p, MAX_CASE_BYTES)
    except UnusableFileError as exc:
        reason = "case file not found" if exc.missing else f"case file {exc.reason}"
        raise CaseError(reason, source=str(p)) from None
    return parse_case(text, str(p), overrides)


def default_case_text() -> str:
    """Text of the embedded default case (``pldem/data/cracked_plate.toml``, the paper's plate)."""
    return resources.files("pldem").joinpath("data", DEFAULT_CASE).read_text(encoding="utf-8")


def default_case() -> Case:
    """The embedded default case, parsed."""
    return parse_case(default_case_text(), DEFAULT_CASE)


def _check_one_largest(supports: Sequence[Support]) -> None:
    """Without ``loading.loaded_set``, the support with the largest displacement must be one.

    Two supports moved by the same largest amount (two loading points of a four-point
    bending test, or both ends of a bar pulled apart) leave "the" load ambiguous.
    """
    largest = max((s.max_value for s in supports), default=0.0)
    if largest == 0.0:
        return
    tied = [s.name for s in supports if s.max_value == largest]
    if len(tied) > 1:
        names = ", ".join(repr(n) for n in tied)
        raise CaseError(
            f"is not given and supports {names} share the largest prescribed displacement "
            f"({largest:g}); name the one whose displacement and reaction are the load",
            "loading.loaded_set",
        )


def read_case(path: str | None, overrides: Iterable[Override] = ()) -> Case:
    """The case file ``path`` (``None``: the embedded default case) with ``overrides`` applied."""
    if path is None:
        return parse_case(default_case_text(), DEFAULT_CASE, overrides)
    return load_case(path, overrides)


def _point(p: list[float]) -> tuple[float, ...]:
    return tuple(float(x) for x in p)


def _mesh_file(value: str, source: str) -> Path:
    """Path of ``geometry.mesh``: relative names are taken from the case file's directory."""
    path = Path(value).expanduser()
    if not path.is_absolute() and not source.startswith("<"):
        path = Path(source).parent / path
    return path


def _read_mesh(g: Geometry, value: str) -> MeshBody:
    """The mesh of ``geometry.mesh`` (given as ``value`` in the case), read from ``g.mesh_path``."""
    assert g.mesh_path is not None
    try:
        check_regular(Path(g.mesh_path))  # meshio would block on a FIFO
    except UnusableFileError as exc:
        if exc.missing:
            raise CaseError(
                f"mesh file not found ({g.mesh_path})", "geometry.mesh", value
            ) from None
        raise CaseError(f"mesh file {exc.reason}", "geometry.mesh", value) from None
    try:
        return read_mesh(g.mesh_path, g.dim)
    except FileNotFoundError:
        raise CaseError(f"mesh file not found ({g.mesh_path})", "geometry.mesh", value) from None
    except (ValueError, OSError) as exc:
        raise CaseError(str(exc), "geometry.mesh", value) from None


def _estimate_count(arrangement: str, size: tuple[float, ...], spacing: float) -> float:
    """Upper estimate of the sites of ``arrangement`` in a box of extent ``size`` (mm).

    An irregular set is estimated as its base lattice (a Poisson-disc set holds fewer).
    """
    arrangement = base_lattice(arrangement, len(size))
    if arrangement == "triangular":  # rows sqrt(3)/2 spacing apart (the 2D estimate as before)
        return (size[0] / spacing + 1.0) * (size[1] / (spacing * math.sqrt(3.0) / 2.0) + 1.0)
    _, cell = lattice_offsets(arrangement)
    # sites per unit spacing^dim is 1 / cell; the +1 per axis covers the faces
    return math.prod(s / spacing + 1.0 for s in size) / cell


def _check_size(what: str, lower: tuple[float, ...], upper: tuple[float, ...], g: dict) -> None:
    """Refuse a body of zero or overflowing extent (``what``: "the rectangle", ...)."""
    size = tuple(u - lo for lo, u in zip(lower, upper))
    if not all(math.isfinite(s) and s > 0 for s in size):
        raise CaseError(f"{what}'s size is zero or overflows", "geometry", g)


def _lattice_spacing(ps: ParticleSpec, size: tuple[float, ...]) -> tuple[float, str, Any]:
    """The lattice spacing (mm) of ``ps`` in a body of extent ``size``, with its key and value."""
    if ps.count is not None:
        return size[0] / (ps.count - 1), "particles.count", ps.count
    assert ps.spacing is not None
    return ps.spacing, "particles.spacing", ps.spacing


def _check_spacing(
    ps: ParticleSpec,
    lower: tuple[float, ...],
    upper: tuple[float, ...],
    spacing: float,
    estimate: float,
    key: str,
    value: Any,
) -> None:
    """Refuse a lattice that is too large, coarser than the body, or lost in round-off.

    Too large: an ``estimate`` of more particles than ``max_count``; coarser: a ``spacing``
    larger than the body; lost: a spacing below the round-off of the body's coordinates
    ``lower``..``upper`` (mm).
    """
    size = max(u - lo for lo, u in zip(lower, upper))
    if spacing > size:  # (and spacing**dim, the site volume, may overflow)
        raise CaseError(
            f"is larger than the body (largest extent {size:.6g}): it would hold one particle",
            key,
            value,
        )
    if not estimate <= ps.max_count:
        raise CaseError(
            f"gives about {estimate:.3g} particles, more than particles.max_count = {ps.max_count}",
            key,
            value,
        )
    # Coordinates so large that lattice steps vanish in round-off make coincident particles.
    extent = max(abs(c) for c in (*lower, *upper))
    if extent * 1e-9 > spacing:
        raise CaseError(
            f"is lost in round-off next to coordinates of size {extent:.3g}; move the origin",
            key,
            value,
        )


MAX_COORDINATE = 1e100
"""Largest body coordinate (any unit system fits; distances are squared and summed)."""
MAX_DISPLACEMENT_RATIO = 1e3
"""Prescribed displacements (and openings) are at most this many body sizes."""


def _check_displacements(data: dict, size: tuple[float, ...]) -> None:
    """Refuse displacements beyond any failure test, whose squares would overflow.

    A bond breaks at a strain of order 1e-3; a displacement of a thousand body
    sizes is a typo, and one of 1e308 mm overflows every norm (docs/model.md).
    """
    limit = MAX_DISPLACEMENT_RATIO * max(size)
    given = [
        (f"supports[{k}].displacement.{c}", v)
        for k, s in enumerate(data["supports"])
        for c, v in s["displacement"].items()
    ]
    if "control" in data["loading"]:
        given.append(("loading.control.opening", data["loading"]["control"]["opening"]))
    for key, value in given:
        if abs(value) > limit:
            raise CaseError(
                f"is more than {MAX_DISPLACEMENT_RATIO:g} times the body's size "
                f"({max(size):.6g}); a typo?",
                key,
                value,
            )


def _check_coordinates(lower: tuple[float, ...], upper: tuple[float, ...], g: dict) -> None:
    """Refuse coordinates whose squares overflow."""
    if max(abs(c) for c in (*lower, *upper)) > MAX_COORDINATE:
        raise CaseError(
            f"reaches coordinates beyond {MAX_COORDINATE:g}, whose squares overflow", "geometry", g
        )


FEATURE_REACH = 100.0
"""How far (in body sizes) a crack, hole or notch may reach beyond the body's box."""


def _check_features_near(g: Geometry) -> None:
    """Refuse a crack, hole or notch point more than :data:`FEATURE_REACH` body sizes out.

    Such a point is a typo, and the boundary sampling of a feature spans its whole
    extent: a notch vertex at -6.4e16 mm asked for 1e16 samples (a MemoryError).
    """
    lower, upper = np.asarray(g.lower, dtype=float), np.asarray(g.upper, dtype=float)
    size = float(np.max(upper - lower))
    features: list[tuple[str, Any, Array]] = []
    for k, crack in enumerate(g.cracks):
        features.append((f"geometry.cracks[{k}]", crack.as_dict(), np.asarray(crack.points())))
    for k, hole in enumerate(g.holes):
        centre = np.asarray(hole.center, dtype=float)
        box = np.stack([centre - hole.radius, centre + hole.radius])
        features.append((f"geometry.holes[{k}]", {"center": list(hole.center)}, box))
    for k, notch in enumerate(g.notches):
        key, value = notch.key(k)
        corners = notch.vertices if not notch.is_box else (notch.lower, notch.upper)
        features.append((key, value, np.asarray(corners, dtype=float)))
    for key, value, pts in features:
        out = np.maximum(lower - pts, pts - upper).max(initial=0.0)
        if not out <= FEATURE_REACH * size:
            raise CaseError(
                f"reaches {out:.3g} mm beyond the body ({FEATURE_REACH:g} body sizes at most)",
                key,
                value,
            )


def _sections(data: dict, text: str, source: str) -> Case:
    """Typed sections of validated data, plus the checks that combine sections."""
    g = data["geometry"]
    dim = g["dim"]
    mesh_path = _mesh_file(g["mesh"], source) if "mesh" in g else None
    if mesh_path is not None and not mesh_path.is_file():  # read when the case is built
        raise CaseError(f"mesh file not found ({mesh_path})", "geometry.mesh", g["mesh"])
    outline = tuple(tuple(_point(v) for v in r["vertices"]) for r in g.get("outline", []))
    lower: tuple[float, ...] = ()
    upper: tuple[float, ...] = ()
    bodies = tuple(_primitive(b) for b in g.get("bodies", []))
    if outline:
        pts = np.concatenate([np.asarray(r) for r in outline])
        lower, upper = tuple(map(float, pts.min(axis=0))), tuple(map(float, pts.max(axis=0)))
    if bodies:  # (with an outline too: the union's box)
        lower, upper = union_bounds(bodies)
        if outline:
            lower = tuple(min(a, float(b)) for a, b in zip(lower, pts.min(axis=0)))
            upper = tuple(max(a, float(b)) for a, b in zip(upper, pts.max(axis=0)))
    elif "lower" in g:
        lower, upper = _point(g["lower"]), _point(g["upper"])
    elif mesh_path is None and not outline:
        lower = _point(g["origin"])
        upper = (lower[0] + g["width"], lower[1] + g["height"])
    if mesh_path is None:
        what = "the bodies" if bodies else "the outline" if outline else "the rectangle"
        _check_size(what, lower, upper, g)
        _check_coordinates(lower, upper, g)
    geometry = Geometry(
        lower,
        upper,
        tuple(
            Crack(_point(c["start"]), _point(c["end"]))
            if "start" in c
            else Crack(None, None, tuple(_point(v) for v in c["vertices"]))
            for c in g["cracks"]
        ),
        tuple(Hole(_point(h["center"]), h["radius"]) for h in g["holes"]),
        tuple(
            Notch(tuple(_point(v) for v in n["vertices"]))
            if "vertices" in n
            else Notch((), _point(n["lower"]), _point(n["upper"]))
            for n in g["notches"]
        ),
        dim=dim,
        outline=outline,
        mesh_path=str(mesh_path) if mesh_path is not None else None,
        mesh_mode=g.get("mesh_mode", "fill"),
        bodies=bodies,
    )
    if mesh_path is None:
        _check_features_near(geometry)
    for k, notch in enumerate(geometry.notches):
        if not notch.is_box and dim == 3:
            try:
                convex_halfspaces(notch.vertices)
            except ValueError as exc:
                raise CaseError(str(exc), *notch.key(k)) from None

    p = data["particles"]
    particles = ParticleSpec(
        p["arrangement"],
        p.get("spacing"),
        p["max_count"],
        p.get("count"),
        p.get("seed"),
        float(p.get("disorder", 0.0)),
    )
    if mesh_path is None:
        # a lattice body: its size is known, so the spacing and the count estimate are too
        spacing, key, value = _lattice_spacing(particles, geometry.size)
        particles = replace(particles, spacing=float(spacing))
        # Estimate the count before allocating: a stray exponent must not hang the machine.
        estimate = _estimate_count(particles.arrangement, geometry.size, spacing)
        _check_spacing(particles, lower, upper, spacing, estimate, key, value)

    material = Material.from_data(data["material"], "material")
    potential = Potential.from_data(data["potential"], "potential")

    supports = []
    for s in data["supports"]:
        region = s["region"]
        if isinstance(region, dict):
            region = tuple(region[f"{a}{e}"] for a in COMPONENTS[:dim] for e in ("min", "max"))
        comps = [(COMPONENTS.index(c), 0.0) for c in s["fixed"]]
        comps += [(COMPONENTS.index(c), float(v)) for c, v in s["displacement"].items()]
        comps.sort()
        supports.append(
            Support(s["name"], region, tuple(c for c, _ in comps), tuple(v for _, v in comps))
        )
    for b in data["rigid_bodies"]:
        moved = tuple(float(b["displacement"].get(c, 0.0)) for c in COMPONENTS[:dim])
        body: RigidBody
        if b["type"] == "cylinder":
            axis = None
            if "axis" in b:
                norm = math.sqrt(sum(v * v for v in b["axis"]))
                axis = tuple(v / norm for v in b["axis"])
            arc = (b["arc"][0], b["arc"][1]) if "arc" in b else None
            body = RigidCylinder(
                b["name"], tuple(b["center"]), b["radius"], moved, axis, b.get("length", 0.0),
                arc, b["friction"],
            )  # fmt: skip
        else:
            norm = math.sqrt(sum(v * v for v in b["normal"]))
            normal = tuple(v / norm for v in b["normal"])
            body = RigidPlane(
                b["name"], tuple(b["point"]), normal, b["width"], moved, b["friction"]
            )
        supports.append(Support(b["name"], f"rigid {b['type']}", tuple(range(dim)), moved, body))
    if mesh_path is None:  # (a mesh body's size is known when it is built)
        _check_displacements(data, geometry.size)
    forces = _forces(data, dim)
    _check_named_regions(bodies, supports, forces)
    if all(s.max_value == 0.0 for s in supports) and not forces:
        raise CaseError(
            "no support prescribes a non-zero displacement and no force is given, so nothing "
            "loads the body",
            "supports",
        )

    lo = data["loading"]
    if "load_factors" in lo:
        factors = tuple(lo["load_factors"])
    else:
        factors = tuple(float(x) for x in np.linspace(0.0, 1.0, lo["steps"] + 1)[1:])
    control = None
    if "control" in lo:
        c = lo["control"]
        for name in ("a", "b", "direction") if c["type"] == "opening" else ():
            if len(c[name]) != dim:
                raise CaseError(
                    f"needs {dim} coordinates (geometry.dim = {dim})",
                    f"loading.control.{name}",
                    c[name],
                )
        if c["type"] == "load":
            if not any(f.proportional for f in forces):
                raise CaseError(
                    "needs a proportional [[forces]] table (w is their conjugate displacement)",
                    "loading.control.type",
                    c["type"],
                )
            control = OpeningSpec((), (), (), c["opening"], "load")
        elif not np.linalg.norm(c["direction"]) > 0:
            raise CaseError(
                "must not be the zero vector", "loading.control.direction", c["direction"]
            )
        else:
            control = OpeningSpec(tuple(c["a"]), tuple(c["b"]), tuple(c["direction"]), c["opening"])
    loading = Loading(
        factors, lo.get("loaded_set"), SteppingOptions.from_data(lo, "loading"), control
    )
    if loading.loaded_set is None:
        _check_one_largest(supports)
    if loading.loaded_set is not None:
        chosen = next(s for s in supports if s.name == loading.loaded_set)
        if chosen.max_value == 0.0:
            raise CaseError(
                "names a support without a non-zero displacement; the load needs one",
                "loading.loaded_set",
                loading.loaded_set,
            )

    sv = data["solver"]
    linear = sv["linear"]
    linear_spec: str | tuple[str, dict] = (
        linear if isinstance(linear, str) else (linear["name"], dict(linear["options"]))
    )
    return Case(
        data=data,
        text=text,
        source=source,
        title=printable(data["case"]["title"]),  # shown in logs, plots and terminals
        material=material,
        particles=particles,
        geometry=geometry,
        potential=potential,
        supports=tuple(supports),
        loading=loading,
        fracture=FractureOptions.from_data(data["fracture"], "fracture"),
        solver=Solver(linear_spec, NewtonOptions.from_data(sv["newton"], "solver.newton")),
        output=OutputOptions.from_data(data["output"], "output"),
        forces=forces,
        dynamics=(
            DynamicRunOptions.from_data(data["dynamics"], "dynamics")
            if "dynamics" in data
            else None
        ),
    )


def _primitive(body: dict) -> Primitive:
    """The :class:`~pldem.shapes.Primitive` of a validated ``[[geometry.bodies]]`` table."""
    shape = body["shape"]
    if shape in ("disc", "sphere"):
        return Primitive(shape, _point(body["center"]), (), float(body["radius"]))
    if shape == "box":
        return Primitive(shape, _point(body["lower"]), _point(body["upper"]))
    if "start" in body:
        return Primitive(shape, _point(body["start"]), _point(body["end"]), float(body["radius"]))
    centre = np.asarray(body["center"], dtype=float)
    axis = np.asarray(body["axis"], dtype=float)
    half = 0.5 * float(body["length"]) * axis / np.linalg.norm(axis)
    return Primitive(
        shape, _point(list(centre - half)), _point(list(centre + half)), float(body["radius"])
    )


def _check_named_regions(
    bodies: tuple[Primitive, ...], supports: list[Support], forces: tuple[Force, ...]
) -> None:
    """Refuse a face/edge/corner name on a curved body where the name's faces are not flat.

    A name selects the outermost lattice layer on its side of the particle cloud: on
    a disc or sphere that is the few particles at a pole.  A cylinder whose axis is a
    coordinate axis has flat end faces, whose names stay usable.
    """
    curved = [b for b in bodies if b.shape in CURVED]
    if not curved:
        return
    flat = set(range(3))
    for b in curved:
        axis = np.asarray(b.b, dtype=float) - np.asarray(b.a, dtype=float) if b.b else None
        along = {
            d
            for d in range(3)
            if axis is not None
            and np.allclose(np.delete(axis, d), 0.0, atol=1e-12 * np.abs(axis).max())
        }
        flat &= along
    named = [(f"supports[{k}].region", s.region) for k, s in enumerate(supports) if not s.rigid]
    named += [(f"forces[{k}].region", f.region) for k, f in enumerate(forces)]
    for key, region in named:
        if not isinstance(region, str) or region == "all":
            continue
        parts = region.split("_")
        axes = {d for d, pair in enumerate(FACE_NAMES) if pair[0] in parts or pair[1] in parts}
        if not axes <= flat:
            raise CaseError(
                "a named region is the outermost lattice layer, a few particles on a curved "
                "body (disc, sphere, cylinder side): give a box such as { ymin = ... }",
                key,
                region,
            )


def _forces(data: dict, dim: int) -> tuple[Force, ...]:
    """The typed ``[[forces]]`` tables of validated ``data``."""
    out = []
    for f in data.get("forces", []):
        region = f["region"]
        if isinstance(region, dict):
            region = tuple(region[f"{a}{e}"] for a in COMPONENTS[:dim] for e in ("min", "max"))
        kind = force_kind(f)
        vector = tuple(float(f[kind].get(c, 0.0)) for c in COMPONENTS[:dim])
        normal = None
        if "normal" in f:
            normal = COMPONENTS.index(f["normal"])
        elif kind == "traction":
            assert isinstance(region, str)
            normal = next(d for d, pair in enumerate(FACE_NAMES) if region in pair)
        out.append(
            Force(
                f["name"],
                region,
                kind,
                vector,
                f["scaling"] == "proportional",
                float(f["ramp"]),
                f.get("density"),
                normal,
            )
        )
    return tuple(out)


def _core(key: str, factory: Any, *args: Any) -> Any:
    """Call a core constructor, turning its ``ValueError`` into a :class:`CaseError` at ``key``."""
    try:
        return factory(*args)
    except (ValueError, ArithmeticError) as exc:
        raise CaseError(str(exc), key) from None


# -- building ------------------------------------------------------------------
def _body_particles(case: Case, mesh: MeshBody | None) -> Particles:
    """The particles of the body before holes and notches: lattice box, outline or ``mesh``.

    A mesh body is checked first for what needs the mesh: its size, volume cells
    for ``mesh_mode = "cells"``, the particle-count estimate and round-off (a
    lattice body had these checks when the case was parsed).
    """
    g, ps, t = case.geometry, case.particles, case.material.thickness
    if mesh is None:
        assert ps.spacing is not None  # resolved when the case was parsed
        sites = SiteLayout(ps.arrangement, ps.spacing, t, ps.seed or 0, ps.disorder)
        try:
            if g.bodies:
                period = _lattice_period(ps.arrangement, ps.spacing, g.dim)
                box = sites.box(anchored_lower(g.lower, g.bodies[0].anchor, period), g.upper)
                inside = inside_union(g.bodies, box.positions, ON_BOUNDARY * ps.spacing)
                if g.outline:
                    inside |= in_body(ring_region(list(g.outline)), box.positions, ps.spacing)
                return refit_radii(box.subset(inside))
            if g.outline:
                return fill_polygon(list(g.outline), sites)
            if ps.irregular:
                return sites.box(g.lower, g.upper)
            return lattice_box(ps.arrangement, g.lower, g.upper, ps.spacing, t)
        except (ValueError, ArithmeticError) as exc:
            raise CaseError(str(exc), "particles") from None
    value = case.data["geometry"]["mesh"]
    lower, upper = _body_bounds(g, mesh)
    _check_size("the mesh", lower, upper, case.data["geometry"])
    _check_coordinates(lower, upper, case.data["geometry"])
    _check_displacements(case.data, tuple(u - lo for lo, u in zip(lower, upper)))
    if g.mesh_mode == "cells":
        if not mesh.volume_cells:
            raise CaseError(
                "mesh_mode = 'cells' needs volume cells (triangles/quads in 2D, tetrahedra/"
                "hexahedra in 3D); this mesh has only boundary cells: use mesh_mode = 'fill'",
                "geometry.mesh",
                value,
            )
        try:
            cells = cell_particles(mesh, t, ps.arrangement)
        except ValueError as exc:
            raise CaseError(str(exc), "geometry.mesh", value) from None
        estimate = float(mesh.cell_count)
        _check_spacing(ps, lower, upper, cells.spacing, estimate, "geometry.mesh", value)
        return cells
    size = tuple(u - lo for lo, u in zip(lower, upper))
    spacing, key, key_value = _lattice_spacing(ps, size)
    # Estimate the count before allocating: a stray exponent must not hang the machine.
    estimate = _estimate_count(ps.arrangement, size, spacing)
    _check_spacing(ps, lower, upper, spacing, estimate, key, key_value)
    try:
        sites = SiteLayout(ps.arrangement, float(spacing), t, ps.seed or 0, ps.disorder)
        return fill_mesh(mesh, sites)
    except ValueError as exc:
        raise CaseError(str(exc), "geometry.mesh", g.mesh_path) from None


def _lattice_period(arrangement: str, spacing: float, dim: int) -> tuple[float, ...]:
    """How far (mm) along each axis the lattice of ``arrangement`` repeats itself."""
    base = base_lattice(arrangement, dim)
    if base == "triangular":
        return (spacing, spacing * math.sqrt(3.0))  # two staggered rows
    if base == "fcc":
        return (spacing * math.sqrt(2.0),) * 3  # the cubic cell
    return (spacing,) * dim


def _body_bounds(g: Geometry, mesh: MeshBody | None) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Bounding box ``(lower, upper)`` of the body as given (mm): the geometry's, or the mesh's."""
    if mesh is None:
        return g.lower, g.upper
    lower, upper = mesh.bounds
    return tuple(map(float, lower)), tuple(map(float, upper))


def _notch_halfspaces(notch: Notch, spacing: float) -> Array:
    """Half-spaces of a box/convex notch shrunk by the boundary tolerance (``A x + b <= 0``)."""
    if notch.lower is not None and notch.upper is not None:
        h = box_halfspaces(notch.lower, notch.upper)
    else:
        h = convex_halfspaces(notch.vertices)
    return offset_halfspaces(h, ON_BOUNDARY * spacing)


def _notch_inside(notch: Notch, x: Array, spacing: float) -> NDArray[np.bool_]:
    """Sites farther than the boundary tolerance inside the notch."""
    if not notch.is_box and x.shape[1] == 2:
        return ~in_body(ring_region([notch.vertices], cutout=True), x, spacing)
    return inside_convex(x, _notch_halfspaces(notch, spacing))


def _notch_cuts(notch: Notch, x: Array, i: IndexArray, j: IndexArray, spacing: float):
    """Bonds that pass through a notch's interior (farther than the tolerance from its boundary)."""
    if not notch.is_box and x.shape[1] == 2:
        return bonds_leaving(ring_region([notch.vertices], cutout=True), x, i, j, spacing)
    return segments_cross_convex(x[i], x[j], _notch_halfspaces(notch, spacing))


def build_body(case: Case, mesh: MeshBody | None = None) -> tuple[Particles, PairTable]:
    """Particles and pair table of the case's body (lattice minus holes/notches, cracks cut).

    Bonds whose straight segment crosses a crack or passes through the body's
    exterior (a hole, a notch, outside an outline or mesh surface) are not
    created (contact-only pairs, ``PairTable.cut_by`` says why): their line of
    action would run through empty space.  The boundary belongs to the body:
    a bond along it or from a particle on it keeps its bond (:mod:`pldem.boundary`).

    ``mesh`` is the case's mesh when the caller has read it already; otherwise a
    mesh body's file ``geometry.mesh_path`` is read here.

    Raises
    ------
    CaseError
        For a bad mesh, an empty body, a hole/notch/crack that touches nothing, or a
        body without bonds.
    """
    g, pot = case.geometry, case.potential
    if mesh is None and g.mesh_path is not None:
        mesh = _read_mesh(g, case.data["geometry"]["mesh"])
    lattice = _body_particles(case, mesh)
    if lattice.count == 0:
        raise CaseError(
            "the body holds no particle: the spacing is larger than the body",
            "geometry.mesh" if g.mesh_path is not None else "geometry",
            g.mesh_path if g.mesh_path is not None else CaseError._NO_VALUE,
        )
    spacing = lattice.spacing  # the given, the count's, or the mesh cells' mean spacing
    tol = ON_BOUNDARY * spacing
    keep = np.ones(lattice.count, dtype=bool)
    for k, hole in enumerate(g.holes):
        inside = inside_circle(lattice.positions, hole.center, max(hole.radius - tol, 0.0))
        if not inside.any():
            raise CaseError(
                "removes no particle (outside the body or smaller than the spacing)",
                f"geometry.holes[{k}]",
                {"center": list(hole.center), "radius": hole.radius},
            )
        keep &= ~inside
    for k, notch in enumerate(g.notches):
        inside = _notch_inside(notch, lattice.positions, spacing)
        if not inside.any():
            raise CaseError(
                "removes no particle (outside the body or thinner than the spacing)",
                *notch.key(k),
            )
        keep &= ~inside
    if not keep.any():
        raise CaseError("holes and notches remove every particle: the body is empty", "geometry")
    particles = refit_radii(lattice.subset(keep)) if not keep.all() else lattice
    if particles.count < 2:
        raise CaseError("the body has fewer than two particles", "geometry")

    if pot.horizon < 2.0 * (1.0 - 1e-9):
        raise CaseError(
            "horizon too small to bond anything: nearest neighbours are 2 mean radii apart",
            "potential.horizon",
            pot.horizon,
        )
    pairs = find_pairs(particles, pot.horizon)
    x = particles.positions
    p, q = x[pairs.i], x[pairs.j]
    cut_by = np.zeros(pairs.count, dtype=np.int8)

    def mark(cut: NDArray[np.bool_], cause: CutCause) -> None:
        cut_by[cut & (cut_by == CutCause.NONE)] = cause  # the first cause that applies

    for k, crack in enumerate(g.cracks):
        pts = crack.points()
        if g.dim == 2:
            cut = segments_cross(p, q, pts[0], pts[1])
        else:
            cut = segments_cross_polygon(p, q, pts)
        if not cut.any():
            raise CaseError(
                "cuts no bond: the crack lies outside the body",
                f"geometry.cracks[{k}]",
                crack.as_dict(),
            )
        mark(cut, CutCause.CRACK)
    for hole in g.holes:
        mark(
            segment_point_distance(p, q, np.asarray(hole.center)) < hole.radius - tol, CutCause.HOLE
        )
    for notch in g.notches:
        mark(_notch_cuts(notch, x, pairs.i, pairs.j, spacing), CutCause.NOTCH)
    # re-entrant corners and slits of an outline or mesh must not be bridged by bonds
    if g.outline and g.bodies:
        region = ring_region(list(g.outline))
        cut = bonds_leaving_with_bodies(region, g.bodies, x, pairs.i, pairs.j, spacing)
        mark(cut, CutCause.BOUNDARY)
    elif mesh is not None or g.outline:
        region = mesh_region(mesh) if mesh is not None else ring_region(list(g.outline))
        mark(bonds_leaving(region, x, pairs.i, pairs.j, spacing), CutCause.BOUNDARY)
    elif len(g.bodies) > 1:  # a single primitive is convex: no bond between its sites leaves it
        mark(segments_leave_union(g.bodies, p, q, tol), CutCause.BOUNDARY)
    if not pot.bonds:  # a granular assembly: contact only, whatever else cuts its pairs
        mark(np.ones(pairs.count, dtype=bool), CutCause.COHESIONLESS)
    bonded = cut_by == CutCause.NONE
    if pot.bonds and not bonded.any():
        raise CaseError("the body has no bond", "potential.horizon", pot.horizon)
    # (sites of a perturbed lattice may come within (1 - 2 x 0.45) spacings of each other)
    closest = 0.2 if g.mesh_mode == "cells" else 0.05 if case.particles.irregular else 1.0
    if pairs.length.min() < 0.5 * particles.spacing * closest:
        if g.mesh_path is not None and g.mesh_mode == "cells":
            raise CaseError(
                "two mesh cells have (almost) the same centroid", "geometry.mesh", g.mesh_path
            )
        raise CaseError(
            "particles coincide in round-off; move the rectangle nearer the origin",
            "geometry.lower",
            list(g.lower),
        )
    return particles, PairTable(pairs.i, pairs.j, pairs.length, bonded, cut_by)


FACE_NAMES = (("left", "right"), ("bottom", "top"), ("back", "front"))
"""Names of the low/high faces along x, y and z."""


def _region_indices(particles: Particles, region: str | tuple, spacing: float) -> IndexArray:
    """Particles selected by a face/edge/corner name or a box (inclusive, round-off tolerant).

    A name selects the outermost particle layer on each named side of the
    particle cloud (intersected).  A name that names every axis (``top_right``
    in 2D, ``bottom_left_back`` in 3D) is a corner: the one particle nearest
    that corner of the bounding box; a 3D name of two faces is the edge line.
    """
    x = particles.positions
    dim = x.shape[1]
    if isinstance(region, tuple):
        eps = 1e-9 * spacing
        sel = np.ones(x.shape[0], dtype=bool)
        for d in range(dim):
            sel &= (x[:, d] >= region[2 * d] - eps) & (x[:, d] <= region[2 * d + 1] + eps)
        return np.flatnonzero(sel)
    # The outermost layer of particles: rows of a triangular lattice are staggered by
    # half a spacing along x, so its left/right layers are half a spacing thick.  Mesh
    # centroids are irregular: their layer is half a (mean) spacing thick.
    staggered = particles.arrangement == "triangular"
    irregular = particles.arrangement == "custom" or is_irregular(particles.arrangement)
    tol = np.full(dim, (0.5 if irregular else 0.25) * spacing)
    if staggered:
        tol[0] = 0.5 * spacing * (1.0 + 1e-6)
    lo, hi = x.min(axis=0), x.max(axis=0)
    sel = np.ones(x.shape[0], dtype=bool)
    named = np.zeros(dim, dtype=bool)
    corner = lo.copy()
    parts = region.split("_")
    for d in range(dim):
        low, high = FACE_NAMES[d]
        if low in parts:
            sel &= x[:, d] <= lo[d] + tol[d]
            named[d] = True
        elif high in parts:
            sel &= x[:, d] >= hi[d] - tol[d]
            named[d], corner[d] = True, hi[d]
    idx = np.flatnonzero(sel)
    if named.all():
        # a corner is one particle: the one nearest the corner of the bounding box.  On an
        # fcc lattice the named faces may share no site (alternate layers are staggered):
        # then the nearest particle of the whole cloud is the corner.
        pool = idx if idx.size else np.arange(x.shape[0])
        idx = pool[[np.argmin(np.linalg.norm(x[pool] - corner, axis=1))]]
    return idx


def _constraints(case: Case, particles: Particles) -> tuple[DirichletSet, ...]:
    sets = []
    names = [f"{a}{e}" for a in COMPONENTS[: particles.dim] for e in ("min", "max")]
    for k, s in enumerate(case.supports):
        if s.rigid is not None:  # its wall particles: pldem.rigid.attach_rigid_bodies
            continue
        idx = _region_indices(particles, s.region, particles.spacing)
        if idx.size == 0:
            value: Any = s.region if isinstance(s.region, str) else dict(zip(names, s.region))
            raise CaseError("selects no particle", f"supports[{k}].region", value)
        sets.append(_core(f"supports[{k}]", DirichletSet, s.name, idx, s.components, s.values))
    return tuple(sets)


def _check_rigid_modes(sets: tuple[DirichletSet, ...], particles: Particles) -> None:
    """Refuse supports that leave the body free to translate or rotate as a rigid body.

    The rigid modes (``dim`` translations, 1 rotation in 2D, 3 in 3D,
    :func:`pldem.linear_solvers.rigid_body_modes`) are evaluated on the
    prescribed degrees of freedom: the supports hold them all when that matrix
    has full column rank.
    """
    dim = particles.dim
    x = particles.positions
    scale = float(np.abs(x - x.mean(axis=0)).max()) or 1.0
    dofs = np.concatenate([s.indices * dim + c for s in sets for c in s.components])
    R = rigid_body_modes(x / scale, dofs)  # [prescribed, modes], translations first
    for c, axis in enumerate(COMPONENTS[:dim]):
        if not R[:, c].any():
            raise CaseError(
                f"no support holds {axis}: the body is free to translate along {axis}", "supports"
            )
    if np.linalg.matrix_rank(R, tol=1e-9 * math.sqrt(R.shape[0])) < R.shape[1]:
        raise CaseError(
            "the supports leave the body free to rotate; prescribe more components", "supports"
        )


def _loaded(case: Case) -> tuple[int, str, int]:
    """Index, name and component of the loaded support (largest prescribed value by default)."""
    best = (-1, 0, 0.0)
    for k, s in enumerate(case.supports):
        if case.loading.loaded_set is not None and s.name != case.loading.loaded_set:
            continue
        for c, v in zip(s.components, s.values):
            if abs(v) > abs(best[2]):
                best = (k, c, v)
    k, c, _ = best
    return k, case.supports[k].name, c


def _calibration_key(message: str) -> str:
    """Case key of a parameter named at the start of a calibration error message."""
    for word, key in (
        ("youngs_modulus", "material.E"),
        ("tensile_strength", "material.tensile_strength"),
        ("fracture_energy", "material.fracture_energy"),
        ("thickness", "material.thickness"),
        ("spacing", "particles.spacing"),
        ("horizon", "potential.horizon"),
        ("n ", "potential.n"),
        ("critical_strain", "material.tensile_strength"),
        ("contact_exponent", "potential.contact_exponent"),
        ("K0", "material.E"),
    ):
        if message.startswith(word):
            return key
    return "material"


def _check_lattice_stable(case: Case, spacing: float) -> None:
    """Refuse a horizon whose lattice has a zero-energy strain (no shear stiffness).

    The lattice is that of ``spacing`` (mm).  Mesh-cell particles are checked as the lattice
    they are calibrated as.
    """
    ps, pot = case.particles, case.potential
    if ps.irregular:
        return  # the homogenisation measures the whole elasticity matrix (checked there)
    offsets = neighbour_offsets(ps.arrangement, spacing, pot.horizon)
    C = voigt(elasticity_tensor(offsets, 1.0, site_volume(ps.arrangement, spacing)))
    eig = np.linalg.eigvalsh(C)
    if not eig.min() > 1e-9 * eig.max():
        raise CaseError(
            "horizon too small: the lattice has no shear stiffness (square lattices need "
            "> 2.83 mean radii so that diagonal neighbours bond)",
            "potential.horizon",
            pot.horizon,
        )


def build_setup(case: Case) -> Setup:
    """Build the model, calibration, load factors and options of ``case`` without solving.

    The mesh of a mesh body is read here, once.

    Raises
    ------
    CaseError
        For mesh and geometry problems (an unreadable mesh, crack outside the
        body, empty body, support region selecting nothing, supports leaving a
        rigid-body motion free) and for anything the core constructors refuse.
    """
    try:
        return _build_setup(case)
    except CaseError as exc:
        raise exc.with_source(case.source) from None


def _check_memory(case: Case, mesh: MeshBody | None) -> None:
    """Refuse, before allocating anything, a case that cannot fit in the free memory.

    The counts are estimated from the lattice (sites in the bounding box, bonds
    of a bulk site) and passed to the estimate ``pldem info`` prints.
    """
    g, ps, pot = case.geometry, case.particles, case.potential
    if mesh is not None and g.mesh_mode == "cells":
        count, key, value = float(mesh.cell_count), "geometry.mesh", g.mesh_path
    else:
        lower, upper = _body_bounds(g, mesh)
        size = tuple(u - lo for lo, u in zip(lower, upper))
        if not all(math.isfinite(v) and v > 0 for v in size):
            return  # the body's own checks report it
        spacing, key, value = _lattice_spacing(ps, size)
        count = _estimate_count(ps.arrangement, size, spacing)
    if not count <= ps.max_count:
        return  # refused by the particle-count check of the body, with its own message
    # bonds per bulk site do not depend on the spacing: count them at spacing 1
    lattice = base_lattice(ps.arrangement, g.dim)
    pairs = count * neighbour_offsets(lattice, 1.0, pot.horizon).shape[0] / 2.0
    need = estimate_memory(
        count, pairs, g.dim, count * g.dim, factor=keeps_factor(case.solver.linear)
    ).total
    free = available_memory()
    if free is not None and need > free:
        raise CaseError(
            f"needs about {format_bytes(need)} of memory ({count:.3g} particles, {pairs:.3g} "
            f"pairs: the estimate of pldem info), more than the {format_bytes(free)} available",
            key,
            value,
        )


def _build_setup(case: Case) -> Setup:
    g = case.geometry
    mesh = _read_mesh(g, case.data["geometry"]["mesh"]) if g.mesh_path is not None else None
    _check_memory(case, mesh)
    particles, pairs = build_body(case, mesh)
    spacing = particles.spacing  # the given, the count's, or the mesh cells' mean spacing
    constraints = _constraints(case, particles)
    _check_rigid_modes(constraints, particles)
    _, loaded_name, axis = _loaded(case)
    loads = _loads(case, particles)
    planes = tuple(s.rigid for s in case.supports if s.rigid is not None)
    for k, body in enumerate(planes):
        if not isinstance(body, RigidCylinder):
            continue
        if not body.radius > 0.5 * spacing:
            raise CaseError(
                f"must exceed half the particle spacing {spacing:g} (the wall particles' radius)",
                f"rigid_bodies[{k}].radius",
                body.radius,
            )
        if np.any(inside_cylinder(body, particles.positions, 1e-9 * spacing)):
            raise CaseError(
                "puts particle centres of the body inside the cylinder (it must touch the "
                "body from outside)",
                f"rigid_bodies[{k}].center",
                list(body.center),
            )
    if planes:  # the wall particles follow the body's, whose indices the sets above keep
        particles, pairs, walls = _core(
            "rigid_bodies", attach_rigid_bodies, particles, pairs, planes, case.potential.horizon
        )
        constraints = constraints + walls
    if loads is not None and all(s.max_value == 0.0 for s in case.supports):
        axis = _force_axis(case)  # load control: the forces set the loading axis
    _check_lattice_stable(case, spacing)
    mat, pot, ps = case.material, case.potential, case.particles
    # the arguments every calibration takes after E and its strength
    lattice = (ps.arrangement, spacing, pot.horizon, pot.n, mat.thickness, axis)
    try:
        poisson = mat.poisson if pot.many_body else None
        if ps.irregular:
            assert mat.tensile_strength is not None  # the schema asks for it
            cal = calibrate_irregular(
                mat.E, mat.tensile_strength, *lattice, ps.disorder, particles.dim,
                poisson_ratio=poisson, plane=mat.plane, fracture_energy=mat.fracture_energy,
                softening=pot.softening,
            )  # fmt: skip
        elif mat.fracture_energy is not None and mat.tensile_strength is not None:
            cal = calibrate_softening(
                mat.E, mat.tensile_strength, mat.fracture_energy, *lattice, pot.softening,
                poisson_ratio=poisson, plane=mat.plane,
            )  # fmt: skip
        elif mat.fracture_energy is not None:
            cal = calibrate_fracture_energy(mat.E, mat.fracture_energy, *lattice)
        else:
            assert mat.tensile_strength is not None  # the schema asks for one of the two
            cal = calibrate(mat.E, mat.tensile_strength, *lattice, poisson, mat.plane)
        law = LennardJonesLaw(
            cal.K0,
            pot.n,
            cal.critical_strain,
            pot.contact_exponent,
            cal.softening,
            cal.tail,
            pot.damage,
        )
    except (ValueError, ArithmeticError) as exc:
        key = _calibration_key(str(exc))
        value = {
            "material.E": mat.E,
            "material.tensile_strength": mat.tensile_strength,
            "material.fracture_energy": mat.fracture_energy,
            "material.thickness": mat.thickness,
            "particles.spacing": spacing,
            "potential.horizon": pot.horizon,
            "potential.n": pot.n,
            "potential.contact_exponent": pot.contact_exponent,
        }.get(key, CaseError._NO_VALUE)
        raise CaseError(f"calibration failed: {exc}", key, value) from None
    model = _core(
        "supports",
        build_model,
        particles,
        pairs,
        law,
        constraints,
        pot.contact,
        cal.volumetric_modulus,
        cal.reference_weight or None,
        loads,
        not pot.bonds,
    )
    rigid = [s.rigid for s in case.supports if s.rigid is not None]
    if any(b.friction > 0.0 for b in rigid):
        k = next(k for k, b in enumerate(rigid) if b.friction > 0.0)
        if case.dynamics is None:
            raise CaseError(
                "Coulomb friction needs an explicit [dynamics] run (its slip law has no "
                "potential and no symmetric tangent: docs/model.md, section 14)",
                f"rigid_bodies[{k}].friction",
                rigid[k].friction,
            )
        walls = model.constraints[len(model.constraints) - len(rigid) :]
        friction = rigid_friction(model.pairs, walls, [b.friction for b in rigid], law.K0)
        model = replace(model, friction=friction)
    # Making the solver once checks its name and options now rather than at the first solve.
    _core("solver.linear", make_linear_solver, case.solver.linear)
    lo = case.loading
    targets = np.asarray(lo.load_factors, dtype=float)
    control = None
    if lo.control is not None:
        control = (
            LoadControl() if lo.control.type == "load" else _opening_control(lo.control, particles)
        )
        targets = targets * lo.control.opening  # the steps are fractions of the final opening
    output, dynamics = case.output, None
    if case.dynamics is not None:
        if control is not None:
            raise CaseError(
                "a [dynamics] run follows the load factor in time; remove loading.control",
                "loading.control.type",
                lo.control.type if lo.control is not None else "",
            )
        value = loaded_set(model, loaded_name)[2] if model.constraints else 0.0
        dynamics = plan_run(model, case.dynamics, value)
        targets = dynamics.record_steps
        # a VTU every `output.every` records: the session counts steps
        output = replace(output, every=output.every * dynamics.record_every)
    return Setup(
        model=model,
        calibration=cal,
        load_factors=targets,
        linear_solver=case.solver.linear,
        newton=case.solver.newton,
        fracture=case.fracture,
        stepping=lo.stepping,
        output=output,
        loaded_set=loaded_name,
        loaded_component=axis,
        control=control,
        bounds=_body_bounds(g, mesh),
        dynamics=dynamics,
        notes=crack_notes(case, particles),
        contact=_contact_search(case, particles, lo.stepping.mode),
    )


def _contact_search(case: Case, particles: Particles, mode: str) -> SearchOptions | None:
    """The ``[contact]`` search of ``case`` (skin in mm), or None when it is off."""
    if "contact" not in case.data:
        return None
    search = ContactOptions.from_data(case.data["contact"], "contact")
    if search.search and case.dynamics is None and case.fracture.enabled and mode == "path":
        raise CaseError(
            "the search checks between load steps: needs loading.mode 'fixed' or "
            "'event', not 'path'",
            "contact.search",
            True,
        )
    return search.search_options(particles.spacing)


CENTRE_TOLERANCE = 1e-6
"""A pre-crack within this many spacings of a particle centre passes through it."""


def crack_notes(case: Case, particles: Particles) -> tuple[str, ...]:
    """Warnings for pre-cracks that pass through particle centres (within 1e-6 spacings).

    A bond that touches a crack counts as crossing it (:func:`pldem.geometry.segments_cross`),
    so a crack along a lattice row cuts every bond of the particles on it except those
    along the row: a chain of particles bonded only to each other, a crack a spacing
    wide instead of a cut between two rows.
    """
    x = particles.positions
    tol = CENTRE_TOLERANCE * particles.spacing
    notes = []
    for k, crack in enumerate(case.geometry.cracks):
        pts = np.asarray(crack.points(), dtype=float)
        if case.geometry.dim == 2:
            a, e = pts[0], pts[1] - pts[0]
            t = np.clip((x - a) @ e / max(float(e @ e), 1e-300), 0.0, 1.0)
            on = np.linalg.norm(x - (a + t[:, None] * e), axis=1) <= tol
        else:
            _, normal, _ = polygon_plane(pts)
            on = segments_cross_polygon(x - tol * normal, x + tol * normal, pts)
        count = int(np.count_nonzero(on))
        if count:
            notes.append(
                f"geometry.cracks[{k}] passes through {count} particle centre(s) (within "
                f"{CENTRE_TOLERANCE:g} spacings): their bonds across it are all cut, leaving "
                "them bonded only along the crack; move it off the lattice sites "
                "(e.g. by half a spacing)"
            )
    return tuple(notes)


def _loads(case: Case, particles: Particles) -> ExternalLoads | None:
    """The prescribed forces of ``case`` on ``particles`` (None without ``[[forces]]``).

    Raises :class:`CaseError` for a region that selects no particle.
    """
    if not case.forces:
        return None
    n, dim = particles.count, particles.dim
    names = [f"{a}{e}" for a in COMPONENTS[:dim] for e in ("min", "max")]
    terms = []
    for k, f in enumerate(case.forces):
        if f.region == "all":
            idx = np.arange(n, dtype=np.int64)
        else:
            idx = _region_indices(particles, f.region, particles.spacing)
        if idx.size == 0:
            value: Any = f.region if isinstance(f.region, str) else dict(zip(names, f.region))
            raise CaseError("selects no particle", f"forces[{k}].region", value)
        vec = np.asarray(f.vector, dtype=float)
        if f.kind == "force":
            forces = point_forces(n, idx, vec)
        elif f.kind == "traction":
            assert f.normal is not None
            forces = traction_forces(
                particles.positions, particles.radii, idx, f.normal, vec, particles.thickness
            )
        else:
            density = vec if f.kind == "body" else (f.density or 0.0) * vec
            forces = body_forces(particles.volumes, idx, density)
        if not np.any(forces):
            value = f.region if isinstance(f.region, str) else dict(zip(names, f.region))
            raise CaseError(
                "the face has no extent (one particle): give a point load as force",
                f"forces[{k}].region",
                value,
            )
        terms.append(LoadTerm(f.name, forces, f.proportional, f.ramp))
    return ExternalLoads(tuple(terms))


def _force_axis(case: Case) -> int:
    """The loading axis of a force-driven case: the largest component of its first driving force."""
    driving = [f for f in case.forces if f.proportional] or list(case.forces)
    return int(np.argmax(np.abs(np.asarray(driving[0].vector))))


def _opening_control(spec: OpeningSpec, particles: Particles) -> OpeningControl:
    """The opening between the particles nearest to ``spec.a`` and ``spec.b``."""
    x = particles.positions
    a = int(np.argmin(np.linalg.norm(x - np.asarray(spec.a), axis=1)))
    b = int(np.argmin(np.linalg.norm(x - np.asarray(spec.b), axis=1)))
    if a == b:
        raise CaseError(
            "selects the same particle as loading.control.a; the opening needs two",
            "loading.control.b",
            list(spec.b),
        )
    return OpeningControl(a, b, tuple(float(v) for v in spec.direction))
