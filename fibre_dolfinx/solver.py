"""One thin wrapper over PETSc SNES (newtonls) for lists of residual forms and unknowns.

The residual of block i is F_i(u) − ext_i(u) − nodal loads, with Dirichlet conditions acting on
the Newton increment (cookbook r02): rows of constrained dofs hold x − g. The wrapper keeps the
internal-force vector of block 0 (the displacement) so that the unbalance norm
ε_u = ||R − F|| / ||R|| and reactions follow without another assembly, and records after every
iteration ε_u, ε_d = ||Δu|| / ||u|| (eq. 2.48) and the convergence power n = log ε_i / log ε_{i−1}
(eq. C.23). A step converges when ε_u ≤ eps_u and ε_d ≤ eps_d for every unknown, or, with
roundoff_stop, when ε_d has stagnated at round-off level; anything else raises NonConvergence.
PETSc options live under a per-solver prefix and are removed again by close().

With a `prolongation` (the semi-quadratic triangle), block 0 is solved for reduced increments
Δq from the displacement u_n at the start of the solve, u = u_n + T·Δq: Newton on Pᵀ·R and
Pᵀ·K·P (PETSc PtAP), P = diag(T, I, ...), with T as the prolongation holds it at solve() (it
may follow the deformation between steps). The supports become rows Δq_k − Δg_k (Jacobian rows
replaced by identity rows, no lifting needed); reactions are the work-consistent nodal forces
Lᵀ·Tᵀ·R on the full space; ε_d of block 0 is ||T·δq|| / ||u|| in the full space.

With a `scalar` unknown (a pressure under enclosed-volume control), the Newton vector gets one
more entry, owned by rank 0 (the 'Real' space 0.5.2 lacks), and the system is bordered:

    [ K   c ] [Δu]     [R(u, s)     ]      c = ∂R/∂s (a linear form), r = ∂g/∂u (a linear form),
    [ rᵀ  0 ] [Δs] = − [g(u) − target],    g a functional (e.g. the enclosed volume).

K is assembled as without it; the bordered matrix is a MatNest converted to AIJ for the LU.
Entries of c and r at supported dofs are zero (the supports fix those increments).
"""

from __future__ import annotations

import itertools
import math
import sys
import time
import traceback
from collections.abc import Callable

import numpy as np
from dolfinx import fem
from mpi4py import MPI
from petsc4py import PETSc

from . import _compat
from .errors import NonConvergence

REASONS = {v: k for k, v in vars(PETSc.SNES.ConvergedReason).items() if isinstance(v, int)}
_instances = itertools.count()
ROUNDOFF = 1e-13


def _power(eps: float | None, previous: float | None) -> float | None:
    """n = log ε_i / log ε_{i−1} (eq. C.23); undefined when either is 0, 1 or missing."""
    if eps is None or previous is None or eps <= 0.0 or previous <= 0.0 or previous == 1.0:
        return None
    return math.log(eps) / math.log(previous)


class SNESSolver:
    """Newton's method on the blocks [u_0, u_1, ...]; block 0 is the displacement."""

    def __init__(self, residuals: list, unknowns: list[fem.Function], jacobian: list[list],
                 bcs: list, *, external: list | None = None,
                 nodal_loads: Callable[[np.ndarray], None] | None = None,
                 eps_u: float = 1e-9, eps_d: float = 1e-9, max_it: int = 25,
                 roundoff_stop: bool = True, line_search: str = "basic",
                 linear_solver: str = "mumps", options: dict | None = None,
                 on_iteration: Callable[[dict], None] | None = None,
                 before_assembly: Callable[[], None] | None = None,
                 jit_options: dict | None = None, prolongation=None, scalar=None):
        self.unknowns = unknowns
        self.comm = unknowns[0].function_space.mesh.comm
        self.eps_u, self.eps_d, self.roundoff_stop = eps_u, eps_d, roundoff_stop
        self.on_iteration, self.nodal_loads = on_iteration, nodal_loads
        self.before_assembly = before_assembly
        self.timing = {"jit_s": 0.0, "assemble_s": 0.0, "solve_s": 0.0}

        t0 = time.perf_counter()
        # one compiled form per quadrature rule and block (FFCx 0.5: _compat.split_by_quadrature)
        self.F = [_compat.forms_by_rule(f, jit_options) for f in residuals]
        external = external or [None] * len(residuals)
        self.ext = [[] if e is None else _compat.forms_by_rule(-e, jit_options) for e in external]
        self.J = _compat.block_forms_by_rule(jacobian, jit_options)
        self.scalar = scalar
        if scalar is not None:
            if prolongation is not None:
                raise ValueError("a scalar unknown cannot be combined with a prolongation")
            self.constraint = _compat.form(scalar.constraint, jit_options)
            self.column = _compat.forms_by_rule(scalar.column, jit_options)
            self.row = _compat.forms_by_rule(scalar.row, jit_options)
        self.timing["jit_s"] = time.perf_counter() - t0

        spaces = [u.function_space for u in unknowns]
        self.maps = _compat.block_maps(spaces)
        full_sizes = [im.size_local * bs for im, bs in self.maps]
        self.local_sizes = [(im.size_local + im.num_ghosts) * bs for im, bs in self.maps]
        self.bcs = bcs
        self.bcs_by_block = [[bc for bc in bcs if _compat.bc_in_space(bc, V)] for V in spaces]
        self.prolongation = prolongation
        self.sizes = list(full_sizes)          # owned sizes of the blocks Newton works on
        self.free = []
        if prolongation is not None:
            if any(self.bcs_by_block[1:]):
                raise ValueError("with a prolongation, supports act on block 0 only")
            self.sizes[0] = prolongation.size
            self.free = [None] + [np.ones(n, dtype=bool) for n in self.sizes[1:]]  # see solve
        else:
            for size, block_bcs in zip(self.sizes, self.bcs_by_block, strict=True):
                mask = np.ones(size, dtype=bool)
                for bc in block_bcs:
                    mask[_compat.bc_owned_dofs(bc, size)] = False
                self.free.append(mask)
        self.vector_maps = list(self.maps)
        if scalar is not None:                  # one more block: the scalar, on rank 0
            self.vector_maps.append((_compat.single_dof_map(self.comm), 1))
            n = 1 if self.comm.rank == 0 else 0
            self.sizes.append(n)
            self.local_sizes.append(n)
            self.free.append(np.ones(n, dtype=bool))
            full_sizes = full_sizes + [n]
        self.offsets = np.concatenate([[0], np.cumsum(self.sizes)]).astype(int)
        self.full_offsets = np.concatenate([[0], np.cumsum(full_sizes)]).astype(int)

        self.b_full = _compat.create_vector_from_maps(self.vector_maps)
        self.lifted = self.b_full.duplicate()
        if prolongation is None:
            self.b, self.x = self.b_full, self.b_full.duplicate()
            self.A = _compat.create_matrix_block(_compat.block_pattern(self.J))
            if scalar is not None:               # the pattern needs entries (even zero)
                self.A_fields = self.A
                for rule in self.J:
                    _compat.assemble_matrix_block_into(self.A_fields, rule, [])
                self.A_fields.assemble()
                dense = np.ones(full_sizes[0])      # a full border, so the pattern holds
                self.A = self._bordered(dense, dense)
        else:
            self.full_sizes = full_sizes
            self.P = _block_diagonal(prolongation.T, full_sizes, self.sizes, self.comm)
            self.R = _block_diagonal(prolongation.L, self.sizes, full_sizes, self.comm)
            self.A_full = _compat.create_matrix_block(_compat.block_pattern(self.J))
            for rule in self.J:             # entries (even zero) fix the structure for PtAP
                _compat.assemble_matrix_block_into(self.A_full, rule, [])
            self.A_full.assemble()
            self.A = self.A_full.ptap(self.P)
            self.A.setOption(PETSc.Mat.Option.KEEP_NONZERO_PATTERN, True)
            self.x = self.P.createVecRight()        # reduced unknowns
            self.b = self.x.duplicate()
            self.x_full = self.b_full.duplicate()
            self.base = self.x_full.duplicate()      # u_n in block 0, zero in the others
            self.work = [self.x_full.duplicate(), self.x_full.duplicate()]
            self.reduced_internal = self.x.duplicate()
            self.internal_vector = self.x_full.duplicate()
        self.x_prev = self.x.duplicate()
        self.internal = np.zeros(full_sizes[0])   # internal nodal forces of the displacement
        self.reaction = np.zeros(full_sizes[0])   # internal minus external: reactions
        self.history: list[dict] = []

        self.prefix = f"fibre{next(_instances)}_"
        self.options = {"snes_type": "newtonls", "snes_linesearch_type": line_search,
                        "snes_max_it": str(max_it), "ksp_type": "preonly", "pc_type": "lu",
                        "pc_factor_mat_solver_type": linear_solver}
        self.options.update(options or {})
        db = PETSc.Options()
        for key, value in self.options.items():
            db[self.prefix + key] = value
        snes = PETSc.SNES().create(self.comm)
        snes.setOptionsPrefix(self.prefix)
        snes.setFunction(self._collective(self._residual), self.b)
        snes.setJacobian(self._collective(self._jacobian), self.A)
        snes.setMonitor(self._collective(self._monitor))
        snes.setConvergenceTest(self._collective(self._converged))
        snes.setFromOptions()
        snes.getKSP().setFromOptions()
        self.snes = snes

    def _collective(self, callback: Callable) -> Callable:
        """Callbacks run collectively inside SNES: an exception on one rank would leave the
        others waiting in their next collective call, so in parallel it aborts the MPI job
        (after printing the traceback); in serial it propagates as usual."""
        if self.comm.size == 1:
            return callback

        def guarded(*args):
            try:
                return callback(*args)
            except Exception:
                traceback.print_exc()
                sys.stderr.flush()
                self.comm.Abort(1)
        return guarded

    # -- vectors ↔ functions ------------------------------------------------------------------
    def _to_functions(self, x: PETSc.Vec) -> list[np.ndarray]:
        if self.prolongation is not None:
            self.P.mult(x, self.x_full)            # u = u_n + T·Δq
            self.x_full.axpy(1.0, self.base)
            x = self.x_full
        x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        local = _compat.get_local_vectors(x, self.vector_maps)
        if self.scalar is not None:
            value = local.pop()
            self.scalar.constant.value = self.comm.bcast(
                float(value[0]) if len(value) else None, root=0)
        for array, u in zip(local, self.unknowns, strict=True):
            u.x.array[:] = array
        return local

    def _from_functions(self, x: PETSc.Vec) -> None:
        full = x if self.prolongation is None else self.x_full
        _compat.scatter_local_vectors(full, [u.x.array for u in self.unknowns]
                                      + self._scalar_arrays(), self.vector_maps)
        full.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        if self.prolongation is not None:        # start: u_n in base, Δq = 0, other blocks
            self.base_local = self.unknowns[0].x.array.copy()
            _compat.scatter_local_vectors(self.base, [self.base_local] + [
                np.zeros(n) for n in self.local_sizes[1:]], self.maps)
            self.R.mult(full, x)
            self._blocks(x)[0][:] = 0.0

    def _refresh_prolongation(self) -> None:
        """P, R and the reduced supports from the prolongation's current T and L."""
        prolongation = self.prolongation
        _block_diagonal(prolongation.T, self.full_sizes, self.sizes, self.comm, out=self.P)
        _block_diagonal(prolongation.L, self.sizes, self.full_sizes, self.comm, out=self.R)
        self.reduced_bcs = prolongation.dirichlet(self.bcs_by_block[0])
        mask = np.ones(self.sizes[0], dtype=bool)
        mask[self.reduced_bcs.rows] = False
        self.free[0] = mask
        first = self.x.getOwnershipRange()[0]
        self.bc_rows = (first + self.reduced_bcs.rows).astype(PETSc.IntType)

    def _blocks(self, vec: PETSc.Vec, offsets: np.ndarray | None = None) -> list[np.ndarray]:
        """Owned entries of each block (views)."""
        array = vec.array
        offsets = self.offsets if offsets is None else offsets
        return [array[a:b] for a, b in itertools.pairwise(offsets)]

    def _block_norm(self, owned: np.ndarray, mask: np.ndarray | None = None) -> float:
        values = owned if mask is None else owned[mask]
        return math.sqrt(self.comm.allreduce(float(np.dot(values, values)), op=MPI.SUM))

    # -- SNES callbacks ---------------------------------------------------------------------------
    def _residual(self, snes, x, b) -> None:
        t0 = time.perf_counter()
        x_local = self._to_functions(x)
        if self.before_assembly is not None:
            self.before_assembly()
        reduced = self.prolongation is not None
        full = self.b_full if reduced else b        # residual of the full spaces
        self._assemble_into(full, [self.F])
        if reduced:                                 # internal forces (ε_u): Tᵀ·F_int
            self.P.multTranspose(full, self.reduced_internal)
        else:
            self.internal[:] = self._blocks(full)[0]
        if any(self.ext):
            self._assemble_into(self.lifted, [self.ext])
            full.axpy(1.0, self.lifted)
        if self.nodal_loads is not None:
            self.nodal_loads(self._blocks(full, self.full_offsets)[0])
        # reactions: the residual before supports act (internal minus external forces)
        if reduced:
            self.P.multTranspose(full, b)          # Pᵀ·R
            self.R.multTranspose(b, self.internal_vector)     # work-consistent: Lᵀ·Tᵀ·R
            self.reaction[:] = self._blocks(self.internal_vector, self.full_offsets)[0]
            owned = self._blocks(b)[0]             # supports: rows q_k − g_k
            rows = self.reduced_bcs.rows
            owned[rows] = self._blocks(x)[0][rows] - self.reduced_bcs.targets(
                x_local[0], self.base_local)
        else:
            self.reaction[:] = self._blocks(full)[0]
            self._assemble_into(self.lifted, [], lifting=x_local)
            b.axpy(1.0, self.lifted)
            for owned, block_bcs, x0 in zip(self._blocks(b), self.bcs_by_block, x_local,
                                            strict=False):
                _compat.set_bc(owned, block_bcs, x0, -1.0)
        if self.scalar is not None:             # g(u) − target on rank 0
            g = self.comm.allreduce(_compat.assemble_scalar(self.constraint), op=MPI.SUM)
            self._blocks(b)[-1][:] = g - self.scalar.target
        self.timing["assemble_s"] += time.perf_counter() - t0

    def _assemble_into(self, vec: PETSc.Vec, form_lists: list, lifting=None) -> None:
        """vec ← Σ of the blocks' forms (each a list of per-rule forms), and, with `lifting`
        (the local arrays of x), the Dirichlet lifting −A(g − x) of every rule's Jacobian."""
        local = [np.zeros(n) for n in self.local_sizes[:len(self.maps)]]
        for forms_by_block in form_lists:
            for array, forms in zip(local, forms_by_block, strict=True):
                for form in forms:
                    _compat.assemble_vector_array(array, form)
        if lifting is not None:
            for i, array in enumerate(local):
                for rule in self.J:
                    _compat.apply_lifting(array, rule[i], self.bcs_by_block, lifting, -1.0)
        _compat.scatter_local_vectors(vec, local + self._scalar_arrays(0.0), self.vector_maps)
        vec.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)

    def _scalar_arrays(self, value: float | None = None) -> list[np.ndarray]:
        """The scalar block's local array (its value on rank 0), or nothing without one."""
        if self.scalar is None:
            return []
        value = float(self.scalar.constant.value) if value is None else value
        return [np.full(1 if self.comm.rank == 0 else 0, value)]

    def _jacobian(self, snes, x, A, P) -> None:
        t0 = time.perf_counter()
        self._to_functions(x)
        if self.prolongation is None:
            K = A if self.scalar is None else self.A_fields
            K.zeroEntries()
            for rule in self.J:
                _compat.assemble_matrix_block_into(K, rule, self.bcs)
            K.assemble()
            if self.scalar is not None:
                column, row = (self._border_vector(forms) for forms in (self.column, self.row))
                self._bordered(column, row, out=A)
        else:
            self.A_full.zeroEntries()
            for rule in self.J:
                _compat.assemble_matrix_block_into(self.A_full, rule, [])
            self.A_full.assemble()
            self.A_full.ptap(self.P, result=A)     # Pᵀ·K·P
            A.zeroRows(self.bc_rows, diag=1.0)
        self.timing["assemble_s"] += time.perf_counter() - t0

    def _border_vector(self, forms: list) -> np.ndarray:
        """Owned block-0 entries of a linear form, zero at supported dofs."""
        self._assemble_into(self.lifted, [[forms] + [[]] * (len(self.maps) - 1)])
        values = self._blocks(self.lifted)[0].copy()
        values[~self.free[0]] = 0.0
        return values

    def _bordered(self, column: np.ndarray, row: np.ndarray, out: PETSc.Mat | None = None):
        """[[K, c], [rᵀ, 0]] (K = the field blocks) as one AIJ matrix for the LU, built from
        K's CSR (0.5.2's block matrices crash MatConvert of a MatNest). Global numbering: rank
        0's field rows, the scalar, then the other ranks' field rows (dolfinx's block layout).
        c, r: owned block-0 entries (zero where supported)."""
        indptr, cols, vals = self.A_fields.getValuesCSR()
        ranges = np.asarray(self.A_fields.getOwnershipRangesColumn())
        scalar = int(ranges[1])                          # the scalar follows rank 0's rows
        cols = np.where(cols >= ranges[1], cols + 1, cols)
        n_rows = len(indptr) - 1
        row_of = np.repeat(np.arange(n_rows), np.diff(indptr))
        border = np.zeros(n_rows)
        border[:len(column)] = column
        rows_all = np.concatenate([row_of, np.arange(n_rows)])
        cols_all = np.concatenate([cols, np.full(n_rows, scalar)])
        vals_all = np.concatenate([vals, border])
        first = self.A_fields.getOwnershipRange()[0]
        block0 = first + np.arange(len(row)) + (1 if self.comm.rank > 0 else 0)
        gathered = self.comm.gather((block0, row), root=0)
        if self.comm.rank == 0:                          # the scalar's row, with its diagonal
            g_cols = np.concatenate([c for c, _ in gathered] + [[scalar]])
            g_vals = np.concatenate([v for _, v in gathered] + [[0.0]])
            rows_all = np.concatenate([rows_all, np.full(len(g_cols), n_rows)])
            cols_all = np.concatenate([cols_all, g_cols])
            vals_all = np.concatenate([vals_all, g_vals])
        n_local = n_rows + self.sizes[-1]
        order = np.lexsort((cols_all, rows_all))
        csr = (np.concatenate([[0], np.cumsum(np.bincount(rows_all, minlength=n_local))])
               .astype(PETSc.IntType), cols_all[order].astype(PETSc.IntType),
               vals_all[order].astype(PETSc.ScalarType))
        if out is not None:
            out.zeroEntries()
            out.setValuesCSR(*csr)
            out.assemble()
            return out
        M = PETSc.Mat().createAIJ(((n_local, None), (n_local, None)), csr=csr, comm=self.comm)
        M.assemble()
        return M

    def _monitor(self, snes, it: int, fnorm: float) -> None:
        t0 = time.perf_counter()
        x = snes.getSolution()
        residual = self._blocks(snes.getFunction()[0])
        unbalance = self._block_norm(residual[0], self.free[0])
        reaction = self._block_norm(self.internal if self.prolongation is None
                                    else self._blocks(self.reduced_internal)[0])
        eps_u = unbalance / reaction if reaction > 0.0 else (0.0 if unbalance == 0.0 else math.inf)
        eps_d = []
        if it > 0:
            self.x_prev.aypx(-1.0, x)            # x_prev ← x − x_prev
            deltas, totals = self._blocks(self.x_prev), self._blocks(x)
            if self.prolongation is not None:    # block 0 in the full space: ||T·δq|| / ||u||
                self.P.mult(self.x_prev, self.work[0])
                self.P.mult(x, self.work[1])
                self.work[1].axpy(1.0, self.base)
                deltas[0], totals[0] = (self._blocks(w, self.full_offsets)[0] for w in self.work)
            for delta, total in zip(deltas, totals, strict=True):
                dn, tn = self._block_norm(delta), self._block_norm(total)
                eps_d.append(dn / tn if tn > 0.0 else (0.0 if dn == 0.0 else math.inf))
        x.copy(self.x_prev)
        previous = self.history[-1] if self.history else {}
        record = {
            "iteration": it,
            "eps_u": eps_u,
            "eps_d": eps_d[0] if eps_d else None,
            "power_u": _power(eps_u, previous.get("eps_u")),
            "power_d": _power(eps_d[0] if eps_d else None, previous.get("eps_d")),
            "residual_norm": fnorm,
            "bc_residual": self._block_norm(np.concatenate(
                [r[~m] for r, m in zip(residual, self.free, strict=True)])),
        }
        if len(eps_d) > 1:
            record["eps_d_fields"] = eps_d[1:]
        if self.on_iteration is not None:
            self.on_iteration(record)
        self.history.append(record)
        self.timing["solve_s"] -= time.perf_counter() - t0   # bookkeeping is not solving

    def _converged(self, snes, it: int, norms) -> int:
        record = self.history[-1]
        values = [record["eps_u"], record["residual_norm"]] + (
            [record["eps_d"], *record.get("eps_d_fields", [])] if it > 0 else [])
        if any(not math.isfinite(v) for v in values if v is not None) and it > 0:
            return PETSc.SNES.ConvergedReason.DIVERGED_FNORM_NAN
        if it == 0:
            at_rest = record["residual_norm"] == 0.0
            return PETSc.SNES.ConvergedReason.CONVERGED_FNORM_ABS if at_rest else 0
        eps_d = max([record["eps_d"], *record.get("eps_d_fields", [])])
        if record["eps_u"] <= self.eps_u and eps_d <= self.eps_d:
            return PETSc.SNES.ConvergedReason.CONVERGED_FNORM_RELATIVE
        previous = self.history[-2].get("eps_d") if len(self.history) > 1 else None
        if (self.roundoff_stop and eps_d < ROUNDOFF and previous is not None
                and eps_d >= 0.5 * previous):
            return PETSc.SNES.ConvergedReason.CONVERGED_SNORM_RELATIVE
        return 0

    # -- public ---------------------------------------------------------------------------------
    def solve(self) -> list[dict]:
        """Newton from the current unknowns; returns the per-iteration records."""
        self.history = []
        if self.prolongation is not None:
            self._refresh_prolongation()
        self._from_functions(self.x)
        t0 = time.perf_counter()
        assemble_before = self.timing["assemble_s"]
        self.snes.solve(None, self.x)
        self._to_functions(self.x)
        self.timing["solve_s"] += (time.perf_counter() - t0
                                   - (self.timing["assemble_s"] - assemble_before))
        reason = self.snes.getConvergedReason()
        if reason <= 0:
            raise NonConvergence(reason, REASONS.get(reason, str(reason)),
                                 self.snes.getIterationNumber())
        return self.history

    @property
    def reason_name(self) -> str:
        return REASONS.get(self.snes.getConvergedReason(), "")

    def close(self) -> None:
        """Destroy PETSc objects and remove this solver's options from the global database."""
        db = PETSc.Options()
        for key in self.options:
            db.delValue(self.prefix + key)
        objects = [self.snes, self.A, self.b_full, self.lifted, self.x, self.x_prev]
        if self.scalar is not None:
            objects.append(self.A_fields)
        if self.prolongation is not None:
            objects += [self.b, self.P, self.R, self.A_full, self.x_full, self.base, *self.work,
                        self.reduced_internal, self.internal_vector]
        for obj in objects:
            obj.destroy()


def _block_diagonal(M: PETSc.Mat, row_sizes: list[int], col_sizes: list[int], comm,
                    out: PETSc.Mat | None = None) -> PETSc.Mat:
    """diag(M, I, I, ...) in dolfinx's monolithic block layout (on each rank the owned rows of
    block 0, then of block 1, ...). M maps block 0; row_sizes/col_sizes: this rank's owned
    sizes of every block (equal for the identity blocks). With `out` (built before from an M of
    the same sparsity) its values are replaced in place, which keeps PtAP's reuse valid."""
    indptr, cols, vals = M.getValuesCSR()
    # columns of M are numbered block-0-only; find each one's owner and shift to the layout
    col_ranges = np.asarray(M.getOwnershipRangesColumn())
    col_starts = np.asarray(comm.allgather(comm.exscan(sum(col_sizes)) or 0))
    owner = np.searchsorted(col_ranges, cols, side="right") - 1
    cols = col_starts[owner] + cols - col_ranges[owner]
    first_col = col_starts[comm.rank]
    extra = sum(row_sizes[1:])
    identity_cols = first_col + col_sizes[0] + np.arange(extra)
    indptr = np.concatenate([indptr, indptr[-1] + 1 + np.arange(extra)])
    cols = np.concatenate([cols, identity_cols])
    vals = np.concatenate([vals, np.ones(extra)])
    csr = (indptr.astype(PETSc.IntType), cols.astype(PETSc.IntType),
           vals.astype(PETSc.ScalarType))
    if out is not None:
        out.setValuesCSR(*csr)
        out.assemble()
        return out
    P = PETSc.Mat().createAIJ(((sum(row_sizes), None), (sum(col_sizes), None)), csr=csr,
                              comm=comm)
    P.assemble()
    return P
