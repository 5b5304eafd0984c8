"""Rigid parts: every node of a tagged edge moves with one master in its free components."""

from scipy.optimize import brentq
from util import run_raw

E, FORCE, WIDTH, HEIGHT = 10.0, 4.0, 2.0, 3.0

STRIP = {
    "title": "a strip pulled through a rigid clamp by a force on one corner",
    "mesh": {"geometry": "rectangle",
             "params": {"width": WIDTH, "height": HEIGHT, "nx": 4, "ny": 6, "pattern": "crossed"}},
    "kinematics": {"kind": "plane_stress"},
    "material": [{"law": "elastic_isotropic", "volume_fraction": 1.0, "modulus": E}],
    "bc": [{"tag": "bottom", "fix": ["x", "y"]},
           {"tag": "top", "fix": ["x"], "rigid": True}],
    "load": [{"type": "point_force", "at": [WIDTH, HEIGHT], "force": [0.0, FORCE]}],
    "steps": {"count": 2},
    "solver": {"eps_u": 1e-12, "eps_d": 1e-12},
    "output": {"fields": False, "plots": False},
    "probe": [{"name": "corner", "type": "displacement", "at": [WIDTH, HEIGHT], "component": "y"},
              {"name": "middle", "type": "displacement", "at": [WIDTH / 2, HEIGHT],
               "component": "y"},
              {"name": "far", "type": "displacement", "at": [0.0, HEIGHT], "component": "y"},
              {"name": "support", "type": "reaction", "tag": "bottom", "component": "y"}],
}


def test_a_rigid_clamp_carries_a_force_on_one_node(shared_tmp):
    """The force on one corner of the rigid top edge pulls it as a whole: all its nodes move
    alike, the strip stretches homogeneously (ν = 0, x held on both clamps), so the stretch
    follows the St Venant–Kirchhoff nominal stress F/A = E λ (λ² − 1)/2; the bottom reaction
    balances F. (Solver tolerance 1e-12 → 1e-10 on displacements.)"""
    summary = run_raw(STRIP, shared_tmp)
    probes = summary["steps"][-1]["probes"]
    lam = brentq(lambda s: E * s * (s * s - 1) / 2 - FORCE / WIDTH, 1.0, 2.0, xtol=1e-15)
    expected = (lam - 1.0) * HEIGHT
    for name in ("corner", "middle", "far"):
        assert abs(probes[name] - expected) < 1e-10, (name, probes[name], expected)
    assert abs(probes["support"] + FORCE) < 1e-9


def test_a_ramped_force_is_full_at_half_the_load_path_and_then_held(shared_tmp):
    """load.ramp = [[0, 0], [0.5, 1], [1, 1]]: after the first of two steps the strip already
    carries the whole force, after the second still (the same stretch to 1e-10 as above)."""
    raw = {**STRIP, "load": [{**STRIP["load"][0], "ramp": [[0.0, 0.0], [0.5, 1.0],
                                                           [1.0, 1.0]]}]}
    summary = run_raw(raw, shared_tmp)
    lam = brentq(lambda s: E * s * (s * s - 1) / 2 - FORCE / WIDTH, 1.0, 2.0, xtol=1e-15)
    for step in summary["steps"]:
        assert abs(step["probes"]["corner"] - (lam - 1.0) * HEIGHT) < 1e-10
        assert abs(step["probes"]["support"] + FORCE) < 1e-9
