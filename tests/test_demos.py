"""Every literate demo runs in its --short mode and writes its JSON; where a demo promises a
table or a figure, the numbers it returns are checked here (the physics behind them is asserted
in the topic tests). Convention: demos/NAME.py has main(out, short) -> dict."""

import math

import pytest
from util import COMM, DEMOS, load_demo

from fibre_dolfinx.locking import pin_jointed_shear_angle

# demos that a topic test already runs with its own asserts
RUN_ELSEWHERE = {"trellis_frame_cross": "test_materials_viscous.py",
                 "mckibben_free": "test_mckibben.py", "mckibben_force": "test_mckibben.py",
                 "mckibben_plastic": "test_mckibben.py", "convection_bump": "test_convection.py",
                 "laminate_studies": "test_laminate.py", "hemisphere_drape": "test_drape.py"}


def check_appendix_c(results):
    assert abs(results["table_c1"]["ufl"][8]["u"] - 1.088627323651718) < 1e-14
    assert results["c4"]["blocks"]["consistent (C.26)"][1][0] == pytest.approx(1.743, abs=5e-4)


def check_appendix_d3(results):
    assert all(r["tangent_agreement"] < 1e-10 for r in results.values())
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
    # CSV, JSON and the Pareto plot are written (FILES); the SRI quadrilateral, the thesis'
    # best 2D element, is on the Pareto front
    assert any(r["element"] == "QUAD_SRI" for r in results["pareto_front"])
    assert all(set(r) >= {"setup_s", "jit_s", "assemble_s", "solve_s", "total_s"}
               for r in results["rows"])


def check_locking_step_size(results):
    # fig. 3.6 ordering on mesh A: CMF > fully integrated > SRI
    steps = {r["element"]: r["largest_step_mm"] for r in results["rows"]}
    assert steps["QTR_CMF"] > steps["QTR"] > steps["QTR_SRI"]


def check_rubber_ball_inflation(results):
    curve = results["curve"]
    top = max(range(len(curve["pressure_MPa"])), key=curve["pressure_MPa"].__getitem__)
    assert abs(curve["stretch"][top] - 1.206) < 0.04             # through the maximum
    assert results["refinement"]["orders"][0] > 1.9
    far = results["table_g1"]["near the far branch, consistent"]
    assert far["converged"] and abs(far["radius_mm"][-1] - 75.7212) < 1e-3


def check_hemisphere_drape_studies(results):
    """The first 10 mm: a 100 x stiffer fixed penalty penetrates much less (not exactly 100 x:
    the fabric's dynamics and contact zone change with κ; measured 37 x), the rule keeps the
    penetration within 1 % of the thickness, and the predictor changes the path Newton takes,
    not the converged states (the punch force to the solver's tolerance)."""
    penalty = results["penalty"]
    soft, stiff = (penalty[f"fixed {c} x E_t/h_e^2"]["penetration_max_mm"] for c in (0.01, 1.0))
    assert soft / stiff > 10.0
    assert penalty["rule"]["penetration_max_mm"] <= 0.01
    newton = results["newton"]
    assert newton["secant, plain penalty"]["punch_force_N"] == pytest.approx(
        newton["last state, plain penalty"]["punch_force_N"], rel=1e-6)


CHECKS = {"appendix_c_one_element": check_appendix_c,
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
# files a demo promises besides its JSON
FILES = {"locking_fig34": ["fig34.png"], "locking_large_elongation": ["large_elongation.png"],
         "locking_refinement": ["refinement.png"], "locking_step_size": ["step_size.png"],
         "locking_speed_error": ["speed_error.png", "speed_error.csv"]}
NAMES = sorted(p.stem for p in DEMOS.glob("*.py") if p.stem not in RUN_ELSEWHERE)


@pytest.mark.parametrize("name", NAMES)
def test_demo_short(name, shared_tmp):
    results = load_demo(name).main(shared_tmp / name, short=True)
    assert list((shared_tmp / name).glob("*.json")), f"{name} wrote no JSON"
    COMM.barrier()                                  # rank 0 may still be writing its figures
    assert all((shared_tmp / name / file).is_file() for file in FILES.get(name, [])), name
    assert name in CHECKS, f"demos/{name}.py has no check of its promised numbers"
    CHECKS[name](results)
