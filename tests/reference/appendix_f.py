"""Appendix F.3: a Mooney–Rivlin cube of six 10-node tetrahedra compressed to half its height
(table F.1).

Model (written from the thesis, not from fibre_dolfinx):
* eq. F.1: σ = g0/J (J − 1) I + g1/J (B − I) + g2/J (B⁻¹ − I), B = F·Fᵀ; g0 = 1.0,
  g1 = 0.0315, g2 = −0.0415 MPa; nodal forces f_a = ∫_V σ · grad_x N_a dV (eq. B.1), pulled
  back: Σ_q w_q |det dX/dξ| J σ·F⁻ᵀ·∇_X N_a.
* The 1 mm cube split into the six tetrahedra of the cone from vertex (1, 0, 0) over the three
  faces not containing it (the reconstruction); quadratic (10-node) tetrahedra with straight
  edges; a 4-point rule at a = (5 + 3√5)/20, b = (5 − √5)/20 or, as the thesis, at its
  7-digit values 0.5854102, 0.1381966.
* Bottom face z = 0 clamped; top face z = 1 held in x and y and moved by −0.5 mm in z in one
  step (imposed on the first Newton increment); node 1 of table F.1 is the mid-edge node
  (0.5, 0, 0.5).
* Newton from u = 0 with the complex-step tangent (eq. F.4–F.10), element by element.

Run ``python3 tests/reference/appendix_f.py`` to print table F.1 beside the thesis'.
"""

from __future__ import annotations

import functools
import itertools
import math
import sys
from pathlib import Path

import numpy as np

if not __package__:                      # run as a script: import the package
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from reference.newton import STEP, first_at_machine_precision, newton, print_table, thesis_rows  # noqa: E402

G0, G1, G2 = 1.0, 0.0315, -0.0415
CORNERS = np.array([[0, 0, 0], [0, 0, 1], [0, 1, 0], [0, 1, 1], [1, 0, 0], [1, 0, 1], [1, 1, 0],
                    [1, 1, 1]], dtype=float)
TETS = [[0, 1, 2, 4], [1, 2, 3, 4], [1, 3, 4, 5], [2, 3, 4, 6], [3, 4, 5, 7], [3, 4, 6, 7]]
EDGES = list(itertools.combinations(range(4), 2))       # local edges of a tetrahedron
EXACT_RULE = ((5.0 + 3.0 * math.sqrt(5.0)) / 20.0, (5.0 - math.sqrt(5.0)) / 20.0)
THESIS_RULE = (0.5854102, 0.1381966)

TABLE_F1_U = [-0.260686309183553, -0.244368257447417, -0.255314031414305, -0.253851874881629,
              -0.253774065876776, -0.253774005340125, -0.253774005340036, -0.253774005340036]
TABLE_F1_N = [None, 1.06, 2.18, 1.80, 2.07, 1.88, 1.32, 1.00]


def mesh():
    """Nodes (vertices, then one per edge at its midpoint) and the 10 nodes of each tet."""
    nodes = [tuple(c) for c in CORNERS]
    index = {}
    cells = []
    for tet in TETS:
        cell = list(tet)
        for i, j in EDGES:
            key = tuple(sorted((tet[i], tet[j])))
            if key not in index:
                index[key] = len(nodes)
                nodes.append(tuple(0.5 * (CORNERS[key[0]] + CORNERS[key[1]])))
            cell.append(index[key])
        cells.append(cell)
    return np.array(nodes), np.array(cells)


def reference_gradients(points: np.ndarray) -> np.ndarray:
    """∇_ξ N of the 10-node tetrahedron at each point: (points, 10, 3). N_i = L_i (2 L_i − 1)
    at the vertices, 4 L_i L_j at the edges, L = (1 − ξ − η − ζ, ξ, η, ζ)."""
    dL = np.array([[-1.0, -1.0, -1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    out = []
    for p in points:
        L = np.array([1.0 - p.sum(), *p])
        grads = [(4.0 * L[i] - 1.0) * dL[i] for i in range(4)]
        grads += [4.0 * (L[i] * dL[j] + L[j] * dL[i]) for i, j in EDGES]
        out.append(grads)
    return np.array(out)


def rule(a: float, b: float):
    points = np.array([[b, b, b], [a, b, b], [b, a, b], [b, b, a]])
    return points, np.full(4, 1.0 / 24.0)


def cauchy_stress(F: np.ndarray) -> np.ndarray:
    """Eq. F.1 for a batch of deformation gradients (..., 3, 3), complex-step safe."""
    J = np.linalg.det(F)[..., None, None]
    B = F @ np.swapaxes(F, -1, -2)
    eye = np.eye(3)
    return (G0 * (J - 1.0) * eye + G1 * (B - eye) + G2 * (np.linalg.inv(B) - eye)) / J


class Cube:
    def __init__(self, abscissae=EXACT_RULE):
        self.nodes, self.cells = mesh()
        points, self.weights = rule(*abscissae)
        dN = reference_gradients(points)                     # (q, 10, 3)
        self.grad, self.det = [], []
        for cell in self.cells:
            X = self.nodes[cell[:4]]
            jac = np.array([X[1] - X[0], X[2] - X[0], X[3] - X[0]]).T       # dX/dξ
            self.grad.append(dN @ np.linalg.inv(jac))        # ∇_X N: (q, 10, 3)
            self.det.append(abs(np.linalg.det(jac)))
        self.n = 3 * len(self.nodes)

    def element_forces(self, e: int, ue: np.ndarray) -> np.ndarray:
        """Nodal forces of element e for a batch of element displacements (..., 10, 3)."""
        g = self.grad[e]
        F = np.eye(3) + np.einsum("...ai,qaj->...qij", ue, g)
        sigma = cauchy_stress(F)
        J = np.linalg.det(F)[..., None, None]
        P = J * sigma @ np.linalg.inv(np.swapaxes(F, -1, -2))        # J σ F⁻ᵀ
        return np.einsum("q,...qij,qaj->...ai", self.weights * self.det[e], P, g)

    def residual(self, u: np.ndarray) -> np.ndarray:
        r = np.zeros(self.n)
        for e, cell in enumerate(self.cells):
            r.reshape(-1, 3)[cell] += self.element_forces(e, u.reshape(-1, 3)[cell])
        return r

    def jacobian(self, u: np.ndarray) -> np.ndarray:
        """Assembled complex-step derivative: 30 perturbed copies of each element at once."""
        K = np.zeros((self.n, self.n))
        for e, cell in enumerate(self.cells):
            ue = u.reshape(-1, 3)[cell].astype(complex)
            batch = np.repeat(ue[None], 30, axis=0)
            batch.reshape(30, 30)[np.arange(30), np.arange(30)] += 1j * STEP
            ke = np.imag(self.element_forces(e, batch)).reshape(30, 30).T / STEP
            dofs = (3 * cell[:, None] + np.arange(3)).ravel()
            K[np.ix_(dofs, dofs)] += ke
        return K


@functools.lru_cache
def solve(abscissae=EXACT_RULE, iterations: int = 10, size: float = 1.0):
    """Newton records of the compression to half the height; `size` scales the cube (the
    thesis: the convergence does not depend on it)."""
    cube = Cube(abscissae)
    cube.nodes = cube.nodes * size
    cube.grad = [g / size for g in cube.grad]
    cube.det = [d * size ** 3 for d in cube.det]
    z = cube.nodes[:, 2]
    fixed, prescribed = [], {}
    for node in np.flatnonzero(np.isclose(z, 0.0)):
        fixed += [3 * node, 3 * node + 1, 3 * node + 2]
    for node in np.flatnonzero(np.isclose(z, size)):
        fixed += [3 * node, 3 * node + 1]
        prescribed[3 * node + 2] = -0.5 * size
    free = np.setdiff1d(np.arange(cube.n), fixed + list(prescribed))
    node1 = int(np.flatnonzero(np.all(np.isclose(cube.nodes, [0.5 * size, 0.0, 0.5 * size]),
                                      axis=1))[0])
    return newton(cube.residual, np.zeros(cube.n), free, iterations, lambda u: u[3 * node1 + 2],
                  jacobian=cube.jacobian, prescribed=prescribed)


if __name__ == "__main__":
    thesis = solve(THESIS_RULE)
    print_table("table F.1 (the thesis' 7-digit 4-point rule)", thesis_rows(thesis), TABLE_F1_U,
                TABLE_F1_N)
    print(f"machine precision at iteration {first_at_machine_precision(thesis) + 1}")
    exact = solve(EXACT_RULE)
    print_table("the exact 4-point rule", thesis_rows(exact), TABLE_F1_U, TABLE_F1_N)
    print(f"converged value, exact rule − table: {exact[-1]['value'] - TABLE_F1_U[-1]:.2e}")
