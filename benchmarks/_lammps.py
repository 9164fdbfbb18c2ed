"""The same equilibrium problem handed to LAMMPS (``lmp``): data file, bond tables, input.

Every intact bond becomes a LAMMPS bond whose type is its reference-length class
(4 classes on the square lattice with a 5-radius horizon); the cohesive law of the
class is tabulated (``bond_style table spline``) as ``F(r) = -dPhi/dr`` with
``s = r - r0`` exactly as :func:`pldem.pair_laws.lj_force`.  Contact-only pairs
(pre-crack, removed bonds) that can touch are added as bonds of one more type that
carries the shifted repulsive contact law (zero beyond contact), so the force field
is pldem's.  Prescribed particles get type 2 and ``fix setforce 0 0 0`` at their
prescribed positions.  The stopping rule is pldem's residual test turned into
LAMMPS's: 2-norm of the global (free) force vector <= ``ftol``.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import time
from dataclasses import dataclass

import numpy as np

from pldem import pair_laws as pl
from pldem.model import Model

LMP = shutil.which("lmp")


def available() -> bool:
    return LMP is not None


@dataclass
class LammpsResult:
    style: str
    loop_time: float  # s, LAMMPS's own "Loop time" of the minimisation
    wall_time: float  # s, whole process (reading data, tables, output)
    iterations: int
    evaluations: int
    stop: str
    fnorm_final: float
    positions: np.ndarray  # [n, dim] final positions (mm)
    log_tail: str = ""


def _length_classes(L: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    key = np.round(L / spacing, 6)
    classes, inv = np.unique(key, return_inverse=True)
    # the class length is the exact one of its members (a rounded key would shift the
    # stress-free length by ~1e-7 L, i.e. a force error ~K0 1e-7 L: visible at rtol)
    exact = np.zeros(classes.size)
    exact[inv] = L
    spread = np.abs(L - exact[inv]).max() if L.size else 0.0
    assert spread < 1e-12 * spacing, f"bond lengths within a class differ by {spread}"
    return exact, inv


def _write_tables(path: str, model: Model, lengths: np.ndarray, contact: bool, npts: int):
    """Bond tables: one LJ table per length class, plus the contact table."""
    law = model.law
    c = model.constants
    ranges = []
    with open(path, "w") as fh:
        fh.write("# pldem LJ-like bond law F(r) = -dPhi/dr, s = r - r0 (paper Eq. 11)\n")
        for k, L in enumerate(lengths):
            R = float(law.well_distance(L))
            r0 = L - R
            lo, hi = r0 + 0.2 * R, r0 + 60.0 * R
            r = np.linspace(lo, hi, npts)
            s = r - r0
            e = pl.lj_energy(s, R, law.K0, law.n) + pl.well_depth(law.K0, R, law.n)
            f = -pl.lj_force(s, R, law.K0, law.n)
            _table(fh, f"LJ{k + 1}", r, e, f)
            ranges.append((lo, hi))
        if contact:
            sc = float(c.contact_s[0])
            cc = float(c.contact_c[0])
            r0c = float(c.contact_r0[0])
            nc = law.contact_exponent
            lo = r0c + 0.2 * sc
            hi = max(float(model.pairs.length.max()) * 1.1, r0c + 60 * sc)
            # bond_style table needs equally spaced points; the kink of K at contact
            # costs a little accuracy there only
            r = np.linspace(lo, hi, npts)
            s = r - r0c
            e = pl.contact_energy(s, sc, cc, nc)
            f = -pl.contact_force(s, sc, cc, nc)
            _table(fh, "CONTACT", r, e, f)
            ranges.append((lo, hi))
    return ranges


def _table(fh, name, r, e, f):
    fh.write(f"\n{name}\nN {r.size}\n\n")
    idx = np.arange(1, r.size + 1)
    np.savetxt(fh, np.column_stack([idx, r, e, f]), fmt=["%d", "%.17g", "%.17g", "%.17g"])


def write_problem(
    workdir: str,
    model: Model,
    x_start: np.ndarray,
    intact: np.ndarray,
    active: np.ndarray | None = None,
    npts: int = 200_000,
) -> dict:
    """Write ``plate.data`` and ``bonds.table`` for positions ``x_start`` [n, dim].

    Particles that pldem has frozen (``active`` False: free fragments, e.g. a site
    lying on the pre-crack line, which loses every bond) are held fixed like the
    prescribed ones, so that LAMMPS solves pldem's problem.
    """
    os.makedirs(workdir, exist_ok=True)
    n, dim = x_start.shape
    pairs = model.pairs
    lengths, cls = _length_classes(pairs.length, model.particles.spacing)
    # contact-capable pairs: not intact and initially within contact reach
    touch = model.particles.radii[pairs.i] + model.particles.radii[pairs.j]
    cand = (~intact) & (pairs.length <= touch * 1.5)
    use_contact = bool(model.contact and cand.any())
    ranges = _write_tables(os.path.join(workdir, "bonds.table"), model, lengths, use_contact, npts)
    btype = cls + 1
    sel = np.flatnonzero(intact)
    bt = btype[sel]
    bi, bj = pairs.i[sel], pairs.j[sel]
    if use_contact:
        cidx = np.flatnonzero(cand)
        bt = np.concatenate([bt, np.full(cidx.size, lengths.size + 1)])
        bi = np.concatenate([bi, pairs.i[cidx]])
        bj = np.concatenate([bj, pairs.j[cidx]])
    nbt = lengths.size + (1 if use_contact else 0)
    atype = np.ones(n, dtype=int)
    pres_particles = np.unique(model.layout.prescribed // dim)
    atype[pres_particles] = 2
    if active is not None:
        atype[~np.asarray(active, bool)] = 2
    X = np.zeros((n, 3))
    X[:, :dim] = x_start
    lo = X.min(axis=0) - 5.0
    hi = X.max(axis=0) + 5.0
    if dim == 2:
        lo[2], hi[2] = -0.5, 0.5
    with open(os.path.join(workdir, "plate.data"), "w") as fh:
        fh.write("pldem benchmark problem\n\n")
        fh.write(f"{n} atoms\n{bi.size} bonds\n2 atom types\n{nbt} bond types\n\n")
        for a, name in enumerate("xyz"):
            fh.write(f"{lo[a]:.17g} {hi[a]:.17g} {name}lo {name}hi\n")
        fh.write("\nMasses\n\n1 1.0\n2 1.0\n\nAtoms # bond\n\n")
        np.savetxt(
            fh,
            np.column_stack([np.arange(1, n + 1), np.ones(n), atype, X]),
            fmt=["%d", "%d", "%d", "%.17g", "%.17g", "%.17g"],
        )
        fh.write("\nBonds\n\n")
        np.savetxt(
            fh,
            np.column_stack([np.arange(1, bi.size + 1), bt, bi + 1, bj + 1]),
            fmt="%d",
        )
    names = [f"LJ{k + 1}" for k in range(lengths.size)] + (["CONTACT"] if use_contact else [])
    return {
        "dim": dim,
        "bond_types": nbt,
        "table_names": names,
        "n_bonds": int(bi.size),
        "n_contact_bonds": int(bt.size - sel.size),
        "ranges": ranges,
        "npts": npts,
        "max_length": float(pairs.length.max()),
    }


@dataclass(frozen=True)
class Minimizer:
    """LAMMPS's ``min_style`` and the settings of its ``minimize`` command."""

    style: str  # "cg" or "fire"
    ftol: float  # 2-norm of the (free) force vector to reach
    dmax: float  # largest move of a line-search step (mm)
    timestep: float  # FIRE's time step (unit masses)
    line: str = "quadratic"  # CG's line search
    max_iter: int = 10_000_000


def run_minimize(
    workdir: str, info: dict, minimizer: Minimizer, nprocs: int = 1, timeout: float = 900.0
) -> LammpsResult:
    """Run ``minimize 0 ftol max max`` with ``min_style style``; return timings and positions."""
    style, ftol, dmax, line = minimizer.style, minimizer.ftol, minimizer.dmax, minimizer.line
    timestep, max_iter = minimizer.timestep, minimizer.max_iter
    dim = info["dim"]
    lines = [
        "units lj",
        f"dimension {dim}",
        "boundary f f p" if dim == 2 else "boundary f f f",
        "atom_style bond",
        "atom_modify map array sort 0 0.0",
        "special_bonds lj/coul 1.0 1.0 1.0",
        "read_data plate.data",
        f"bond_style table spline {info['npts']}",
    ]
    for k, name in enumerate(info["table_names"]):
        lines.append(f"bond_coeff {k + 1} bonds.table {name}")
    lines += [
        f"comm_modify cutoff {1.2 * info['max_length'] + 0.5:.6g}",
        "neighbor 0.3 bin",
        "neigh_modify every 1 delay 0 check yes",
        "group fixed type 2",
        "fix hold fixed setforce 0.0 0.0 0.0",
    ]
    if dim == 2:
        lines.append("fix flat all enforce2d")
    lines += [
        "thermo_style custom step pe fnorm fmax",
        "thermo 10000",
        f"timestep {timestep:.6g}",
        f"min_style {style}",
        f"min_modify dmax {dmax:.6g}" + (f" line {line}" if style == "cg" else ""),
        f"minimize 0.0 {ftol:.10g} {max_iter} {max_iter}",
        "write_dump all custom final.dump id x y z modify sort id format float %.17g",
    ]
    with open(os.path.join(workdir, "in.min"), "w") as fh:
        fh.write("\n".join(lines) + "\n")
    cmd = [LMP, "-in", "in.min", "-log", "log.lammps", "-screen", "none", "-nocite"]
    if nprocs > 1:
        cmd = ["mpirun", "--allow-run-as-root", "-np", str(nprocs), "--bind-to", "none"] + cmd
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=workdir, capture_output=True, text=True, timeout=timeout)
    wall = time.perf_counter() - t0
    log = (
        open(os.path.join(workdir, "log.lammps")).read()
        if os.path.exists(os.path.join(workdir, "log.lammps"))
        else ""
    )
    if proc.returncode != 0:
        tail = (log[-1500:] + proc.stdout[-500:] + proc.stderr[-500:]).strip()
        raise RuntimeError(f"lmp failed ({proc.returncode}): {tail}")
    m = re.search(r"Loop time of ([0-9.eE+-]+) on", log)
    loop = float(m.group(1)) if m else float("nan")
    m = re.search(r"Stopping criterion = (.*)", log)
    stop = m.group(1).strip() if m else "?"
    m = re.search(r"Iterations, force evaluations = (\d+) (\d+)", log)
    its, evals = (int(m.group(1)), int(m.group(2))) if m else (-1, -1)
    m = re.search(r"Force two-norm initial, final = \S+ (\S+)", log)
    fn = float(m.group(1)) if m else float("nan")
    data = np.loadtxt(os.path.join(workdir, "final.dump"), skiprows=9)
    data = data[np.argsort(data[:, 0])]
    pos = data[:, 1 : 1 + dim]
    block = log[log.find("Minimization stats") :][:900] if "Minimization stats" in log else ""
    return LammpsResult(style, loop, wall, its, evals, stop, fn, pos, block)
