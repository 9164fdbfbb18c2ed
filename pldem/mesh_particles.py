"""Bodies from meshes and polygons: one particle per cell, or a lattice filling the shape.

Contract
--------
* :func:`read_mesh` reads a mesh file with meshio (Gmsh ``.msh``, VTU, ...; a
  Gmsh ``.geo`` is meshed first when the ``gmsh`` Python module is installed)
  into a :class:`MeshBody`: points ``[p, dim]`` (mm) and the cell blocks that
  matter, volume cells (triangles/quads in 2D, tetrahedra/hexahedra in 3D) and
  boundary cells (lines in 2D, triangles/quads in 3D).  Problems are
  ``ValueError`` (unsupported cell type, planar mesh expected, unreadable) or
  ``FileNotFoundError``, one line each; :mod:`pldem.case` names the case key.
* :func:`cell_particles` puts one particle at the centroid of every volume cell
  with the cell volume (area x thickness in 2D) as its volume and the radius
  ``a_i / 2`` of the lattice site of equal volume (``a_i = (V_i / (c t))^(1/dim)``
  with ``c`` the calibration lattice's cell volume per unit spacing), so a mesh
  of the lattice's own Voronoi cells gives back the lattice exactly.
* :func:`fill_mesh` and :func:`fill_polygon` keep the sites of a lattice that
  lie inside a mesh (point-in-cell, or the even-odd/ray-casting rule on a
  boundary-only mesh) or inside a 2D polygon with holes, or on its boundary
  (within :data:`pldem.boundary.ON_BOUNDARY` spacings).
* :func:`mesh_region` is the mesh as a :class:`pldem.boundary.Region`: its
  boundary is the edges (2D) / faces (3D) of exactly one volume cell, matched by
  node numbers, or the boundary cells of a mesh without volume cells.

Irregular (mesh-cell) particles have no lattice sums: the case calibrates them
as the lattice of the same mean site volume (``docs/model.md``, "Particles
from meshes").  All tests are vectorised with numpy; the loops run over the
few cell blocks, or over chunks of points with growing candidate counts.
"""

from __future__ import annotations

import contextlib
import io
import os
import tempfile
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from .boundary import Region, in_body, ring_region, segments_region, surface_region
from .particles import Particles, SiteLayout, lattice_offsets, refit_radii

Array = NDArray[np.float64]
IndexArray = NDArray[np.int64]

CELL_DIMENSION = {
    "vertex": 0,
    "line": 1,
    "line3": 1,
    "triangle": 2,
    "triangle6": 2,
    "triangle7": 2,
    "quad": 2,
    "quad8": 2,
    "quad9": 2,
    "polygon": 2,
    "tetra": 3,
    "tetra10": 3,
    "hexahedron": 3,
    "hexahedron20": 3,
    "hexahedron27": 3,
    "wedge": 3,
    "wedge15": 3,
    "pyramid": 3,
    "pyramid13": 3,
}
"""Topological dimension of the meshio cell types pldem recognises."""

VOLUME_CELLS = {2: ("triangle", "quad"), 3: ("tetra", "hexahedron")}
"""Cell types that become particles (one per cell), by spatial dimension."""
BOUNDARY_CELLS = {2: ("line",), 3: ("triangle", "quad")}
"""Cell types that bound a body when a mesh has no volume cells."""

# Split of each supported cell into simplices (meshio/VTK node order).  The hexahedron
# is cut into six tetrahedra around its 0-6 diagonal: exact volume for planar faces.
_SIMPLICES: dict[str, IndexArray] = {
    "line": np.array([[0, 1]]),
    "triangle": np.array([[0, 1, 2]]),
    "quad": np.array([[0, 1, 2], [0, 2, 3]]),
    "tetra": np.array([[0, 1, 2, 3]]),
    "hexahedron": np.array(
        [[0, 1, 2, 6], [0, 2, 3, 6], [0, 3, 7, 6], [0, 7, 4, 6], [0, 4, 5, 6], [0, 5, 1, 6]]
    ),
}


# Faces of each volume cell (meshio/VTK node order): edges in 2D, triangles/quads in 3D.
_FACES: dict[str, IndexArray] = {
    "triangle": np.array([[0, 1], [1, 2], [2, 0]]),
    "quad": np.array([[0, 1], [1, 2], [2, 3], [3, 0]]),
    "tetra": np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]]),
    "hexahedron": np.array(
        [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]]
    ),
}


@dataclass(frozen=True)
class MeshBody:
    """A mesh reduced to what a particle body needs.

    Made by :func:`read_mesh`; points and cells keep the file's node numbering.

    Attributes
    ----------
    points : ndarray, shape [p, dim]
        Node coordinates (mm).
    volume_cells : tuple of (str, ndarray [c, k])
        Volume cell blocks (type, connectivity), possibly empty.
    boundary_cells : tuple of (str, ndarray [c, k])
        Boundary cell blocks, possibly empty.
    source : str
        The file it came from.
    """

    points: Array
    volume_cells: tuple[tuple[str, IndexArray], ...]
    boundary_cells: tuple[tuple[str, IndexArray], ...]
    source: str = ""

    @property
    def dim(self) -> int:
        """Spatial dimension (2 or 3)."""
        return int(self.points.shape[1])

    @property
    def cell_count(self) -> int:
        """Number of volume cells."""
        return int(sum(c.shape[0] for _, c in self.volume_cells))

    @cached_property
    def bounds(self) -> tuple[Array, Array]:
        """Bounding box ``(lower [dim], upper [dim])`` of the nodes in use (mm; computed once)."""
        used = [c.ravel() for _, c in (*self.volume_cells, *self.boundary_cells)]
        pts = self.points[np.unique(np.concatenate(used))] if used else self.points
        return pts.min(axis=0), pts.max(axis=0)


# -- reading -------------------------------------------------------------------------
def _mesh_geo(path: Path, dim: int):
    """Mesh a Gmsh ``.geo`` file with the gmsh Python module; return the meshio mesh."""
    try:
        import gmsh
    except ImportError:
        raise ValueError(
            "a .geo file needs the gmsh Python module (pip install gmsh); "
            "or mesh it yourself and give the .msh"
        ) from None
    import meshio

    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "mesh.msh")
        try:
            # interruptible=False: gmsh must not take over SIGINT, which pldem run handles
            gmsh.initialize(interruptible=False)
        except TypeError:  # pragma: no cover - gmsh < 4.11
            gmsh.initialize()
        try:
            gmsh.option.setNumber("General.Terminal", 0)
            gmsh.open(str(path))
            gmsh.model.mesh.generate(dim)
            gmsh.option.setNumber("Mesh.MshFileVersion", 4.1)
            gmsh.write(out)
        except Exception as exc:
            raise ValueError(f"gmsh could not mesh it ({' '.join(str(exc).split())})") from None
        finally:
            gmsh.finalize()
        return meshio.read(out)


def read_mesh(path: str | os.PathLike, dim: int) -> MeshBody:
    """Read a mesh file for a ``dim``-dimensional body.

    Parameters
    ----------
    path : path-like
        Any format meshio reads (``.msh``, ``.vtu``, ``.vtk``, ...), or a Gmsh
        ``.geo`` (meshed in ``dim`` dimensions; needs the gmsh module).
    dim : {2, 3}
        Spatial dimension of the model: a 2D mesh must lie in a plane z = const.

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    ValueError
        Unreadable file, non-planar 2D mesh, an unsupported cell type, or no
        usable cells.
    """
    import meshio

    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"mesh file not found: {p}")
    if p.suffix.lower() == ".geo":
        mesh = _mesh_geo(p, dim)
    else:
        chatter = io.StringIO()
        try:
            # meshio prints warnings and, for a file no reader accepts, an error and then
            # sys.exit(1): keep both out of the caller's streams and process.
            with contextlib.redirect_stdout(chatter), contextlib.redirect_stderr(chatter):
                mesh = meshio.read(p)
        except (Exception, SystemExit) as exc:  # ReadError, KeyError, ValueError, exit ...
            reason = " ".join(str(exc).split()) if not isinstance(exc, SystemExit) else ""
            reason = reason or " ".join(chatter.getvalue().split()) or type(exc).__name__
            raise ValueError(f"meshio cannot read it ({reason[:200]})") from None
    points = np.asarray(mesh.points, dtype=float)
    if points.ndim != 2 or points.shape[1] < dim:
        raise ValueError(f"the mesh has {points.shape[-1]}D points, the model is {dim}D")
    if dim == 2 and points.shape[1] == 3:
        z = points[:, 2]
        extent = float(np.ptp(points[:, :2], axis=0).max()) if points.size else 1.0
        if np.ptp(z) > 1e-9 * max(extent, 1.0):
            raise ValueError("a 2D model needs a planar mesh (z = const), but z varies")
    points = np.ascontiguousarray(points[:, :dim])
    volume, boundary = [], []
    for block in mesh.cells:
        kind = block.type
        conn = np.asarray(block.data, dtype=np.int64)
        top = CELL_DIMENSION.get(kind)
        if top is None or top > dim:
            raise ValueError(f"unsupported cell type {kind!r} in a {dim}D model")
        if top == dim:
            if kind not in VOLUME_CELLS[dim]:
                raise ValueError(
                    f"unsupported cell type {kind!r}: use {' or '.join(VOLUME_CELLS[dim])}"
                )
            volume.append((kind, conn))
        elif top == dim - 1 and kind in BOUNDARY_CELLS[dim]:
            boundary.append((kind, conn))
        # lower-dimensional cells (vertices, edges of 3D meshes, line3, ...) are ignored
    if not volume and not boundary:
        raise ValueError(
            f"the mesh has no {' / '.join(VOLUME_CELLS[dim] + BOUNDARY_CELLS[dim])} cells"
        )
    for _, conn in (*volume, *boundary):
        if conn.size and (conn.min() < 0 or conn.max() >= points.shape[0]):
            raise ValueError("a cell refers to a node the mesh does not have")
    return MeshBody(points, tuple(volume), tuple(boundary), str(p))


# -- cells ---------------------------------------------------------------------------
def simplices(
    points: Array, blocks: tuple[tuple[str, IndexArray], ...]
) -> tuple[Array, IndexArray]:
    """Split cell blocks into simplices.

    Returns
    -------
    corners : ndarray, shape [s, k, dim]
        Corner coordinates of every simplex (mm); ``k = 2`` for lines,
        ``3`` for triangles, ``4`` for tetrahedra.
    parent : ndarray of int, shape [s]
        Index of the cell each simplex comes from, counting cells over all blocks.
    """
    corners, parent, offset = [], [], 0
    for kind, conn in blocks:
        split = _SIMPLICES[kind]  # [q, k] local nodes of each of the q simplices
        nodes = conn[:, split]  # [c, q, k]
        corners.append(points[nodes.reshape(-1, split.shape[1])])
        parent.append(np.repeat(np.arange(conn.shape[0]) + offset, split.shape[0]))
        offset += conn.shape[0]
    return np.concatenate(corners), np.concatenate(parent)


def simplex_measure(corners: Array) -> Array:
    """Unsigned area (triangles in 2D) or volume (tetrahedra in 3D), shape [s] (mm^dim)."""
    edges = corners[:, 1:, :] - corners[:, :1, :]  # [s, dim, dim]
    dim = corners.shape[2]
    return np.abs(np.linalg.det(edges)) / (2.0 if dim == 2 else 6.0)


def cell_centroids_and_measures(mesh: MeshBody) -> tuple[Array, Array]:
    """Centroid [c, dim] (mm) and area/volume [c] (mm^dim) of every volume cell."""
    corners, parent = simplices(mesh.points, mesh.volume_cells)
    measure = simplex_measure(corners)
    n = mesh.cell_count
    size: Array = np.bincount(parent, measure, n).astype(float)
    centre = corners.mean(axis=1)  # simplex centroids, volume-weighted below
    weighted = np.stack(
        [np.bincount(parent, measure * centre[:, d], n) for d in range(mesh.dim)], 1
    )
    with np.errstate(invalid="ignore", divide="ignore"):
        cen: Array = weighted / size[:, None]
    return cen, size


def equivalent_spacing(volumes: ArrayLike, arrangement: str, thickness: float = 1.0) -> Array:
    """Spacing ``a`` [n] (mm) of the ``arrangement`` lattice whose sites have these volumes."""
    basis, cell = lattice_offsets(arrangement)
    dim = basis.shape[1]
    v = np.asarray(volumes, dtype=float) / (thickness if dim == 2 else 1.0)
    return (v / cell) ** (1.0 / dim)


def cell_particles(mesh: MeshBody, thickness: float = 1.0, lattice: str | None = None) -> Particles:
    """One particle per volume cell, at its centroid, with its volume.

    Parameters
    ----------
    mesh : MeshBody
        A mesh with volume cells.
    thickness : float
        Plate thickness for 2D meshes (mm): volumes are cell area x thickness.
    lattice : str, optional
        Calibration lattice that defines the radii (default square / simple_cubic).

    Returns
    -------
    Particles
        ``arrangement = "custom"``; ``spacing`` is the mean equivalent spacing
        (mm) and the radii are half the equivalent spacing of each cell.

    Raises
    ------
    ValueError
        If the mesh has no volume cells or a cell has no volume.
    """
    if not mesh.volume_cells:
        raise ValueError(
            "one particle per cell needs volume cells "
            f"({' or '.join(VOLUME_CELLS[mesh.dim])}); the mesh has only boundary cells"
        )
    lattice = lattice or ("square" if mesh.dim == 2 else "simple_cubic")
    centre, size = cell_centroids_and_measures(mesh)
    scale = float(np.ptp(mesh.points, axis=0).max()) or 1.0
    if not np.all(size > 1e-12 * scale**mesh.dim):
        bad = int(np.argmin(size))
        raise ValueError(f"cell {bad} has no {'area' if mesh.dim == 2 else 'volume'}")
    volumes = size * (thickness if mesh.dim == 2 else 1.0)
    a = equivalent_spacing(volumes, lattice, thickness)
    return Particles(
        centre,
        0.5 * a,
        volumes,
        "custom",
        float(a.mean()),
        float(thickness) if mesh.dim == 2 else 1.0,
    )


# -- inside tests and lattice fills ---------------------------------------------------
def inside_simplices(points: Array, corners: Array) -> NDArray[np.bool_]:
    """Whether points [n, dim] lie in any simplex ``corners`` [s, dim + 1, dim] (closed).

    Candidate simplices are the ``k`` nearest by centroid (``cKDTree``); the
    barycentric coordinates of every (point, candidate) pair are computed at
    once.  Points whose candidates all lie closer than the largest simplex
    radius may still be in a farther simplex: for those ``k`` is doubled.
    """
    origin = corners[:, 0, :]
    edges = np.transpose(corners[:, 1:, :] - origin[:, None, :], (0, 2, 1))  # [s, dim, dim]
    inverse = np.linalg.inv(edges)
    centre = corners.mean(axis=1)
    reach = float(np.linalg.norm(corners - centre[:, None, :], axis=2).max())
    tree = cKDTree(centre)
    tol = 1e-9
    result = np.zeros(points.shape[0], dtype=bool)
    todo = np.arange(points.shape[0])
    k = min(8, corners.shape[0])
    while todo.size:
        dist, idx = tree.query(points[todo], k=k, distance_upper_bound=reach * (1 + 1e-9))
        dist, idx = dist.reshape(todo.size, -1), idx.reshape(todo.size, -1)
        valid = idx < corners.shape[0]
        safe = np.where(valid, idx, 0)
        rel = points[todo][:, None, :] - origin[safe]  # [t, k, dim]
        lam = np.einsum("tkij,tkj->tki", inverse[safe], rel)
        inside = valid & np.all(lam >= -tol, axis=2) & (lam.sum(axis=2) <= 1 + tol)
        found = inside.any(axis=1)
        result[todo[found]] = True
        # all k candidates within reach: a farther simplex could still hold the point
        crowded = ~found & valid.all(axis=1)
        if k >= corners.shape[0] or not crowded.any():
            break
        todo = todo[crowded]
        k = min(2 * k, corners.shape[0])
    return result


def _once(faces: IndexArray) -> IndexArray:
    """Rows of ``faces`` [f, k] whose node set occurs exactly once."""
    if faces.shape[0] == 0:
        return faces
    _, first, count = np.unique(
        np.sort(faces, axis=1), axis=0, return_index=True, return_counts=True
    )
    return faces[np.sort(first[count == 1])]


def _cell_faces(mesh: MeshBody) -> dict[str, IndexArray]:
    """Faces of every volume cell, by face type (node indices, cell orientation)."""
    out: dict[str, list[IndexArray]] = {}
    for kind, conn in mesh.volume_cells:
        local = _FACES[kind]
        kind_face = {2: "line", 3: "triangle", 4: "quad"}[local.shape[1]]
        out.setdefault(kind_face, []).append(conn[:, local].reshape(-1, local.shape[1]))
    return {k: np.concatenate(v) for k, v in out.items()}


def boundary_faces(mesh: MeshBody) -> tuple[tuple[str, IndexArray], ...]:
    """Boundary cell blocks of the body: faces of exactly one volume cell, else the given ones.

    Faces are matched by their node numbers, so cells that share a face must
    share its nodes; a face whose nodes are duplicated bounds both cells (a
    zero-width slit).  A hexahedron's quad next to two tetrahedron triangles on
    either of its diagonals is matched to them.
    """
    if not mesh.volume_cells:
        return mesh.boundary_cells
    faces = {k: _once(f) for k, f in _cell_faces(mesh).items()}
    tri, quad = faces.get("triangle"), faces.get("quad")
    if tri is not None and quad is not None and tri.size and quad.size:
        # each diagonal's two triangles, with the once-only triangles, numbered jointly
        splits = [quad[:, [0, 1, 2]], quad[:, [0, 2, 3]], quad[:, [0, 1, 3]], quad[:, [1, 2, 3]]]
        rows = np.sort(np.concatenate([tri, *splits]), axis=1)
        _, ids = np.unique(rows, axis=0, return_inverse=True)
        ids = ids.reshape(-1)
        t_ids, s_ids = ids[: tri.shape[0]], ids[tri.shape[0] :].reshape(4, -1)
        has = np.isin(s_ids, t_ids)
        matched = (has[0] & has[1]) | (has[2] & has[3])
        used = has[0] & has[1]
        gone = np.concatenate([s_ids[:2, used].ravel(), s_ids[2:, matched & ~used].ravel()])
        faces["triangle"] = tri[~np.isin(t_ids, gone)]
        faces["quad"] = quad[~matched]
    return tuple((k, f) for k, f in faces.items() if f.shape[0])


def _from_smallest_corner(points: Array, quads: IndexArray) -> IndexArray:
    """Quads [c, 4] rotated to start at their lexicographically smallest corner.

    Split along the diagonal from that corner, two coincident quads (a slit of
    duplicated nodes) give coincident triangles whatever their node order.
    """
    x = points[quads] + 0.0  # [c, 4, dim]
    keys = tuple(x[:, :, d] for d in reversed(range(x.shape[2])))
    start = np.lexsort(keys, axis=-1)[:, 0]
    return np.take_along_axis(quads, (start[:, None] + np.arange(4)) % 4, axis=1)


def mesh_region(mesh: MeshBody) -> Region:
    """The mesh's body as a :class:`~pldem.boundary.Region` (:func:`boundary_faces`).

    Inside test: point in a (closed) volume cell, or, for a boundary-only mesh,
    the even-odd rule (2D) / ray casting (3D) over its boundary cells.
    """
    blocks = tuple(
        (kind, _from_smallest_corner(mesh.points, conn) if kind == "quad" else conn)
        for kind, conn in boundary_faces(mesh)
    )
    if blocks:
        corners, _ = simplices(mesh.points, blocks)
    else:
        corners = np.zeros((0, mesh.dim, mesh.dim))
    inside = None
    if mesh.volume_cells:
        cells, _ = simplices(mesh.points, mesh.volume_cells)
        inside = lambda x: inside_simplices(x, cells)  # noqa: E731
    if mesh.dim == 2:
        return segments_region(corners[:, 0], corners[:, 1], inside)
    return surface_region(corners, inside)


def inside_mesh(points: Array, mesh: MeshBody, spacing: float | None = None) -> NDArray[np.bool_]:
    """Whether points [n, dim] lie inside the mesh's body, boundary included.

    With volume cells: inside any (closed) cell (:func:`inside_simplices`).
    Without: the boundary cells must close the body; 2D uses the even-odd rule
    over its line cells, 3D ray casting over its triangles/quads.  Points
    within ``ON_BOUNDARY * spacing`` of the boundary are inside (``spacing``
    defaults to 1e-3 of the mesh's size).
    """
    if spacing is None:
        spacing = 1e-3 * float(np.ptp(mesh.points, axis=0).max())
    return in_body(mesh_region(mesh), points, spacing)


def fill_mesh(mesh: MeshBody, sites: SiteLayout) -> Particles:
    """Lattice sites (``lattice_box`` over the mesh's bounding box) inside the mesh or on it.

    An irregular arrangement of ``sites`` (:data:`pldem.particles.IRREGULAR`) is
    generated over the bounding box the same way; its radii are then refitted to
    the kept particles (:func:`pldem.particles.refit_radii`).
    """
    lower, upper = mesh.bounds
    return _fill(mesh_region(mesh), lower, upper, sites)


def fill_polygon(rings: list[ArrayLike], sites: SiteLayout) -> Particles:
    """Lattice sites inside a 2D polygon with holes (even-odd rule over ``rings``, mm).

    Sites on the outline belong to the body (as on a rectangle's edges), and so
    do sites on a hole's boundary (as a notch removes only what is strictly
    inside): "on" is within :data:`pldem.boundary.ON_BOUNDARY` spacings.  An
    irregular arrangement is generated over the bounding box and filtered the
    same way (radii refitted).
    """
    pts = np.concatenate([np.asarray(r, dtype=float) for r in rings])
    lower, upper = pts.min(axis=0), pts.max(axis=0)
    return _fill(ring_region(rings), lower, upper, sites)


def _fill(region: Region, lower: Array, upper: Array, sites: SiteLayout) -> Particles:
    """The ``sites`` over ``[lower, upper]`` in ``region`` or on it, radii refitted."""
    box = sites.box(tuple(lower), tuple(upper))
    return refit_radii(box.subset(in_body(region, box.positions, sites.spacing)))


def mean_nearest_distance(positions: Array) -> float:
    """Mean distance (mm) from each particle to its nearest neighbour."""
    if positions.shape[0] < 2:
        return 0.0
    dist, _ = cKDTree(positions).query(positions, k=2)
    return float(dist[:, 1].mean())
