"""The semi-quadratic triangle (SQTR, section 3.3.3) as a prolongation of vector P2.

The thesis' element has linear corner displacements and, per edge, one extra in-plane
displacement α_e of the mid-edge node normal to the edge, measured from the mean motion of the
edge's corners (fig. 3.7b); out of the element plane it is linear. basix/dolfinx 0.5 cannot
give this space as a conforming element (it needs a per-cell basis transformation),
so it is the image of a prolongation T of reduced unknowns q = (corner displacements, α_e):

    u_corner = q_corner,        u_mid(e) = ½ (q_i + q_j) + α_e n_e          (T, full ← reduced)

with n_e the unit in-plane normal of edge e = (i, j). The solver works on q with Tᵀ·K·T
(PETSc PtAP) and Tᵀ·R (:class:`fibre_dolfinx.solver.SNESSolver`); the displacement Function
stays the full P2 field, so forms, outputs and probes are unchanged. The left inverse L
(reduced ← full, L·T = I),

    q_corner = u_corner,        α_e = n_e · (u_mid − ½ (u_i + u_j)),

gives q of a displacement in the space and the work-consistent nodal forces Lᵀ·Tᵀ·R on the full
P2 nodes (reactions): for every virtual displacement δu = T·δq, (LᵀTᵀR)·δu = R·δu.

Normals. Let o_c be the unit outward normal of edge e in the plane of cell c (perpendicular to
the edge, pointing away from c's third vertex). n_e = (o_1 − o_2)/|o_1 − o_2| for the two cells
at an interior edge, o_1 at a boundary edge. In the plane o_2 = −o_1 and n_e is the edge
normal. On a membrane, where two cells meet at an angle, n_e is perpendicular to the edge and
lies in the plane that bisects the two cells: the mid-edge node moves, relative to its corners,
neither along the edge nor out of that mean plane, so the element stays linear out of plane.
Cell orientations do not enter.

The in-plane variant (``tangential=True``, the top ply of the multi-layer element, section
4.2: "quadratic in-plane, linear out-of-plane", 15 unknowns per triangle) admits the mid-edge
motion along the edge too:

    u_mid(e) = ½ (q_i + q_j) + α_e n_e + β_e t_e,      β_e = t_e · (u_mid − ½ (u_i + u_j)),

t_e the unit edge tangent (corner i to corner j): quadratic in the element plane, still linear
out of it (the QTR membrane of fig. 3.7b before its tangential mid-edge motion is suppressed).

The free variant (``free=True``, the top ply of ML_P2: a laminate with [bending], whose
curvature needs the mid-edge nodes out of the plane too, 18 unknowns per triangle) admits every
mid-edge motion, along the global axes e_c:

    u_mid(e) = ½ (q_i + q_j) + a_e,        a_e = u_mid − ½ (u_i + u_j),

which is vector P2 itself in hierarchical form (T is invertible). Its directions do not follow
the deformation, and a support fixing component c of a mid-edge node fixes a_e,c alone.

Large rotations. Like the thesis' element, whose mid-edge displacement is defined in the
current element plane, n_e follows the deformation: the problem calls update(u) after every
converged step, which rebuilds n_e, T and L at the corners' current positions, and the solver
adds T·Δq to the last converged displacement (u = u_n + T_n·Δq). With a fixed reference n_e a
rigid rotation by 90° would turn the admitted mid-edge motion tangential and the element would
lock (tests/test_elements_sqtr.py).
"""

from __future__ import annotations

import numpy as np
from dolfinx import fem
from dolfinx import la as dla
from dolfinx import mesh as dmesh
from petsc4py import PETSc

from ..core import _compat
from ..core.errors import SceneError
from ..core.sparse import csr_matrix

EDGE_VERTICES = ((1, 2), (0, 2), (0, 1))   # basix P2 triangle: local dof 3 + e sits on edge e


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=1)[:, None]


class SemiQuadratic:
    """Prolongation T (full P2 ← reduced SQTR unknowns) and its left inverse L for vector P2 on
    triangles, in the plane (bs = 2) or on a membrane in 3D (bs = 3); `tangential`: the
    in-plane variant (α_e, β_e per mid-edge node), `free`: the free variant (a_e, bs per
    mid-edge node; it is `tangential` too: in-plane motion admitted), see the module doc."""

    def __init__(self, V: fem.FunctionSpace, tangential: bool = False, free: bool = False):
        msh = V.mesh
        self.V, self.comm = V, msh.comm
        self.tangential = tangential or free
        self.free = free
        bs = self.bs = V.dofmap.index_map_bs
        # reduced unknowns per mid-edge node
        self.k = bs if free else 2 if tangential else 1
        imap = V.dofmap.index_map
        n_owned, n_local = imap.size_local, imap.size_local + imap.num_ghosts
        cells = _compat.dofmap_array(V)                          # (cells, 6) P2 node blocks
        x = V.tabulate_dof_coordinates()[:, :bs]

        corner = np.zeros(n_local, dtype=bool)
        corner[cells[:, :3].ravel()] = True
        ends = np.full((n_local, 2), -1, dtype=np.int64)         # corner blocks of each edge
        for e, (a, b) in enumerate(EDGE_VERTICES):
            ends[cells[:, 3 + e]] = np.column_stack([cells[:, a], cells[:, b]])
        self.corner, self.ends, self.cells, self.reference = corner, ends, cells, x
        self.mid, self.n_owned = np.flatnonzero(~corner), n_owned
        self.normal = np.zeros((n_local, bs))
        self.tangent = np.zeros((n_local, bs))
        self._check_ghosting()

        # reduced numbering: bs unknowns per corner node, one (α) or two (α, β) per mid-edge node
        counts = np.where(corner, bs, self.k)
        local_start = np.concatenate([[0], np.cumsum(counts[:n_owned])[:-1]]).astype(np.int64)
        self.size = int(counts[:n_owned].sum())                  # owned reduced unknowns
        offset = self.comm.exscan(self.size) or 0
        start = dla.vector(imap, 1)
        start.array[:n_owned] = offset + local_start
        start.scatter_forward()                                  # ghosts: the owner's numbers
        self.local_start = local_start
        self.start = np.rint(start.array).astype(np.int64)       # global, owned + ghost nodes
        self.full_global = imap.local_to_global(np.arange(n_local, dtype=np.int32)).astype(
            np.int64)
        self.T = self.L = None
        self.update()

    def update(self, u: fem.Function | None = None) -> None:
        """n_e, T and L at the configuration X + u (the reference configuration without u)."""
        x = self.reference if u is None else self.reference + u.x.array.reshape(-1, self.bs)
        self.normal[self.mid] = self._edge_normals(x)[self.mid]
        i, j = self.ends[self.mid].T
        self.tangent[self.mid] = _unit(x[j] - x[i])
        for M in (self.T, self.L):
            if M is not None:
                M.destroy()
        self.T, self.L = self._prolongation(), self._restriction()

    def get_state(self) -> dict:
        """The mid-edge normals n_e of the last converged configuration (checkpoint), one
        vector per P2 node block (zero at the corners); the in-plane variant also its edge
        tangents (its second mid-edge direction)."""
        state = {"edge_normals": (self.V, self.normal.ravel())}
        if self.tangential:
            state["edge_tangents"] = (self.V, self.tangent.ravel())
        return state

    def set_state(self, values: dict) -> None:
        """n_e (and the tangents) from a checkpoint, and T, L built on them (as update() would
        have)."""
        self.normal[self.mid] = np.asarray(values["edge_normals"]).reshape(-1, self.bs)[self.mid]
        if self.tangential:
            self.tangent[self.mid] = np.asarray(values["edge_tangents"]).reshape(
                -1, self.bs)[self.mid]
        for M in (self.T, self.L):
            if M is not None:
                M.destroy()
        self.T, self.L = self._prolongation(), self._restriction()

    def _edge_normals(self, x: np.ndarray) -> np.ndarray:
        """n_e ∝ o_1 − o_2 per mid-edge node: o_c is the unit outward normal of edge e in the
        plane of cell c (perpendicular to the edge, away from the opposite vertex). In the plane
        o_2 = −o_1, so n_e is the edge normal; at a fold it bisects the two cells. No cell
        orientation enters (the vertex order of dolfinx cells is not a surface orientation).
        Only corner positions are used: the edges are the straight lines between corners."""
        cells = self.cells
        total = np.zeros_like(x)
        first = np.zeros_like(x)            # o of the edge's first cell: a fold's fallback
        for e, (a, b) in enumerate(EDGE_VERTICES):
            m = cells[:, 3 + e]
            t = _unit(x[cells[:, b]] - x[cells[:, a]])
            away = 0.5 * (x[cells[:, a]] + x[cells[:, b]]) - x[cells[:, e]]   # e: opposite
            outward = _unit(away - np.einsum("ij,ij->i", away, t)[:, None] * t)
            mine = self.first_cell[m] == np.arange(len(cells))
            sign = np.where(mine, 1.0, -1.0)
            np.add.at(total, m, sign[:, None] * outward)
            first[m[mine]] = outward[mine]
        # two cells folded flat onto each other (a wrinkle's crest in a drape) have o_1 = o_2:
        # no bisecting plane; the first cell's in-plane normal keeps the element defined
        folded = np.linalg.norm(total, axis=1) < 1e-6
        total[folded] = first[folded]
        total[self.corner] = 1.0                                   # unused; avoids 0/0
        return _unit(total)

    def _check_ghosting(self) -> None:
        """Both cells of an owned interior edge are local (shared-facet ghosting), so that
        every owner sees the whole mean plane of its edges; also numbers each edge's cells."""
        cells, n_local = self.cells, len(self.corner)
        count = np.zeros(n_local, dtype=int)
        self.first_cell = np.full(n_local, len(cells))
        for e in range(3):
            np.add.at(count, cells[:, 3 + e], 1)
            np.minimum.at(self.first_cell, cells[:, 3 + e], np.arange(len(cells)))
        msh = self.V.mesh
        msh.topology.create_connectivity(1, 2)
        boundary = fem.locate_dofs_topological(self.V, 1, dmesh.exterior_facet_indices(
            msh.topology))
        interior = np.ones(n_local, dtype=bool)
        interior[boundary] = False
        owned = self.mid[self.mid < self.n_owned]
        if np.any(interior[owned] & (count[owned] < 2)):
            raise RuntimeError("SQTR: an interior edge sees one cell only on its owner rank")

    # -- matrices ------------------------------------------------------------------------------
    def _prolongation(self) -> PETSc.Mat:
        """T: rows = owned full dofs (V's unrolled numbering), columns = reduced unknowns."""
        bs, start = self.bs, self.start
        blocks = np.arange(self.n_owned)
        corner, mid = blocks[self.corner[blocks]], blocks[~self.corner[blocks]]
        i, j = self.ends[mid].T
        rows, cols, vals = [], [], []
        directions = self.directions(mid)                       # (m, bs, k)
        for c in range(bs):
            rows += [corner * bs + c] + [mid * bs + c] * 2
            cols += [start[corner] + c, start[i] + c, start[j] + c]
            vals += [np.ones(len(corner)), np.full(len(mid), 0.5), np.full(len(mid), 0.5)]
            for d in range(self.k):
                weight = directions[:, c, d]
                # the free variant's axes: one each (the others keep the pattern of any n_e)
                keep = weight != 0.0 if self.free else slice(None)
                rows.append(mid[keep] * bs + c)
                cols.append(start[mid[keep]] + d)
                vals.append(weight[keep])
        return csr_matrix(self.comm, (self.n_owned * bs, self.size),
                          *(np.concatenate(a) for a in (rows, cols, vals)))

    def _restriction(self) -> PETSc.Mat:
        """L: rows = owned reduced unknowns, columns = full dofs; L·T = I."""
        bs, g, first = self.bs, self.full_global, self.local_start
        blocks = np.arange(self.n_owned)
        corner, mid = blocks[self.corner[blocks]], blocks[~self.corner[blocks]]
        i, j = self.ends[mid].T
        rows, cols, vals = [], [], []
        directions = self.directions(mid)                       # (m, bs, k)
        for c in range(bs):
            rows.append(first[corner] + c)
            cols.append(g[corner] * bs + c)
            vals.append(np.ones(len(corner)))
            for d in range(self.k):
                keep = directions[:, c, d] != 0.0 if self.free else slice(None)
                n = directions[keep, c, d]
                mid_d, i_d, j_d = mid[keep], i[keep], j[keep]
                rows += [first[mid_d] + d] * 3
                cols += [g[mid_d] * bs + c, g[i_d] * bs + c, g[j_d] * bs + c]
                vals += [n, -0.5 * n, -0.5 * n]
        return csr_matrix(self.comm, (self.size, self.n_owned * bs),
                          *(np.concatenate(a) for a in (rows, cols, vals)))

    # -- supports ------------------------------------------------------------------------------
    def dirichlet(self, bcs: list) -> ReducedDirichlet | InPlaneDirichlet:
        return InPlaneDirichlet(self, bcs) if self.tangential else ReducedDirichlet(self, bcs)

    def directions(self, blocks: np.ndarray) -> np.ndarray:
        """(m, bs, k): the directions of the reduced mid-edge unknowns of these node blocks."""
        if self.free:
            return np.broadcast_to(np.eye(self.bs), (len(blocks), self.bs, self.bs))
        if self.tangential:
            return np.stack([self.normal[blocks], self.tangent[blocks]], axis=2)
        return self.normal[blocks][:, :, None]


def fixed_unknowns(directions: np.ndarray, constrained: np.ndarray, where: np.ndarray,
                   tol: float = 1e-8) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Which reduced unknowns of a node a support fixes, and by which weights of its target.

    A node's motion relative to its base is D·a (D = `directions` (m, bs, k): the directions of
    its k reduced unknowns a); a support prescribes the components `constrained` (m, bs) of that
    motion: M·a = r with M = D restricted to those rows. Each direction j with a non-zero column
    of M is fixed, by least squares over the fixed ones: a_J = pinv(M_J)·r, which is exact for
    a target the node can reach (every prescribed rigid or linear motion). A direction along
    which nothing is prescribed stays free. A support that fixes a combination of two directions
    only (M_J of deficient rank) cannot be expressed by fixing unknowns: a SceneError naming the
    node (`where`: its coordinates (m, 3)).
    Returns (node index (f,), direction (f,), weights (f, bs)): a_j = weights · r."""
    m, bs, k = directions.shape
    M = directions * constrained[:, :, None]
    active = np.linalg.norm(M, axis=1) > tol                       # (m, k)
    nodes, dirs, weights = [], [], []
    for pattern in {tuple(p) for p in active.tolist()}:
        J = [j for j in range(k) if pattern[j]]
        if not J:
            continue
        rows = np.flatnonzero((active == np.array(pattern)).all(axis=1))
        sub = M[rows][:, :, J]                                     # (r, bs, |J|)
        singular = np.linalg.svd(sub, compute_uv=False)
        bad = singular[:, -1] < tol * singular[:, 0]
        if np.any(bad):
            raise SceneError("bc", np.round(where[rows[np.argmax(bad)]], 6).tolist(),
                             "a support fixes only a combination of a node's in-plane "
                             "unknowns there: prescribe both in-plane components (or none)")
        pinv = np.linalg.pinv(sub)                                 # (r, |J|, bs)
        for col, j in enumerate(J):
            nodes.append(rows)
            dirs.append(np.full(len(rows), j))
            weights.append(pinv[:, col, :])
    if not nodes:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros((0, bs))
    return np.concatenate(nodes), np.concatenate(dirs), np.concatenate(weights)


def _constrained_corners(space: SemiQuadratic, bcs: list) -> tuple:
    """(constrained (nodes, bs) mask of the full P2 dofs, the local reduced rows of the owned
    constrained corner components, their full dof indices): what both Dirichlet maps start
    from (a constrained corner component is its own reduced unknown)."""
    bs, n_owned = space.bs, space.n_owned
    constrained = np.zeros(len(space.corner) * bs, dtype=bool)
    for bc in bcs:
        constrained[bc.dof_indices()[0]] = True
    constrained = constrained.reshape(-1, bs)
    blocks, components = np.nonzero(constrained[:n_owned] & space.corner[:n_owned, None])
    corner_rows = space.local_start[blocks] + components
    return constrained, corner_rows, (blocks * bs + components).astype(np.int64)


class ReducedDirichlet:
    """The scene's supports (Dirichlet conditions on full P2 dofs) on the reduced unknowns.

    A constrained corner component is its own reduced unknown. The α_e of an edge whose mid-edge
    node has constrained components is fixed by the component c most nearly along n_e:
    α_e = (g_mid,c − ½(u_i,c + u_j,c)) / n_e,c with the corners at their target values, so the
    mid-edge node reaches g in that component; the other constrained components follow from the
    corners (a straight edge moved by a linear or rigid motion has α_e = 0)."""

    def __init__(self, space: SemiQuadratic, bcs: list):
        self.space, self.bcs = space, bcs
        bs, n_owned = space.bs, space.n_owned
        constrained, corner_rows, self.corner_dofs = _constrained_corners(space, bcs)
        owned = constrained[:n_owned]
        # mid-edge nodes with constraints: fix α_e by the constrained component most along n_e
        mid = np.flatnonzero(owned.any(axis=1) & ~space.corner[:n_owned])
        along = np.where(owned[mid], np.abs(space.normal[mid]), -1.0)
        c = np.argmax(along, axis=1)
        normal = space.normal[mid, c]
        i, j = space.ends[mid].T
        free_alpha = np.abs(normal) < 1e-8      # constrained only across n_e: from the corners
        covered = (constrained[i] | ~owned[mid]).all(axis=1) & (
            constrained[j] | ~owned[mid]).all(axis=1)
        if np.any(free_alpha & ~covered):
            where = space.V.tabulate_dof_coordinates()[mid[free_alpha & ~covered][0]]
            raise SceneError("bc", where.tolist(), "SQTR: a support on a mid-edge node needs "
                             "its edge's corners supported in the same components")
        keep = ~free_alpha
        mid, c, normal, i, j = mid[keep], c[keep], normal[keep], i[keep], j[keep]
        # local reduced indices: the constrained corner components, then the fixed α_e
        self.rows = np.concatenate([corner_rows, space.local_start[mid]]).astype(np.int32)
        self.mid_dofs = np.column_stack([mid * bs + c, i * bs + c, j * bs + c]).astype(np.int64)
        self.mid_normal = normal

    def targets(self, u_local: np.ndarray, base_local: np.ndarray) -> np.ndarray:
        """Targets of the reduced increments of self.rows: g − u_n at the corners, and α_e of
        the increment g − u_n at the mid-edge nodes (owned + ghost arrays)."""
        target = u_local.copy()
        _compat.set_bc(target, self.bcs)                        # g at every constrained dof
        target -= base_local
        m, i, j = self.mid_dofs.T
        alpha = (target[m] - 0.5 * (target[i] + target[j])) / self.mid_normal
        return np.concatenate([target[self.corner_dofs], alpha])


class InPlaneDirichlet:
    """The scene's supports on the reduced unknowns of the in-plane variant: a constrained
    corner component is its own reduced unknown; a mid-edge node's (α_e, β_e) are fixed as
    :func:`fixed_unknowns` says from the constrained components of its motion relative to the
    mean of its corners, with the corners at their targets (a straight edge moved by a linear or
    rigid motion: α = β = 0)."""

    def __init__(self, space: SemiQuadratic, bcs: list):
        self.space, self.bcs = space, bcs
        bs, n_owned = space.bs, space.n_owned
        constrained, corner_rows, self.corner_dofs = _constrained_corners(space, bcs)
        owned = constrained[:n_owned]
        mid = np.flatnonzero(owned.any(axis=1) & ~space.corner[:n_owned])
        where = space.V.tabulate_dof_coordinates()[mid]
        node, direction, self.weights = fixed_unknowns(space.directions(mid), owned[mid], where)
        mid = mid[node]
        i, j = space.ends[mid].T
        self.rows = np.concatenate([corner_rows, space.local_start[mid] + direction]).astype(
            np.int32)
        c = np.arange(bs)
        self.mid_dofs = [(mid[:, None] * bs + c), (i[:, None] * bs + c), (j[:, None] * bs + c)]

    def targets(self, u_local: np.ndarray, base_local: np.ndarray) -> np.ndarray:
        """Targets of the reduced increments of self.rows (owned + ghost arrays)."""
        target = u_local.copy()
        _compat.set_bc(target, self.bcs)
        target -= base_local
        m, i, j = self.mid_dofs
        relative = target[m] - 0.5 * (target[i] + target[j])           # (f, bs)
        return np.concatenate([target[self.corner_dofs],
                               np.einsum("fc,fc->f", self.weights, relative)])
