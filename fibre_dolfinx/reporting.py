"""What a run reports while it runs and when it ends: the summary (strict JSON, written at
most every 5 s, at a stop and at the end), the step journal (one JSON line per step, flushed
as the step ends), one progress line per step on rank 0 (one per Newton iteration with
``--verbose``), the timing and the plots."""

from __future__ import annotations

import platform
import time
from collections.abc import Callable
from pathlib import Path

from mpi4py import MPI

from . import __version__
from .core import _compat
from .core.collective import warn
from .core.writes import agreed
from .outputs.plots import plot_convergence, plot_field_map, plot_probes
from .outputs.probes import probe_unit
from .outputs.records import StepJournal, write_json

# the map plotted on the deformed blank: the first of these fields a run writes
MAPS = (("shear_angle", "shear angle [deg]"),
        ("shear_angle_ply1", "shear angle, top ply [deg]"),        # laminates
        ("fibre_strain_1", "fibre strain, family 1"),
        ("thickness", "thickness [mm]"))


def _fmt(value) -> str:
    return "-" if value is None else f"{value:.2e}"


def probe_axis(scene: dict, problem) -> tuple[str, Callable[[float], float]]:
    """What probes.png plots against: the stroke [mm] of the first tool moved by a stroke or
    velocity curve (not by force), else the time [s] where time matters (inertia, a rate-
    dependent law), else the load factor [-]. Time = load factor x steps.duration."""
    duration = scene["steps"]["duration"]
    for tool in problem.contacts.tools:
        spec = tool.spec
        if spec.get("force") is None and (spec.get("stroke") or spec.get("velocity")):
            return (f"stroke of {tool.name} [mm]",
                    lambda lam, m=tool.motion: m.displacement(lam * duration))
    rates = any("viscous" in f["law"] for f in scene["material"])
    if scene.get("dynamics") is not None or rates:
        return "time [s]", lambda lam: lam * duration
    return "load factor [-]", float


class RunReport:
    """The summary and the journal of one run, and its lines on rank 0."""

    def __init__(self, scene: dict, problem, mesh_summary: dict, warnings: list[str],
                 out_dir: Path, json_path: Path, comm: MPI.Comm, quiet: bool, verbose: bool):
        self.scene, self.problem, self.comm = scene, problem, comm
        self.out_dir, self.json_path = out_dir, json_path
        self.quiet, self.verbose = quiet, verbose
        self.t_start = time.perf_counter()
        self.summary = {
            "title": scene["title"], "status": "running", "message": "",
            "kinematics": problem.kind, "element": problem.technology.name,
            "mesh": mesh_summary, "dofs": None, "ranks": comm.size, "steps": [],
            "timing": {}, "outputs": {}, "warnings": list(warnings),
            "versions": {"fibre_dolfinx": __version__, "dolfinx": _compat.DOLFINX_VERSION,
                         "python": platform.python_version()},
        }
        if problem.inertia:                       # [dynamics]: scheme, density, mass scaling
            self.summary["dynamics"] = problem.inertia.summary()
        cad = {tool.name: tool.cad for tool in problem.contacts.tools if tool.cad is not None}
        if cad:                                   # CAD tools: their mesh and its deviation
            self.summary["cad_tools"] = {name: c.as_dict() for name, c in cad.items()}
            for name, c in cad.items():
                self.say(f"tool {name}: {c.line()}")
        self.journal = StepJournal(out_dir / "steps.jsonl", comm)
        self.lam_start = 0.0
        self.first_step = True                    # PETSc's unused-options check, once

    def say(self, text: str) -> None:
        if not self.quiet and self.comm.rank == 0:
            print(text, flush=True)

    def resume(self, meta: dict, load_path) -> None:
        """A restart: the steps and restarts so far; the journal starts with its past."""
        self.summary["steps"] = meta["steps"]
        self.summary["restarts"] = meta["restarts"] + [
            {"step": load_path.converged, "load_factor": load_path.load_factor}]
        self.first_step = False
        for record in self.summary["steps"]:
            self.journal.append(record)
        self.lam_start = load_path.load_factor

    # -- while it runs ----------------------------------------------------------------------
    def iteration(self, record: dict) -> None:
        """A Newton iteration's line (--verbose)."""
        if self.verbose:
            power = record["power_d"]
            self.say(f"    it {record['iteration']:2d}  eps_u {_fmt(record['eps_u'])}  "
                     f"eps_d {_fmt(record['eps_d'])}  n_d "
                     f"{'-' if power is None else format(power, '.2f')}")

    def _label(self, record: dict) -> str:
        """'step k of N' while the plan holds; after a cut-back the count is open."""
        steps = self.scene["steps"]
        if not steps["adaptive"] and all(s["converged"] for s in self.summary["steps"]):
            return f"step {record['step']} of {steps['count']}"
        return f"step {record['step']} (increment {record['increment']:.3g})"

    def step(self, record: dict, stopped_by: str | None) -> None:
        """A step ended (converged or not): its record in the summary, its progress line."""
        if record["converged"] and self.problem.inertia:    # N·mm = mJ (parts/dynamics.py)
            record["energy"] = self.problem.inertia.energy()
        self.summary["steps"].append(record)
        elapsed = time.perf_counter() - self.t_start
        lam = record["load_factor"]
        n_it = max(0, len(record["iterations"]) - 1)
        last = record["iterations"][-1] if record["iterations"] else {}
        label = self._label(record)
        if record["converged"]:
            done = lam - self.lam_start
            eta = elapsed / done * (1.0 - lam) if done > 0 else 0.0
            ratio = record.get("energy", {}).get("ratio")
            kinetic = "" if ratio is None else f"  KE/W {ratio:.1e}"
            self.say(f"{label}  load factor {lam:.4f}  {n_it} Newton its  "
                     f"eps_u {_fmt(last.get('eps_u'))}{kinetic}  elapsed {elapsed:.1f} s  "
                     f"left ~{eta:.1f} s")
        elif stopped_by is not None:
            self.say(f"{label}  load factor {lam:.4f}  stopped by {stopped_by} "
                     f"after {n_it} its: the last converged step is kept")
        elif record["reason"] == "PENALTY_RAISED":
            self.say(f"{label}  load factor {lam:.4f}  converged in {n_it} its, but a tool's "
                     "penetration exceeds its tolerance: penalty raised, solving again")
        else:
            self.say(f"{label}  load factor {lam:.4f}  FAILED after {n_it} its "
                     f"({record['reason']}): cutting back")

    def journal_step(self, record: dict, solver, writer, checkpoints, stopping: bool) -> None:
        """After a step's outputs: PETSc's unused options (after the first), the timing, the
        journal line, and the summary when due or when a stop is pending."""
        if self.first_step:
            self.first_step = False
            self.unused_options(solver)
        self.timing(solver, writer, checkpoints)
        self.journal.append(record)
        if self.journal.due() or stopping:    # a stop: the summary says so at once
            write_json(self.json_path, self.summary, self.comm)

    def unused_options(self, solver) -> None:
        """PETSc options that nothing read in the first solve: a one-line warning."""
        names = solver.unused_options()
        if names:
            text = ("PETSc options never used (misspelt, or for another solver): "
                    + ", ".join(f"{k}={solver.user_options[k]}" for k in names))
            self.summary["warnings"].append(text)
            warn(self.comm, text)

    def timing(self, solver, writer, checkpoints) -> None:
        timing = dict(solver.timing)
        if writer is not None:
            timing["jit_s"] += writer.jit_s
        timing["checkpoint_s"] = checkpoints.seconds
        timing["total_s"] = time.perf_counter() - self.t_start
        self.summary["timing"] = timing
        self.summary["linear"] = dict(solver.linear)

    # -- at the end -------------------------------------------------------------------------
    def finalise(self, solver, writer, checkpoints, initial: dict) -> None:
        """Close the field files, write the JSON, plot, write the final JSON (the JSON before
        the plots too: a stop's grace period may end during them)."""
        summary = self.summary
        if summary["steps"]:
            summary["steps"][0]["initial_probes"] = initial
        if writer is not None:
            writer.close()
            summary["outputs"].update(writer.files)
        summary["outputs"]["json"] = str(self.json_path)
        self.timing(solver, writer, checkpoints)
        write_json(self.json_path, summary, self.comm)
        if self.scene["output"]["plots"]:
            summary["outputs"].update(self._plots(writer))
        self.timing(solver, writer, checkpoints)
        write_json(self.json_path, summary, self.comm)

    def _plots(self, writer) -> dict:
        files, summary, title = {}, self.summary, self.summary["title"]
        with agreed(self.comm, self.out_dir / "convergence.png"):
            if self.comm.rank == 0:
                path = self.out_dir / "convergence.png"
                plot_convergence(summary["steps"], path, title)
                files["convergence_plot"] = str(path)
        with agreed(self.comm, self.out_dir / "probes.png"):
            if self.comm.rank == 0 and any(s["probes"] for s in summary["steps"]
                                           if s["converged"]):
                path = self.out_dir / "probes.png"
                units = {spec["name"]: probe_unit(spec) for spec in self.scene["probe"]}
                plot_probes(summary["steps"], path, title, probe_axis(self.scene,
                                                                      self.problem), units)
                files["probe_plot"] = str(path)
        if writer is not None and self.problem.kind != "solid":
            for name, label in MAPS:
                values = writer.cell_values(name)
                if values is not None:
                    path = self.out_dir / f"{name}_map.png"
                    plot_field_map(self.problem, values, label, path, title)
                    files[f"{name}_map"] = str(path)
                    break
        return self.comm.bcast(files, root=0)          # the same summary on every rank
