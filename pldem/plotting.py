"""Force-displacement plots: one run or several, with an optional measured curve.

Contract
--------
* The load is drawn **positive in the loading direction**: a run's
  displacement and reaction columns are multiplied by :func:`loading_sign`,
  the sign of its displacement column (the loaded set's prescribed
  displacement, ``load_factor`` times its value at full load, so its sign is
  the direction it is pushed or pulled).  A beam pushed down (negative
  displacements and reactions in ``history.csv``) plots in the first
  quadrant, as a pulled plate does.  The files keep their signs.
* A measured curve (``reference``) is drawn as given; when its peak is
  negative the runs are drawn in its (negative) convention instead.
* Several runs share the axes, each labelled (a legend); each run's peak
  (:func:`pldem.output.peak_index` of ``reaction``) is marked.
* Axis labels carry the units of the case's ``[units]`` (default mm, N).
* matplotlib's object API with the Agg canvas: no pyplot global state, no
  display needed.  :func:`force_displacement_figure` returns the figure (tests
  read its line data); :func:`plot_runs` writes it as a PNG atomically.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

RUN_LABEL = "pldem"
"""The legend label of a single run."""


def loading_sign(displacement: Any) -> float:
    """+1 or -1: the sign of the displacement column's entry of largest magnitude (+1 if all 0)."""
    d = np.asarray(displacement, dtype=float)
    if d.size == 0:
        return 1.0
    value = d[int(np.argmax(np.abs(d)))]
    return -1.0 if value < 0 else 1.0


def _units(units: Mapping[str, str] | None) -> tuple[str, str]:
    u = dict(units or {})
    return str(u.get("length", "mm")), str(u.get("force", "N"))


def force_displacement_figure(
    runs: Sequence[tuple[str, Mapping[str, Any]]],
    title: str = "",
    reference: tuple[Any, Any] | None = None,
    reference_label: str = "measured",
    units: Mapping[str, str] | None = None,
):
    """The figure of ``runs`` (label, history columns) and an optional measured curve.

    Parameters
    ----------
    runs : sequence of (str, mapping)
        Each run's legend label and its ``history.csv`` columns (at least
        ``displacement`` [k] and ``reaction`` [k]).
    title : str
        Figure title (default ``"force-displacement"``).
    reference : (array [k], array [k]), optional
        A measured curve: displacement and load, drawn as given.
    reference_label : str
        Its legend label.
    units : mapping, optional
        The case's ``[units]`` (``length``, ``force``) for the axis labels.

    Returns
    -------
    matplotlib.figure.Figure
        One axes; its lines are, in order, the reference and its peak marker
        (if given), then per run its curve and its peak marker.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from .output import peak_index

    length, force = _units(units)
    fig = Figure(figsize=(6.0, 4.2), dpi=120)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ref_peak = None
    convention = 1.0  # the runs' load is drawn positive in the loading direction ...
    if reference is not None:
        rd, rF = (np.asarray(a, dtype=float) for a in reference)
        kr = peak_index(rF)
        ref_peak = float(rF[kr])
        convention = -1.0 if ref_peak < 0 else 1.0  # ... or in the measured curve's convention
        ax.plot(rd, rF, "-", lw=2.0, color="0.35", label=reference_label)
        ax.plot(rd[kr], ref_peak, "^", color="0.35", ms=7)
        ax.annotate(
            f"{reference_label} peak {ref_peak:.4g} {force}",
            (rd[kr], ref_peak),
            textcoords="offset points",
            xytext=(8, -14),
            color="0.35",
        )
    single = len(runs) == 1
    for n, (label, history) in enumerate(runs):
        d = np.asarray(history["displacement"], dtype=float)
        F = np.asarray(history["reaction"], dtype=float)
        sign = convention * loading_sign(d)
        d, F = sign * d, sign * F
        color = "tab:blue" if single else f"C{n % 10}"
        ax.plot(d, F, "-o", ms=2.5, lw=1.2, color=color, label=label)
        if F.size:
            k = peak_index(F)
            ax.plot(d[k], F[k], "v", color="tab:red" if single else color, ms=7)
            ratio = f" ({F[k] / ref_peak:.3g} x {reference_label})" if ref_peak else ""
            name = "peak" if single else f"{label}: peak"
            ax.annotate(
                f"{name} {F[k]:.4g} {force}{ratio}",
                (d[k], F[k]),
                textcoords="offset points",
                xytext=(8, 4 + 12 * n),
            )
    if reference is not None or not single:
        ax.legend(loc="best")
    where = "in the loading direction" if convention > 0 else "(measured sign convention)"
    ax.set_xlabel(f"displacement {where} ({length})")
    ax.set_ylabel(f"load {where} ({force})")
    ax.set_title(title or "force-displacement")
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return fig


def plot_runs(
    runs: Sequence[tuple[str, Mapping[str, Any]]],
    path: str | os.PathLike,
    title: str = "",
    reference: tuple[Any, Any] | None = None,
    reference_label: str = "measured",
    units: Mapping[str, str] | None = None,
) -> None:
    """Write :func:`force_displacement_figure` of ``runs`` as a PNG at ``path`` (atomically)."""
    from .output import atomic_path

    fig = force_displacement_figure(runs, title, reference, reference_label, units)
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, format="png")
