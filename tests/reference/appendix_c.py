"""Appendix C: the elastic uni-axial fibre model on one linear triangle (tables C.1, C.4, C.26).

Model (written from the thesis, not from fibre_dolfinx):
* eq. C.2: τ = ρ E ℓ² / (2 ρ0 ℓ0⁶) a0a0a0a0 : (C − I) = (ρ/ρ0) E ℓ² ε / ℓ0⁴ a0a0 with
  ε = (ℓ² − ℓ0²)/(2ℓ0²), ℓ = |F·a0|; eq. C.3: σ = R·τ·Rᵀ with R the rotation taking a0 to
  F·a0/ℓ; nodal forces f_a = ∫_V σ · grad_x N_a dV (eq. B.1).
* C.3, plane stress with constant volume: ρ = ρ0, V = V0. C.4, plane strain with the density
  change neglected: ρ = ρ0 but V = J V0 (eq. C.25).
* Three fibre families at 0, +45 and −45 degrees, E = 1 MPa each; node 1 fixed, node 2 on a
  roller (u_y = 0), a force (0.5, 0.5) N (½√2 N at 45°) on node 3 (the reconstruction).
* Newton from u = 0 with the complex-step derivative of the nodal forces (the consistent
  tangent, C.26 in plane strain) or, for C.4, the symmetric tangent of eq. C.20 written out
  in components (the thesis' linearly converging case).

Run ``python3 tests/reference/appendix_c.py`` to print the results beside the thesis'.
"""

from __future__ import annotations

import functools
import sys
from pathlib import Path

import numpy as np

if not __package__:                      # run as a script: import the package
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from reference.newton import (  # noqa: E402
    complex_step_jacobian,
    first_at_machine_precision,
    newton,
    print_table,
    thesis_rows,
)
from reference.triangle import (  # noqa: E402
    GRAD_N,
    V0,
    deformation_gradient,
    inv2,
    nodal_forces,
    rotation_to,
    unit,
)

FAMILIES = [unit(0.0), unit(45.0), unit(-45.0)]
MODULUS = 1.0                                   # MPa, each family
FORCE = np.array([0.0, 0.0, 0.0, 0.0, 0.5, 0.5])
FREE = np.array([2, 4, 5])                      # u2x, u3x, u3y
TOP_X = 4

TABLE_C1_U = [1.750000000000001, 1.216051380773097, 1.030015264088182, 1.058502507917225,
              1.086982862613517, 1.088624189628079, 1.088627323631528, 1.088627323651719,
              1.088627323651718]
TABLE_C1_N = [None, 1.60, 1.83, 1.84, 1.98, 2.03, 2.00, 1.48, 1.00]
C26_SYMMETRIC = np.array([[1.229, 0.717], [0.717, 0.998]])
C26_DENSITY = np.array([[1.125, -0.852], [1.026, -0.777]])
C26_TOTAL = np.array([[2.354, -0.135], [1.743, 0.221]])


def cauchy_stress(F: np.ndarray, density_ratio=1.0) -> np.ndarray:
    """Σ over the families of σ = R·τ·Rᵀ (eq. C.2, C.3), ℓ0 = 1."""
    sigma = np.zeros((2, 2), dtype=F.dtype)
    for a0 in FAMILIES:
        a = F @ a0
        ell = np.sqrt(a @ a)
        strain = (ell ** 2 - 1.0) / 2.0
        tau = density_ratio * MODULUS * ell ** 2 * strain * np.outer(a0, a0)
        R = rotation_to(a0, a / ell)
        sigma = sigma + R @ tau @ R.T
    return sigma


def internal_forces(u: np.ndarray, case: str) -> np.ndarray:
    F = deformation_gradient(u)
    J = F[0, 0] * F[1, 1] - F[0, 1] * F[1, 0]
    volume = V0 if case == "plane_stress" else J * V0      # C.4: V = J V0, ρ = ρ0
    return nodal_forces(cauchy_stress(F), F, volume)


def residual(case: str):
    return lambda u: internal_forces(u, case) - FORCE


def symmetric_tangent(u: np.ndarray) -> np.ndarray:
    """Eq. C.20 with ρ = ρ0 over V = J V0 (plane strain, density change neglected):
    K_(ai)(bj) = ∫ [E/ℓ0⁴ a_i (g_a·a) a_j (g_b·a) + δ_ij g_a·σ·g_b] dV, g_a = grad_x N_a, summed
    over the families (the material part of C.19 with w = N_a e_i, v = N_b e_j)."""
    F = deformation_gradient(u)
    J = np.linalg.det(F)
    g = GRAD_N @ inv2(F)
    sigma = cauchy_stress(F)
    K = np.zeros((6, 6))
    for a0 in FAMILIES:
        a = F @ a0
        column = (g @ a)[:, None] * a[None, :]          # (node a, component i): a_i (g_a·a)
        K += MODULUS * np.outer(column.ravel(), column.ravel())
    K += np.kron(g @ sigma @ g.T, np.eye(2))
    return J * V0 * K


def density_term(u: np.ndarray) -> np.ndarray:
    """The part eq. C.26 adds to C.20: ∫ w∇ : σ tr D dV = (σ·g_a)_i (g_b)_j J V0."""
    F = deformation_gradient(u)
    g = GRAD_N @ inv2(F)
    return np.linalg.det(F) * V0 * np.outer((g @ cauchy_stress(F).T).ravel(), g.ravel())


@functools.lru_cache
def solve(case: str = "plane_stress", tangent: str = "consistent", iterations: int = 12):
    """Newton records (see newton.newton); tangent "consistent" (complex step) or "symmetric"
    (eq. C.20, for the plane-strain case)."""
    jacobian = symmetric_tangent if tangent == "symmetric" else None
    return newton(residual(case), np.zeros(6), FREE, iterations, lambda u: u[TOP_X],
                  jacobian=jacobian)


def c26_blocks() -> dict[str, np.ndarray]:
    """Upper-left (node 1) 2x2 blocks at the converged plane-strain state: the consistent
    tangent (the complex-step derivative), eq. C.20 and the density term; rows are the
    weighting (w) components, columns the increment (v) components."""
    u = solve("plane_strain")[-1]["u"]
    consistent = complex_step_jacobian(lambda v: internal_forces(v, "plane_strain"), u)
    return {"consistent": consistent[:2, :2], "symmetric": symmetric_tangent(u)[:2, :2],
            "density": density_term(u)[:2, :2],
            "consistent_full": consistent,
            "formula_full": symmetric_tangent(u) + density_term(u)}


def linear_ratio(records: list[dict], first: int = 8, last: int = 30) -> np.ndarray:
    """ε_{i+1}/ε_i over iterations first..last (linear convergence: a constant)."""
    eps = [r["eps_d"] for r in records]
    return np.array([b / a for a, b in zip(eps[first:last], eps[first + 1:last + 1],
                                           strict=True)])


if __name__ == "__main__":
    print_table("table C.1 (plane stress, consistent tangent)",
                thesis_rows(solve()), TABLE_C1_U, TABLE_C1_N)
    for tangent in ("consistent", "symmetric"):
        records = solve("plane_strain", tangent, 60)
        k = first_at_machine_precision(records)
        print(f"C.4 plane strain, {tangent} tangent: u = {records[-1]['value']!r}, machine "
              f"precision at iteration {k + 1} (thesis: {10 if tangent == 'consistent' else 40})")
    print("C.4 symmetric tangent, ε ratio:", np.round(linear_ratio(solve("plane_strain",
                                                                          "symmetric", 60)), 3))
    blocks = c26_blocks()
    for name, printed in (("consistent", C26_TOTAL), ("symmetric", C26_SYMMETRIC),
                          ("density", C26_DENSITY)):
        print(f"C.26 {name}: {np.round(blocks[name], 4).tolist()}  thesis {printed.tolist()}")
