"""Case files: parse and validate a TOML case, then build a ready-to-run setup from it.

Contract
--------
* :func:`parse_case` (text) and :func:`load_case` (path) return a frozen
  :class:`Case`: the validated data with defaults filled in (``Case.data``,
  plain TOML types), the original text and typed sections.  Everything that
  can be checked without particles is checked here, before any work.
* :func:`build_setup` turns a :class:`Case` into a :class:`Setup` (model,
  calibration, load factors, solver and option objects), checking what needs
  the particles: a crack outside the body, an empty body, a support region
  that selects nothing, supports that leave a rigid-body motion free, nothing
  that loads the body.
* Every problem is a :class:`CaseError` whose message is one line naming the
  key (dotted path, ``material.E``, ``supports[0].region``) and its value.
  ``ValueError`` raised by the core constructors is re-raised as such.

The format is documented key by key in ``docs/case-format.md``; the schema
itself is :data:`pldem.case_schema.SCHEMA`.
"""

from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10 needs the tomli backport
    import tomli as tomllib

from .bonds import PairTable, find_pairs
from .calibration import (
    Calibration,
    calibrate,
    elasticity_tensor,
    neighbour_offsets,
    site_volume,
    voigt,
)
from .case_schema import COMPONENTS, CaseError, validate
from .constraints import DirichletSet
from .equilibrium import NewtonOptions
from .geometry import inside_circle, inside_polygon, segments_cross
from .linear_solvers import make_linear_solver
from .loading import FractureOptions, SteppingOptions
from .model import Model, build_model
from .pair_laws import LennardJonesLaw
from .particles import Particles, lattice_box

__all__ = [
    "Case",
    "CaseError",
    "Crack",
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
]

Array = NDArray[np.float64]
IndexArray = NDArray[np.int64]
DEFAULT_CASE = "cracked_plate.toml"


# -- typed sections ------------------------------------------------------------
@dataclass(frozen=True)
class Material:
    """``[material]``: Young's modulus ``E`` (MPa), ``tensile_strength`` (MPa),
    ``thickness`` (mm) and the informational ``poisson`` ratio (or None)."""

    E: float
    tensile_strength: float
    thickness: float
    poisson: float | None


@dataclass(frozen=True)
class ParticleSpec:
    """``[particles]``: lattice ``arrangement``, resolved ``spacing`` (mm), ``max_count``."""

    arrangement: str
    spacing: float
    max_count: int


@dataclass(frozen=True)
class Crack:
    """A pre-crack segment from ``start`` to ``end`` (mm)."""

    start: tuple[float, float]
    end: tuple[float, float]


@dataclass(frozen=True)
class Hole:
    """A circular hole: ``center`` (mm), ``radius`` (mm)."""

    center: tuple[float, float]
    radius: float


@dataclass(frozen=True)
class Notch:
    """A polygonal cut-out with corners ``vertices`` (mm)."""

    vertices: tuple[tuple[float, float], ...]


@dataclass(frozen=True)
class Geometry:
    """``[geometry]``: the rectangle ``lower``..``upper`` (mm) and its edits."""

    lower: tuple[float, float]
    upper: tuple[float, float]
    cracks: tuple[Crack, ...]
    holes: tuple[Hole, ...]
    notches: tuple[Notch, ...]

    @property
    def size(self) -> tuple[float, float]:
        """Width and height (mm)."""
        return (self.upper[0] - self.lower[0], self.upper[1] - self.lower[1])


@dataclass(frozen=True)
class Potential:
    """``[potential]``: exponent ``n``, ``horizon`` (mean radii), ``contact`` and
    ``contact_exponent``."""

    n: float
    horizon: float
    contact: bool
    contact_exponent: float


@dataclass(frozen=True)
class Support:
    """One ``[[supports]]`` table.

    ``region`` is an edge/corner name or a box ``(xmin, xmax, ymin, ymax)`` (mm);
    ``components`` the prescribed axes (0 = x, 1 = y) and ``values`` their
    displacement at load factor 1 (mm), fixed components having 0.
    """

    name: str
    region: str | tuple[float, float, float, float]
    components: tuple[int, ...]
    values: tuple[float, ...]

    @property
    def max_value(self) -> float:
        """Largest prescribed displacement magnitude (mm)."""
        return max((abs(v) for v in self.values), default=0.0)


@dataclass(frozen=True)
class Loading:
    """``[loading]``: target ``load_factors`` in (0, 1], ``max_cutbacks``, ``loaded_set``."""

    load_factors: tuple[float, ...]
    max_cutbacks: int
    loaded_set: str | None


@dataclass(frozen=True)
class Solver:
    """``[solver]``: the linear solver spec (name or ``(name, options)``) and Newton options."""

    linear: str | tuple[str, dict]
    newton: NewtonOptions


@dataclass(frozen=True)
class OutputOptions:
    """``[output]``.

    Parameters
    ----------
    directory : str
        Output directory (relative to the working directory); default
        ``out/<case file stem>``.
    every : int
        Write a VTU every this many converged steps (the last step is always written).
    """

    directory: str
    every: int = 1


@dataclass(frozen=True)
class Case:
    """A validated case.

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


@dataclass(frozen=True)
class Setup:
    """Everything a run needs, built from a :class:`Case` without solving.

    Run it with ``LoadHistoryRunner(setup.model, setup.load_factors,
    setup.linear_solver, setup.newton, setup.fracture, setup.stepping)``.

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


# -- parsing -------------------------------------------------------------------
def _stem(source: str) -> str:
    if source.startswith("<"):
        return "case"
    return Path(source).stem or "case"


def parse_case(text: str, source: str = "<case>") -> Case:
    """Parse and validate case text.

    Parameters
    ----------
    text : str
        TOML text.
    source : str
        Name used in error messages and for the default output directory.

    Raises
    ------
    CaseError
        For a TOML syntax error (with its line and column) or invalid content.
    """
    if not isinstance(text, str):
        raise CaseError(f"case text must be a string, got {type(text).__name__}", source=source)
    try:
        document = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CaseError(f"TOML syntax error: {exc}", source=source) from None
    try:
        data = validate(document)
        if "directory" not in data["output"]:
            data["output"]["directory"] = f"out/{_stem(source)}"
        return _sections(data, text, source)
    except CaseError as exc:
        raise exc.with_source(source) from None


def load_case(path: str | os.PathLike) -> Case:
    """Read and validate the case file ``path``.

    Raises
    ------
    CaseError
        When the file is missing or unreadable, or its content is invalid.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise CaseError("case file not found", source=str(p)) from None
    except IsADirectoryError:
        raise CaseError("is a directory, not a case file", source=str(p)) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise CaseError(f"cannot read case file ({exc})", source=str(p)) from None
    return parse_case(text, str(p))


def default_case_text() -> str:
    """Text of the embedded default case (``pldem/data/cracked_plate.toml``, the paper's plate)."""
    return resources.files("pldem").joinpath("data", DEFAULT_CASE).read_text(encoding="utf-8")


def default_case() -> Case:
    """The embedded default case, parsed."""
    return parse_case(default_case_text(), DEFAULT_CASE)


def _point(p: list[float]) -> tuple[float, float]:
    return (float(p[0]), float(p[1]))


def _sections(data: dict, text: str, source: str) -> Case:
    """Typed sections of validated data, plus the checks that combine sections."""
    g = data["geometry"]
    if "lower" in g:
        lower, upper = _point(g["lower"]), _point(g["upper"])
    else:
        lower = _point(g["origin"])
        upper = (lower[0] + g["width"], lower[1] + g["height"])
    width, height = upper[0] - lower[0], upper[1] - lower[1]
    if not (math.isfinite(width) and math.isfinite(height) and width > 0 and height > 0):
        raise CaseError("the rectangle's size overflows", "geometry", g)
    geometry = Geometry(
        lower,
        upper,
        tuple(Crack(_point(c["start"]), _point(c["end"])) for c in g["cracks"]),
        tuple(Hole(_point(h["center"]), h["radius"]) for h in g["holes"]),
        tuple(Notch(tuple(_point(v) for v in n["vertices"])) for n in g["notches"]),
    )

    p = data["particles"]
    if "count" in p:
        spacing = width / (p["count"] - 1)
        spacing_key, spacing_value = "particles.count", p["count"]
    else:
        spacing = p["spacing"]
        spacing_key, spacing_value = "particles.spacing", spacing
    particles = ParticleSpec(p["arrangement"], float(spacing), p["max_count"])
    # Estimate the count before allocating anything: a stray exponent must not hang the machine.
    row = spacing * (math.sqrt(3.0) / 2.0 if particles.arrangement == "triangular" else 1.0)
    estimate = (width / spacing + 1.0) * (height / row + 1.0)
    if not estimate <= particles.max_count:
        raise CaseError(
            f"gives about {estimate:.3g} particles, more than particles.max_count = "
            f"{particles.max_count}",
            spacing_key,
            spacing_value,
        )
    # Coordinates so large that lattice steps vanish in round-off make coincident particles.
    extent = max(abs(c) for c in (*lower, *upper))
    if extent * 1e-9 > spacing:
        raise CaseError(
            f"is lost in round-off next to coordinates of size {extent:.3g}; move the origin",
            spacing_key,
            spacing_value,
        )

    m = data["material"]
    material = Material(m["E"], m["tensile_strength"], m["thickness"], m.get("poisson"))
    pot = data["potential"]
    potential = Potential(pot["n"], pot["horizon"], pot["contact"], pot["contact_exponent"])

    supports = []
    for s in data["supports"]:
        region = s["region"]
        if isinstance(region, dict):
            region = (region["xmin"], region["xmax"], region["ymin"], region["ymax"])
        comps = [(COMPONENTS.index(c), 0.0) for c in s["fixed"]]
        comps += [(COMPONENTS.index(c), float(v)) for c, v in s["displacement"].items()]
        comps.sort()
        supports.append(
            Support(s["name"], region, tuple(c for c, _ in comps), tuple(v for _, v in comps))
        )
    if all(s.max_value == 0.0 for s in supports):
        raise CaseError(
            "no support prescribes a non-zero displacement, so nothing loads the body",
            "supports",
        )

    lo = data["loading"]
    if "load_factors" in lo:
        factors = tuple(lo["load_factors"])
    else:
        factors = tuple(float(x) for x in np.linspace(0.0, 1.0, lo["steps"] + 1)[1:])
    loading = Loading(factors, lo["max_cutbacks"], lo.get("loaded_set"))
    if loading.loaded_set is not None:
        chosen = next(s for s in supports if s.name == loading.loaded_set)
        if chosen.max_value == 0.0:
            raise CaseError(
                "names a support without a non-zero displacement; the load needs one",
                "loading.loaded_set",
                loading.loaded_set,
            )

    f = data["fracture"]
    fracture = _core(
        "fracture",
        FractureOptions,
        f["enabled"],
        f["strategy"],
        f["batch_tolerance"],
        f["max_rounds"],
    )
    sv = data["solver"]
    linear = sv["linear"]
    linear_spec: str | tuple[str, dict] = (
        linear if isinstance(linear, str) else (linear["name"], dict(linear["options"]))
    )
    nw = sv["newton"]
    newton = _core(
        "solver.newton",
        NewtonOptions,
        nw["rtol"],
        nw["utol"],
        nw["max_iterations"],
        nw["max_line_search"],
        nw["tangent"],
    )
    out = data["output"]
    return Case(
        data=data,
        text=text,
        source=source,
        title=data["case"]["title"],
        material=material,
        particles=particles,
        geometry=geometry,
        potential=potential,
        supports=tuple(supports),
        loading=loading,
        fracture=fracture,
        solver=Solver(linear_spec, newton),
        output=OutputOptions(out["directory"], out["every"]),
    )


def _core(key: str, factory: Any, *args: Any) -> Any:
    """Call a core constructor, turning its ``ValueError`` into a :class:`CaseError` at ``key``."""
    try:
        return factory(*args)
    except (ValueError, ArithmeticError) as exc:
        raise CaseError(str(exc), key) from None


# -- building ------------------------------------------------------------------
def _segment_point_distance(p: Array, q: Array, c: Array) -> Array:
    """Distance from point ``c`` [2] to each segment ``p[k] -> q[k]`` ([m, 2]), mm."""
    d = q - p
    dd = np.einsum("md,md->m", d, d)
    t = np.clip(np.einsum("md,md->m", c[None, :] - p, d) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
    return np.linalg.norm(p + t[:, None] * d - c[None, :], axis=1)


def build_body(case: Case) -> tuple[Particles, PairTable]:
    """Particles and pair table of the case's body (lattice minus holes/notches, cracks cut).

    Bonds whose straight segment crosses a crack, passes through a hole or
    crosses a notch's boundary are not created (contact-only pairs): their
    line of action would run through empty space.

    Raises
    ------
    CaseError
        For an empty body, a hole/notch/crack that touches nothing, or a body without bonds.
    """
    g, ps, pot = case.geometry, case.particles, case.potential
    try:
        lattice = lattice_box(ps.arrangement, g.lower, g.upper, ps.spacing, case.material.thickness)
    except ValueError as exc:
        raise CaseError(str(exc), "particles") from None
    keep = np.ones(lattice.count, dtype=bool)
    for k, hole in enumerate(g.holes):
        inside = inside_circle(lattice.positions, hole.center, hole.radius)
        if not inside.any():
            raise CaseError(
                "removes no particle (outside the body or smaller than the spacing)",
                f"geometry.holes[{k}]",
                {"center": list(hole.center), "radius": hole.radius},
            )
        keep &= ~inside
    for k, notch in enumerate(g.notches):
        inside = inside_polygon(lattice.positions, notch.vertices)
        if not inside.any():
            raise CaseError(
                "removes no particle (outside the body or thinner than the spacing)",
                f"geometry.notches[{k}].vertices",
                [list(v) for v in notch.vertices],
            )
        keep &= ~inside
    if not keep.any():
        raise CaseError("holes and notches remove every particle: the body is empty", "geometry")
    particles = lattice.subset(keep) if not keep.all() else lattice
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
    bonded = pairs.bonded.copy()
    for k, crack in enumerate(g.cracks):
        cut = segments_cross(p, q, crack.start, crack.end)
        if not cut.any():
            raise CaseError(
                "cuts no bond: the crack lies outside the body",
                f"geometry.cracks[{k}]",
                {"start": list(crack.start), "end": list(crack.end)},
            )
        bonded &= ~cut
    for hole in g.holes:
        bonded &= ~(_segment_point_distance(p, q, np.asarray(hole.center)) < hole.radius)
    for notch in g.notches:
        v = np.asarray(notch.vertices)
        for a, b in zip(v, np.roll(v, -1, axis=0)):
            bonded &= ~segments_cross(p, q, a, b)
    if not bonded.any():
        raise CaseError("the body has no bond", "potential.horizon", pot.horizon)
    if pairs.length.min() < 0.5 * ps.spacing:
        raise CaseError(
            "particles coincide in round-off; move the rectangle nearer the origin",
            "geometry.lower",
            list(g.lower),
        )
    return particles, PairTable(pairs.i, pairs.j, pairs.length, bonded)


def _region_indices(particles: Particles, region: str | tuple, spacing: float) -> IndexArray:
    """Particles selected by an edge/corner name or a box (inclusive, round-off tolerant)."""
    x = particles.positions
    if isinstance(region, tuple):
        xmin, xmax, ymin, ymax = region
        eps = 1e-9 * spacing
        sel = (
            (x[:, 0] >= xmin - eps)
            & (x[:, 0] <= xmax + eps)
            & (x[:, 1] >= ymin - eps)
            & (x[:, 1] <= ymax + eps)
        )
        return np.flatnonzero(sel)
    # The outermost layer of particles: rows of a triangular lattice are staggered by
    # half a spacing along x, so its left/right layers are half a spacing thick.
    staggered = particles.arrangement == "triangular"
    tol_x = (0.5 if staggered else 0.25) * spacing * (1.0 + 1e-6)
    tol_y = 0.25 * spacing
    lo, hi = x.min(axis=0), x.max(axis=0)
    sel = np.ones(x.shape[0], dtype=bool)
    if "bottom" in region:
        sel &= x[:, 1] <= lo[1] + tol_y
    if "top" in region:
        sel &= x[:, 1] >= hi[1] - tol_y
    if "left" in region:
        sel &= x[:, 0] <= lo[0] + tol_x
    if "right" in region:
        sel &= x[:, 0] >= hi[0] - tol_x
    idx = np.flatnonzero(sel)
    if "_" in region and idx.size > 1:
        # a corner is one particle: the one nearest the corner of the bounding box
        corner = np.array(
            [hi[0] if "right" in region else lo[0], hi[1] if "top" in region else lo[1]]
        )
        idx = idx[[np.argmin(np.linalg.norm(x[idx] - corner, axis=1))]]
    return idx


def _constraints(case: Case, particles: Particles) -> tuple[DirichletSet, ...]:
    sets = []
    for k, s in enumerate(case.supports):
        idx = _region_indices(particles, s.region, case.particles.spacing)
        if idx.size == 0:
            value: Any = (
                s.region
                if isinstance(s.region, str)
                else dict(zip(("xmin", "xmax", "ymin", "ymax"), s.region))
            )
            raise CaseError("selects no particle", f"supports[{k}].region", value)
        sets.append(_core(f"supports[{k}]", DirichletSet, s.name, idx, s.components, s.values))
    return tuple(sets)


def _check_rigid_modes(sets: tuple[DirichletSet, ...], particles: Particles) -> None:
    """Refuse supports that leave the body free to translate or rotate as a rigid body."""
    rows = []
    centre = particles.positions.mean(axis=0)
    for s in sets:
        rel = particles.positions[s.indices] - centre
        for c in s.components:
            # rigid modes (tx, ty, rotation) evaluated on the prescribed DOFs
            rot = -rel[:, 1] if c == 0 else rel[:, 0]
            rows.append(np.stack([np.full(len(rel), c == 0), np.full(len(rel), c == 1), rot], 1))
    R = np.concatenate(rows).astype(float)
    scale = float(np.abs(particles.positions - centre).max()) or 1.0
    R[:, 2] /= scale
    for c, axis in enumerate(COMPONENTS):
        if not R[:, c].any():
            raise CaseError(
                f"no support holds {axis}: the body is free to translate along {axis}", "supports"
            )
    if np.linalg.matrix_rank(R, tol=1e-9 * math.sqrt(R.shape[0])) < 3:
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


def _check_lattice_stable(case: Case) -> None:
    """Refuse a horizon whose lattice has a zero-energy strain (no shear stiffness)."""
    ps, pot = case.particles, case.potential
    offsets = neighbour_offsets(ps.arrangement, ps.spacing, pot.horizon)
    C = voigt(elasticity_tensor(offsets, 1.0, site_volume(ps.arrangement, ps.spacing)))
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

    Raises
    ------
    CaseError
        For geometry problems (crack outside the body, empty body, support
        region selecting nothing, supports leaving a rigid-body motion free)
        and for anything the core constructors refuse.
    """
    try:
        return _build_setup(case)
    except CaseError as exc:
        raise exc.with_source(case.source) from None


def _build_setup(case: Case) -> Setup:
    particles, pairs = build_body(case)
    constraints = _constraints(case, particles)
    _check_rigid_modes(constraints, particles)
    _, loaded_name, axis = _loaded(case)
    _check_lattice_stable(case)
    mat, pot, ps = case.material, case.potential, case.particles
    try:
        cal = calibrate(
            mat.E,
            mat.tensile_strength,
            ps.arrangement,
            ps.spacing,
            pot.horizon,
            pot.n,
            mat.thickness,
            axis,
        )
        law = LennardJonesLaw(cal.K0, pot.n, cal.critical_strain, pot.contact_exponent)
    except (ValueError, ArithmeticError) as exc:
        key = _calibration_key(str(exc))
        value = {
            "material.E": mat.E,
            "material.tensile_strength": mat.tensile_strength,
            "material.thickness": mat.thickness,
            "particles.spacing": ps.spacing,
            "potential.horizon": pot.horizon,
            "potential.n": pot.n,
            "potential.contact_exponent": pot.contact_exponent,
        }.get(key, CaseError._NO_VALUE)
        raise CaseError(f"calibration failed: {exc}", key, value) from None
    model = _core("supports", build_model, particles, pairs, law, constraints, pot.contact)
    # Making the solver once checks its name and options now rather than at the first solve.
    _core("solver.linear", make_linear_solver, case.solver.linear)
    return Setup(
        model=model,
        calibration=cal,
        load_factors=np.asarray(case.loading.load_factors, dtype=float),
        linear_solver=case.solver.linear,
        newton=case.solver.newton,
        fracture=case.fracture,
        stepping=_core("loading", SteppingOptions, case.loading.max_cutbacks),
        output=case.output,
        loaded_set=loaded_name,
        loaded_component=axis,
    )
