# ---
# jupyter:
#   jupytext:
#     text_representation:
#       format_name: percent
# ---

# %% [markdown]
# # The multi-layer element (chapter 4): the re-map, and the semi-quadratic top ply
#
# 1. **Re-map (section 4.2.2)**: a ply with a bump of misaligned fibres slid by 15 mm (three
#    elements in the short run, twelve in the full one) through the film of table 4.2,
#    re-mapped after every step: the bump's profile before and after, the re-map's balance and
#    the pull force against A·τ(v).
# 2. **SQTR in the laminate**: the bias extension of table 3.1 with two bonded ±45 plies on the
#    unaligned mesh B, ML_SQTR_SRI against ML_QTR_SRI, normalised by the aligned LTR (full run
#    only).
#
# The interfaces (pull-out, trellis lay-ups, stacked plies): demos/laminate_interfaces.py.

# %%
from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fibre_dolfinx.core import _compat
from fibre_dolfinx.outputs.plots import pyplot
from fibre_dolfinx.outputs.records import write_json
from fibre_dolfinx.runner import Simulation
from fibre_dolfinx.scene import load_scene, read_toml
from fibre_dolfinx.studies.demo import command_line, converged, say
from fibre_dolfinx.studies.demo import run_scene as run
from fibre_dolfinx.studies.laminate_tables import (
    FILM,
    bump_angle,
    film_traction,
    misalign_ply,
    sliding_ply_scene,
)

HERE = Path(__file__).resolve().parent
COMM = MPI.COMM_WORLD
QUIET = {"fields": False, "plots": False}


# %% [markdown]
# ## 1. Re-map: a ply slid by several elements

# %%
def study_remap(out: Path, short: bool) -> dict:
    nx, ny, steps = (8, 2, 15) if short else (32, 8, 60)
    slide, duration, length = 15.0, 15.0, 40.0
    raw = sliding_ply_scene(nx, ny, steps, slide, duration)
    simulation = Simulation(load_scene(None, raw=raw), COMM)
    problem = simulation.problem
    ply, remapper = problem.sheet.plies[1], problem.sheet.remapper

    theta = bump_angle
    misalign_ply(problem, theta)
    vertices = problem.mesh.geometry.x[_compat.geometry_dofmap(problem.mesh)]
    summary = simulation.run(out / "slide", quiet=True)
    n = remapper.num_owned_cells
    final = ply.G.x.array.reshape(-1, 9)[remapper.dg1].reshape(-1, 3, 3, 3)[:n]
    angle = np.arctan2(final[..., 1, 0], final[..., 0, 0]).ravel()
    where = vertices[:n].reshape(-1, 3)
    parts = COMM.gather((where, angle), root=0)
    force = [s["probes"]["force"] for s in converged(summary)]
    closed = 40.0 * 10.0 * film_traction(slide / duration)
    results = {"courant": max(r["courant"] for r in remapper.history),
               "worst_balance": max(float(np.abs(t.new_integral - t.old_integral
                                                 - t.inflow).max())
                                    for r in remapper.history for t in r["totals"].values()),
               "force_deviation": max(abs(f / closed - 1.0) for f in force)}
    if COMM.rank == 0:
        X = np.concatenate([p[0] for p in parts])
        A = np.concatenate([p[1] for p in parts])
        line = np.abs(X[:, 1] - 5.0) < 1e-9
        order = np.argsort(X[line, 0])
        results["profile"] = {"x": X[line, 0][order].tolist(), "angle": A[line][order].tolist()}
        results["peak"] = float(A.max())
        results["peak_x"] = float(X[np.argmax(A), 0])
        plt = pyplot()
        fig, ax = plt.subplots(figsize=(6.0, 3.6))
        xs = np.linspace(0.0, length, 400)
        line_pts = np.column_stack([xs, np.full_like(xs, 5.0)])
        ax.plot(xs, theta(line_pts), "k--", lw=0.8, label="initial")
        ax.plot(xs, theta(line_pts - [slide, 0.0]), "k-", lw=0.8, label="exact, slid 15 mm")
        ax.plot(results["profile"]["x"], results["profile"]["angle"], "o", mfc="none",
                label=f"re-mapped ({steps} steps, Courant {results['courant']:.2f})")
        ax.set_xlabel("x [mm] (y = 5)")
        ax.set_ylabel("fibre misalignment θ [rad]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
        ax.set_title(f"A ply slid {slide * nx / length:g} elements ({nx} x {ny} cells), its "
                     "state convected", fontsize=9)
        fig.tight_layout()
        fig.savefig(out / "remap_slide.png", dpi=120)
        plt.close(fig)
    results = COMM.bcast(results, root=0)
    say(f"re-map: peak {results['peak']:.3f} of 0.3 at x = {results['peak_x']:.1f} (exact "
        f"25), balance {results['worst_balance']:.1e}, force vs A·τ(v) "
        f"{results['force_deviation']:.1e}, max Courant {results['courant']:.2f}")
    return results


# %% [markdown]
# ## 2. The semi-quadratic top ply in the laminate (bias extension, table 3.1)

# %%
def study_sqtr(out: Path) -> dict:
    raw0 = read_toml(HERE / "locking_bias_extension.toml")
    reference, _ = run(raw0 | {"output": QUIET}, out / "ltr_aligned")
    f_ref = converged(reference)[-1]["probes"]
    name = next(iter(f_ref))
    results = {}
    for element in ("ML_SQTR_SRI", "ML_QTR_SRI"):
        raw = copy.deepcopy(raw0)
        raw["mesh"]["params"].update(pattern="right", nx=2, ny=4)
        raw["kinematics"] = {"kind": "membrane", "thickness": 0.5}
        raw["element"] = {"type": element}
        raw["ply"] = [{}, {}]
        raw["laminate"] = {"friction": FILM}
        raw["bc"] += [{"tag": t, "ply": 2, "fix": ["x", "y"]} for t in ("bottom", "top")]
        raw["bc"].append({"where": "z < 1", "fix": ["z"]})
        raw["output"] = QUIET
        summary, _ = run(raw, out / element)
        results[element] = converged(summary)[-1]["probes"][name] / f_ref[name]
    say("bias extension, two bonded plies on mesh B, force / aligned LTR: "
        + ", ".join(f"{k} {v:.3f}" for k, v in results.items()) + " (thesis SQTR_SRI: 0.94)")
    return results


# %%
def main(out: Path, short: bool = False) -> dict:
    out = Path(out)
    results = {"remap": study_remap(out / "remap", short)}
    if not short:
        results["sqtr"] = study_sqtr(out / "sqtr")
    write_json(out / "laminate_remap.json", results, COMM)
    return results


# %% [markdown]
# ## Results
#
# 1. **Re-map** (the short run, `tests/test_laminate.py` check c): the bump slid three elements,
#    re-mapped every step (Courant 0.68), matches the convection kernel run on the same data to
#    1e-12; every re-map is conservative to 1e-13; the peak arrives at the exact place with
#    0.268 of its 0.3; the pull force is the film's A·τ(v) to 1e-13.
# 2. **SQTR in the laminate**: on the bias extension of table 3.1 (two bonded ±45 plies, mesh B)
#    ML_SQTR_SRI gives 0.944 of the aligned LTR force against ML_QTR_SRI's 0.848: the single
#    layers' SQTR_SRI 0.944 and QTR_SRI 0.848 (thesis SQTR 0.94), so the laminate keeps the
#    semi-quadratic element's constraint ratio 5/4. With full mid-edge slips under a
#    semi-quadratic top ply the plies would relax into the richer space (measured 21 % softer
#    than one ply): docs/laminates.md, "Does SQTR serve here?".

# %%
if __name__ == "__main__":
    command_line(main, "Chapter 4: the multi-layer element's re-map",
                 Path("results") / "laminate_remap")
