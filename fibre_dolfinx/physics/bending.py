"""Bending stiffness of a membrane ply: a Kirchhoff–Love energy by C0 interior penalty (C0-IP).

The thesis' membranes have no bending stiffness (abstract, sections 4.4.4 and 4.5): a fabric's
wrinkles are then a negative S2, not a shape. This module adds the bending energy of a thin ply
to the quadratic (QTR) membrane displacement, which is only C0 across element edges:

  Π_b = ∫_A0 W(κ) dA0                                                     (cells)
      + Σ_e ∫_e [ −{M_νν} (θ − θ0) + α D_max / (2 h_e) (θ − θ0)² ] ds        (interior edges)
      + Σ_clamped ∫_e [ −M_νν θ_b + α D_max / (2 h) θ_b² ] ds               (clamped edges)

with the curvature change κ_jk = x_i,jk n_i − b0_jk (the second fundamental form of the current
surface against the reference one; on the blank's flat (affine) cells b0 = 0 and x,jk = u,jk),
n the current unit normal, the energy per reference area
W = ½ (D_1 κ_11² + D_2 κ_22² + 2 D_t κ_12²) in the frame (a_1, a_2 = N × a_1) of the scene's
bending direction, its moment M = ∂W/∂κ, ν the reference conormal of an edge (FacetNormal on
the manifold), θ the rotation jump across an edge, θ = ½ (n⁻·x,ν⁺ + n⁺·x,ν⁻) with
x,ν = F ν each side's slope along its outward conormal (the edge's share of the same
pulled-back curvature x,νν·n), and θ0 the same jump of the reference (a curved blank of flat
triangles carries its curvature there: the reference is stress free).
Clamped edges hold the slope of the reference by Nitsche's method: θ_b = −n·ν.
The consistency terms make the discrete energy consistent with the Kirchhoff plate
(C0-IP, Engel et al. 2002; Brenner & Sung 2005); the penalty α must be at least about 4 for a
positive energy on P2 triangles (docs/bending.md). The residual and the tangent are UFL's
derivatives of Π_b: exactly consistent, Newton converges quadratically.

Units: D [N·mm] is the bending moment per unit width [N·mm/mm] per unit curvature [1/mm]
(flexural rigidity per unit width; Peirce's G = w c³ of the cantilever test, ASTM D1388).
"""

from __future__ import annotations

import math

import numpy as np
import ufl
from dolfinx import fem

from ..core import _compat
from ..core.errors import SceneError
from ..core.spec import Key, Spec, non_negative, number, tag, validate_table, vector

PENALTY_MINIMUM = 4.0   # below it the C0-IP energy of P2 triangles can lose positivity


def _rigidity(path: str, value) -> float:
    """A bending rigidity [N·mm]: a finite number, not negative."""
    return non_negative(path, value)


def _tags(path: str, value) -> list:
    """A list of physical tags (numbers or names)."""
    if not isinstance(value, list):
        raise SceneError(path, value, "must be a list of physical tags")
    return [tag(f"{path}[{i}]", t) for i, t in enumerate(value)]


def _penalty(path: str, value) -> float:
    value = number(path, value)
    if value < PENALTY_MINIMUM:
        raise SceneError(path, value, f"the C0-IP penalty must be at least {PENALTY_MINIMUM:g} "
                         "(a smaller one can make the bending energy indefinite)")
    return value


BENDING_SPEC: Spec = {
    "rigidity": Key(_rigidity, None, "bending rigidity D [N·mm] per unit width, the same in "
                    "every direction (bending Poisson ratio 0); or give rigidity_1/_2/_twist"),
    "rigidity_1": Key(_rigidity, None, "D_1 [N·mm]: bending about an axis across direction 1 "
                      "(the fibre along `direction` curls)"),
    "rigidity_2": Key(_rigidity, None, "D_2 [N·mm]: the same along direction 2 = N × "
                      "direction 1"),
    "rigidity_twist": Key(_rigidity, None, "D_t [N·mm]: the twist term 2 D_t κ_12² of the "
                          "energy (default: √(D_1 D_2))"),
    "direction": Key(vector(), [1.0, 0.0, 0.0], "direction 1 in the reference blank, "
                     "projected onto its tangent plane (e.g. fibre 1's)"),
    "penalty": Key(_penalty, 8.0, "C0-IP penalty α (≥ 4) of the rotation jumps across edges"),
    "clamped": Key(_tags, [], "facet tags (numbers or names) whose slope is held at the "
                   "reference's (a clamped edge; a support [[bc]] holds its position)"),
}


def validate_bending(path: str, value) -> dict | None:
    """The [bending] table: the rigidities given one way, all of them finite and ≥ 0."""
    if value is None:
        return None
    spec = validate_table(path, value, BENDING_SPEC)
    directional = [k for k in ("rigidity_1", "rigidity_2") if spec[k] is not None]
    if spec["rigidity"] is not None and (directional or spec["rigidity_twist"] is not None):
        raise SceneError(f"{path}.rigidity", spec["rigidity"], "give either rigidity or "
                         "rigidity_1/rigidity_2 (and rigidity_twist), not both")
    if spec["rigidity"] is None:
        if len(directional) != 2:
            raise SceneError(f"{path}.rigidity", None, "required (or both rigidity_1 and "
                             "rigidity_2)")
        d1, d2 = spec["rigidity_1"], spec["rigidity_2"]
        twist = spec["rigidity_twist"]
        spec["rigidities"] = (d1, d2, math.sqrt(d1 * d2) if twist is None else twist)
    else:
        spec["rigidities"] = (spec["rigidity"],) * 3
    if max(spec["rigidities"]) <= 0.0:
        raise SceneError(f"{path}.rigidity", 0.0, "a zero bending rigidity: leave [bending] "
                         "out instead")
    if np.linalg.norm(spec["direction"]) == 0.0:
        raise SceneError(f"{path}.direction", spec["direction"], "must not be zero")
    return spec


def bending_frame(mesh, direction) -> tuple[fem.Function, fem.Function]:
    """The frame (a1, a2 = N × a1) per cell of a mesh of affine triangles: `direction`
    projected on the cell's plane and normalised, N the cell normal as UFL's CellNormal has it
    (J0 × J1 of the geometry's node order). Cell fields (DG0), computed here rather than in
    UFL: spelt out with CellNormal, the frame made the anisotropic Jacobian kernel three times
    larger (a cold compile of many minutes); W is even in a2, so N's sign does not matter."""
    V = _compat.vector_space(mesh, "DG", 0, 3)
    x = mesh.geometry.x[_compat.geometry_dofmap(mesh)[:, :3]]         # (cells, 3 corners, 3)
    normal = np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0])
    normal /= np.linalg.norm(normal, axis=1)[:, None]
    d = np.array([float(c) for c in direction] + [0.0] * (3 - len(direction)))
    a1 = d[None, :] - (normal @ d)[:, None] * normal
    length = np.linalg.norm(a1, axis=1)
    if mesh.comm.allreduce(int(np.sum(length < 1e-8 * np.linalg.norm(d)))) > 0:
        raise SceneError("bending.direction", list(direction), "normal to the blank in some "
                         "cell: it has no projection on the cell's plane")
    a1 /= length[:, None]
    a2 = np.cross(normal, a1)
    frame = []
    for values, name in ((a1, "bending_direction_1"), (a2, "bending_direction_2")):
        f = fem.Function(V, name=name)
        f.x.array.reshape(-1, 3)[V.dofmap.list.array] = values      # DG0: one dof a cell
        f.x.scatter_forward()
        frame.append(f)
    return frame[0], frame[1]


class BendingEnergy:
    """The C0-IP Kirchhoff–Love energy Π_b (module doc) of the displacement u on a membrane
    mesh of affine triangles, as UFL forms. `rigidities` (D_1, D_2, D_t) [N·mm], `direction`
    direction 1 in the reference, `penalty` α, `clamped` the ds measure of the clamped edges
    (or None)."""

    def __init__(self, u, mesh, rigidities: tuple[float, float, float], direction,
                 penalty: float, clamped=None, degree: int = 2):
        self.u, self.mesh = u, mesh
        # Constants, not literal numbers: FFCx keys its kernels by the form's signature, in
        # which a literal is spelt out; every rigidity would compile its own (minutes-long)
        # Jacobian kernel
        # isotropic: the simpler M = D κ, a third smaller Jacobian kernel (minutes of JIT)
        self.isotropic = len(set(rigidities)) == 1
        self.rigidities = tuple(fem.Constant(mesh, _compat.ScalarType(d)) for d in rigidities)
        self.penalty = fem.Constant(mesh, _compat.ScalarType(penalty))
        self.stiffest = fem.Constant(mesh, _compat.ScalarType(max(rigidities)))
        I3 = ufl.Identity(3)
        self.N = N = ufl.CellNormal(mesh)
        self.nu = ufl.FacetNormal(mesh)           # reference conormal, in the cell's plane
        P0 = I3 - ufl.outer(N, N)
        self.F = P0 + ufl.grad(u)
        self.a1, self.a2 = bending_frame(mesh, direction)
        # the current normal from the images of the frame, F a1 × F a2 (= cof(F̂) N, Nanson's
        # n da/dA0, spelt with two products instead of a symbolic cofactor: a smaller kernel)
        nda = ufl.cross(self.F * self.a1, self.F * self.a2)
        self.n = nda / ufl.sqrt(ufl.dot(nda, nda))
        self.dx = ufl.dx(domain=mesh, metadata={"quadrature_degree": degree})
        # two Gauss points per edge: exact for the penalty of P2's linear rotation jumps on a
        # flat reference, and a compact interior-facet kernel
        self.dS = ufl.dS(domain=mesh, metadata={"quadrature_degree": 2})
        self.ds_clamped = clamped

    def curvature(self) -> ufl.core.expr.Expr:
        """κ_jk = x_i,jk n_i (3x3, tangential): the change of the second fundamental form
        against the flat (affine) reference cell [1/mm]."""
        i, j, k = ufl.indices(3)
        return ufl.as_tensor(ufl.grad(ufl.grad(self.u))[i, j, k] * self.n[i], (j, k))

    def frame_curvatures(self, kappa) -> tuple:
        a1, a2 = self.a1, self.a2
        return (ufl.dot(a1, kappa * a1), ufl.dot(a2, kappa * a2), ufl.dot(a1, kappa * a2))

    def moment(self, kappa) -> ufl.core.expr.Expr:
        """M = ∂W/∂κ [N·mm/mm]: D_1 κ_11 a1⊗a1 + D_2 κ_22 a2⊗a2 + D_t κ_12 (a1⊗a2 + a2⊗a1)
        (isotropic: D κ)."""
        if self.isotropic:
            return self.rigidities[0] * kappa
        d1, d2, dt = self.rigidities
        k11, k22, k12 = self.frame_curvatures(kappa)
        a1, a2 = self.a1, self.a2
        return (d1 * k11 * ufl.outer(a1, a1) + d2 * k22 * ufl.outer(a2, a2)
                + dt * k12 * (ufl.outer(a1, a2) + ufl.outer(a2, a1)))

    def density(self, kappa) -> ufl.core.expr.Expr:
        """W = ½ (D_1 κ_11² + D_2 κ_22² + 2 D_t κ_12²) [N·mm/mm²] (isotropic: ½ D κ:κ, the
        same for the tangential κ)."""
        if self.isotropic:
            return 0.5 * self.rigidities[0] * ufl.inner(kappa, kappa)
        d1, d2, dt = self.rigidities
        k11, k22, k12 = self.frame_curvatures(kappa)
        return 0.5 * (d1 * k11 ** 2 + d2 * k22 ** 2 + 2.0 * dt * k12 ** 2)

    def rotation_jump(self) -> ufl.core.expr.Expr:
        """θ − θ0 across an interior edge: θ = ½ (n⁻·x,ν⁺ + n⁺·x,ν⁻), the jump of the slope
        x,ν = F ν (ν each side's outward reference conormal) seen along the other side's
        normal, less the reference's θ0 = ½ (N⁻·ν⁺ + N⁺·ν⁻). It is the edge's share of the
        pulled-back curvature the cells measure (κ_νν = x,νν·n: the delta of ∂_ν x,ν at a
        kink), so cells and edges measure one curvature; for an unstretched surface
        θ = sin of the kink's angle (|x,ν| = 1)."""
        F, N, nu, n = self.F, self.N, self.nu, self.n
        theta = (ufl.dot(n("-"), F("+") * nu("+")) + ufl.dot(n("+"), F("-") * nu("-"))) / 2
        theta0 = (ufl.dot(N("-"), nu("+")) + ufl.dot(N("+"), nu("-"))) / 2
        return theta - theta0

    def energy(self) -> ufl.Form:
        """Π_b [N·mm] (module doc)."""
        kappa = self.curvature()
        M = self.moment(kappa)
        nu = self.nu
        m_nn = ufl.dot(nu, M * nu)
        h = ufl.CellDiameter(self.mesh)
        h_e = (h("+") + h("-")) / 2
        stiff = self.stiffest
        jump = self.rotation_jump()
        form = (self.density(kappa) * self.dx
                + (-ufl.avg(m_nn) * jump + self.penalty * stiff / (2 * h_e) * jump ** 2)
                * self.dS)
        if self.ds_clamped is not None:
            theta_b = -ufl.dot(self.n, nu)
            form += (-m_nn * theta_b + self.penalty * stiff / (2 * h) * theta_b ** 2) \
                * self.ds_clamped
        return form

    def edge_rotation(self) -> ufl.core.expr.Expr:
        """φ = atan2(−n·ν, n·N): the rotation of the surface about a boundary edge [rad],
        positive when the surface curls towards +N beyond the edge (the work conjugate of an
        edge moment)."""
        return ufl.atan_2(-ufl.dot(self.n, self.nu), ufl.dot(self.n, self.N))
