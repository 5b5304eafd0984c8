# ---
# jupyter:
#   jupytext:
#     text_representation:
#       format_name: percent
# ---

# %% [markdown]
# # Hemisphere drape: speed against error
#
# The drape of `hemisphere_drape.toml` (the thesis' section 3.4: a 0/90 fabric over a
# hemispherical punch, one quarter) to the full stroke on a ladder of meshes of the blank, for
# two element technologies: LTR on the "right" pattern (aligned with the fibres: the scene's
# choice, locking-free by chapter 3) and QTR_SRI on the same meshes. What a user reads off a
# drape, each against a fine reference (LTR, 40 × 40 squares, 3 200 cells):
# * the shear along the bias line at the end of the stroke (the fabric's shear profile, the
#   quantity of fig. 3.20; RMS and largest difference over the line's 80 samples, in degrees);
# * the largest fibre stress over the run (the thesis' reason to use an aligned mesh, relative);
# * the punch force at the end (relative).
# The time is the wall time of the run without the JIT (a one-off per element, cached
# afterwards, reported apart). The Pareto front is the set of runs that no other run beats in
# both time and shear error; the scene's own mesh (LTR, 10 × 10) is marked on it.
#
# Run: `mpirun -n 2 python3 demos/drape_speed_error.py [--short] [--out DIR]`. `--short`: LTR on
# 4 × 4 and 6 × 6 against 8 × 8, the first 30 % of the stroke: the suite's smoke run of the
# study, not its result.

# %%
from __future__ import annotations

from pathlib import Path

from mpi4py import MPI

from fibre_dolfinx.core.errors import StepFailure
from fibre_dolfinx.outputs.plots import pyplot
from fibre_dolfinx.outputs.records import write_csv, write_json
from fibre_dolfinx.runner import Simulation
from fibre_dolfinx.scene import load_scene, read_toml
from fibre_dolfinx.studies.demo import command_line, say, shortened_stroke
from fibre_dolfinx.studies.speed_error import pareto_front, profile_error

HERE = Path(__file__).resolve().parent
SCENE = HERE / "hemisphere_drape.toml"
COMM = MPI.COMM_WORLD
LADDER = {"LTR": (5, 10, 20), "QTR_SRI": (5, 10)}       # squares along each edge of the blank
REFERENCE = ("LTR", 40)
DEFAULT = ("LTR", 10)                                    # the scene's own mesh
SHORT = {"ladder": {"LTR": (4, 6)}, "reference": ("LTR", 8), "fraction": 0.3}


def drape(raw: dict, element: str, n: int, out: Path) -> dict:
    """The drape with `element` on n × n squares of the blank: what the study compares."""
    sets = [f"element.type={element}", f"mesh.params.nx={n}", f"mesh.params.ny={n}",
            "output.fields=false", "output.plots=false"]
    simulation = Simulation(load_scene(SCENE, sets, raw=raw), COMM)
    try:
        summary = simulation.run(out / f"{element}_{n}", quiet=True)
    except StepFailure as failure:             # its converged steps are kept: say so, go on
        say(f"{element} {n} x {n} gave up: {failure}")
        summary = simulation.summary
    steps = [s for s in summary["steps"] if s["converged"]]
    probes = [s["probes"] for s in steps]
    line = steps[-1]["profiles"]["bias_line"]
    wall, jit = summary["timing"]["total_s"], summary["timing"]["jit_s"]
    its = sum(max(len(s["iterations"]) - 1, 0) for s in summary["steps"])
    r = {"element": element, "n": n, "cells": summary["mesh"]["cells"], "dofs": summary["dofs"],
         "completed": summary["status"] == "completed", "wall_s": wall, "jit_s": jit,
         "time_s": wall - jit, "increments": len(steps), "attempts": len(summary["steps"]),
         "iterations_per_increment": its / max(len(steps), 1),
         "fibre_stress_max_MPa": max(max(p["fibre_stress_max_MPa"], p["fibre_stress_2_max_MPa"])
                                     for p in probes),
         "punch_force_N": 4.0 * probes[-1]["punch_force_N"],                 # whole blank
         "shear_s_mm": line["s"], "shear_deg": line["values"]}
    say(f"{element:8s} {n:3d} x {n:<3d}: {r['cells']:5d} cells, {r['dofs']:6d} dofs, "
        f"{r['increments']} increments, {r['time_s']:.1f} s (+ JIT {jit:.1f} s)")
    return r


# %% [markdown]
# ## The reference and the ladder

# %%
def main(out: Path, short: bool = False) -> dict:
    out = Path(out)
    raw = read_toml(SCENE)
    if short:
        raw = shortened_stroke(raw, SHORT["fraction"])
    ladder = SHORT["ladder"] if short else LADDER
    ref_element, ref_n = SHORT["reference"] if short else REFERENCE
    reference = drape(raw, ref_element, ref_n, out)
    rows = []
    for element, meshes in ladder.items():
        for n in meshes:
            r = drape(raw, element, n, out)
            e = profile_error(r["shear_s_mm"], r["shear_deg"], reference["shear_s_mm"],
                              reference["shear_deg"])
            r.update(error=e["rms"], error_max=e["max"], samples=e["samples"],
                     fibre_stress_error=abs(r["fibre_stress_max_MPa"]
                                            / reference["fibre_stress_max_MPa"] - 1.0),
                     punch_force_error=abs(r["punch_force_N"] / reference["punch_force_N"]
                                           - 1.0),
                     default=(element, n) == DEFAULT)
            rows.append(r)
    front = pareto_front(rows)

    # %% [markdown]
    # ## The table, the Pareto plot and the profiles
    # %%
    say(f"\nreference: {ref_element} {ref_n} x {ref_n}, {reference['cells']} cells, "
        f"{reference['time_s']:.1f} s; fibre stress max {reference['fibre_stress_max_MPa']:.3g}"
        f" MPa, punch force {reference['punch_force_N']:.4g} N")
    say(f"{'element':8s} {'mesh':>7s} {'dofs':>6s} {'time s':>7s} {'its/inc':>7s} "
        f"{'shear RMS':>9s} {'max':>6s} [deg] {'fibre stress':>12s} {'punch force':>11s}")
    for r in rows:
        say(f"{r['element']:8s} {r['n']:3d}x{r['n']:<3d} {r['dofs']:6d} {r['time_s']:7.1f} "
            f"{r['iterations_per_increment']:7.1f} {r['error']:9.3f} {r['error_max']:6.2f}       "
            f"{100 * r['fibre_stress_error']:10.1f} % {100 * r['punch_force_error']:9.1f} %"
            + ("  Pareto" if r in front else "") + ("  (the scene's)" if r["default"] else ""))
    keep = ("element", "n", "cells", "dofs", "time_s", "jit_s", "fibre_stress_max_MPa",
            "punch_force_N", "shear_s_mm", "shear_deg")
    summary = {"reference": {k: reference[k] for k in keep}, "ranks": COMM.size, "rows": rows,
               "pareto_front": [(r["element"], r["n"]) for r in front],
               "default_on_front": any(r["default"] for r in front)}
    write_json(out / "drape_speed_error.json", summary, COMM)
    write_csv(out / "drape_speed_error.csv", rows, COMM, skip=("shear_s_mm", "shear_deg"))
    plot(rows, front, summary["reference"], out / "drape_speed_error.png")
    return summary


def plot(rows: list[dict], front: list[dict], reference: dict, path: Path) -> None:
    """Left: the shear error against time, per element, the front shaded; middle: the fibre
    stress error against time; right: the shear profiles."""
    if COMM.rank != 0:
        return
    plt = pyplot()
    fig, (ax, cx, bx) = plt.subplots(1, 3, figsize=(16, 4.5))
    for k, element in enumerate(dict.fromkeys(r["element"] for r in rows)):
        mine = [r for r in rows if r["element"] == element]
        times = [r["time_s"] for r in mine]
        ax.loglog(times, [r["error"] for r in mine], "o-", color=f"C{k}", label=element)
        cx.loglog(times, [max(100 * r["fibre_stress_error"], 1e-3) for r in mine], "s-",
                  color=f"C{k}", label=element)
        for r in mine:
            label = f"{r['n']}x{r['n']}" + (" (scene)" if r["default"] else "")
            ax.annotate(label, (r["time_s"], r["error"]), fontsize=7,
                        textcoords="offset points", xytext=(4, 4))
            bx.plot(r["shear_s_mm"], r["shear_deg"], color=f"C{k}", lw=0.8,
                    alpha=0.4 + 0.6 * r["n"] / max(m["n"] for m in mine),
                    label=f"{element}, {r['n']} x {r['n']}")
    ax.loglog([r["time_s"] for r in front], [r["error"] for r in front], "k-", lw=3,
              alpha=0.25, label="Pareto front")
    ax.set(xlabel=f"wall time without JIT [s], {COMM.size} rank(s)",
           ylabel="RMS error of the shear along the bias line [deg]",
           title="Hemisphere drape: shear error against time")
    cx.set(xlabel=f"wall time without JIT [s], {COMM.size} rank(s)",
           ylabel="error of the largest fibre stress [%]",
           title="Largest fibre stress over the run")
    bx.plot(reference["shear_s_mm"], reference["shear_deg"], "k-", lw=1.6,
            label=f"reference: {reference['element']}, {reference['n']} x {reference['n']}")
    bx.set(xlabel="distance from the centre along the bias line in the flat blank [mm]",
           ylabel="shear angle [deg]", title="Shear along the bias line at the end")
    for a in (ax, cx, bx):
        a.grid(True, which="both", alpha=0.3)
        a.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# %% [markdown]
# ## Results
#
# `python3 demos/drape_speed_error.py` on 1 rank of an idle "AMD EPYC" (2026-12-24), warm JIT
# cache. The reference, LTR on 40 × 40 (3 200 cells, 5 043 dofs): 198 increments, 91.9 s,
# largest fibre stress 5.32 MPa, punch force 580.5 N (whole blank). Time is wall minus JIT:
#
# | element | mesh | dofs | incr. | its/incr. | time [s] | shear RMS (max) [°] | σ_f max | force |
# |---|---|---|---|---|---|---|---|---|
# | LTR | 5 × 5 | 108 | 235 | 19.8 | 19.0 | 13.63 (28.8) | 22.9 % | 14.1 % |
# | LTR | 10 × 10 (the scene's) | 363 | 146 | 9.5 | 9.5 | 3.84 (10.1) | 3.7 % | 0.2 % |
# | LTR | 20 × 20 | 1 323 | 152 | 8.6 | 21.7 | 1.97 (5.9) | 0.4 % | 0.6 % |
# | QTR_SRI | 5 × 5 | 363 | 422 | 17.8 | 46.2 | 8.81 (22.5) | 14.7 % | 5.0 % |
# | QTR_SRI | 10 × 10 | 1 323 | 380 | 14.6 | 83.7 | 4.82 (11.9) | 0.5 % | 2.8 % |
#
# Pareto front (shear error against time): LTR 10 × 10, the scene's own mesh, and LTR 20 × 20.
# * **The scene's mesh is the fastest run of all**, 3.8° RMS from the fine shear profile, its
#   largest fibre stress within 4 % and its punch force within 0.2 %; doubling the mesh halves
#   the shear error (order 1 in the cell size from 10 to 20) for 2.3 × the time.
# * **Coarser is slower**: on 5 × 5 the fabric's contact with the die shoulder needs 235
#   increments of 20 iterations (the adaptive steps cut back where a node flips in and out of
#   contact), so the smallest problem takes twice the scene's time, with 14° error.
# * **QTR_SRI is dominated**: at the same unknowns as LTR 20 × 20 (1 323) it needs 2.5 × the
#   increments and 4 × the time for 2.4 × its shear error; its mid-edge nodes make the contact
#   harder (14.6–17.8 iterations an increment against 8.6–9.5). On aligned meshes the linear
#   triangle is the element to pick (chapter 3's conclusion, here with contact and time).
# * The profiles are piecewise constant per cell (what the element sees), so part of every
#   coarse mesh's error is the shear gradient times half a cell.

# %%
if __name__ == "__main__":
    command_line(main, "Hemisphere drape: speed against error", Path("results") /
                 "drape_speed_error")
