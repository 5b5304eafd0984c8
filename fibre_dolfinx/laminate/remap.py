"""The multi-layer element's re-map of the plies onto the mesh and the convection of their state
(section 4.2.2).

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
Prescribed slips are then those of the step, g(λ) − g(λ_n). A partial ply's thickness is
convected too (its edge moves with its material), and the cells that then hold more of its
ghost than of the ply (GHOST_FRACTION) are left stress free: the ghost carries no state.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import ufl
from dolfinx import fem
from dolfinx import la as dla
from mpi4py import MPI

from ..core import _compat
from ..mesh.locations import locate
from ..spaces.point_values import values_at
from .ply_remap import PlyRemap

if TYPE_CHECKING:            # annotations only: element.py builds the Remapper
    from .element import Laminate, Ply

# -- re-map and convection (section 4.2.2) -------------------------------------------------------

VERTICES = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])    # DG1 dofs: the reference corners
# the largest Courant number a step's re-map may have: the convection "is stable up to Courant
# numbers of 0.95" (section 4.2.2, Geijselaers' scheme). Beyond it the local scheme reaches
# past its cells' neighbours: a bump of misaligned fibres slid 6 cells of 2.5 mm in 15 re-maps
# (Courant 1.37) came out at 0.428 of its 0.3 rad, where 60 re-maps (0.34) kept 0.289
# (tests/test_laminate.py). A step whose slips exceed it is cut back (Laminate.admit), and the
# next increment is kept below COURANT_MARGIN of it at the last step's slip rate
# (Laminate.increment_limit: the slip rates change along a forming run, a tenth to spare)
COURANT_LIMIT = 0.95
COURANT_MARGIN = 0.9
# a partial ply's cell whose convected thickness is below this fraction of the ply's holds more
# of its ghost (the residual thickness outside `where`) than of the ply: its reference map is
# reset at every re-map so that it is stress free in its current orientation (Remapper.remap).
# The ghost's slips are held to its carrier while the ply's slide, so the slips' gradient
# across the blank's edge strains the cells there, and the convection carried that strain on,
# re-map after re-map: the shipped diaphragm re-mapped stalled at λ = 0.2656, its ghost's cells
# beside the edge at fibre stresses up to 9e4 MPa, and every re-map left the converged state
# out of balance by up to 100 x its internal force norm. Reset below 0.5 the run completes
# (the commit's unbalance ≤ 6e2, ~20 at the end); below 0.01 (the pure ghost only) it gives up
# at λ = 0.809 (docs/laminates.md, "Limits")
GHOST_FRACTION = 0.5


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
        self.tracers: dict[tuple[int, str], np.ndarray] = {}       # (ply, name) → labels
        self._segments = None                                      # the boundary, at first use

    def follow(self, ply_index: int, name: str, points: np.ndarray) -> np.ndarray:
        """Material points of ply `ply_index` to follow through its re-maps (a contour's edge
        nodes): their current mesh labels (m, 3), starting at `points` (the same on every
        rank); every re-map moves them with the convection (remap). Returns the array the
        re-maps update in place (a second call with the same name returns the first's)."""
        key = (ply_index, name)
        if key not in self.tracers:
            self.tracers[key] = np.array(points, dtype=np.float64).reshape(-1, 3)
        return self.tracers[key]

    def _move_tracers(self, ply: Ply) -> None:
        """The material at the old label Y is at the new label X with X − d(X) = Y (self.d as
        pulled back for this re-map): X by two fixed-point passes X ← Y + d(X) (second order
        in the slip), d's part along the reference normal left out (a slip's normal part,
        round-off or the tool's, would lift the labels off the mesh). A point whose X falls
        outside the mesh stays (collective)."""
        for (index, _), labels in self.tracers.items():
            if index != ply.index:
                continue
            moved = labels + self._tangential_slip(labels)
            again = labels + self._tangential_slip(np.where(np.isfinite(moved), moved, labels))
            moved = np.where(np.isfinite(again), again, moved)
            moved = np.where(np.isfinite(moved), moved, labels)
            off = locate(self.laminate.mesh, moved).missing
            if off.any():         # off the mesh across its boundary (a point on a symmetry
                # edge nudged out by round-off): back to the boundary's closest point
                moved[off] = self._onto_boundary(moved[off])
                off[off] = locate(self.laminate.mesh, moved[off]).missing
            labels[~off] = moved[~off]

    def _onto_boundary(self, points: np.ndarray) -> np.ndarray:
        """The closest points of the mesh's boundary edges to `points` (m, 3)."""
        if self._segments is None:
            self._segments = np.concatenate(self.comm.allgather(
                _compat.boundary_segments(self.laminate.mesh)))
        a, b = self._segments[:, 0], self._segments[:, 1]
        ab = b - a
        t = np.einsum("msi,si->ms", points[:, None, :] - a[None], ab) / np.einsum(
            "si,si->s", ab, ab)
        closest = a[None] + np.clip(t, 0.0, 1.0)[..., None] * ab[None]
        nearest = np.argmin(np.linalg.norm(closest - points[:, None, :], axis=2), axis=1)
        return closest[np.arange(len(points)), nearest]

    def _tangential_slip(self, points: np.ndarray) -> np.ndarray:
        """d at the points (m, 3) less its part along the reference normal of the cell each
        lies in (NaN outside the mesh; collective)."""
        located = locate(self.laminate.mesh, points)
        d = values_at(self.d, located)
        normal = np.zeros_like(points)
        if located.mine.any():
            normal[located.mine] = self.N[located.cells[located.mine]]
        normal = self.comm.allreduce(normal, op=MPI.SUM)
        return d - np.einsum("mi,mi->m", d, normal)[:, None] * normal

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

    def step_courant(self, plies: list[Ply]) -> float:
        """The largest Courant number the re-map of these plies' slips would have (collective;
        pulled_back of each, as remap reads it)."""
        courant = 0.0
        for ply in plies:
            self.pulled_back(ply)
            courant = max(courant, self.remap_data.courant(self.d))
        return courant

    def remap(self, ply: Ply) -> None:
        """Convect ply k's state by its slip, make the convected F_k its deformation, s = 0."""
        if ply.index not in self.plies:
            self.plies[ply.index] = self._at_vertices(ply.kin.F)
        self.pulled_back(ply)
        self._move_tracers(ply)
        self.F.x.array.reshape(-1, 9)[self.dg1] = self._eval(self.plies[ply.index],
                                                             (9,)).reshape(-1, 3, 9)
        partial = ply.spec["where"] is not None
        moved = {"deformation": self.remap_data(self.F, self.d)}
        for _, law in ply.laws:
            for i, state in enumerate(law.history()):
                moved[f"{law.label}[{i}]"] = self.remap_data(state, self.d)
            law.restore()                         # the convected history is the current one
        for law, e in ply.assumed_strain.items():
            moved[f"assumed_strain_{law.family}"] = self.remap_data(e, self.d)
        if partial:                          # a partial ply's edge moves with its material;
            # material entering through the mesh boundary is the ghost ply outside
            outside = ply.spec["residual_thickness"] * ply.spec["thickness"]
            moved["thickness"] = self.remap_data(ply.thickness, self.d, np.array([outside]))
        self.history.append({"ply": ply.index, "courant": self.remap_data.courant(self.d),
                             "totals": moved})
        # the new reference map: Ĝ = F̂_k⁻¹·F̂(u) at every vertex (owned and ghost cells)
        F_k = self.F.x.array.reshape(-1, 9)[self.dg1].reshape(-1, 3, 3, 3)
        F_mesh = self._eval(self._top()["F"], (3, 3))
        n = self._eval(self._top()["n"], (3,))
        nN = np.einsum("cvi,cj->cvij", n, self.N)
        G_hat = np.linalg.solve(F_k + nN, F_mesh + nN)
        if partial:      # the cells that hold more ghost than ply: stress free (GHOST_FRACTION)
            ghost = ghost_cells(ply)
            _, G_hat[ghost] = polar(F_mesh[ghost] + nN[ghost])
        G = G_hat - np.einsum("ci,cj->cij", self.N, self.N)[:, None]
        ply.G.x.array.reshape(-1, 9)[self.dg1] = G.reshape(-1, 3, 9)
        ply.slip.x.array[:] = 0.0


def ghost_cells(ply: Ply) -> np.ndarray:
    """Per local cell (owned and ghost), does it hold more of a partial ply's ghost than of
    the ply: its thickness (convected by the re-maps) below GHOST_FRACTION of the ply's?"""
    dofs = _compat.dofmap_array(ply.thickness.function_space)[:, 0]
    return ply.thickness.x.array[dofs] < GHOST_FRACTION * ply.spec["thickness"]


def polar(F_hat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R, U) of F̂ = R·U (..., 3, 3), the polar decomposition by the SVD F̂ = W·Σ·Vᵀ: R = W·Vᵀ,
    U = V·Σ·Vᵀ (F̂ = F + n⊗N is invertible with a positive determinant on a ply that is not
    folded flat or inverted)."""
    W, stretches, Vt = np.linalg.svd(F_hat)
    return W @ Vt, np.einsum("...ki,...k,...kj->...ij", Vt, stretches, Vt)
