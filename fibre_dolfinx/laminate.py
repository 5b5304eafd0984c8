"""The multi-layer element (chapter 4, section 4.2): n plies in one element through the
thickness, viscous (or dry) inter-ply friction, per-ply materials and lay-up angles, and the
re-map and convection of the ply state (section 4.2.2).

Representation (what Newton's vector is)
-----------------------------------------
Ply 1 is the top ply. Block 0 of Newton's vector stays its displacement u: vector P2 on the
membrane (3 components), reduced by the in-plane variant of the semi-quadratic prolongation
(ML_QTR: quadratic in-plane, linear out-of-plane, 15 unknowns per triangle, fig. 4.1; ML_SQTR:
the semi-quadratic top ply, 12), so supports, probes, tools and outputs work as for one ply.
Every other ply k = 2..n moves with the top ply plus an in-plane slip,

    u_k = u + s_k,       s_k(node) = α_k T1(node) + β_k T2(node)                    (4.3)

where s_k is a vector P2 Function (the slip as a 3D vector) and (α_k, β_k) its two reduced
unknowns per P2 node in an orthonormal frame (T1, T2) of the top ply's tangent plane at the
node: the thesis' 12 unknowns per triangle and ply. Newton works on (Δα_k, Δβ_k) through the
same `layouts.Prolonged` as the top ply: s_k = s_k,n + Q_k·Δa_k with Q_k the 3x2 frame per node
(:class:`SlipFrames`; Q_kᵀ is its left inverse), so the plies stay parallel without a penalty.
With the semi-quadratic top ply (ML_SQTR) the slips are semi-quadratic too (frames at the
corners, s_mid = ½(s_i + s_j) + α_e n_e: 9 per triangle), so that every ply spans the top
ply's space: bonded equal plies are then exactly one SQTR ply (with full mid-edge slips they
relax into the richer space: measured 21 % softer). The slips are blocks 1..n−1 of Newton's
vector, before any CMF assumed-strain blocks (ply by ply, family by family), so that block k
is ply k + 1 whatever the element technology.

The lead's design took t1 = F·E1/|F·E1|, t2 = n × t1 of the current iterate. Nodal frames of
the converged state replace it, because
  * u_k stays a conforming P2 field: F (hence F·E1) jumps across element edges wherever the
    deformation is not homogeneous, and a slip built on it would tear each ply at every edge
    by α·[t1]; nodal frames are continuous, and on a flat (or locally flat) sheet equal for
    all elements of a node, so the plies are exactly parallel there;
  * the forms need first derivatives only: a frame that depends on grad u puts grad grad u
    into grad u_k, which FFCx 0.5 cannot tabulate on a 3D-embedded mesh (IndexError in
    get_ffcx_table_values, measured), and which would multiply the compile time;
  * the frame follows the deformation step by step: it is rebuilt from the converged
    configuration after every step (like the mid-edge normals of SQTR), each slip projected
    on the new tangent planes; within a step the plies stay parallel to first order (the
    normal component of a slip increment is its size times the step's rotation).
Every ply's kinematics is the membrane kinematics of its own displacement u_k, so each ply is
a regular quadratic membrane (section 4.2: "the separate layers reduce to regular quadratic
plane elements"), with its own fractions and fibre angles.

Forms (eq. 4.1–4.6)
-------------------
  R_k^ℓ   = Σ_i ν_i ∫ σ_k,i : grad_x w_k h_k dA0                     (4.2), w_k = δu + δs_k
  v_k     = ((s_{k+1} − s_k) − (s_{k+1} − s_k)_n)/Δt                 (4.3), backward Euler
  τ_k     = friction law of v_k (viscous film: η(γ̇) v/h, γ̇ = |v|/h, eq. 4.4, 4.5, 4.11;
            or Coulomb at the interface pressure), from :mod:`fibre_dolfinx.friction`
  R_k^IF  = ∫ τ_k · (w_{k+1} − w_k) dA                                (4.6), the top ply's
            current area, on the 7-point rule of fig. 4.4 (degree 5)
with v projected on the top ply's current tangent plane. Materials are integrated as the
element technology says (3 points, SRI: fibres at 1 point, CMF: a DG0 assumed fibre strain per
ply and stiff family). Tangents: ufl.derivative of every part (the thesis gives none for the
friction); tests/test_laminate.py checks all blocks by central differences.

Compile cost. Every ply's displacement u + s_k is a Function of its own (kept equal to it
before every assembly), its fibre directions are Constants and its thickness a DG0 Function
(a coefficient, like the Constants, not a literal: partial plies, below), and the residual
and Jacobian are a `_compat.FormSum` of one part per ply and interface: the four Jacobian
blocks of every ply (u-u, u-s, s-u, s-s) are one kernel, and every ply reuses it. Measured
cold: two plies compile in 18 s, as one; one kernel of the whole laminate took 79 s for two
plies and 187 s for four.

Re-map and convection (section 4.2.2, :class:`Remapper`)
---------------------------------------------------------
Total-Lagrangian: ply k's material labelled X sits at X + u(X) + s_k(X). The labels stay
"parallel" only while the slips are a fraction of an element. With ``remap = true`` every
converged step ends with a re-map (fig. 4.5): the material of ply k now at the top ply's point
X came from the label X − d, d = F⁻¹·s_k (the slip pulled back to the mesh); its state is
convected by d with :class:`fibre_dolfinx.ply_remap.PlyRemap` (second-order, conservative,
local), and its slip set back to zero. The state is the ply's deformation gradient F_k (linear
per cell, at the vertices), every law's history (MaterialLaw.history: the plastic ℓ*), the CMF
assumed strains. The ply then keeps a reference map G = ∂Y/∂X (Y: where the material came
from in its own reference), rebuilt as Ĝ = F̂_k⁻¹·F̂(u) from the convected F_k, so that its
kinematics, F = F(u + s_k)·Ĝ⁻¹ (kinematics.kinematics(..., G=)), carry on from the convected
deformation: fibre directions, strains, stresses and the viscous law's E_n move with the ply.
Prescribed slips are then those of the step, g(λ) − g(λ_n).

Stacked plies (``stacked = true``): the reference the element is measured against. Every ply
k ≥ 2 is a membrane of its own (3D slip, the top ply's element), held to its neighbours by a
normal penalty κ ((s_{k+1} − s_k)·n) (penalty contact of stacked plies on coincident meshes),
with the same friction.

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
the slip takes it, so the thickness needs no convection; ``remap = true`` with a partial ply is
refused (the re-map would have to convect it).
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

import numpy as np
import ufl
from dolfinx import fem
from dolfinx import la as dla
from mpi4py import MPI

from . import _compat, friction, indicators
from .collective import agree
from .curves import amplitude
from .errors import NonConvergence, SceneError
from .expressions import CoordinatePredicate
from .kinematics import Kinematics, kinematics
from .locations import locate_dofs
from .materials import LAWS, Setting, create_laws, validate_fraction
from .materials import field_names as law_field_names
from .ply_remap import PlyRemap
from .semi_quadratic import SemiQuadratic, fixed_unknowns
from .sparse import csr_matrix
from .spec import (
    COMPONENTS,
    Key,
    Spec,
    array_of_tables,
    boolean,
    non_negative,
    number,
    positive,
    string,
    validate_table,
    vector,
)

INTERFACE_DEGREE = 5          # the 7-point rule of fig. 4.4 (basix's degree-5 rule)
RATE_FLOOR = 1e-50            # film shear rate floor [1/s], as friction.RATE_FLOOR


def _friction_table(path: str, value):
    if value == "none":
        return "none"
    if not isinstance(value, dict):
        raise SceneError(path, value, 'must be a friction table or "none"')
    return value


LAMINATE_SPEC: Spec = {
    "friction": Key(_friction_table, {"law": "viscous_film"}, "inter-ply friction (eq. 4.3-4.6):"
                    " a law of fibre_dolfinx.friction (viscous_film: table 4.2 by default; "
                    'coulomb), or "none": the plies act independently'),
    "pressure": Key(non_negative, 0.0, "interface normal pressure p [MPa] for coulomb friction "
                    "(the membrane carries none through its thickness)"),
    "remap": Key(boolean, False, "re-map the plies onto the mesh after every converged step "
                 "and convect their state (section 4.2.2)"),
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
            if laminate["remap"]:
                raise SceneError("laminate.remap", True, f"{path} is a partial ply (where): "
                                 "its thickness is not convected by the re-map")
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


# -- the slip frames: the plies' prolongation ---------------------------------------------------

class SlipFrames:
    """The prolongation of one ply's slip: s = s_n + Q·Δa, two reduced unknowns per P2 node
    along an orthonormal frame (T1, T2) of the top ply's tangent plane there (ML_QTR: the
    ply quadratic in-plane, 12 unknowns per triangle); with the top ply's semi-quadratic
    prolongation `sq` (ML_SQTR), the slip is semi-quadratic too: frames at the corners and
    s_mid = ½ (s_i + s_j) + α_e n_e (9 per triangle), so that bonded equal plies span the same
    space as the top ply (with full mid-edge slips they would not: measured, the plies then
    relax into the richer space and a bonded two-ply laminate is 21 % softer than one ply).

    The nodal normal is the eigenvector of the largest eigenvalue of Σ_c A_c n_c⊗n_c over the
    cells c at the node (A_c their areas, n_c their unit normals in the converged
    configuration): free of the cells' orientations, which dolfinx does not make consistent,
    and equal to the common normal where the sheet is flat. Cells of other ranks enter by a
    reverse scatter, so owner and ghosts agree. T1 is the previous T1 (initially E1, the
    laminate's reference direction) projected on the new tangent plane, T2 = n × T1.
    Q (full ← reduced) has the frame as its 3x2 node blocks; its left inverse L has their
    transposes (and α_e = n_e·(s_mid − ½ (s_i + s_j)))."""

    norm_with_block0 = True      # ε_d of a slip against ||s|| and ||u|| (a slip may stay 0)

    def __init__(self, V: fem.FunctionSpace, slip: fem.Function, u: fem.Function,
                 reference_direction, sq: SemiQuadratic | None = None):
        self.V, self.slip, self.u, self.comm, self.sq = V, slip, u, V.mesh.comm, sq
        imap = V.dofmap.index_map
        self.n_owned, self.n_local = imap.size_local, imap.size_local + imap.num_ghosts
        self.cells = _compat.dofmap_array(V)                      # (cells, 6)
        self.num_owned_cells = V.mesh.topology.index_map(2).size_local
        self.reference = V.tabulate_dof_coordinates()
        self.global_nodes = imap.local_to_global(
            np.arange(self.n_local, dtype=np.int32)).astype(np.int64)
        # frame nodes (2 unknowns) and, semi-quadratic, mid-edge nodes (1: α_e)
        self.framed = np.ones(self.n_local, dtype=bool) if sq is None else sq.corner.copy()
        counts = np.where(self.framed, 2, 1)
        self.local_start = np.concatenate([[0], np.cumsum(counts[: self.n_owned])[:-1]]).astype(
            np.int64)
        self.size = int(counts[: self.n_owned].sum())
        offset = self.comm.exscan(self.size) or 0
        start = dla.vector(imap, 1)
        start.array[: self.n_owned] = offset + self.local_start
        start.scatter_forward()                                   # ghosts: the owner's numbers
        self.start = np.rint(start.array).astype(np.int64)
        self.accumulator = dla.vector(imap, 9)
        e = np.asarray(reference_direction, dtype=float)
        self.T1 = np.tile(e / np.linalg.norm(e), (self.n_local, 1))
        self.normal = np.zeros((self.n_local, 3))
        # per node: the one global component a support fixes there (a symmetry plane), or −1
        self.lock = np.full(self.n_local, -1, dtype=np.int64)
        self.T = self.L = None
        self.update()

    def set_locks(self, constrained: np.ndarray) -> None:
        """Nodes whose support fixes exactly one global component c of the slip (a symmetry
        plane: y on y = 0) get T1 = n × e_c / |n × e_c| from the next update on, whose c-th
        component is exactly 0, so that the support fixes T2's unknown alone. With the nodal
        normal of an unstructured mesh (a little out of the symmetry plane) a frame from E1
        has a small c-component in both T1 and T2, and the support would fix a combination
        of both (semi_quadratic.fixed_unknowns refuses that). The owners' choice wins."""
        owned = constrained.reshape(-1, 3)[: self.n_owned]
        single = owned.sum(axis=1) == 1
        values = dla.vector(self.V.dofmap.index_map, 1)
        values.array[:] = -1.0
        values.array[: self.n_owned] = np.where(single, np.argmax(owned, axis=1), -1)
        values.scatter_forward()
        self.lock = np.rint(values.array).astype(np.int64)

    def nodal_normals(self, x: np.ndarray) -> np.ndarray:
        """(n_local, 3) unit normals at the P2 nodes of the configuration x (n_local, 3)."""
        c = self.cells[: self.num_owned_cells]
        n = np.cross(x[c[:, 1]] - x[c[:, 0]], x[c[:, 2]] - x[c[:, 0]])     # 2 A_c n_c
        length = np.linalg.norm(n, axis=1)
        weighted = np.einsum("ci,cj->cij", n, n) / length[:, None, None]    # 2 A_c n_c⊗n_c
        acc = self.accumulator.array.reshape(-1, 3, 3)
        acc[:] = 0.0
        for node in range(c.shape[1]):
            np.add.at(acc, c[:, node], weighted)
        self.accumulator.scatter_reverse(dla.ScatterMode.add)
        self.accumulator.scatter_forward()
        _, vectors = np.linalg.eigh(acc[: self.n_local])
        return vectors[:, :, 2]                    # eigh sorts ascending: the largest last

    def update(self, u: fem.Function | None = None) -> None:
        """Frames at the configuration X + u (the converged one after a step); the slip
        projected on the new tangent planes; Q and L rebuilt."""
        u = self.u if u is None else u
        n = self._normals_at(u)
        t1 = self.T1 - np.einsum("ij,ij->i", self.T1, n)[:, None] * n
        weak = np.linalg.norm(t1, axis=1) < 0.1        # E1 (nearly) normal to the sheet
        if np.any(weak):
            axis = np.eye(3)[np.argmin(np.abs(n[weak]), axis=1)]
            t1[weak] = axis - np.einsum("ij,ij->i", axis, n[weak])[:, None] * n[weak]
        locked = self.lock >= 0
        if np.any(locked):                             # symmetry planes: see set_locks
            along = np.cross(n[locked], np.eye(3)[self.lock[locked]])
            length = np.linalg.norm(along, axis=1)
            fine = length > 0.1                        # not e_c (nearly) normal to the sheet
            sign = np.where(np.einsum("ij,ij->i", along, t1[locked]) < 0.0, -1.0, 1.0)
            rows = np.flatnonzero(locked)[fine]
            t1[rows] = (sign[:, None] * along)[fine]
        self.T1 = t1 / np.linalg.norm(t1, axis=1)[:, None]
        s = self.slip.x.array.reshape(-1, 3)
        s -= np.einsum("ij,ij->i", s, n)[:, None] * n     # back into the new tangent planes
        self._rebuild(n)

    def _normals_at(self, u: fem.Function) -> np.ndarray:
        """The nodal normals at X + u (kept in `normal`), and whether the frames have left the
        reference configuration (SlipDirichlet: a support that no longer fits them is then a
        failed step, not a bad scene)."""
        self.moved = bool(self.comm.allreduce(bool(np.any(u.x.array)), op=MPI.LOR))
        self.normal[:] = self.nodal_normals(self.reference + u.x.array.reshape(-1, 3))
        return self.normal

    def _rebuild(self, n: np.ndarray) -> None:
        """T2 = n × T1, and Q and L on the frames."""
        self.T2 = np.cross(n, self.T1)
        for M in (self.T, self.L):
            if M is not None:
                M.destroy()
        self.T, self.L = self._prolongation(), self._restriction()

    def get_state(self) -> dict:
        """The frames' first axes T1 of the last converged configuration (checkpoint): each
        update turns the last T1 into the new tangent plane, so T1 is history (and where a
        symmetry support locks it, the lock's choice); the normals follow from u."""
        return {"frame_T1": (self.V, self.T1.ravel())}

    def set_state(self, values: dict) -> None:
        """T1 from a checkpoint; the normals, T2, Q and L at the restored u, as update() left
        them (the slip is already in its tangent planes)."""
        self.T1 = np.asarray(values["frame_T1"], dtype=float).reshape(-1, 3).copy()
        self._rebuild(self._normals_at(self.u))

    def directions(self, blocks: np.ndarray) -> np.ndarray:
        """(m, 3, 2): the frames of these nodes."""
        return np.stack([self.T1[blocks], self.T2[blocks]], axis=2)

    def _owned(self) -> tuple[np.ndarray, np.ndarray]:
        nodes = np.arange(self.n_owned)
        return nodes[self.framed[nodes]], nodes[~self.framed[nodes]]

    def _prolongation(self):
        """Q: rows = owned slip dofs (3 per node), columns = reduced unknowns."""
        framed, mid = self._owned()
        rows, cols, vals = [], [], []

        def frame_entries(row_nodes, frame_nodes, weight):
            D = self.directions(frame_nodes)                          # (m, 3, 2)
            rows.append(np.broadcast_to((3 * row_nodes)[:, None, None]
                                        + np.arange(3)[None, :, None], D.shape).ravel())
            cols.append(np.broadcast_to(self.start[frame_nodes][:, None, None]
                                        + np.arange(2)[None, None, :], D.shape).ravel())
            vals.append(weight * D.ravel())

        frame_entries(framed, framed, 1.0)
        if len(mid):
            i, j = self.sq.ends[mid].T
            frame_entries(mid, i, 0.5)
            frame_entries(mid, j, 0.5)
            rows.append((3 * mid[:, None] + np.arange(3)).ravel())
            cols.append(np.repeat(self.start[mid], 3))
            vals.append(self.sq.normal[mid].ravel())
        return csr_matrix(self.comm, (3 * self.n_owned, self.size), *map(np.concatenate,
                                                                        (rows, cols, vals)))

    def _restriction(self):
        """L: rows = owned reduced unknowns, columns = slip dofs (global); L·Q = I."""
        framed, mid = self._owned()
        g = self.global_nodes
        D = self.directions(framed)
        rows = [np.broadcast_to(self.local_start[framed][:, None, None]
                                + np.arange(2)[None, None, :], D.shape).ravel()]
        cols = [np.broadcast_to(3 * g[framed][:, None, None] + np.arange(3)[None, :, None],
                                D.shape).ravel()]
        vals = [D.ravel()]
        if len(mid):
            i, j = self.sq.ends[mid].T
            n = self.sq.normal[mid]
            for nodes, weight in ((mid, 1.0), (i, -0.5), (j, -0.5)):
                rows.append(np.repeat(self.local_start[mid], 3))
                cols.append((3 * g[nodes][:, None] + np.arange(3)).ravel())
                vals.append(weight * n.ravel())
        return csr_matrix(self.comm, (self.size, 3 * self.n_owned), *map(np.concatenate,
                                                                        (rows, cols, vals)))

    def dirichlet(self, bcs: list) -> SlipDirichlet:
        return SlipDirichlet(self, bcs)


class SlipDirichlet:
    """Supports of a ply's slip (components of s at nodes) on its reduced unknowns, fixed as
    :func:`fibre_dolfinx.semi_quadratic.fixed_unknowns` says: at a frame node both unknowns
    where the in-plane components are prescribed; at a semi-quadratic mid-edge node α_e from
    its motion relative to the mean of its corners."""

    def __init__(self, frames: SlipFrames, bcs: list):
        self.bcs = bcs
        constrained = np.zeros(frames.n_local * 3, dtype=bool)
        for bc in bcs:
            constrained[bc.dof_indices()[0]] = True
        if not np.any(frames.lock >= 0):               # the first call: symmetry planes
            frames.set_locks(constrained)
        owned = constrained.reshape(-1, 3)[: frames.n_owned]
        try:
            self._fix(frames, owned)
            failure = None
        except SceneError as exc:
            failure = exc
        if frames.comm.allreduce(failure is not None, op=MPI.LOR):     # on every rank
            if not frames.moved:       # at the reference: the scene's supports do not fit
                raise failure or SceneError("bc", "another rank's node", "a support fixes "
                                            "only a combination of a node's in-plane unknowns")
            # a deformed frame no longer fits a support (a symmetry node whose normal has
            # turned towards the fixed direction): the step fails and is cut back
            raise NonConvergence(-100, f"SLIP_FRAME_UNFIT ({failure or 'another rank'})", 0)

    def _fix(self, frames: SlipFrames, owned: np.ndarray) -> None:
        """The fixed reduced rows and their weights (fixed_unknowns)."""
        nodes = np.flatnonzero(owned.any(axis=1))
        framed, mid = nodes[frames.framed[nodes]], nodes[~frames.framed[nodes]]
        node, direction, w_framed = fixed_unknowns(
            frames.directions(framed), owned[framed], frames.reference[framed])
        framed = framed[node]
        rows = [frames.local_start[framed] + direction]
        self.framed, self.mid = framed, np.zeros(0, dtype=np.int64)
        self.weights = [w_framed, np.zeros((0, 3))]
        self.ends = np.zeros((0, 2), dtype=np.int64)
        if len(mid):
            node, direction, w_mid = fixed_unknowns(
                frames.sq.normal[mid][:, :, None], owned[mid], frames.reference[mid])
            self.mid, self.weights[1] = mid[node], w_mid
            self.ends = frames.sq.ends[self.mid]
            rows.append(frames.local_start[self.mid])
        self.rows = np.concatenate(rows).astype(np.int32)

    def targets(self, s_local: np.ndarray, base_local: np.ndarray) -> np.ndarray:
        target = s_local.copy()
        _compat.set_bc(target, self.bcs)
        target = (target - base_local).reshape(-1, 3)
        relative = target[self.mid] - 0.5 * (target[self.ends[:, 0]] + target[self.ends[:, 1]])
        return np.concatenate([np.einsum("fc,fc->f", self.weights[0], target[self.framed]),
                               np.einsum("fc,fc->f", self.weights[1], relative)])


class Prolongations:
    """The prolongations of the leading blocks of Newton's vector (layouts.Prolonged): the top
    ply's, then every ply's slip frames."""

    def __init__(self, blocks: list):
        self.blocks = blocks

    def update(self, u: fem.Function | None = None) -> None:
        for block in self.blocks:
            block.update(u)

    def get_state(self) -> dict:
        """Every block's frames (checkpoint), named block<k>.<name>: without them a restart
        would go on with the frames of the reference configuration."""
        return {f"block{k}.{name}": value for k, block in enumerate(self.blocks)
                if block is not None and hasattr(block, "get_state")
                for name, value in block.get_state().items()}

    def set_state(self, values: dict) -> None:
        for k, block in enumerate(self.blocks):
            if block is not None and hasattr(block, "set_state"):
                prefix = f"block{k}."
                block.set_state({name[len(prefix):]: value for name, value in values.items()
                                 if name.startswith(prefix)})


# -- the laminate -----------------------------------------------------------------------------

class Ply:
    """One ply: its displacement u + s, kinematics, laws and (CMF) assumed strains.

    The forms see the ply's displacement as a Function of its own, `displacement` = u + s,
    kept equal to it before every assembly (Laminate.update): the Jacobian blocks by u and by
    s are then derivatives by that one Function with trial functions of the same element, so
    all four blocks (u-u, u-s, s-u, s-s) of every ply are one compiled kernel (derivatives
    by u and by s of an expression in u + s sign differently in FFCx's cache: two plies
    compiled in twice the time of one, measured)."""

    def __init__(self, index: int, spec: dict, laminate: Laminate, slip: fem.Function):
        self.index, self.spec, self.slip = index, spec, slip
        msh = laminate.mesh
        self.label = spec["name"] or f"ply{index}"
        self.thickness = laminate.thickness_field(index, spec)     # DG0 (module doc)
        self.slip_n = fem.Function(slip.function_space, name=f"slip_previous_ply{index}")
        W = slip.function_space
        self.displacement = fem.Function(W, name=f"displacement_ply{index}")        # u + s
        self.displacement_n = fem.Function(W, name=f"displacement_previous_ply{index}")
        # re-mapped plies: G = ∂Y/∂X, where the material now at mesh point X came from (its
        # own reference Y), linear per cell; the mesh itself (P0) until the first re-map
        self.G = None
        if laminate.spec["remap"] and index > 1:
            self.G = fem.Function(laminate.remapper.DG1, name=f"reference_map_ply{index}")
            laminate.remapper.reset(self.G)
        self.laws = create_laws(spec["materials"], laminate.setting)
        for _, law in self.laws:
            if law.kind == "fibre" and isinstance(getattr(law, "a0", None), np.ndarray):
                # a Constant direction: every ply's forms share one kernel (module doc)
                law.a0 = fem.Constant(msh, _compat.ScalarType(law.a0))
        self.kin: Kinematics = kinematics(self.displacement, "membrane", self.thickness,
                                          mesh=msh, G=self.G)
        self.kin.E_previous = kinematics(self.displacement_n, "membrane", 1.0, mesh=msh,
                                         G=self.G).E
        self.stiff = [(nu, law) for nu, law in self.laws if nu > 0.0]
        self.assumed_strain = {}
        if laminate.technology.assumed_fibre_strain:
            W = _compat.scalar_space(msh, "DG", 0)
            self.assumed_strain = {
                law: fem.Function(W, name=f"assumed_fibre_strain_{law.family}_ply{index}")
                for _, law in self.stiff if law.kind == "fibre"}

    def sync(self, u: fem.Function) -> None:
        """displacement = u + s (local arrays: owned and ghost entries are current)."""
        self.displacement.x.array[:] = u.x.array + self.slip.x.array

    def cauchy(self, law) -> ufl.core.expr.Expr:
        if law in self.assumed_strain:
            return law.cauchy(self.kin, strain=self.assumed_strain[law])
        return law.cauchy(self.kin)

    def stress(self) -> ufl.core.expr.Expr:
        """σ_k = Σ_i ν_i σ_k,i (eq. 4.9)."""
        return sum(nu * self.cauchy(law) for nu, law in self.laws)


class Laminate:
    """The plies, their slips and the forms of the multi-layer element (module doc)."""

    def __init__(self, scene: dict, u: fem.Function, mesh_data, technology, measure):
        self.scene, self.u, self.mesh_data = scene, u, mesh_data
        self.technology, self.measure = technology, measure
        msh = self.mesh = mesh_data.mesh
        self.comm = msh.comm
        self.spec = scene["laminate"]
        self.setting = Setting.of(scene)
        self.top_kin = kinematics(u, "membrane", 1.0, mesh=msh)   # the interfaces' normal, area
        self.dt = fem.Constant(msh, _compat.ScalarType(1.0))
        self.pressure = fem.Constant(msh, _compat.ScalarType(self.spec["pressure"]))
        self.spaces = [_compat.vector_space(msh, "Lagrange", 2, 3) for _ in scene["ply"]]
        self.DG0 = _compat.scalar_space(msh, "DG", 0)       # the plies' thickness (module doc)
        self.remapper = Remapper(self) if self.spec["remap"] else None
        slips = [fem.Function(W, name=f"slip_ply{k}") for k, W in enumerate(self.spaces, 1)]
        self.plies = [Ply(k, spec, self, slip)
                      for k, (spec, slip) in enumerate(zip(scene["ply"], slips, strict=True), 1)]
        self.laws = [pair for ply in self.plies for pair in ply.laws]
        self.slips = slips[1:]                  # the unknowns (ply 1 has none: a zero field)
        self.assumed = [(ply, law, e) for ply in self.plies for law, e in
                        ply.assumed_strain.items()]
        self.unknowns = [*self.slips, *(e for _, _, e in self.assumed)]
        self.top: SemiQuadratic | None = None       # the top ply's prolongation (see below)
        self.frames = []
        self.bcs, self._ramped = self._supports()
        self.load_factor = self.committed_factor = 0.0
        self.tractions = [self._traction(k) for k in range(1, len(self.plies))]

    def thickness_field(self, index: int, spec: dict) -> fem.Function:
        """Ply `index`'s thickness per cell: h where spec["where"] holds at the cell's midpoint
        (everywhere without it), residual_thickness × h elsewhere."""
        h = spec["thickness"]
        field = fem.Function(self.DG0, name=f"reference_thickness_ply{index}")
        field.x.array[:] = h
        if spec["where"] is not None:
            path = f"ply[{index - 1}].where"
            inside = CoordinatePredicate(spec["where"], path)
            factor = spec["residual_thickness"]
            agree(self.comm, lambda: field.interpolate(
                lambda x: np.where(inside(x), h, factor * h)))
            owned = self.DG0.dofmap.index_map.size_local
            found = self.comm.allreduce(int(np.count_nonzero(field.x.array[:owned] == h)))
            if found == 0:
                raise SceneError(path, spec["where"], "selects no cell (midpoints)")
        return field

    # -- unknowns and supports --------------------------------------------------------------
    def block(self, unknown: fem.Function) -> int:
        """The block of an unknown in Newton's vector (0: the top ply's displacement)."""
        if unknown is self.u:
            return 0
        return 1 + next(i for i, f in enumerate(self.unknowns) if f is unknown)

    def prolongation(self, top: SemiQuadratic) -> Prolongations:
        """The prolongations of blocks 0..n−1: the top ply's and the plies' slip frames (semi-
        quadratic slips with a semi-quadratic top ply, ML_SQTR)."""
        self.top = top
        if self.spec["stacked"]:        # every ply the top ply's element, 3D, of its own
            self.frames = [SemiQuadratic(W, top.tangential) for W in self.spaces[1:]]
            for frames in self.frames:
                frames.norm_with_block0 = True
            return Prolongations([top, *self.frames])
        sq = None if top.tangential else top
        self.frames = [SlipFrames(W, s, self.u, self.spec["reference_direction"], sq)
                       for W, s in zip(self.spaces[1:], self.slips, strict=True)]
        return Prolongations([top, *self.frames])

    def _supports(self) -> tuple[list, list]:
        """Dirichlet conditions of the [[bc]] entries with `ply`: on that ply's slip."""
        bcs, ramped = [], []
        for i, spec in enumerate(self.scene["bc"]):
            for k in spec.get("ply") or []:    # every ply of the list, alike
                path, W = f"bc[{i}]", self.spaces[k - 1]
                for c in spec["fix"] or []:
                    dofs = locate_dofs(path, spec, W, self.mesh_data, COMPONENTS.index(c))
                    zero = fem.Constant(self.mesh, _compat.ScalarType(0.0))
                    bcs.append(_compat.dirichletbc(zero, dofs, W, COMPONENTS.index(c)))
                for c, value in (spec["displacement"] or {}).items():
                    dofs = locate_dofs(path, spec, W, self.mesh_data, COMPONENTS.index(c))
                    g = fem.Constant(self.mesh, _compat.ScalarType(0.0))
                    bcs.append(_compat.dirichletbc(g, dofs, W, COMPONENTS.index(c)))
                    ramped.append((g, value, spec["ramp"]))
        return bcs, ramped

    def set_load_factor(self, lam: float, dt: float) -> None:
        """Prescribed slips at λ; Δt of the step (friction rates). With remap a prescribed
        slip is that of the step, g(λ) − g(λ_n): each re-map starts the slips from zero."""
        self.load_factor = lam
        for constant, value, curve in self._ramped:
            start = amplitude(curve, self.committed_factor) if self.remapper else 0.0
            constant.value = (amplitude(curve, lam) - start) * value
        if dt > 0.0:            # dt = 0 only when the problem returns to a converged state
            self.dt.value = dt

    # -- forms ------------------------------------------------------------------------------
    def _traction(self, k: int) -> ufl.core.expr.Expr:
        """τ on ply k + 1 from ply k (eq. 4.3–4.5), from the slip rate over the step."""
        upper, lower = self.plies[k - 1], self.plies[k]
        rate = ((lower.slip - upper.slip) - (lower.slip_n - upper.slip_n)) / self.dt
        n = self.top_kin.n
        rate = rate - ufl.dot(rate, n) * n               # in the top ply's tangent plane
        if self.spec["friction"] == "none":
            return None
        return friction.traction(self.spec["friction"], rate, self.pressure)

    def interface_measure(self) -> ufl.Measure:
        return ufl.dx(domain=self.mesh, metadata={"quadrature_degree": INTERFACE_DEGREE})

    def _material_work(self, ply: Ply, test) -> ufl.Form:
        """Σ_i ν_i ∫ σ_k,i : grad_x w h_k dA0 (eq. 4.2) for a virtual displacement of ply k."""
        grad_w = ply.kin.grad_x(test)
        return sum(nu * ufl.inner(ply.cauchy(law), grad_w) * ply.kin.dV() * self.measure(law)
                   for nu, law in ply.stiff)

    def _constraint(self, ply: Ply, law, e: fem.Function) -> ufl.Form:
        """∫ q (ε_f(u_k) − ε̄_f) dV per CMF family of a ply (eq. 3.3, 3.5)."""
        dx = self.technology.measure(self.mesh, "bulk", self.technology.quadrature)
        strain = law.kinematics(ply.kin).strain
        return ufl.TestFunction(e.function_space) * (strain - e) * ply.kin.dV() * dx

    def residual_parts(self) -> list[list[tuple[ufl.Form, list]]]:
        """Per block of Newton's vector, the parts of its residual with their dependencies:
        (form, [(coefficient, unknown)]): the form's derivative by `coefficient` in the
        direction of `unknown`'s trial function is its Jacobian block in that unknown's
        column (a ply's displacement u + s stands for u and for s alike)."""
        u = self.u
        w = ufl.TestFunction(u.function_space)
        blocks: list[list] = [[] for _ in range(1 + len(self.unknowns))]
        area = 1.0 / self.top_kin.thickness_ratio           # dA/dA0 of the top ply
        dA = self.interface_measure()
        for ply in self.plies:
            d = ply.displacement
            depends = [(d, u)] + ([(d, ply.slip)] if ply.index > 1 else []) + [
                (e, e) for e in ply.assumed_strain.values()]
            blocks[0].append((self._material_work(ply, w), depends))
            if ply.index > 1:
                v = ufl.TestFunction(ply.slip.function_space)
                blocks[self.block(ply.slip)].append((self._material_work(ply, v), depends))
        for k, tau in enumerate(self.tractions, start=1):
            if tau is None:
                continue
            upper, lower = self.plies[k - 1], self.plies[k]
            depends = [(u, u), (lower.slip, lower.slip)] + (
                [(upper.slip, upper.slip)] if upper.index > 1 else [])
            # the force on ply k + 1 is τ, on ply k −τ: residual −∫ τ·(w_{k+1} − w_k) dA
            v = ufl.TestFunction(lower.slip.function_space)
            blocks[self.block(lower.slip)].append((-ufl.dot(tau, v) * area * dA, depends))
            if upper.index > 1:
                v = ufl.TestFunction(upper.slip.function_space)
                blocks[self.block(upper.slip)].append((ufl.dot(tau, v) * area * dA, depends))
        for ply, law, e in self.assumed:
            d = ply.displacement
            depends = [(d, u), (e, e)] + ([(d, ply.slip)] if ply.index > 1 else [])
            blocks[self.block(e)].append((self._constraint(ply, law, e), depends))
        if self.spec["stacked"]:       # normal contact of neighbouring stacked plies
            n, kappa = self.top_kin.n, self.contact_penalty()
            for upper, lower in zip(self.plies[:-1], self.plies[1:], strict=True):
                gap = ufl.dot(lower.slip - upper.slip, n)
                depends = [(u, u), (lower.slip, lower.slip)] + (
                    [(upper.slip, upper.slip)] if upper.index > 1 else [])
                for ply, sign in ((lower, 1.0), (upper, -1.0)):
                    if ply.index > 1:
                        v = ufl.TestFunction(ply.slip.function_space)
                        blocks[self.block(ply.slip)].append(
                            (sign * kappa * gap * ufl.dot(v, n) * area * dA, depends))
        return blocks

    def contact_penalty(self) -> float:
        """κ [N/mm³] of stacked plies: the factor times E h / h_e² of the stiffest ply."""
        size = self.mesh_data.element_size()
        stiffness = max(ply.spec["thickness"] * sum(nu * law.modulus() for nu, law in ply.laws)
                        for ply in self.plies)
        return self.spec["contact_penalty"] * stiffness / size ** 2

    def residuals(self, extra) -> list[_compat.FormSum]:
        """The residual of every block; `extra`: block 0's other terms (inertia, contact) or
        0."""
        parts = self.residual_parts()
        out = []
        for i, block in enumerate(parts):
            forms = [form for form, _ in block]
            if i == 0 and not isinstance(extra, (int, float)):
                forms.append(extra)
            out.append(_compat.FormSum(forms))
        return out

    def jacobian(self, extra) -> _compat.FormSum:
        """ufl.derivative of every residual part by every unknown it depends on, one block
        array per part (module doc: compile cost); `extra`: block 0's other terms, a form in
        u only, or 0."""
        n = 1 + len(self.unknowns)
        arrays = []
        for i, block in enumerate(self.residual_parts()):
            for form, depends in block:
                array = [[None] * n for _ in range(n)]
                for coefficient, unknown in depends:
                    array[i][self.block(unknown)] = ufl.derivative(
                        form, coefficient, ufl.TrialFunction(unknown.function_space))
                arrays.append(array)
        if not isinstance(extra, (int, float)):
            array = [[None] * n for _ in range(n)]
            array[0][0] = ufl.derivative(extra, self.u, ufl.TrialFunction(self.u.function_space))
            arrays.append(array)
        return _compat.FormSum(arrays)

    # -- state over the load path -----------------------------------------------------------
    def update(self) -> None:
        """The plies' displacements and laws at the new iterate (return mappings), with each
        ply's kinematics."""
        for ply in self.plies:
            ply.sync(self.u)
            for _, law in ply.laws:
                law.update(ply.kin)

    def commit(self) -> None:
        """A converged step: the state the next step's rates start from; with remap, the
        plies re-mapped onto the mesh first (their state convected, their slips zero)."""
        if self.remapper is not None:
            for ply in self.plies[1:]:
                ply.sync(self.u)
                self.remapper.remap(ply)
            self.committed_factor = self.load_factor
        for ply in self.plies:
            ply.sync(self.u)
            ply.slip_n.x.array[:] = ply.slip.x.array
            ply.displacement_n.x.array[:] = ply.displacement.x.array

    def get_state(self) -> dict:
        """The committed state beside the unknowns (fibre_dolfinx.checkpoint's protocol): per
        ply its slip and displacement at the last commit and, re-mapped, its reference map Ĝ;
        the load factor the re-mapped slips count from. (The plies' laws give their history
        through the problem's laws, the slips and CMF strains are the problem's unknowns.)"""
        state = {"committed_factor": self.committed_factor}
        for ply in self.plies:
            state[f"ply{ply.index}.slip_previous"] = ply.slip_n
            state[f"ply{ply.index}.displacement_previous"] = ply.displacement_n
            if ply.G is not None:
                state[f"ply{ply.index}.reference_map"] = ply.G
        return state

    def set_state(self, values: dict) -> None:
        self.committed_factor = self.load_factor = float(values["committed_factor"])
        for ply in self.plies:
            pairs = [("slip_previous", ply.slip_n), ("displacement_previous", ply.displacement_n)]
            if ply.G is not None:
                pairs.append(("reference_map", ply.G))
            for name, function in pairs:
                function.x.array[:] = values[f"ply{ply.index}.{name}"]
                function.x.scatter_forward()

    def membrane_stiffness(self) -> float:
        """Σ_k h_k Σ_i ν_i E_i [N/mm]: the laminate's membrane stiffness scale."""
        return sum(ply.spec["thickness"] * sum(nu * law.modulus() for nu, law in ply.laws)
                   for ply in self.plies)

    # -- outputs ----------------------------------------------------------------------------
    def fields(self, quadrature: int) -> dict[str, tuple[ufl.core.expr.Expr, int]]:
        """Per ply (suffix _ply<k>): the laws' fields (fibre directions, strains, stresses),
        thickness, fibre and shear angle (fig. 4.16), S2 and the smaller principal stretch
        (section 4.5); per interface k (to ply k + 1): the slip s_{k+1} − s_k and the
        traction on ply k + 1."""
        out = {}
        for ply in self.plies:
            k, kin = ply.index, ply.kin
            out[f"thickness_ply{k}"] = (kin.h0 * kin.thickness_ratio, quadrature)
            directions = []
            for _, law in ply.laws:
                degree = self.measure(law).metadata()["quadrature_degree"]
                for name, expr in law.fields(kin).items():
                    out[f"{name}_ply{k}"] = (expr, degree)
                if law.kind == "fibre":
                    directions.append((law, degree))
                if law in ply.assumed_strain:
                    f = law.family
                    a_hat = out[f"fibre_direction_{f}_ply{k}"][0]
                    out[f"fibre_strain_{f}_ply{k}"] = (ply.assumed_strain[law], degree)
                    out[f"fibre_stress_{f}_ply{k}"] = (
                        ufl.dot(a_hat, ply.cauchy(law) * a_hat), degree)
            if len(directions) >= 2:
                (law1, degree), (law2, _) = directions[:2]
                angle = enclosed_angle(out[f"fibre_direction_{law1.family}_ply{k}"][0],
                                       out[f"fibre_direction_{law2.family}_ply{k}"][0])
                initial = enclosed_angle(law1.reference_direction(kin),
                                         law2.reference_direction(kin))
                out[f"fibre_angle_ply{k}"] = (angle, degree)
                out[f"shear_angle_ply{k}"] = (angle - initial, degree)
            # the wrinkling indicators of section 4.5 per ply (fibre_dolfinx.indicators)
            out[f"principal_stress_2_ply{k}"] = (
                indicators.second_principal_stress(ply.stress()), quadrature)
            out[f"principal_stretch_2_ply{k}"] = (
                indicators.second_principal_stretch(kin.F), quadrature)
        for k, tau in enumerate(self.tractions, start=1):
            slip = self.plies[k].slip - self.plies[k - 1].slip
            out[f"slip_ply{k}"] = (slip, INTERFACE_DEGREE)
            out[f"slip_magnitude_ply{k}"] = (ufl.sqrt(ufl.dot(slip, slip)), INTERFACE_DEGREE)
            tau = ufl.as_vector([0.0, 0.0, 0.0]) if tau is None else tau
            out[f"interface_traction_ply{k}"] = (tau, INTERFACE_DEGREE)
            out[f"interface_traction_magnitude_ply{k}"] = (
                ufl.sqrt(ufl.dot(tau, tau) + RATE_FLOOR ** 2), INTERFACE_DEGREE)
        return out


def enclosed_angle(a, b) -> ufl.core.expr.Expr:
    """The angle between two unit vectors (numpy or UFL) [deg]."""
    a, b = (ufl.as_vector([float(c) for c in v]) if isinstance(v, np.ndarray) else v
            for v in (a, b))
    cosine = ufl.max_value(-1.0, ufl.min_value(1.0, ufl.dot(a, b)))
    return ufl.acos(cosine) * 180.0 / math.pi


# -- re-map and convection (section 4.2.2) -------------------------------------------------------

VERTICES = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])    # DG1 dofs: the reference corners


class Remapper:
    """After a converged step, every ply k ≥ 2 is re-mapped onto the mesh (fig. 4.5): the
    material of ply k now at the top ply's point X had the mesh label X − d, d = F⁻¹·s_k the
    slip pulled back to the mesh (per vertex, averaged over its cells), so its state is
    convected by d with the second-order conservative remap of :mod:`fibre_dolfinx.ply_remap`
    and its slip set back to zero. The state: its deformation gradient F_k = F(u_k)·Ĝ⁻¹
    (linear per cell, at the vertices), from which the new reference map follows, Ĝ =
    F̂_k⁻¹·F̂(u) (so that F(u)·Ĝ⁻¹ is the convected F_k: the ply's strain, fibre directions
    and stresses move with it); every law's history (plastic state); CMF assumed strains.
    Without it a ply cannot slide further than a fraction of an element (module doc)."""

    def __init__(self, laminate: Laminate):
        msh = laminate.mesh
        self.laminate, self.comm = laminate, msh.comm
        self.remap_data = PlyRemap(msh)
        self.P1 = _compat.vector_space(msh, "Lagrange", 1, 3)
        self.DG1 = _compat.tensor_space(msh, "DG", 1, (3, 3))
        self.d = fem.Function(self.P1, name="remap_slip")
        self.F = fem.Function(self.DG1, name="remap_deformation")
        imap = self.P1.dofmap.index_map
        self.sum, self.weight = dla.vector(imap, 3), dla.vector(imap, 1)
        self.p1 = _compat.dofmap_array(self.P1)                    # (cells, 3) vertex dofs
        self.dg1 = _compat.dofmap_array(self.DG1)                  # (cells, 3) blocks of 9
        self.cells = np.arange(len(self.p1), dtype=np.int32)       # owned + ghost
        self.num_owned_cells = msh.topology.index_map(2).size_local
        x = msh.geometry.x[_compat.geometry_dofmap(msh)]
        normal = np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0])
        self.area = 0.5 * np.linalg.norm(normal, axis=1)
        self.N = normal / (2.0 * self.area)[:, None]               # (cells, 3): sign free
        self.top = None                                            # compiled at first use
        self.plies: dict = {}
        self.history: list[dict] = []

    def reset(self, G: fem.Function) -> None:
        """G = P0 = I − N⊗N in every cell (the mesh itself)."""
        P0 = np.eye(3) - np.einsum("ci,cj->cij", self.N, self.N)
        values = G.x.array.reshape(-1, 9)
        values[self.dg1] = P0.reshape(-1, 1, 9)

    def _top(self) -> dict:
        """The top ply's F, F̂ = F + n⊗N and n at the vertices (compiled at the first re-map)."""
        if self.top is None:
            top = self.laminate.top_kin
            self.top = {"F": self._at_vertices(top.F), "n": self._at_vertices(top.n),
                        "F_hat": self._at_vertices(top.F + ufl.outer(top.n, top.N))}
        return self.top

    def _at_vertices(self, expr) -> fem.Expression:
        return _compat.expression(expr, VERTICES)

    def _eval(self, compiled: fem.Expression, shape: tuple) -> np.ndarray:
        return compiled.eval(self.cells).reshape(len(self.cells), 3, *shape)

    def pulled_back(self, ply: Ply) -> None:
        """self.d ← d = F̂⁻¹·s at the vertices (F̂ of the top ply, per cell, area-averaged)."""
        F_hat = self._eval(self._top()["F_hat"], (3, 3))
        self.d.interpolate(ply.slip)
        s = self.d.x.array.reshape(-1, 3)[self.p1]                 # (cells, 3, 3)
        pulled = np.linalg.solve(F_hat, s[..., None])[..., 0]
        owned = slice(0, self.num_owned_cells)
        total, weight = self.sum.array.reshape(-1, 3), self.weight.array
        total[:], weight[:] = 0.0, 0.0
        area = self.area[owned, None]
        for corner in range(3):
            np.add.at(total, self.p1[owned, corner], area * pulled[owned, corner])
            np.add.at(weight, self.p1[owned, corner], area[:, 0])
        for vec in (self.sum, self.weight):
            vec.scatter_reverse(dla.ScatterMode.add)
            vec.scatter_forward()
        self.d.x.array[:] = (total / weight[:, None]).ravel()

    def remap(self, ply: Ply) -> None:
        """Convect ply k's state by its slip, make the convected F_k its deformation, s = 0."""
        if ply.index not in self.plies:
            self.plies[ply.index] = self._at_vertices(ply.kin.F)
        self.pulled_back(ply)
        self.F.x.array.reshape(-1, 9)[self.dg1] = self._eval(self.plies[ply.index],
                                                             (9,)).reshape(-1, 3, 9)
        moved = {"deformation": self.remap_data(self.F, self.d)}
        for _, law in ply.laws:
            for i, state in enumerate(law.history()):
                moved[f"{law.label}[{i}]"] = self.remap_data(state, self.d)
            law.restore()                         # the convected history is the current one
        for law, e in ply.assumed_strain.items():
            moved[f"assumed_strain_{law.family}"] = self.remap_data(e, self.d)
        self.history.append({"ply": ply.index, "courant": self.remap_data.courant(self.d),
                             "totals": moved})
        # the new reference map: Ĝ = F̂_k⁻¹·F̂(u) at every vertex (owned and ghost cells)
        F_k = self.F.x.array.reshape(-1, 9)[self.dg1].reshape(-1, 3, 3, 3)
        F_mesh = self._eval(self._top()["F"], (3, 3))
        n = self._eval(self._top()["n"], (3,))
        nN = np.einsum("cvi,cj->cvij", n, self.N)
        G_hat = np.linalg.solve(F_k + nN, F_mesh + nN)
        G = G_hat - np.einsum("ci,cj->cij", self.N, self.N)[:, None]
        ply.G.x.array.reshape(-1, 9)[self.dg1] = G.reshape(-1, 3, 9)
        ply.slip.x.array[:] = 0.0
