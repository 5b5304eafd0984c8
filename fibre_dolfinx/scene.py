"""Scene files: the TOML that says what to simulate, validated before any JIT compilation.

A scene is read into a plain nested dict with every default filled in. Each value is checked
where it enters: the structure (keys, types, required fields) here, law parameters by the law
(:mod:`fibre_dolfinx.materials`), geometry parameters by the builder in ``meshes/``, tags against
the mesh (:mod:`fibre_dolfinx.mesh`). Every failure is a :class:`SceneError` naming the field.
``python3 -m fibre_dolfinx schema`` prints the format below with its defaults.
"""

from __future__ import annotations

import copy
import math
import tomllib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .errors import SceneError
from .expressions import CoordinatePredicate

REPO_ROOT = Path(__file__).resolve().parents[1]
SCENE_DIR = Path(__file__).resolve().parent / "scenes"
DEFAULT_SCENE = SCENE_DIR / "bias_extension.toml"
COMPONENTS = ("x", "y", "z")
REQUIRED = object()


# -- validators: (path, value) -> normalised value ---------------------------------------------

Validator = Callable[[str, Any], Any]


def _number(path: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise SceneError(path, value, "must be a finite number")
    return float(value)


def positive(path: str, value: Any) -> float:
    value = _number(path, value)
    if value <= 0.0:
        raise SceneError(path, value, "must be positive")
    return value


def non_negative(path: str, value: Any) -> float:
    value = _number(path, value)
    if value < 0.0:
        raise SceneError(path, value, "must not be negative")
    return value


def number(path: str, value: Any) -> float:
    return _number(path, value)


def integer(minimum: int) -> Validator:
    def check(path: str, value: Any) -> int:
        if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
            raise SceneError(path, value, f"must be an integer >= {minimum}")
        return value
    return check


def fraction(path: str, value: Any) -> float:
    value = _number(path, value)
    if not 0.0 <= value <= 1.0:
        raise SceneError(path, value, "volume fraction must lie in [0, 1]")
    return value


def boolean(path: str, value: Any) -> bool:
    if not isinstance(value, bool):
        raise SceneError(path, value, "must be true or false")
    return value


def string(path: str, value: Any) -> str:
    if not isinstance(value, str):
        raise SceneError(path, value, "must be a string")
    return value


def choice(*options: str) -> Validator:
    def check(path: str, value: Any) -> str:
        if value not in options:
            raise SceneError(path, value, f"must be one of {', '.join(options)}")
        return value
    return check


def vector(length: tuple[int, ...] = (2, 3), nonzero: bool = False) -> Validator:
    def check(path: str, value: Any) -> list[float]:
        if not isinstance(value, list) or len(value) not in length:
            raise SceneError(path, value, f"must be a list of {' or '.join(map(str, length))} "
                             "numbers")
        out = [_number(f"{path}[{i}]", v) for i, v in enumerate(value)]
        if nonzero and math.hypot(*out) == 0.0:
            raise SceneError(path, value, "must not be the zero vector")
        return out
    return check


def matrix(path: str, value: Any) -> list[list[float]]:
    if not isinstance(value, list) or not value or not all(isinstance(r, list) for r in value):
        raise SceneError(path, value, "must be a non-empty list of lists of numbers")
    width = len(value[0])
    rows = []
    for i, row in enumerate(value):
        if len(row) != width:
            raise SceneError(f"{path}[{i}]", row, f"all rows must have {width} entries")
        rows.append([_number(f"{path}[{i}][{j}]", v) for j, v in enumerate(row)])
    return rows


def index_matrix(path: str, value: Any) -> list[list[int]]:
    rows = matrix(path, value)
    for i, row in enumerate(rows):
        for j, v in enumerate(row):
            if v != int(v) or v < 0:
                raise SceneError(f"{path}[{i}][{j}]", v, "must be a node index >= 0")
    return [[int(v) for v in row] for row in rows]


def components(path: str, value: Any) -> list[str]:
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not value:
        raise SceneError(path, value, 'must be a component or a list of them ("x", "y", "z")')
    for v in value:
        if v not in COMPONENTS:
            raise SceneError(path, v, 'components are "x", "y", "z"')
    return list(dict.fromkeys(value))


def component_values(path: str, value: Any) -> dict[str, float]:
    if not isinstance(value, dict) or not value:
        raise SceneError(path, value, 'must be a table of components, e.g. { x = 1.0 }')
    out = {}
    for key, v in value.items():
        if key not in COMPONENTS:
            raise SceneError(f"{path}.{key}", v, 'components are "x", "y", "z"')
        out[key] = _number(f"{path}.{key}", v)
    return out


def tag(path: str, value: Any) -> int | str:
    if isinstance(value, bool) or not isinstance(value, (int, str)):
        raise SceneError(path, value, "must be a physical tag number or name")
    return value


def free_table(path: str, value: Any) -> dict:
    if not isinstance(value, dict):
        raise SceneError(path, value, "must be a table")
    return dict(value)


def petsc_options(path: str, value: Any) -> dict[str, str]:
    if not isinstance(value, dict):
        raise SceneError(path, value, "must be a table of PETSc options (without prefix)")
    out = {}
    for key, v in value.items():
        if not isinstance(v, (str, int, float, bool)):
            raise SceneError(f"{path}.{key}", v, "PETSc option values are scalars")
        out[key.lstrip("-")] = "" if v is True else str(v)
    return out


def ramp(path: str, value: Any) -> list[list[float]]:
    """A load curve [[load factor, amplitude], ...]: piecewise linear, from load factor 0 to 1,
    strictly increasing load factors (e.g. [[0, 0], [0.25, 1], [1, 1]]: full at 0.25, then held).
    """
    rows = matrix(path, value)
    if len(rows) < 2 or len(rows[0]) != 2:
        raise SceneError(path, value, "must be at least two [load factor, amplitude] pairs")
    factors = [row[0] for row in rows]
    rising = all(b > a for a, b in zip(factors[:-1], factors[1:], strict=True))
    if factors[0] != 0.0 or factors[-1] != 1.0 or not rising:
        raise SceneError(path, value, "load factors must increase strictly from 0 to 1")
    return rows


def predicate(path: str, value: Any) -> str:
    value = string(path, value)
    CoordinatePredicate(value, path)        # parse now: a bad expression fails before any JIT
    return value


# -- tables --------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Key:
    check: Validator
    default: Any = REQUIRED
    doc: str = ""


Spec = dict[str, Key]


def validate_table(path: str, value: Any, spec: Spec) -> dict:
    """Check a TOML table against a spec: unknown keys, missing required keys, each value."""
    if not isinstance(value, dict):
        raise SceneError(path, value, "must be a table")
    for key in value:
        if key not in spec:
            raise SceneError(f"{path}.{key}" if path else key, value[key],
                             f"unknown key (allowed: {', '.join(spec)})")
    out = {}
    for key, entry in spec.items():
        where = f"{path}.{key}" if path else key
        if key in value:
            out[key] = entry.check(where, value[key])
        elif entry.default is REQUIRED:
            raise SceneError(where, None, "required field is missing")
        else:
            out[key] = copy.deepcopy(entry.default)
    return out


def exactly_one(path: str, table: dict, keys: tuple[str, ...]) -> str:
    given = [k for k in keys if table.get(k) is not None]
    if len(given) != 1:
        raise SceneError(path, {k: table.get(k) for k in keys if table.get(k) is not None},
                         f"give exactly one of {', '.join(keys)}")
    return given[0]


MESH_SPEC: Spec = {
    "geometry": Key(string, None, "gmsh builder in meshes/ (file name without .py)"),
    "params": Key(free_table, {}, "parameters of the geometry builder"),
    "file": Key(string, None, "a .msh file (relative to the scene file or the repository)"),
    "nodes": Key(matrix, None, "inline mesh: node coordinates [[x, y(, z)], ...]"),
    "cells": Key(index_matrix, None, "inline mesh: node indices per cell, in gmsh order "
                 "(counter-clockwise for quadrilaterals)"),
    "cell_type": Key(choice("triangle", "quadrilateral", "tetrahedron", "hexahedron"), None,
                     "inline mesh: cell type (default: from the nodes per cell)"),
    "gdim": Key(integer(2), None, "geometric dimension of a file/geometry mesh (default: 2 for "
                "plane kinematics, 3 otherwise)"),
}

KINEMATICS_SPEC: Spec = {
    "kind": Key(choice("plane_stress", "plane_strain", "membrane", "solid"), REQUIRED,
                "plane_stress: 2D, constant volume (thickness h = h0/det F); plane_strain; "
                "membrane: triangles in 3D, constant volume; solid: 3D"),
    "thickness": Key(positive, 1.0, "initial thickness h0 [mm] (plane and membrane kinds)"),
    "density_change": Key(choice("consistent", "neglected"), "consistent",
                          "plane_strain/solid: rho = rho0/J (consistent) or rho = rho0 "
                          "(neglected, as appendix C.4: non-symmetric consistent tangent)"),
}

ELEMENT_SPEC: Spec = {
    "type": Key(string, "auto", "element technology (see fibre_dolfinx.elements); auto: LTR on "
                "triangles, QUAD on quadrilaterals, TET4/HEX8 in 3D"),
    "quadrature_degree": Key(integer(0), None, "override the full-integration degree"),
    "quadrature_points": Key(matrix, None, "a custom full-integration rule: its points in the "
                             "reference cell (with quadrature_weights)"),
    "quadrature_weights": Key(lambda p, v: matrix(p, [v])[0], None, "weights of the custom "
                              "rule (they sum to the reference cell's size)"),
}

MATERIAL_SPEC_COMMON: Spec = {
    "law": Key(string, REQUIRED, "material law (see fibre_dolfinx.materials.LAWS)"),
    "volume_fraction": Key(fraction, REQUIRED, "nu_i of eq. 2.47; the fractions sum to one"),
    "name": Key(string, None, "label used in outputs"),
}

BC_SPEC: Spec = {
    "tag": Key(tag, None, "physical tag (number or name) of a boundary/facet group"),
    "where": Key(predicate, None, 'coordinate predicate on nodes, e.g. "isclose(y, 0)"'),
    "point": Key(vector(), None, "the node nearest to this point"),
    "fix": Key(components, None, "components held at zero"),
    "displacement": Key(component_values, None, "final prescribed displacement [mm], ramped"),
    "ramp": Key(ramp, None, "load curve of the displacement: [[load factor, amplitude], ...], "
                "piecewise linear (default: the load factor itself)"),
    "rigid": Key(boolean, False, "the nodes move as one rigid body (translation) in the "
                 "components neither fixed nor prescribed, e.g. a free rigid end cap"),
    "rotation": Key(free_table, None, "rigid clamp rotation: { angle [deg], center, axis }, "
                    "ramped; with it, displacement is the rigid translation"),
    "picture_frame": Key(free_table, None, "trellis (picture) frame, plane kinematics: the "
                         "nodes follow a pin-jointed square frame { side, crosshead, hinge }"),
}

FRAME_SPEC: Spec = {
    "side": Key(positive, REQUIRED, "frame side L [mm]; the arms start along x and y from the "
                "hinge"),
    "crosshead": Key(positive, REQUIRED, "final crosshead displacement d [mm] along the "
                     "diagonal (1, 1) from the hinge, ramped (constant speed d / duration)"),
    "hinge": Key(vector(), [0.0, 0.0], "the fixed corner of the frame [mm]"),
}

ROTATION_SPEC: Spec = {
    "angle": Key(number, REQUIRED, "final rotation angle [deg], ramped with the load factor"),
    "center": Key(vector(), REQUIRED, "centre of rotation [mm]"),
    "axis": Key(vector(length=(3,), nonzero=True), [0.0, 0.0, 1.0], "rotation axis (3D)"),
}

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
}

STEPS_SPEC: Spec = {
    "count": Key(integer(1), 1, "number of equal load steps"),
    "max_cutbacks": Key(integer(0), 6, "a failed step is halved, down to 1/2**max_cutbacks of "
                        "the nominal step; failing there ends the run"),
    "duration": Key(positive, 1.0, "duration of the whole load path [s] (rate-dependent laws)"),
    "predictor": Key(choice("none", "rigid_rotation", "extrapolate"), "none",
                     "initial guess of a step: the last converged state (none), that state "
                     "turned rigidly by the step's rotation of the rotating clamps (they must "
                     "share centre, axis and angle), or the secant extrapolation of the last "
                     "two converged states (extrapolate)"),
}

SOLVER_SPEC: Spec = {
    "tangent": Key(choice("ufl", "thesis", "symmetric"), "ufl",
                   "ufl: ufl.derivative of the residual; thesis: the hand-derived tangents; "
                   "symmetric: eq. C.20 without the density-change term of C.26 (inconsistent "
                   "when the density change is neglected: appendix C.4's slow case)"),
    "line_search": Key(choice("basic", "bt", "l2", "cp"), "basic", "SNES line search"),
    "eps_u": Key(non_negative, 1e-9, "unbalance norm tolerance, eq. 2.48"),
    "eps_d": Key(non_negative, 1e-9, "displacement norm tolerance, eq. 2.48"),
    "max_it": Key(integer(1), 25, "Newton iterations per step"),
    "load_stiffness": Key(boolean, True, "include the linearisation of follower loads "
                          "(eq. G.5-G.11); false: the material tangent only (table G.1)"),
    "roundoff_stop": Key(boolean, True, "accept a step whose increments stagnate at round-off "
                         "(eps_d < 1e-13 and no longer decreasing)"),
    "linear_solver": Key(choice("mumps", "superlu_dist", "petsc"), "mumps", "LU package"),
    "petsc_options": Key(petsc_options, {}, "extra PETSc options, e.g. { ksp_type = 'gmres' }"),
}

PROBE_SPEC: Spec = {
    "name": Key(string, REQUIRED, "key in the JSON summary"),
    "type": Key(choice("displacement", "reaction", "field_max", "field_min", "frame_force",
                       "pressure", "volume"),
                REQUIRED, "displacement (at, component), reaction (tag|where, component), "
                "field_max/field_min (field), frame_force (the crosshead force of the "
                "picture_frame bc, by virtual work), pressure (of the first pressure load "
                "[MPa]), volume (enclosed by a membrane [mm³])"),
    "at": Key(vector(), None, "displacement probe: the node nearest to this point"),
    "component": Key(choice(*COMPONENTS), None, "displacement/reaction component"),
    "tag": Key(tag, None, "reaction probe: physical tag"),
    "where": Key(predicate, None, "reaction probe: coordinate predicate"),
    "field": Key(string, None, "field_max/min: output field name, e.g. fibre_strain_1, "
                 "fibre_stress_2, shear_angle, thickness"),
}

DYNAMICS_SPEC: Spec = {
    "density": Key(positive, REQUIRED, "mass density [kg/m^3]; time t = load factor x "
                   "steps.duration, integrated by backward Euler (fibre_dolfinx.dynamics)"),
}

OUTPUT_SPEC: Spec = {
    "fields": Key(boolean, True, "write XDMF/VTK fields for ParaView"),
    "plots": Key(boolean, True, "write PNG plots"),
    "every": Key(integer(1), 1, "write fields every k-th converged step (and the last)"),
}

SCENE_SPEC: Spec = {
    "title": Key(string, "untitled scene", "short title"),
    "description": Key(string, "", "what the scene shows"),
    "mesh": Key(lambda p, v: validate_table(p, v, MESH_SPEC), REQUIRED, "the blank"),
    "kinematics": Key(lambda p, v: validate_table(p, v, KINEMATICS_SPEC), REQUIRED, ""),
    "element": Key(lambda p, v: validate_table(p, v, ELEMENT_SPEC),
                   {k: e.default for k, e in ELEMENT_SPEC.items()}, ""),
    "material": Key(lambda p, v: v, REQUIRED, "array of material fractions [[material]]"),
    "bc": Key(lambda p, v: v, [], "array of boundary conditions [[bc]]"),
    "load": Key(lambda p, v: v, [], "array of loads [[load]]"),
    "steps": Key(lambda p, v: validate_table(p, v, STEPS_SPEC),
                 {k: e.default for k, e in STEPS_SPEC.items()}, ""),
    "solver": Key(lambda p, v: validate_table(p, v, SOLVER_SPEC),
                  {k: e.default for k, e in SOLVER_SPEC.items()}, ""),
    "probe": Key(lambda p, v: v, [], "array of probes [[probe]]"),
    "dynamics": Key(lambda p, v: validate_table(p, v, DYNAMICS_SPEC), None,
                    "inertia (optional): [dynamics] density = ..."),
    "output": Key(lambda p, v: validate_table(p, v, OUTPUT_SPEC),
                  {k: e.default for k, e in OUTPUT_SPEC.items()}, ""),
}


def _array_of_tables(path: str, value: Any) -> list[dict]:
    if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
        raise SceneError(path, value, f"must be an array of tables ([[{path}]])")
    return value


# -- the scene -------------------------------------------------------------------------------------

def read_toml(path: Path) -> dict:
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise SceneError("scene", str(path), "file not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise SceneError("scene", str(path), f"TOML syntax error: {exc}") from None


def apply_overrides(raw: dict, overrides: list[str]) -> dict:
    """`--set a.b.c=value` overrides; value is parsed as TOML (strings may be bare)."""
    raw = copy.deepcopy(raw)
    for item in overrides:
        key, sep, text = item.partition("=")
        if not sep or not key:
            raise SceneError("--set", item, "expected KEY.PATH=VALUE")
        try:
            value = tomllib.loads(f"v = {text}")["v"]
        except tomllib.TOMLDecodeError:
            value = text
        node = raw
        parts = key.split(".")
        for part in parts[:-1]:
            if isinstance(node, list):
                try:
                    node = node[int(part)]
                except (ValueError, IndexError):
                    raise SceneError("--set", item, f"no array entry '{part}'") from None
            else:
                node = node.setdefault(part, {})
        if isinstance(node, list):
            raise SceneError("--set", item, "cannot replace a whole array entry")
        node[parts[-1]] = value
    return raw


def validate_scene(raw: dict, base_dir: Path) -> dict:
    """Structure and values of a whole scene; law and geometry parameters are checked by
    their owners (called from here so that every error surfaces before meshing and JIT)."""
    from . import loads, materials, probes
    from .elements import element_technology
    from .mesh import validate_mesh_source

    scene = validate_table("", raw, SCENE_SPEC)
    scene["base_dir"] = str(base_dir)
    kind = scene["kinematics"]["kind"]
    dim = 2 if kind in ("plane_stress", "plane_strain") else 3
    scene["dim"] = dim
    validate_mesh_source(scene, base_dir)

    fractions = _array_of_tables("material", scene["material"])
    if not fractions:
        raise SceneError("material", [], "at least one material fraction is required")
    scene["material"] = [materials.validate_fraction(f"material[{i}]", table, scene)
                         for i, table in enumerate(fractions)]
    total = sum(f["volume_fraction"] for f in scene["material"])
    if abs(total - 1.0) > 1e-9:
        raise SceneError("material[*].volume_fraction",
                         [f["volume_fraction"] for f in scene["material"]],
                         f"volume fractions sum to {total:.12g}, not to one")

    scene["element"]["technology"] = element_technology(scene)
    scene["bc"] = [loads.validate_bc(f"bc[{i}]", t, dim)
                   for i, t in enumerate(_array_of_tables("bc", scene["bc"]))]
    loads.validate_predictor(scene)
    scene["load"] = [loads.validate_load(f"load[{i}]", t, kind, dim)
                     for i, t in enumerate(_array_of_tables("load", scene["load"]))]
    loads.validate_constraints(scene)
    scene["probe"] = [probes.validate_probe(f"probe[{i}]", t, scene)
                      for i, t in enumerate(_array_of_tables("probe", scene["probe"]))]
    names = [p["name"] for p in scene["probe"]]
    if len(set(names)) != len(names):
        raise SceneError("probe[*].name", names, "probe names must be unique")
    return scene


def load_scene(path: str | Path | None = None, overrides: list[str] | None = None,
               raw: dict | None = None) -> dict:
    """Read and validate a scene file (or a raw dict); None means the built-in default."""
    if raw is None:
        path = Path(path) if path is not None else DEFAULT_SCENE
        raw = read_toml(path)
        base_dir = path.resolve().parent
    else:
        base_dir = Path(path).resolve().parent if path is not None else Path.cwd()
    raw = apply_overrides(raw, overrides or [])
    return validate_scene(raw, base_dir)


def describe_schema() -> str:
    """The scene format with defaults, as printed by `fibre_dolfinx schema`."""
    from .elements import TECHNOLOGIES
    from .materials import LAWS

    lines = []

    def table(name: str, spec: Spec) -> None:
        lines.append(f"[{name}]")
        for key, entry in spec.items():
            default = "required" if entry.default is REQUIRED else f"default {entry.default!r}"
            lines.append(f"  {key:18s} {default:28s} {entry.doc}")
        lines.append("")

    for name, spec in [("mesh", MESH_SPEC), ("kinematics", KINEMATICS_SPEC),
                       ("element", ELEMENT_SPEC), ("[material] (common)", MATERIAL_SPEC_COMMON)]:
        table(name, spec)
    from .mesh import MESH_DIR, load_builder

    for file in sorted(MESH_DIR.glob("[!_]*.py")):
        table(f"mesh.params, geometry = \"{file.stem}\"",
              load_builder("mesh.geometry", file.stem).PARAMS)
    for law, cls in LAWS.items():
        table(f"[material] law = \"{law}\"", cls.PARAMS)
    specs = [("[bc]", BC_SPEC), ("bc.rotation", ROTATION_SPEC), ("bc.picture_frame", FRAME_SPEC)]
    specs += [(f'[load] type = "{name}"', spec) for name, spec in LOAD_SPECS.items()]
    specs += [("steps", STEPS_SPEC), ("solver", SOLVER_SPEC), ("[probe]", PROBE_SPEC),
              ("dynamics", DYNAMICS_SPEC), ("output", OUTPUT_SPEC)]
    for name, spec in specs:
        table(name, spec)
    lines.append("element types: " + ", ".join(TECHNOLOGIES))
    return "\n".join(lines)
