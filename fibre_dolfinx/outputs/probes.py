"""Probes: named scalars recorded at every Newton iteration and every step."""

from __future__ import annotations

import numpy as np
from mpi4py import MPI

from ..core import _compat
from ..core.errors import SceneError
from ..core.expressions import CoordinatePredicate
from ..core.spec import (
    COMPONENTS,
    REQUIRED,
    Key,
    Spec,
    choice,
    integer,
    matrix,
    positive,
    predicate,
    string,
    tag,
    validate_table,
    vector,
)
from ..laminate.spec import field_names as ply_field_names
from ..mesh.locations import locate_dofs, nearest_node, node_marker
from ..physics import materials, shear_tests
from ..physics.kinematics import VARYING_THICKNESS
from .contour import Contour
from .formed_probes import FORMED_KEYS, FORMED_KINDS, formed_probe, validate_formed_probe
from .profiles import Profile

PROBE_SPEC: Spec = {
    "name": Key(string, REQUIRED, "key in the JSON summary"),
    "type": Key(choice("displacement", "reaction", "field_max", "field_min", "field_median",
                       "frame_force",
                       "pressure", "volume", "tool_force", "penetration", "profile",
                       "inertia_force", "damping_force", "kinetic_energy",
                       "frame_shear_force", "bias_shear_angle", "bias_shear_force",
                       "inertia_share", "contour", "remap_courant", *FORMED_KINDS),
                REQUIRED, "displacement (at, component), reaction (tag|where, component), "
                "field_max/field_min/field_median (field; the median over the cells' "
                "quadrature points), frame_force (the crosshead force of the "
                "picture_frame bc, by virtual work), pressure (of the first pressure load "
                "[MPa]), volume (enclosed by a membrane [mm³]), tool_force (tool, component: "
                "the force of the sheet on the tool [N]; component \"stroke\": against the "
                "stroke direction, e.g. the punch force), penetration (tool: the largest "
                "penetration of the sheet's contact face into it [mm]), inertia_force "
                "(component: the resultant ∫ρa dV0 of the d'Alembert forces [N]), damping_force "
                "(component: the resultant ∫ρcv dV0 of [dynamics] damping [N]), profile "
                "(field along points: a line probe, per converged step, in the JSON's "
                "steps[k].profiles), kinetic_energy (1/2 int rho v.v dV0 [N mm = mJ], needs "
                "[dynamics]), frame_shear_force (the picture frame's normalised shear force "
                "F_sh [N/mm], Cao et al. 2008 eq. 3, 10), bias_shear_angle (specimen, tag|where, "
                "component: the zone-C shear angle of the pin-jointed net at the clamp's mean "
                "displacement [deg], eq. 13), bias_shear_force (the same, and the energy-"
                "normalised F_sh [N/mm] of eq. 18 from the clamp's reaction, reduced step by "
                "step), formed_point (current, field: the nearest point of the formed "
                "sheet, its distance, reference position and field value) and section "
                "(plane_point, plane_normal, field: the formed part cut by a plane), both per "
                "converged step in steps[k].profiles, inertia_share (tool: |d'Alembert + damping "
                "force| along the tool's stroke over the tool's force along it [-]: how far "
                "from quasi-static a run is), contour (tag: the edge's deformed outline per ply "
                "and its deviation from circles about the axis, outputs/contour.py), "
                "remap_courant (with laminate.remap: the largest Courant number the re-map of "
                "the plies' slips would have at this state [-]; a step above 0.95 is cut "
                "back)"),
    "at": Key(vector(), None, "displacement probe: the node nearest to this point"),
    "component": Key(choice(*COMPONENTS, "stroke"), None, "displacement/reaction/tool_force "
                     "component"),
    "tool": Key(string, None, "tool_force/penetration: the tool's name"),
    "points": Key(matrix, None, "profile: the polyline's vertices in the reference blank "
                  "[[x, y(, z)], ...] [mm]"),
    "samples": Key(integer(2), 50, "profile, section: points sampled evenly along the "
                   "polyline"),
    "tag": Key(tag, None, "reaction probe: physical tag"),
    "where": Key(predicate, None, "reaction probe: coordinate predicate (its nodes); "
                 "field_max/min: only the cells whose reference midpoint satisfies it (a "
                 "partial ply's fields: of those, the cells that hold the ply, not its ghost)"),
    "field": Key(string, None, "field_max/min, profile, formed_point, section: output field "
                 "name, e.g. fibre_strain_1, fibre_stress_2, shear_angle, thickness"),
    "ply": Key(integer(2), None, "reaction probe of a multi-layer element: the force that holds "
               "ply k's slip there (k >= 2; default: the top ply's displacement)"),
    "specimen": Key(vector(length=(2,)), None, "bias_shear_*: the specimen's width W and "
                    "height H [mm] (H >= 2W, yarns at ±45° to the pull)"),
    "fabric_side": Key(positive, None, "frame_shear_force: the fabric's side [mm] if it does "
                       "not fill the frame (eq. 10; default the frame's side)"),
    "reference_radius": Key(positive, None, "contour: the radius [mm] of a given circle about "
                            "the axis to measure the contour against (e.g. the one fitted on "
                            "another lay-up's contour)"),
}
PROBE_SPEC.update(FORMED_KEYS)         # formed_point, section (outputs/formed_probes.py)


UNITS = {"displacement": "mm", "reaction": "N", "frame_force": "N", "pressure": "MPa",
         "volume": "mm³", "tool_force": "N", "penetration": "mm", "inertia_force": "N",
         "damping_force": "N", "kinetic_energy": "mJ", "frame_shear_force": "N/mm",
         "bias_shear_angle": "deg", "bias_shear_force": "N/mm", "inertia_share": "-",
         "contour": "mm", "remap_courant": "-"}
# a field probe's unit by the field's name (per-ply and per-family names share the stem)
FIELD_UNITS = (("kinematic_shear_angle", "deg"), ("shear_angle", "deg"),
               ("fibre_angle", "deg"), ("fibre_stress", "MPa"), ("principal_stress", "MPa"),
               ("thickness", "mm"), ("fibre_strain", "-"), ("fibre_stretch", "-"),
               ("principal_stretch", "-"), ("locking_ratio", "-"))


def probe_unit(spec: dict) -> str:
    """The unit of a validated probe's value ("" where it has none to tell)."""
    kind = spec["type"]
    if kind == "tool_force" and spec.get("component") == "stroke":
        return "N"                                # the force along the stroke
    if kind.startswith("field_"):
        field = spec.get("field") or ""
        return next((unit for stem, unit in FIELD_UNITS if field.startswith(stem)), "")
    return UNITS.get(kind, "")


def scalar_field_names(scene: dict) -> list[str]:
    """Scalar output fields the scene's fractions provide (valid for field_max/field_min)."""
    if scene.get("ply"):                       # a multi-layer element: per-ply fields
        return ply_field_names(scene)
    names = ["thickness"] if scene["kinematics"]["kind"] in VARYING_THICKNESS else []
    names += materials.field_names(scene["material"])
    if sum(1 for f in scene["material"] if materials.LAWS[f["law"]].kind == "fibre") >= 2:
        names += ["fibre_angle", "shear_angle", "locking_ratio"]
    if scene["kinematics"]["kind"] != "solid":
        names += ["principal_stress_2", "principal_stretch_2"]
    if scene.get("kinematic_drape") is not None:
        names.append("kinematic_shear_angle")
    return names


def validate_probe(path: str, table: dict, scene: dict) -> dict:
    probe = validate_table(path, table, PROBE_SPEC)
    kind, dim = probe["type"], scene["dim"]

    def need(*keys):
        for key in keys:
            if probe[key] is None:
                raise SceneError(f"{path}.{key}", None, f"required for a {kind} probe")

    if kind in FORMED_KINDS:
        validate_formed_probe(path, probe, scene, scalar_field_names(scene))
    elif kind in ("frame_force", "frame_shear_force"):
        if not any(bc["picture_frame"] is not None for bc in scene["bc"]):
            raise SceneError(f"{path}.type", kind, "needs a [[bc]] with picture_frame")
    elif kind in ("bias_shear_angle", "bias_shear_force"):
        validate_bias_probe(path, probe, table)
    elif kind == "pressure":
        if not any(load.get("type") == "pressure" for load in scene["load"]):
            raise SceneError(f"{path}.type", kind, "the scene has no pressure load")
    elif kind == "kinetic_energy":
        if scene["dynamics"] is None:
            raise SceneError(f"{path}.type", kind, "the scene has no [dynamics]")
    elif kind == "volume":
        if scene["kinematics"]["kind"] != "membrane":
            raise SceneError(f"{path}.type", kind, "an enclosed volume needs a membrane")
    elif kind == "inertia_force":
        need("component")
        if scene["dynamics"] is None:
            raise SceneError(f"{path}.type", kind, "needs [dynamics]")
    elif kind == "damping_force":
        need("component")
        if scene["dynamics"] is None or not scene["dynamics"]["damping"] > 0.0:
            raise SceneError(f"{path}.type", kind, "needs [dynamics] damping > 0")
    elif kind in ("tool_force", "penetration", "inertia_share"):
        need("tool", *(["component"] if kind == "tool_force" else []))
        if kind == "inertia_share" and scene["dynamics"] is None:
            raise SceneError(f"{path}.type", kind, "needs [dynamics]")
        if probe["tool"] not in [t.get("name") for t in scene["tool"]]:
            raise SceneError(f"{path}.tool", probe["tool"], "no [[tool]] of that name")
    elif kind == "remap_courant":
        if not (scene.get("laminate") or {}).get("remap"):
            raise SceneError(f"{path}.type", kind, "needs a multi-layer element with "
                             "laminate.remap = true")
    elif kind == "displacement":
        need("at", "component")
    elif kind == "contour":
        need("tag")
    elif kind == "reaction":
        need("component")
        if probe["ply"] is not None and not 2 <= probe["ply"] <= len(scene.get("ply") or []):
            raise SceneError(f"{path}.ply", probe["ply"], "no such ply with a slip (2, 3, ... "
                             "of a multi-layer element's [[ply]])")
        if (probe["tag"] is None) == (probe["where"] is None):
            raise SceneError(path, table, "a reaction probe needs exactly one of tag, where")
    else:
        need("field", *(["points"] if kind == "profile" else []))
        if kind == "profile":
            points = np.asarray(probe["points"], dtype=float)
            length = float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())
            if len(points) < 2 or not length > 0.0:
                raise SceneError(f"{path}.points", probe["points"], "a profile is a polyline "
                                 "of two or more distinct points [mm]")
        known = scalar_field_names(scene)
        if probe["field"] not in known:
            raise SceneError(f"{path}.field", probe["field"],
                             f"unknown field for this scene (known: {', '.join(known)})")
    if probe["component"] == "stroke" and kind != "tool_force":
        raise SceneError(f"{path}.component", "stroke", "only for tool_force probes")
    if probe["component"] not in (None, "stroke") and COMPONENTS.index(probe["component"]) >= dim:
        raise SceneError(f"{path}.component", probe["component"],
                         f"the kinematics have {dim} components")
    return probe


def validate_bias_probe(path: str, probe: dict, table: dict) -> None:
    """A bias-extension probe: the specimen (H >= 2W) and the moving clamp (tag|where,
    component of the pull)."""
    if probe["specimen"] is None:
        raise SceneError(f"{path}.specimen", None, f"required for a {probe['type']} probe")
    width, height = probe["specimen"]
    if not (width > 0.0 and height >= 2.0 * width):
        raise SceneError(f"{path}.specimen", probe["specimen"], "needs W > 0 and H >= 2W (a "
                         "pure-shear zone C)")
    if probe["component"] is None:
        raise SceneError(f"{path}.component", None, "required: the direction of the pull")
    if (probe["tag"] is None) == (probe["where"] is None):
        raise SceneError(path, table, "a bias probe needs exactly one of tag, where (the "
                         "moving clamp)")


class Probes:
    """Evaluates the scene's probes on the current iterate of a problem."""

    def __init__(self, specs: list[dict], problem):
        self.problem, self.comm = problem, problem.comm
        self.reaction_force = None   # owned nodal forces, internal minus external, of block 0
        self.reactions = None        # those of every block (a laminate's slips: blocks 1, ...)
        V = problem.V
        n_owned = V.dofmap.index_map.size_local * V.dofmap.index_map_bs
        self._evaluators = {}
        # what several probes of one evaluation read at the same state (a tool's force, the
        # inertia force), computed once a pass: key → value, None outside a pass
        self._pass: dict | None = None
        self._on_step: list = []           # stateful probes' updates at each converged step
        self.profiles = {}                 # line probes: arrays per converged step
        self.last_profiles: dict = {}
        formed: dict = {}                  # what the formed_point and section probes share
        for i, spec in enumerate(specs):
            path, kind = f"probe[{i}]", spec["type"]
            if kind == "profile":
                self.profiles[spec["name"]] = Profile(path, spec, problem)
            elif kind in FORMED_KINDS:
                self.profiles[spec["name"]] = formed_probe(path, spec, problem, formed)
            elif kind == "contour":               # scalars per iteration, points per step
                contour = self.profiles[spec["name"]] = Contour(path, spec, problem)
                self._evaluators[spec["name"]] = contour.evaluate
            elif kind == "displacement":
                comp = COMPONENTS.index(spec["component"])
                dofs = _compat.locate_dofs_geometrical(
                    V, comp, node_marker(nearest_node(V, spec["at"])))
                owned = dofs[dofs < n_owned][:1]
                self._evaluators[spec["name"]] = self._displacement(owned)
            elif kind == "frame_force":
                self._evaluators[spec["name"]] = self._frame_force(*problem.supports.frames[0][2:])
            elif kind == "frame_shear_force":
                self._evaluators[spec["name"]] = self._frame_shear_force(spec)
            elif kind in ("bias_shear_angle", "bias_shear_force"):
                comp = COMPONENTS.index(spec["component"])
                dofs = locate_dofs(path, spec, V, problem.mesh_data, comp)
                self._evaluators[spec["name"]] = self._bias(spec, dofs[dofs < n_owned])
            elif kind == "reaction" and spec["ply"] is not None:
                slip = problem.sheet.plies[spec["ply"] - 1].slip
                comp = COMPONENTS.index(spec["component"])
                dofs = locate_dofs(path, spec, slip.function_space, problem.mesh_data, comp)
                self._evaluators[spec["name"]] = self._reaction(
                    dofs[dofs < n_owned], problem.sheet.block(slip))
            elif kind == "reaction":
                comp = COMPONENTS.index(spec["component"])
                dofs = locate_dofs(path, spec, V, problem.mesh_data, comp)
                self._evaluators[spec["name"]] = self._reaction(dofs[dofs < n_owned])
            elif kind == "pressure":
                self._evaluators[spec["name"]] = lambda: self.problem.pressures.pressure
            elif kind == "tool_force":
                self._evaluators[spec["name"]] = self._tool_force(spec["tool"],
                                                                  spec["component"])
            elif kind == "penetration":
                contact = problem.contacts.by_name[spec["tool"]]
                self._evaluators[spec["name"]] = contact.extreme_penetration
            elif kind == "kinetic_energy":     # of the iterate's velocity (dynamics.py)
                self._evaluators[spec["name"]] = problem.inertia.kinetic_energy
            elif kind == "volume":
                self._evaluators[spec["name"]] = self._volume()
            elif kind == "inertia_share":
                self._evaluators[spec["name"]] = self._inertia_share(spec["tool"])
            elif kind == "remap_courant":
                self._evaluators[spec["name"]] = self._remap_courant
            elif kind in ("inertia_force", "damping_force"):
                self._evaluators[spec["name"]] = self._inertia_force(
                    COMPONENTS.index(spec["component"]), kind == "damping_force")
            elif kind == "field_median":
                self._evaluators[spec["name"]] = self._field(spec["field"], None, None,
                                                             spec["where"])
            else:
                reduce = np.max if kind == "field_max" else np.min
                op = MPI.MAX if kind == "field_max" else MPI.MIN
                self._evaluators[spec["name"]] = self._field(spec["field"], reduce, op,
                                                             spec["where"])

    def _displacement(self, owned: np.ndarray):
        def evaluate() -> float:
            value = float(self.problem.u.x.array[owned].sum()) if len(owned) else 0.0
            return self.comm.allreduce(value, op=MPI.SUM)
        return evaluate

    def _reaction(self, owned: np.ndarray, block: int = 0):
        def evaluate() -> float:
            force = self.reaction_force if block == 0 else self.reactions[block]
            return self.comm.allreduce(float(force[owned].sum()), op=MPI.SUM)
        return evaluate

    def _frame_force(self, velocity, owned: np.ndarray):
        """Crosshead force F = Σ_i R_i·∂u_i/∂d (virtual work of the clamping forces) [N]."""
        def evaluate() -> float:
            power = float(np.dot(self.reaction_force[owned], velocity.x.array[owned]))
            return self.comm.allreduce(power, op=MPI.SUM)
        return evaluate

    def _frame_shear_force(self, spec: dict):
        """The picture frame's F_sh = F/(2 cos(π/4 − γ/2)) L/L_fabric² [N/mm] (eq. 3, 10)."""
        frame, _, velocity, owned = self.problem.supports.frames[0]
        force = self._frame_force(velocity, owned)

        def evaluate() -> float:
            gamma = frame.shear_angle(self.problem.load_factor * frame.d_final)
            return float(shear_tests.frame_shear_force(force(), frame.L, gamma,
                                                       spec["fabric_side"]))
        return evaluate

    def _bias(self, spec: dict, owned: np.ndarray):
        """Zone-C shear angle [deg] (eq. 13) at the clamp's mean displacement d, or F_sh [N/mm]
        of eq. 18 from its reaction; the reduction keeps each converged step's F_sh for the
        half-angle of the later ones (a restarted run starts it anew)."""
        reduction = shear_tests.BiasReduction(*spec["specimen"])
        force = self._reaction(owned)
        count = self.comm.allreduce(len(owned), op=MPI.SUM)

        def elongation() -> float:
            total = float(self.problem.u.x.array[owned].sum()) if len(owned) else 0.0
            return self.comm.allreduce(total, op=MPI.SUM) / count

        if spec["type"] == "bias_shear_angle":
            return lambda: float(np.degrees(shear_tests.bias_shear_angle(*spec["specimen"],
                                                                         elongation())))
        self._on_step.append(lambda: reduction.add(elongation(), force()))
        return lambda: reduction.value(elongation(), force())[1]

    def _once(self, key, compute):
        """compute() once per evaluation pass (one state: every rank evaluates the same
        probes in the same order, so a collective compute stays collective): the drape's
        punch force is read by three probes, an assembly each before (a fifth of its
        per-iteration probes)."""
        if self._pass is None:
            return compute()
        if key not in self._pass:
            self._pass[key] = compute()
        return self._pass[key]

    def _force_on_tool(self, contact) -> np.ndarray:
        return self._once(("tool", contact.tool.name), contact.force_on_tool)

    def _tool_force(self, name: str, component: str):
        contact = self.problem.contacts.by_name[name]
        direction = (-contact.tool.motion.direction if component == "stroke"
                     else np.eye(3)[COMPONENTS.index(component)])
        return lambda: float(np.dot(self._force_on_tool(contact), direction))

    def _inertia_force(self, component: int, damping: bool = False):
        """∫ ρ a_c dV0 (or the damping's ∫ ρ c v_c dV0) [N] over the sheet, compiled at the
        first evaluation."""
        compiled = []

        def assemble() -> float:
            if not compiled:
                inertia = self.problem.inertia
                compiled.append(_compat.form(
                    inertia.damping_force(component) if damping
                    else inertia.density * inertia.acceleration[component] * inertia.measure))
            return self.comm.allreduce(_compat.assemble_scalar(compiled[0]), op=MPI.SUM)
        return lambda: self._once(("inertia", component, damping), assemble)

    def _remap_courant(self) -> float:
        """The Courant number the re-map of the plies' slips would have at this state (the
        laminate's re-map refuses a step above COURANT_LIMIT), collective."""
        sheet = self.problem.sheet
        return sheet.remapper.step_courant(sheet.plies[1:])

    def _inertia_share(self, name: str):
        """|(∫ρa + ∫ρcv)·d| / |F·d| with d the tool's stroke direction and F the sheet's force
        on the tool (NaN while the tool carries nothing)."""
        contact = self.problem.contacts.by_name[name]
        d = -contact.tool.motion.direction
        dim = self.problem.V.dofmap.index_map_bs
        damping = self.problem.inertia.damping is not None
        parts = [self._inertia_force(c, kind) for c in range(dim)
                 for kind in ((False, True) if damping else (False,))]

        def evaluate() -> float:
            values = [part() for part in parts]
            dynamic = np.zeros(3)
            dynamic[:dim] = np.add.reduceat(values, np.arange(0, len(values), len(values) // dim))
            force = float(np.dot(self._force_on_tool(contact), d))
            return abs(float(np.dot(dynamic, d))) / abs(force) if force != 0.0 else float("nan")
        return evaluate

    def _volume(self):
        """The enclosed volume (compiled at the first evaluation, after all checks)."""
        compiled = []

        def evaluate() -> float:
            if not compiled:
                compiled.append(_compat.form(self.problem.pressures.enclosed_volume(
                    self.problem.u)))
            return self.comm.allreduce(_compat.assemble_scalar(compiled[0]), op=MPI.SUM)
        return evaluate

    def _field(self, name: str, reduce, op, where: str | None = None):
        """Extreme value (reduce: np.max, np.min; None: the median) over the quadrature points
        of the field's fraction (with `where`: of the cells whose reference midpoint satisfies
        it), in the cells that hold the field's material now (Sheet.present_cells: a re-mapped
        partial ply's edge moves over the mesh); compiled at the first evaluation, so that
        probe locations are all checked before any JIT."""
        chosen = np.arange(self.problem.num_owned_cells, dtype=np.int32)
        if where is not None:
            middle = _compat.cell_midpoints(self.problem.mesh)[chosen]
            chosen = chosen[CoordinatePredicate(where, "probe.where")(middle.T)]
        empty = -np.inf if op == MPI.MAX else np.inf
        compiled = []

        def evaluate() -> float:
            cells = self.problem.sheet.present_cells(name, chosen)
            if not compiled:
                compiled.append(self.problem.field_expression(name))
            if reduce is None:                   # the median: every rank's values gathered
                values = compiled[0].eval(cells).ravel() if len(cells) else np.zeros(0)
                values = np.concatenate(self.comm.allgather(values[~np.isnan(values)]))
                return float(np.median(values)) if values.size else float("nan")
            values = compiled[0].eval(cells) if len(cells) else np.array([empty])
            # NaN (the kinematic drape where its net does not reach) takes no part
            values = np.where(np.isnan(values), empty, values)
            return self.comm.allreduce(float(reduce(values)), op=op)
        return evaluate

    def evaluate(self) -> dict[str, float]:
        out = {}
        self._pass = {}
        try:
            for name, evaluate in self._evaluators.items():
                value = evaluate()
                out.update(value if isinstance(value, dict) else {name: value})
        finally:
            self._pass = None
        return out

    def at_step(self) -> dict[str, float]:
        """The scalars of a converged step; its profiles are kept in last_profiles."""
        self.last_profiles = {name: p.profile() if isinstance(p, Contour) else p.evaluate()
                              for name, p in self.profiles.items()}
        values = self.evaluate()
        for update in self._on_step:
            update()
        return values

    def __bool__(self) -> bool:
        return bool(self._evaluators) or bool(self.profiles)
