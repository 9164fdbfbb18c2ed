"""Contact search for new neighbours (pldem.contact_search): pieces touch instead of passing.

Two 4 x 4 blocks (spacing 1 mm, radii 0.5 mm) start with their facing columns
3 mm apart, farther than the 2.5 mm horizon, so the reference pair table has no
pair between them.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from pldem import DirichletSet, build_model, initial_state
from pldem.bonds import CutCause, find_pairs
from pldem.contact_search import NeighbourList, SearchOptions, extend_model, near_pairs
from pldem.dynamic_run import DynamicRunner, DynamicRunOptions, plan_run
from pldem.dynamics import DynamicsOptions, integrate
from pldem.loading import LoadHistoryRunner
from pldem.pair_laws import LennardJonesLaw, contact_force
from pldem.particles import Particles

LAW = LennardJonesLaw(3e4, 2.0, 1e-3)
K = 4  # particles per block side
RHO = 2.4e-9


def two_blocks(facing: float = 3.0) -> Particles:
    g = np.arange(K, dtype=float)
    X, Y = np.meshgrid(g, g, indexing="ij")
    a = np.c_[X.ravel(), Y.ravel()]
    x = np.vstack([a, a + [K - 1 + facing, 0.0]])
    n = len(x)
    return Particles(x, np.full(n, 0.5), np.ones(n), "square", 1.0, 1.0)


def pushed_blocks(push: float):
    """The left block's left column moved by ``push`` (mm) at load factor 1, the right's fixed."""
    p = two_blocks()
    xs = p.positions[:, 0]
    sets = [
        DirichletSet("push", np.flatnonzero(xs == 0.0), (0, 1), (push, 0.0)),
        DirichletSet("fix", np.flatnonzero(xs == xs.max()), (0, 1), (0.0, 0.0)),
    ]
    return build_model(p, find_pairs(p, 5.0), LAW, sets)


def centres(model, u):
    x = model.particles.positions + u
    n = model.particles.count
    return x[: n // 2, 0].mean(), x[n // 2 :, 0].mean()


def contact_reaction(model, u, first):
    """x-force on the right block of the added pairs from Eqs. 9-10 computed directly."""
    x = model.particles.positions + u
    k = np.arange(first, model.pairs.count)
    d = x[model.pairs.j[k]] - x[model.pairs.i[k]]
    r = np.linalg.norm(d, axis=1)
    touch = model.particles.radii[model.pairs.i[k]] + model.particles.radii[model.pairs.j[k]]
    c = model.constants
    s_c = touch * LAW.critical_strain / (((2 * 2 + 1) / (2 + 1)) ** 0.5 - 1.0)  # Eq. 13 ratio
    assert np.allclose(c.contact_s[k], s_c, rtol=1e-14)
    F = contact_force(s_c + (r - touch), s_c, c.contact_c[k], LAW.contact_exponent)
    F = np.where(r < touch, F, 0.0)
    return float(np.sum(F * d[:, 0] / r)), int(np.count_nonzero(r < touch))


def test_the_blocks_start_beyond_the_horizon():
    model = pushed_blocks(1.0)
    n = model.particles.count
    assert not np.any((model.pairs.i < n // 2) & (model.pairs.j >= n // 2))


def test_near_pairs_and_every_build_equal_a_brute_force_search():
    rng = np.random.default_rng(3)
    n = 300
    X = rng.uniform(0.0, 12.0, (n, 2))
    radii = rng.uniform(0.2, 0.5, n)
    p = Particles(X, radii, np.ones(n), "custom", 0.7, 1.0)
    model = build_model(p, find_pairs(p, 2.0), LAW, [])
    search = NeighbourList(SearchOptions(0.3), model.pairs.count)
    u = np.zeros((n, 2))
    velocity = rng.normal(0.0, 0.02, (n, 2))
    for _ in range(60):
        if search.due(u):
            model = search.build(model, u)
            x = X + u
            dist = np.linalg.norm(x[:, None, :] - x[None, :, :], axis=2)
            ii, jj = np.nonzero(np.triu(dist <= radii[:, None] + radii[None, :] + 0.3, 1))
            assert np.array_equal(near_pairs(x, radii, 0.3), np.c_[ii, jj])
        # the list guarantee: every pair that touches now is in the table
        x = X + u
        dist = np.linalg.norm(x[:, None, :] - x[None, :, :], axis=2)
        ii, jj = np.nonzero(np.triu(dist < radii[:, None] + radii[None, :], 1))
        keys = set(zip(model.pairs.i.tolist(), model.pairs.j.tolist()))
        assert set(zip(ii.tolist(), jj.tolist())) <= keys
        u = u + velocity
    assert 1 < search.builds < 60  # the skin spares builds
    added = model.pairs.cut_by[search.base_pairs :]
    assert added.size and np.all(added == CutCause.CONTACT)
    assert not np.any(model.pairs.bonded[search.base_pairs :])


def test_extending_twice_equals_extending_once():
    model = pushed_blocks(1.0)
    n = model.particles.count
    a = np.array([[0, n - 1], [1, n - 2]])
    b = np.array([[2, n - 3]])
    once = extend_model(model, np.vstack([a, b]))
    twice = extend_model(extend_model(model, a), b)
    for f in once.constants.__dataclass_fields__:
        assert np.array_equal(getattr(once.constants, f), getattr(twice.constants, f))


def test_implicit_blocks_pass_through_without_search_and_touch_with_it():
    # without the search the pushed block passes through the fixed one (centres cross)
    off = LoadHistoryRunner(pushed_blocks(8.0), np.linspace(0, 1, 41)[1:], "cholmod", loaded="push")
    off.run()
    a, b = centres(off.model, off.state.u)
    assert a > b and off.model.pairs.count == pushed_blocks(8.0).pairs.count
    # with it: 2 mm of free travel, then 1.5 um pressed into the fixed block
    model = pushed_blocks(2.0015)
    run = LoadHistoryRunner(
        model, np.linspace(0, 1, 41)[1:], "cholmod", loaded="push", contact=SearchOptions(0.5)
    )
    records = run.run()
    assert not run.stopped_reason
    # the free travel takes one or two Newton iterations a step, the step that closes the
    # gap more (measured: 2, then 1 each, then 5)
    iterations = [r.newton_iterations for r in records]
    assert max(iterations[:-1]) <= 2 and iterations[-1] > 2
    assert records[-1].broken_bonds == 0  # the added pairs are no broken bonds
    a, b = centres(run.model, run.state.u)
    assert b - a > K - 0.01  # the centres stay a block width plus a spacing apart
    reaction = run.reactions(run.state)["fix"][0]
    direct, touching = contact_reaction(run.model, run.state.u, model.pairs.count)
    assert touching >= K  # the facing columns touch
    assert reaction == pytest.approx(direct, rel=1e-9)
    assert reaction < -10.0  # the fixed block is pushed in +x (reaction on it is -x)
    assert run.search is not None and run.search.builds <= 10  # 40 steps of 0.05 mm


def test_search_without_new_contacts_changes_nothing():
    targets = np.linspace(0, 1, 5)[1:]
    a = LoadHistoryRunner(pushed_blocks(0.5), targets, "cholmod", loaded="push")
    b = LoadHistoryRunner(
        pushed_blocks(0.5), targets, "cholmod", loaded="push", contact=SearchOptions(0.5)
    )
    ra, rb = a.run(), b.run()
    assert b.model.pairs.count == a.model.pairs.count
    assert np.array_equal(a.state.u, b.state.u) and [r.row() for r in ra] == [r.row() for r in rb]


def _free_block_flight(search: NeighbourList | None, steps: int, speed: float):
    """The left block thrown at ``speed`` (mm/s) against the right one, held at its right edge."""
    model = pushed_blocks(0.0)
    xs = model.particles.positions[:, 0]
    fixed = DirichletSet("fix", np.flatnonzero(xs == xs.max()), (0, 1), (0.0, 0.0))
    model = build_model(model.particles, model.pairs, LAW, [fixed])
    n = model.particles.count
    v0 = np.zeros((n, 2))
    v0[: n // 2, 0] = speed
    opts = DynamicsOptions(density=RHO, record_every=steps)
    res = integrate(
        model, initial_state(model), None, steps, options=opts, velocity=v0, search=search
    )
    return model, res


def test_explicit_block_passes_through_without_search_and_bounces_with_it():
    model, off = _free_block_flight(None, 6000, 1.2e4)  # no contact: the speed is free
    a, b = centres(model, off.state.u)
    assert a > b  # flew through
    search = NeighbourList(SearchOptions(0.5), model.pairs.count)
    model, on = _free_block_flight(search, 6000, 4e3)
    a, b = centres(model, on.state.u)
    assert b - a > K - 0.01
    n = model.particles.count
    assert on.velocity[: n // 2, 0].mean() < -0.8 * 4e3  # bounced back (measured: 95 %)
    assert on.model is not None and on.model.pairs.count > model.pairs.count
    assert search.builds <= 6000 * 4e3 * on.dt / 0.25 + 2  # one build per half-skin travelled


def test_explicit_quasi_static_push_matches_the_implicit_reaction():
    push = 2.0015
    model = pushed_blocks(push)
    implicit = LoadHistoryRunner(
        model, np.linspace(0, 1, 41)[1:], "cholmod", loaded="push", contact=SearchOptions(0.5)
    )
    implicit.run()
    ref = implicit.reactions(implicit.state)["fix"][0]
    # explicit: ramp to the same push in 8000 steps, hold 4000 with viscous damping
    search = NeighbourList(SearchOptions(0.5), model.pairs.count)
    n_ramp, n_hold = 8000, 4000
    res = integrate(model, initial_state(model), None, 1, options=DynamicsOptions(density=RHO))
    dt = res.dt
    T = n_ramp * dt
    res = integrate(
        model,
        initial_state(model),
        dt,
        n_ramp + n_hold,
        load=lambda t: min(t / T, 1.0),
        options=DynamicsOptions(density=RHO, viscous_damping=2e5, record_every=n_ramp + n_hold),
        search=search,
    )
    grown = res.model
    assert grown is not None
    f = res.state.internal_force
    fix = grown.constraints[1].indices
    explicit = float(f.reshape(-1, 2)[fix, 0].sum())
    assert explicit == pytest.approx(ref, rel=1e-6)  # measured: 9e-12


def _checkpointed(make, stop: int):
    """Run ``make()`` to the end, and to ``stop`` then resume a fresh one: the two histories."""
    full = make(None, None)
    rows = [r.row() for r, _ in full.steps()]
    first = make(None, None)
    it = first.steps()
    head = [next(it)[0].row() for _ in range(stop)]
    snap, st, rem = first.snapshot(), first.state.without_caches(), list(first.removals)
    assert snap["contact_pairs"].shape[0] > 0  # the checkpoint holds grown pairs
    second = make(st, rem)
    second.restore(snap)
    tail = [r.row() for r, _ in second.steps()]
    return full, second, rows, head + tail


def test_implicit_resume_is_bit_identical():
    def make(state, removals):
        return LoadHistoryRunner(
            pushed_blocks(2.0015), np.linspace(0, 1, 41)[1:], loaded="push",
            contact=SearchOptions(0.5), state=state, removals=removals,
        )  # fmt: skip

    full, second, rows, resumed = _checkpointed(make, 38)  # past the first contacts
    assert second.model.pairs.count == full.model.pairs.count > pushed_blocks(1.0).pairs.count
    assert rows == resumed
    assert np.array_equal(full.state.u, second.state.u)


def test_explicit_resume_is_bit_identical():
    model = pushed_blocks(2.0015)
    opts = DynamicRunOptions(
        density=RHO, duration=6e-4, viscous_damping=1e5, output_interval=3e-5
    )  # 20 records; the blocks touch in the last
    plan = plan_run(model, opts, 2.0015)

    def make(state, removals):
        return DynamicRunner(
            model, plan, state=state, removals=removals, contact=SearchOptions(0.5)
        )  # fmt: skip

    full, second, rows, resumed = _checkpointed(make, 17)  # new pairs listed by then
    assert not full.stopped_reason and len(rows) >= 20
    assert full.model.pairs.count > model.pairs.count
    assert full.search is not None and full.search.builds <= 12
    assert rows[-1]["reaction"] > 10.0  # the blocks press on each other at the end
    assert rows == resumed
    assert np.array_equal(full.state.u, second.state.u)


def test_mpirun_refuses_the_search():
    from pldem.session import RunError, _serial_only

    for dynamics in (None, object()):  # the implicit and the explicit run alike
        setup = SimpleNamespace(dynamics=dynamics, contact=SearchOptions(0.5))
        with pytest.raises(RunError, match="contact.search"):
            _serial_only(setup, True)  # type: ignore[arg-type]
        _serial_only(setup, False)  # type: ignore[arg-type]
    # the explicit run without the search runs under mpirun (tests/test_dynamic_mpi.py)
    _serial_only(SimpleNamespace(dynamics=object(), contact=None), True)  # type: ignore[arg-type]


BLOCKS_CASE = """
[case]
title = "Two blocks pushed together"

[material]
E = 2.0e4
tensile_strength = 5.0

[particles]
arrangement = "square"
spacing = 1.0

[[geometry.bodies]]
shape = "box"
lower = [0.0, 0.0]
upper = [3.0, 3.0]

[[geometry.bodies]]
shape = "box"
lower = [6.0, 0.0]
upper = [9.0, 3.0]

[[supports]]
name = "push"
region = { xmax = 0.0 }
fixed = ["y"]
displacement = { x = 2.003 }

[[supports]]
name = "fix"
region = { xmin = 9.0 }
fixed = ["x", "y"]

[loading]
steps = 40

[contact]
search = true
skin = 0.5
"""


def test_pldem_run_with_the_search_resumes_bit_for_bit(tmp_path, capsys):
    from pldem.checkpoint import load_checkpoint
    from pldem.cli import info as info_cli
    from pldem.cli import run as run_cli

    case = tmp_path / "blocks.toml"
    case.write_text(BLOCKS_CASE)
    assert info_cli.main([str(case)]) == 0
    assert "contact search" in capsys.readouterr().out  # pldem info says it is on
    ref, out = tmp_path / "ref", tmp_path / "out"
    assert run_cli.main([str(case), "-o", str(ref), "-q"]) == 0
    off = tmp_path / "off.toml"
    off.write_text(BLOCKS_CASE.replace("search = true", "search = false"))
    assert run_cli.main([str(off), "-o", str(tmp_path / "off"), "-q"]) == 0
    last = {
        name: (d / "history.csv").read_text().splitlines()[-1]
        for name, d in (("on", ref), ("off", tmp_path / "off"))
    }
    assert last["on"] != last["off"]  # the search changed the run: the blocks touch

    def stop_at(step):
        def hook(rec, state):
            if rec.step == step:
                raise KeyboardInterrupt

        return hook

    assert run_cli.main([str(case), "-o", str(out), "-q"], step_hook=stop_at(36)) == 130
    ck = load_checkpoint(out / "checkpoint.npz")
    assert ck.solver["contact_pairs"].shape[0] > 0  # new pairs listed before the contact
    assert run_cli.main([str(case), "-o", str(out), "-q", "--resume"]) == 0
    for name in ("history.csv", "removals.csv", "result.pvd"):
        assert (ref / name).read_text() == (out / name).read_text()
    vtus = sorted(p.name for p in (ref / "vtu").iterdir())
    assert vtus == sorted(p.name for p in (out / "vtu").iterdir())
    assert (ref / "vtu" / vtus[-1]).read_bytes() == (out / "vtu" / vtus[-1]).read_bytes()


def test_one_load_step_through_the_gap_is_solved_again_with_the_new_contacts(monkeypatch):
    import pldem.loading

    def run(steps):
        r = LoadHistoryRunner(
            pushed_blocks(2.0015), np.linspace(0, 1, steps + 1)[1:], "cholmod", loaded="push",
            contact=SearchOptions(0.5),
        )  # fmt: skip
        r.run()
        return r

    fine, one = run(40), run(1)
    # the single step first passes through (no pair between the blocks at the start), the
    # swept build finds the overlaps, and the re-solve ends where 40 small steps end
    assert not one.stopped_reason and one.search is not None and one.search.builds == 2
    ref = fine.reactions(fine.state)["fix"][0]
    assert one.reactions(one.state)["fix"][0] == pytest.approx(ref, rel=1e-9)
    monkeypatch.setattr(pldem.loading, "MAX_CONTACT_REDOS", 0)
    stopped = run(1)
    assert "new contacts after 0 re-solves" in stopped.stopped_reason


def test_path_stepping_with_the_search_is_refused_in_one_line(tmp_path, capsys):
    from pldem.cli import run as run_cli

    case = tmp_path / "path.toml"
    case.write_text(BLOCKS_CASE.replace("steps = 40", 'steps = 40\nmode = "path"'))
    assert run_cli.main([str(case), "-o", str(tmp_path / "out"), "-q"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "contact.search" in err[0] and "'path'" in err[0]


def test_a_load_step_that_carries_a_block_through_the_other_and_out_is_caught(monkeypatch):
    import pldem.loading
    from pldem.contact_search import approached

    # pushed 10 mm in one step the left block ends beyond the right one without overlap
    model = pushed_blocks(10.0)
    free = LoadHistoryRunner(model, [1.0], "cholmod", loaded="push")
    free.run()
    a, b = centres(model, free.state.u)
    assert a > b
    both = extend_model(model, near_pairs(model.particles.positions, model.particles.radii, 20.0))
    added = both.pairs.count - model.pairs.count
    u1 = free.state.u
    x1 = model.particles.positions + u1
    d = np.linalg.norm(
        x1[both.pairs.j[model.pairs.count :]] - x1[both.pairs.i[model.pairs.count :]], axis=1
    )
    assert added > 0 and np.all(d >= 1.0 - 1e-12)  # no pair overlaps at the end ...
    assert approached(both, np.zeros_like(u1), u1, model.pairs.count) > 0  # ... but they met
    monkeypatch.setattr(pldem.loading, "MAX_CONTACT_REDOS", 0)
    run = LoadHistoryRunner(model, [1.0], "cholmod", loaded="push", contact=SearchOptions(0.5))
    run.run()
    assert "new contacts after 0 re-solves" in run.stopped_reason


def test_a_new_pair_that_starts_closer_than_touching_pushes_nothing_at_rest():
    from pldem.assembly import pair_response

    # radii 0.6 at distance 1: overlapping by 0.2, but beyond the horizon of 1 mean radius
    x = np.array([[0.0, 0.0], [1.0, 0.0], [5.0, 0.0]])
    p = Particles(x, np.full(3, 0.6), np.ones(3), "custom", 1.0, 1.0)
    model = build_model(p, find_pairs(p, 1.0), LAW, [])
    assert model.pairs.count == 0
    search = NeighbourList(SearchOptions(0.1), 0)
    grown = search.build(model, np.zeros((3, 2)))
    assert grown.pairs.count == 1 and grown.constants.contact_gap[0] == 0.0
    u = np.zeros((3, 2))
    resp = pair_response(grown, u, np.zeros(1, dtype=bool))
    assert resp.F[0] == 0.0 and not resp.in_contact[0]
    u[1, 0] = -1e-6  # pushed closer: it repels with K0 at first
    resp = pair_response(grown, u, np.zeros(1, dtype=bool))
    assert resp.in_contact[0] and resp.F[0] == pytest.approx(-LAW.K0 * 1e-6, rel=1e-3)


def test_extending_a_model_with_the_many_body_term_books_its_energy_on_every_pair():
    from pldem.assembly import pair_response

    p = two_blocks()
    base = build_model(p, find_pairs(p, 5.0), LAW, [], volumetric_modulus=1e3)
    n = p.count
    grown = extend_model(base, np.array([[K * K - 1, K * K], [K * K - 2, K * K + 1]]))
    count = np.bincount(grown.pairs.i, minlength=n) + np.bincount(grown.pairs.j, minlength=n)
    assert grown.volumetric is not None and base.volumetric is not None
    assert np.array_equal(grown.volumetric.share, 1.0 / count)
    assert np.array_equal(grown.volumetric.stiffness, base.volumetric.stiffness)
    u = np.random.default_rng(1).normal(0.0, 1e-4, (n, 2))
    e_base = pair_response(base, u, base.pairs.bonded.copy()).energy.sum()
    e_grown = pair_response(grown, u, grown.pairs.bonded.copy()).energy.sum()
    assert e_grown == pytest.approx(e_base, rel=1e-12)  # the far pairs add no energy


def test_a_granular_model_s_new_pairs_touch_exactly_like_its_own():
    # 5e-10 mm beyond touching: within TOUCHING of r_i + r_j, beyond the horizon
    x = np.array([[0.0, 0.0], [1.0 + 5e-10, 0.0], [5.0, 0.0]])
    p = Particles(x, np.full(3, 0.5), np.ones(3), "custom", 1.0, 1.0)
    for closed in (False, True):
        model = build_model(p, find_pairs(p, 1.0), LAW, [], closed_at_touch=closed)
        assert model.pairs.count == 0
        grown = NeighbourList(SearchOptions(0.1), 0).build(model, np.zeros((3, 2)))
        assert grown.pairs.count == 1 and grown.closed_at_touch is closed
        direct = build_model(p, grown.pairs, LAW, [], closed_at_touch=closed)
        for f in direct.constants.__dataclass_fields__:
            assert np.array_equal(getattr(grown.constants, f), getattr(direct.constants, f)), f
        assert bool(grown.constants.contact_gap[0] == 0.0) is closed


def test_pairs_added_next_to_a_rigid_body_carry_no_friction_spring():
    from dataclasses import replace

    from pldem.friction import Friction

    model = pushed_blocks(1.0)
    bonded = np.flatnonzero(model.pairs.bonded)[:3]
    fr = Friction(bonded.astype(np.int64), np.full(3, 0.5), np.full(3, LAW.K0))
    model = replace(model, friction=fr)
    n = model.particles.count
    grown = extend_model(model, np.array([[0, n - 1], [1, n - 2]]))
    assert grown.pairs.count == model.pairs.count + 2
    assert grown.friction is fr  # the same springs, on the same (unmoved) pair indices
    assert np.all(fr.pairs < model.pairs.count)
