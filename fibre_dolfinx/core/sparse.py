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


def block_diagonal(M, row_sizes: list[int], col_sizes: list[int], comm,
                   out: PETSc.Mat | None = None,
                   combinations: list[list[tuple[int, float]]] | None = None) -> PETSc.Mat:
    """diag(M_0, M_1, ...) in dolfinx's monolithic block layout (on each rank the owned rows of
    block 0, then of block 1, ...). M: one matrix for block 0 (the other blocks the identity) or
    a list with one matrix or None (the identity) per block; row_sizes/col_sizes: this rank's
    owned sizes of every block. With `out` (built before from matrices of the same sparsity)
    its values are replaced in place, which keeps PtAP's reuse valid. `combinations`: the
    rows of T·diag(M) instead, for a change of variables y = T·z whose every block is a signed
    sum of blocks of z, [(block, sign), ...] per block of y (blocks of equal size and numbering
    and different columns: the plies' displacements and relative slips, laminate/element.py);
    row_sizes are z's."""
    blocks = list(M) if isinstance(M, (list, tuple)) else [M]
    blocks += [None] * (len(row_sizes) - len(blocks))
    col_starts = np.asarray(comm.allgather(comm.exscan(sum(col_sizes)) or 0))
    row_offset = np.concatenate([[0], np.cumsum(row_sizes)]).astype(np.int64)
    col_offset = np.concatenate([[0], np.cumsum(col_sizes)]).astype(np.int64)
    rows, cols, vals = [], [], []
    for b, block in enumerate(blocks):
        if block is None:                                   # the identity
            n = row_sizes[b]
            rows.append(row_offset[b] + np.arange(n))
            cols.append(col_starts[comm.rank] + col_offset[b] + np.arange(n))
            vals.append(np.ones(n))
            continue
        indptr, c, v = block.getValuesCSR()
        # the block's columns are numbered block-only; find each one's owner, shift to the
        # layout (that rank's start, plus the owned sizes of the blocks before b there)
        ranges = np.asarray(block.getOwnershipRangesColumn())
        before = np.asarray(comm.allgather(int(col_offset[b])))
        owner = np.searchsorted(ranges, c, side="right") - 1
        rows.append(row_offset[b] + np.repeat(np.arange(len(indptr) - 1), np.diff(indptr)))
        cols.append(col_starts[owner] + before[owner] + c - ranges[owner])
        vals.append(v)
    if combinations is not None:            # y_b = Σ sign · z_c: the rows of z's blocks
        rows_y, cols_y, vals_y, start = [], [], [], 0
        for terms in combinations:
            for c, sign in terms:
                if row_sizes[c] != row_sizes[terms[0][0]]:
                    raise ValueError(f"block {c} ({row_sizes[c]} rows) in a sum with block "
                                     f"{terms[0][0]} ({row_sizes[terms[0][0]]} rows)")
                rows_y.append(rows[c] - row_offset[c] + start)
                cols_y.append(cols[c])
                vals_y.append(sign * vals[c])
            start += row_sizes[terms[0][0]]
        return csr_matrix(comm, (start, sum(col_sizes)), np.concatenate(rows_y),
                          np.concatenate(cols_y), np.concatenate(vals_y), out)
    return csr_matrix(comm, (sum(row_sizes), sum(col_sizes)), np.concatenate(rows),
                      np.concatenate(cols), np.concatenate(vals), out)
