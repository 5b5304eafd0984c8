"""Section 2.1: the two examples where standard formulations fail (pure shear, UD tensile test)."""

import math

import numpy as np
from mpi4py import MPI
from util import COMM, demo_raw, run_raw

from fibre_dolfinx.runner import Simulation
from fibre_dolfinx.scene import load_scene


def test_pure_shear_in_one_step(shared_tmp):
    """Sheared by 75 deg in one step, fibres along the frame carry no strain (thesis: 30 % with
    the standard one-step formulation). The fibre strain is a sum of O(1) terms of H = grad u,
    so round-off leaves at most an ulp of 1: ≤ 2.2e-16 (0 and 6e-17 measured on 1 and 2
    ranks). The shear angle to 1e-12 deg (a few ulps of 75; exact measured) and the thickness
    1/cos 75° to 1e-14 mm (a few ulps of 3.86; 1.3e-15 measured)."""
    summary = run_raw(demo_raw("pure_shear_one_element.toml"), shared_tmp)
    probes = summary["steps"][-1]["probes"]
    assert abs(probes["fibre_strain_0deg"]) <= 2.2e-16
    assert abs(probes["fibre_strain_90deg_max"]) <= 2.2e-16
    assert abs(probes["fibre_strain_90deg_min"]) <= 2.2e-16
    assert abs(probes["shear_angle_deg"] + 75.0) < 1e-12     # θ − θ0 (fig. 4.16 convention)
    # constant volume: the thickness grows as 1/det F = 1/cos 75 deg
    assert abs(probes["thickness_mm"] - 1.0 / math.cos(math.radians(75.0))) < 1e-14


def test_tensile_test_100_steps(shared_tmp):
    """100 steps of 5e-5 L without breakdown (ANSYS: 4), and the ply contracts at the clamps."""
    scene = load_scene(None, None, raw=demo_raw("tensile_ud_ply.toml"))
    simulation = Simulation(scene, COMM)
    summary = simulation.run(shared_tmp, quiet=True)
    steps = summary["steps"]
    assert len(steps) == 100 and all(s["converged"] for s in steps)      # no cut-back either
    assert max(len(s["iterations"]) - 1 for s in steps) <= 4
    # every row of nodes is at most as wide as the undeformed ply, and narrower near the clamps
    u, V = simulation.problem.u, simulation.problem.V
    n = V.dofmap.index_map.size_local
    x = V.tabulate_dof_coordinates()[:n]
    ux = u.x.array.reshape(-1, 2)[:n, 0]
    rows = np.round(x[:, 1]).astype(int)
    left = np.full(31, np.inf)
    right = np.full(31, -np.inf)
    for row in range(31):
        on = rows == row
        if np.any(on):
            left[row] = np.min(x[on, 0] + ux[on])
            right[row] = np.max(x[on, 0] + ux[on])
    COMM.Allreduce(MPI.IN_PLACE, left, op=MPI.MIN)
    COMM.Allreduce(MPI.IN_PLACE, right, op=MPI.MAX)
    width = right - left
    assert np.all(width <= 15.0 + 1e-12), width
    assert width[1] < 15.0 - 1e-4 and width[29] < 15.0 - 1e-4       # contraction next to clamps
    # clamp force: the fibres dominate; homogeneous uniaxial stretch λ along the fibres gives
    # the nominal stress ν_f λ E_f (λ² − 1)/2 (the bulk adds ~1e-5 of it; 1e-4 relative)
    lam = 1.0 + 0.15 / 30.0
    expected = 0.5 * 15.0 * lam * 1e5 * (lam ** 2 - 1.0) / 2.0
    force = steps[-1]["probes"]["clamp_force_N"]
    assert abs(force - expected) / expected < 1e-4, (force, expected)

