"""Verification helpers: tangent matrices side by side, blocks of them, convergence tables."""

from __future__ import annotations

import numpy as np
from dolfinx import fem
from mpi4py import MPI
from petsc4py import PETSc

from ..core import _compat
from ..mesh.locations import nearest_node, node_marker
from ..outputs.plots import deformed_cell_corners


def assemble_matrix(problem, tangent: str) -> PETSc.Mat:
    """The displacement-block Jacobian of the problem's current state, without any boundary
    conditions, for tangent "ufl", "thesis" or "symmetric"."""
    return _assemble(problem.tangent_form(tangent), problem.jit_options)


def _assemble(expr, jit_options: dict | None) -> PETSc.Mat:
    forms = _compat.forms_by_rule(expr, jit_options)
    A = _compat.create_matrix(forms[0])
    for form in forms:
        _compat.assemble_matrix_into(A, form, [])
    A.assemble()
    return A


def residual_vector(problem) -> PETSc.Vec:
    """The displacement block's residual F_int − F_ext (follower loads; no nodal loads, no
    supports) at the problem's current state, after its local updates (return mappings, the
    tools' gaps)."""
    problem.before_assembly()
    residual = problem.residuals[0]
    if problem.external[0] is not None:
        residual = residual - problem.external[0]
    forms = _compat.forms_by_rule(residual, problem.jit_options)
    b = _compat.create_vector(forms[0])
    for form in forms:
        _compat.assemble_vector_into(b, form)
    b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
    return b


def jacobian_error(problem, direction: fem.Function, step: float, tangent: str = "ufl") -> float:
    """||(R(u + h v) − R(u − h v))/(2h) − K(u)·v|| / ||K(u)·v||: the central-difference check
    of the tangent in direction v (error O(h²) for a consistent tangent). Leaves u as it was."""
    u = problem.u
    start = u.x.array.copy()
    results = []
    for sign in (1.0, -1.0):
        u.x.array[:] = start + sign * step * direction.x.array
        results.append(residual_vector(problem))
    u.x.array[:] = start
    problem.before_assembly()
    K = assemble_matrix(problem, tangent)
    Kv = K.createVecLeft()
    K.mult(_compat.function_vector(direction), Kv)
    difference = results[0]
    difference.axpy(-1.0, results[1])
    difference.scale(0.5 / step)
    difference.axpy(-1.0, Kv)
    error = difference.norm() / Kv.norm()
    for obj in (*results, Kv, K):
        obj.destroy()
    return error


def relative_difference(A: PETSc.Mat, B: PETSc.Mat) -> float:
    """||A − B||_F / ||A||_F (collective)."""
    norm = A.norm(PETSc.NormType.FROBENIUS)
    D = A.copy()
    D.axpy(-1.0, B)
    diff = D.norm(PETSc.NormType.FROBENIUS)
    D.destroy()
    return diff / norm


def tangent_agreement(problem, tangent: str = "thesis") -> float:
    """||K_ufl − K_tangent|| / ||K_ufl|| at the problem's current state."""
    expressions = [problem.tangent_form(t) for t in ("ufl", tangent)]
    # the two tangents' cold kernels shared out over the ranks (one after the other, rank 0
    # compiled both while the others waited: 5.2 s against 0 s in the rate law's test, cold)
    _compat.compile_ahead(problem.comm, _compat.ufl_forms_by_rule(
        expressions, problem.jit_options), problem.jit_options)
    K_ufl, K = (_assemble(e, problem.jit_options) for e in expressions)
    value = relative_difference(K_ufl, K)
    K_ufl.destroy()
    K.destroy()
    return value


def node_block(A: PETSc.Mat, V: fem.FunctionSpace, point: list[float]) -> np.ndarray:
    """The (bs x bs) block of A for the node nearest to `point`, on every rank."""
    bs = V.dofmap.index_map_bs
    blocks = fem.locate_dofs_geometrical(V, node_marker(nearest_node(V, point)))
    n_owned = V.dofmap.index_map.size_local
    owned = blocks[blocks < n_owned]
    block = np.zeros((bs, bs))
    if len(owned):
        first = V.dofmap.index_map.local_range[0]
        rows = [(first + int(owned[0])) * bs + i for i in range(bs)]
        block = A.getValues(rows, rows)
    return V.mesh.comm.allreduce(block, op=MPI.SUM)


def interpolate_displacement(problem, function) -> None:
    """Set the displacement from a callable x (3, n) -> (dim, n), e.g. a random smooth field."""
    problem.u.interpolate(function)
    problem.u.x.scatter_forward()


def thesis_table(iterations: list[dict], probe: str) -> list[tuple[int, float, float | None]]:
    """(iteration, probe value, n) rows as the thesis tabulates them (tables C.1, D.2, E.1):
    row i shows the convergence power n_{i+1} = log ε_{i+1} / log ε_i of eq. C.23."""
    its = [r for r in iterations if r["iteration"] > 0]
    rows = []
    for k, record in enumerate(its):
        n_next = its[k + 1]["power_d"] if k + 1 < len(its) else None
        rows.append((record["iteration"], record["probes"][probe], n_next))
    return rows


def iterations_to_machine_precision(step: dict) -> int:
    """The first iterate k of a step record (summary["steps"][i]) that no later correction
    changes by more than 1e-14 relative (ε_d,k+1 < 1e-14), as the thesis' tables show it: the
    last row whose digits still move. StopIteration if the step never got there."""
    eps = [r["eps_d"] for r in step["iterations"] if r["iteration"] > 0]
    return next(i for i, e in enumerate(eps) if e < 1e-14)


def smallest_element_angle(problem) -> float:
    """The smallest interior angle [deg] of the deformed triangles (collective)."""
    corners = deformed_cell_corners(problem)
    smallest = 180.0
    for k in range(corners.shape[1]):
        a = corners[:, (k + 1) % 3] - corners[:, k]
        b = corners[:, (k + 2) % 3] - corners[:, k]
        cosine = np.einsum("ij,ij->i", a, b) / (np.linalg.norm(a, axis=1)
                                                 * np.linalg.norm(b, axis=1))
        if len(cosine):
            smallest = min(smallest, float(np.degrees(np.arccos(np.clip(cosine, -1, 1))).min()))
    return problem.comm.allreduce(smallest, op=MPI.MIN)


def compare_with_thesis(rows: list[tuple], thesis_u: list[float],
                        thesis_n: list[float | None], columns: list[str],
                        reference: str = "thesis") -> str:
    """Side-by-side text table: iteration, our value(s), the reference (thesis) value, the
    difference, our power n and the thesis' (rows: (iteration, value, [more values...], n))."""
    head = f"{'it':>3} " + " ".join(f"{c:>19}" for c in columns) + \
        f" {reference:>19} {'diff':>9} {'n':>5} {'n thesis':>8}"
    lines = [head]
    for k, row in enumerate(rows):
        values, n = row[1:-1], row[-1]
        ref = thesis_u[k] if k < len(thesis_u) else None
        ref_n = thesis_n[k] if k < len(thesis_n) else None
        lines.append(f"{row[0]:3d} " + " ".join(f"{v:19.15f}" for v in values)
                     + (f" {ref:19.15f} {values[0] - ref:9.1e}" if ref is not None
                        else f" {'':19} {'':9}")
                     + f" {'-' if n is None else format(n, '.2f'):>5}"
                     + f" {'-' if ref_n is None else format(ref_n, '.2f'):>8}")
    return "\n".join(lines)


def nodal_field(u: fem.Function) -> tuple[np.ndarray, np.ndarray]:
    """(coordinates (n, 3), values (n, bs)) of all nodes of u, gathered on every rank and
    sorted by position: comparable between runs whose meshes are partitioned differently."""
    V = u.function_space
    bs, n_owned = V.dofmap.index_map_bs, V.dofmap.index_map.size_local
    X = V.tabulate_dof_coordinates()[:n_owned]
    values = u.x.array[: n_owned * bs].reshape(-1, bs)
    parts = V.mesh.comm.allgather((X, values))
    X = np.concatenate([p[0] for p in parts])
    values = np.concatenate([p[1] for p in parts])
    order = np.lexsort(np.round(X, 10).T[::-1])
    return X[order], values[order]


def condition_number(problem, tangent: str = "ufl") -> float | None:
    """An estimate of the 1-norm condition number κ₁ = ‖K‖₁ ‖K⁻¹‖₁ of the displacement-block
    Jacobian at the current state, restricted to the dofs without Dirichlet conditions
    (Higham–Tisseur block estimate of ‖K⁻¹‖₁, four columns, with a sparse LU on rank 0;
    usually exact, never above it; collective, the same on every rank). Problems solved through
    a prolongation (rigid links, SQTR) give None."""
    import scipy.sparse as sp
    from scipy.sparse.linalg import LinearOperator, onenormest, splu

    if problem.prolongation is not None:
        return None
    A = assemble_matrix(problem, tangent)
    start, _ = A.getOwnershipRange()
    indptr, indices, values = A.getValuesCSR()
    A.destroy()
    V = problem.V
    bs = V.dofmap.index_map_bs
    n_owned = V.dofmap.index_map.size_local * bs
    held = np.unique(np.concatenate([_compat.bc_owned_dofs(bc, n_owned) for bc in problem.bcs]
                                    or [np.zeros(0, dtype=np.int32)])) + start
    comm = problem.comm
    parts = comm.gather((start, indptr, indices, values, held), root=0)
    kappa = None
    if comm.rank == 0:
        blocks = [sp.csr_matrix((v, i, p), shape=(len(p) - 1, V.dofmap.index_map.size_global * bs))
                  for _, p, i, v, _ in sorted(parts, key=lambda part: part[0])]
        K = sp.vstack(blocks).tocsc()
        free = np.setdiff1d(np.arange(K.shape[0]), np.concatenate([part[4] for part in parts]))
        K = K[free][:, free].tocsc()
        lu = splu(K)
        inverse = LinearOperator(K.shape, matvec=lu.solve,
                                 rmatvec=lambda x: lu.solve(x, trans="T"))
        state = np.random.get_state()            # the estimate starts from random columns:
        np.random.seed(0)                        # the same ones every time
        kappa = float(sp.linalg.norm(K, 1) * onenormest(inverse, t=4))
        np.random.set_state(state)
    return comm.bcast(kappa, root=0)


# -- a run's summary read back (summary["steps"], as Simulation.run returns it) ----------------

def converged_steps(summary: dict) -> list[dict]:
    """The converged step records of a run's summary (cut-back attempts left out)."""
    return [s for s in summary["steps"] if s["converged"]]


def newton_iterations(summary: dict) -> dict:
    """Newton iterations per converged step ("per_step") and the number of failed, cut-back
    attempts ("failed_attempts") of a run's summary."""
    steps = converged_steps(summary)
    return {"per_step": [len(s["iterations"]) - 1 for s in steps],
            "failed_attempts": len(summary["steps"]) - len(steps)}


def quadratic_constants(summary: dict, below: float = 1e-2, above: float = 1e-8) -> list[float]:
    """C = ε_{k+1}/ε_k² (ε = ε_d) of the last pair of iterations of each converged step with
    ε_k < `below` and ε_{k+1} > `above`: a bounded C is quadratic convergence, C measuring how
    far from the solution it sets in (~ 1/C). `above` keeps round-off out: the floor of ε_d
    lies near κ₁·ε_machine (1e-9 for the McKibben tangent's κ₁ ≈ 3e6, condition_number).
    Steps without such a pair contribute nothing."""
    constants = []
    for step in converged_steps(summary):
        eps = [r["eps_d"] for r in step["iterations"] if r["iteration"] > 0]
        pairs = [(a, b) for a, b in zip(eps[:-1], eps[1:], strict=True)
                 if a < below and b > above]
        if pairs:
            constants.append(pairs[-1][1] / pairs[-1][0] ** 2)
    return constants


def sampled_minimum(x: list[float], y: list[float]) -> dict:
    """The smallest y of a sampled curve: the vertex of the parabola through the smallest
    sample and its two neighbours ("at" in x's units, "value", "interior": True), or the
    smallest sample itself when it is the first or the last ("interior": False)."""
    k = int(np.argmin(y))
    if 0 < k < len(y) - 1:
        a, b, c = np.polyfit(x[k - 1:k + 2], y[k - 1:k + 2], 2)
        return {"at": -b / (2 * a), "value": c - b * b / (4 * a), "interior": True}
    return {"at": x[k], "value": y[k], "interior": False}
