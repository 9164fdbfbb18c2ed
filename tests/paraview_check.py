"""Check that ParaView reads a pldem output directory, and render its last step.

Run with ParaView's Python (headless)::

    xvfb-run -a pvpython tests/paraview_check.py OUTDIR PNG [--steps N] [--points N]
        [--color damage] [--size 900 1100] [--warp 40] [--title TEXT]

Loads ``OUTDIR/result.pvd`` and checks, exiting non-zero with a message on the
first mismatch:

* the number of time steps equals the datasets listed in the PVD file (or
  ``--steps``) and the times increase;
* the number of points equals the particle count (``--points``, default the
  rows of ``u`` in ``OUTDIR/checkpoint.npz``);
* the point arrays (displacement, force, reaction, damage, fragment, radius,
  stress_xx/yy/xy) and cell arrays (strain_ratio, force) exist, with three
  components for the vectors;
* the last step has vertex cells (one per particle) and line cells (bonds).

Then renders the last time step, particles as points coloured by ``--color``
(default ``damage``), at ``X + W u`` (the points are the reference positions
``X``; Warp By Vector on ``displacement`` with ``--warp W``, default 1), to ``PNG``.
This script runs inside pvpython, not in pytest; ``tests/test_paraview.py``
drives it.
"""

from __future__ import annotations

import argparse
import os
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

POINT_ARRAYS = {
    "displacement": 3,
    "force": 3,
    "reaction": 3,
    "damage": 1,
    "fragment": 1,
    "radius": 1,
    "stress_xx": 1,
    "stress_yy": 1,
    "stress_xy": 1,
}
CELL_ARRAYS = {"strain_ratio": 1, "force": 1}


class CheckError(Exception):
    """A mismatch between the output and what ParaView reads."""


def expect(condition: bool, message: str) -> None:
    if not condition:
        raise CheckError(message)


def pvd_datasets(pvd: Path) -> list[tuple[float, str]]:
    root = ET.parse(pvd).getroot()
    return [(float(d.get("timestep")), d.get("file")) for d in root.iter("DataSet")]


def particle_count(outdir: Path) -> int | None:
    try:
        import numpy as np

        with np.load(outdir / "checkpoint.npz", allow_pickle=False) as z:
            return int(z["u"].shape[0])
    except Exception:
        return None


def check(args: argparse.Namespace) -> None:
    from paraview import servermanager as sm
    from paraview import simple as pv

    outdir = Path(args.outdir)
    pvd = outdir / "result.pvd"
    expect(pvd.is_file(), f"{pvd} not found")
    listed = pvd_datasets(pvd)
    expect(len(listed) > 0, f"{pvd} lists no dataset")
    for _, f in listed:
        expect((outdir / f).is_file(), f"{pvd} lists {f}, which does not exist")
    n_steps = args.steps if args.steps is not None else len(listed)

    reader = pv.PVDReader(FileName=str(pvd))
    reader.UpdatePipelineInformation()
    times = list(reader.TimestepValues) if reader.TimestepValues else []
    if isinstance(reader.TimestepValues, float):  # a single step comes back as a scalar
        times = [reader.TimestepValues]
    expect(len(times) == n_steps, f"ParaView sees {len(times)} time steps, expected {n_steps}")
    expect(
        all(b > a for a, b in zip(times, times[1:])), "time steps (load factors) do not increase"
    )
    expected_times = [t for t, _ in listed]
    expect(
        all(abs(a - b) <= 1e-12 for a, b in zip(times, expected_times)),
        "time steps differ from the PVD timesteps",
    )

    last = times[-1]
    reader.UpdatePipeline(last)
    data = sm.Fetch(reader)
    if data.IsA("vtkMultiBlockDataSet"):  # some readers wrap the grid
        data = data.GetBlock(0)
    n_points = args.points if args.points is not None else particle_count(outdir)
    got_points = data.GetNumberOfPoints()
    expect(n_points is None or got_points == n_points, f"{got_points} points, expected {n_points}")

    pd, cd = data.GetPointData(), data.GetCellData()
    for name, comps in POINT_ARRAYS.items():
        arr = pd.GetArray(name)
        expect(arr is not None, f"point array {name!r} missing")
        expect(arr.GetNumberOfComponents() == comps, f"point array {name!r}: components")
        expect(arr.GetNumberOfTuples() == got_points, f"point array {name!r}: length")
    for name, comps in CELL_ARRAYS.items():
        arr = cd.GetArray(name)
        expect(arr is not None, f"cell array {name!r} missing")
        expect(arr.GetNumberOfComponents() == comps, f"cell array {name!r}: components")
    n_vertex = n_line = 0
    for c in range(data.GetNumberOfCells()):
        kind = data.GetCellType(c)
        n_vertex += kind == 1  # VTK_VERTEX
        n_line += kind == 3  # VTK_LINE
    expect(n_vertex == got_points, f"{n_vertex} vertex cells for {got_points} points")
    expect(n_line > 0, "no line (bond) cells in the last step")
    damage = pd.GetArray("damage").GetRange()
    expect(0.0 <= damage[0] <= damage[1] <= 1.0, f"damage outside [0, 1]: {damage}")

    render(pv, reader, last, args)
    png = Path(args.png)
    expect(png.is_file() and png.stat().st_size > 0, f"{png} not written")
    print(
        f"paraview_check: OK: {len(times)} steps (load factor {times[0]:g}..{last:g}), "
        f"{got_points} points, {n_line} bonds in the last step; rendered {png}"
    )


def render(pv, reader, time: float, args: argparse.Namespace) -> None:
    """Render the state at ``time`` with particles as points coloured by ``args.color``."""
    view = pv.CreateView("RenderView")
    view.ViewSize = list(args.size)
    if hasattr(view, "UseColorPaletteForBackground"):  # ParaView >= 5.10 ignores Background
        view.UseColorPaletteForBackground = 0
    view.Background = [1.0, 1.0, 1.0]
    view.OrientationAxesVisibility = 0
    # only the particles (vertex cells): drawn bonds would hide the crack at this scale
    shown = pv.ExtractCellsByType(Input=reader)
    shown.CellTypes = ["Vertex"]
    # the points are the reference positions X (the VTU's note): warping by the
    # displacement once draws the deformed shape, by W magnifies it
    shown = pv.WarpByVector(Input=shown, Vectors=["POINTS", "displacement"])
    shown.ScaleFactor = args.warp
    display = pv.Show(shown, view)
    display.SetRepresentationType("Points")
    display.PointSize = args.point_size
    display.RenderPointsAsSpheres = 1
    pv.ColorBy(display, ("POINTS", args.color))
    lut = pv.GetColorTransferFunction(args.color)
    lut.ApplyPreset("Jet" if args.color == "damage" else "Cool to Warm", True)
    if args.color == "damage":
        lut.RescaleTransferFunction(0.0, 1.0)
    else:
        display.RescaleTransferFunctionToDataRange(False, True)
    bar = pv.GetScalarBar(lut, view)
    bar.Title = args.color
    bar.ComponentTitle = ""
    bar.TitleColor = bar.LabelColor = [0.0, 0.0, 0.0]
    bar.Visibility = 1
    if args.title:
        text = pv.Text(Text=args.title)
        tdisplay = pv.Show(text, view)
        tdisplay.Color = [0.0, 0.0, 0.0]
        tdisplay.FontSize = 14
        tdisplay.WindowLocation = "Upper Center"
    view.ViewTime = time
    view.CameraPosition = [0, 0, 1]
    view.CameraFocalPoint = [0, 0, 0]
    view.CameraViewUp = [0, 1, 0]
    view.ResetCamera()
    pv.Render(view)
    pv.SaveScreenshot(str(args.png), view, ImageResolution=list(args.size))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("outdir")
    p.add_argument("png")
    p.add_argument("--steps", type=int, help="expected number of time steps")
    p.add_argument("--points", type=int, help="expected number of points (particles)")
    p.add_argument("--color", default="damage", help="point array to colour by")
    p.add_argument("--size", type=int, nargs=2, default=(900, 1100), help="image size (px)")
    p.add_argument("--point-size", type=float, default=6.0, help="point size (px)")
    p.add_argument("--title", default="", help="text drawn above the plot")
    p.add_argument(
        "--warp", type=float, default=1.0, help="draw X + WARP u (displacement magnification)"
    )
    args = p.parse_args(argv)
    try:
        check(args)
    except CheckError as exc:
        print(f"paraview_check: FAILED: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    # Skip interpreter teardown: destroying the OpenGL context under Xvfb can raise an X
    # error (GLXBadContext) after the work is done and turn a passed check into exit 1.
    os._exit(code)
