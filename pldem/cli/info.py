"""``pldem info [CASE]``: what a case builds, without solving it.

Prints particle and pair counts, the calibrated pair-law constants and the
lattice's elastic constants, the degrees of freedom, a memory estimate and the
load stepping.  With no ``CASE`` the embedded default (the paper's cracked
plate) is described.  Bad input prints ``pldem: error: <one line>`` to stderr
and returns 2; no traceback reaches the user (set ``PLDEM_DEBUG=1`` to get one
for an internal error).
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from ..bonds import CutCause
from ..calibration import fracture_properties
from ..case import Case, CaseError, Setup, build_setup, read_case
from ..equilibrium import OpeningControl
from ..homogenisation import CALIBRATION_SEEDS, default_cells
from ..memory import (
    BYTES_PER_ENTRY,
    BYTES_PER_PAIR,
    MemoryEstimate,
    factor_fill,
    format_bytes,
    model_memory,
)
from ..overrides import add_set_option, parse_overrides
from ..pair_laws import peak_ratio, work_ratio
from ._console import PipeConsole


class _UsageError(Exception):
    """Bad command line (argparse would print usage and exit; we print one line)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        raise _UsageError(message)


def _parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="pldem info",
        description="Describe a case (counts, calibration, memory, stepping) without solving it.",
    )
    p.add_argument(
        "case", nargs="?", metavar="CASE", help="case file (.toml); default: the paper's plate"
    )
    add_set_option(p)
    return p


def estimate_memory(setup: Setup) -> MemoryEstimate:
    """Memory estimate of the tangent, its Cholesky factor and the per-pair arrays."""
    return model_memory(setup.model)


def _table(title: str) -> Table:
    t = Table(title=title, title_justify="left", show_header=False, box=None, pad_edge=False)
    t.add_column("quantity", style="bold", no_wrap=True)
    t.add_column("value")
    return t


def _region(region: str | tuple) -> str:
    if isinstance(region, str):
        return region
    # (xmin, xmax, ymin, ymax[, zmin, zmax]): 2D or 3D boxes
    return "box " + ", ".join(
        f"{a} in [{region[2 * k]:g}, {region[2 * k + 1]:g}]"
        for k, a in enumerate("xyz"[: len(region) // 2])
    )


def describe(case: Case, setup: Setup, console: Console) -> None:
    """Print the tables of ``pldem info`` for a built case."""
    model, cal = setup.model, setup.calibration
    parts, pairs = model.particles, model.pairs
    axis = "xyz"[setup.loaded_component]

    units = case.data["units"]
    length, force, stress = (escape(units[k]) for k in ("length", "force", "stress"))
    t = _table(f"Case: {escape(case.title or case.source)}")
    t.add_row("source", escape(case.source))
    t.add_row("units", escape(", ".join(f"{k} {v}" for k, v in case.data["units"].items())))
    g = case.geometry
    shape = (
        "mesh" if g.mesh_path else "outline" if g.outline else "rectangle" if g.dim == 2 else "box"
    )
    if g.bodies:  # the union's bounding box, then what it is made of
        pieces = ["outline"] * bool(g.outline) + [b.shape for b in g.bodies]
        shape = "bounding box of " + " + ".join(pieces)
    lower, upper = setup.bounds  # a mesh body's are known once the mesh is read
    size = " x ".join(f"{u - lo:g}" for lo, u in zip(lower, upper))
    t.add_row("body", f"{size} {length} {escape(shape)}")
    t.add_row("cracks / holes / notches", f"{len(g.cracks)} / {len(g.holes)} / {len(g.notches)}")
    console.print(t)
    console.print()

    bonded = int(np.count_nonzero(pairs.bonded))
    t = _table("Particles and pairs")
    t.add_row("particles", f"{parts.count} ({parts.arrangement}, spacing {parts.spacing:g})")
    if case.particles.irregular:
        ps = case.particles
        disorder = (
            f", disorder {ps.disorder:g} spacings" if ps.arrangement != "poisson_disc" else ""
        )
        t.add_row("  seed", f"{ps.seed}{disorder}")
        t.add_row(
            "  radii (half the mean distance to the 2 dim nearest)",
            f"{parts.radii.min():.4g}..{parts.radii.max():.4g} {length}",
        )
    t.add_row("pairs", f"{pairs.count}")
    t.add_row("  bonded", f"{bonded}")
    t.add_row("  contact-only", f"{pairs.count - bonded}")
    boundary = "mesh surface" if g.mesh_path else "outline" if g.outline else "boundary"
    for cause, count in pairs.contact_only_by_cause().items():
        if cause is CutCause.BOUNDARY and not (g.mesh_path or g.outline or g.bodies) and count == 0:
            continue  # a rectangle/box has no boundary that could cut a bond
        if cause in (CutCause.RIGID, CutCause.COHESIONLESS, CutCause.CONTACT) and count == 0:
            continue  # no rigid body; a body with bonds; the contact search adds pairs in a run
        what = (
            boundary
            if cause is CutCause.BOUNDARY
            else "rigid bodies"
            if cause is CutCause.RIGID
            else cause.name.lower()
        )
        t.add_row(f"    {what}", f"{count}")
    t.add_row("bonds per bulk particle", f"{cal.bonds_per_particle}")
    t.add_row(
        "horizon", f"{cal.horizon:g} mean radii = {cal.horizon * parts.spacing / 2:g} {length}"
    )
    if setup.contact is not None:  # [contact] search = true
        skin = setup.contact.skin
        rule = f"skin {skin:g} {length}, rebuilt per {skin / 2:g} {length} moved"
        t.add_row("contact search", rule)
    t.add_row("DOFs", f"{model.n_dofs}")
    t.add_row("  free", f"{model.layout.free.size}")
    t.add_row("  prescribed", f"{model.layout.prescribed.size}")
    console.print(t)
    console.print()

    t = Table(title="Supports", title_justify="left", box=None, pad_edge=False)
    for col in ("name", "region", "particles", f"prescribed ({length} at full load)"):
        t.add_column(col)
    for s, sup in zip(model.constraints, case.supports):
        comps = ", ".join(f"{'xyz'[c]} = {v:g}" for c, v in zip(s.components, s.values))
        t.add_row(escape(s.name), escape(_region(sup.region)), str(s.indices.size), comps)
    console.print(t)
    console.print()
    if model.loads is not None:
        t = Table(title="Forces", title_justify="left", box=None, pad_edge=False)
        for col in (
            "name",
            "region",
            "particles",
            "given",
            f"resultant ({force} at full load)",
            "scaling",
        ):
            t.add_column(col)
        for term, f in zip(model.loads.terms, case.forces):
            shown = ", ".join(f"{'xyz'[c]} = {v:g}" for c, v in enumerate(f.vector) if v)
            total = ", ".join(f"{'xyz'[c]} = {v:.6g}" for c, v in enumerate(term.forces.sum(0)))
            scaling = "proportional" if f.proportional else f"constant (ramp {f.ramp:g})"
            count = int(np.count_nonzero(np.any(term.forces != 0.0, axis=1)))
            t.add_row(
                escape(f.name), escape(_region(f.region)), str(count), f"{f.kind}: {shown}",
                total, scaling,
            )  # fmt: skip
        console.print(t)
        if not np.any(model.layout.prescribed_values) and model.loads.drives:
            console.print(
                "load control: the load factor scales the forces (docs/model.md, section 12)"
            )
        console.print()

    L = parts.spacing
    R = float(model.law.well_distance(L))
    t = _table("Calibration (pair law and the lattice it gives)")
    if cal.method == "homogenisation":
        t.add_row(
            "measured by",
            f"homogenisation: {cal.samples} periodic samples of {default_cells(cal.dim)} "
            "spacings a side "
            f"(seeds {CALIBRATION_SEEDS[0]}..{CALIBRATION_SEEDS[cal.samples - 1]}): E, nu "
            "(affine strain + periodic fluctuation), f_t (uniaxial stress, 1 % of bonds at s_d)",
        )
    t.add_row("K0 (pair stiffness)", f"{cal.K0:.6g} {force}/{length}")
    t.add_row("critical strain (s_d - R) / L", f"{cal.critical_strain:.6g}")
    t.add_row("n", f"{cal.n:g}")
    t.add_row("nearest bond: L, R, s_d", f"{L:g}, {R:.6g}, {peak_ratio(cal.n) * R:.6g} {length}")
    t.add_row("nearest bond: peak force", f"{cal.peak_force_nearest:.6g} {force}")
    t.add_row(f"Young's modulus E ({axis})", f"{cal.youngs_modulus:.6g} {stress}")
    if cal.volumetric_modulus:
        plane = " in-plane" if case.material.plane == "strain" else ""
        t.add_row(f"Poisson ratio (pairs + many-body term{plane})", f"{cal.poisson_ratio:.4f}")
        t.add_row("kappa (many-body term, Eq. 8)", f"{cal.volumetric_modulus:.6g} {stress}")
    else:
        what = "measured" if cal.method == "homogenisation" else "lattice"
        t.add_row(f"Poisson ratio ({what})", f"{cal.poisson_ratio:.4f}")
        if case.material.poisson is not None:
            t.add_row("Poisson ratio (material, informational)", f"{case.material.poisson:g}")
    t.add_row("constrained modulus C_aaaa", f"{cal.constrained_modulus:.6g} {stress}")
    t.add_row("anisotropy (Zener, 1 = isotropic)", f"{cal.anisotropy:.4f}")
    fp = fracture_properties(cal)
    given = case.material
    both = given.tensile_strength is not None and given.fracture_energy is not None
    implied_ft = "" if given.tensile_strength is not None else " (implied)"
    implied_gf = "" if given.fracture_energy is not None else " (implied)"
    t.add_row("tensile strength f_t" + implied_ft, f"{cal.tensile_strength:.6g} {stress}")
    t.add_row("fracture energy G_f" + implied_gf, f"{fp.fracture_energy:.6g} {force}/{length}")
    t.add_row("l_ch = E G_f / f_t^2", f"{fp.characteristic_length:.6g} {length}")
    t.add_row("spacing / l_ch", f"{parts.spacing / fp.characteristic_length:.4g}")
    if both:
        law = model.law
        t.add_row(
            "softening branch",
            f"{cal.softening}, tail (s_f - s_d)/R = {cal.tail:.6g}, "
            f"{'damage (irreversible)' if law.irreversible else 'reversible'}",
        )
        t.add_row("nearest bond: s_f, strain at s_f", f"{law.break_ratio * R:.6g} {length}, "
                  f"{cal.final_strain:.6g}")  # fmt: skip
        t.add_row("work to s_f / work to s_d", f"{work_ratio(cal.softening, cal.tail, cal.n):.6g}")
    else:
        t.add_row("bonds break at", "s_d (the paper's brittle rule, no softening)")
    console.print(t)
    console.print()

    mem = estimate_memory(setup)
    fill = factor_fill(model.layout.free.size)
    t = _table("Memory estimate")
    t.add_row(
        "tangent", f"{mem.tangent_nnz} nonzeros x {BYTES_PER_ENTRY} B = {format_bytes(mem.tangent)}"
    )
    t.add_row(
        "Cholesky factor",
        f"~{mem.factor_nnz:.3g} nonzeros x {BYTES_PER_ENTRY} B = {format_bytes(mem.factor)} "
        f"(fill {fill:.2f} x tangent)",
    )
    t.add_row(
        "pair arrays", f"{pairs.count} pairs x ~{BYTES_PER_PAIR} B = {format_bytes(mem.pairs)}"
    )
    t.add_row("total", f"~{format_bytes(mem.total)}")
    console.print(t)
    console.print(
        "  (factor fill = max(1, 0.6 log2(free DOFs) - 4.1), fitted to CHOLMOD nested-dissection"
        " factors of square lattices, horizon 5; AMG needs far less, SuperLU more)"
    )
    console.print()

    lf = setup.load_factors
    loaded = next(s for s in model.constraints if s.name == setup.loaded_set)
    inc = np.diff(np.concatenate([[0.0], lf]))
    t = _table("Load stepping")
    loads = model.loads
    if loads is not None and loads.drives and not np.any(model.layout.prescribed_values):
        value = loads.magnitude()  # load control: the steps scale the forces
        unit = force
        t.add_row("load", f"the proportional forces, P = {value:.6g} {unit} at full load")
    else:
        unit = length
        value = dict(zip(loaded.components, loaded.values))[setup.loaded_component]
        t.add_row(
            "loaded set",
            escape(f"'{setup.loaded_set}', {axis} displacement {value:g} at full load"),
        )
    if setup.dynamics is not None:  # an explicit run: time, not load steps
        dyn, o = setup.dynamics, setup.dynamics.options
        t.add_row("explicit run", f"{dyn.n_steps} steps of {dyn.dt:.4g} s to {o.duration:.4g} s")
        t.add_row("load factor", f"{dyn.rate:.4g} per s: {dyn.rate * o.duration:.4g} at the end")
        t.add_row("damping", f"viscous {o.viscous_damping:g} 1/s, local {o.local_damping:g}")
        t.add_row("rows", f"{dyn.record_steps.size}, every {dyn.record_every} steps")
        t.add_row("fracture", "each bond in the step it passes s_break" if setup.fracture.enabled
                  else "disabled")  # fmt: skip
        every = setup.output.every // dyn.record_every
        t.add_row("output", escape(f"{setup.output.directory} (VTU every {every} row(s))"))
        console.print(t)
        return
    ctrl = setup.control
    if ctrl is None:
        t.add_row("steps", f"{lf.size} (load factor {lf[0]:.4g} ... {lf[-1]:.4g})")
        t.add_row(
            "increment",
            f"{inc.min():.4g} ... {inc.max():.4g} = {inc.min() * value:.4g} ... "
            f"{inc.max() * value:.4g} {unit}",
        )
    else:
        if isinstance(ctrl, OpeningControl):
            what = f"opening of particles {ctrl.a} -> {ctrl.b} along {tuple(ctrl.direction)}"
        else:
            what = "the displacement w conjugate to the proportional forces (Eq. F4)"
        t.add_row("control", f"{what}; the load factor is solved for")
        t.add_row("steps", f"{lf.size} (opening {lf[0]:.4g} ... {lf[-1]:.4g} {length})")
    st = setup.stepping
    t.add_row(
        "stepping",
        "fixed targets"
        if st.mode == "fixed"
        else f"event-driven (tolerance {st.event_tolerance:g})",
    )
    t.add_row("cutbacks allowed", f"{st.max_cutbacks}")
    fr = setup.fracture
    t.add_row(
        "fracture",
        f"{fr.strategy}, batch tolerance {fr.batch_tolerance:g}, <= {fr.max_rounds} rounds/step"
        if fr.enabled
        else "disabled",
    )
    t.add_row("linear solver", escape(f"{setup.linear_solver}"))
    nw = setup.newton
    t.add_row(
        "Newton",
        f"rtol {nw.rtol:g}, utol {nw.utol:g}, <= {nw.max_iterations} it, {nw.tangent} tangent",
    )
    t.add_row(
        "output", escape(f"{setup.output.directory} (VTU every {setup.output.every} step(s))")
    )
    console.print(t)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``pldem info``; returns the exit code (0 ok, 2 bad input)."""
    try:
        args = _parser().parse_args(argv)
    except _UsageError as exc:
        print(f"pldem: error: {exc}", file=sys.stderr)
        return 2
    except SystemExit as exc:  # --help
        return int(exc.code or 0)
    try:
        case = read_case(args.case, parse_overrides(args.set))
        setup = build_setup(case)
        for note in setup.notes:
            print(f"pldem: warning: {note}", file=sys.stderr)
        describe(case, setup, PipeConsole(highlight=False, soft_wrap=False))
    except BrokenPipeError:
        raise  # stdout closed by its reader: pldem.cli.main ends quietly
    except CaseError as exc:
        print(f"pldem: error: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:  # a bug, not bad input: still one line unless debugging
        if os.environ.get("PLDEM_DEBUG"):
            raise
        msg = " ".join(f"{type(exc).__name__}: {exc}".split())
        print(f"pldem: internal error (set PLDEM_DEBUG=1 for a traceback): {msg}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
