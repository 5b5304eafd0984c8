"""Appendix C: the one-element examples of the elastic fibre model (tables C.1, eq. C.26),
against the thesis' printed values and the independent numpy model of tests/reference
(reference.appendix_c: the same triangle written from eq. C.2, C.3, B.1 and C.20, with
complex-step tangents)."""

import numpy as np
import pytest
from reference import appendix_c
from reference.newton import first_at_machine_precision
from util import COMM, demo_raw, run_raw

from fibre_dolfinx.runner import Simulation
from fibre_dolfinx.scene import load_scene
from fibre_dolfinx.studies.analysis import (
    assemble_matrix,
    iterations_to_machine_precision,
    node_block,
    thesis_table,
)

# Table C.1: horizontal displacement of the top node per Newton iteration, and the power n
TABLE_C1_U = appendix_c.TABLE_C1_U
TABLE_C1_N = appendix_c.TABLE_C1_N[:7]                     # the rows before round-off


@pytest.mark.parametrize("tangent", ["ufl", "thesis"])
def test_table_c1(tangent, shared_tmp):
    """Pure Newton from u = 0 reproduces every iterate of table C.1. The thesis prints 15
    decimals; ours agree to round-off: 5e-15 allows a few ulps (2.2e-16 at 1) times the O(10)
    condition number of this element (1.3e-15 measured on 1 and 2 ranks)."""
    summary = run_raw(demo_raw("appendix_c3_one_element.toml"), shared_tmp / tangent,
                      [f"solver.tangent={tangent}"])
    rows = thesis_table(summary["steps"][0]["iterations"], "u_top")
    u = [value for _, value, _ in rows]
    # machine precision at iteration 9 (the table's 9 rows), the round-off stop one or two
    # later: 10 iterates before, 11 on an AMD EPYC (OpenBLAS' last bits)
    assert len(u) <= 11
    assert np.allclose(u[:9], TABLE_C1_U, rtol=0.0, atol=5e-15), u
    # the powers before round-off sets in agree to the 2 printed decimals
    for (_, _, n), n_thesis in zip(rows, TABLE_C1_N, strict=False):
        if n_thesis is None:
            assert n is None
        else:
            assert abs(n - n_thesis) < 0.006, (n, n_thesis)
    # machine precision within 9 iterations (thesis: "reached within four" quadratic ones):
    # a few ulps of the O(1) unknowns (2.2e-16 each); the LU's BLAS sets the last digits
    # (measured 6e-16 with reference BLAS, 1.4e-15 with OpenBLAS): bounded by 1e-14, 45 ulps,
    # which no BLAS's last bits reach, while the iterate before machine precision is ~1e-8 away
    # (table C.1's quadratic tail), so the bound still tells machine precision from one short
    eps_d = [r["eps_d"] for r in summary["steps"][0]["iterations"] if r["iteration"] > 0]
    assert min(eps_d[:9]) < 1e-14


# C.26 as printed: upper-left 2x2 block (node 1) of the tangent at the converged state
C26_SYMMETRIC, C26_DENSITY, C26_TOTAL = (appendix_c.C26_SYMMETRIC, appendix_c.C26_DENSITY,
                                         appendix_c.C26_TOTAL)


def test_plane_strain_tangents(shared_tmp):
    """Appendix C.4: with ρ = ρ0 kept in plane strain the consistent tangent (C.26) converges
    quadratically, the symmetric one (C.20) linearly; both reach the numpy model's state
    (5e-15: a few ulps of u = 1.21; 7e-16 measured). Machine precision (the last iterate that
    a later correction still moves by 1e-14 relative) at the model's iteration: 10 with both
    consistent tangents (the thesis: 10) and 36 with the symmetric one (the thesis: 40); the
    solver stops one or two iterations later, when ε_d stagnates at round-off. The symmetric
    tangent's error ratio ε_i/ε_{i−1} over iterations 9–31 is the model's constant, 0.39
    (0.005: its spread)."""
    raw = demo_raw("appendix_c4_plane_strain.toml")
    results = {t: run_raw(raw, shared_tmp / t, [f"solver.tangent={t}"])
               for t in ("thesis", "ufl", "symmetric")}
    model = {t: appendix_c.solve("plane_strain", "symmetric" if t == "symmetric"
                                 else "consistent", 60) for t in results}
    for tangent, summary in results.items():
        step = summary["steps"][0]
        assert abs(step["probes"]["u_top"] - model[tangent][-1]["value"]) < 5e-15
        expected = first_at_machine_precision(model[tangent]) + 1
        assert iterations_to_machine_precision(step) + 1 == expected, tangent
        # the stop waits for ε_d to stagnate at round-off: + 2 before, + 5 for the symmetric
        # tangent on an AMD EPYC (its linear tail at 0.39 per iteration meets a floor a few
        # ulps higher there); the iteration of machine precision is asserted exactly above
        assert len(step["iterations"]) - 1 <= expected + 6
    assert first_at_machine_precision(model["thesis"]) + 1 == 10
    eps = [r["eps_d"] for r in results["symmetric"]["steps"][0]["iterations"][1:]]
    ratios = np.array([b / a for a, b in zip(eps[8:30], eps[9:31], strict=True)])
    expected = appendix_c.linear_ratio(model["symmetric"], 8, 30)
    assert np.all(np.abs(ratios - expected.mean()) < 0.005), ratios
    assert abs(expected.mean() - 0.39) < 0.005
    consistent = [r for r in results["thesis"]["steps"][0]["iterations"]
                  if r["eps_d"] is not None and 1e-12 < r["eps_d"] < 1e-2]
    assert all(r["power_d"] > 1.8 for r in consistent[1:]), consistent


def test_c26_block(shared_tmp):
    """The 2x2 block of node 1 at the converged plane-strain state, as printed in eq. C.26
    (three decimals: half a unit of the last printed digit; the density part, a difference of
    two printed blocks, one unit), and as the numpy model's complex-step derivative and its
    eq. C.20 give it (1e-12: round-off of O(1) entries)."""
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
    model = appendix_c.c26_blocks()
    assert np.allclose(blocks["thesis"], model["consistent"], rtol=0.0, atol=1e-12)
    assert np.allclose(blocks["symmetric"], model["symmetric"], rtol=0.0, atol=1e-12)
