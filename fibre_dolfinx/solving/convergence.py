"""Convergence measures of Newton's method (eq. 2.48, C.23) and the stopping rule, as pure
functions of numbers: the SNES wrapper computes the norms, these decide.

    ε_u = ||R − F|| / ||R||    the unbalance: free-dof residual over the internal nodal forces
    ε_d = ||Δu|| / ||u||       the displacement norm: the iteration's increment over the total
    n   = log ε_i / log ε_{i−1}   the convergence power (2 for quadratic convergence)
"""

from __future__ import annotations

import math

ROUNDOFF = 1e-13            # ε_d below which increments are at round-off level
# ε_u that a round-off stop may leave: displacements stagnating at round-off accept a step
# only if its unbalance is small too. Without it a step of a tiny increment in a stiff,
# unbalanced state (penalty contact, fibres) has ε_d < 1e-13 at any unbalance: a re-mapped
# diaphragm run accepted 57 steps with ε_u up to 0.95 that way and crept on at increments
# of 5e-11 instead of giving up (docs/laminates.md, "Re-map"). A stress-free state (a rigid
# motion) has round-off internal forces and so a round-off ε_u of order 0.1: there the
# residual is measured against the step's first one instead (verdict). Measured over the
# whole test suite (202 round-off stops, 2 ranks): ε_u ≤ 1.24e-9, or at rest ε_u up to 0.97
# with a residual ≤ 1e-15 of the first: the bound is three decades above either.
UNBALANCE_AT_ROUNDOFF = 1e-6


def ratio(numerator: float, denominator: float) -> float:
    """numerator / denominator for norms: 0/0 = 0 (nothing to balance), x/0 = inf."""
    if denominator > 0.0:
        return numerator / denominator
    return 0.0 if numerator == 0.0 else math.inf


def power(eps: float | None, previous: float | None) -> float | None:
    """n = log ε_i / log ε_{i−1} (eq. C.23); undefined when either is 0, 1 or missing."""
    if eps is None or previous is None or eps <= 0.0 or previous <= 0.0 or previous == 1.0:
        return None
    return math.log(eps) / math.log(previous)


def record(iteration: int, eps_u: float, eps_d: list[float], residual_norm: float,
           bc_residual: float, previous: dict | None) -> dict:
    """The record of one Newton iteration (eps_d: one ε_d per unknown block, none at 0)."""
    previous = previous or {}
    out = {
        "iteration": iteration,
        "eps_u": eps_u,
        "eps_d": eps_d[0] if eps_d else None,
        "power_u": power(eps_u, previous.get("eps_u")),
        "power_d": power(eps_d[0] if eps_d else None, previous.get("eps_d")),
        "residual_norm": residual_norm,
        "bc_residual": bc_residual,
    }
    if len(eps_d) > 1:
        out["eps_d_fields"] = list(eps_d[1:])
    return out


def verdict(history: list[dict], eps_u: float, eps_d: float, roundoff_stop: bool,
            divergence: float = 0.0) -> str | None:
    """Decide after the last record of `history`: "converged" (ε_u ≤ eps_u and every block's
    ε_d ≤ eps_d), "roundoff" (with roundoff_stop: the increments stagnate below ROUNDOFF, no
    longer halving, with ε_u ≤ UNBALANCE_AT_ROUNDOFF or, at rest, the residual that fraction
    of iteration 0's), "diverged" (a non-finite norm),
    "exploded" (with divergence > 0: a residual norm above divergence times that of iteration
    0), "at_rest" (a zero residual at iteration 0), or None (iterate on)."""
    last = history[-1]
    it = last["iteration"]
    if it == 0:
        return "at_rest" if last["residual_norm"] == 0.0 else None
    blocks = [last["eps_d"], *last.get("eps_d_fields", [])]
    values = [last["eps_u"], last["residual_norm"], *blocks]
    if any(not math.isfinite(v) for v in values if v is not None):
        return "diverged"
    if divergence > 0.0 and last["residual_norm"] > divergence * history[0]["residual_norm"]:
        return "exploded"
    worst = max(blocks)
    if last["eps_u"] <= eps_u and worst <= eps_d:
        return "converged"
    previous = history[-2].get("eps_d") if len(history) > 1 else None
    # the unbalance small relative to the internal forces, or (a state at rest, whose internal
    # forces are themselves round-off: ε_u is then round-off over round-off) to the step's
    # first residual
    balanced = (last["eps_u"] <= UNBALANCE_AT_ROUNDOFF or last["residual_norm"]
                <= UNBALANCE_AT_ROUNDOFF * history[0]["residual_norm"])
    if (roundoff_stop and worst < ROUNDOFF and previous is not None and worst >= 0.5 * previous
            and balanced):
        return "roundoff"
    return None
