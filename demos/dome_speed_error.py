# ---
# jupyter:
#   jupytext:
#     text_representation:
#       format_name: percent
# ---

# %% [markdown]
# # Dome forming: speed against error
#
# Lay-up A of `dome_forming.toml` to closure on three gmsh meshes of the quarter for two
# element technologies of the multi-layer element (ML_QTR_CMF, ML_QTR_SRI). The error is the
# top ply's shear profile along the bias line at closure (fig. 4.16: the quantity a user reads
# off a formed part) against a fine reference, ML_QTR_CMF on the finest mesh; the RMS over the
# line's samples, in degrees, on the cap (the first 70 mm of the line in the flat blank: the
# material that ends on the hemisphere, whose quarter arc is 78.5 mm) and over the whole line.
# Beyond the cap the flange folds on the scale of the mesh, and its shear does not converge
# under refinement (measured: the whole-line error grows from 96 to 187 cells); the Pareto
# front is the cap's. The time is the wall time of the run without the JIT (a one-off
# per element, cached afterwards, reported apart). The Pareto front is the set of runs that no
# other run beats in both. The profile is piecewise constant per element (what the element
# sees), so even the exact solution sampled on a coarse mesh differs from the reference by the
# shear gradient times half a cell: that error is part of what the mesh buys.
#
# The thesis' mesh (392 target cells; gmsh makes 359) reaches closure only with a stiffer
# rubber than the scene's (`dome_forming.py`, "The thesis' mesh"): the study runs every case
# with the mould's penalty at 5 N/mm³ (a 10 MPa rubber over 2 mm), up to 10 cut-backs and the
# divergence rule of the solver (`solver.divergence = 1e4`: a step whose residual grows
# 1e4-fold is cut back at once), so that all cases share one model.
#
# Run: `mpirun -n 2 python3 demos/dome_speed_error.py [--short] [--out DIR]`. `--short`: the
# CMF element on 24 and 40 cells against 60, only the first 0.1 s of the stroke (10 mm, the
# sheet draped over the apex): the suite's smoke run of the study, not its result.

# %%
from __future__ import annotations

from pathlib import Path

from mpi4py import MPI

from fibre_dolfinx.outputs.plots import pyplot
from fibre_dolfinx.outputs.records import write_csv, write_json
from fibre_dolfinx.scene import read_toml
from fibre_dolfinx.studies import dome
from fibre_dolfinx.studies.demo import command_line, say
from fibre_dolfinx.studies.speed_error import pareto_front, profile_error

HERE = Path(__file__).resolve().parent
SCENE = HERE / "dome_forming.toml"
COMM = MPI.COMM_WORLD
ELEMENTS = ("ML_QTR_CMF", "ML_QTR_SRI")
MESHES = (40, 98, 200)          # target cells of the quarter
REFERENCE = ("ML_QTR_CMF", 392)
MOULD_PENALTY = 5.0             # N/mm³, for every case (the scene's is 1)
CAP_S = 70.0                    # mm along the line: on the hemisphere after forming
SHORT = {"elements": ("ML_QTR_CMF",), "meshes": (24, 40), "reference": ("ML_QTR_CMF", 60),
         "duration": 0.1}


def form(raw: dict, element: str, cells: int, out: Path) -> dict:
    """Lay-up A with `element` on a mesh of about `cells` triangles, to closure."""
    raw = dict(raw, element=dict(raw["element"], type=element))
    raw["mesh"] = dict(raw["mesh"], params=dict(raw["mesh"]["params"], elements=cells))
    r = dome.run_layup(raw, "A", out / f"{element}_{cells}", scene_path=SCENE)
    state = f"{r['cells']} cells, stroke {r['stroke_mm']:.1f} mm" if r["closed"] else \
        f"NOT closed (stroke {r['stroke_mm']:.2f} mm): {r['failed']}"
    say(f"{element:11s} {cells:4d}: {state}; {r['wall_s']:.1f} s")
    return r


# %% [markdown]
# ## The reference and the ladder

# %%
def main(out: Path, short: bool = False) -> dict:
    out = Path(out)
    raw = read_toml(SCENE)
    for tool in raw["tool"]:
        if tool["name"] == "mould":
            tool["penalty"] = MOULD_PENALTY
    raw["steps"] = dict(raw["steps"], max_cutbacks=10)
    # the ladder's runs are measured by their probes and profiles: no field files and no
    # per-run figures (a third of a short run's time, measured), this demo draws its own
    raw["output"] = dict(raw.get("output", {}), fields=False, plots=False)
    raw["solver"] = dict(raw.get("solver", {}), divergence=1e4)
    if short:                           # the load path's first 0.1 s (velocity against time)
        raw["steps"] = dict(raw["steps"], duration=SHORT["duration"], count=10,
                            max_increment=0.2)
    elements = SHORT["elements"] if short else ELEMENTS
    meshes = SHORT["meshes"] if short else MESHES
    ref_element, ref_cells = SHORT["reference"] if short else REFERENCE
    reference = form(raw, ref_element, ref_cells, out)
    if not reference["closed"]:
        say("the reference did not close: no errors to measure")
        summary = {"reference": reference, "rows": [], "pareto_front": []}
        write_json(out / "dome_speed_error.json", summary, COMM)
        return summary
    rows = []
    for element in elements:
        for cells in meshes:
            r = form(raw, element, cells, out)
            row = {"element": element, "target_cells": cells, "cells": r.get("cells"),
                   "dofs": r.get("dofs"), "closed": r["closed"], "wall_s": r["wall_s"],
                   "jit_s": r.get("jit_s"), "time_s": r["wall_s"] - r.get("jit_s", 0.0),
                   "increments": r.get("increments"),
                   "iterations_per_increment": r.get("iterations_per_increment")}
            if r["closed"]:
                cap = [(x, v) for x, v in zip(r["shear_s_mm"], r["shear_135_deg"], strict=True)
                       if x <= CAP_S]
                e = profile_error([x for x, _ in cap], [v for _, v in cap],
                                  reference["shear_s_mm"], reference["shear_135_deg"])
                line = profile_error(r["shear_s_mm"], r["shear_135_deg"],
                                     reference["shear_s_mm"], reference["shear_135_deg"])
                row.update(error=e["rms"], error_max=e["max"], samples=e["samples"],
                           error_line=line["rms"], error_line_max=line["max"],
                           shear_s_mm=r["shear_s_mm"], shear_135_deg=r["shear_135_deg"])
            rows.append(row)
    closed = [r for r in rows if r["closed"]]
    front = pareto_front(closed)

    # %% [markdown]
    # ## The table, the Pareto plot and the profiles
    # %%
    say(f"\nreference: {ref_element} on {reference['cells']} cells, {reference['wall_s']:.1f} s"
        f"; shear at the centre of the line {reference['shear_135_deg'][0]:.2f} deg")
    say(f"{'element':11s} {'cells':>5s} {'dofs':>6s} {'time s':>7s} {'JIT s':>6s} "
        f"{'its/inc':>7s} {'cap RMS':>8s} {'cap max':>8s} {'line RMS':>8s} [deg]")
    for r in rows:
        if r["closed"]:
            say(f"{r['element']:11s} {r['cells']:5d} {r['dofs']:6d} {r['time_s']:7.1f} "
                f"{r['jit_s']:6.1f} {r['iterations_per_increment']:7.1f} {r['error']:8.3f} "
                f"{r['error_max']:8.3f} {r['error_line']:8.3f}"
                + ("  Pareto" if r in front else ""))
        else:
            say(f"{r['element']:11s} {r['target_cells']:5d}   not closed")
    summary = {"reference": {k: reference[k] for k in ("cells", "dofs", "wall_s", "jit_s",
                                                       "shear_s_mm", "shear_135_deg")}
               | {"element": ref_element}, "ranks": COMM.size, "rows": rows,
               "pareto_front": [(r["element"], r["cells"]) for r in front]}
    write_json(out / "dome_speed_error.json", summary, COMM)
    write_csv(out / "dome_speed_error.csv", rows, COMM, skip=("shear_s_mm", "shear_135_deg"))
    plot(rows, front, summary["reference"], out / "dome_speed_error.png")
    return summary


def plot(rows: list[dict], front: list[dict], reference: dict, path: Path) -> None:
    """Left: RMS error against time, per element, the front shaded; right: the profiles."""
    if COMM.rank != 0:
        return
    plt = pyplot()
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11.5, 4.5))
    for k, element in enumerate(dict.fromkeys(r["element"] for r in rows)):
        mine = [r for r in rows if r["element"] == element and r["closed"]]
        ax.loglog([r["time_s"] for r in mine], [r["error"] for r in mine], "o-", color=f"C{k}",
                  label=element)
        for r in mine:
            ax.annotate(f"{r['cells']}", (r["time_s"], r["error"]), fontsize=7,
                        textcoords="offset points", xytext=(4, 4))
            bx.plot(r["shear_s_mm"], r["shear_135_deg"], color=f"C{k}", lw=0.8,
                    alpha=0.4 + 0.6 * r["cells"] / max(m["cells"] for m in mine),
                    label=f"{element}, {r['cells']} cells")
    ax.loglog([r["time_s"] for r in front], [r["error"] for r in front], "k-", lw=3,
              alpha=0.25, label="Pareto front")
    ax.set(xlabel=f"wall time without JIT [s], {COMM.size} rank(s)",
           ylabel=f"RMS error of the shear on the cap (s ≤ {CAP_S:.0f} mm) [deg]",
           title="Dome forming, lay-up A: speed against error")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    bx.plot(reference["shear_s_mm"], reference["shear_135_deg"], "k-", lw=1.6,
            label=f"reference: {reference['element']}, {reference['cells']} cells")
    bx.axvline(CAP_S, color="k", ls=":", lw=0.8)
    bx.set(xlabel="distance from the centre along the bias line [mm]",
           ylabel="top ply shear angle [deg]", title="Shear along the bias line at closure")
    bx.grid(True, alpha=0.3)
    bx.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# %% [markdown]
# ## Results
#
# `python3 demos/dome_speed_error.py` on 1 rank, with another job on the second core: lay-up A to
# closure on three meshes for ML_QTR_CMF and ML_QTR_SRI, against ML_QTR_CMF on the thesis' mesh
# (359 cells, 223 s); every case with κ = 5 N/mm³, 10 cut-backs and `solver.divergence = 1e4`.
# The error is the RMS difference of the top ply's shear profile along the bias line at closure
# (60 samples), on the cap and over the whole line; time is wall minus JIT:
#
# | element | cells | dofs | time [s] | its per increment | RMS cap (max) [°] | RMS line [°] |
# |---|---|---|---|---|---|---|
# | ML_QTR_CMF | 37 | 1 043 | 13.9 | 7.7 | 4.64 (12.9) | 4.79 |
# | ML_QTR_CMF | 96 | 2 565 | 37.8 | 8.2 | 3.86 (10.0) | 4.58 |
# | ML_QTR_CMF | 187 | 4 888 | 85.0 | 8.0 | 3.22 (8.0) | 7.03 |
# | ML_QTR_SRI | 37 | 747 | 12.3 | 7.9 | 5.11 (13.9) | 5.10 |
# | ML_QTR_SRI | 96 | 1 797 | 34.8 | 8.1 | 3.76 (9.7) | 4.63 |
# | ML_QTR_SRI | 187 | 3 392 | 77.4 | 8.0 | 3.59 (9.5) | 7.42 |
#
# Pareto front (cap error against time): SRI 37, CMF 37, SRI 96, SRI 187, CMF 187. On the cap the
# error falls with the mesh, slowly (CMF 4.64 → 3.22° from 37 to 187 cells, order ~0.45 in the
# cell size): the profile is piecewise constant per cell, and a jump of the shear between
# neighbouring cells of 5–10° is what the sampled line sees. Over the whole line it does not
# converge: beyond the cap the flange folds on the scale of the mesh (the fold that stalls the
# thesis' mesh with the soft rubber, `dome_forming.py`), and where the folds fall decides the
# shear there. For a user: the shear on the part (the cap) is within ~4° of the fine answer at
# 96 cells in 35–38 s on one core; the flange's shear is a wrinkle indicator, not a converged
# field. SRI is 8–12 % faster than CMF at the same mesh (fewer unknowns: no assumed strains)
# with the same increments, and as accurate within 0.5°.

# %%
if __name__ == "__main__":
    command_line(main, "Dome forming: speed against error", Path("results") / "dome_speed_error")
