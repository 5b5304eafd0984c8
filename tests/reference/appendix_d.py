"""Appendix D.3: one linear triangle with an elasto-plastic fibre, 20 N in one step (table D.2).

Model (written from the thesis, not from fibre_dolfinx):
* eq. D.2–D.9 with ℓ0 = 1: ε_p = (ℓ*² − 1)/2, τ◇ = α ε_e = E ℓ² (ℓ² − ℓ*²) / (2 ℓ*⁶)
  (ρ = ρ0: plane stress with constant volume), τ = τ◇ a0a0, σ = R·τ·Rᵀ, f_a = ∫ σ·grad_x N_a dV.
* Elastic while τ◇ ≤ σ_y(ε_p) at the committed ℓ*; otherwise ℓ*² solves τ◇(ℓ*²) = σ_y(ε_p(ℓ*²))
  exactly (bisection, then Newton). Yield stress: Nadai (eq. D.27, table D.1) or linear
  σ_y = σ0 + H ε_p.
* The fibre at 45°, E = 3 GPa; nodes 1 and 2 fixed, node 3 moves horizontally only (one free
  dof, u = u3x, F = [[1, u], [0, 1]]); 20 N on node 3 in one step from the virgin fibre.
* Newton on the one dof with the exact derivative: the complex step goes through the local
  solve (a few Newton steps in complex arithmetic from the real root give ℓ*² + i h dℓ*²/du to
  round-off: the consistent tangent D.26 with its D.25, whatever the hardening law).

Run ``python3 tests/reference/appendix_d.py`` to print table D.2 beside the thesis'.
"""

from __future__ import annotations

import functools
import sys
from pathlib import Path

import numpy as np

if not __package__:                      # run as a script: import the package
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from reference.newton import first_at_machine_precision, newton, print_table, thesis_rows  # noqa: E402
from reference.triangle import V0, deformation_gradient, nodal_forces, rotation_to, unit  # noqa: E402

MODULUS = 3000.0                                 # MPa
A0 = unit(45.0)
FORCE = 20.0                                     # N on node 3, along x
TOP_X = 4

TABLE_D2_U = [0.053333333333333, 0.341389350139047, 0.684642918990075, 0.835619074585799,
              0.856772807043763, 0.857132271864668, 0.857132373407435, 0.857132373407435]
TABLE_D2_N = [None, 4.06, 2.48, 2.16, 2.10, 2.05, 2.25, 1.00]


def nadai(sigma0=30.0, C=100.0, eps0=5e-5, n=0.6):
    """σ_y(ε_p) and dσ_y/dε_p (eq. D.27, D.28; table D.1)."""
    return (lambda ep: sigma0 + C * (eps0 + ep) ** n,
            lambda ep: n * C * (eps0 + ep) ** (n - 1.0))


def linear(sigma0=30.0, H=500.0):
    return lambda ep: sigma0 + H * ep + 0.0 * ep, lambda ep: H + 0.0 * ep


def fibre_stress(ell_sq, s):
    """τ◇ = E ℓ² (ℓ² − ℓ*²) / (2 ℓ*⁶) with s = ℓ*² (eq. D.6, D.7, D.4)."""
    return MODULUS * ell_sq * (ell_sq - s) / (2.0 * s ** 3)


def stress_free_length_sq(ell_sq, s_n: float, hardening) -> complex | float:
    """ℓ*² at the current ℓ²: s_n if elastic, else the root of g(s) = τ◇ − σ_y((s − 1)/2)."""
    sigma_y, slope = hardening
    if fibre_stress(ell_sq.real, s_n) <= sigma_y(0.5 * (s_n - 1.0)):
        return s_n + 0.0 * ell_sq

    def g(s, l2):
        return fibre_stress(l2, s) - sigma_y(0.5 * (s - 1.0))

    def dg(s, l2):
        return (-MODULUS * l2 / (2.0 * s ** 3) - 3.0 * fibre_stress(l2, s) / s
                - 0.5 * slope(0.5 * (s - 1.0)))

    lower, upper = s_n, ell_sq.real                # g(lower) > 0 ≥ g(upper)
    for _ in range(200):                           # bisection to a tight bracket
        middle = 0.5 * (lower + upper)
        lower, upper = (middle, upper) if g(middle, ell_sq.real) > 0.0 else (lower, middle)
        if upper - lower < 1e-12:
            break
    s = 0.5 * (lower + upper)
    for _ in range(4):                             # Newton: real round-off, then the i h part
        s = s - g(s, ell_sq) / dg(s, ell_sq)
    return s


def state(u: np.ndarray, hardening, s_n: float = 1.0):
    F = deformation_gradient(u)
    a = F @ A0
    ell_sq = a @ a
    return F, a, ell_sq, stress_free_length_sq(ell_sq, s_n, hardening)


def internal_forces(u: np.ndarray, hardening) -> np.ndarray:
    F, a, ell_sq, s = state(u, hardening)
    tau = fibre_stress(ell_sq, s) * np.outer(A0, A0)
    R = rotation_to(A0, a / np.sqrt(ell_sq))
    return nodal_forces(R @ tau @ R.T, F, V0)


@functools.lru_cache
def solve(hardening_name: str = "nadai", iterations: int = 12):
    """Newton records, each with the plastic strain ε_p = (ℓ*² − 1)/2 of its iterate."""
    hardening = {"nadai": nadai(), "linear": linear()}[hardening_name]
    external = np.zeros(6)
    external[TOP_X] = FORCE
    records = newton(lambda u: internal_forces(u, hardening) - external, np.zeros(6),
                     np.array([TOP_X]), iterations, lambda u: u[TOP_X])
    for record in records:
        record["plastic_strain"] = 0.5 * (state(record["u"], hardening)[3].real - 1.0)
    return records


if __name__ == "__main__":
    records = solve()
    print_table("table D.2 (Nadai, one step of 20 N)", thesis_rows(records), TABLE_D2_U,
                TABLE_D2_N)
    print(f"plastic strain {records[-1]['plastic_strain']!r}, l*^2/l0^2 - 1 = "
          f"{2 * records[-1]['plastic_strain']:.4f} (thesis: 'reached 0.99'); machine "
          f"precision at iteration {first_at_machine_precision(records) + 1}")
    linear_records = solve("linear")
    print_table("linear hardening, sigma_y = 30 + 500 eps_p", thesis_rows(linear_records))
