"""A Function's values at points of the reference mesh, the same on every rank.

Each point is evaluated in one owned cell of one rank: the containing cell of lowest input
index (as ``_compat.owned_cells_at`` chooses within a rank, and ``outputs/profiles.py``
across ranks), so that the values do not depend on the partition; the others add zeros to the
sum. A point in no cell of any rank gives NaN. Locating is the costly part (a bounding box
tree and collisions): ``locate`` once, ``values_at`` as often as the points stay.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from dolfinx import fem
from dolfinx import mesh as dmesh
from mpi4py import MPI

from ..core import _compat

NOWHERE = np.iinfo(np.int64).max


@dataclass
class Located:
    """Where points are evaluated: this rank's owned cell for the points it evaluates."""

    points: np.ndarray          # (n, 3)
    cells: np.ndarray           # (n,) local cell, or −1
    mine: np.ndarray            # (n,) this rank evaluates the point
    missing: np.ndarray         # (n,) in no cell of any rank


def locate(msh: dmesh.Mesh, points: np.ndarray) -> Located:
    """The cells of `points` (n, 3), the same on every rank [the mesh's length unit];
    collective."""
    points = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
    cells = _compat.owned_cells_at(msh, points)
    original = np.asarray(_compat.original_cell_index(msh), dtype=np.int64)
    claim = np.where(cells >= 0, original[np.maximum(cells, 0)], NOWHERE).astype(np.int64)
    first = np.empty_like(claim)
    msh.comm.Allreduce(claim, first, op=MPI.MIN)
    return Located(points, cells, (cells >= 0) & (first == claim), first == NOWHERE)


def values_at(function: fem.Function, points: np.ndarray | Located) -> np.ndarray:
    """(n, value size) of `function` at the points (an (n, 3) array, or where `locate` found
    them); collective."""
    located = points if isinstance(points, Located) else locate(
        function.function_space.mesh, points)
    size = function.function_space.dofmap.index_map_bs
    values = np.zeros((len(located.points), size))
    mine = located.mine
    if mine.any():
        values[mine] = function.eval(located.points[mine],
                                     located.cells[mine]).reshape(-1, size)
    values = function.function_space.mesh.comm.allreduce(values, op=MPI.SUM)
    values[located.missing] = np.nan
    return values
