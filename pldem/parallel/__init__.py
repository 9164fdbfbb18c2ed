"""Distributed runs with PETSc and MPI: ``mpirun -n N python -m pldem.parallel run case.toml``.

One module per step:

* :mod:`~pldem.parallel.partition` -- which rank owns which particle (graph partition);
* :mod:`~pldem.parallel.decomposition` -- owned and ghost particles, local pairs, DOF maps;
* :mod:`~pldem.parallel.system` -- preallocated MPIAIJ tangent, ghosted vectors, reductions;
* :mod:`~pldem.parallel.equilibrium` -- the serial Newton algorithm with global reductions;
* :mod:`~pldem.parallel.runner` -- the load loop with bond breaking agreed over the ranks;
* :mod:`~pldem.parallel.output` -- ``.pvtu`` pieces and ``result.pvd``;
* :mod:`~pldem.parallel.cli` -- the command line.

The reference model is built on every rank from the case (deterministically);
pair evaluation, assembly and the linear solve are distributed.  Importing this
package does not import PETSc.
"""

from __future__ import annotations

import os

_SIZE_VARIABLES = ("OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_SIZE", "MPI_LOCALNRANKS")


def launched_ranks() -> int:
    """Number of MPI ranks this process was started with by ``mpirun`` (1 otherwise).

    Read from the launcher's environment (Open MPI, MPICH/Hydra, PMIx), so that
    ``pldem run`` can choose the distributed runner without importing MPI.
    """
    for name in _SIZE_VARIABLES:
        value = os.environ.get(name, "")
        if value.isdigit():
            return int(value)
    return 1
