"""The rubber ball of appendix G.3 under enclosed-volume control: through the pressure maximum,
converging to the analytic thin-sphere curve at second order in the element size."""

import contextlib
import itertools
import math

import numpy as np
from util import COMM, DEMOS, demo_raw, run_raw

from fibre_dolfinx import analytic
from fibre_dolfinx.errors import StepFailure
from fibre_dolfinx.runner import Simulation
from fibre_dolfinx.scene import load_scene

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


def one_step_at_half_a_bar(start: float, load_stiffness: bool, out):
    """The thesis' 320-triangle ball with inertia, 0.5 bar in one step from x ↦ (1 + start) x."""
    scene = load_scene(DEMOS / "rubber_ball_0p5bar.toml",
                       [f"solver.load_stiffness={str(load_stiffness).lower()}",
                        "output.plots=false"])
    simulation = Simulation(scene, COMM)
    simulation.problem.start_from(lambda x: start * x)
    with contextlib.suppress(StepFailure):       # the material tangent alone gives up
        simulation.run(out, quiet=True)
    return simulation.summary["steps"][-1]


def test_table_g1_consistent_pressure_tangent(shared_tmp):
    """From a start near the far branch (the ball scaled by 1.5), the consistent tangent
    converges quadratically (ε_d 2.4e-3 → 6.0e-5 → 5.7e-8 → 7e-11, the floor set by the
    inertia-held rigid modes) to the far equilibrium, r = 75.72 mm at node 1 (thesis 77.1 mm;
    smooth sphere 76.0 mm: the 320 flat triangles are stiffer); the material tangent alone
    creeps linearly (ratio ~0.4) and loses the unstable equilibrium again: no convergence in 60
    iterations. From rest, the consistent tangent finds the near branch, r = 51.98 mm (52.2)."""
    far = one_step_at_half_a_bar(0.5, True, shared_tmp / "far")
    assert far["converged"] and len(far["iterations"]) - 1 <= 6
    eps = [r["eps_d"] for r in far["iterations"][1:]]
    assert eps[2] < eps[1] ** 1.5 and eps[3] < eps[2] ** 1.5            # superlinear, ≈ 2
    u = np.array([far["probes"][f"u{c}_node_1"] for c in "xyz"])
    radius = np.linalg.norm(np.array([0.0, 26.286555605956680, 42.532540417601995]) + u)
    assert abs(radius - 75.7212) < 1e-3 and abs(radius / 77.1 - 1) < 0.02
    material = one_step_at_half_a_bar(0.5, False, shared_tmp / "material")
    assert not material["converged"] and len(material["iterations"]) - 1 == 60
    near = one_step_at_half_a_bar(0.0, True, shared_tmp / "near")
    u = np.array([near["probes"][f"u{c}_node_1"] for c in "xyz"])
    radius = np.linalg.norm(np.array([0.0, 26.286555605956680, 42.532540417601995]) + u)
    assert near["converged"] and abs(radius - 51.98) < 0.01
