"""Follower pressure (appendix G): consistent linearisation and a sphere inflated analytically."""

import math

import numpy as np
import pytest
from dolfinx import fem
from mpi4py import MPI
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


def test_helical_fibres_on_a_tube(shared_tmp):
    """A braid at ±17.69° to the axis (the McKibben actuator of section 2.6.2) encloses twice
    that angle. On the 20-sided tube of flat triangles the helix is evaluated at the centroid
    (2 p_i + p_j)/3 of each facet, whose radial direction is turned by δ = 3.02° against the
    facet normal (mid-angle 9°, centroid at atan(sin 18°/(2 + cos 18°)) = 5.98°): the projection
    shortens the hoop part by cos δ, 2 atan(tan 17.69° cos δ) = 35.334° instead of 35.38°."""
    raw = {"mesh": {"geometry": "cylinder",
                    "params": {"radius": 8.7, "length": 20.0, "n_around": 20, "n_along": 4}},
           "kinematics": {"kind": "membrane", "thickness": 2.4},
           "material": [{"law": "elastic_fibre", "volume_fraction": 0.5, "modulus": 1.0,
                         "helix": {"axis": [0.0, 0.0, 1.0], "angle": a}} for a in (17.69, -17.69)],
           "bc": [{"where": "z > -1", "fix": ["x", "y", "z"]}],
           "output": {"fields": False, "plots": False},
           "probe": [{"name": n, "type": t, "field": "fibre_angle"}
                     for n, t in (("max", "field_max"), ("min", "field_min"))]}
    probes = run_raw(raw, shared_tmp)["steps"][-1]["probes"]
    step = math.pi / 10
    delta = step / 2 - math.atan(math.sin(step) / (2 + math.cos(step)))
    facet = 2 * math.degrees(math.atan(math.tan(math.radians(17.69)) * math.cos(delta)))
    assert abs(probes["max"] - probes["min"]) < 1e-10            # the same everywhere
    assert abs(probes["max"] - facet) < 1e-10


def test_reactions_balance_a_pressure_that_acts_on_a_support(shared_tmp):
    """The right edge of a clamped plane-strain square carries a follower pressure; its lower
    end node is a support, so part of the load goes straight into it. Reactions are the
    residual before the supports act (internal minus external forces): all reactions together
    balance the resultant ∫ p n da at the deformed state (to the solver tolerance)."""
    raw = {"mesh": {"geometry": "rectangle",
                    "params": {"width": 1.0, "height": 1.0, "nx": 4, "ny": 4}},
           "kinematics": {"kind": "plane_strain"}, "material": [dict(BULK)],
           "bc": [{"tag": "bottom", "fix": ["x", "y"]}],
           "load": [{"type": "pressure", "pressure": 0.2, "tag": "right"}],
           "solver": {"eps_u": 1e-12, "eps_d": 1e-12},
           "output": {"fields": False, "plots": False},
           "probe": [{"name": f"R{c}", "type": "reaction", "tag": "bottom", "component": c}
                     for c in ("x", "y")]}
    simulation = Simulation(load_scene(None, None, raw=raw), COMM)
    probes = simulation.run(shared_tmp, quiet=True)["steps"][-1]["probes"]
    problem = simulation.problem
    resultant = [COMM.allreduce(fem.assemble_scalar(fem.form(problem.pressures.work(
        fem.Constant(problem.mesh, np.eye(2)[k])))), op=MPI.SUM) for k in range(2)]
    assert abs(resultant[0]) > 0.1                       # the load is there and has an x part
    assert abs(probes["Rx"] + resultant[0]) < 1e-9 and abs(probes["Ry"] + resultant[1]) < 1e-9
