"""A Function's values at points of the reference mesh, the same on every rank: each point
evaluated in the one owned cell that ``mesh.locations.locate`` gives it, the others adding
zeros to the sum; a point in no cell of any rank gives NaN. Locating is the costly part (a
bounding box tree and collisions): ``locate`` once, ``values_at`` as often as the points stay.
"""

from __future__ import annotations

import numpy as np
from dolfinx import fem
from mpi4py import MPI

from ..mesh.locations import Located, locate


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
