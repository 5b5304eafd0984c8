"""Every literate demo runs in its --short mode and writes its JSON; where a demo promises a
table or a figure, the numbers it returns are checked here (the physics behind them is asserted
in the topic tests). Convention: demos/NAME.py has main(out, short) -> dict."""

import math
from pathlib import Path

import pytest
from reference import rubber_ball
from util import COMM, DEMOS, demo_raw, load_demo

from fibre_dolfinx.studies.locking import pin_jointed_shear_angle

# demos that a topic test already runs with its own asserts
RUN_ELSEWHERE = {"trellis_frame_cross": "test_materials_viscous.py",
                 "mckibben_free": "test_mckibben.py", "mckibben_force": "test_mckibben.py",
                 "mckibben_plastic": "test_mckibben.py", "convection_bump": "test_convection.py",
                 "hemisphere_drape": "test_drape.py", "laminate_interfaces": "test_laminate.py",
                 "bias_extension_large_shear": "test_locking_large_shear.py",
                 "dome_forming": "test_dome.py", "double_dome": "test_double_dome.py"}


def check_dome_speed_error(results):
    # --short: two coarse meshes against a finer one over the first 10 mm of the stroke; the
    # speed-error helpers themselves are checked in test_speed_error.py
    rows = results["rows"]
    assert len(rows) == 2 and all(r["closed"] for r in rows)
    assert all(r["samples"] >= 30 and math.isfinite(r["error"]) for r in rows)
    # the profiles differ (piecewise constant on different meshes), by less than the largest
    # shear on the line: a comparison of the same quantity, not of noise
    largest = max(abs(v) for v in results["reference"]["shear_135_deg"] if v is not None)
    assert all(0.0 < r["error"] < largest for r in rows)
    front = {tuple(p) for p in results["pareto_front"]}
    assert front and front <= {(r["element"], r["cells"]) for r in rows}


def check_drape_speed_error(results):
    # --short: LTR on 4 x 4 and 6 x 6 against 8 x 8 over the first 30 % of the stroke; the
    # speed-error helpers themselves are checked in test_speed_error.py
    rows = results["rows"]
    assert [(r["element"], r["n"]) for r in rows] == [("LTR", 4), ("LTR", 6)]
    assert all(r["completed"] and r["samples"] >= 60 for r in rows)
    # the coarse profiles differ from the reference's by less than the largest shear on its
    # line (the same quantity, not noise) and by more than nothing (other meshes)
    largest = max(abs(v) for v in results["reference"]["shear_deg"] if v is not None)
    assert all(0.0 < r["error"] < largest for r in rows)
    # the largest fibre stresses of the coarse meshes within 7-17 % of the reference's
    # (measured): under 100 %, the same quantity compared, not another
    assert all(0.0 <= r["fibre_stress_error"] < 1.0 and r["time_s"] > 0.0 for r in rows)
    front = {tuple(p) for p in results["pareto_front"]}
    assert front and front <= {(r["element"], r["n"]) for r in rows}


def check_diaphragm_forming(results):
    """--short: lay-up A between the diaphragms and in the rubber press, the first 30 % of each
    load path on the coarse meshes of one element size."""
    runs = results["results"]
    assert set(runs) == {"diaphragms A", "rubber press A"}, results["failed"]
    d, p = runs["diaphragms A"], runs["rubber press A"]
    # the frame stays, the pressure reaches its final value at 1 s of the 12 (in the 3.6 s of
    # the shortened path; the ramp λ ↦ amplitude of the scene, read back: round-off)
    raw = demo_raw("diaphragm_forming.toml")
    assert d["pressure_MPa"][-1] == pytest.approx(-raw["load"][0]["pressure"], rel=1e-12)
    assert max(abs(f) for f in d["frame_mm"]) == 0.0
    # the sheet's vertical balance against the closed form p·A (A the quarter disc's polygon:
    # a follower pressure on a sheet whose edges stay in their planes has that resultant):
    # supports + dome + d'Alembert + damping forces, at every step to the solver's tolerance
    # (ε_u ≤ 1e-9 of the internal forces; measured 2e-15)
    assert d["z_balance_relative"] < 1e-9
    # the measures are of the four laminate plies only (the diaphragms have their own
    # materials), their rims at the blank's radius inside the frame's
    assert len(d["contours"]) == len(d["s2_min_MPa"]) == 4
    assert all(0.0 <= f <= 1.0 for f in d["s2_negative_fraction"])
    # the penalty rule keeps the dome's penetration within 1 % of the sheet: the stack's
    # 2 + 4 x 0.2375 mm, the laminate's 0.95 mm in the press
    assert d["dome_penetration_max_mm"] <= 0.01 * 2.95 * (1 + 1e-9)
    assert p["dome_penetration_max_mm"] <= 0.01 * 0.95 * (1 + 1e-9)
    # the comparison the demo promises: the press' mould squeezes the blank, the vacuum draws
    # it over the dome: the press compresses more (measured S2 min −0.81 against −0.19 MPa)
    assert results["comparison"]["A"]["s2_min_overall_MPa"][1] < \
        results["comparison"]["A"]["s2_min_overall_MPa"][0]


def check_appendix_c(results):
    assert abs(results["table_c1"]["ufl"][8]["u"] - 1.088627323651718) < 1e-14
    assert results["c4"]["blocks"]["consistent (C.26)"][1][0] == pytest.approx(1.743, abs=5e-4)


def check_appendix_d3(results):
    assert all(r["tangent_agreement"] < 1e-13 for r in results.values())   # as its test
    assert round(2 * results["ufl"]["plastic_strain"], 2) >= 0.99


def check_appendix_e3(results):
    assert abs(results["reconstructed"]["thesis"][8][1] - 0.844358670901145) < 1e-14


def check_appendix_f3(results):
    sizes = results["eps_d_by_size"]
    assert math.isclose(sizes["1 mm"][4], sizes["10 mm"][4], rel_tol=1e-9)


def check_bias_extension_one_step(results):
    assert results["one_step"]["smallest_element_angle_deg"] < 2.0
    assert len(results["iterations_per_step"][4]) == 4


def check_bias_extension_plastic_rotation(results):
    assert results["rotation_error_mm"] < 1e-9


def check_locking_fig34(results):
    # every case of fig. 3.4 is there; the constraint ratios of the thesis' text
    assert len(results["cases"]) == 14
    assert results["constraint_ratios"]["LTR"] == pytest.approx(0.5)
    assert results["constraint_ratios"]["SQTR_SRI"] == pytest.approx(1.25)


def check_locking_large_elongation(results):
    # locking unaligned LTR stays far above the aligned force up to 15 mm; the aligned central
    # shear follows the pin-jointed net closer for stiffer fibres
    assert min(results["curves"]["LTR right 2x4"]["normalised_at_1_5_10_15mm"]) > 50.0
    gamma = pin_jointed_shear_angle(50.0, 100.0, 15.0)
    deviations = [gamma - row["central_shear_deg"] for row in results["shear"]]
    assert deviations[0] > deviations[-1] > 0.0


def check_locking_refinement(results):
    # the short reference (crossed 8x16 … 32x64) is within 0.2 % of the full study's
    # F_∞ = 1.00608 N (levels 32 … 128: order 0.99, stable to 0.002 % when the coarsest level
    # is dropped); QTR_SRI approaches it from below
    assert abs(results["reference"]["limit"] / 1.00608 - 1.0) < 2e-3
    errors = [r["error"] for r in results["rows"] if r["element"] == "QTR_SRI"]
    assert all(e < 0 for e in errors) and errors == sorted(errors)


def check_locking_speed_error(results):
    # CSV, JSON and the Pareto plot are written (FILES), every run with its timings; nothing
    # is asserted on the timings themselves (each rank measures its own wall time, which
    # varies with the machine's load: which element is fastest is not a reproducible number).
    # What is deterministic, the same on every rank: the force errors against F_∞. On every
    # rung of the structured ladders the SRI quadrilateral, the thesis' best 2D element, is
    # the most accurate (1.1 %, 0.42 %, 1.0 % in --short against its coarse F_∞)
    assert all(set(r) >= {"setup_s", "jit_s", "assemble_s", "solve_s", "total_s"}
               for r in results["rows"])
    ladders: dict = {}
    for r in results["rows"]:
        if "unstructured" not in r["mesh"]:
            ladders.setdefault(r["family"], []).append(r)
    for rows in ladders.values():
        rows.sort(key=lambda r: r["unknowns"])
    best = next(name for name in ladders if name.startswith("QUAD_SRI"))
    for k, row in enumerate(ladders[best]):
        others = [rows[k]["error"] for name, rows in ladders.items() if name != best]
        assert row["error"] < min(others), (k, row, others)


def check_locking_step_size(results):
    # fig. 3.6 ordering on mesh A: CMF > fully integrated > SRI
    steps = {r["element"]: r["largest_step_mm"] for r in results["rows"]}
    assert steps["QTR_CMF"] > steps["QTR"] > steps["QTR_SRI"]


def check_rubber_ball_inflation(results):
    curve = results["curve"]
    top = max(range(len(curve["pressure_MPa"])), key=curve["pressure_MPa"].__getitem__)
    assert abs(curve["stretch"][top] - 1.206) < 0.04             # through the maximum
    assert results["refinement"]["orders"][0] > 1.9
    # the 320-triangle ball at 0.5 bar: the numpy model's far equilibrium (test_inflation.py)
    far = results["table_g1"]["near the far branch, consistent"]
    model = rubber_ball.solve(0.5, True, 7)[-1]["radius"]
    assert far["converged"] and abs(far["radius_mm"][-1] - model) < 1e-8


def check_hemisphere_drape_studies(results):
    """The first 10 mm: a 100 x stiffer fixed penalty penetrates much less (not exactly 100 x:
    the fabric's dynamics and contact zone change with κ; measured 37 x), the rule keeps the
    penetration within 1 % of the thickness, and the predictor changes the path Newton takes,
    not the converged states (the punch force to the solver's tolerance)."""
    penalty = results["penalty"]
    soft, stiff = (penalty[f"fixed {c} x E_t/h_e^2"]["penetration_max_mm"] for c in (0.01, 1.0))
    assert soft / stiff > 10.0
    assert penalty["rule"]["penetration_max_mm"] <= 0.01
    # a lighter fabric (mass scaling 1e3 against the thesis' 1e4) leaves less of the punch
    # force to the d'Alembert force (full stroke: demos/hemisphere_drape.py)
    mass = results["mass"]
    assert mass["1000"]["inertia_share"] < mass["10000"]["inertia_share"]
    newton = results["newton"]
    assert newton["secant, plain penalty"]["punch_force_N"] == pytest.approx(
        newton["last state, plain penalty"]["punch_force_N"], rel=1e-6)


def check_laminate_remap(results):
    """The bump of misaligned fibres slid 15 mm (three 5 mm elements) with a re-map after each
    of 15 steps: every re-map conservative (1e-12: round-off of the sums), the film's force A·τ(v)
    unchanged (1e-9: the solver's tolerance), the peak moved to x = 25 within an element and
    kept above 0.25 of 0.3 (the kernel's peak loss for a bump 0.6 elements wide is 11 %)."""
    remap = results["remap"]
    assert remap["worst_balance"] < 1e-12 and remap["force_deviation"] < 1e-9
    assert abs(remap["peak_x"] - 25.0) <= 5.0 and 0.25 < remap["peak"] <= 0.3


def check_cao_bias_extension(results):
    """--short (coarse meshes, 6 and 8 steps; the analytic calibration, no FE inversion: that
    is test_fabric_shear.py's): the benchmark's calibration and prediction on the measured
    curves.
    * the analytic calibration (eq. 18 and a linear least-squares polynomial) reproduces the
      115 x 230 curve by FE to an RMS misfit below 8 % of its largest force (measured 3.8 %; the
      full demo's FE inversion: 3.3 %), with a slope that stays positive (the law accepted it);
    * the FE is consistent with the benchmark's normalisation: eq. 18 of its own clamp force
      returns the law it was given to 3 % from 5° to 35° in both specimens (measured 2.4 % and
      1.0 %: the coarse steps' interpolation; the full demo 0.6 % and 1.1 %), and its zone C
      follows the pin-jointed net to 0.1° in the 115 x 230 specimen (measured 0.01°);
    * the FE's normalised curves of the two sizes agree to 3 % up to 35° (measured 1.6 %),
      where the measured ones differ by 20 % and more (the data's own disagreement: what limits
      the prediction beyond 35°, the benchmark's statement);
    * the prediction of 150 x 450 is within 15 % per 5° between 10° and 35° (measured 13 %)."""
    c = results["calibrated"]
    slope_min = c["c1"] - 9.0 * c["c3"] ** 2 / (20.0 * c["c5"]) if c["c3"] < 0 else c["c1"]
    assert c["c1"] > 0.0 and slope_min > 0.0
    assert results["fit"] is None and results["misfit"]["rms_relative"] < 0.08
    limits = results["limits"]
    upto35 = [k for k, g in enumerate(limits["bins_deg"]) if g <= 35.0]
    for name in ("115", "150"):
        assert max(abs(limits[f"fe_reduced_over_law_{name}"][k] - 1.0) for k in upto35) < 0.03
    assert max(abs(d) for d in limits["fe_zone_c_minus_net_deg_115"]) < 0.1
    assert max(abs(limits["fe_150_over_115"][k] - 1.0) for k in upto35) < 0.03
    assert max(abs(r - 1.0) for r in limits["measured_150_over_115"]) > 0.2
    bins = results["specimens"]["150x450"]["error_bins"]
    middle = [b for b in bins if b["from_deg"] >= 10.0 and b["to_deg"] <= 35.0]
    assert len(middle) == 5 and all(abs(b["mean_relative_error"]) < 0.15 for b in middle)


def check_hemisphere_drape_fabric(results):
    """--short (the calibrated fabric, the first 4 mm on 5 x 5 elements; the comparison with
    the linear bulk is the full run's): the fabric reaches the stroke, and its z-forces on the
    tools and its d'Alembert force balance at every converged step to the solver's tolerance
    (1e-8 N as tests/test_drape.py; not 0 = 0: the punch carries more than 0.1 N)."""
    assert list(results["variants"]) == ["calibrated fabric"]
    r = results["variants"]["calibrated fabric"]
    assert r["stroke_mm"][-1] == pytest.approx(4.0, rel=1e-12)
    assert max(abs(b) for b in r["z_balance_N"]) < 1e-8
    assert max(abs(p) for p in r["punch_z_N"]) > 0.1
    assert r["punch_force_N"][-1] > 0.0


def check_bending_checks(r):
    """The cantilever's three meshes against the numpy elastica: the finest within 1 %, the
    error falling at order > 1.5 (measured about 4 for the tip deflection); the cost only
    reported (wall times under load: no bound a shared machine could not break)."""
    rows = r["cantilever"]["meshes"]
    assert abs(rows[-1]["error"]) < 0.01 and rows[-1]["order"] > 1.5, rows
    assert r["cost"]["ratio_per_iteration"] > 0.0 and r["cost"]["ratio_per_run"] > 0.0


CHECKS = {"appendix_c_one_element": check_appendix_c,
          "bending_checks": check_bending_checks,
          "cao_bias_extension": check_cao_bias_extension,
          "hemisphere_drape_fabric": check_hemisphere_drape_fabric,
          "diaphragm_forming": check_diaphragm_forming,
          "dome_speed_error": check_dome_speed_error,
          "drape_speed_error": check_drape_speed_error,
          "laminate_remap": check_laminate_remap,
          "appendix_d3_elastoplastic": check_appendix_d3,
          "appendix_e3_orthotropic": check_appendix_e3,
          "appendix_f3_mooney_rivlin": check_appendix_f3,
          "bias_extension_one_step": check_bias_extension_one_step,
          "bias_extension_plastic_rotation": check_bias_extension_plastic_rotation,
          "locking_fig34": check_locking_fig34,
          "locking_large_elongation": check_locking_large_elongation,
          "locking_refinement": check_locking_refinement,
          "locking_speed_error": check_locking_speed_error,
          "locking_step_size": check_locking_step_size,
          "rubber_ball_inflation": check_rubber_ball_inflation,
          "hemisphere_drape_studies": check_hemisphere_drape_studies}
# files a demo promises besides its JSON (figures: non-empty PNGs)
FILES = {"appendix_c_one_element": ["appendix_c_convergence.png"],
         "bias_extension_one_step": ["one_step/shear_angle_map.png"],
         "bias_extension_plastic_rotation": ["fig_2_9.png"],
         "locking_fig34": ["fig34.png"], "locking_large_elongation": ["large_elongation.png"],
         "locking_refinement": ["refinement.png"], "locking_step_size": ["step_size.png"],
         "locking_speed_error": ["speed_error.png", "speed_error.csv"],
         "dome_speed_error": ["dome_speed_error.png", "dome_speed_error.csv"],
         "drape_speed_error": ["drape_speed_error.png", "drape_speed_error.csv"],
         "rubber_ball_inflation": ["ball_pressure_stretch.png"],
         "diaphragm_forming": ["contours.png", "shear_135.png", "s2.png"],
         "cao_bias_extension": ["cao_bias_extension.png"],
         "hemisphere_drape_fabric": ["shear_maps.png", "locking_exceedance.png",
                                     "punch_force.png"]}
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def written(directory, names) -> dict:
    """{name: a non-empty file (a PNG with its signature)} on rank 0, broadcast: rank 0 writes
    the figures, so every rank asserts on what rank 0 sees."""
    found = None
    if COMM.rank == 0:
        found = {}
        for name in names:
            path = directory / name
            head = path.read_bytes()[:8] if path.is_file() else b""
            found[name] = (path.is_file() and path.stat().st_size > 0
                           and (head == PNG_SIGNATURE or not name.endswith(".png")))
    return COMM.bcast(found, root=0)


NAMES = sorted(p.stem for p in DEMOS.glob("*.py") if p.stem not in RUN_ELSEWHERE)


@pytest.mark.parametrize("name", NAMES)
def test_demo_short(name, shared_tmp):
    results = load_demo(name).main(shared_tmp / name, short=True)
    COMM.barrier()                                  # rank 0 may still be writing its files
    jsons = COMM.bcast(sorted(p.name for p in (shared_tmp / name).glob("*.json")), root=0)
    assert jsons, f"{name} wrote no JSON"
    files = written(shared_tmp / name, FILES.get(name, []))
    assert all(files.values()), (name, files)
    assert name in CHECKS, f"demos/{name}.py has no check of its promised numbers"
    CHECKS[name](results)


def test_a_demo_keeps_the_compile_chatter_off_stderr(monkeypatch, capsys):
    """The demos' command line switches INFO logging off (FFCx's lines and setuptools' gcc
    command lines: 40 lines on stderr for appendix_c_one_element.py --short with a cold JIT
    cache before, none after); warnings still print."""
    import logging
    import sys

    from fibre_dolfinx.studies.demo import command_line
    monkeypatch.setattr(sys, "argv", ["demo", "--out", "unused", "--short"])

    def main(out, short):
        logging.getLogger("root").info("x86_64-linux-gnu-gcc -c libffcx_forms_0.c")
        logging.getLogger("ffcx").warning("a warning")
        return {"short": short}
    root, handler = logging.getLogger(), logging.StreamHandler(sys.stderr)
    level = root.level
    root.addHandler(handler)
    root.setLevel(logging.INFO)                  # as setuptools leaves it after a compile
    try:
        assert command_line(main, "test", Path("unused")) == {"short": True}
    finally:
        logging.disable(logging.NOTSET)
        root.removeHandler(handler)
        root.setLevel(level)
    err = capsys.readouterr().err
    assert "gcc" not in err and "a warning" in err
