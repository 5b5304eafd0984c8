"""Appendix C: the one-element examples of the elastic fibre model (tables C.1, eq. C.26)."""

import numpy as np
import pytest
from util import COMM, demo_raw, run_raw

from fibre_dolfinx.analysis import assemble_matrix, node_block, thesis_table
from fibre_dolfinx.runner import Simulation
from fibre_dolfinx.scene import load_scene

# Table C.1: horizontal displacement of the top node per Newton iteration, and the power n
TABLE_C1_U = [1.750000000000001, 1.216051380773097, 1.030015264088182, 1.058502507917225,
              1.086982862613517, 1.088624189628079, 1.088627323631528, 1.088627323651719,
              1.088627323651718]
TABLE_C1_N = [None, 1.60, 1.83, 1.84, 1.98, 2.03, 2.00]     # the rows before round-off


@pytest.mark.parametrize("tangent", ["ufl", "thesis"])
def test_table_c1(tangent, shared_tmp):
    """Pure Newton from u = 0 reproduces every iterate of table C.1. The thesis prints 16
    digits; ours agree to round-off (1e-14 allows a few ulps of the 1e-16 machine precision
    times the O(10) condition number of this element)."""
    summary = run_raw(demo_raw("appendix_c3_one_element.toml"), shared_tmp / tangent,
                      [f"solver.tangent={tangent}"])
    rows = thesis_table(summary["steps"][0]["iterations"], "u_top")
    u = [value for _, value, _ in rows]
    assert len(u) <= 10
    assert np.allclose(u[:9], TABLE_C1_U, rtol=0.0, atol=1e-14), u
    # the powers before round-off sets in agree to the 2 printed decimals
    for (_, _, n), n_thesis in zip(rows, TABLE_C1_N, strict=False):
        if n_thesis is None:
            assert n is None
        else:
            assert abs(n - n_thesis) < 0.006, (n, n_thesis)
    # machine precision within 9 iterations (thesis: "reached within four" quadratic ones)
    eps_d = [r["eps_d"] for r in summary["steps"][0]["iterations"] if r["iteration"] > 0]
    assert min(eps_d[:9]) < 1e-15


# C.26 as printed: upper-left 2x2 block (node 1) of the tangent at the converged state
C26_SYMMETRIC = np.array([[1.229, 0.717], [0.717, 0.998]])
C26_DENSITY = np.array([[1.125, -0.852], [1.026, -0.777]])
C26_TOTAL = np.array([[2.354, -0.135], [1.743, 0.221]])


def test_plane_strain_tangents(shared_tmp):
    """Appendix C.4: with ρ = ρ0 kept in plane strain the consistent tangent (C.26) converges
    quadratically to machine precision in about 10 iterations, the symmetric one (C.20)
    linearly in about 40; both reach the same state."""
    raw = demo_raw("appendix_c4_plane_strain.toml")
    results = {t: run_raw(raw, shared_tmp / t, [f"solver.tangent={t}"])
               for t in ("thesis", "ufl", "symmetric")}
    final = {t: s["steps"][0]["probes"]["u_top"] for t, s in results.items()}
    # 1.211958800936153: an independent numpy model with complex-step tangents (notes)
    for value in final.values():
        assert abs(value - 1.211958800936153) < 1e-13
    its = {t: len(s["steps"][0]["iterations"]) - 1 for t, s in results.items()}
    assert its["thesis"] <= 11 and its["ufl"] <= 11          # thesis: 10 to machine precision
    assert 30 <= its["symmetric"] <= 45                      # thesis: 40
    # linear convergence: a constant error ratio ε_i/ε_{i-1} (0.39 here) over many iterations
    eps = [r["eps_d"] for r in results["symmetric"]["steps"][0]["iterations"][1:]]
    ratios = [b / a for a, b in zip(eps[8:30], eps[9:31], strict=True)]
    assert max(ratios) - min(ratios) < 0.02 and 0.2 < np.mean(ratios) < 0.6, ratios
    consistent = [r for r in results["thesis"]["steps"][0]["iterations"]
                  if r["eps_d"] is not None and 1e-12 < r["eps_d"] < 1e-2]
    assert all(r["power_d"] > 1.8 for r in consistent[1:]), consistent


def test_c26_block(shared_tmp):
    """The 2x2 block of node 1 at the converged plane-strain state, as printed in eq. C.26
    (three decimals: tolerance half a unit of the last printed digit)."""
    scene = load_scene(None, None, raw=demo_raw("appendix_c4_plane_strain.toml"))
    simulation = Simulation(scene, COMM)
    simulation.run(shared_tmp / "c26", quiet=True)
    problem = simulation.problem
    blocks = {}
    for tangent in ("symmetric", "thesis", "ufl"):
        A = assemble_matrix(problem, tangent)
        blocks[tangent] = node_block(A, problem.V, [0.0, 0.0])
        A.destroy()
    assert np.allclose(blocks["symmetric"], C26_SYMMETRIC, atol=5e-4), blocks["symmetric"]
    assert np.allclose(blocks["thesis"] - blocks["symmetric"], C26_DENSITY, atol=1e-3)
    assert np.allclose(blocks["thesis"], C26_TOTAL, atol=5e-4), blocks["thesis"]
    assert np.allclose(blocks["ufl"], blocks["thesis"], rtol=0.0, atol=1e-12)
