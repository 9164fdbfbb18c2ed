"""Small model builders shared by the core tests (not part of the package API)."""

from __future__ import annotations

import numpy as np

from pldem import (
    DirichletSet,
    LennardJonesLaw,
    build_model,
    calibrate,
    find_pairs,
    lattice_box,
)

E, FT = 2.0e4, 5.0


def support(name: str, fixed: str = "", uy: object = None, region: str = "") -> str:
    """TOML of one ``[[supports]]`` table of a case text.

    Parameters
    ----------
    name : str
        The set's name; also its region unless ``region`` is given.
    fixed : str
        The fixed components, as in ``"xy"``; no ``fixed`` key when empty.
    uy : object
        The prescribed y displacement (mm), written as it prints (a TOML value);
        no ``displacement`` key when None.
    region : str
        A region name, or a TOML inline table (``"{ ymin = 59.0 }"``).

    Returns
    -------
    str
        The table's lines, each ending with a newline.
    """
    region = region or name
    lines = [
        "[[supports]]",
        f'name = "{name}"',
        f"region = {region}" if region.startswith("{") else f'region = "{region}"',
    ]
    if fixed:
        lines.append("fixed = [" + ", ".join(f'"{c}"' for c in fixed) + "]")
    if uy is not None:
        lines.append(f"displacement = {{ y = {uy} }}")
    return "".join(line + "\n" for line in lines)


def tension_supports(uy: object) -> str:
    """TOML of the usual tension supports of the case tests.

    Parameters
    ----------
    uy : object
        TOML value of the top edge's y displacement (mm).

    Returns
    -------
    str
        ``bottom`` clamped, ``top`` held in x and moved by ``uy`` in y; starts
        with a blank line and ends with a newline.
    """
    return "\n" + support("bottom", "xy") + "\n" + support("top", "x", uy)


def supports_3d(uy: object) -> str:
    """TOML of the supports of the 3D case tests, the top face moved by ``uy`` in y.

    Rollers on the bottom face (y only); one corner pinned and a second one held in z
    so that no rigid motion is left, without restraining the lateral (Poisson)
    contraction.  Starts with a blank line and ends with a newline.
    """
    tables = [
        support("rollers", "y", region="bottom"),
        support("pin", "xyz", region="bottom_left_back"),
        support("twist", "yz", region="bottom_right_back"),
        support("top", uy=uy),
    ]
    return "\n" + "\n".join(tables)


def plate(spacing: float, width: float, height: float, cracks: tuple = ()) -> str:
    """TOML of a square-lattice plate of the paper's material (E = 2e4 MPa, f_t = 5 MPa).

    Parameters
    ----------
    spacing, width, height : float
        The lattice spacing and the plate's size (mm); its lower corner is the origin.
    cracks : tuple of ((x, y), (x, y))
        The start and end points (mm) of each ``[[geometry.cracks]]`` table.

    Returns
    -------
    str
        The ``[material]``, ``[particles]`` and ``[geometry]`` tables, each line
        ending with a newline.
    """
    lines = [
        "[material]",
        f"E = {E}",
        f"tensile_strength = {FT}",
        "[particles]",
        'arrangement = "square"',
        f"spacing = {spacing}",
        "[geometry]",
        f"width = {width}",
        f"height = {height}",
    ]
    for (x0, y0), (x1, y1) in cracks:
        lines += ["[[geometry.cracks]]", f"start = [{x0}, {y0}]", f"end = [{x1}, {y1}]"]
    return "".join(line + "\n" for line in lines)


SMALL_CASE = """
[material]
E = 2.0e4
tensile_strength = 5.0

[particles]
spacing = 2.0

[geometry]
width = 20.0
height = 30.0
""" + tension_supports("0.01")
"""A small case text: a 20 x 30 plate pulled in y (spacing 2)."""


SOLID_3D = """[material]
E = 2.0e4
tensile_strength = 5.0
[particles]
arrangement = "simple_cubic"
spacing = 1.0
[geometry]
dim = 3
"""
"""The head of a 3D case: the paper's material on a simple cubic lattice of spacing 1 mm."""


def tension_plate(
    arrangement: str = "square",
    width: float = 10.0,
    height: float = 20.0,
    spacing: float = 1.0,
    strain: float = 1e-6,
    cracks: list | None = None,
    rollers: bool = True,
    horizon: float = 5.0,
):
    """Plate pulled in y: bottom edge y = 0 (rollers + one x pin) or clamped, top edge moved.

    Returns (model, calibration, prescribed top displacement in mm).
    """
    particles = lattice_box(arrangement, (0.0, 0.0), (width, height), spacing)
    cal = calibrate(E, FT, arrangement, spacing, horizon, axis=1)
    law = LennardJonesLaw(cal.K0, cal.n, cal.critical_strain)
    pairs = find_pairs(particles, horizon, cracks)
    x, y = particles.positions.T
    bottom = np.flatnonzero(y < 1e-9)
    top = np.flatnonzero(y > y.max() - 1e-9)
    delta = strain * y.max()
    if rollers:
        pin = bottom[np.argmin(x[bottom])]
        sets = [
            DirichletSet("bottom", bottom, (1,), (0.0,)),
            DirichletSet("pin", [pin], (0,), (0.0,)),
            DirichletSet("top", top, (1,), (delta,)),
        ]
    else:
        sets = [
            DirichletSet("bottom", bottom, (0, 1), (0.0, 0.0)),
            DirichletSet("top", top, (0, 1), (0.0, delta)),
        ]
    return build_model(particles, pairs, law, sets), cal, delta


def grid2(xs, ys) -> tuple[np.ndarray, np.ndarray]:
    """Nodes [p, 3] (z = 0) and quads [c, 4] of the tensor grid ``xs`` x ``ys``."""
    xs, ys = np.asarray(xs, float), np.asarray(ys, float)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    pts = np.stack([X.ravel(), Y.ravel(), np.zeros(X.size)], axis=1)
    i, j = (
        a.ravel()
        for a in np.meshgrid(np.arange(xs.size - 1), np.arange(ys.size - 1), indexing="ij")
    )

    def node(a, b):
        return a * ys.size + b

    quads = np.stack([node(i, j), node(i + 1, j), node(i + 1, j + 1), node(i, j + 1)], axis=1)
    return pts, quads


def grid3(xs, ys, zs) -> tuple[np.ndarray, np.ndarray]:
    """Nodes [p, 3] and hexahedra [c, 8] (VTK order) of the tensor grid ``xs`` x ``ys`` x ``zs``."""
    xs, ys, zs = (np.asarray(v, float) for v in (xs, ys, zs))
    g = np.stack(np.meshgrid(xs, ys, zs, indexing="ij"), -1).reshape(-1, 3)
    ny, nz = ys.size, zs.size

    def node(i, j, k):
        return (i * ny + j) * nz + k

    i, j, k = (
        a.ravel()
        for a in np.meshgrid(
            np.arange(xs.size - 1), np.arange(ny - 1), np.arange(nz - 1), indexing="ij"
        )
    )
    hexes = np.stack(
        [
            node(i, j, k),
            node(i + 1, j, k),
            node(i + 1, j + 1, k),
            node(i, j + 1, k),
            node(i, j, k + 1),
            node(i + 1, j, k + 1),
            node(i + 1, j + 1, k + 1),
            node(i, j + 1, k + 1),
        ],
        axis=1,
    )
    return g, hexes
