"""What every demo script in demos/ shares: printing on rank 0 and its command line.

A demo is a literate script with ``main(out: Path, short: bool = False) -> dict`` that runs its
study, writes its JSON into ``out`` and returns the results (the test suite calls it with
``short=True``); ``command_line`` turns that into ``python3 demos/NAME.py [--out DIR] [--short]``,
the same under ``mpirun -n 2``.
"""

from __future__ import annotations

import argparse
import copy
import logging
from collections.abc import Callable
from pathlib import Path

from mpi4py import MPI

from ..runner import Simulation
from ..scene import load_scene


def quiet_jit() -> None:
    """No compile chatter on stderr: FFCx's INFO lines and the C compiler's command lines
    (setuptools' build reports through INFO logging once it has set logging up), as the
    command line keeps them out unless --verbose. Warnings and errors still print."""
    logging.disable(logging.INFO)


def say(text: str = "") -> None:
    """Print on rank 0 of COMM_WORLD, flushed so that the lines keep their order under mpirun."""
    if MPI.COMM_WORLD.rank == 0:
        print(text, flush=True)


def command_line(main: Callable[[Path, bool], dict], description: str,
                 default_out: Path) -> dict:
    """Parse ``--out DIR`` (default ``default_out``) and ``--short``, run main(out, short) and
    return its results."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--out", type=Path, default=default_out,
                        help=f"output folder (default: {default_out})")
    parser.add_argument("--short", action="store_true",
                        help="the reduced run of the test suite (see the demo's main)")
    args = parser.parse_args()
    quiet_jit()
    return main(Path(args.out), args.short)


def run_scene(raw: dict, out: Path) -> tuple[dict, Simulation]:
    """Run a scene given as a table (a copy of it: the caller's stays as it was) into `out`
    quietly; (its summary, the Simulation, whose problem holds the final state)."""
    simulation = Simulation(load_scene(None, raw=copy.deepcopy(raw)), MPI.COMM_WORLD)
    return simulation.run(out, quiet=True), simulation


def converged(summary: dict) -> list[dict]:
    """The converged steps' records of a run's summary."""
    return [s for s in summary["steps"] if s["converged"]]


def shortened_stroke(raw: dict, fraction: float) -> dict:
    """A copy of a scene whose tools keep their speed over a `fraction` of its duration (the
    first part of the stroke of a velocity-driven tool: a demo's --short run)."""
    raw = copy.deepcopy(raw)
    raw["steps"]["duration"] *= fraction
    for tool in raw["tool"]:
        if "velocity" in tool:
            tool["velocity"] = [[t * fraction, v] for t, v in tool["velocity"]]
    return raw
