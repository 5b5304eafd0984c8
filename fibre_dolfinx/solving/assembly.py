"""The compiled forms of a problem and their assembly into dolfinx's block layout.

Block i of the residual is F_i(u) − ext_i(u) − nodal loads; the Jacobian a block array of
bilinear forms. FFCx 0.5 needs one compiled form per quadrature rule
(`_compat.split_by_quadrature`); the sums over the rules happen here. What Newton's vector is
(the full blocks, a prolongation of reduced unknowns, a bordered scalar) is the business of
:mod:`fibre_dolfinx.layouts`, which calls these verbs.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
from dolfinx import fem
from petsc4py import PETSc

from ..core import _compat


class Assembly:
    """Residual and Jacobian forms of the unknowns [u_0, u_1, ...] (block 0: the displacement),
    their Dirichlet conditions and nodal loads. `variables`: the blocks of the forms when they
    are more than the unknowns (the unknowns first, then variables the layout derives from
    them: a laminate's relative slips, laminate/element.py); only the unknowns are written."""

    def __init__(self, residuals: list, unknowns: list[fem.Function], jacobian: list[list],
                 bcs: list, external: list | None = None,
                 nodal_loads: Callable[[np.ndarray], None] | None = None,
                 jit_options: dict | None = None,
                 variables: list[fem.Function] | None = None):
        t0 = time.perf_counter()
        variables = list(unknowns) if variables is None else list(variables)
        if (any(a is not b for a, b in zip(variables, unknowns, strict=False))
                or len(variables) < len(unknowns) or len(residuals) != len(variables)):
            raise ValueError(f"{len(residuals)} residual blocks for {len(unknowns)} unknowns "
                             f"and {len(variables)} variables")
        external = [None if e is None else -e for e in external or [None] * len(residuals)]
        # the cold kernels compiled on every rank at once, then found in the cache below
        _compat.compile_ahead(unknowns[0].function_space.mesh.comm, _compat.ufl_forms_by_rule(
            [*residuals, *external, jacobian], jit_options), jit_options)
        self.F = [_compat.forms_by_rule(f, jit_options) for f in residuals]
        self.ext = [[] if e is None else _compat.forms_by_rule(e, jit_options) for e in external]
        self.J = _compat.block_forms_by_rule(jacobian, jit_options)
        self.jit_s = time.perf_counter() - t0
        self.unknowns, self.nodal_loads = unknowns, nodal_loads
        self.comm = unknowns[0].function_space.mesh.comm
        spaces = [u.function_space for u in variables]
        self.maps = _compat.block_maps(spaces)
        self.owned_sizes = [im.size_local * bs for im, bs in self.maps]
        self.local_sizes = [(im.size_local + im.num_ghosts) * bs for im, bs in self.maps]
        self.bcs = bcs
        self.bcs_by_block = [[bc for bc in bcs if _compat.bc_in_space(bc, V)] for V in spaces]
        # the Jacobian's blocks of every rule, assembled in one pass (matrix), but the zero
        # blocks that only complete the rules' arrays for dolfinx's block assembly
        self.spaces = spaces
        self.index_sets = _compat.block_index_sets(spaces)
        self.J_entries = [(i, j, a) for i, j, a in self.J.entries if id(a) not in self.J.zeros]

    # -- unknowns --------------------------------------------------------------------------------
    def write(self, arrays: list[np.ndarray]) -> None:
        """Local (owned + ghost) arrays into the unknowns (one array each)."""
        for array, u in zip(arrays, self.unknowns, strict=True):
            u.x.array[:] = array

    def read(self) -> list[np.ndarray]:
        return [u.x.array for u in self.unknowns]

    # -- vectors ---------------------------------------------------------------------------------
    def into(self, vec: PETSc.Vec, maps: list, form_lists: list, lifting=None,
             tail: list[np.ndarray] = ()) -> None:
        """vec ← Σ of the blocks' forms (each a list of per-rule forms), and, with `lifting`
        (the local arrays of x), the Dirichlet lifting −A(g − x) of every rule's Jacobian.
        `maps` are vec's blocks: the unknowns' and any `tail` blocks (given as local arrays)."""
        local = [np.zeros(n) for n in self.local_sizes]
        for forms_by_block in form_lists:
            for array, forms in zip(local, forms_by_block, strict=True):
                for form in forms:
                    _compat.assemble_vector_array(array, form)
        if lifting is not None:
            for i, array in enumerate(local):
                for rule in self.J:
                    _compat.apply_lifting(array, rule[i], self.bcs_by_block, lifting, -1.0)
        _compat.scatter_local_vectors(vec, local + list(tail), maps)
        vec.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)

    def internal(self, vec: PETSc.Vec, maps: list, tail: list[np.ndarray] = ()) -> None:
        """vec ← the internal forces F_i of every block."""
        self.into(vec, maps, [self.F], tail=tail)

    def add_external(self, vec: PETSc.Vec, work: PETSc.Vec, maps: list, block0: np.ndarray,
                     tail: list[np.ndarray] = ()) -> None:
        """vec ← vec − external forces (follower loads, then nodal loads on block 0's owned
        entries `block0`, a view into vec)."""
        if any(self.ext):
            self.into(work, maps, [self.ext], tail=tail)
            vec.axpy(1.0, work)
        if self.nodal_loads is not None:
            self.nodal_loads(block0)

    # -- matrices --------------------------------------------------------------------------------
    def create_matrix(self) -> PETSc.Mat:
        """A block matrix with the sparsity of the Jacobian (every rule's blocks)."""
        return _compat.create_matrix_block(_compat.block_pattern(self.J))

    def matrix(self, A: PETSc.Mat, bcs: list) -> None:
        """A ← the Jacobian (rows and columns of `bcs` replaced by the identity): every rule's
        blocks in one pass (_compat.assemble_matrix_blocks_into)."""
        A.zeroEntries()
        _compat.assemble_matrix_blocks_into(A, self.J_entries, bcs, self.spaces,
                                            self.index_sets)
        A.assemble()
