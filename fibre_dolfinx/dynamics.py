"""Inertia (scene ``[dynamics]``): implicit dynamics with a density, as the thesis uses it to
remove the rigid-body singularities of a free body (appendix G.3) and in its drape runs.

Time integrator: backward Euler, v = (u − u_n)/Δt and a = (v − v_n)/Δt. It is implicit and
L-stable: whatever inertia is added only to regularise a quasi-static forming problem is damped
out instead of ringing on (the trapezoidal Newmark rule conserves energy and would keep the
spurious oscillations), and a step with Δt → ∞ returns the static answer. First-order accuracy
in time is what a quasi-static process needs. Time comes from the load path: t = λ·duration.
Units: density in kg/m³, converted to t/mm³ (N, mm, s).
"""

from __future__ import annotations

import ufl
from dolfinx import fem

from . import _compat
from .kinematics import Kinematics
from .spec import REQUIRED, Key, Spec, positive

KG_PER_M3 = 1e-12           # t/mm³ per kg/m³

DYNAMICS_SPEC: Spec = {
    "density": Key(positive, REQUIRED, "mass density [kg/m^3]; time t = load factor x "
                   "steps.duration, integrated by backward Euler (fibre_dolfinx.dynamics)"),
}


class Inertia:
    """The d'Alembert term ∫ ρ a·w dV0 of the residual, with its state u_n, v_n."""

    def __init__(self, spec: dict, V: fem.FunctionSpace, u: fem.Function, kin: Kinematics,
                 measure: ufl.Measure):
        self.u = u
        self.u_n = fem.Function(V, name="displacement_previous")
        self.v_n = fem.Function(V, name="velocity")
        self.dt = fem.Constant(V.mesh, _compat.ScalarType(1.0))
        self.density = spec["density"] * KG_PER_M3 * kin.h0   # mass per reference area/volume
        self.measure = measure
        self.acceleration = (u - self.u_n - self.dt * self.v_n) / self.dt ** 2

    def work(self, w) -> ufl.Form:
        """∫ ρ a·w dV0 (to be added to the internal virtual work)."""
        return self.density * ufl.dot(self.acceleration, w) * self.measure

    def tangent(self, w, v) -> ufl.Form:
        """Its derivative: the mass matrix over Δt²."""
        return self.density * ufl.dot(v, w) / self.dt ** 2 * self.measure

    def set_time_step(self, dt: float) -> None:
        if dt > 0.0:
            self.dt.value = dt

    def commit(self) -> None:
        """Backward Euler update of the velocity, then of the previous displacement."""
        self.v_n.x.array[:] = (self.u.x.array - self.u_n.x.array) / float(self.dt.value)
        self.u_n.x.array[:] = self.u.x.array

    def get_state(self) -> dict:
        """u_n [mm] and v_n [mm/s] of the last converged step (fibre_dolfinx.checkpoint)."""
        return {"displacement_previous": self.u_n, "velocity": self.v_n}

    def set_state(self, values: dict) -> None:
        self.u_n.x.array[:] = values["displacement_previous"]
        self.v_n.x.array[:] = values["velocity"]
