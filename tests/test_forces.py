"""Prescribed forces: point loads, tractions and gravity; load control and passing the peak.

The physics checks: a traction is carried as the same stress, and the same
equilibrium as the displacement that gives its reaction; gravity's reaction is
the weight and the tip displacement the elastic solution rho g L^2 / (2 E); a
force-controlled notched strip switches to the control of its conjugate
displacement at the peak and follows the displacement-controlled curve; the
energy balance closes with forces doing work.
"""

from __future__ import annotations

import numpy as np
import pytest
from _builders import SOLID_3D

from pldem.case import build_setup, load_case
from pldem.loads import LoadControl
from pldem.stress import particle_stress

E = 2.0e4
HEAD = """
[material]
E = 2.0e4
tensile_strength = 5.0
[particles]
arrangement = "square"
spacing = 1.0
[geometry]
width = {width}
height = {height}
{cracks}
[potential]
n = 2
horizon = 5.0
"""
ROLLERS = """
[[supports]]
name = "bottom"
region = "bottom"
fixed = ["y"]
[[supports]]
name = "pin"
region = "bottom_left"
fixed = ["x", "y"]
"""
CLAMPED = """
[[supports]]
name = "bottom"
region = "bottom"
fixed = ["x", "y"]
"""


def case_text(
    body: str,
    width: float = 20.0,
    height: float = 40.0,
    steps: int = 2,
    fracture: bool = False,
    cracks: str = "",
    supports: str = ROLLERS,
    loading: str = "",
) -> str:
    """A plate case with ``supports`` and ``body`` (forces, more supports)."""
    return (
        HEAD.format(width=width, height=height, cracks=cracks)
        + supports
        + body
        + f"\n[loading]\nsteps = {steps}\n{loading}"
        + f"[fracture]\nenabled = {str(fracture).lower()}\n"
    )


def run(text: str, **kwargs):
    setup = build_setup(load_case(text))
    runner = setup.make_runner(**kwargs)
    history = runner.run(keep_states=True)
    assert not runner.stopped_reason, runner.stopped_reason
    return setup, runner, history


def section_stress(setup, state, y: float, width: float = 20.0) -> float:
    """sigma_yy (MPa) across the section at height ``y``: the row's resultant over the width.

    The row's particle stresses times their volumes over the spacing are the force
    the section carries (N); divided by the body's width x thickness, its mean stress.
    """
    sig = particle_stress(setup.model, state.response)
    p = setup.model.particles
    row = np.abs(p.positions[:, 1] - y) < 0.25
    force = float((sig[row, 1, 1] * p.volumes[row]).sum()) / p.spacing
    return force / (width * p.thickness)


TRACTION = 0.02  # MPa: a strain of 1e-6, linear elastic
PULL = f'[[forces]]\nname = "pull"\nregion = "top"\ntraction = {{ y = {TRACTION} }}\n'
TOP_DISPLACED = '[[supports]]\nname = "top"\nregion = "top"\ndisplacement = { y = 4.0e-5 }\n'


@pytest.fixture(scope="module")
def traction_plate():
    """The 20 x 40 mm plate on rollers pulled by a traction on its top face."""
    return run(case_text(PULL))


def test_traction_is_carried_as_the_same_stress(traction_plate):
    setup, runner, history = traction_plate
    last = history[-1]
    total = TRACTION * 20.0 * 1.0  # the face's width x thickness
    forces = setup.model.loads.terms[0].forces[:, 1]
    assert forces.sum() == pytest.approx(total, rel=1e-12)
    top = np.flatnonzero(forces)
    assert top.size == 21 and np.allclose(np.sort(forces[top])[2:], TRACTION)  # spacing x t
    assert np.sort(forces[top])[:2] == pytest.approx([TRACTION / 2] * 2)  # the corners half
    # the supports hold the applied force (the pin is also a bottom particle)
    assert last.reactions["bottom"][1] == pytest.approx(-total, rel=1e-8)
    assert last.reaction == pytest.approx(total, rel=1e-12)  # the applied load of the history
    # stress = traction across the plate: the section's resultant over its width
    assert section_stress(setup, runner.states[-1], 20.0) == pytest.approx(TRACTION, rel=1e-4)


def test_traction_equals_the_displacement_that_gives_its_reaction(traction_plate):
    """Linear elastic: prescribing the loaded face's mean displacement w reproduces the state."""
    setup, runner, history = traction_plate
    w = history[-1].displacement
    _, controlled, hist = run(case_text(PULL), load_factors=[0.5 * w, w], control=LoadControl())
    assert hist[-1].load_factor == pytest.approx(1.0, rel=1e-8)
    assert hist[-1].reaction == pytest.approx(history[-1].reaction, rel=1e-8)
    u, v = runner.states[-1].u, controlled.states[-1].u
    assert np.abs(v - u).max() <= 1e-8 * np.abs(u).max()
    # and the plate with its top face moved uniformly, scaled to the same reaction, has
    # the same stress inside and the same stiffness up to the loaded edge's boundary layer
    dsetup, drunner, dhist = run(case_text(TOP_DISPLACED))
    scale = history[-1].reaction / dhist[-1].reaction
    assert scale * section_stress(dsetup, drunner.states[-1], 20.0) == pytest.approx(
        TRACTION, rel=1e-4
    )
    assert w == pytest.approx(scale * dhist[-1].displacement, rel=5e-3)


def test_gravity_on_a_clamped_column():
    """Reaction = weight; tip displacement = rho g L^2 / (2 E) of the lattice's own modulus."""
    rho, g = 2.4e-9, 9810.0
    text = case_text(
        f'[[forces]]\nname = "weight"\ngravity = {{ y = {-g} }}\ndensity = {rho}\n',
        supports=CLAMPED,
    )
    setup, runner, history = run(text)
    weight = rho * g * setup.model.particles.volumes.sum()
    assert history[-1].reactions["bottom"][1] == pytest.approx(weight, rel=1e-9)
    assert abs(history[-1].reactions["bottom"][0]) <= 1e-12 * weight
    x, u = setup.model.particles.positions, runner.states[-1].u
    tip = float(u[np.abs(x[:, 1] - 40.0) < 0.25, 1].mean())
    L = 40.0
    # the lattice plate's modulus in uniaxial tension (its free sides are softer than the
    # bulk): the reaction per particle row of the uniaxial plate over its strain
    _, _, dhist = run(case_text(TOP_DISPLACED))
    E_plate = dhist[-1].reaction / 21.0 / (4.0e-5 / L)
    assert tip == pytest.approx(-rho * g * L**2 / (2.0 * E_plate), rel=0.02)
    assert tip == pytest.approx(-rho * g * L**2 / (2.0 * E), rel=0.1)  # the bulk modulus


@pytest.mark.parametrize("region", ["top_right", "top"])
def test_point_load_reaction_equals_load(region):
    text = case_text(
        f'[[forces]]\nname = "p"\nregion = "{region}"\nforce = {{ x = 0.3, y = 1.0 }}\n',
        supports=CLAMPED,
    )
    setup, runner, history = run(text)
    np.testing.assert_allclose(history[-1].reactions["bottom"], [-0.3, -1.0], rtol=1e-8)
    f = setup.model.loads.terms[0].forces
    loaded = np.flatnonzero(np.any(f != 0.0, axis=1))
    assert np.allclose(f[loaded], f[loaded[0]])  # shared equally
    assert history[-1].reaction == pytest.approx(np.hypot(0.3, 1.0), rel=1e-12)


def test_constant_force_held_while_a_displacement_is_applied():
    """Gravity held, top moved: the superposition of both (linear), ramp as declared."""
    weight = (
        '[[forces]]\nname = "weight"\ngravity = { y = -9810.0 }\ndensity = 2.4e-9\n'
        'scaling = "constant"\n'
    )
    both = run(case_text(TOP_DISPLACED + weight, steps=4))[2]
    moved = run(case_text(TOP_DISPLACED, steps=4))[2]
    held = TOP_DISPLACED.replace("displacement = { y = 4.0e-5 }", 'fixed = ["y"]')
    alone = run(case_text(held + weight.replace('scaling = "constant"\n', ""), steps=1))[2]
    for b, m in zip(both, moved):
        expected = m.reactions["top"][1] + alone[-1].reactions["top"][1]
        assert b.reactions["top"][1] == pytest.approx(expected, rel=1e-5)  # the law is not linear
    ramped = run(case_text(TOP_DISPLACED + weight + "ramp = 0.5\n", steps=4))[2]
    weight_top = alone[-1].reactions["top"][1]  # the top's share of the weight at full load
    for r, m, k in zip(ramped, moved, (0.5, 1.0, 1.0, 1.0)):
        expected = m.reactions["top"][1] + k * weight_top
        assert r.reactions["top"][1] == pytest.approx(expected, rel=1e-5)


def test_energy_balance_closes_with_forces(traction_plate):
    _, _, history = traction_plate
    for rec in history:  # linear elastic: the work of the traction is the stored energy
        assert rec.external_work == pytest.approx(rec.energy, rel=5e-4)


# -- passing the peak ---------------------------------------------------------------
CRACK = "[[geometry.cracks]]\nstart = [-1.0, 15.5]\nend = [5.0, 15.5]\n"
TOP_GUIDED = '[[supports]]\nname = "top"\nregion = "top"\nfixed = ["x"]\n'
STRIP_PULL = '[[forces]]\nname = "pull"\nregion = "top"\nforce = { y = 20.0 }\n'


def notched_strip(steps: int = 20) -> str:
    """A 10 x 30 mm strip, edge crack a = 5 mm, clamped below, pulled by a force on top."""
    return case_text(
        TOP_GUIDED + STRIP_PULL,
        width=10.0,
        height=30.0,
        steps=steps,
        fracture=True,
        cracks=CRACK,
        supports=CLAMPED,
        loading='mode = "event"\n',
    )


@pytest.fixture(scope="module")
def strip_runs():
    """The strip under force control (switching at the peak) and under displacement control."""
    text = notched_strip()
    setup, runner, history = run(text)
    w_end = history[-1].displacement
    # the same strip under control of w from the start: [loading.control] type = "load"
    controlled = text.replace("steps = 20\n", "steps = 40\n") + (
        f'[loading.control]\ntype = "load"\nopening = {w_end!r}\n'
    )
    reference = run(controlled)
    assert isinstance(reference[0].control, LoadControl)
    return (setup, runner, history), reference


def test_force_control_switches_at_the_peak(strip_runs):
    (_, runner, history), _ = strip_runs
    assert runner.switched is not None  # the record of the switch: load factor and reason
    lam, reason = runner.switched
    assert 0.3 < lam < 1.0 and reason
    load = np.array([h.reaction for h in history])
    w = np.array([h.displacement for h in history])
    assert np.all(np.diff(w) > 0)  # the conjugate displacement grows throughout
    peak = int(np.argmax(load))
    assert load[-1] < 0.2 * load[peak]  # past the peak, down the softening side
    # continuous across the switch: no jump of the load at the first controlled step
    first = next(k for k, h in enumerate(history) if h.load_factor == lam) + 1
    assert abs(load[first] - load[first - 1]) < 0.1 * load[peak]
    assert history[-1].broken_bonds > 0


def test_force_controlled_curve_matches_displacement_control_to_the_peak(strip_runs):
    (_, _, history), (_, _, reference) = strip_runs
    w_ref = np.array([0.0] + [h.displacement for h in reference])
    p_ref = np.array([0.0] + [h.reaction for h in reference])
    load = np.array([h.reaction for h in history])
    w = np.array([h.displacement for h in history])
    peak, peak_ref = int(np.argmax(load)), int(np.argmax(p_ref))
    assert load[peak] == pytest.approx(p_ref[peak_ref], rel=0.02)
    upto = w <= min(w[peak], w_ref[peak_ref])
    np.testing.assert_allclose(load[upto], np.interp(w[upto], w_ref, p_ref), rtol=0.02)


def test_energy_balance_closes_past_the_peak(strip_runs):
    (_, _, history), _ = strip_runs
    W = np.array([h.external_work for h in history])
    lost = np.array([h.energy + h.dissipated + h.released for h in history])
    assert history[-1].dissipated > 0
    assert np.max(np.abs(W - lost)) <= 1e-3 * W.max()


def test_shipped_remote_traction_case_passes_its_peak(tmp_path):
    """cases/plate_remote_traction.toml through the CLI, halved (20 x 40 mm: seconds)."""
    from pathlib import Path

    from pldem.cli import main
    from pldem.output import read_csv_columns

    case = Path(__file__).parent.parent / "cases" / "plate_remote_traction.toml"
    out = tmp_path / "out"
    half = [
        "geometry.width=20.0",
        "geometry.height=40.0",
        "geometry.cracks=[{start = [6.7, 20.5], end = [13.3, 20.5]}]",
    ]
    args = [a for kv in half for a in ("--set", kv)]
    assert main(["run", str(case), "-o", str(out), "-q", *args]) == 0
    log = (out / "run.log").read_text()
    assert "force control cannot pass the limit point" in log
    assert log.count("switching to control of the loaded particles' mean displacement") == 1
    h = read_csv_columns(out / "history.csv")
    load, w = np.asarray(h["reaction"]), np.asarray(h["displacement"])
    assert np.all(np.diff(w) > 0)
    peak = int(np.argmax(load))
    assert peak < load.size - 1 and load[-1] < load[peak]  # a record past the peak
    assert 2.0 * 20.0 < load[peak] < 5.0 * 20.0  # between 2 MPa and the strength, x 20 mm
    assert load[-1] < 0.01 * load[peak]  # cut through
    np.testing.assert_allclose(h["reaction_bottom_y"], -load, atol=1e-6 * load[peak])
    W = np.asarray(h["external_work"])
    lost = np.asarray(h["energy"]) + np.asarray(h["dissipated"]) + np.asarray(h["released"])
    assert np.max(np.abs(W - lost)) <= 1e-3 * W.max()


def test_tractions_on_3d_faces_resolve_to_traction_times_area():
    """A 6 x 10 x 4 mm box: a proportional pull on top, a constant pressure on the front."""
    text = (
        SOLID_3D
        + """lower = [0.0, 0.0, 0.0]
upper = [6.0, 10.0, 4.0]
[[supports]]
name = "bottom"
region = "bottom"
fixed = ["x", "y", "z"]
[[forces]]
name = "pull"
region = "top"
traction = { y = 0.01 }
[[forces]]
name = "side"
region = "front"
traction = { z = -0.002 }
scaling = "constant"
[loading]
steps = 2
[fracture]
enabled = false
"""
    )
    setup, _, history = run(text)
    totals = setup.model.loads.totals()
    np.testing.assert_allclose(totals["pull"], [0.0, 0.01 * 6 * 4, 0.0], atol=1e-15)
    np.testing.assert_allclose(totals["side"], [0.0, 0.0, -0.002 * 6 * 10], atol=1e-15)
    pull = setup.model.loads.terms[0].forces[:, 1]
    # interior, edge and corner particles of the face carry 1, 1/2 and 1/4 of spacing^2
    assert sorted(set(np.round(pull[pull > 0] / 0.01, 12))) == [0.25, 0.5, 1.0]
    np.testing.assert_allclose(history[-1].reactions["bottom"], [0.0, -0.24, 0.12], atol=1e-9)


def test_info_lists_the_forces_and_the_load(capsys):
    from pathlib import Path

    from pldem.cli import info

    case = Path(__file__).parent.parent / "cases" / "plate_remote_traction.toml"
    assert info.main([str(case)]) == 0
    out = capsys.readouterr().out
    assert "Forces" in out and "traction: y = 5" in out
    assert "P = 200 N at full load" in out  # 5 MPa x 40 mm x 1 mm


def test_a_run_interrupted_past_the_switch_resumes_to_the_same_history(tmp_path):
    """Checkpoints stop at the last target before the switch; a resume switches again."""
    from _runs import DETERMINISTIC_LINEAR

    from pldem.checkpoint import load_checkpoint
    from pldem.cli import run as run_cli

    text = notched_strip().replace(
        "[fracture]", f"[solver]\nlinear = {DETERMINISTIC_LINEAR}\n[fracture]"
    )
    case = tmp_path / "strip.toml"
    case.write_text(text)
    assert run_cli.main([str(case), "-o", str(tmp_path / "ref"), "-q"]) == 0

    def stop(rec, state):
        if rec.step == 20:  # past the switch (a dozen steps in)
            raise KeyboardInterrupt

    out = tmp_path / "out"
    assert run_cli.main([str(case), "-o", str(out), "-q"], step_hook=stop) == 130
    assert load_checkpoint(out / "checkpoint.npz").state.step < 13
    assert run_cli.main([str(case), "-o", str(out), "-q", "--resume"]) == 0
    for name in ("history.csv", "removals.csv", "result.pvd"):
        assert (out / name).read_text() == (tmp_path / "ref" / name).read_text(), name
