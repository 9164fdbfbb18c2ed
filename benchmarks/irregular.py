"""What an irregular particle set of a million particles costs: generation, pairs, calibration.

Usage::

    python benchmarks/irregular.py [--count 1e6] [--poisson 0.18]

For each 2D irregular set (``perturbed_square`` with disorder 0.3, ``poisson_disc``)
over a square box holding about ``--count`` particles (spacing 1 mm):

* generating the particles (:meth:`pldem.particles.SiteLayout.box`: the seeded
  positions and the polydisperse radii) and finding their pairs within the
  horizon (:func:`pldem.bonds.find_pairs`), each set in a fresh process, with
  the growth of its peak resident memory;
* the calibration by homogenisation (:func:`pldem.homogenisation.calibrate_irregular`)
  with the pairs alone and with the many-body term fitted to ``--poisson``; it runs on
  six periodic samples of 32 spacings a side whatever the body's size, so its cost
  does not grow with the body.  Each is timed in a fresh process state (the
  per-process caches cleared).

Prints a Markdown table per step with the time per particle; timings on a shared
machine are noisy, so read the ratios of one run.
"""

from __future__ import annotations

import argparse
import multiprocessing
import resource
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from pldem.bonds import find_pairs
from pldem.homogenisation import _mean_constants, _unit_sample, calibrate_irregular
from pldem.particles import SiteLayout

DENSITY = {"perturbed_square": 1.0, "poisson_disc": 0.74}  # particles per square spacing


def rss_mb() -> float:
    """Peak resident memory of this process so far (MB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def body(arrangement: str, count: float) -> dict:
    """Generate the set and its pairs; times (s), counts and peak-memory growth (MB).

    Run in a fresh process (:func:`main`), so that the peak resident memory is this
    body's alone.
    """
    side = float(np.sqrt(count / DENSITY[arrangement]))
    before = rss_mb()
    t0 = time.perf_counter()
    particles = SiteLayout(arrangement, 1.0, seed=1, disorder=0.3).box((0.0, 0.0), (side, side))
    t1 = time.perf_counter()
    pairs = find_pairs(particles, 5.0)
    t2 = time.perf_counter()
    return {
        "particles": particles.count,
        "pairs": pairs.count,
        "generate": t1 - t0,
        "pairs_time": t2 - t1,
        "memory": rss_mb() - before,
    }


def calibration(arrangement: str, poisson: float | None) -> float:
    """Wall time (s) of one calibration from empty caches."""
    _mean_constants.cache_clear()
    _unit_sample.cache_clear()
    t0 = time.perf_counter()
    calibrate_irregular(2.0e4, 5.0, arrangement, 1.0, disorder=0.3, poisson_ratio=poisson)
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=float, default=1e6, help="particles of the body")
    ap.add_argument("--poisson", type=float, default=0.18, help="nu of the many-body fit")
    args = ap.parse_args(argv)
    print(f"## An irregular body of about {args.count:.3g} particles (2D, spacing 1 mm)\n")
    print("| set | particles | pairs | generate (s) | pairs (s) | us / particle | memory (MB) |")
    print("|---|---|---|---|---|---|---|")
    spawn = multiprocessing.get_context("spawn")
    for arrangement in DENSITY:
        with ProcessPoolExecutor(max_workers=1, mp_context=spawn) as pool:
            b = pool.submit(body, arrangement, args.count).result()
        per = 1e6 * (b["generate"] + b["pairs_time"]) / b["particles"]
        print(
            f"| {arrangement} | {b['particles']} | {b['pairs']} | {b['generate']:.2f} | "
            f"{b['pairs_time']:.2f} | {per:.2f} | {b['memory']:.0f} |",
            flush=True,
        )
    print("\n## Calibration by homogenisation (six samples, independent of the body)\n")
    print(f"| set | pairs alone (s) | with the term, nu = {args.poisson:g} (s) | ratio |")
    print("|---|---|---|---|")
    for arrangement in DENSITY:
        plain = calibration(arrangement, None)
        term = calibration(arrangement, args.poisson)
        print(f"| {arrangement} | {plain:.1f} | {term:.1f} | {term / plain:.2f} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
