"""Cost of the boundary rule (pldem.boundary) next to the pair search it follows.

    python benchmarks/boundary_cut.py [--sizes2d 5e4,2e5,7.5e5] [--sizes3d 2e4,1.2e5]

For each size it builds, with the lattice on the boundary (the costliest case: every
boundary particle's bonds touch it),

* 2D: the L-panel outline of tests/test_boundary.py (500 mm, spacing chosen for the size),
* 3D: an L-shaped block of unit hexahedra (30 x 30 x 20 cells minus a quadrant) filled
  with a simple-cubic lattice,

and prints the times of the site selection, of ``find_pairs`` and of
``bonds_leaving``, their ratio and the number of bonds cut.  Nothing here asserts a
time; the machine's load shows in the ratios less than in the times.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from pldem.bonds import find_pairs
from pldem.boundary import bonds_leaving, in_body, ring_region
from pldem.mesh_particles import MeshBody, fill_mesh, mesh_region
from pldem.particles import SiteLayout, lattice_box

L_RING = [[0.0, 0.0], [250.0, 0.0], [250.0, 250.0], [500.0, 250.0], [500.0, 500.0], [0.0, 500.0]]


def _sizes(text: str, flag: str) -> list[float]:
    try:
        return [float(s) for s in text.split(",") if s.strip()]
    except ValueError:
        print(f"boundary_cut.py: error: {flag}: not a list of numbers: {text!r}", file=sys.stderr)
        raise SystemExit(2) from None


def l_block(cells: int) -> MeshBody:
    """Unit hexahedra of a cells x cells x (2 cells / 3) block minus the x, y > cells/2 quadrant."""
    n = (cells, cells, max(1, 2 * cells // 3))
    g = np.stack(np.meshgrid(*(np.arange(k + 1.0) for k in n), indexing="ij"), -1).reshape(-1, 3)
    ny, nz = n[1] + 1, n[2] + 1
    i, j, k = (a.ravel() for a in np.meshgrid(*(np.arange(m) for m in n), indexing="ij"))

    def node(a, b, c):
        return (a * ny + b) * nz + c

    corners = [
        (0, 0, 0),
        (1, 0, 0),
        (1, 1, 0),
        (0, 1, 0),
        (0, 0, 1),
        (1, 0, 1),
        (1, 1, 1),
        (0, 1, 1),
    ]
    hexes = np.stack([node(i + a, j + b, k + c) for a, b, c in corners], axis=1)  # VTK order
    keep = ~((i + 0.5 > cells / 2) & (j + 0.5 > cells / 2))
    return MeshBody(g, (("hexahedron", hexes[keep]),), ())


def measure(kind: str, size: float) -> dict:
    t0 = time.perf_counter()
    if kind == "2D outline":
        spacing = 500.0 / round(np.sqrt(size / 0.75))
        region = ring_region([L_RING])
        lattice = lattice_box("square", (0.0, 0.0), (500.0, 500.0), spacing)
        particles = lattice.subset(in_body(region, lattice.positions, spacing))
    else:
        mesh = l_block(30)
        spacing = 1.0 / round((size / (0.75 * 30 * 30 * 20)) ** (1.0 / 3.0))
        region = mesh_region(mesh)
        particles = fill_mesh(mesh, SiteLayout("simple_cubic", spacing))
    t1 = time.perf_counter()
    pairs = find_pairs(particles, 5.0)
    t2 = time.perf_counter()
    cut = bonds_leaving(region, particles.positions, pairs.i, pairs.j, spacing)
    t3 = time.perf_counter()
    return dict(
        kind=kind, particles=particles.count, pairs=pairs.count, select=t1 - t0,
        find_pairs=t2 - t1, cut=t3 - t2, ratio=(t3 - t2) / (t2 - t1), cut_count=int(cut.sum()),
    )  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--sizes2d", default="5e4,2e5,7.5e5", help="particle counts, 2D outline")
    p.add_argument("--sizes3d", default="2e4,1.2e5", help="particle counts, 3D mesh fill")
    args = p.parse_args(argv)
    rows = [measure("2D outline", s) for s in _sizes(args.sizes2d, "--sizes2d")]
    rows += [measure("3D mesh fill", s) for s in _sizes(args.sizes3d, "--sizes3d")]
    print(
        "| body | particles | pairs | selection (s) | find_pairs (s) | cut (s) "
        "| cut / find_pairs | bonds cut |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['kind']} | {r['particles']} | {r['pairs']} | {r['select']:.2f} | "
            f"{r['find_pairs']:.2f} | {r['cut']:.2f} | {r['ratio']:.2f} | {r['cut_count']} |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
