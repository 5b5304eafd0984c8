"""The multi-layer element's slips in nodal tangent frames of the top ply (section 4.2).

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
"""

from __future__ import annotations

import numpy as np
from dolfinx import fem
from dolfinx import la as dla
from mpi4py import MPI

from ..core import _compat
from ..core.errors import NonConvergence, SceneError
from ..core.sparse import csr_matrix
from ..spaces.semi_quadratic import SemiQuadratic, fixed_unknowns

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
    ply's, then every ply's slip frames. `variables`: every block of the assembly as a signed
    sum [(block, sign)] of Newton's full blocks (element.py, "ply variables": d_k = u + s_k,
    w_k = s_{k+1} − s_k), or None (the same blocks)."""

    def __init__(self, blocks: list, variables: list[list[tuple[int, float]]] | None = None):
        self.blocks = blocks
        self.variables = variables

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
