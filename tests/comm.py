"""Waiting without a busy core, for the tests' points where rank 0 alone works.

Open MPI waits in a blocking collective by polling, at 100 % of a core. Where rank 0 alone
works while the others wait (a child `mpirun -n 2` job it started, CalculiX, a file it
writes), the waiting rank took a third of the two cores from the child job's two ranks.
`wait_for_all` polls a non-blocking barrier for 2 ms, then sleeps 2 ms between looks: a wait
costs at most that much latency and no core. (A subclass of MPI.Intracomm with these waits
cannot be handed to PETSc: "Cannot convert IdleWaitComm to petsc4py.PETSc.Comm".)"""

from __future__ import annotations

import time

from mpi4py import MPI

COMM = MPI.COMM_WORLD
_POLL_S = 0.002


def wait_for_all(comm: MPI.Comm = COMM) -> None:
    """A barrier whose waiting ranks sleep."""
    request = comm.Ibarrier()
    start = time.perf_counter()
    while not request.Test():
        if time.perf_counter() - start > _POLL_S:
            time.sleep(_POLL_S)


def bcast_from_rank0(value, comm: MPI.Comm = COMM):
    """comm.bcast(value, root=0), the other ranks waiting asleep until rank 0 has it."""
    wait_for_all(comm)
    return comm.bcast(value, root=0)
