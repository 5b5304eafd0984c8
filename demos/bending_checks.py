# ---
# jupyter:
#   jupytext:
#     text_representation:
#       format_name: percent
# ---

# %% [markdown]
# # Bending stiffness: the cantilever's mesh series and what bending costs
#
# `[bending]` adds a Kirchhoff–Love bending energy to the QTR membrane by C0 interior penalty
# (docs/bending.md). Two studies:
#
# 1. A cantilever strip 10 × 1 mm, D = 1 N·mm, clamped at x = 0, under a dead tip load
#    P = 3 EI/L² (tip deflection 0.6 L): the tip displacement on 6 × 1, 12 × 1 and 24 × 1 QTR
#    meshes against the inextensible elastica (numpy shooting, tests/reference/elastica.py),
#    the order of convergence from the three errors.
# 2. Cost: a 100 × 100 mm membrane, stretched by 0.5 % and then sagging under its weight, run
#    without and with bending (D = 1 N·mm) on the same mesh and load path: the median wall time
#    per Newton iteration (assembly + linear solve) and the run time without JIT, medians over
#    repeats. The machine is shared: the times are under load.
#
# What we find (2 ranks, shared cores): see the results printed and docs/bending.md.

# %%
from __future__ import annotations

import importlib.util
import math
import statistics
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fibre_dolfinx.outputs.records import write_json
from fibre_dolfinx.studies.demo import command_line, run_scene, say

HERE = Path(__file__).resolve().parent
COMM = MPI.COMM_WORLD
_spec = importlib.util.spec_from_file_location(
    "elastica", HERE.parent / "tests" / "reference" / "elastica.py")
elastica = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(elastica)

D = 1.0


def strip(length: float, width: float, nx: int, loads: list, steps: int) -> dict:
    return {
        "mesh": {"geometry": "rectangle", "gdim": 3,
                 "params": {"width": length, "height": width, "nx": nx, "ny": 1}},
        "kinematics": {"kind": "membrane", "thickness": 0.1},
        "element": {"type": "QTR"},
        "material": [{"law": "elastic_isotropic", "volume_fraction": 1.0, "modulus": 1.0e5,
                      "poisson": 0.0}],
        "bending": {"rigidity": D, "clamped": ["left"]},
        "bc": [{"tag": "left", "fix": ["x", "y", "z"]}],
        "load": loads, "steps": {"count": steps},
        "output": {"fields": False, "plots": False},
    }


def tip_mean(simulation, length: float) -> np.ndarray:
    u = simulation.problem.u
    n = u.function_space.dofmap.index_map.size_local
    X = u.function_space.tabulate_dof_coordinates()[:n]
    at = np.isclose(X[:, 0], length)
    total = COMM.allreduce(u.x.array.reshape(-1, 3)[:n][at].sum(axis=0), op=MPI.SUM)
    return total / COMM.allreduce(int(at.sum()), op=MPI.SUM)


# %% [markdown]
# ## 1. The cantilever under a tip load against the elastica

# %%
def cantilever_series(out: Path, meshes=(6, 12, 24), k: float = 3.0) -> dict:
    length, width = 10.0, 1.0
    P = k * D * width / length ** 2
    loads = [{"type": "point_force", "at": [length, y, 0.0], "force": [0.0, 0.0, -P * share]}
             for y, share in ((0.0, 1 / 6), (width / 2, 2 / 3), (width, 1 / 6))]
    ref = elastica.tip_load(k, length, D * width)
    deflection = -ref["z"]
    say(f"elastica, P L^2/EI = {k:g}: tip deflection {deflection / length:.6f} L, "
        f"shortening {(length - ref['x']) / length:.6f} L")
    rows = []
    for nx in meshes:
        summary, simulation = run_scene(strip(length, width, nx, loads, 6), out / f"tip_{nx}")
        tip = tip_mean(simulation, length)
        error = (-tip[2] - deflection) / deflection
        its = [len(s["iterations"]) - 1 for s in summary["steps"]]
        rows.append({"nx": nx, "deflection": -tip[2], "error": error,
                     "shortening": -tip[0], "newton_iterations": its})
    for a, b in zip(rows, rows[1:], strict=False):
        b["order"] = math.log(abs(a["error"]) / abs(b["error"])) / math.log(b["nx"] / a["nx"])
    for r in rows:
        say(f"  {r['nx']:3d} x 1: deflection {r['deflection'] / length:.6f} L, error "
            f"{r['error']:+.2e}, order {r.get('order', float('nan')):.2f}, Newton "
            f"{r['newton_iterations']}")
    return {"reference_deflection": deflection, "meshes": rows}


# %% [markdown]
# ## 2. What bending costs: per Newton iteration and per run

# %%
def sagging_square(n: int, bending: bool) -> dict:
    raw = {
        "mesh": {"geometry": "rectangle", "gdim": 3,
                 "params": {"width": 100.0, "height": 100.0, "nx": n, "ny": n}},
        "kinematics": {"kind": "membrane", "thickness": 0.5},
        "element": {"type": "QTR"},
        "material": [{"law": "elastic_isotropic", "volume_fraction": 1.0, "modulus": 1000.0,
                      "poisson": 0.3}],
        "bc": [{"tag": "left", "fix": ["x", "z"]}, {"tag": "bottom", "fix": ["y", "z"]},
               {"tag": "right", "fix": ["z"], "displacement": {"x": 0.5},
                "ramp": [[0.0, 0.0], [0.25, 1.0], [1.0, 1.0]]},
               {"tag": "top", "fix": ["z"], "displacement": {"y": 0.5},
                "ramp": [[0.0, 0.0], [0.25, 1.0], [1.0, 1.0]]}],
        "load": [{"type": "gravity", "force_per_area": [0.0, 0.0, -1e-3],
                  "ramp": [[0.0, 0.0], [0.25, 0.0], [1.0, 1.0]]}],
        "steps": {"count": 4},
        # the flat, stress-free membrane of the first step is singular out of its plane
        "solver": {"petsc_options": {"mat_mumps_icntl_24": 1}},
        "output": {"fields": False, "plots": False},
    }
    if bending:
        raw["bending"] = {"rigidity": D}
    return raw


def cost(out: Path, n: int, repeats: int) -> dict:
    result = {}
    for bending in (False, True):
        per_iteration, per_run, its = [], [], None
        for r in range(repeats + 1):         # the first run compiles: not counted
            summary, _ = run_scene(sagging_square(n, bending), out / f"cost_{bending}_{r}")
            timing = summary["timing"]
            n_its = sum(len(s["iterations"]) - 1 for s in summary["steps"])
            work = timing["assemble_s"] + timing["solve_s"]
            if r > 0:
                per_iteration.append(work / n_its)
                per_run.append(timing["total_s"] - timing["jit_s"])
            its = n_its
        key = "bending" if bending else "membrane"
        result[key] = {"per_iteration_s": statistics.median(per_iteration),
                       "run_s": statistics.median(per_run), "newton_iterations": its}
    m, b = result["membrane"], result["bending"]
    result["ratio_per_iteration"] = b["per_iteration_s"] / m["per_iteration_s"]
    result["ratio_per_run"] = b["run_s"] / m["run_s"]
    say(f"cost on {n} x {n} QTR ({COMM.size} rank(s), shared cores), medians of {repeats}: "
        f"membrane {m['per_iteration_s'] * 1e3:.1f} ms/iteration, {m['run_s']:.2f} s/run "
        f"({m['newton_iterations']} its); with bending {b['per_iteration_s'] * 1e3:.1f} "
        f"ms/iteration, {b['run_s']:.2f} s/run ({b['newton_iterations']} its): "
        f"{result['ratio_per_iteration']:.2f} x per iteration, {result['ratio_per_run']:.2f} x "
        "per run")
    return result


# %%
def main(out: Path, short: bool = False) -> dict:
    """--short: the same cantilever series; the cost on 8 x 8 cells, one repeat."""
    results = {"cantilever": cantilever_series(out),
               "cost": cost(out, 8 if short else 24, 1 if short else 3)}
    write_json(out / "bending_checks.json", results, COMM)
    return results


if __name__ == "__main__":
    command_line(main, __doc__ or "bending checks", Path("results/bending_checks"))
