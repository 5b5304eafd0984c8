"""Distributed PETSc matrices built from numpy triplets (prolongations, restrictions, borders).

Every rank gives the entries of its own rows: (local row, global column, value). Rows are
sorted and compressed here; a matrix built before from entries of the same positions can be
refilled in place (`out`), which keeps the sparsity that PETSc's PtAP and LU reuse.
"""

from __future__ import annotations

import numpy as np
from petsc4py import PETSc


def csr_matrix(comm, local_shape: tuple[int, int], rows, cols, vals,
               out: PETSc.Mat | None = None) -> PETSc.Mat:
    """An AIJ matrix with local_shape = (owned rows, owned columns) from triplets of owned rows
    (no duplicates); with `out`, its values are replaced (same positions)."""
    rows, cols, vals = (np.asarray(a) for a in (rows, cols, vals))
    order = np.lexsort((cols, rows))
    indptr = np.concatenate([[0], np.cumsum(np.bincount(rows, minlength=local_shape[0]))])
    csr = (indptr.astype(PETSc.IntType), cols[order].astype(PETSc.IntType),
           vals[order].astype(PETSc.ScalarType))
    if out is not None:
        out.setValuesCSR(*csr)
        out.assemble()
        return out
    M = PETSc.Mat().createAIJ(((local_shape[0], None), (local_shape[1], None)), csr=csr,
                              comm=comm)
    M.assemble()
    return M


def block_diagonal(M: PETSc.Mat, row_sizes: list[int], col_sizes: list[int], comm,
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
    extra = sum(row_sizes[1:])
    rows = np.concatenate([np.repeat(np.arange(len(indptr) - 1), np.diff(indptr)),
                           len(indptr) - 1 + np.arange(extra)])
    cols = np.concatenate([cols, col_starts[comm.rank] + col_sizes[0] + np.arange(extra)])
    vals = np.concatenate([vals, np.ones(extra)])
    return csr_matrix(comm, (sum(row_sizes), sum(col_sizes)), rows, cols, vals, out)
