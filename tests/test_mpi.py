"""Distributed runs (`mpirun -n 2 python -m pldem.parallel run`) against the serial run.

The case is a small cracked plate (15 x 21 particles, inclined edge crack) that fails
completely in four load steps: 110 bonds break, most of them in an unstable step of 80
removal rounds, so any disagreement between the ranks about which bond breaks would show.
"""

from __future__ import annotations

import os
import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from _builders import tension_plate
from _petsc import require_petsc

require_petsc(mpi=True)

import meshio  # noqa: E402

from pldem.assembly import TangentPattern, internal_force, pair_blocks, pair_response  # noqa: E402
from pldem.output import read_csv_columns, read_pvd  # noqa: E402
from pldem.parallel.decomposition import decompose, petsc_numbering  # noqa: E402
from pldem.parallel.partition import recursive_bisection  # noqa: E402
from pldem.state import initial_state  # noqa: E402

CASE = """
[case]
title = "small cracked plate"
[material]
E = 2.0e4
tensile_strength = 5.0
[particles]
arrangement = "square"
spacing = 1.0
[geometry]
width = 14.0
height = 20.0
[[geometry.cracks]]
start = [-1.0, 9.0]
end = [5.0, 11.0]
[potential]
n = 2
horizon = 5.0
[[supports]]
name = "bottom"
region = "bottom"
fixed = ["x", "y"]
[[supports]]
name = "top"
region = "top"
fixed = ["x"]
displacement = { y = 0.008 }
[loading]
steps = 4
[fracture]
strategy = "critical"
[solver]
linear = "auto"
"""

MPI_ENV = {
    "OMPI_ALLOW_RUN_AS_ROOT": "1",  # CI runs as root
    "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1",
    # containers often forbid the cross-memory attach of Open MPI's shared-memory transport
    "OMPI_MCA_btl_vader_single_copy_mechanism": "none",
    "OMP_NUM_THREADS": "1",  # one BLAS thread per rank
    "OPENBLAS_NUM_THREADS": "1",
}


def mpirun(n: int, *args: str) -> subprocess.CompletedProcess:
    cmd = ["mpirun", "--oversubscribe", "-n", str(n), sys.executable, "-m", "pldem.parallel"]
    env = {**os.environ, **MPI_ENV}
    return subprocess.run(cmd + list(args), env=env, capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The case run serially (`pldem run`) and on 2 ranks (graph partition and RCB)."""
    base = tmp_path_factory.mktemp("mpi")
    case = base / "plate.toml"
    case.write_text(CASE)
    serial = subprocess.run(
        [sys.executable, "-m", "pldem", "run", str(case), "-o", str(base / "serial"), "-q"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert serial.returncode == 0, serial.stderr
    out = {"serial": base / "serial"}
    for method in ("auto", "rcb"):
        d = base / method
        p = mpirun(2, "run", str(case), "-o", str(d), "-q", "--partition", method)
        assert p.returncode == 0, p.stdout + p.stderr
        out[method] = d
    return out


def owners(outdir) -> np.ndarray:
    """Rank owning every particle, read back from the VTU pieces of step 0."""
    pieces = sorted((outdir / "vtu").glob("step_00000_p*.vtu"))
    ids, ranks = [], []
    for rank, path in enumerate(pieces):
        mesh = meshio.read(path)
        owned = mesh.cells_dict["vertex"][:, 0]
        ids.append(mesh.point_data["global_id"][owned])
        ranks.append(np.full(owned.size, rank))
    ids, ranks = np.concatenate(ids), np.concatenate(ranks)
    owner = np.full(ids.max() + 1, -1)
    owner[ids] = ranks
    assert np.all(owner >= 0) and np.unique(ids).size == ids.size  # each particle once
    return owner


@pytest.mark.parametrize("method", ["auto", "rcb"])
def test_distributed_history_matches_serial(runs, method):
    a = read_csv_columns(runs["serial"] / "history.csv")
    b = read_csv_columns(runs[method] / "history.csv")
    assert a["step"].size == b["step"].size == 5
    F = np.abs(a["reaction"]).max()
    assert np.allclose(b["reaction"], a["reaction"], rtol=1e-6, atol=1e-6 * F)
    for col in ("broken_bonds", "broken_now", "fracture_rounds", "free_fragments"):
        assert np.array_equal(a[col], b[col]), col
    for col in ("energy", "dissipated", "external_work"):
        assert np.allclose(b[col], a[col], rtol=1e-6, atol=1e-9 * np.abs(a[col]).max()), col


@pytest.mark.parametrize("method", ["auto", "rcb"])
def test_same_bonds_break_in_the_same_steps(runs, method):
    a = read_csv_columns(runs["serial"] / "removals.csv")
    b = read_csv_columns(runs[method] / "removals.csv")
    assert a["bond"].size == 110
    for col in ("step", "bond", "i", "j"):
        assert np.array_equal(a[col], b[col]), col
    assert np.allclose(a["stretch_ratio"], b["stretch_ratio"], rtol=1e-6)


@pytest.mark.parametrize("method", ["auto", "rcb"])
def test_bonds_break_across_the_partition(runs, method):
    owner = owners(runs[method])
    assert set(np.unique(owner)) == {0, 1}
    rem = read_csv_columns(runs[method] / "removals.csv")
    i, j = rem["i"].astype(int), rem["j"].astype(int)
    cut = owner[i] != owner[j]
    assert np.count_nonzero(cut) > 0, "no broken bond joins particles of different ranks"


def test_parallel_output_files(runs):
    out = runs["auto"]
    for name in ("case.toml", "run.log", "history.csv", "removals.csv", "result.pvd"):
        assert (out / name).is_file(), name
    entries = read_pvd(out / "result.pvd")
    assert [f for _, f in entries] == [f"vtu/step_{k:05d}.pvtu" for k in range(5)]
    root = ET.parse(out / entries[-1][1]).getroot()
    pieces = [p.get("Source") for p in root.iter("Piece")]
    assert pieces == ["step_00004_p0000.vtu", "step_00004_p0001.vtu"]
    names = {a.get("Name") for a in root.iter("PDataArray")}
    assert {"displacement", "damage", "vtkGhostType", "global_id"} <= names
    # the pieces' intact bonds add up to the serial count: each bond is written once
    n_lines = sum(meshio.read(out / "vtu" / p).cells_dict["line"].shape[0] for p in pieces)
    serial = meshio.read(runs["serial"] / "vtu" / "step_00004.vtu")
    assert n_lines == serial.cells_dict["line"].shape[0]


@pytest.mark.parametrize(
    ("change", "key"),
    [
        (("E = 2.0e4", "E = -1.0"), "material.E"),
        (("steps = 4", 'steps = 4\nmode = "event"'), "event"),
    ],
)
def test_bad_or_unsupported_case_fails_cleanly_on_every_rank(tmp_path, change, key):
    case = tmp_path / "bad.toml"
    case.write_text(CASE.replace(*change))
    p = mpirun(2, "run", str(case), "-o", str(tmp_path / "out"))
    assert p.returncode == 2
    assert p.stderr.count("pldem: error:") == 1 and key in p.stderr
    assert not (tmp_path / "out").exists()


def test_decomposition_reproduces_the_global_force_and_tangent():
    """Without MPI: every rank's owned force entries and tangent rows equal the global ones."""
    crack = [np.array([[-1.0, 9.0], [5.0, 11.0]])]
    model, _, _ = tension_plate(width=14.0, height=20.0, cracks=crack, rollers=False)
    rng = np.random.default_rng(1)
    st = initial_state(model)
    u = 1e-5 * rng.standard_normal(st.u.shape)  # strains ~1e-5: every pair law finite
    resp = pair_response(model, u, st.intact)
    f = internal_force(model, resp)
    assert np.all(np.isfinite(f))
    A = TangentPattern(model).assemble(pair_blocks(resp)).tocsr()
    owner = recursive_bisection(model.particles.positions, 3)
    index, counts = petsc_numbering(model, owner)
    assert counts.sum() == model.layout.free.size
    perm = np.empty(model.layout.free.size, dtype=np.int64)  # PETSc index -> global free index
    perm[index[model.layout.free]] = np.arange(model.layout.free.size)
    A_petsc = A[perm][:, perm]
    start = 0
    for rank in range(3):
        dec = decompose(model, owner, rank, 3)
        loc = dec.local
        lu = u[dec.particles]
        lresp = pair_response(loc, lu, st.intact[dec.pairs])
        lf = internal_force(loc, lresp)
        own = dec.owned_dofs
        gd = (dec.particles[:, None] * model.dim + np.arange(model.dim)).reshape(-1)
        assert np.allclose(lf[own], f[gd[own]], rtol=1e-12, atol=1e-12 * np.abs(f).max())
        k = dec.n_owned_free
        assert np.array_equal(dec.free_global[:k], np.arange(start, start + k))
        csc = TangentPattern(loc).assemble(pair_blocks(lresp))
        rows = csc[:, :k].T.tocsr()  # symmetric: owned columns are the owned rows
        cols = dec.free_global[rows.indices]
        dense = np.zeros((k, model.layout.free.size))
        np.add.at(dense, (np.repeat(np.arange(k), np.diff(rows.indptr)), cols), rows.data)
        assert np.allclose(dense, A_petsc[start : start + k].toarray(), rtol=1e-12, atol=1e-9)
        assert dec.pair_owned.sum() == np.count_nonzero(owner[model.pairs.i] == rank)
        start += k
