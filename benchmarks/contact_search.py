"""The contact search for new neighbours: cost of a build against one pair sweep.

Usage::

    python benchmarks/contact_search.py [--sizes 4e4,1.6e5] [--steps 1000,250] [--skin 0.5]

For a square 2D lattice of each size (spacing 1 mm, horizon 5 radii, the pairs of
:func:`pldem.bonds.find_pairs`):

* ``first build``: the list's first build (:meth:`pldem.contact_search.NeighbourList.build`:
  cKDTree on the current positions, the pairs within ``r_i + r_j + skin``, the
  sorted keys of the pair table, the filter against them), median of 5;
* ``rebuild``: a later build (the table's keys kept from the last build), median of 5;
* ``check``: the per-step test ``max |u - u_build|`` that decides whether a build is due;
* ``sweep``: one internal-force evaluation (:func:`pldem.assembly.pair_response` and
  :func:`~pldem.assembly.internal_force`), median of 5;
* ``rebuilds / 1000 steps``: an explicit run (:func:`pldem.dynamics.integrate`) of
  ``--steps`` steps (one count per size) at 0.8 of the stable step with the search
  on, the free body flying at 10 m/s and spinning with a rim speed of 10 m/s (every
  particle moves, by different amounts), and the largest travel in it;
* ``search per step / sweep``: the check plus the rebuilds' share per step
  (``check + rebuild x rebuilds / 1000``) over one pair sweep.

Prints one Markdown table; timings on a shared machine are noisy, read the ratios.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from pldem import build_model, initial_state
from pldem.assembly import internal_force, pair_response
from pldem.bonds import find_pairs
from pldem.contact_search import NeighbourList, SearchOptions
from pldem.dynamics import DynamicsOptions, integrate
from pldem.pair_laws import LennardJonesLaw
from pldem.particles import lattice_box

LAW = LennardJonesLaw(3e4, 2.0, 1e-3)
SPEED = 1e4  # mm/s: 10 m/s, flight and rim speed


def _median(f, repeat: int = 5) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def measure(n_target: float, steps: int, skin: float) -> dict[str, float]:
    """One row of the table for a square lattice of about ``n_target`` particles."""
    side = int(round(np.sqrt(n_target)))
    p = lattice_box("square", (0.0, 0.0), (side - 1.0, side - 1.0), 1.0)
    pairs = find_pairs(p, 5.0)
    model = build_model(p, pairs, LAW, [])
    st = initial_state(model)
    rng = np.random.default_rng(0)
    u = rng.normal(0.0, 1e-3, st.u.shape)
    first = _median(lambda: NeighbourList(SearchOptions(skin), pairs.count).build(model, u))
    search = NeighbourList(SearchOptions(skin), pairs.count)
    search.build(model, st.u)
    build = _median(lambda: search.build(model, u))
    check = _median(lambda: search.due(u))
    pair_response(model, u, st.intact)  # compile the kernels before timing

    def sweep() -> None:
        internal_force(model, pair_response(model, u, st.intact))

    t_sweep = _median(sweep)
    search = NeighbourList(SearchOptions(skin), pairs.count)
    arm = p.positions - p.positions.mean(axis=0)
    omega = SPEED / float(np.abs(arm).max())
    velocity = np.c_[SPEED - omega * arm[:, 1], omega * arm[:, 0]]
    opts = DynamicsOptions(record_every=steps)
    res = integrate(model, st, None, steps, options=opts, velocity=velocity, search=search)
    rebuilds = (search.builds - 1) * 1000.0 / steps
    return {
        "particles": p.count,
        "pairs": pairs.count,
        "first": first,
        "build": build,
        "check": check,
        "sweep": t_sweep,
        "ratio": build / t_sweep,
        "steps": steps,
        "rebuilds": rebuilds,
        "travel": float(np.sqrt(np.max(np.sum(res.state.u**2, axis=1)))),
        "per_step": (check + build * rebuilds / 1000.0) / t_sweep,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="4e4,1.6e5")
    ap.add_argument("--steps", default="1000,250", help="explicit steps per size")
    ap.add_argument("--skin", type=float, default=0.5, help="mm (spacing 1 mm)")
    a = ap.parse_args()
    print(
        "| particles | pairs | first build (ms) | rebuild (ms) | check (ms) | pair sweep (ms) "
        "| rebuild / sweep | steps run | rebuilds per 1000 steps | largest travel (mm) "
        "| search per step / sweep |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    sizes = a.sizes.split(",")
    steps = [int(k) for k in a.steps.split(",")]
    steps += [steps[-1]] * (len(sizes) - len(steps))
    for s, k in zip(sizes, steps):
        r = measure(float(s), k, a.skin)
        print(
            f"| {r['particles']} | {r['pairs']} | {1e3 * r['first']:.0f} | "
            f"{1e3 * r['build']:.0f} | {1e3 * r['check']:.2f} | {1e3 * r['sweep']:.1f} | "
            f"{r['ratio']:.1f} | {r['steps']} | {r['rebuilds']:.1f} | {r['travel']:.3f} | "
            f"{r['per_step']:.3f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
