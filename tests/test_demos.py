"""Every literate demo runs in its --short mode and writes its JSON; where a demo promises a
table or a figure, the numbers it returns are checked here (the physics behind them is asserted
in the topic tests). Convention: demos/NAME.py has main(out, short) -> dict."""

import math

import pytest
from util import DEMOS, load_demo

# demos that a topic test already runs with its own asserts
RUN_ELSEWHERE = {"trellis_frame_cross": "test_materials_viscous.py",
                 **{f"locking_{name}": "test_elements_demos.py" for name in
                    ("fig34", "refinement", "large_elongation", "step_size", "speed_error")}}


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


def check_rubber_ball_inflation(results):
    curve = results["curve"]
    top = max(range(len(curve["pressure_MPa"])), key=curve["pressure_MPa"].__getitem__)
    assert abs(curve["stretch"][top] - 1.206) < 0.04             # through the maximum
    assert results["refinement"]["orders"][0] > 1.9
    far = results["table_g1"]["near the far branch, consistent"]
    assert far["converged"] and abs(far["radius_mm"][-1] - 75.7212) < 1e-3


CHECKS = {"appendix_c_one_element": check_appendix_c,
          "appendix_d3_elastoplastic": check_appendix_d3,
          "appendix_e3_orthotropic": check_appendix_e3,
          "appendix_f3_mooney_rivlin": check_appendix_f3,
          "bias_extension_one_step": check_bias_extension_one_step,
          "bias_extension_plastic_rotation": check_bias_extension_plastic_rotation,
          "rubber_ball_inflation": check_rubber_ball_inflation}
NAMES = sorted(p.stem for p in DEMOS.glob("*.py") if p.stem not in RUN_ELSEWHERE)


@pytest.mark.parametrize("name", NAMES)
def test_demo_short(name, shared_tmp):
    results = load_demo(name).main(shared_tmp / name, short=True)
    assert list((shared_tmp / name).glob("*.json")), f"{name} wrote no JSON"
    assert name in CHECKS, f"demos/{name}.py has no check of its promised numbers"
    CHECKS[name](results)
