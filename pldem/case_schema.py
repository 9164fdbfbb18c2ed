"""Declarative schema of the case file, the validator that applies it, and its documentation.

Contract
--------
:data:`SCHEMA` describes every key of a case file (type, default, unit,
meaning).  :func:`validate` checks a parsed TOML document against it and
returns a new plain dict with every default filled in, or raises
:class:`CaseError` naming the offending key by its dotted path (``material.E``,
``supports[1].region``; array indices count from 0) and value.

Each option is described once.  The sections that map one to one to keys
(:class:`Material`, :class:`Potential`, :class:`OutputOptions` here,
:class:`~pldem.equilibrium.NewtonOptions`, :class:`~pldem.loading.FractureOptions`
and :class:`~pldem.loading.SteppingOptions` in the engine) are option
dataclasses (:mod:`pldem.options`): their fields carry spec, default, unit and
meaning, and the schema's tables are derived from them.  The other keys are
declared here as :class:`~pldem.specs.Key` s.

Only the *shape* of the data is checked here (types, ranges, unknown keys,
required keys, choices, and the few cross-key rules that need nothing but the
data itself).  Everything that needs the mesh or the particles (a crack outside
the body, a support region that selects nothing, ...) is checked by
:func:`pldem.case.build_setup`.

The key tables of ``docs/case-format.md`` are generated from the schema
(:func:`markdown_table`): ``python -m pldem.case_schema --write
docs/case-format.md`` rewrites the blocks between
``<!-- generated from pldem.case_schema: [section] -->`` and ``<!-- end -->``,
``--check`` exits 1 when the file is stale.
"""

from __future__ import annotations

import argparse
import difflib
import math
import re
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .contact_search import ContactOptions
from .dynamic_run import DynamicRunOptions
from .equilibrium import NewtonOptions
from .geometry import polygon_plane
from .linear_solvers import SOLVERS
from .loading import FractureOptions, SteppingOptions
from .loads import SCALINGS
from .options import Options, option
from .overrides import toml_value
from .shapes import SHAPES
from .specs import (
    ABSENT,
    REQUIRED,
    AnyTable,
    Boolean,
    CaseError,
    Integer,
    Key,
    Number,
    NumberList,
    OneOf,
    Point,
    Polygon,
    Spec,
    String,
    StringList,
    Table,
    TableArray,
    join,
    printable,
    show,
    type_name,
    unknown_key,
)

__all__ = [
    "ABSENT",
    "COMPONENTS",
    "REQUIRED",
    "SCHEMA",
    "AnyTable",
    "Boolean",
    "CaseError",
    "Integer",
    "Key",
    "Material",
    "Number",
    "NumberList",
    "OneOf",
    "OutputOptions",
    "Point",
    "Polygon",
    "Potential",
    "Spec",
    "String",
    "StringList",
    "Table",
    "TableArray",
    "iter_keys",
    "join",
    "markdown_table",
    "printable",
    "render_doc",
    "show",
    "type_name",
    "unknown_key",
    "force_kind",
    "validate",
]

# -- constants -----------------------------------------------------------------
POSITIVE = Number(0.0, open_low=True)
EDGES = ("bottom", "top", "left", "right", "bottom_left", "bottom_right", "top_left", "top_right")
FACES_3D = (
    ("front", "back")
    + tuple(f"{a}_{b}" for a in ("bottom", "top", "left", "right") for b in ("front", "back"))
    + tuple(
        f"{a}_{b}_{c}"
        for a in ("bottom", "top")
        for b in ("left", "right")
        for c in ("front", "back")
    )
)
"""3D-only region names: z faces (back = z min, front = z max), edges and corners."""
COMPONENTS = ("x", "y", "z")
LATTICES = {2: ("square", "triangular"), 3: ("simple_cubic", "fcc")}
IRREGULAR = {
    2: ("perturbed_square", "perturbed_triangular", "poisson_disc"),
    3: ("perturbed_simple_cubic", "perturbed_fcc", "poisson_disc"),
}
"""Seeded irregular arrangements (:data:`pldem.particles.IRREGULAR`)."""
DEFAULT_DISORDER = 0.3
"""``particles.disorder`` of a perturbed lattice when the case does not give it."""
"""Lattices by dimension; the first is the default."""
MAX_HORIZON = 20.0  # mean radii: bonds per particle grow as horizon^2 (about 300 at 20)
MIN_EXPONENT = 0.5  # the law is meant for n of order 1-6; tiny n make it numerically fragile
MAX_EXPONENT = 12.0  # the Lennard-Jones 6-12 law is n = 6; (R/s)^(2n) overflows far beyond


# -- sections that are option dataclasses ---------------------------------------
@dataclass(frozen=True)
class Material(Options):
    """``[material]``: the material constants.

    Elastic and strength constants (``tensile_strength`` or ``fracture_energy`` is given, the other
    is None; ``poisson`` is informational).
    """

    E: float = option(
        REQUIRED,
        POSITIVE,
        "MPa",
        "Young's modulus the lattice is fitted to (uniaxial stress along the loading axis, "
        "plane stress)",
    )
    tensile_strength: float | None = option(
        None,
        POSITIVE,
        "MPa",
        "uniaxial tensile strength: the bonds' peak stretch is set so that the uniform lattice "
        "fails at this stress (give this, `fracture_energy`, or both)",
        default_text="required unless `fracture_energy`",
    )
    fracture_energy: float | None = option(
        None,
        POSITIVE,
        "N/mm",
        "fracture energy G_f: alone, the brittle bonds' peak stretch is set so that breaking the "
        "bonds across a plane normal to the loading axis dissipates G_f per unit area (the "
        "implied strength is shown by `pldem info`; lattices only); with `tensile_strength`, "
        "the softening branch past the peak is (strength and toughness both honoured, on "
        "lattices and irregular sets, with or without `potential.many_body`; docs/model.md)",
    )
    thickness: float = option(
        1.0,
        POSITIVE,
        "mm",
        "out-of-plane thickness of the plate (particle volume = cell area x thickness)",
    )
    poisson: float | None = option(
        None,
        Number(-1.0, 0.5, open_low=True, open_high=True),
        "-",
        "the material's Poisson ratio: with `potential.many_body = true` the model is fitted to "
        "it (0 to 0.45); otherwise informational only (central pair forces fix the lattice's, "
        "shown by `pldem info`)",
    )
    plane: str = option(
        "stress",
        String(("stress", "strain")),
        "",
        "what a 2D body stands for, with `potential.many_body`: a thin plate (plane stress) or a "
        "slice of a long body (plane strain: the lattice is fitted to E / (1 - nu^2) and "
        "nu / (1 - nu) in its plane)",
    )


@dataclass(frozen=True)
class Potential(Options):
    """``[potential]``: the pair potential."""

    n: float = option(
        2.0,
        Number(MIN_EXPONENT, MAX_EXPONENT),
        "-",
        "exponent of the Lennard-Jones-like law (paper Eq. 11)",
    )
    horizon: float = option(
        5.0,
        Number(0.0, MAX_HORIZON, open_low=True),
        "mean radii",
        "pair cut-off: particles closer than horizon x (r_i + r_j) / 2 interact (paper: five "
        "times the average radius)",
    )
    contact: bool = option(
        True, Boolean(), "", "broken and never-bonded pairs repel on contact (Eqs. 9-10)"
    )
    bonds: bool = option(
        True,
        Boolean(),
        "",
        "`false` makes the body cohesionless (a granular assembly): no pair is bonded, every "
        "pair touches through the contact law of Eqs. 9-10 alone, with the contact stiffness "
        "K0 and hard core the calibration of `material.E` and `tensile_strength` gives the "
        "bonds (docs/model.md, Granular assemblies)",
    )
    contact_exponent: float = option(
        3.0,
        Number(1.0, MAX_EXPONENT, open_low=True),
        "-",
        "exponent of the granular contact law (Eqs. 9-10; the paper takes it > 2)",
    )
    softening: str = option(
        "linear",
        String(("linear", "exponential", "lennard_jones", "bilinear", "bilinear_fib")),
        "",
        "branch past the peak, only with both `tensile_strength` and `fracture_energy`: linear "
        "to zero force at s_f; exponential (5 decay lengths between s_d and s_f, shifted to "
        "zero force at s_f: twice the initial slope of the linear branch of the same work, "
        "closer to concrete's softening); Eq. 11 itself cut at s_f (it carries at most "
        "6.25 x the work to the peak for n = 2, so only coarse spacings); bilinear (Petersson's "
        "law of concrete: a kink at a third of the peak force, 2/9 of the way from s_d to s_f); "
        "or bilinear_fib (fib Model Code 2010: a kink at a fifth of the peak force, a fifth of "
        "the way)",
    )
    many_body: bool = option(
        False,
        Boolean(),
        "",
        "add the many-body term of Eq. 8 (a volumetric energy per particle, docs/model.md "
        "section 10) so that `material.poisson` is honoured; with brittle bonds "
        "(`tensile_strength` alone) or softening ones (with `fracture_energy` too), on "
        "lattices and irregular sets, also under `mpirun`",
    )
    damage: bool = option(
        True,
        Boolean(),
        "",
        "only with both `tensile_strength` and `fracture_energy`: softened bonds keep their "
        "damage and unload towards the stress-free point (irreversible); `false` makes the law "
        "a pure potential that a closing bond climbs back up",
    )


_FORMATS = ("vtu", "exodus")  # pldem.output.FORMATS (output imports this module)


@dataclass(frozen=True)
class OutputOptions(Options):
    """``[output]``: where results go and how often a VTU is written.

    ``directory`` is relative to the working directory; a parsed case always has
    one (default ``out/<case file stem>``).
    """

    directory: str | None = option(
        None,
        String(nonempty=True),
        "",
        "output directory, relative to the working directory",
        default_text='`"out/<case file stem>"`',
    )
    every: int = option(
        1,
        Integer(1),
        "-",
        "write a VTU every this many converged steps (the last step is always written)",
    )
    format: str | list[str] = option(
        "vtu",
        OneOf((String(_FORMATS), StringList(_FORMATS))),
        "",
        "mesh format of the written steps, or a list of them: `vtu` (result.pvd, vtu/, "
        "broken.pvd), `exodus` (Exodus II, exodus/step_NNNNN.e; needs netCDF4)",
    )

    @property
    def formats(self) -> tuple[str, ...]:
        """The mesh formats to write (``format`` as a tuple)."""
        return (self.format,) if isinstance(self.format, str) else tuple(self.format)


# -- cross-key rules -----------------------------------------------------------
def _output_rule(raw: dict, out: dict, key: str) -> None:
    if out.get("format") == []:
        raise CaseError(f"name at least one of {', '.join(_FORMATS)}", join(key, "format"), [])


def _particles_rule(raw: dict, out: dict, key: str) -> None:
    # "neither" is allowed here for one-particle-per-cell meshes; _dimension_rule decides
    if "spacing" in raw and "count" in raw:
        raise CaseError("give exactly one of 'spacing' and 'count'", key)


def _geometry_rule(raw: dict, out: dict, key: str) -> None:
    sized = "width" in raw or "height" in raw
    boxed = "lower" in raw or "upper" in raw
    dim = out["dim"]
    if sized and boxed:
        raise CaseError("give either width/height (with origin) or lower/upper, not both", key)
    if sized and not ("width" in raw and "height" in raw):
        missing = "height" if "width" in raw else "width"
        raise CaseError(
            "required key is missing (width and height go together)", join(key, missing)
        )
    if boxed and not ("lower" in raw and "upper" in raw):
        missing = "upper" if "lower" in raw else "lower"
        raise CaseError("required key is missing (lower and upper go together)", join(key, missing))
    sources = [
        name
        for name, given in (
            ("rectangle", sized or boxed),
            ("outline", bool(raw.get("outline"))),
            ("mesh", "mesh" in raw),
            ("bodies", "bodies" in raw),
        )
        if given
    ]
    if "outline" in sources and "bodies" in sources:
        sources.remove("bodies")  # a 2D body may be an outline and primitives together
    if not sources:
        raise CaseError(
            "give the rectangle as width/height or as lower/upper (or an outline, a mesh or "
            "[[geometry.bodies]])",
            key,
        )
    if len(sources) > 1:
        raise CaseError(f"give one body, not {' and '.join(sources)}", key)
    if "origin" in raw and not sized:
        raise CaseError("'origin' only goes with width/height", join(key, "origin"), raw["origin"])
    if sized and dim == 3:
        raise CaseError("a 3D box is given as lower/upper", join(key, "width"), raw["width"])
    if "outline" in raw and dim == 3:
        raise CaseError(
            "an outline is a 2D polygon; a 3D body is a box, a mesh or [[geometry.bodies]]",
            join(key, "outline"),
        )
    if "mesh_mode" in raw and "mesh" not in raw:
        raise CaseError(
            "'mesh_mode' only goes with a mesh", join(key, "mesh_mode"), raw["mesh_mode"]
        )
    for k, body in enumerate(out.get("bodies", [])):
        if body["shape"] not in SHAPES[dim]:
            raise CaseError(
                f"is not a {dim}D shape (geometry.dim = {dim}); choose one of "
                + ", ".join(SHAPES[dim]),
                join(key, f"bodies[{k}].shape"),
                body["shape"],
            )
    _check_dims(out, key, dim)
    if boxed:
        lo, up = out["lower"], out["upper"]
        for d, axis in enumerate("xyz"[:dim]):
            if not up[d] > lo[d]:
                raise CaseError(
                    f"upper {axis} must exceed lower {axis} ({lo[d]:g})", join(key, "upper"), up
                )
    elif sized:
        out.setdefault("origin", [0.0, 0.0])


def _check_dims(out: dict, key: str, dim: int) -> None:
    """Every point of the geometry has ``dim`` coordinates; cracks fit the dimension."""

    def point(path: str, value: list) -> None:
        if len(value) != dim:
            raise CaseError(
                f"expected a point of {dim} coordinates (geometry.dim = {dim})", path, value
            )

    def points(path: str, item: dict, names: tuple[str, ...]) -> None:
        """The points ``names`` and ``vertices`` that ``item`` gives."""
        for name in names:
            if name in item:
                point(join(path, name), item[name])
        for i, v in enumerate(item.get("vertices", [])):
            point(join(path, f"vertices[{i}]"), v)

    for name in ("origin", "lower", "upper"):
        if name in out:
            point(join(key, name), out[name])
    for k, ring in enumerate(out.get("outline", [])):
        for i, v in enumerate(ring["vertices"]):
            point(join(key, f"outline[{k}].vertices[{i}]"), v)
    for k, crack in enumerate(out["cracks"]):
        path = join(key, f"cracks[{k}]")
        if dim == 2 and "vertices" in crack:
            raise CaseError(
                "a 2D crack is a segment start/end; vertices are for 3D crack polygons",
                join(path, "vertices"),
                crack["vertices"],
            )
        if dim == 3 and "start" in crack:
            raise CaseError(
                "a 3D crack is a planar polygon: give its vertices",
                join(path, "start"),
                crack["start"],
            )
        points(path, crack, ("start", "end"))
        if "vertices" in crack:
            try:
                polygon_plane(crack["vertices"])
            except ValueError as exc:
                raise CaseError(str(exc), join(path, "vertices"), crack["vertices"]) from None
    for k, body in enumerate(out.get("bodies", [])):
        points(join(key, f"bodies[{k}]"), body, ("center", "lower", "upper", "start", "end"))
        if "axis" in body:
            point(join(key, f"bodies[{k}].axis"), body["axis"])
    for k, hole in enumerate(out["holes"]):
        point(join(key, f"holes[{k}].center"), hole["center"])
    for k, notch in enumerate(out["notches"]):
        path = join(key, f"notches[{k}]")
        points(path, notch, ("lower", "upper"))
        if "vertices" in notch:
            if dim == 3 and len(notch["vertices"]) < 4:
                raise CaseError(
                    "a 3D notch is the convex hull of at least 4 points",
                    join(path, "vertices"),
                    notch["vertices"],
                )


def _pair_or_vertices(
    raw: dict, key: str, pair: tuple[str, str], both: str, missing: tuple[str, str]
) -> bool:
    """Whether ``raw`` gives the two keys ``pair`` rather than ``vertices``.

    Refuses both forms (message ``both``), neither (``missing``: the message's
    parenthesis and the key it names) and one key of ``pair`` without the other.
    """
    given = pair[0] in raw or pair[1] in raw
    if given and "vertices" in raw:
        raise CaseError(both, join(key, "vertices"))
    if not given and "vertices" not in raw:
        raise CaseError(f"required key is missing ({missing[0]})", join(key, missing[1]))
    if given:
        for name, other in (pair, pair[::-1]):
            if name not in raw:
                raise CaseError(
                    f"required key is missing ({name} and {other} go together)", join(key, name)
                )
    return given


BODY_KEYS = {
    "disc": ("center", "radius"),
    "sphere": ("center", "radius"),
    "box": ("lower", "upper"),
    "cylinder": ("radius", "start", "end", "center", "axis", "length"),
}
"""The keys each ``[[geometry.bodies]]`` shape takes."""


def _body_rule(raw: dict, out: dict, key: str) -> None:
    """A primitive's keys: those of its shape, all given (a cylinder: end points or centre)."""
    shape = out["shape"]
    for name in raw:
        if name != "shape" and name not in BODY_KEYS[shape]:
            raise CaseError(
                f"is not a key of a {shape} (it takes {', '.join(BODY_KEYS[shape])})",
                join(key, name),
                raw[name],
            )
    if shape == "cylinder":
        ends = "start" in raw or "end" in raw
        middle = [n for n in ("center", "axis", "length") if n in raw]
        if ends and middle:
            raise CaseError(
                "give the axis as start/end or as center/axis/length, not both",
                join(key, middle[0]),
                raw[middle[0]],
            )
        needed: tuple[str, ...] = (
            ("radius", "center", "axis", "length") if middle else ("radius", "start", "end")
        )
    else:
        needed = BODY_KEYS[shape]
    for name in needed:
        if name not in raw:
            raise CaseError(
                f"required key is missing (a {shape} needs {', '.join(needed)})", join(key, name)
            )
    if shape == "box":
        lo, up = out["lower"], out["upper"]
        if len(lo) != len(up) or not all(u > v for u, v in zip(up, lo)):
            raise CaseError("must exceed lower in every coordinate", join(key, "upper"), up)
    if "axis" in out and not any(c != 0.0 for c in out["axis"]):
        raise CaseError("must not be the zero vector", join(key, "axis"), out["axis"])
    if "start" in out and out["start"] == out["end"]:
        raise CaseError(
            "must differ from start (the axis has no length)", join(key, "end"), out["end"]
        )


def _crack_rule(raw: dict, out: dict, key: str) -> None:
    both = "give start/end (2D) or vertices (3D), not both"
    missing = ("a 2D crack has start and end", "start")
    if _pair_or_vertices(raw, key, ("start", "end"), both, missing):
        if out["start"] == out["end"]:
            raise CaseError("a crack needs two distinct end points", join(key, "end"), out["end"])


def _notch_rule(raw: dict, out: dict, key: str) -> None:
    both = "give vertices or lower/upper, not both"
    missing = ("or give a box lower/upper", "vertices")
    if _pair_or_vertices(raw, key, ("lower", "upper"), both, missing):
        lo, up = out["lower"], out["upper"]
        if len(lo) != len(up) or not all(u > v for u, v in zip(up, lo)):
            raise CaseError("must exceed lower in every coordinate", join(key, "upper"), up)


def _box_rule(raw: dict, out: dict, key: str) -> None:
    for axis in "xyz":
        lo, hi = out[f"{axis}min"], out[f"{axis}max"]
        if lo > hi:
            raise CaseError(f"{axis}max must be >= {axis}min ({lo:g})", join(key, f"{axis}max"), hi)


def _check_set_name(out: dict, key: str) -> None:
    """Check a support's or force's name.

    Names become CSV columns and log text: "top" and "top " must not be two sets.
    """
    name = out["name"]
    if name != name.strip():
        raise CaseError("must not begin or end with white space", join(key, "name"), name)
    if not name.isprintable():
        raise CaseError("must not hold control characters", join(key, "name"), name)


def _support_rule(raw: dict, out: dict, key: str) -> None:
    _check_set_name(out, key)
    fixed = set(out["fixed"])
    moved = set(out["displacement"])
    both = sorted(fixed & moved)
    if both:
        raise CaseError(
            f"component {both[0]!r} is both fixed and displaced",
            join(key, "displacement"),
            raw.get("displacement"),
        )
    if not fixed and not moved:
        raise CaseError("a support must fix or displace at least one component", key)


def _loading_rule(raw: dict, out: dict, key: str) -> None:
    if "load_factors" in raw:
        if "steps" in raw:
            raise CaseError("give either 'steps' or 'load_factors', not both", join(key, "steps"))
        del out["steps"]
        lf = out["load_factors"]
        for k in range(1, len(lf)):
            if not lf[k] > lf[k - 1]:
                raise CaseError(
                    "load factors must increase strictly", join(key, f"load_factors[{k}]"), lf[k]
                )


def _material_rule(raw: dict, out: dict, key: str) -> None:
    given = [k for k in ("tensile_strength", "fracture_energy") if k in raw]
    if not given:
        raise CaseError(
            "give 'tensile_strength' (MPa), 'fracture_energy' (N/mm) or both",
            join(key, "tensile_strength"),
        )


def _softening_rule(raw: dict, out: dict, key: str) -> None:
    """The softening keys need a law that softens: strength and fracture energy together."""
    material = raw.get("material", {})
    both = "tensile_strength" in material and "fracture_energy" in material
    for name in ("softening", "damage"):
        if name in raw.get("potential", {}) and not both:
            raise CaseError(
                "applies only with both material.tensile_strength and material.fracture_energy "
                "(bonds that soften past their peak)",
                f"potential.{name}",
                raw["potential"][name],
            )


def _many_body_rule(raw: dict, out: dict, key: str) -> None:
    """The many-body term needs a Poisson ratio to fit and a strength; plane strain needs it."""
    material, potential = raw.get("material", {}), raw.get("potential", {})
    if potential.get("many_body") is not True:
        if material.get("plane", "stress") != "stress":
            raise CaseError(
                "plane strain needs potential.many_body = true (central pair forces fix the "
                "lattice's Poisson ratio)",
                "material.plane",
                material["plane"],
            )
        return
    if "poisson" not in material:
        raise CaseError(
            "potential.many_body = true fits the model to a Poisson ratio: give it",
            "material.poisson",
        )
    if not 0.0 <= material["poisson"] <= 0.45:
        raise CaseError(
            "must lie in 0..0.45 with potential.many_body", "material.poisson", material["poisson"]
        )
    if "fracture_energy" in material and "tensile_strength" not in material:
        raise CaseError(
            "the many-body term needs material.tensile_strength (with fracture_energy too, "
            "the bonds soften past their peak)",
            "potential.many_body",
            True,
        )


def _bonds_rule(raw: dict, out: dict, key: str) -> None:
    """A cohesionless body needs the contact law and has no bonds for the many-body term."""
    potential = raw.get("potential", {})
    if potential.get("bonds", True) is not False:
        return
    for name in ("contact", "many_body"):
        if potential.get(name, name == "contact") is not (name == "contact"):
            raise CaseError(
                "a cohesionless body (potential.bonds = false) "
                + ("touches only through the contact law" if name == "contact"
                   else "has no bonds for the many-body term"),
                f"potential.{name}",
                potential[name],
            )  # fmt: skip


def _top_rule(raw: dict, out: dict, key: str) -> None:
    _bonds_rule(raw, out, key)
    _loaded_set_rule(raw, out, key)
    _dimension_rule(raw, out, key)
    _softening_rule(raw, out, key)
    _many_body_rule(raw, out, key)
    _forces_rule(raw, out, key)


def _dimension_rule(raw: dict, out: dict, key: str) -> None:
    """Checks that combine ``geometry.dim`` with the other sections."""
    g = out["geometry"]
    dim = g["dim"]
    p = out["particles"]
    lattices = LATTICES[dim] + IRREGULAR[dim]
    if "arrangement" not in p:
        p["arrangement"] = lattices[0]
    elif p["arrangement"] not in lattices:
        raise CaseError(
            f"is not a {dim}D lattice or irregular set (geometry.dim = {dim}); choose one of "
            f"{', '.join(lattices)}",
            "particles.arrangement",
            p["arrangement"],
        )
    cells = "mesh" in g and g["mesh_mode"] == "cells"
    irregular = p["arrangement"] in IRREGULAR[dim]
    perturbed = p["arrangement"].startswith("perturbed_")
    if irregular and "seed" not in p:
        raise CaseError(
            f"arrangement {p['arrangement']!r} is seeded: give particles.seed (an integer)",
            "particles.seed",
        )
    if not irregular and "seed" in p:
        raise CaseError(
            "applies only to the irregular arrangements " + ", ".join(IRREGULAR[dim]),
            "particles.seed",
            p["seed"],
        )
    if "disorder" in p and not perturbed:
        raise CaseError(
            "applies only to the perturbed lattices "
            + ", ".join(a for a in IRREGULAR[dim] if a.startswith("perturbed_")),
            "particles.disorder",
            p["disorder"],
        )
    if perturbed and "disorder" not in p:
        p["disorder"] = DEFAULT_DISORDER
    if irregular and cells:
        raise CaseError(
            'is not used with geometry.mesh_mode = "cells" (the mesh cells are the particles)',
            "particles.arrangement",
            p["arrangement"],
        )
    if irregular and "tensile_strength" not in raw.get("material", {}):
        raise CaseError(
            "irregular arrangements need material.tensile_strength (with fracture_energy the "
            "bonds soften: homogenisation fits E, f_t and then G_f)",
            "material.fracture_energy",
            out["material"]["fracture_energy"],
        )
    given = [name for name in ("spacing", "count") if name in p]
    if cells and given:
        raise CaseError(
            "not used with geometry.mesh_mode = 'cells': the mesh cells are the particles",
            f"particles.{given[0]}",
            p[given[0]],
        )
    if not cells and not given:
        raise CaseError("give exactly one of 'spacing' and 'count'", "particles")
    names = EDGES if dim == 2 else EDGES + FACES_3D  # a 2D case lists its own names only
    for k, s in enumerate(out["supports"]):
        region = s["region"]
        if isinstance(region, str) and region not in EDGES + FACES_3D:
            raise CaseError(
                f"unknown value; choose one of {', '.join(names)}", f"supports[{k}].region", region
            )
    if dim == 3:
        return
    for k, s in enumerate(out["supports"]):
        region = s["region"]
        if isinstance(region, str) and ("front" in region or "back" in region):
            raise CaseError(
                "front/back faces need geometry.dim = 3", f"supports[{k}].region", region
            )
        if isinstance(region, dict):
            for end in ("zmin", "zmax"):
                if math.isfinite(region[end]):
                    raise CaseError(
                        "z bounds need geometry.dim = 3", f"supports[{k}].region.{end}", region[end]
                    )
        for i, c in enumerate(s["fixed"]):
            if c not in COMPONENTS[:dim]:
                raise CaseError(
                    "the z component needs geometry.dim = 3", f"supports[{k}].fixed[{i}]", c
                )
        for c, v in s["displacement"].items():
            if c not in COMPONENTS[:dim]:
                raise CaseError(
                    "the z component needs geometry.dim = 3", f"supports[{k}].displacement.{c}", v
                )


def _check_cylinder_dim(body: dict, path: str, dim: int) -> None:
    """A 3D cylinder has an axis and a length, a 2D one neither (but maybe an arc)."""
    if dim == 3:
        if "arc" in body:
            raise CaseError("an arc needs geometry.dim = 2", join(path, "arc"), body["arc"])
        for name in ("axis", "length"):
            if name not in body:
                raise CaseError(
                    "required key is missing (a 3D cylinder needs axis and length)",
                    join(path, name),
                )
        if len(body["axis"]) != 3:
            raise CaseError("expected 3 coordinates", join(path, "axis"), body["axis"])
    else:
        for name in ("axis", "length"):
            if name in body:
                raise CaseError("needs geometry.dim = 3", join(path, name), body[name])


def _loaded_set_rule(raw: dict, out: dict, key: str) -> None:
    names = [s["name"] for s in out["supports"]]
    for k, name in enumerate(names):
        if name in names[:k]:
            raise CaseError("support names must be unique", f"supports[{k}].name", name)
    dim = out["geometry"]["dim"]
    for k, body in enumerate(out["rigid_bodies"]):
        path = f"rigid_bodies[{k}]"
        if body["name"] in names:
            raise CaseError(
                "must differ from every support's and rigid body's name",
                join(path, "name"),
                body["name"],
            )
        names.append(body["name"])
        for name in ("point", "normal", "center"):
            if name in body and len(body[name]) != dim:
                raise CaseError(
                    f"expected {dim} coordinates (geometry.dim = {dim})",
                    join(path, name),
                    body[name],
                )
        for c, v in body["displacement"].items():
            if c not in COMPONENTS[:dim]:
                raise CaseError(
                    "the z component needs geometry.dim = 3", join(path, f"displacement.{c}"), v
                )
        if body["type"] == "cylinder":
            _check_cylinder_dim(body, path, dim)
    chosen = out["loading"].get("loaded_set")
    if chosen is not None and chosen not in names:
        close = difflib.get_close_matches(chosen, names, n=1, cutoff=0.6)
        hint = f"; did you mean {close[0]!r}?" if close else f"; the sets are {', '.join(names)}"
        raise CaseError(f"names no support{hint}", "loading.loaded_set", chosen)


# -- the schema ----------------------------------------------------------------
_BOX = Table(
    {
        f"{axis}{end}": Key(
            Number(allow_inf=True),
            -math.inf if end == "min" else math.inf,
            "mm",
            f"box: {'lower' if end == 'min' else 'upper'} {axis} bound (inclusive"
            + ("; 3D only)" if axis == "z" else ")"),
        )
        for axis in COMPONENTS
        for end in ("min", "max")
    },
    rule=_box_rule,
)

_LINEAR = OneOf(
    (
        String(tuple(SOLVERS)),
        Table(
            {
                "name": Key(
                    String(tuple(SOLVERS)),
                    REQUIRED,
                    "",
                    "solver name",
                    default_text="required in the table form",
                ),
                "options": Key(AnyTable(), {}, "", "keyword options passed to that solver"),
            }
        ),
    )
)

_CRACK = Table(
    {
        "start": Key(
            Point(),
            ABSENT,
            "mm",
            "first end point (2D)",
            type_text="`[x, y]`",
            default_text="required in 2D",
        ),
        "end": Key(
            Point(),
            ABSENT,
            "mm",
            "second end point (distinct from start)",
            type_text="`[x, y]`",
            default_text="required in 2D",
        ),
        "vertices": Key(
            Polygon(),
            ABSENT,
            "mm",
            "corners of a planar polygon, in order (3D)",
            type_text="array of `[x, y, z]`, >= 3",
            default_text="required in 3D",
        ),
    },
    rule=_crack_rule,
)

_NOTCH = Table(
    {
        "vertices": Key(
            Polygon(),
            ABSENT,
            "mm",
            "2D: polygon corners, in order; 3D: points whose convex hull is the notch",
            type_text="array of points, >= 3 (2D) / >= 4 (3D)",
            default_text="one of vertices / lower+upper",
        ),
        "lower": Key(Point(), ABSENT, "mm", "box notch: lower corner", default_text="with upper"),
        "upper": Key(
            Point(),
            ABSENT,
            "mm",
            "box notch: upper corner (exceeds lower in every coordinate)",
            default_text="with lower",
        ),
    },
    rule=_notch_rule,
)

_BODY = Table(
    {
        "shape": Key(
            String(("disc", "box", "sphere", "cylinder")),
            REQUIRED,
            "",
            "the primitive: 2D `disc` or `box`; 3D `sphere`, `cylinder` or `box`",
        ),
        "center": Key(
            Point(),
            ABSENT,
            "mm",
            "centre of a disc/sphere (or a cylinder's mid-point)",
            default_text="disc, sphere",
        ),
        "radius": Key(
            POSITIVE,
            ABSENT,
            "mm",
            "radius of a disc, sphere or cylinder",
            default_text="disc, sphere, cylinder",
        ),
        "lower": Key(Point(), ABSENT, "mm", "lower corner of a box", default_text="box"),
        "upper": Key(
            Point(),
            ABSENT,
            "mm",
            "upper corner of a box (exceeds lower in every coordinate)",
            default_text="box",
        ),
        "start": Key(
            Point(),
            ABSENT,
            "mm",
            "one end of a cylinder's axis (centre of an end face)",
            type_text="`[x, y, z]`",
            default_text="cylinder, with end",
        ),
        "end": Key(
            Point(),
            ABSENT,
            "mm",
            "the other end of a cylinder's axis",
            type_text="`[x, y, z]`",
            default_text="cylinder, with start",
        ),
        "axis": Key(
            NumberList(Number()),
            ABSENT,
            "-",
            "direction of a cylinder's axis (normalised), with center and length "
            "instead of start/end",
            type_text="`[x, y, z]`, not zero",
            default_text="cylinder, or start/end",
        ),
        "length": Key(
            POSITIVE,
            ABSENT,
            "mm",
            "length of a cylinder along its axis",
            default_text="with center/axis",
        ),
    },
    rule=_body_rule,
)

_GEOMETRY = Table(
    {
        "dim": Key(
            Integer(2, 3),
            2,
            "-",
            "spatial dimension of the model; every point below has `dim` coordinates",
        ),
        "width": Key(
            POSITIVE, ABSENT, "mm", "rectangle size along x (2D only)", default_text="with height"
        ),
        "height": Key(
            POSITIVE, ABSENT, "mm", "rectangle size along y (2D only)", default_text="with width"
        ),
        "origin": Key(
            Point(),
            ABSENT,
            "mm",
            "lower-left corner, with width/height",
            type_text="`[x, y]`",
            default_text="`[0, 0]`",
        ),
        "lower": Key(
            Point(),
            ABSENT,
            "mm",
            "lower corner of the rectangle/box (instead of width/height)",
            default_text="with upper",
        ),
        "upper": Key(
            Point(),
            ABSENT,
            "mm",
            "upper corner; must exceed `lower` in every coordinate",
            default_text="with lower",
        ),
        "outline": Key(
            TableArray(
                Table(
                    {
                        "vertices": Key(
                            Polygon(),
                            REQUIRED,
                            "mm",
                            "ring corners, in order (the ring closes itself)",
                            type_text="array of `[x, y]`, >= 3",
                        )
                    }
                ),
                min_items=1,
            ),
            ABSENT,
            "",
            "2D body as a polygon with holes `[[geometry.outline]]`: all rings combined by the "
            "even-odd rule",
        ),
        "mesh": Key(
            String(nonempty=True),
            ABSENT,
            "",
            "mesh file: Gmsh `.msh`, `.vtu`, `.vtk`, anything meshio reads; a Gmsh `.geo` is "
            "meshed with the gmsh Python module when installed; relative to the case file's "
            "directory",
        ),
        "mesh_mode": Key(
            String(("fill", "cells")),
            "fill",
            "",
            "fill the meshed body with the lattice, or put one particle per mesh cell",
        ),
        "bodies": Key(
            TableArray(_BODY, min_items=1),
            ABSENT,
            "",
            "body as the union of shape primitives `[[geometry.bodies]]` (discs and boxes in "
            "2D; spheres, cylinders and boxes in 3D), filled with the particles; in 2D also "
            "with `outline`, the union of both",
        ),
        "cracks": Key(
            TableArray(_CRACK),
            [],
            "",
            "pre-cracks `[[geometry.cracks]]` (2D segments, 3D planar polygons): no bond "
            "crosses them",
        ),
        "holes": Key(
            TableArray(
                Table(
                    {
                        "center": Key(Point(), REQUIRED, "mm", "centre"),
                        "radius": Key(POSITIVE, REQUIRED, "mm", "radius"),
                    }
                )
            ),
            [],
            "",
            "circular (2D) or spherical (3D) holes `[[geometry.holes]]`: particles inside are "
            "removed",
        ),
        "notches": Key(
            TableArray(_NOTCH),
            [],
            "",
            "cut-outs `[[geometry.notches]]`: polygons (2D), convex polyhedra (3D) or boxes; "
            "particles inside are removed",
        ),
    },
    rule=_geometry_rule,
)


def _displacement_key(meaning: str) -> Key:
    """A ``{x = , y = , z = }`` table of displacements at full load (mm; z in 3D only)."""
    return Key(
        Table(
            {
                c: Key(
                    Number(),
                    ABSENT,
                    "mm",
                    f"{c} displacement at full load" + (" (3D only)" if c == "z" else ""),
                )
                for c in COMPONENTS
            }
        ),
        {},
        "mm",
        meaning,
    )


_SUPPORT = Table(
    {
        "name": Key(
            String(nonempty=True),
            REQUIRED,
            "",
            "set name; reactions are reported by it",
            type_text="non-empty string, unique",
        ),
        "region": Key(
            OneOf((String(nonempty=True), _BOX)),  # the names, per dimension: _dimension_rule
            REQUIRED,
            "",
            "which particles: a named face/edge/corner of the particle cloud, or a box (see "
            "Regions below)",
            type_text="face/edge/corner name or box table",
        ),
        "fixed": Key(
            StringList(COMPONENTS),
            [],
            "",
            'components held at zero (`"z"` in 3D only)',
        ),
        "displacement": _displacement_key(
            "prescribed displacement at full load (load factor 1), by component"
        ),
    },
    rule=_support_rule,
)


RIGID_KEYS = {
    "plane": ("point", "normal", "width"),
    "cylinder": ("center", "radius", "axis", "length", "arc"),
}
"""The shape keys of each ``[[rigid_bodies]]`` type (``axis``, ``length``: 3D; ``arc``: 2D)."""
_RIGID_COMMON = ("name", "type", "displacement", "friction")


def _rigid_rule(raw: dict, out: dict, key: str) -> None:
    _check_set_name(out, key)
    kind = out["type"]
    for name in raw:
        if name not in _RIGID_COMMON and name not in RIGID_KEYS[kind]:
            raise CaseError(
                f"is not a key of a {kind} (it takes {', '.join(RIGID_KEYS[kind])})",
                join(key, name),
                raw[name],
            )
    needed = ("point", "normal", "width") if kind == "plane" else ("center", "radius")
    for name in needed:
        if name not in raw:
            raise CaseError(
                f"required key is missing (a {kind} needs {', '.join(needed)})", join(key, name)
            )
    for name in ("normal", "axis"):
        if name in out and not any(out[name]):
            raise CaseError("must not be the zero vector", join(key, name), out[name])
    if "arc" in out:
        arc = out["arc"]
        if len(arc) != 2 or not 0.0 < arc[1] - arc[0] <= 360.0:
            raise CaseError(
                "expected [start, end] in degrees with 0 < end - start <= 360",
                join(key, "arc"),
                arc,
            )


_RIGID = Table(
    {
        "name": Key(
            String(nonempty=True),
            REQUIRED,
            "",
            "set name, unique among supports and rigid bodies; reactions are reported by it",
            type_text="non-empty string, unique",
        ),
        "type": Key(
            String(("plane", "cylinder")),
            "plane",
            "",
            "the body's shape: a flat platen, or a cylinder (a circle in 2D: a roller or an "
            "indenter)",
        ),
        "point": Key(
            Point(), ABSENT, "mm", "the centre of a platen's contact surface", default_text="plane"
        ),
        "normal": Key(
            Point(),
            ABSENT,
            "-",
            "normal pointing from the platen into the body",
            default_text="plane",
        ),
        "width": Key(
            POSITIVE,
            ABSENT,
            "mm",
            "length (2D) or side (3D) of the platen",
            default_text="plane",
        ),
        "center": Key(
            Point(),
            ABSENT,
            "mm",
            "centre of a cylinder's circle (2D) or of its axis (3D)",
            default_text="cylinder",
        ),
        "radius": Key(
            POSITIVE,
            ABSENT,
            "mm",
            "radius of a cylinder's contact surface, more than half the particle spacing",
            default_text="cylinder",
        ),
        "axis": Key(
            NumberList(Number()),
            ABSENT,
            "-",
            "direction of a 3D cylinder's axis (normalised)",
            type_text="`[x, y, z]`, not zero",
            default_text="cylinder, 3D",
        ),
        "length": Key(
            POSITIVE,
            ABSENT,
            "mm",
            "length of a 3D cylinder along its axis (rings of wall particles at the spacing)",
            default_text="cylinder, 3D",
        ),
        "arc": Key(
            NumberList(Number()),
            ABSENT,
            "deg",
            "2D: only the arc [start, end] (counter-clockwise from +x) carries wall particles, "
            "e.g. the half facing the body",
            type_text="`[start, end]`, 0 < end - start <= 360",
            default_text="the whole circle",
        ),
        "friction": Key(
            Number(0.0),
            0.0,
            "-",
            "Coulomb coefficient mu of its contacts: a tangential spring that slips at mu x "
            "the normal force (explicit `[dynamics]` runs only; 0: central forces only)",
        ),
        "displacement": _displacement_key(
            "the rigid body's displacement at full load, by component; omitted ones are held"
        ),
    },
    rule=_rigid_rule,
)


def _control_rule(raw: dict, out: dict, key: str) -> None:
    """The opening control names its two particles and direction; the load control none."""
    for name in ("a", "b", "direction"):
        if out["type"] == "opening" and name not in raw:
            raise CaseError("required key is missing (type opening)", join(key, name))
        if out["type"] == "load" and name in raw:
            raise CaseError(
                'applies only to type = "opening" (type "load" is defined by the forces)',
                join(key, name),
                raw[name],
            )


_CONTROL = Table(
    {
        "type": Key(
            String(("opening", "load")),
            "opening",
            "",
            "`opening`: the opening `n . (u_b - u_a)` between two particles; `load`: the "
            "displacement work-conjugate to the proportional `[[forces]]`, `w = f_p . u / P` "
            "(their force-weighted mean displacement, docs/model.md Eq. F4)",
        ),
        "a": Key(
            NumberList(Number()),
            ABSENT,
            "mm",
            "the particle nearest to this point is one side (e.g. just below a crack mouth)",
            type_text="array of `dim` floats",
            default_text="required with type opening",
        ),
        "b": Key(
            NumberList(Number()),
            ABSENT,
            "mm",
            "the particle nearest to this point is the other side",
            type_text="array of `dim` floats",
            default_text="required with type opening",
        ),
        "direction": Key(
            NumberList(Number()),
            ABSENT,
            "-",
            "measuring direction `n` (normalised) of the opening `n . (u_b - u_a)`",
            type_text="array of `dim` floats, not zero",
            default_text="required with type opening",
        ),
        "opening": Key(
            POSITIVE,
            REQUIRED,
            "mm",
            "final opening (type `load`: final `w`); `steps` / `load_factors` are fractions of it",
        ),
    },
    rule=_control_rule,
)


_LOADING = Table(
    {
        "steps": Key(
            Integer(1, 1_000_000),
            100,
            "-",
            "equal increments: load factors `linspace(0, 1, steps + 1)[1:]`",
        ),
        "load_factors": Key(
            NumberList(Number(0.0, 1.0, open_low=True)),
            ABSENT,
            "-",
            "explicit target load factors instead of `steps`",
            type_text="array of float in (0, 1], strictly increasing",
        ),
        "loaded_set": Key(
            String(),
            ABSENT,
            "",
            'support whose displacement and reaction are "the" load; required when two '
            "supports share the largest prescribed displacement",
            default_text="the support with the largest prescribed value",
        ),
        **SteppingOptions.keys(),
        "control": Key(
            _CONTROL,
            ABSENT,
            "",
            "indirect displacement control: the load factor becomes an unknown, solved so that "
            "an opening grows monotonically (follows snap-back).  The supports' prescribed "
            "displacements still give the load's shape",
        ),
    },
    rule=_loading_rule,
)

# -- prescribed forces ([[forces]]) -----------------------------------------------
FORCE_KINDS = {
    "force": ("N", "total force on the set at full load, shared equally by its particles"),
    "traction": (
        "MPa",
        "force per area of the face at full load, spread over the face particles by their "
        "tributary area (2D: face length x `material.thickness`)",
    ),
    "body": ("N/mm^3", "force per volume at full load, times each particle's volume"),
    "gravity": (
        "mm/s^2",
        "acceleration of gravity: the force per volume is `density` x this (e.g. `y = -9810`)",
    ),
}
"""The ways a ``[[forces]]`` table gives its force: key -> (unit, meaning)."""
SINGLE_FACES = ("bottom", "top", "left", "right", "back", "front")
"""Region names that are one face (a traction's face; its normal is the face's axis)."""


def _vector_key(unit: str, meaning: str) -> Key:
    """A ``{x = , y = , z = }`` table of components (z in 3D only)."""
    return Key(
        Table(
            {
                c: Key(
                    Number(),
                    ABSENT,
                    unit,
                    f"{c} component" + (" (3D only)" if c == "z" else ""),
                )
                for c in COMPONENTS
            }
        ),
        ABSENT,
        unit,
        meaning,
        default_text="one of force/traction/body/gravity",
    )


def force_kind(force: dict) -> str:
    """Which of :data:`FORCE_KINDS` a validated ``[[forces]]`` table gives."""
    return next(k for k in FORCE_KINDS if k in force)


def _force_rule(raw: dict, out: dict, key: str) -> None:
    _check_set_name(out, key)
    given = [k for k in FORCE_KINDS if k in raw]
    if len(given) != 1:
        reason = "give one of force, traction, body, gravity"
        if given:
            raise CaseError(
                f"{reason}, not both {given[0]} and {given[1]}", join(key, given[1]), raw[given[1]]
            )
        raise CaseError(reason, join(key, "force"))
    kind = given[0]
    if not out[kind]:
        raise CaseError("give at least one component", join(key, kind), raw[kind])
    if all(v == 0.0 for v in out[kind].values()):
        raise CaseError("is zero: the force does nothing", join(key, kind), raw[kind])
    if kind == "gravity" and "density" not in raw:
        raise CaseError("gravity needs the density (t/mm^3 in mm-N-s)", join(key, "density"))
    if kind != "gravity" and "density" in raw:
        raise CaseError("applies only with gravity", join(key, "density"), raw["density"])
    if "ramp" in raw and out["scaling"] != "constant":
        raise CaseError('applies only with scaling = "constant"', join(key, "ramp"), raw["ramp"])
    if "normal" in raw and kind != "traction":
        raise CaseError("applies only to a traction", join(key, "normal"), raw["normal"])
    region = out["region"]
    if kind == "traction" and "normal" not in raw:
        if not (isinstance(region, str) and region in SINGLE_FACES):
            raise CaseError(
                "a traction acts on a face: name one (bottom, top, left, right; back, front in "
                "3D) or give a box and its normal",
                join(key, "region"),
                region,
            )


_FORCE = Table(
    {
        "name": Key(
            String(nonempty=True),
            REQUIRED,
            "",
            "force name (run log, `pldem info`)",
            type_text="non-empty string, unique",
        ),
        "region": Key(
            OneOf((String(nonempty=True), _BOX)),
            "all",
            "",
            'which particles: `"all"`, a named face/edge/corner as for supports, or a box',
            type_text='`"all"`, face/edge/corner name or box table',
        ),
        **{k: _vector_key(unit, meaning) for k, (unit, meaning) in FORCE_KINDS.items()},
        "density": Key(
            POSITIVE,
            ABSENT,
            "t/mm^3",
            "mass density for `gravity` (t/mm^3 in the mm-N-s system: 2400 kg/m^3 is 2.4e-9)",
            default_text="required with gravity",
        ),
        "normal": Key(
            String(COMPONENTS),
            ABSENT,
            "",
            "traction on a box region: the axis normal to its face",
            default_text="the named face's axis",
        ),
        "scaling": Key(
            String(SCALINGS),
            "proportional",
            "",
            "`proportional`: the load factor times the force (load control when no support "
            "prescribes a displacement); `constant`: the full force at every step (gravity, a "
            "held side pressure), ramped up over the first `ramp` of the load factor",
        ),
        "ramp": Key(
            Number(0.0, 1.0),
            0.0,
            "-",
            "constant forces: the load factor by which the force is fully applied (linear "
            "from 0); 0: in full from the first step",
        ),
    },
    rule=_force_rule,
)


def _forces_rule(raw: dict, out: dict, key: str) -> None:
    """``[[forces]]`` checks that need the other sections: names, regions, dimension."""
    dim = out["geometry"]["dim"]
    names = EDGES if dim == 2 else EDGES + FACES_3D
    seen: list[str] = []
    for k, f in enumerate(out["forces"]):
        path = f"forces[{k}]"
        if f["name"] in seen:
            raise CaseError("force names must be unique", join(path, "name"), f["name"])
        seen.append(f["name"])
        region = f["region"]
        if isinstance(region, str) and region != "all" and region not in names:
            raise CaseError(
                f"unknown value; choose all or one of {', '.join(names)}",
                join(path, "region"),
                region,
            )
        if dim == 2 and isinstance(region, dict):
            for end in ("zmin", "zmax"):
                if math.isfinite(region[end]):
                    raise CaseError(
                        "z bounds need geometry.dim = 3", join(path, f"region.{end}"), region[end]
                    )
        kind = force_kind(f)
        for c, v in f[kind].items():
            if c not in COMPONENTS[:dim]:
                raise CaseError(
                    "the z component needs geometry.dim = 3", join(path, f"{kind}.{c}"), v
                )
        if "normal" in f and f["normal"] not in COMPONENTS[:dim]:
            raise CaseError("the z axis needs geometry.dim = 3", join(path, "normal"), f["normal"])


SCHEMA = Table(
    {
        "case": Key(
            Table(
                {
                    "title": Key(
                        String(), "", "", "short title shown by `pldem info` and in outputs"
                    ),
                    "description": Key(String(), "", "", "free text"),
                }
            ),
            {},
            "",
            "what the case is",
        ),
        "units": Key(
            Table(
                {
                    "length": Key(String(), "mm", "", "length unit (informational)"),
                    "force": Key(String(), "N", "", "force unit (informational)"),
                    "stress": Key(String(), "MPa", "", "stress unit (informational)"),
                }
            ),
            {},
            "",
            "the consistent unit system the numbers are written in; nothing is converted",
        ),
        "material": Key(
            Material.table(_material_rule), REQUIRED, "", "elastic and strength constants"
        ),
        "particles": Key(
            Table(
                {
                    "arrangement": Key(
                        String(LATTICES[2] + LATTICES[3] + IRREGULAR[2] + IRREGULAR[3][:2]),
                        ABSENT,
                        "",
                        'lattice of particle centres; with `geometry.mesh_mode = "cells"` the '
                        "lattice the mesh particles are calibrated as.  The seeded irregular "
                        'sets: `"perturbed_<lattice>"` (every site moved by up to `disorder` '
                        'spacings) and `"poisson_disc"` (dart throwing, mean nearest distance '
                        "= spacing), calibrated by virtual tests on periodic samples "
                        "(docs/model.md, section 11)",
                        type_text='`"square"` | `"triangular"` | `"perturbed_square"` | '
                        '`"perturbed_triangular"` | `"poisson_disc"` (2D), `"simple_cubic"` | '
                        '`"fcc"` | `"perturbed_simple_cubic"` | `"perturbed_fcc"` | '
                        '`"poisson_disc"` (3D)',
                        default_text='`"square"` in 2D, `"simple_cubic"` in 3D',
                    ),
                    "seed": Key(
                        Integer(0),
                        ABSENT,
                        "-",
                        "seed of an irregular arrangement (numpy `default_rng`): the same seed "
                        "gives the same particles, bit for bit",
                        default_text="required with an irregular arrangement",
                    ),
                    "disorder": Key(
                        Number(0.0, 0.45),
                        ABSENT,
                        "spacings",
                        "largest offset of a site of a perturbed lattice (uniform in a disc or "
                        "ball of this radius)",
                        default_text=f"{DEFAULT_DISORDER} with a perturbed lattice",
                    ),
                    "spacing": Key(
                        POSITIVE,
                        ABSENT,
                        "mm",
                        "nearest-neighbour distance (the mean one of a Poisson-disc set); radii "
                        "are spacing / 2 (polydisperse for irregular sets, docs/model.md section "
                        "10; not used with mesh cells)",
                        default_text="one of spacing/count",
                    ),
                    "count": Key(
                        Integer(2),
                        ABSENT,
                        "-",
                        "particles along x instead: spacing = width / (count - 1)",
                        default_text="one of spacing/count",
                    ),
                    "max_count": Key(
                        Integer(1),
                        1_000_000,
                        "-",
                        "refuse a case whose estimated particle count is larger (guards against "
                        "a stray exponent in `spacing`)",
                    ),
                },
                rule=_particles_rule,
            ),
            {},  # may be omitted only with mesh cells; otherwise spacing/count is required
            "",
            "the lattice",
            default_text='required (may be omitted with `geometry.mesh_mode = "cells"`)',
        ),
        "geometry": Key(
            _GEOMETRY,
            REQUIRED,
            "",
            "the body (rectangle/box, outline, mesh or shape primitives) with cracks, holes and "
            "notches",
        ),
        "potential": Key(Potential.table(), {}, "", "the pair potential"),
        "supports": Key(
            TableArray(_SUPPORT, min_items=1),
            REQUIRED,
            "",
            "prescribed displacements (Dirichlet sets)",
        ),
        "rigid_bodies": Key(
            TableArray(_RIGID),
            [],
            "",
            "rigid platens and cylinders moved or held, touching the body through the contact "
            "law of Eqs. 9-10 (docs/model.md, section 14)",
        ),
        "forces": Key(
            TableArray(_FORCE),
            [],
            "",
            "prescribed forces on particle sets: point loads, tractions, body forces "
            "(docs/model.md, section 12)",
        ),
        "loading": Key(_LOADING, {}, "", "load stepping"),
        "fracture": Key(FractureOptions.table(), {}, "", "bond breaking"),
        "solver": Key(
            Table(
                {
                    "linear": Key(
                        _LINEAR,
                        "auto",
                        "",
                        "linear solver for the tangent (see below)",
                        type_text="name or table",
                    ),
                    "newton": Key(
                        NewtonOptions.table(),
                        {},
                        "",
                        "Newton settings (`pldem.equilibrium.NewtonOptions`)",
                    ),
                }
            ),
            {},
            "",
            "solver settings",
        ),
        "output": Key(OutputOptions.table(_output_rule), {}, "", "output settings"),
        "dynamics": Key(
            DynamicRunOptions.table(),
            ABSENT,
            "",
            "run explicitly in time instead of quasi-statically (docs/model.md, section 13)",
            default_text="absent (quasi-static run)",
        ),
        "contact": Key(
            ContactOptions.table(),
            ABSENT,
            "",
            "contact search for new neighbours (docs/model.md, section 16)",
            default_text="absent (pairs of the reference horizon only)",
        ),
    },
    rule=_top_rule,
)


def validate(document: dict) -> dict:
    """Check a parsed TOML document against :data:`SCHEMA`; return it with defaults filled in.

    Raises
    ------
    CaseError
        Naming the first offending key.
    """
    return SCHEMA.check(document, "")


def iter_keys(table: Table = SCHEMA, prefix: str = "") -> Iterator[tuple[str, Key]]:
    """Yield ``(dotted path, Key)`` for every key of the schema, depth first.

    Arrays of tables appear as ``supports[]`` and their keys as ``supports[].name``.
    """
    for name, k in table.keys.items():
        path = join(prefix, name)
        yield path, k
        spec = k.spec
        if isinstance(spec, TableArray):
            yield from iter_keys(spec.table, path + "[]")
        elif isinstance(spec, Table):
            yield from iter_keys(spec, path)
        elif isinstance(spec, OneOf):
            for opt in spec.options:
                if isinstance(opt, Table):
                    yield from iter_keys(opt, path)


# -- documentation ---------------------------------------------------------------
def toml_text(value: Any) -> str:
    """A default value as TOML text (``1e-8``, ``"auto"``, ``[]``, ``-inf``)."""
    try:
        return toml_value(value)
    except TypeError:
        return str(value)


def _cell(text: str) -> str:
    """``text`` for a Markdown table cell: pipes escaped (once), on one line."""
    return re.sub(r"(?<!\\)\|", r"\\|", printable(text))


def _default_text(key: Key) -> str:
    if key.default_text is not None:
        return key.default_text
    if key.default is REQUIRED:
        return "required"
    if key.default is ABSENT:
        return "absent"
    return f"`{toml_text(key.default)}`"


def markdown_table(section: str) -> str:
    """The key table of the top-level ``section`` (``"material"``) for ``docs/case-format.md``.

    One row per key, depth first, with the columns key, type (``Spec.describe()``
    or the key's ``type_text``), default, unit and meaning.
    """
    if section not in SCHEMA.keys:
        raise KeyError(f"no section {section!r} in the schema")
    rows = [
        (path, key)
        for path, key in iter_keys()
        if path == section or path.startswith((section + ".", section + "["))
    ]
    lines = ["| key | type | default | unit | meaning |", "|---|---|---|---|---|"]
    for path, key in rows:
        cells = (
            f"`{path}`",
            key.type_text if key.type_text is not None else key.spec.describe(),
            _default_text(key),
            key.unit,
            key.doc,
        )
        lines.append("|" + "|".join(f" {_cell(c)} " if c else " " for c in cells) + "|")
    return "\n".join(lines) + "\n"


_BLOCK = re.compile(
    r"(<!-- generated from pldem\.case_schema: \[\[?([A-Za-z_]+)\]\]? -->\n)(.*?)(<!-- end -->)",
    re.DOTALL,
)


def render_doc(text: str) -> str:
    """``text`` with every generated block replaced by the current :func:`markdown_table`.

    A block runs from ``<!-- generated from pldem.case_schema: [section] -->`` (or
    ``[[section]]``) to the next ``<!-- end -->``; the text around blocks is kept.
    """
    return _BLOCK.sub(lambda m: m[1] + markdown_table(m[2]) + m[4], text)


def main(argv: list[str] | None = None) -> int:
    """``python -m pldem.case_schema --write|--check FILE``: regenerate or check the key tables."""
    p = argparse.ArgumentParser(
        prog="python -m pldem.case_schema",
        description="Regenerate the key tables of docs/case-format.md from the case schema.",
    )
    mode = p.add_mutually_exclusive_group(required=True)
    mode.add_argument("--write", metavar="FILE", help="rewrite the generated blocks of FILE")
    mode.add_argument("--check", metavar="FILE", help="exit 1 if FILE's blocks are stale")
    args = p.parse_args(argv)
    path = Path(args.write or args.check)
    text = path.read_text(encoding="utf-8")
    new = render_doc(text)
    if args.check:
        if new != text:
            print(f"{path}: key tables are stale; run python -m pldem.case_schema --write {path}")
            return 1
        return 0
    if new != text:
        path.write_text(new, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
