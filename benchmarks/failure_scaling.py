"""Time to complete failure of the paper's plate against its particle count (issue 20).

    python benchmarks/failure_scaling.py [--spacings 1,0.5,0.25] [--steps 100] [--out DIR]

Each spacing runs ``cases/cracked_plate.toml`` (the paper's plate: 40 mm x 60 mm,
inclined edge crack, top moved 0.1 mm in ``--steps`` fixed steps) from rest to the
last step in its own process (so its peak RSS is its own), through the same
``Setup.make_runner`` that ``pldem run`` uses, and writes one compressed binary VTU
per step as ``pldem run`` does.  It prints one row per size and splits each run's
wall time into

* the build (particles, pairs, calibration, model),
* load steps without bond removals, and the steps that had removal rounds,
* inside the solve: factorisations (count, s), solves (s, CG iterations), tangent
  assembly (s), and
* output (VTU per step, s; size per step),

then the fitted exponent of T(N) between consecutive sizes and over all of them.
Measure on a quiet machine, one size at a time (the default); times on the shared
2-core machine are noisy, so compare ratios within one run.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
CASE = HERE.parent / "cases" / "cracked_plate.toml"


def _worker(spacing: float, steps: int, out: str) -> None:
    """Run one spacing and dump its measurements to ``out`` (JSON)."""
    from pldem import output
    from pldem.case import build_setup, load_case
    from pldem.linear_system import SerialSystem

    assembly = [0.0, 0]
    assemble = SerialSystem.assemble

    def timed_assemble(self, resp, active):  # the tangent's values and (re)factor setup
        t0 = time.perf_counter()
        assemble(self, resp, active)
        assembly[0] += time.perf_counter() - t0
        assembly[1] += 1

    SerialSystem.assemble = timed_assemble  # type: ignore[method-assign]

    t0 = time.perf_counter()
    case = load_case(CASE, {"particles.spacing": spacing, "loading.steps": steps})
    setup = build_setup(case)
    runner = setup.make_runner()
    build = time.perf_counter() - t0
    stats = runner.equilibrium.linear_solver.stats
    vtu_dir = Path(tempfile.mkdtemp(prefix="pldem-scaling-"))
    plain = rounds_time = out_time = 0.0
    vtu_bytes = rounds = newton = broken = 0
    peak = 0.0
    t_run = time.perf_counter()
    t_step = t_run
    for rec, state in runner.steps():
        now = time.perf_counter()
        if rec.fracture_rounds:
            rounds_time += now - t_step
        else:
            plain += now - t_step
        rounds += rec.fracture_rounds
        newton += rec.newton_iterations
        broken = rec.broken_bonds
        peak = max(peak, abs(rec.reaction))
        path = vtu_dir / output.vtu_name(rec.step)
        path.parent.mkdir(exist_ok=True)
        output.write_vtu(path, output.state_mesh(runner.model, state))
        vtu_bytes += path.stat().st_size
        path.unlink()
        t_step = time.perf_counter()
        out_time += t_step - now
    total = time.perf_counter() - t_run
    res = {
        "spacing": spacing,
        "particles": int(len(runner.model.particles.positions)),
        "pairs": int(len(runner.model.pairs.i)),
        "steps": steps,
        "build_s": build,
        "run_s": total,
        "plain_steps_s": plain,
        "fracture_steps_s": rounds_time,
        "output_s": out_time,
        "vtu_mib_per_step": vtu_bytes / (steps + 1) / 2**20,
        "rounds": rounds,
        "newton": newton,
        "broken": broken,
        "peak_N": peak,
        "factorizations": int(stats.get("factorizations", 0)),
        "factor_s": float(stats.get("factor_time", 0.0)),
        "solve_s": float(stats.get("solve_time", 0.0)),
        "cg_iterations": int(stats.get("iterations", 0)),
        "assembly_s": assembly[0],
        "assemblies": assembly[1],
        "rss_gib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20,
    }
    Path(out).write_text(json.dumps(res))


def _row(r: dict) -> str:
    t = r["build_s"] + r["run_s"]
    return (
        f"| {r['particles']:,} | {r['spacing']:g} | {t:.1f} | {r['build_s']:.1f} | "
        f"{r['plain_steps_s']:.1f} | {r['fracture_steps_s']:.1f} | "
        f"{r['rounds']} | {r['newton']} | {r['factorizations']} / {r['factor_s']:.1f} | "
        f"{r['solve_s']:.1f} / {r['cg_iterations']} | {r['assembly_s']:.1f} | "
        f"{r['output_s']:.1f} ({r['vtu_mib_per_step']:.2f} MiB) | {r['broken']} | "
        f"{r['peak_N']:.2f} | {r['rss_gib']:.2f} |"
    )


HEADER = (
    "| particles | spacing (mm) | T to failure (s) | build (s) | steps without removals (s) "
    "| steps with removal rounds (s) | rounds | Newton iterations | factorisations (n / s) "
    "| solves (s / CG it.) | assembly (s) | output (s, VTU per step) | bonds broken "
    "| peak (N) | peak RSS (GiB) |\n|" + "---|" * 15
)


def exponents(results: list[dict]) -> list[str]:
    """Fitted exponents of T(N): between consecutive sizes and least squares over all."""
    pts = [(math.log(r["particles"]), math.log(r["build_s"] + r["run_s"])) for r in results]
    lines = []
    for (n0, t0), (n1, t1), r0, r1 in zip(pts, pts[1:], results, results[1:]):
        lines.append(
            f"exponent {r0['particles']:,} -> {r1['particles']:,}: {(t1 - t0) / (n1 - n0):.2f}"
        )
    if len(pts) > 2:
        mx = sum(p[0] for p in pts) / len(pts)
        my = sum(p[1] for p in pts) / len(pts)
        slope = sum((x - mx) * (y - my) for x, y in pts) / sum((x - mx) ** 2 for x, _ in pts)
        lines.append(f"least-squares exponent over all sizes: {slope:.2f}")
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--spacings", default="1,0.5,0.25", help="mm, comma-separated")
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--json", help="also write the results to this JSON file")
    ap.add_argument("--worker", type=float, help=argparse.SUPPRESS)
    ap.add_argument("--out", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker is not None:
        _worker(args.worker, args.steps, args.out)
        return 0
    results = []
    print(HEADER, flush=True)
    for spacing in (float(s) for s in args.spacings.split(",")):
        with tempfile.TemporaryDirectory() as tmp:
            out = os.path.join(tmp, "result.json")
            cmd = [sys.executable, __file__, "--worker", repr(spacing)]
            cmd += ["--steps", str(args.steps), "--out", out]
            subprocess.run(cmd, check=True)
            results.append(json.loads(Path(out).read_text()))
        print(_row(results[-1]), flush=True)
    for line in exponents(results):
        print(line)
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
