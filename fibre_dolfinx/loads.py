"""Boundary conditions and loads: supports, prescribed (ramped) displacements, rigid clamp
rotations and point forces, located by physical tag, coordinate predicate or nearest node."""

from __future__ import annotations

import math

import numpy as np
import ufl
from dolfinx import fem
from mpi4py import MPI

from . import _compat
from .errors import SceneError
from .expressions import CoordinatePredicate
from .mesh import MeshData
from .scene import (
    BC_SPEC,
    COMPONENTS,
    FRAME_SPEC,
    LOAD_SPECS,
    ROTATION_SPEC,
    exactly_one,
    validate_table,
)

LOCATIONS = ("tag", "where", "point")


# -- validation ---------------------------------------------------------------------------------

def _check_components(path: str, names, dim: int) -> None:
    for name in names:
        if COMPONENTS.index(name) >= dim:
            raise SceneError(path, name, f"the kinematics have {dim} displacement components")


def _check_point(path: str, point: list[float], dim: int) -> None:
    if len(point) > dim and any(point[dim:]):
        raise SceneError(path, point, f"needs {dim} coordinates")


def validate_bc(path: str, table: dict, dim: int) -> dict:
    bc = validate_table(path, table, BC_SPEC)
    exactly_one(path, bc, LOCATIONS)
    if bc["point"] is not None:
        _check_point(f"{path}.point", bc["point"], dim)
    if bc["picture_frame"] is not None:
        others = [k for k in ("fix", "displacement", "rotation", "ramp") if bc[k] is not None]
        if others:
            raise SceneError(f"{path}.{others[0]}", bc[others[0]],
                             "a picture_frame moves all components itself")
        if dim != 2:
            raise SceneError(f"{path}.picture_frame", table["picture_frame"],
                             "the picture frame is for plane kinematics")
        frame = validate_table(f"{path}.picture_frame", bc["picture_frame"], FRAME_SPEC)
        _check_point(f"{path}.picture_frame.hinge", frame["hinge"], dim)
        closed = (2.0 - math.sqrt(2.0)) * frame["side"]
        if frame["crosshead"] >= closed:
            raise SceneError(f"{path}.picture_frame.crosshead", frame["crosshead"],
                             f"the frame closes (shear angle 90 deg) at d = {closed:.6g} mm")
        bc["picture_frame"] = frame
        return bc
    if bc["rigid"] and (bc["rotation"] is not None or bc["picture_frame"] is not None):
        raise SceneError(f"{path}.rigid", True, "a rotating clamp already moves rigidly")
    if (bc["fix"] is None and bc["displacement"] is None and bc["rotation"] is None
            and not bc["rigid"]):
        raise SceneError(path, table, "give fix, displacement, rotation and/or rigid")
    if bc["ramp"] is not None and (bc["displacement"] is None or bc["rotation"] is not None):
        raise SceneError(f"{path}.ramp", table["ramp"], "a ramp shapes a prescribed "
                         "displacement without rotation (give displacement, no rotation)")
    if bc["fix"] is not None:
        _check_components(f"{path}.fix", bc["fix"], dim)
    if bc["displacement"] is not None:
        _check_components(f"{path}.displacement", bc["displacement"], dim)
    if bc["fix"] and bc["displacement"] and set(bc["fix"]) & set(bc["displacement"]):
        raise SceneError(f"{path}.fix", bc["fix"], "a component cannot be fixed and prescribed")
    if bc["rotation"] is not None:
        rot = validate_table(f"{path}.rotation", bc["rotation"], ROTATION_SPEC)
        _check_point(f"{path}.rotation.center", rot["center"], dim)
        if dim == 2 and np.linalg.norm(np.cross(rot["axis"], [0.0, 0.0, 1.0])) > 0.0:
            raise SceneError(f"{path}.rotation.axis", rot["axis"], "in plane the axis is z")
        if bc["fix"] is not None:
            raise SceneError(f"{path}.fix", bc["fix"], "a rotating clamp moves all components; "
                             "give its translation as displacement")
        bc["rotation"] = rot
    return bc


def validate_predictor(scene: dict) -> None:
    """A rigid-rotation predictor needs rotating clamps that all turn the same way."""
    if scene["steps"]["predictor"] != "rigid_rotation":
        return
    rotations = [bc["rotation"] for bc in scene["bc"] if bc["rotation"] is not None]
    if not rotations:
        raise SceneError("steps.predictor", "rigid_rotation", "the scene has no rotating clamp")
    if any(r != rotations[0] for r in rotations):
        raise SceneError("steps.predictor", "rigid_rotation", "the rotating clamps must share "
                         "angle, center and axis")


def validate_constraints(scene: dict) -> None:
    """Rigid parts are a prolongation of the displacement: one per problem, so not with the
    semi-quadratic element (its own prolongation) nor with volume control (a bordered scalar)."""
    from .elements import TECHNOLOGIES

    if not any(bc["rigid"] for bc in scene["bc"]):
        return
    name = scene["element"]["type"]
    if name in TECHNOLOGIES and TECHNOLOGIES[name].semi_quadratic:
        raise SceneError("element.type", name, "rigid parts cannot be combined with SQTR")
    if any(load.get("control") == "volume" for load in scene["load"]):
        raise SceneError("load[*].control", "volume", "rigid parts cannot be combined with "
                         "volume control")


def validate_load(path: str, table: dict, kind: str, dim: int) -> dict:
    kind_of_load = table.get("type") if isinstance(table, dict) else None
    if kind_of_load not in LOAD_SPECS:
        raise SceneError(f"{path}.type", kind_of_load, f"must be one of {', '.join(LOAD_SPECS)}")
    load = validate_table(path, table, LOAD_SPECS[kind_of_load])
    if kind_of_load == "point_force":
        _check_point(f"{path}.at", load["at"], dim)
        if len(load["force"]) > dim and any(load["force"][dim:]):
            raise SceneError(f"{path}.force", load["force"], f"needs {dim} components")
    else:
        if kind == "membrane" and load["tag"] is not None:
            raise SceneError(f"{path}.tag", load["tag"], "a membrane carries the pressure on all "
                             "its cells")
        if kind != "membrane" and load["tag"] is None:
            raise SceneError(f"{path}.tag", None, "the facets the pressure acts on are required")
        volume = load["control"] == "volume"
        if volume and kind != "membrane":
            raise SceneError(f"{path}.control", "volume", "volume control needs a membrane")
        if volume != (load["volume_ratio"] is not None):
            raise SceneError(f"{path}.volume_ratio", load["volume_ratio"],
                             "required with control = 'volume', and only then")
        if volume and load["ramp"] is not None:
            raise SceneError(f"{path}.ramp", table["ramp"], "volume control ramps the volume "
                             "linearly with the load factor")
        if not volume and load["pressure"] is None:
            raise SceneError(f"{path}.pressure", None, "required field is missing")
        if volume:
            load["pressure"] = load["pressure"] or 0.0
    return load


def amplitude(ramp: list[list[float]] | None, lam: float) -> float:
    """The load curve at load factor λ: λ itself, or the piecewise-linear [[λ, amplitude], ...]."""
    if ramp is None:
        return lam
    factors, values = zip(*ramp, strict=True)
    return float(np.interp(lam, factors, values))


# -- locating nodes -----------------------------------------------------------------------------

def nearest_node(V: fem.FunctionSpace, point: list[float]) -> np.ndarray:
    """Coordinates (3,) of the node of V nearest to `point`, the same on every rank."""
    comm = V.mesh.comm
    x = _compat.node_coordinates(V)
    n = len(x)
    p = np.zeros(3)
    p[:len(point)] = point
    if n:
        d = np.linalg.norm(x - p, axis=1)
        i = int(np.argmin(d))
        local = (float(d[i]), comm.rank, x[i])
    else:
        local = (math.inf, comm.rank, np.zeros(3))
    best = min(comm.allgather(local), key=lambda t: (t[0], t[1]))
    return best[2]


def node_marker(node: np.ndarray):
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


def validate_locations(scene: dict, mesh_data: MeshData) -> None:
    """Tags and predicates of supports and probes against the mesh, before any function space
    exists (creating one JIT-compiles its element in 0.5.2): unknown tags and predicates that
    select no mesh node are SceneErrors on every rank."""
    x = mesh_data.mesh.geometry.x.T
    for section in ("bc", "probe"):
        for i, spec in enumerate(scene[section]):
            path = f"{section}[{i}]"
            if spec.get("tag") is not None:
                mesh_data.facet_tag_number(f"{path}.tag", spec["tag"])
            if spec.get("where") is not None:
                marker = CoordinatePredicate(spec["where"], f"{path}.where")
                found = mesh_data.mesh.comm.allreduce(int(np.count_nonzero(marker(x))),
                                                      op=MPI.SUM)
                if found == 0:
                    raise SceneError(f"{path}.where", spec["where"], "selects no mesh node")


# -- Dirichlet conditions -------------------------------------------------------------------------

def rotation_matrix(axis, angle: float, dim: int) -> np.ndarray:
    """Rotation by `angle` [rad] about `axis` (Rodrigues), restricted to dim."""
    k = np.asarray(axis, dtype=float)
    k = k / np.linalg.norm(k)
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    Q = np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * K @ K
    return Q[:dim, :dim]


class PictureFrame:
    """A pin-jointed square frame (trellis frame, section 4.3.1) of side L, hinged at X_h, arms
    initially along x and y, pulled at the opposite corner along the diagonal by d: the
    clamped nodes follow the pure shear x = X_h + F(γ)·(X − X_h), F = [[c, s], [s, c]] with
    c = cos(γ/2), s = sin(γ/2) (each arm turns by γ/2 towards the diagonal, unstretched), and
    d = √2 L (c + s − 1)."""

    def __init__(self, spec: dict):
        self.L, self.d_final = spec["side"], spec["crosshead"]
        self.hinge = np.asarray(spec["hinge"][:2], dtype=float)

    def shear_angle(self, d: float) -> float:
        """γ [rad] at crosshead displacement d: c + s = √2 cos(γ/2 − π/4) = 1 + d/(√2 L)."""
        return 2.0 * (0.25 * math.pi - math.acos((1.0 + d / (math.sqrt(2.0) * self.L))
                                                 / math.sqrt(2.0)))

    def deformation_gradient(self, gamma: float) -> np.ndarray:
        c, s = math.cos(0.5 * gamma), math.sin(0.5 * gamma)
        return np.array([[c, s], [s, c]])

    def shear_rate_per_speed(self, gamma: float) -> float:
        """dγ/dd = √2 / (L (c − s)) [rad/mm]."""
        return math.sqrt(2.0) / (self.L * (math.cos(0.5 * gamma) - math.sin(0.5 * gamma)))

    def displacement(self, gamma: float):
        M = self.deformation_gradient(gamma) - np.eye(2)
        return lambda x: ((x[:2].T - self.hinge) @ M.T).T

    def velocity_per_speed(self, gamma: float):
        """∂u/∂d: the virtual displacement that turns nodal forces into the crosshead force."""
        c, s = math.cos(0.5 * gamma), math.sin(0.5 * gamma)
        dF = 0.5 * self.shear_rate_per_speed(gamma) * np.array([[-s, c], [c, -s]])
        return lambda x: ((x[:2].T - self.hinge) @ dF.T).T


class Supports:
    """All Dirichlet conditions of a scene, ramped by the load factor λ."""

    def __init__(self, specs: list[dict], V: fem.FunctionSpace, mesh_data: MeshData):
        self.V, self.dim = V, V.num_sub_spaces
        self.bcs: list = []
        self._ramped: list = []       # (constant, final value, load curve) triples
        self._clamps: list = []       # (function, rotation spec, translation)
        self.frames: list = []        # (PictureFrame, g, ∂g/∂d, owned unrolled dofs)
        self.rigid_links: list = []   # (component, local blocks) of rigid parts' free components
        msh = V.mesh
        for i, spec in enumerate(specs):
            path = f"bc[{i}]"
            if spec["picture_frame"] is not None:
                g, dg = fem.Function(V, name=f"frame_{i}"), fem.Function(V)
                dofs = locate_dofs(path, spec, V, mesh_data, None)
                self.bcs.append(_compat.dirichletbc(g, dofs, V, None))
                bs, n_owned = V.dofmap.index_map_bs, V.dofmap.index_map.size_local
                owned = dofs[dofs < n_owned]
                unrolled = (owned[:, None] * bs + np.arange(bs)).ravel()
                self.frames.append((PictureFrame(spec["picture_frame"]), g, dg, unrolled))
                continue
            if spec["rotation"] is not None:
                g = fem.Function(V, name=f"clamp_{i}")
                dofs = locate_dofs(path, spec, V, mesh_data, None)
                self.bcs.append(_compat.dirichletbc(g, dofs, V, None))
                translation = np.zeros(self.dim)
                for c, value in (spec["displacement"] or {}).items():
                    translation[COMPONENTS.index(c)] = value
                self._clamps.append((g, spec["rotation"], translation))
                continue
            if spec["rigid"]:
                held = set(spec["fix"] or []) | set(spec["displacement"] or {})
                blocks = locate_dofs(path, spec, V, mesh_data, None)
                self.rigid_links += [(comp, blocks) for comp in range(self.dim)
                                     if COMPONENTS[comp] not in held]
            for c in spec["fix"] or []:
                comp = COMPONENTS.index(c)
                dofs = locate_dofs(path, spec, V, mesh_data, comp)
                zero = fem.Constant(msh, _compat.ScalarType(0.0))
                self.bcs.append(_compat.dirichletbc(zero, dofs, V, comp))
            for c, value in (spec["displacement"] or {}).items():
                comp = COMPONENTS.index(c)
                dofs = locate_dofs(path, spec, V, mesh_data, comp)
                g = fem.Constant(msh, _compat.ScalarType(0.0))
                self.bcs.append(_compat.dirichletbc(g, dofs, V, comp))
                self._ramped.append((g, value, spec["ramp"]))

    def rigid_rotation(self, lam_from: float, lam_to: float):
        """x ↦ c + ΔQ·(x − c) for the rotation of the rotating clamps from λ_from to λ_to (the
        predictor of a step), or None without rotating clamps."""
        if not self._clamps:
            return None
        rot = self._clamps[0][1]
        dQ = rotation_matrix(rot["axis"], (lam_to - lam_from) * math.radians(rot["angle"]),
                             self.dim)
        c = np.asarray(rot["center"][:self.dim], dtype=float)
        return lambda x: (x - c) @ dQ.T + c

    def set_load_factor(self, lam: float) -> None:
        for constant, value, ramp in self._ramped:
            constant.value = amplitude(ramp, lam) * value
        for g, rot, translation in self._clamps:
            Q = rotation_matrix(rot["axis"], lam * math.radians(rot["angle"]), self.dim)
            c = np.asarray(rot["center"][:self.dim], dtype=float)

            def motion(x, Q=Q, c=c, t=lam * translation):
                X = x[:self.dim].T - c
                return (X @ (Q - np.eye(self.dim)).T + t).T
            g.interpolate(motion)
        for frame, g, dg, _ in self.frames:
            gamma = frame.shear_angle(lam * frame.d_final)
            g.interpolate(frame.displacement(gamma))
            dg.interpolate(frame.velocity_per_speed(gamma))


class Pressures:
    """Uniform follower pressures on the current surface (appendix G), ramped by λ.

    The external virtual work is ∫ p w·n da = ∫ p w·(n da/dA0) dA0, with Nanson's formula
    n da/dA0 = (dV/dV0) F⁻ᵀ·N (for a membrane: cof(I + grad u)·N, cookbook r07). Its
    linearisation, d(n da) = (n tr L − Lᵀ·n) da with L = grad_x v, is eq. G.5–G.11 written
    without the rotation to the element plane: part b of G.5 is the area change tr(D) n da, part
    a the normal's rate −Lᵀ·n."""

    def __init__(self, specs: list[dict], kin, mesh_data: MeshData):
        self.kin, self.mesh_data = kin, mesh_data
        self.terms = []                # (pressure constant, final value, measure)
        self.ramps = []                # the load curve of each term (None: the load factor)
        self.controlled = None         # (constant, volume ratio) of a volume-controlled load
        msh = mesh_data.mesh
        for i, spec in enumerate(s for s in specs if s["type"] == "pressure"):
            constant = fem.Constant(msh, _compat.ScalarType(0.0))
            if spec["control"] == "volume":
                if self.controlled is not None:
                    raise SceneError(f"load[{i}].control", "volume", "one volume-controlled "
                                     "pressure at most")
                constant.value = spec["pressure"]
                self.controlled = (constant, spec["volume_ratio"])
            if kin.kind == "membrane":
                measure = ufl.dx(domain=msh, metadata={"quadrature_degree": 2})
            else:
                number = mesh_data.facet_tag_number(f"load[{i}].tag", spec["tag"])
                measure = ufl.ds(domain=msh, subdomain_data=mesh_data.facet_tags,
                                 subdomain_id=number, metadata={"quadrature_degree": 2})
            self.terms.append((constant, spec["pressure"], measure))
            self.ramps.append(spec["ramp"])

    def __bool__(self) -> bool:
        return bool(self.terms)

    def normal_area(self):
        """n da/dA0 on the reference surface (cells of a membrane, facets otherwise)."""
        kin = self.kin
        if kin.kind == "membrane":
            return ufl.cofac(ufl.Identity(3) + kin.H) * kin.N
        N = ufl.FacetNormal(self.mesh_data.mesh)
        return kin.volume_ratio * kin.F_inv.T * N * kin.h0

    def work(self, w):
        """∫ p w·n da (the external virtual work)."""
        nda = self.normal_area()
        return sum(p * ufl.dot(w, nda) * dA for p, _, dA in self.terms)

    def thesis_tangent(self, w, v):
        """d/du of the external work in direction v (eq. G.5–G.11)."""
        nda = self.normal_area()
        L = self.kin.grad_x(v)
        return sum(p * ufl.dot(w, nda * ufl.tr(L) - L.T * nda) * dA for p, _, dA in self.terms)

    def set_load_factor(self, lam: float) -> None:
        for (constant, value, _), ramp in zip(self.terms, self.ramps, strict=True):
            if self.controlled is None or constant is not self.controlled[0]:
                constant.value = amplitude(ramp, lam) * value

    def enclosed_volume(self, u):
        """(1/3) ∫ x·n da of the membrane, x = X + u: the volume it encloses when closed, or
        cut by planes through the origin (symmetry planes, where x·n = 0) [mm³]."""
        msh = self.mesh_data.mesh
        x = ufl.SpatialCoordinate(msh) + u
        return ufl.dot(x, self.normal_area()) / 3.0 * ufl.dx(
            domain=msh, metadata={"quadrature_degree": 2})

    @property
    def pressure(self) -> float:
        return float(self.terms[0][0].value) if self.terms else 0.0


class VolumeControl:
    """The pressure of a load as an unknown that keeps the enclosed volume on its ramp
    V(λ) = V0 (1 + λ (ratio − 1)): the scalar unknown of SNESSolver (bordered system)."""

    def __init__(self, pressures: Pressures, u: fem.Function, V: fem.FunctionSpace):
        self.comm = V.mesh.comm
        self.constant, self.ratio = pressures.controlled
        w = ufl.TestFunction(V)
        measure = next(dA for p, _, dA in pressures.terms if p is self.constant)
        nda = pressures.normal_area()
        self.constraint = pressures.enclosed_volume(u)          # g(u)
        self.row = ufl.derivative(self.constraint, u, w)          # ∂g/∂u
        self.column = -ufl.dot(w, nda) * measure                  # ∂R/∂p: R = F_int − p ∫w·n da
        self.reference = None
        self.target = 0.0

    def set_load_factor(self, lam: float) -> None:
        if self.reference is None:                  # V0 of the initial (undeformed) membrane
            self.reference = self.comm.allreduce(
                _compat.assemble_scalar(_compat.form(self.constraint)), op=MPI.SUM)
        self.target = self.reference * (1.0 + lam * (self.ratio - 1.0))


class PointLoads:
    """Nodal forces at the nodes nearest to given points, ramped by λ."""

    def __init__(self, specs: list[dict], V: fem.FunctionSpace):
        bs = V.dofmap.index_map_bs
        n_owned = V.dofmap.index_map.size_local * bs
        self.indices, self.values, self.ramps = [], [], []
        for spec in (s for s in specs if s["type"] == "point_force"):
            node = node_marker(nearest_node(V, spec["at"]))
            for comp, force in enumerate(spec["force"][:bs]):
                dofs = _compat.locate_dofs_geometrical(V, comp, node)
                dofs = dofs[dofs < n_owned]
                if len(dofs) and force != 0.0:
                    self.indices.append(dofs[:1])
                    self.values.append(force)
                    self.ramps.append(spec["ramp"])
        self.amplitudes = [0.0] * len(self.values)

    def set_load_factor(self, lam: float) -> None:
        self.amplitudes = [amplitude(ramp, lam) for ramp in self.ramps]

    def subtract_from(self, residual_owned: np.ndarray) -> None:
        """residual = f_int − f_ext: subtract a(λ)·F at the loaded dofs (owned entries)."""
        for idx, value, a in zip(self.indices, self.values, self.amplitudes, strict=True):
            residual_owned[idx] -= a * value

    def add_to(self, force_owned: np.ndarray) -> None:
        for idx, value, a in zip(self.indices, self.values, self.amplitudes, strict=True):
            force_owned[idx] += a * value
