"""One quadratic (6-node) triangle in plane stress with constant volume: the element
technologies of chapter 3 on a single element (QTR, QTR_SRI, QTR_CMF, SQTR), with inertia.

Model (written from the thesis and textbook finite elements, not from fibre_dolfinx):
* Shape functions: L_i (2 L_i − 1) at the corners, 4 L_i L_j at the edge midpoints, on a
  straight-sided triangle; nodes numbered corners 0, 1, 2, then the midpoints of the edges
  (1, 2), (0, 2), (0, 1) (opposite corners 0, 1, 2).
* Materials: an isotropic St Venant–Kirchhoff bulk (P = F·S, S = ⁴E : E with the plane-stress
  ⁴E(E, ν): the thesis' generalised law of appendix E with an isotropic ⁴E at constant volume)
  and elastic fibre families (eq. C.2, C.3: P = E ε F·a0 ⊗ a0, ε = a0·E·a0), mixed by
  volume fraction; nodal forces f_a = Σ_q w_q h0 P(F_q)·∇N_a(q).
* Quadrature (section 3.3): the bulk always, and the fibres of QTR and SQTR, at the 3 interior
  points (1/6, 1/6), (2/3, 1/6), (1/6, 2/3) (degree 2); the fibres of QTR_SRI at the centroid.
  QTR_CMF: one assumed strain ε̄_f per family (eq. 3.3–3.5 at large strain): the fibre
  stress at ε̄_f in the 3 points, the constraint ∫ (ε_f(u) − ε̄_f) h0 dA = 0 with the 3 points.
* SQTR (section 3.3.3): increments u = u_n + T·Δq in the semi-quadratic space, T built at the
  start of each step: corners free, each mid-edge node at the mean of its corners plus a
  motion α_e n_e along the current in-plane normal of its edge; Newton on Tᵀ·r and Tᵀ·K·T.
* Inertia: backward Euler, M (u − u_n − Δt v_n)/Δt² with the consistent mass
  M = ρ h0 ∫ N_a N_b dA (6-point rule of degree 4: exact).
* Newton with complex-step tangents of all residuals.

It supplies the blocks of eq. 3.7–3.10 at u = 0 (``cmf_blocks``, compared with fibre_dolfinx
in tests/test_elements_patch.py) and the step-by-step dynamic response (``dynamic_response``,
in tests/test_dynamics.py). Run ``python3 tests/reference/p2_triangle.py`` to print both.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

if not __package__:                      # run as a script: import the package
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from reference.newton import STEP  # noqa: E402

EDGES = [(1, 2), (0, 2), (0, 1)]         # mid-edge node 3 + e lies on edge e
THREE_POINTS = (np.array([[1 / 6, 1 / 6], [2 / 3, 1 / 6], [1 / 6, 2 / 3]]), np.full(3, 1 / 6))
CENTROID = (np.array([[1 / 3, 1 / 3]]), np.array([0.5]))
_A, _B = 0.445948490915965, 0.091576213509771
SIX_POINTS = (np.array([[_A, _A], [1 - 2 * _A, _A], [_A, 1 - 2 * _A], [_B, _B],
                        [1 - 2 * _B, _B], [_B, 1 - 2 * _B]]),
              0.5 * np.array([0.223381589678011] * 3 + [0.109951743655322] * 3))


def shape(points: np.ndarray):
    """N (q, 6) and ∇_ξ N (q, 6, 2) of the 6-node triangle at reference points (q, 2)."""
    N, dN = [], []
    dL = np.array([[-1.0, -1.0], [1.0, 0.0], [0.0, 1.0]])
    for xi, eta in points:
        L = np.array([1.0 - xi - eta, xi, eta])
        N.append([L[i] * (2 * L[i] - 1) for i in range(3)]
                 + [4 * L[i] * L[j] for i, j in EDGES])
        dN.append([(4 * L[i] - 1) * dL[i] for i in range(3)]
                  + [4 * (L[i] * dL[j] + L[j] * dL[i]) for i, j in EDGES])
    return np.array(N), np.array(dN)


def plane_stress_stiffness(E: float, nu: float) -> np.ndarray:
    """⁴E on (E11, E22, E12) (tensor shear strain)."""
    return E / (1 - nu ** 2) * np.array([[1, nu, 0], [nu, 1, 0], [0, 0, 1 - nu]])


class Triangle:
    """corners (3, 2); bulk (ν, E, Poisson) or None; fibres [(ν, E, angle_deg), ...]."""

    def __init__(self, corners, bulk, fibres, technology: str = "QTR", thickness: float = 1.0,
                 density: float = 0.0):
        self.corners = np.asarray(corners, dtype=float)
        self.nodes = np.vstack([self.corners] + [0.5 * (self.corners[i] + self.corners[j])
                                                 for i, j in EDGES])
        self.bulk, self.technology, self.h0 = bulk, technology, thickness
        self.fibres = [(nu, E, np.array([np.cos(np.radians(t)), np.sin(np.radians(t))]))
                       for nu, E, t in fibres]
        jac = np.array([self.corners[1] - self.corners[0], self.corners[2] - self.corners[0]]).T
        self.det = abs(np.linalg.det(jac))
        self.jac_inv = np.linalg.inv(jac)
        self.rules = {"bulk": self._rule(THREE_POINTS),
                      "fibre": self._rule(CENTROID if technology.endswith("SRI")
                                          else THREE_POINTS)}
        N, _ = shape(SIX_POINTS[0])
        mass = density * thickness * self.det * np.einsum("q,qa,qb->ab", SIX_POINTS[1], N, N)
        self.mass = np.kron(mass, np.eye(2))
        self.cmf = technology.endswith("CMF")
        self.n_strains = len(self.fibres) if self.cmf else 0

    def _rule(self, rule):
        points, weights = rule
        N, dN = shape(points)
        return N, dN @ self.jac_inv, weights * self.det * self.h0      # ∇_X N, weights·dA·h0

    def gradients(self, u, rule):
        _, grad, weights = rule
        return np.eye(2) + np.einsum("ai,qaj->qij", u.reshape(6, 2), grad), grad, weights

    def forces(self, z: np.ndarray) -> np.ndarray:
        """Internal forces and CMF constraints at the unknowns z = [u (12), ε̄ (n_strains)]."""
        u, strains = z[:12], z[12:]
        f = np.zeros(12, dtype=z.dtype)
        if self.bulk is not None:
            nu_b, E, poisson = self.bulk
            D = plane_stress_stiffness(E, poisson)
            F, grad, w = self.gradients(u, self.rules["bulk"])
            E_gl = 0.5 * (np.swapaxes(F, 1, 2) @ F - np.eye(2))
            s = np.einsum("ij,qj->qi", D, np.stack([E_gl[:, 0, 0], E_gl[:, 1, 1],
                                                    E_gl[:, 0, 1]], axis=1))
            S = np.stack([np.stack([s[:, 0], s[:, 2]], -1), np.stack([s[:, 2], s[:, 1]], -1)], -2)
            f = f + nu_b * np.einsum("q,qij,qjk,qak->ai", w, F, S, grad).ravel()
        constraints = []
        for k, (nu_f, E, a0) in enumerate(self.fibres):
            F, grad, w = self.gradients(u, self.rules["fibre"])
            a = F @ a0
            strain = 0.5 * (np.einsum("qi,qi->q", a, a) - 1.0)
            if self.cmf:
                constraints.append(np.sum(w * (strain - strains[k])))
                strain = strains[k] + 0.0 * strain
            P = E * strain[:, None, None] * np.einsum("qi,j->qij", a, a0)
            f = f + nu_f * np.einsum("q,qij,qaj->ai", w, P, grad).ravel()
        return np.concatenate([f, np.array(constraints, dtype=z.dtype)])

    def jacobian(self, z: np.ndarray) -> np.ndarray:
        columns = []
        for j in range(len(z)):
            probe = z.astype(complex)
            probe[j] += 1j * STEP
            columns.append(np.imag(self.forces(probe)) / STEP)
        return np.array(columns).T

    def prolongation(self, u: np.ndarray) -> np.ndarray:
        """T (12 x 9): 6 corner dofs, then α of the mid-edge nodes 3, 4, 5, at the current
        corner positions x = X + u."""
        x = self.corners + u.reshape(6, 2)[:3]
        T = np.zeros((12, 9))
        for c in range(3):
            T[2 * c:2 * c + 2, 2 * c:2 * c + 2] = np.eye(2)
        for e, (i, j) in enumerate(EDGES):
            m = 3 + e
            for c in (i, j):
                T[2 * m:2 * m + 2, 2 * c:2 * c + 2] = 0.5 * np.eye(2)
            t = x[j] - x[i]
            T[2 * m:2 * m + 2, 6 + e] = np.array([-t[1], t[0]]) / np.linalg.norm(t)
        return T


def dynamic_response(triangle: Triangle, fixed_corner_dofs: list[int], force: dict[int, float],
                     steps: int, duration: float, iterations: int = 12) -> list[np.ndarray]:
    """Backward Euler from rest, the point force ramped linearly to its value over `steps`
    equal steps: the displacement u (12) after each step. fixed_corner_dofs: dofs 2c + i of
    corners c held at zero; force: {dof: value} at corner dofs."""
    dt = duration / steps
    n = 12 + triangle.n_strains
    z = np.zeros(n)
    u_n, v_n = np.zeros(12), np.zeros(12)
    history = []
    for k in range(1, steps + 1):
        external = np.zeros(n)
        for dof, value in force.items():
            external[dof] = value * k / steps

        def residual(zz, u_n=u_n, v_n=v_n, external=external):
            r = triangle.forces(zz) - external
            return r + np.concatenate([triangle.mass @ (zz[:12] - u_n - dt * v_n) / dt ** 2,
                                       np.zeros(n - 12)])

        def tangent(zz):
            K = triangle.jacobian(zz)
            K[:12, :12] += triangle.mass / dt ** 2
            return K
        if triangle.technology.startswith("SQTR"):
            T = triangle.prolongation(z[:12])
            free = np.setdiff1d(np.arange(9), fixed_corner_dofs)
            base = z.copy()
            q = np.zeros(9)
            for _ in range(iterations):
                zz = base + T @ q
                r, K = T.T @ residual(zz), T.T @ tangent(zz) @ T
                q[free] -= np.linalg.solve(K[np.ix_(free, free)], r[free])
            z = base + T @ q
        else:
            free = np.setdiff1d(np.arange(n), fixed_corner_dofs)
            for _ in range(iterations):
                r, K = residual(z), tangent(z)
                z[free] -= np.linalg.solve(K[np.ix_(free, free)], r[free])
        v_n, u_n = (z[:12] - u_n) / dt, z[:12].copy()
        history.append(z[:12].copy())
    return history


def cmf_blocks(triangle: Triangle) -> dict[str, np.ndarray]:
    """At u = 0, ε̄ = 0: the complex-step Jacobian split into the blocks of eq. 3.6 (K, G, H,
    L), and the same blocks from the formulas of eq. 3.7–3.10 (times the volume fractions):
    K = ν_b ∫ Bᵀ ⁴E B dV (the bulk's linear stiffness; the fibres' geometric stiffness
    vanishes at ε̄ = 0), G^α = ν_f E_f ∫ sym(∇N^α) : a0a0 dV, H^β = ∫ sym(∇N^β) : a0a0 dV,
    L = −∫ dV."""
    J = triangle.jacobian(np.zeros(12 + triangle.n_strains))
    derivative = {"K": J[:12, :12], "G": J[:12, 12:], "H": J[12:, :12], "L": J[12:, 12:]}
    N, grad, w = triangle.rules["bulk"]
    nu_b, E, poisson = triangle.bulk
    D = plane_stress_stiffness(E, poisson)
    B = np.zeros((len(w), 3, 12))                    # (E11, E22, E12) per dof at u = 0
    for a in range(6):
        B[:, 0, 2 * a] = grad[:, a, 0]
        B[:, 1, 2 * a + 1] = grad[:, a, 1]
        B[:, 2, 2 * a] = 0.5 * grad[:, a, 1]
        B[:, 2, 2 * a + 1] = 0.5 * grad[:, a, 0]
    Bs = B.copy()
    Bs[:, 2] *= 2.0                                  # work conjugate: 2 E12 for the shear
    K = nu_b * np.einsum("q,qik,ij,qjl->kl", w, Bs, D, B)
    G, H = np.zeros((12, triangle.n_strains)), np.zeros((triangle.n_strains, 12))
    for k, (nu_f, E_f, a0) in enumerate(triangle.fibres):
        _, grad_f, w_f = triangle.rules["fibre"]
        # sym(∇(N^α e_i)) : a0a0 = a0_i (∇N^α·a0)
        column = np.einsum("q,qa,i->ai", w_f, grad_f @ a0, a0).ravel()
        G[:, k] = nu_f * E_f * column
        H[k, :] = np.einsum("q,qa,i->ai", w, grad @ a0, a0).ravel()
    L = -np.sum(w) * np.eye(triangle.n_strains)
    return {"derivative": derivative, "formula": {"K": K, "G": G, "H": H, "L": L}}


if __name__ == "__main__":
    corners = [[0.0, 0.0], [3.0, 0.5], [1.0, 2.0]]
    tri = Triangle(corners, (0.5, 2.0, 0.3), [(0.25, 400.0, 30.0), (0.25, 400.0, -70.0)],
                   "QTR_CMF")
    blocks = cmf_blocks(tri)
    for name in "KGHL":
        a, b = blocks["derivative"][name], blocks["formula"][name]
        print(f"eq. 3.6 block {name}: |derivative − formula| = {np.abs(a - b).max():.1e} "
              f"(largest entry {np.abs(a).max():.3g})")
    for technology in ("QTR", "SQTR", "QTR_CMF"):
        tri = Triangle([[0.0, 0.0], [2.0, 0.3], [0.6, 1.5]], (0.5, 2.0, 0.3),
                       [(0.5, 50.0, 30.0)], technology, density=40.0)
        history = dynamic_response(tri, [0, 1, 2, 3], {4: 0.3, 5: 0.2}, 4, 1.0)
        print(technology, "node 3 displacement per step:",
              np.round([h[4:6] for h in history], 6).tolist())
