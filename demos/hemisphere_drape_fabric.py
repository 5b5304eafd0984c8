# ---
# jupyter:
#   jupytext:
#     text_representation:
#       format_name: percent
# ---

# %% [markdown]
# # A dry-fabric drape: the benchmark's plain weave in the hemisphere of section 3.4
#
# The hemisphere drape of section 3.4 (`hemisphere_drape.toml`) models the fabric's in-plane
# shear by a linear isotropic bulk (0.2 MPa at 0.5), which cannot follow a measured shear curve
# that stiffens towards locking. Here the same drape (tools with the holder's pressure and the
# friction, stroke, mesh, fibres, dynamics) is
# run with the `fabric_shear` law calibrated on the woven-fabric benchmark's 115 × 230 mm bias
# extension (`cao_bias_extension.py`: F_sh = c1 γ + c3 γ³ + c5 γ⁵), scene
# `hemisphere_drape_fabric.toml`, against the linear-bulk drape, both with the aligned LTR mesh.
# Findings: the shear map, a map of where the shear exceeds the fabric's locking angle (about
# 45°, Cao et al. 2008 section 4.1: wrinkling risk), the punch force, and the cost of each run.
#
# Run: `python3 demos/hemisphere_drape_fabric.py [--out DIR] [--short]` (or `mpirun -n 2`).

# %%
from __future__ import annotations

import copy
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fibre_dolfinx.outputs.plots import gather_deformed_cells, plot_top_views, pyplot
from fibre_dolfinx.outputs.records import write_json
from fibre_dolfinx.parts.tools import Motion
from fibre_dolfinx.runner import Simulation
from fibre_dolfinx.scene import load_scene, read_toml
from fibre_dolfinx.studies.demo import command_line, say, shortened_stroke

HERE = Path(__file__).resolve().parent
SCENE = HERE / "hemisphere_drape_fabric.toml"
LINEAR_BULK = {"name": "bulk", "law": "elastic_isotropic", "volume_fraction": 0.5,
               "modulus": 0.2, "poisson": 0.0}   # hemisphere_drape.toml's (table 3.2)


def variant(raw: dict, name: str, stroke_fraction: float, short: bool = False) -> dict:
    """The scene of a variant: the calibrated fabric, or the linear bulk in its place (`short`:
    5 x 5 elements of 40 mm, increments of 2 mm)."""
    raw = copy.deepcopy(raw)
    if short:                       # two increments of 2 mm (half the 4 mm)
        raw["mesh"]["params"].update(nx=5, ny=5)
        raw["steps"].update(count=2, max_increment=0.5)
    if name == "linear bulk":
        raw["material"][0] = dict(LINEAR_BULK)
        raw["probe"] = [p for p in raw["probe"] if p["name"] != "locking_ratio_max"]
    raw = shortened_stroke(raw, stroke_fraction)   # the same speed, a shorter stroke
    raw.setdefault("output", {})["fields"] = False
    return raw


def run_variant(raw: dict, name: str, out: Path, stroke_fraction: float,
                locking_angle: float, short: bool = False) -> dict:
    t0 = time.perf_counter()
    raw = variant(raw, name, stroke_fraction, short)
    simulation = Simulation(load_scene(SCENE, raw=raw))
    summary = simulation.run(out / name.replace(" ", "_"), quiet=True)
    wall = time.perf_counter() - t0
    steps = [s for s in summary["steps"] if s["converged"]]
    probes = [s["probes"] for s in steps]
    problem = simulation.problem
    cells = np.arange(problem.num_owned_cells, dtype=np.int32)
    shear = problem.field_expression("shear_angle").eval(cells).mean(axis=1)
    exceedance = np.maximum(np.abs(shear) - locking_angle, 0.0)
    comm = problem.comm
    area = comm.allreduce(float((np.abs(shear) > locking_angle).sum()), op=MPI.SUM) / \
        comm.allreduce(len(cells), op=MPI.SUM)
    punch = next(tool for tool in raw["tool"] if tool["name"] == "punch")
    motion = Motion(punch["direction"], punch.get("stroke"), punch.get("velocity"))
    duration = raw["steps"]["duration"]
    attempts = len(summary["steps"])
    iterations = sum(max(len(s["iterations"]) - 1, 0) for s in summary["steps"])
    return {
        "stroke_mm": [motion.displacement(s["load_factor"] * duration) for s in steps],  # [mm]
        "inertia_share_median": float(np.median([abs(p["inertia_share"]) for p in probes])),
        "punch_force_N": [4.0 * p["punch_force_N"] for p in probes],     # the whole blank
        "shear_min_deg": float(min(p["shear_angle_min_deg"] for p in probes)),
        "fibre_stress_max_MPa": float(max(max(p["fibre_stress_max_MPa"],
                                              p["fibre_stress_2_max_MPa"]) for p in probes)),
        "cells_beyond_locking_fraction": area,
        "exceedance_max_deg": comm.allreduce(float(exceedance.max()) if len(cells) else 0.0,
                                             op=MPI.MAX),
        # Σ of the fabric's z-forces on the tools and its d'Alembert force per step [N]: its
        # internal forces sum to zero and nothing else holds it in z (tests/test_drape.py)
        "z_balance_N": [p["punch_z_N"] + p["die_z_N"] + p["holder_z_N"] + p["inertia_z_N"]
                        for p in probes],
        "punch_z_N": [p["punch_z_N"] for p in probes],
        "increments": len(steps), "attempts": attempts, "newton_iterations": iterations,
        "wall_s": wall, "time_per_increment_s": wall / attempts,
        "shear_map": gather_deformed_cells(problem, shear),
        "exceedance_map": gather_deformed_cells(problem, exceedance),
    }


def plot_force(results: dict, path: Path) -> None:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.0, 4.2))
    for name, r in results.items():
        ax.plot(r["stroke_mm"], r["punch_force_N"], label=name)
    ax.set(xlabel="punch displacement [mm]", ylabel="punch force (whole blank) [N]",
           title="hemisphere drape: punch force")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# %% [markdown]
# ## The calibrated fabric against the linear bulk

# %%
def main(out: Path, short: bool = False) -> dict:
    """Both variants to the stroke (`short`: the calibrated fabric only, the first 4 mm on
    5 x 5 elements, two increments)."""
    out = Path(out)
    raw = read_toml(SCENE)
    locking_angle = raw["output"]["locking_angle"]
    fraction = 0.04 if short else 1.0
    results = {}
    for name in ("calibrated fabric",) + (() if short else ("linear bulk",)):
        results[name] = r = run_variant(raw, name, out, fraction, locking_angle, short)
        say(f"{name:17s}: punch force {r['punch_force_N'][-1]:8.3f} N at "
            f"{r['stroke_mm'][-1]:.0f} mm, shear min {r['shear_min_deg']:6.1f}°, "
            f"{100 * r['cells_beyond_locking_fraction']:.1f} % of the cells beyond "
            f"{locking_angle:g}° (by up to {r['exceedance_max_deg']:.2f}°), "
            f"{r['increments']} increments ({r['attempts']} attempts, "
            f"{r['newton_iterations']} Newton iterations), {r['wall_s']:.1f} s "
            f"({1e3 * r['time_per_increment_s']:.0f} ms per attempt)")
    die = raw["tool"][1]["params"]
    circles = (die["opening_radius"], die["opening_radius"] + die["shoulder_radius"])
    plot_top_views([(n, r.pop("shear_map")) for n, r in results.items()], "shear angle [deg]",
                   out / "shear_maps.png", "Hemisphere drape: the shear angle",
                   symmetry=("x", "y"), circles=circles)
    plot_top_views([(n, r.pop("exceedance_map")) for n, r in results.items()],
                   f"|shear| − {locking_angle:g}° [deg]", out / "locking_exceedance.png",
                   f"Where the shear exceeds the locking angle ({locking_angle:g}°)",
                   symmetry=("x", "y"), circles=circles)
    if MPI.COMM_WORLD.rank == 0:
        plot_force(results, out / "punch_force.png")
    summary = {"short": short, "locking_angle_deg": locking_angle, "variants": results}
    if not short:
        fabric, bulk = results["calibrated fabric"], results["linear bulk"]
        summary.update(wall_ratio=fabric["wall_s"] / bulk["wall_s"],
                       time_per_attempt_ratio=(fabric["time_per_increment_s"]
                                               / bulk["time_per_increment_s"]))
        say(f"the calibrated fabric costs {summary['wall_ratio']:.2f} x the linear bulk's time "
            f"({summary['time_per_attempt_ratio']:.2f} x per attempt)")
    write_json(out / "hemisphere_drape_fabric.json", summary, MPI.COMM_WORLD)
    return summary


# %% [markdown]
# ## Results
#
# `python3 demos/hemisphere_drape_fabric.py` (1 rank, on the quasi-static drape's tools: holder
# pressure 0.02 MPa, Coulomb μ = 0.2, the ramped punch; a machine shared with other jobs at a
# load of 4–8 on 2 cores; figures `shear_maps.png`, `locking_exceedance.png`,
# `punch_force.png`):
#
# | variant | punch force, 40/60/80/100 mm [N] | shear min | > 45° | inertia | incr. | its | wall |
# |---|---|---|---|---|---|---|---|
# | calibrated fabric | 126.6 / 252.3 / 459.8 / 576.1 | −43.8° | none | 0.39 % | 147 | 1379 | 84 s |
# | linear bulk | 127.3 / 254.5 / 465.6 / 581.4 | −43.7° | none | 0.39 % | 146 | 1381 | 69 s |
#
# (inertia: the d'Alembert force's median share of the punch force; incr.: converged
# increments, of 160 and 159 attempts.)
#
# * The shear maps agree (the bias zones around the die shoulder shear to −44°) and no cell
#   reaches the fabric's locking angle: with the holder's pressure and friction the flange
#   draws in less than on the earlier frictionless drape, where four flange cells passed 45°
#   by up to 2.3°.
# * The punch force is the tools' friction's: 0.9 % lower with the calibrated fabric at the
#   end. The fabric's shear work is small beside it (F_sh 0.018 N/mm at 40° against the linear
#   bulk's ν μ h sin γ = 0.032 N/mm); on the frictionless drape, where nothing else resisted,
#   the calibrated fabric took 9.7 N against the bulk's 16.2 N (whole blank).
# * Cost: the same increments and iterations (the adaptive stepping sees the same contact
#   history); the time per attempt 1.22 × the linear bulk's (527 against 431 ms, one run under
#   load; on the frictionless drape 1.28 × and 1.03 × in two runs): the law's acos,
#   conditionals and two fibre splits per quadrature point.

# %%
if __name__ == "__main__":
    command_line(main, "A dry-fabric hemisphere drape with the calibrated benchmark fabric",
                 Path("results") / "hemisphere_drape_fabric")
