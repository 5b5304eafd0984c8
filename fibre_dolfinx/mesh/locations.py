"""Where a scene entry acts: physical tags, coordinate predicates and nearest nodes → dofs.

One floor below everything that selects nodes (supports, loads, probes, tools): a location is
given by `tag` (a physical facet group, by number or name), `where` (a coordinate predicate,
see :mod:`fibre_dolfinx.expressions`) or `point` (the node nearest to it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from dolfinx import fem
from mpi4py import MPI

from ..core import _compat
from ..core.collective import agree
from ..core.errors import SceneError
from ..core.expressions import CoordinatePredicate
from .build import MeshData

LOCATIONS = ("tag", "where", "point")


def nearest_node(V: fem.FunctionSpace, point: list[float]) -> np.ndarray:
    """Coordinates (3,) of the node of V nearest to `point`, the same on every rank."""
    comm = V.mesh.comm
    x = _compat.node_coordinates(V)
    p = np.zeros(3)
    p[:len(point)] = point
    if len(x):
        d = np.linalg.norm(x - p, axis=1)
        i = int(np.argmin(d))
        local = (float(d[i]), comm.rank, x[i])
    else:
        local = (math.inf, comm.rank, np.zeros(3))
    best = min(comm.allgather(local), key=lambda t: (t[0], t[1]))
    return best[2]


def node_marker(node: np.ndarray):
    """A marker (for locate_dofs_geometrical) selecting the node at `node` (to round-off)."""
    tol = 1e-10 * (1.0 + float(np.linalg.norm(node)))
    return lambda x: np.linalg.norm(x.T - node, axis=1) < tol


def locate_dofs(path: str, spec: dict, V: fem.FunctionSpace, mesh_data: MeshData,
                component: int | None) -> np.ndarray:
    """Dofs at the location given by spec["tag"] | spec["where"] | spec["point"]; for one
    component (sub-space numbering unrolled into V) or, with component None, V's blocks."""
    if spec.get("tag") is not None:
        number = mesh_data.facet_tag_number(f"{path}.tag", spec["tag"])
        facets = mesh_data.facet_tags.indices[mesh_data.facet_tags.values == number]
        fdim = mesh_data.mesh.topology.dim - 1
        return _compat.locate_dofs_topological(V, component, fdim, facets)
    if spec.get("where") is not None:
        marker = CoordinatePredicate(spec["where"], f"{path}.where")
    else:
        marker = node_marker(nearest_node(V, spec["point"]))
    return _compat.locate_dofs_geometrical(V, component, marker)


def polyline_samples(vertices: list[list[float]], samples: int) -> tuple[np.ndarray, np.ndarray]:
    """(arc length s (n,), points (n, 3)) evenly along the polyline through `vertices`."""
    v = np.zeros((len(vertices), 3))
    for i, vertex in enumerate(vertices):
        v[i, :len(vertex)] = vertex
    lengths = np.linalg.norm(np.diff(v, axis=0), axis=1)
    at = np.concatenate([[0.0], np.cumsum(lengths)])
    s = np.linspace(0.0, at[-1], samples)
    points = np.column_stack([np.interp(s, at, v[:, k]) for k in range(3)])
    return s, points


NOWHERE = np.iinfo(np.int64).max


@dataclass
class Located:
    """Points of the reference mesh and where they are evaluated: each in one owned cell of
    one rank, the containing cell of lowest input index (as ``_compat.owned_cells_at`` chooses
    within a rank), so that what is evaluated there does not depend on the partition."""

    points: np.ndarray          # (n, 3)
    cells: np.ndarray           # (n,) this rank's owned cell containing the point, or −1
    mine: np.ndarray            # (n,) this rank evaluates the point
    missing: np.ndarray         # (n,) in no cell of any rank


def locate(mesh, points: np.ndarray) -> Located:
    """Where `points` (n, 3), the same on every rank, are evaluated; collective."""
    points = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
    cells = _compat.owned_cells_at(mesh, points)
    original = np.asarray(_compat.original_cell_index(mesh), dtype=np.int64)
    claim = np.where(cells >= 0, original[np.maximum(cells, 0)], NOWHERE).astype(np.int64)
    first = np.empty_like(claim)
    mesh.comm.Allreduce(claim, first, op=MPI.MIN)      # elementwise (buffer) reduction
    return Located(points, cells, (cells >= 0) & (first == claim), first == NOWHERE)


def locate_points(path: str, mesh, points: np.ndarray) -> Located:
    """`locate`, and a point in no cell of any rank is a SceneError naming it (checked before
    any function space exists)."""
    located = locate(mesh, points)
    if located.missing.any():
        missing = located.points[int(np.argmax(located.missing))]
        raise SceneError(path, missing.round(6).tolist(), "a sample of the "
                         "profile lies outside the (reference) blank")
    return located


def validate_locations(scene: dict, mesh_data: MeshData,
                       sections: tuple[str, ...] = ("bc", "probe")) -> None:
    """Tags and predicates of the entries of `sections` against the mesh, before any function
    space exists (creating one JIT-compiles its element in 0.5.2): unknown tags and predicates
    that select no mesh node are SceneErrors on every rank."""
    x = mesh_data.mesh.geometry.x.T
    for section in sections:
        for i, spec in enumerate(scene[section]):
            path = f"{section}[{i}]"
            if spec.get("tag") is not None:
                mesh_data.facet_tag_number(f"{path}.tag", spec["tag"])
            if spec.get("where") is not None:
                marker = CoordinatePredicate(spec["where"], f"{path}.where")
                comm = mesh_data.mesh.comm       # a node where it fails may be on one rank
                local = agree(comm, lambda m=marker: int(np.count_nonzero(m(x))))
                found = comm.allreduce(local, op=MPI.SUM)
                if found == 0:
                    raise SceneError(f"{path}.where", spec["where"], "selects no mesh node")
            if spec.get("type") == "profile":
                locate_points(f"{path}.points", mesh_data.mesh,
                              polyline_samples(spec["points"], spec["samples"])[1])
