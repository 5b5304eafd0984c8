"""Appendices D.3, E.3, F.3: the one-element examples of the material library (tables D.2, E.1,
F.1), with both the UFL and the thesis' tangents.

The setups were reconstructed (the figures are lost) with an independent numpy model (complex-
step tangents); its iterates are quoted below as MODEL_* and reproduce the thesis' tables (D.2 to
10 significant digits, E.1 and F.1 to all 15 with the thesis' own inputs, see the demos).
"""

import copy

import numpy as np
import pytest
from mpi4py import MPI
from util import COMM, demo_raw, run_raw

from fibre_dolfinx.analysis import (
    iterations_to_machine_precision,
    tangent_agreement,
    thesis_table,
)
from fibre_dolfinx.runner import Simulation
from fibre_dolfinx.scene import load_scene

# Table D.2 and the numpy model of the reconstructed setup (pure Newton, exact local solve)
TABLE_D2_U = [0.053333333333333, 0.341389350139047, 0.684642918990075, 0.835619074585799,
              0.856772807043763, 0.857132271864668, 0.857132373407435]
TABLE_D2_N = [None, 4.06, 2.48, 2.16, 2.10, 2.05]
MODEL_D3_U = [0.053333333333333, 0.341389350139047, 0.684642918991266, 0.835619074586107,
              0.856772807064051, 0.857132271909804, 0.857132373453156]
# Table E.1 (reproduced with the reconstructed inputs G12 = 0.25 MPa, 0.5 N)
TABLE_E1_U = [2.834437532386275, 1.905639849410504, 1.344467756660898, 1.003647611982085,
              0.860380926041880, 0.844556443852118, 0.844358701391119, 0.844358670901146,
              0.844358670901145]
TABLE_E1_N = [None, 1.32, 1.29, 1.61, 2.28, 2.10, 2.05]
# the stated inputs G12 = 0.5 MPa, 0.75 N, with G12 on the engineering shear strain (model)
MODEL_E3_STATED_U = [2.130335955019771, 1.428954263547075, 1.028124364063341,
                     0.855496046465752, 0.830446769346769, 0.830051720951278,
                     0.830051622484574, 0.830051622484568]
# Table F.1 (the thesis' 7-digit rule), and the numpy model with the exact 4-point rule
TABLE_F1_U = [-0.260686309183553, -0.244368257447417, -0.255314031414305, -0.253851874881629,
              -0.253774065876776, -0.253774005340125, -0.253774005340036]
TABLE_F1_N = [None, 1.06, 2.18, 1.80, 2.07, 1.88]
MODEL_F3_U = [-0.260686309194218, -0.244368257512043, -0.255314031150191, -0.253851874579828,
              -0.253774065576070, -0.253774005039416, -0.253774005039328]


def iterates(summary, probe):
    return thesis_table(summary["steps"][0]["iterations"], probe)


def check_powers(rows, thesis_n):
    """The powers before round-off agree with the thesis' two printed decimals."""
    for (_, _, n), n_thesis in zip(rows, thesis_n, strict=False):
        assert (n is None) if n_thesis is None else abs(n - n_thesis) < 0.011, (n, n_thesis)


@pytest.mark.parametrize("tangent", ["ufl", "thesis"])
def test_table_d2(tangent, shared_tmp):
    """One step from the virgin fibre to ε_p = 0.498 (ℓ*²/ℓ0² − 1 = 0.996, the thesis' "0.99"):
    every iterate as the numpy model to 1e-13 (the UFL route adds the round-off of one local
    Newton step), the thesis' table D.2 to 1e-10 (the converged values differ by 4.6e-11,
    a detail of the thesis' local solver that the model could not recover), its powers, and
    machine precision within 8 iterations."""
    summary = run_raw(demo_raw("appendix_d3_elastoplastic.toml"), shared_tmp / tangent,
                      [f"solver.tangent={tangent}"])
    rows = iterates(summary, "u_top")
    u = np.array([value for _, value, _ in rows])
    assert np.allclose(u[:7], MODEL_D3_U, rtol=0.0, atol=1e-13), u
    assert np.allclose(u[:7], TABLE_D2_U, rtol=0.0, atol=1e-10), u
    check_powers(rows, TABLE_D2_N)
    assert iterations_to_machine_precision(summary["steps"][0]) <= 8
    plastic = summary["steps"][0]["probes"]["plastic_strain"]
    assert abs(plastic - 0.49803765254977306) < 1e-12      # the numpy model
    assert round(2.0 * plastic, 2) >= 0.99                  # ℓ*²/ℓ0² − 1: the thesis "0.99"


@pytest.mark.parametrize("derivative", [', derivative = "60*(5e-5 + ep)**(-0.4)"', ""],
                         ids=["explicit", "derived"])
def test_d3_hardening_formula(shared_tmp, derivative):
    """Nadai's law entered as a formula in the plastic strain (any UFL-expressible hardening
    law), with its derivative written out or left to UFL, gives the same Newton iterates with
    the D.26 tangent (which uses dσ_y/dε_p) as the numpy model."""
    formula = ('material.0.hardening={ type = "expression", sigma_y = "30 + 100*(5e-5 + ep)**0.6"'
               f'{derivative} }}')
    summary = run_raw(demo_raw("appendix_d3_elastoplastic.toml"), shared_tmp / "formula",
                      [formula, "solver.tangent=thesis"])
    u = np.array([value for _, value, _ in iterates(summary, "u_top")])
    assert np.allclose(u[:7], MODEL_D3_U, rtol=0.0, atol=1e-13), u


def test_d3_consistent_tangent_and_membrane(shared_tmp):
    """At the converged, yielding state of D.3 the thesis' D.26 (with D.25's denominator as
    D.22-D.23 give it) equals ufl.derivative of the implicit-function residual; and the same
    test on a membrane triangle standing in the xz-plane gives the same iterates."""
    raw = demo_raw("appendix_d3_elastoplastic.toml")
    simulation = Simulation(load_scene(None, None, raw=raw), COMM)
    simulation.run(shared_tmp / "plane", quiet=True)
    problem = simulation.problem
    problem.before_assembly()
    yielding = problem.laws[0][1].state["yielding"].x.array
    assert COMM.allreduce(float(yielding.sum()), op=MPI.SUM) == 1.0
    assert tangent_agreement(problem, "thesis") < 1e-10

    membrane = copy.deepcopy(raw)
    membrane["mesh"]["nodes"] = [[x, 0.0, y] for x, y in raw["mesh"]["nodes"]]
    membrane["kinematics"]["kind"] = "membrane"
    fraction = membrane["material"][0]
    del fraction["angle"]
    fraction["direction"] = [1.0, 0.0, 1.0]
    membrane["bc"] = [{"point": [0.0, 0.0, 0.0], "fix": ["x", "y", "z"]},
                      {"point": [1.0, 0.0, 0.0], "fix": ["x", "y", "z"]},
                      {"point": [0.5, 0.0, 1.0], "fix": ["y", "z"]}]
    membrane["load"][0].update(at=[0.5, 0.0, 1.0], force=[20.0, 0.0, 0.0])
    membrane["probe"][0]["at"] = [0.5, 0.0, 1.0]
    summary = run_raw(membrane, shared_tmp / "membrane")
    u = np.array([value for _, value, _ in iterates(summary, "u_top")])
    assert np.allclose(u[:7], MODEL_D3_U, rtol=0.0, atol=1e-13), u


@pytest.mark.parametrize("tangent", ["ufl", "thesis"])
def test_table_e1(tangent, shared_tmp):
    """The reconstructed inputs (G12 = 0.25 MPa on the engineering shear strain = the thesis'
    0.5 MPa on the tensor one, 0.5 N) reproduce all 9 iterates of table E.1 to round-off
    (1e-14, as table C.1) and its powers; the stated inputs (G12 = 0.5 MPa, 0.75 N) converge
    quadratically to machine precision as well, with the iterates of the numpy model."""
    raw = demo_raw("appendix_e3_orthotropic.toml")
    summary = run_raw(raw, shared_tmp / tangent, [f"solver.tangent={tangent}"])
    rows = iterates(summary, "u_top")
    u = np.array([value for _, value, _ in rows])
    assert np.allclose(u[:9], TABLE_E1_U, rtol=0.0, atol=1e-14), u
    check_powers(rows, TABLE_E1_N)
    assert iterations_to_machine_precision(summary["steps"][0]) <= 9

    force = 0.75 / np.sqrt(2.0)
    stated = run_raw(raw, shared_tmp / f"stated_{tangent}", [
        f"solver.tangent={tangent}", "material.0.G12=0.5", f"load.0.force=[{force!r}, {force!r}]"])
    u = np.array([value for _, value, _ in iterates(stated, "u_top")])
    assert np.allclose(u[:8], MODEL_E3_STATED_U, rtol=0.0, atol=1e-14), u
    assert iterations_to_machine_precision(stated["steps"][0]) <= 9


@pytest.mark.parametrize("tangent", ["ufl", "thesis"])
def test_table_f1(tangent, shared_tmp):
    """The rubber cube with the thesis' 4-point rule at 7-digit abscissae (a custom rule of the
    scene): every iterate of table F.1 to round-off (15 printed digits; 2e-15 ~ a few ulps of
    0.25); with dolfinx's exact rule instead, the numpy model with that rule to 1e-13 (3.0e-10
    off the table at convergence); the powers, machine precision within 8 iterations; and a
    10 mm cube compressed by 5 mm converges in exactly the same way (iterates x 10, the same ε_d
    to 1e-6 relative while ε_d > 1e-9, above the round-off of ~1e-16 times the condition)."""
    raw = demo_raw("appendix_f3_mooney_rivlin.toml")
    summary = run_raw(raw, shared_tmp / tangent, [f"solver.tangent={tangent}"])
    rows = iterates(summary, "u_node1")
    u = np.array([value for _, value, _ in rows])
    assert np.allclose(u[:7], TABLE_F1_U, rtol=0.0, atol=2e-15), u
    exact_rule = copy.deepcopy(raw)
    del exact_rule["element"]["quadrature_points"], exact_rule["element"]["quadrature_weights"]
    exact = iterates(run_raw(exact_rule, shared_tmp / f"{tangent}_exact",
                             [f"solver.tangent={tangent}"]), "u_node1")
    assert np.allclose([v for _, v, _ in exact][:7], MODEL_F3_U, rtol=0.0, atol=1e-13)
    check_powers(rows, TABLE_F1_N)
    assert iterations_to_machine_precision(summary["steps"][0]) <= 8
    if tangent == "thesis":
        return
    big = copy.deepcopy(raw)
    big["mesh"]["nodes"] = [[10.0 * c for c in node] for node in raw["mesh"]["nodes"]]
    big["bc"][0]["where"] = "isclose(z, 0.0)"
    big["bc"][1].update(where="isclose(z, 10.0)", displacement={"z": -5.0})
    big["probe"][0]["at"] = [5.0, 0.0, 5.0]
    scaled = run_raw(big, shared_tmp / "big")
    u_big = np.array([value for _, value, _ in iterates(scaled, "u_node1")])
    assert np.allclose(u_big[:7], 10.0 * u[:7], rtol=1e-12, atol=0.0)
    eps = [r["eps_d"] for r in summary["steps"][0]["iterations"][1:]]
    eps_big = [r["eps_d"] for r in scaled["steps"][0]["iterations"][1:]]
    for a, b in zip(eps, eps_big, strict=False):
        if a > 1e-9:
            assert abs(b / a - 1.0) < 1e-6, (a, b)
