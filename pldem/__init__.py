"""pldem: implicit quasi-static potential-based particle method for failure of solids.

The pipeline is visible and each step is one module::

    particles = lattice_box("square", (0, 0), (40, 60), 1.0)      # pldem.particles
    pairs = find_pairs(particles, horizon=5.0, cracks=[crack])      # pldem.bonds
    cal = calibrate(2e4, 5.0, "square", 1.0, axis=1)                # pldem.calibration
    law = LennardJonesLaw(cal.K0, cal.n, cal.critical_strain)       # pldem.pair_laws
    model = build_model(particles, pairs, law, constraints)         # pldem.model
    runner = LoadHistoryRunner(model, np.linspace(0, 1, 101)[1:])   # pldem.loading
    history = runner.run()

A case file goes the same way in two calls (``pldem.case``)::

    case = load_case("cases/cracked_plate.toml", {"material.E": 3e4})  # path, TOML text or dict
    history = build_setup(case).make_runner().run()
"""

from importlib import import_module
from typing import TYPE_CHECKING

# The public names are imported on first use (PEP 562), so `pldem --help` and a
# Ctrl-C during start-up do not wait for, or die inside, numpy/scipy imports:
# the CLI catches the interrupt once its own light module has loaded.
_EXPORTS = {
    "PairTable": "bonds",
    "find_pairs": "bonds",
    "Calibration": "calibration",
    "calibrate": "calibration",
    "calibrate_fracture_energy": "calibration",
    "calibrate_softening": "calibration",
    "fracture_properties": "calibration",
    "lattice_elasticity": "calibration",
    "DirichletSet": "constraints",
    "EquilibriumSolver": "equilibrium",
    "NewtonOptions": "equilibrium",
    "OpeningControl": "equilibrium",
    "Case": "case",
    "build_setup": "case",
    "load_case": "case",
    "parse_case": "case",
    "make_linear_solver": "linear_solvers",
    "FractureOptions": "loading",
    "LoadHistoryRunner": "loading",
    "SteppingOptions": "loading",
    "StepRecord": "loading",
    "ExternalLoads": "loads",
    "LoadControl": "loads",
    "Model": "model",
    "build_model": "model",
    "LennardJonesLaw": "pair_laws",
    "Particles": "particles",
    "lattice_box": "particles",
    "State": "state",
    "initial_state": "state",
}

if TYPE_CHECKING:  # pragma: no cover
    from .bonds import PairTable, find_pairs
    from .calibration import (
        Calibration,
        calibrate,
        calibrate_fracture_energy,
        calibrate_softening,
        fracture_properties,
        lattice_elasticity,
    )
    from .case import Case, build_setup, load_case, parse_case
    from .constraints import DirichletSet
    from .equilibrium import EquilibriumSolver, NewtonOptions, OpeningControl
    from .linear_solvers import make_linear_solver
    from .loading import FractureOptions, LoadHistoryRunner, SteppingOptions, StepRecord
    from .loads import ExternalLoads, LoadControl
    from .model import Model, build_model
    from .pair_laws import LennardJonesLaw
    from .particles import Particles, lattice_box
    from .state import State, initial_state


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'pldem' has no attribute {name!r}")
    value = getattr(import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(list(globals()) + list(_EXPORTS))


__version__ = "0.1.0"

__all__ = [
    "Calibration",
    "Case",
    "build_setup",
    "load_case",
    "parse_case",
    "OpeningControl",
    "calibrate_fracture_energy",
    "calibrate_softening",
    "fracture_properties",
    "lattice_elasticity",
    "DirichletSet",
    "EquilibriumSolver",
    "ExternalLoads",
    "FractureOptions",
    "LennardJonesLaw",
    "LoadControl",
    "LoadHistoryRunner",
    "Model",
    "NewtonOptions",
    "PairTable",
    "Particles",
    "State",
    "StepRecord",
    "SteppingOptions",
    "build_model",
    "calibrate",
    "find_pairs",
    "initial_state",
    "lattice_box",
    "make_linear_solver",
]
