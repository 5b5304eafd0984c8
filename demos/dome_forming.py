# ---
# jupyter:
#   jupytext:
#     text_representation:
#       format_name: percent
# ---

# %% [markdown]
# # Section 4.4: rubber-press dome forming of four-ply glass/PPS laminates (figs. 4.13–4.19)
#
# A pre-consolidated circular blank of 217.5 mm, four plies of table 4.1 in one multi-layer
# element (ML_QTR_CMF) with the film friction of table 4.2, is pressed onto a steel dome by a
# female mould closing at 100 mm/s, slowing to 10 mm/s over the last 5 mm (table 4.3). Fig. 4.12
# is lost: our dome (a 50 mm hemisphere on a flange, 10 mm fillet), the rigid mould with a
# compliant penalty for the rubber, and the rest are in `dome_forming.toml`. One quarter,
# symmetry on the axes. The thesis finds (sections 4.4.3–4.5):
# * fig. 4.14: the cross-ply contour deviates ~6 mm from a circle in the bias direction, the QI
#   contour is nearly circular (hardly any inter-ply slip);
# * fig. 4.16: the cross-ply's top ply shears most along the 135° line;
# * fig. 4.19: S2 more compressive for B and D than for A, rising between 15 and 10 mm before
#   closure;
# * fibre stresses of ~5 MPa (CP) to ~50 MPa (QI).
# Per lay-up: the top views of every ply's contour, the shear along the bias line, S2 against the
# distance to closure, JSON. `fibre_dolfinx/studies/dome.py` does the measuring.
#
# Run: `python3 demos/dome_forming.py [--out DIR] [--short] [--layups ABCD] [--elements N]
# [--element ML_QTR_SRI] [--bending D]` (or under `mpirun -n 2`). `--short`: lay-up A on the
# coarse mesh (40 cells). `--bending D`: every ply bends with the rigidity D [N·mm]
# (ML_P2_CMF, the slope held across the symmetry planes, mass scaling 1e2: "With bending"
# below).

# %%
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fibre_dolfinx.outputs.plots import pyplot
from fibre_dolfinx.outputs.records import write_json
from fibre_dolfinx.scene import read_toml
from fibre_dolfinx.studies import dome
from fibre_dolfinx.studies.demo import quiet_jit, say

HERE = Path(__file__).resolve().parent
SCENE = HERE / "dome_forming.toml"
COMM = MPI.COMM_WORLD


def plot_contours(results: dict, path: Path) -> None:
    """Fig. 4.14: each ply's deformed rim, mirrored into the whole blank, with the circle fitted
    to the top ply's quarter (centred on the axis)."""
    if COMM.rank != 0:
        return
    plt = pyplot()
    fig, axes = plt.subplots(1, len(results), figsize=(4.2 * len(results), 4.4), squeeze=False)
    for ax, (layup, r) in zip(axes[0], results.items(), strict=True):
        for k, (rim, dev) in enumerate(zip(r["contours"], r["contour_deviation"], strict=True)):
            p = np.asarray(rim)
            for sx, sy in ((1, 1), (-1, 1), (-1, -1), (1, -1)):
                ax.plot(sx * p[:, 0], sy * p[:, 1], color=f"C{k}", lw=1,
                        label=f"ply {k + 1}: {dev['deviation_mm']:.1f} mm"
                        if (sx, sy) == (1, 1) else None)
        t = np.linspace(0.0, 2.0 * np.pi, 200)
        radius = r["contour_deviation"][0]["radius_mm"]
        ax.plot(radius * np.cos(t), radius * np.sin(t), "k:", lw=1, label="fitted circle")
        ax.set_aspect("equal")
        ax.set_title(f"{layup}: {r['name']}", fontsize=9)
        ax.legend(fontsize=6, loc="center")
        ax.set_xlabel("x [mm]")
    axes[0][0].set_ylabel("y [mm]")
    fig.suptitle("Deformed contours of the plies (fig. 4.14), max deviation from the circle",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_lines(results: dict, path: Path, x: str, y: str, xlabel: str, ylabel: str,
               title: str, invert: bool = False) -> None:
    if COMM.rank != 0:
        return
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.0, 4.2))
    for layup, r in results.items():
        values = r[y]
        if isinstance(values, dict):                  # S2: the minimum over the plies
            values = np.min(np.array(list(values.values())), axis=0)
        values = np.array([np.nan if v is None else v for v in values], dtype=float)
        ax.plot(r[x], values, "-o", ms=2, label=f"{layup}: {r['name']}")
    if invert:
        ax.invert_xaxis()
    ax.set(xlabel=xlabel, ylabel=ylabel, title=title)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def report(r: dict) -> None:
    dev = ", ".join(f"{d['deviation_mm']:.2f}" for d in r["contour_deviation"])
    its = r["newton_iterations"]
    say(f"{r['layup']} {r['name']:22s} {r['cells']} cells: closed {r['closed']} "
        f"(stroke {r['stroke_mm']:.3f} mm); contour deviation per ply [{dev}] mm, max at "
        f"{r['contour_deviation'][0]['angle_of_max_deg']:.0f} deg; S2 min "
        f"{r['s2_min_overall_MPa']:.3g} MPa, S2 < 0 in "
        f"{100 * max(r['s2_negative_fraction']):.0f} % of the cells; max fibre stress "
        f"{r['fibre_stress_max_MPa']:.3g} MPa; {r['increments']} increments "
        f"({r['attempts']} attempts), {r['iterations_per_increment']:.1f} its each "
        f"(max {max(its)}), {r['wall_s']:.1f} s; z balance {r['z_balance_relative']:.1e}, "
        f"penetration mould {r['mould_penetration_max_mm']:.3f} mm, dome "
        f"{r['dome_penetration_max_mm']:.4f} mm")
    folds = "; ".join(
        f"{f['distance_mm']:.1f} mm: {f['count_blank']:g} (highest "
        f"{max(f['heights_mm'], default=0.0):.2f} mm)"
        for f in r["rim_folds_before_closure"].values())
    say(f"{r['layup']} rim folds higher than {r['fold_threshold_mm']:.2f} mm, whole blank, "
        f"before closure: {folds}")
    late = [v for v, d in zip(r["dynamic_share"], r["distance_to_closure_mm"], strict=True)
            if d <= 5.0 and v is not None]
    if late:
        say(f"{r['layup']} d'Alembert and damping forces against the mould's in the last 5 mm: "
            f"median {100 * float(np.median(late)):.2f} %, largest {100 * max(late):.2f} %")


BENDING_MASS_SCALING = 1.0e2     # with bending: a hundredth of the membrane's 1e4
BENDING_DAMPING = 100.0          # 1/s: mass-proportional, the diaphragm scene's ("With bending")


def with_bending(raw: dict, rigidity: float) -> None:
    """The scene with every ply's bending rigidity D [N·mm] (docs/bending.md, "Laminates"): the
    multi-layer element with a fully quadratic top ply, the slope held across the symmetry
    planes (a mirror-symmetric sheet crosses them at right angles), inertia at mass scaling 1e2
    instead of the membrane's 1e4, and mass-proportional damping, whose force is probed (the
    folds snap through near closure: "With bending")."""
    raw["element"]["type"] = "ML_P2_CMF"
    raw["bending"] = {"rigidity": rigidity, "clamped": ["x_axis", "y_axis"]}
    raw["dynamics"]["mass_scaling"] = BENDING_MASS_SCALING
    raw["dynamics"]["damping"] = BENDING_DAMPING
    raw["probe"].append({"name": "damping_z_N", "type": "damping_force", "component": "z"})


def main(out: Path, short: bool = False, layups: str | None = None,
         elements: int | None = None, element: str | None = None,
         bending: float | None = None) -> dict:
    out = Path(out)
    raw = read_toml(SCENE)
    if elements is not None:
        raw["mesh"]["params"]["elements"] = elements
    if bending is not None:
        with_bending(raw, bending)
    if element is not None:                         # e.g. ML_QTR_SRI, or ML_QTR (locking)
        raw["element"]["type"] = element
    layups = layups or ("A" if short else "ABCD")
    results = {}
    failed = {}
    # fig. 4.14 measures every contour against the circle fitted on the QI laminate's (D):
    # D runs first, and its top ply's circle goes into the other runs' contour probe
    # (contour_ply<k>_reference_deviation_mm in their summary.json)
    reference = None
    for layup in sorted(layups, key=lambda name: name != "D"):
        r = dome.run_layup(raw, layup, out, short=short, scene_path=SCENE,
                           reference_radius=reference)
        if r["closed"]:
            results[layup] = r
            report(r)
            if layup == "D":
                reference = r["contour_deviation"][0]["radius_mm"]
        else:
            failed[layup] = r
            say(f"{layup} {r['name']}: not closed, stopped at a stroke of {r['stroke_mm']:.2f} "
                f"mm after {r['wall_s']:.0f} s: {r['failed']}")
            if "measured" in r:                # its converged steps, to where it stopped
                report(r["measured"])
    results = {layup: results[layup] for layup in sorted(results)}

    # %% [markdown]
    # ### Figs. 4.14, 4.16 and 4.19
    # The bias line of the quarter is at 45°, the mirror image of the thesis' 135° line (see
    # fibre_dolfinx/studies/dome.py for the sign).
    # %%
    if results:
        plot_contours(results, out / "fig_4_14_contours.png")
        plot_lines(results, out / "fig_4_16_shear_135.png", "shear_s_mm", "shear_135_deg",
                   "distance from the centre along the line in the flat blank [mm]",
                   "top ply shear angle [deg]", "Shear of the top ply along the line at 135°")
        plot_lines(results, out / "fig_4_19_s2.png", "distance_to_closure_mm", "s2_min_MPa",
                   "distance to closure [mm]", "minimum S2 over the plies [MPa]",
                   "Minimum second principal stress (fig. 4.19)", invert=True)
    if "A" in results and "D" in results:       # fig. 4.14: the circle of the QI laminate
        a, d = results["A"]["contour_deviation"], results["D"]["contour_deviation"]
        say(f"fig. 4.14: the cross-ply's contour against the circle fitted on the QI's "
            f"({reference:.2f} mm): {max(c['reference_deviation_mm'] for c in a):.2f} mm "
            f"(thesis: approximately 6 mm); each against its own circle: A "
            f"{a[0]['deviation_mm']:.2f} mm, D {d[0]['deviation_mm']:.2f} mm (thesis: the QI "
            f"nearly circular)")
    summary = {"short": short, "layups": results, "failed": failed}
    write_json(out / "dome_forming.json", summary, COMM)
    return summary


# %% [markdown]
# ## Results
#
# The four lay-ups at 97 cells (`python3 demos/dome_forming.py`, one rank; D first, so that the
# others' contours are measured against the QI circle as fig. 4.14 does). The fibre stress is
# the element's (its assumed strain's, `physics/materials/base.py`): the largest over every
# ply and cell, and the top ply's median over its cells; at 10, 5 and 0 mm before closure and
# over the run. Contours: the top ply's largest |r − R| from its own circle and from the circle
# fitted on D's (QI) top ply; S2 the minimum over the plies and the run.
#
# | lay-up | σ_f max / median: 10 mm | 5 mm | closure | run | contour own / QI | S2 min |
# |---|---|---|---|---|---|---|
# | A [0/90, 90/0]s | 31.7 / 3.7 MPa | 41.5 / −7.5 | 76.7 / −0.9 | 78.0 | 11.5 / 10.5 mm | −37 |
# | B [0/90, 75/−15]s | 47.9 / 7.9 | 76.0 / 0.8 | 91.2 / −1.6 | 315 | 10.9 / 10.3 | −94 |
# | C [0/90, 60/−30]s | 48.6 / 2.3 | 48.0 / −4.6 | 158 / −0.8 | 825 | 11.0 / 10.8 | −320 |
# | D [0/90, 45/−45]s | 55.3 / 5.4 | 69.8 / 2.7 | 93.3 / −1.8 | 369 | 11.0 / — | −88 |
#
# Lay-up A on four meshes (the same scene, `--elements`; the thesis' mesh last):
#
# | cells | σ_f max / median at 10 mm | at 5 mm | max over the run (where) | top-ply median, peak |
# |---|---|---|---|---|
# | 37 | 34.4 / 4.8 MPa | 49.1 / 9.2 | 60.8 (3.9 mm before closure) | 14.5 |
# | 97 | 31.6 / 3.2 | 36.5 / −6.8 | 76.8 (2.2 mm) | 12.3 |
# | 187 | 25.8 / 3.9 | 156 / −5.3 | 571 (2.1 mm) | 21.4 |
# | 359 (392 target) | 39.2 / 3.9 | 56.7 / −5.1 | 2592 (0.13 mm; stops at 0.12 mm) | 40.9 |
#
# The thesis' mesh with the scene's κ = 1 N/mm³ (`--elements 392 --layups A`, 2 ranks, measured
# 2026-12-24: 100 increments, 114 attempts, 195 s of which assembly 116 s) now reaches 0.12 mm
# before closure (load factor 0.984; 0.941 before the condensed assumed strains, below) and gives
# up there, every cut-back to 1/50/2⁶ failing at 25 iterations (DIVERGED_MAX_IT).
#
# Up to 10 mm before closure the fibre stresses agree on all four meshes and are the thesis'
# (medians 3–8 MPa: its 5 MPa for the cross-ply; the largest cells 26–55 MPa: its 50 MPa for the
# QI; 26–39 MPa for lay-up A on 37 to 359 cells, not monotone in the mesh). In the last 5 mm they
# do not: the cross-ply's flange, which this membrane folds at the scale of its elements (no
# bending stiffness), is ironed flat between the rigid tools, and the cells that pinch in the
# fillet ring carry single-cell peaks that grow with refinement (571 MPa at 187 cells, 2.6 GPa at
# 359 within 0.13 mm of closure). Every lay-up closes on 97 cells (stroke 50.000 mm); the z-forces
# of mould, dome and the d'Alembert force balance to 1e-11 of the tool force; the dome's
# penetration ≤ 0.0074 mm.
#
# What each change did, each a run that changes one thing (lay-up A, 97 cells):
#
# | run | σ_f max, run | top-ply median peak | note |
# |---|---|---|---|
# | before (the probe: E ε̄ ℓ² at a Gauss point) | 96.3 | — | a distorted cell's ℓ: +34 % |
# | the element's fibre stress, ε̄ iterated | 72 (E ε̄) | — | the diagnosis' rebuild |
# | the element's, ε̄ condensed (auto: tools) | 76.8 | 12.3 | the scene |
# | + fibres that buckle (`compression = 0.01`) | 88.2 | 7.8 | S2 min −26 against −36 MPa |
# | + `element.stabilisation = 0.01` | 84.7 | 13.1 | 187 cells: 154 against 571 MPa |
#
# So neither compression-free fibres nor a stiffness for the element's intra-cell modes make the
# late peak converge; they move it. What remains is the membrane's: folds at the element's
# scale, which only a bending stiffness can widen into wrinkles (the thesis' own conclusion).
#
# ### With bending (`--bending 0.5`)
#
# Every ply bends with D = 0.5 N·mm (assumed: the drape's value, a molten 8H satin ply's is
# not measured here; docs/bending.md), the top ply fully quadratic (ML_P2_CMF), the slope held
# across the symmetry planes, the inertia at mass scaling 1e2 (a hundredth of the membrane's)
# and mass-proportional damping c = 100 1/s (the diaphragm scene's), its force probed (2
# ranks, 97 cells, measured 2026-12-25). The rim folds are `dome.rim_folds`: the top ply's rim
# height less its smooth, mirror-symmetric part, folds at least the laminate's 0.95 mm high,
# counted in the whole blank (at the distance to closure: count, highest); every lay-up's
# folder also has `height_above_dome_map.png`, the laminate's lower face above the dome per
# cell at the last converged step (at closure the cross-ply's is within 0.34 mm on 37 cells):
#
# | run | stops at | rim folds 10 / 5 / 0 mm | mould indent. |
# |---|---|---|---|
# | A, membrane, 1e4 (the scene) | closes | 20 (9.7 mm) / 20 (6.6) / 12 (1.9) | ≤ 1.0 mm |
# | **A, `--bending 0.5`** | **closes** | 10 (10.7) / 24 (6.1) / **0** | ≤ 3.2 mm |
# | A, the same, 158 cells | 0.83 mm before | 18 (9.9) / 24 (5.5) / 14 (6.3) at 0.8 | ≤ 12.9 mm |
# | A, the same, no damping | 0.59 mm before | 16 (10.1) / 18 (8.3) / 10 (3.3) at 0.6 | ≤ 6.5 mm |
# | A, damping 30 1/s | 0.56 mm before | (the drape's quasi-static c: docs/bending.md) | — |
# | A, no damping, κ = 5 | 0.62 mm before | (+ 10 cut-backs: bench `dome_thesis`'s) | ≤ 4.5 mm |
# | A, no damping, D = 0.1 | 3.1 mm before | (a fifth of the rigidity) | ≤ 13.3 mm |
# | A, membrane, 1e2 | 0.93 mm before | (fibres at 5.1 GPa) | ≤ 4.5 mm |
# | A, no damping, 158 cells | 2.0 mm before | 20 (11.9) / 22 (6.6) / 24 (3.9) at 2 | ≤ 11.1 mm |
# | B, `--bending 0.5` | 15.2 mm before | 12 (14.8) at 15.2 mm (the slip frame, below) | ≤ 0.5 mm |
# | B, no damping | 13.6 mm before | 22 (14.7) at 13.6 mm | ≤ 0.9 mm |
# | B, membrane, 1e2 | 28 mm before | (a slip frame the symmetry support no longer fits) | — |
# | C, `--bending 0.5` | 15.0 mm before | 10 (13.8) at 15.0 mm (the slip frame) | ≤ 1.4 mm |
# | C, no damping | 17.7 mm before | 10 (18.2) at 17.7 mm | ≤ 0.6 mm |
# | D, membrane, 1e4 | closes | 16 (11.2) / 16 (5.9) / 10 (3.4) | ≤ 1.6 mm |
# | D, `--bending 0.5` | 16.5 mm before | 10 (13.7) (the slip frame, as B's membrane) | ≤ 1.3 mm |
# | D, no damping | 7.5 mm before | 14 (10.5) at 9.9 mm, 10 (8.8) at 7.5 mm | ≤ 10.3 mm |
#
# On 97 cells the cross-ply with bending closes fold-free, the thesis' experiment (fig. 4.13:
# "formed without wrinkles"), where the membrane leaves 12 folds of up to 1.9 mm pressed into the
# rubber. That is not converged in the mesh: on 158 cells the same run stops 0.83 mm before
# closure with 14 folds of up to 6.3 mm, the mould indented 12.9 mm (5 mm before closure both
# meshes count 24 folds, 6.1 / 5.5 mm high). On 97 cells its fibre stress at 10 / 5 / 0 mm before
# closure is 18.6 / 33.4 / 48.4 MPa (largest cell) and 1.0 / 4.7 / 4.5 MPa (top ply's median; the
# thesis: ~5 MPa for the CP), 78 MPa the largest of the run (the membrane's: 78); S2 min −22 MPa
# (membrane −37), contour deviation 10.1 mm (11.5), mould force at closure 5906 N (whole blank),
# 129 increments, 81 s. The d'Alembert and damping forces against the mould's: in the last 5 mm
# median 0.14 %, at most 0.77 % (quasi-static); from 25 to 5 mm median 10 %, at most 33 % (the
# damping carries the blank moving at ~100 mm/s: a crutch there); in the first 25 mm about 60 % (a
# few N of mould force set the blank moving from rest). So bending with damping, not inertia, is
# what closes the cross-ply (97 cells) at a hundredth of the inertia: without damping the folds
# snap through near closure (the thesis' mesh, 359 cells, κ = 5: at λ = 0.812 the d'Alembert force
# jumps to 270–545 N of the quarter's 700–940 N mould force, the fibre stress to 3.4 GPa for a
# step, and the increments fall to 1e-4; stopped by hand at λ = 0.817 after 4 minutes).
#
# Not reproduced: the other lay-ups. With damping B, C and D stop 15–16.5 mm before closure, all
# three at the same node of the x axis (x = 101 mm, by the rim), where the plies' slip frame no
# longer fits the symmetry support (SLIP_FRAME_UNFIT: by the frame lock's rule the sheet's normal
# there is within 6° of the axis normal, |n × e_y| < 0.1, the flange folded into the symmetry
# plane; letting the frame lock down to |n × e_c| = 1e-3 instead of 0.1 moved D's stop to 15.1 mm,
# DIVERGED_MAX_IT, not kept). But the symmetry planes are not what stops D: the whole blank
# (`mesh.params.sector = "full"`, 388 cells, no supports, no held slopes, the same settings) stops
# earlier, 23 mm before closure (λ = 0.503, DIVERGED_MAX_IT; ε_d's power n about 1.5 in the
# converged steps, as in the quarter's). Without damping D gets to 7.5 mm, its folds 10 mm deep in
# the rubber, B and C to 13.6 and 17.7 mm (the quarter with symmetry planes is an approximation
# for these two, and so are its held slopes). The fold count is not converged in the mesh either
# (A without damping: 16–18 folds on 97 cells, 20–24 on 158). Open: a mesh that resolves the folds
# (the thesis: the element at most a third of the smallest wrinkle; these folds are 30–40 mm apart
# on 10 mm elements), the whole blank for B and C, the rigidity of the molten laminate, and a path
# through the snaps with less damping.
#
# ### Side by side with the thesis
#
# * *The cross-ply contour deviates ~6 mm from a circle fitted on the QI contour, in the bias
#   direction*: 10.5 mm (its own circle: 11.5 mm), furthest out at 49°: the bias direction,
#   yes; larger, our dome is likely deeper (fig. 4.12 is lost).
# * *The QI contour is nearly circular (hardly any inter-ply slip)*: not reproduced: D's outer
#   plies keep the cross-ply's square contour (11.0 mm), its ±45 plies slide and draw in along
#   their own fibres (12.4 mm).
# * *S2 more compressive for B and D than for A*: yes (−94 and −88 against −37 MPa over the run).
# * *Fibre stresses of ~5 MPa (CP) to ~50 MPa (QI)*: at 10 mm before closure, yes (medians
#   3.7 / 5.4 MPa, largest cells 32 / 55 MPa for A / D); in the last 5 mm, single pinched cells
#   go to 77–825 MPa (above).
# * *GPa fibre stresses with SRI/CMF off*: yes: 1.07 GPa with ML_QTR (full integration) against
#   66–68 MPa with SRI or CMF (lay-up A, 37 cells, "Element technology" below).
# * *SRI 30–60 % slower than CMF*: not reproduced: in the speed-error study (`dome_speed_error.py`,
#   one rank, the same load throughout) SRI is 8–12 % *faster*; with the condensed assumed
#   strains CMF needs fewer attempts (docs/elements.md, "Iterated or condensed assumed strains").
#
# ### Element technology
#
# Lay-up A, `--short --element ...`, 37 cells, 2 ranks; "its" are the Newton iterations per
# increment (single runs; the speed comparison under one load is `dome_speed_error.py`'s):
#
# | element | σ_f max [MPa] | deviation, top [mm] | increments (attempts) | its (total) | wall [s] |
# |---|---|---|---|---|---|
# | ML_QTR_CMF (the scene's) | 68.2 | 8.6 | 36 (40) | 8.2 (328) | 26.2 |
# | ML_QTR_SRI | 66.4 | 8.6 | 32 (35) | 7.9 (276) | 45.6 |
# | ML_QTR (no SRI, no CMF) | 1070 | 8.5 | 35 (38) | 7.7 (292) | 51.6 |
#
# ### One rank against two
#
# The short run on 1 rank and on 2 ranks takes the same 36 increments at the same load factors,
# and every probe agrees to 5e-12 relative (checked by hand, not in the test suite: it would
# double the test's time). The shear profile along the bias line agrees to 4e-13°: the line runs
# along cell edges, and a sample on an edge is reported from the cell of lowest input index, not
# from whichever cell the partition gives (which made up to 1.1° of difference;
# `tests/test_profiles.py` checks a profile along edges on 1 and 2 ranks). `tests/test_dome.py`
# takes 16 s on 2 ranks on a quiet machine (warm JIT cache), 60 s under a load of 5; the built-in
# default (`fibre-dolfinx run`, 37 cells) 22 s on 1 rank, 26–110 s on 2 ranks depending on the
# load.
#
# ### The thesis' mesh
#
# (These runs predate the condensed assumed strains and the element's fibre stress above: their
# fibre stresses are the old probe's. The same scene with the condensed strains reaches 0.12 mm
# before closure: "Results", the table of lay-up A on four meshes.)
#
# With the scene's κ = 1 N/mm³ (`--elements 392 --layups A`, 2 ranks; gmsh makes 359 cells) 72
# increments converge to a stroke of 49.17 mm (load factor 0.9406), then every attempt fails
# down to the smallest increment (1/50/2⁶). Diagnosis (per-iteration gaps and displacements
# logged at the failing step): **Newton diverges, it does not creep**. The residual norm grows
# from iteration 1 and passes 1e4 × its start by iteration 3–19, where the iterate is
# meaningless (penetrations of 10²–10⁴ mm); ε_u ≈ 1 only says that the out-of-balance force is
# as large as that state's internal force. The cause is a fold one element wide in the flange
# (crest nodes at r0 = 78–86 mm, about 60°, 2.9 mm above the dome's flange face, their
# neighbours one element away on the dome) pressed into the soft mould: 66 of 205 nodes are
# inside the mould, up to 2.2 mm deep (at 97 cells the mould's indentation peaks at 0.84 mm and
# ends at 0.30 mm). It is a dynamic snap: in the last converged step the tool moves 3 µm and the
# fold's flanks 0.10 mm (600 mm/s against the tool's 10 mm/s), and in the failing iterations the
# flanks flip in and out of contact with the dome (the dome force swings −2574, −6875, −3529,
# −16210 N); at the smallest increment the inertia's stiffness M/Δt² is only ~630 N/mm³, and a
# 3 × smaller increment converges. More cut-backs alone (`steps.max_cutbacks = 10`) reach
# 49.55 mm and give up again.
#
# **κ = 5 N/mm³ with `steps.max_cutbacks = 10` closes the 359-cell lay-up A** (why this κ:
# docs/laminates.md, "The thesis' mesh and a stiffer rubber"): 92 increments (102 attempts),
# mould indentation ≤ 0.91 mm, S2 at 15 / 10 / 5 mm before closure −4.7 / −6.0 / −75 MPa, max
# fibre stress 641 MPa (a transient at 46 mm of stroke; 207 MPa at closure), contour deviation
# (range) top / inner plies 8.8 (17.6) / 9.7 (18.7) mm with the maximum at 44°, top-ply shear
# min −43.7°, z-balance 4.8e-13. Failed attempts took 427 of the 927 s (a meaningless iterate
# puts nodes 10⁴ mm from the tools, where the closest-point search is slow); with
# `solver.divergence = 1e4` the same 92 (102) increments reach the same probes in 365 s.
# Rerun with the condensed assumed strains and the element's fibre stress (2026-12-24, 2 idle ranks
# of another machine: bench/results/bench_epyc.md): 81 increments (86 attempts), 8.2 iterations
# each, 136 s; σ_f max / median 37.6 / 3.0 MPa at 10 mm before closure, 105 / −13.7 at 5 mm, 205 /
# −4.0 at closure, 1050 over the run; contour deviation 9.2 mm; S2 min −424 MPa; top-ply shear min
# −68.9°; mould indentation ≤ 1.10 mm; z-balance 7e-12. At 10 mm the κ = 5 mould changes the fibre
# stress little (37.6 against κ = 1's 39.2 MPa, "Results"); in the last 5 mm it doubles it.
#
# On the 97-cell lay-up A the same settings change little but the mould force at closure:
# contour deviation 10.7 against 11.2 mm, S2 at 10 mm −4.5 against −4.3 MPa, max fibre stress
# 97.8 against 96.3 MPa, top-ply shear −37.4° against −37.6°, 46 (49) increments against 34 (36);
# the mould force at closure 8111 against 2134 N (whole blank): the tools close to exactly the
# laminate's thickness, so that force is the penalty's. The scene keeps κ = 1 (the tables above);
# `dome_speed_error.py` uses κ = 5 for all its cases. A stopped run cannot be restarted with
# another κ (a checkpoint carries each tool's adaptive κ).
#
# ### Where ours differ and why
#
# 1. Inter-ply slip: at 100 mm/s the film of table 4.2 is sheared at γ̇ = v/h ~ 10³–10⁴ 1/s,
#    where its Cross viscosity has thinned by two decades (the trellis lay-ups of
#    `laminate_interfaces.py` show it: at 1000 mm/s the inner plies are hardly dragged); so our
#    off-axis plies slide and the QI contour is not circular. The thesis' "hardly any slip"
#    suggests a stiffer interface than table 4.2 gives at this speed, or the cooling the thesis
#    mentions (the steel mould at 166 °C).
# 2. Fibre stresses in the last 5 mm: the rigid mould closes to exactly the laminate's thickness
#    and irons the folds that this membrane forms at the scale of its elements (no bending
#    stiffness); the cells that pinch in the fillet ring carry peaks that grow with the mesh
#    (the table above). Measured causes, each removed by one change: the old probe's local
#    stretch (fixed), the multi-field element's lag in contact (condensed), mid-edge nodes
#    inside the dome (a semi-quadratic element's mid-edge nodes lie on their corners' chord:
#    docs/forming.md, "Contact nodes"). Not the cause: compression-stiff fibres, the element's
#    intra-cell modes (both measured above), inertia (mass scaling 1e3: −9 %), the rubber's
#    stiffness and the pinch's clearance (the dome diagnosis: ±2 %).
# 3. The dome's dimensions are our choice (docs/laminates.md, "The dome").
# 4. Wall time: dolfinx assembles each ply and interface as its own form part, in the plies'
#    displacements and the interfaces' relative slips (36 small matrix assemblies per Jacobian
#    of four plies, 65 in the slips' variables): on 97 cells 12 528 in a run, 5.8 of its 20 s
#    on one rank (docs/performance.md, "The laminate in the plies' own variables"); the
#    contact search is cheap.

# %%
if __name__ == "__main__":
    parser = argparse.ArgumentParser(description="Section 4.4: rubber-press dome forming")
    parser.add_argument("--out", type=Path, default=Path("results/dome_forming"))
    parser.add_argument("--short", action="store_true", help="lay-up A, coarse mesh")
    parser.add_argument("--layups", default=None, help="e.g. AD (default: ABCD, short: A)")
    parser.add_argument("--elements", type=int, default=None, help="cells of the quarter")
    parser.add_argument("--element", default=None, help="element type (default ML_QTR_CMF)")
    parser.add_argument("--bending", type=float, default=None,
                        help="every ply's bending rigidity D [N mm] (ML_P2_CMF, mass scaling 1e2)")
    args = parser.parse_args()
    quiet_jit()
    main(args.out, args.short, args.layups, args.elements, args.element, args.bending)
