"""pldem performance benchmark against its peers (issue "Performance: faster than the peers").

    python benchmarks/bench.py [--sizes 2.5e3,4e4,1.6e5,1e6] [--peers lammps,dr]
                               [--box3d 2.7e4] [--out benchmarks/results.md]

For every size a subprocess (``_worker.py``; its peak RSS is the size's own) builds
the paper's cracked plate at a finer spacing (``_plates.py``), finds a load step
below the first break, and measures

* the model: particles, bonds, tangent nnz, pattern build time, assembly time
  (pair_response + tangent values, compiled kernels), one CHOLMOD analysis / numeric
  factorisation / solve, factor nnz and GFLOP/s (flops = sum_j c_j^2 over the
  column counts of L);
* one load step L1 -> L2 and one re-equilibration after removing the 20 most
  stretched bonds of the L2 state, with pldem's Newton and each linear solver; L1
  is reached as ``pldem run`` reaches it (half steps, the factor kept), and every
  method starts from the same point: the quadratic extrapolation of that path;
* the same two problems (same particles, force law, start, residual tolerance)
  with LAMMPS (``lmp``: bond_style table, min_style cg and fire) and with pldem's
  dynamic relaxation (``pldem.dynamics.relax``), and how far their final
  positions are from pldem's equilibrium.

Peers whose estimated time (scaled from the previous size as N^2) exceeds
``--peer-limit`` seconds are reported as "skipped (est. > 10 min)".  The dense
dgemm rate (4000 x 4000 numpy matmul) is measured once.  Nothing here asserts a time.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))


def dgemm_gflops(n: int = 4000, repeat: int = 3) -> float:
    code = (
        "import numpy as np, time\n"
        f"n={n}; a=np.random.rand(n,n); b=np.random.rand(n,n); a@b\n"
        "ts=[]\n"
        f"for _ in range({repeat}):\n"
        "    t=time.perf_counter(); a@b; ts.append(time.perf_counter()-t)\n"
        "print(2*n**3/min(ts)/1e9)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return float(out.stdout.strip())


def run_size(kind: str, size: float, args, skip_peers: list[str], skip_solvers: list[str]) -> dict:
    with tempfile.NamedTemporaryFile(suffix=".json", delete=False) as fh:
        path = fh.name
    cmd = [
        sys.executable,
        os.path.join(HERE, "_worker.py"),
        "--kind",
        kind,
        "--size",
        repr(size),
        "--solvers",
        args.solvers_big
        if size > args.amg_only_above
        else args.solvers_mid
        if size > args.mid_above
        else args.solvers,
        "--peers",
        args.peers,
        "--lammps-np",
        str(args.lammps_np),
        "--peer-timeout",
        str(args.peer_limit),
        "--dr-budget",
        str(args.dr_budget),
        "--out",
        path,
    ]
    if size > args.amg_only_above:  # AMG without a factor: keep the hierarchy, skip extras
        cmd += ["--amg-rebuild-every", "50", "--no-cholmod-components", "--no-sequence"]
        # the crack tip of a finer mesh breaks sooner: a 0.01 step overshoots it at 1e6
        cmd += ["--step", "0.0025"]
    for p in skip_peers:
        cmd += ["--skip-peer", p]
    for s in skip_solvers:
        cmd += ["--skip-solver", s]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, stderr=None if args.verbose else subprocess.PIPE, text=True)
    with open(path) as fh:
        res = json.load(fh)
    os.unlink(path)
    res["subprocess_time"] = time.perf_counter() - t0
    if proc.returncode != 0 and "error" not in res:
        res["error"] = f"worker exit {proc.returncode}"
    return res


# -- estimates for skipping ---------------------------------------------------------------
def peer_times(res: dict) -> dict[str, float]:
    """Time per peer (s) of one result, for scaling to the next size."""
    out = {}
    lmp = res.get("peers", {}).get("lammps", {})
    for key in ("cg", "fire"):
        ts = [v.get("loop_time") for k, v in lmp.items() if k.endswith(key) and "loop_time" in v]
        if ts:
            out[f"lammps_{key}"] = sum(ts)
        if any(
            "time limit" in str(v.get("skipped", "")) for k, v in lmp.items() if k.endswith(key)
        ):
            out[f"lammps_{key}"] = float("inf")
    dr = res.get("peers", {}).get("dr", {})
    ts = [v["time"] for v in dr.values() if "time" in v]
    if ts:
        # an unconverged run is only a lower bound: scale the budget it used
        out["dr"] = sum(ts) * (
            1.0 if all(v.get("converged") for v in dr.values() if "time" in v) else 3.0
        )
    for name, step in res.get("step", {}).items():
        if "time" in step:
            t = step["time"] + res.get("reeq", {}).get(name, {}).get("time", 0.0)
            out[f"solver_{name}"] = t
    return out


def fmt(x, spec=".3g", unit=""):
    if x is None:
        return "-"
    if isinstance(x, str):
        return x
    try:
        return f"{x:{spec}}{unit}"
    except (TypeError, ValueError):
        return str(x)


def size_table(res: dict, dgemm: float) -> str:
    """Markdown table of one size."""
    if "error" in res:
        note = f"**incomplete: {res['error'][:200]}**\n\n"
    else:
        note = ""
    if "error" in res and "particles" not in res:
        return (
            f"### size {res.get('target')}: ERROR\n\n```\n{res.get('trace', res['error'])}\n```\n"
        )
    c = res.get("components", {})
    rows = [
        ("model", res.get("name")),
        (
            "particles / bonds / pairs",
            f"{res['particles']:,} / {res['bonds']:,} / {res['pairs']:,}",
        ),
        ("free DOFs / tangent nnz", f"{res['dofs_free']:,} / {res['tangent_nnz']:,}"),
        (
            "build (lattice+pairs+calibration) / pattern build",
            f"{fmt(res['build_time'])} s / {fmt(res['pattern_time'])} s",
        ),
        (
            f"assembly: pair_response + tangent values ({c.get('kernels', 'numpy')})",
            f"{fmt(c.get('pair_response'))} + {fmt(c.get('assemble'))}"
            f" = {fmt(c.get('assembly_total'))} s",
        ),
        ("internal_force", f"{fmt(c.get('internal_force'))} s"),
        (
            "CHOLMOD analyse / factorise / solve",
            f"{fmt(c.get('cholmod_analyze'))} / {fmt(c.get('cholmod_factor'))} / "
            f"{fmt(c.get('cholmod_solve'))} s"
            if "cholmod_factor" in c
            else c.get("cholmod_error", "-"),
        ),
        (
            "factor nnz / flops / GFLOP/s (dgemm)",
            f"{c.get('factor_nnz', 0):,} / {fmt(c.get('factor_flops'))} / "
            f"{fmt(c.get('factor_gflops'))} ({fmt(dgemm)})"
            if "factor_nnz" in c
            else "-",
        ),
        (
            "load step L1 -> L2 (max stretch q at L2), start",
            f"{res.get('L1', 0):.3g} -> {res.get('L2', 0):.3g} (q = "
            f"{fmt(res.get('q_L2'), '.3f')}), {res.get('start', 'consistent predictor')}",
        ),
        (
            "peak RSS (whole worker) / after pldem",
            f"{fmt(res.get('rss_peak_mib'), '.0f')} MiB / "
            f"{fmt(res.get('rss_pldem_mib'), '.0f')} MiB",
        ),
    ]
    out = [
        f"### {res['name']} ({res['particles']:,} particles)\n",
        note,
        "| quantity | value |",
        "|---|---|",
    ]
    out += [f"| {a} | {b} |" for a, b in rows]
    out.append("")
    # solver comparison
    out += [
        "| problem | method | time (s) | iterations | outside linear solver | max rel. diff "
        "vs pldem | note |",
        "|---|---|---|---|---|---|---|",
    ]
    main = next(iter(res.get("step", {})), None)
    for prob, label in (("step", "load step"), ("reeq", f"re-eq. after {20} removals")):
        base = res.get(prob, {}).get(main, {}).get("time")
        for name, r in res.get(prob, {}).items():
            if "time" not in r:
                out.append(
                    f"| {label} | pldem Newton + {name} | "
                    f"{r.get('skipped', r.get('error', '-'))} | | | | |"
                )
                continue
            frac = r["outside_time"] / r["linear_time"] if r["linear_time"] > 0 else float("nan")
            note = (
                f"{r['factorizations']} factorisations, {r['reused']} reused-factor PCG solves "
                f"({r['linear_iterations']} CG its), {r.get('modifications', 0)} factor "
                "up/downdates"
                if name == "cholmod"
                else f"{r['factorizations']} setups, {r['linear_iterations']} CG its"
                if name == "amg"
                else f"{r['factorizations']} LU"
            )
            if not r["converged"]:
                note += f"; NOT CONVERGED: {r['reason']}"
            out.append(
                f"| {label} | pldem Newton + {name} | {r['time']:.3g} | {r['iterations']} | "
                f"{r['outside_time']:.3g} s ({100 * frac:.0f}% of solver) | ref. | {note} |"
            )
        lmp = res.get("peers", {}).get("lammps", {})
        for style in ("cg", "fire"):
            r = lmp.get(f"{prob}_{style}")
            if r is None:
                continue
            if "loop_time" not in r:
                out.append(
                    f"| {label} | LAMMPS minimize {style} | "
                    f"{r.get('skipped', r.get('error', '-'))} | | | | |"
                )
                continue
            ratio = r["loop_time"] / base if base else float("nan")
            out.append(
                f"| {label} | LAMMPS minimize {style} ({r['nprocs']} proc) | {r['loop_time']:.3g} "
                f"(**{ratio:.1f}x** pldem) | {r['iterations']} ({r['force_evaluations']} "
                "force evals) | | "
                f"{r['max_rel_displacement_diff']:.1e} | line search {r.get('line_search', '-')}"
                + (
                    f" (after {len(r['attempts']) - 1} failed: "
                    f"{r['loop_time_all_attempts']:.3g} s in all)"
                    if len(r.get("attempts", [])) > 1
                    else ""
                )
                + f"; stop: {r['stop']}; |f| {r['fnorm_final']:.2e} <= ftol "
                f"{r['ftol']:.2e}: {r['converged']}; pldem residual at LAMMPS x "
                f"{r['pldem_residual_at_lammps_x']:.1e} |"
            )
        dr = res.get("peers", {}).get("dr", {}).get(prob)
        if dr is not None:
            if "time" not in dr:
                out.append(
                    f"| {label} | pldem dynamic relaxation | "
                    f"{dr.get('skipped', dr.get('error', '-'))} | | | | |"
                )
            else:
                ratio = dr["time"] / base if base else float("nan")
                conv = (
                    "converged"
                    if dr["converged"]
                    else f"NOT converged (residual {dr['residual']:.1e}): lower bound"
                )
                out.append(
                    f"| {label} | pldem dynamic relaxation | {dr['time']:.3g} "
                    f"(**{ratio:.0f}x** pldem) | "
                    f"{dr['steps']} steps | | "
                    f"{fmt(dr.get('max_rel_displacement_diff'), '.1e')} | {conv}, "
                    f"{dr['peaks']} KE peaks |"
                )
    out.append("")
    return "\n".join(out)


def summary(results: list[dict], dgemm: float) -> str:
    """Ratios per size and the targets of the issue, from the measured numbers."""
    out = [
        "## Summary\n",
        "| size | pldem step (cholmod) | 1 factorisation | step / factorisation "
        "| mean step of a run / factorisation | outside solver / solver "
        "| factor GFLOP/s (dgemm) | LAMMPS CG / pldem (step, re-eq) | DR / pldem (step, "
        "re-eq) | peak RSS |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for res in results:
        if "particles" not in res or "step" not in res:
            continue
        main = next((k for k, v in res["step"].items() if "time" in v), next(iter(res["step"])))
        st, rq = res["step"].get(main, {}), res.get("reeq", {}).get(main, {})
        c = res.get("components", {})
        fac = c.get("cholmod_factor")
        lmp = res.get("peers", {}).get("lammps", {})
        dr = res.get("peers", {}).get("dr", {})

        def ratio(peer, base, key):
            if peer is None:
                return "-"
            if key not in peer:
                return str(peer.get("skipped", peer.get("error", "-")))[:40]
            conv = peer.get("converged", True)
            reason = str(peer.get("reason", ""))
            if not conv and reason and not reason.startswith("no convergence"):
                return f"failed after {peer[key]:.0f} s: {reason[:60]}"
            return f"{peer[key] / base:.1f}x" + ("" if conv else " (not conv., lower bound)")

        lr = ", ".join(
            ratio(lmp.get(f"{p}_cg"), b.get("time", float("nan")), "loop_time")
            for p, b in (("step", st), ("reeq", rq))
        )
        dr_r = ", ".join(
            ratio(dr.get(p), b.get("time", float("nan")), "time")
            for p, b in (("step", st), ("reeq", rq))
        )
        outside = "-"
        if "outside_time" in st:
            spent = st["outside_time"] + rq.get("outside_time", 0)
            outside = f"{100 * spent / (st['linear_time'] + rq.get('linear_time', 0)):.0f}%"
        seq = res.get("sequence", {})
        mean = seq.get("mean_time_after_first")
        seq_txt = (
            f"{fmt(mean)} s / {fmt(fac)} s = {fmt(mean / fac, '.2f')}x "
            f"({seq.get('steps', 0) - 1} step{'' if seq.get('steps', 0) == 2 else 's'}, "
            f"{seq.get('factorizations_after_first', '-')} fact.)"
            if mean is not None and fac
            else "-"
        )
        later = seq.get("steps", 0) - 1
        solve = c.get("cholmod_solve")
        if "cg_iterations_after_first" in seq and later > 0 and solve and fac:
            # the floor of a step that never refactorises: its preconditioner applications
            per_step = seq["cg_iterations_after_first"] / later
            seq_txt += (
                f"; {per_step:.0f} CG its/step, their solves alone {per_step * solve / fac:.2f}x"
            )
        nfac = seq.get("factorizations_after_first", 0)
        if mean is not None and nfac and seq.get("factor_time_after_first"):
            in_run = seq["factor_time_after_first"] / nfac
            seq_txt += f"; factorisations in the run {fmt(in_run)} s: {mean / in_run:.2f}x"
        out.append(
            f"| {res['particles']:,} ({main}) | {fmt(st.get('time'))} s, "
            f"{st.get('iterations', '-')} its | "
            f"{fmt(fac)} s | "
            f"{fmt(st.get('time', float('nan')) / fac if fac else None, '.2f')}x | "
            f"{seq_txt} | {outside} | "
            f"{fmt(c.get('factor_gflops'))} ({dgemm:.0f}) | {lr} | {dr_r} | "
            f"{fmt(res.get('rss_peak_mib'), '.0f')} MiB |"
        )
    out.append("")
    return "\n".join(out)


def write_markdown(path, results, dgemm, header):
    with open(path, "w") as fh:
        fh.write("# pldem benchmark results\n\n" + header + "\n\n")
        fh.write(summary(results, dgemm) + "\n")
        for res in results:
            fh.write(size_table(res, dgemm) + "\n")


def size_list(text: str) -> list[float]:
    """Comma-separated particle counts (``"2.5e3,4e4"``); argparse turns errors into one line."""
    try:
        sizes = [float(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a list of numbers: {text!r}") from None
    if any(not (s >= 8) for s in sizes):
        raise argparse.ArgumentTypeError(f"sizes must be at least 8 particles: {text!r}")
    return sizes


def main(argv=None) -> int:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument(
        "--sizes",
        default="2.5e3,4e4,1.6e5,1e6",
        type=size_list,
        help="plate sizes (particles), comma separated",
    )
    p.add_argument(
        "--box3d",
        default="2.7e4",
        type=size_list,
        help="3D simple-cubic box sizes (particles); '' for none",
    )
    p.add_argument("--peers", default="lammps,dr")
    p.add_argument("--solvers", default="cholmod,amg,splu")
    p.add_argument("--solvers-mid", default="cholmod", help="linear solvers above --mid-above")
    p.add_argument("--mid-above", type=float, default=1e5)
    p.add_argument("--solvers-big", default="amg", help="linear solvers above --amg-only-above")
    p.add_argument("--amg-only-above", type=float, default=5e5)
    p.add_argument(
        "--peer-limit", type=float, default=600.0, help="skip a peer estimated above this (s)"
    )
    p.add_argument(
        "--fire-max", type=float, default=1e4, help="run LAMMPS FIRE only up to this many particles"
    )
    p.add_argument("--lammps-np", type=int, default=1)
    p.add_argument("--dr-budget", type=float, default=60.0, help="time cap per DR solve (s)")
    p.add_argument("--out", default=os.path.join(HERE, "results.md"))
    p.add_argument("--json", default=None, help="also write the raw results here")
    p.add_argument("--verbose", action="store_true", help="show the workers' progress on stderr")
    p.add_argument(
        "--from-json", default=None, help="only re-render --out from a saved --json file"
    )
    args = p.parse_args(argv)
    if args.from_json:
        with open(args.from_json) as fh:
            saved = json.load(fh)
        write_markdown(args.out, saved["results"], saved["dgemm_gflops"], saved.get("header", ""))
        print(summary(saved["results"], saved["dgemm_gflops"]))
        return 0

    t_start = time.perf_counter()
    dgemm = dgemm_gflops()
    print(f"dense dgemm (numpy matmul 4000x4000): {dgemm:.1f} GFLOP/s", flush=True)
    jobs = [("plate", s) for s in args.sizes] + [("box3d", s) for s in args.box3d]
    results, last = [], {}
    for kind, size in jobs:
        skip_peers, skip_solvers = [], []
        prev = last.get(kind)
        if prev is not None:
            # measured: LAMMPS CG went 0.35 s -> 29 s from 2.5e3 to 4e4 (N^1.6) and past
            # 600 s at 1.6e5 (N^>2.2); N^2 keeps the default run near 20 minutes
            scale = (size / prev["particles"]) ** 2.0
            for key, t in peer_times(prev).items():
                if t * scale > args.peer_limit:
                    if key.startswith("solver_"):
                        skip_solvers.append(key[7:])
                    else:
                        skip_peers.append(key)
        if size > args.fire_max and "lammps_fire" not in skip_peers:
            skip_peers.append("lammps_fire")
        if skip_peers or skip_solvers:
            print(
                f"  skipping (est. > {args.peer_limit:.0f} s): {skip_peers + skip_solvers}",
                flush=True,
            )
        print(f"running {kind} {size:g} ...", flush=True)
        res = run_size(kind, size, args, skip_peers, skip_solvers)
        results.append(res)
        if "particles" in res:
            last[kind] = res
        try:
            print(size_table(res, dgemm), flush=True)
        except Exception as exc:  # noqa: BLE001  (never lose the other sizes to a table bug)
            print(f"(could not render size {size:g}: {exc!r})", flush=True)
    total = time.perf_counter() - t_start
    sizes, boxes = (",".join(f"{x:g}" for x in v) for v in (args.sizes, args.box3d))
    header = (
        f"`python benchmarks/bench.py --sizes {sizes} --box3d '{boxes}' --peers "
        f"{args.peers}`"
        f" on {platform.node()} ({os.cpu_count()} cores, Python {platform.python_version()}), "
        f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, total {total:.0f} s. "
        f"Load average at the end: {os.getloadavg()[0]:.2f}.\n\n"
        f"Dense dgemm (numpy 4000x4000): **{dgemm:.1f} GFLOP/s**. Residual tolerance everywhere: "
        "|r_free| <= 1e-8 max(|reactions|, F_ref) (LAMMPS: ftol = that number, 2-norm of the "
        "global force vector). Times are wall-clock seconds; LAMMPS's is its own "
        "minimisation loop time."
    )
    write_markdown(args.out, results, dgemm, header)
    print(summary(results, dgemm))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(
                {"dgemm_gflops": dgemm, "header": header, "results": results},
                fh,
                indent=1,
                default=float,
            )
    print(f"wrote {args.out} (total {total:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
