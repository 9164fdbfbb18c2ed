"""Coulomb friction of rigid-body contacts in the explicit run (:mod:`pldem.friction`).

What is asserted: a 10 x 4 mm block pressed onto a held platen of friction 0.3 by its
top row, which also moves sideways, sticks while the platen's tangential force stays
below 0.3 x its normal force (the bottom row moves only by the tangential springs'
stretch), and slides once it would pass it, the force then at 0.3 x the normal
force; without friction only the row's bumps resist; the energy balance closes with
the friction's work booked as dissipated; ``friction = 0`` is today's model.
"""

from __future__ import annotations

import numpy as np
import pytest

from pldem.case import build_setup, parse_case

CASE = """
[material]
E = 2.0e4
tensile_strength = 50.0
[particles]
spacing = 1.0
[geometry]
width = 10.0
height = 4.0
[potential]
horizon = 5.0
[[supports]]
name = "top"
region = "top"
displacement = { x = SIDEWAYS, y = -0.002 }
[[rigid_bodies]]
name = "base"
point = [5.0, -0.5]
normal = [0.0, 1.0]
width = 30.0
friction = MU
[loading]
loaded_set = "top"
[dynamics]
density = 2.4e-9
duration = 2e-4             # s: about 60 wave transits of the block, quasi-static
viscous_damping = 2e5       # 1/s
"""
MU = 0.3


def run(sideways: float, mu: float):
    text = CASE.replace("SIDEWAYS", repr(sideways)).replace("MU", repr(mu))
    setup = build_setup(parse_case(text))
    runner = setup.make_runner()
    records = runner.run()
    x = setup.model.particles.positions
    bottom = np.flatnonzero(np.abs(x[:, 1]) < 1e-9)  # the body's bottom row (11)
    assert bottom.size == 11
    slid = float(runner.state.u[bottom, 0].mean())
    ratios = np.array([abs(r.reactions["base"][0] / r.reactions["base"][1]) for r in records])
    return setup, records, ratios, slid


def test_a_block_sticks_below_mu_times_the_normal_force():
    """Moved sideways by 0.5 um while pressed by 2 um, the block sticks: the platen's
    tangential force stays below mu N (measured: at most 0.169 N per N in the first
    transits, 0.137 at the end), and the bottom row moves only by the springs' stretch
    ``F_t / (11 K0)`` (measured: 0.1 % apart), not by sliding."""
    setup, records, ratios, slid = run(5e-4, MU)
    assert ratios.max() < 0.7 * MU
    force = records[-1].reactions["base"][0]
    stretch = -force / (11 * setup.model.law.K0)
    print(ratios.max(), ratios[-1], slid, stretch)
    assert slid == pytest.approx(stretch, rel=0.01)


def test_a_block_slides_at_mu_times_the_normal_force():
    """Moved sideways by 5 um it slides: the tangential force reaches mu N and stays
    there (measured: at most 0.29997 N per N, 0.2953 at the end: the sliding row's
    inertia and damping), and the bottom row slides by 87 % of the top's motion, ten
    times the largest elastic stretch ``mu N / (11 K0)``; the energy balance closes to
    3e-8 with the friction's work in ``dissipated``."""
    setup, records, ratios, slid = run(5e-3, MU)
    print(ratios.max(), ratios[-1], slid)
    assert ratios.max() == pytest.approx(MU, rel=1e-3) and ratios.max() <= MU * (1 + 1e-9)
    assert ratios[-1] == pytest.approx(MU, rel=0.03)
    normal = records[-1].reactions["base"][1]
    assert slid > 10 * MU * normal / (11 * setup.model.law.K0)
    last = records[-1]
    assert last.dissipated > 0.3 * last.external_work  # the slip took a third of the work
    balance = last.energy + last.kinetic_energy + last.dissipated + last.damped
    assert balance == pytest.approx(last.external_work, rel=1e-5)
    _, _, smooth, slid_free = run(5e-3, 0.0)
    print(smooth.max(), slid_free)
    assert smooth.max() < 0.05 * MU  # the row's bumps only (measured 0.005 N per N)
    assert slid_free > slid


def test_no_friction_is_no_friction_model():
    """``friction = 0`` (the default) leaves the model without friction: today's run."""
    text = CASE.replace("SIDEWAYS", "1e-4")
    assert build_setup(parse_case(text.replace("MU", "0.0"))).model.friction is None
    setup = build_setup(parse_case(text.replace("MU", repr(MU))))
    fr = setup.model.friction
    assert fr is not None and fr.pairs.size > 0
    assert np.all(fr.mu == MU) and np.all(fr.stiffness == setup.model.law.K0)
    runner = setup.make_runner()
    runner.run()
    snap = runner.snapshot()
    assert snap["dynamics_tangential"].shape == (fr.pairs.size, 2)


def test_an_interrupted_frictional_run_resumes_bit_identically(tmp_path):
    """The springs' history travels in the checkpoint: interrupted while the block slides
    (row 40 of 100) and resumed, history.csv is the uninterrupted run's."""
    from pldem.checkpoint import load_checkpoint
    from pldem.cli import run as run_cli

    case = tmp_path / "slide.toml"
    case.write_text(
        CASE.replace("SIDEWAYS", "5e-3").replace("MU", repr(MU)) + "[output]\nevery = 1000\n"
    )
    ref, out = tmp_path / "ref", tmp_path / "out"
    assert run_cli.main([str(case), "-o", str(ref), "-q"]) == 0
    every = build_setup(parse_case(case.read_text())).dynamics.record_every  # type: ignore[union-attr]

    def hook(rec, state):
        if rec.step == 40 * every:
            raise KeyboardInterrupt

    assert run_cli.main([str(case), "-o", str(out), "-q"], step_hook=hook) == 130
    ck = load_checkpoint(out / "checkpoint.npz")
    assert np.any(ck.solver["dynamics_tangential"])
    assert run_cli.main(["-o", str(out), "-q", "--resume"]) == 0
    assert (out / "history.csv").read_text() == (ref / "history.csv").read_text()


def test_in_3d_the_friction_force_is_mu_n_against_the_sliding_direction():
    """3D: a 4 x 4 x 3 mm block (simple cubic, 1 mm) pressed 2 um onto a platen of
    mu = 0.4 by its top face, which also moves by (4, 3) um in the plane: it slides, the
    platen's in-plane reaction reaches mu N (measured 0.39981 N per N), and the block's
    drag on the platen (minus its reaction) points along the top's motion (to 0.01
    degrees)."""
    from _builders import SOLID_3D

    text = (
        SOLID_3D.replace("tensile_strength = 5.0", "tensile_strength = 50.0")
        + """lower = [0.0, 0.0, 0.0]
upper = [4.0, 4.0, 3.0]
[potential]
horizon = 5.0
[[supports]]
name = "top"
region = "front"
displacement = { x = 0.004, y = 0.003, z = -0.002 }
[[rigid_bodies]]
name = "base"
point = [2.0, 2.0, -0.5]
normal = [0.0, 0.0, 1.0]
width = 10.0
friction = 0.4
[loading]
loaded_set = "top"
[dynamics]
density = 2.4e-9
duration = 2e-4
viscous_damping = 2e5
"""
    )
    records = build_setup(parse_case(text)).make_runner().run()
    base = np.array([r.reactions["base"] for r in records])
    ratio = np.hypot(base[:, 0], base[:, 1]) / np.abs(base[:, 2])
    print(ratio.max(), ratio[-1])
    assert ratio.max() == pytest.approx(0.4, rel=1e-3) and ratio.max() <= 0.4 * (1 + 1e-9)
    angle = np.degrees(np.arctan2(-base[-1, 1], -base[-1, 0]))
    assert angle == pytest.approx(np.degrees(np.arctan2(3.0, 4.0)), abs=0.01)
