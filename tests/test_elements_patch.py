"""Patch tests of every element technology (issue 4 g): a homogeneous deformation prescribed on
the boundary of a distorted mesh is reproduced exactly inside, in plane stress and on membranes
in 3D, and the multi-field elements' fibre-strain unknowns equal the fibre strains of the
displacement. Large strains and an out-of-plane rigid rotation make it a test of the
nonlinear kinematics (F = R·G) as well."""

import numpy as np
import pytest
from dolfinx import fem
from dolfinx import mesh as dmesh
from mpi4py import MPI
from util import COMM

from fibre_dolfinx.mesh import build_mesh
from fibre_dolfinx.problem import MechanicsProblem
from fibre_dolfinx.scene import load_scene
from fibre_dolfinx.solver import SNESSolver
from fibre_dolfinx.supports import rotation_matrix

ELEMENTS = ["LTR", "QTR", "QTR_SRI", "QTR_CMF", "QTR_TMF", "QUAD", "QUAD_SRI", "QUAD_CMF",
            "SQTR", "SQTR_SRI", "SQTR_CMF"]
# A stretch U that puts the bulk and both fibre families in tension (a compressed stiff fibre
# could buckle: the homogeneous state would not be the only equilibrium), then a rotation:
# in plane by 10 deg; for the membrane out of its reference plane, so that the flat membrane
# also gets the out-of-plane stiffness of its stress.
U_STRETCH = np.array([[1.10, 0.05], [0.05, 1.08]])
F_PLANE = rotation_matrix([0.0, 0.0, 1.0], np.radians(10.0), 2) @ U_STRETCH
F_SHEET = rotation_matrix([1.0, 2.0, 0.5], np.radians(35.0), 3) @ np.block(
    [[U_STRETCH, np.zeros((2, 1))], [np.zeros((1, 2)), np.ones((1, 1))]])


def scene(element: str, kind: str) -> dict:
    quad = element.startswith("QUAD")
    raw = {
        "mesh": {"geometry": "rectangle",
                 "params": {"width": 2.0, "height": 1.0, "pattern": "unstructured",
                            "cell": "quadrilateral" if quad else "triangle", "size": 0.3}},
        "kinematics": {"kind": kind, "thickness": 0.5},
        "element": {"type": element},
        # fibres at angles no mesh edge follows; a compressible bulk, so that the plane-stress
        # and membrane bulk laws differ from the fibres'
        "material": [
            {"law": "elastic_isotropic", "volume_fraction": 0.5, "modulus": 3.0,
             "poisson": 0.3},
            {"law": "elastic_fibre", "volume_fraction": 0.25, "modulus": 500.0, "angle": 30.0},
            {"law": "elastic_fibre", "volume_fraction": 0.25, "modulus": 500.0,
             "angle": -70.0},
        ],
        "output": {"fields": False, "plots": False},
    }
    return load_scene(None, raw=raw)


def homogeneous(kind: str) -> np.ndarray:
    """The displacement gradient of the homogeneous deformation (x = F_total·X)."""
    return (F_PLANE - np.eye(2)) if kind == "plane_stress" else (F_SHEET - np.eye(3))


def boundary_condition(problem, gradient):
    V = problem.V
    dim = gradient.shape[0]
    g = fem.Function(V)
    g.interpolate(lambda x: gradient @ x[:dim])
    msh = problem.mesh
    msh.topology.create_connectivity(1, 2)
    facets = dmesh.exterior_facet_indices(msh.topology)
    dofs = fem.locate_dofs_topological(V, 1, facets)
    return fem.dirichletbc(g, dofs)


@pytest.mark.parametrize("kind", ["plane_stress", "membrane"])
@pytest.mark.parametrize("element", ELEMENTS)
def test_patch(element, kind):
    """Newton from a disturbed start reaches the exact homogeneous field at every node to
    1e-10 mm (the field is O(1) mm, Newton converges to ~1e-14; 1e-10 leaves room for the
    condition number ~1e3 of a stiff-fibre patch); the CMF strains equal a0·E·a0 of the
    homogeneous deformation to 1e-12 (the constraint integrates the quadratic ε(u) exactly)."""
    sc = scene(element, kind)
    problem = MechanicsProblem(sc, build_mesh(sc, COMM))
    gradient = homogeneous(kind)
    dim = gradient.shape[0]
    exact = fem.Function(problem.V)
    exact.interpolate(lambda x: gradient @ x[:dim])
    E = 0.5 * ((np.eye(dim) + gradient).T @ (np.eye(dim) + gradient) - np.eye(dim))
    fibre_strain = {law: law.a0 @ E[:len(law.a0), :len(law.a0)] @ law.a0
                    for law in problem.assumed_strain}
    # start: the exact fields disturbed by a wavy field (also out of plane on the membrane;
    # the same on any number of ranks)
    problem.u.interpolate(lambda x: gradient @ x[:dim] + 0.003 * np.sin(
        7.0 * x[0] + 3.0 * x[1] + np.arange(dim)[:, None]))
    for law, strain in problem.assumed_strain.items():
        def wave(x, e=fibre_strain[law], bs=strain.function_space.dofmap.index_map_bs):
            mean = e + 0.003 * np.cos(5.0 * x[0] - x[1])      # TMF: also a slope across
            return mean if bs == 1 else np.vstack([mean, 0.002 * np.sin(3.0 * x[0])])
        strain.interpolate(wave)
    if problem.prolongation is not None:      # SQTR solves for increments in its space: T·L·δ
        sq, n = problem.prolongation, problem.V.dofmap.index_map.size_local * dim
        delta, reduced = sq.T.createVecLeft(), sq.T.createVecRight()
        delta.array[:] = problem.u.x.array[:n] - exact.x.array[:n]
        sq.L.mult(delta, reduced)
        sq.T.mult(reduced, delta)
        problem.u.x.array[:n] = exact.x.array[:n] + delta.array
        problem.u.x.scatter_forward()
    solver = SNESSolver(problem.residuals, problem.unknowns, problem.jacobian,
                        [boundary_condition(problem, gradient)], eps_u=1e-12, eps_d=1e-12,
                        prolongation=problem.prolongation)
    history = solver.solve()
    error = COMM.allreduce(np.abs(problem.u.x.array - exact.x.array).max(), op=MPI.MAX)
    assert error < 1e-10, (element, kind, error, len(history))
    assert len(history) - 1 <= 10                             # quadratic from close by

    for law, strain in problem.assumed_strain.items():
        # CMF: ε̄ = a0·E·a0; TMF: its mean is, and its slope across the fibre vanishes
        bs = strain.function_space.dofmap.index_map_bs
        expected = np.array([fibre_strain[law], 0.0][:bs])
        values = strain.x.array.reshape(-1, bs)
        deviation = COMM.allreduce(np.abs(values - expected).max(), op=MPI.MAX)
        assert deviation < 1e-12, (element, law.family, deviation)
    assert (len(problem.unknowns) > 1) == problem.technology.assumed_fibre_strain
    assert (len(problem.unknowns) > 1) == element.endswith(("_CMF", "_TMF"))
    solver.close()


def test_no_fibres_no_multi_field_unknowns():
    """A CMF scene without fibre fractions allocates no assumed-strain unknowns (and the
    tracer fibre of ν = 0 gets none either: it adds no stiffness to constrain)."""
    sc = scene("QTR_CMF", "plane_stress")
    sc["material"] = [dict(sc["material"][0], volume_fraction=1.0),
                      dict(sc["material"][1], volume_fraction=0.0)]
    problem = MechanicsProblem(sc, build_mesh(sc, COMM))
    assert problem.unknowns == [problem.u] and len(problem.residuals) == 1
    sc = scene("QTR_CMF", "plane_stress")
    problem = MechanicsProblem(sc, build_mesh(sc, COMM))
    assert len(problem.unknowns) == 3 and len(problem.jacobian) == 3
    # the two families do not couple directly: blocks (1, 2) and (2, 1) are left out
    assert problem.jacobian[1][2] is None and problem.jacobian[2][1] is None
    assert all(problem.jacobian[0][j] is not None for j in range(3))
