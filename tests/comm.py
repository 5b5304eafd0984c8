"""The tests' communicator: MPI.COMM_WORLD whose bcast and barrier wait asleep.

Open MPI waits in a blocking collective by polling, at 100 % of a core. Where rank 0 alone
works while the others wait (a child `mpirun -n 2` job it started, CalculiX, a file it
writes), the waiting rank took a third of the two cores from the child job's two ranks. Here
the others poll a non-blocking barrier for 2 ms, then sleep 2 ms between looks: a wait
costs at most that much latency and no core."""

from __future__ import annotations

import time

from mpi4py import MPI

_POLL_S = 0.002


class IdleWaitComm(MPI.Intracomm):
    def _wait_for_all(self) -> None:
        request = self.Ibarrier()
        start = time.perf_counter()
        while not request.Test():
            if time.perf_counter() - start > _POLL_S:
                time.sleep(_POLL_S)

    def barrier(self) -> None:
        self._wait_for_all()

    def bcast(self, obj=None, root: int = 0):
        self._wait_for_all()
        return super().bcast(obj, root)


COMM = IdleWaitComm(MPI.COMM_WORLD)
