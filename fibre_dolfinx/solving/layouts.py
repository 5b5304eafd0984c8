"""Block layouts: how Newton's vector relates to the problem's unknowns (as dolfiny's
`Restriction` does for its blocks), one small object each, composed by the SNES wrapper.

Every layout offers the same verbs: `to_functions(x)` (Newton vector → the unknowns, returns
their local arrays), `from_functions(x)` (the reverse, at the start of a solve), `begin()` (a
solve starts: refresh what follows the configuration), `residual(x, b)` (b ← Newton's residual,
with the supports), `jacobian(A)`, and the norms Newton's measures need: `unbalance(b)`,
`internal_norm()`, `increments(dx, x)` (per block, in the full space). It keeps the
reactions (internal minus external nodal forces of the displacement) in `reaction`.

  Blocks        the full blocks [u_0, u_1, ...] (dolfinx's monolithic block vector); supports
                act on the Newton increment by lifting and set_bc: rows of
                constrained dofs hold x − g.
  Bordered      Blocks plus one global scalar unknown s (rank 0 owns it: the 'Real' space
                0.5.2 lacks) with its own equation g(u, s) = target:
                    [ K   c ] [Δu]     [R(u, s)        ]    c = ∂R/∂s, r = ∂g/∂u (linear forms),
                    [ rᵀ  d ] [Δs] = − [g(u, s) − target]   d = ∂g/∂s (a functional, or 0)
                e.g. the pressure under enclosed-volume control (d = 0), the stroke of a
                force-controlled tool. Entries of c and r at supported dofs are zero (the
                supports fix those increments).
  Prolonged     reduced unknowns q of block 0 with u = u_n + T·Δq (the semi-quadratic triangle,
                rigid parts): Newton on Pᵀ·R and Pᵀ·K·P (PETSc PtAP), P = diag(T, I, ...), T as
                the prolongation holds it when the solve begins; supports are rows Δq_k − Δg_k;
                reactions are the work-consistent nodal forces Lᵀ·Tᵀ·R; ε_d of block 0 is
                ||T·δq|| / ||u|| in the full space. A prolongation with `blocks` (a list, one
                prolongation or None per leading block) reduces several blocks alike, P =
                diag(T_0, T_1, ..., I): the multi-layer element's plies (their in-plane slips
                in nodal tangent frames), with the supports of each block on its own rows.
                With `variables` the forms are assembled in other variables y = T·z, each
                block of y a signed sum of blocks of z (a laminate's plies' displacements
                u + s_k and relative slips s_{k+1} − s_k): Newton on (T·P)ᵀ·R_y and
                (T·P)ᵀ·K_y·(T·P).

Every layout keeps the reactions of every block (`reactions`, owned full-space entries; block
0's is `reaction`): the nodal forces of the internal minus external forces before the supports
act, e.g. the force that holds a ply's slip at a clamp.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from ..core import _compat
from ..core.sparse import block_diagonal, csr_matrix
from .assembly import Assembly


class Blocks:
    """Newton on the full blocks of the unknowns."""

    def __init__(self, assembly: Assembly):
        if len(assembly.maps) != len(assembly.unknowns):
            raise ValueError("forms in variables beyond the unknowns need a layout that derives "
                             "them (Prolonged with `variables`)")
        self.assembly, self.comm = assembly, assembly.comm
        self.vector_maps = list(assembly.maps) + self._extra_maps()
        self.sizes = list(assembly.owned_sizes) + self._extra_sizes()
        self.offsets = np.concatenate([[0], np.cumsum(self.sizes)]).astype(int)
        self.free = []
        for size, block_bcs in zip(self.sizes, assembly.bcs_by_block + [[]] * (
                len(self.sizes) - len(assembly.maps)), strict=True):
            mask = np.ones(size, dtype=bool)
            for bc in block_bcs:
                mask[_compat.bc_owned_dofs(bc, size)] = False
            self.free.append(mask)
        self.b = _compat.create_vector_from_maps(self.vector_maps)
        self.x, self.work = self.b.duplicate(), self.b.duplicate()
        self.A = self._create_matrix()
        self.internal = np.zeros(assembly.owned_sizes[0])   # internal nodal forces of block 0
        self.reactions = [np.zeros(n) for n in assembly.owned_sizes]
        self.reaction = self.reactions[0]                    # internal minus external forces

    # hooks of the bordered layout
    def _extra_maps(self) -> list:
        return []

    def _extra_sizes(self) -> list[int]:
        return []

    def _tail(self, value: float | None = None) -> list[np.ndarray]:
        return []

    def _create_matrix(self) -> PETSc.Mat:
        return self.assembly.create_matrix()

    # -- verbs -----------------------------------------------------------------------------------
    def blocks(self, vec: PETSc.Vec) -> list[np.ndarray]:
        """Owned entries of each block of a Newton vector (views)."""
        array = vec.array
        return [array[a:b] for a, b in itertools.pairwise(self.offsets)]

    def norm(self, owned: np.ndarray) -> float:
        return math.sqrt(self.comm.allreduce(float(np.dot(owned, owned)), op=MPI.SUM))

    def begin(self) -> None:
        """Nothing follows the configuration."""

    def to_functions(self, x: PETSc.Vec) -> list[np.ndarray]:
        x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        local = _compat.get_local_vectors(x, self.vector_maps)
        fields = local[:len(self.assembly.unknowns)]
        self.assembly.write(fields)
        return fields

    def from_functions(self, x: PETSc.Vec) -> None:
        _compat.scatter_local_vectors(x, self.assembly.read() + self._tail(), self.vector_maps)
        x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)

    def residual(self, x: PETSc.Vec, b: PETSc.Vec, x_local: list[np.ndarray]) -> None:
        """b ← R(u) with the supports: rows of constrained dofs hold x − g."""
        assembly = self.assembly
        assembly.internal(b, self.vector_maps, self._tail(0.0))
        self.internal[:] = self.blocks(b)[0]
        assembly.add_external(b, self.work, self.vector_maps, self.blocks(b)[0],
                              self._tail(0.0))
        for reaction, block in zip(self.reactions, self.blocks(b), strict=False):
            reaction[:] = block                 # the residual before the supports act
        assembly.into(self.work, self.vector_maps, [], lifting=x_local, tail=self._tail(0.0))
        b.axpy(1.0, self.work)
        for owned, block_bcs, x0 in zip(self.blocks(b), assembly.bcs_by_block, x_local,
                                        strict=False):
            _compat.set_bc(owned, block_bcs, x0, -1.0)

    def jacobian(self, A: PETSc.Mat) -> None:
        self.assembly.matrix(A, self.assembly.bcs)

    def split_index_sets(self) -> list[PETSc.IS]:
        """The global rows of block 0 (the displacement) and of every further block together
        (the multi-field elements' assumed strains): the two fields of PCFIELDSPLIT. Each
        rank owns its part of every block, one after the other (`offsets`)."""
        start = self.b.getOwnershipRange()[0]
        rows = (np.arange(self.offsets[0], self.offsets[1]),
                np.arange(self.offsets[1], self.offsets[-1]))
        return [PETSc.IS().createGeneral((start + r).astype(PETSc.IntType), comm=self.comm)
                for r in rows]

    def unbalance(self, b: PETSc.Vec) -> tuple[float, float]:
        """(||R|| over the free dofs of block 0, ||R|| over every constrained dof)."""
        residual = self.blocks(b)
        constrained = np.concatenate([r[~m] for r, m in zip(residual, self.free, strict=True)])
        return self.norm(residual[0][self.free[0]]), self.norm(constrained)

    def internal_norm(self) -> float:
        return self.norm(self.internal)

    def increments(self, dx: PETSc.Vec, x: PETSc.Vec) -> list[tuple[np.ndarray, np.ndarray]]:
        """(increment, total) owned entries per block."""
        return list(zip(self.blocks(dx), self.blocks(x), strict=True))

    def destroy(self) -> None:
        for obj in (self.A, self.b, self.x, self.work):
            obj.destroy()


class Bordered(Blocks):
    """The full blocks and one global scalar unknown with its own equation (module doc).

    `scalar` provides: constant (the fem.Constant the forms read), target (g's value to reach),
    and the forms constraint g(u) (a functional), column ∂R/∂s and row ∂g/∂u (linear forms)."""

    def __init__(self, assembly: Assembly, scalar, jit_options: dict | None = None):
        self.scalar = scalar
        self.constraint = _compat.form(scalar.constraint, jit_options)
        self.column = _compat.forms_by_rule(scalar.column, jit_options)
        self.row = _compat.forms_by_rule(scalar.row, jit_options)
        diagonal = getattr(scalar, "diagonal", None)     # ∂g/∂s, 0 unless given
        self.diagonal = None if diagonal is None else _compat.form(diagonal, jit_options)
        super().__init__(assembly)

    def _extra_maps(self) -> list:
        return [(_compat.single_dof_map(self.comm), 1)]

    def _extra_sizes(self) -> list[int]:
        return [1 if self.comm.rank == 0 else 0]

    def _tail(self, value: float | None = None) -> list[np.ndarray]:
        """The scalar block's local array (its value on rank 0)."""
        value = float(self.scalar.constant.value) if value is None else value
        return [np.full(1 if self.comm.rank == 0 else 0, value)]

    def _create_matrix(self) -> PETSc.Mat:
        self.fields = self.assembly.create_matrix()
        self.assembly.matrix(self.fields, [])      # entries (even zero) fix the pattern
        dense = np.ones(self.assembly.owned_sizes[0])  # a full border, so the pattern holds
        return self._bordered(dense, dense, 0.0)

    def to_functions(self, x: PETSc.Vec) -> list[np.ndarray]:
        x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        local = _compat.get_local_vectors(x, self.vector_maps)
        value = local.pop()
        self.scalar.constant.value = self.comm.bcast(
            float(value[0]) if len(value) else None, root=0)
        self.assembly.write(local)
        return local

    def residual(self, x: PETSc.Vec, b: PETSc.Vec, x_local: list[np.ndarray]) -> None:
        super().residual(x, b, x_local)
        g = self.comm.allreduce(_compat.assemble_scalar(self.constraint), op=MPI.SUM)
        self.blocks(b)[-1][:] = g - self.scalar.target          # g(u) − target on rank 0

    def jacobian(self, A: PETSc.Mat) -> None:
        self.assembly.matrix(self.fields, self.assembly.bcs)
        column, row = (self._border_vector(forms) for forms in (self.column, self.row))
        corner = 0.0 if self.diagonal is None else self.comm.allreduce(
            _compat.assemble_scalar(self.diagonal), op=MPI.SUM)
        self._bordered(column, row, corner, out=A)

    def _border_vector(self, forms: list) -> np.ndarray:
        """Owned block-0 entries of a linear form, zero at supported dofs."""
        empty = [[]] * (len(self.assembly.maps) - 1)
        self.assembly.into(self.work, self.vector_maps, [[forms] + empty], tail=self._tail(0.0))
        values = self.blocks(self.work)[0].copy()
        values[~self.free[0]] = 0.0
        return values

    def _bordered(self, column: np.ndarray, row: np.ndarray, corner: float,
                  out: PETSc.Mat | None = None):
        """[[K, c], [rᵀ, d]] (K = the field blocks, d = ∂g/∂s) as one AIJ matrix for the LU,
        built from K's CSR (0.5.2's block matrices crash MatConvert of a MatNest). Global
        numbering: rank 0's field rows, the scalar, then the other ranks' field rows (dolfinx's
        block layout).
        c, r: owned block-0 entries (zero where supported)."""
        indptr, cols, vals = self.fields.getValuesCSR()
        ranges = np.asarray(self.fields.getOwnershipRangesColumn())
        scalar = int(ranges[1])                          # the scalar follows rank 0's rows
        cols = np.where(cols >= ranges[1], cols + 1, cols)
        n_rows = len(indptr) - 1
        row_of = np.repeat(np.arange(n_rows), np.diff(indptr))
        border = np.zeros(n_rows)
        border[:len(column)] = column
        rows_all = np.concatenate([row_of, np.arange(n_rows)])
        cols_all = np.concatenate([cols, np.full(n_rows, scalar)])
        vals_all = np.concatenate([vals, border])
        first = self.fields.getOwnershipRange()[0]
        block0 = first + np.arange(len(row)) + (1 if self.comm.rank > 0 else 0)
        gathered = self.comm.gather((block0, row), root=0)
        if self.comm.rank == 0:                          # the scalar's row, with its diagonal
            g_cols = np.concatenate([c for c, _ in gathered] + [[scalar]])
            g_vals = np.concatenate([v for _, v in gathered] + [[corner]])
            rows_all = np.concatenate([rows_all, np.full(len(g_cols), n_rows)])
            cols_all = np.concatenate([cols_all, g_cols])
            vals_all = np.concatenate([vals_all, g_vals])
        n_local = n_rows + self.sizes[-1]
        return csr_matrix(self.comm, (n_local, n_local), rows_all, cols_all, vals_all, out)

    def destroy(self) -> None:
        super().destroy()
        self.fields.destroy()


class Prolonged(Blocks):
    """Reduced unknowns of the leading blocks, u_b = u_b,n + T_b·Δq_b (module doc).
    `prolongation` provides: size (owned reduced unknowns), T (full ← reduced), L (reduced ←
    full, L·T = I) and dirichlet(bcs) → an object with `rows` (reduced rows of the supports)
    and targets(u_local, base_local) (their increments g − u_n); or `blocks`, a list of such
    prolongations (None: the identity) for the first blocks."""

    def __init__(self, assembly: Assembly, prolongation):
        n = len(assembly.unknowns)              # Newton's full blocks z (the assembly's: y)
        blocks = list(getattr(prolongation, "blocks", [prolongation]))
        blocks += [None] * (n - len(blocks))
        if any(bcs for bcs, p in zip(assembly.bcs_by_block[:n], blocks, strict=True)
               if p is None):
            raise ValueError("with a prolongation, supports act on prolonged blocks only")
        self.prolongations = blocks
        self.prolongation, self.assembly, self.comm = prolongation, assembly, assembly.comm
        self.vector_maps = list(assembly.maps[:n])
        self.full_sizes = list(assembly.owned_sizes[:n])
        self.full_offsets = np.concatenate([[0], np.cumsum(self.full_sizes)]).astype(int)
        self.sizes = [n if p is None else p.size for p, n in zip(blocks, self.full_sizes,
                                                                  strict=True)]
        self.offsets = np.concatenate([[0], np.cumsum(self.sizes)]).astype(int)
        self.free = [None if p is not None else np.ones(n, dtype=bool)
                     for p, n in zip(blocks, self.sizes, strict=True)]      # see begin
        self.P = block_diagonal(self._matrices("T"), self.full_sizes, self.sizes, self.comm)
        self.R = block_diagonal(self._matrices("L"), self.sizes, self.full_sizes, self.comm)
        # the assembly's variables y = T·z (`variables`: each block of y a signed sum of
        # blocks of z, module doc): Newton's residual (T·P)ᵀ·R_y, Jacobian (T·P)ᵀ·K_y·(T·P)
        self.combinations = getattr(prolongation, "variables", None)
        if len(assembly.maps) != (n if self.combinations is None else len(self.combinations)):
            raise ValueError(f"{len(assembly.maps)} assembly blocks for {n} unknowns")
        self.P_assembly = self.P if self.combinations is None else block_diagonal(
            self._matrices("T"), self.full_sizes, self.sizes, self.comm,
            combinations=self.combinations)
        self.A_full = assembly.create_matrix()
        assembly.matrix(self.A_full, [])     # entries (even zero) fix the structure for PtAP
        self.A = self.A_full.ptap(self.P_assembly)
        self.A.setOption(PETSc.Mat.Option.KEEP_NONZERO_PATTERN, True)
        self.x = self.P.createVecRight()     # reduced unknowns
        self.b = self.x.duplicate()
        self.full = _compat.create_vector_from_maps(assembly.maps)     # the assembly's (y)
        self.work = self.full.duplicate()
        self.x_full = _compat.create_vector_from_maps(self.vector_maps)  # Newton's (z)
        self.base, self.work_z, self.work2 = (self.x_full.duplicate() for _ in range(3))
        self.reduced_internal = self.x.duplicate()
        self.internal_vector = self.x_full.duplicate()
        self.reactions = [np.zeros(n) for n in self.full_sizes]
        self.reaction = self.reactions[0]

    def _matrices(self, name: str) -> list:
        return [None if p is None else getattr(p, name) for p in self.prolongations]

    def full_blocks(self, vec: PETSc.Vec) -> list[np.ndarray]:
        array = vec.array
        return [array[a:b] for a, b in itertools.pairwise(self.full_offsets)]

    def begin(self) -> None:
        """P, R and the reduced supports from the prolongations' current T and L."""
        block_diagonal(self._matrices("T"), self.full_sizes, self.sizes, self.comm, out=self.P)
        if self.combinations is not None:
            block_diagonal(self._matrices("T"), self.full_sizes, self.sizes, self.comm,
                           out=self.P_assembly, combinations=self.combinations)
        block_diagonal(self._matrices("L"), self.sizes, self.full_sizes, self.comm, out=self.R)
        self.reduced_bcs = [None if p is None else p.dirichlet(bcs) for p, bcs in
                            zip(self.prolongations, self.assembly.bcs_by_block, strict=False)]
        for k, reduced in enumerate(self.reduced_bcs):
            if reduced is not None:
                mask = np.ones(self.sizes[k], dtype=bool)
                mask[reduced.rows] = False
                self.free[k] = mask

    def to_functions(self, x: PETSc.Vec) -> list[np.ndarray]:
        self.P.mult(x, self.x_full)            # u = u_n + T·Δq
        self.x_full.axpy(1.0, self.base)
        return super().to_functions(self.x_full)

    def from_functions(self, x: PETSc.Vec) -> None:
        """Start: u_n in base and Δq = 0 for the prolonged blocks, the others as they are."""
        super().from_functions(self.x_full)
        self.base_local = [None if p is None else u.x.array.copy() for p, u in
                           zip(self.prolongations, self.assembly.unknowns, strict=True)]
        _compat.scatter_local_vectors(self.base, [
            np.zeros(n) if base is None else base for base, n in
            zip(self.base_local, self.assembly.local_sizes[:len(self.base_local)],
                strict=True)], self.vector_maps)
        self.R.mult(self.x_full, x)
        for p, block in zip(self.prolongations, self.blocks(x), strict=True):
            if p is not None:
                block[:] = 0.0

    def residual(self, x: PETSc.Vec, b: PETSc.Vec, x_local: list[np.ndarray]) -> None:
        full = self.full
        self.assembly.internal(full, self.assembly.maps)
        self.P_assembly.multTranspose(full, self.reduced_internal)  # internal forces: Tᵀ·F
        self.assembly.add_external(full, self.work, self.assembly.maps,
                                   full.array[:self.full_sizes[0]])
        self.P_assembly.multTranspose(full, b)                      # Pᵀ·R
        self.R.multTranspose(b, self.internal_vector)               # work-consistent: Lᵀ·Tᵀ·R
        for reaction, block in zip(self.reactions, self.full_blocks(self.internal_vector),
                                   strict=True):
            reaction[:] = block
        for k, reduced in enumerate(self.reduced_bcs):              # supports: rows q_k − g_k
            if reduced is not None and len(reduced.rows):
                rows = reduced.rows
                self.blocks(b)[k][rows] = self.blocks(x)[k][rows] - reduced.targets(
                    x_local[k], self.base_local[k])

    def jacobian(self, A: PETSc.Mat) -> None:
        self.assembly.matrix(self.A_full, [])
        self.A_full.ptap(self.P_assembly, result=A)     # Pᵀ·K·P
        first = self.x.getOwnershipRange()[0]
        rows = [self.offsets[k] + reduced.rows for k, reduced in enumerate(self.reduced_bcs)
                if reduced is not None]
        A.zeroRows((first + np.concatenate(rows)).astype(PETSc.IntType), diag=1.0)

    def internal_norm(self) -> float:
        return self.norm(self.blocks(self.reduced_internal)[0])

    def increments(self, dx: PETSc.Vec, x: PETSc.Vec) -> list[tuple[np.ndarray, np.ndarray]]:
        """Prolonged blocks in the full space: ||T·δq|| against ||u|| (a prolongation with
        `norm_with_block0`, a ply's slip that may stay zero: against ||(s, u_0)||)."""
        pairs = super().increments(dx, x)
        self.P.mult(dx, self.work_z)
        self.P.mult(x, self.work2)
        self.work2.axpy(1.0, self.base)
        totals = self.full_blocks(self.work2)
        for k, p in enumerate(self.prolongations):
            if p is not None:
                total = totals[k]
                if getattr(p, "norm_with_block0", False):   # a slip: against ||(s, u)||
                    total = np.concatenate([total, totals[0]])
                pairs[k] = (self.full_blocks(self.work_z)[k], total)
        return pairs

    def destroy(self) -> None:
        if self.P_assembly is not self.P:
            self.P_assembly.destroy()
        for obj in (self.A, self.b, self.x, self.P, self.R, self.A_full, self.full, self.x_full,
                    self.base, self.work, self.work_z, self.work2, self.reduced_internal,
                    self.internal_vector):
            obj.destroy()
