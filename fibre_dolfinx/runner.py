"""Scene → mesh → problem → solver → load path → outputs, with progress on rank 0.

Stops and restarts (issue 10): the run handles SIGINT and SIGTERM (interrupt.py), stopping
between Newton iterations; the field files are one per step (step_files.py) and a checkpoint
of the committed state is written every `checkpoint.every` converged steps (checkpoint.py).
`run(..., restart=DIR)` continues from the checkpoint in DIR with the increments the
uninterrupted run would have taken."""

from __future__ import annotations

import contextlib
import time
from pathlib import Path

from mpi4py import MPI

from .core.errors import Interrupted, OutputError, SceneError, StepFailure
from .core.interrupt import StopRequests
from .core.paths import check_outputs
from .forms.problem import MechanicsProblem
from .mesh.build import build_mesh
from .mesh.locations import validate_locations
from .mesh.scene_checks import check_scene_on_mesh, check_start
from .outputs import checkpoint as checkpoints
from .outputs.fields import FieldOutput
from .outputs.probes import Probes
from .outputs.records import write_json
from .parts.tools import check_initial_gaps
from .reporting import RunReport
from .solving.petsc_options import base_options, check_options
from .solving.solver import SNESSolver, SolverSettings
from .solving.stepping import LoadPath, run_load_path
from .spaces.elements import TECHNOLOGIES, resolve


def check_solver_options(scene: dict, options: dict, comm: MPI.Comm) -> None:
    """The scene's and the command line's PETSc options, tried by PETSc before any JIT."""
    spec = scene["solver"]
    user = {**spec["petsc_options"], **options}
    fields = {key: f"solver.petsc_options.{key}" for key in spec["petsc_options"]}
    fields.update({key: "--petsc" for key in options})
    if user.get("pc_type") == "fieldsplit":
        name = scene["element"]["type"]
        technology = TECHNOLOGIES.get(name)
        if (technology is None or not technology.assumed_fibre_strain
                or technology.semi_quadratic or len(scene.get("ply") or []) > 1):
            raise SceneError(fields["pc_type"], "fieldsplit", "splits the displacement from "
                             "the assumed fibre strains: it needs a multi-field element (QTR_CMF,"
                             f" QUAD_CMF, QTR_TMF) of one ply, not {name}")
    check_options(base_options(spec["line_search"], spec["max_it"], spec["linear_solver"]),
                  user, fields, comm)


class Simulation:
    """A validated scene made ready to run: mesh, problem and probe locations are built (and
    every tag checked) here, before any JIT compilation; run() compiles, solves and writes."""

    def __init__(self, scene: dict, comm: MPI.Comm = MPI.COMM_WORLD,
                 petsc_options: dict | None = None, from_rest: bool = False):
        """`from_rest`: check now (before any JIT) what a load path from rest needs, as the
        command line does; run() checks it otherwise (before compiling the forms)."""
        self.scene, self.comm = scene, comm
        self.petsc_options = dict(petsc_options or {})
        self.start_checked = False
        check_solver_options(scene, self.petsc_options, comm)
        self.mesh_data = build_mesh(scene, comm)
        validate_locations(scene, self.mesh_data, ("bc", "probe", "tool"))
        check_scene_on_mesh(scene, self.mesh_data,
                            resolve(scene["element"]["type"], self.mesh_data.cell_type).degree)
        if from_rest:
            check_start(scene, self.mesh_data)
            check_initial_gaps(scene, self.mesh_data)
            self.start_checked = True
        self.warnings: list[str] = list(self.mesh_data.warnings)
        self.problem = MechanicsProblem(scene, self.mesh_data)
        self.probes = Probes(scene["probe"], self.problem)
        self.solver: SNESSolver | None = None
        self.summary: dict = {}

    def run(self, out_dir: Path, json_path: Path | None = None, verbose: bool = False,
            petsc_options: dict | None = None, quiet: bool = False,
            restart: Path | checkpoints.Saved | None = None,
            stop: StopRequests | None = None) -> dict:
        """Solve the load path; returns the summary (also written to json_path).

        Raises StepFailure, after writing the outputs of the last converged step, when the load
        path cannot be completed, and Interrupted when a signal (SIGINT, SIGTERM) stopped it,
        after writing the outputs, the checkpoint and the summary of the last converged step.
        `restart`: the output directory (or its read checkpoint) of a run to continue."""
        self.stop = stop if stop is not None else StopRequests(self.comm)
        check_outputs(Path(out_dir), Path(json_path) if json_path else None, self.comm)
        if restart is not None and not isinstance(restart, checkpoints.Saved):
            restart = checkpoints.read(Path(restart), self.comm)
            checkpoints.check_scene(restart, self.scene)
        if restart is None and not self.start_checked:
            check_start(self.scene, self.mesh_data)
            check_initial_gaps(self.scene, self.mesh_data)
        with self.stop.handling():
            set_up = contextlib.ExitStack()
            set_up.enter_context(self.stop.setting_up("compiling the forms"))
            try:
                return self._run(Path(out_dir), json_path, verbose,
                                 {**self.petsc_options, **(petsc_options or {})}, quiet,
                                 restart, set_up)
            finally:
                set_up.close()

    def _run(self, out_dir: Path, json_path: Path | None, verbose: bool, petsc_options: dict,
             quiet: bool, restart: checkpoints.Saved | None,
             set_up: contextlib.ExitStack) -> dict:
        """`set_up`: closed when the load path starts (a signal before raises at once)."""
        comm, problem, probes, scene, stop = (self.comm, self.problem, self.probes, self.scene,
                                              self.stop)
        json_path = Path(json_path) if json_path is not None else out_dir / "summary.json"
        if comm.rank == 0:
            out_dir.mkdir(parents=True, exist_ok=True)
        comm.barrier()
        report = self.report = RunReport(scene, problem, self.mesh_data.summary(),
                                         self.warnings, out_dir, json_path, comm, quiet, verbose)
        self.summary = summary = report.summary

        by_iterate = scene["output"]["iteration_probes"]

        def on_iteration(record: dict) -> None:
            if probes and by_iterate:
                record["probes"] = probes.evaluate()
            report.iteration(record)

        solver = self.solver = SNESSolver(problem, SolverSettings.of(scene["solver"],
                                                                     petsc_options),
                                          on_iteration=on_iteration, should_stop=stop.pending)
        summary["dofs"] = solver.x.getSize()        # the unknowns Newton solves for
        probes.reaction_force = solver.reaction
        probes.reactions = solver.layout.reactions
        writer = FieldOutput(problem, out_dir) if scene["output"]["fields"] else None
        saver = self.checkpoints = checkpoints.Checkpoints(out_dir, comm,
                                                           scene["checkpoint"]["every"])
        path = self.load_path = LoadPath()
        converged = {"n": 0}
        initial = probes.evaluate() if probes and restart is None else {}
        if restart is None:
            saver.discard()
        else:                                     # the state and the records up to then
            checkpoints.restore(restart, problem)
            path.set_state(restart.load_path)
            report.resume(restart.meta, path)
            saver.resume(restart)                 # its step records go on in their file
            initial, converged["n"] = restart.meta["initial_probes"], restart.meta["written"]
            if writer is not None:                # the step files after it are dropped
                writer.resume(path.load_factor)

        def on_step(record: dict) -> None:
            stopped = not record["converged"] and stop.pending()
            if stopped:
                record["reason"] = "INTERRUPTED"
            report.step(record, stop.name if stopped else None)
            if record["converged"]:
                if probes.profiles:
                    record["profiles"] = probes.last_profiles
                converged["n"] += 1
                lam = record["load_factor"]
                if writer is not None and (converged["n"] % scene["output"]["every"] == 0
                                           or lam >= 1.0):
                    t0 = time.perf_counter()
                    writer.write(lam)
                    solver.timing["output_s"] += time.perf_counter() - t0
                if saver.due(path.converged):
                    self._checkpoint(converged["n"], initial)
            t0 = time.perf_counter()
            report.journal_step(record, solver, writer, saver, bool(stop.pending()))
            solver.timing["journal_s"] += time.perf_counter() - t0
            if stop.pending():
                raise Interrupted(stop.pending(), stop.name, path.load_factor, path.converged)

        # Only a StepFailure or an Interrupted (reached collectively) finalises the outputs
        # before re-raising; any other exception propagates at once, so that `python3 -m
        # mpi4py` aborts all ranks instead of hanging in a collective clean-up that the failed
        # rank never reaches.
        set_up.close()          # from here a signal is recorded and looked at collectively
        try:
            run_load_path(problem, solver, scene["steps"], on_step,
                          probes.at_step if probes else None, path)
            summary["status"] = "completed"
        except StepFailure as exc:
            summary["status"], summary["message"] = "failed", str(exc)
            self._finalise(writer, initial)
            raise
        except OutputError as exc:
            # a full disk: the steps written before and the last checkpoint are kept; the
            # summary says so where it can still be written (the failed step's files are gone)
            summary["status"], summary["message"] = "failed", f"output error: {exc}"
            with contextlib.suppress(OutputError):
                write_json(json_path, summary, comm)
            solver.close()
            raise
        except Interrupted as exc:
            problem.restore()                     # the last converged state, for the record
            problem.set_load_factor(problem.committed_load_factor)
            summary["status"], summary["message"] = "interrupted", str(exc)
            if saver.every and path.converged and saver.step != path.converged:
                self._checkpoint(converged["n"], initial)
            self._finalise(writer, initial)
            raise
        try:
            self._finalise(writer, initial)
        except OutputError as exc:
            summary["status"], summary["message"] = "failed", f"output error: {exc}"
            with contextlib.suppress(OutputError):
                write_json(json_path, summary, comm)
            raise
        report.say(f"done in {summary['timing']['total_s']:.1f} s; outputs in {out_dir}")
        return summary

    def _checkpoint(self, written: int, initial: dict) -> None:
        """The committed state and what a restart needs to go on as this run would."""
        summary = self.summary
        meta = {"scene": checkpoints.comparable(self.scene),
                "load_path": self.load_path.get_state(), "steps": summary["steps"],
                "restarts": summary.get("restarts", []), "initial_probes": initial,
                "written": written}
        self.checkpoints.write(self.problem, meta, self.load_path.converged)
        summary["checkpoints"] = self.checkpoints.cost()

    def _finalise(self, writer, initial: dict) -> None:
        """The report's last JSON and plots, then the solver released."""
        self.report.finalise(self.solver, writer, self.checkpoints, initial)
        self.solver.close()


def run(scene: dict, out_dir: Path, json_path: Path | None = None, verbose: bool = False,
        petsc_options: dict | None = None, comm: MPI.Comm = MPI.COMM_WORLD,
        quiet: bool = False) -> dict:
    """Build and run a validated scene (see :class:`Simulation`)."""
    return Simulation(scene, comm).run(out_dir, json_path, verbose, petsc_options, quiet)
