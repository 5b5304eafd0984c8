"""Scene + mesh → spaces → forms: the mechanical problem, independent of how it is solved.

Only what the scene asks for is created: one displacement space of the element technology, the
fractions with ν > 0, the supports and loads given, the output fields of the fractions present.
Residual (eq. B.1 pulled back, eq. 2.47): Σ_i ν_i ∫_V0 σ_i : (grad w · F⁻¹) (dV/dV0) h0 dX_i,
with the quadrature of each fraction chosen by the element technology.
Jacobian: ufl.derivative of the residual (tangent "ufl"), or the thesis' hand-derived tangent
(tangent "thesis"): Σ_i ν_i ∫ [K_i^material + ∇w·v∇ : σ_i (+ w∇ : σ_i tr D)] dV, the last term
when the density change is neglected (eq. C.26).
"""

from __future__ import annotations

import math

import basix
import numpy as np
import ufl
from dolfinx import fem

from . import _compat
from .dynamics import Inertia
from .elements import resolve
from .kinematics import VARYING_THICKNESS, Kinematics, kinematics
from .loads import PointLoads, Pressures, Supports
from .materials import create_laws
from .mesh import MeshData

BASIX_CELL = {"triangle": basix.CellType.triangle, "quadrilateral": basix.CellType.quadrilateral,
              "tetrahedron": basix.CellType.tetrahedron,
              "hexahedron": basix.CellType.hexahedron}


class MechanicsProblem:
    """Forms, unknowns, supports and loads of a scene (solved by :class:`SNESSolver`)."""

    def __init__(self, scene: dict, mesh_data: MeshData, jit_options: dict | None = None):
        self.scene, self.mesh_data = scene, mesh_data
        self.jit_options = jit_options or {}
        msh = mesh_data.mesh
        self.mesh, self.comm = msh, msh.comm
        kin_spec = scene["kinematics"]
        self.kind = kin_spec["kind"]
        self.technology = resolve(scene["element"]["type"], mesh_data.cell_type)
        self.quadrature = scene["element"]["quadrature_degree"] or self.technology.quadrature
        self.V = _compat.vector_space(msh, "Lagrange", self.technology.degree, scene["dim"])
        self.u = fem.Function(self.V, name="displacement")
        self.unknowns = [self.u]
        self.kin: Kinematics = kinematics(self.u, self.kind, kin_spec["thickness"],
                                          kin_spec["density_change"], msh)
        self.laws = create_laws(scene)
        for _, law in self.laws:
            law.bind(self.u, self.measure(law).metadata()["quadrature_degree"])
        self.neglected_density = (kin_spec["density_change"] == "neglected"
                                  and self.kind in ("plane_strain", "solid"))

        self.stiff = [(nu, law) for nu, law in self.laws if nu > 0.0]   # ν = 0: a tracer
        self.pressures = Pressures(scene["load"], self.kin, mesh_data)
        # the consistent mass needs a rule exact for products of shape functions (2p)
        self.inertia = (Inertia(scene["dynamics"], self.V, self.u, self.kin,
                                self.technology.measure(msh, "bulk", 2 * self.technology.degree))
                        if scene["dynamics"] else None)
        self.residuals = [self.internal_virtual_work()]
        self.external = [self.pressures.work(ufl.TestFunction(self.V)) if self.pressures
                         else None]
        self.jacobian = [[self.tangent_form(scene["solver"]["tangent"])]]

        self.supports = Supports(scene["bc"], self.V, mesh_data)
        self.point_loads = PointLoads(scene["load"], self.V)
        self.load_factor = self.committed_load_factor = 0.0
        self._committed = [u.x.array.copy() for u in self.unknowns]
        self._previous = None          # (load factor, state) before the last committed one
        tdim = msh.topology.dim
        self.num_owned_cells = msh.topology.index_map(tdim).size_local

    def internal_virtual_work(self) -> ufl.Form:
        """Σ_i ν_i ∫_V0 σ_i : grad_x w (dV/dV0) h0 dX_i (eq. B.1, 2.47), and the inertia."""
        w = ufl.TestFunction(self.V)
        grad_w = self.kin.grad_x(w)
        work = sum(nu * ufl.inner(law.cauchy(self.kin), grad_w) * self.kin.dV()
                   * self.measure(law) for nu, law in self.stiff)
        return work + self.inertia.work(w) if self.inertia else work

    def tangent_form(self, tangent: str) -> ufl.Form:
        """The Jacobian of the displacement block: ufl, thesis or symmetric (see module doc);
        follower loads add their linearisation unless solver.load_stiffness is false."""
        w, dv = ufl.TestFunction(self.V), ufl.TrialFunction(self.V)
        load_stiffness = self.pressures and self.scene["solver"]["load_stiffness"]
        if tangent == "ufl":
            form = ufl.derivative(self.residuals[0], self.u, dv)
            if load_stiffness:
                form -= ufl.derivative(self.external[0], self.u, dv)
            return form
        grad_w, grad_v = self.kin.grad_x(w), self.kin.grad_x(dv)
        form = -self.pressures.thesis_tangent(w, dv) if load_stiffness else 0
        if self.inertia:
            form += self.inertia.tangent(w, dv)
        for nu, law in self.stiff:
            sigma = law.cauchy(self.kin)
            k = law.tangent(self.kin, grad_w, grad_v) + ufl.inner(grad_w, grad_v * sigma)
            if self.neglected_density and tangent == "thesis":
                k += ufl.inner(sigma, grad_w) * ufl.tr(grad_v)      # eq. C.26
            form += nu * k * self.kin.dV() * self.measure(law)
        return form

    def measure(self, law) -> ufl.Measure:
        return self.technology.measure(self.mesh, law.kind, self.quadrature, law.has_state)

    @property
    def bcs(self) -> list:
        return self.supports.bcs

    # -- load path and state -------------------------------------------------------------------
    def set_load_factor(self, lam: float) -> None:
        """Loads and supports at λ; time t = λ·duration, Δt from the last converged state."""
        self.load_factor = lam
        self.supports.set_load_factor(lam)
        self.point_loads.set_load_factor(lam)
        self.pressures.set_load_factor(lam)
        duration = self.scene["steps"]["duration"]
        dt = (lam - self.committed_load_factor) * duration
        for _, law in self.laws:
            law.set_time(lam * duration, dt)
        if self.inertia:
            self.inertia.set_time_step(dt)

    def predict(self) -> None:
        """Initial guess of the step to the current load factor (steps.predictor): the last
        converged configuration turned rigidly with the rotating clamps, so that Newton's first
        iteration does not linearise a finite rotation (which would stretch stiff fibres)."""
        predictor = self.scene["steps"]["predictor"]
        if predictor == "extrapolate":
            if self._previous is None:
                return
            (lam_p, previous), lam_c = self._previous, self.committed_load_factor
            ratio = (self.load_factor - lam_c) / (lam_c - lam_p)
            for u, now, before in zip(self.unknowns, self._committed, previous, strict=True):
                u.x.array[:] = now + ratio * (now - before)
            return
        if predictor != "rigid_rotation":
            return
        motion = self.supports.rigid_rotation(self.committed_load_factor, self.load_factor)
        bs = self.V.dofmap.index_map_bs
        X = self.V.tabulate_dof_coordinates()[:, :bs]
        x = X + self._committed[0].reshape(-1, bs)
        self.u.x.array[:] = (motion(x) - X).ravel()

    def before_assembly(self) -> None:
        """Local updates of the laws (return mappings) at the new iterate."""
        for _, law in self.laws:
            law.update(self.kin)

    def commit(self) -> None:
        """The current state is converged: keep it (and the laws' state) for cut-backs."""
        self._previous = (self.committed_load_factor, self._committed)
        self._committed = [u.x.array.copy() for u in self.unknowns]
        if self.inertia:
            self.inertia.commit()
        self.committed_load_factor = self.load_factor
        for _, law in self.laws:
            law.commit()

    def restore(self) -> None:
        for u, saved in zip(self.unknowns, self._committed, strict=True):
            u.x.array[:] = saved
        for _, law in self.laws:
            law.restore()

    # -- output fields ---------------------------------------------------------------------------
    def fields(self) -> dict[str, tuple[ufl.core.expr.Expr, int]]:
        """Named output fields → (UFL expression, quadrature degree of the fraction)."""
        out = {}
        if self.kind in VARYING_THICKNESS:     # elsewhere a constant, which has no mesh
            out["thickness"] = (self.kin.h0 * self.kin.thickness_ratio, self.quadrature)
        directions = []
        for _, law in self.laws:
            degree = self.measure(law).metadata()["quadrature_degree"]
            for name, expr in law.fields(self.kin).items():
                out[name] = (expr, degree)
            if law.kind == "fibre":
                directions.append((law, degree))
        if len(directions) >= 2:
            (law1, degree), (law2, _) = directions[:2]
            def enclosed(a, b):
                a, b = (ufl.as_vector([float(c) for c in v]) if isinstance(v, np.ndarray)
                        else v for v in (a, b))
                cosine = ufl.max_value(-1.0, ufl.min_value(1.0, ufl.dot(a, b)))
                return ufl.acos(cosine) * 180.0 / math.pi

            angle = enclosed(out[f"fibre_direction_{law1.family}"][0],
                             out[f"fibre_direction_{law2.family}"][0])
            initial = enclosed(law1.reference_direction(self.kin),
                               law2.reference_direction(self.kin))
            out["fibre_angle"] = (angle, degree)
            out["shear_angle"] = (angle - initial, degree)   # fig. 4.16: θ − θ0
        return out

    def quadrature_points(self, degree: int) -> np.ndarray:
        points, _ = basix.make_quadrature(BASIX_CELL[self.mesh_data.cell_type], degree)
        return points

    def field_expression(self, name: str) -> fem.Expression:
        expr, degree = self.fields()[name]
        return _compat.expression(expr, self.quadrature_points(degree), self.jit_options)
