"""Helpers shared by the tests."""

from __future__ import annotations

import copy
import importlib.util
import os
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
from comm import COMM, bcast_from_rank0
from mpi4py import MPI

from fibre_dolfinx.runner import run
from fibre_dolfinx.scene import load_scene, read_toml
from fibre_dolfinx.spaces.elements import quadrature_points

REPO = Path(__file__).resolve().parents[1]
DEMOS = REPO / "demos"


# a membrane over a roller with its kinematic net (test_kinematic_baseline.py; the bad-input
# cases of test_bad_input.py start from it too)
ROLLER_SCENE = {
    "mesh": {"geometry": "rectangle", "gdim": 3,
             "params": {"width": 40.0, "height": 40.0, "nx": 4, "ny": 4, "pattern": "right"}},
    "kinematics": {"kind": "membrane", "thickness": 1.0},
    "material": [{"law": "elastic_isotropic", "volume_fraction": 0.5, "modulus": 1.0},
                 {"law": "elastic_fibre", "volume_fraction": 0.25, "modulus": 100.0,
                  "angle": 45.0},
                 {"law": "elastic_fibre", "volume_fraction": 0.25, "modulus": 100.0,
                  "angle": -45.0}],
    "bc": [{"where": "x > -1", "fix": ["x", "y", "z"]}],
    # a cylinder (R = 30 mm, axis along y) under the blank's centre, its top at the fabric's
    # lower face: the net of a developable surface has no shear
    "tool": [{"name": "roller", "shape": "cylinder", "params": {"radius": 30.0},
              "axis": [0.0, 1.0, 0.0], "position": [20.0, 20.0, -30.5]}],
    "kinematic_drape": {"tool": "roller"},
}


def load_demo(name: str):
    """A literate demo script (demos/NAME.py) as a module: main(out, short) runs it."""
    spec = importlib.util.spec_from_file_location(f"demo_{name}", DEMOS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def demo_raw(name: str) -> dict:
    return read_toml(DEMOS / name)


def run_raw(raw: dict, out: Path, overrides: list[str] | None = None) -> dict:
    """Validate and run a raw scene dict quietly on all ranks; returns the summary."""
    scene = load_scene(DEMOS / "scene.toml", overrides, raw=copy.deepcopy(raw))
    return run(scene, out, quiet=True, comm=COMM)


def run_demo(name: str, out: Path, overrides: list[str] | None = None) -> dict:
    return run_raw(demo_raw(name), out, overrides)


def clean_env(**extra: str) -> dict:
    """Environment for a child process that starts its own MPI job (or a singleton)."""
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("OMPI_", "PMIX_", "PRTE_", "OPAL_"))}
    env.update(OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
               PYTHONDONTWRITEBYTECODE="1")
    env.update(extra)
    return env


def cli_per_rank(args: list[str], ranks: int = 2, timeout: float = 300.0, **env: str):
    """Run the CLI on `ranks` ranks from rank 0 and return ({rank: exit status}, {rank: stderr
    lines}, stdout) on every rank; each rank reports its own exit status."""
    result = None
    if COMM.rank == 0:
        command = shlex.join([sys.executable, "-m", "fibre_dolfinx", *args])
        proc = subprocess.run(
            ["mpirun", "--oversubscribe", "--tag-output", "-n", str(ranks), "sh", "-c",
             f'{command}; echo "exit-status $?"'],
            capture_output=True, text=True, timeout=timeout, env=clean_env(**env), cwd=REPO)
        status, errors = {}, {r: [] for r in range(ranks)}
        for line in proc.stdout.splitlines():
            tag, _, text = line.partition("<stdout>:")
            if text.startswith("exit-status"):
                status[int(tag.strip("[]").split(",")[1])] = int(text.split()[1])
        for line in proc.stderr.splitlines():
            tag, _, text = line.partition("<stderr>:")
            if text and not text.startswith("INFO:"):
                errors[int(tag.strip("[]").split(",")[1])].append(text)
        result = (status, errors, proc.stdout)
    return bcast_from_rank0(result)


def cli(args: list[str], ranks: int = 1, timeout: float = 600.0, **env: str):
    """Run `python3 -m fibre_dolfinx ARGS` on `ranks` ranks from rank 0; the CompletedProcess
    is broadcast to all ranks."""
    result = None
    if COMM.rank == 0:
        command = [sys.executable, "-m", "fibre_dolfinx", *args]
        if ranks > 1:
            command = ["mpirun", "--oversubscribe", "--tag-output", "-n", str(ranks), *command]
        proc = subprocess.run(command, capture_output=True, text=True, timeout=timeout,
                              env=clean_env(**env), cwd=REPO)
        result = subprocess.CompletedProcess(proc.args, proc.returncode, proc.stdout,
                                             proc.stderr)
    return bcast_from_rank0(result)


def make_problem(raw: dict):
    """A MechanicsProblem from a raw scene dict (mesh, kinematics, material, ...), no solver."""
    from fibre_dolfinx.forms.problem import MechanicsProblem
    from fibre_dolfinx.mesh.build import build_mesh

    scene = load_scene(DEMOS / "scene.toml", None, raw=copy.deepcopy(raw))
    return MechanicsProblem(scene, build_mesh(scene, COMM))


def set_displacement(problem, function) -> None:
    """u = function(x) with x of shape (3, n), returning (dim, n)."""
    problem.u.interpolate(function)
    problem.u.x.scatter_forward()


def set_affine(problem, F) -> None:
    """The homogeneous deformation x = F·X (u = (F − I)·X), F of the displacement's size."""
    F = np.asarray(F, dtype=float)
    dim = F.shape[0]
    set_displacement(problem, lambda x: (F - np.eye(dim)) @ x[:dim])


def stress_probe(problem, index: int = 0):
    """A callable giving the Cauchy stress σ_i of fraction `index` at the first quadrature
    point of the first cell (for homogeneous states any cell will do), the same on every rank;
    the expression is compiled once. Calls problem.before_assembly() first (state laws)."""
    from fibre_dolfinx.core import _compat

    law = problem.sheet.laws[index][1]
    degree = problem.sheet.measure(law).metadata()["quadrature_degree"]
    expr = law.cauchy(problem.kin)
    compiled = _compat.expression(expr, quadrature_points(problem.mesh_data.cell_type, degree))
    dim = expr.ufl_shape[0]
    owner = problem.num_owned_cells > 0
    owners = COMM.allreduce(int(owner), op=MPI.SUM)

    def evaluate() -> np.ndarray:
        problem.before_assembly()
        values = np.zeros(dim * dim)
        if owner:
            values = compiled.eval(np.array([0], dtype=np.int32))[0, : dim * dim]
        return (COMM.allreduce(values, op=MPI.SUM) / owners).reshape(dim, dim)
    return evaluate
