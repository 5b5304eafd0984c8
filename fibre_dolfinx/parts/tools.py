"""Rigid tools of a forming scene (``[[tool]]``): their surface, placement and motion.

A tool is a rigid surface from :mod:`fibre_dolfinx.geometry` (an analytic primitive, a
builder of punch, die, blank holder or dome, or a triangulated surface from a file: a .msh or
.stl mesh, or a CAD model meshed by gmsh, ``geometry/tool_files.py``) placed
in the scene and moved by a translation. Builders stand on the z axis with their face towards
the sheet at z = 0; `axis` turns that z axis into the scene's direction (e.g. [0, 0, -1] for a
punch pushing up from below), `position` moves the origin. The stroke is a displacement along
`direction` against time, piecewise linear from t = 0 (`stroke = [[t, d], ...]`), or the
integral of a piecewise-linear velocity (`velocity = [[t, v], ...]`); time is the load factor
times ``steps.duration`` (what the rate-dependent laws and inertia use too).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..core.curves import ramp
from ..core.errors import SceneError
from ..core.spec import (
    REQUIRED,
    Key,
    Spec,
    boolean,
    choice,
    free_table,
    integer,
    matrix,
    non_negative,
    number,
    positive,
    string,
    tag,
    validate_table,
    vector,
)
from ..geometry.primitives import Cylinder, Plane, Sphere, Torus
from ..geometry.profiles import offset
from ..geometry.shapes import blank_holder, die, dome, punch
from ..geometry.surface import RAY_LENGTH_TO_DRAW, Closest, Surface
from ..geometry.tool_files import tool_surface


def _time_curve(path: str, value: Any) -> list[list[float]]:
    """[[t, value], ...] with t from 0 strictly increasing [s]."""
    rows = matrix(path, value)
    if len(rows) < 2 or len(rows[0]) != 2:
        raise SceneError(path, value, "must be at least two [time, value] pairs")
    times = [r[0] for r in rows]
    if times[0] != 0.0 or any(b <= a for a, b in zip(times[:-1], times[1:], strict=True)):
        raise SceneError(path, value, "times must increase strictly from 0")
    return rows


# the parameters of each shape (passed to the builder of tool_surfaces by name) [mm]
_INSIDE = Key(boolean, False, "swap body and outside (a cavity, a female mould)")
SHAPES: dict[str, Spec] = {
    "plane": {},
    "sphere": {"radius": Key(positive, REQUIRED, "radius [mm]"), "inside": _INSIDE},
    "cylinder": {"radius": Key(positive, REQUIRED, "radius [mm]"), "inside": _INSIDE},
    "torus": {"major": Key(positive, REQUIRED, "radius of the centre circle [mm]"),
              "minor": Key(positive, REQUIRED, "tube radius [mm]"), "inside": _INSIDE},
    "punch": {"radius": Key(positive, REQUIRED, "punch radius [mm]"),
              "nose_radius": Key(positive, None, "nose radius [mm] (default: hemispherical)")},
    "die": {"opening_radius": Key(positive, REQUIRED, "radius of the opening [mm]"),
            "shoulder_radius": Key(positive, REQUIRED, "shoulder (entry) radius [mm]")},
    "blank_holder": {"inner_radius": Key(positive, REQUIRED, "inner radius [mm]"),
                     "outer_radius": Key(positive, None, "outer radius [mm] (default: none)"),
                     "edge_radius": Key(positive, 5.0, "radius of the rounded edges [mm]")},
    "dome": {"radius": Key(positive, 50.0, "dome (sphere) radius [mm]"),
             "height": Key(positive, None, "cap height [mm] (default: a hemisphere)"),
             "cap_angle": Key(positive, None, "cap angle [deg] instead of the height"),
             "fillet_radius": Key(positive, 10.0, "fillet between dome and flange [mm]"),
             "flange_radius": Key(positive, None, "flange edge [mm] (default: unbounded)"),
             "edge_radius": Key(positive, 5.0, "radius of the flange's edge [mm]"),
             "clearance": Key(non_negative, None, "the female counterpart at this normal "
                              "distance [mm] (the mould closing on the dome)")},
    "mesh": {"file": Key(string, REQUIRED, "a surface mesh (.msh, .stl) or a CAD model (.step, "
                         ".stp, .iges, .igs, .brep: meshed by gmsh's OpenCASCADE kernel, its "
                         "deviation from the CAD reported), relative to the scene file [mm]"),
             "outside": Key(vector((3,)), None, "a point outside the body (open surfaces)"),
             "size": Key(positive, None, "CAD: the largest triangle edge [mm] (default: 1/50 "
                         "of the model's bounding-box diagonal)"),
             "curvature_points": Key(integer(0), None, "CAD: about this many triangle edges "
                                     "per full turn of a curved face (default 24; 0: by size "
                                     "only)"),
             "max_deviation": Key(positive, None, "CAD: refuse a mesh whose distance from the "
                                  "CAD faces exceeds this [mm] (default: report it only)")},
}

TOOL_SPEC: Spec = {
    "name": Key(string, REQUIRED, "name in probes and outputs"),
    "shape": Key(choice(*SHAPES), REQUIRED, "plane | sphere | cylinder | torus | punch | die | "
                 "blank_holder | dome | mesh (fibre_dolfinx.tool_surfaces)"),
    "params": Key(free_table, {}, "the shape's parameters (see `schema`)"),
    "position": Key(vector((3,)), [0.0, 0.0, 0.0], "where the shape's origin goes [mm]"),
    "axis": Key(vector((3,), nonzero=True), [0.0, 0.0, 1.0], "where the shape's z axis points "
                "in the scene (e.g. [0, 0, -1]: a punch turned to push up from below)"),
    "direction": Key(vector((3,), nonzero=True), [0.0, 0.0, -1.0], "direction of the stroke"),
    "stroke": Key(_time_curve, None, "displacement along direction against time "
                  "[[t [s], d [mm]], ...], piecewise linear (held after the last time)"),
    "velocity": Key(_time_curve, None, "instead of stroke: velocity [[t [s], v [mm/s]], ...], "
                    "piecewise linear, integrated exactly"),
    "force": Key(number, None, "force control: the tool moves along direction (beyond its "
                 "stroke, if any) so that the sheet resists with this force [N], e.g. a blank "
                 "holder force; one such tool per scene (a bordered unknown)"),
    "force_ramp": Key(ramp, None, "load curve of the force [[load factor, amplitude], ...] "
                      "(default: the full force from the start)"),
    "penalty": Key(positive, None, "a fixed contact penalty κ [N/mm³] (per reference area and "
                   "mm of penetration); default: the rule below, raised when needed"),
    "penalty_factor": Key(positive, 0.01, "the rule's initial κ = c·E_t/h_e² (E_t the "
                          "membrane stiffness Σ ν_i E_i h0 [N/mm], h_e the element size)"),
    "penetration_tolerance": Key(positive, 0.01, "the rule keeps the largest penetration "
                                 "below this fraction of the thickness (of h_e for solids): "
                                 "a step that exceeds it is solved again with a stiffer κ"),
    "smoothing": Key(non_negative, 0.0, "band s [mm] of the C¹-smoothed penalty (0: the "
                     "plain penalty κ⟨−g⟩; see fibre_dolfinx.contact.contact_pressure)"),
    "offset": Key(non_negative, None, "contact surface of the sheet from its mid-surface [mm], "
                  "fixed; default: half a membrane's current thickness (updated at every "
                  "converged step), 0 for solids"),
    "friction": Key(free_table, None, "tool-ply friction: { law = \"viscous_film\", film, "
                    "eta0, C, n } or { law = \"coulomb\", mu, slip_velocity }"),
    "tag": Key(tag, None, "plane and solid bodies: the boundary facets that may touch "
               "(default: all)"),
}


def validate_tool(path: str, table: dict, base_dir: Path) -> dict:
    tool = validate_table(path, table, TOOL_SPEC)
    tool["params"] = validate_table(f"{path}.params", tool["params"], SHAPES[tool["shape"]])
    if tool["stroke"] is not None and tool["velocity"] is not None:
        raise SceneError(f"{path}.velocity", table["velocity"], "give stroke or velocity")
    if tool["force_ramp"] is not None and tool["force"] is None:
        raise SceneError(f"{path}.force_ramp", table["force_ramp"], "ramps the tool's force: "
                         "give force (force control) too, or leave it out")
    if tool["shape"] == "mesh":
        file = Path(tool["params"]["file"])
        candidates = [file, base_dir / file]
        found = next((c for c in candidates if c.is_file()), None)
        if found is None:
            raise SceneError(f"{path}.params.file", str(file), "tool file not found")
        tool["params"]["file"] = str(found.resolve())
    build_surface(path, tool)                 # builders check their parameters now
    return tool


def build_surface(path: str, tool: dict) -> Surface:
    """The tool's surface in its own frame (z axis, face at z = 0)."""
    shape, p = tool["shape"], tool["params"]
    try:
        if shape == "plane":
            return Plane([0.0, 0.0, 0.0], [0.0, 0.0, 1.0])
        if shape == "sphere":
            return Sphere([0.0, 0.0, 0.0], p["radius"], p["inside"])
        if shape == "cylinder":
            return Cylinder([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], p["radius"], p["inside"])
        if shape == "torus":
            return Torus([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], p["major"], p["minor"],
                            p["inside"])
        if shape == "punch":
            return punch(p["radius"], p["nose_radius"])
        if shape == "die":
            return die(p["opening_radius"], p["shoulder_radius"])
        if shape == "blank_holder":
            return blank_holder(p["inner_radius"], p["outer_radius"], p["edge_radius"])
        if shape == "dome":
            male = dome(p["radius"], p["height"], p["cap_angle"], p["fillet_radius"],
                           p["flange_radius"], p["edge_radius"])
            return male if p["clearance"] is None else offset(male, p["clearance"],
                                                                 flip=True)
        return tool_surface(p["file"], p["outside"], p["size"], p["curvature_points"],
                            p["max_deviation"])
    except SceneError as exc:                  # name the field in the scene
        raise SceneError(f"{path}.params.{exc.field.rpartition('.')[2]}", exc.value,
                         exc.message) from None


def rotation_to(axis) -> np.ndarray:
    """The rotation Q with Q·e_z = axis (the smallest one; a half turn about x for −e_z)."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    z = np.array([0.0, 0.0, 1.0])
    c = float(np.dot(z, a))
    if c < -1.0 + 1e-14:
        return np.diag([1.0, -1.0, -1.0])
    k = np.cross(z, a)
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + K + K @ K / (1.0 + c)


class Placed(Surface):
    """A surface turned by Q and moved by p: g(x) = g0(Qᵀ(x − p)), n = Q·n0, K = Q·K0·Qᵀ."""

    def __init__(self, base: Surface, rotation: np.ndarray, offset: np.ndarray):
        self.base, self.Q, self.p = base, np.asarray(rotation), np.asarray(offset, dtype=float)
        # the usual tool along z is not turned (rotation_to gives the identity exactly):
        # skipping the products gives the same numbers at a third less of a search
        self.turned = not np.array_equal(self.Q, np.eye(3))

    def _closest(self, x: np.ndarray) -> Closest:
        if not self.turned:
            c = self.base._closest(x - self.p)
            return Closest(c.gap, c.normal, c.hessian, c.foot + self.p, c.feature,
                           c.on_boundary)
        c = self.base._closest((x - self.p) @ self.Q)      # rows: Qᵀ(x − p)
        Q = self.Q
        return Closest(c.gap, c.normal @ Q.T, Q @ c.hessian @ Q.T,
                       c.foot @ Q.T + self.p, c.feature, c.on_boundary)

    def triangulate(self, size: float, extent: float = RAY_LENGTH_TO_DRAW):
        points, triangles = self.base.triangulate(size, extent)
        return points @ self.Q.T + self.p, triangles


class Motion:
    """The stroke d(t) [mm] along a unit direction: piecewise linear through [[t, d], ...], or
    the exact integral of a piecewise-linear velocity [[t, v], ...] (quadratic within each
    interval); held at its last value after the last time. No curve: a fixed tool."""

    def __init__(self, direction, stroke: list | None = None, velocity: list | None = None):
        self.direction = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
        self.velocities = None
        if velocity is not None:
            t, v = np.array(velocity, dtype=float).T
            self.times, self.velocities = t, v
            self.displacements = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1])
                                                                  * np.diff(t))])
        elif stroke is not None:
            self.times, self.displacements = np.array(stroke, dtype=float).T
        else:
            self.times, self.displacements = np.array([0.0, 1.0]), np.zeros(2)

    def displacement(self, time: float) -> float:
        t, d = self.times, self.displacements
        if self.velocities is None or time >= t[-1]:
            return float(np.interp(time, t, d))
        v = self.velocities
        k = max(int(np.searchsorted(t, time, side="right")) - 1, 0)
        tau = time - t[k]
        slope = (v[k + 1] - v[k]) / (t[k + 1] - t[k])
        return float(d[k] + v[k] * tau + 0.5 * slope * tau ** 2)

    def translation(self, time: float) -> np.ndarray:
        return self.displacement(time) * self.direction


class Tool:
    """A validated [[tool]] entry: its surface at time t and its motion."""

    def __init__(self, path: str, spec: dict):
        self.path, self.spec, self.name = path, spec, spec["name"]
        self.local = build_surface(path, spec)
        self.rotation = rotation_to(spec["axis"])
        self.position = np.asarray(spec["position"], dtype=float)
        self.motion = Motion(spec["direction"], spec["stroke"], spec["velocity"])
        # a CAD tool: what meshing it gave (tool_files.CadMesh), reported by the run
        self.cad = getattr(self.local, "cad", None)

    def surface(self, time: float, shift: float = 0.0) -> Surface:
        """The surface at time t, moved by a further `shift` [mm] along the stroke direction
        (the unknown stroke of a force-controlled tool)."""
        offset = self.position + self.motion.translation(time) + shift * self.motion.direction
        return Placed(self.local, self.rotation, offset)

    def velocity(self, t0: float, t1: float) -> np.ndarray:
        """Mean velocity over [t0, t1] [mm/s] (the step's, for friction)."""
        if t1 <= t0:
            return np.zeros(3)
        return (self.motion.translation(t1) - self.motion.translation(t0)) / (t1 - t0)


def check_initial_gaps(scene: dict, mesh_data) -> None:
    """A load path from rest: no tool starts through the sheet. A mid-surface node inside a
    tool's body by more than the sheet's thickness (the laminate's for plies; one element for
    solids and plane models) is a placement error (a sign, a unit, a stroke measured from the
    other side) that Newton would meet as a huge contact force and cut back on to the end:
    exit 2 naming the tool, the node and the depth. Tools restricted to tagged facets are
    left to their own contact (the untagged sheet may lie inside them)."""
    msh = mesh_data.mesh
    x = msh.geometry.x
    kind = scene["kinematics"]["kind"]
    if kind in ("membrane", "shell"):
        plies = scene.get("ply") or [{}]
        thickness = sum(p.get("thickness") or scene["kinematics"]["thickness"] for p in plies)
    else:
        thickness = mesh_data.element_size()
    for i, spec in enumerate(scene["tool"]):
        if spec.get("tag") is not None:
            continue
        tool = Tool(f"tool[{i}]", spec)
        gap = tool.surface(0.0).closest(x).gap if len(x) else np.zeros(0)
        k = int(np.argmin(gap)) if len(gap) else -1
        local = (float(gap[k]), x[k].round(6).tolist()) if k >= 0 else (np.inf, None)
        deepest = min(msh.comm.allgather(local), key=lambda item: item[0])
        if deepest[0] < -thickness:
            raise SceneError(f"tool[{i}].position", spec["position"], f"tool {spec['name']} "
                             f"starts through the sheet: node {deepest[1]} lies "
                             f"{-deepest[0]:.4g} mm inside it, more than the thickness "
                             f"{thickness:.4g} mm (place it at or beyond the sheet's face)")
