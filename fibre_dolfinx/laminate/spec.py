"""The multi-layer element's scene tables: ``[laminate]``, ``[[ply]]`` (chapter 4), their
validation and the per-ply output field names.

Scene
-----
    ply = [{ angle = 0 },               # [0/90, 45/-45]s of the [[material]] fabric: a
           { angle = 45 },              # top-level key (before the first [table]), or
           { angle = 45 },              # [[ply]] tables (angle, thickness, materials, name)
           { angle = 0 }]
    [element]
    type = "ML_QTR_SRI"                 # ML_QTR, ML_SQTR (+ _SRI, _CMF)
    [laminate]                          # optional: these are the defaults (table 4.2)
    friction = { law = "viscous_film", film = 0.02, eta0 = 7.5e-4, C = 0.833, n = 0.75 }
    remap = false
A ply's `angle` turns every fibre fraction of its materials about the reference normal (z);
`thickness` defaults to kinematics.thickness, `materials` to the scene's [[material]].

Partial plies (``where``): a ply that exists only in part of the sheet (a blank between two
larger diaphragms, demos/diaphragm_forming.py). `where` is a coordinate predicate of the
reference mesh (fibre_dolfinx.expressions): the ply's thickness is h in the cells whose midpoint
satisfies it and `residual_thickness` × h elsewhere (default 1e-6): outside, a ghost ply of
the same laws that carries that fraction of the stress, whose slip unknowns stay regular (its
stiffness and the film to its neighbours hold them). A mesh with cell edges on the predicate's
boundary (meshes/disc.py `inner_radius`) ends the ply on element edges. Every ply's thickness
is a DG0 Function (a full ply: h everywhere), partial or not, so that every ply of every scene
keeps one compiled kernel (a Constant and a Function thickness are two kernels: the glass/PPS
plies of the rubber press and of the diaphragm forming share theirs). Without `remap` the ply
state is total-Lagrangian: a cell's thickness belongs to the material labelled there, wherever
the slip takes it, so the thickness needs no convection; with ``remap = true`` a partial ply's
thickness is convected with the rest of its state (laminate/remap.py): the ply's edge moves
with its material and its volume ∫ h dA is kept.
`friction = "none"` switches the film off (the plies act independently). Supports of a ply's
slip: [[bc]] with `ply = k` (k ≥ 2), `fix` or `displacement` of the slip's components (the
ply held to, or pulled relative to, the top ply; a clamp that holds the whole laminate holds
u and every ply's slip); reaction probes take `ply` too (the force on that ply's slip).
Outputs per ply (suffix _ply<k>): the laws' fields (fibre directions, strains, stresses),
thickness, fibre and shear angle, principal_stress_2 (S2) and principal_stretch_2 (section
4.5); per interface k (plies k, k + 1): slip,
slip_magnitude, interface_traction(_magnitude).
"""

from __future__ import annotations

import copy
import math
import re

from ..core.errors import SceneError
from ..core.expressions import CoordinatePredicate
from ..core.spec import (
    Key,
    Spec,
    array_of_tables,
    boolean,
    described,
    non_negative,
    number,
    positive,
    string,
    validate_table,
    vector,
)
from ..physics import friction
from ..physics.materials import LAWS, Setting, check_fractions, validate_fraction
from ..physics.materials import field_names as law_field_names


def _friction_table(path: str, value):
    if value == "none":
        return "none"
    if not isinstance(value, dict):
        raise SceneError(path, value, 'must be a friction table or "none"')
    return value


# the largest remap_courant: the re-map refuses slips beyond COURANT_LIMIT = 0.95 and keeps the
# increments below COURANT_MARGIN = 0.9 of it (laminate/remap.py): 0.855, less a margin
REMAP_COURANT_MAX = 0.85


@described({"type": "number", "minimum": 0, "maximum": REMAP_COURANT_MAX})
def _remap_courant(path: str, value) -> float:
    value = non_negative(path, value)
    if value > REMAP_COURANT_MAX:
        raise SceneError(path, value, f"must lie in [0, {REMAP_COURANT_MAX}] (the re-map's "
                         "Courant limit is 0.95)")
    return value


LAMINATE_SPEC: Spec = {
    "friction": Key(_friction_table, {"law": "viscous_film"}, "inter-ply friction (eq. 4.3-4.6):"
                    " a law of fibre_dolfinx.friction (viscous_film: table 4.2 by default; "
                    'coulomb), or "none": the plies act independently'),
    "pressure": Key(non_negative, 0.0, "interface normal pressure p [MPa] for coulomb friction "
                    "(the membrane carries none through its thickness)"),
    "remap": Key(boolean, False, "re-map the plies onto the mesh after converged steps (every "
                 "one, or see remap_courant) and convect their state (section 4.2.2)"),
    "remap_courant": Key(_remap_courant, 0.0, "with remap: re-map only once the slips since "
                         "the last re-map reach this Courant number (0: after every converged "
                         f"step, as section 4.2.2; at most {REMAP_COURANT_MAX}, below the "
                         "convection's limit 0.95 with a tenth to spare)"),
    "reference_direction": Key(vector(length=(3,), nonzero=True), [1.0, 0.0, 0.0],
                               "E1: the first axis of the slip frames, projected on the sheet"),
    "stacked": Key(boolean, False, "the reference the element is measured against: every ply "
                   "a membrane of its own (3D displacement, the top ply's element), held to "
                   "its neighbours by a normal penalty (stacked plies with penalty contact)"),
    "contact_penalty": Key(positive, 1e3, "stacked: the normal penalty κ as a factor of the "
                           "membrane stiffness E h / h_e² (the contact rule's scale)"),
}

PLY_SPEC: Spec = {
    "angle": Key(number, 0.0, "lay-up angle θ [deg]: every fibre fraction of the ply turned by "
                 "θ about z (a 0/90 fabric at 45: 45/-45)"),
    "thickness": Key(positive, None, "ply thickness h [mm] (default: kinematics.thickness)"),
    "materials": Key(array_of_tables, None, "the ply's fractions, as [[material]] (default: "
                     "the scene's [[material]])"),
    "name": Key(string, None, "label in outputs"),
    "where": Key(string, None, "coordinate predicate of the reference mesh: the ply exists in "
                 "the cells whose midpoint satisfies it (a partial ply: a blank between larger "
                 "diaphragms); elsewhere its thickness is residual_thickness x h"),
    "residual_thickness": Key(positive, 1e-6, "a partial ply's thickness factor outside "
                              "`where` (a ghost ply carrying that fraction of its stress)"),
}


# -- scene validation ------------------------------------------------------------------------

def _turned(path: str, fraction: dict, angle: float) -> dict:
    """A fraction's table with its fibre direction turned by `angle` [deg] about z (keys left
    at None by an earlier validation dropped, so that the table validates again)."""
    out = {key: copy.deepcopy(value) for key, value in fraction.items() if value is not None}
    if angle == 0.0:
        return out
    if out.get("helix") is not None:
        raise SceneError(f"{path}.angle", angle, "a helix fibre cannot be turned by a lay-up "
                         "angle")
    if out.get("angle") is not None:
        out["angle"] = float(out["angle"]) + angle
    elif out.get("direction") is not None:
        d = list(out["direction"]) + [0.0] * (3 - len(out["direction"]))
        c, s = math.cos(math.radians(angle)), math.sin(math.radians(angle))
        out["direction"] = [c * d[0] - s * d[1], s * d[0] + c * d[1], d[2]]
    return out


def validate_laminate(scene: dict) -> None:
    """[laminate] and [[ply]] against the element, the kinematics and the supports; fills
    scene["ply"] with every ply's validated fractions (turned) and thickness."""
    name = scene["element"]["type"]
    from_element = name.startswith("ML_")
    plies, table = scene.get("ply") or [], scene.get("laminate")
    if not from_element:
        if plies or table is not None:
            raise SceneError("element.type", name, "[[ply]] and [laminate] need a multi-layer "
                             "element (ML_QTR, ML_SQTR, ...)")
        if any(bc.get("ply") is not None for bc in scene["bc"]):
            raise SceneError("bc[*].ply", [bc.get("ply") for bc in scene["bc"]],
                             "ply supports need a multi-layer element")
        return
    if scene["kinematics"]["kind"] != "membrane":
        raise SceneError("kinematics.kind", scene["kinematics"]["kind"], f"{name} is a "
                         "membrane element (kind = \"membrane\")")
    if scene["solver"]["tangent"] != "ufl":
        raise SceneError("solver.tangent", scene["solver"]["tangent"], f"{name} takes its "
                         "Jacobian from UFL (tangent = \"ufl\")")
    if scene["element"].get("quadrature_points") is not None:
        raise SceneError("element.quadrature_points", "custom", f"{name} uses the rules of "
                         "fig. 4.4")
    if table is not None and not isinstance(table, dict):
        raise SceneError("laminate", table, "must be a table")
    laminate = validate_table("laminate", table or {}, LAMINATE_SPEC)
    if laminate["friction"] != "none":
        laminate["friction"] = friction.validate_friction("laminate.friction",
                                                          laminate["friction"])
    scene["laminate"] = laminate
    if laminate["stacked"] and laminate["remap"]:
        raise SceneError("laminate.remap", True, "stacked plies are not re-mapped (each is a "
                         "Lagrangian membrane of its own)")
    if not plies:
        raise SceneError("ply", [], f"{name} needs at least one [[ply]]")
    setting = Setting.of(scene)
    out = []
    for k, raw in enumerate(plies):
        path = f"ply[{k}]"
        ply = validate_table(path, raw, PLY_SPEC)
        fractions = ply["materials"] if ply["materials"] is not None else scene["material"]
        if not fractions:
            raise SceneError(f"{path}.materials", [], "at least one fraction is required")
        ply["materials"] = [
            validate_fraction(f"{path}.materials[{i}]", _turned(path, f, ply["angle"]), setting)
            for i, f in enumerate(fractions)]
        check_fractions(f"{path}.materials", ply["materials"])
        total = sum(f["volume_fraction"] for f in ply["materials"])
        if abs(total - 1.0) > 1e-9:
            raise SceneError(f"{path}.materials[*].volume_fraction",
                             [f["volume_fraction"] for f in ply["materials"]],
                             f"volume fractions sum to {total:.12g}, not to one")
        if scene["element"]["type"].endswith("_CMF"):
            for i, f in enumerate(ply["materials"]):
                law = LAWS[f["law"]]
                if law.kind == "fibre" and f["volume_fraction"] > 0 and not law.assumed_strain:
                    raise SceneError(f"{path}.materials[{i}].law", f["law"], f"{name} needs "
                                     "fibre laws that take an assumed fibre strain")
        if ply["thickness"] is None:
            ply["thickness"] = scene["kinematics"]["thickness"]
        if ply["where"] is not None:
            CoordinatePredicate(ply["where"], f"{path}.where")      # its syntax, now
        if ply["residual_thickness"] > 1.0:
            raise SceneError(f"{path}.residual_thickness", ply["residual_thickness"],
                             "must be at most 1 (a fraction of the ply's thickness)")
        out.append(ply)
    scene["ply"] = out
    for i, bc in enumerate(scene["bc"]):
        for k in bc.get("ply") or []:          # validated: a list of plies k >= 2
            if not 2 <= k <= len(out):
                raise SceneError(f"bc[{i}].ply", k, f"a ply support acts on the slip of ply "
                                 f"2...{len(out)} (ply 1, the top ply, is the displacement "
                                 "itself)")


PLY_SUFFIX = re.compile(r"_ply(\d+)$")   # a ply's (or interface's) field: name_ply<k>


def field_names(scene: dict) -> list[str]:
    """The scalar output fields of a laminate (valid for field_max/field_min probes)."""
    names = []
    plies = scene.get("ply") or []
    for k, ply in enumerate(plies, start=1):
        families = sum(1 for f in ply["materials"] if _is_fibre(f))
        names += [f"{n}_ply{k}" for n in law_field_names(ply["materials"])]
        names += [f"thickness_ply{k}", f"principal_stress_2_ply{k}",
                  f"principal_stretch_2_ply{k}"]
        if families >= 2:
            names += [f"fibre_angle_ply{k}", f"shear_angle_ply{k}"]
        if k < len(plies):
            names += [f"slip_magnitude_ply{k}", f"interface_traction_magnitude_ply{k}"]
    return names


def _is_fibre(fraction: dict) -> bool:
    return LAWS[fraction["law"]].kind == "fibre"
