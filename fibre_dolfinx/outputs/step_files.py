"""Field time series that survive any stop: one file per step and an index replaced atomically.

A single XDMF/HDF5 file kept open for the whole run loses every step when the process dies
(SIGTERM, a killed rank, the queue's SIGKILL): HDF5 writes its metadata on close, so the file
of a killed run does not open. Here each converged step goes to its own files, written and
closed before the step counts as written:

    displacement.xdmf                 the index ParaView opens: a temporal collection whose grids
                                      point into the step files (rewritten after every step)
    displacement.steps/step_000003.xdmf, .h5    step 3 alone (mesh and functions; ParaView
                                      and h5py read it on its own), as dolfinx writes it

and the index is written to a temporary file and renamed over the old one (rename is atomic on
POSIX file systems). So whatever the moment of a stop, the index lists exactly the steps whose
files are complete, and a step file that a SIGKILL cut short is listed nowhere. The same for
higher-order displacements in VTK: ``displacement.pvd`` lists ``displacement.steps/step_*.pvtu``.

`StepSeries` has the verbs of dolfinx's XDMFFile/VTKFile that :mod:`fibre_dolfinx.output` uses
(write_mesh, write_function, close); it writes a step once every expected function of that time
has arrived. `resume(t)` continues a series of a restarted run (steps after t are dropped).
`read_steps` reads a series back (h5py, rank 0) the way a reader of the index would.

Cost: every step file holds the mesh again (geometry and topology, about the size of a P1
displacement), the price of step files that stand alone.
"""

from __future__ import annotations

import contextlib
import copy
import errno
import os
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
from mpi4py import MPI

from ..core import _compat
from ..core.errors import OutputError
from ..core.writes import NO_SPACE, agreed, hdf5_quiet

MARGIN = 64 * 1024            # bytes: a step's index and HDF5's metadata, beyond its values
TIME_TOL = 1e-12              # steps at load factors this close are the same step


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    try:
        tmp.write_text(text)
        os.replace(tmp, path)
    except OSError:
        tmp.unlink(missing_ok=True)
        raise


class StepSeries:
    """A time series written one file per step (see module doc), collectively."""

    def __init__(self, comm: MPI.Comm, path: Path, expected: list[str]):
        self.comm, self.path = comm, Path(path)
        self.kind = "vtk" if self.path.suffix == ".pvd" else "xdmf"
        self.dir = self.path.with_name(self.path.stem + ".steps")
        self.expected = list(expected)
        self.mesh = None
        self.pending: dict[str, object] = {}
        self.pending_time: float | None = None
        self.entries: list[ET.Element] = []        # rank 0: the index's grids / datasets
        self.texts: list[str] = []                 # rank 0: each entry as the index spells it
        self.count = 0                             # steps written
        self.step_bytes = 0                        # the size of the last step's files
        self.started = False

    # -- the XDMFFile/VTKFile verbs ----------------------------------------------------------------
    def write_mesh(self, msh) -> None:
        self.mesh = msh

    def write_function(self, function, t: float) -> None:
        """Keep the function for time t; the step is written when all expected ones are in."""
        if self.pending and abs(t - self.pending_time) > TIME_TOL:
            self._flush()                # a new time before the last one was complete
        self.pending[function.name] = function
        self.pending_time = t
        if set(self.expected) <= set(self.pending):
            self._flush()

    def close(self) -> None:
        if self.pending:
            self._flush()

    # -- restart -------------------------------------------------------------------------------
    def resume(self, t_last: float) -> None:
        """Continue the series in place: keep the indexed steps up to time t_last, drop the
        later ones (a restart repeats them)."""
        if self.comm.rank == 0:
            self.entries = [e for e in _read_entries(self.path, self.kind)
                            if _entry_time(e) <= t_last + TIME_TOL]
            self.texts = [_entry_text(e, self.kind) for e in self.entries]
            keep = {_entry_step(e, self.kind) for e in self.entries}
            if self.dir.is_dir():
                for file in self.dir.iterdir():
                    if file.name.startswith("step_") and file.name.split(".")[0][:11] not in keep:
                        file.unlink()
            self._write_index()
        self.count = self.comm.bcast(len(self.entries), root=0)
        self.started = True

    # -- writing ---------------------------------------------------------------------------------
    def _start(self) -> None:
        """A fresh series: the step files of an earlier run in the same place go."""
        if self.comm.rank == 0:
            if self.dir.exists():
                shutil.rmtree(self.dir)
            self.dir.mkdir(parents=True)
        self.comm.barrier()
        self.started = True

    def _flush(self) -> None:
        if not self.started:
            self._start()
        if self.comm.rank == 0:
            self.dir.mkdir(parents=True, exist_ok=True)
        self.comm.barrier()
        t, functions = self.pending_time, list(self.pending.values())
        self.pending, self.pending_time = {}, None
        name = f"step_{self.count + 1:06d}"
        data = self.dir / (f"{name}.h5" if self.kind == "xdmf" else f"{name}.pvd")
        step = None
        need = self._bytes_needed(functions)
        with agreed(self.comm, data):
            # parallel HDF5 sees a full disk on some ranks only and the others wait for them
            # inside the write: the free space is checked before, by every rank together
            if self.comm.rank == 0:
                free = shutil.disk_usage(self.dir).free
                if free < need:
                    raise OSError(errno.ENOSPC, f"{NO_SPACE} ({free / 1e3:.0f} kB free, a "
                                  f"step takes ~{need / 1e3:.0f} kB)")
        try:
            with agreed(self.comm, data), hdf5_quiet():
                try:
                    if self.kind == "xdmf":
                        step = _compat.xdmf_file(self.comm, str(self.dir / f"{name}.xdmf"))
                        step.write_mesh(self.mesh)
                        for f in functions:
                            step.write_function(f, t)
                    else:
                        step = _compat.vtk_file(self.comm, str(self.dir / f"{name}.pvd"))
                        step.write_function(functions, t)
                    step.close()           # collective: the step's data is on disk now
                except RuntimeError:
                    if step is not None:   # HDF5's handles released, quietly, once
                        with contextlib.suppress(RuntimeError):
                            step.close()
                    raise
        except OutputError:                # the step is listed nowhere: its files go
            if self.comm.rank == 0:
                for file in self.dir.glob(f"{name}*"):
                    file.unlink(missing_ok=True)
            raise
        self.count += 1
        with agreed(self.comm, self.path):
            if self.comm.rank == 0:
                # XDMF: its two files by name (a glob of the growing folder cost more)
                files = ((data, data.with_suffix(".xdmf")) if self.kind == "xdmf"
                         else self.dir.glob(f"{name}*"))     # VTK: .pvd, .pvtu and pieces
                self.step_bytes = sum(f.stat().st_size for f in files)
                entry = self._entry(name, t)
                self.entries.append(entry)
                self.texts.append(_entry_text(entry, self.kind))
                self._write_index()

    def _bytes_needed(self, functions: list) -> int:
        """What the next step file takes on disk: the last one's size, or before the first,
        the functions' and the mesh's values as 8-byte numbers; plus the index and a margin."""
        if self.step_bytes:
            return int(1.1 * self.step_bytes) + MARGIN
        values = 0
        for f in functions:
            V = f.function_space
            values += V.dofmap.index_map.size_global * V.dofmap.index_map_bs
        if self.mesh is not None:
            topology = self.mesh.topology
            cells = topology.index_map(topology.dim).size_global
            values += 3 * self.mesh.geometry.index_map().size_global
            values += cells * self.mesh.ufl_cell().num_vertices()
        return 8 * values + MARGIN

    def _entry(self, name: str, t: float) -> ET.Element:
        """The index's element for one step, from the step's own index file."""
        prefix = self.dir.name + "/"
        if self.kind == "vtk":
            dataset = ET.parse(self.dir / f"{name}.pvd").getroot().find("./Collection/DataSet")
            dataset.set("file", prefix + dataset.get("file"))
            dataset.set("timestep", repr(float(t)))
            return dataset
        domain = ET.parse(self.dir / f"{name}.xdmf").getroot().find("Domain")
        mesh = domain.find("./Grid[@GridType='Uniform']")
        grid = ET.Element("Grid", Name=name, GridType="Uniform")
        for part in (mesh.find("Topology"), mesh.find("Geometry")):
            grid.append(part)
        ET.SubElement(grid, "Time", Value=repr(float(t)))
        for collection in domain.findall("./Grid[@GridType='Collection']"):
            for attribute in collection.iter("Attribute"):
                grid.append(attribute)
        for item in grid.iter("DataItem"):
            item.text = prefix + item.text.strip()
        return grid

    def _write_index(self) -> None:
        """The index of the steps so far, replaced atomically. Each entry is spelt once, when
        its step is written (`texts`): re-serialising every entry at every step made the index
        quadratic in the run's length (2.7 s of a 31 s McKibben run of 80 steps, measured);
        the text is ElementTree's indented serialisation of the whole index, to the byte."""
        _atomic_write(self.path, index_text(self.path.stem, self.kind, self.texts))


#: an index's entries sit at this depth (VTKFile/Collection/DataSet, Xdmf/Domain/Grid/Grid)
_DEPTH = {"vtk": 2, "xdmf": 3}
_PLACEHOLDER = "fibre_dolfinx_entries"


def _skeleton(stem: str, kind: str, entries: list[ET.Element]) -> ET.Element:
    """The index's root element with these entries."""
    if kind == "vtk":
        root = ET.Element("VTKFile", type="Collection", version="1.0")
        ET.SubElement(root, "Collection").extend(entries)
        return root
    root = ET.Element("Xdmf", Version="3.0")
    domain = ET.SubElement(root, "Domain")
    ET.SubElement(domain, "Grid", Name=stem, GridType="Collection",
                  CollectionType="Temporal").extend(entries)
    return root


def _document(kind: str, text: str) -> str:
    head = '<?xml version="1.0"?>\n'
    if kind == "xdmf":
        head += '<!DOCTYPE Xdmf SYSTEM "Xdmf.dtd" []>\n'
    return head + text + "\n"


def _entry_text(entry: ET.Element, kind: str) -> str:
    """One entry as ElementTree's indentation of the whole index spells it (its tail, which
    depends on its place, left out)."""
    entry = copy.deepcopy(entry)
    ET.indent(entry, level=_DEPTH[kind])
    entry.tail = None
    return ET.tostring(entry, encoding="unicode")


def index_text(stem: str, kind: str, texts: list[str]) -> str:
    """The index file of the entries spelt `texts` (_entry_text): the skeleton serialised
    around one placeholder entry, which the entries replace, joined at their depth."""
    if not texts:
        root = _skeleton(stem, kind, [])
        ET.indent(root)
        return _document(kind, ET.tostring(root, encoding="unicode"))
    root = _skeleton(stem, kind, [ET.Element(_PLACEHOLDER)])
    ET.indent(root)
    head, placeholder, tail = ET.tostring(root, encoding="unicode").partition(
        f"<{_PLACEHOLDER} />")
    assert placeholder, "the placeholder is spelt as ElementTree writes an empty element"
    joint = "\n" + "  " * _DEPTH[kind]
    return _document(kind, head + joint.join(texts) + tail)


def _read_entries(path: Path, kind: str) -> list[ET.Element]:
    if not path.is_file():
        return []
    root = ET.parse(path).getroot()
    if kind == "vtk":
        return root.findall("./Collection/DataSet")
    return root.findall("./Domain/Grid[@GridType='Collection']/Grid")


def _entry_time(entry: ET.Element) -> float:
    if entry.tag == "DataSet":
        return float(entry.get("timestep"))
    return float(entry.find("Time").get("Value"))


def _entry_step(entry: ET.Element, kind: str) -> str:
    """The step file stem (step_000003) an index entry points to."""
    if kind == "vtk":
        return Path(entry.get("file")).name[:11]
    return entry.get("Name")


def _index_entries(path: Path) -> tuple[str, list[ET.Element]]:
    path = Path(path)
    if not path.is_file():      # a typo or a run that wrote no fields: not "no steps"
        raise FileNotFoundError(f"{path}: no such step index (a run writes NAME.xdmf or "
                                "NAME.pvd into its --out with output.fields = true)")
    kind = "vtk" if path.suffix == ".pvd" else "xdmf"
    return kind, _read_entries(path, kind)


def step_times(path: Path) -> list[float]:
    """The times (load factors) of the steps a series' index lists, in order, from the index
    alone (no step file opened)."""
    return [_entry_time(entry) for entry in _index_entries(path)[1]]


def read_steps(path: Path, times: list[float] | None = None) -> list[dict]:
    """A series read back through its index (rank 0, h5py): per listed step its time and, for
    XDMF, geometry, topology and {attribute name: values}; for VTK the piece file. `times`:
    only the steps at these times (to TIME_TOL; a reader of one step of a long run opens one
    step's files, not every step's). Every file of a step read is opened, so this fails if
    any of them is unreadable, and a missing index is FileNotFoundError."""
    import h5py

    path = Path(path)
    kind, entries = _index_entries(path)
    if times is not None:
        entries = [e for e in entries
                   if any(abs(_entry_time(e) - t) <= TIME_TOL for t in times)]
    out = []
    for entry in entries:
        if kind == "vtk":
            file = path.parent / entry.get("file")
            out.append({"time": _entry_time(entry), "file": file,
                        "text": file.read_text()})
            continue

        def data(item: ET.Element) -> np.ndarray:
            name, _, dataset = item.text.strip().partition(":")
            with h5py.File(path.parent / name, "r") as f:
                return f[dataset][...]

        step = {"time": _entry_time(entry), "name": entry.get("Name"),
                "topology": data(entry.find("./Topology/DataItem")),
                "geometry": data(entry.find("./Geometry/DataItem")), "fields": {}}
        for attribute in entry.findall("Attribute"):
            step["fields"][attribute.get("Name")] = data(attribute.find("DataItem"))
        out.append(step)
    return out
