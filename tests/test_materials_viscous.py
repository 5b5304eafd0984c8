"""Section 4.3.1: the Cross-model matrix in a trellis-frame pure-shear test (table 4.1), against
the analytic pure-shear response of the mixture derived in demos/trellis_frame_cross.py."""

import copy
import math

import numpy as np
from util import COMM, load_demo, run_raw


def test_trellis_frame_cross(shared_tmp):
    """At 1000 and 100 mm/s (10 steps each, the demo's --short run):
    * the crosshead force equals the analytic response of the time-discrete law (backward
      Euler on Ė = Fᵀ·D·F) on the homogeneous pure shear to 1e-13 relative (6e-14 measured on
      1 and 2 ranks: the FE solution is homogeneous and converged to 1e-12, its force a sum
      over the frame's nodes), so it is as smooth as that curve and rises monotonically with
      the shear angle;
    * it approaches the continuous analytic response F(γ) at first order in Δt: within 2 % at
      this step size (1.64 %); the two closed forms differ by 0.56 % at the demo's 30 steps
      (0.5599 %: asserted to 0.005 %, first order: 10/30 of the 10 steps' 1.64 %);
    * it is rate dependent as the Cross law predicts: F(1000)/F(100) at equal shear angles
      matches the continuous ratio 10·η(γ̇_1000)/η(γ̇_100) to 1e-3 (the O(Δt) errors cancel;
      3.5e-4 measured), well away from the Newtonian 10 and the power-law 10^(1−n) = 6.3
      (the ratio falls from 8.7 to 8.3 along the curve);
    * the fibres carry no strain (≤ 2.2e-16, one ulp of the O(1) terms it sums: 1.9e-16
      measured), the frame moving them as a pin-jointed net;
    * Newton needs at most 3 iterations per step (the state is homogeneous);
    * the force plot is a non-empty PNG (drawn by rank 0: checked there, broadcast)."""
    demo = load_demo("trellis_frame_cross")
    summary = demo.main(shared_tmp / "trellis", short=True)
    raw = demo.read_toml(demo.SCENE)
    mixture = demo.Mixture(raw)
    fast, slow = summary["results"]["1000 mm/s"], summary["results"]["100 mm/s"]
    for rows in (fast, slow):
        force = np.array([r["force_N"] for r in rows])
        exact = np.array([r["analytic_discrete_N"] for r in rows])
        continuous = np.array([r["analytic_continuous_N"] for r in rows])
        assert np.allclose(force, exact, rtol=1e-13, atol=0.0)
        assert np.all(np.diff(force) > 0.0)
        assert np.all(np.abs(force / continuous - 1.0) < 0.02)
        assert max(r["fibre_strain"] for r in rows) <= 2.2e-16
        assert max(r["iterations"] for r in rows) <= 3
        gamma = [r["shear_angle_deg"] for r in rows]
        assert np.allclose(gamma, [r["analytic_shear_angle_deg"] for r in rows], atol=1e-9)
    assert abs(fast[-1]["shear_angle_deg"] - 60.0) < 1e-9
    thirty = max(abs(F / mixture.continuous_force(d, 1000.0) - 1.0)
                 for d, _, F in mixture.discrete_response(30, 1000.0))
    assert abs(thirty - 0.0056) < 0.00005, thirty
    for a, b in zip(fast, slow, strict=True):
        cross = mixture.continuous_force(a["crosshead_mm"], 1000.0) / \
            mixture.continuous_force(a["crosshead_mm"], 100.0)
        assert abs(a["force_N"] / b["force_N"] / cross - 1.0) < 1e-3
        assert 7.0 < cross < 9.5 and not math.isclose(cross, 10.0, rel_tol=0.05)
    COMM.barrier()
    plot = shared_tmp / "trellis" / "trellis_frame_force.png"
    written = COMM.bcast(plot.is_file() and plot.stat().st_size > 1000
                         and plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
                         if COMM.rank == 0 else None, root=0)
    assert written


def test_trellis_frame_cross_membrane(shared_tmp):
    """The same law on a membrane (σ = 2η(D + tr D P) in the current tangent plane), held in
    its plane: the crosshead force of the 10-step run at 1000 mm/s equals the analytic
    response of the time-discrete law to 1e-10, as in plane stress (the same homogeneous,
    converged state; the frame now holds z as well)."""
    demo = load_demo("trellis_frame_cross")
    raw = copy.deepcopy(demo.read_toml(demo.SCENE))
    raw["kinematics"]["kind"] = "membrane"
    raw["bc"].append({"where": "z < 1", "fix": ["z"]})    # a flat membrane: no bending
    raw["steps"]["count"] = 10
    raw["output"] = {"fields": False, "plots": False}
    summary = run_raw(raw, shared_tmp / "membrane")
    exact = demo.Mixture(raw).discrete_response(10, 1000.0)
    force = np.array([s["probes"]["crosshead_force_N"] for s in summary["steps"]])
    assert np.allclose(force, [f for _, _, f in exact], rtol=1e-10, atol=0.0)
