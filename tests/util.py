"""Helpers shared by the tests."""

from __future__ import annotations

import copy
import os
import shlex
import subprocess
import sys
from pathlib import Path

from mpi4py import MPI

from fibre_dolfinx.runner import run
from fibre_dolfinx.scene import load_scene, read_toml

REPO = Path(__file__).resolve().parents[1]
DEMOS = REPO / "demos"
COMM = MPI.COMM_WORLD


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
    return COMM.bcast(result, root=0)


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
    return COMM.bcast(result, root=0)
