"""The many-body term of Eq. 8: what it costs per load step, and the two ways to solve it.

Usage::

    python benchmarks/many_body.py [--sizes 4e4,1.6e5] [--poisson 0.18]

For the paper's cracked plate (square lattice) at each size, side by side in one run:

* one elastic load step from rest to half the load of the first break (fracture off)
  with the pair potential alone and with the term (``nu`` = ``--poisson``), CHOLMOD:
  wall time, Newton iterations, linear solves and the flexible-CG iterations of the
  matrix-free term;
* the tangent with the term assembled (``K_pair + G^T D G``, the wider pattern of the
  neighbours of a neighbour): its entries against the pair pattern's, and the
  CHOLMOD analysis + factorisation time and factor entries of both, next to the
  matrix-free solve of the same system (flexible CG on the pair factor) to 1e-10.

Prints Markdown tables with the ratios; timings on a shared machine are noisy, so
read the ratios of one run.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _plates import cracked_plate, plate_spacing_for  # noqa: E402

from pldem.assembly import (  # noqa: E402
    TangentPattern,
    internal_force,
    many_body_matrix,
    pair_response,
)
from pldem.linear_system import SerialSystem  # noqa: E402
from pldem.loading import FractureOptions, LoadHistoryRunner  # noqa: E402


def first_break(model, probe: float = 1e-3) -> float:
    """Load factor at which the first bond reaches ``s_d``, linearly from a small probe."""
    runner = LoadHistoryRunner(
        model, [probe], linear_solver="cholmod", fracture=FractureOptions(enabled=False)
    )
    runner.run()
    state, c = runner.state, model.constants
    resp = pair_response(model, state.u, state.intact)
    q = np.max(np.where(state.intact, (resp.s - c.R) / (c.s_d - c.R), -np.inf))
    return probe / float(q)


def step(model, target: float) -> dict:
    runner = LoadHistoryRunner(
        model, [target], linear_solver="cholmod", fracture=FractureOptions(enabled=False)
    )
    t0 = time.perf_counter()
    records = runner.run()
    wall = time.perf_counter() - t0
    assert not runner.stopped_reason, runner.stopped_reason
    stats = runner.equilibrium.linear_solver.stats
    return {
        "wall": wall,
        "newton": records[-1].newton_iterations,
        "solves": stats.get("solves", 0),
        "mb_cg": stats.get("many_body_cg", 0),
        "reaction": records[-1].reaction,
        "state": runner.state,
    }


def solve_compare(model, state) -> dict:
    """Assembled wider tangent vs the matrix-free term on one system at ``state``."""
    from sksparse import cholmod

    resp = pair_response(model, state.u, state.intact)
    pat = TangentPattern(model)
    A_pair = pat.assemble_response(resp)
    A_full = (A_pair + many_body_matrix(model, resp)).tocsc()
    A_full.sort_indices()
    rhs = -internal_force(model, resp)[model.layout.free]
    rhs = rhs + 1e-3 * np.linalg.norm(rhs) * np.random.default_rng(0).normal(size=rhs.size)
    out = {"nnz_pair": A_pair.nnz, "nnz_full": A_full.nnz}
    for name, A in (("pair", A_pair), ("full", A_full)):
        t0 = time.perf_counter()
        f = cholmod.analyze(A, mode="supernodal", ordering_method="nesdis")
        t1 = time.perf_counter()
        f.cholesky_inplace(A)
        t2 = time.perf_counter()
        x = f(rhs)
        t3 = time.perf_counter()
        out[f"analyse_{name}"] = t1 - t0
        out[f"factor_{name}"] = t2 - t1
        out[f"solve_{name}"] = t3 - t2
        out[f"L_{name}"] = f.L().nnz
        if name == "full":
            x_ref = x
    system = SerialSystem(model, "cholmod", pattern=pat)
    system.begin(state.u, state.intact, state.active)
    system.assemble(resp, np.ones(rhs.size, dtype=bool))
    t0 = time.perf_counter()
    x = system.solve(rhs, 1e-10)
    out["matrix_free"] = time.perf_counter() - t0
    out["matrix_free_cg"] = system.linear_solver.stats.get("many_body_cg", 0)
    out["agree"] = float(np.linalg.norm(x - x_ref) / np.linalg.norm(x_ref))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="4e4", help="particle counts, comma separated")
    ap.add_argument("--poisson", type=float, default=0.18)
    ap.add_argument(
        "--fraction",
        type=float,
        default=0.5,
        help="the step's load as a fraction of the first break",
    )
    args = ap.parse_args(argv)
    rows, rows2 = [], []
    for size in (float(x) for x in args.sizes.split(",")):
        a = plate_spacing_for(size)
        plain = cracked_plate(a).model
        term = cracked_plate(a, args.poisson).model
        target = args.fraction * first_break(plain)
        r0 = step(plain, target)
        r1 = step(term, target)
        n = plain.particles.count
        rows.append(
            f"| {n:,} | {r0['wall']:.2f} s, {r0['newton']} it, {r0['solves']} solves "
            f"| {r1['wall']:.2f} s, {r1['newton']} it, {r1['solves']} solves, "
            f"{r1['mb_cg']} CG | {r1['wall'] / r0['wall']:.2f}x |"
        )
        c = solve_compare(term, r1["state"])
        rows2.append(
            f"| {n:,} | {c['nnz_pair']:,} / {c['nnz_full']:,} "
            f"({c['nnz_full'] / c['nnz_pair']:.1f}x) "
            f"| {c['L_pair']:,} / {c['L_full']:,} ({c['L_full'] / c['L_pair']:.1f}x) "
            f"| {c['analyse_full'] + c['factor_full'] + c['solve_full']:.2f} s "
            f"| {c['analyse_pair'] + c['factor_pair']:.2f} s + {c['matrix_free']:.2f} s "
            f"({c['matrix_free_cg']} CG) | {c['agree']:.1e} |"
        )
        print(rows[-1], rows2[-1], sep="\n", flush=True)
    print(
        f"\nOne load step from rest to {args.fraction:g} x the first break (fracture off), "
        f"CHOLMOD, nu = {args.poisson}:\n"
    )
    print("| particles | pairs only | with the many-body term | ratio |")
    print("|---|---|---|---|")
    print("\n".join(rows))
    print("\nOne linear system with the term, assembled vs matrix-free:\n")
    print(
        "| particles | tangent entries pair / full | factor entries pair / full "
        "| assembled: analyse + factor + solve | matrix-free: pair analyse + factor, then solve "
        "| relative difference |"
    )
    print("|---|---|---|---|---|---|")
    print("\n".join(rows2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
