"""The kinematic drape as a scene option ([kinematic_drape], fibre_dolfinx.drape_baseline): the
pin-jointed net of a tool mapped onto the blank's cells, beside the FE fields."""

import copy

import numpy as np
from util import COMM, make_problem, run_raw

SCENE = {
    "mesh": {"geometry": "rectangle", "gdim": 3,
             "params": {"width": 40.0, "height": 40.0, "nx": 4, "ny": 4, "pattern": "right"}},
    "kinematics": {"kind": "membrane", "thickness": 1.0},
    "material": [{"law": "elastic_isotropic", "volume_fraction": 0.5, "modulus": 1.0},
                 {"law": "elastic_fibre", "volume_fraction": 0.25, "modulus": 100.0,
                  "angle": 45.0},
                 {"law": "elastic_fibre", "volume_fraction": 0.25, "modulus": 100.0,
                  "angle": -45.0}],
    "bc": [{"where": "x > -1", "fix": ["x", "y", "z"]}],
    # a cylinder (R = 30 mm, axis along y) under the blank's centre, its top at the fabric's
    # lower face: the net of a developable surface has no shear
    "tool": [{"name": "roller", "shape": "cylinder", "params": {"radius": 30.0},
              "axis": [0.0, 1.0, 0.0], "position": [20.0, 20.0, -30.5]}],
    "kinematic_drape": {"tool": "roller"},
}


def cell_values(problem) -> np.ndarray:
    values = problem.kinematic.shear.x.array[: problem.num_owned_cells]
    return np.concatenate(COMM.allgather(values))


def test_the_net_of_a_cylinder_has_no_shear():
    """The ±45° net of a developable cylinder: zero shear to the chord-vs-arc error of the
    net (spacing a = h_e/4 = 2.5 mm on R = 30.5 mm: (a/R)²/12 rad = 0.03°, see
    tests/test_kinematic_drape.py); every cell of the 40 mm blank is reached."""
    problem = make_problem(copy.deepcopy(SCENE))
    values = cell_values(problem)
    assert np.all(np.isfinite(values))
    assert np.max(np.abs(values)) < 0.03


def test_the_net_of_a_sphere_and_its_probe(shared_tmp):
    """On a sphere the net shears (doubly curved); the field is available to field probes
    like any other, and the probe reports the extreme of the cell values."""
    raw = copy.deepcopy(SCENE)
    raw["tool"][0].update(shape="sphere", params={"radius": 30.0},
                          position=[20.0, 20.0, -30.5])
    del raw["tool"][0]["axis"]
    raw["probe"] = [{"name": "kinematic_min", "type": "field_min",
                     "field": "kinematic_shear_angle"}]
    summary = run_raw(raw, shared_tmp, ["output.plots=false"])
    problem = make_problem(raw)
    values = cell_values(problem)
    assert np.nanmin(values) < -1.0                   # sheared, negative as fig. 4.16
    assert abs(summary["steps"][-1]["probes"]["kinematic_min"] - np.nanmin(values)) < 1e-12
