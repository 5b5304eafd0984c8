"""Stopping a run cleanly on SIGINT or SIGTERM (ground floor: signals and MPI, no dolfinx).

A handler only records the signal; the run looks at the record at safe points: after every
Newton iteration (the SNES convergence test, which every rank calls) and after every step.
So a signal that arrives while a file is being written lets that write finish, and the run
stops between two writes, never inside one. The look is collective (an allreduce of the
recorded signals), so a signal delivered to one rank only (``kill -TERM`` of one process)
stops every rank at the same point, and ranks never disagree on whether to go on. A second
SIGINT while a stop is pending raises KeyboardInterrupt at once (the user insists).

Under ``mpirun`` (Open MPI 4.1) a SIGTERM or SIGINT sent to mpirun reaches every rank as
SIGTERM about 1 s later, and mpirun sends SIGKILL 1 s after that (MCA parameter
``odls_base_sigkill_timeout``, default 1 s): enough to close the step being written and to
mark the summary as interrupted on small and medium meshes. What cannot be handled (SIGKILL,
a crash) is covered by the outputs themselves (one file per step, atomic renames).

Set-up (building the mesh and the laminate, compiling the forms, the first probes) writes no
step and may take minutes (a laminate of 50 plies, a cold JIT cache): there is no safe point to
wait for, so inside ``setting_up()`` the handler raises ``SetUpInterrupted`` at once, at the
next Python instruction. It is an ``Exception``, so that FFCx's JIT, interrupted while it
compiles, renames its half-written C file (``.c.failed``) instead of leaving it to poison the
cache. The first assembly is inside the first Newton solve and is covered by the look after
it. Once a stop is recorded the signals get their default action back: a second SIGINT or
SIGTERM ends the process at once, even inside a long C call (the shell shows 130 or 143).
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
from collections.abc import Iterator
from pathlib import Path

from mpi4py import MPI

from .errors import SetUpInterrupted

HANDLED = (signal.SIGINT, signal.SIGTERM)


def _children(pid: int | str) -> list[int]:
    """The direct children of a process (every thread's), by /proc."""
    out: list[int] = []
    try:
        tasks = list(Path(f"/proc/{pid}/task").iterdir())
    except OSError:
        return out
    for task in tasks:
        try:
            out += [int(c) for c in (task / "children").read_text().split()]
        except (OSError, ValueError):
            continue
    return out


# the form compilers log an exception that passes through their code before they re-raise it
# (FFCx: "ERROR:ffcx:Error in CStatement string formatting." when the stop arrives while it
# spells a kernel; seen once in a fresh clone's suite, 2026-12-25): a set-up's stop ends the
# run with its one line, so their loggers are silenced when it is raised
COMPILER_LOGGERS = ("ffcx", "UFL", "ufl")


def _quiet_compilers() -> None:
    for name in COMPILER_LOGGERS:
        logging.getLogger(name).disabled = True


def _end_children(signal_number: int) -> None:
    """Pass a set-up's stop on to this process's children (the C compiler of a JIT) and
    theirs, by their ids: they would compile on, and complain about the C file FFCx takes
    away. The drivers' passes (cc1, as) are frozen first (SIGSTOP), the tree listed again
    until no driver has a pass that is not frozen (a driver waiting on a frozen pass forks
    no next one); then the drivers are signalled (gcc's driver deletes its temporary files
    and exits, quietly: no pass of its has died yet), and last the passes, continued with
    the signal pending, so that they end before they run again (a pass that ran on after its
    driver had deleted its input printed "Assembler messages: Error: can't open
    /tmp/cc….s for reading", seen once in a fresh clone's suite, 2026-12-25). The drivers
    themselves get signals only: a child may be an MPI singleton's daemon, which prints
    what it forwards of a SIGSTOP/CONT. Before that, only the drivers were signalled, and a
    pass forked just before the signal printed "No such file or directory" and
    "compilation terminated." (seen once in five suites)."""
    drivers = _children("self")
    passes: list[int] = []
    todo = [p for d in drivers for p in _children(d)]
    while todo:
        for pid in todo:
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGSTOP)
        passes += todo
        todo = [p for pid in drivers + passes for p in _children(pid) if p not in passes]
    for pid in drivers:
        with contextlib.suppress(OSError):
            os.kill(pid, signal_number)
    for pid in passes:
        with contextlib.suppress(OSError):
            os.kill(pid, signal_number)
            os.kill(pid, signal.SIGCONT)


class StopRequests:
    """The signals received while a run is handling them (see module doc)."""

    def __init__(self, comm: MPI.Comm):
        self.comm = comm
        self.received = 0             # the signal number (0: none)
        self.agreed = 0               # the signal all ranks agreed on at the last look
        self.set_up: str = ""         # what is being set up (a stop raises at once), or ""
        self.installed = False        # whether our handlers are the process's
        # the set-up stop raised, also when a library turned it into its own error (dolfinx's
        # parallel JIT raises "Failed just-in-time compilation" on every rank instead)
        self.set_up_stop: SetUpInterrupted | None = None

    def request(self, signal_number: int = signal.SIGTERM) -> None:
        """Record a stop request (what the handler does; tests call it directly); during
        set-up raise SetUpInterrupted instead."""
        if signal_number == signal.SIGINT and self.received == signal.SIGINT:
            raise KeyboardInterrupt          # the second Ctrl-C: stop now, whatever it costs
        self.received = self.received or signal_number
        if self.set_up:
            _end_children(signal_number)
            _quiet_compilers()
            self.set_up_stop = SetUpInterrupted(signal_number,
                                                signal.Signals(signal_number).name, self.set_up)
            raise self.set_up_stop

    def _handler(self, signal_number: int, frame) -> None:
        for sig in HANDLED:           # a second signal: the default action, even inside C
            signal.signal(sig, signal.SIG_DFL)
        self.request(signal_number)

    def pending(self) -> int:
        """Collective: the signal received by any rank (the largest number), else 0."""
        if not self.agreed:
            self.agreed = self.comm.allreduce(self.received, op=MPI.MAX)
        return self.agreed

    @property
    def name(self) -> str:
        return signal.Signals(self.agreed).name if self.agreed else ""

    @contextlib.contextmanager
    def setting_up(self, what: str) -> Iterator[StopRequests]:
        """While `what` is set up (nothing written that a stop must wait for), a signal raises
        SetUpInterrupted at once; a signal recorded just before raises it on entry."""
        before, self.set_up = self.set_up, what
        try:
            if self.received and not before:
                self.set_up_stop = SetUpInterrupted(self.received,
                                                    signal.Signals(self.received).name, what)
                raise self.set_up_stop
            yield self
        finally:
            self.set_up = before

    @contextlib.contextmanager
    def handling(self) -> Iterator[StopRequests]:
        """Install the handlers for the duration of a run (main thread only; elsewhere, e.g.
        a run started from a worker thread, the run cannot be stopped by signals) and put the
        previous ones back afterwards."""
        if self.installed:               # nested (the command line's, then the run's)
            yield self
            return
        previous = {}
        try:
            for sig in HANDLED:
                previous[sig] = signal.signal(sig, self._handler)
        except ValueError:               # not the main thread
            pass
        self.installed = bool(previous)
        try:
            yield self
        finally:
            self.installed = False
            for sig, handler in previous.items():
                signal.signal(sig, handler)
