"""Winkler's L-panel with Poisson's ratio 0.18 on irregular particle sets: three seeds.

Runs ``cases/validation/winkler_l_panel_irregular.toml`` (softening bonds with f_t and
G_f, many-body term, perturbed square set) for each seed, draws the broken bonds of
every seed over one outline of the panel and their load-displacement curves against the
measured series A curve, and prints one row per seed: the peak load and its displacement, the bonds
broken, where the crack meets the left edge and the run time.

    PYTHONPATH=. python3 scripts/l_panel_seeds.py --stop-below 0  # seeds 1 2 3, 10 mm, to 1 mm
    PYTHONPATH=. python3 scripts/l_panel_seeds.py --spacing 5     # the finer set

Each seed's results are also kept in ``--results`` (an ``.npz`` per seed), and
``--plot-only`` redraws the picture from them without running.
"""

from __future__ import annotations

import argparse
import re
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
CASE = ROOT / "cases" / "validation" / "winkler_l_panel_irregular.toml"
IMAGE = ROOT / "docs" / "images" / "validation_panel_irregular_seeds.png"
MEASURED = Path("/work/shared/experiments/winkler_l_panel_series_a.csv")
OUTLINE = np.array([[0, 0], [250, 0], [250, 250], [500, 250], [500, 500], [0, 500], [0, 0]])
CORNER = (250.0, 250.0)


def case_text(
    seed: int,
    spacing: float | None = None,
    steps: int | None = None,
    displacement: float | None = None,
    path: Path = CASE,
) -> str:
    """The shipped case's text with its seed (and optionally spacing, steps, load) replaced.

    A new spacing also scales the load region (the case's at 10 mm): the sites of the arm's
    face row and of the row above it under the 20 mm plate, x in 460 - 0.4 a .. 480 + 0.4 a,
    y <= 250 + 1.3 a (a the spacing).
    """
    text = path.read_text()

    def sub(pattern: str, value: str) -> None:
        nonlocal text
        text, n = re.subn(pattern, value, text, count=1, flags=re.MULTILINE)
        if n != 1:
            raise ValueError(f"{path}: no line matches {pattern!r}")

    sub(r"^seed = \d+", f"seed = {seed}")
    if spacing is not None:
        sub(r"^spacing = [0-9.]+", f"spacing = {spacing:g}")
        sub(
            r"xmin = 456\.0, xmax = 484\.0, ymin = 249\.0, ymax = 263\.0",
            f"xmin = {460 - 0.4 * spacing:g}, xmax = {480 + 0.4 * spacing:g}, "
            f"ymin = 249.0, ymax = {250 + 1.3 * spacing:g}",
        )
    if steps is not None:
        sub(r"^steps = \d+", f"steps = {steps}")
    if displacement is not None:
        sub(r"displacement = \{ y = [0-9.eE+-]+ \}", f"displacement = {{ y = {displacement:g} }}")
    return text


@dataclass
class SeedResult:
    """One seed's run: curve (mm, N), broken bonds in breaking order, run time (s)."""

    seed: int
    spacing: float
    displacement: np.ndarray
    reaction: np.ndarray
    reaction_before_fracture: np.ndarray
    broken: np.ndarray  # [k, 2, 2]: the end points of each broken bond, in breaking order
    seconds: float
    stopped: str

    @property
    def midpoints(self) -> np.ndarray:
        return self.broken.mean(axis=1)

    def peak(self) -> tuple[float, float]:
        """Peak load (N, the largest load before a step's removals) and its displacement."""
        k = int(np.argmax(self.reaction_before_fracture))
        return float(self.reaction_before_fracture[k]), float(self.displacement[k])

    def left_edge(self) -> tuple[float, float] | None:
        """Range of y of the broken bonds' midpoints within two spacings of the left edge."""
        mid = self.midpoints
        near = mid[mid[:, 0] < 2 * self.spacing]
        if near.size == 0:
            return None
        return float(near[:, 1].min()), float(near[:, 1].max())

    def save(self, path: Path) -> None:
        np.savez(path, **{k: getattr(self, k) for k in self.__dataclass_fields__})

    @classmethod
    def load(cls, path: Path) -> SeedResult:
        with np.load(path) as z:
            d = {k: z[k] for k in z.files}
        for k in ("seed",):
            d[k] = int(d[k])
        for k in ("spacing", "seconds"):
            d[k] = float(d[k])
        d["stopped"] = str(d["stopped"])
        return cls(**d)


def run_seed(text: str, seed: int, stop_below: float = 0.0, verbose: bool = False) -> SeedResult:
    """Run the case ``text`` in this process (no output directory is written).

    ``stop_below`` > 0 ends the run after the peak once the load has fallen below that
    fraction of it (a brittle panel is then cut through; the rest of the curve is
    the contact of the crack faces).
    """
    from pldem.case import build_setup, parse_case

    start = time.perf_counter()
    setup = build_setup(parse_case(text, source=f"<seed {seed}>"))
    runner = setup.make_runner()
    hist = []
    peak = 0.0
    for rec, _ in runner.steps():
        hist.append(rec)
        peak = max(peak, rec.reaction_before_fracture, rec.reaction)
        if verbose:
            print(
                f"  seed {seed} step {rec.step}: u = {rec.displacement:.4f} mm, "
                f"F = {rec.reaction:.0f} N (before removals {rec.reaction_before_fracture:.0f}),"
                f" broken {rec.broken_bonds}, {time.perf_counter() - start:.0f} s",
                flush=True,
            )
        if stop_below > 0 and rec.broken_bonds and rec.reaction < stop_below * peak:
            break
    seconds = time.perf_counter() - start
    x = setup.model.particles.positions
    ij = np.array([(r.i, r.j) for r in runner.removals], dtype=int).reshape(-1, 2)
    return SeedResult(
        seed=seed,
        spacing=float(setup.model.particles.spacing),
        displacement=np.array([h.displacement for h in hist]),
        reaction=np.array([h.reaction for h in hist]),
        reaction_before_fracture=np.array([h.reaction_before_fracture for h in hist]),
        broken=x[ij][:, :, :2],
        seconds=seconds,
        stopped=str(runner.stopped_reason or ""),
    )


def table(results: list[SeedResult]) -> str:
    """Markdown table: one row per seed."""
    lines = [
        "| seed | peak (N) | at (mm) | bonds broken | first broken bond (midpoint, mm) "
        "| crack at the left edge: y (mm) | run time (s) |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in results:
        peak, at = r.peak()
        first = r.midpoints[0] if len(r.broken) else None
        edge = r.left_edge()
        lines.append(
            f"| {r.seed} | {peak:.0f} | {at:.3f} | {len(r.broken)} | "
            + ("-" if first is None else f"({first[0]:.0f}, {first[1]:.0f})")
            + " | "
            + ("not reached" if edge is None else f"{edge[0]:.0f} to {edge[1]:.0f}")
            + f" | {r.seconds:.0f} |"
        )
    return "\n".join(lines)


def plot(results: list[SeedResult], image: Path, measured: Path = MEASURED) -> None:
    """Crack paths of every seed over one outline, and the load-displacement curves."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    colours = ["tab:red", "tab:blue", "tab:green", "tab:purple", "tab:orange"]
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(12, 5.6), gridspec_kw={"width_ratios": [1, 1.1]})
    ax.plot(OUTLINE[:, 0], OUTLINE[:, 1], "k-", lw=1.2)
    ax.fill_between([-5, 255], -5, 25, color="0.85", zorder=0, label="clamped (y <= 25)")
    ax.plot([460, 480], [250, 250], color="k", lw=5, solid_capstyle="butt", label="load plate")
    for r, c in zip(results, colours):
        ax.add_collection(LineCollection(list(r.broken), colors=c, linewidths=1.0, alpha=0.8))
        mid = r.midpoints
        ax.plot(
            mid[:, 0], mid[:, 1], ".", ms=2.5, color=c, label=f"seed {r.seed} ({len(mid)} bonds)"
        )
    ax.plot(*CORNER, "k+", ms=10)
    ax.set_aspect("equal")
    ax.set_xlim(-15, 515)
    ax.set_ylim(-15, 515)
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    spacing = results[0].spacing if results else 0
    ax.set_title(f"Broken bonds, perturbed square set, spacing {spacing:g} mm")
    ax.legend(loc="lower right", fontsize=8)

    if measured.exists():
        dm, Fm = np.loadtxt(measured, delimiter=",", skiprows=1).T
        bx.plot(dm, Fm / 1e3, "k-", lw=1.5, label="measured (series A)")
    for r, c in zip(results, colours):
        d = np.r_[0.0, np.repeat(r.displacement, 2)]
        F = np.r_[0.0, np.c_[r.reaction_before_fracture, r.reaction].ravel()]
        bx.plot(d, F / 1e3, "-", color=c, lw=1.0, label=f"seed {r.seed}")
    bx.set_xlim(0, 1.0)
    bx.set_ylim(0, None)
    bx.set_xlabel("load-point displacement (mm)")
    bx.set_ylabel("load (kN)")
    bx.set_title("f_t, G_f and nu = 0.18: load-displacement")
    bx.legend(fontsize=8)
    bx.grid(alpha=0.3)
    fig.tight_layout()
    image.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(image, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    parser.add_argument("--spacing", type=float, help="mm (default: the case's)")
    parser.add_argument("--steps", type=int, help="load steps (default: the case's)")
    parser.add_argument("--displacement", type=float, help="mm at full load (default: the case's)")
    parser.add_argument("--case", type=Path, default=CASE)
    parser.add_argument("--image", type=Path, default=IMAGE)
    parser.add_argument("--measured", type=Path, default=MEASURED)
    parser.add_argument(
        "--results", type=Path, default=Path("out/l_panel_seeds"), help="one .npz per seed"
    )
    parser.add_argument(
        "--stop-below",
        type=float,
        default=0.03,
        help="end a run once the load is below this fraction of its peak (0: never)",
    )
    parser.add_argument("--verbose", action="store_true", help="print every load step")
    parser.add_argument("--plot-only", action="store_true", help="redraw from --results")
    args = parser.parse_args(argv)

    args.results.mkdir(parents=True, exist_ok=True)
    results = []
    for seed in args.seeds:
        path = args.results / f"seed_{seed}.npz"
        if args.plot_only:
            results.append(SeedResult.load(path))
            continue
        text = case_text(seed, args.spacing, args.steps, args.displacement, args.case)
        r = run_seed(text, seed, args.stop_below, args.verbose)
        r.save(path)
        results.append(r)
        peak, at = r.peak()
        print(
            f"seed {seed}: peak {peak:.0f} N at {at:.3f} mm, {len(r.broken)} bonds broken, "
            f"{r.seconds:.0f} s {r.stopped}",
            flush=True,
        )
    print(table(results))
    plot(results, args.image, args.measured)
    print(f"wrote {args.image}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
