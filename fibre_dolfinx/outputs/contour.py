"""Contour probes (``[[probe]] type = "contour"``): the deformed outline of a blank's edge seen
from above, per ply, as the thesis measures the dome's products (section 4.4, fig. 4.14): the
edge's nodes (a facet tag, e.g. the disc's "rim") at their current positions, sorted by the
polar angle about the z axis, and their deviation from a circle about the axis.

Two circles, both centred on the axis:
  * the contour's own least-squares circle, radius r̄ = mean r: ``NAME_radius_mm``,
    ``NAME_deviation_mm`` = max |r − r̄|, ``NAME_range_mm`` = r_max − r_min;
  * a given circle of radius ``reference_radius`` (the thesis fits the circle on the QI
    laminate's contour and measures the cross-ply's against it: its "approximately 6 mm"),
    ``NAME_reference_deviation_mm`` = max |r − R|.
For a laminate each ply's contour (its nodes moved by u + s_k) gets the suffix ``_ply<k>``;
the points themselves go into the step record's ``profiles`` at every converged step. A
re-mapped ply's material leaves the mesh labels it started on (every re-map convects it and
sets its slip to zero), so its contour follows the edge's material points instead: their
labels, moved by every re-map (``Remapper.follow``), at u + s_k there.
"""

from __future__ import annotations

import numpy as np

from ..core import _compat
from ..mesh.locations import locate
from ..spaces.point_values import values_at


def circle_measures(points: np.ndarray, reference: float | None = None) -> dict[str, float]:
    """The measures of the module doc of a contour (n, 3), every point on the same rank."""
    r = np.hypot(points[:, 0], points[:, 1])
    mean = float(r.mean())
    out = {"radius_mm": mean, "deviation_mm": float(np.abs(r - mean).max()),
           "range_mm": float(r.max() - r.min()),
           "angle_of_max_deg": float(np.degrees(np.arctan2(*points[r.argmax(), 1::-1]))),
           "angle_of_min_deg": float(np.degrees(np.arctan2(*points[r.argmin(), 1::-1])))}
    if reference is not None:
        out["reference_deviation_mm"] = float(np.abs(r - reference).max())
    return out


class Contour:
    """One contour probe: the edge nodes of every ply (a single sheet: its own)."""

    def __init__(self, path: str, spec: dict, problem):
        self.problem, self.comm = problem, problem.comm
        self.name, self.reference = spec["name"], spec["reference_radius"]
        sheet = problem.sheet
        plies = getattr(sheet, "plies", None)
        self.layers = ([(f"_ply{ply.index}", ply.displacement) for ply in plies] if plies
                       else [("", problem.u)])
        V = self.layers[0][1].function_space
        tag = problem.mesh_data.facet_tag_number(f"{path}.tag", spec["tag"])
        facets = problem.mesh_data.facet_tags.find(tag)
        dofs = _compat.locate_dofs_topological(V, None, problem.mesh.topology.dim - 1, facets)
        owned = V.dofmap.index_map.size_local
        self.nodes = np.unique(dofs[dofs < owned])
        self.reference_points = V.tabulate_dof_coordinates()[self.nodes]
        # the re-mapped plies' edge material: all the edge's nodes, followed by the re-maps
        remapper = getattr(sheet, "remapper", None)
        self.followed = {}
        if remapper is not None:
            edge = np.concatenate(self.comm.allgather(self.reference_points))
            edge = edge[np.argsort(np.arctan2(edge[:, 1], edge[:, 0]), kind="stable")]
            self.followed = {ply.index: remapper.follow(ply.index, self.name, edge)
                             for ply in plies[1:]}
        self.located: dict = {}          # ply → (the labels located, where they are)

    def points(self) -> dict[str, np.ndarray]:
        """Suffix → (n, 3) current positions of the edge's nodes, sorted by polar angle, the
        same on every rank. A laminate's plies are synced to the iterate (u + s_k)."""
        if len(self.layers) > 1:
            for ply in self.problem.sheet.plies:
                ply.sync(self.problem.u)
        out = {}
        for k, (suffix, u) in enumerate(self.layers, start=1):
            labels = self.followed.get(k)
            if labels is not None:
                known = self.located.get(k)
                if known is None or not np.array_equal(known[0], labels):   # re-mapped
                    known = self.located[k] = (labels.copy(), locate(self.problem.mesh, labels))
                points = labels + values_at(u, known[1])
            else:
                local = self.reference_points + u.x.array.reshape(-1, 3)[self.nodes]
                points = np.concatenate(self.comm.allgather(local))
            out[suffix] = points[np.argsort(np.arctan2(points[:, 1], points[:, 0]))]
        return out

    def evaluate(self) -> dict[str, float]:
        """The scalar measures of every ply, as NAME[_plyK]_MEASURE."""
        return {f"{self.name}{suffix}_{key}": value
                for suffix, points in self.points().items()
                for key, value in circle_measures(points, self.reference).items()}

    def profile(self) -> dict[str, list]:
        """The points of every ply for the step record (x, y, z [mm])."""
        return {f"points{suffix}": points.tolist() for suffix, points in self.points().items()}
