"""The convergence measures and the stopping rule (fibre_dolfinx.convergence) as numbers."""

import math

import pytest

from fibre_dolfinx.solving.convergence import (
    ROUNDOFF,
    UNBALANCE_AT_ROUNDOFF,
    power,
    ratio,
    record,
    verdict,
)


def test_ratio_of_norms():
    assert ratio(1.0, 4.0) == 0.25
    assert ratio(0.0, 0.0) == 0.0            # nothing to balance at rest
    assert ratio(1.0, 0.0) == math.inf


def test_power_is_eq_c23():
    """n = log ε_i / log ε_{i−1}: a quadratic sequence 1e-2, 1e-4 has n = 2 exactly."""
    assert power(1e-4, 1e-2) == pytest.approx(2.0, rel=1e-15)
    assert power(1e-3, 1e-2) == pytest.approx(1.5, rel=1e-15)
    for eps, previous in [(None, 0.1), (0.1, None), (0.0, 0.1), (0.1, 0.0), (0.1, 1.0)]:
        assert power(eps, previous) is None


def history(*eps_d: float, eps_u: float = 0.0) -> list[dict]:
    out = [record(0, 1.0, [], 1.0, 0.0, None)]
    for i, e in enumerate(eps_d, start=1):
        out.append(record(i, eps_u, [e], 1.0, 0.0, out[-1]))
    return out


def test_record_carries_every_block_and_the_powers():
    first = record(0, 0.5, [], 2.0, 0.0, None)
    second = record(1, 0.25 ** 2, [1e-3, 1e-4], 1.0, 0.0, first)
    assert second["eps_d"] == 1e-3 and second["eps_d_fields"] == [1e-4]
    assert second["power_u"] == pytest.approx(math.log(0.0625) / math.log(0.5), rel=1e-15)
    assert second["power_d"] is None                      # no ε_d at iteration 0


def test_verdicts():
    assert verdict([record(0, 0.0, [], 0.0, 0.0, None)], 1e-9, 1e-9, True) == "at_rest"
    assert verdict(history(), 1e-9, 1e-9, True) is None
    assert verdict(history(1e-3, 1e-12, eps_u=1e-10), 1e-9, 1e-9, True) == "converged"
    assert verdict(history(1e-3, 1e-8, eps_u=1e-10), 1e-9, 1e-9, True) is None
    assert verdict(history(1e-3, math.nan), 1e-9, 1e-9, True) == "diverged"
    # increments stagnating at round-off end the step only with roundoff_stop, and only with
    # a small unbalance: stagnating increments at ε_u = 1e-3 are a tiny step in a stiff,
    # unbalanced state, not a converged one (the re-mapped diaphragm's 57 false stops)
    stagnating = history(1e-3, 0.9 * ROUNDOFF, 0.8 * ROUNDOFF, eps_u=1e-10)
    assert verdict(stagnating, 1e-12, 0.0, True) == "roundoff"
    assert verdict(stagnating, 1e-12, 0.0, False) is None
    unbalanced = history(1e-3, 0.9 * ROUNDOFF, 0.8 * ROUNDOFF, eps_u=1e-3)
    assert verdict(unbalanced, 1e-9, 0.0, True) is None
    at_the_bound = history(1e-3, 0.9 * ROUNDOFF, 0.8 * ROUNDOFF, eps_u=UNBALANCE_AT_ROUNDOFF)
    assert verdict(at_the_bound, 1e-9, 0.0, True) == "roundoff"
    # a state at rest (a rigid motion: tests/test_options.py's rotated clamp) has round-off
    # internal forces, so ε_u is round-off over round-off (0.24 there): its residual, 7e-16
    # of the step's first, is what is balanced
    at_rest = history(1e-3, 0.9 * ROUNDOFF, eps_u=0.24)
    at_rest.append(record(3, 0.24, [0.8 * ROUNDOFF], 7e-16, 0.0, at_rest[-1]))
    assert verdict(at_rest, 1e-9, 0.0, True) == "roundoff"
    halving = history(1e-3, 0.9 * ROUNDOFF, 0.4 * ROUNDOFF, eps_u=1e-10)
    assert verdict(halving, 1e-12, 0.0, True) is None     # still converging: go on
    # divergence: the residual norm grown beyond that multiple of iteration 0's (0: off)
    growing = history(1e-3)
    growing.append(record(2, 0.9, [1e-2], 2e4, 0.0, growing[-1]))
    assert verdict(growing, 1e-9, 1e-9, True) is None
    assert verdict(growing, 1e-9, 1e-9, True, divergence=1e5) is None
    assert verdict(growing, 1e-9, 1e-9, True, divergence=1e4) == "exploded"
    # every block must meet eps_d
    blocks = history(1e-3)
    blocks.append(record(2, 1e-12, [1e-12, 1e-5], 1.0, 0.0, blocks[-1]))
    assert verdict(blocks, 1e-9, 1e-9, True) is None
