# ---
# jupyter:
#   jupytext:
#     text_representation:
#       format_name: percent
# ---

# %% [markdown]
# # Section 2.6.2: the McKibben actuator (figs. 2.10–2.12)
#
# A McKibben actuator is a rubber bladder inside a braided sleeve of two fibre families at
# ±θ0 to the axis, closed by rigid end caps. Pressurised, it widens and, for θ0 below the
# "magic" angle arccos(1/√3) = 54.74°, shortens: the braid turns towards the magic angle, where
# a pressurised cylinder of inextensible fibres is in equilibrium. The thesis simulates one of
# Klute's actuators (2000): L0 = 264.0 mm, r0 = 8.7 mm, wall 2.4 mm, θ0 = 17.69°, a
# Mooney–Rivlin bladder (C10 = 118.4 kPa, C01 = 105.7 kPa), fibres of 100 GPa, 2480 membrane
# triangles, 100 bar in 40 steps. It reports: the length is smallest at 21.5 bar and grows
# beyond it at a constant fibre angle near the magic angle (fig. 2.10); the force at 5 bar
# against the contraction λ = L/L0 lies below Gaylord's bound and near Klute's model (fig. 2.11);
# with the braid's polyester fibres (elasto-plastic, Nadai) they yield above 2.5 bar and the
# force drops (fig. 2.12); condition numbers near 1e7, and quadratic convergence.
#
# Scenes: `mckibben_free.toml` (free length, fig. 2.10), `mckibben_force.toml` (isobaric force
# test, fig. 2.11), `mckibben_plastic.toml` (plastic fibres, figs. 2.11, 2.12). Our choices,
# which the thesis does not give: the wall (2.4 mm) mixes bladder and braid by volume; the
# braid's volume comes from its data (24 g/m of polyester at 1340 kg/m³: 17.91 mm² per mm of
# actuator, 13.65 % of the wall), so each fibre family has ν = 0.06826 and the bladder 0.86348.
# These fractions put the fibre stress at 5 bar and λ = 1 at 142 MPa, the thesis' "between 140
# and 150 MPa". The caps keep their radius; a free cap is a rigid part (`rigid = true`)
# carrying the pressure on it, p·πr0², as a point force. The force test holds L0 while
# pressurising to 5 bar and then contracts to 0.8 L0 at constant pressure (`ramp` load curves).
#
# The mesh (fig. missing; our reconstruction): 2480 = 2 x 20 x 62 triangles, 20 around and 62
# rings along. With every other ring turned by half a division (`pattern = "helical"`), the
# triangles' edges run along helices at 17.79° to the axis, the braid's 17.69°: the mesh is
# aligned with both fibre families, chapter 3's first remedy for intra-ply shear locking, and
# we take it as the thesis' mesh. The same density with alternating diagonals (the eighths
# below) does not follow the fibres and locks near the caps.
#
# Two independent references: Gaylord's and Klute's closed forms, and a uniform thin braided
# tube with extensible (or plastic) fibres, `fibre_dolfinx.analytic.BraidedTube` (the middle of
# a long actuator, no end effects). A slice of the tube without caps is uniform, and the FE
# reproduces that model to the chord error of its polygon (below 0.1 % at 80 segments).
#
# What we find (printed, and written to mckibben.json; `--short` skips the finest meshes):
# * The length has a minimum and then grows at a nearly constant angle — with the braid's
#   fractions at 51.2 bar (L/L0 = 0.6170) on the aligned thesis mesh, 50.9 bar (0.6161) with
#   4 times its elements; the uniform tube (no caps) at 47.2 bar (0.6159). The alternating
#   mesh locks: 113, 73, 57 bar at 1, 4, 16 times the elements (0.6282, 0.6201, 0.6171), so
#   the aligned 2480 triangles (10 s) are as close as 16 times as many alternating ones. Not
#   the thesis' 21.5 bar: that needs ν_f = 0.0128 per family, a braid 5.3 times more
#   extensible than its data.
# * The angle between the families rises monotonically towards its inextensible limit: 2 x
#   54.74° = 109.47° on a cylinder (uniform tube: 109.17° at 100 bar), 108.97° on the aligned
#   mesh's 20-sided polyhedron of helical edges (108.61° at 100 bar, 108.77° at 200 bar;
#   109.03° at 100 bar with 40 sides, limit 109.35°).
# * Force at 5 bar (fig. 2.11), λ = 1 / 0.9 / 0.8: LTR on the aligned thesis mesh 2133 / 1089
#   / 566 N, SQTR_SRI (the locking-free element of chapter 3) on the alternating mesh 2147 /
#   1094 / 568 N, LTR on the alternating mesh 2143 / 908 / 243 N (locked), with 16 times the
#   elements 2176 / 1100 / 555 N; Klute 2219 / 1245 / 700 N, Gaylord 2219 / 1552 / 956 N. The
#   capped actuator lies below Gaylord's bound and also below Klute's model: the caps hold
#   the radius, the tube stays narrow near them and the middle contracts more than L/L0. A
#   slice without caps reproduces the analytic tube to 1e-3 (and Klute's curve to 0.4–0.5 %,
#   1.5 % at L0: the 100 GPa fibres stretch by 0.14 %), and its force tends to Gaylord's as
#   the bladder softens: 27 %, 3.1 %, 0.69 % below it for the bladder at 1, 1/10, 1/100 of
#   its stiffness.
# * The braid's polyester yields from 3.03 bar on the aligned mesh (2.99 with 4 times the
#   elements; the uniform tube 2.91, the braid alone 2.46; thesis: "exceeds 2.5 bar"); at
#   5 bar and L0, ε_p = 5.9 % mid-length, 2.1 % at the caps (fig. 2.12); the force at 5 bar
#   and L0 drops from 2133 to 1452 N.
# * Condition number κ₁ = 3.2e6 of the 2480-triangle tangent (thesis: about 1e7). Newton
#   converges quadratically with the default settings and no cut-back: the force tests take
#   4–6 iterations per step, ε_{k+1} ≤ C ε_k² with C ≤ 38 above round-off (κ₁·ε_machine); the
#   free run's first step (at 2.5 bar the actuator is already 16 % shorter) takes 16, the
#   ones beyond 35 bar 3. Full run: about 2 minutes on 2 ranks; `--short` about 35 s.
#
# Run: `python3 demos/mckibben.py [--out DIR] [--short]` (or under `mpirun -n 2`).

# %%
from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
from mpi4py import MPI
from scipy.optimize import brentq, minimize_scalar

from fibre_dolfinx import analytic
from fibre_dolfinx.analysis import condition_number
from fibre_dolfinx.demo import command_line, say
from fibre_dolfinx.output import pyplot, write_json
from fibre_dolfinx.runner import Simulation
from fibre_dolfinx.scene import load_scene, read_toml
from fibre_dolfinx.step_files import read_steps

HERE = Path(__file__).resolve().parent
SCENES = {name: HERE / f"mckibben_{name}.toml" for name in ("free", "force", "plastic")}
COMM = MPI.COMM_WORLD
MAGIC = analytic.magic_angle_deg()
BAR = 0.1                                    # MPa


# %% [markdown]
# ## Models: the full actuator, an eighth of it, and a uniform slice
#
# The actuator is symmetric about the planes x = 0 and y = 0 (the braid's two families mirror
# each other) and about its mid-length plane: an eighth of it, the 90° sector of half the
# length with u_y = 0 on the edge "y0", u_x = 0 on "x0" and u_z = 0 at mid-length ("end0"),
# gives the same answer as the whole tube on the same mesh density (the cap force and the
# reactions are quarters). A slice without caps (radially free ends) is the uniform tube.

# %%
def geometry(raw: dict) -> tuple[float, float]:
    params = raw["mesh"]["params"]
    return params["radius"], params["length"]


def eighth(raw: dict, n_around: int, n_along: int) -> dict:
    """The 90° sector of half the length (n_around x n_along divisions), with symmetry planes,
    on the alternating mesh (the helical mesh's sector ends in half triangles on the symmetry
    edges, which cost Newton halvings); n_around = n/4 and n_along = m/2 of the full tube's
    n x m give its mesh density."""
    raw = copy.deepcopy(raw)
    r0, L0 = geometry(raw)
    raw["mesh"]["params"].update(length=L0 / 2, n_around=n_around, n_along=n_along, sector=90,
                                 pattern="alternating")
    cap = raw["bc"][1]
    if "displacement" in cap:
        cap["displacement"] = {"z": cap["displacement"]["z"] / 2}
    raw["bc"] = [{"tag": "end0", "fix": ["z"]}, {"tag": "y0", "fix": ["y"]},
                 {"tag": "x0", "fix": ["x"]}, cap]
    for load in raw["load"]:
        if load["type"] == "point_force":
            load.update(at=[r0, 0.0, L0 / 2], force=[f / 4 for f in load["force"]])
    for probe in raw["probe"]:
        if "at" in probe:                      # the cap, or the middle of the tube
            probe["at"] = [r0, 0.0, L0 / 2 if probe["at"][2] > 0.75 * L0 else 0.0]
    return raw


def aligned_refined(raw: dict) -> dict:
    """The whole tube on the aligned (helical) mesh with 4 times the elements: twice the
    divisions around and along, so the edges keep their angle to the axis."""
    raw = copy.deepcopy(raw)
    params = raw["mesh"]["params"]
    params.update(n_around=2 * params["n_around"], n_along=2 * params["n_along"])
    return raw


def uniform_slice(raw: dict, n_around: int = 20, length: float = 4.0) -> dict:
    """A quarter of a short slice of the tube with radially free ends, one element long: end0
    is held axially, end1 follows the scene's contraction (scaled to the slice)."""
    raw = eighth(raw, n_around, 1)
    _, half = geometry(raw)
    raw["mesh"]["params"]["length"] = length
    cap = raw["bc"][3]
    cap.pop("fix")
    cap["displacement"] = {"z": cap["displacement"]["z"] * length / half}
    for probe in raw["probe"]:
        if "at" in probe:
            probe["at"][2] = length if probe["component"] == "z" else 0.0
    return raw


def braided_tube(scene: dict, bladder_scale: float = 1.0, fibre_stress=None):
    """The uniform-tube model with the scene's geometry, fractions and laws."""
    bladder, fibre = scene["material"][0], scene["material"][1]
    params = scene["mesh"]["params"]
    if fibre_stress is None:
        if fibre["law"] == "elastic_fibre":
            fibre_stress = analytic.elastic_fibre_stress(fibre["modulus"])
        else:
            h = fibre["hardening"]
            fibre_stress = analytic.nadai_fibre_stress(fibre["modulus"], h["sigma0"], h["C"],
                                                       h["eps0"], h["n"])
    return analytic.BraidedTube(
        params["radius"], params["length"], scene["kinematics"]["thickness"],
        fibre["helix"]["angle"], bladder_scale * bladder["C10"], bladder_scale * bladder["C01"],
        bladder["volume_fraction"], fibre["volume_fraction"], fibre_stress)


def run(raw: dict, out: Path, overrides: list[str] | None = None,
        fields: bool = False) -> tuple[dict, dict, Simulation]:
    """Validate and run a scene dict (paths relative to demos/), writing the fields of every
    step if asked (the demo draws its own figures); (summary, scene, simulation)."""
    outputs = ["output.plots=false", f"output.fields={str(fields).lower()}", "output.every=1"]
    scene = load_scene(SCENES["free"], [*(overrides or []), *outputs], raw=raw)
    simulation = Simulation(scene, COMM)
    summary = simulation.run(out, quiet=True)
    return summary, scene, simulation


def converged(summary: dict) -> list[dict]:
    return [s for s in summary["steps"] if s["converged"]]


def iterations(summary: dict) -> dict:
    """Newton iterations per converged step and the number of failed (cut-back) attempts."""
    return {"per_step": [len(s["iterations"]) - 1 for s in converged(summary)],
            "failed_attempts": len(summary["steps"]) - len(converged(summary))}


def quadratic_constants(summary: dict) -> list[float]:
    """C = ε_{k+1}/ε_k² (ε = ε_d) of the last pair of iterations of each step with ε_k < 1e-2
    and ε_{k+1} > 1e-8: a bounded C is quadratic convergence, C measuring how far from the
    solution it sets in (~ 1/C). Below 1e-8 lies round-off: κ₁ ≈ 3e6 (condition_number) puts
    the floor of ε_d near κ₁·ε_machine ≈ 1e-9."""
    constants = []
    for step in converged(summary):
        eps = [r["eps_d"] for r in step["iterations"] if r["iteration"] > 0]
        pairs = [(a, b) for a, b in zip(eps[:-1], eps[1:], strict=True) if a < 1e-2 and b > 1e-8]
        if pairs:
            constants.append(pairs[-1][1] / pairs[-1][0] ** 2)
    return constants


# %% [markdown]
# ## Fig. 2.10: free pressurisation, the length minimum and the fibre angle
#
# The thesis' steps of 2.5 bar, continued to 200 bar (the thesis' 40 steps to 100 bar are the
# first half) so that the length minimum of the thesis' mesh lies inside the run.

# %%
def minimum(x: list[float], y: list[float]) -> dict:
    """The smallest y: the parabola through the sampled minimum and its neighbours."""
    k = int(np.argmin(y))
    if 0 < k < len(y) - 1:
        a, b, c = np.polyfit(x[k - 1:k + 2], y[k - 1:k + 2], 2)
        return {"at": -b / (2 * a), "value": c - b * b / (4 * a), "interior": True}
    return {"at": x[k], "value": y[k], "interior": False}


def helical_mesh_limit_angle_deg(raw: dict) -> float:
    """The angle [deg] between the two helical edges of a triangle of the helical mesh in the
    inextensible limit. Rings of radius r, N nodes, every other one turned by α = π/N, a
    spacing h: an edge has the length ℓ² = c² + h², c = 2r sin(α/2), and the volume ∝ r²h is
    largest at fixed ℓ where c/h = √2, the magic angle for the edges (as on the cylinder).
    The two edges of a triangle meet at the apex from base nodes 2α apart, so their angle is
    not the cylinder's 2 x 54.74° but falls short by O(α²): 108.97° for N = 20."""
    alpha = math.pi / raw["mesh"]["params"]["n_around"]
    r = math.sqrt(2.0) / (2.0 * math.sin(alpha / 2))          # h = 1
    apex = np.array([r * math.cos(alpha), r * math.sin(alpha), 1.0])
    e1, e2 = apex - [r, 0.0, 0.0], apex - [r * math.cos(2 * alpha), r * math.sin(2 * alpha), 0.0]
    return math.degrees(math.acos(e1 @ e2 / np.linalg.norm(e1) / np.linalg.norm(e2)))


def free_pressurisation(raw: dict, out: Path, pressure_bar: float, count: int,
                        mesh: tuple[int, int] | None, fields: bool = False) -> dict:
    """A free-length run to `pressure_bar` in `count` steps: the full tube (mesh None) or an
    eighth with mesh = (n_around, n_along); on the helical mesh with the inextensible limit of
    the angle between its edges."""
    r0, L0 = geometry(raw)
    scale = 1.0 if mesh is None else 2.0
    model = raw if mesh is None else eighth(raw, *mesh)
    cap_force = pressure_bar * BAR * math.pi * r0 ** 2 / (1 if mesh is None else 4)
    overrides = [f"load.0.pressure={pressure_bar * BAR}",
                 f"load.1.force=[0.0, 0.0, {cap_force!r}]", f"steps.count={count}"]
    summary, _, _ = run(model, out, overrides, fields)
    rows = [(s["load_factor"], s["probes"]) for s in converged(summary)]
    curve = {"pressure_bar": [lam * pressure_bar for lam, _ in rows],
             "length_ratio": [1.0 + scale * p["cap_displacement_mm"] / L0 for _, p in rows],
             "mid_radius_mm": [r0 + p["mid_radial_displacement_mm"] for _, p in rows],
             "fibre_angle_max_deg": [p["fibre_angle_max_deg"] for _, p in rows],
             "iterations": iterations(summary), "time_s": summary["timing"]["total_s"],
             "triangles": summary["mesh"]["cells"], "out": str(out)}
    curve["length_minimum"] = minimum(curve["pressure_bar"], curve["length_ratio"])
    curve["quadratic_constants"] = quadratic_constants(summary)
    if model["mesh"]["params"].get("pattern") == "helical":
        curve["helix_limit_angle_deg"] = helical_mesh_limit_angle_deg(model)
    return curve


def length_minimum_bar(tube: analytic.BraidedTube) -> float:
    """The pressure [bar] at which the free uniform tube is shortest."""
    result = minimize_scalar(lambda p: tube.state(p)["axial_stretch"], bounds=(0.05, 15.0),
                             method="bounded", options={"xatol": 1e-7})
    return result.x / BAR


def fibre_fraction_for_minimum(scene: dict, pressure_bar: float) -> float:
    """The fibre volume fraction per family (the bladder taking the rest) at which the free
    uniform tube is shortest at `pressure_bar`."""
    def excess(nu_f: float) -> float:
        tube = braided_tube(scene)
        tube.nu_f, tube.nu_b = nu_f, 1.0 - 2.0 * nu_f
        return length_minimum_bar(tube) - pressure_bar
    return brentq(excess, 0.005, 0.3, xtol=1e-9)


def analytic_free_curve(scene: dict, pressures_bar: np.ndarray) -> dict:
    tube = braided_tube(scene)
    states = [tube.state(p * BAR) for p in pressures_bar]
    curve = {"pressure_bar": pressures_bar.tolist(),
             "length_ratio": [s["axial_stretch"] for s in states],
             "radius_mm": [s["radius"] for s in states],
             "fibre_angle_between_families_deg": [2 * s["fibre_angle_deg"] for s in states]}
    curve["length_minimum"] = minimum(curve["pressure_bar"], curve["length_ratio"])
    return curve


# %% [markdown]
# ## Fig. 2.11: the isobaric force test
#
# The cap reaction R (end1, z) minus the pressure on the cap is the actuator force. λ comes from
# the cap displacement probe, p from the pressure probe; the steps after the load factor 0.5
# are the contraction at 5 bar.

# %%
def force_curve(summary: dict, raw: dict, quarter: bool, slice_segments: int = 0) -> dict:
    """Per converged step: p [MPa], λ, the middle's radius, the wall force R (quarter: an
    eighth or a slice, whose reactions are quarters) and the actuator force F = R − p·A [N]:
    A = πr0², the cap's, with caps; for a slice, whose ends widen with the tube, the current
    cross-section, the polygon of `slice_segments` chords at the nodes' radius."""
    r0, L0 = geometry(raw)
    length = raw["mesh"]["params"]["length"] if slice_segments else L0 / (2 if quarter else 1)
    rows = [s["probes"] for s in converged(summary)]
    curve = {"pressure_MPa": [p["pressure_MPa"] for p in rows],
             "lambda": [1.0 + p["cap_displacement_mm"] / length for p in rows],
             "wall_force_N": [(4.0 if quarter else 1.0) * p["cap_reaction_N"] for p in rows],
             "mid_radius_mm": [r0 + p["mid_radial_displacement_mm"] for p in rows],
             "iterations": iterations(summary), "time_s": summary["timing"]["total_s"]}
    if slice_segments:
        n = slice_segments
        area = [0.5 * n * r * r * math.sin(2 * math.pi / n) for r in curve["mid_radius_mm"]]
    else:
        area = [math.pi * r0 ** 2] * len(rows)
    curve["force_N"] = [R - p * a for R, p, a in zip(curve["wall_force_N"],
                                                     curve["pressure_MPa"], area, strict=True)]
    for key in ("plastic_strain_max", "fibre_stress_max_MPa"):
        if key in rows[0]:
            curve[key] = [p[key] for p in rows]
    curve["quadratic_constants"] = quadratic_constants(summary)
    return curve


def isobaric(curve: dict) -> dict:
    """The part of a force curve at the full pressure (the contraction phase)."""
    p = max(curve["pressure_MPa"])
    keep = [i for i, q in enumerate(curve["pressure_MPa"]) if abs(q - p) < 1e-12]
    return {key: [curve[key][i] for i in keep] for key in ("lambda", "force_N",
                                                          "wall_force_N", "mid_radius_mm")}


def uniform_reference(scene: dict, curve: dict, plastic: bool) -> dict:
    """The uniform tube at every (p, λ) of a slice run: elastic, or for the plastic braid the
    monotonic loading at L0 and then elastic unloading about ℓ* of the 5 bar state."""
    tube = braided_tube(scene)
    rows, unloading = [], None
    for p, lam in zip(curve["pressure_MPa"], curve["lambda"], strict=True):
        if plastic and lam < 1.0 - 1e-12:
            if unloading is None:
                fibre, h = scene["material"][1], scene["material"][1]["hardening"]
                loaded = tube.state(p, 1.0)
                ell_star_sq = analytic.nadai_stress_free_length(
                    fibre["modulus"], h["sigma0"], h["C"], h["eps0"], h["n"],
                    loaded["fibre_stretch"])
                unloading = braided_tube(scene, fibre_stress=analytic.elastoplastic_fibre_stress(
                    fibre["modulus"], ell_star_sq))
                yield_stress = h["sigma0"] + h["C"] * (h["eps0"] + 0.5 * (ell_star_sq - 1)) \
                    ** h["n"]
            state = unloading.state(p, lam)
            if state["fibre_stress"] > yield_stress:
                raise ValueError("the braid yields again while contracting: the reference "
                                 "assumes elastic unloading")
        else:
            state = tube.state(p, lam)
        rows.append(state)
    return {"wall_force_N": [s["wall_force"] for s in rows],
            "force_N": [s["force"] for s in rows], "radius_mm": [s["radius"] for s in rows]}


def yield_onset(curve: dict, yield_stress: float) -> dict:
    """The pressure [bar] of the first plastic strain: between the last elastic step and the
    first plastic one, where the largest fibre stress meets σ_y(0) (linear interpolation)."""
    ep, stress, p = (curve["plastic_strain_max"], curve["fibre_stress_max_MPa"],
                     curve["pressure_MPa"])
    k = next(i for i, e in enumerate(ep) if e > 0.0)
    s0, s1 = (stress[k - 1], stress[k]) if k > 0 else (0.0, stress[0])
    p0, p1 = (p[k - 1], p[k]) if k > 0 else (0.0, p[0])
    onset = p0 + (yield_stress - s0) / (s1 - s0) * (p1 - p0)
    return {"pressure_bar": onset / BAR, "last_elastic_bar": p0 / BAR,
            "first_plastic_bar": p1 / BAR}


# %% [markdown]
# ## Plots: fields on the deformed tube, read back from the XDMF/HDF5 files
#
# The runs write every step's displacement and cell fields; a figure picks the step it needs.

# %%
def snapshot(out: Path, field: str, load_factor: float | None):
    """Deformed triangles (n, 3, 3) and the cell values of `field` at the written step nearest
    to `load_factor`; for None the undeformed tube and the field's first written values (rank
    0; None elsewhere)."""
    if COMM.rank != 0:
        return None
    displacements = read_steps(out / "displacement.xdmf")      # one file per written step
    fields = {s["time"]: s for s in read_steps(out / "fields.xdmf")}
    step = displacements[0] if load_factor is None else min(
        displacements, key=lambda s: abs(s["time"] - load_factor))
    X, cells = step["geometry"], step["topology"]
    x = X if load_factor is None else X + step["fields"]["displacement"]
    values = fields[step["time"]]["fields"][field][:, 0]
    return x[cells], values


def draw_tubes(panels: list[tuple[str, tuple]], label: str, path: Path, title: str) -> None:
    """Side views of tubes (axis horizontal, the half facing the viewer painted back to front),
    coloured by a cell field on one colour scale, on one length scale."""
    if COMM.rank != 0:
        return
    from matplotlib.collections import PolyCollection

    plt = pyplot()
    values = np.concatenate([v for _, (_, v) in panels])
    norm = plt.Normalize(values.min(), values.max())
    z_max = max(t[..., 2].max() for _, (t, _) in panels)
    fig, axes = plt.subplots(len(panels), 1, figsize=(10, 1.9 * len(panels) + 0.8),
                             squeeze=False)
    for ax, (name, (triangles, vals)) in zip(axes[:, 0], panels, strict=True):
        centre_y = triangles[..., 1].mean(axis=1)
        front = np.flatnonzero(centre_y >= 0.0)
        front = front[np.argsort(centre_y[front])]          # far side first
        polygons = triangles[front][..., [2, 0]]             # (z, x): axis horizontal
        ax.add_collection(PolyCollection(polygons, array=vals[front], cmap="viridis",
                                         norm=norm, edgecolors="k", linewidths=0.1))
        ax.set_xlim(-5, z_max + 5)
        ax.set_ylim(-30, 30)
        ax.set_aspect("equal")
        ax.set_title(name, fontsize=9)
        ax.set_ylabel("x [mm]")
    axes[-1, 0].set_xlabel("z [mm]")
    fig.colorbar(plt.cm.ScalarMappable(norm=norm, cmap="viridis"), ax=axes[:, 0].tolist(),
                 label=label, shrink=0.9)
    fig.suptitle(title, fontsize=10)
    fig.savefig(path, dpi=130)
    plt.close(fig)


def plot_free(aligned: list[dict], studies: list[dict], exact: dict, path: Path) -> None:
    if COMM.rank != 0:
        return
    plt = pyplot()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    for curve, name in [(c, f"FE, aligned, {c['triangles']} triangles") for c in aligned] + [
            (c, f"FE, alternating, eighth {c['mesh'][0]}x{c['mesh'][1]} "
                f"({c['triangles'] * 8} triangles)") for c in studies]:
        ax1.plot(curve["pressure_bar"], curve["length_ratio"], ".-", label=name)
        ax2.plot(curve["pressure_bar"], curve["fibre_angle_max_deg"], ".-", label=name)
    ax1.plot(exact["pressure_bar"], exact["length_ratio"], "k--", label="uniform tube (analytic)")
    ax2.plot(exact["pressure_bar"], exact["fibre_angle_between_families_deg"], "k--",
             label="uniform tube (analytic)")
    ax2.axhline(2 * MAGIC, color="r", lw=0.8, label="2 x magic angle")
    ax2.axhline(aligned[0]["helix_limit_angle_deg"], color="r", lw=0.8, ls=":",
                label="its limit on the aligned thesis mesh's polyhedron")
    ax1.axvline(21.5, color="grey", lw=0.8, ls=":", label="thesis: minimum at 21.5 bar")
    ax1.set_ylim(0.6, 0.7)
    ax2.set_ylim(95, 112)
    for ax, ylabel in ((ax1, "L / L0"), (ax2, "angle between the families [deg]")):
        ax.set_xlabel("pressure [bar]")
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle("McKibben actuator, free length (fig. 2.10)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def plot_force(curves: dict, path: Path) -> None:
    if COMM.rank != 0:
        return
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.8, 4.8))
    lam = np.linspace(0.7, 1.0, 61)
    ax.plot(lam, analytic.gaylord_force(0.5, 8.7, 17.69, lam), "k-", label="Gaylord (bound)")
    ax.plot(curves["klute"]["lambda"], curves["klute"]["force_N"], "k--",
            label="Klute (membrane bladder)")
    for name, style in (("LTR, aligned thesis mesh", "o-"), ("LTR, alternating mesh", "<-"),
                        ("SQTR_SRI, alternating mesh", "s-"),
                        ("LTR, alternating, 16x the elements", "^-"),
                        ("uniform slice (no caps)", "x"),
                        ("plastic fibres, LTR, aligned thesis mesh", "v-"),
                        ("plastic fibres, SQTR_SRI, alternating mesh", "D-")):
        if name in curves:
            c = curves[name]
            ax.plot(c["lambda"], c["force_N"], style, ms=3, label=f"FE {name}")
    ax.set_xlabel("contraction ratio L / L0")
    ax.set_ylabel("actuator force at 5 bar [N]")
    ax.set_xlim(0.78, 1.005)
    ax.set_ylim(0, 2400)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title("McKibben actuator force at 5 bar (fig. 2.11)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def ring_profile(snap, reference) -> dict | None:
    """A cell field against the axial position: its mean over each band of elements between
    two rings of nodes (its triangles' centroids lie at two levels), at the band's deformed
    position (rank 0)."""
    if snap is None:
        return None
    (triangles, values), (undeformed, _) = snap, reference
    levels, level_of = np.unique(np.round(undeformed[..., 2].mean(axis=1), 6),
                                 return_inverse=True)
    row = level_of // 2                              # two centroid levels per band
    z = triangles[..., 2].mean(axis=1)
    z = z - z.min()
    rows = range(row.max() + 1)
    return {"z_mm": [float(z[row == r].mean()) for r in rows],
            "values": [float(values[row == r].mean()) for r in rows]}


def plot_profile(profile: dict, path: Path) -> None:
    if COMM.rank != 0:
        return
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    ax.plot(profile["z_mm"], profile["values"], ".-")
    ax.set_xlabel("axial position in the deformed actuator [mm]")
    ax.set_ylabel("plastic fibre strain, ring mean")
    ax.grid(True, alpha=0.3)
    ax.set_title("Plastic fibre strain at 5 bar, L = L0 (fig. 2.12)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


# %%
def main(out: Path, short: bool = False) -> dict:
    out = Path(out)
    raws = {name: read_toml(path) for name, path in SCENES.items()}
    r0, L0 = geometry(raws["free"])
    results: dict = {"short": short}

    # %% [markdown]
    # ### Free pressurisation (fig. 2.10)
    # The thesis' mesh (the scenes' helical pattern, aligned with the braid) and, to show the
    # locking it avoids, eighths of the alternating mesh at the same density and refined.
    # %%
    free = free_pressurisation(raws["free"], out / "free", 200.0, 80, None, True)
    aligned = [free]
    if not short:                # the aligned mesh with 4 times the elements
        aligned.append(free_pressurisation(aligned_refined(raws["free"]),
                                           out / "free_aligned_40x124", 200.0, 80, None))
    # the alternating mesh at the thesis' density and at 4 and 16 times its elements
    meshes = [(5, 31), (10, 62)] + ([] if short else [(20, 124)])
    studies = [free_pressurisation(raws["free"], out / f"free_{m}x{n}", 200.0, 80, (m, n))
               for m, n in meshes]
    for curve, mesh in zip(studies, meshes, strict=True):
        curve["mesh"] = mesh
    exact = analytic_free_curve(load_scene(SCENES["free"]), np.linspace(1.0, 200.0, 200))
    results["free"], results["free_mesh_study"], results["free_analytic"] = free, studies, exact
    results["free_aligned_study"] = aligned[1:]
    for curve, name in [(c, "aligned, full tube") for c in aligned] + [
            (c, f"alternating eighth {c['mesh']}") for c in studies]:
        m = curve["length_minimum"]
        k100 = int(np.argmin(np.abs(np.array(curve["pressure_bar"]) - 100.0)))
        say(f"free, {name:26s} ({curve['triangles']} triangles): length minimum L/L0 = "
            f"{m['value']:.4f} at {m['at']:.1f} bar; fibre angle at 100 bar "
            f"{curve['fibre_angle_max_deg'][k100]:.2f} deg, at 200 bar "
            f"{curve['fibre_angle_max_deg'][-1]:.2f}; {curve['time_s']:.1f} s")
    free_scene = load_scene(SCENES["free"])
    exact["length_minimum"]["at"] = length_minimum_bar(braided_tube(free_scene))
    nu_braid = free_scene["material"][1]["volume_fraction"]
    nu_thesis = fibre_fraction_for_minimum(free_scene, 21.5)
    exact["fibre_fraction_for_21.5_bar"] = nu_thesis
    m = exact["length_minimum"]
    say(f"uniform tube (analytic): length minimum L/L0 = {m['value']:.4f} at {m['at']:.1f} bar;"
        f" angle at 100 bar {exact['fibre_angle_between_families_deg'][99]:.2f} deg "
        f"(2 x magic angle {2 * MAGIC:.2f}); thesis: minimum at 21.5 bar, which needs a fibre "
        f"fraction of {nu_thesis:.4f} per family, {nu_thesis / nu_braid:.2f} x the braid's")
    for curve in aligned:
        say(f"the aligned mesh's polyhedron of inextensible helical edges, {curve['triangles']} "
            f"triangles: angle {curve['helix_limit_angle_deg']:.2f} deg (the cylinder's "
            f"{2 * MAGIC:.2f})")
    plot_free(aligned, studies, exact, out / "fig_2_10_length_angle.png")
    ambient = snapshot(out / "free", "fibre_angle", None)
    angle0 = 2.0 * raws["free"]["material"][1]["helix"]["angle"]
    p_min = free["length_minimum"]["at"]
    panels = [("ambient pressure", None if ambient is None else
               (ambient[0], np.full(len(ambient[1]), angle0))),
              (f"{p_min:.0f} bar: the length minimum on this mesh",
               snapshot(out / "free", "fibre_angle", p_min / 200.0))]
    draw_tubes(panels, "angle between the fibre families [deg]", out / "fig_2_10.png",
               "McKibben actuator: the fibre angle (fig. 2.10)")

    # %% [markdown]
    # ### The uniform slice against the analytic tube, and the bladder-stiffness limit
    # A slice without caps: the FE has the uniform state, so it must reproduce BraidedTube to
    # the chord error of its 80-gon (area 1 − sin(2π/n)/(2π/n) = 1.0e-3). As the bladder's
    # C10, C01 go to zero its force tends to Gaylord's.
    # %%
    force_scene = load_scene(SCENES["force"])
    slice_raw = uniform_slice(raws["force"])
    slices = {}
    for scale in (1.0, 0.1, 0.01):
        overrides = [f"material.0.C10={0.1184 * scale!r}", f"material.0.C01={0.1057 * scale!r}"]
        summary, scene, _ = run(slice_raw, out / f"slice_{scale}", overrides)
        curve = force_curve(summary, slice_raw, quarter=True, slice_segments=80)
        reference = uniform_reference(scene, curve, plastic=False)
        curve["analytic_wall_force_N"] = reference["wall_force_N"]
        curve["analytic_force_N"] = reference["force_N"]
        curve["analytic_radius_mm"] = reference["radius_mm"]
        curve["gaylord_N"] = [float(analytic.gaylord_force(p, r0, 17.69, lam)) for p, lam in
                              zip(curve["pressure_MPa"], curve["lambda"], strict=True)]
        slices[scale] = curve
        error = max(abs(a / b - 1.0) for a, b in zip(curve["wall_force_N"],
                                                      reference["wall_force_N"], strict=True))
        iso = isobaric(curve)
        gap = [(g - f) / g for g, f, lam, p in zip(curve["gaylord_N"], curve["force_N"],
                                                   curve["lambda"], curve["pressure_MPa"],
                                                   strict=True) if p == 0.5 and lam < 0.99]
        say(f"uniform slice, bladder x {scale}: wall force = analytic to {error:.1e}; "
            f"F(lambda = {iso['lambda'][-1]:.2f}) = {iso['force_N'][-1]:.1f} N, Gaylord "
            f"{curve['gaylord_N'][-1]:.1f} N (below it by {max(gap):.2%} at most)")
    results["uniform_slice"] = {str(k): v for k, v in slices.items()}

    # %% [markdown]
    # ### The force test with caps (fig. 2.11)
    # %%
    runs = {}                                    # name → the whole force curve of a run
    summary, _, simulation = run(raws["force"], out / "force")
    runs["LTR, aligned thesis mesh"] = force_curve(summary, raws["force"], quarter=False)
    kappa = condition_number(simulation.problem)
    say(f"condition number (1-norm estimate) of the tangent at 5 bar, L = 0.8 L0, "
        f"{summary['mesh']['cells']} triangles: {kappa:.2e}")
    results["condition_number"] = kappa
    # chapter 3's remedies for the locking of the alternating mesh: the aligned mesh above,
    # the semi-quadratic element with one-point fibres, refinement
    element_meshes = {"LTR, alternating mesh": ((5, 31), []),
                      "SQTR_SRI, alternating mesh": ((5, 31), ["element.type=SQTR_SRI"])}
    if not short:
        element_meshes["LTR, alternating, 16x the elements"] = ((20, 124), [])
    for name, (mesh, overrides) in element_meshes.items():
        summary, _, _ = run(eighth(raws["force"], *mesh), out / name.replace(", ", "_"),
                            overrides)
        runs[name] = force_curve(summary, raws["force"], quarter=True)
    curves = {name: isobaric(c) for name, c in runs.items()}
    curves["uniform slice (no caps)"] = isobaric(slices[1.0])
    lam = np.array(curves["LTR, aligned thesis mesh"]["lambda"])
    bladder_thickness = 2.4 * force_scene["material"][0]["volume_fraction"]
    curves["klute"] = {"lambda": lam.tolist(), "force_N": analytic.mckibben_membrane_force(
        0.5, r0, 17.69, L0, bladder_thickness, 0.1184, 0.1057, lam).tolist()}
    curves["gaylord"] = {"lambda": lam.tolist(),
                         "force_N": analytic.gaylord_force(0.5, r0, 17.69, lam).tolist()}
    for name in (*runs, "uniform slice (no caps)", "klute", "gaylord"):
        if name in curves:
            at = dict(zip(np.round(curves[name]["lambda"], 3), curves[name]["force_N"],
                          strict=True))
            say(f"force at 5 bar, {name:34s}: " + ", ".join(
                f"lambda {x:.1f}: {at[x]:7.1f} N" for x in (1.0, 0.9, 0.8)))

    # %% [markdown]
    # ### Plastic polyester fibres (figs. 2.11, 2.12)
    # The yield onset, the plastic strain along the actuator at 5 bar and L0, the force drop;
    # the uniform slice against the analytic tube (monotonic loading, then elastic unloading).
    # %%
    plastic_raw = copy.deepcopy(raws["plastic"])
    plastic_raw["probe"].append({"name": "fibre_stress_max_MPa", "type": "field_max",
                                 "field": "fibre_stress_1"})
    summary, plastic_scene, _ = run(plastic_raw, out / "plastic", fields=True)
    plastic = runs["plastic fibres, LTR, aligned thesis mesh"] = force_curve(
        summary, plastic_raw, quarter=False)
    curves["plastic fibres, LTR, aligned thesis mesh"] = isobaric(plastic)
    h = plastic_scene["material"][1]["hardening"]
    sigma_y0 = h["sigma0"] + h["C"] * h["eps0"] ** h["n"]
    summary, scene, _ = run(uniform_slice(plastic_raw), out / "plastic_slice")
    plastic_slice = force_curve(summary, uniform_slice(plastic_raw), True, slice_segments=80)
    reference = uniform_reference(scene, plastic_slice, plastic=True)
    plastic_slice["analytic_wall_force_N"] = reference["wall_force_N"]
    plastic_slice["analytic_radius_mm"] = reference["radius_mm"]
    summary, _, _ = run(eighth(plastic_raw, 5, 31), out / "plastic_SQTR_SRI",
                        ["element.type=SQTR_SRI"])
    runs["plastic fibres, SQTR_SRI, alternating mesh"] = force_curve(summary, plastic_raw, True)
    curves["plastic fibres, SQTR_SRI, alternating mesh"] = isobaric(
        runs["plastic fibres, SQTR_SRI, alternating mesh"])
    tube = braided_tube(plastic_scene)
    analytic_onset = brentq(lambda p: tube.state(p, 1.0)["fibre_stress"] - sigma_y0, 0.1, 0.5)
    onset = yield_onset(plastic, sigma_y0)
    if not short:                # the aligned mesh with 4 times the elements
        fine = aligned_refined(plastic_raw)
        summary, _, _ = run(fine, out / "plastic_aligned_40x124")
        results["plastic_yield_onset_aligned_40x124"] = yield_onset(
            force_curve(summary, fine, quarter=False), sigma_y0)
        say(f"plastic fibres, aligned mesh with 4 times the elements: yield onset "
            f"{results['plastic_yield_onset_aligned_40x124']['pressure_bar']:.2f} bar")
    drop = {model: {"elastic_N": curves[model]["force_N"],
                    "plastic_N": curves[f"plastic fibres, {model}"]["force_N"],
                    "lambda": curves[model]["lambda"]}
            for model in ("LTR, aligned thesis mesh", "SQTR_SRI, alternating mesh")}
    aligned = drop["LTR, aligned thesis mesh"]
    elastic_5bar, plastic_5bar = aligned["elastic_N"][0], aligned["plastic_N"][0]
    k5 = plastic["pressure_MPa"].index(0.5)
    results["plastic"] = {
        "yield_onset": onset, "yield_onset_uniform_slice": yield_onset(plastic_slice, sigma_y0),
        "yield_onset_analytic_bar": analytic_onset / BAR, "initial_yield_stress_MPa": sigma_y0,
        "force_5bar_N": plastic_5bar, "elastic_force_5bar_N": elastic_5bar, "drop": drop,
        "plastic_strain_max_5bar": plastic["plastic_strain_max"][k5],
        "fibre_stress_5bar_elastic_analytic_MPa": braided_tube(force_scene).state(0.5, 1.0)[
            "fibre_stress"], "capped": plastic, "uniform_slice": plastic_slice}
    say(f"plastic fibres: yield onset {onset['pressure_bar']:.2f} bar with caps (uniform "
        f"slice {results['plastic']['yield_onset_uniform_slice']['pressure_bar']:.2f}, "
        f"analytic tube {analytic_onset / BAR:.2f}; thesis: 2.5 bar); eps_p = "
        f"{plastic['plastic_strain_max'][k5]:.4f} at 5 bar; force at 5 bar and L0 "
        f"{plastic_5bar:.1f} N against {elastic_5bar:.1f} N with elastic fibres")
    profile_snap = snapshot(out / "plastic", "plastic_strain_1", 0.5)
    profile = COMM.bcast(ring_profile(profile_snap, snapshot(
        out / "plastic", "plastic_strain_1", None)), root=0)
    results["plastic"]["profile_5bar"] = profile
    plot_profile(profile, out / "fig_2_12_profile.png")
    draw_tubes([("5 bar, L = L0", profile_snap)], "plastic fibre strain", out / "fig_2_12.png",
               "McKibben actuator, plastic polyester braid (fig. 2.12)")
    results["force"] = curves
    results["force_runs"] = runs
    plot_force(curves, out / "fig_2_11.png")

    # %% [markdown]
    # ### Convergence (section 2.6.2: "robust and quadratic")
    # %%
    thesis_runs = {"free": free, "force": runs["LTR, aligned thesis mesh"], "plastic": plastic}
    results["convergence"] = {name: {"iterations": c["iterations"],
                                     "quadratic_constants": c["quadratic_constants"]}
                              for name, c in thesis_runs.items()}
    for name, c in thesis_runs.items():
        q = c["quadratic_constants"]
        say(f"{name:22s}: iterations per step {c['iterations']['per_step']}, "
            f"{c['iterations']['failed_attempts']} failed attempts; eps_d(k+1)/eps_d(k)^2 "
            f"= {min(q):.1e} .. {max(q):.1e}" if q else "")
    write_json(out / "mckibben.json", results, COMM)
    return results


if __name__ == "__main__":
    command_line(main, "Section 2.6.2, the McKibben actuator", Path("results") / "mckibben")
