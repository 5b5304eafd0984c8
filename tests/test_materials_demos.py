"""The material-library demos run in their --short mode, write their JSON and print the
tables they promise (the physics is asserted in test_materials_*.py; this keeps the literate
scripts from rotting)."""

import math

import pytest
from test_materials_viscous import load_demo


@pytest.mark.parametrize("name, json_name", [
    ("appendix_d3_elastoplastic", "appendix_d3.json"),
    ("appendix_e3_orthotropic", "appendix_e3.json"),
    ("appendix_f3_mooney_rivlin", "appendix_f3.json"),
    ("bias_extension_one_step", "bias_extension_one_step.json"),
    ("bias_extension_plastic_rotation", "bias_extension_plastic_rotation.json"),
])
def test_demo_short(name, json_name, shared_tmp):
    results = load_demo(name).main(shared_tmp / name, short=True)
    assert (shared_tmp / name / json_name).is_file()
    if name == "appendix_d3_elastoplastic":
        assert all(r["tangent_agreement"] < 1e-10 for r in results.values())
        assert round(2 * results["ufl"]["plastic_strain"], 2) >= 0.99
    elif name == "appendix_e3_orthotropic":
        assert abs(results["reconstructed"]["thesis"][8][1] - 0.844358670901145) < 1e-14
    elif name == "appendix_f3_mooney_rivlin":
        sizes = results["eps_d_by_size"]
        assert math.isclose(sizes["1 mm"][4], sizes["10 mm"][4], rel_tol=1e-9)
    elif name == "bias_extension_one_step":
        assert results["one_step"]["smallest_element_angle_deg"] < 2.0
        assert len(results["iterations_per_step"][4]) == 4
    else:
        assert results["rotation_error_mm"] < 1e-9
