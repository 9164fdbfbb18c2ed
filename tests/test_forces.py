"""Prescribed forces: point loads, tractions and gravity; load control and passing the peak.

The physics checks: a traction is carried as the same stress, and the same
equilibrium as the displacement that gives its reaction; gravity's reaction is
the weight and the tip displacement the elastic solution rho g L^2 / (2 E); a
force-controlled notched strip switches to the control of its conjugate
displacement at the peak and follows the displacement-controlled curve; the
energy balance closes with forces doing work.
"""

from __future__ import annotations

import numpy as np
import pytest

from pldem.case import build_setup, load_case
from pldem.loads import LoadControl
from pldem.stress import particle_stress

E = 2.0e4
HEAD = """
[material]
E = 2.0e4
tensile_strength = 5.0
[particles]
arrangement = "square"
spacing = 1.0
[geometry]
width = {width}
height = {height}
{cracks}
[potential]
n = 2
horizon = 5.0
"""
ROLLERS = """
[[supports]]
name = "bottom"
region = "bottom"
fixed = ["y"]
[[supports]]
name = "pin"
region = "bottom_left"
fixed = ["x", "y"]
"""
CLAMPED = """
[[supports]]
name = "bottom"
region = "bottom"
fixed = ["x", "y"]
"""


def case_text(
    body: str,
    width: float = 20.0,
    height: float = 40.0,
    steps: int = 2,
    fracture: bool = False,
    cracks: str = "",
    supports: str = ROLLERS,
) -> str:
    """A plate case with ``supports`` and ``body`` (forces, more supports)."""
    return (
        HEAD.format(width=width, height=height, cracks=cracks)
        + supports
        + body
        + f"\n[loading]\nsteps = {steps}\n[fracture]\nenabled = {str(fracture).lower()}\n"
    )


def run(text: str, **kwargs):
    setup = build_setup(load_case(text))
    runner = setup.make_runner(**kwargs)
    history = runner.run(keep_states=True)
    assert not runner.stopped_reason, runner.stopped_reason
    return setup, runner, history


def row_stress(setup, state, y: float) -> float:
    """Mean sigma_yy (MPa) of the particle row at height ``y``."""
    sig = particle_stress(setup.model, state.response)
    x = setup.model.particles.positions
    return float(sig[np.abs(x[:, 1] - y) < 0.25, 1, 1].mean())


TRACTION = 0.02  # MPa: a strain of 1e-6, linear elastic
