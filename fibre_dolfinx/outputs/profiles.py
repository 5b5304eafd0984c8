"""Line probes (``[[probe]] type = "profile"``): a field sampled along a polyline given in the
reference blank, with the sample points' current positions, at every converged step — what
ParaView's "plot over line" gives on the undeformed blank, and the thesis' fig. 4.16 (the
shear angle of the top ply along the line at 135°).

The polyline's vertices are in reference coordinates; `samples` points are spread evenly
along its length. Each point takes the cell value of the cell that contains it (the value the
field outputs write: at the cell midpoint, or the mean over the rule of state known only at
quadrature points), so the profile is piecewise constant per element, as the element sees it.
"""

from __future__ import annotations

import numpy as np
from mpi4py import MPI

from ..mesh.locations import locate_points, polyline_samples
from .fields import compiled_cell_field


class Profile:
    """One profile probe on a problem: evaluate() → s, reference and current points, values."""

    def __init__(self, path: str, spec: dict, problem):
        self.problem, self.comm, self.field = problem, problem.comm, spec["field"]
        self.s, self.points = polyline_samples(spec["points"], spec["samples"])
        # a point on a cell edge lies in cells of several ranks: it is reported from one
        # (mesh.locations.locate), so that the piecewise-constant profile is the same on any
        # number of ranks
        self.located = locate_points(f"{path}.points", problem.mesh, self.points)
        # compiled at the first step, after all checks
        self.cell_values = compiled_cell_field(problem, self.field)

    def evaluate(self) -> dict:
        located = self.located
        cells = located.cells[located.mine]
        values = np.zeros(len(self.points))
        current = np.zeros((len(self.points), 3))
        mine = self.cell_values(cells)          # on every rank: the first call compiles
        if len(cells):
            values[located.mine] = mine
            u = self.problem.u.eval(self.points[located.mine], cells)
            current[located.mine] = self.points[located.mine]
            current[located.mine, :u.shape[1]] += u
        values = self.comm.allreduce(values, op=MPI.SUM)
        current = self.comm.allreduce(current, op=MPI.SUM)
        return {"s": self.s.tolist(), "reference": self.points.tolist(),
                "current": current.tolist(), "values": values.tolist()}
