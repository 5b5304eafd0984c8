"""Section 2.6.1: the bias extension of a +-45 deg fabric in one step, and with elasto-plastic
stitches while the clamps turn the specimen by 90 deg (figs. 2.5, 2.6, 2.9).

What the thesis states and what our reconstruction (demos/bias_extension_*.toml) gives:
  one step: "initially converges slowly ... after 8 iterations it shows quadratic convergence"
    — reproduced: ε_d falls slowly for 8 iterations, then ε_k+1 ≈ 200 ε_k² (quadratic, with the
    constant of the 1000:1 fibre/bulk stiffness ratio) to machine precision at iteration 12.
  "elements with angles below 2 deg" — 1.1 deg at d = 61 mm.
  more than 3 steps: "within 6 iterations" — NOT reproduced near the locking angle: with 4
    steps the steps need 5, 6, 7, 9 iterations (the stiffening as the fibres lock).
  plastic stitches + 90 deg rotation in two steps: "within 8 iterations", ε_p "up to 40 %" —
    the first step takes 7, the second 11 (as many as without the rotation: the rotation
    costs nothing), ε_p = 0.42; the result is the unrotated one turned by 90 deg.
"""

import math

import numpy as np
from util import COMM, demo_raw

from fibre_dolfinx.analysis import (
    iterations_to_machine_precision,
    nodal_field,
    smallest_element_angle,
)
from fibre_dolfinx.runner import Simulation
from fibre_dolfinx.scene import load_scene
from fibre_dolfinx.supports import rotation_matrix

UNROTATED = ["bc.0.rotation.angle=0", "bc.1.rotation.angle=0", "bc.1.displacement.x=0",
             "bc.1.displacement.y=61", "steps.predictor=none"]


def simulate(name, out, overrides=()):
    scene = load_scene(None, list(overrides) + ["output.fields=false", "output.plots=false"],
                       raw=demo_raw(name))
    simulation = Simulation(scene, COMM)
    simulation.run(out, quiet=True)
    return simulation


def corrections(step):
    return [r["eps_d"] for r in step["iterations"] if r["iteration"] > 0]


def test_bias_extension_one_step(shared_tmp):
    """d = 61 mm in one step: converges to machine precision, slowly for the first 8
    iterations, then quadratically (ε_k+1 ≤ 1000 ε_k²: the constant reflects the 1000:1
    stiffness ratio, which also keeps ε_u 1e3 above ε_d, section 2.7); the fibres shear to
    within 3 deg of locking and the smallest element angle is below 2 deg (fig. 2.5)."""
    simulation = simulate("bias_extension_one_step.toml", shared_tmp / "one")
    step = simulation.summary["steps"][0]
    eps = corrections(step)
    k = iterations_to_machine_precision(step)
    assert step["converged"] and k <= 13, eps
    assert all(b > 0.1 * a for a, b in zip(eps[1:7], eps[2:8], strict=True)), eps  # slow start
    for a, b in zip(eps[7:k], eps[8:k], strict=False):     # until round-off (ε_d < 1e-14)
        assert b <= 1e3 * a * a, (a, b)                                         # quadratic
    assert step["probes"]["max_shear_angle_deg"] > 87.0
    assert smallest_element_angle(simulation.problem) < 2.0


def test_bias_extension_four_steps(shared_tmp):
    """The same extension in 4 steps: every step converges quadratically from its first
    iterations; the early steps within the thesis' 6 iterations, the last one (fibres locking)
    within 9; the final state is the one-step state."""
    simulation = simulate("bias_extension_one_step.toml", shared_tmp / "four",
                          ["steps.count=4"])
    steps = simulation.summary["steps"]
    counts = [iterations_to_machine_precision(s) for s in steps]
    assert all(s["converged"] for s in steps) and len(steps) == 4
    assert counts[0] <= 6 and counts[1] <= 6 and max(counts) <= 9, counts
    assert abs(steps[-1]["probes"]["max_shear_angle_deg"] - 87.7628543134) < 1e-8


def test_plastic_stitches_and_rigid_rotation(shared_tmp):
    """Two steps with the clamps turning by 90 deg: each step converges to machine precision,
    in as many iterations as the same test without rotation (+1), the first within 8; the
    stitches yield to ε_p ≈ 0.42 ("up to 40 %"); and the displacement field is the unrotated
    one turned by 90 deg about the clamp centre (to 1e-9 mm: both are converged to round-off;
    the stitches stretch monotonically on both load paths, so the final plastic state is
    path independent)."""
    rotated = simulate("bias_extension_plastic_rotation.toml", shared_tmp / "rotated")
    plain = simulate("bias_extension_plastic_rotation.toml", shared_tmp / "plain", UNROTATED)
    steps, plain_steps = rotated.summary["steps"], plain.summary["steps"]
    assert len(steps) == 2 and all(s["converged"] for s in steps + plain_steps)
    counts = [iterations_to_machine_precision(s) for s in steps]
    plain_counts = [iterations_to_machine_precision(s) for s in plain_steps]
    assert counts[0] <= 8 and all(c <= p + 1 for c, p in zip(counts, plain_counts, strict=True))
    plastic = steps[-1]["probes"]["max_plastic_strain"]
    assert 0.38 < plastic < 0.46 and abs(plastic - plain_steps[-1]["probes"][
        "max_plastic_strain"]) < 1e-10

    X, u = nodal_field(rotated.problem.u)
    X_plain, u_plain = nodal_field(plain.problem.u)
    # the same nodes: on 2 ranks the partition, and with it the cell that sets a node's
    # tabulated coordinate, varies between builds of one mesh, so they agree to 1 ulp (3e-14 mm)
    assert np.allclose(X, X_plain, rtol=0.0, atol=1e-12)
    Q = rotation_matrix([0.0, 0.0, 1.0], math.radians(90.0), 2)
    centre = np.array([35.0, 0.0])
    expected = (X[:, :2] + u_plain - centre) @ Q.T + centre - X[:, :2]
    assert np.abs(u - expected).max() < 1e-9
