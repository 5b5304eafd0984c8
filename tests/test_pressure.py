"""Follower pressure (appendix G): consistent linearisation and a sphere inflated analytically."""

import math

import pytest
from test_tangents import MESHES, deformation
from util import COMM, demo_raw, run_raw

from fibre_dolfinx import analytic
from fibre_dolfinx.analysis import interpolate_displacement, tangent_agreement
from fibre_dolfinx.runner import Simulation
from fibre_dolfinx.scene import load_scene

BULK = {"law": "elastic_isotropic", "volume_fraction": 1.0, "modulus": 2.0, "poisson": 0.3}


@pytest.mark.parametrize("kind", ["membrane", "plane_strain", "solid"])
def test_pressure_tangent_equals_ufl(kind):
    """The linearisation of the follower pressure, d(n da) = (n tr L − Lᵀ n) da (eq. G.5–G.11),
    equals ufl.derivative at a large, curved deformation (round-off level, as for the laws)."""
    load = {"type": "pressure", "pressure": 0.3}
    if kind != "membrane":
        load["tag"] = "right"
    mesh = MESHES[{"solid": "solid", "membrane": "membrane"}.get(kind, "plane")]
    raw = {"mesh": mesh, "kinematics": {"kind": kind}, "material": [dict(BULK)],
           "load": [load], "solver": {"tangent": "thesis"}}
    simulation = Simulation(load_scene(None, None, raw=raw), COMM)
    problem = simulation.problem
    problem.set_load_factor(1.0)
    dim = 2 if kind.startswith("plane") else 3
    interpolate_displacement(problem, lambda x: deformation(x)[:dim])
    assert tangent_agreement(problem, "thesis") < 1e-10


def radius_error(n: int, out) -> float:
    raw = demo_raw("sphere_inflation_svk.toml")
    # the scene's pressure is the analytic one for λ = 1.1
    assert abs(raw["load"][0]["pressure"]
               - analytic.sphere_pressure_svk(1.1, 1.0, 0.3, 1.0, 0.1)) < 1e-15
    summary = run_raw(raw, out, [f"mesh.params.n={n}", "output.fields=false",
                                 "output.plots=false"])
    pole = summary["steps"][-1]["probes"]["pole_displacement"]
    return (1.0 + pole) / 1.1 - 1.0


def test_sphere_inflation_converges_to_the_analytic_stretch(shared_tmp):
    """p = E h0 (λ² − 1)/((1 − ν) R λ) inflates the sphere by λ = 1.1. The octant of flat
    triangles approaches it at second order in the element size: the radius errors at 8 and 16
    divisions are -0.64 % and -0.19 % (rate 1.7; 32 divisions give rate 1.8)."""
    coarse, fine = radius_error(8, shared_tmp / "n8"), radius_error(16, shared_tmp / "n16")
    assert -0.008 < coarse < 0.0 and -0.0025 < fine < 0.0
    assert math.log(coarse / fine, 2) > 1.5
