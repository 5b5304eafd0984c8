"""Command line: ``fibre-dolfinx run|check|schema|study|fit|export|pattern``.

Also ``python3 -m fibre_dolfinx``.

Exit status: 0 done, 2 bad input (one line on rank 0 naming the field or file and its value,
before any JIT), 3 the load path could not be completed (outputs of the last converged step
are kept), 4 an output could not be written (a full disk: the steps written before and the last
checkpoint are kept), 128 + n stopped by signal n (130 SIGINT, 143 SIGTERM: outputs,
checkpoint and summary of the last converged step are kept; ``run SCENE --restart OUT``
continues; during set-up it stops at once, nothing written), 1 an unexpected error. In
parallel (``mpirun -n 2 python3 -m fibre_dolfinx run ...``) all but the last are reached
by every rank together and each rank exits cleanly with that status; an unexpected exception
on one rank aborts the whole MPI job instead, so that no rank waits forever.
"""

from __future__ import annotations

import argparse
import gc
import json
import logging
import os
import sys
import traceback
from pathlib import Path

import numpy as np
from mpi4py import MPI

from .core.collective import warn
from .core.errors import (
    Interrupted,
    OutputError,
    SceneError,
    SetUpInterrupted,
    StepFailure,
)
from .core.interrupt import StopRequests
from .core.paths import check_outputs
from .fit import run_fit
from .outputs import checkpoint
from .outputs.export import FORMATS, SUFFIX, export, read_materials
from .outputs.flat_pattern import fe_pattern, net_pattern, parse_plane, read_net, write_pattern
from .outputs.formed_part import read_formed_part
from .runner import Simulation
from .scene import DEFAULT_SCENE, describe_schema, load_scene, scene_json_schema
from .study import run_study


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="fibre-dolfinx", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run a scene (default: the built-in dome forming)")
    check = sub.add_parser("check", help="validate a scene, mesh and tags without solving")
    for p in (run, check):
        p.add_argument("scene", nargs="?", default=None, help="scene TOML file (default: the "
                       "built-in dome forming, fibre_dolfinx/scenes/dome_forming.toml)")
        p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                       help="override a scene value, e.g. --set steps.count=4")
    run.add_argument("--out", default=None, help="output directory (default results/<scene>)")
    run.add_argument("--json", default=None, help="JSON summary (default OUT/summary.json)")
    run.add_argument("--verbose", action="store_true", help="print every Newton iteration")
    run.add_argument("--petsc", action="append", default=[], metavar="KEY=VALUE",
                     help="PETSc option for the solver, without prefix, e.g. ksp_view=")
    run.add_argument("--restart", default=None, metavar="OUT_DIR",
                     help="continue the stopped run whose outputs are in OUT_DIR from its "
                     "checkpoint (the same scene; it writes on into OUT_DIR)")
    schema = sub.add_parser("schema", help="print the scene format with its defaults")
    schema.add_argument("--json", action="store_true", help="the scene format as a JSON Schema "
                        "(for TOML editors: completion and checks of scene files)")
    export = sub.add_parser("export", help="write a run's formed part (mesh, plies' fibre "
                            "directions and thicknesses) for a structural analysis")
    export.add_argument("run_dir", help="the output directory of a run (its --out)")
    export.add_argument("--format", required=True, metavar="|".join(FORMATS),
                        help="abaqus (.inp), calculix (.inp for ccx 2.20) or vtu")
    export.add_argument("--step", type=int, default=None, help="the written field step "
                        "(1, 2, ...; default the last; see [output] every)")
    export.add_argument("--plies", default=None, metavar="K,K,...", help="the plies to "
                        "export (the scene's numbers, 1 = top; default all)")
    export.add_argument("--materials", default=None, metavar="FILE.toml", help="the plies' "
                        "structural constants (see docs/structure.md); default: an *INCLUDE "
                        "of a template to fill")
    export.add_argument("--out", default=None, help="the file to write (default "
                        "RUN_DIR/export/formed_part.inp or .vtu)")
    pattern = sub.add_parser("pattern", help="the flat pattern of a run's formed part trimmed "
                             "by a plane: the blank outline that forms it (CSV and DXF)")
    pattern.add_argument("run_dir", help="the output directory of a run (its --out)")
    pattern.add_argument("--plane", required=True, metavar="X,Y,Z,NX,NY,NZ",
                         help="the trim plane: a point and its normal, formed coordinates [mm]")
    pattern.add_argument("--along", default=None, metavar="X,Y,Z", help="the direction the "
                         "outline's pieces are ordered along (default: the plane's horizontal)")
    pattern.add_argument("--step", type=int, default=None, help="the written field step "
                         "(default the last)")
    pattern.add_argument("--out", default=None, help="the files' stem (default "
                         "RUN_DIR/pattern/flat_pattern: _fe.csv/.dxf, _kinematic.csv/.dxf)")
    study = sub.add_parser("study", help="run (or resume) a parameter study of a scene")
    study.add_argument("study", help="study TOML file (see fibre_dolfinx.study)")
    study.add_argument("--out", default=None, help="output directory (default results/<study>)")
    study.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                       help="override a scene value in every case, e.g. --set steps.count=4")
    study.add_argument("--case", action="append", default=[], metavar="NAME",
                       help="run only this case (repeatable; the names of the study's table)")
    fit = sub.add_parser("fit", help="fit scene parameters to a measured curve by FE inversion")
    fit.add_argument("fit", help="fit TOML file (see fibre_dolfinx.fit)")
    fit.add_argument("--out", default=None, help="output directory (default results/<fit>)")
    return parser


def _petsc_options(items: list[str]) -> dict[str, str]:
    options = {}
    for item in items:
        key, _, value = item.partition("=")
        if not key:
            raise SceneError("--petsc", item, "expected KEY=VALUE")
        options[key.lstrip("-")] = value
    return options


def _outputs(args, scene: dict, comm) -> tuple[Path, checkpoint.Saved | None]:
    """The output directory (a restart's own), checked writable, and a restart's checkpoint,
    read and compared with the scene; all before anything is compiled."""
    saved = None
    if args.restart is not None:
        out = Path(args.restart)
        if args.out is not None and Path(args.out).resolve() != out.resolve():
            raise SceneError("--out", args.out, "a restart writes on into its own directory "
                             f"({args.restart}); leave --out out")
        saved = checkpoint.read(out, comm)
        checkpoint.check_scene(saved, scene)
    else:
        name = Path(args.scene).stem if args.scene else DEFAULT_SCENE.stem
        out = Path(args.out) if args.out else Path("results") / name
    check_outputs(out, Path(args.json) if args.json else None, comm)
    return out, saved


def _export_files(args) -> list[str]:
    """`fibre-dolfinx export`: read the run's step, write the deck; the lines to print."""
    plies = None
    if args.plies is not None:
        try:
            plies = [int(k) for k in args.plies.split(",")]
        except ValueError:
            raise SceneError("--plies", args.plies, "give ply numbers: 1,2,...") from None
    if args.format not in FORMATS:
        raise SceneError("--format", args.format, f"one of {', '.join(FORMATS)}")
    part = read_formed_part(Path(args.run_dir), args.step, plies)
    materials = (read_materials(args.materials, len(part.plies))
                 if args.materials is not None else None)
    out = Path(args.out) if args.out else (Path(args.run_dir) / "export" /
                                           f"formed_part{SUFFIX[args.format]}")
    written = export(part, args.format, out, materials)
    return [f"{args.format}: {len(part.cells)} elements, {len(part.plies)} plies, written "
            f"step {part.step} (load factor {part.load_factor:.6g}):"] + \
        [f"  {path}" for path in written]


def _pattern_files(args) -> list[str]:
    """`fibre-dolfinx pattern`: the FE's flat pattern and, with a kinematic net in the run,
    the net's (outputs/flat_pattern.py); the lines to print."""
    point, normal = parse_plane(args.plane)
    along = None
    if args.along is not None:
        try:
            along = [float(v) for v in args.along.split(",")]
        except ValueError:
            along = []
        if len(along) != 3:
            raise SceneError("--along", args.along, "give a direction x,y,z")
    run = Path(args.run_dir)
    part = read_formed_part(run, args.step)
    stem = Path(args.out) if args.out else run / "pattern" / "flat_pattern"
    lines = []
    net = read_net(run)
    methods = [("fe", fe_pattern(part, point, normal, along))]
    if net is not None:
        methods.append(("kinematic", net_pattern(net, point, normal, along)))
    if not any(pieces for _, pieces in methods):
        raise SceneError("--plane", args.plane, "cuts nothing of the formed part" +
                         (" nor of the kinematic net" if net is not None else ""))
    for method, pieces in methods:
        if not pieces:
            lines.append(f"{method}: the plane cuts nothing")
            continue
        files = write_pattern(pieces, stem.with_name(f"{stem.name}_{method}"))
        length = sum(float(np.linalg.norm(np.diff(flat, axis=0), axis=1).sum())
                     for _, flat, _ in pieces)
        lines.append(f"{method}: {len(pieces)} pieces, {length:.6g} mm of outline in the "
                     f"blank (written step {part.step}, load factor {part.load_factor:.6g}): "
                     + ", ".join(str(f) for f in files))
    return lines


def _on_rank_0(work, comm) -> int:
    """Post-processing on rank 0 (`export`, `pattern`): its lines printed, its SceneError
    one line and exit 2 on every rank."""
    error, lines = None, []
    if comm.rank == 0:
        try:
            lines = work()
        except SceneError as exc:
            error = exc
    error = comm.bcast(error, root=0)
    if error is not None:
        if comm.rank == 0:
            print(f"fibre-dolfinx: scene error: {error}", file=sys.stderr, flush=True)
        return error.exit_status
    if comm.rank == 0:
        print("\n".join(lines))
    return 0


EXIT_AT_ONCE = False      # a set-up stop: the process may skip its teardown (__main__.py)


def _set_up_stopped(exc: SetUpInterrupted, comm) -> int:
    """A signal during set-up: one line (rank 0) and 128 + the signal, at once."""
    if comm.rank == 0:
        print(f"fibre-dolfinx: {exc}", file=sys.stderr, flush=True)
    # the interpreter's last garbage collection walks the forms' expression graphs: 1-2 s for
    # 50 plies, and tearing them down more: time a stop has not got (nothing needs freeing,
    # nothing is open for writing); `python3 -m fibre_dolfinx` then exits at once
    gc.freeze()
    global EXIT_AT_ONCE
    EXIT_AT_ONCE = True
    if comm.size > 1:
        # each rank stopped where it was: another may wait in a collective for this one, and
        # MPI_Finalize would wait for it in turn; mpirun ends the job
        sys.stdout.flush()
        os._exit(exc.exit_status)
    return exc.exit_status


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.command == "export":
        return _on_rank_0(lambda: _export_files(args), MPI.COMM_WORLD)
    if args.command == "pattern":
        return _on_rank_0(lambda: _pattern_files(args), MPI.COMM_WORLD)
    if args.command == "schema":
        print(json.dumps(scene_json_schema(), indent=1) if args.json else describe_schema())
        return 0
    if args.command == "study":
        if MPI.COMM_WORLD.size > 1:       # the cases run their own MPI jobs (study.ranks)
            print("fibre-dolfinx: run a study on one process; give ranks = N in it",
                  file=sys.stderr)
            return 2
        try:
            run_study(Path(args.study), Path(args.out) if args.out else None,
                      overrides=args.set, cases=args.case)
        except SceneError as exc:
            print(f"fibre-dolfinx: scene error: {exc}", file=sys.stderr, flush=True)
            return exc.exit_status
        return 0

    # the JIT's C compiler build reports through INFO logging (set up by setuptools when it
    # compiles): keep the output to progress lines unless --verbose
    if not getattr(args, "verbose", False):
        logging.disable(logging.INFO)

    comm = MPI.COMM_WORLD
    stop = StopRequests(comm)
    try:
        if args.command == "fit":
            run_fit(Path(args.fit), Path(args.out) if args.out else None, comm,
                    say=lambda text: print(text, flush=True) if comm.rank == 0 else None)
            return 0
        with stop.handling():
            with stop.setting_up("setting up the mesh, the plies and the tools"):
                scene = load_scene(args.scene, args.set)
                if args.command == "check":
                    simulation = Simulation(scene, comm, from_rest=True)   # no JIT yet
                else:
                    out, saved = _outputs(args, scene, comm)   # paths, checkpoint: no JIT
                    simulation = Simulation(scene, comm,
                                            petsc_options=_petsc_options(args.petsc),
                                            from_rest=saved is None)
            for text in simulation.warnings:
                warn(comm, text)
            if args.command == "check":
                if comm.rank == 0:
                    for tool in simulation.problem.contacts.tools:
                        if tool.cad is not None:
                            print(f"tool {tool.name}: {tool.cad.line()}")
                    print(f"scene OK: {scene['title']}")
                return 0
            simulation.run(out, args.json, verbose=args.verbose, restart=saved, stop=stop)
        return 0
    except SceneError as exc:
        if comm.rank == 0:
            print(f"fibre-dolfinx: scene error: {exc}", file=sys.stderr, flush=True)
        return exc.exit_status
    except OutputError as exc:
        if comm.rank == 0:
            print(f"fibre-dolfinx: output error: {exc}; the converged steps written before "
                  "and the last checkpoint are kept (continue with --restart once there is "
                  "space)", file=sys.stderr, flush=True)
        return exc.exit_status
    except StepFailure as exc:
        if comm.rank == 0:
            print(f"fibre-dolfinx: {exc}", file=sys.stderr, flush=True)
        return exc.exit_status
    except SetUpInterrupted as exc:
        return _set_up_stopped(exc, comm)
    except Interrupted as exc:
        if comm.rank == 0:
            scene_arg = args.scene or "(default scene)"
            print(f"fibre-dolfinx: {exc}; outputs in {out}; continue with: fibre-dolfinx run "
                  f"{scene_arg} --restart {out}", file=sys.stderr, flush=True)
        return exc.exit_status
    except Exception:
        if stop.set_up_stop is not None:      # dolfinx's parallel JIT re-raised it as its own
            return _set_up_stopped(stop.set_up_stop, comm)
        if comm.size == 1:
            raise
        traceback.print_exc()
        sys.stderr.flush()
        comm.Abort(1)
