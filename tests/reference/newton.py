"""Newton's method as the thesis' tables report it, with exact (complex-step) derivatives.

* ``complex_step_jacobian(residual, u)``: J_ij = Im r_i(u + i h e_j) / h with h = 1e-30. For a
  residual written with analytic operations only (+, −, ×, /, sqrt, powers, matrix inverses) it
  is the exact derivative to round-off: there is no subtraction, so no cancellation error.
* ``newton(...)``: pure Newton from a start vector, Dirichlet values imposed on the first
  increment (the increment of a prescribed dof is g − u), one record per iteration with the
  tabulated value, ε_d = ||Δu|| / ||u|| (all dofs, 2-norm; eq. C.22) and the power
  n_i = log ε_i / log ε_{i−1} (eq. C.23).
* ``thesis_rows(records)``: (iteration, value, n) with the power of the *next* iteration on
  each row, as tables C.1, D.2, E.1 and F.1 print it.
"""

from __future__ import annotations

import math

import numpy as np

STEP = 1e-30


def complex_step_jacobian(residual, u: np.ndarray) -> np.ndarray:
    """dr/du at u, column by column."""
    columns = []
    for j in range(len(u)):
        probe = u.astype(complex)
        probe[j] += 1j * STEP
        columns.append(np.imag(residual(probe)) / STEP)
    return np.array(columns).T


def power(eps: float, previous: float | None) -> float | None:
    if previous is None or eps <= 0.0 or previous <= 0.0 or previous == 1.0:
        return None
    return math.log(eps) / math.log(previous)


def newton(residual, u0: np.ndarray, free: np.ndarray, iterations: int, value, *,
           jacobian=None, prescribed: dict[int, float] | None = None,
           after_iteration=None) -> list[dict]:
    """Pure Newton: K Δu = −r on the free dofs, Δu = g − u on the prescribed ones, Δu = 0 on
    the other fixed dofs. `residual(u)` is the out-of-balance force vector (internal minus
    external); `jacobian(u)` defaults to its complex-step derivative; `value(u)` is what the
    table shows. `after_iteration(u)` runs after each update (e.g. to commit a local state)."""
    jacobian = jacobian or (lambda v: complex_step_jacobian(residual, v))
    prescribed = prescribed or {}
    u = np.array(u0, dtype=float)
    records, previous = [], None
    for k in range(1, iterations + 1):
        r, K = residual(u).real, jacobian(u)
        du = np.zeros_like(u)
        for dof, g in prescribed.items():
            du[dof] = g - u[dof]
        rhs = -(r + K @ du)
        du[free] = np.linalg.solve(K[np.ix_(free, free)], rhs[free])
        u = u + du
        if after_iteration is not None:
            after_iteration(u)
        eps = np.linalg.norm(du) / np.linalg.norm(u)
        records.append({"iteration": k, "u": u.copy(), "value": value(u), "eps_d": eps,
                        "power_d": power(eps, previous)})
        previous = eps
    return records


def thesis_rows(records: list[dict]) -> list[tuple[int, float, float | None]]:
    rows = []
    for k, record in enumerate(records):
        n_next = records[k + 1]["power_d"] if k + 1 < len(records) else None
        rows.append((record["iteration"], record["value"], n_next))
    return rows


def first_at_machine_precision(records: list[dict], tol: float = 1e-14) -> int:
    """The first iterate k that no later correction changes by more than `tol` relative
    (ε_d,k+1 < tol): the last row of a table whose digits still move (0-based index)."""
    return next(i for i, r in enumerate(records) if r["eps_d"] < tol)


def print_table(title: str, rows, thesis_u=None, thesis_n=None) -> None:
    print(title)
    print(f"{'it':>3} {'model':>19} {'thesis':>19} {'diff':>9} {'n':>5} {'n thesis':>8}")
    for k, (it, u, n) in enumerate(rows):
        ref = thesis_u[k] if thesis_u is not None and k < len(thesis_u) else None
        ref_n = thesis_n[k] if thesis_n is not None and k < len(thesis_n) else None
        print(f"{it:3d} {u:19.15f} "
              + (f"{ref:19.15f} {u - ref:9.1e}" if ref is not None else f"{'':19} {'':9}")
              + f" {'-' if n is None else format(n, '.2f'):>5}"
              + f" {'-' if ref_n is None else format(ref_n, '.2f'):>8}")
