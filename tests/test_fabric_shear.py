"""The fabric shear law (physics/materials/fabric_shear.py), the benchmark's normalisations
(physics/shear_tests.py, the frame_shear_force and bias_shear_* probes) and the calibration by
FE inversion (fibre_dolfinx/fit.py), against closed forms and independent computations.

Tolerances: the law's stress against numpy at 1e-12 of its largest entry (a few hundred ulps);
the hand tangent against UFL's at 1e-14 (‖K_ufl − K_thesis‖/‖K_ufl‖: 3e-16 to 4e-16 measured,
as the other laws); the picture frame of one element, every node on the frame, against the power
balance at 1e-10 relative (measured 1e-15: round-off of the virtual work; 1e-12 with a free
interior node, whose solver tolerance then enters).
"""

import math

import numpy as np
import pytest
from scipy.interpolate import PchipInterpolator
from test_bad_input import toml_text
from test_materials_laws import PATCH, SQUARE, TRIANGLE, scene, smooth_field
from util import (
    COMM,
    DEMOS,
    demo_raw,
    make_problem,
    run_raw,
    set_affine,
    set_displacement,
    stress_probe,
)

from fibre_dolfinx.cli import main
from fibre_dolfinx.core.errors import SceneError
from fibre_dolfinx.fit import read_curve, run_fit
from fibre_dolfinx.parts.supports import PictureFrame
from fibre_dolfinx.physics import shear_tests
from fibre_dolfinx.physics.materials.shear_curves import TableCurve, shear_curve
from fibre_dolfinx.scene import load_scene
from fibre_dolfinx.solving.convergence import ROUNDOFF
from fibre_dolfinx.studies.analysis import tangent_agreement

POLYNOMIAL = {"c1": 0.05, "c3": -0.02, "c5": 0.05}          # N/mm, γ in radians
TABLE = [[0.0, 0.0], [5.0, 0.004], [10.0, 0.0055], [20.0, 0.01], [30.0, 0.0135],
         [40.0, 0.019], [50.0, 0.03], [60.0, 0.05]]           # deg, N/mm (Cao's fig. 39 shape)
LOCKING = {"soft": 0.02, "stiff": 0.3, "locking_angle": 35.0, "transition": 6.0}
RATE = {"C": 0.5, "p": 2.0}


def fibre(angle, modulus=100.0, fraction=None):
    out = {"law": "elastic_fibre", "modulus": modulus, "angle": angle}
    return out if fraction is None else {**out, "volume_fraction": fraction}


def shear(**curve):
    return {"law": "fabric_shear", **curve}


def unit(v):
    return v / np.linalg.norm(v)


def shear_stress(F, a01, a02, dpsi_of_gamma):
    """σ = ψ'(γ)/sin θ [2 sym(â1⊗â2) − cos θ (â1⊗â1 + â2⊗â2)] of the law's doc, in numpy."""
    a1, a2 = unit(F @ a01), unit(F @ a02)
    c = a1 @ a2
    gamma = math.acos(a01 @ a02) - math.acos(c)
    pushed = np.outer(a1, a2) + np.outer(a2, a1) - c * (np.outer(a1, a1) + np.outer(a2, a2))
    return dpsi_of_gamma(gamma) / math.sqrt(1.0 - c * c) * pushed, gamma


# -- the curves ---------------------------------------------------------------------------

def test_curves():
    """The table's interpolant is scipy's PCHIP (1e-15 N/mm: the same arithmetic), odd; every
    curve's slope is its force's derivative (central differences, h = 1e-6 rad: error
    O(h²·F''') < 1e-9); the locking curve's slope is soft below γ_l − w/2, stiff beyond, and
    its force continuous (C¹)."""
    table = TableCurve("table", TABLE)
    x, y = np.radians([r[0] for r in TABLE]), [r[1] for r in TABLE]
    gamma = np.radians(np.linspace(0.0, 59.9, 400))
    force, slope = table.evaluate(gamma)
    reference = PchipInterpolator(x, y)
    assert np.abs(force - reference(gamma)).max() < 1e-15
    assert np.abs(slope - reference(gamma, 1)).max() < 1e-14
    assert np.array_equal(table.evaluate(-gamma)[0], -force)
    h = 1e-6
    points = np.radians([2.0, 17.0, 31.0, 34.0, 36.5, 45.0, 70.0])     # off the knots
    for curve in (table, shear_curve("m", {"polynomial": POLYNOMIAL}),
                  shear_curve("m", {"locking": LOCKING})):
        _, slope = curve.evaluate(points)
        difference = (curve.evaluate(points + h)[0] - curve.evaluate(points - h)[0]) / (2 * h)
        assert np.abs(difference - slope).max() < 1e-9, type(curve).__name__
    locking = shear_curve("m", {"locking": LOCKING})
    _, slope = locking.evaluate(np.radians([31.0, 38.5]))
    assert slope.tolist() == [0.02, 0.3]
    edges = np.radians([32.0, 38.0])                 # γ_l ± w/2: the blend's ends
    for edge in edges:
        below, above = locking.evaluate(edge - 1e-12)[0], locking.evaluate(edge + 1e-12)[0]
        assert abs(above - below) < 1e-12


def test_bias_reduction_inverts_the_ideal_zones():
    """Eq. 18 reduced step by step recovers a known F_sh from the clamp force that eq. 14 gives
    for ideal zones: F = [C_s(γ) A_C + C_s(γ/2) A_B/2] γ̇/ḋ with C_s = F_sh cos γ. The half
    angle is interpolated linearly between the reduced points: 400 points to 55° leave
    O(Δγ² F_sh'') ≈ 1e-7 N/mm."""
    W, H = 115.0, 230.0
    curve = shear_curve("m", {"polynomial": POLYNOMIAL})
    gamma = np.linspace(1e-3, math.radians(55.0), 400)
    d = shear_tests.bias_elongation(W, H, gamma)
    assert np.allclose(shear_tests.bias_shear_angle(W, H, d), gamma, rtol=0.0, atol=1e-14)
    L0, area_c, area_b = H - W, (2 * H * W - 3 * W ** 2) / 2, W ** 2
    rate = math.sqrt(2.0) / (L0 * np.sin(0.25 * math.pi - 0.5 * gamma))        # γ̇/ḋ (eq. 15)

    def torque(g):
        return curve.evaluate(g)[0] * np.cos(g)
    force = (torque(gamma) * area_c + torque(0.5 * gamma) * area_b / 2) * rate
    reduced_gamma, reduced = shear_tests.bias_shear_force(W, H, d, force)
    assert np.abs(reduced_gamma - gamma).max() < 1e-14
    assert np.abs(reduced - curve.evaluate(gamma)[0]).max() < 1e-7


# -- the law at a point -------------------------------------------------------------------

def test_stress_closed_form():
    """A general F on one triangle, families at 30° and 100°, each curve: σ of the law's doc in
    numpy (per current area: ψ' = F_sh cos γ/(ν h0); per initial area: ψ' = F_sh/(ν h0)); it
    is traceless (tr = 2c − 2c: no in-plane pressure); a rigid rotation gives none at all."""
    a01 = np.array([math.cos(math.radians(30.0)), math.sin(math.radians(30.0))])
    a02 = np.array([math.cos(math.radians(100.0)), math.sin(math.radians(100.0))])
    cases = [shear(polynomial=POLYNOMIAL), shear(table=TABLE), shear(locking=LOCKING),
             shear(polynomial=POLYNOMIAL, per_area="initial")]
    raw = scene("plane_stress", [fibre(30.0), fibre(100.0), cases[0]], mesh=TRIANGLE)
    nu, h0 = raw["material"][2]["volume_fraction"], 1.2
    raw["kinematics"]["thickness"] = h0
    F = np.array([[1.1, 0.8], [0.2, 0.9]])           # γ = 39.8°: past the locking angle
    for case in cases:
        raw["material"][2] = {**case, "volume_fraction": nu}
        problem = make_problem(raw)
        sigma = stress_probe(problem, 2)
        curve = problem.sheet.laws[2][1].curve
        current = case.get("per_area", "current") == "current"

        def dpsi(g, curve=curve, current=current):
            return curve.evaluate(g)[0][0] * (math.cos(g) if current else 1.0) / (nu * h0)
        set_affine(problem, F)
        expected, gamma = shear_stress(F, a01, a02, dpsi)
        assert gamma > math.radians(38.0)
        value = sigma()
        assert np.allclose(value, expected, rtol=0.0, atol=1e-12 * np.abs(expected).max())
        assert abs(np.trace(value)) < 1e-14 * np.abs(expected).max()
        set_affine(problem, np.array([[math.cos(0.7), -math.sin(0.7)],
                                      [math.sin(0.7), math.cos(0.7)]]))
        assert np.abs(sigma()).max() < 1e-15


TANGENT_CASES = {
    "polynomial plane stress": ("plane_stress", shear(polynomial=POLYNOMIAL), SQUARE),
    "table plane stress": ("plane_stress", shear(table=TABLE), SQUARE),
    "locking plane stress": ("plane_stress", shear(locking=LOCKING), SQUARE),
    "polynomial membrane": ("membrane", shear(polynomial=POLYNOMIAL), PATCH),
    "rate membrane": ("membrane", shear(table=TABLE, rate=RATE), PATCH),
}


@pytest.mark.parametrize("case", TANGENT_CASES)
def test_thesis_tangent_equals_ufl(case):
    """‖K_ufl − K_thesis‖/‖K_ufl‖ < 1e-14 at a random deformed state (with the rate: after a
    converged step, so that γ̇ ≠ 0 and the multiplier's derivative enters)."""
    kind, law, mesh = TANGENT_CASES[case]
    if kind == "membrane":
        fibres = [{"law": "elastic_fibre", "modulus": 100.0, "direction": [1.0, 0.5, 0.0]},
                  {"law": "elastic_fibre", "modulus": 100.0, "direction": [-0.3, 1.0, 0.0]}]
    else:
        fibres = [fibre(30.0), fibre(100.0)]
    problem = make_problem(scene(kind, [*fibres, law], mesh=mesh, steps={"duration": 2.0}))
    dim = problem.V.num_sub_spaces
    if "rate" in law:
        set_displacement(problem, smooth_field(dim, 0.1, seed=1))
        problem.commit()
        problem.set_load_factor(0.1)
    set_displacement(problem, smooth_field(dim, 0.3, seed=2))
    problem.before_assembly()
    assert tangent_agreement(problem, "thesis") < 1e-14


# -- the picture frame ----------------------------------------------------------------------

SIDE = 100.0
CROSSHEAD = math.sqrt(2.0) * SIDE * (math.cos(math.radians(30.0)) + math.sin(math.radians(30.0))
                                     - 1.0)                      # γ = 60° at the end


def picture_frame(law: dict, steps: int = 10, nx: int = 1, **extra) -> dict:
    """One element (nx = 1: every node on the frame) of side 100 mm, 1.2 mm, fibres along the
    arms (unstretched by the frame: they carry nothing), the shear law at ν = 0.5."""
    where = " or ".join(f"isclose({c}, {v})" for c in "xy" for v in (0.0, SIDE))
    return {"mesh": {"geometry": "rectangle", "params": {"width": SIDE, "height": SIDE,
                                                         "nx": nx, "ny": nx}},
            "kinematics": {"kind": "plane_stress", "thickness": 1.2},
            "material": [fibre(0.0, 20000.0, 0.25), fibre(90.0, 20000.0, 0.25),
                         {**law, "volume_fraction": 0.5}],
            "bc": [{"where": where, "picture_frame": {"side": SIDE, "crosshead": CROSSHEAD}}],
            "steps": {"count": steps, **extra}, "solver": {"eps_u": 1e-12, "eps_d": 1e-12},
            "output": {"fields": False, "plots": False},
            "probe": [{"name": "force", "type": "frame_force"},
                      {"name": "shear_force", "type": "frame_shear_force"},
                      {"name": "corner", "type": "displacement", "at": [SIDE, SIDE],
                       "component": "x"},
                      {"name": "gamma", "type": "field_max", "field": "fabric_shear_angle"}]}


FRAME = PictureFrame({"side": SIDE, "crosshead": CROSSHEAD, "hinge": [0.0, 0.0]})


def test_picture_frame_power_balance(shared_tmp):
    """Ten frame angles (4.3° ... 60°): the crosshead force of the virtual work against
    F = 2 L F_sh(γ) cos(π/4 − γ/2) (per current area), F = L F_sh(γ)/sin(π/4 − γ/2) (per initial
    area: F ḋ = L² F_sh γ̇), and with the rate multiplier F = 2 L F_sh cos(π/4 − γ/2) (1 +
    (γ̇/C)^(1/p)) at the discrete rate γ̇ = Δγ/Δt; the frame_shear_force probe returns F_sh;
    the law's own shear angle field is the frame's γ. All to 1e-10 relative."""
    curve = shear_curve("m", {"table": TABLE})
    duration = 3.0
    cases = {"current": shear(table=TABLE), "initial": shear(table=TABLE, per_area="initial"),
             "rate": shear(table=TABLE, rate=RATE)}
    for name, law in cases.items():
        extra = {"duration": duration} if name == "rate" else {}
        summary = run_raw(picture_frame(law, **extra), shared_tmp / name)
        steps = summary["steps"]
        assert len(steps) == 10 and all(s["converged"] for s in steps)
        previous = 0.0
        for step in steps:
            gamma = FRAME.shear_angle(step["load_factor"] * CROSSHEAD)
            f_sh = float(curve.evaluate(gamma)[0][0])
            p = step["probes"]
            if name == "initial":
                expected = SIDE * f_sh / math.sin(0.25 * math.pi - 0.5 * gamma)
            else:
                expected = shear_tests.frame_force(f_sh, SIDE, gamma)
            if name == "rate":
                rate = (gamma - previous) / (0.1 * duration)
                expected *= 1.0 + (rate / RATE["C"]) ** (1.0 / RATE["p"])
            previous = gamma
            assert abs(p["force"] / expected - 1.0) < 1e-10, (name, step["load_factor"])
            if name == "current":
                assert abs(p["shear_force"] / f_sh - 1.0) < 1e-10
            assert abs(p["gamma"] - math.degrees(gamma)) < 1e-10 * 60.0


def newton_rows(step: dict) -> list[tuple[float, float | None]]:
    return [(r["eps_d"], r["power_d"]) for r in step["iterations"] if r["iteration"] > 0]


def test_bias_extension_zone_c_and_newton(shared_tmp):
    """The benchmark's 115 x 230 mm scene, coarse (5 x 10 crossed cells), 8 steps to 32 mm:
    * zone C of the FE follows the pin-jointed net's angle (eq. 13) to the fibres' strain: the
      FE centre cells shear less than the net by at most 0.1° (measured 0.004° to 0.02°);
    * the bias_shear_force probe is eq. 18 reduced from the run's own (d, F): an independent
      numpy reduction of the steps' probes gives the same F_sh to 1e-12 N/mm;
    * Newton converges quadratically to machine precision (ε_d < 1e-13 within 8 iterations; ε_u
      stops at its round-off floor ~4e-11, the yarns being 1e5 times stiffer than the shear):
      from ε_d < 1e-2 on ε_{i+1} ≤ C ε_i² with C ≤ 1e3 (measured 24 in the first step to 820
      in the last, e.g. 3.5e-6 → 1.0e-8 → 2.6e-14 → 7e-17; the powers n of eq. C.23 are then
      1.5–1.8, n = 2 + log C/log ε_i reaching 2 only as ε → 0). (The thesis tangent, equal to
      UFL's to 4e-16 above, takes the same iterates: ε_d within 4e-13 measured; not rerun here
      for the suite's time.)"""
    raw = demo_raw("bias_extension_cao.toml")
    raw["mesh"]["params"].update(nx=5, ny=10)
    raw["bc"][1]["displacement"]["y"] = 32.0
    raw["steps"]["count"] = 8
    raw["probe"][4]["where"] = "abs(x - 57.5) < 12 and abs(y - 115.0) < 12"
    raw["solver"].update(eps_u=1e-13, eps_d=1e-15)      # Newton to round-off
    steps = run_raw(raw, shared_tmp / "bias")["steps"]
    assert len(steps) == 8 and all(s["converged"] for s in steps)
    d, force, reduced = [], [], []
    for step in steps:
        p = step["probes"]
        net = shear_tests.bias_shear_angle(115.0, 230.0, p["elongation_mm"])
        assert p["zone_c_shear_deg"] == pytest.approx(math.degrees(net), abs=1e-10)
        assert 0.0 <= math.degrees(net) - p["fe_zone_c_shear_deg"] < 0.1
        d.append(p["elongation_mm"])
        force.append(p["clamp_force_N"])
        reduced.append(p["normalised_shear_force_N_per_mm"])
    _, expected = shear_tests.bias_shear_force(115.0, 230.0, d, force)
    assert np.abs(np.array(reduced) - expected).max() < 1e-12
    for step in steps:
        rows = newton_rows(step)
        # machine precision: below ROUNDOFF = 1e-13, where the solver itself calls increments
        # round-off (it may stop there when ε_d stagnates: measured 6e-17 to 1e-15, another
        # BLAS's last bits move that floor, never by a factor 100), reached within 8
        # iterations; the iterations the solver then takes at that floor (until ε_d stops
        # halving) are round-off's to count: a fresh clone took 9 in all once, where 8 were
        # measured before, ROUNDOFF reached before the 8th in both. Quadratic from 1e-2 on
        reached = next(k for k, (eps, _) in enumerate(rows) if eps < ROUNDOFF)
        assert rows[-1][0] < ROUNDOFF and reached < 8, rows
        for (eps, _), (following, _) in zip(rows[:-1], rows[1:], strict=True):
            if eps < 1e-2:          # + the round-off floor of ε_d (measured 6e-17 to 1e-15)
                assert following <= 1e3 * eps ** 2 + 1e-14, rows


# -- calibration ----------------------------------------------------------------------------

def write_fit(folder, curve_rows: list, parameters: list[dict], name: str = "fit") -> str:
    """A fit file of the one-element picture frame against `curve_rows` (corner x, force)."""
    raw = picture_frame(shear(polynomial=POLYNOMIAL), steps=6)
    raw["probe"] = [p for p in raw["probe"] if p["name"] in ("force", "corner")]
    if COMM.rank == 0:
        (folder / "frame.toml").write_text(toml_text(raw))
        lines = ["# a synthetic test", "corner_mm,force_N"] + [f"{x!r},{y!r}"
                                                             for x, y in curve_rows]
        (folder / "measured.csv").write_text("\n".join(lines) + "\n")
        (folder / f"{name}.toml").write_text(toml_text({
            "scene": "frame.toml", "data": "measured.csv", "x": "corner", "y": "force",
            "parameter": parameters}))
    COMM.barrier()
    return str(folder / f"{name}.toml")


def test_fit_recovers_known_parameters(shared_tmp):
    """A synthetic picture-frame curve from c1, c3, c5 = 0.05, −0.02, 0.05 (the closed form at
    the six steps' frame angles, 9.9° to 60°, so that the FE curve is not interpolated); c1 and
    c5 started 20 % off (unbounded: Levenberg–Marquardt; the curve is linear in the c's), the
    FE inversion recovers them to 1e-5 relative (least_squares' tolerance 1e-6 on the
    parameters scaled by their initial values; the FE matches the closed form to 1e-15) with a
    residual below 1e-7 of the largest force. (Two parameters, not three, for the suite's time:
    each run costs ~1 s on two loaded ranks; the demo fits all three.)"""
    d = CROSSHEAD * np.arange(1, 7) / 6.0
    gamma = np.array([FRAME.shear_angle(x) for x in d])
    curve = shear_curve("m", {"polynomial": POLYNOMIAL})
    corner = d / math.sqrt(2.0)                  # u_x at (L, L): the corner runs along (1, 1)
    force = shear_tests.frame_force(curve.evaluate(gamma)[0], SIDE, gamma)
    parameters = [{"path": "material.2.polynomial.c1", "initial": 0.06},
                  {"path": "material.2.polynomial.c5", "initial": 0.04}]
    path = write_fit(shared_tmp, list(zip(corner, force, strict=True)), parameters)
    result = run_fit(path, shared_tmp / "out", COMM, say=lambda text: None)
    fitted = list(result["parameters"].values())
    assert np.allclose(fitted, [0.05, 0.05], rtol=1e-5, atol=0.0), fitted
    assert result["max_relative_misfit"] < 1e-7
    files = COMM.bcast(sorted(p.name for p in (shared_tmp / "out").glob("fit.*")), root=0)
    assert files == ["fit.csv", "fit.json", "fit.png"]


BAD_CSV = {
    "empty": ("x,y\n", "data", "at least two rows"),
    "nan": ("x,y\n0.1,1.0\n0.2,nan\n", "measured.csv:3", "not a finite number"),
    "text": ("x,y\n0.1,1.0\n0.2,abc\n", "measured.csv:3", "not a number"),
    "non-monotone": ("x,y\n0.1,1.0\n0.3,2.0\n0.2,3.0\n", "measured.csv:4", "x must increase"),
}


@pytest.mark.parametrize("case", BAD_CSV)
def test_fit_bad_csv_is_status_2(case, shared_tmp, capsys):
    """`fibre-dolfinx fit` with a bad CSV: status 2 on every rank, one line on rank 0 naming
    the file and row, before any run."""
    text, field, message = BAD_CSV[case]
    path = write_fit(shared_tmp, [], [{"path": "material.2.polynomial.c1", "initial": 0.05}])
    if COMM.rank == 0:
        (shared_tmp / "measured.csv").write_text(text)
    COMM.barrier()
    status = main(["fit", path, "--out", str(shared_tmp / "out")])
    lines = [line for line in capsys.readouterr().err.splitlines() if line]
    everyone = COMM.allgather((status, lines))
    assert [s for s, _ in everyone] == [2] * COMM.size
    assert len(everyone[0][1]) == 1 and all(not other for _, other in everyone[1:])
    assert everyone[0][1][0].startswith(f"fibre-dolfinx: scene error: {field} = ")
    assert message in everyone[0][1][0]


def test_measured_data_are_read():
    """The benchmark's digitised curves (demos/data): their rows, x increasing."""
    for name, rows, last in (("115x230", 43, 47.42086945101129),
                             ("150x450", 59, 105.63808319758819)):
        curve = read_curve(DEMOS / f"data/cao2008_plain_weave_bias_{name}.csv")
        assert curve.shape == (rows, 2) and curve[-1, 0] == last


# -- bad input ------------------------------------------------------------------------------

BAD = [
    (shear(table=[[0, 0], [10, 0.005], [8, 0.006]]), "material[2].table[2][0]"),
    (shear(table=[[0, 0], [10, 0.005], [20, 0.004]]), "material[2].table[2][1]"),
    (shear(table=[[0, 0.01], [10, 0.02]]), "material[2].table[0][1]"),
    (shear(table=[[0, 0], [95, 0.02]]), "material[2].table[1][0]"),
    (shear(polynomial={"c1": -0.01}), "material[2].polynomial.c1"),
    (shear(polynomial={"c1": 0.01, "c3": -0.5}), "material[2].polynomial.c3"),
    (shear(polynomial={"c1": 0.05, "c3": 0.2, "c5": -0.3}), "material[2].polynomial.c5"),
    (shear(locking={**LOCKING, "stiff": 0.01}), "material[2].locking.stiff"),
    (shear(locking={**LOCKING, "locking_angle": 95.0}), "material[2].locking.locking_angle"),
    (shear(polynomial=POLYNOMIAL, table=TABLE), "material[2]"),
    (shear(), "material[2]"),
    (shear(polynomial=POLYNOMIAL, families=[1, 3]), "material[2].families"),
    (shear(polynomial=POLYNOMIAL, families=[1, 1]), "material[2].families"),
    (shear(polynomial=POLYNOMIAL, rate={"C": -1.0, "p": 2.0}), "material[2].rate.C"),
]


@pytest.mark.parametrize("material, field", BAD, ids=[b[1] + str(i) for i, b in enumerate(BAD)])
def test_bad_inputs(material, field):
    """Each bad value is a SceneError naming its entry, raised while the scene is read."""
    with pytest.raises(SceneError) as info:
        load_scene(None, None, raw=scene("plane_stress", [fibre(0.0), fibre(90.0), material]))
    assert info.value.field == field, info.value


def test_bad_kinematics_and_two_shear_fractions():
    with pytest.raises(SceneError) as info:
        load_scene(None, None, raw=scene("plane_strain", [fibre(0.0), fibre(90.0),
                                                          shear(polynomial=POLYNOMIAL)]))
    assert info.value.field == "kinematics.kind"
    with pytest.raises(SceneError) as info:
        load_scene(None, None, raw=scene("plane_stress", [fibre(0.0), fibre(90.0),
                                                          shear(polynomial=POLYNOMIAL),
                                                          shear(polynomial=POLYNOMIAL)]))
    assert info.value.field == "material[3].law"
