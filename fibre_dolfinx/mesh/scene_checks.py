"""Checks of a scene against its built mesh, before any function space exists (creating one
JIT-compiles its element in 0.5.2): what only the mesh can tell and what would otherwise end
in a silent wrong answer or in a failure deep inside the solver.

* point locations (``bc.point``, ``load.at``, ``probe.at``) farther from their nearest node than
  ``mesh.point_tolerance`` (default half the mean element size): a typo (1e6 mm, a wrong unit)
  would otherwise silently pick some node of the mesh boundary;
* a membrane on a flat mesh that nothing holds out of its plane: a flat membrane at rest has
  no out-of-plane stiffness (its tangent is singular, MUMPS fails on the first step), unless
  every node's normal component is supported, inertia ([dynamics]) regularises it, or tools
  touch it. This one concerns a load path from rest only (`check_start`).

Every check is collective and raises the same SceneError on every rank.
"""

from __future__ import annotations

import numpy as np
from mpi4py import MPI

from ..core import _compat
from ..core.collective import agree
from ..core.errors import SceneError
from ..core.expressions import CoordinatePredicate
from ..core.spec import COMPONENTS
from .build import MeshData

POINT_TOLERANCE_FRACTION = 0.5     # of the mean element size
CORNERS = {"triangle": 3, "quadrilateral": 4, "tetrahedron": 4, "hexahedron": 8}
EDGES = {"triangle": ((0, 1), (1, 2), (0, 2)), "tetrahedron": ((0, 1), (1, 2), (0, 2), (0, 3),
                                                                (1, 3), (2, 3)),
         "quadrilateral": ((0, 1), (1, 3), (3, 2), (2, 0)),    # dolfinx order 0, 1, 3, 2
         "hexahedron": ()}
FLAT = 1e-9                        # out-of-plane extent / in-plane extent of a flat mesh


def point_entries(scene: dict) -> list[tuple[str, list[float]]]:
    """(field path, point) of every location given by a point."""
    found = [(f"bc[{i}].point", bc["point"]) for i, bc in enumerate(scene["bc"])
             if bc.get("point") is not None]
    found += [(f"load[{i}].at", load["at"]) for i, load in enumerate(scene["load"])
              if load.get("at") is not None]
    found += [(f"probe[{i}].at", probe["at"]) for i, probe in enumerate(scene["probe"])
              if probe.get("at") is not None]
    return found


def displacement_nodes(mesh_data: MeshData, degree: int) -> np.ndarray:
    """The local positions of the displacement's nodes (the points a location may pick): the
    geometry nodes and, for quadratic elements on an affine mesh, the edge midpoints too."""
    msh = mesh_data.mesh
    x = msh.geometry.x
    if degree < 2:
        return x
    corners = CORNERS[msh.topology.cell_type.name]
    cells = _compat.geometry_dofmap(msh)[:, :corners]
    edges = EDGES[msh.topology.cell_type.name]
    mids = [0.5 * (x[cells[:, a]] + x[cells[:, b]]) for a, b in edges]
    return np.concatenate([x, *mids]) if len(cells) else x


def check_points(scene: dict, mesh_data: MeshData, degree: int = 1) -> None:
    """Every point location lies within the tolerance of its nearest displacement node
    (degree: the displacement's polynomial degree) [mm]."""
    entries = point_entries(scene)
    if not entries:
        return
    msh = mesh_data.mesh
    comm = msh.comm
    x = displacement_nodes(mesh_data, degree)
    size = mesh_data.element_size()
    tolerance = scene["mesh"].get("point_tolerance")
    if tolerance is None:
        tolerance = POINT_TOLERANCE_FRACTION * size
    for path, point in entries:
        p = np.zeros(3)
        p[:len(point)] = point
        local = float(np.min(np.linalg.norm(x - p, axis=1))) if len(x) else np.inf
        distance = comm.allreduce(local, op=MPI.MIN)
        if distance > tolerance:
            raise SceneError(path, point, f"the nearest mesh node is {distance:.6g} mm away, "
                             f"more than the tolerance {tolerance:.6g} mm (mesh.point_tolerance; "
                             f"default half the mean element size, {size:.6g} mm)")


def _held_components(bc: dict) -> set[int]:
    """Displacement components a support prescribes (fixed or moved)."""
    if bc.get("rotation") is not None or bc.get("picture_frame") is not None:
        return {0, 1, 2}
    names = set(bc.get("fix") or []) | set(bc.get("displacement") or {})
    return {COMPONENTS.index(n) for n in names}


def _selected(bc: dict, path: str, mesh_data: MeshData, vertex_node: np.ndarray) -> np.ndarray:
    """Local geometry nodes a support's location selects (a boolean mask)."""
    msh = mesh_data.mesh
    x = msh.geometry.x
    mask = np.zeros(len(x), dtype=bool)
    if bc.get("where") is not None:
        predicate = CoordinatePredicate(bc["where"], f"{path}.where")
        mask |= agree(msh.comm, lambda: predicate(x.T))
    elif bc.get("point") is not None:
        node = nearest_node_of(mesh_data, bc["point"])
        mask |= np.linalg.norm(x - node, axis=1) < 1e-10 * (1.0 + np.linalg.norm(node))
    elif bc.get("tag") is not None:
        number = mesh_data.facet_tag_number(f"{path}.tag", bc["tag"])
        tags = mesh_data.facet_tags
        facets = tags.indices[tags.values == number]
        fdim = msh.topology.dim - 1
        msh.topology.create_connectivity(fdim, 0)
        f_to_v = msh.topology.connectivity(fdim, 0)
        vertices = np.concatenate([f_to_v.links(f) for f in facets]) if len(facets) else \
            np.zeros(0, dtype=np.int32)
        mask[vertex_node[vertices]] = True
    return mask


def nearest_node_of(mesh_data: MeshData, point: list[float]) -> np.ndarray:
    """The geometry node nearest to a point (3,), the same on every rank (ties: lowest rank)."""
    comm, x = mesh_data.mesh.comm, mesh_data.mesh.geometry.x
    p = np.zeros(3)
    p[:len(point)] = point
    if len(x):
        d = np.linalg.norm(x - p, axis=1)
        i = int(np.argmin(d))
        local = (float(d[i]), comm.rank, x[i].copy())
    else:
        local = (np.inf, comm.rank, np.zeros(3))
    return min(comm.allgather(local), key=lambda t: (t[0], t[1]))[2]


def check_flat_membrane(scene: dict, mesh_data: MeshData) -> None:
    """A membrane on a flat mesh needs every node held along the plane's normal (or inertia,
    or tools, or a bending stiffness); see the module doc."""
    if (scene["kinematics"]["kind"] != "membrane" or scene["dynamics"] or scene["tool"]
            or scene.get("bending")):
        return
    msh = mesh_data.mesh
    comm = msh.comm
    imap = msh.geometry.index_map()
    owned = imap.size_local
    x = msh.geometry.x[:owned]
    count = comm.allreduce(len(x), op=MPI.SUM)
    centre = comm.allreduce(x.sum(axis=0), op=MPI.SUM) / count
    moment = comm.allreduce((x - centre).T @ (x - centre), op=MPI.SUM)
    values, vectors = np.linalg.eigh(moment)
    if values[0] > FLAT ** 2 * values[-1]:
        return                                       # curved: stiff out of its plane
    normal = vectors[:, 0]
    axis = int(np.argmax(np.abs(normal)))
    along_axis = abs(abs(normal[axis]) - 1.0) < 1e-9
    vertex_node = _vertex_to_node(msh)
    held = np.zeros(len(msh.geometry.x), dtype=bool)
    for i, bc in enumerate(scene["bc"]):
        components = _held_components(bc)
        if (axis in components) if along_axis else (components >= {0, 1, 2}):
            held |= _selected(bc, f"bc[{i}]", mesh_data, vertex_node)
    ids = msh.geometry.input_global_indices
    held_ids = np.unique(np.concatenate(comm.allgather(np.asarray(ids)[held])))
    free = ~np.isin(np.asarray(ids)[:owned], held_ids)
    free_count = comm.allreduce(int(free.sum()), op=MPI.SUM)
    if free_count:
        first = x[np.flatnonzero(free)[0]] if free.any() else None
        where = comm.allgather(first)
        at = next(w for w in where if w is not None)
        name = "xyz"[axis] if along_axis else "normal"
        raise SceneError("kinematics.kind", "membrane", f"the mesh is flat (normal "
                         f"{np.round(normal, 6).tolist()}) and {free_count} of its nodes, e.g. "
                         f"({', '.join(f'{c:.6g}' for c in at)}), are free along the normal: a "
                         "flat membrane at rest has no out-of-plane stiffness (singular "
                         f"tangent); fix {name} at every node, add [dynamics], or use "
                         "plane_stress")


def _vertex_to_node(msh) -> np.ndarray:
    """Geometry node of every local vertex (cells list both in the same local order)."""
    tdim = msh.topology.dim
    msh.topology.create_connectivity(tdim, 0)
    c_to_v = msh.topology.connectivity(tdim, 0)
    nodes = _compat.geometry_dofmap(msh)
    vertices = c_to_v.array.reshape(-1, CORNERS[msh.topology.cell_type.name])  # (0, n): ok
    out = np.zeros(msh.topology.index_map(0).size_local + msh.topology.index_map(0).num_ghosts,
                   dtype=np.int64)
    out[vertices.ravel()] = nodes[:, :vertices.shape[1]].ravel()
    return out


def check_scene_on_mesh(scene: dict, mesh_data: MeshData, degree: int = 1) -> None:
    """What any use of the scene needs (degree: of the displacement's elements)."""
    check_points(scene, mesh_data, degree)
    check_partial_plies(scene, mesh_data)
    check_kinematic_start(scene, mesh_data)
    check_facet_tags(scene, mesh_data)


def check_partial_plies(scene: dict, mesh_data: MeshData) -> None:
    """A ply's `where` selects at least one cell (by its midpoint, as the ply's thickness
    field does), before its spaces exist."""
    msh = mesh_data.mesh
    owned = msh.topology.index_map(msh.topology.dim).size_local
    for i, ply in enumerate(scene.get("ply") or []):
        if ply.get("where") is None:
            continue
        path = f"ply[{i}].where"
        predicate = CoordinatePredicate(ply["where"], path)
        midpoints = _compat.cell_midpoints(msh)[:owned]
        found = agree(msh.comm, lambda p=predicate, m=midpoints: int(np.count_nonzero(
            p(m.T))))
        if msh.comm.allreduce(found) == 0:
            raise SceneError(path, ply["where"], f"selects no cell (midpoints) of the mesh: "
                             f"ply {i + 1} would not exist")


def check_kinematic_start(scene: dict, mesh_data: MeshData) -> None:
    """kinematic_drape.at, the net's start in the blank, lies within the blank's extent (plus
    an element): a point beyond drapes a net that covers no cell."""
    spec = scene.get("kinematic_drape")
    if not spec or spec.get("at") is None:
        return
    msh = mesh_data.mesh
    x = msh.geometry.x[:, :2]
    big = np.full(2, np.inf)
    lo, hi = np.empty(2), np.empty(2)
    msh.comm.Allreduce(x.min(axis=0) if len(x) else big, lo, op=MPI.MIN)
    msh.comm.Allreduce(x.max(axis=0) if len(x) else -big, hi, op=MPI.MAX)
    size = mesh_data.element_size()
    at = np.asarray(spec["at"], dtype=float)
    if np.any(at < lo - size) or np.any(at > hi + size):
        raise SceneError("kinematic_drape.at", spec["at"], "outside the blank (x from "
                         f"{lo[0]:.6g} to {hi[0]:.6g}, y from {lo[1]:.6g} to {hi[1]:.6g} mm)")


def check_facet_tags(scene: dict, mesh_data: MeshData) -> None:
    """The facet tags of [bending] clamps and edge moments exist (before any space exists)."""
    for i, name in enumerate((scene.get("bending") or {}).get("clamped", [])):
        mesh_data.facet_tag_number(f"bending.clamped[{i}]", name)
    for i, load in enumerate(scene["load"]):
        if load.get("type") == "edge_moment":
            mesh_data.facet_tag_number(f"load[{i}].tag", load["tag"])


def check_start(scene: dict, mesh_data: MeshData) -> None:
    """What a load path from rest needs (a problem set up only to be evaluated at a deformed
    state, as the tangent tests do, does not)."""
    check_flat_membrane(scene, mesh_data)
