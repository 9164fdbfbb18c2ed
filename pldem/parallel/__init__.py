"""Distributed runs with PETSc and MPI: ``mpirun -n N pldem run case.toml``.

Only what is truly distributed lives here; the Newton solver and the load loop
are the serial ones (:mod:`pldem.equilibrium`, :mod:`pldem.loading`), written
against the :class:`pldem.share.Share` seam:

* :mod:`~pldem.parallel.comm` -- the MPI reductions behind :class:`pldem.share.Comm`;
* :mod:`~pldem.parallel.partition` -- which rank owns which particle (graph partition);
* :mod:`~pldem.parallel.decomposition` -- owned and ghost particles, local pairs, the
  rank's :class:`~pldem.share.Share` and the PETSc numbering;
* :mod:`~pldem.parallel.system` -- the MPIAIJ tangent, ghost exchange and PETSc solver
  (a :class:`pldem.linear_system.TangentSystem`);
* :mod:`~pldem.parallel.exchange` -- the ghost exchange of an explicit run (no matrix).

The reference model is built on every rank from the case (deterministically);
pair evaluation, assembly and the linear solve are distributed.  Importing this
package does not import PETSc.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from ..model import Model
    from ..share import Comm, Share
    from .comm import MPIComm
    from .exchange import GhostExchange
    from .system import DistributedSystem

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


def world() -> MPIComm:
    """The ranks of ``mpirun`` (``PETSc.COMM_WORLD``) as a :class:`pldem.share.Comm`."""
    from ..petsc_solver import import_petsc
    from .comm import MPIComm

    return MPIComm(import_petsc().COMM_WORLD)


def distribute(
    model: Model, comm: Comm, linear_solver: Any = "auto", partition: str = "auto"
) -> tuple[Share, DistributedSystem]:
    """Partition ``model`` over ``comm``: this rank's share and its tangent system.

    ``comm`` is an :class:`~pldem.parallel.comm.MPIComm`.
    """
    from .comm import MPIComm
    from .decomposition import decompose
    from .partition import partition_particles
    from .system import DistributedSystem

    if not isinstance(comm, MPIComm):
        raise TypeError(f"a distributed run needs an MPIComm, got {type(comm).__name__}")
    owner = partition_particles(model, comm.petsc, partition)
    dec = decompose(model, owner, comm.rank, comm.size, comm)
    return dec.share, DistributedSystem(dec, comm, linear_solver)


def distribute_explicit(
    model: Model, comm: Comm, partition: str = "auto"
) -> tuple[Share, GhostExchange]:
    """Partition ``model`` over ``comm`` for an explicit run: this rank's share and exchange.

    The same partition and decomposition as :func:`distribute`, without the tangent.
    """
    from .comm import MPIComm
    from .decomposition import decompose
    from .exchange import GhostExchange
    from .partition import partition_particles

    if not isinstance(comm, MPIComm):
        raise TypeError(f"a distributed run needs an MPIComm, got {type(comm).__name__}")
    owner = partition_particles(model, comm.petsc, partition)
    dec = decompose(model, owner, comm.rank, comm.size, comm)
    return dec.share, GhostExchange(dec, comm)
