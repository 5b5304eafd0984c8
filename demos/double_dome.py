# ---
# jupyter:
#   jupytext:
#     text_representation:
#       format_name: percent
# ---

# %% [markdown]
# # The double-dome press: a CAD press forming a 0/90 and a ±45 woven blank
#
# The woven-fabric forming benchmark's double dome (two domes joined by a saddle) built as
# CAD in gmsh's OpenCASCADE kernel by `meshes/double_dome.py` (punch, die, a flat blank holder
# with a cut-out; our dimensions after the benchmark's shape, the drawings were not at hand:
# see that script) and read back as STEP tools, meshed by gmsh with their deviation from the
# CAD reported. A 270 × 270 mm fabric (one quarter, symmetry on x = 0 and y = 0) is pressed
# into the die to closure, once with its yarns at 0/90° and once at ±45°
# (`double_dome.toml`: the hemisphere drape's fabric, frictionless, the holder at the fabric's
# face; aligned meshes: LTR on the "right" pattern for 0/90, on the "crossed" one for ±45).
# Reported: the shear map (top views), the draw-in of the blank's edges, the punch force, the
# shear along two sections of the formed part (cut by planes in formed coordinates, as
# forming benchmarks report it), three points measured on the formed part, and the flat
# pattern that forms the part trimmed at the die's rim.
#
# Run: `python3 demos/double_dome.py [--out DIR] [--short]` (or under `mpirun -n 2`);
# `--short` is the suite's: the 200-cell meshes, the first 12 % of the stroke.

# %%
from __future__ import annotations

import copy
import importlib.util
import sys
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI
from scipy.spatial import cKDTree

from fibre_dolfinx.geometry.kinematic_drape import Rectangle, drape, flat_pattern
from fibre_dolfinx.outputs.flat_pattern import fe_pattern, write_pattern
from fibre_dolfinx.outputs.formed_part import read_formed_part
from fibre_dolfinx.outputs.plots import gather_deformed_cells, plot_top_views, pyplot
from fibre_dolfinx.outputs.records import write_json
from fibre_dolfinx.parts.tools import Tool, validate_tool
from fibre_dolfinx.runner import Simulation
from fibre_dolfinx.scene import load_scene, read_toml
from fibre_dolfinx.studies.demo import command_line, say, shortened_stroke

HERE = Path(__file__).resolve().parent
SCENE = HERE / "double_dome.toml"
GENERATOR = HERE.parent / "meshes" / "double_dome.py"
HALF = 135.0                              # mm: the quarter of the 270 mm blank
BLANKS = {                                # name: (fibre angles, mesh), 196–200 cells short
    "0/90": ((0.0, 90.0), {"pattern": "right", "nx": 10, "ny": 10}),
    "±45": ((45.0, -45.0), {"pattern": "crossed", "nx": 7, "ny": 7}),
}
FULL_MESH = {"0/90": {"nx": 16, "ny": 16}, "±45": {"nx": 11, "ny": 11}}   # 512 and 484 cells


def generator():
    """meshes/double_dome.py as a module (DoubleDome, write_press)."""
    spec = importlib.util.spec_from_file_location("double_dome", GENERATOR)
    module = importlib.util.module_from_spec(spec)
    sys.modules["double_dome"] = module
    spec.loader.exec_module(module)
    return module


def press_files(out: Path) -> dict[str, str]:
    """The press as STEP files in out/cad (written on rank 0, once)."""
    cad = Path(out) / "cad"
    paths = None
    if MPI.COMM_WORLD.rank == 0:
        paths = {k: str(v) for k, v in generator().write_press(cad).items()}
    return MPI.COMM_WORLD.bcast(paths, root=0)


def blank_scene(raw: dict, name: str, files: dict[str, str], short: bool,
                stroke_fraction: float) -> dict:
    """The scene of one blank: its fibre angles and mesh, the press' files, the stroke."""
    raw = copy.deepcopy(raw)
    angles, mesh = BLANKS[name]
    raw["mesh"]["params"].update(mesh)
    if not short:
        raw["mesh"]["params"].update(FULL_MESH[name])
    fibres = [m for m in raw["material"] if m["law"] == "elastic_fibre"]
    for fraction, angle in zip(fibres, angles, strict=True):
        fraction["angle"] = angle
    for tool in raw["tool"]:
        tool["params"]["file"] = files[tool["name"]]
    raw = shortened_stroke(raw, stroke_fraction)     # the punch's speed, a shorter stroke
    if short:                       # the suite's: 2.3 mm increments, fields at the end,
        raw["steps"].update(count=2, max_increment=0.5)       # coarser tool meshes
        raw["output"].update(every=100, plots=False)
        for tool in raw["tool"]:
            tool["params"].update(size=12.0, curvature_points=12)
    return raw


def run_blank(raw: dict, name: str, out: Path) -> dict:
    """One blank to the scene's stroke: its curves, draw-in, sections, points and top view."""
    t0 = time.perf_counter()
    simulation = Simulation(load_scene(SCENE, raw=raw))
    summary = simulation.run(out / name.replace("/", "_").replace("±", "pm"), quiet=True)
    steps = [s for s in summary["steps"] if s["converged"]]
    probes = [s["probes"] for s in steps]
    last = steps[-1]["profiles"]
    stroke = raw["steps"]["duration"] * 10.0                 # 10 mm/s
    edge_x = np.array(last["edge_x"]["current"])[:, 0] - HALF          # < 0: drawn in
    edge_y = np.array(last["edge_y"]["current"])[:, 1] - HALF
    problem = simulation.problem
    shear = problem.field_expression("shear_angle").eval(
        np.arange(problem.num_owned_cells, dtype=np.int32)).mean(axis=1)
    pattern = flat_patterns(raw, name, out / name.replace("/", "_").replace("±", "pm"), stroke)
    return {
        "flat_pattern": pattern,
        "cells": summary["mesh"]["cells"], "wall_s": time.perf_counter() - t0,
        "cad_tools": summary.get("cad_tools", {}),
        "stroke_mm": [stroke * s["load_factor"] for s in steps],
        "punch_force_N": [4.0 * p["punch_force_N"] for p in probes],    # the whole part
        "z_balance_N": [p["punch_z_N"] + p["die_z_N"] + p["holder_z_N"] + p["inertia_z_N"]
                        for p in probes],
        "punch_z_N": [p["punch_z_N"] for p in probes],
        "penetration_max_mm": max(max(p["punch_penetration_mm"], p["die_penetration_mm"])
                                  for p in probes),
        "shear_range_deg": [min(p["shear_min_deg"] for p in probes),
                            max(p["shear_max_deg"] for p in probes)],
        "fibre_strain_max": max(p["fibre_strain_max"] for p in probes),
        "draw_in_mm": {"edge_midpoint_x": -probes[-1]["draw_in_x_mm"],
                       "edge_midpoint_y": -probes[-1]["draw_in_y_mm"],
                       "corner": [-probes[-1]["corner_x_mm"], -probes[-1]["corner_y_mm"]],
                       "along_x_edge": (-edge_x).tolist(), "along_y_edge": (-edge_y).tolist(),
                       "s_mm": last["edge_x"]["s"]},
        "sections": {k: last[k] for k in ("section_length", "section_across")},
        "points": {k: last[k] for k in ("apex", "saddle", "flank_45")},
        "steps": len(steps), "attempts": len(summary["steps"]),
        "top_view": gather_deformed_cells(problem, shear),
        "out": str(out / name.replace("/", "_").replace("±", "pm")),
    }


TRIM = ([0.0, 0.0, -10.0], [0.0, 0.0, 1.0])     # the part trimmed 10 mm below the flange


def flat_patterns(raw: dict, name: str, run: Path, stroke: float) -> dict | None:
    """The flat pattern of the part trimmed at TRIM (rank 0): the FE's inverse map of the
    formed part's trim line (its written last step) and the kinematic net of the punch at the
    stroke (the net at the sheet's mid-surface, half the thickness outside it), draped from a
    dome's apex with the blank's yarn directions; their CSV and DXF files, the outline's
    extent in the blank, and how far the FE's outline is from the net's (both in the blank's
    coordinates: the net's flat frame has its origin at the apex's blank position). None where
    the plane cuts nothing yet (a short stroke)."""
    if MPI.COMM_WORLD.rank != 0:
        return None
    fe = fe_pattern(read_formed_part(run), *TRIM)
    if not fe:
        return None
    files = [str(f) for f in write_pattern(fe, run / "flat_pattern_fe")]
    spec = next(t for t in raw["tool"] if t["name"] == "punch")
    punch = Tool("tool[0]", validate_tool("tool[0]", copy.deepcopy(spec), SCENE.parent))
    surface = punch.surface(stroke / 10.0)                        # 10 mm/s
    apex = [40.0, 0.0, 0.5 - stroke - 1.0]    # below the dome's apex: projected onto it
    net = drape(surface, apex, BLANKS[name][0], 2.5, Rectangle(2 * HALF, 2 * HALF),
                offset=0.5 * raw["kinematics"]["thickness"], locking_angle=70.0,
                blank_origin=[40.0, 0.0])
    kinematic = flat_pattern(net, *TRIM)
    files += [str(f) for f in write_pattern(kinematic, run / "flat_pattern_kinematic")]
    outline = np.concatenate([flat for _, flat, _ in fe])
    net_outline = np.concatenate([flat for _, flat, _ in kinematic]) if kinematic else None
    gap = None
    if net_outline is not None:
        gap = float(cKDTree(net_outline).query(outline)[0].max())
    return {"files": files, "fe_extent_mm": np.ptp(outline, axis=0).tolist(),
            "fe_max_mm": outline.max(axis=0).tolist(),
            "fe_to_kinematic_max_mm": gap, "kinematic_pieces": len(kinematic)}


def plot_curves(results: dict, path: Path) -> None:
    """The punch force against the stroke, the draw-in along the edges, the sections."""
    if MPI.COMM_WORLD.rank != 0:
        return
    plt = pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    for name, r in results.items():
        axes[0].plot(r["stroke_mm"], r["punch_force_N"], label=name)
        d = r["draw_in_mm"]
        axes[1].plot(d["s_mm"], d["along_x_edge"], label=f"{name}, edge x = 135")
        axes[1].plot(d["s_mm"], d["along_y_edge"], "--", label=f"{name}, edge y = 135")
        for key, style in (("section_length", "-"), ("section_across", ":")):
            section = r["sections"][key]
            axes[2].plot(section["along"], section["values"], style, label=f"{name}, {key}")
    axes[0].set(xlabel="stroke [mm]", ylabel="punch force, whole part [N]")
    axes[1].set(xlabel="along the edge [mm]", ylabel="draw-in [mm]")
    axes[2].set(xlabel="along the section [mm]", ylabel="shear angle [deg]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(out: Path, short: bool = False) -> dict:
    out = Path(out)
    raw = read_toml(SCENE)
    files = press_files(out)
    fraction = 0.12 if short else 1.0
    results = {}
    for name in BLANKS:
        results[name] = run_blank(blank_scene(raw, name, files, short, fraction), name, out)
        r = results[name]
        say(f"{name:5s} {r['cells']} cells, {r['steps']} increments ({r['attempts']} attempts), "
            f"{r['wall_s']:.1f} s: stroke {r['stroke_mm'][-1]:.1f} mm, punch force "
            f"{r['punch_force_N'][-1]:.3g} N, shear {r['shear_range_deg'][0]:.1f} to "
            f"{r['shear_range_deg'][1]:.1f} deg, draw-in x {r['draw_in_mm']['edge_midpoint_x']:.2f}"
            f" / y {r['draw_in_mm']['edge_midpoint_y']:.2f} mm, penetration <= "
            f"{r['penetration_max_mm']:.4f} mm")
    for name, report in results["0/90"]["cad_tools"].items():
        say(f"tool {name}: {report['triangles']} triangles, deviation from the CAD "
            f"{report['deviation_max_mm']:.3f} mm max")

    # %% [markdown]
    # ### The shear maps (top views, the quarter mirrored) and the curves
    # %%
    panels = [(name, r.pop("top_view")) for name, r in results.items()]
    plot_top_views(panels, "shear angle [deg]", out / "double_dome_shear.png",
                   "Double dome: the shear angle on the formed blanks", symmetry=("x", "y"))
    plot_curves(results, out / "double_dome_curves.png")
    summary = {"short": short, "stroke_fraction": fraction, "blanks": results}
    write_json(out / "double_dome.json", summary, MPI.COMM_WORLD)
    return summary


# %% [markdown]
# ## Results
#
# The full run (`mpirun -n 2 python3 demos/double_dome.py`, on a machine shared with other
# jobs, load ≈ 10 on 2 cores, so the times are pessimistic), both blanks pressed to closure
# (39 mm); the tools meshed at 6–8 mm with 16 points per turn (3166, 15422 and 16866
# triangles, deviating from the CAD by 0.20, 0.63 and 0.18 mm at most):
#
# | | 0/90 (512 cells) | ±45 (484 cells) |
# |---|---|---|
# | increments (attempts), wall time | 71 (76), 368 s | 82 (94), 360 s |
# | shear angle, min / max | −32.2° / +21.7° | −37.5° / +26.6° |
# | draw-in at the edges' midpoints, x = 135 / y = 135 | 17.1 / 14.9 mm | 3.5 / 6.1 mm |
# | draw-in at the corner (x, y) | 1.7, 2.2 mm | 9.2, 12.2 mm |
# | punch force, whole part: largest | 25.1 N | 21.5 N |
# | z-balance of tools and inertia, worst step | 6e-11 N | 1e-11 N |
# | penetration, largest | 0.0094 mm | 0.0097 mm |
# | largest fibre strain | 1.3e-4 | 1.2e-4 |
# | apex point: distance, shear | 0.08 mm, 0.8° | 0.15 mm, 11.0° |
# | flank point: distance, shear | 0.53 mm, −17.3° | 0.36 mm, 2.2° |
# | saddle point (1 mm tolerance) | 1.04 mm: no value | 1.04 mm: no value |
# | flat pattern (trim 10 mm below the flange): FE to the net | within 2.4 mm | within 5.4 mm |
#
# * The two lay-ups draw in differently: the 0/90 blank is pulled in at
#   the middle of both edges, where its yarns run straight into the cavity (17 mm at the end
#   of the domes, 15 mm beside them), hardly at the corners; the ±45 blank's yarns run to the
#   corners, which draw in most (12 mm) while the edges' midpoints barely move (3–6 mm). Its
#   shear concentrates along the axes beyond the domes (−37.5°), the 0/90 blank's on the
#   domes' flanks at 45° to the yarns (−32°).
# * The saddle point reports 1.04 mm and no value: the fabric bridges the saddle instead of
#   following the punch into it (the die's clearance leaves it 2 mm; the closed part is
#   measured where it is, not where the punch is).
# * The punch force is that of a dry fabric without friction and with the holder at the
#   sheet's face: inertia (mass scaling 1e4, as the drape) makes it noisy in the last 10 mm
#   (the ±45 blank's last value is 9 N against 21.5 N two increments before).
# * The flat pattern of the part trimmed 10 mm below the flange, FE (its inverse map of the
#   trim line) and kinematic (the net of the punch from a dome's apex, 2.5 mm yarn segments),
#   agree within 2.4 mm (0/90) and 5.4 mm (±45) over the quarter: the net ignores the holder
#   and the flange's draw-in, the FE its mesh of 12 mm (`RUN/flat_pattern_*.csv`, `.dxf`).

# %%
if __name__ == "__main__":
    command_line(main, "Double-dome press forming of a 0/90 and a ±45 blank",
                 Path("results/double_dome"))
