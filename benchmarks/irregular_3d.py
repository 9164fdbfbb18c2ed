"""3D irregular sets: the homogenised calibration measured on samples of seeds it never saw.

Usage::

    python benchmarks/irregular_3d.py [--poisson 0.18] [--cells 12] [--seeds 100 101]

For each 3D irregular set (``perturbed_simple_cubic`` with disorder 0.3, ``poisson_disc``)
the calibration by homogenisation (:func:`pldem.homogenisation.calibrate_irregular`,
six periodic samples of 10 spacings a side, seeds 0..5) is fitted to E = 2e4 MPa and
f_t = 5 MPa, with the pairs alone and with the many-body term fitted to ``--poisson``;
then fresh samples of ``--cells`` spacings a side and the seeds ``--seeds``
(:func:`pldem.homogenisation.measure`) give E, nu and f_t, printed with their error
against the request, and the time of each step.  The persistent calibration cache is
switched off, so the times are the computation's.  The pairs-alone rows are a test
(``tests/test_irregular.py::test_3d_calibration_holds_on_a_seed_it_never_saw``); the
term's are only here, because they take several minutes.
"""

from __future__ import annotations

import argparse
import os
import time

E, FT = 2.0e4, 5.0
SETS = (("perturbed_simple_cubic", 0.3), ("poisson_disc", 0.0))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--poisson", type=float, default=0.18, help="nu of the many-body fit")
    ap.add_argument("--cells", type=int, default=12, help="spacings a side of a fresh sample")
    ap.add_argument("--seeds", type=int, nargs="+", default=[100, 101], help="fresh seeds")
    ap.add_argument("--term-sets", type=int, default=1, help="sets calibrated with the term")
    args = ap.parse_args(argv)
    os.environ["PLDEM_CACHE_DIR"] = "off"
    from pldem.homogenisation import calibrate_irregular, measure

    print("| set | nu fitted | calibration (s) | seed | E error | nu | f_t error | measure (s) |")
    print("|---|---|---|---|---|---|---|---|")
    for k, (arrangement, disorder) in enumerate(SETS):
        for nu in (None, args.poisson) if k < args.term_sets else (None,):
            t0 = time.perf_counter()
            cal = calibrate_irregular(
                E, FT, arrangement, 1.0, disorder=disorder, dim=3, poisson_ratio=nu
            )
            t_cal = time.perf_counter() - t0
            for seed in args.seeds:
                t0 = time.perf_counter()
                m = measure(cal, seed, dim=3, cells=args.cells)
                print(
                    f"| {arrangement} | {'-' if nu is None else nu} | {t_cal:.0f} | {seed} "
                    f"| {100 * (m.youngs_modulus / E - 1):+.2f} % | {m.poisson_ratio:.4f} "
                    f"| {100 * (m.tensile_strength / FT - 1):+.2f} % "
                    f"| {time.perf_counter() - t0:.0f} |",
                    flush=True,
                )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
