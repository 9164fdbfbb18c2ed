"""Output files: atomic writes, CSV/PVD/VTU round trips, checkpoints."""

from __future__ import annotations

import logging
import os

import meshio
import numpy as np
import pytest
from _builders import tension_plate
from _runs import write_case

from pldem import LoadHistoryRunner
from pldem.bonds import CutCause
from pldem.checkpoint import (
    Checkpoint,
    CheckpointError,
    check_matches,
    fingerprint,
    load_checkpoint,
    save_checkpoint,
)
from pldem.cli import run as run_cli
from pldem.loading import Removal
from pldem.output import (
    AtomicLogHandler,
    PvdEntry,
    atomic_write,
    history_text,
    particle_damage,
    pvd_text,
    read_csv_columns,
    read_pvd,
    removals_text,
    state_mesh,
    write_vtu,
)
from pldem.stress import particle_stress


# -- atomic writes ---------------------------------------------------------------
def test_atomic_write_replaces_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "f.txt"
    atomic_write(target, "one\n")
    atomic_write(target, "two\n")
    assert target.read_text() == "two\n"
    assert os.listdir(tmp_path) == ["f.txt"]
    assert target.stat().st_mode & 0o777 == 0o666 & ~_umask()


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m


def test_failed_write_keeps_the_old_file(tmp_path):
    from pldem.output import atomic_path

    target = tmp_path / "f.txt"
    atomic_write(target, "good\n")
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text("torn")
            raise RuntimeError("writer died")
    assert target.read_text() == "good\n"
    assert os.listdir(tmp_path) == ["f.txt"]


def test_log_handler_rewrites_whole_file(tmp_path):
    path = tmp_path / "run.log"
    path.write_text("earlier session\n")
    h = AtomicLogHandler(path)
    logger = logging.getLogger("pldem.test_output")
    logger.addHandler(h)
    logger.setLevel(logging.INFO)
    try:
        logger.info("hello %d", 1)
        h.flush()
        logger.info("second")
    finally:
        logger.removeHandler(h)
        h.close()
    lines = path.read_text().splitlines()
    assert lines[0] == "earlier session"
    assert lines[1].endswith("hello 1") and lines[2].endswith("second")


# -- CSV ---------------------------------------------------------------------------
def test_history_csv_round_trips_floats_exactly(tmp_path):
    rng = np.random.default_rng(1)
    rows = [
        {
            "step": k,
            "load_factor": float(v),
            "displacement": float(v) * 0.1,
            "reaction": float(rng.normal()),
            "newton_iterations": 3,
            "broken_bonds": k,
            "energy": float(rng.random()) * 1e-17,
            "extra": 1.0 / 3.0,
        }
        for k, v in enumerate(rng.random(5))
    ]
    (tmp_path / "h.csv").write_text(history_text(rows))
    cols = read_csv_columns(tmp_path / "h.csv")
    assert list(cols)[:3] == ["step", "load_factor", "displacement"]
    for name in rows[0]:
        np.testing.assert_array_equal(cols[name], [r[name] for r in rows])


def test_removals_csv(tmp_path):
    rem = [Removal(3, 10, 1, 2, 0.25, 1.0001), Removal(4, 11, 2, 5, 0.5, 1.5)]
    (tmp_path / "r.csv").write_text(removals_text(rem))
    cols = read_csv_columns(tmp_path / "r.csv")
    np.testing.assert_array_equal(cols["bond"], [10, 11])
    np.testing.assert_array_equal(cols["stretch_ratio"], [1.0001, 1.5])


# -- VTU / PVD ---------------------------------------------------------------------
@pytest.fixture(scope="module")
def broken_state():
    """A small notched plate pulled until some bonds broke: (model, state)."""
    crack = np.array([[-1.0, 5.3], [4.0, 5.7]])
    model, _, delta = tension_plate(width=10.0, height=10.0, strain=1e-3, cracks=[crack])
    runner = LoadHistoryRunner(model, np.linspace(0, 1, 11)[1:], "splu")
    state = None
    for rec, st in runner.steps():
        state = st
        if rec.broken_bonds > 5:
            break
    assert state is not None and np.count_nonzero(model.pairs.bonded & ~state.intact) > 0
    return model, state


def test_damage_counts_broken_initial_bonds(broken_state):
    """Broken bonds and pairs cut by the pre-crack over bonds and cut pairs (docs/output.md)."""
    model, state = broken_state
    d = particle_damage(model, state.intact)
    p = model.pairs
    cracked = p.cut_by == CutCause.CRACK
    assert cracked.any()
    expected = np.zeros(model.particles.count)
    for k in range(model.particles.count):  # reference by brute force (test only)
        mine = (p.i == k) | (p.j == k)
        bonds = mine & (p.bonded | cracked)
        if bonds.any():
            lost = mine & ((p.bonded & ~state.intact) | cracked)
            expected[k] = np.count_nonzero(lost) / np.count_nonzero(bonds)
    np.testing.assert_allclose(d, expected, rtol=0, atol=1e-15)
    assert d.max() > 0


def test_vtu_round_trip(broken_state, tmp_path):
    model, state = broken_state
    path = tmp_path / "s.vtu"
    write_vtu(path, state_mesh(model, state))
    mesh = meshio.read(path)
    n, dim = model.particles.count, model.dim
    # reference positions, the displacement a point array (Warp By Vector adds it once)
    np.testing.assert_array_equal(mesh.points[:, :dim], model.particles.positions)
    np.testing.assert_array_equal(mesh.points[:, dim:], 0.0)
    blocks = {c.type: c.data for c in mesh.cells}
    assert blocks["vertex"].shape == (n, 1)
    bonds = np.flatnonzero(state.intact)
    np.testing.assert_array_equal(blocks["line"], np.c_[model.pairs.i[bonds], model.pairs.j[bonds]])
    pd = mesh.point_data
    np.testing.assert_array_equal(pd["displacement"][:, :dim], state.u)
    f = state.internal_force.reshape(n, dim)
    np.testing.assert_array_equal(pd["force"][:, :dim], f)
    reaction = np.zeros(n * dim)
    reaction[model.layout.prescribed] = f.reshape(-1)[model.layout.prescribed]
    np.testing.assert_array_equal(pd["reaction"][:, :dim], reaction.reshape(n, dim))
    np.testing.assert_array_equal(pd["damage"], particle_damage(model, state.intact))
    np.testing.assert_array_equal(pd["fragment"], state.fragment)
    np.testing.assert_array_equal(pd["radius"], model.particles.radii)
    sigma = particle_stress(model, state.response)
    np.testing.assert_array_equal(pd["stress_xx"], sigma[:, 0, 0])
    np.testing.assert_array_equal(pd["stress_yy"], sigma[:, 1, 1])
    np.testing.assert_array_equal(pd["stress_xy"], sigma[:, 0, 1])
    resp = state.response
    line = [k for k, c in enumerate(mesh.cells) if c.type == "line"][0]
    c = model.constants
    np.testing.assert_array_equal(
        mesh.cell_data["strain_ratio"][line],
        (resp.s[bonds] - c.R[bonds]) / (c.s_break[bonds] - c.R[bonds]),
    )
    np.testing.assert_array_equal(mesh.cell_data["force"][line], resp.F[bonds])
    assert np.all(mesh.cell_data["force"][1 - line] == 0.0)
    # the intact bonds are all below the peak after an equilibrated fracture step
    assert mesh.cell_data["strain_ratio"][line].max() <= 1.0 + 1e-12


def test_pvd_text_parses(tmp_path):
    entries = [PvdEntry(0, 0.0, "vtu/step_00000.vtu"), PvdEntry(5, 0.1 + 0.2, "vtu/a&b.vtu")]
    (tmp_path / "r.pvd").write_text(pvd_text(entries))
    assert read_pvd(tmp_path / "r.pvd") == [(0.0, "vtu/step_00000.vtu"), (0.1 + 0.2, "vtu/a&b.vtu")]


def test_run_vtus_match_history_and_checkpoint(tmp_path):
    """A run with output.every = 7: VTUs at 0, 7, ... and the last step, read back."""
    case = write_case(tmp_path, steps=30, every=7)
    out = tmp_path / "out"
    assert run_cli.main([str(case), "-o", str(out), "-q"]) == 0
    h = read_csv_columns(out / "history.csv")
    entries = read_pvd(out / "result.pvd")
    steps = [int(f.split("_")[-1].split(".")[0]) for _, f in entries]
    assert steps == [0, 7, 14, 21, 28, 30]
    np.testing.assert_array_equal([t for t, _ in entries], h["load_factor"][steps])
    ck = load_checkpoint(out / "checkpoint.npz")
    assert ck.status == "finished" and ck.state.step == 30 and ck.next_target == 30
    last = meshio.read(out / entries[-1][1])
    np.testing.assert_array_equal(last.point_data["displacement"][:, :2], ck.state.u)
    np.testing.assert_array_equal(last.point_data["fragment"], ck.state.fragment)
    n_lines = sum(c.data.shape[0] for c in last.cells if c.type == "line")
    assert n_lines == np.count_nonzero(ck.state.intact)
    broken = h["broken_bonds"][-1]
    n_bonded = np.count_nonzero(ck.state.intact) + broken
    for _, f in entries:
        m = meshio.read(out / f)
        assert m.points.shape == (ck.state.u.shape[0], 3)
        assert sum(c.data.shape[0] for c in m.cells if c.type == "line") <= n_bonded
        assert 0.0 <= m.point_data["damage"].min() <= m.point_data["damage"].max() <= 1.0


# -- checkpoints -------------------------------------------------------------------
def test_checkpoint_round_trip_is_exact(broken_state, tmp_path):
    model, state = broken_state
    targets = np.linspace(0, 1, 11)[1:]
    state = state.copy()
    state.released = 1.0 / 3.0
    rows = [{"step": 0, "load_factor": 0.0, "x": 0.1 + 0.2}, {"step": 1, "load_factor": 0.1}]
    rows += [{"step": k, "load_factor": 0.1 * k} for k in range(2, state.step + 1)]
    removals = [Removal(1, 7, 2, 3, 0.1, 1.0 + 1e-15)]
    ck = Checkpoint(
        state,
        removals,
        rows,
        [PvdEntry(0, 0.0, "vtu/step_00000.vtu")],
        1,
        fingerprint(model, targets),
        "interrupted",
    )
    save_checkpoint(tmp_path / "c.npz", ck)
    got = load_checkpoint(tmp_path / "c.npz")
    for name in ("u", "intact", "active", "fragment"):
        np.testing.assert_array_equal(getattr(got.state, name), getattr(state, name))
    for name in ("load_factor", "step", "external_work", "dissipated"):
        assert getattr(got.state, name) == getattr(state, name)
    assert got.state.released == 1.0 / 3.0
    assert got.history == rows and got.removals == removals and got.vtu == ck.vtu
    assert got.next_target == 1 and got.status == "interrupted"
    check_matches(got, model, targets)
    with pytest.raises(CheckpointError, match="does not match"):
        check_matches(got, model, targets[:-1])


def test_unreadable_checkpoint(tmp_path):
    (tmp_path / "c.npz").write_bytes(b"not a zip")
    with pytest.raises(CheckpointError):
        load_checkpoint(tmp_path / "c.npz")
