# ---
# jupyter:
#   jupytext:
#     text_representation:
#       format_name: percent
# ---

# %% [markdown]
# # Diaphragm forming of the dome laminate, against rubber pressing (section 4.4)
#
# The rubber press of `dome_forming.py` closes a female mould over the blank. In diaphragm
# forming the blank lies between two rubber diaphragms clamped in a frame, and a pressure
# difference (vacuum under the lower diaphragm) draws the stack onto the tool. There is no
# contact between two deformable bodies in this code, so the whole stack is one multi-layer
# element (`fibre_dolfinx/laminate/`): ply 1 the upper diaphragm (block 0 of Newton's vector),
# plies 2–5 the laminate of table 4.1 (lay-up A), ply 6 the lower diaphragm; the laminate plies
# are *partial* (`[[ply]] where`: the blank's 108.75 mm inside the frame's 150 mm; outside they
# are ghost plies of 1e-6 of their thickness). Everything else is the rubber press' scene: the
# dome, the film of table 4.2 (also between the diaphragms and the laminate: assumed), inertia
# with mass scaling 1e4. The frame is fixed over the fixed dome, the vacuum under the stack
# rises to 0.05 MPa and holds: the stack is drawn down over the dome. The run is a
# dynamic relaxation: mass-proportional damping (`[dynamics] damping`) takes the kinetic
# energy out, and at the end the d'Alembert and damping forces are checked against the
# pressure's resultant (`dynamic_share_end`), so the formed state is quasi-static (see
# `diaphragm_forming.toml` for the numbers and where they come from).
#
# Measured, as for the rubber press (`fibre_dolfinx/studies/dome.py`, one function for both):
# the top views of every laminate ply's contour and its deviation from a circle, the laminate's
# top ply's shear along the bias line, S2 per step, the largest fibre stress; and the rubber
# press on the same element size beside it. Section 4.4's expectation (the thesis discusses
# diaphragm forming as the process whose tension in the diaphragms suppresses wrinkles): less
# compression (S2 less negative) and a more even shear.
#
# Run: `python3 demos/diaphragm_forming.py [--out DIR] [--short] [--layups AD]` (or under
# `mpirun -n 2`). `--short`: lay-up A on the coarse mesh, the first part of the load path.

# %%
from __future__ import annotations

import argparse
import importlib.util
from pathlib import Path

from mpi4py import MPI

from fibre_dolfinx.core.curves import amplitude
from fibre_dolfinx.outputs.records import write_json
from fibre_dolfinx.scene import read_toml
from fibre_dolfinx.studies import dome
from fibre_dolfinx.studies.demo import quiet_jit, say

HERE = Path(__file__).resolve().parent
SCENE = HERE / "diaphragm_forming.toml"
PRESS = HERE / "dome_forming.toml"
COMM = MPI.COMM_WORLD
SHORT_CELLS = 16          # --short: cells on the blank's area (the frame's disc: 30)
SHORT_END = 0.15          # --short: the first 15 % of the load path


def _figures():
    """The rubber press demo's figures (fig. 4.14, 4.16, 4.19), shared, not copied."""
    spec = importlib.util.spec_from_file_location("dome_forming_demo", HERE / "dome_forming.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def shortened(raw: dict, end: float) -> dict:
    """The scene up to load factor `end`: the duration cut there (a tool's velocity is a
    curve in time: it stops there by itself) and every ramp in λ rescaled to the shorter path."""
    raw["steps"]["duration"] *= end
    raw["steps"]["count"] = max(int(raw["steps"]["count"] * end), 1)
    if raw["steps"].get("max_increment"):      # the same largest time step on the shorter path
        raw["steps"]["max_increment"] = min(raw["steps"]["max_increment"] / end, 1.0)
    for entry in [*raw.get("bc", []), *raw.get("load", [])]:
        if entry.get("displacement") or entry.get("pressure"):
            curve = entry.get("ramp") or [[0.0, 0.0], [1.0, 1.0]]     # default: λ itself
            kept = [[t / end, a] for t, a in curve if t < end]
            entry["ramp"] = [*kept, [1.0, amplitude(curve, end)]]
    return raw


def report(r: dict) -> None:
    if not r["closed"]:
        where = (f"t = {r['time_s']:.2f} s, pressure {r['pressure_MPa']:.4f} MPa"
                 if "frame_mm" in r else f"stroke {r['stroke_mm']:.2f} mm")
        say(f"{r['layup']}: NOT finished, stopped at load factor {r['load_factor']:.4f} "
            f"({where}) after {r['wall_s']:.0f} s: {r['failed']}")
        return
    dev = ", ".join(f"{d['deviation_mm']:.2f}" for d in r["contour_deviation"])
    if r["process"] == "diaphragms":
        say(f"diaphragms   {r['layup']}: at {r['pressure_MPa'][-1]:.3g} MPa the frame carries "
            f"{r['frame_force_z_N'][-1]:.0f} N and the dome {-r['dome_force_z_N'][-1]:.0f} N of "
            f"the pressure's {r['pressure_resultant_z_N'][-1]:.0f} N; d'Alembert + damping "
            f"{r['dynamic_z_N'][-1]:.1f} N ({100 * r['dynamic_share_end']:.2f} %); balance "
            f"{r['z_balance_relative']:.1e}")
    say(f"{r['process']:12s} {r['layup']} {r['cells']} cells: contour deviation per laminate "
        f"ply [{dev}] mm; S2 min {r['s2_min_overall_MPa']:.3g} MPa, S2 < 0 in "
        f"{100 * max(r['s2_negative_fraction']):.0f} % of the blank's cells; max fibre stress "
        f"{r['fibre_stress_max_MPa']:.3g} MPa; top ply shear min {r['shear_min_deg']:.1f} "
        f"deg; {r['increments']} increments, {r['iterations_per_increment']:.1f} its each, "
        f"{r['wall_s']:.1f} s")


def main(out: Path, short: bool = False, layups: str | None = None,
         blank_cells: int | None = None) -> dict:
    out = Path(out)
    raw, press = read_toml(SCENE), read_toml(PRESS)
    cells = blank_cells or (SHORT_CELLS if short else press["mesh"]["params"]["elements"])
    raw["mesh"]["params"]["elements"] = dome.same_size(raw, cells)   # the same element size
    press["mesh"]["params"]["elements"] = cells
    if short:
        raw, press = shortened(raw, SHORT_END), shortened(press, SHORT_END)
    layups = layups or ("A" if short else "AD")
    results, failed = {}, {}
    for layup in layups:
        for label, scene, path in (("diaphragms", raw, SCENE), ("rubber press", press, PRESS)):
            r = dome.run_layup(scene, layup, out, scene_path=path,
                               name=f"{label.replace(' ', '_')}_{layup}")
            report(r)
            (results if r["closed"] else failed)[f"{label} {layup}"] = r
            r["name"] = f"{label}, {dome.LAYUP_NAMES[layup]}"

    # %% [markdown]
    # ### Side by side: contours (fig. 4.14), shear along the bias line (4.16), S2 (4.19)
    # The load factor runs over each process' own load path (the mould's stroke; the frame's
    # travel and the pressure).
    # %%
    if results:
        figures = _figures()
        figures.plot_contours(results, out / "contours.png")
        figures.plot_lines(results, out / "shear_135.png", "shear_s_mm", "shear_135_deg",
                           "distance from the centre along the line in the flat blank [mm]",
                           "laminate top ply shear angle [deg]",
                           "Shear of the laminate's top ply along the bias line")
        figures.plot_lines(results, out / "s2.png", "load_factor", "s2_min_MPa",
                           "load factor", "minimum S2 over the laminate plies [MPa]",
                           "Minimum second principal stress per step")
    comparison = {}
    for layup in layups:
        pair = [results.get(f"{p} {layup}") for p in ("diaphragms", "rubber press")]
        if all(pair):
            comparison[layup] = {key: [r[key] for r in pair] for key in (
                "s2_min_overall_MPa", "fibre_stress_max_MPa", "shear_min_deg", "rim_depth_mm")}
            comparison[layup]["top_ply_contour_range_mm"] = [
                r["contour_deviation"][0]["range_mm"] for r in pair]
            comparison[layup]["s2_negative_fraction_max"] = [
                max(r["s2_negative_fraction"]) for r in pair]
            say(f"{layup} diaphragms | rubber press: " + "; ".join(
                f"{k} {v[0]:.3g} | {v[1]:.3g}" for k, v in comparison[layup].items()))
    summary = {"short": short, "results": results, "failed": failed,
               "comparison": comparison}
    write_json(out / "diaphragm_forming.json", summary, COMM)
    return summary


# %% [markdown]
# ## Results
#
# 2 ranks, 40 cells on the blank's area (the diaphragms' disc 69 cells, the rubber press 37
# cells; `main(out, layups="AD", blank_cells=40)`); values at the end of each load path; the
# shear along the 45° line of the quarter, the mirror of the thesis' 135° line; the plies are the
# laminate's (the top ply is the laminate's top ply, under the upper diaphragm). Lay-up A,
# measured 2026-12-25 with the scene's iterated assumed strains:
#
# | lay-up A | diaphragms (0.05 MPa, held to rest) | rubber press (closed) |
# |---|---|---|
# | dynamic share: d'Alembert + damping at the end / p·A | 30.8 of 3516 N (0.88 %) | — (closure) |
# | vertical balance, worst step (see below) | 4.0e-15 | 1.4e-13 |
# | end forces (whole blank): dome / frame | 2128 / 1358 N | |
# | deviation (range), top / inner [mm] | 8.63 (16.8) / 8.71 (17.2) | 8.86 (17.1) / 7.93 (15.7) |
# | mean contour radius (draw-in of 108.75) | 93.0 mm | 94.4 mm (top), 94.8 (inner) |
# | S2 min over the run, over the plies | −0.30 MPa | −13.8 MPa |
# | S2 < 0 at the end (cells of the blank), per ply | 0 / 3 / 3 / 0 % | 100 / 95 / 76 / 68 % |
# | max fibre stress | 25.0 MPa | 59.9 MPa |
# | top ply shear: min / bias line min, mean | −44.5° / −41.3°, −21.6° | −39.1° / −33.7°, −19.7° |
# | largest slip of a laminate ply against the top ply, rim | 38.3 mm (1.7 elements) | 2.6 mm |
# | increments, Newton iterations each | 202, 4.0 | 31, 7.8 |
# | wall (2 ranks) | 45 s | 6.9 s |
#
# The vertical balance is that of supports + dome + d'Alembert + damping against p·A for the
# diaphragms (with the frame's tag alone instead of every support: 2.9e-4, see
# docs/laminates.md, "Limits"), and of mould + dome + d'Alembert for the press. Lay-up D's
# diaphragms stall in the hold on this mesh (λ = 0.6336, t = 7.60 s; docs/laminates.md, "Lay-up
# D at 0.05 MPa"); its press closes (S2 min −14.7 MPa, max fibre stress 60.7 MPa).
#
# At the demo's default size (100 cells on the blank: a 176-cell disc against the press' 97
# cells; `--layups A`, 2 ranks) the diaphragms finish: 205 increments of 5.1 Newton iterations,
# 105 s; d'Alembert + damping 44.1 of 3527 N (1.25 %), balance 2.8e-15, S2 min −0.37 MPa (S2 < 0
# in 9 % of the blank's cells), the top laminate ply's contour deviation 8.03 mm, largest fibre
# stress 25.8 MPa; lay-up D (`--layups D`) 202 increments, 137 s, 0.57 %, S2 min −1.73 MPa. Until
# the scene iterated its assumed strains (`element.assumed_strain = "iterated"`; before, `auto`
# condensed them because the scene has tools) lay-up A gave up in the hold at load factor
# 0.8077, the condensed strains' Newton failing down to an increment of 2.6e-5; what the
# condensation does to a laminate whose film drags a ply, measured on this run and on a strip of
# two plies: docs/laminates.md, "Why the default-size diaphragm gave up". Re-mapped and not,
# side by side on 40, 100 and 200 cells: docs/laminates.md, "Limits" (the re-mapped run is the
# one that converges with the mesh: from 100 cells on, set `laminate.remap = true` for
# results past λ ≈ 0.4; its cap is a third as taut, 8.6 against 24 MPa).
#
# **Against the expectation** (diaphragm forming wrinkles less): at the same draw-in, the
# diaphragms' laminate is almost free of compression. S2 min is −0.30 against −13.8 MPa, and
# S2 < 0 covers 3 % of the blank against 68–100 %. The shear and the contour are much the same
# as in the press. The diaphragms' tension carries the laminate over the dome instead of a mould
# pressing it. Both are quasi-static formed states, so the comparison is of the processes, not of
# their dynamics. Near the rim the diaphragms' contours and strains are qualitative: the slips
# are large (docs/laminates.md, "Limits"). The settings that the scene rests on, and the
# alternatives that failed (1 bar, other damping, lay-up D): docs/laminates.md, "Why these
# settings: the alternatives measured".

# %%
if __name__ == "__main__":
    parser = argparse.ArgumentParser(description="Diaphragm forming against rubber pressing")
    parser.add_argument("--out", type=Path, default=Path("results/diaphragm_forming"))
    parser.add_argument("--short", action="store_true", help="lay-up A, coarse, 30 %% of it")
    parser.add_argument("--layups", default=None, help="e.g. AD (default: AD, short: A)")
    parser.add_argument("--cells", type=int, default=None, help="cells on the blank's area")
    args = parser.parse_args()
    quiet_jit()
    main(args.out, args.short, args.layups, args.cells)
