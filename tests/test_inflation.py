"""The rubber ball of appendix G.3 under enclosed-volume control: through the pressure maximum,
converging to the analytic thin-sphere curve at second order in the element size."""

import itertools
import math

import numpy as np
from util import demo_raw, run_raw

from fibre_dolfinx import analytic

BALL = {"g1": 3.0, "g2": 1.0, "radius": 50.0, "thickness": 3.0}


def pressure_curve(n: int, out, ratio: float = 2.5, steps: int = 10):
    """(stretch from the enclosed volume, FE pressure, analytic pressure) per step."""
    summary = run_raw(demo_raw("rubber_ball_inflation.toml"), out,
                      [f"mesh.params.n={n}", f"load.0.volume_ratio={ratio}",
                       f"steps.count={steps}", "output.fields=false", "output.plots=false"])
    assert all(s["converged"] for s in summary["steps"])
    v0 = summary["steps"][0]["initial_probes"]["volume_mm3"]
    lam = np.array([(s["probes"]["volume_mm3"] / v0) ** (1 / 3) for s in summary["steps"]])
    p = np.array([s["probes"]["pressure_MPa"] for s in summary["steps"]])
    return lam, p, analytic.sphere_pressure_mooney_rivlin(lam, **BALL)


def test_volume_control_passes_the_pressure_maximum(shared_tmp):
    """The volume ramps to 2.5 V0 (λ = 1.36): the pressure rises to its maximum (analytic
    1.038 bar at λ = 1.206) and falls again; the volume follows its ramp exactly."""
    lam, p, _ = pressure_curve(8, shared_tmp)
    top = int(np.argmax(p))
    assert 0 < top < len(p) - 1                            # an interior maximum
    assert abs(lam[top] - 1.206) < 0.04 and abs(p[top] / 0.10380 - 1) < 0.02
    expected = (1.0 + 1.5 * np.arange(1, 11) / 10) ** (1 / 3)
    assert np.max(np.abs(lam - expected)) < 1e-9           # g(u) = target to solver tolerance


def test_discrete_curve_converges_at_second_order(shared_tmp):
    """p_FE/p_analytic − 1 on the whole curve: 4.2 %, 1.06 %, 0.27 % at 4, 8, 16 divisions of
    an octant edge, i.e. order 2.0 (flat triangles on a sphere: O(h²) geometry error)."""
    errors = []
    for n in (4, 8, 16):
        _, p, exact = pressure_curve(n, shared_tmp / f"n{n}")
        errors.append(np.max(np.abs(p / exact - 1.0)))
    rates = [math.log(a / b, 2) for a, b in itertools.pairwise(errors)]
    assert errors[-1] < 0.004 and all(r > 1.9 for r in rates), (errors, rates)
