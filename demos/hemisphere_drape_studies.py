# ---
# jupyter:
#   jupytext:
#     text_representation:
#       format_name: percent
# ---

# %% [markdown]
# # The hemisphere drape's numerical parameters: penalty, mass scaling, Newton's contact
#
# The drape of `hemisphere_drape.toml` (aligned LTR, table 3.2) with one parameter changed at a
# time, to see what the answer owes to the method rather than to the fabric:
# * the contact penalty: fixed values against the default rule (an initial κ = c·E_t/h_e² raised
#   whenever a step penetrates beyond 1 % of the thickness): penetration and punch force;
# * mass scaling (the thesis: ≤ 2 % in punch force and final fibre stress): 1e3, 1e4, 1e5 at the
#   same increments (fixed, so that only the mass changes);
# * how Newton copes with nodes entering and leaving contact: the last converged state or the
#   secant extrapolation as predictor, the plain or the C¹-smoothed penalty: iterations per
#   increment and failed attempts.
# Findings are printed and written to hemisphere_drape_studies.json.
#
# Run: `python3 demos/hemisphere_drape_studies.py [--out DIR] [--short]` (or under mpirun).

# %%
from __future__ import annotations

from pathlib import Path

from mpi4py import MPI

from fibre_dolfinx.outputs.plots import pyplot
from fibre_dolfinx.outputs.records import write_json
from fibre_dolfinx.runner import run
from fibre_dolfinx.scene import load_scene, read_toml
from fibre_dolfinx.studies.demo import command_line, say, shortened_stroke

HERE = Path(__file__).resolve().parent
SCENE = HERE / "hemisphere_drape.toml"
TOOLS = 3                                       # punch, die, holder


def outcome(raw: dict, overrides: list[str], out: Path) -> dict:
    """Run a variant quietly (no fields, no plots); what the studies compare."""
    summary = run(load_scene(SCENE, overrides + ["output.fields=false", "output.plots=false"],
                             raw=raw), out, quiet=True)
    steps = [s for s in summary["steps"] if s["converged"]]
    probes = [s["probes"] for s in steps]
    attempts = len(summary["steps"])
    its = sum(max(len(s["iterations"]) - 1, 0) for s in summary["steps"])
    return {
        "punch_force_N": 4.0 * probes[-1]["punch_force_N"],                 # whole blank
        "fibre_stress_max_MPa": max(max(p["fibre_stress_max_MPa"], p["fibre_stress_2_max_MPa"])
                                    for p in probes),
        "shear_min_deg": min(p["shear_angle_min_deg"] for p in probes),
        "penetration_max_mm": max(p["punch_penetration_mm"] for p in probes),
        "inertia_share": abs(probes[-1]["inertia_z_N"]) / max(abs(probes[-1]["punch_z_N"]),
                                                              1e-30),
        "increments": len(steps), "attempts": attempts, "failed": attempts - len(steps),
        "iterations_per_attempt": its / attempts, "wall_s": summary["timing"]["total_s"],
    }


def each_tool(key: str, value) -> list[str]:
    return [f"tool.{k}.{key}={value!r}" for k in range(TOOLS)]


def penalty_study(raw: dict, out: Path, short: bool) -> dict:
    factors = [0.01, 1.0] if short else [0.001, 0.01, 0.1, 1.0]
    rows = {"rule": outcome(raw, [], out / "penalty_rule")}
    rule = load_scene(SCENE, None, raw=raw)["tool"][0]["penalty_factor"]
    # E_t / h_e² [N/mm³]: E_t = h0 Σ ν_i E_i, h_e = the legs of the mesh's right triangles
    stiffness = raw["kinematics"]["thickness"] * sum(
        f["volume_fraction"] * f["modulus"] for f in raw["material"])
    size = raw["mesh"]["params"]["width"] / raw["mesh"]["params"]["nx"]
    scale = stiffness / size ** 2
    for c in factors:
        rows[f"fixed {c} x E_t/h_e^2"] = outcome(raw, each_tool("penalty", c * scale),
                                                 out / f"penalty_{c}")
    say(f"penalty (rule: initial factor {rule}, raised to keep penetration <= 1 % t):")
    for name, r in rows.items():
        say(f"  {name:24s} penetration {r['penetration_max_mm']:.2e} mm, punch force "
            f"{r['punch_force_N']:.4g} N, fibre stress {r['fibre_stress_max_MPa']:.4g} MPa, "
            f"{r['iterations_per_attempt']:.1f} its/attempt, {r['failed']} failed attempts")
    return rows


def mass_study(raw: dict, out: Path, short: bool) -> dict:
    density = raw["dynamics"]["density"]
    scalings = [1e3, 1e4] if short else [1e3, 1e4, 1e5]
    fixed = ["steps.adaptive=false", "steps.count=10" if short else "steps.count=100"]
    rows = {s: outcome(raw, fixed + [f"dynamics.density={density * s / 1e4!r}"],
                       out / f"mass_{s:g}") for s in scalings}
    base = rows[1e4]
    say("mass scaling (fixed increments; differences against the thesis' 1e4):")
    for s, r in rows.items():
        r["punch_force_change"] = r["punch_force_N"] / base["punch_force_N"] - 1.0
        r["fibre_stress_change"] = r["fibre_stress_max_MPa"] / base["fibre_stress_max_MPa"] - 1
        say(f"  x{s:7.0e}: punch force {r['punch_force_N']:.4g} N "
            f"({100 * r['punch_force_change']:+.1f} %), max fibre stress "
            f"{r['fibre_stress_max_MPa']:.4g} MPa ({100 * r['fibre_stress_change']:+.1f} %), "
            f"min shear {r['shear_min_deg']:.1f} deg, inertia/punch force "
            f"{r['inertia_share']:.2f}")
    return {f"{s:g}": r for s, r in rows.items()}


def newton_study(raw: dict, out: Path, short: bool) -> dict:
    fixed = ["steps.adaptive=false", "steps.count=10" if short else "steps.count=100"]
    variants = {
        "last state, plain penalty": ["steps.predictor=none"],
        "secant, plain penalty": ["steps.predictor=extrapolate"],
        "secant, smoothed penalty s = 0.02 mm": ["steps.predictor=extrapolate",
                                                 *each_tool("smoothing", 0.02)],
    }
    names = list(variants)[:2] if short else list(variants)
    rows = {name: outcome(raw, fixed + variants[name], out / f"newton_{k}")
            for k, name in enumerate(names)}
    say("Newton and contact (fixed increments):")
    for name, r in rows.items():
        say(f"  {name:38s} {r['iterations_per_attempt']:.1f} its/attempt, {r['failed']} failed "
            f"attempts, punch force {r['punch_force_N']:.4g} N, {r['wall_s']:.1f} s")
    return rows


def plot(results: dict, path: Path) -> None:
    plt = pyplot()
    fig, (a, b) = plt.subplots(1, 2, figsize=(10.0, 4.0))
    rows = results["penalty"]
    names = list(rows)
    a.bar(names, [rows[n]["penetration_max_mm"] for n in names], color="C0")
    a.axhline(0.01, color="k", ls="--", lw=1, label="1 % of the thickness")
    a.set_yscale("log")
    a.set(ylabel="largest penetration [mm]", title="penalty")
    a.legend(fontsize=8)
    mass = results["mass"]
    b.plot([float(s) for s in mass], [mass[s]["punch_force_N"] for s in mass], "o-",
           label="punch force [N]")
    b.plot([float(s) for s in mass], [mass[s]["fibre_stress_max_MPa"] * 10 for s in mass],
           "s--", label="max fibre stress x 10 [MPa]")
    b.set_xscale("log")
    b.set(xlabel="mass scaling", title="mass scaling")
    b.legend(fontsize=8)
    for ax in (a, b):
        ax.grid(True, alpha=0.3)
        ax.tick_params(axis="x", rotation=30, labelsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(out: Path, short: bool = False) -> dict:
    out = Path(out)
    raw = read_toml(SCENE)
    if short:
        raw = shortened_stroke(raw, 0.1)                # the first 10 mm of the stroke
    results = {"short": short, "penalty": penalty_study(raw, out, short),
               "mass": mass_study(raw, out, short), "newton": newton_study(raw, out, short)}
    if MPI.COMM_WORLD.rank == 0:
        plot(results, out / "drape_parameters.png")
    write_json(out / "hemisphere_drape_studies.json", results, MPI.COMM_WORLD)
    return results


# %% [markdown]
# ## Results
#
# `python3 demos/hemisphere_drape_studies.py`, aligned LTR, the full stroke, measured on the
# drape's earlier, frictionless scene (a holder ring at the fabric's face, the punch at 10 mm/s
# from the start); on the quasi-static scene of today the mass-scaling comparison is in
# docs/forming.md ("A quasi-static drape"), and these tables were not rerun. The contact penalty:
#
# | penalty | largest penetration | punch force | max fibre stress | its/attempt | failed attempts |
# |---|---|---|---|---|---|
# | the rule (0.01 E_t/h_e², raised to keep ≤ 1 % t) | 6.8e-3 mm | 16.2 N | 0.259 MPa | 8.0 | 3 |
# | fixed 0.001 E_t/h_e² | 0.234 mm | 15.7 N | 0.248 MPa | 7.9 | 0 |
# | fixed 0.01 E_t/h_e² | 0.025 mm | 16.5 N | 0.261 MPa | 8.1 | 0 |
# | fixed 0.1 E_t/h_e² | 2.5e-3 mm | 16.1 N | 0.256 MPa | 8.2 | 0 |
# | fixed 1 E_t/h_e² | 6.3e-4 mm | 15.2 N | 0.288 MPa | 11.5 | 55 |
#
# Penetration falls as 1/κ; the punch force moves by ±4 % over three decades of κ, the fibre
# stress by ±6 %; a stiff penalty costs Newton (chatter) without a better answer.
#
# Mass scaling at fixed increments (100 steps): ×1e3 gives −13 % punch force and −18 % maximum
# fibre stress against the thesis' ×1e4, ×1e5 +50 % and +220 %; the fabric's d'Alembert force is
# 3 %, 14 % and 49 % of the final punch force. So we do **not** reproduce the thesis' "≤ 2 %": in
# our model the unsupported fabric between punch and die shoulder has no bending stiffness and
# its compressed hoop direction is held mainly by inertia, so the mass changes how it wrinkles
# there (the minimum shear changes by 10°).
#
# Newton with contact (fixed increments): the last state as the predictor takes 7.7 iterations a
# step, the secant extrapolation 6.2 (−20 %, and 20 % less time), the C¹-smoothed penalty
# (s = 0.02 mm) 7.0: the active set changes are not what costs here.

# %%
if __name__ == "__main__":
    command_line(main, __doc__ or "hemisphere drape parameters", Path("results/drape_studies"))
