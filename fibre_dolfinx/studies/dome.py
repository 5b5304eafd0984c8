"""Dome forming of four-ply laminates (thesis section 4.4): the lay-ups of table 4.4 as scene
values, one run per lay-up, and what the thesis measures on the formed part; by rubber pressing
(``demos/dome_forming.toml``: a female mould closes over the dome) or by diaphragm forming
(``demos/diaphragm_forming.toml``: the laminate between two rubber diaphragms, plies of the same
multi-layer element, the laminate plies partial (`where`), the frame fixed over the dome and a
pressure difference, held until the stack is at rest).

The laminate's plies are those without materials of their own (the scene's fabric); the
blank's radius is the disc's `inner_radius` if it has one (the diaphragms' frame is larger),
else its radius. :func:`layup_scene` sets the laminate plies' angles (and, short, a coarse mesh
of the same element size for both processes), :func:`run_layup` runs it and returns, per lay-up
(ply k below is the k-th ply of the laminate, whatever its index in the scene):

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
  closure (rubber press; diaphragms: per step, with the pressure and the frame's travel),
  fig. 4.19, and where S2 < 0 at the end (the fraction of the blank's cells per ply);
* the folds of the top laminate ply's rim (:func:`rim_folds`: their count in the blank, their
  heights and angles; at 10, 5 and 0 mm before closure and at the end), the thesis' wrinkles,
  which start in the flange (section 4.4.4), and the map of the laminate's height above the
  dome at the end (:func:`height_above_dome`, a top view PNG in the lay-up's folder);
* the largest fibre stress, the z-balance of the tools' and the d'Alembert forces (rubber
  press; diaphragms: the frame's, the dome's, the d'Alembert and damping forces against the
  pressure's resultant p·A, and the share of the last two at the end: a quasi-static state
  keeps it small), the laminate's largest slip against the top ply at the rim, the
  penetrations, wall time and Newton iterations per increment.
"""

from __future__ import annotations

import copy
import math
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

from ..core import _compat
from ..core.curves import amplitude
from ..core.errors import SceneError, StepFailure
from ..outputs.plots import plot_field_map
from ..parts.tools import Motion
from ..runner import Simulation
from ..scene import load_scene
from .laminate_tables import LAYUPS

# table 4.4 (fibre_dolfinx.laminate_tables.LAYUPS): [0/90, a/a−90]s, four plies; the ply angle
# turns both fibre families (0 and 90)
LAYUP_NAMES = {"A": "[0/90, 90/0]s (CP)", "B": "[0/90, 75/-15]s", "C": "[0/90, 60/-30]s",
               "D": "[0/90, 45/-45]s (QI)"}
SHORT_MESH = 40                 # cells of the coarse quarter (the test's and --short's)


def layup_angles(layup: str) -> list[float]:
    if layup not in LAYUPS:
        raise SceneError("layup", layup, f"must be one of {', '.join(LAYUPS)} (table 4.4)")
    return [float(a) for a in LAYUPS[layup]]


def laminate_plies(raw: dict) -> list[int]:
    """Indices (1 = top) of the laminate's plies: those of the scene's fabric, without
    materials of their own (a diaphragm has its own)."""
    return [k for k, ply in enumerate(raw["ply"], start=1) if not ply.get("materials")]


def blank_radius(raw: dict) -> float:
    """The blank's radius [mm]: the disc's inner_radius (a frame around it) or its radius."""
    params = raw["mesh"]["params"]
    return float(params.get("inner_radius") or params["radius"])


def same_size(raw: dict, blank_cells: int) -> int:
    """Cells of the scene's disc at the element size of `blank_cells` on the blank alone."""
    return round(blank_cells * (raw["mesh"]["params"]["radius"] / blank_radius(raw)) ** 2)


def layup_scene(raw: dict, layup: str, short: bool = False) -> dict:
    """The scene with its laminate plies at lay-up A–D (their other keys kept); short: the
    coarse mesh (SHORT_MESH cells on the blank's area)."""
    raw = copy.deepcopy(raw)
    plies = laminate_plies(raw)
    angles = layup_angles(layup)
    if len(plies) != len(angles):
        raise SceneError("ply", len(plies), f"lay-up {layup} has {len(angles)} plies")
    for k, angle in zip(plies, angles, strict=True):
        raw["ply"][k - 1] = {**raw["ply"][k - 1], "angle": angle}
    if short:
        raw["mesh"]["params"]["elements"] = same_size(raw, SHORT_MESH)
    return raw


def mould(raw: dict) -> dict | None:
    """The rubber press' mould tool, or None (diaphragm forming)."""
    return next((t for t in raw["tool"] if t["name"] == "mould"), None)


def mould_stroke(raw: dict) -> float:
    """The mould's stroke to closure [mm]: the dome's height (the flange face starts on the
    laminate's upper face)."""
    dome = next(t for t in raw["tool"] if t["name"] == "dome")["params"]
    return float(dome.get("height") or dome["radius"])


def _rim(ply, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """(reference points, displacements) (m, 3) of a ply's owned nodes at the reference
    `radius` (the blank's rim)."""
    W = ply.displacement.function_space
    owned = W.dofmap.index_map.size_local
    X = W.tabulate_dof_coordinates()[:owned]
    on_rim = np.abs(np.hypot(X[:, 0], X[:, 1]) - radius) < radius * 1e-9
    return X[on_rim], ply.displacement.x.array.reshape(-1, 3)[:owned][on_rim]


def rim_slip(simulation: Simulation, plies: list[int], radius: float) -> float:
    """The largest slip |s_k| = |u_k − u_1| [mm] of `plies` against the top ply (diaphragms:
    the upper diaphragm) at the blank's rim nodes, the same on every rank: the plies stay
    parallel only while it is a fraction of an element (fibre_dolfinx.laminate)."""
    problem = simulation.problem
    ply_of = problem.sheet.plies
    u1 = _rim(ply_of[0], radius)[1]
    local = max((float(np.linalg.norm(_rim(ply_of[k - 1], radius)[1] - u1, axis=1).max())
                 for k in plies), default=0.0) if len(u1) else 0.0
    return problem.comm.allreduce(local, op=MPI.MAX)


def diagonal_asymmetry(points: np.ndarray) -> float:
    """max |r(θ) − r(90° − θ)| [mm] of a quarter contour (r interpolated in θ): 0 for a contour
    mirror-symmetric about the diagonal."""
    r = np.hypot(points[:, 0], points[:, 1])
    theta = np.degrees(np.arctan2(points[:, 1], points[:, 0]))
    return float(np.abs(r - np.interp(90.0 - theta, theta, r)).max())


def rim_folds(points: np.ndarray, threshold: float) -> dict:
    """The folds (wrinkles) of a quarter's deformed rim, its points (m, 3) in any order: the
    rim's height z(θ) less its smooth part (the least-squares fit of 1, cos 2θ, cos 4θ: what is
    mirror-symmetric about both axes, as the quarter's draw-in is), and of that the local
    maxima whose prominence (the drop to the higher of the lowest points between it and the
    next higher point on either side, or the signal's ends) is at least `threshold` [mm]. The
    signal is mirrored at 0° and 90° (the symmetry planes) before the search, so that a fold
    on a plane is found, and counts half: the mirrored quarter holds its other half. Returns
    the count in the whole blank (4 × the quarter's), the folds' heights [mm] and angles [°]
    (the quarter's), largest first."""
    theta = np.arctan2(points[:, 1], points[:, 0])
    order = np.argsort(theta)
    theta, z = theta[order], points[order, 2]
    basis = np.column_stack([np.ones_like(theta), np.cos(2 * theta), np.cos(4 * theta)])
    w = z - basis @ np.linalg.lstsq(basis, z, rcond=None)[0]
    m = len(w)
    extended = np.concatenate([w[:0:-1], w, w[-2::-1]])      # θ from −90° to 180°
    folds = []
    for i in range(m - 1, 2 * m - 1):                       # the quarter itself (θ = 0..90°)
        if not (extended[i] >= extended[i - 1] and extended[i] >= extended[i + 1]):
            continue
        bases = []
        for step in (-1, 1):
            j, lowest = i, extended[i]
            while 0 <= j + step < len(extended) and extended[j + step] <= extended[i]:
                j += step
                lowest = min(lowest, extended[j])
            bases.append(lowest)
        height = float(extended[i] - max(bases))
        if height >= threshold:
            k = i - (m - 1)
            edge = k in (0, m - 1)
            folds.append((height, math.degrees(theta[k]), 0.5 if edge else 1.0))
    folds.sort(reverse=True)
    return {"count_blank": 4.0 * sum(f[2] for f in folds),
            "heights_mm": [f[0] for f in folds], "angles_deg": [f[1] for f in folds]}


def negative_s2_fraction(simulation: Simulation, ply: int, radius: float) -> float:
    """The area-unweighted fraction of the blank's cells (midpoint within `radius`, holding the
    ply's material: Sheet.present_cells) with S2 < 0 in ply `ply` (1 = top)."""
    problem = simulation.problem
    field = f"principal_stress_2_ply{ply}"
    cells = np.arange(problem.num_owned_cells, dtype=np.int32)
    middle = _compat.cell_midpoints(problem.mesh)[cells]
    cells = problem.sheet.present_cells(field, cells[np.hypot(middle[:, 0], middle[:, 1])
                                                     < radius])
    values = problem.field_expression(field).eval(cells).mean(axis=1)
    comm = problem.comm
    negative = comm.allreduce(int(np.count_nonzero(values < 0.0)))
    return negative / comm.allreduce(int(values.size))


def height_above_dome(simulation: Simulation, path: Path, title: str) -> float | None:
    """The wrinkle-height map of the last converged state: per cell, the highest of its contact
    nodes' gaps to the dome (the laminate's lower face above the dome's surface [mm]: 0 where
    it lies on the dome, a fold's height at its crest), drawn on the deformed top view
    (`path`, a PNG); returns its largest value on every rank, or None without a dome."""
    problem = simulation.problem
    contact = problem.contacts.by_name.get("dome") if problem.contacts else None
    if contact is None:
        return None
    problem.set_load_factor(problem.committed_load_factor)   # the tools where it converged
    contact.update()                        # the gaps at that state (not a failed iterate's)
    dofs = _compat.dofmap_array(contact.gap_k.function_space)[: problem.num_owned_cells]
    values = contact.gap_k.x.array[dofs].max(axis=1)
    plot_field_map(problem, values, "lower face above the dome [mm]", path, title)
    return problem.comm.allreduce(float(values.max(initial=-math.inf)), op=MPI.MAX)


def frame_and_pressure(raw: dict, lam: float) -> tuple[float, float]:
    """Diaphragm forming at load factor λ: the frame's travel [mm] (the ramped z displacement
    of the clamp on the rim) and the pressure difference [MPa] (the pressure load)."""
    frame = next(bc for bc in raw["bc"] if bc.get("tag") == "rim" and bc.get("ply") is None)
    load = next(load for load in raw["load"] if load["type"] == "pressure")
    travel = -amplitude(frame.get("ramp"), lam) * frame.get("displacement", {}).get("z", 0.0)
    return travel, -amplitude(load.get("ramp"), lam) * load["pressure"]


def reference_area(simulation: Simulation) -> float:
    """The mesh's reference area [mm²] (the quarter disc's polygon): times the pressure, the
    vertical resultant of a follower pressure on a sheet whose edges stay in their planes."""
    msh = simulation.problem.mesh
    owned = msh.topology.index_map(msh.topology.dim).size_local
    corners = msh.geometry.x[_compat.geometry_dofmap(msh)[:owned, :3]]     # straight triangles
    area = 0.5 * np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0],
                                         corners[:, 2] - corners[:, 0]), axis=1).sum()
    return msh.comm.allreduce(float(area), op=MPI.SUM)


def run_layup(raw: dict, layup: str, out: Path, short: bool = False,
              scene_path: Path | None = None, name: str | None = None,
              reference_radius: float | None = None) -> dict:
    """One lay-up to closure (rubber press) or to the full pressure (diaphragms); what the
    thesis measures on it (see the module docstring). `name`: the output folder;
    `reference_radius`: the circle [mm] the contour probe measures the contours against too
    (fig. 4.14: the one fitted on the QI laminate's contour)."""
    raw = layup_scene(raw, layup, short)
    contour = next(p for p in raw["probe"] if p["type"] == "contour")
    if reference_radius is not None:
        contour["reference_radius"] = reference_radius
    press = mould(raw)
    duration = raw["steps"]["duration"]
    travel = (Motion(press["direction"], press.get("stroke"), press.get("velocity"))
              if press else None)
    t0 = time.perf_counter()
    simulation = Simulation(load_scene(scene_path, raw=raw))
    folder = Path(out) / (name or f"layup_{layup}")
    failed = None
    try:
        summary = simulation.run(folder, quiet=True)
    except StepFailure as exc:           # a lay-up that does not close is a result, not a crash
        failed = {"layup": layup, "name": LAYUP_NAMES[layup], "closed": False,
                  "failed": str(exc), "load_factor": exc.load_factor,
                  "wall_s": time.perf_counter() - t0, "time_s": exc.load_factor * duration}
        if press:
            failed["stroke_mm"] = travel.displacement(exc.load_factor * duration)
        else:
            failed["frame_mm"], failed["pressure_MPa"] = frame_and_pressure(raw,
                                                                            exc.load_factor)
        # its converged steps are measured as a closed run's, under "measured" (the summary
        # the run finalised on giving up; the problem holds the last converged state)
        summary = simulation.summary
        if not any(s["converged"] for s in summary["steps"]):
            return failed
    wall = time.perf_counter() - t0
    steps = [s for s in summary["steps"] if s["converged"]]
    probes = [s["probes"] for s in steps]
    plies = laminate_plies(raw)
    radius = blank_radius(raw)
    s2 = {j: [p[f"s2_min_ply{k}"] for p in probes] for j, k in enumerate(plies, start=1)}
    # the element fibre stress (its assumed strain's, physics/materials/base.py) of every
    # laminate ply with probes, both families: the largest, and the top ply's median
    fibre_max = [max(p.get(f"fibre_stress{f}_max_ply{k}", -math.inf) for k in plies
                     for f in ("", "_2")) for p in probes]
    fibre_median = [max(p.get(f"fibre_stress{f}_median_ply{plies[0]}", -math.inf)
                        for f in ("", "_2")) for p in probes]
    name_of = contour["name"]
    measures = [{key: probes[-1][f"{name_of}_ply{k}_{key}"] for key in
                 ("radius_mm", "deviation_mm", "range_mm", "angle_of_max_deg",
                  "angle_of_min_deg")
                 + (("reference_deviation_mm",) if reference_radius is not None else ())}
                for k in plies]
    rims = [np.asarray(steps[-1]["profiles"][name_of][f"points_ply{k}"]) for k in plies]
    # a fold of the rim counts if it stands out by the laminate's thickness (rim_folds)
    laminate = simulation.problem.sheet.plies
    fold_height = math.fsum(laminate[k - 1].spec["thickness"] for k in plies)

    def folds_at(i: int) -> dict:
        """rim_folds of the top laminate ply's rim at converged step i."""
        rim = np.asarray(steps[i]["profiles"][name_of][f"points_ply{plies[0]}"])
        return rim_folds(rim, fold_height)
    iterations = [max(len(s["iterations"]) - 1, 0) for s in summary["steps"]]
    profile = steps[-1]["profiles"]["shear_135"]
    result = {
        "layup": layup, "name": LAYUP_NAMES[layup], "angles": layup_angles(layup),
        "process": "rubber press" if press else "diaphragms",
        "cells": summary["mesh"]["cells"], "dofs": summary["dofs"],
        "closed": bool(abs(steps[-1]["load_factor"] - 1.0) < 1e-12),
        "load_factor": [s["load_factor"] for s in steps],
        "s2_min_MPa": s2,
        "s2_min_overall_MPa": float(min(min(v) for v in s2.values())),
        "s2_negative_fraction": [negative_s2_fraction(simulation, k, radius) for k in plies],
        "fibre_stress_max_MPa": float(max(fibre_max)),
        "fibre_stress_max_MPa_per_step": fibre_max,
        "fibre_stress_median_MPa_per_step": fibre_median,
        "shear_min_deg": float(min(p[f"shear_min_ply{plies[0]}"] for p in probes)),
        "dome_penetration_max_mm": float(max(p["dome_penetration_mm"] for p in probes)),
        "contours": [rim.tolist() for rim in rims],
        "contour_deviation": measures,
        "rim_depth_mm": float(-rims[0][:, 2].mean()),     # how far the blank's rim sank
        "rim_slip_max_mm": rim_slip(simulation, plies, radius),
        "element_size_mm": float(simulation.mesh_data.element_size()),
        "contour_diagonal_asymmetry_mm": [diagonal_asymmetry(rim) for rim in rims],
        "fold_threshold_mm": fold_height,
        "height_above_dome_max_mm": height_above_dome(
            simulation, folder / "height_above_dome_map.png",
            f"{LAYUP_NAMES[layup]}: height above the dome, last converged step"),
        "rim_folds_end": folds_at(len(steps) - 1),
        "shear_s_mm": profile["s"],
        "shear_135_deg": [None if v is None or not math.isfinite(v) else v
                          for v in profile["values"]],
        "increments": len(steps), "attempts": len(summary["steps"]),
        "newton_iterations": iterations,
        "iterations_per_increment": sum(iterations) / max(len(iterations), 1),
        "wall_s": wall, "jit_s": float(summary["timing"].get("jit_s", 0.0)),
    }
    if press:
        stroke = mould_stroke(raw)
        distance = [stroke - travel.displacement(s["load_factor"] * duration) for s in steps]
        dynamic = [p["inertia_z_N"] + p.get("damping_z_N", 0.0) for p in probes]
        z = [p["mould_z_N"] + p["dome_z_N"] + f for p, f in zip(probes, dynamic, strict=True)]
        scale = max(max(abs(p["mould_z_N"]), abs(p["dome_z_N"])) for p in probes)
        # the converged steps nearest 10, 5 and 0 mm before closure (where fig. 4.17 looks)
        nearest = {d: int(np.argmin(np.abs(np.asarray(distance) - d))) for d in (10.0, 5.0, 0.0)}
        result.update({
            "stroke_mm": stroke - distance[-1], "distance_to_closure_mm": distance,
            "mould_force_z_N": [4.0 * p["mould_z_N"] for p in probes],     # the whole blank
            "z_balance_relative": float(max(abs(v) for v in z) / scale) if scale > 0 else 0.0,
            "mould_penetration_max_mm": float(max(p["mould_penetration_mm"] for p in probes)),
            # |d'Alembert + damping (if probed)| against the mould's force: quasi-static when
            # small (the blank starts from rest under a mould at 100 mm/s: large at first)
            "dynamic_share": [abs(f) / abs(p["mould_z_N"]) if p["mould_z_N"] else None
                              for p, f in zip(probes, dynamic, strict=True)],
            # the fibre stresses the thesis quotes (5 MPa CP to 50 MPa QI) where its figures
            # look (fig. 4.17: 10 and 5 mm before closure) and at closure
            "fibre_stress_before_closure": {
                f"{d:g}": {"distance_mm": distance[i], "max_MPa": fibre_max[i],
                           "median_MPa": fibre_median[i]} for d, i in nearest.items()},
            # the top ply's rim folds there too (the thesis' wrinkles start in the flange)
            "rim_folds_before_closure": {
                f"{d:g}": {"distance_mm": distance[i], **folds_at(i)}
                for d, i in nearest.items()}})
    else:
        frame, pressure = zip(*(frame_and_pressure(raw, s["load_factor"]) for s in steps),
                              strict=True)
        # the sheet's vertical balance: the supports' and the dome's forces on it carry the
        # pressure's resultant p·A less the d'Alembert and damping forces (quarter, N); the
        # supports: every node's reaction if the scene probes it (the frame's tag alone misses
        # the symmetry planes' share: docs/laminates.md), else the frame's
        area = reference_area(simulation)
        dynamic = [p["inertia_z_N"] + p.get("damping_z_N", 0.0) for p in probes]
        carried = [p.get("supports_z_N", p["frame_z_N"]) - p["dome_z_N"] - f
                   for p, f in zip(probes, dynamic, strict=True)]
        load = [q * area for q in pressure]
        end = load[-1]
        result.update({"frame_mm": list(frame), "pressure_MPa": list(pressure),
                       "dome_force_z_N": [4.0 * p["dome_z_N"] for p in probes],
                       "frame_force_z_N": [4.0 * p["frame_z_N"] for p in probes],
                       "pressure_resultant_z_N": [4.0 * v for v in load],
                       "dynamic_z_N": [4.0 * f for f in dynamic],
                       # |d'Alembert + damping| against the pressure's resultant at the end: a
                       # quasi-static state keeps it small (dynamic relaxation, dynamics.py)
                       "dynamic_share_end": abs(dynamic[-1]) / end if end > 0 else None,
                       "z_balance_relative": (max(abs(c - v) for c, v in zip(carried, load,
                                                                           strict=True)) / end
                                              if end > 0 else 0.0)})
    if failed is not None:          # where and why it stopped; what its converged steps show
        return {**failed, "measured": result}
    return result
