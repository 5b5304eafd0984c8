"""Inertia by backward Euler against the same recurrence solved for a single degree of freedom,
with the thesis' tangent, and with the element technologies and rigid parts that change the
space the mass acts in (against tests/reference/p2_triangle.py and a closed form)."""

import math

import numpy as np
import pytest
from reference import p2_triangle
from scipy.optimize import brentq
from util import make_problem, run_raw, set_displacement

from fibre_dolfinx.analysis import tangent_agreement

E, RHO, FORCE, DURATION, STEPS = 10.0, 2.0e12, 1.0, 1.0, 10   # MPa, kg/m³, N, s

OSCILLATOR = {
    "title": "one element, one free dof, with mass",
    "mesh": {"nodes": [[0.0, 0.0], [1.0, 0.0], [0.5, 1.0]], "cells": [[0, 1, 2]]},
    "kinematics": {"kind": "plane_stress"},
    "material": [{"law": "elastic_fibre", "volume_fraction": 1.0, "modulus": E, "angle": 45.0}],
    "bc": [{"point": [0.0, 0.0], "fix": ["x", "y"]}, {"point": [1.0, 0.0], "fix": ["x", "y"]},
           {"point": [0.5, 1.0], "fix": ["y"]}],
    "load": [{"type": "point_force", "at": [0.5, 1.0], "force": [FORCE, 0.0]}],
    "steps": {"count": STEPS, "duration": DURATION},
    "dynamics": {"density": RHO},
    "solver": {"eps_u": 1e-14, "eps_d": 1e-14},
    "output": {"fields": False, "plots": False},
    "probe": [{"name": "u", "type": "displacement", "at": [0.5, 1.0], "component": "x"}],
}


def recurrence() -> list[float]:
    """Node 3 moves by u along x: F = [[1, u], [0, 1]], the 45° fibre has ε = (2u + u²)/4 and
    f_int = V0 E ε (1 + u)/2 (V0 = 0.5 mm³); its consistent mass is ρ h0 A/6. Backward Euler:
    m (u − u_n − Δt v_n)/Δt² + f_int(u) = λ F, v = (u − u_n)/Δt."""
    mass = RHO * 1e-12 * 1.0 * 0.5 / 6.0
    dt = DURATION / STEPS
    u_n = v_n = 0.0
    history = []
    for k in range(1, STEPS + 1):
        load = FORCE * k / STEPS

        def residual(u, u_n=u_n, v_n=v_n, load=load):
            eps = (2 * u + u * u) / 4
            return mass * (u - u_n - dt * v_n) / dt ** 2 + 0.5 * E * eps * (1 + u) / 2 - load
        u = brentq(residual, -0.5, 5.0, xtol=1e-15, rtol=1e-15)
        u_n, v_n = u, (u - u_n) / dt
        history.append(u)
    return history


def test_backward_euler_inertia(shared_tmp):
    """The FE run and the scalar recurrence agree to the solver tolerance (1e-12); without
    the inertia the static answers differ (the mass matters here: ω Δt ≈ 1)."""
    summary = run_raw(OSCILLATOR, shared_tmp / "dynamic")
    fe = [s["probes"]["u"] for s in summary["steps"]]
    expected = recurrence()
    assert len(fe) == STEPS
    assert max(abs(a - b) for a, b in zip(fe, expected, strict=True)) < 1e-12
    static = {key: value for key, value in OSCILLATOR.items() if key != "dynamics"}
    quasi = [s["probes"]["u"] for s in run_raw(static, shared_tmp / "static")["steps"]]
    assert max(abs(a - b) for a, b in zip(fe, quasi, strict=True)) > 1e-3
    assert math.isfinite(fe[-1])


def test_inertia_in_the_thesis_tangent(shared_tmp):
    """solver.tangent = "thesis" adds Inertia.tangent (the mass over Δt²) to the laws' tangents:
    the run follows the same recurrence (1e-12), and at a deformed state within a step the
    tangent equals ufl.derivative of the residual with its inertia (round-off: 1e-14
    relative)."""
    raw = {**OSCILLATOR, "solver": {**OSCILLATOR["solver"], "tangent": "thesis"}}
    summary = run_raw(raw, shared_tmp)
    fe = [s["probes"]["u"] for s in summary["steps"]]
    assert max(abs(a - b) for a, b in zip(fe, recurrence(), strict=True)) < 1e-12
    problem = make_problem(raw)
    problem.set_load_factor(0.3)                       # Δt = 0.3 s: the mass term is large
    set_displacement(problem, lambda x: np.vstack([0.2 * x[1] + 0.1 * x[0] ** 2,
                                                    -0.05 * x[0] * x[1]]))
    assert problem.inertia is not None
    assert tangent_agreement(problem, "thesis") < 1e-14


# one quadratic triangle, two corners held, a point force on the third: the element
# technologies with inertia against the numpy model of tests/reference/p2_triangle.py
CORNERS = [[0.0, 0.0], [2.0, 0.3], [0.6, 1.5]]
P2_DENSITY = 4.0e13                    # kg/m³: ω Δt ≈ 0.6, the inertia changes the answer


def p2_scene(element: str) -> dict:
    return {"title": f"{element} with inertia", "mesh": {"nodes": CORNERS, "cells": [[0, 1, 2]]},
            "kinematics": {"kind": "plane_stress"}, "element": {"type": element},
            "material": [{"law": "elastic_isotropic", "volume_fraction": 0.5, "modulus": 2.0,
                          "poisson": 0.3},
                         {"law": "elastic_fibre", "volume_fraction": 0.5, "modulus": 50.0,
                          "angle": 30.0}],
            "bc": [{"point": CORNERS[0], "fix": ["x", "y"]},
                   {"point": CORNERS[1], "fix": ["x", "y"]}],
            "load": [{"type": "point_force", "at": CORNERS[2], "force": [3.0, 2.0]}],
            "steps": {"count": 4, "duration": 1.0}, "dynamics": {"density": P2_DENSITY},
            "solver": {"eps_u": 1e-13, "eps_d": 1e-13},
            "output": {"fields": False, "plots": False},
            "probe": [{"name": f"u{c}", "type": "displacement", "at": CORNERS[2], "component": c}
                      for c in "xy"]}


@pytest.mark.parametrize("element", ["SQTR", "QTR_CMF"])
def test_inertia_with_semi_quadratic_and_multi_field_elements(element, shared_tmp):
    """Backward Euler on one 6-node triangle (0.4 mm of motion, nonlinear): with SQTR the
    mass acts in the semi-quadratic space (Tᵀ·M·T, T rebuilt at every step's start), with
    QTR_CMF beside the assumed-strain unknowns. The corner's displacement after each of the 4
    steps is the numpy model's (1e-12 mm: both solve to ~1e-15; 5e-15 measured), and differs
    from the model's static answer by far more (the mass matters)."""
    summary = run_raw(p2_scene(element), shared_tmp / element)
    fe = np.array([[s["probes"]["ux"], s["probes"]["uy"]] for s in summary["steps"]])
    materials = ((0.5, 2.0, 0.3), [(0.5, 50.0, 30.0)])
    density = P2_DENSITY * 1e-12                   # t/mm³
    dynamic, static = (np.array([u[4:6] for u in p2_triangle.dynamic_response(
        p2_triangle.Triangle(CORNERS, *materials, element, density=rho), [0, 1, 2, 3],
        {4: 3.0, 5: 2.0}, 4, 1.0)]) for rho in (density, 0.0))
    assert len(fe) == 4 and np.abs(fe - dynamic).max() < 1e-12, (fe, dynamic)
    assert np.abs(dynamic - static).max() > 0.1


def test_inertia_with_a_rigid_part(shared_tmp):
    """A unit square of two triangles, bottom clamped, its top edge a rigid part free in y and
    pulled by a force on one corner, with inertia: one degree of freedom v (the top's motion),
    a homogeneous stretch λ = 1 + v (ν = 0). Backward Euler on m (v − v_n − Δt w_n)/Δt² +
    E h0 λ (λ² − 1)/2 = load, with the rigid part's mass m = ρ h0 ∫ (N_3 + N_4)² dA = ρ h0
    ∫ y² dA = ρ h0/3 (the consistent mass of its two nodes, moving as one): the FE run and
    this recurrence agree to the solver tolerance (1e-12)."""
    E, force, rho, steps = 10.0, 4.0, 6.0e12, 8
    raw = {"title": "rigid top with mass",
           "mesh": {"nodes": [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]],
                    "cells": [[0, 1, 2], [0, 2, 3]]},
           "kinematics": {"kind": "plane_stress"},
           "material": [{"law": "elastic_isotropic", "volume_fraction": 1.0, "modulus": E}],
           "bc": [{"where": "isclose(y, 0)", "fix": ["x", "y"]},
                  {"where": "isclose(y, 1)", "fix": ["x"], "rigid": True}],
           "load": [{"type": "point_force", "at": [1.0, 1.0], "force": [0.0, force]}],
           "steps": {"count": steps, "duration": DURATION}, "dynamics": {"density": rho},
           "solver": {"eps_u": 1e-14, "eps_d": 1e-14},
           "output": {"fields": False, "plots": False},
           "probe": [{"name": name, "type": "displacement", "at": at, "component": "y"}
                     for name, at in (("v", [1.0, 1.0]), ("w", [0.0, 1.0]))]}
    summary = run_raw(raw, shared_tmp)
    mass, dt = rho * 1e-12 / 3.0, DURATION / steps
    v_n = w_n = 0.0
    for k, step in enumerate(summary["steps"], start=1):
        def residual(v, v_n=v_n, w_n=w_n, load=force * k / steps):
            return mass * (v - v_n - dt * w_n) / dt ** 2 + E * (1 + v) * ((1 + v) ** 2 - 1) / 2 \
                - load
        v = brentq(residual, -0.5, 5.0, xtol=1e-15, rtol=1e-15)
        v_n, w_n = v, (v - v_n) / dt
        assert abs(step["probes"]["v"] - v) < 1e-12 and abs(step["probes"]["w"] - v) < 1e-12
    static = brentq(lambda v: E * (1 + v) * ((1 + v) ** 2 - 1) / 2 - force, 0.0, 5.0)
    assert abs(v_n - static) > 1e-2                   # the mass matters
