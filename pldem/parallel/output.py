"""Parallel output: one VTU piece per rank, a ``.pvtu`` per step and ``result.pvd`` (rank 0).

Contract
--------
``vtu/step_NNNNN_pRRRR.vtu`` holds rank ``R``'s owned particles (vertex
cells) and the intact bonds it owns (line cells), with the point and cell data
of :func:`pldem.output.state_mesh`.  A bond cut by the partition needs its
other end: the piece carries the ghost particles as points too, flagged in
``vtkGhostType`` (1 = duplicate point) so ParaView does not count them twice.
Rank 0 writes ``vtu/step_NNNNN.pvtu`` (listing the pieces), ``result.pvd``
(timestep = load factor), ``history.csv`` and ``removals.csv``; every file
goes through :func:`pldem.output.atomic_path`.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..output import VTU_DIR, PvdEntry, atomic_write, state_mesh, write_vtu
from .decomposition import Decomposition
from .runner import DistributedState

VTK_TYPES = {
    "float64": "Float64",
    "float32": "Float32",
    "int64": "Int64",
    "int32": "Int32",
    "uint8": "UInt8",
}


def piece_name(step: int, rank: int) -> str:
    """Path of a rank's piece relative to the output directory."""
    return f"{VTU_DIR}/step_{step:05d}_p{rank:04d}.vtu"


def pvtu_name(step: int) -> str:
    """Path of a step's parallel VTU file relative to the output directory."""
    return f"{VTU_DIR}/step_{step:05d}.pvtu"


def piece_mesh(dec: Decomposition, state: DistributedState):
    """The :class:`meshio.Mesh` of this rank's piece (owned vertices, owned intact bonds)."""
    import meshio

    full = state_mesh(dec.local, state.local)
    n_local = dec.particles.size
    ghost = np.zeros(n_local, dtype=np.uint8)
    ghost[dec.n_owned :] = 1
    point_data = dict(full.point_data)
    point_data["vtkGhostType"] = ghost
    point_data["global_id"] = dec.particles.astype(np.int64)
    st = state.local
    bonds = np.flatnonzero(st.intact)
    keep = dec.pair_owned[bonds]
    lines = full.cells_dict["line"][keep]
    owned = np.arange(dec.n_owned, dtype=np.int64)[:, None]
    cells = [("vertex", owned), ("line", lines)]
    cell_data = {
        name: [np.zeros(dec.n_owned), values[1][keep]] for name, values in full.cell_data.items()
    }
    return meshio.Mesh(full.points, cells, point_data=point_data, cell_data=cell_data)


def _array_xml(name: str, values: np.ndarray) -> str:
    kind = VTK_TYPES.get(values.dtype.name, "Float64")
    comps = 1 if values.ndim == 1 else values.shape[1]
    return f'      <PDataArray type="{kind}" Name="{name}" NumberOfComponents="{comps}"/>'


def pvtu_text(mesh, pieces: Sequence[str]) -> str:
    """``.pvtu`` XML for pieces shaped like ``mesh`` (file names relative to the .pvtu)."""
    lines = [
        '<?xml version="1.0"?>',
        '<VTKFile type="PUnstructuredGrid" version="0.1" byte_order="LittleEndian">',
        '  <PUnstructuredGrid GhostLevel="0">',
        "    <PPoints>",
        f'      <PDataArray type="{VTK_TYPES[mesh.points.dtype.name]}" NumberOfComponents="3"/>',
        "    </PPoints>",
        "    <PPointData>",
    ]
    lines += [_array_xml(k, np.asarray(v)) for k, v in mesh.point_data.items()]
    lines += ["    </PPointData>", "    <PCellData>"]
    lines += [_array_xml(k, np.asarray(v[0])) for k, v in mesh.cell_data.items()]
    lines += ["    </PCellData>"]
    lines += [f'    <Piece Source="{p}"/>' for p in pieces]
    lines += ["  </PUnstructuredGrid>", "</VTKFile>", ""]
    return "\n".join(lines)


def write_step(out: Path, dec: Decomposition, state: DistributedState, comm) -> PvdEntry:
    """Write this rank's piece of ``state`` and (rank 0) the step's ``.pvtu``; collective."""
    step = state.local.step
    mesh = piece_mesh(dec, state)
    write_vtu(out / piece_name(step, dec.rank), mesh)
    comm.tompi4py().Barrier()  # the .pvtu lists pieces already on disk
    name = pvtu_name(step)
    if dec.rank == 0:
        pieces = [os.path.basename(piece_name(step, r)) for r in range(dec.size)]
        atomic_write(out / name, pvtu_text(mesh, pieces))
    return PvdEntry(step, float(state.local.load_factor), name)
