"""Scene files: the TOML that says what to simulate, validated before any JIT compilation.

A scene is read into a plain nested dict with every default filled in. Each part declares the
spec of its own table where it lives (the mesh in :mod:`~fibre_dolfinx.mesh`, supports in
:mod:`~fibre_dolfinx.supports`, loads in :mod:`~fibre_dolfinx.loads`, probes in
:mod:`~fibre_dolfinx.probes`, ...), in the vocabulary of :mod:`~fibre_dolfinx.spec`; law
parameters are checked by the law, geometry parameters by the builder in ``meshes/``, tags
against the mesh (:mod:`~fibre_dolfinx.locations`). This module sits above all of them: it
assembles the scene from their specs and checks what involves two parts at once (an element
against the laws, a predictor against the clamps). Every failure is a :class:`SceneError`
naming the field. ``fibre-dolfinx schema`` prints the format with its defaults.
"""

from __future__ import annotations

import copy
import re
import tomllib
from pathlib import Path

from .core.errors import SceneError
from .core.spec import (
    Key,
    Spec,
    array_of_tables,
    defaults,
    describe,
    nested,
    string,
    table_schema,
    validate_table,
)
from .laminate import spec as laminate_spec
from .mesh import build as mesh
from .outputs import checkpoint, export, probes
from .outputs import fields as output_fields
from .parts import bending as bending_part
from .parts import drape_baseline, dynamics, loads, supports, tools
from .physics import bending, friction, kinematics, materials
from .solving import solver, stepping
from .spaces import elements

SCENE_DIR = Path(__file__).resolve().parent / "scenes"
# the built-in default (`fibre-dolfinx run`, `load_scene(None)`): a short dome forming, the
# project's purpose; the bias extension of table 3.1 stays a named scene (cheap: the tests')
DEFAULT_SCENE = SCENE_DIR / "dome_forming.toml"
BIAS_EXTENSION_SCENE = SCENE_DIR / "bias_extension.toml"

SCENE_SPEC: Spec = {
    "title": Key(string, "untitled scene", "short title"),
    "description": Key(string, "", "what the scene shows"),
    "mesh": Key(nested(mesh.MESH_SPEC), doc="the blank"),
    "kinematics": Key(nested(kinematics.KINEMATICS_SPEC)),
    "element": Key(nested(elements.ELEMENT_SPEC), defaults(elements.ELEMENT_SPEC)),
    "material": Key(array_of_tables, doc="array of material fractions [[material]]"),
    "bc": Key(array_of_tables, [], "array of boundary conditions [[bc]]"),
    "load": Key(array_of_tables, [], "array of loads [[load]]"),
    "steps": Key(nested(stepping.STEPS_SPEC), defaults(stepping.STEPS_SPEC)),
    "solver": Key(nested(solver.SOLVER_SPEC), defaults(solver.SOLVER_SPEC)),
    "tool": Key(array_of_tables, [], "array of rigid tools [[tool]] (contact, friction)"),
    "ply": Key(array_of_tables, [], "the plies of a multi-layer element [[ply]], top first "
               "(fibre_dolfinx.laminate)"),
    "laminate": Key(lambda path, value: value, None, "multi-layer element: inter-ply friction, "
                    "re-map (fibre_dolfinx.laminate)"),
    "kinematic_drape": Key(nested(drape_baseline.KINEMATIC_SPEC), None, "the pin-jointed net "
                           "of a tool's surface beside the FE (optional)"),
    "probe": Key(array_of_tables, [], "array of probes [[probe]]"),
    "bending": Key(bending.validate_bending, None, "the plies' bending stiffness (optional): "
                   "[bending] rigidity = D [N·mm] (docs/bending.md)"),
    "dynamics": Key(dynamics.validate_dynamics, None,
                    "inertia (optional): [dynamics] density = ..., scheme = ..."),
    "output": Key(nested(output_fields.OUTPUT_SPEC), defaults(output_fields.OUTPUT_SPEC)),
    "checkpoint": Key(nested(checkpoint.CHECKPOINT_SPEC), defaults(checkpoint.CHECKPOINT_SPEC),
                      "restart state: [checkpoint] every = k (fibre-dolfinx run --restart)"),
}


# -- reading -------------------------------------------------------------------------------------

def read_toml(path: Path) -> dict:
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise SceneError("scene", str(path), "file not found") from None
    except IsADirectoryError:
        raise SceneError("scene", str(path), "is a directory, not a scene file") from None
    except UnicodeDecodeError as exc:       # TOML is UTF-8
        raise SceneError("scene", str(path), f"not a UTF-8 text file (byte {exc.start}: "
                         f"{exc.object[exc.start:exc.start + 1]!r})") from None
    except tomllib.TOMLDecodeError as exc:
        raise SceneError("scene", str(path), f"TOML syntax error: {exc}") from None
    except OSError as exc:                   # permissions, a device, ...
        raise SceneError("scene", str(path), f"cannot be read ({exc.strerror})") from None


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
        # `ply[1].angle` (as the errors name fields) is `ply.1.angle`: arrays count from 0
        parts = re.sub(r"\[(\d+)\]", r".\1", key).split(".")
        for depth, part in enumerate(parts[:-1]):
            if isinstance(node, list):
                if not part.isdigit() or int(part) >= len(node):
                    array = ".".join(parts[:depth]) or "?"
                    raise SceneError("--set", item, f"no entry {part} of {array} (it has "
                                     f"{len(node)}: {array}.0 to {array}.{len(node) - 1}); "
                                     "arrays count from 0 here and in the errors' "
                                     f"{array}[0], while [[bc]] ply, probes' ply, the plies' "
                                     "field names and export --plies count plies from 1")
                node = node[int(part)]
            else:
                node = node.setdefault(part, {})
            if not isinstance(node, (dict, list)):
                raise SceneError("--set", item, f"'{part}' is a value ({str(node)[:40]!r}), "
                                 "not a table")
        if isinstance(node, list):
            raise SceneError("--set", item, "cannot replace a whole array entry")
        node[parts[-1]] = value
    return raw


# -- checks that involve two parts ---------------------------------------------------------------

def _check_element_against_laws(scene: dict) -> None:
    """Multi-field elements need fibre laws that take an assumed strain, and UFL's Jacobian."""
    name = scene["element"]["type"]
    technology = elements.TECHNOLOGIES.get(name)
    if technology is None or not technology.assumed_fibre_strain:
        return
    if scene["solver"]["tangent"] != "ufl":
        raise SceneError("solver.tangent", scene["solver"]["tangent"],
                         f"{name} takes its Jacobian from UFL (tangent = \"ufl\")")
    for i, fraction in enumerate(scene["material"]):
        law = materials.LAWS[fraction["law"]]
        if law.kind == "fibre" and fraction["volume_fraction"] > 0 and not law.assumed_strain:
            raise SceneError(f"material[{i}].law", fraction["law"], f"{name} needs fibre laws "
                             "that take an assumed fibre strain (elastic_fibre)")


def _check_predictor(scene: dict) -> None:
    """A rigid-rotation predictor needs rotating clamps that all turn the same way."""
    if scene["steps"]["predictor"] != "rigid_rotation":
        return
    rotations = [bc["rotation"] for bc in scene["bc"] if bc["rotation"] is not None]
    if not rotations:
        raise SceneError("steps.predictor", "rigid_rotation", "the scene has no rotating clamp")
    if any(r != rotations[0] for r in rotations):
        raise SceneError("steps.predictor", "rigid_rotation", "the rotating clamps must share "
                         "angle, center and axis")


def _check_rigid_parts(scene: dict) -> None:
    """Rigid parts are a prolongation of the displacement: one per problem, so not with the
    semi-quadratic element (its own prolongation) nor with volume control (a bordered scalar)."""
    if not any(bc["rigid"] for bc in scene["bc"]):
        return
    name = scene["element"]["type"]
    if name in elements.TECHNOLOGIES and elements.TECHNOLOGIES[name].semi_quadratic:
        raise SceneError("element.type", name, "rigid parts cannot be combined with SQTR")
    if any(load.get("control") == "volume" for load in scene["load"]):
        raise SceneError("load[*].control", "volume", "rigid parts cannot be combined with "
                         "volume control")


def _check_force_control(scene: dict) -> None:
    """A force-controlled tool is the bordered scalar: one per scene, not with volume control
    (the other bordered scalar) nor with a prolongation (SQTR, rigid parts)."""
    controlled = [i for i, t in enumerate(scene["tool"]) if t["force"] is not None]
    if not controlled:
        return
    path = f"tool[{controlled[0]}].force"
    if len(controlled) > 1:
        raise SceneError(f"tool[{controlled[1]}].force", scene["tool"][controlled[1]]["force"],
                         "one force-controlled tool per scene")
    if any(load.get("control") == "volume" for load in scene["load"]):
        raise SceneError(path, scene["tool"][controlled[0]]["force"], "cannot be combined "
                         "with volume control")
    name = scene["element"]["type"]
    if (name in elements.TECHNOLOGIES and elements.TECHNOLOGIES[name].semi_quadratic) or any(
            bc["rigid"] for bc in scene["bc"]):
        raise SceneError(path, scene["tool"][controlled[0]]["force"], "cannot be combined "
                         "with SQTR or rigid parts (a prolongation): use QTR/QUAD/LTR")


# -- the scene -------------------------------------------------------------------------------------

def validate_scene(raw: dict, base_dir: Path) -> dict:
    """Structure and values of a whole scene, every part by its owner's spec, so that every
    error surfaces before meshing and JIT."""
    scene = validate_table("", raw, SCENE_SPEC)
    scene["base_dir"] = str(base_dir)
    kind = scene["kinematics"]["kind"]
    dim = 2 if kind in kinematics.PLANE else 3
    scene["dim"] = dim
    mesh.validate_mesh_source(scene, base_dir)

    if not scene["material"]:
        raise SceneError("material", [], "at least one material fraction is required")
    setting = materials.Setting.of(scene)
    scene["material"] = [materials.validate_fraction(f"material[{i}]", table, setting)
                         for i, table in enumerate(scene["material"])]
    materials.check_fractions("material", scene["material"])
    total = sum(f["volume_fraction"] for f in scene["material"])
    if abs(total - 1.0) > 1e-9:
        raise SceneError("material[*].volume_fraction",
                         [f["volume_fraction"] for f in scene["material"]],
                         f"volume fractions sum to {total:.12g}, not to one")

    scene["element"]["technology"] = elements.element_technology(scene)
    _check_element_against_laws(scene)
    bending_part.check_bending_element(scene)
    scene["bc"] = [supports.validate_bc(f"bc[{i}]", t, dim) for i, t in enumerate(scene["bc"])]
    laminate_spec.validate_laminate(scene)
    bending_part.check_laminate_bending(scene)         # (on the validated plies)
    _check_predictor(scene)
    scene["load"] = [loads.validate_load(f"load[{i}]", t, kind, dim)
                     for i, t in enumerate(scene["load"])]
    _check_rigid_parts(scene)
    scene["tool"] = [tools.validate_tool(f"tool[{i}]", t, base_dir)
                     for i, t in enumerate(scene["tool"])]
    for i, tool in enumerate(scene["tool"]):
        tool["friction"] = friction.validate_friction(f"tool[{i}].friction", tool["friction"])
    names = [t["name"] for t in scene["tool"]]
    if len(set(names)) != len(names):
        raise SceneError("tool[*].name", names, "tool names must be unique")
    drape_baseline.validate_kinematic(scene["kinematic_drape"], scene)
    _check_force_control(scene)
    scene["probe"] = [probes.validate_probe(f"probe[{i}]", t, scene)
                      for i, t in enumerate(scene["probe"])]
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


def scene_json_schema() -> dict:
    """The JSON Schema (draft 2020-12) of a scene file, from the same specs that validate it
    (``fibre-dolfinx schema --json``): TOML editors (e.g. taplo) complete and check scenes
    with it. Tables chosen by a key (a law, a load type, a tool shape, a geometry, a friction
    law) are one variant per choice."""
    def variants(key: str, specs: dict[str, Spec], common: Spec | None = None) -> dict:
        return {"anyOf": [table_schema({**(common or {}), **spec},
                                       {key: {"const": name, "description": f"{key} {name}"}})
                          for name, spec in specs.items()]}

    def array(items: dict) -> dict:
        return {"type": "array", "items": items}

    laws = {law: cls.PARAMS for law, cls in materials.LAWS.items()}
    geometries = mesh.builder_specs()
    extra = {
        "mesh": table_schema(mesh.MESH_SPEC, {
            "geometry": {"enum": list(geometries), "description": "gmsh geometry builder"},
            "params": {"anyOf": [table_schema(spec) for spec in geometries.values()],
                       "description": "the geometry builder's parameters"}}),
        "material": array(variants("law", laws, materials.MATERIAL_SPEC_COMMON)),
        "bc": array(table_schema(supports.BC_SPEC, {
            "rotation": table_schema(supports.ROTATION_SPEC),
            "picture_frame": table_schema(supports.FRAME_SPEC)})),
        "load": array(variants("type", loads.LOAD_SPECS)),
        "tool": array(table_schema(tools.TOOL_SPEC, {
            "params": {"anyOf": [table_schema(spec) for spec in tools.SHAPES.values()],
                       "description": "the tool shape's parameters"},
            "friction": variants("law", friction.FRICTION_SPECS)})),
        "ply": array(table_schema(laminate_spec.PLY_SPEC)),
        "laminate": table_schema(laminate_spec.LAMINATE_SPEC),
        "probe": array(table_schema(probes.PROBE_SPEC)),
        "dynamics": table_schema(dynamics.DYNAMICS_SPEC),
        "bending": table_schema(bending.BENDING_SPEC),
    }
    schema = table_schema(SCENE_SPEC, extra)
    return {"$schema": "https://json-schema.org/draft/2020-12/schema",
            "title": "fibre_dolfinx scene", **schema}


def describe_schema() -> str:
    """The scene format with defaults, as printed by `fibre-dolfinx schema`."""
    lines = []
    tables = [("mesh", mesh.MESH_SPEC), ("kinematics", kinematics.KINEMATICS_SPEC),
              ("element", elements.ELEMENT_SPEC),
              ("[material] (common)", materials.MATERIAL_SPEC_COMMON)]
    tables += [(f"mesh.params, geometry = \"{name}\"", spec)
               for name, spec in mesh.builder_specs().items()]
    tables += [(f"[material] law = \"{law}\"", cls.PARAMS) for law, cls in materials.LAWS.items()]
    tables += [("laminate", laminate_spec.LAMINATE_SPEC), ("[ply]", laminate_spec.PLY_SPEC)]
    tables += [("[bc]", supports.BC_SPEC), ("bc.rotation", supports.ROTATION_SPEC),
               ("bc.picture_frame", supports.FRAME_SPEC)]
    tables += [(f'[load] type = "{name}"', spec) for name, spec in loads.LOAD_SPECS.items()]
    tables += [("[tool]", tools.TOOL_SPEC)]
    tables += [(f'tool.params, shape = "{name}"', spec) for name, spec in tools.SHAPES.items()]
    tables += [(f'tool.friction, law = "{name}"', spec)
               for name, spec in friction.FRICTION_SPECS.items()]
    tables += [("kinematic_drape", drape_baseline.KINEMATIC_SPEC)]
    tables += [("steps", stepping.STEPS_SPEC), ("solver", solver.SOLVER_SPEC),
               ("[probe]", probes.PROBE_SPEC), ("dynamics", dynamics.DYNAMICS_SPEC),
               ("bending", bending.BENDING_SPEC), ("output", output_fields.OUTPUT_SPEC),
               ("checkpoint", checkpoint.CHECKPOINT_SPEC)]
    tables += [("fibre-dolfinx export --materials FILE", export.MATERIALS_SPEC),
               ("its [material.NAME]: a ply's engineering constants",
                export.ENGINEERING_CONSTANTS)]
    for name, spec in tables:
        lines += describe(name, spec)
    lines.append("element types: " + ", ".join(elements.TECHNOLOGIES))
    return "\n".join(lines)
