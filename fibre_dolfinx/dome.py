"""Rubber-press dome forming of four-ply laminates (thesis section 4.4): the lay-ups of table 4.4
as scene values, one run per lay-up, and what the thesis measures on the formed part.

The scene is ``demos/dome_forming.toml`` (a quarter of the 217.5 mm blank, symmetry on the
axes); :func:`layup_scene` sets its ply angles (and, short, a coarse mesh), :func:`run_layup`
runs it and returns, per lay-up:

* the deformed rim of every ply (the blank's circumference, X + u + s_k projected on the top
  view) and its deviation from a circle about the axis (the least-squares circle with its
  centre on the axis of symmetry: its radius is the mean of r(θ)), fig. 4.14;
* the top ply's shear angle along the bias line, fig. 4.16. The quarter's line at 45° is the
  mirror image (x → −x) of the thesis' line at 135°. The mirror turns the angle θ between the
  +x and +y yarns into 180° − θ, so the angle between +x and +y yarns grows at 135° by what
  it shrinks at 45°; the thesis' values are negative there (the yarns close up, "−10°: from
  90° to 80°"): it measures the angle of the yarns bisected by the radial line, which is θ
  of the quarter's 45° line. So ``shear_135_deg`` is γ = θ − 90° along our 45° line;
* the minimum second principal stress S2 (section 4.5) of every ply against the distance to
  closure, fig. 4.19, and where S2 < 0 at the end (the fraction of cells per ply);
* the largest fibre stress, the z-balance of the tools' and the d'Alembert forces, the
  penetrations, wall time and Newton iterations per increment.
"""

from __future__ import annotations

import copy
import math
import time
from pathlib import Path

import numpy as np

from .errors import SceneError, StepFailure
from .laminate_tables import LAYUPS
from .runner import Simulation
from .scene import load_scene
from .tools import Motion

# table 4.4 (fibre_dolfinx.laminate_tables.LAYUPS): [0/90, a/a−90]s, four plies; the ply angle
# turns both fibre families (0 and 90)
LAYUP_NAMES = {"A": "[0/90, 90/0]s (CP)", "B": "[0/90, 75/-15]s", "C": "[0/90, 60/-30]s",
               "D": "[0/90, 45/-45]s (QI)"}
SHORT_MESH = 40                 # cells of the coarse quarter (the test's and --short's)


def layup_angles(layup: str) -> list[float]:
    if layup not in LAYUPS:
        raise SceneError("layup", layup, f"must be one of {', '.join(LAYUPS)} (table 4.4)")
    return [float(a) for a in LAYUPS[layup]]


def layup_scene(raw: dict, layup: str, short: bool = False) -> dict:
    """The dome scene with the plies of lay-up A–D; short: the coarse mesh."""
    raw = copy.deepcopy(raw)
    raw["ply"] = [{"angle": a} for a in layup_angles(layup)]
    if short:
        raw["mesh"]["params"]["elements"] = SHORT_MESH
    return raw


def mould_stroke(raw: dict) -> float:
    """The mould's stroke to closure [mm]: the dome's height (the flange face starts on the
    laminate's upper face)."""
    dome = next(t for t in raw["tool"] if t["name"] == "dome")["params"]
    return float(dome.get("height") or dome["radius"])


def ply_rims(simulation: Simulation) -> list[np.ndarray]:
    """(n, 2) top-view points of the blank's rim per ply (its vertices at the reference radius),
    sorted by polar angle, the same on every rank."""
    problem = simulation.problem
    comm = problem.comm
    radius = simulation.scene["mesh"]["params"]["radius"]
    rims = []
    for ply in problem.laminate.plies:
        W = ply.displacement.function_space
        owned = W.dofmap.index_map.size_local
        X = W.tabulate_dof_coordinates()[:owned]
        on_rim = np.hypot(X[:, 0], X[:, 1]) > radius * (1.0 - 1e-9)
        x = X[on_rim, :2] + ply.displacement.x.array.reshape(-1, 3)[:owned][on_rim, :2]
        points = np.concatenate(comm.allgather(x))
        rims.append(points[np.argsort(np.arctan2(points[:, 1], points[:, 0]))])
    return rims


def circle_deviation(points: np.ndarray) -> dict:
    """The least-squares circle centred on the axis through a quarter contour: radius = mean
    r; the largest deviation from it, r_max − r_min, and the angle [deg] of r_max."""
    r = np.hypot(points[:, 0], points[:, 1])
    theta = np.degrees(np.arctan2(points[:, 1], points[:, 0]))
    mean = float(r.mean())
    return {"radius_mm": mean, "max_deviation_mm": float(np.abs(r - mean).max()),
            "range_mm": float(r.max() - r.min()), "angle_of_max_deg": float(theta[r.argmax()]),
            "angle_of_min_deg": float(theta[r.argmin()])}


def diagonal_asymmetry(points: np.ndarray) -> float:
    """max |r(θ) − r(90° − θ)| [mm] of a quarter contour (r interpolated in θ): 0 for a contour
    mirror-symmetric about the diagonal."""
    r = np.hypot(points[:, 0], points[:, 1])
    theta = np.degrees(np.arctan2(points[:, 1], points[:, 0]))
    return float(np.abs(r - np.interp(90.0 - theta, theta, r)).max())


def negative_s2_fraction(simulation: Simulation, ply: int) -> float:
    """The area-unweighted fraction of cells with S2 < 0 in ply `ply` (1 = top)."""
    problem = simulation.problem
    values = problem.field_expression(f"principal_stress_2_ply{ply}").eval(
        np.arange(problem.num_owned_cells, dtype=np.int32)).mean(axis=1)
    comm = problem.comm
    negative = comm.allreduce(int(np.count_nonzero(values < 0.0)))
    return negative / comm.allreduce(int(values.size))


def run_layup(raw: dict, layup: str, out: Path, short: bool = False,
              scene_path: Path | None = None) -> dict:
    """One lay-up to closure; what the thesis measures on it (see the module docstring)."""
    raw = layup_scene(raw, layup, short)
    stroke = mould_stroke(raw)
    mould = next(t for t in raw["tool"] if t["name"] == "mould")
    t0 = time.perf_counter()
    simulation = Simulation(load_scene(scene_path, raw=raw))
    try:
        summary = simulation.run(Path(out) / f"layup_{layup}", quiet=True)
    except StepFailure as exc:           # a lay-up that does not close is a result, not a crash
        duration = raw["steps"]["duration"]
        travel = Motion(mould["direction"], mould.get("stroke"), mould.get("velocity"))
        return {"layup": layup, "name": LAYUP_NAMES[layup], "closed": False, "failed": str(exc),
                "stroke_mm": travel.displacement(exc.load_factor * duration),
                "wall_s": time.perf_counter() - t0}
    wall = time.perf_counter() - t0
    steps = [s for s in summary["steps"] if s["converged"]]
    probes = [s["probes"] for s in steps]
    plies = len(raw["ply"])
    duration = raw["steps"]["duration"]
    travel = Motion(mould["direction"], mould.get("stroke"), mould.get("velocity"))
    distance = [stroke - travel.displacement(s["load_factor"] * duration) for s in steps]
    s2 = {k: [p[f"s2_min_ply{k}"] for p in probes] for k in range(1, plies + 1)}
    fibre = max(max(p[f"fibre_stress_max_ply{k}"], p[f"fibre_stress_2_max_ply{k}"])
                for p in probes for k in (1, 2))
    iterations = [max(len(s["iterations"]) - 1, 0) for s in summary["steps"]]
    rims = ply_rims(simulation)
    profile = steps[-1]["profiles"]["shear_135"]
    z = [p["mould_z_N"] + p["dome_z_N"] + p["inertia_z_N"] for p in probes]
    scale = max(max(abs(p["mould_z_N"]), abs(p["dome_z_N"])) for p in probes)
    return {
        "layup": layup, "name": LAYUP_NAMES[layup], "angles": layup_angles(layup),
        "cells": summary["mesh"]["cells"], "dofs": summary["dofs"],
        "closed": bool(abs(steps[-1]["load_factor"] - 1.0) < 1e-12),
        "stroke_mm": stroke - distance[-1],
        "distance_to_closure_mm": distance,
        "s2_min_MPa": s2,
        "s2_min_overall_MPa": float(min(min(v) for v in s2.values())),
        "s2_negative_fraction": [negative_s2_fraction(simulation, k)
                                 for k in range(1, plies + 1)],
        "fibre_stress_max_MPa": float(fibre),
        "mould_force_z_N": [4.0 * p["mould_z_N"] for p in probes],     # the whole blank
        "z_balance_relative": float(max(abs(v) for v in z) / scale) if scale > 0 else 0.0,
        "mould_penetration_max_mm": float(max(p["mould_penetration_mm"] for p in probes)),
        "dome_penetration_max_mm": float(max(p["dome_penetration_mm"] for p in probes)),
        "contours": [rim.tolist() for rim in rims],
        "contour_deviation": [circle_deviation(rim) for rim in rims],
        "contour_diagonal_asymmetry_mm": [diagonal_asymmetry(rim) for rim in rims],
        "shear_s_mm": profile["s"],
        "shear_135_deg": [None if v is None or not math.isfinite(v) else v
                          for v in profile["values"]],
        "increments": len(steps), "attempts": len(summary["steps"]),
        "newton_iterations": iterations,
        "iterations_per_increment": sum(iterations) / max(len(iterations), 1),
        "wall_s": wall, "jit_s": float(summary["timing"].get("jit_s", 0.0)),
    }
