# ---
# jupyter:
#   jupytext:
#     text_representation:
#       format_name: percent
# ---

# %% [markdown]
# # Section 3.4: a 3D drape of a biaxial fabric into a hemispherical die (figs. 3.9–3.11)
#
# A 400 x 400 x 1 mm fabric (fibres 0/90°, fibre/bulk stiffness 1e4, table 3.2) is drawn by a
# hemispherical punch into a die (opening 100 mm, shoulder 20 mm), frictionless penalty contact,
# 10 mm/s with mass scaling 1e4. Fig. 3.8 is lost: our punch radius, blank holder and stroke
# are in `hemisphere_drape.toml` (one quarter, symmetry on the axes, 20 mm elements). The thesis
# compares six element/mesh variants (LTR and QUAD on aligned meshes; SQTR_SRI, SQTR_CMF,
# QUAD_SRI, QUAD_CMF on unaligned ones) and shows unaligned LTR to illustrate locking:
# * fig. 3.9, top views: the aligned LTR and the SQTR meshes nearly identical, unaligned QUAD
#   with irregular, poorly shaped elements;
# * fig. 3.10, the maximum fibre stress (unaligned QUAD > 5 x aligned LTR; SQTR close to the
#   aligned mesh) and the average punch travel per increment (multi-field about 2 x SRI);
# * fig. 3.11, the punch force (SQTR below the aligned elements; unaligned LTR ~1000 x too high);
# * CMF costs 10–15 % more per increment than SRI, ~40 % less in total.
# We run the seven variants to the full stroke with adaptive increments (the same Newton target
# for all), and compare the FE shear along the bias line with the kinematic (pin-jointed net)
# drape of the punch. Findings are printed and written to hemisphere_drape.json.
#
# Run: `python3 demos/hemisphere_drape.py [--out DIR] [--short]` (or under `mpirun -n 2`).

# %%
from __future__ import annotations

import copy
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fibre_dolfinx.geometry import shapes
from fibre_dolfinx.geometry.kinematic_drape import Circle, drape
from fibre_dolfinx.outputs.plots import gather_deformed_cells, plot_top_views, pyplot
from fibre_dolfinx.outputs.records import write_json
from fibre_dolfinx.parts.tools import Motion
from fibre_dolfinx.runner import Simulation
from fibre_dolfinx.scene import load_scene, read_toml
from fibre_dolfinx.studies.demo import command_line, say, shortened_stroke

HERE = Path(__file__).resolve().parent
SCENE = HERE / "hemisphere_drape.toml"
TRIANGLES = {"pattern": "unstructured", "cell": "triangle", "elements": 200}
QUADS = {"pattern": "unstructured", "cell": "quadrilateral", "elements": 100}
VARIANTS = {                              # name: (element, mesh parameters)
    "LTR aligned": ("LTR", {"pattern": "right"}),
    "QUAD aligned": ("QUAD", {"pattern": "quad"}),
    "SQTR_SRI": ("SQTR_SRI", TRIANGLES),
    "SQTR_CMF": ("SQTR_CMF", TRIANGLES),
    "QUAD_SRI": ("QUAD_SRI", QUADS),
    "QUAD_CMF": ("QUAD_CMF", QUADS),
    "LTR unaligned": ("LTR", TRIANGLES),
}


def run_variant(raw: dict, name: str, out: Path, stroke_fraction: float = 1.0) -> dict:
    """One variant to the stroke: its curves, maxima, increments, cost and final top view."""
    element, mesh = VARIANTS[name]
    raw = copy.deepcopy(raw)
    raw["element"]["type"] = element
    raw["mesh"]["params"].update(mesh)
    raw.setdefault("output", {})["plots"] = False     # the figures are this demo's own
    raw = shortened_stroke(raw, stroke_fraction)   # the same speed, a shorter stroke
    t0 = time.perf_counter()
    simulation = Simulation(load_scene(SCENE, raw=raw))
    summary = simulation.run(out / name.replace(" ", "_"), quiet=True)
    wall = time.perf_counter() - t0
    steps = [s for s in summary["steps"] if s["converged"]]
    probes = [s["probes"] for s in steps]
    stress = [max(p["fibre_stress_max_MPa"], p["fibre_stress_2_max_MPa"]) for p in probes]
    punch = next(tool for tool in raw["tool"] if tool["name"] == "punch")
    motion = Motion(punch["direction"], punch.get("stroke"), punch.get("velocity"))
    duration = raw["steps"]["duration"]
    stroke = [motion.displacement(s["load_factor"] * duration) for s in steps]     # [mm]
    attempts = len(summary["steps"])
    iterations = sum(max(len(s["iterations"]) - 1, 0) for s in summary["steps"])
    problem = simulation.problem
    shear = problem.field_expression("shear_angle").eval(
        np.arange(problem.num_owned_cells, dtype=np.int32)).mean(axis=1)
    result = {
        "element": element, "cells": summary["mesh"]["cells"], "dofs": summary["dofs"],
        "stroke_mm": stroke,
        "punch_force_N": [4.0 * p["punch_force_N"] for p in probes],   # the whole blank
        "fibre_stress_max_MPa": float(max(stress)),
        "penetration_max_mm": float(max(p["punch_penetration_mm"] for p in probes)),
        "shear_min_deg": float(min(p["shear_angle_min_deg"] for p in probes)),
        "increments": len(steps), "attempts": attempts, "newton_iterations": iterations,
        "mean_increment_mm": stroke[-1] / len(steps),
        "iterations_per_increment": iterations / attempts,
        "wall_s": wall, "time_per_increment_s": wall / attempts,
        "bias_line": steps[-1]["profiles"]["bias_line"],
        "fibre_strain_max": float(max(p["fibre_strain_max"] for p in probes)),
        "inertia_share": [p["inertia_share"] for p in probes],
        # Σ of the fabric's z-forces on the tools and its d'Alembert force, per step [N]: the
        # internal forces of the fabric sum to zero and nothing else holds it in z
        "z_balance_N": [p["punch_z_N"] + p["die_z_N"] + p["holder_z_N"] + p["inertia_z_N"]
                        for p in probes],
        "punch_z_N": [p["punch_z_N"] for p in probes],
    }
    result["top_view"] = gather_deformed_cells(problem, shear)
    return result


def kinematic_bias_line(raw: dict, bias_line: dict, stroke: float) -> dict:
    """The pin-jointed net of the punch's nose (offset by half the thickness, where the
    fabric's mid-surface lies) from its pole, yarns along x and y, sampled at the FE bias
    line's points in the flat blank; `on_punch` marks where the FE fabric touches the punch at
    the end of the stroke (there the net is the reference; beyond, the fabric spans freely to
    the die shoulder and the net has no meaning)."""
    punch = next(t for t in raw["tool"] if t["name"] == "punch")
    half = 0.5 * raw["kinematics"]["thickness"]
    surface = shapes.punch(punch["params"]["radius"])
    reference = np.array(bias_line["reference"])
    reach = float(np.linalg.norm(reference[-1, :2]))
    net = drape(surface, [0.0, 0.0, 0.0], (0.0, 90.0), spacing=2.5,
                extent=Circle(2.0 * reach + 10.0), offset=half)
    values = net.shear_at(reference[:, :2])
    placed = surface.translated(np.asarray(punch["position"]) + [0.0, 0.0, -stroke])
    gap = placed.closest(np.array(bias_line["current"])).gap - half
    # between its nodes the fabric's flat facets cut under the punch's sphere by up to the
    # sagitta c²/8R of their diagonal c (1.05 mm for 20 mm elements on R = 95 mm)
    size = raw["mesh"]["params"]["width"] / raw["mesh"]["params"]["nx"]
    tolerance = 2.0 * size ** 2 / (8.0 * punch["params"]["radius"]) + 0.1
    return {"s": bias_line["s"], "values": np.asarray(values).tolist(),
            "on_punch": (np.abs(gap) < tolerance).tolist()}


def plot_curves(results: dict, path: Path) -> None:
    """Fig. 3.11: punch force against punch displacement; fig. 3.10: maxima and increments."""
    plt = pyplot()
    fig, (a, b, c) = plt.subplots(1, 3, figsize=(14.0, 4.2))
    names = list(results)
    for name in names:
        r = results[name]
        a.semilogy(r["stroke_mm"], np.maximum(r["punch_force_N"], 1e-3), label=name)
    a.set(xlabel="punch displacement [mm]", ylabel="punch force (whole blank) [N]",
          title="punch force (fig. 3.11)")
    a.legend(fontsize=7)
    a.grid(True, which="both", alpha=0.3)
    b.bar(names, [results[n]["fibre_stress_max_MPa"] for n in names], color="C1")
    b.set_yscale("log")
    b.set(ylabel="maximum fibre stress [MPa]", title="maximum fibre stress (fig. 3.10)")
    c.bar(names, [results[n]["mean_increment_mm"] for n in names], color="C2")
    c.set(ylabel="mean punch travel per increment [mm]", title="increment size (fig. 3.10)")
    for ax in (b, c):
        ax.tick_params(axis="x", rotation=60, labelsize=7)
        ax.grid(True, axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_bias_line(results: dict, kinematic: dict, path: Path) -> None:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for name, r in results.items():
        ax.plot(r["bias_line"]["s"], r["bias_line"]["values"], label=f"FE, {name}", lw=1)
    s, values = np.asarray(kinematic["s"]), np.asarray(kinematic["values"], dtype=float)
    on = np.asarray(kinematic["on_punch"])
    ax.plot(s, np.where(on, values, np.nan), "k--", lw=2,
            label="kinematic drape of the punch (where the fabric touches it)")
    ax.set(xlabel="distance along the bias line in the flat blank [mm]",
           ylabel="shear angle [deg]", title="shear along the bias line after the stroke")
    ax.legend(fontsize=7, loc="lower left")
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(out: Path, short: bool = False) -> dict:
    out = Path(out)
    raw = read_toml(SCENE)
    names = ["LTR aligned", "SQTR_CMF"] if short else list(VARIANTS)
    fraction = 0.2 if short else 1.0             # --short: the first 20 mm of the stroke
    results = {}
    for name in names:
        results[name] = run_variant(raw, name, out, fraction)
        r = results[name]
        say(f"{name:14s} {r['cells']:4d} cells: max fibre stress {r['fibre_stress_max_MPa']:9.4g}"
            f" MPa, final punch force {r['punch_force_N'][-1]:9.4g} N, {r['increments']:3d} "
            f"increments (mean {r['mean_increment_mm']:.2f} mm, {r['attempts']} attempts), "
            f"{r['iterations_per_increment']:.1f} its each, {r['wall_s']:.1f} s "
            f"({r['time_per_increment_s'] * 1e3:.0f} ms/increment), shear min "
            f"{r['shear_min_deg']:.1f} deg, penetration <= {r['penetration_max_mm']:.4f} mm")

    # %% [markdown]
    # ### Fig. 3.9: top views, the shear angle on the formed fabric (mirrored quarters)
    # %%
    panels = [(name, r.pop("top_view")) for name, r in results.items()]
    die = raw["tool"][1]["params"]
    plot_top_views(panels, "shear angle [deg]", out / "fig_3_9_top_views.png",
                   "Hemisphere drape: top views after the stroke",
                   symmetry=("x", "y"),
                   circles=(die["opening_radius"], die["opening_radius"]
                            + die["shoulder_radius"]))
    plot_curves(results, out / "fig_3_10_3_11.png")

    # %% [markdown]
    # ### The FE against the kinematic drape along the bias line
    # Where the fabric lies on the punch, a pin-jointed net of the nose is the reference the
    # FE should approach for inextensible fibres and a soft bulk; beyond the punch the fabric
    # spans freely to the die shoulder and the net has no meaning.
    # %%
    reference = results[names[0]]["bias_line"]
    kinematic = kinematic_bias_line(raw, reference, results[names[0]]["stroke_mm"][-1])
    plot_bias_line(results, kinematic, out / "bias_line_fe_vs_kinematic.png")
    on = np.asarray(kinematic["on_punch"])
    gap = np.abs(np.asarray(reference["values"]) - np.asarray(kinematic["values"]))[on]
    extent = float(np.asarray(reference["s"])[on].max()) if on.any() else 0.0
    say(f"bias line, FE ({names[0]}) against the kinematic drape where the fabric lies on the "
        f"punch (the first {extent:.0f} mm): max difference {gap.max():.2f} deg, mean "
        f"{gap.mean():.2f} deg")
    summary = {"short": short, "variants": results, "kinematic_bias_line": kinematic,
               "bias_line_difference_deg": {"max": float(gap.max()), "mean": float(gap.mean())}}
    write_json(out / "hemisphere_drape.json", summary, MPI.COMM_WORLD)
    return summary


# %% [markdown]
# ## Results
#
# The seven variants to the full stroke on the quasi-static scene (holder pressure 0.02 MPa,
# Coulomb μ = 0.2 on every tool, the punch ramped up in 1 s; docs/forming.md), adaptive
# increments aiming at 8 Newton iterations (`python3 demos/hemisphere_drape.py`, 1 rank, on a
# machine shared with other jobs at a load of 5–12 on 2 cores: the wall times are not
# comparable between rows). Fibre stress and ratio against the aligned LTR; the punch force of
# the whole blank; the d'Alembert share (probe `inertia_share`) over the increments, median /
# 90th percentile:
#
# | variant | cells | σ_f max [MPa] | ratio | ε_f max | punch force, 50 / 100 mm [N] | d'Alembert |
# |---|---|---|---|---|---|---|
# | LTR aligned | 200 | 5.52 | 1 | 1.4e-3 | 193 / 581 | 0.39 % / 2.8 % |
# | QUAD aligned | 100 | 40.1 | 7.3 | 9.8e-3 | 195 / 822 | 0.47 % / 1.8 % |
# | SQTR_SRI, unaligned | 200 | 6.13 | 1.11 | 1.5e-3 | 194 / 596 | 0.37 % / 1.0 % |
# | SQTR_CMF, unaligned | 200 | 6.15 | 1.11 | 1.5e-3 | 191 / 581 | 0.38 % / 0.8 % |
# | QUAD_SRI, unaligned | 119 | 8.49 | 1.54 | 2.1e-3 | 184 / 547 | 0.36 % / 1.5 % |
# | QUAD_CMF, unaligned | 119 | 8.15 | 1.48 | 2.0e-3 | 186 / 553 | 0.36 % / 1.5 % |
# | LTR unaligned | 200 | 79.2 | 14.3 | 1.8e-2 | 263 / 887 | 0.38 % / 1.5 % |
#
# | variant | increments (mean travel) | attempts | its/attempt | Newton its in all | wall [s] |
# |---|---|---|---|---|---|
# | LTR aligned | 146 (0.68 mm) | 159 | 8.7 | 1383 | 173 |
# | QUAD aligned | 185 (0.54 mm) | 211 | 9.3 | 1962 | 429 |
# | SQTR_SRI, unaligned | 237 (0.42 mm) | 352 | 11.9 | 4189 | 1413 |
# | SQTR_CMF, unaligned | 209 (0.48 mm) | 324 | 12.2 | 3953 | 370 |
# | QUAD_SRI, unaligned | 331 (0.30 mm) | 545 | 12.7 | 6922 | 513 |
# | QUAD_CMF, unaligned | 240 (0.42 mm) | 344 | 11.7 | 4025 | 343 |
# | LTR unaligned | 326 (0.31 mm) | 524 | 12.7 | 6655 | 539 |
#
# Every variant's tool and d'Alembert z-forces balance to ≤ 7e-10 N; penetrations ≤ 0.0100 mm
# (the 1 % rule). Against the thesis' findings, point by point:
# * *SQTR close to the aligned mesh*: yes, 1.11 times its fibre stress, the same punch force
#   (581 N, SRI +2.5 %); the top views (`fig_3_9_top_views.png`) of aligned LTR, SQTR and the
#   locking-free quadrilaterals agree.
# * *Unaligned QUAD more than 5 ×*: not reproduced: 1.54 × (QUAD_SRI) and 1.48 × (QUAD_CMF),
#   higher than SQTR as in the thesis. The fully integrated aligned QUAD is 7.3 × on these
#   20 mm elements; it does not lock (exact on a developable surface) and converges to LTR
#   with the mesh (docs/forming.md, "The aligned QUAD": +41 % punch force at 20 mm elements,
#   +0.8 % at 10 mm).
# * *Unaligned LTR ~1000 × too high*: 14 × in fibre stress, 1.5 × in punch force at the end;
#   the locked mesh shears the whole blank instead of along the fibres (its top view a star).
#   The holder's friction loads every variant's fibres (5.5 MPa in the aligned LTR), so the
#   ratios are smaller than on the frictionless drape, where the aligned LTR's fibres carried
#   almost nothing (0.26 MPa) and the same locking read 214 ×.
# * *SQTR with a lower punch force than the aligned mesh*: SQTR_CMF's equals it (581.1 against
#   581.4 N), SQTR_SRI's is 2.5 % higher.
# * *Multi-field increments ~2 × SRI's, ~40 % less time*: in part: with the condensed assumed
#   strains (`element.assumed_strain = "auto"`) CMF needs fewer attempts than SRI (324 against
#   352 for SQTR, 344 against 545 for QUAD), 1.14 × and 1.38 × SRI's mean increment, and 6 %
#   and 42 % fewer Newton iterations in all; per attempt SQTR_CMF takes 0.3 more. The
#   increments are set by contact events and the friction's stick–slip, not by the element's
#   own nonlinearity (in the plane the iterated element takes 1.6 × larger steps: fig. 3.6).
#   Times under this load do not compare.
# * *Ears and high-shear zones*: the blank draws in along the fibre directions and keeps its
#   corners (the ears, on the bias); the shear reaches −44° to −48° on the bias around the die
#   shoulder and flange and stays near 0 on the fibre axes.
# * *FE against the kinematic drape* (`bias_line_fe_vs_kinematic.png`): where the fabric lies
#   on the punch (the first 110 mm of the bias line) the aligned LTR follows the pin-jointed net
#   of the punch within 7.6° (2.6° on average; the FE shear is constant per 20 mm element);
#   beyond, the fabric spans freely to the die and the net no longer applies.
# * *Mass scaling changes results by at most 2 %*: yes on this scene at the thesis' 1e4 (the
#   d'Alembert force 0.4 % of the punch force, median; 1e5: the punch force within 1.2 % at the
#   end, 10 % mid-stroke; docs/forming.md, "A quasi-static drape").
#
# What the answer owes to the penalty, the mass scaling and the predictor:
# `hemisphere_drape_studies.py`.

# %%
if __name__ == "__main__":
    command_line(main, __doc__ or "Section 3.4: the hemisphere drape", Path("results/drape"))
