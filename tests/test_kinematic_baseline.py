"""The kinematic drape as a scene option ([kinematic_drape], fibre_dolfinx.drape_baseline): the
pin-jointed net of a tool mapped onto the blank's cells, beside the FE fields."""

import copy

import numpy as np
from util import COMM, ROLLER_SCENE, make_problem, run_raw


def cell_values(problem) -> np.ndarray:
    values = problem.kinematic.shear.x.array[: problem.num_owned_cells]
    return np.concatenate(COMM.allgather(values))


def test_the_net_of_a_cylinder_has_no_shear():
    """The ±45° net of a developable cylinder: zero shear to the chord-vs-arc error of the
    net (spacing a = h_e/4 = 2.5 mm on R = 30.5 mm: (a/R)²/12 rad = 0.03°, see
    tests/test_kinematic_drape.py); every cell of the 40 mm blank is reached."""
    problem = make_problem(copy.deepcopy(ROLLER_SCENE))
    values = cell_values(problem)
    assert np.all(np.isfinite(values))
    assert np.max(np.abs(values)) < 0.03


def test_the_net_of_a_sphere_and_its_probe(shared_tmp):
    """On a sphere the net shears (doubly curved); the field is available to field probes
    like any other, and the probe reports the extreme of the cell values."""
    raw = copy.deepcopy(ROLLER_SCENE)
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
