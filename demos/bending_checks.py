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
# 2. Cost: the inflated sphere octant of sphere_inflation_svk.toml (R = 1 mm, stretch 1.1),
#    run without and with bending (D = 0.01 N·mm, the symmetry edges clamped) on the same mesh
#    and load path: the median wall time per Newton iteration (assembly + linear solve) and
#    the run time without JIT, medians over repeats. The machine is shared: times under load.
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
def inflated_sphere(n: int, bending: bool, rigidity: float = 0.01) -> dict:
    """An octant of a sphere R = 1 mm (h0 = 0.1 mm, St Venant–Kirchhoff E = 1 MPa, ν = 0.3)
    inflated by a follower pressure to a stretch of about 1.1 (sphere_inflation_svk.toml), on
    n² cells; with bending the symmetry edges are clamped
    (their slope is the symmetry's)."""
    raw = {
        "mesh": {"geometry": "sphere", "params": {"pattern": "octant", "n": n, "radius": 1.0}},
        "kinematics": {"kind": "membrane", "thickness": 0.1},
        "element": {"type": "QTR"},
        "material": [{"law": "elastic_isotropic", "volume_fraction": 1.0, "modulus": 1.0,
                      "poisson": 0.3}],
        "bc": [{"tag": "x0", "fix": ["x"]}, {"tag": "y0", "fix": ["y"]},
               {"tag": "z0", "fix": ["z"]}],
        "load": [{"type": "pressure", "pressure": 0.027272727272727275}],
        "steps": {"count": 4},
        "solver": {"eps_u": 1e-10, "eps_d": 1e-10},
        "output": {"fields": False, "plots": False},
        "probe": [{"name": "pole", "type": "displacement", "at": [0.0, 0.0, 1.0],
                   "component": "z"}],
    }
    if bending:
        raw["bending"] = {"rigidity": rigidity, "clamped": ["x0", "y0", "z0"]}
    return raw


def inflation_stretch(pressure: float, rigidity: float) -> float:
    """The closed form's stretch λ of the sphere at a pressure [MPa]: the membrane's
    p = E h0 (λ² − 1) / ((1 − ν) R λ) and bending's 2 D (λ − 1) / (R³ λ²) (Π_b = 4π D (λ − 1)²:
    κ = (λ − 1)/R in both directions; δΠ_b = p δV, V = 4π R³ λ³ / 3), by bisection."""
    def p(lam: float) -> float:
        return 0.1 * (lam ** 2 - 1) / (0.7 * lam) + 2 * rigidity * (lam - 1) / lam ** 2
    lo, hi = 1.0, 2.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if p(mid) < pressure else (lo, mid)
    return 0.5 * (lo + hi)


def iteration_seconds(simulation, repeats: int) -> float:
    """The median wall time [s] of one Newton iteration's work on the problem's current state:
    assemble the residual and the Jacobian (every rule), factorise and solve with MUMPS."""
    from petsc4py import PETSc

    from fibre_dolfinx.core import _compat
    from fibre_dolfinx.solving.assembly import Assembly
    problem = simulation.problem
    assembly = Assembly(problem.residuals, problem.unknowns, problem.jacobian, problem.bcs)
    A = assembly.create_matrix()
    b, x = A.createVecRight(), A.createVecLeft()
    times = []
    for _ in range(repeats):
        COMM.barrier()
        t0 = MPI.Wtime()
        local = np.zeros(assembly.local_sizes[0])
        for form in assembly.F[0]:
            _compat.assemble_vector_array(local, form)
        assembly.matrix(A, problem.bcs)
        b.array[:] = local[:len(b.array)]
        ksp = PETSc.KSP().create(COMM)
        ksp.setOperators(A)
        ksp.setType("preonly")
        ksp.getPC().setType("lu")
        ksp.getPC().setFactorSolverType("mumps")
        ksp.solve(b, x)
        ksp.destroy()
        times.append(COMM.allreduce(MPI.Wtime() - t0, op=MPI.MAX))
    return statistics.median(times)


def cost(out: Path, n: int, repeats: int) -> dict:
    """Per Newton iteration: the same iteration's work (iteration_seconds) on the inflated
    sphere of n² QTR cells, with and without bending, at the bending run's final state. Per
    run: both runs on the coarse 8² octant, where the membrane alone converges too (on 16² and
    finer the QTR membrane alone does not: its mid-edge nodes, on the chords of a faceted
    sphere, have no stiffness out of the surface at the start)."""
    result = {}
    summary, with_bending = run_scene(inflated_sphere(n, True), out / "cost_bending")
    membrane_only = inflated_sphere(n, False)
    from fibre_dolfinx.runner import Simulation
    from fibre_dolfinx.scene import load_scene
    plain = Simulation(load_scene(None, raw=membrane_only), COMM)
    plain.problem.u.x.array[:] = with_bending.problem.u.x.array
    iteration_seconds(with_bending, 1)      # warm-up (MUMPS' and PETSc's first calls)
    per_iteration = {"bending": iteration_seconds(with_bending, 2 * repeats + 1),
                     "membrane": iteration_seconds(plain, 2 * repeats + 1)}
    for bending in (False, True):
        runs, its, stretch = [], 0, 0.0
        for r in range(repeats + 1):         # the first run may compile: not counted
            summary, _ = run_scene(inflated_sphere(8, bending), out / f"run_{bending}_{r}")
            timing = summary["timing"]
            its = sum(len(step["iterations"]) - 1 for step in summary["steps"])
            stretch = 1.0 + summary["steps"][-1]["probes"]["pole"]
            if r > 0:
                runs.append(timing["total_s"] - timing["jit_s"])
        key = "bending" if bending else "membrane"
        exact = inflation_stretch(0.027272727272727275, 0.01 if bending else 0.0)
        result[key] = {"per_iteration_s": per_iteration[key], "run_s": statistics.median(runs),
                       "newton_iterations": its, "stretch": stretch,
                       "stretch_closed_form": exact}
        say(f"  8² octant, {key}: pole stretch {stretch:.6f}, closed form {exact:.6f} "
            f"({(stretch - 1) / (exact - 1) - 1:+.1e} of the strain), {its} Newton its")
    m, b = result["membrane"], result["bending"]
    result["ratio_per_iteration"] = b["per_iteration_s"] / m["per_iteration_s"]
    result["ratio_per_run"] = b["run_s"] / m["run_s"]
    say(f"cost ({COMM.size} rank(s), shared cores, medians of {repeats}): one Newton iteration "
        f"on {n}² cells {m['per_iteration_s'] * 1e3:.1f} ms membrane, "
        f"{b['per_iteration_s'] * 1e3:.1f} ms with bending ({result['ratio_per_iteration']:.2f}"
        f" x); a run on 8² cells {m['run_s']:.2f} s membrane, {b['run_s']:.2f} s with bending "
        f"({result['ratio_per_run']:.2f} x)")
    return result


# %%
def main(out: Path, short: bool = False) -> dict:
    """--short: the same cantilever series; the cost on 8² cells, one repeat."""
    results = {"cantilever": cantilever_series(out),
               "cost": cost(out, 8 if short else 24, 1 if short else 3)}
    write_json(out / "bending_checks.json", results, COMM)
    return results


if __name__ == "__main__":
    command_line(main, __doc__ or "bending checks", Path("results/bending_checks"))
