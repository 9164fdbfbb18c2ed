"""Dynamics as a run (``[dynamics]``): the explicit run of a case through ``pldem run``.

The explicit run reuses the session's outputs, checkpoints and resume; these tests check
it against the quasi-static run of the same case, its energy balance, a bit-identical
resume, the validation of its keys and the shipped dynamic case.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from pldem.case import build_setup, load_case
from pldem.checkpoint import load_checkpoint
from pldem.cli import run as run_cli
from pldem.dynamic_run import DynamicRunner
from pldem.output import read_csv_columns, read_pvd, vtu_name
from pldem.overrides import toml_value

ROOT = Path(__file__).resolve().parents[1]

# A notched strip, 10 x 20 mm, 231 particles: a quasi-static peak at ~24 N, 0.0038 mm.
STRIP = """
[case]
title = "notched strip"
[material]
E = 2.0e4
tensile_strength = 5.0
thickness = 1.0
[particles]
arrangement = "square"
spacing = 1.0
[geometry]
width = 10.0
height = 20.0
[[geometry.cracks]]
start = [-1.0, 10.5]
end = [3.0, 10.5]
[potential]
n = 2
horizon = 3.0
[[supports]]
name = "bottom"
region = "bottom"
fixed = ["x", "y"]
[[supports]]
name = "top"
region = "top"
fixed = ["x"]
displacement = { y = 0.01 }
[loading]
steps = 50
[fracture]
enabled = true
"""


def strip(**dynamics) -> str:
    """The strip's case text, with a ``[dynamics]`` table of ``dynamics`` if any given."""
    if not dynamics:
        return STRIP
    keys = {"density": 2.4e-9, **dynamics}
    return STRIP + "[dynamics]\n" + "".join(f"{k} = {toml_value(v)}\n" for k, v in keys.items())


def history(runner) -> dict[str, np.ndarray]:
    rows = [runner.record(runner.state, 0, 0, 0, 0).row()] + [r.row() for r in runner.run()]
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


@pytest.fixture(scope="module")
def curves():
    """(quasi-static history, slow damped dynamic history) of the strip."""
    qs = history(build_setup(load_case(strip())).make_runner())
    runner = build_setup(
        load_case(strip(duration=2e-3, viscous_damping=5e4, output_interval=2e-5))
    ).make_runner()
    assert isinstance(runner, DynamicRunner)
    return qs, history(runner)


def test_slow_damped_dynamics_gives_the_quasi_static_curve_up_to_the_peak(curves):
    """Reaction at matching displacements within 2 % from 10 % of the peak displacement to
    the peak (measured: 1.3 %, largest at the start, where the loaded edge is set moving at
    once), and the same peak within 2 % (measured 0.09 %).  Duration 2 ms: ~290 wave
    transits of the strip; c = 5e4 1/s is about 5 % of critical for its first mode
    (omega_1 = pi sqrt(E / rho) / H = 4.5e5 1/s)."""
    qs, dyn = curves
    k = int(np.argmax(qs["reaction"]))
    u_peak, f_peak = qs["displacement"][k], qs["reaction"][k]
    assert qs["broken_bonds"][k] == 0 < qs["broken_bonds"][-1]  # a brittle peak
    u, f = dyn["displacement"], dyn["reaction"]
    upto = (u >= 0.1 * u_peak) & (u <= u_peak)
    assert np.count_nonzero(upto) > 20
    f_qs = np.interp(u[upto], qs["displacement"], qs["reaction"])
    err = np.max(np.abs(f[upto] - f_qs) / f_qs)
    assert err < 0.02, err
    assert abs(f.max() - f_peak) / f_peak < 0.02
    assert dyn["broken_bonds"][-1] > 0  # and it breaks too
    assert dyn["time"][-1] == pytest.approx(2e-3) and np.all(np.diff(dyn["time"]) > 0)


def test_energy_balance_of_the_dynamic_run(curves):
    """external_work = energy + kinetic_energy + dissipated + damped: to 1e-6 of the
    external work at the peak before any bond breaks (measured 5e-8: the Verlet step's
    O(dt^2) error, mostly from the start, where the loaded edge is set moving at once) and
    to 3 % of it after the strip is torn (O(dt) at each removal; measured 1.4 %)."""
    _, dyn = curves
    balance = dyn["energy"] + dyn["kinetic_energy"] + dyn["dissipated"] + dyn["damped"]
    work = dyn["external_work"]
    intact = (dyn["broken_bonds"] == 0) & (work > 0)
    assert np.count_nonzero(intact) > 10
    scale = work[intact].max()
    assert np.max(np.abs(balance - work)[intact]) < 1e-6 * scale
    assert abs(balance[-1] - work[-1]) / work[-1] < 0.03
    assert dyn["kinetic_energy"].max() > 0 and dyn["damped"][-1] > 0
    assert dyn["dissipated"][-1] > 0


# -- pldem run: outputs, resume, validation -------------------------------------------
FAST = {"duration": 2e-4, "viscous_damping": 5e4, "output_interval": 1e-5}
"""The strip pulled in 0.2 ms (about 30 wave transits): it tears within 20 rows."""


def write_strip(directory: Path, **dynamics) -> Path:
    path = directory / "strip.toml"
    path.write_text(strip(**dynamics), encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def fast_reference(tmp_path_factory):
    """The uninterrupted explicit run of the fast strip through ``pldem run``."""
    base = tmp_path_factory.mktemp("dynamic")
    case = write_strip(base, **FAST)
    out = base / "ref"
    assert run_cli.main([str(case), "-o", str(out), "-q"]) == 0
    return case, out


def test_pldem_run_writes_the_dynamic_history_and_series(fast_reference):
    """history.csv has time and kinetic_energy; a VTU per row; history.json says what they are."""
    _, out = fast_reference
    cols = read_csv_columns(out / "history.csv")
    setup = build_setup(load_case(out / "case.toml"))
    plan = setup.dynamics
    assert plan is not None
    rows = plan.record_steps.size + 1
    assert cols["step"].size == rows and cols["step"][-1] == plan.n_steps
    np.testing.assert_allclose(cols["time"], cols["step"] * plan.dt, rtol=1e-12)
    np.testing.assert_allclose(cols["load_factor"], cols["time"] / 2e-4, rtol=1e-9)
    assert cols["kinetic_energy"][0] == 0 and cols["kinetic_energy"].max() > 0
    assert cols["broken_bonds"][-1] > 0 and np.all(cols["newton_iterations"] == 0)
    assert np.all(cols["released"] == 0)
    pvd = read_pvd(out / "result.pvd")  # (load factor, file) per row: output.every = 1 row
    assert [f for _, f in pvd] == [vtu_name(int(s)) for s in cols["step"]]
    np.testing.assert_allclose([t for t, _ in pvd], cols["load_factor"])
    meanings = (out / "history.json").read_text()
    assert "kinetic energy of the free particles" in meanings and "undocumented" not in meanings
    removals = read_csv_columns(out / "removals.csv")
    assert removals["step"].size == cols["broken_bonds"][-1]
    assert "explicit dynamics: time step" in (out / "run.log").read_text()


@pytest.mark.parametrize("stops", [(5,), (2, 11)])
def test_interrupted_dynamic_run_resumes_bit_identically(fast_reference, tmp_path, stops):
    """Interrupt at the ``stops``-th rows (through the session's step hook), resume to the end:
    history.csv, removals.csv, result.pvd and every VTU are those of the uninterrupted run."""
    case, ref = fast_reference
    every = build_setup(load_case(case)).dynamics.record_every  # type: ignore[union-attr]
    out = tmp_path / "out"

    def interrupt_at(row: int):
        def hook(rec, state):
            if rec.step == row * every:
                raise KeyboardInterrupt

        return hook

    assert run_cli.main([str(case), "-o", str(out), "-q"], step_hook=interrupt_at(stops[0])) == 130
    ck = load_checkpoint(out / "checkpoint.npz")
    assert ck.status == "interrupted" and ck.state.step == stops[0] * every
    assert "dynamics_velocity" in ck.solver and np.any(ck.solver["dynamics_velocity"])
    for row in stops[1:]:
        args = ["-o", str(out), "-q", "--resume"]
        assert run_cli.main(args, step_hook=interrupt_at(row)) == 130
    assert run_cli.main(["-o", str(out), "-q", "--resume"]) == 0
    for name in ("history.csv", "removals.csv", "result.pvd"):
        assert (out / name).read_text() == (ref / name).read_text(), name
    vtus = sorted(p.name for p in (ref / "vtu").iterdir())
    assert vtus == sorted(p.name for p in (out / "vtu").iterdir())
    for name in vtus:
        assert (out / "vtu" / name).read_bytes() == (ref / "vtu" / name).read_bytes(), name


def test_resume_refuses_changed_dynamics(fast_reference, tmp_path, capsys):
    case, _ = fast_reference
    out = tmp_path / "out"

    def hook(rec, state):
        if rec.step > 0:
            raise KeyboardInterrupt

    assert run_cli.main([str(case), "-o", str(out), "-q"], step_hook=hook) == 130
    capsys.readouterr()
    args = ["-o", str(out), "-q", "--resume", "--set", "dynamics.viscous_damping=1e5"]
    assert run_cli.main(args) == 2
    assert "dynamics.viscous_damping" in capsys.readouterr().err


@pytest.mark.parametrize(
    "key, value, message",
    [
        ("densty", "1.0", "unknown key 'dynamics.densty'"),
        ("local_damping", "1.5", "dynamics.local_damping = 1.5: must be < 1"),
        ("viscous_damping", "-1.0", "dynamics.viscous_damping = -1.0: must be >= 0"),
        ("duration", '"long"', "dynamics.duration = 'long'"),
        ("safety", "0.0", "dynamics.safety = 0.0"),
        ("velocity", "0.0", "dynamics.velocity = 0.0"),
        ("time_step", "2e-6", "dynamics.time_step = 2e-06: above the stable step 2.449e-07 s"),
    ],
)
def test_bad_dynamics_keys_are_one_line_and_exit_2(tmp_path, capsys, key, value, message):
    text = strip(**{k: v for k, v in FAST.items() if k != key})
    path = tmp_path / "bad.toml"
    path.write_text(text + f"{key} = {value}\n", encoding="utf-8")
    assert run_cli.main([str(path), "-o", str(tmp_path / "out"), "-q"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err, err
    assert not (tmp_path / "out").exists()


def test_dynamics_refuses_a_required_key_missing_and_opening_control(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text(STRIP + "[dynamics]\nduration = 1e-4\n", encoding="utf-8")
    assert run_cli.main([str(path), "-o", str(tmp_path / "out"), "-q"]) == 2
    assert "dynamics.density" in capsys.readouterr().err
    control = (
        '[loading.control]\ntype = "opening"\na = [5.0, 9.0]\nb = [5.0, 12.0]\n'
        "direction = [0.0, 1.0]\nopening = 0.01\n"
    )
    path.write_text(strip(**FAST).replace("[fracture]", control + "[fracture]"), encoding="utf-8")
    assert run_cli.main([str(path), "-o", str(tmp_path / "out"), "-q"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "remove loading.control" in err, err
    assert "loading.control.type = 'opening'" in err
    assert not (tmp_path / "out").exists()


# -- prescribed forces ---------------------------------------------------------------
def test_prescribed_forces_drive_a_dynamic_run_with_their_work_in_the_balance():
    """A traction on the top of the strip (no moving support): the forces' work is the
    external work, and under slow damped loading the end state is the static one
    (reaction of the fixed bottom = -applied load, to 1 %)."""
    text = STRIP.replace("displacement = { y = 0.01 }\n", "").replace(
        "[loading]", '[[forces]]\nname = "pull"\nregion = "top"\ntraction = { y = 1.0 }\n[loading]'
    )
    text += "[dynamics]\ndensity = 2.4e-9\nduration = 1e-3\nviscous_damping = 5e4\n"
    setup = build_setup(load_case(text))
    runner = setup.make_runner()
    recs = runner.run()
    last = recs[-1]
    load = 1.0 * 10.0 * 1.0  # traction x width x thickness (N) at load factor 1
    assert last.reaction == pytest.approx(load, rel=1e-9)  # the applied load under load control
    bottom = last.reactions["bottom"][1]
    assert bottom == pytest.approx(-load, rel=0.01)
    balance = last.energy + last.kinetic_energy + last.dissipated + last.damped
    assert last.broken_bonds == 0
    assert balance == pytest.approx(last.external_work, rel=1e-6)
    assert last.external_work > 0


# -- the shipped case ---------------------------------------------------------------
def test_shipped_dynamic_notched_plate_branches(tmp_path):
    """cases/dynamic_notched_plate.toml as shipped (3321 particles, ~330 steps): the crack
    from the notch branches: broken bonds past the middle of the ligament both well above
    and well below the notch plane, and the energy balance holds to 3 % (measured 1.4 % at
    safety 0.3; 2.7 % at 0.5: O(dt))."""
    case = ROOT / "cases" / "dynamic_notched_plate.toml"
    out = tmp_path / "out"
    assert run_cli.main([str(case), "-o", str(out), "-q"]) == 0
    cols = read_csv_columns(out / "history.csv")
    assert cols["kinetic_energy"].max() > 0
    work = cols["external_work"][-1]
    balance = (cols["energy"] + cols["kinetic_energy"] + cols["dissipated"] + cols["damped"])[-1]
    assert abs(balance - work) < 0.03 * work
    setup = build_setup(load_case(case))
    removed = read_csv_columns(out / "removals.csv")
    x = setup.model.particles.positions
    i, j = removed["i"].astype(int), removed["j"].astype(int)
    mid = 0.5 * (x[i] + x[j])
    ahead = mid[:, 0] > 25.0  # the notch tip is at x = 10, the plate 40 wide
    y = mid[ahead, 1]
    assert np.any(y > 10.25 + 4.0) and np.any(y < 10.25 - 4.0)
    assert np.any(np.abs(mid[:, 1] - 10.25) < 1.0)  # and the crack leaves the notch tip


def test_pldem_info_shows_the_explicit_run(capsys):
    from pldem.cli import info as info_cli

    case = ROOT / "cases" / "dynamic_notched_plate.toml"
    assert info_cli.main([str(case)]) == 0
    text = capsys.readouterr().out
    plan = build_setup(load_case(case)).dynamics
    assert plan is not None
    assert f"{plan.n_steps} steps of {plan.dt:.4g} s to 2e-05 s" in text
    assert "VTU every 5 row(s)" in text


# -- inertia ---------------------------------------------------------------------------
def test_a_suddenly_moved_edge_sends_the_1d_wave_of_the_strip():
    """A 10 x 60 mm strip (671 particles, no notch, no damping) whose top starts at
    v = 100 mm/s: the top reaction is the impedance force rho c v A of the bar (measured
    +2.9 % at half a transit), nothing reaches the fixed bottom before the wave (below 1 %
    up to 0.8 transits), the front arrives after one transit H / c (half the force at
    1.002 H / c) and the fixed end doubles it (2.03 at 1.5 transits); c = sqrt(E / rho)
    with the strip's own quasi-static modulus (21570 MPa)."""
    text = (
        STRIP.replace("height = 20.0", "height = 60.0")
        .replace("[[geometry.cracks]]\nstart = [-1.0, 10.5]\nend = [3.0, 10.5]\n", "")
        .replace("enabled = true", "enabled = false")
    )
    height, width, v, rho = 60.0, 10.0, 100.0, 2.4e-9
    static = build_setup(load_case(text)).make_runner(np.array([0.01])).run()[-1]
    modulus = static.reaction / (static.displacement / height) / width
    c = math.sqrt(modulus / rho)
    transit = height / c
    force = rho * c * v * width  # thickness 1 mm
    dyn = f"[dynamics]\ndensity = {rho}\nduration = {2 * transit}\nvelocity = {v}\n"
    dyn += f"output_interval = {transit / 100}\n"
    recs = build_setup(load_case(text + dyn)).make_runner().run()
    t = np.array([r.time for r in recs]) / transit
    top = np.array([r.reaction for r in recs]) / force
    bottom = -np.array([r.reactions["bottom"][1] for r in recs]) / force
    assert np.interp(0.5, t, top) == pytest.approx(1.0, abs=0.05)
    assert np.max(np.abs(bottom[t <= 0.8])) < 0.01
    arrival = t[np.argmax(bottom > 0.5)]
    assert arrival == pytest.approx(1.0, abs=0.05)
    assert np.interp(1.5, t, bottom) == pytest.approx(2.0, abs=0.1)
