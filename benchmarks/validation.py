"""Validation study: the cases of cases/validation/ at three spacings, tables and figures.

Usage::

    python benchmarks/validation.py run    --out /tmp/validation   # one run at a time
    python benchmarks/validation.py report --out /tmp/validation   # tables + docs/images/

``run`` writes each case at spacings 10, 5 and 2.5 mm (and each softening branch asked
for) as a case file, with the notch of the beam kept between two particle columns, and
runs it with ``pldem run`` (skipping finished runs; the 2.5 mm runs take 15-30 min on
two cores).  ``report`` prints the objectivity and validation tables of
docs/validation.md (peaks, dissipation, their change between a spacing and half of it,
wall time, Newton iterations per step) and draws the curves against the measurement and
the crack pictures into docs/images/.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
CASES = {"beam": "petersson_beam.toml", "panel": "winkler_l_panel.toml"}
MEASURED = Path("/work/shared/experiments/winkler_l_panel_series_a.csv")
SPACINGS = (10.0, 5.0, 2.5)
SIGN = {"beam": -1.0, "panel": 1.0}  # the beam is pushed down


def case_text(case: str, spacing: float, softening: str) -> str:
    """The validation case at ``spacing`` (mm) with the softening branch ``softening``."""
    text = (ROOT / "cases" / "validation" / CASES[case]).read_text()
    text = re.sub(r"(?m)^spacing = [0-9.]+", f"spacing = {spacing:g}", text)
    text = re.sub(r'(?m)^softening = "\w+"', f'softening = "{softening}"', text)
    text = re.sub(r"(?m)^steps = \d+", "steps = 200", text)
    text = re.sub(r"(?m)^every = \d+", "every = 10", text)
    if case == "beam":  # the notch plane between the two columns next to mid-span
        x = 1050.0 + spacing / 2
        text = re.sub(r"start = \[[0-9.]+, -1.0\]", f"start = [{x:g}, -1.0]", text)
        text = re.sub(r"end = \[[0-9.]+, 99.999\]", f"end = [{x:g}, 99.999]", text)
    return text


def name(case: str, softening: str, spacing: float) -> str:
    return f"{case}_{softening}_{spacing:g}"


def run(out: Path, branches: list[str]) -> None:
    out.mkdir(parents=True, exist_ok=True)
    for softening in branches:
        for case in CASES:
            for a in SPACINGS:
                tag = name(case, softening, a)
                if (out / tag / "done").exists():
                    continue
                path = out / f"{tag}.toml"
                path.write_text(case_text(case, a, softening))
                t0 = time.perf_counter()
                cmd = [sys.executable, "-m", "pldem", "run", str(path), "-o", str(out / tag)]
                code = subprocess.call(cmd + ["-q", "--force"])
                wall = time.perf_counter() - t0
                (out / tag / "done").write_text(f"{code} {wall:.1f}\n")
                print(f"{tag}: exit {code}, {wall:.0f} s", flush=True)


def summary(directory: Path, sign: float) -> dict | None:
    from pldem.output import read_csv_columns

    if not (directory / "history.csv").exists():
        return None
    h = read_csv_columns(directory / "history.csv")
    d, F = sign * h["displacement"], sign * h["reaction"]
    k = int(np.argmax(F))
    left = h["external_work"] - h["energy"] - h["dissipated"] - h["released"]
    done = directory / "done"
    fields = done.read_text().split() if done.exists() else []
    wall = float(fields[1]) if len(fields) > 1 else float("nan")
    return {
        "d": d,
        "F": F,
        "peak": float(F[k]),
        "at": float(d[k]),
        "D": float(h["dissipated"][-1]),
        "end": float(d[-1]),
        "balance": float(np.abs(left).max() / max(h["external_work"][-1], 1e-300)),
        "newton": float(h["newton_iterations"][1:].mean()),
        "indefinite": int(np.count_nonzero(h["not_positive_definite"])),
        "steps": int(h["step"].size - 1),
        "wall": wall,
    }


def report(out: Path, branches: list[str], images: Path) -> None:
    rows = []
    for softening in branches:
        for case in CASES:
            prev = None
            for a in SPACINGS:
                s = summary(out / name(case, softening, a), SIGN[case])
                if s is None or s["end"] < 0.999:
                    prev = None
                    continue
                dp = f"{100 * (s['peak'] / prev['peak'] - 1):+.1f} %" if prev else ""
                dd = f"{100 * (s['D'] / prev['D'] - 1):+.1f} %" if prev else ""
                rows.append(
                    f"| {case} | {softening} | {a:g} | {s['peak']:.0f} | {s['at']:.3f} | {dp} "
                    f"| {s['D']:.0f} | {dd} | {s['newton']:.2f} | {s['indefinite']} "
                    f"| {s['balance']:.1e} | {s['wall']:.0f} |"
                )
                prev = s
    print(
        "| case | branch | spacing (mm) | peak (N) | at (mm) | peak change | dissipated at 1 mm "
        "(N mm) | change | Newton / step | indefinite steps | energy left / work | wall (s) |"
    )
    print("|" + "---|" * 12)
    print("\n".join(rows))
    figures(out, branches, images)


def figures(out: Path, branches: list[str], images: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    images.mkdir(parents=True, exist_ok=True)
    titles = {
        "beam": "Petersson beam: load against mid-span deflection",
        "panel": "Winkler L-panel (series A): load against load-point displacement",
    }
    for case in CASES:
        fig = Figure(figsize=(6.4, 4.4), dpi=120)
        FigureCanvasAgg(fig)
        ax = fig.add_subplot()
        if case == "panel" and MEASURED.exists():
            dm, Fm = np.loadtxt(MEASURED, delimiter=",", skiprows=1).T
            ax.plot(dm, Fm, "-", lw=2.4, color="0.3", label="measured (Winkler 2001, series A)")
        styles = {"exponential": "-", "linear": "--", "bilinear": "-.", "bilinear_fib": ":"}
        colors = {10.0: "tab:orange", 5.0: "tab:blue", 2.5: "tab:green"}
        for softening in branches:
            for a in SPACINGS:
                s = summary(out / name(case, softening, a), SIGN[case])
                if s is None:
                    continue
                ax.plot(s["d"], s["F"], styles.get(softening, ":"), color=colors[a], lw=1.3,
                        label=f"pldem, {softening}, spacing {a:g} mm")  # fmt: skip
        ax.set_xlabel("displacement (mm)")
        ax.set_ylabel("load (N)")
        ax.set_title(titles[case], fontsize=10)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(images / f"validation_{case}_curve.png")
        window = (950.0, 1150.0) if case == "beam" else None  # the beam: around the notch
        crack(out / name(case, branches[0], SPACINGS[-1]), images / f"validation_{case}_crack.png",
              f"{titles[case].split(':')[0]}: damage at 1 mm ({branches[0]}, 2.5 mm)",
              window)  # fmt: skip


def crack(directory: Path, png: Path, title: str, window: tuple | None = None) -> None:
    """Particles coloured by damage (the broken fraction of their bonds) in the last VTU.

    ``window`` (xmin, xmax) in mm crops the picture to that range of x.
    """
    import meshio
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    vtus = sorted((directory / "vtu").glob("step_*.vtu"))
    if not vtus:
        return
    mesh = meshio.read(vtus[-1])
    x = mesh.points[:, :2]
    damage = mesh.point_data["damage"]
    if window is not None:
        keep = (x[:, 0] >= window[0]) & (x[:, 0] <= window[1])
        x, damage = x[keep], damage[keep]
    aspect = np.ptp(x[:, 1]) / np.ptp(x[:, 0])
    fig = Figure(figsize=(7.0, max(2.2, 6.0 * aspect + 1.0)), dpi=120)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    order = np.argsort(damage)
    dots = ax.scatter(x[order, 0], x[order, 1], c=damage[order], s=0.6 if x.shape[0] > 2e4 else 3,
                      cmap="inferno_r", vmin=0.0, vmax=0.3, linewidths=0)  # fmt: skip
    fig.colorbar(dots, ax=ax, label="broken fraction of bonds", shrink=0.8)
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(png)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("action", choices=("run", "report"))
    p.add_argument("--out", type=Path, default=Path("validation_runs"))
    p.add_argument("--branches", default="exponential,linear", help="comma-separated")
    p.add_argument("--images", type=Path, default=ROOT / "docs" / "images")
    args = p.parse_args(argv)
    branches = [b for b in args.branches.split(",") if b]
    if args.action == "run":
        run(args.out, branches)
    else:
        report(args.out, branches, args.images)
    return 0


if __name__ == "__main__":
    sys.exit(main())
