"""``pldem calibrate``: pair-law constants and implied material constants of a lattice.

Usage::

    pldem calibrate --E 2e4 --ft 5 --lattice square --spacing 1 --horizon 5
    pldem calibrate --E 2e4 --Gc 0.05 --lattice triangular --spacing 0.5
    pldem calibrate --E 30000 --ft 3.33 --Gc 0.124 --spacing 5 --thickness 50   # softening
    python -m pldem.cli.calibrate --E 2e4 --ft 5 --nu 0.2      # warns: nu is fixed

``--ft`` (tensile strength, MPa) or ``--Gc`` (fracture energy, N/mm) alone fixes
the breaking point of brittle bonds (the paper's rule), and the other is
reported as implied.  Both together calibrate bonds that soften past their peak
(``--softening``, docs/model.md section 4): the uniform lattice fails at f_t and
separating it across a plane dissipates G_c, with the tail length, the bond
strain at breaking and the spacing against ``l_ch = E G_c / f_t^2``; a
combination the law cannot honour is refused naming the spacing that would
work.  ``K_Ic = sqrt(E G_c)`` is reported too.  Central pair forces fix the
Poisson ratio: a ``--nu`` that differs from the lattice value is reported on a
``warning:`` line, never silently ignored.

Errors (bad or missing values) print ``pldem: error: <one line>`` on stderr and
return 2, without a traceback.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import TYPE_CHECKING, Any

from ..calibration import (
    calibrate,
    calibrate_fracture_energy,
    calibrate_softening,
    fracture_properties,
    lattice_elasticity,
)
from ..homogenisation import CALIBRATION_SEEDS, calibrate_irregular, default_cells
from ..pair_laws import SOFTENING_SHAPES, peak_ratio, work_ratio
from ..particles import ARRANGEMENTS, IRREGULAR, MAX_DISORDER, is_irregular
from . import DefaultsHelpFormatter

if TYPE_CHECKING:
    from ..calibration import Calibration

IRREGULAR_NAMES = IRREGULAR[2] + IRREGULAR[3][:2]

AXES = {"x": 0, "y": 1, "z": 2}
# relative difference below which a requested nu is taken to agree with the lattice
NU_TOLERANCE = 1e-3
_OPTION_NAMES = {
    "tensile_strength": "--ft",
    "fracture_energy": "--Gc",
    "youngs_modulus": "--E",
    "horizon": "--horizon",
    "spacing": "--spacing",
    "poisson": "--poisson",
}


class UsageError(Exception):
    """Bad command line: the message is one line naming the option and value."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # argparse would print usage and exit
        raise UsageError(message)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``pldem calibrate``."""
    p = _Parser(
        prog="pldem calibrate",
        description="Calibrate the Lennard-Jones-like pair law of a lattice from E and "
        "f_t or G_c, and report what the lattice then implies.",
        formatter_class=DefaultsHelpFormatter,
    )
    p.add_argument("--E", type=float, required=True, help="Young's modulus (MPa)")
    p.add_argument("--ft", type=float, help="tensile strength (MPa)")
    p.add_argument("--Gc", type=float, help="fracture energy (N/mm = 1000 J/m^2)")
    p.add_argument(
        "--lattice",
        default="square",
        help=f"one of {', '.join(ARRANGEMENTS + IRREGULAR_NAMES)} (the irregular sets are "
        "calibrated by homogenisation on periodic samples, with --ft)",
    )
    p.add_argument(
        "--disorder", type=float, default=0.3, help="disorder of a perturbed lattice (spacings)"
    )
    p.add_argument("--spacing", type=float, default=1.0, help="nearest spacing (mm)")
    p.add_argument("--horizon", type=float, default=5.0, help="horizon in mean radii")
    p.add_argument("--n", type=float, default=2.0, help="exponent of the pair law (Eq. 11)")
    p.add_argument(
        "--softening",
        default="linear",
        help="branch past the peak with both --ft and --Gc: linear | exponential | "
        "lennard_jones | bilinear | bilinear_fib",
    )
    p.add_argument("--thickness", type=float, default=1.0, help="2D plate thickness (mm)")
    p.add_argument("--nu", type=float, help="desired Poisson ratio (checked, not fitted)")
    p.add_argument(
        "--poisson",
        type=float,
        help="Poisson ratio to fit with the many-body term of Eq. 8 (0..0.45; with --ft)",
    )
    p.add_argument(
        "--plane",
        default="stress",
        help="2D with --poisson: stress (thin plate) or strain (slice of a long body)",
    )
    p.add_argument("--axis", default="x", help="loading axis x|y|z (anisotropic lattices)")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    return p


def _positive(name: str, value: float | None) -> None:
    if value is not None and not (math.isfinite(value) and value > 0):
        raise UsageError(f"{name} must be a positive number, got {value!r}")


def _check(args: argparse.Namespace) -> int:
    """Validate the parsed options; return the axis number."""
    if args.lattice not in ARRANGEMENTS + IRREGULAR_NAMES:
        raise UsageError(
            f"--lattice {args.lattice!r} is not a lattice; choose one of "
            f"{', '.join(ARRANGEMENTS + IRREGULAR_NAMES)}"
        )
    if is_irregular(args.lattice):
        if args.Gc is not None and args.ft is None:
            raise UsageError(
                f"--Gc alone is not calibrated for the irregular {args.lattice} set; give --ft "
                "(alone: brittle bonds; with --Gc: softening ones)"
            )
        if not (math.isfinite(args.disorder) and 0.0 <= args.disorder <= MAX_DISORDER):
            raise UsageError(f"--disorder must be in [0, {MAX_DISORDER}], got {args.disorder!r}")
    for name in ("E", "ft", "Gc", "spacing", "horizon", "n", "thickness"):
        _positive(f"--{name}", getattr(args, name))
    if args.ft is None and args.Gc is None:
        raise UsageError("give the breaking point: --ft (MPa) or --Gc (N/mm)")
    if args.nu is not None and not (math.isfinite(args.nu) and -1.0 < args.nu < 0.5):
        raise UsageError(f"--nu must be in (-1, 0.5), got {args.nu!r}")
    if args.poisson is not None and args.ft is None:
        raise UsageError("--poisson (the many-body term) needs --ft (and --Gc for softening)")
    if args.plane not in ("stress", "strain"):
        raise UsageError(f"--plane {args.plane!r} unknown; choose stress or strain")
    if args.plane == "strain" and args.poisson is None:
        raise UsageError("--plane strain needs --poisson (the many-body term)")
    dim = 3 if args.lattice.replace("perturbed_", "") in ("simple_cubic", "fcc") else 2
    if args.axis not in AXES or AXES[args.axis] >= dim:
        raise UsageError(f"--axis {args.axis!r} is not an axis of a {dim}D lattice")
    if args.softening not in SOFTENING_SHAPES[1:]:
        raise UsageError(
            f"--softening {args.softening!r} is not a branch; choose one of "
            f"{', '.join(SOFTENING_SHAPES[1:])}"
        )
    return AXES[args.axis]


def compute(args: argparse.Namespace) -> tuple[list[tuple[str, str, str]], list[str], dict]:
    """Rows ``(quantity, value, unit)``, warning lines and a JSON-able dict."""
    axis = _check(args)
    try:
        if is_irregular(args.lattice):
            return _compute_irregular(args, axis)
        # the arguments every calibration takes after E and its strength
        lattice = (args.lattice, args.spacing, args.horizon, args.n, args.thickness, axis)
        if args.ft is not None and args.Gc is not None:
            cal = calibrate_softening(
                args.E, args.ft, args.Gc, *lattice, args.softening,
                poisson_ratio=args.poisson, plane=args.plane,
            )  # fmt: skip
        elif args.ft is not None:
            cal = calibrate(args.E, args.ft, *lattice, args.poisson, args.plane)
        else:
            cal = calibrate_fracture_energy(args.E, args.Gc, *lattice)
    except ValueError as exc:
        # name the command-line options rather than the API parameters
        message = str(exc).splitlines()[0]
        for api, option in _OPTION_NAMES.items():
            message = message.replace(api, option)
        message = message.replace("softening = 'linear'", "--softening linear")
        raise UsageError(message) from None
    fp = fracture_properties(cal, args.thickness, axis)
    el = lattice_elasticity(args.lattice, args.spacing, args.horizon, cal.K0, args.thickness)
    R_nn = args.spacing * cal.critical_strain / (peak_ratio(cal.n) - 1.0)
    implied_ft = " (implied)" if args.ft is None else ""
    implied_gc = " (implied)" if args.Gc is None else ""
    rows = [
        ("lattice", cal.arrangement, ""),
        *_pair_rows(cal, ""),
        ("R (nearest bond)", f"{R_nn:.6g}", "mm"),
        ("peak force (nearest bond)", f"{cal.peak_force_nearest:.6g}", "N"),
        *_elastic_rows(cal, args, "nu (lattice)", ""),
        ("shear modulus C_xyxy", f"{el.shear_modulus:.6g}", "MPa"),
        ("anisotropy (Zener)", f"{cal.anisotropy:.6g}", "1 = isotropic"),
        ("f_t" + implied_ft, f"{fp.tensile_strength:.6g}", "MPa"),
        ("G_c" + implied_gc, f"{fp.fracture_energy:.6g}", "N/mm"),
        ("K_Ic = sqrt(E G_c)", f"{fp.toughness:.6g}", "MPa mm^0.5"),
        ("l_ch = E G_c / f_t^2", f"{fp.characteristic_length:.6g}", "mm"),
        ("l_ch / spacing", f"{fp.characteristic_length / cal.spacing:.6g}", ""),
        ("spacing / l_ch", f"{cal.spacing / fp.characteristic_length:.6g}", ""),
    ]
    if cal.volumetric_modulus:
        rows.append(("kappa (many-body term, Eq. 8)", f"{cal.volumetric_modulus:.6g}", "MPa"))
    rows += _bond_rows(cal)
    warnings = []
    if args.nu is not None:
        lattice_nu = cal.poisson_ratio
        if abs(args.nu - lattice_nu) > NU_TOLERANCE * max(abs(lattice_nu), 1e-12):
            warnings.append(
                f"warning: --nu {args.nu:g} ignored: central pair forces fix the Poisson ratio of "
                f"the {cal.arrangement} lattice (horizon {cal.horizon:g}) at {lattice_nu:.6g}"
            )
    if not el.isotropic:
        warnings.append(
            f"note: the {cal.arrangement} lattice is anisotropic (Zener ratio "
            f"{el.anisotropy:.4g}); E and nu are for loading along {args.axis}"
        )
    data: dict[str, Any] = {**cal.as_dict(), **fp.as_dict(), "shear_modulus": el.shear_modulus}
    data["warnings"] = warnings
    return rows, warnings, data


def _pair_rows(cal: Calibration, neighbours: str) -> list[tuple[str, str, str]]:
    """The rows of the pair law's fit: spacing, horizon, neighbours, K0, n, critical strain."""
    return [
        ("spacing", f"{cal.spacing:.6g}", "mm"),
        ("horizon", f"{cal.horizon:.6g}", "mean radii"),
        ("neighbours per particle", f"{cal.bonds_per_particle}", neighbours),
        ("K0 (pair stiffness)", f"{cal.K0:.6g}", "N/mm"),
        ("n (exponent)", f"{cal.n:.6g}", ""),
        ("critical bond strain", f"{cal.critical_strain:.6g}", ""),
    ]


def _bond_rows(cal: Calibration) -> list[tuple[str, str, str]]:
    """Where the bonds break: at the peak (brittle), or the softening branch to ``s_f``."""
    if cal.softening == "none":
        return [("bonds break at", "s_d (peak, Eq. 13)", "brittle")]
    return [
        ("softening branch", cal.softening, "past s_d, to s_f"),
        ("tail (s_f - s_d) / R", f"{cal.tail:.6g}", ""),
        ("bond strain at s_f", f"{cal.final_strain:.6g}", ""),
        ("work to s_f / work to s_d", f"{work_ratio(cal.softening, cal.tail, cal.n):.6g}", ""),
    ]


def _elastic_rows(
    cal: Calibration, args: argparse.Namespace, own: str, note: str
) -> list[tuple[str, str, str]]:
    """The rows of E, nu (the arrangement's ``own`` ratio, or the fitted one) and C_aaaa.

    ``note`` qualifies E and nu (``"samples' mean"``; empty for none).
    """
    name = own if args.poisson is None else "nu (pairs + many-body term)"
    nu_note = note
    if args.plane != "stress":
        nu_note = ", ".join(filter(None, (note, "in-plane (plane strain)")))
    return [
        (
            "E (uniaxial stress)",
            f"{cal.youngs_modulus:.6g}",
            ", ".join(filter(None, ("MPa", note))),
        ),
        (name, f"{cal.poisson_ratio:.6g}", nu_note),
        ("C_aaaa (uniaxial strain)", f"{cal.constrained_modulus:.6g}", "MPa"),
    ]


def _compute_irregular(
    args: argparse.Namespace, axis: int
) -> tuple[list[tuple[str, str, str]], list[str], dict]:
    """Rows, warnings and data of an irregular set (:mod:`pldem.homogenisation`)."""
    disorder = args.disorder if args.lattice.startswith("perturbed_") else 0.0
    dim = 2 if args.lattice in IRREGULAR[2] else 3  # (poisson_disc: the 2D set)
    cal = calibrate_irregular(
        args.E, args.ft, args.lattice, args.spacing, args.horizon, args.n, args.thickness,
        axis, disorder, dim, poisson_ratio=args.poisson, plane=args.plane,
        fracture_energy=args.Gc, softening=args.softening,
    )  # fmt: skip
    fp = fracture_properties(cal, args.thickness, axis)
    seeds = f"{CALIBRATION_SEEDS[0]}..{CALIBRATION_SEEDS[cal.samples - 1]}"
    implied_gc = " (implied)" if args.Gc is None else ""
    if cal.softening == "none":
        strength_note = "MPa, 1 % of the bonds at s_d"
    else:
        strength_note = "MPa, the samples' peak stress"
    rows = [
        ("arrangement", cal.arrangement, ""),
        ("measured by", "homogenisation", f"{cal.samples} periodic samples, seeds {seeds}"),
        ("sample size", f"{default_cells(cal.dim)}", "spacings a side"),
        ("disorder", f"{cal.disorder:g}", "spacings"),
        *_pair_rows(cal, "mean"),
        *_elastic_rows(cal, args, "nu (measured)", "samples' mean"),
        ("anisotropy (Zener)", f"{cal.anisotropy:.6g}", "1 = isotropic"),
        ("f_t", f"{cal.tensile_strength:.6g}", strength_note),
        ("G_c" + implied_gc, f"{fp.fracture_energy:.6g}", "N/mm"),
        ("l_ch = E G_c / f_t^2", f"{fp.characteristic_length:.6g}", "mm"),
        ("l_ch / spacing", f"{fp.characteristic_length / cal.spacing:.6g}", ""),
        *_bond_rows(cal),
    ]
    if args.poisson is not None:
        rows.insert(12, ("kappa (many-body term, Eq. 8)", f"{cal.volumetric_modulus:.6g}", "MPa"))
    warnings = []
    if args.nu is not None and abs(args.nu - cal.poisson_ratio) > NU_TOLERANCE * abs(
        cal.poisson_ratio
    ):
        warnings.append(
            f"warning: --nu {args.nu:g} ignored: central pair forces fix the Poisson ratio of "
            f"the {cal.arrangement} set (measured {cal.poisson_ratio:.6g})"
        )
    data: dict[str, Any] = {**cal.as_dict(), **fp.as_dict(), "warnings": warnings}
    return rows, warnings, data


def _print_table(rows: list[tuple[str, str, str]]) -> None:
    try:
        from rich.table import Table

        from ._console import PipeConsole
    except ImportError:  # rich is a dependency, but keep the command usable without it
        width = max(len(r[0]) for r in rows)
        for q, v, u in rows:
            print(f"{q:<{width}}  {v:>14}  {u}")
        return
    table = Table(title="pldem calibrate")
    table.add_column("quantity")
    table.add_column("value", justify="right")
    table.add_column("unit")
    for r in rows:
        table.add_row(*r)
    PipeConsole(width=100).print(table)


def main(argv: list[str] | None = None) -> int:
    """Run ``pldem calibrate`` with ``argv`` (default ``sys.argv[1:]``); return the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(sys.argv[1:] if argv is None else argv)
        rows, warnings, data = compute(args)
    except UsageError as exc:
        print(f"pldem: error: {exc}", file=sys.stderr)
        return 2
    except SystemExit as exc:  # --help
        return int(exc.code or 0)
    if args.json:
        print(json.dumps(data, indent=2))
    else:
        _print_table(rows)
    for line in warnings:
        print(line, file=sys.stderr if args.json else sys.stdout)
    return 0


if __name__ == "__main__":
    sys.exit(main())
