"""Distributed runs (`mpirun -n 2 pldem run`) against the serial run of the same case.

A distributed run is the serial session and load loop on every rank, over the
:class:`pldem.share.Share` seam; so every serial feature must give the serial
answer: reactions to 1e-8 relative, the identical removal sequence.

The small cracked plate (15 x 21 particles, inclined edge crack) fails
completely in four load steps: 110 bonds break, most of them in an unstable step
of 80 removal rounds, so any disagreement between the ranks about which bond
breaks would show.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from _builders import plate, tension_plate, tension_supports
from _petsc import require_petsc
from _runs import write_case

require_petsc(mpi=True)

import meshio  # noqa: E402

from pldem.assembly import (  # noqa: E402
    TangentPattern,
    apply_tangent,
    internal_force,
    pair_blocks,
    pair_response,
)
from pldem.case import build_setup, parse_case  # noqa: E402
from pldem.model import build_model  # noqa: E402
from pldem.output import read_csv_columns, read_pvd  # noqa: E402
from pldem.parallel.decomposition import decompose, petsc_numbering  # noqa: E402
from pldem.parallel.partition import recursive_bisection  # noqa: E402
from pldem.state import initial_state  # noqa: E402

CASES = Path(__file__).resolve().parent.parent / "cases"

CASE = (
    """
[case]
title = "small cracked plate"
"""
    + plate(1.0, 14.0, 20.0, cracks=(((-1.0, 9.0), (5.0, 11.0)),))
    + """[potential]
n = 2
horizon = 5.0
"""
    + tension_supports("0.008")
    + """[loading]
steps = 4
[fracture]
strategy = "critical"
[solver]
linear = "auto"
"""
)

MPI_ENV = {
    "OMPI_ALLOW_RUN_AS_ROOT": "1",  # CI runs as root
    "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1",
    # containers often forbid the cross-memory attach of Open MPI's shared-memory transport
    "OMPI_MCA_btl_vader_single_copy_mechanism": "none",
    "OMP_NUM_THREADS": "1",  # one BLAS thread per rank
    "OPENBLAS_NUM_THREADS": "1",
}


def _command(n: int, *args: str) -> list[str]:
    base = [sys.executable, "-m", "pldem", "run", *args, "-q"]
    return base if n == 1 else ["mpirun", "--oversubscribe", "-n", str(n), *base]


def pldem_run(n: int, *args: str) -> subprocess.CompletedProcess:
    """``pldem run ARGS`` serially (n = 1) or under ``mpirun -n n``."""
    env = {**os.environ, **MPI_ENV}
    return subprocess.run(_command(n, *args), env=env, capture_output=True, text=True, timeout=600)


def assert_same_history(serial: Path, distributed: Path) -> None:
    """Reactions to 1e-8 relative, the same counts, and the identical removal sequence."""
    a = read_csv_columns(serial / "history.csv")
    b = read_csv_columns(distributed / "history.csv")
    assert a["step"].size == b["step"].size
    F = np.abs(a["reaction"]).max()
    np.testing.assert_allclose(b["reaction"], a["reaction"], rtol=1e-8, atol=1e-8 * F)
    for col in ("broken_bonds", "broken_now", "fracture_rounds", "free_fragments"):
        assert np.array_equal(a[col], b[col]), col
    for col in ("energy", "dissipated", "external_work", "load_factor", "opening"):
        scale = np.abs(a[col]).max()
        np.testing.assert_allclose(b[col], a[col], rtol=1e-7, atol=1e-8 * scale, err_msg=col)
    ra = read_csv_columns(serial / "removals.csv")
    rb = read_csv_columns(distributed / "removals.csv")
    for col in ("step", "bond", "i", "j"):
        assert np.array_equal(ra.get(col, []), rb.get(col, [])), col


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The small plate run serially and on 2 ranks (graph partition and RCB)."""
    base = tmp_path_factory.mktemp("mpi")
    case = base / "plate.toml"
    case.write_text(CASE)
    out = {}
    for name, n, extra in (("serial", 1, ()), ("auto", 2, ()), ("rcb", 2, ("--partition", "rcb"))):
        p = pldem_run(n, str(case), "-o", str(base / name), *extra)
        assert p.returncode == 0, p.stdout + p.stderr
        assert p.stdout == "", p.stdout  # nothing on stdout, from any rank
        out[name] = base / name
    return out


@pytest.mark.parametrize("method", ["auto", "rcb"])
def test_distributed_history_matches_serial(runs, method):
    assert_same_history(runs["serial"], runs[method])
    a = read_csv_columns(runs["serial"] / "removals.csv")
    # the exact brittle rule (docs/model.md section 7): 112 with the event predicted on the
    # tangent, 113 with the load scaled by 1/q (the same rule, the cascade found in another
    # order of trial loads), 110 before the rule
    assert a["bond"].size == 112


def owners(outdir: Path) -> np.ndarray:
    """Rank owning every particle, as the distributed run wrote it into its VTU."""
    entries = read_pvd(outdir / "result.pvd")
    return meshio.read(outdir / entries[0][1]).point_data["rank"]


@pytest.mark.parametrize("method", ["auto", "rcb"])
def test_bonds_break_across_the_partition(runs, method):
    owner = owners(runs[method])
    assert set(np.unique(owner)) == {0, 1}
    rem = read_csv_columns(runs[method] / "removals.csv")
    i, j = rem["i"].astype(int), rem["j"].astype(int)
    assert np.count_nonzero(owner[i] != owner[j]) > 0, "no broken bond joins two ranks"


def test_distributed_output_is_the_serial_contract(runs):
    """Rank 0 writes the serial files, with the gathered global state in every VTU."""
    out, ref = runs["auto"], runs["serial"]
    for name in ("case.toml", "run.log", "history.csv", "removals.csv", "result.pvd",
                 "checkpoint.npz", "force_displacement.png"):  # fmt: skip
        assert (out / name).is_file(), name
    entries = read_pvd(out / "result.pvd")
    assert [f for _, f in entries] == [f for _, f in read_pvd(ref / "result.pvd")]
    a, b = meshio.read(ref / entries[-1][1]), meshio.read(out / entries[-1][1])
    np.testing.assert_array_equal(a.cells_dict["line"], b.cells_dict["line"])
    scale = np.abs(a.point_data["displacement"]).max()
    np.testing.assert_allclose(
        b.point_data["displacement"], a.point_data["displacement"], atol=1e-8 * scale
    )
    assert "distributed over 2 ranks" in (out / "run.log").read_text()


def test_bad_case_fails_cleanly_on_every_rank(tmp_path):
    case = tmp_path / "bad.toml"
    bad = CASE.replace("E = 20000.0\n", "E = -1.0\n")
    assert bad != CASE  # the replacement must hit plate()'s text
    case.write_text(bad)
    p = pldem_run(2, str(case), "-o", str(tmp_path / "out"))
    assert p.returncode == 2
    assert p.stderr.count("pldem: error:") == 1 and "material.E" in p.stderr
    assert not (tmp_path / "out").exists()


def test_cut_predictor_gives_the_serial_answer(tmp_path):
    """A pushed into a chain A-B | C-D-E (B-C across a crack, touching; E fixed) by 2.5
    times the contact's range.  The first (consistent) predictor knows no contact stiffness
    yet, drives B into C past the hard core and must be cut to a quarter; cut together with
    its prescribed part (the fix of commit 0741216) the bond A-B keeps its length, and the
    next predictor, which sees the contact, finishes the step.  The old distributed Newton
    moved A by the whole increment whatever the step length, found no admissible step (A-B
    past its own hard core at a quarter) and needed a cutback: two records, not one."""
    text = (
        plate(1.0, 4.0, 0.5, cracks=(((1.5, -1.0), (1.5, 1.0)),))
        + """[potential]
horizon = 3.0
[[supports]]
name = "A"
region = { xmax = 0.5 }
fixed = ["y"]
displacement = { x = PUSH }
[[supports]]
name = "chain"
region = { xmin = 0.5, xmax = 3.5 }
fixed = ["y"]
[[supports]]
name = "E"
region = { xmin = 3.5 }
fixed = ["x", "y"]
[loading]
steps = 1
loaded_set = "A"
[solver]
linear = "splu"
"""
    )
    model = build_setup(parse_case(text.replace("PUSH", "1e-9"))).model
    assert model.particles.count == 5 and model.pairs.bonded.tolist() == [True, False, True, True]
    push = 2.5 * float(model.constants.contact_s[1])  # the contact's range to s = 0 is s_c
    case = tmp_path / "push.toml"
    case.write_text(text.replace("PUSH", repr(push)))
    for name, n, extra in (("serial", 1, ()), ("mpi", 2, ("--partition", "rcb"))):
        p = pldem_run(n, str(case), "-o", str(tmp_path / name), *extra)
        assert p.returncode == 0, p.stdout + p.stderr
    assert_same_history(tmp_path / "serial", tmp_path / "mpi")
    rows = read_csv_columns(tmp_path / "mpi" / "history.csv")
    assert rows["step"].size == 2 and rows["cutbacks"][-1] == 0  # one step, no cutback
    assert rows["reaction"][-1] > 0  # the chain, held at E, resists the push


def test_event_stepping_on_the_paper_plate(tmp_path):
    """The paper's plate (2501 particles) with event stepping: 315 bonds, one event at a time."""
    text = (CASES / "cracked_plate.toml").read_text()
    case = tmp_path / "event.toml"
    case.write_text(text.replace("\n[loading]\n", '\n[loading]\nmode = "event"\n', 1))
    assert 'mode = "event"' in case.read_text()
    for name, n in (("serial", 1), ("mpi", 2)):
        p = pldem_run(n, str(case), "-o", str(tmp_path / name))
        assert p.returncode == 0, p.stdout + p.stderr
    assert_same_history(tmp_path / "serial", tmp_path / "mpi")
    assert read_csv_columns(tmp_path / "mpi" / "removals.csv")["bond"].size == 315  # exact rule


def test_opening_control_follows_the_same_snap_back(tmp_path):
    """The shipped SENT strip under crack-mouth-opening control (bordered Newton)."""
    case = CASES / "sent_opening_control.toml"
    for name, n in (("serial", 1), ("mpi", 2)):
        p = pldem_run(n, str(case), "-o", str(tmp_path / name))
        assert p.returncode == 0, p.stdout + p.stderr
    assert_same_history(tmp_path / "serial", tmp_path / "mpi")
    lf = read_csv_columns(tmp_path / "mpi" / "history.csv")["load_factor"]
    assert np.any(np.diff(lf) < 0)  # the load went back while the opening grew


def test_softening_bonds_with_damage_give_the_serial_answer(tmp_path):
    """The coarse Petersson beam: bonds with strength and fracture energy soften and keep a
    damage history per pair (local to each rank, gathered into the checkpoint)."""
    case = CASES / "validation" / "petersson_beam_coarse.toml"
    for name, n in (("serial", 1), ("mpi", 2)):
        p = pldem_run(n, str(case), "-o", str(tmp_path / name))
        assert p.returncode == 0, p.stdout + p.stderr
    assert_same_history(tmp_path / "serial", tmp_path / "mpi")
    assert read_csv_columns(tmp_path / "mpi" / "history.csv")["dissipated"][-1] > 0


def _rows(path: Path) -> int:
    try:
        return path.read_text().count("\n") - 1
    except FileNotFoundError:
        return -1


def _children(pid: int) -> list[int]:
    """Process ids whose parent is ``pid`` (from /proc)."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


def _stop_after(case: Path, out: Path, rows: int, sig: int, resume: bool) -> None:
    """Start ``mpirun -n 2 pldem run`` (or ``--resume``), send ``sig`` once ``rows`` rows
    of history are on disk: SIGTERM to every rank (as a batch system ending a job does;
    mpirun itself would kill the ranks at once), or SIGKILL to mpirun and every rank at
    once, like a crash."""
    env = {**os.environ, **MPI_ENV}
    args = ("--resume", "-o", str(out)) if resume else (str(case), "-o", str(out))
    proc = subprocess.Popen(
        _command(2, *args),
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        end = time.monotonic() + 300
        while _rows(out / "history.csv") < rows and proc.poll() is None:
            assert time.monotonic() < end, "run did not make progress"
            time.sleep(0.02)
        ranks = _children(proc.pid)
        if sig == signal.SIGKILL:  # the ranks may have process groups of their own
            for pid in ranks:
                os.kill(pid, sig)
            os.killpg(proc.pid, sig)
        else:
            for pid in ranks:
                os.kill(pid, sig)
        proc.wait(timeout=120)
        # mpirun may be reaped before its ranks: wait until none can still write a file
        gone = time.monotonic() + 60
        while any(Path(f"/proc/{pid}").exists() for pid in ranks):
            assert time.monotonic() < gone, "a rank outlived mpirun"
            time.sleep(0.02)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)


def test_interrupt_kill_and_resume_give_the_serial_history(tmp_path):
    """Interrupted (SIGTERM) and later killed (SIGKILL) mid-run, resumed each time: on 2
    ranks, and serially from the same checkpoint, the history of the serial run."""
    case = write_case(tmp_path, steps=120, every=4)
    p = pldem_run(1, str(case), "-o", str(tmp_path / "serial"))
    assert p.returncode == 0, p.stderr
    out = tmp_path / "mpi"
    _stop_after(case, out, 15, signal.SIGTERM, resume=False)
    log = (out / "run.log").read_text()
    assert "interrupted by SIGTERM" in log  # the ranks agreed to stop at the end of a step
    assert 15 <= _rows(out / "history.csv") < 121
    _stop_after(case, out, 40, signal.SIGKILL, resume=True)
    assert 40 <= _rows(out / "history.csv") < 121, "the kill should land mid-run"
    serially = tmp_path / "resumed_serially"  # the checkpoint holds the global state
    # (a killed rank may leave the temporary file of an atomic write behind)
    shutil.copytree(out, serially, ignore=shutil.ignore_patterns(".*.tmp"))
    for directory, n in ((out, 2), (serially, 1)):
        p = pldem_run(n, "--resume", "-o", str(directory))
        assert p.returncode == 0, p.stdout + p.stderr
        assert_same_history(tmp_path / "serial", directory)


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
        share = dec.share
        loc = share.model
        lu = share.local_particles(u)
        lresp = pair_response(loc, lu, share.local_pairs(st.intact))
        lf = internal_force(loc, lresp)
        own = share.dof_owned
        gd = (share.particles[:, None] * model.dim + np.arange(model.dim)).reshape(-1)
        assert np.allclose(lf[own], f[gd[own]], rtol=1e-12, atol=1e-12 * np.abs(f).max())
        k = dec.n_owned_free
        assert np.array_equal(dec.free_global[:k], np.arange(start, start + k))
        assert np.count_nonzero(share.free_owned) == k
        csc = TangentPattern(loc).assemble(pair_blocks(lresp))
        rows = csc[:, :k].T.tocsr()  # symmetric: owned columns are the owned rows
        cols = dec.free_global[rows.indices]
        dense = np.zeros((k, model.layout.free.size))
        np.add.at(dense, (np.repeat(np.arange(k), np.diff(rows.indptr)), cols), rows.data)
        assert np.allclose(dense, A_petsc[start : start + k].toarray(), rtol=1e-12, atol=1e-9)
        assert share.pair_owned.sum() == np.count_nonzero(owner[model.pairs.i] == rank)
        # the owned-entry masks count every energy once over the ranks
        start += k


MANY_BODY_CASE = (
    CASE.replace("tensile_strength = 5.0\n", "tensile_strength = 5.0\npoisson = 0.18\n", 1)
    .replace("horizon = 5.0\n", "horizon = 5.0\nmany_body = true\n", 1)
    .replace("y = 0.008", "y = 0.004", 1)
    .replace("steps = 4", "steps = 2", 1)
)
"""The small plate with the many-body term of Eq. 8 (Poisson's ratio 0.18), to half the
load: 14 bonds break in 13 removal rounds of the second step."""


def test_many_body_term_gives_the_serial_answer(tmp_path):
    """``potential.many_body = true`` on 2 ranks (a second ghost ring, flexible CG over the
    ranks): the serial removal sequence and reactions.  Measured 2026-12-19: reactions
    within 1.4e-13 of the serial ones (relative to the peak), energies within 1e-16, the
    same 14 bonds in the same order, 9 of them joining the two ranks; about 15 s on 2
    ranks against 3.5 s serially on the loaded 2-core machine."""
    assert "many_body = true" in MANY_BODY_CASE and "poisson = 0.18" in MANY_BODY_CASE
    case = tmp_path / "many_body.toml"
    case.write_text(MANY_BODY_CASE)
    for name, n in (("serial", 1), ("mpi", 2)):
        p = pldem_run(n, str(case), "-o", str(tmp_path / name))
        assert p.returncode == 0, p.stdout + p.stderr
    assert_same_history(tmp_path / "serial", tmp_path / "mpi")
    a = read_csv_columns(tmp_path / "serial" / "history.csv")
    b = read_csv_columns(tmp_path / "mpi" / "history.csv")
    F = np.abs(a["reaction"]).max()
    assert np.abs(b["reaction"] - a["reaction"]).max() <= 1e-11 * F  # measured 1.4e-13
    rem = read_csv_columns(tmp_path / "mpi" / "removals.csv")
    assert rem["bond"].size == 14
    owner = owners(tmp_path / "mpi")
    i, j = rem["i"].astype(int), rem["j"].astype(int)
    assert np.count_nonzero(owner[i] != owner[j]) > 0, "no broken bond joins two ranks"


SOFTENING_MANY_BODY_CASE = (
    MANY_BODY_CASE.replace(
        "tensile_strength = 5.0\n", "tensile_strength = 5.0\nfracture_energy = 0.02\n", 1
    )
    .replace(
        "many_body = true\n", 'many_body = true\nsoftening = "exponential"\ndamage = true\n', 1
    )
    .replace("y = 0.004", "y = 0.02", 1)
    .replace("steps = 2", "steps = 8", 1)
)
"""The small plate with the whole quasi-brittle model: Poisson's ratio 0.18 through the
term, f_t and G_f honoured by the exponential branch with damage.  Serially (measured
2026-12-20): peak 31.9 N at step 2, 90 bonds broken by step 8, 0.168 N mm dissipated."""


def test_softening_bonds_with_the_many_body_term_give_the_serial_answer(tmp_path):
    """Softening bonds with damage, measured by the term's smooth stand-in force
    (``pair_laws.dilatation_force``), on 2 ranks: the serial history, the same removals."""
    case = tmp_path / "softening_many_body.toml"
    case.write_text(SOFTENING_MANY_BODY_CASE)
    assert "fracture_energy = 0.02" in SOFTENING_MANY_BODY_CASE
    assert 'softening = "exponential"' in SOFTENING_MANY_BODY_CASE
    for name, n in (("serial", 1), ("mpi", 2)):
        p = pldem_run(n, str(case), "-o", str(tmp_path / name))
        assert p.returncode == 0, p.stdout + p.stderr
    assert_same_history(tmp_path / "serial", tmp_path / "mpi")
    h = read_csv_columns(tmp_path / "mpi" / "history.csv")
    peak = int(np.argmax(np.abs(h["reaction"])))
    assert 0 < peak < h["step"].size - 1  # the softening branch was travelled
    assert h["broken_bonds"][-1] > 50 and h["dissipated"][-1] > 0


def test_decomposition_reproduces_the_many_body_force_energy_and_product():
    """Without MPI, the many-body term (Eq. 8) with broken bonds on 3 ranks: every rank's
    owned force entries, the energies of its owned pairs and its tangent product at owned
    DOFs equal the whole model's, because the rank holds a second ghost ring."""
    crack = [np.array([[-1.0, 9.0], [5.0, 11.0]])]
    plate, _, _ = tension_plate(width=14.0, height=20.0, cracks=crack, rollers=False)
    model = build_model(
        plate.particles, plate.pairs, plate.law, plate.constraints, volumetric_modulus=-8.0e3
    )
    rng = np.random.default_rng(2)
    u = 1e-5 * rng.standard_normal((model.particles.count, model.dim))
    intact = model.pairs.bonded & (rng.random(model.pairs.count) > 0.1)  # some broken
    resp = pair_response(model, u, intact, clip=False)
    f = internal_force(model, resp)
    v = rng.standard_normal(model.n_dofs)
    Av = apply_tangent(model, resp, v)
    owner = recursive_bisection(model.particles.positions, 3)
    energy = 0.0
    for rank in range(3):
        share = decompose(model, owner, rank, 3).share
        loc = share.model
        first_ring = np.unique(np.concatenate([model.pairs.i, model.pairs.j])[
            np.concatenate([owner[model.pairs.j] == rank, owner[model.pairs.i] == rank])
        ])  # fmt: skip
        assert np.setdiff1d(first_ring, share.particles).size == 0
        assert loc.particles.count > first_ring.size  # the second ring is there
        lresp = pair_response(loc, share.local_particles(u), share.local_pairs(intact), False)
        own = share.dof_owned
        gd = (share.particles[:, None] * model.dim + np.arange(model.dim)).reshape(-1)
        lf = internal_force(loc, lresp)
        assert np.allclose(lf[own], f[gd[own]], rtol=1e-12, atol=1e-12 * np.abs(f).max())
        lAv = apply_tangent(loc, lresp, v[gd])
        assert np.allclose(lAv[own], Av[gd[own]], rtol=1e-10, atol=1e-10 * np.abs(Av).max())
        po = share.pair_owned
        assert np.allclose(lresp.K[po], resp.K[share.pairs[po]], rtol=1e-12, atol=1e-9)
        energy += float(lresp.energy[po].sum())
    assert energy == pytest.approx(float(resp.energy.sum()), rel=1e-12)


IRREGULAR_CASE = CASE.replace(
    'arrangement = "square"\n',
    'arrangement = "perturbed_square"\ndisorder = 0.3\nseed = 1\n',
    1,
)
"""The small cracked plate on a perturbed square set (calibrated by homogenisation)."""


def test_irregular_set_gives_the_serial_answer(tmp_path):
    """A seeded perturbed square set on 2 ranks: the same particles on every rank (the
    seed), the same homogenised constants, the serial history and removal sequence."""
    assert 'arrangement = "perturbed_square"' in IRREGULAR_CASE
    case = tmp_path / "irregular.toml"
    case.write_text(IRREGULAR_CASE)
    for name, n in (("serial", 1), ("mpi", 2)):
        p = pldem_run(n, str(case), "-o", str(tmp_path / name))
        assert p.returncode == 0, p.stdout + p.stderr
    assert_same_history(tmp_path / "serial", tmp_path / "mpi")
    assert read_csv_columns(tmp_path / "mpi" / "removals.csv")["bond"].size > 50


def test_force_control_and_its_switch_give_the_serial_answer(tmp_path):
    """Prescribed forces enter the residual through the local numbering: a notched strip
    pulled by a force on top, switching to load control past its peak, on 2 ranks."""
    from test_forces import notched_strip

    case = tmp_path / "strip.toml"
    case.write_text(notched_strip())
    for name, n in (("serial", 1), ("mpi", 2)):
        p = pldem_run(n, str(case), "-o", str(tmp_path / name))
        assert p.returncode == 0, p.stdout + p.stderr
        assert "switch at load factor" in (tmp_path / name / "run.log").read_text()
    assert_same_history(tmp_path / "serial", tmp_path / "mpi")
    h = read_csv_columns(tmp_path / "mpi" / "history.csv")
    np.testing.assert_allclose(
        h["reaction_bottom_y"][1:], -h["reaction"][1:], rtol=1e-6, atol=1e-9 * h["reaction"].max()
    )
