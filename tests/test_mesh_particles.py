"""Bodies from meshes: one particle per cell, lattice fills, reading and refusing mesh files."""

from __future__ import annotations

from pathlib import Path

import meshio
import numpy as np
import pytest
from _builders import grid2, grid3, supports_3d

from pldem.case import CaseError, build_setup, parse_case
from pldem.geometry import inside_rings
from pldem.loading import LoadHistoryRunner
from pldem.mesh_particles import (
    MeshBody,
    cell_particles,
    fill_mesh,
    fill_polygon,
    inside_mesh,
    mean_nearest_distance,
    read_mesh,
)
from pldem.particles import SiteLayout, lattice_box

KUHN = np.array(
    [[0, 1, 2, 6], [0, 2, 3, 6], [0, 3, 7, 6], [0, 7, 4, 6], [0, 4, 5, 6], [0, 5, 1, 6]]
)


def hex_grid(n: tuple[int, int, int], h: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Nodes [p, 3] and hexahedra [c, 8] (VTK order) of a structured n[0] x n[1] x n[2] block."""
    return grid3(*(np.arange(k + 1) * h for k in n))


def quad_grid(n: tuple[int, int], h: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Nodes [p, 3] (z = 0) and quads [c, 4] of a structured 2D block."""
    return grid2(*(np.arange(k + 1) * h for k in n))


def write(path: Path, points: np.ndarray, cells: list) -> Path:
    mesh = meshio.Mesh(points, cells)
    if path.suffix == ".msh":
        meshio.write(path, mesh, file_format="gmsh22", binary=False)  # Gmsh's ASCII v2 format
    else:
        meshio.write(path, mesh)
    return path


# -- one particle per cell ------------------------------------------------------------
def test_hexahedra_give_back_the_simple_cubic_lattice(tmp_path):
    pts, hexes = hex_grid((4, 3, 2), 1.5)
    mesh = read_mesh(write(tmp_path / "h.msh", pts, [("hexahedron", hexes)]), 3)
    assert mesh.dim == 3 and mesh.cell_count == 24
    p = cell_particles(mesh)
    lat = lattice_box("simple_cubic", (0.75, 0.75, 0.75), (5.25, 3.75, 2.25), 1.5)
    order = np.lexsort(p.positions.T[::-1])
    ref = np.lexsort(lat.positions.T[::-1])
    np.testing.assert_allclose(p.positions[order], lat.positions[ref], atol=1e-12)
    np.testing.assert_allclose(p.volumes, 1.5**3)
    np.testing.assert_allclose(p.radii, 0.75)
    assert p.spacing == pytest.approx(1.5) and p.arrangement == "custom"


def test_tetrahedra_volumes_and_centroids(tmp_path):
    pts, hexes = hex_grid((3, 3, 3))
    tets = hexes[:, KUHN].reshape(-1, 4)
    mesh = read_mesh(write(tmp_path / "t.vtu", pts, [("tetra", tets)]), 3)
    p = cell_particles(mesh)
    assert p.count == 6 * 27
    assert p.volumes.sum() == pytest.approx(27.0)
    np.testing.assert_allclose(p.volumes, 1.0 / 6.0)
    np.testing.assert_allclose(p.positions, pts[tets].mean(axis=1))
    # radius from the volume: half the simple-cubic spacing of a site of that volume
    np.testing.assert_allclose(p.radii, 0.5 * (1.0 / 6.0) ** (1.0 / 3.0))
    assert 0 < mean_nearest_distance(p.positions) < 2 * p.radii.mean()


def test_2d_quads_and_triangles_area_times_thickness(tmp_path):
    pts, quads = quad_grid((4, 2), 2.0)
    mesh = read_mesh(write(tmp_path / "q.msh", pts, [("quad", quads)]), 2)
    p = cell_particles(mesh, thickness=3.0)
    np.testing.assert_allclose(p.volumes, 4.0 * 3.0)
    np.testing.assert_allclose(p.radii, 1.0)  # the square lattice of spacing 2
    assert p.dim == 2 and p.thickness == 3.0
    tris = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    mesh = read_mesh(write(tmp_path / "t.msh", pts, [("triangle", tris)]), 2)
    p = cell_particles(mesh, thickness=3.0, lattice="triangular")
    assert p.count == 16 and p.volumes.sum() == pytest.approx(8.0 * 4.0 * 3.0)
    # triangular-lattice site of area 2: spacing sqrt(2 / (sqrt(3)/2))
    np.testing.assert_allclose(p.radii, 0.5 * np.sqrt(2.0 / (np.sqrt(3.0) / 2.0)))


def test_mixed_hex_and_tet_blocks_count_cells_across_blocks(tmp_path):
    pts, hexes = hex_grid((2, 1, 1))
    cells = [("hexahedron", hexes[:1]), ("tetra", hexes[1:, KUHN].reshape(-1, 4))]
    p = cell_particles(read_mesh(write(tmp_path / "m.vtu", pts, cells), 3))
    assert p.count == 7 and p.volumes.sum() == pytest.approx(2.0)


# -- lattice fills ---------------------------------------------------------------------
def test_fill_mesh_by_cells_and_by_boundary_agree_with_the_box(tmp_path):
    pts, hexes = hex_grid((4, 4, 4), 1.0)
    tets = hexes[:, KUHN].reshape(-1, 4)
    volume = MeshBody(pts, (("tetra", tets),), ())
    lat = lattice_box("fcc", (0, 0, 0), (4, 4, 4), 0.7)
    inside = inside_mesh(lat.positions, volume)
    # closed cells: every site of the box is in some tetrahedron (faces included)
    assert inside.all()
    # a rotated query: points just outside are not inside
    outside = lat.positions + np.array([4.0 + 1e-6, 0.0, 0.0])
    assert not inside_mesh(outside, volume).any()
    # the boundary surface alone (two triangles per face of the block) gives the same body
    from scipy.spatial import ConvexHull

    hull = ConvexHull(pts)
    surface = MeshBody(pts, (), (("triangle", hull.simplices.astype(np.int64)),))
    probe = np.random.default_rng(0).uniform(-0.5, 4.5, size=(4000, 3))
    box = np.all((probe > 0) & (probe < 4), axis=1)
    np.testing.assert_array_equal(inside_mesh(probe, surface), box)
    np.testing.assert_array_equal(inside_mesh(probe, volume)[box], True)
    filled = fill_mesh(volume, SiteLayout("simple_cubic", 0.5))
    assert filled.count == 9**3 and filled.arrangement == "simple_cubic"


def test_fill_2d_polygon_with_hole_and_line_mesh():
    outer = [[0, 0], [10, 0], [10, 6], [0, 6]]
    hole = [[3, 2], [7, 2], [7, 4], [3, 4]]
    p = fill_polygon([outer, hole], SiteLayout("triangular", 0.5, thickness=2.0))
    assert p.count > 0 and p.thickness == 2.0
    x = p.positions
    assert np.all((x >= 0) & (x <= [10, 6]))
    # boundary sites belong to the body: the lattice's first row y = 0 and the corner (0, 0)
    assert np.any(np.all(x == 0.0, axis=1)) and np.any(x[:, 1] == 0.0)
    inner = inside_rings(x, [outer, hole])
    on_edge = (x[:, 0] % 10 == 0) | (x[:, 1] == 0) | np.isclose(x[:, 1], 6.0)
    assert np.all(inner | on_edge | (np.abs(x[:, 0] - 5) <= 2) | (np.abs(x[:, 1] - 3) <= 1))
    assert not np.any((x[:, 0] > 3) & (x[:, 0] < 7) & (x[:, 1] > 2) & (x[:, 1] < 4))
    # the same outline as the line cells of a 2D mesh
    v = np.array(outer + hole, dtype=float)
    lines = np.array([[0, 1], [1, 2], [2, 3], [3, 0], [4, 5], [5, 6], [6, 7], [7, 4]])
    mesh = MeshBody(v, (), (("line", lines),))
    q = fill_mesh(mesh, SiteLayout("triangular", 0.5, thickness=2.0))
    np.testing.assert_array_equal(q.positions, p.positions)


# -- reading and refusing ------------------------------------------------------------------
def test_read_mesh_errors(tmp_path):
    with pytest.raises(FileNotFoundError):
        read_mesh(tmp_path / "missing.msh", 3)
    pts, hexes = hex_grid((1, 1, 1))
    wedge = write(tmp_path / "w.vtu", pts, [("wedge", hexes[:, :6])])
    with pytest.raises(ValueError, match="unsupported cell type 'wedge'"):
        read_mesh(wedge, 3)
    tets = write(tmp_path / "t.vtu", pts, [("tetra", hexes[:, KUHN].reshape(-1, 4))])
    with pytest.raises(ValueError, match="planar mesh"):
        read_mesh(tets, 2)
    with pytest.raises(ValueError, match="unsupported cell type 'tetra' in a 2D model"):
        flat = pts.copy()
        flat[:, 2] = 0.0
        read_mesh(write(tmp_path / "f.vtu", flat, [("tetra", hexes[:, KUHN].reshape(-1, 4))]), 2)
    junk = tmp_path / "junk.msh"
    junk.write_text("this is not a mesh\n")
    with pytest.raises(ValueError, match="meshio cannot read it"):
        read_mesh(junk, 3)
    only_vertices = write(tmp_path / "v.vtu", pts, [("vertex", np.arange(8)[:, None])])
    with pytest.raises(ValueError, match="no "):
        read_mesh(only_vertices, 3)
    lines = write(tmp_path / "l.vtu", pts, [("line", np.array([[0, 1], [1, 2]]))])
    with pytest.raises(ValueError, match="no "):
        read_mesh(lines, 3)


def test_geo_file_is_meshed_with_gmsh(tmp_path):
    geo = tmp_path / "box.geo"
    geo.write_text(
        'SetFactory("OpenCASCADE");\nBox(1) = {0, 0, 0, 10, 4, 2};\n'
        "Mesh.MeshSizeMax = 1.0;\nMesh.MeshSizeMin = 1.0;\n"
    )
    mesh = read_mesh(geo, 3)
    assert mesh.volume_cells and mesh.volume_cells[0][0] == "tetra"
    p = cell_particles(mesh)
    assert p.volumes.sum() == pytest.approx(80.0, rel=1e-9)
    lower, upper = mesh.bounds
    np.testing.assert_allclose(lower, 0.0, atol=1e-9)
    np.testing.assert_allclose(upper, [10, 4, 2])


# -- through the case format ------------------------------------------------------------------
def mesh_case_text(mesh: str, mode: str, particles: str, uy: float) -> str:
    return f"""
[material]
E = 2.0e4
tensile_strength = 5.0

[particles]
{particles}

[geometry]
dim = 3
mesh = "{mesh}"
{mode}
{supports_3d(uy)}
[loading]
steps = 1

[fracture]
enabled = false
"""


def mesh_case(tmp_path: Path, mesh: str, mode: str, particles: str, uy: float) -> str:
    text = mesh_case_text(mesh, mode, particles, uy)
    path = tmp_path / "case.toml"
    path.write_text(text)
    return str(path)


def run(text: str, source: str):
    setup = build_setup(parse_case(text, source))
    runner = LoadHistoryRunner(
        setup.model, setup.load_factors, setup.linear_solver, setup.newton, setup.fracture
    )
    records = runner.run()
    assert len(records) == setup.load_factors.size, runner.stopped_reason
    return setup, runner, records


def test_hex_cells_case_equals_the_lattice_case(tmp_path):
    """A mesh of the lattice's own cells, one particle each, reproduces the lattice model."""
    pts, hexes = hex_grid((6, 10, 4))
    write(tmp_path / "bar.msh", pts, [("hexahedron", hexes)])
    uy = 1e-6 * 9.0
    source = mesh_case(tmp_path, "bar.msh", 'mesh_mode = "cells"', "", uy)  # relative path
    setup_m, _, rec_m = run(Path(source).read_text(), source)
    assert setup_m.model.particles.count == 240 and setup_m.model.particles.arrangement == "custom"
    lattice = mesh_case_text("x", "", "spacing = 1.0", uy)
    lattice = lattice.replace('mesh = "x"', "lower = [0.5, 0.5, 0.5]\nupper = [5.5, 9.5, 3.5]")
    setup_l, _, rec_l = run(lattice, "<lattice>")
    assert setup_l.model.particles.count == 240
    assert setup_m.calibration.K0 == pytest.approx(setup_l.calibration.K0, rel=1e-12)
    assert rec_m[-1].reaction == pytest.approx(rec_l[-1].reaction, rel=1e-9)


def test_tet_cells_case_is_calibrated_approximately(tmp_path):
    """Irregular particles (one per tetrahedron) calibrated as simple cubic at the mean
    equivalent spacing: the bulk modulus comes out within 20% (measured -12% on this
    Kuhn-split block; fcc calibration gives +13%), see docs/model.md."""
    pts, hexes = hex_grid((5, 10, 5))
    write(tmp_path / "bar.msh", pts, [("tetra", hexes[:, KUHN].reshape(-1, 4))])
    source = mesh_case(tmp_path, "bar.msh", 'mesh_mode = "cells"', "", 1e-5)
    setup, runner, records = run(Path(source).read_text(), source)
    assert setup.model.particles.count == 1500
    x, u = setup.model.particles.positions, runner.state.u
    lo, hi = x.min(axis=0), x.max(axis=0)
    bulk = np.all((x > lo + 1.4) & (x < hi - 1.4), axis=1)
    eps = np.polyfit(x[bulk, 1], u[bulk, 1], 1)[0]
    from pldem.assembly import pair_response
    from pldem.stress import particle_stress

    sigma = particle_stress(setup.model, pair_response(setup.model, u, runner.state.intact))
    E_bulk = sigma[bulk, 1, 1].mean() / eps
    assert E_bulk == pytest.approx(2.0e4, rel=0.2)
    assert records[-1].reaction > 0


def test_fill_mode_case_and_mesh_errors(tmp_path):
    pts, hexes = hex_grid((4, 8, 4))
    write(tmp_path / "bar.vtu", pts, [("tetra", hexes[:, KUHN].reshape(-1, 4))])
    source = mesh_case(tmp_path, "bar.vtu", "", 'arrangement = "fcc"\nspacing = 1.0', 8e-6)
    setup, _, records = run(Path(source).read_text(), source)
    assert setup.model.particles.arrangement == "fcc" and records[-1].reaction > 0

    def error(mesh: str, mode: str = "", particles: str = "spacing = 1.0") -> CaseError:
        src = mesh_case(tmp_path, mesh, mode, particles, 1e-5)
        with pytest.raises(CaseError) as excinfo:
            build_setup(parse_case(Path(src).read_text(), src))
        message = str(excinfo.value)
        assert "\n" not in message
        return excinfo.value

    err = error("missing.msh")
    assert err.key == "geometry.mesh" and "'missing.msh'" in str(err) and "not found" in str(err)
    write(tmp_path / "w.vtu", pts, [("wedge", hexes[:, :6])])
    err = error("w.vtu")
    assert err.key == "geometry.mesh" and "unsupported cell type 'wedge'" in str(err)
    err = error("bar.vtu", 'mesh_mode = "cells"', "spacing = 1.0")
    assert err.key == "particles.spacing" and "mesh cells are the particles" in str(err)
    err = error("bar.vtu", "", "")
    assert "give exactly one of 'spacing' and 'count'" in str(err)
    from scipy.spatial import ConvexHull

    write(tmp_path / "s.vtu", pts, [("triangle", ConvexHull(pts).simplices)])
    err = error("s.vtu", 'mesh_mode = "cells"', "")
    assert err.key == "geometry.mesh" and "only boundary cells" in str(err)
    geo = tmp_path / "bad.geo"
    geo.write_text("this is not gmsh\n")
    err = error("bad.geo")
    assert err.key == "geometry.mesh"


def test_mesh_cells_case_needs_no_particles_table(tmp_path):
    pts, hexes = hex_grid((2, 4, 2))
    write(tmp_path / "bar.msh", pts, [("hexahedron", hexes)])
    source = mesh_case(tmp_path, "bar.msh", 'mesh_mode = "cells"', "", 1e-6)
    text = Path(source).read_text().replace("[particles]\n", "")
    setup = build_setup(parse_case(text, source))
    assert setup.model.particles.count == 16
    assert setup.calibration.arrangement == "simple_cubic"  # the default calibration lattice
    with pytest.raises(CaseError, match="give exactly one of 'spacing' and 'count'"):
        parse_case(text.replace('mesh_mode = "cells"', ""), source)


def test_parsing_reads_no_mesh_and_building_reads_it_once(tmp_path, monkeypatch):
    """parse_case validates only; build_setup reads the mesh and makes the particles once."""
    import pldem.case as case_module

    pts, hexes = hex_grid((4, 8, 4))
    write(tmp_path / "bar.vtu", pts, [("tetra", hexes[:, KUHN].reshape(-1, 4))])
    calls: dict[str, int] = {}

    def counted(name, real):
        def wrapper(*args, **kwargs):
            calls[name] = calls.get(name, 0) + 1
            return real(*args, **kwargs)

        return wrapper

    def refuse(*args, **kwargs):
        raise AssertionError("parsing must not read or build the body")

    for mode, particles in (('mesh_mode = "cells"', ""), ("", "count = 5")):
        source = mesh_case(tmp_path, "bar.vtu", mode, particles, 1e-5)
        text = Path(source).read_text()
        for name in ("read_mesh", "cell_particles", "fill_mesh", "lattice_box"):
            monkeypatch.setattr(case_module, name, refuse)
        case = parse_case(text, source)
        assert case.particles.spacing is None  # known once the mesh is read
        assert case.geometry.lower == () and case.geometry.size == ()
        calls.clear()
        for name, real in (
            ("read_mesh", read_mesh),
            ("cell_particles", cell_particles),
            ("fill_mesh", fill_mesh),
            ("lattice_box", lattice_box),
        ):
            monkeypatch.setattr(case_module, name, counted(name, real))
        setup = build_setup(case)
        made = "cell_particles" if mode else "fill_mesh"
        assert calls == {"read_mesh": 1, made: 1}
        assert setup.bounds == ((0.0, 0.0, 0.0), (4.0, 8.0, 4.0))
        if not mode:  # count = 5 along x of the mesh's 4 mm: spacing 1 mm, as a lattice gives
            assert setup.model.particles.spacing == 1.0
            assert setup.model.particles.count == 5 * 9 * 5
        monkeypatch.undo()


def test_mesh_checks_happen_when_building_with_their_keys(tmp_path, capsys):
    from pldem.cli import info

    pts, hexes = hex_grid((4, 8, 4))
    write(tmp_path / "bar.vtu", pts, [("tetra", hexes[:, KUHN].reshape(-1, 4))])
    source = mesh_case(tmp_path, "bar.vtu", "", "spacing = 0.01", 1e-5)
    case = parse_case(Path(source).read_text(), source)  # needs the mesh's size: not yet
    with pytest.raises(CaseError) as excinfo:
        build_setup(case)
    err = excinfo.value
    assert err.key == "particles.spacing" and "more than particles.max_count" in str(err)
    assert str(err).startswith(source)
    source = mesh_case(tmp_path, "bar.vtu", 'mesh_mode = "cells"', "max_count = 100", 1e-5)
    with pytest.raises(CaseError, match="geometry.mesh = 'bar.vtu': gives about 768 particles"):
        build_setup(parse_case(Path(source).read_text(), source))
    # a missing file is refused while parsing already (an existence check is validation)
    source = mesh_case(tmp_path, "gone.vtu", "", "spacing = 1.0", 1e-5)
    with pytest.raises(CaseError, match="mesh file not found") as excinfo:
        parse_case(Path(source).read_text(), source)
    assert excinfo.value.key == "geometry.mesh"
    # pldem info still shows the mesh's size, read when the case is built
    source = mesh_case(tmp_path, "bar.vtu", 'mesh_mode = "cells"', "", 1e-5)
    assert info.main([source]) == 0
    assert "4 x 8 x 4 mm mesh" in capsys.readouterr().out
