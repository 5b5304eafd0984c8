"""`[bending]`: the ply's bending stiffness as a part of the problem (physics/bending.py: the
C0-IP Kirchhoff–Love energy on the quadratic membrane displacement, its traps in
docs/bending.md). Its residual is the energy's derivative, its tangent UFL's second
derivative (also for the thesis' tangent path: the membrane law's tangent is the thesis', the
bending term has no hand-derived one).

Which elements carry it: the quadratic triangles QTR, QTR_SRI, QTR_CMF, QTR_TMF on membranes,
and the multi-layer ML_P2 (_SRI, _CMF), whose top ply is fully quadratic. The semi-quadratic
element and the other multi-layer ones (ML_QTR, ML_SQTR) hold their mid-edge nodes on the chord
out of the plane (no curvature inside a cell), linear triangles and quadrilaterals have none.

A laminate (ML_P2): every ply bends about its own mid-surface with the top ply's curvature (the
plies stay parallel, sliding in its tangent planes: no ply's bending stretches another, no
parallel-axis term), so n plies of rigidity D are one energy of n D on the top ply's
displacement u. Not each ply's energy on its own displacement u + s_k: its slip, in-plane at
the nodes, turns with the nodal frames inside a cell, and a slip of element-scale waves then
changes the ply's curvature (measured, a two-ply frictionless strip rolled to a quarter circle,
E h = 1e3 N/mm, D = 1 N·mm: off the circle by 1.3e-3 / 2.9e-3 / 4.5e-3 of the deflection on
20 / 40 / 80 cells, growing; n D on u: 1.4e-4 / 2.8e-4 / 3.0e-4; one QTR ply 3.7e-5 on 40).
What n D on u leaves: the curvature energy's pull on the mid-surface it is measured on (a
stretch of order D κ²/(E h)) is carried by the top ply's membrane alone, so frictionless plies
slip by about L D κ²/(E h) (8.1e-4 mm there; 8.4e-6 mm at E h = 1e5: as 1/(E h)). One
rigidity for every ply and isotropic (per-direction rigidities would have to turn with each
ply's angle; [bending] has one direction), the plies whole (a partial ply's rigidity would
vary from cell to cell), not stacked (each stacked ply is a membrane of its own).
docs/bending.md, "Laminates".
"""

from __future__ import annotations

import numpy as np
import ufl
from dolfinx import fem
from dolfinx import mesh as dmesh
from mpi4py import MPI

from ..core import _compat
from ..core.errors import SceneError
from ..mesh.build import MeshData
from ..physics.bending import BendingEnergy
from ..spaces.elements import TECHNOLOGIES
from .base import Part


def check_bending_element(scene: dict) -> None:
    """Bending needs a membrane of a quadratic, unconstrained triangle (module doc): else a
    SceneError naming the field, before any mesh or JIT."""
    if scene.get("bending") is None:
        moments = [i for i, load in enumerate(scene["load"])
                   if isinstance(load, dict) and load.get("type") == "edge_moment"]
        if moments:
            raise SceneError(f"load[{moments[0]}].type", "edge_moment", "a membrane carries no "
                             "moment: add [bending]")
        return
    kind = scene["kinematics"]["kind"]
    if kind != "membrane":
        raise SceneError("kinematics.kind", kind, "bending needs membrane kinematics")
    name = scene["element"]["type"]
    tech = TECHNOLOGIES.get(name)
    if tech is None or tech.degree != 2 or (tech.semi_quadratic and not tech.mid_edge_free):
        raise SceneError("element.type", name, "bending on this element not supported (only "
                         "the quadratic triangles QTR, QTR_SRI, QTR_CMF, QTR_TMF and the "
                         "laminate's ML_P2, ML_P2_SRI, ML_P2_CMF carry it)")


def check_laminate_bending(scene: dict) -> None:
    """A laminate's bending (module doc): one isotropic rigidity, whole plies, not stacked
    (after [[ply]] and [laminate] are validated)."""
    spec = scene.get("bending")
    if spec is None or not TECHNOLOGIES[scene["element"]["type"]].multi_layer:
        return
    if spec["rigidity"] is None:
        raise SceneError("bending.rigidity_1", spec["rigidity_1"], "a laminate's plies bend "
                         "each in the frame of its own angle: give one isotropic "
                         "bending.rigidity per ply")
    partial = [k for k, ply in enumerate(scene["ply"]) if ply["where"] is not None]
    if partial:
        raise SceneError(f"ply[{partial[0]}].where", scene["ply"][partial[0]]["where"],
                         "bending of a laminate of partial plies is not supported (its "
                         "rigidity would vary from cell to cell)")
    if scene["laminate"]["stacked"]:
        raise SceneError("laminate.stacked", True, "bending acts on the top ply's "
                         "displacement; stacked plies are membranes of their own")


def bending_plies(scene: dict) -> int:
    """How many plies bend with the displacement's curvature: a laminate's all, a sheet's."""
    return len(scene.get("ply") or []) or 1


def check_ghosted_facets(msh: dmesh.Mesh) -> None:
    """Every interior edge must see both its cells on the ranks that integrate it: a mesh
    distributed with GhostMode.none silently drops the partition's edges from dS (the C0-IP
    energy then misses their rotation jumps). gmshio's meshes ghost shared facets."""
    tdim = msh.topology.dim
    msh.topology.create_connectivity(tdim - 1, tdim)
    owned = msh.topology.index_map(tdim - 1).size_local
    counts = np.diff(msh.topology.connectivity(tdim - 1, tdim).offsets)[:owned]
    single = int(np.sum(counts == 1))
    exterior = dmesh.exterior_facet_indices(msh.topology)
    boundary = int(np.sum(exterior < owned))
    if msh.comm.allreduce(single - boundary, op=MPI.SUM) != 0:
        raise RuntimeError("bending needs a mesh with ghosted shared facets "
                           "(GhostMode.shared_facet)")


class Bending(Part):
    """The bending energy Π_b of the scene's [bending] table on the displacement u, of
    `plies` plies bending with its curvature (a laminate, module doc: rigidity plies × D)."""

    def __init__(self, spec: dict, u: fem.Function, mesh_data: MeshData, plies: int = 1):
        msh = mesh_data.mesh
        _compat.allow_manifold_hessians()          # before any form with grad(grad(u)) compiles
        check_ghosted_facets(msh)
        if msh.geometry.cmap.degree != 1:
            raise SceneError("mesh", f"degree {msh.geometry.cmap.degree}", "bending needs a "
                             "blank of flat (affine) triangles")
        # the clamped edges as tag 1 of a tagging of their own, present (maybe empty) in every
        # scene: the form, and so its large compiled kernel, is then the same for all scenes
        numbers = [mesh_data.facet_tag_number(f"bending.clamped[{i}]", t)
                   for i, t in enumerate(spec["clamped"])]
        tags = mesh_data.facet_tags
        facets = np.unique(np.concatenate(
            [np.empty(0, dtype=np.int32)]
            + [tags.indices[tags.values == k] for k in numbers])).astype(np.int32)
        self.clamped_tags = _compat.meshtags(msh, msh.topology.dim - 1, facets,
                                             np.ones(len(facets), dtype=np.int32))
        clamped = ufl.Measure("ds", domain=msh, subdomain_data=self.clamped_tags,
                              metadata={"quadrature_degree": 2})(1)
        self.u = u
        # the sum as a Constant's value (physics/bending.py): the kernels of one ply's
        rigidities = tuple(plies * d for d in spec["rigidities"])
        self.model = BendingEnergy(u, msh, rigidities, spec["direction"], spec["penalty"],
                                   clamped)
        self.energy = self.model.energy()

    def residual(self, w) -> _compat.FormSum:
        """δΠ_b: the bending moments' internal virtual work, one form per integral type (so
        that its kernels compile side by side on two ranks: _compat.split_by_integral_type)."""
        return _compat.split_by_integral_type(ufl.derivative(self.energy, self.u, w))

    def tangent(self, w, v) -> _compat.FormSum:
        """Its linearisation, UFL's second derivative of Π_b, split the same way (the
        interior edges' kernel is the largest of the problem)."""
        return _compat.split_by_integral_type(
            ufl.derivative(ufl.derivative(self.energy, self.u, w), self.u, v))

    def fields(self) -> dict[str, tuple[ufl.core.expr.Expr, int]]:
        """The curvature change in the bending frame [1/mm] and the bending moment per unit
        width along direction 1 [N·mm/mm]."""
        kappa = self.model.curvature()
        k11, k22, k12 = self.model.frame_curvatures(kappa)
        moment = self.model.moment(kappa)
        a1 = self.model.a1
        return {"curvature_11": (k11, 2), "curvature_22": (k22, 2), "curvature_12": (k12, 2),
                "bending_moment_11": (ufl.dot(a1, moment * a1), 2)}
