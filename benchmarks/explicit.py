"""Explicit steps per second: pldem serial, pldem on 2 ranks, LAMMPS on the same bonds.

    python benchmarks/explicit.py [--sizes 4e4,1.6e5] [--steps 20] [--lammps-steps 200]
                                  [--ranks 2] [--no-lammps]

For every size the paper's cracked plate (``_plates.py``: 4e4 -> 38,801 particles,
1.6e5 -> 154,401; horizon 5 mean radii) is integrated explicitly from rest, its top
row moving up at a constant speed (the load ramp of a ``[dynamics]`` run) and its
bottom row held, with

* pldem's velocity Verlet (:func:`pldem.dynamics.integrate`, the integrator of a
  ``[dynamics]`` run, bonds checked for breaking every step) in one process, and
  under ``mpirun -n RANKS`` over the ranks' shares (:func:`pldem.dynamic_run.make_explicit`:
  owned particles integrated, ghosts exchanged every step, reductions);
* LAMMPS (``lmp``, ``apt-get install lammps``) with the same bonds and force law
  (``_lammps.write_problem``: ``bond_style table spline`` per bond-length class,
  prescribed particles held by ``fix setforce``, the top row moving at the same
  speed), ``fix nve`` (velocity Verlet) and ``run N``, on 1 process and on RANKS.

Each runs in its own process; pldem times ``--steps`` steps after two warm-up steps
(numba compiles its kernels on first use), LAMMPS reports its own ``Loop time``.
The top row moves the same distance per step in every run, half the critical
elongation of a nearest bond over the longest run, so no bond breaks (pldem still
checks every bond every step; LAMMPS's tabulated bonds cannot break).
The time step is half the stable step of each code's masses (pldem's are
``2400 kg/m^3 x volume``, LAMMPS's data file has unit masses), so both take the
same number of steps through the same elastic problem.  Nothing here asserts a time.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

MPI_ENV = {
    "OMPI_ALLOW_RUN_AS_ROOT": "1",
    "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1",
    "OMPI_MCA_btl_vader_single_copy_mechanism": "none",
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
}
RAMP = 0.5  # the top row moves RAMP x eps_c x spacing in the longest run: no bond breaks


def _plate(size: float):
    from _plates import cracked_plate, plate_spacing_for

    return cracked_plate(plate_spacing_for(size))


def _top_speed_factor(model, dt: float, steps: int) -> float:
    """Load factor per second that moves the top row RAMP x eps_c x spacing in ``steps``.

    The same move per step in every run (the wave has crossed only a few rows by then).
    """
    from _plates import TOP_DISPLACEMENT

    move = RAMP * float(model.law.critical_strain) * model.particles.spacing
    return move / TOP_DISPLACEMENT / (steps * dt)


def worker(size: float, steps: int, longest: int) -> None:
    """Time ``steps`` explicit steps on this process (and its mpirun ranks); rank 0 prints JSON."""
    from pldem.dynamic_run import make_explicit
    from pldem.dynamics import (
        CONCRETE_DENSITY,
        DynamicsOptions,
        dof_masses,
        integrate,
        stable_time_step,
    )
    from pldem.parallel import launched_ranks, world
    from pldem.state import initial_state

    t0 = time.perf_counter()
    built = _plate(size)
    model = built.model
    comm = world() if launched_ranks() > 1 else None
    explicit = make_explicit(model, comm)
    share = explicit.share
    build = time.perf_counter() - t0
    st0 = initial_state(model)
    dt = stable_time_step(model, st0.u, st0.intact, dof_masses(model, CONCRETE_DENSITY), 0.5)
    rate = _top_speed_factor(model, dt, longest)
    opts = DynamicsOptions(density=CONCRETE_DENSITY, record_every=10**9)
    st = initial_state(share)
    kw = dict(options=opts, share=share, exchange=explicit.exchange)
    warm = integrate(share.model, st, dt, 2, load=rate, **kw)
    share.comm.sum(0.0)  # every rank starts the clock together
    t1 = time.perf_counter()
    res = integrate(share.model, warm.state, dt, steps, load=rate, velocity=warm.velocity, **kw)
    share.comm.sum(0.0)
    wall = time.perf_counter() - t1
    broken = int(np.count_nonzero(model.pairs.bonded & ~res.state.intact))
    if share.comm.rank == 0:
        out = {
            "particles": model.particles.count,
            "bonds": int(model.pairs.bonded.sum()),
            "ranks": share.comm.size,
            "steps": steps,
            "seconds": wall,
            "steps_per_s": steps / wall,
            "build_s": build,
            "dt": dt,
            "broken": broken,
        }
        print("RESULT " + json.dumps(out), flush=True)


def lammps(size: float, steps: int, nprocs: int, longest: int) -> dict:
    """``run steps`` of LAMMPS's velocity Verlet on the same bonds; its loop time."""
    import _lammps
    from _plates import TOP_DISPLACEMENT

    from pldem.dynamics import stable_time_step
    from pldem.state import initial_state

    model = _plate(size).model
    st = initial_state(model)
    ones = np.ones(model.n_dofs)
    dt = stable_time_step(model, st.u, st.intact, ones, 0.5)  # the data file's unit masses
    speed = _top_speed_factor(model, dt, longest) * TOP_DISPLACEMENT
    x = model.particles.positions
    y_top = float(x[:, 1].max())
    with tempfile.TemporaryDirectory(prefix="pldem_lmp_") as work:
        info = _lammps.write_problem(work, model, x, st.intact, st.active, npts=20_000)
        lines = [
            "units lj",
            "dimension 2",
            "boundary f f p",
            "atom_style bond",
            "atom_modify map array sort 0 0.0",
            "special_bonds lj/coul 1.0 1.0 1.0",
            "read_data plate.data",
            f"bond_style table spline {info['npts']}",
        ]
        lines += [
            f"bond_coeff {k + 1} bonds.table {name}" for k, name in enumerate(info["table_names"])
        ]
        lines += [
            f"comm_modify cutoff {1.2 * info['max_length'] + 0.5:.6g}",
            "neighbor 0.3 bin",
            "neigh_modify every 1 delay 0 check yes",
            "group fixed type 2",
            f"region top block INF INF {y_top - 1e-6:.17g} INF INF INF",
            "group top region top",
            f"velocity top set 0.0 {speed:.17g} 0.0",
            "fix move all nve",
            "fix hold fixed setforce 0.0 0.0 0.0",
            "fix flat all enforce2d",
            f"timestep {dt:.17g}",
            "thermo_style custom step pe ke",
            f"thermo {steps}",
            f"run {steps}",
        ]
        with open(os.path.join(work, "in.run"), "w") as fh:
            fh.write("\n".join(lines) + "\n")
        cmd = [_lammps.LMP, "-in", "in.run", "-log", "log.lammps", "-screen", "none", "-nocite"]
        if nprocs > 1:
            cmd = ["mpirun", "--oversubscribe", "-np", str(nprocs), "--bind-to", "none", *cmd]
        env = {**os.environ, **MPI_ENV}
        proc = subprocess.run(cmd, cwd=work, capture_output=True, text=True, env=env)
        log = open(os.path.join(work, "log.lammps")).read()
    if proc.returncode != 0:
        raise RuntimeError(f"lmp failed: {log[-1500:]}{proc.stderr[-500:]}")
    m = re.search(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps", log)
    assert m, log[-1500:]
    loop = float(m.group(1))
    return {"ranks": nprocs, "steps": steps, "seconds": loop, "steps_per_s": steps / loop}


def run_pldem(size: float, steps: int, ranks: int, longest: int) -> dict:
    """The worker in a process of its own (under mpirun for ``ranks`` > 1)."""
    cmd = [sys.executable, os.path.abspath(__file__), "--worker", str(size)]
    cmd += ["--steps", str(steps), "--longest", str(longest)]
    if ranks > 1:
        cmd = ["mpirun", "--oversubscribe", "-n", str(ranks), *cmd]
    env = {**os.environ, **MPI_ENV}
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
    line = next((ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")), None)
    if proc.returncode != 0 or line is None:
        raise RuntimeError(f"pldem worker failed: {proc.stdout[-1000:]}{proc.stderr[-2000:]}")
    return json.loads(line[len("RESULT ") :])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="4e4,1.6e5", help="particle counts, comma-separated")
    ap.add_argument("--steps", type=int, default=20, help="timed pldem steps")
    ap.add_argument("--lammps-steps", type=int, default=200, help="LAMMPS `run N`")
    ap.add_argument("--ranks", type=int, default=2)
    ap.add_argument("--no-lammps", action="store_true")
    ap.add_argument("--worker", type=float, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--longest", type=int, default=0, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker is not None:
        worker(args.worker, args.steps, args.longest)
        return 0
    import _lammps

    use_lammps = not args.no_lammps and _lammps.available()
    rows = []
    longest = max(args.steps + 2, args.lammps_steps)
    for size in (float(s) for s in args.sizes.split(",")):
        serial = run_pldem(size, args.steps, 1, longest)
        dist = run_pldem(size, args.steps, args.ranks, longest)
        lmp1 = lmpn = None
        if use_lammps:
            lmp1 = lammps(size, args.lammps_steps, 1, longest)
            lmpn = lammps(size, args.lammps_steps, args.ranks, longest)
        rows.append((serial, dist, lmp1, lmpn))
        print(json.dumps({"serial": serial, "distributed": dist, "lammps": [lmp1, lmpn]}))
    n = args.ranks
    print()
    print(
        f"| particles | bonds | pldem serial | pldem {n} ranks | LAMMPS 1 proc | LAMMPS {n} procs "
        f"| pldem / LAMMPS (1 proc) | pldem / LAMMPS ({n}) |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for serial, dist, lmp1, lmpn in rows:

        def rate(r: dict | None) -> str:
            return "not run" if r is None else f"{r['steps_per_s']:.3g} steps/s"

        def ratio(a: dict, b: dict | None) -> str:
            return "-" if b is None else f"{a['steps_per_s'] / b['steps_per_s']:.2f}x"

        print(
            f"| {serial['particles']:,} | {serial['bonds']:,} | {rate(serial)} | {rate(dist)} "
            f"| {rate(lmp1)} | {rate(lmpn)} | {ratio(serial, lmp1)} | {ratio(dist, lmpn)} |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
