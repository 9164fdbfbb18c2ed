"""Force-displacement plots (pldem.plotting, pldem plot): the sign of the load, overlays, units.

The figure's line data are checked, not pixels.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from _runs import write_case

from pldem.cli import plot as plot_cli
from pldem.cli import run as run_cli
from pldem.output import read_csv_columns
from pldem.plotting import force_displacement_figure, loading_sign


def _history(d, F) -> dict:
    return {"displacement": np.asarray(d, dtype=float), "reaction": np.asarray(F, dtype=float)}


PUSHED = _history([0.0, -0.01, -0.02, -0.03], [0.0, -30.0, -55.0, -20.0])  # a beam pushed down
PULLED = _history([0.0, 0.01, 0.02, 0.03], [0.0, 25.0, 48.0, 10.0])  # a plate pulled up


def _curves(fig) -> list[tuple[np.ndarray, np.ndarray]]:
    lines = fig.axes[0].get_lines()
    return [(np.asarray(ln.get_xdata(), float), np.asarray(ln.get_ydata(), float)) for ln in lines]


def test_the_load_is_positive_in_the_loading_direction():
    assert loading_sign(PUSHED["displacement"]) == -1.0 and loading_sign([0, 0]) == 1.0
    for h in (PUSHED, PULLED):
        (x, y), (px, py) = _curves(force_displacement_figure([("run", h)]))
        np.testing.assert_array_equal(x, np.abs(h["displacement"]))
        np.testing.assert_array_equal(y, np.abs(h["reaction"]))  # first quadrant
        assert py[0] == np.max(np.abs(h["reaction"]))  # the peak marker, positive


def test_a_negative_measured_curve_keeps_its_convention():
    ref = (np.array([0.0, -0.02]), np.array([0.0, -50.0]))
    curves = _curves(force_displacement_figure([("run", PUSHED)], reference=ref))
    np.testing.assert_array_equal(curves[0][1], ref[1])  # the measured curve as given
    np.testing.assert_array_equal(curves[2][1], PUSHED["reaction"])  # the run in its convention


def test_several_runs_overlay_with_a_legend_and_units():
    fig = force_displacement_figure(
        [("beam", PUSHED), ("plate", PULLED)],
        reference=(np.array([0.0, 0.02]), np.array([0.0, 50.0])),
        units={"length": "in", "force": "lbf"},
    )
    ax = fig.axes[0]
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["measured", "beam", "plate"]
    curves = _curves(fig)
    assert len(curves) == 2 + 2 * 2  # reference + peak, then each run + its peak
    np.testing.assert_array_equal(curves[2][1], -PUSHED["reaction"])
    np.testing.assert_array_equal(curves[4][1], PULLED["reaction"])
    assert ax.get_xlabel().endswith("(in)") and ax.get_ylabel().endswith("(lbf)")
    assert any("lbf" in t.get_text() for t in ax.texts)  # the peak annotations


def _fake_output(directory: Path, h: dict, title: str, units: str = "") -> Path:
    directory.mkdir()
    lines = ["step,displacement,reaction"]
    lines += [
        f"{k},{float(d)!r},{float(f)!r}"
        for k, (d, f) in enumerate(zip(h["displacement"], h["reaction"]))
    ]
    (directory / "history.csv").write_text("\n".join(lines) + "\n")
    (directory / "case.toml").write_text(f'[case]\ntitle = "{title}"\n{units}')
    return directory


def test_pldem_plot_overlays_directories(tmp_path, monkeypatch, capsys):
    a = _fake_output(tmp_path / "a", PUSHED, "beam", '[units]\nlength = "m"\nforce = "kN"\n')
    b = _fake_output(tmp_path / "b", PULLED, "beam")
    ref = tmp_path / "ref.csv"
    ref.write_text("d,F\n0,0\n0.02,50\n")
    figures = []
    real = plot_cli.plot_runs

    def spy(runs, path, title="", reference=None, reference_label="measured", units=None):
        figures.append(force_displacement_figure(runs, title, reference, reference_label, units))
        real(runs, path, title, reference, reference_label, units)

    monkeypatch.setattr(plot_cli, "plot_runs", spy)
    png = tmp_path / "both.png"
    assert plot_cli.main([str(a), str(b), "--reference", str(ref), "-o", str(png)]) == 0
    assert png.read_bytes()[:4] == b"\x89PNG"
    (fig,) = figures
    ax = fig.axes[0]
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["measured", "a", "b"]
    assert ax.get_title() == "beam" and ax.get_ylabel().endswith("(kN)")
    curves = _curves(fig)
    assert np.all(curves[2][1] >= 0) and np.all(curves[4][1] >= 0)
    # several directories need -o (no run's own plot is overwritten)
    capsys.readouterr()
    assert plot_cli.main([str(a), str(b)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["pldem: error: give -o PNG to overlay several directories"]
    assert plot_cli.main([str(a), str(tmp_path / "none"), "-o", str(png)]) == 2
    assert "has no history.csv" in capsys.readouterr().err


@pytest.fixture
def pushed_run(tmp_path) -> Path:
    """A real run pushed down: the paper plate at spacing 5 mm, top moved -0.005 mm in 2 steps."""
    case = write_case(tmp_path, steps=2)
    text = case.read_text().replace("spacing = 2.5", "spacing = 5.0")
    case.write_text(text.replace("displacement = { y = 0.1 }", "displacement = { y = -0.005 }"))
    out = tmp_path / "out"
    assert run_cli.main([str(case), "-o", str(out), "-q"]) == 0
    return out


def test_a_pushed_run_plots_in_the_first_quadrant(pushed_run, monkeypatch):
    h = read_csv_columns(pushed_run / "history.csv")
    assert np.all(h["displacement"][1:] < 0) and np.all(h["reaction"][1:] < 0)  # as written
    figures = []
    import pldem.plotting as plotting

    real = plotting.force_displacement_figure

    def spy(*args, **kwargs):
        figures.append(real(*args, **kwargs))
        return figures[-1]

    monkeypatch.setattr(plotting, "force_displacement_figure", spy)
    assert plot_cli.main([str(pushed_run), "-o", str(pushed_run / "p.png")]) == 0
    (x, y), _ = _curves(figures[0])
    np.testing.assert_array_equal(x, -h["displacement"])
    np.testing.assert_array_equal(y, -h["reaction"])
    assert figures[0].axes[0].get_xlabel() == "displacement in the loading direction (mm)"
