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
                self.step_bytes = sum(f.stat().st_size for f in self.dir.glob(f"{name}*"))
                self.entries.append(self._entry(name, t))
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
        if self.kind == "vtk":
            root = ET.Element("VTKFile", type="Collection", version="1.0")
            collection = ET.SubElement(root, "Collection")
            collection.extend(self.entries)
            ET.indent(root)
            text = ET.tostring(root, encoding="unicode")
            _atomic_write(self.path, '<?xml version="1.0"?>\n' + text + "\n")
            return
        root = ET.Element("Xdmf", Version="3.0")
        domain = ET.SubElement(root, "Domain")
        series = ET.SubElement(domain, "Grid", Name=self.path.stem, GridType="Collection",
                               CollectionType="Temporal")
        series.extend(self.entries)
        ET.indent(root)
        text = ET.tostring(root, encoding="unicode")
        _atomic_write(self.path, '<?xml version="1.0"?>\n<!DOCTYPE Xdmf SYSTEM "Xdmf.dtd" []>\n'
                      + text + "\n")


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


def read_steps(path: Path) -> list[dict]:
    """A series read back through its index (rank 0, h5py): per listed step its time and, for
    XDMF, geometry, topology and {attribute name: values}; for VTK the piece file. Every file
    the index names is opened, so this fails if any listed step is unreadable, and a missing
    index is FileNotFoundError."""
    import h5py

    path = Path(path)
    kind = "vtk" if path.suffix == ".pvd" else "xdmf"
    if not path.is_file():      # a typo or a run that wrote no fields: not "no steps"
        raise FileNotFoundError(f"{path}: no such step index (a run writes NAME.xdmf or "
                                "NAME.pvd into its --out with output.fields = true)")
    out = []
    for entry in _read_entries(path, kind):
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
