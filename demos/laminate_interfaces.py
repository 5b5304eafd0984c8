# ---
# jupyter:
#   jupytext:
#     text_representation:
#       format_name: percent
# ---

# %% [markdown]
# # The multi-layer element (chapter 4): ply pull-out, trellis lay-ups, stacked plies
#
# The interfaces of fibre_dolfinx/laminate/, each against a closed form or an independent run
# (the re-map and the semi-quadratic top ply: demos/laminate_remap.py):
#
# 1. **Ply pull-out (section 4.3.2, fig. 4.11)**: the middle ply of three pulled between two
#    held plies, at constant velocities and at a velocity that steps through four decades; the
#    pull force against 2·A·τ(v), τ = η(γ̇)·γ̇, γ̇ = v/h (eq. 4.4, 4.5, 4.11, table 4.2), and the
#    film's viscosity η(γ̇) as fig. 4.11 plots it.
# 2. **Trellis frame, lay-ups A–D (table 4.4)**: four plies of table 4.1 in a 100 mm frame;
#    the frame clamps the plies whose fibres run along its arms (all of the cross-ply A, the
#    outer 0/90 plies of B–D). A against four times the single ply's analytic response
#    (demos/trellis_frame_cross.py); B–D resist through the film.
# 3. **Stacked plies**: the same two-ply trellis problem with every ply a membrane of its own
#    held to its neighbour by a normal penalty (`[laminate] stacked = true`), against the
#    multi-layer element: the answers and the time.
#
# `--short` (the test suite's run, tests/test_laminate.py) keeps every study on the test meshes
# and step counts. Measured (full run, 2 ranks on a shared, loaded 2-core machine, with the
# re-map studies): 12 minutes.

# %%
from __future__ import annotations

import copy
import importlib.util
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fibre_dolfinx.outputs.plots import pyplot
from fibre_dolfinx.outputs.records import write_json
from fibre_dolfinx.physics.friction import cross_viscosity
from fibre_dolfinx.scene import read_toml
from fibre_dolfinx.studies.demo import command_line, converged, say
from fibre_dolfinx.studies.demo import run_scene as run
from fibre_dolfinx.studies.laminate_tables import FILM, GLASS_PPS, LAYUPS, film_traction

HERE = Path(__file__).resolve().parent
COMM = MPI.COMM_WORLD
QUIET = {"fields": False, "plots": False}


# %% [markdown]
# ## 1. Ply pull-out

# %%
W, H = 20.0, 10.0          # the pulled ply [mm]: the film acts on both faces, A = W·H each


def pull_out(speeds: list[float], duration: float, steps: int) -> dict:
    """Three plies, plies 1 and 3 held, ply 2 pulled rigidly along x, its velocity stepping
    through `speeds` (equal times)."""
    total = sum(speeds) * duration / len(speeds)
    ramp = [[0.0, 0.0]] + [[(i + 1) / len(speeds), sum(speeds[:i + 1]) / sum(speeds)]
                           for i in range(len(speeds))]
    return {"mesh": {"geometry": "rectangle", "params": {"width": W, "height": H, "nx": 2,
                                                         "ny": 1}},
            "kinematics": {"kind": "membrane", "thickness": 0.2375},
            "element": {"type": "ML_QTR_SRI"}, "material": GLASS_PPS, "ply": [{}, {}, {}],
            "laminate": {"friction": FILM, "pressure": 0.02},
            "bc": [{"where": "z < 1", "fix": ["x", "y", "z"]},
                   {"where": "z < 1", "ply": 3, "fix": ["x", "y"]},
                   {"where": "z < 1", "ply": 2, "fix": ["y"], "displacement": {"x": total},
                    "ramp": ramp}],
            "steps": {"count": steps, "duration": duration},
            "solver": {"eps_u": 1e-12, "eps_d": 1e-12}, "output": QUIET,
            "probe": [{"name": "force", "type": "reaction", "where": "z < 1",
                       "component": "x", "ply": 2}]}


def study_pull_out(out: Path, short: bool) -> dict:
    varying = [0.001, 0.01, 0.1, 1.0]
    summary, _ = run(pull_out(varying, 4.0, 8), out / "varying")
    rows = []
    for step, v in zip(converged(summary), np.repeat(varying, 2), strict=True):
        rows.append({"velocity": float(v), "force_N": step["probes"]["force"],
                     "closed_form_N": 2.0 * W * H * film_traction(v), "varying": True})
    constant = [] if short else [0.003, 0.03, 0.3, 3.0, 10.0]
    for v in constant:
        summary, _ = run(pull_out([v], 1.0, 2), out / f"v{v:g}")
        rows.append({"velocity": v, "force_N": converged(summary)[-1]["probes"]["force"],
                     "closed_form_N": 2.0 * W * H * film_traction(v), "varying": False})
    worst = max(abs(r["force_N"] / r["closed_form_N"] - 1.0) for r in rows)
    say(f"pull-out: {len(rows)} points, largest deviation from 2·A·τ(v): {worst:.1e}")
    say(f"{'v [mm/s]':>9} {'F FE [N]':>12} {'2Aτ(v) [N]':>12}")
    for r in rows:
        say(f"{r['velocity']:9.3g} {r['force_N']:12.6g} {r['closed_form_N']:12.6g}")
    plot_pull_out(rows, out / "pull_out_fig_4_11.png")
    return {"rows": rows, "worst_relative_deviation": worst}


def plot_pull_out(rows: list[dict], path: Path) -> None:
    if COMM.rank != 0:
        return
    plt = pyplot()
    fig, (left, right) = plt.subplots(1, 2, figsize=(9.0, 3.8))
    v = np.logspace(-3.3, 1.3, 100)
    rate = v / FILM["film"]
    left.loglog(rate, cross_viscosity(rate, FILM["eta0"], FILM["C"], FILM["n"]) * 1e6, "-",
                label="Cross, table 4.2")
    left.set_xlabel("film shear rate γ̇ = v/h [1/s]")
    left.set_ylabel("viscosity η [Pa·s]")
    left.grid(True, which="both", alpha=0.3)
    left.legend(fontsize=8)
    right.loglog(v, [film_traction(x) * 1e3 for x in v], "-", label="τ = η(γ̇)γ̇")
    for varying, marker, label in ((False, "o", "FE, constant v"), (True, "s", "FE, varying v")):
        pts = [r for r in rows if r["varying"] == varying]
        if pts:
            right.loglog([r["velocity"] for r in pts],
                         [r["force_N"] / (2 * W * H) * 1e3 for r in pts], marker,
                         mfc="none", label=label)
    right.set_xlabel("slip velocity v [mm/s]")
    right.set_ylabel("interface traction [kPa]")
    right.grid(True, which="both", alpha=0.3)
    right.legend(fontsize=8)
    fig.suptitle("Ply pull-out between two held plies (fig. 4.11)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# %% [markdown]
# ## 2. Trellis frame, lay-ups A–D

# %%
def trellis(layup: str, speed: float, steps: int, cells: int, crosshead: float) -> tuple:
    trellis_demo = read_toml(HERE / "trellis_frame_cross.toml")
    raw = copy.deepcopy(trellis_demo)
    raw["bc"][0]["picture_frame"]["crosshead"] = crosshead
    edge = raw["bc"][0]["where"]
    raw["mesh"]["params"].update(nx=cells, ny=cells)
    raw["kinematics"] = {"kind": "membrane", "thickness": 0.2375}
    raw["element"] = {"type": "ML_QTR_SRI"}
    raw["ply"] = [{"angle": a} for a in LAYUPS[layup]]
    raw["laminate"] = {"friction": FILM}
    raw["bc"] += [{"where": edge, "ply": k, "fix": ["x", "y"]}
                  for k in ([2, 3, 4] if layup == "A" else [4])]
    raw["bc"].append({"where": "z < 1", "fix": ["z"]})
    raw["steps"].update(count=steps, duration=crosshead / speed)
    raw["output"] = QUIET
    raw["probe"] = [raw["probe"][0], {"name": "slip", "type": "field_max",
                                      "field": "slip_magnitude_ply1"}]
    return raw


def study_trellis(out: Path, short: bool) -> dict:
    spec = importlib.util.spec_from_file_location("trellis_demo", HERE / "trellis_frame_cross.py")
    single = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(single)
    steps, cells, crosshead = (2, 2, 22.4) if short else (6, 4, 22.4)
    raw = read_toml(HERE / "trellis_frame_cross.toml")
    raw["bc"][0]["picture_frame"]["crosshead"] = crosshead
    mixture = single.Mixture(raw)
    results = {}
    for speed in (10.0, 1.0):
        one_ply = [f for _, _, f in mixture.discrete_response(steps, speed)]
        gammas = [g for _, g, _ in mixture.discrete_response(steps, speed)]
        for layup in ("ABCD" if speed == 10.0 or not short else "AD"):
            summary, _ = run(trellis(layup, speed, steps, cells, crosshead),
                             out / f"{layup}_{speed:g}")
            results[f"{layup} {speed:g} mm/s"] = {
                "shear_angle_deg": gammas, "force_N": [s["probes"]["crosshead_force_N"]
                                                       for s in converged(summary)],
                "max_slip_mm": [s["probes"]["slip"] for s in converged(summary)],
                "four_single_plies_N": [4.0 * f for f in one_ply],
                "two_single_plies_N": [2.0 * f for f in one_ply]}
    say(f"{'lay-up':>12} {'gamma':>6} {'F [N]':>10} {'4 F1 [N]':>10} {'F/4F1':>7} "
        f"{'slip [mm]':>9}")
    for name, r in results.items():
        for g, f, f4, s in zip(r["shear_angle_deg"], r["force_N"], r["four_single_plies_N"],
                               r["max_slip_mm"], strict=True):
            say(f"{name:>12} {g:6.1f} {f:10.4f} {f4:10.4f} {f / f4:7.3f} {s:9.3f}")
    plot_trellis(results, out / "trellis_layups.png")
    return results


def plot_trellis(results: dict, path: Path) -> None:
    if COMM.rank != 0:
        return
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(9.0, 3.8))
    for ax, speed in zip(axes, ("10", "1"), strict=True):
        for name, r in results.items():
            if name.endswith(f" {speed} mm/s"):
                ax.plot(r["shear_angle_deg"], r["force_N"], "o-", label=name.split()[0])
                first = r
        ax.plot(first["shear_angle_deg"], first["four_single_plies_N"], "k--", lw=0.8,
                label="4 × single ply (analytic)")
        ax.plot(first["shear_angle_deg"], first["two_single_plies_N"], "k:", lw=0.8,
                label="2 × single ply")
        ax.set_title(f"crosshead {speed} mm/s", fontsize=9)
        ax.set_xlabel("shear angle [deg]")
        ax.set_ylabel("crosshead force [N]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle("Trellis frame, four-ply laminates of table 4.4 (plies of table 4.1, film of "
                 "table 4.2)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# %% [markdown]
# ## 3. Stacked plies against the multi-layer element

# %%
def study_stacked(out: Path, short: bool) -> dict:
    cells = 2 if short else 12
    results = {}
    for stacked in (False, True):
        raw = trellis("D", 10.0, 2, cells, 22.4)
        raw["ply"] = [{"angle": 0}, {"angle": 45}]
        raw["bc"] = [b for b in raw["bc"] if b.get("ply") is None]
        raw["laminate"]["stacked"] = stacked
        t0 = time.perf_counter()
        summary, _ = run(raw, out / ("stacked" if stacked else "multi_layer"))
        timing = summary["timing"]
        results["stacked" if stacked else "multi-layer"] = {
            "unknowns": summary["dofs"], "force_N": [s["probes"]["crosshead_force_N"]
                                                     for s in converged(summary)],
            "newton_iterations": sum(len(s["iterations"]) - 1 for s in summary["steps"]),
            # per step, the first iteration below ε_u = 1e-8: the iterations past it are at
            # the round-off of the scene's 1e-12, their number a matter of the last bits
            "newton_to_1e-8": [next((i for i, it in enumerate(s["iterations"])
                                     if it.get("eps_u", 1.0) < 1e-8), None)
                               for s in summary["steps"]],
            "time_s": time.perf_counter() - t0 - timing["jit_s"], "jit_s": timing["jit_s"]}
    a, b = results["multi-layer"], results["stacked"]
    results["force_difference"] = max(abs(x / y - 1.0) for x, y in zip(a["force_N"],
                                                                       b["force_N"],
                                                                       strict=True))
    results["time_ratio"] = b["time_s"] / a["time_s"]
    say(f"stacked vs multi-layer: unknowns {b['unknowns']} / {a['unknowns']}, Newton "
        f"{b['newton_iterations']} / {a['newton_iterations']}, time {b['time_s']:.2f} / "
        f"{a['time_s']:.2f} s (ratio {results['time_ratio']:.2f}), forces agree to "
        f"{results['force_difference']:.1e}")
    return results


# %%
def main(out: Path, short: bool = False) -> dict:
    out = Path(out)
    results = {"pull_out": study_pull_out(out / "pull_out", short),
               "trellis": study_trellis(out / "trellis", short),
               "stacked": study_stacked(out / "stacked", short)}
    write_json(out / "laminate_interfaces.json", results, COMM)
    return results


# %% [markdown]
# ## Results
#
# The same studies at test size are `tests/test_laminate.py` (b, d, e of its checks); measured:
#
# 1. **Ply pull-out**, 0.001–10 mm/s, constant and stepping through four decades, against
#    2·A·η(γ̇)·v/h (table 4.2): 3e-16 relative (film), 1e-9 with Coulomb friction (20 kPa,
#    μ = 0.3). The force grows by a factor 7.2 per decade of velocity (near Newtonian: 10)
#    falling to 2.25 (the power law's 10^0.25 = 1.8) as the film thins.
# 2. **Trellis frame, lay-ups A–D**, 10 and 1 mm/s to 20°: A equals four times the single ply's
#    analytic response to 1e-10, with no slip; B < C < D at every step (1.08, 1.33, 1.44 × A at 10°
#    and 10 mm/s; D 3.9 × A at 1 mm/s); F(10)/F(1) is 9.3 for A (the matrix's Cross ratio) and
#    3.5 for D (the film thins). The off-axis inner plies of B–D are carried by the film alone,
#    and their resistance grows with the lay-up offset, as the forming experiments of section 4.4
#    (more wrinkling from A to D) suggest. At 1000 mm/s (the thesis' speed) the film thins so far
#    (γ̇ ~ 5·10⁴ 1/s) that the inner plies are hardly dragged: all lay-ups then give about two
#    clamped plies' force.
# 3. **Stacked plies against the multi-layer element**, the two-ply trellis: the forces agree to
#    3e-13 with the same Newton iterations; 2838 against 2669 unknowns (12 x 12 cells), and the
#    stacked plies take 1.31 times the time (91.7 s against 70.1 s, 117 Newton iterations each;
#    full run). What the comparison leaves out: docs/laminates.md, "Stacked plies versus the
#    element".

# %%
if __name__ == "__main__":
    command_line(main, "Chapter 4: the multi-layer element's interfaces",
                 Path("results") / "laminate_interfaces")
