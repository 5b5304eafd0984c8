"""Scene options that have no thesis example of their own: rigid clamp rotations, .msh input,
line searches, LU packages and PETSc options from the scene."""

import math

import gmsh
import numpy as np
import pytest
from util import COMM, demo_raw, run_raw

from fibre_dolfinx.scene import DEFAULT_SCENE, read_toml

ROTATING = {
    "title": "rigid rotation",
    "mesh": {"geometry": "rectangle", "params": {"width": 2.0, "height": 1.0, "nx": 4, "ny": 2}},
    "kinematics": {"kind": "plane_stress"},
    "material": [{"law": "elastic_isotropic", "volume_fraction": 0.5, "modulus": 1.0},
                 {"law": "elastic_fibre", "volume_fraction": 0.5, "modulus": 1e3,
                  "angle": 30.0}],
    "bc": [{"where": "x < 1e-12 or x > 2 - 1e-12 or y < 1e-12 or y > 1 - 1e-12",
            "rotation": {"angle": 90.0, "center": [1.0, 0.5]},
            "displacement": {"x": 0.3, "y": -0.2}}],
    "steps": {"count": 2},
    "probe": [{"name": "ux_corner", "type": "displacement", "at": [2.0, 1.0], "component": "x"},
              {"name": "uy_corner", "type": "displacement", "at": [2.0, 1.0], "component": "y"},
              {"name": "strain_max", "type": "field_max", "field": "fibre_strain_1"},
              {"name": "strain_min", "type": "field_min", "field": "fibre_strain_1"},
              {"name": "force", "type": "reaction", "where": "x < 1e-12", "component": "x"}],
}


def test_rigid_rotation_of_a_clamp_is_stress_free(shared_tmp):
    """All boundary nodes move rigidly (90° about (1, 0.5) plus a translation): the inside
    follows rigidly, fibres carry no strain (round-off) and there is no reaction."""
    summary = run_raw(ROTATING, shared_tmp)
    half, full = (s["probes"] for s in summary["steps"])
    for probes, angle, t in ((half, 45.0, 0.5), (full, 90.0, 1.0)):
        c, s = math.cos(math.radians(angle)), math.sin(math.radians(angle))
        X = np.array([1.0, 0.5])                              # corner (2, 1) relative to centre
        expected = np.array([c * X[0] - s * X[1], s * X[0] + c * X[1]]) - X + t * np.array(
            [0.3, -0.2])
        assert abs(probes["ux_corner"] - expected[0]) < 1e-12
        assert abs(probes["uy_corner"] - expected[1]) < 1e-12
        assert max(abs(probes["strain_max"]), abs(probes["strain_min"])) < 1e-12
        assert abs(probes["force"]) < 1e-9


def test_mesh_from_msh_file_equals_the_builder(shared_tmp):
    """The default blank written to .msh by gmsh and read back gives the same answer."""
    path = shared_tmp / "blank.msh"
    if COMM.rank == 0:
        from fibre_dolfinx.mesh import load_builder

        raw = read_toml(DEFAULT_SCENE)
        gmsh.initialize()
        gmsh.option.setNumber("General.Terminal", 0)
        builder = load_builder("mesh.geometry", "rectangle")
        from fibre_dolfinx.spec import validate_table

        builder.build(gmsh, validate_table("p", raw["mesh"]["params"], builder.PARAMS), 2)
        gmsh.write(str(path))
        gmsh.finalize()
    COMM.barrier()
    common = ["steps.count=2", "output.fields=false", "output.plots=false"]
    built = run_raw(read_toml(DEFAULT_SCENE), shared_tmp / "built", common)
    raw = read_toml(DEFAULT_SCENE)
    raw["mesh"] = {"file": str(path)}
    read = run_raw(raw, shared_tmp / "read", common)
    assert read["mesh"]["cells"] == built["mesh"]["cells"] == 300
    for a, b in zip(built["steps"], read["steps"], strict=True):
        for name, value in a["probes"].items():
            assert abs(b["probes"][name] - value) <= 1e-8 * max(1.0, abs(value))


@pytest.mark.parametrize(("line_search", "lu", "extra"), [
    ("bt", "mumps", {}), ("basic", "superlu_dist", {}),
    ("basic", "mumps", {"ksp_type": "gmres", "pc_type": "lu", "ksp_rtol": "1e-14"})])
def test_solver_options_reach_the_same_state(line_search, lu, extra, shared_tmp):
    """Appendix C.3 to machine precision with other line searches, LU packages and PETSc
    options from the scene (and a converged state identical to round-off)."""
    raw = demo_raw("appendix_c3_one_element.toml")
    raw["solver"].update(line_search=line_search, linear_solver=lu, petsc_options=extra,
                         eps_u=1e-13, eps_d=1e-13, max_it=25)
    summary = run_raw(raw, shared_tmp)
    assert summary["status"] == "completed"
    assert abs(summary["steps"][0]["probes"]["u_top"] - 1.088627323651718) < 1e-13
