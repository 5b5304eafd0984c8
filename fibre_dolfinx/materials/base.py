"""What every material fraction provides to the forms (eq. 2.47: σ = Σ ν_i σ_i)."""

from __future__ import annotations

from typing import ClassVar

import ufl

from ..kinematics import Kinematics
from ..scene import Spec


class MaterialLaw:
    """A material fraction: Cauchy stress σ_i(kinematics) and the thesis' tangent of its law.

    kind "fibre" marks the fractions that element technologies treat specially (selective
    reduced integration under-integrates them, multi-field elements give them an assumed strain).
    Subclasses validate their parameters in __init__ (raising SceneError with the field path).
    """

    PARAMS: ClassVar[Spec] = {}
    kind: ClassVar[str] = "bulk"
    thesis_equations: ClassVar[str] = ""
    has_state: ClassVar[bool] = False   # quadrature-point functions in its forms
    assumed_strain: ClassVar[bool] = False   # cauchy(kin, strain=ε) for multi-field elements

    def __init__(self, path: str, params: dict, scene: dict):
        self.path, self.params, self.scene_kind = path, params, scene["kinematics"]["kind"]
        self.label = params.get("name") or path

    def cauchy(self, kin: Kinematics) -> ufl.core.expr.Expr:
        """σ_i, in the frame of the current configuration."""
        raise NotImplementedError

    def tangent(self, kin: Kinematics, grad_w, grad_v) -> ufl.core.expr.Expr:
        """The material part of the thesis' hand-derived consistent tangent (the integrand of
        eq. B.3 without the common geometric term ∇w·v∇ : σ), per unit current volume."""
        raise NotImplementedError

    def fields(self, kin: Kinematics) -> dict[str, ufl.core.expr.Expr]:
        """Named output fields of this fraction (scalars or vectors)."""
        return {}

    # -- state and time (plasticity, viscosity); nothing by default --------------------------------
    def bind(self, u, quadrature_degree: int) -> None:
        """The problem's displacement Function and the quadrature degree of this fraction's
        measure, given before any form is built: laws with state allocate it here. State
        updated outside UFL must enter the stress with its exact dependence on u, so that
        ufl.derivative of the residual stays the consistent tangent (see elastoplastic_fibre:
        UFL's coefficient_derivatives cannot express a dependence on grad u)."""

    def update(self, kin: Kinematics) -> None:
        """Called before every residual assembly, with the unknowns at the new iterate."""

    def set_time(self, time: float, dt: float) -> None:
        """Time at the end of the current step and its increment [s]."""

    def commit(self) -> None:
        """Accept the current state after a converged step."""

    def restore(self) -> None:
        """Return to the last committed state (before a cut-back)."""
