"""Generalised elastic anisotropic law with a constant ⁴E (section 2.5, appendix E).

τ = ρ/(2ρ0) (G·⁴I·G) : ⁴E : (C − I) (eq. E.1) and σ = R·τ·Rᵀ (eq. E.2). With G = Rᵀ·F this is
σ = (ρ/ρ0) F·S·Fᵀ with S = ⁴E : ½(C − I), for any admissible R: the law is written that way.

The isotropic bulk fraction of the thesis' fabrics (section 2.6.1, table 3.1) is this law with
an isotropic ⁴E (E, ν): the thesis' own bulk model, linear elasticity in the small-strain limit,
and hyperelastic (St Venant–Kirchhoff) for constant volume, so that the UFL and thesis tangents
must agree to round-off. In plane kinematics and on membranes ⁴E is the plane-stress stiffness
for plane_stress/membrane and the plane-strain one for plane_strain.
"""

from __future__ import annotations

import ufl

from ..errors import SceneError
from ..kinematics import Kinematics
from ..scene import REQUIRED, Key, number, positive
from .base import MaterialLaw


def isotropic_stiffness(E: float, nu: float, kind: str):
    """⁴E : X for an isotropic material; plane stress for plane_stress and membranes."""
    mu = E / (2.0 * (1.0 + nu))
    if kind in ("plane_stress", "membrane"):
        lam = E * nu / (1.0 - nu ** 2)
    else:
        lam = E * nu / ((1.0 + nu) * (1.0 - 2.0 * nu))

    def apply(X, identity):
        return lam * ufl.tr(X) * identity + 2.0 * mu * X
    return apply


def cauchy_stress(stiffness, kin: Kinematics):
    """σ = (ρ/ρ0) F·(⁴E : E)·Fᵀ  (= R·τ·Rᵀ of eq. E.1–E.2)."""
    S = stiffness(kin.E, kin.I)
    return kin.rho_ratio * kin.F * S * kin.F.T


def anisotropic_tangent(stiffness, kin: Kinematics, grad_w, grad_v):
    """Material part of eq. E.13: (ρ/ρ0) ½(w∇+∇w) : (F·⁴I·F) : ⁴E : (Fᵀ·⁴I·Fᵀ) : ½(v∇+∇v).

    With (A·⁴I·B) : X = A·X·Bᵀ (eq. H.3) this is (ρ/ρ0) sym(∇w) : F·(⁴E : Fᵀ·sym(∇v)·F)·Fᵀ."""
    F = kin.F
    inner = stiffness(F.T * ufl.sym(grad_v) * F, kin.I)
    return kin.rho_ratio * ufl.inner(ufl.sym(grad_w), F * inner * F.T)


class ElasticIsotropic(MaterialLaw):
    """Isotropic bulk: the generalised law of appendix E with an isotropic ⁴E."""

    PARAMS = {
        "modulus": Key(positive, REQUIRED, "Young's modulus E [MPa]"),
        "poisson": Key(number, 0.0, "Poisson's ratio ν"),
    }
    thesis_equations = "E.1, E.2, E.13"

    def __init__(self, path: str, params: dict, scene: dict):
        super().__init__(path, params, scene)
        nu = params["poisson"]
        upper = 1.0 if self.scene_kind in ("plane_stress", "membrane") else 0.5
        if not -1.0 < nu < upper:
            raise SceneError(f"{path}.poisson", nu, f"Poisson's ratio must lie in (-1, {upper})"
                             " for a positive-definite stiffness")
        self.stiffness = isotropic_stiffness(params["modulus"], nu, self.scene_kind)

    def cauchy(self, kin: Kinematics):
        return cauchy_stress(self.stiffness, kin)

    def tangent(self, kin: Kinematics, grad_w, grad_v):
        return anisotropic_tangent(self.stiffness, kin, grad_w, grad_v)
