"""Membrane kinematics (triangles embedded in 3D) in the flat case equal plane stress."""

from util import run_raw

from fibre_dolfinx.scene import BIAS_EXTENSION_SCENE, read_toml


def test_flat_membrane_equals_plane_stress(shared_tmp):
    """The default bias extension (3 steps) as a membrane held in its plane gives the plane
    stress answer: the same constant-volume kinematics on a 3D-embedded mesh (solver tolerance
    ε_u ≤ 1e-8 → forces to ~1e-8 relative)."""
    raw = read_toml(BIAS_EXTENSION_SCENE)
    common = ["steps.count=3", "output.fields=false", "output.plots=false"]
    plane = run_raw(raw, shared_tmp / "plane", common)
    raw["bc"].append({"where": "isclose(z, 0)", "fix": ["z"]})
    membrane = run_raw(raw, shared_tmp / "membrane", common + ["kinematics.kind=membrane"])
    assert membrane["kinematics"] == "membrane" and membrane["mesh"]["gdim"] == 3
    for a, b in zip(plane["steps"], membrane["steps"], strict=True):
        for name, value in a["probes"].items():
            assert abs(b["probes"][name] - value) <= 1e-7 * max(1.0, abs(value)), name
