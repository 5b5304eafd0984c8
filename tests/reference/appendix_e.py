"""Appendix E.3: one linear triangle of an orthotropic material (table E.1).

Model (written from the thesis, not from fibre_dolfinx):
* eq. E.1, E.2: τ = (ρ/2ρ0) (G·⁴I·G) : ⁴E : (C − I) = (ρ/ρ0) G·S·Gᵀ with S = ⁴E : ½(C − I), and
  σ = R·τ·Rᵀ, for a split F = R·G; here R is the polar rotation (any R gives the same σ).
  Plane stress with constant volume: ρ = ρ0, V = V0.
* ⁴E: the plane-stress orthotropic stiffness in the x, y axes, E1 = 10, E2 = 1 MPa,
  ν12 = 0.33 and G12 on the shear strain: on the engineering strain 2E12 (S12 = G12·2E12,
  the textbook law) or, as the thesis' code evidently did, on the tensor strain E12.
* C.3's triangle and supports (node 1 fixed, node 2 on a roller), a force at 45° on node 3.
* Newton from u = 0 with the complex-step tangent (eq. E.13).

Table E.1 is reproduced with G12 = 0.5 MPa on the tensor shear strain and 0.5 N; the stated
inputs (G12 = 0.5 MPa on the engineering strain, 0.75 N) converge to another state. Run
``python3 tests/reference/appendix_e.py`` to print both.
"""

from __future__ import annotations

import functools
import sys
from pathlib import Path

import numpy as np

if not __package__:                      # run as a script: import the package
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from reference.newton import first_at_machine_precision, newton, print_table, thesis_rows  # noqa: E402
from reference.triangle import V0, deformation_gradient, nodal_forces  # noqa: E402

E1, E2, NU12 = 10.0, 1.0, 0.33
FREE = np.array([2, 4, 5])
TOP_X = 4

TABLE_E1_U = [2.834437532386275, 1.905639849410504, 1.344467756660898, 1.003647611982085,
              0.860380926041880, 0.844556443852118, 0.844358701391119, 0.844358670901146,
              0.844358670901145]
TABLE_E1_N = [None, 1.32, 1.29, 1.61, 2.28, 2.10, 2.05, 2.00, 1.05]


def stiffness(G12: float, shear: str) -> np.ndarray:
    """Voigt matrix acting on (E11, E22, E12): the engineering law puts 2·G12 on E12."""
    d = 1.0 - NU12 ** 2 * E2 / E1
    factor = 2.0 if shear == "engineering" else 1.0
    return np.array([[E1 / d, NU12 * E2 / d, 0.0], [NU12 * E2 / d, E2 / d, 0.0],
                     [0.0, 0.0, factor * G12]])


def polar_rotation(F: np.ndarray) -> np.ndarray:
    """R of F = R·U in 2D: the rotation by atan2(F21 − F12, F11 + F22) (complex-step safe)."""
    c, s = F[0, 0] + F[1, 1], F[1, 0] - F[0, 1]
    norm = np.sqrt(c * c + s * s)
    return np.array([[c, -s], [s, c]]) / norm


def cauchy_stress(F: np.ndarray, D: np.ndarray) -> np.ndarray:
    E = 0.5 * (F.T @ F - np.eye(2))
    s = D @ np.array([E[0, 0], E[1, 1], E[0, 1]])
    S = np.array([[s[0], s[2]], [s[2], s[1]]])
    R = polar_rotation(F)
    G = R.T @ F
    tau = G @ S @ G.T                              # ρ = ρ0
    return R @ tau @ R.T


@functools.lru_cache
def solve(G12: float = 0.5, shear: str = "tensor", force: float = 0.5, iterations: int = 12):
    """Newton records for G12 on the `shear` strain and `force` N at 45° on node 3."""
    D = stiffness(G12, shear)
    external = np.zeros(6)
    external[4:] = force / np.sqrt(2.0)

    def residual(u):
        F = deformation_gradient(u)
        return nodal_forces(cauchy_stress(F, D), F, V0) - external
    return newton(residual, np.zeros(6), FREE, iterations, lambda u: u[TOP_X])


if __name__ == "__main__":
    records = solve()
    print_table("table E.1 (G12 = 0.5 MPa on the tensor shear strain, 0.5 N)",
                thesis_rows(records), TABLE_E1_U, TABLE_E1_N)
    print(f"machine precision at iteration {first_at_machine_precision(records) + 1}")
    stated = solve(0.5, "engineering", 0.75)
    print_table("stated inputs (G12 = 0.5 MPa on the engineering shear strain, 0.75 N)",
                thesis_rows(stated))
