"""The explicit run (`[dynamics]`) under `mpirun -n 2` against the serial run of the same case.

A distributed explicit run is the serial integrator on every rank over the rank's
:class:`pldem.share.Share`: each rank moves the particles it owns and takes its
ghosts' displacements from their owners every step.  The owned forces are summed
pair by pair in the serial order, so the trajectory must be the serial one bit for
bit (the checkpoint's displacements and velocities, and the removal sequence), also
with the many-body term, and the reduced columns of history.csv (energies, kinetic
energy, reactions, work) may differ only by the order of their sums.

The case is the shipped dynamic notched plate made small: 15 x 7.5 mm (31 x 16 =
496 particles), a 4 mm notch, pulled at 1 m/s for 6 microseconds: 164 steps in
which 308 bonds break and the plate is cut through.
"""

from __future__ import annotations

import shutil
import signal
from pathlib import Path

import numpy as np
import pytest
from _petsc import require_petsc

require_petsc(mpi=True)

from test_mpi import _rows, _stop_after, pldem_run  # noqa: E402

from pldem.output import read_csv_columns  # noqa: E402

CASES = Path(__file__).resolve().parent.parent / "cases"

SMALL = {  # the shipped case's lines -> the small variant's
    "width = 40.0 ": "width = 15.0 ",
    "height = 20.0 ": "height = 7.5 ",
    "start = [-1.0, 10.25]": "start = [-1.0, 3.75]",
    "end = [10.0, 10.25]": "end = [4.0, 3.75]",
    "duration = 2.0e-5": "duration = 6.0e-6",
    "velocity = 300.0": "velocity = 1000.0",
    "output_interval = 5.0e-7": "output_interval = 2.0e-7",
}

REDUCED = (  # columns that are sums over the ranks
    "reaction",
    "reaction_top_y",
    "reaction_bottom_y",
    "energy",
    "kinetic_energy",
    "external_work",
    "dissipated",
    "damped",
)
EXACT = ("step", "time", "load_factor", "displacement", "broken_bonds", "broken_now")


def small_case(directory: Path, **replace: str) -> Path:
    """The small variant of cases/dynamic_notched_plate.toml, written to ``directory``."""
    text = (CASES / "dynamic_notched_plate.toml").read_text()
    for old, new in {**SMALL, **replace}.items():
        assert old in text, old
        text = text.replace(old, new)
    path = directory / "small_dynamic.toml"
    path.write_text(text)
    return path


def assert_serial_history(serial: Path, distributed: Path, rtol: float = 1e-13) -> None:
    """The same steps and removals; the reduced columns to ``rtol`` of their largest value."""
    a = read_csv_columns(serial / "history.csv")
    b = read_csv_columns(distributed / "history.csv")
    for col in EXACT:
        assert np.array_equal(a[col], b[col]), col
    for col in REDUCED:
        scale = np.abs(a[col]).max()
        np.testing.assert_allclose(b[col], a[col], rtol=0, atol=rtol * scale, err_msg=col)
    ra = read_csv_columns(serial / "removals.csv")
    rb = read_csv_columns(distributed / "removals.csv")
    assert ra["bond"].size > 0
    for col in ra:
        assert np.array_equal(ra[col], rb[col]), col


def assert_same_trajectory(serial: Path, distributed: Path) -> None:
    """The final checkpoints' displacements, velocities and bond states, bit for bit."""
    with np.load(serial / "checkpoint.npz") as a, np.load(distributed / "checkpoint.npz") as b:
        for key in ("u", "solver_dynamics_velocity", "intact", "removal_bond"):
            assert np.array_equal(a[key], b[key]), key


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The small plate serially and on 2 ranks (graph partition and RCB)."""
    base = tmp_path_factory.mktemp("dynamic_mpi")
    case = small_case(base)
    out = {}
    for name, n, extra in (("serial", 1, ()), ("auto", 2, ()), ("rcb", 2, ("--partition", "rcb"))):
        p = pldem_run(n, str(case), "-o", str(base / name), *extra)
        assert p.returncode == 0, p.stdout + p.stderr
        assert p.stdout == "", p.stdout
        out[name] = base / name
    return out


@pytest.mark.parametrize("method", ["auto", "rcb"])
def test_two_ranks_give_the_serial_history_and_removals(runs, method):
    assert_serial_history(runs["serial"], runs[method])
    rows = read_csv_columns(runs["serial"] / "history.csv")
    assert rows["broken_bonds"][-1] == 308  # the plate is cut through
    assert rows["kinetic_energy"].max() > 0


@pytest.mark.parametrize("method", ["auto", "rcb"])
def test_two_ranks_take_the_serial_trajectory_bit_for_bit(runs, method):
    assert_same_trajectory(runs["serial"], runs[method])


def test_the_partition_splits_the_plate_and_the_crack(runs):
    """Both ranks own particles, and the removals include bonds between the ranks."""
    log = (runs["auto"] / "run.log").read_text()
    assert "distributed over 2 ranks (auto partition): owned particles [248, 248]" in log
    import meshio

    vtus = sorted((runs["rcb"] / "vtu").glob("step_*.vtu"))
    rank = meshio.read(vtus[-1]).point_data["rank"].astype(int)
    assert set(rank.tolist()) == {0, 1}
    removals = read_csv_columns(runs["rcb"] / "removals.csv")
    i, j = removals["i"].astype(int), removals["j"].astype(int)
    assert np.any(rank[i] != rank[j])  # bonds across the partition break too


def test_the_many_body_term_gives_the_serial_run(tmp_path):
    """With the many-body term of Eq. 8 (a second ghost ring, whose displacements the
    exchange carries too): the serial trajectory, removals and history on 2 ranks."""
    case = small_case(
        tmp_path,
        **{
            "tensile_strength = 5.0 ": "poisson = 0.18\ntensile_strength = 5.0 ",
            "horizon = 3.0 ": "many_body = true\nhorizon = 3.0 ",
        },
    )
    for name, n in (("serial", 1), ("mpi", 2)):
        p = pldem_run(n, str(case), "-o", str(tmp_path / name))
        assert p.returncode == 0, p.stdout + p.stderr
    assert "many_body = true" in (tmp_path / "mpi" / "case.toml").read_text()
    assert_serial_history(tmp_path / "serial", tmp_path / "mpi")
    assert_same_trajectory(tmp_path / "serial", tmp_path / "mpi")
    assert read_csv_columns(tmp_path / "mpi" / "history.csv")["broken_bonds"][-1] == 297


def test_prescribed_forces_and_local_damping_give_the_serial_run(tmp_path):
    """A traction on the right edge (the forces' rows are local, their work reduced) and
    Cundall's local damping next to the viscous one: the serial run on 2 ranks."""
    case = small_case(
        tmp_path,
        **{
            '[loading]\nloaded_set = "top"': '[[forces]]\nname = "pull"\nregion = "right"\n'
            'traction = { x = 2.0 }\n\n[loading]\nloaded_set = "top"',
            "viscous_damping = 1.0e4 ": "local_damping = 0.2\nviscous_damping = 1.0e4 ",
        },
    )
    for name, n in (("serial", 1), ("mpi", 2)):
        p = pldem_run(n, str(case), "-o", str(tmp_path / name))
        assert p.returncode == 0, p.stdout + p.stderr
    assert_serial_history(tmp_path / "serial", tmp_path / "mpi")
    assert_same_trajectory(tmp_path / "serial", tmp_path / "mpi")
    rows = read_csv_columns(tmp_path / "mpi" / "history.csv")
    assert rows["broken_bonds"][-1] == 196 and rows["damped"][-1] > 0


def test_friction_of_a_rigid_platen_gives_the_serial_run(tmp_path):
    """The sliding block of tests/test_friction.py (Coulomb springs on the platen's
    contacts, their history in the checkpoint): the serial run on 2 ranks, the springs'
    history gathered bit for bit."""
    from test_friction import CASE, MU

    case = tmp_path / "slide.toml"
    case.write_text(CASE.replace("SIDEWAYS", "5e-3").replace("MU", repr(MU)))
    for name, n in (("serial", 1), ("mpi", 2)):
        p = pldem_run(n, str(case), "-o", str(tmp_path / name))
        assert p.returncode == 0, p.stdout + p.stderr
    a = read_csv_columns(tmp_path / "serial" / "history.csv")
    b = read_csv_columns(tmp_path / "mpi" / "history.csv")
    for col in ("reaction", "reaction_base_x", "reaction_base_y", "dissipated", "external_work"):
        np.testing.assert_allclose(b[col], a[col], rtol=0, atol=1e-13 * np.abs(a[col]).max())
    assert abs(a["reaction_base_x"][-1]) > 0.25 * a["reaction_base_y"][-1] > 0  # it slides
    with np.load(tmp_path / "serial" / "checkpoint.npz") as x:
        with np.load(tmp_path / "mpi" / "checkpoint.npz") as y:
            for key in ("u", "solver_dynamics_velocity", "solver_dynamics_tangential"):
                assert np.array_equal(x[key], y[key]), key
            assert np.any(x["solver_dynamics_tangential"])


def test_interrupted_and_killed_runs_resume_to_the_serial_run(tmp_path):
    """SIGTERM to the ranks, then SIGKILL to mpirun and the ranks, each followed by
    ``--resume`` on 2 ranks (and once serially from the same checkpoint): the serial
    history, removals and final state of the uninterrupted run."""
    # twice the small run's duration: history.csv is rewritten once a second, so the
    # signal must find the run with many steps left even when the rows appear late
    more = {
        "output_interval = 2.0e-7": "output_interval = 5.0e-8",
        "duration = 2.0e-5": "duration = 1.2e-5",
    }
    case = small_case(tmp_path, **more)
    serial = tmp_path / "serial"
    p = pldem_run(1, str(case), "-o", str(serial))
    assert p.returncode == 0, p.stderr
    total = _rows(serial / "history.csv")
    assert total == 328  # a row every step (and the start)
    out = tmp_path / "mpi"
    _stop_after(case, out, 30, signal.SIGTERM, resume=False)
    assert "interrupted by SIGTERM" in (out / "run.log").read_text()
    assert 30 <= _rows(out / "history.csv") < total
    _stop_after(case, out, 80, signal.SIGKILL, resume=True)
    assert 80 <= _rows(out / "history.csv") < total, "the kill should land mid-run"
    serially = tmp_path / "resumed_serially"
    shutil.copytree(out, serially, ignore=shutil.ignore_patterns(".*.tmp"))
    for directory, n in ((out, 2), (serially, 1)):
        p = pldem_run(n, "--resume", "-o", str(directory))
        assert p.returncode == 0, p.stdout + p.stderr
        assert_serial_history(serial, directory)
        assert_same_trajectory(serial, directory)


@pytest.mark.parametrize("explicit", [True, False])
def test_the_contact_search_is_refused_on_two_ranks_in_one_line(tmp_path, explicit):
    # the explicit run runs under mpirun now, but not with the contact search (serial only)
    case = small_case(tmp_path)
    text = case.read_text()
    if not explicit:  # the same plate, quasi-static
        text = text[: text.index("\n[dynamics]")] + text[text.index("\n[output]") :]
    case.write_text(text + "\n[contact]\nsearch = true\n")
    out = tmp_path / "out"
    p = pldem_run(2, str(case), "-o", str(out))
    assert p.returncode == 2, p.stdout + p.stderr
    errors = [line for line in p.stderr.splitlines() if line.startswith("pldem: error:")]
    assert len(errors) == 1 and "contact.search = true is serial only" in errors[0], p.stderr
    assert "Traceback" not in p.stderr
    assert not out.exists()  # nothing written
