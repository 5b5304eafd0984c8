"""Inertia by backward Euler against the same recurrence solved for a single degree of freedom."""

import math

from scipy.optimize import brentq
from util import run_raw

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
