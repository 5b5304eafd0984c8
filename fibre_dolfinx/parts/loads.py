"""Loads: point forces, follower pressures (appendix G) and volume control, ramped by the load
factor (scene table ``[[load]]``)."""

from __future__ import annotations

import math

import numpy as np
import ufl
from dolfinx import fem
from mpi4py import MPI

from ..core import _compat
from ..core.curves import amplitude, ramp
from ..core.errors import SceneError
from ..core.spec import (
    REQUIRED,
    Key,
    Spec,
    check_point,
    choice,
    number,
    positive,
    string,
    tag,
    validate_table,
    vector,
)
from ..mesh.build import MeshData
from ..mesh.locations import nearest_node, node_marker
from .base import LoadStep, Part
from .sheet_loads import SHEET_LOAD_SPECS, check_sheet_load

LOAD_SPECS: dict[str, Spec] = {
    "point_force": {
        "type": Key(string, REQUIRED, "point_force: a nodal force at a location"),
        "at": Key(vector(), REQUIRED, "the node nearest to this point receives the force"),
        "force": Key(vector(), REQUIRED, "final force [N], ramped with the load factor"),
        "ramp": Key(ramp, None, "load curve: [[load factor, amplitude], ...], piecewise linear "
                    "(default: the load factor itself)"),
    },
    "pressure": {
        "type": Key(string, REQUIRED, "pressure: a uniform pressure on the current surface "
                    "(follower load, appendix G)"),
        "pressure": Key(number, None, "final pressure [MPa], ramped; positive pushes along "
                        "the normal (outwards for meshes/sphere.py and cylinder.py); with "
                        "volume control the initial guess (default 0)"),
        "tag": Key(tag, None, "facet tag it acts on (plane, solid); a membrane carries it "
                   "on all its cells"),
        "control": Key(choice("pressure", "volume"), "pressure", "pressure: the load factor "
                       "ramps the pressure; volume: it ramps the enclosed volume of a membrane "
                       "and the pressure is an unknown (passes pressure maxima)"),
        "volume_ratio": Key(positive, None, "volume control: final enclosed volume / initial"),
        "ramp": Key(ramp, None, "load curve of the pressure: [[load factor, amplitude], ...], "
                    "piecewise linear (default: the load factor itself); e.g. pressurise "
                    "first, then move a support"),
    },
    **SHEET_LOAD_SPECS,          # gravity, edge_moment (parts/sheet_loads.py)
}


def validate_load(path: str, table: dict, kind: str, dim: int) -> dict:
    kind_of_load = table.get("type") if isinstance(table, dict) else None
    if kind_of_load not in LOAD_SPECS:
        raise SceneError(f"{path}.type", kind_of_load, f"must be one of {', '.join(LOAD_SPECS)}")
    load = validate_table(path, table, LOAD_SPECS[kind_of_load])
    if kind_of_load in SHEET_LOAD_SPECS:
        check_sheet_load(path, load, kind)
    elif kind_of_load == "point_force":
        check_point(f"{path}.at", load["at"], dim)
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


class Pressures(Part):
    """Uniform follower pressures on the current surface (appendix G), ramped by λ.

    The external virtual work is ∫ p w·n da = ∫ p w·(n da/dA0) dA0, with Nanson's formula
    n da/dA0 = (dV/dV0) F⁻ᵀ·N (for a membrane: cof(I + grad u)·N). Its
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

    def external(self, w):
        """∫ p w·n da (the external virtual work; None without pressures)."""
        if not self.terms:
            return None
        nda = self.normal_area()
        return sum(p * ufl.dot(w, nda) * dA for p, _, dA in self.terms)

    def external_tangent(self, w, v):
        """d/du of the external work in direction v (eq. G.5–G.11; None without pressures)."""
        if not self.terms:
            return None
        nda = self.normal_area()
        L = self.kin.grad_x(v)
        return sum(p * ufl.dot(w, nda * ufl.tr(L) - L.T * nda) * dA for p, _, dA in self.terms)

    def go_to(self, step: LoadStep) -> None:
        lam = step.load_factor
        for (constant, value, _), curve in zip(self.terms, self.ramps, strict=True):
            if self.controlled is None or constant is not self.controlled[0]:
                constant.value = amplitude(curve, lam) * value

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


class VolumeControl(Part):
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

    state_prefix = "scalar."

    def go_to(self, step: LoadStep) -> None:
        lam = step.load_factor
        if self.reference is None:                  # V0 of the initial (undeformed) membrane
            self.reference = self.comm.allreduce(
                _compat.assemble_scalar(_compat.form(self.constraint)), op=MPI.SUM)
        self.target = self.reference * (1.0 + lam * (self.ratio - 1.0))

    def get_state(self) -> dict:
        """The unknown pressure [MPa] and the initial volume V0 [mm³] the ramp refers to (a
        restarted run must not measure V0 on its deformed start)."""
        return {"pressure": float(self.constant.value),
                "reference_volume": math.nan if self.reference is None else self.reference}

    def set_state(self, values: dict) -> None:
        self.constant.value = values["pressure"]
        volume = float(values["reference_volume"])
        self.reference = None if math.isnan(volume) else volume


class PointLoads(Part):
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

    def go_to(self, step: LoadStep) -> None:
        self.amplitudes = [amplitude(curve, step.load_factor) for curve in self.ramps]

    def subtract_from(self, residual_owned: np.ndarray) -> None:
        """residual = f_int − f_ext: subtract a(λ)·F at the loaded dofs (owned entries)."""
        for idx, value, a in zip(self.indices, self.values, self.amplitudes, strict=True):
            residual_owned[idx] -= a * value

    def add_to(self, force_owned: np.ndarray) -> None:
        for idx, value, a in zip(self.indices, self.values, self.amplitudes, strict=True):
            force_owned[idx] += a * value
