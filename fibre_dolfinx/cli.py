"""Command line: ``fibre-dolfinx run|check|schema`` (also ``python3 -m fibre_dolfinx``).

Exit status: 0 done, 2 bad scene (one line naming the field and value, before any JIT),
3 the load path could not be completed (outputs of the last converged step are kept), 1 an
unexpected error. In parallel (``mpirun -n 2 python3 -m fibre_dolfinx run ...``) the first two
are reached by every rank together and each rank exits cleanly with that status; an unexpected
exception on one rank aborts the whole MPI job instead, so that no rank waits forever.
"""

from __future__ import annotations

import argparse
import logging
import sys
import traceback
from pathlib import Path

from mpi4py import MPI

from .errors import SceneError, StepFailure
from .runner import Simulation
from .scene import DEFAULT_SCENE, describe_schema, load_scene
from .study import run_study


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="fibre-dolfinx", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run a scene (default: the built-in bias extension)")
    check = sub.add_parser("check", help="validate a scene, mesh and tags without solving")
    for p in (run, check):
        p.add_argument("scene", nargs="?", default=None, help="scene TOML file")
        p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                       help="override a scene value, e.g. --set steps.count=4")
    run.add_argument("--out", default=None, help="output directory (default results/<scene>)")
    run.add_argument("--json", default=None, help="JSON summary (default OUT/summary.json)")
    run.add_argument("--verbose", action="store_true", help="print every Newton iteration")
    run.add_argument("--petsc", action="append", default=[], metavar="KEY=VALUE",
                     help="PETSc option for the solver, without prefix, e.g. ksp_view=")
    sub.add_parser("schema", help="print the scene format with its defaults")
    study = sub.add_parser("study", help="run (or resume) a parameter study of a scene")
    study.add_argument("study", help="study TOML file (see fibre_dolfinx.study)")
    study.add_argument("--out", default=None, help="output directory (default results/<study>)")
    return parser


def _petsc_options(items: list[str]) -> dict[str, str]:
    options = {}
    for item in items:
        key, _, value = item.partition("=")
        if not key:
            raise SceneError("--petsc", item, "expected KEY=VALUE")
        options[key.lstrip("-")] = value
    return options


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.command == "schema":
        print(describe_schema())
        return 0
    if args.command == "study":
        if MPI.COMM_WORLD.size > 1:       # the cases run their own MPI jobs (study.ranks)
            print("fibre-dolfinx: run a study on one process; give ranks = N in it",
                  file=sys.stderr)
            return 2
        try:
            run_study(Path(args.study), Path(args.out) if args.out else None)
        except SceneError as exc:
            print(f"fibre-dolfinx: study error: {exc}", file=sys.stderr, flush=True)
            return exc.exit_status
        return 0

    # the JIT's C compiler build reports through INFO logging (set up by setuptools when it
    # compiles): keep the output to progress lines unless --verbose
    if not getattr(args, "verbose", False):
        logging.disable(logging.INFO)

    comm = MPI.COMM_WORLD
    try:
        scene = load_scene(args.scene, args.set)
        simulation = Simulation(scene, comm)       # mesh, problem, tags: no JIT yet
        if args.command == "check":
            if comm.rank == 0:
                print(f"scene OK: {scene['title']}")
            return 0
        name = Path(args.scene).stem if args.scene else DEFAULT_SCENE.stem
        out = Path(args.out) if args.out else Path("results") / name
        simulation.run(out, args.json, verbose=args.verbose,
                       petsc_options=_petsc_options(args.petsc))
        return 0
    except SceneError as exc:
        if comm.rank == 0:
            print(f"fibre-dolfinx: scene error: {exc}", file=sys.stderr, flush=True)
        return exc.exit_status
    except StepFailure as exc:
        if comm.rank == 0:
            print(f"fibre-dolfinx: {exc}", file=sys.stderr, flush=True)
        return exc.exit_status
    except Exception:
        if comm.size == 1:
            raise
        traceback.print_exc()
        sys.stderr.flush()
        comm.Abort(1)
