"""Checkpoints: the committed state of a converged step, for ``fibre-dolfinx run --restart``.

What is saved. Everything the next step depends on, each part giving its own through the one
protocol ``get_state() -> {name: value}`` / ``set_state({name: value})``: the problem's
committed unknowns and the state before them (the extrapolating predictor's), the laws'
history (ℓ*² of the plastic fibres, u_n of the viscous matrix), the inertia's u_n and v_n, the
SQTR mid-edge normals, the continuation's pressure and reference volume, the tools' penalties
and the friction's u_n (:meth:`MechanicsProblem.get_state` collects them); the load path
(λ, the next increment, the converged steps: :class:`~fibre_dolfinx.stepping.LoadPath`); the
run's summary so far and what the outputs had written. A value is a fem.Function or a
(function space, local array) pair (distributed: one entry per dof block) or a number.

Keys: input indices, not coordinates and not the partition. Two builds of the same mesh on 2
ranks may partition it differently (seen in this project), so local dof numbers mean nothing
across runs. Every dof block is named by the mesh entity it belongs to, in the numbering of
the mesh *input* (the gmsh model extracted on rank 0, the same for every build):
  vertex, edge, face dofs   (entity dimension, the sorted input indices of its vertices:
                             ``mesh.geometry.input_global_indices``, k)
  cell-interior dofs        (tdim, the cell's input index: ``topology.original_cell_index``, k)
with k the dof's position on the entity (the quadrature point, for quadrature spaces). These
keys are exact integers: unlike coordinates they need no tolerance (the tabulated coordinates
of two builds differ by an ulp), and nodes at the same place (a slit, a seam) stay apart. The
owned blocks of every rank are gathered to rank 0, sorted by key and saved; a restart matches
its own keys against them (a key it does not find means another mesh: a SceneError).

File: ``OUT/checkpoint.npz`` (numpy), written by rank 0 to a temporary name and renamed, so a
stop during the write leaves the previous checkpoint. The run's step records so far (the
summary's "steps", which a restart continues) are not in it: they grow with the run, and
writing them all into every checkpoint made its cost quadratic in the run's length (the
drape's checkpoints grew to 2.9 MB; 5.8 ms of its 7 ms a checkpoint were encoding, zipping,
writing and ext4's write-out at the rename of that, measured by cProfile). Each record is
appended once, as one JSON line, to ``OUT/checkpoint.steps.<g>.jsonl`` before the checkpoint
that first holds it is renamed into place, and the checkpoint names the file, the number of
records and the file's length then: a stop during an append leaves bytes beyond that length,
which a restart ignores (and cuts off). Records are only ever appended; should an earlier
record be replaced, the records go to a new file (generation g + 1) and the old one is
deleted once the checkpoint naming the new one is in place, so the checkpoint on disk always
names a file that holds its records. Its cost (seconds and bytes per checkpoint) goes into
the summary. Limits: every rank receives the whole saved state when
restarting (fine for meshes of up to some million dofs); dof layouts with several dofs on one
edge or face (P3 and up) are refused, their order on the entity depends on its orientation.
"""

from __future__ import annotations

import io
import json
import os
import time
from pathlib import Path

import basix
import numpy as np
from dolfinx import fem
from mpi4py import MPI

from ..core import _compat
from ..core.collective import agree
from ..core.errors import SceneError
from ..core.spec import Key, Spec, integer
from ..core.writes import agreed

FILE = "checkpoint.npz"
STEPS_STEM = "checkpoint.steps"       # + .<generation>.jsonl: the step records (module doc)
VERSION = 2                  # 2: the step records in their own file (module doc)
WIDTH = 6                    # key columns: entity dimension, 4 vertex indices, position k
IGNORED = ("output", "checkpoint", "title", "description", "base_dir")   # may differ
CELLS = {"triangle": basix.CellType.triangle, "quadrilateral": basix.CellType.quadrilateral,
         "tetrahedron": basix.CellType.tetrahedron, "hexahedron": basix.CellType.hexahedron}

CHECKPOINT_SPEC: Spec = {
    "every": Key(integer(0), 1, "write the restart state (OUT/checkpoint.npz) every k converged "
                 "steps, and when a signal stops the run; 0: never"),
}


# -- keys ------------------------------------------------------------------------------------------

def block_keys(V: fem.FunctionSpace) -> np.ndarray:
    """(owned blocks, WIDTH) int64: the partition-independent name of each owned dof block of
    V (module doc)."""
    msh = V.mesh
    tdim = msh.topology.dim
    layout = V.dofmap.dof_layout
    dofmap = _compat.dofmap_array(V)
    topology = basix.topology(CELLS[msh.topology.cell_type.name])
    nv = len(topology[0])
    vertex_ids = np.asarray(msh.geometry.input_global_indices, dtype=np.int64)[
        _compat.geometry_dofmap(msh)[:, :nv]]                 # cells list vertices first
    cells = np.asarray(_compat.original_cell_index(msh), dtype=np.int64)[:len(dofmap)]
    imap = V.dofmap.index_map
    keys = np.full((imap.size_local + imap.num_ghosts, WIDTH), -2, dtype=np.int64)
    for dim in range(tdim + 1):
        for entity, vertices in enumerate(topology[dim]):
            local = layout.entity_dofs(dim, entity)
            if 0 < dim < tdim and len(local) > 1:
                raise NotImplementedError("checkpoints of spaces with several dofs per edge "
                                          "or face (their order follows the entity's "
                                          "orientation)")
            for k, dof in enumerate(local):
                rows = np.full((len(dofmap), WIDTH), -1, dtype=np.int64)
                rows[:, 0], rows[:, -1] = dim, k
                if dim < tdim:
                    rows[:, 1:1 + len(vertices)] = np.sort(vertex_ids[:, vertices], axis=1)
                else:
                    rows[:, 1] = cells
                keys[dofmap[:, dof]] = rows
    owned = keys[:imap.size_local]
    if np.any(owned[:, 0] == -2):
        raise RuntimeError("a dof block of the space is on no local cell")
    return owned


def _rows(keys: np.ndarray) -> np.ndarray:
    """Key rows as one sortable, searchable value each (a structured view)."""
    keys = np.ascontiguousarray(keys, dtype=np.int64)
    return keys.view([(f"k{i}", np.int64) for i in range(WIDTH)]).ravel()


# -- the protocol's values ------------------------------------------------------------------------

def _distributed(value) -> tuple[fem.FunctionSpace, np.ndarray] | None:
    if isinstance(value, fem.Function):
        return value.function_space, value.x.array
    if isinstance(value, tuple) and len(value) == 2 and isinstance(value[0], fem.FunctionSpace):
        return value
    return None


class Checkpoints:
    """Writes the checkpoints of one run and knows what they cost."""

    def __init__(self, out_dir: Path, comm: MPI.Comm, every: int):
        self.path, self.comm, self.every = Path(out_dir) / FILE, comm, every
        self.written, self.seconds, self.bytes, self.step = 0, 0.0, 0, None
        self._keys: dict[int, tuple[fem.FunctionSpace, np.ndarray]] = {}
        self._order: dict[int, np.ndarray | None] = {}       # rank 0: a space's key order
        # rank 0: the records in the steps file, each with the file's length after it; the
        # record itself is held, so that `is` tells a new record from an old one (an id can
        # be reused once its object is gone)
        self._steps: list[tuple[dict, int]] = []
        self._generation, self._stale = 0, False

    def _steps_path(self, generation: int) -> Path:
        return self.path.with_name(f"{STEPS_STEM}.{generation}.jsonl")

    def _append_steps(self, steps: list[dict]) -> dict:
        """Rank 0: the records not yet in the steps file appended (module doc); what the
        checkpoint says of them."""
        kept = 0
        while kept < min(len(steps), len(self._steps)) and self._steps[kept][0] is steps[kept]:
            kept += 1
        if kept < len(self._steps):                  # a record replaced: a new file
            self._generation += 1
            self._stale = True
            self._steps, kept = [], 0
        path = self._steps_path(self._generation)
        end = self._steps[-1][1] if self._steps else 0
        with open(path, "r+b" if path.exists() else "wb") as f:
            f.truncate(end)             # what a stop during an append left, unreferenced
            f.seek(end)
            for record in steps[kept:]:
                end += f.write((json.dumps(record) + "\n").encode())
                self._steps.append((record, end))
        return {"file": path.name, "count": len(self._steps), "bytes": end}

    def _stale_steps_files(self) -> None:
        """Rank 0: the steps files of earlier generations (after the checkpoint naming the
        current one is in place)."""
        if not self._stale:
            return
        self._stale = False
        for old in self.path.parent.glob(f"{STEPS_STEM}.*.jsonl"):
            if old.name != self._steps_path(self._generation).name:
                old.unlink(missing_ok=True)

    def resume(self, saved: Saved) -> None:
        """A restart goes on appending to the saved run's steps file, from its records (the
        very objects the restarted summary holds: ``RunReport.resume``)."""
        reference = saved.steps_file
        if reference is None or self.comm.rank != 0:
            return
        self._generation = int(reference["file"].split(".")[-2])
        end, self._steps = 0, []
        for record, length in zip(saved.meta["steps"], reference["lengths"], strict=True):
            end += length
            self._steps.append((record, end))

    def due(self, step: int) -> bool:
        return self.every > 0 and step % self.every == 0

    def keys(self, V: fem.FunctionSpace) -> np.ndarray:
        if id(V) not in self._keys:
            self._keys[id(V)] = (V, block_keys(V))            # the space is kept alive too
        return self._keys[id(V)][1]

    def _space_order(self, V: fem.FunctionSpace, arrays: dict, space: str) -> np.ndarray | None:
        """Rank 0: the order that sorts the gathered blocks of V by key (collective, once per
        space: keys and partition do not change during a run); the sorted keys saved."""
        if id(V) not in self._order:
            gathered = self.comm.gather(self.keys(V), root=0)
            if self.comm.rank == 0:
                keys = np.concatenate(gathered)
                order = np.argsort(_rows(keys), kind="stable")
                self._order[id(V)] = (keys[order], order)
            else:
                self._order[id(V)] = None
        if self._order[id(V)] is None:
            return None
        arrays[f"{space}/keys"] = self._order[id(V)][0]
        return self._order[id(V)][1]

    def write(self, problem, meta: dict, step: int) -> None:
        """Save problem.get_state() and `meta` (JSON-able: load path, summary, ...)."""
        t0 = time.perf_counter()
        comm = self.comm
        arrays, scalars, spaces = {}, {}, {}         # spaces: id → (name, sort order)
        for name, value in problem.get_state().items():
            distributed = _distributed(value)
            if distributed is None:
                scalars[name] = value.tolist() if isinstance(value, np.ndarray) else float(value)
                continue
            V, local = distributed
            if id(V) not in spaces:
                space = f"space{len(spaces)}"
                spaces[id(V)] = (space, self._space_order(V, arrays, space))
            space, order = spaces[id(V)]
            bs = V.dofmap.index_map_bs
            owned = np.asarray(local[:V.dofmap.index_map.size_local * bs]).reshape(-1, bs)
            gathered = comm.gather(owned, root=0)
            if comm.rank == 0:
                arrays[f"values/{name}"] = np.concatenate(gathered)[order]
                scalars[f"space_of/{name}"] = space
        size = 0
        with agreed(comm, self.path):                     # a full disk: the old one stays
            if comm.rank == 0:
                document = {k: v for k, v in meta.items() if k != "steps"}
                if "steps" in meta:
                    document["steps"] = reference = self._append_steps(meta["steps"])
                    size += reference["bytes"]
                arrays["meta"] = np.frombuffer(json.dumps(
                    {"version": VERSION, "meta": document, "scalars": scalars}).encode(),
                    dtype=np.uint8)
                tmp = self.path.with_name(self.path.name + ".tmp")
                buffer = io.BytesIO()
                np.savez(buffer, **arrays)
                try:
                    tmp.write_bytes(buffer.getvalue())
                    os.replace(tmp, self.path)            # atomic: old or new, never half
                except OSError:
                    tmp.unlink(missing_ok=True)
                    raise
                size += len(buffer.getvalue())
                self._stale_steps_files()
        self.bytes = comm.bcast(size, root=0)
        self.written += 1
        self.step = step
        self.seconds += comm.allreduce(time.perf_counter() - t0, op=MPI.MAX)

    def discard(self) -> None:
        """A fresh run: an earlier run's checkpoint in the same directory goes (a restart
        keeps it until its own first checkpoint replaces it)."""
        if self.comm.rank == 0:
            self.path.unlink(missing_ok=True)
            for old in self.path.parent.glob(f"{STEPS_STEM}.*.jsonl"):
                old.unlink(missing_ok=True)
        self.comm.barrier()

    def cost(self) -> dict:
        """What the checkpoints cost, for the summary (bytes: the last one's, its steps file
        included)."""
        return {"file": str(self.path), "every": self.every, "written": self.written,
                "last_step": self.step, "bytes": self.bytes, "seconds": self.seconds,
                "seconds_per_checkpoint": self.seconds / self.written if self.written else 0.0}


# -- restart ---------------------------------------------------------------------------------------

class Saved:
    """A checkpoint read for a restart (the same on every rank). `steps_file`: the file of its
    step records, their count and each one's length in bytes (None: a meta without steps)."""

    def __init__(self, path: Path, meta: dict, scalars: dict, arrays: dict,
                 steps_file: dict | None = None):
        self.path, self.meta, self.scalars, self.arrays = path, meta, scalars, arrays
        self.steps_file = steps_file

    @property
    def load_path(self) -> dict:
        return self.meta["load_path"]


def _read_steps(path: Path, reference: dict) -> tuple[list[dict], list[int]]:
    """The step records a checkpoint names (module doc): the first `bytes` bytes of its steps
    file, `count` lines; and each line's length. Raises ValueError when they are not there."""
    file = path.with_name(reference["file"])
    if not file.is_file():
        raise ValueError(f"its step records, {file.name}, are missing")
    with open(file, "rb") as f:
        text = f.read(reference["bytes"])
    lines = text.split(b"\n")
    if len(text) != reference["bytes"] or lines[-1] != b"" or len(lines) - 1 != reference["count"]:
        raise ValueError(f"{file.name} holds fewer step records than it names "
                         f"({reference['count']} in {reference['bytes']} bytes)")
    records = [json.loads(line) for line in lines[:-1]]
    return records, [len(line) + 1 for line in lines[:-1]]


def read(out_dir: Path, comm: MPI.Comm) -> Saved:
    """The checkpoint of a run's output directory (rank 0 reads, every rank receives); a
    missing or unreadable one is a SceneError naming --restart."""
    path = Path(out_dir) / FILE

    def load():
        if not Path(out_dir).is_dir():
            raise SceneError("--restart", str(out_dir), "not a directory (give the --out "
                             "directory of the run to continue)")
        if not path.is_file():
            raise SceneError("--restart", str(out_dir), f"no {FILE} in it (the run wrote no "
                             "checkpoint: checkpoint.every = 0, or it stopped before its first "
                             "converged step)")
        try:
            with np.load(path) as data:
                arrays = {k: data[k] for k in data.files}
            document = json.loads(arrays.pop("meta").tobytes().decode())
        except Exception as exc:            # a truncated or foreign file, whatever numpy says
            raise SceneError("--restart", str(path), f"not a readable checkpoint ({exc})") \
                from None
        if document.get("version") != VERSION:
            raise SceneError("--restart", str(path), f"checkpoint version "
                             f"{document.get('version')}, this fibre_dolfinx reads {VERSION}")
        steps_file = None
        if "steps" in document["meta"]:
            reference = document["meta"]["steps"]
            try:
                document["meta"]["steps"], lengths = _read_steps(path, reference)
            except (ValueError, OSError) as exc:   # json's errors are ValueErrors
                raise SceneError("--restart", str(path), f"not a readable checkpoint "
                                 f"({exc})") from None
            steps_file = dict(reference, lengths=lengths)
        return document, arrays, steps_file

    document, arrays, steps_file = agree(
        comm, lambda: load() if comm.rank == 0 else (None, None, None))
    document, arrays, steps_file = comm.bcast((document, arrays, steps_file), root=0)
    return Saved(path, document["meta"], document["scalars"], arrays, steps_file)


def comparable(scene: dict) -> dict:
    """The part of a validated scene a restart must not change (JSON-normalised)."""
    kept = {k: v for k, v in scene.items() if k not in IGNORED}
    return json.loads(json.dumps(kept, sort_keys=True, default=str))


def _difference(old, new, path: str = "") -> tuple[str, object, object] | None:
    if isinstance(old, dict) and isinstance(new, dict):
        for key in sorted(set(old) | set(new)):
            found = _difference(old.get(key), new.get(key), f"{path}.{key}" if path else key)
            if found:
                return found
        return None
    if isinstance(old, list) and isinstance(new, list) and len(old) == len(new):
        for i, (a, b) in enumerate(zip(old, new, strict=True)):
            found = _difference(a, b, f"{path}[{i}]")
            if found:
                return found
        return None
    return None if old == new else (path, old, new)


def check_scene(saved: Saved, scene: dict) -> None:
    """The scene of a restart must be the checkpointed run's (outputs aside)."""
    found = _difference(saved.meta["scene"], comparable(scene))
    if found:
        where, old, new = found
        raise SceneError("--restart", str(saved.path.parent), f"the scene differs from the "
                         f"checkpointed run's at {where}: {new!r} (the run had {old!r}); a "
                         "restart continues the same scene")


def restore(saved: Saved, problem) -> None:
    """Give the problem the checkpoint's state, matched to this run's dof numbering."""
    values: dict = {}
    for name, value in problem.get_state().items():      # what this problem holds
        distributed = _distributed(value)
        if distributed is None:
            if name not in saved.scalars:
                raise SceneError("--restart", str(saved.path), f"the checkpoint has no {name}")
            values[name] = saved.scalars[name]
        else:
            values[name] = _match(saved, name, distributed[0], problem.comm)
    problem.set_state(values)


def _match(saved: Saved, name: str, V: fem.FunctionSpace, comm: MPI.Comm) -> np.ndarray:
    """The saved values of `name` as a local array (owned + ghost) of V."""
    space = saved.scalars.get(f"space_of/{name}")

    def match() -> np.ndarray:
        if space is None:
            raise SceneError("--restart", str(saved.path), f"the checkpoint has no {name}")
        stored_keys = _rows(saved.arrays[f"{space}/keys"])
        stored = saved.arrays[f"values/{name}"]
        mine = _rows(block_keys(V))
        index = np.searchsorted(stored_keys, mine)
        index = np.minimum(index, len(stored_keys) - 1)
        if len(mine) and (len(stored_keys) == 0 or np.any(stored_keys[index] != mine)):
            raise SceneError("--restart", str(saved.path.parent), f"the checkpoint's mesh is "
                             f"not this scene's ({name}: a node or cell of this mesh is not in "
                             "it)")
        return stored[index]

    owned = agree(comm, match)
    f = fem.Function(V)
    f.x.array[:owned.size] = owned.ravel()
    f.x.scatter_forward()                          # ghosts from their owners
    return f.x.array.copy()
