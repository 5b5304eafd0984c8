"""Scene → mesh → problem → solver → load path → outputs, with progress on rank 0."""

from __future__ import annotations

import platform
import time
from pathlib import Path

from mpi4py import MPI

from . import __version__, _compat
from .errors import StepFailure
from .locations import validate_locations
from .mesh import build_mesh
from .output import (
    FieldOutput,
    StepJournal,
    plot_convergence,
    plot_field_map,
    plot_probes,
    write_json,
)
from .probes import Probes
from .problem import MechanicsProblem
from .solver import SNESSolver
from .stepping import run_load_path


def _fmt(value) -> str:
    return "-" if value is None else f"{value:.2e}"


def make_solver(problem: MechanicsProblem, options: dict, on_iteration=None) -> SNESSolver:
    """The scene's [solver] settings on the problem's forms; `options` add PETSc options."""
    spec = problem.scene["solver"]
    return SNESSolver(
        problem.residuals, problem.unknowns, problem.jacobian, problem.bcs,
        external=problem.external, nodal_loads=problem.point_loads.subtract_from,
        eps_u=spec["eps_u"], eps_d=spec["eps_d"], max_it=spec["max_it"],
        roundoff_stop=spec["roundoff_stop"], line_search=spec["line_search"],
        linear_solver=spec["linear_solver"], options={**spec["petsc_options"], **options},
        on_iteration=on_iteration, before_assembly=problem.before_assembly,
        jit_options=problem.jit_options, prolongation=problem.prolongation,
        scalar=problem.scalar)


class Simulation:
    """A validated scene made ready to run: mesh, problem and probe locations are built (and
    every tag checked) here, before any JIT compilation; run() compiles, solves and writes."""

    def __init__(self, scene: dict, comm: MPI.Comm = MPI.COMM_WORLD):
        self.scene, self.comm = scene, comm
        self.mesh_data = build_mesh(scene, comm)
        validate_locations(scene, self.mesh_data, ("bc", "probe", "tool"))
        self.problem = MechanicsProblem(scene, self.mesh_data)
        self.probes = Probes(scene["probe"], self.problem)
        self.solver: SNESSolver | None = None
        self.summary: dict = {}

    def _say(self, text: str) -> None:
        if not self.quiet and self.comm.rank == 0:
            print(text, flush=True)

    def run(self, out_dir: Path, json_path: Path | None = None, verbose: bool = False,
            petsc_options: dict | None = None, quiet: bool = False) -> dict:
        """Solve the load path; returns the summary (also written to json_path).

        Raises StepFailure, after writing the outputs of the last converged step, when the load
        path cannot be completed."""
        t_start = time.perf_counter()
        self.quiet = quiet
        comm, problem, probes, scene = self.comm, self.problem, self.probes, self.scene
        out_dir = Path(out_dir)
        json_path = Path(json_path) if json_path is not None else out_dir / "summary.json"
        if comm.rank == 0:
            out_dir.mkdir(parents=True, exist_ok=True)
        comm.barrier()

        def on_iteration(record: dict) -> None:
            if probes:
                record["probes"] = probes.evaluate()
            if verbose:
                power = record["power_d"]
                self._say(f"    it {record['iteration']:2d}  eps_u {_fmt(record['eps_u'])}  "
                          f"eps_d {_fmt(record['eps_d'])}  n_d "
                          f"{'-' if power is None else format(power, '.2f')}")

        solver = self.solver = make_solver(problem, petsc_options or {}, on_iteration)
        probes.reaction_force = solver.reaction
        probes.reactions = solver.layout.reactions
        writer = FieldOutput(problem, out_dir) if scene["output"]["fields"] else None
        summary = self.summary = {
            "title": scene["title"], "status": "running", "message": "",
            "kinematics": problem.kind, "element": problem.technology.name,
            "mesh": self.mesh_data.summary(),
            "dofs": solver.x.getSize(),           # the unknowns Newton solves for
            "ranks": comm.size, "steps": [], "timing": {}, "outputs": {},
            "versions": {"fibre_dolfinx": __version__, "dolfinx": _compat.DOLFINX_VERSION,
                         "python": platform.python_version()},
        }
        count = scene["steps"]["count"]
        converged = {"n": 0}
        journal = StepJournal(out_dir / "steps.jsonl", comm)

        def label(record: dict) -> str:
            """'step k of N' while the plan holds; after a cut-back the count is open."""
            if not scene["steps"]["adaptive"] and all(s["converged"] for s in summary["steps"]):
                return f"step {record['step']} of {count}"
            return f"step {record['step']} (increment {record['increment']:.3g})"

        def on_step(record: dict) -> None:
            summary["steps"].append(record)
            elapsed = time.perf_counter() - t_start
            lam = record["load_factor"]
            n_it = max(0, len(record["iterations"]) - 1)
            last = record["iterations"][-1] if record["iterations"] else {}
            if record["converged"]:
                if probes.profiles:
                    record["profiles"] = probes.last_profiles
                eta = elapsed / lam * (1.0 - lam) if lam > 0 else 0.0
                self._say(f"{label(record)}  load factor {lam:.4f}  {n_it} Newton its  "
                          f"eps_u {_fmt(last.get('eps_u'))}  elapsed {elapsed:.1f} s  "
                          f"left ~{eta:.1f} s")
                converged["n"] += 1
                if writer is not None and (converged["n"] % scene["output"]["every"] == 0
                                           or lam >= 1.0):
                    writer.write(lam)
            elif record["reason"] == "PENALTY_RAISED":
                self._say(f"{label(record)}  load factor {lam:.4f}  converged in {n_it} its, "
                          "but a tool's penetration exceeds its tolerance: penalty raised, "
                          "solving again")
            else:
                self._say(f"{label(record)}  load factor {lam:.4f}  FAILED after {n_it} its "
                          f"({record['reason']}): cutting back")
            self._timing(writer, t_start)
            journal.append(record)
            if journal.due():
                write_json(json_path, summary, comm)

        initial = probes.evaluate() if probes else {}
        # Only a StepFailure (reached collectively) finalises the outputs before re-raising;
        # any other exception propagates at once, so that `python3 -m mpi4py` aborts all ranks
        # instead of hanging in a collective clean-up that the failed rank never reaches.
        try:
            run_load_path(problem, solver, scene["steps"], on_step,
                          probes.at_step if probes else None)
            summary["status"] = "completed"
        except StepFailure as exc:
            summary["status"], summary["message"] = "failed", str(exc)
            self._finalise(writer, initial, out_dir, json_path, t_start)
            raise
        self._finalise(writer, initial, out_dir, json_path, t_start)
        self._say(f"done in {summary['timing']['total_s']:.1f} s; outputs in {out_dir}")
        return summary

    def _timing(self, writer, t_start: float) -> None:
        timing = dict(self.solver.timing)
        if writer is not None:
            timing["jit_s"] += writer.jit_s
        timing["total_s"] = time.perf_counter() - t_start
        self.summary["timing"] = timing

    def _finalise(self, writer, initial: dict, out_dir: Path, json_path: Path,
                  t_start: float) -> None:
        """Close the field files, plot, write the final JSON and release the solver."""
        summary = self.summary
        if summary["steps"]:
            summary["steps"][0]["initial_probes"] = initial
        if writer is not None:
            writer.close()
            summary["outputs"].update(writer.files)
        if self.scene["output"]["plots"]:
            summary["outputs"].update(self._plots(writer, out_dir))
        summary["outputs"]["json"] = str(json_path)
        self._timing(writer, t_start)
        write_json(json_path, summary, self.comm)
        self.solver.close()

    def _plots(self, writer, out_dir: Path) -> dict:
        files, problem, summary = {}, self.problem, self.summary
        title = summary["title"]
        if self.comm.rank == 0:
            path = out_dir / "convergence.png"
            plot_convergence(summary["steps"], path, title)
            files["convergence_plot"] = str(path)
            if any(s["probes"] for s in summary["steps"] if s["converged"]):
                path = out_dir / "probes.png"
                plot_probes(summary["steps"], path, title)
                files["probe_plot"] = str(path)
        if writer is not None and problem.kind != "solid":
            for name, label in (("shear_angle", "shear angle [deg]"),
                                ("fibre_strain_1", "fibre strain, family 1"),
                                ("thickness", "thickness [mm]")):
                values = writer.cell_values(name)
                if values is not None:
                    path = out_dir / f"{name}_map.png"
                    plot_field_map(problem, values, label, path, title)
                    files[f"{name}_map"] = str(path)
                    break
        return self.comm.bcast(files, root=0)          # the same summary on every rank


def run(scene: dict, out_dir: Path, json_path: Path | None = None, verbose: bool = False,
        petsc_options: dict | None = None, comm: MPI.Comm = MPI.COMM_WORLD,
        quiet: bool = False) -> dict:
    """Build and run a validated scene (see :class:`Simulation`)."""
    return Simulation(scene, comm).run(out_dir, json_path, verbose, petsc_options, quiet)
