"""Wrinkling indicators (fibre_dolfinx.indicators, section 4.5): S2, the smaller in-plane
principal stretch and the locking ratio, against a homogeneous closed form."""

import pytest
from util import run_raw

E = 10.0


def plate(kind: str, stretch: float) -> dict:
    """A 10 x 5 mm isotropic St Venant–Kirchhoff plate (ν = 0) stretched along x to `stretch`
    with y free: uniaxial, σ11 = λ² E (λ² − 1)/2 (σ = F·S·Fᵀ at constant volume), σ22 = 0."""
    raw = {
        "mesh": {"geometry": "rectangle", "params": {"width": 10.0, "height": 5.0, "nx": 2,
                                                      "ny": 1, "pattern": "crossed"}},
        "kinematics": {"kind": kind, "thickness": 1.0},
        "material": [{"law": "elastic_isotropic", "volume_fraction": 1.0, "modulus": E,
                      "poisson": 0.0}],
        "bc": [{"tag": "left", "fix": ["x"]}, {"point": [0.0, 0.0], "fix": ["y"]},
               {"tag": "right", "displacement": {"x": 10.0 * (stretch - 1.0)}}],
        "steps": {"count": 2},
        "output": {"indicators": True},
        "probe": [{"name": "S2_min", "type": "field_min", "field": "principal_stress_2"},
                  {"name": "S2_max", "type": "field_max", "field": "principal_stress_2"},
                  {"name": "stretch2", "type": "field_min", "field": "principal_stretch_2"}],
    }
    if kind == "membrane":
        raw["mesh"]["gdim"] = 3
        raw["bc"][1]["fix"] = ["y", "z"]
        raw["bc"].append({"where": "x > -1", "fix": ["z"]})
    return raw


@pytest.mark.parametrize("kind, stretch", [("plane_stress", 0.9), ("plane_stress", 1.1),
                                           ("membrane", 0.9)])
def test_second_principal_stress_and_stretch(shared_tmp, kind, stretch):
    """Compressed (λ = 0.9): S2 = σ11 < 0 (the sheet would wrinkle), the smaller stretch 0.9;
    stretched (λ = 1.1): S2 = σ22 = 0 and the smaller stretch 1 (y is free, ν = 0); on a
    membrane (3x3 tensors of the tangent plane) the same. Round-off of a homogeneous state
    (1e-10 relative to E)."""
    probes = run_raw(plate(kind, stretch), shared_tmp / f"{kind}{stretch}")["steps"][-1][
        "probes"]
    sigma11 = stretch ** 2 * E * (stretch ** 2 - 1.0) / 2.0
    expected = min(sigma11, 0.0)
    assert probes["S2_min"] == pytest.approx(expected, abs=1e-10 * E)
    assert probes["S2_max"] == pytest.approx(expected, abs=1e-10 * E)
    assert probes["stretch2"] == pytest.approx(min(stretch, 1.0), abs=1e-10)
