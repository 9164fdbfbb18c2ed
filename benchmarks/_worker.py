"""One benchmark size, run in its own process (so its peak RSS is its own).

    python benchmarks/_worker.py --kind plate --size 4e4 --out result.json
        [--solvers cholmod,amg,splu] [--peers lammps,dr] [--skip-peer NAME ...]

Writes a JSON dict of measurements; ``bench.py`` prints and collects them.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
import traceback
import warnings

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import _lammps  # noqa: E402
from _plates import box3d, cracked_plate, plate_spacing_for  # noqa: E402

from pldem import kernels  # noqa: E402
from pldem.assembly import TangentPattern, internal_force, pair_response  # noqa: E402
from pldem.equilibrium import EquilibriumSolver, NewtonOptions  # noqa: E402
from pldem.fracture import find_fragments  # noqa: E402
from pldem.loading import FractureOptions, LoadHistoryRunner  # noqa: E402
from pldem.state import initial_state  # noqa: E402

_PARTIAL: dict = {}
STEP = 0.01  # load-factor increment of the paper case (100 steps to 0.1 mm)
N_REMOVE = 20


def rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def stretch_q(model, state) -> float:
    """Max over intact bonds of ``(s - R)/(s_d - R)``: 0 unloaded, 1 at the peak force."""
    resp = state.response
    c = model.constants
    q = (resp.s - c.R) / (c.s_d - c.R)
    return float(np.max(np.where(state.intact, q, -np.inf)))


def residual_scale(model, state) -> tuple[float, float]:
    """(|r_free| , max(|f_c|, F_ref)) of a state (active free DOFs)."""
    lay = model.layout
    resp = pair_response(model, state.u, state.intact)
    f = internal_force(model, resp)
    act = np.repeat(state.active, model.dim)[lay.free]
    r = f[lay.free][act]
    return float(np.linalg.norm(r)), max(
        float(np.linalg.norm(f[lay.prescribed])), model.force_scale
    )


def best_of(fn, repeat: int) -> float:
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return min(ts)


def timed_solve(eq: EquilibriumSolver, state, lam: float, guess=None) -> dict:
    st0 = dict(eq.linear_solver.stats)
    t0 = time.perf_counter()
    rep = eq.solve(state, lam, guess)
    total = time.perf_counter() - t0
    st1 = eq.linear_solver.stats
    lin = (st1["factor_time"] - st0["factor_time"]) + (st1["solve_time"] - st0["solve_time"])
    return {
        "time": total,
        "linear_time": lin,
        "outside_time": total - lin,
        "iterations": rep.iterations,
        "converged": bool(rep.converged),
        "reason": rep.reason,
        "factorizations": int(st1["factorizations"] - st0["factorizations"]),
        "reused": int(st1.get("reused", 0) - st0.get("reused", 0)),
        "modifications": int(st1.get("modifications", 0) - st0.get("modifications", 0)),
        "linear_iterations": int(st1["iterations"] - st0["iterations"]),
        "shifts": rep.shifts,
        "clipped": rep.clipped,
        "_state": rep.state,
    }


def load_sequence(model, solver_spec, L2: float, pattern: TangentPattern) -> dict:
    """Mean time per load step of a fresh run in half steps up to ``L2`` (fracture off).

    The first step carries the symbolic analysis and first factorisation, so the
    mean is over the later ones: what a step costs once the run is going.
    """
    targets = np.arange(1, int(round(2 * L2 / STEP)) + 1) * (0.5 * STEP)
    eq = EquilibriumSolver(model, solver_spec, pattern=pattern)  # the model's, not the run's
    runner = LoadHistoryRunner(
        model, targets, equilibrium=eq, fracture=FractureOptions(enabled=False)
    )
    times, its = [], []
    st = eq.linear_solver.stats
    f0 = st.get("factorizations", 0)
    cg0 = st.get("iterations", 0)
    ft0 = st.get("factor_time", 0.0)
    t0 = time.perf_counter()
    for rec, _ in runner.steps():
        t1 = time.perf_counter()
        times.append(t1 - t0)
        its.append(rec.newton_iterations)
        if len(times) == 1:
            f0 = st.get("factorizations", 0)
            cg0 = st.get("iterations", 0)
            ft0 = st.get("factor_time", 0.0)
        t0 = t1
    later = times[1:]
    return {
        "step": 0.5 * STEP,
        "steps": len(times),
        "times": times,
        "newton_iterations": its,
        "mean_time_after_first": float(np.mean(later)) if later else float("nan"),
        "factorizations_after_first": int(st.get("factorizations", 0) - f0),
        # preconditioner applications (triangular solve pairs) of the reused-factor CG,
        # plus one solve per factorisation: the floor of a step that never refactorises
        "cg_iterations_after_first": int(st.get("iterations", 0) - cg0),
        # the factorisations as they run inside the steps (the components' figure is the
        # best of three back to back)
        "factor_time_after_first": float(st.get("factor_time", 0.0) - ft0),
        "stopped": runner.stopped_reason,
    }


def displacement_difference(model, x_other, state) -> float:
    """max |x_other - x_pldem| / max |u_pldem| over the free DOFs."""
    x = model.particles.positions + state.u
    free = model.layout.free[np.repeat(state.active, model.dim)[model.layout.free]]
    d = (x_other - x).reshape(-1)[free]
    return float(np.max(np.abs(d)) / np.max(np.abs(state.u.reshape(-1)[free])))


def run(args) -> dict:
    global STEP
    STEP = args.step
    out: dict = {"kind": args.kind, "target": args.size, "load_step": STEP}
    _PARTIAL["out"] = out
    warnings.simplefilter("ignore")
    if args.kind == "plate":
        built = cracked_plate(plate_spacing_for(args.size))
    else:
        built = box3d(int(round(args.size ** (1 / 3))))
    model = built.model
    out.update(
        name=built.name,
        particles=model.particles.count,
        dofs_free=int(model.layout.free.size),
        pairs=model.pairs.count,
        bonds=int(model.pairs.bonded.sum()),
        build_time=built.build_time,
    )
    t0 = time.perf_counter()
    pattern = TangentPattern(model)
    out["pattern_time"] = time.perf_counter() - t0
    out["tangent_nnz"] = pattern.nnz
    rtol = NewtonOptions().rtol
    out["rtol"] = rtol

    # -- find a load step below the first break ------------------------------------------
    solvers = [s for s in args.solvers.split(",") if s]
    # the first solver that runs drives the probe and the path (a skipped one must not)
    main = next((s for s in solvers if s not in args.skip_solver), solvers[0])

    def spec(name):
        """A solver name, with the AMG hierarchy kept across solves if asked."""
        if name == "amg" and args.amg_rebuild_every > 1:
            return ("amg", {"rebuild_every": args.amg_rebuild_every})
        return name

    eq = EquilibriumSolver(model, spec(main), pattern=pattern)
    state = initial_state(model)
    probe = 0.25 * STEP
    t0 = time.perf_counter()
    rep = eq.solve(state, probe)
    out["probe_time"] = time.perf_counter() - t0
    q = stretch_q(model, rep.state)
    lam_crit = probe / max(q, 1e-12)  # linear estimate of the first break
    L2 = max(STEP, STEP * np.floor(0.6 * lam_crit / STEP))
    L1 = L2 - STEP
    out.update(L1=L1, L2=L2, first_break_linear_estimate=lam_crit)
    # reach L1 as `pldem run` would, in half steps: the runner keeps the factor and the
    # load path, whose quadratic extrapolation is the start of the timed step
    path = [t for t in (L1 - STEP, L1 - 0.5 * STEP, L1) if t > 1e-12]
    runner = LoadHistoryRunner(model, path, equilibrium=eq, fracture=FractureOptions(enabled=False))
    t0 = time.perf_counter()
    runner.run()
    out["path_time"] = time.perf_counter() - t0
    if runner.stopped_reason:
        raise RuntimeError(f"solve to L1 failed: {runner.stopped_reason}")
    state1 = runner.state
    guess = runner.extrapolate(L2)
    out["start"] = "extrapolated" if guess is not None else "consistent predictor"
    out["q_L1"] = stretch_q(model, state1) if L1 > 0 else 0.0

    # -- one load step L1 -> L2, each linear solver -----------------------------------------
    def each_solver(start, label, guess=None):
        """Time the same solve from ``start`` at L2 with every linear solver."""
        results, main_state = {}, None
        for name in solvers:
            if name in args.skip_solver:
                results[name] = {"skipped": "est. > 10 min"}
                continue
            try:
                e = eq if name == main else EquilibriumSolver(model, spec(name), pattern=pattern)
                res = timed_solve(e, start, L2, guess)
                st = res.pop("_state")
                if name == main:
                    main_state = st
                results[name] = res
            except Exception as exc:  # noqa: BLE001
                results[name] = {"error": repr(exc)[:300]}
            print(f"[{built.name}] {label} {name}: {results[name]}", file=sys.stderr, flush=True)
        return results, main_state

    steps, state2 = each_solver(state1, "step", guess)
    out["step"] = steps
    if state2 is None or not steps[main].get("converged"):
        raise RuntimeError(f"load step with {main} did not converge: {steps[main]}")
    out["q_L2"] = stretch_q(model, state2)
    out["contacts_L2"] = int(state2.response.in_contact.sum())
    rn, scale2 = residual_scale(model, state2)
    out["residual_L2"] = rn / scale2
    if args.sequence:
        out["sequence"] = load_sequence(model, spec(main), L2, pattern)
        print(f"[{built.name}] sequence: {out['sequence']}", file=sys.stderr, flush=True)

    # -- components at the converged L2 state ------------------------------------------------
    u2, intact2 = state2.u, state2.intact
    comp = {}
    # what a Newton iteration does: evaluate the pairs, assemble the tangent values into
    # the solver's reused buffer, sum the forces
    comp["kernels"] = "numba" if kernels.ENABLED else "numpy"
    comp["pair_response"] = best_of(lambda: pair_response(model, u2, intact2, False), 3)
    resp = pair_response(model, u2, intact2, False)
    buffer = np.empty(pattern.nnz)
    comp["assemble"] = best_of(lambda: pattern.assemble_response(resp, None, buffer), 3)
    comp["internal_force"] = best_of(lambda: internal_force(model, resp), 3)
    comp["assembly_total"] = comp["pair_response"] + comp["assemble"]
    A = pattern.assemble_response(resp)
    b = np.ones(A.shape[0])
    try:
        if args.no_cholmod_components:
            raise RuntimeError("skipped (--no-cholmod-components)")
        from sksparse import cholmod

        t0 = time.perf_counter()
        factor = cholmod.analyze(A, mode="supernodal", ordering_method="nesdis")
        comp["cholmod_analyze"] = time.perf_counter() - t0
        from pldem.linear_solvers import CholmodSolver, blas_threads

        # the thread policy of pldem's own factorisations (one thread for small matrices)
        threads = 1 if A.nnz <= CholmodSolver().threads_above else None
        with blas_threads(threads):
            comp["cholmod_factor"] = best_of(lambda: factor.cholesky_inplace(A), 3)
        with blas_threads(1):  # as pldem's solves
            comp["cholmod_solve"] = best_of(lambda: factor.solve_A(b), 3)
        comp["rss_after_factor_mib"] = rss_mib()
        L = factor.L()
        cnt = np.diff(L.indptr).astype(np.float64)
        comp["factor_nnz"] = int(L.nnz)
        comp["factor_flops"] = float(np.sum(cnt * cnt))
        comp["factor_gflops"] = comp["factor_flops"] / comp["cholmod_factor"] / 1e9
        L = factor = None  # free the factor before the next measurements
    except Exception as exc:  # noqa: BLE001
        comp["cholmod_error"] = repr(exc)[:300]
    out["components"] = comp
    print(f"[{built.name}] components: {comp}", file=sys.stderr, flush=True)

    # -- re-equilibration after removing the 20 most stretched bonds -------------------------
    c = model.constants
    qb = np.where(intact2, (state2.response.s - c.R) / (c.s_d - c.R), -np.inf)
    idx = np.argsort(qb)[-N_REMOVE:]
    trial = state2.copy()
    trial.intact[idx] = False
    trial.fragment, trial.active = find_fragments(model, trial.intact)
    out["removed_q_range"] = [float(qb[idx].min()), float(qb[idx].max())]
    reeq, state3 = each_solver(trial, "re-eq")
    out["reeq"] = reeq
    out["rss_pldem_mib"] = rss_mib()
    if state3 is not None:
        out["contacts_reeq"] = int(state3.response.in_contact.sum())
        _, scale3 = residual_scale(model, state3)
    # the peers start where pldem's Newton does: the extrapolated guess, prescribed at L2
    start1 = state1.copy()
    if guess is not None:
        start1.u = guess.copy()
    problems = {"step": (start1, L2, state2, scale2)}
    if state3 is not None:
        problems["reeq"] = (trial, L2, state3, scale3)

    # -- peers ------------------------------------------------------------------------------
    peers = [p for p in args.peers.split(",") if p]
    out["peers"] = {}
    if "lammps" in peers:
        out["peers"]["lammps"] = {}
        for pname, (start, lam, ref, scale) in problems.items():
            if pname not in args.lammps_problems.split(","):
                continue
            for style in ("cg", "fire"):
                key = f"lammps_{style}"
                if key in args.skip_peer or "lammps" in args.skip_peer:
                    out["peers"]["lammps"][f"{pname}_{style}"] = {"skipped": "est. > 10 min"}
                    continue
                out["peers"]["lammps"][f"{pname}_{style}"] = lammps_case(
                    model, start, lam, ref, scale * rtol, style, args
                )
                shown = out["peers"]["lammps"][f"{pname}_{style}"]
                shown = {k: v for k, v in shown.items() if k != "log"}
                print(
                    f"[{built.name}] lammps {pname} {style}: {shown}",
                    file=sys.stderr,
                    flush=True,
                )
    if "dr" in peers:
        out["peers"]["dr"] = {}
        for pname, (start, lam, ref, _scale) in problems.items():
            if "dr" in args.skip_peer:
                out["peers"]["dr"][pname] = {"skipped": "est. > 10 min"}
                continue
            out["peers"]["dr"][pname] = dr_case(model, start, lam, ref, rtol, args.dr_budget)
            print(
                f"[{built.name}] dr {pname}: {out['peers']['dr'][pname]}",
                file=sys.stderr,
                flush=True,
            )
    out["rss_peak_mib"] = rss_mib()
    return out


def lammps_case(model, start, lam, ref, ftol, style, args) -> dict:
    if not _lammps.available():
        return {"error": "lmp not found (apt-get install -y lammps)"}
    lay = model.layout
    u = start.u.copy().reshape(-1)
    u[lay.prescribed] = model.prescribed_displacement(lam)
    x0 = model.particles.positions + u.reshape(start.u.shape)
    R = float(model.law.well_distance(model.particles.spacing))
    law = model.law
    # stable explicit step for unit masses from the stiffest row (Gershgorin), for FIRE
    from pldem.dynamics import stiffness_row_sums

    rows = stiffness_row_sums(model, ref.u, ref.intact)
    dt_crit = 2.0 / np.sqrt(rows.max())
    with tempfile.TemporaryDirectory(prefix="pldem_lmp_") as wd:
        info = _lammps.write_problem(wd, model, x0, start.intact, start.active)
        # CG's default quadratic line search can stop early ("linesearch alpha is zero")
        # where the contact law has its kink; then try LAMMPS's other line searches and
        # keep every attempt's time (the total is what it cost to reach the tolerance)
        attempts = []
        for line in ("quadratic", "backtrack", "forcezero") if style == "cg" else ("-",):
            try:
                minimizer = _lammps.Minimizer(style, ftol, 0.2 * R, 0.25 * dt_crit, line)
                res = _lammps.run_minimize(
                    wd, info, minimizer, nprocs=args.lammps_np, timeout=args.peer_timeout
                )
            except subprocess.TimeoutExpired:
                return {"skipped": f"> {args.peer_timeout:.0f} s (stopped at the time limit)"}
            except Exception as exc:  # noqa: BLE001
                return {"error": repr(exc)[-600:]}
            attempts.append((line, res.loop_time, res.stop, res.fnorm_final))
            if res.fnorm_final <= ftol * (1 + 1e-12):
                break
    diff = displacement_difference(model, res.positions, ref)
    # residual of LAMMPS's final positions evaluated by pldem's own force law
    st = start.copy()
    st.u = res.positions - model.particles.positions
    rn, sc = residual_scale(model, st)
    _ = law
    return {
        "line_search": attempts[-1][0],
        "attempts": [list(a) for a in attempts],
        "loop_time_all_attempts": float(sum(a[1] for a in attempts)),
        "loop_time": res.loop_time,
        "wall_time": res.wall_time,
        "iterations": res.iterations,
        "force_evaluations": res.evaluations,
        "stop": res.stop,
        "ftol": ftol,
        "fnorm_final": res.fnorm_final,
        "converged": res.fnorm_final <= ftol * (1 + 1e-12),
        "pldem_residual_at_lammps_x": rn / sc,
        "max_rel_displacement_diff": diff,
        "nprocs": args.lammps_np,
        "contact_bonds": info["n_contact_bonds"],
    }


def dr_case(model, start, lam, ref, rtol, budget) -> dict:
    from pldem.dynamics import RelaxOptions, relax

    # per-step cost from a short run, then a step cap that fits the time budget
    t0 = time.perf_counter()
    relax(model, start, lam, tol=rtol, max_steps=50)
    per_step = (time.perf_counter() - t0) / 50
    cap = int(max(1000, budget / per_step))
    t0 = time.perf_counter()
    st, info = relax(model, start, lam, tol=rtol, max_steps=cap, options=RelaxOptions())
    t = time.perf_counter() - t0
    out = {
        "time": t,
        "steps": info.steps,
        "peaks": info.peaks,
        "converged": bool(info.converged),
        "residual": info.residual,
        "reason": info.reason,
        "per_step": per_step,
        "step_cap": cap,
    }
    if info.converged:
        out["max_rel_displacement_diff"] = displacement_difference(
            model, model.particles.positions + st.u, ref
        )
    elif info.steps >= cap:
        out["note"] = f"stopped at the {budget:.0f} s budget; time to tolerance not reached"
    else:
        out["note"] = f"failed after {info.steps} steps: {info.reason}"
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--kind", choices=("plate", "box3d"), default="plate")
    p.add_argument("--size", type=float, required=True)
    p.add_argument("--solvers", default="cholmod,amg,splu")
    p.add_argument(
        "--amg-rebuild-every", type=int, default=1, help="keep the AMG hierarchy this many solves"
    )
    p.add_argument("--no-cholmod-components", action="store_true")
    p.add_argument(
        "--no-sequence",
        dest="sequence",
        action="store_false",
        help="skip the mean-time-per-step run (half steps up to L2)",
    )
    p.add_argument("--peers", default="lammps,dr")
    p.add_argument("--skip-peer", action="append", default=[])
    p.add_argument("--skip-solver", action="append", default=[])
    p.add_argument("--lammps-np", type=int, default=1)
    p.add_argument(
        "--lammps-problems", default="step,reeq", help="which problems LAMMPS solves (step,reeq)"
    )
    p.add_argument("--peer-timeout", type=float, default=900.0)
    p.add_argument("--dr-budget", type=float, default=300.0)
    p.add_argument(
        "--step",
        type=float,
        default=STEP,
        help="load-factor increment (finer meshes reach the first break sooner)",
    )
    p.add_argument("--out", required=True)
    args = p.parse_args(argv)
    import signal

    def _terminated(*_):
        raise SystemExit("terminated (SIGTERM)")

    signal.signal(signal.SIGTERM, _terminated)
    t0 = time.perf_counter()
    try:
        res = run(args)
    except BaseException as exc:  # noqa: BLE001  (keep what was measured so far)
        res = dict(_PARTIAL.get("out", {"kind": args.kind, "target": args.size}))
        res.update(error=repr(exc), trace=traceback.format_exc())
    res["worker_time"] = time.perf_counter() - t0
    res["rss_peak_mib"] = rss_mib()
    with open(args.out, "w") as fh:
        json.dump(res, fh, indent=1, default=float)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
