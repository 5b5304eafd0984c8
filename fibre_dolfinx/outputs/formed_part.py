"""A written step of a run read back as a formed part: its deformed mesh and, per element and
per ply, the thickness, the fibre directions and the shear angle (what the structural
analysis of the part needs: ``fibre-dolfinx export``, outputs/export.py).

The run directory holds the displacement (``displacement.xdmf``: vertex values of P1 and Q1
meshes; ``displacement.pvd``: VTK Lagrange cells of P2 ones) and the cell fields
(``fields.xdmf``: per cell, at the cell's midpoint, ``thickness(_ply<k>)``,
``fibre_direction_<f>(_ply<k>)_{x,y,z}`` (the current unit direction of fibre family f),
``shear_angle(_ply<k>)``), one file per written step (step_files.py). Both series are read for
the same step; their cells are matched by the reference centroid of their corners (the two
writers need not order the cells alike: VTK writes each rank's piece with its ghost cells,
which are dropped here), nodes of VTK pieces by their original (input) index.

Plies: a multi-layer element's [[ply]] in the scene's order (ply 1 the top ply: the side of
the reference blank's +z, for a blank in a plane z = const, else of its cells' normals); a
single sheet is one ply. The element's nodes come in the order whose right-hand normal points
to the top ply's side, corner nodes first (P2 triangles: then the mid-edge nodes of edges 1-2,
2-3, 3-1, the order of VTK, CalculiX S6 and Abaqus STRI65).
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from ..core.errors import SceneError
from .step_files import read_steps, step_times

VTK_CELLS = {5: ("triangle", 1), 9: ("quadrilateral", 1), 22: ("triangle", 2),
             69: ("triangle", 2), 70: ("quadrilateral", 2)}
CORNERS = {"triangle": 3, "quadrilateral": 4}


@dataclass
class Ply:
    """One ply's cell data (m = cells): thickness [mm], fibre directions (unit, current), the
    shear angle [deg] (None where the run has no second family)."""

    name: str
    thickness: np.ndarray                 # (m,)
    direction_1: np.ndarray | None        # (m, 3)
    direction_2: np.ndarray | None        # (m, 3)
    shear_angle: np.ndarray | None        # (m,)


@dataclass
class FormedPart:
    """The deformed mesh of one written step and its plies (module doc)."""

    run: str
    step: int                             # the written step (1, 2, ...)
    load_factor: float
    reference: np.ndarray                 # (n, 3) node positions in the flat blank [mm]
    current: np.ndarray                   # (n, 3) formed node positions [mm]
    cells: np.ndarray                     # (m, k) node indices, top ply on the +normal side
    cell_type: str                        # "triangle" | "quadrilateral"
    degree: int                           # 1 or 2 (nodes per cell: 3, 6 or 4)
    plies: list[Ply] = field(default_factory=list)
    fields: dict[str, np.ndarray] = field(default_factory=dict)   # every scalar cell field

    def normals(self) -> np.ndarray:
        """(m, 3) unit normals of the formed cells at their midpoint, where the cell fields
        are: of the quadratic map for P2 triangles (its tangents at the centroid, from the P2
        basis' derivatives there), of the corners' plane or the bilinear map otherwise."""
        x = self.current[self.cells]
        if self.cell_type == "triangle" and self.degree == 2:
            # ∂x/∂ξ, ∂x/∂η at ξ = η = 1/3, nodes v0 v1 v2 m01 m12 m20
            t1 = (x[:, 1] - x[:, 0]) / 3.0 + 4.0 / 3.0 * (x[:, 4] - x[:, 5])
            t2 = (x[:, 2] - x[:, 0]) / 3.0 + 4.0 / 3.0 * (x[:, 4] - x[:, 3])
            n = np.cross(t1, t2)
        elif self.cell_type == "triangle":
            n = np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0])
        else:                                     # the centre's tangents (around: 0 1 2 3)
            n = np.cross(x[:, 2] - x[:, 0], x[:, 3] - x[:, 1])
        return n / np.linalg.norm(n, axis=1)[:, None]


def written_steps(run: Path) -> list[tuple[int, float]]:
    """(written step, load factor) of every step in the run's field files."""
    series = _displacement_index(run)
    return [(k + 1, t) for k, t in enumerate(step_times(series))]


def _displacement_index(run: Path) -> Path:
    for name in ("displacement.xdmf", "displacement.pvd"):
        if (run / name).is_file():
            return run / name
    raise SceneError("RUN_DIR", str(run), "no displacement.xdmf or displacement.pvd: not the "
                     "output directory of a run with [output] fields = true")


def read_formed_part(run: Path | str, step: int | None = None,
                     plies: list[int] | None = None) -> FormedPart:
    """The formed part of a run directory at its written step `step` (1-based; default the
    last), with the plies `plies` (1-based, the scene's order; default all)."""
    run = Path(run)
    if not run.is_dir():
        raise SceneError("RUN_DIR", str(run), "no such directory")
    index = _displacement_index(run)
    steps = written_steps(run)
    if not steps:
        raise SceneError("RUN_DIR", str(run), "the run wrote no step yet")
    if step is None:
        step = steps[-1][0]
    if not 1 <= step <= len(steps):
        listed = ", ".join(f"{k} (load factor {t:.4g})" for k, t in steps)
        raise SceneError("--step", step, f"not a written step; written: {listed}")
    load_factor = steps[step - 1][1]
    if not (run / "fields.xdmf").is_file():
        raise SceneError("RUN_DIR", str(run), "no fields.xdmf: the run wrote no cell fields "
                         "(fibre directions, thicknesses)")
    cell_step = next(iter(read_steps(run / "fields.xdmf", [load_factor])), None)
    if cell_step is None:
        raise SceneError("--step", step, "fields.xdmf has no step at load factor "
                         f"{load_factor:.6g}")
    if index.suffix == ".xdmf":
        disp, = read_steps(index, [load_factor])
        reference = _three(disp["geometry"])
        cells = np.asarray(disp["topology"], dtype=np.int64)
        current = reference + _three(disp["fields"]["displacement"])
        cell_type = "triangle" if cells.shape[1] == 3 else "quadrilateral"
        degree = 1                        # (XDMF lists a quadrilateral's nodes around it)
    else:
        reference, current, cells, cell_type, degree = _read_vtk_step(
            index.parent / ET.parse(index).getroot().findall("./Collection/DataSet")[
                step - 1].get("file"))
    # the cell fields in the order of the displacement's cells
    corners = CORNERS[cell_type]
    field_cells = np.asarray(cell_step["topology"], dtype=np.int64)
    field_centroids = _three(cell_step["geometry"])[field_cells[:, :corners]].mean(axis=1)
    centroids = reference[cells[:, :corners]].mean(axis=1)
    scale = max(float(np.ptp(reference, axis=0).max()), 1.0)
    distance, order = cKDTree(field_centroids).query(centroids)
    if len(field_cells) != len(cells) or np.any(distance > 1e-8 * scale) or \
            len(np.unique(order)) != len(order):
        raise SceneError("RUN_DIR", str(run), "the cells of fields.xdmf and of the "
                         "displacement do not match (files of different runs?)")
    values = {name: np.asarray(v)[order, 0] for name, v in cell_step["fields"].items()}
    cells = _top_up(cells, reference, cell_type, degree)
    part = FormedPart(str(run), step, load_factor, reference, current, cells, cell_type,
                      degree, fields=values)
    part.plies = _plies(values, plies)
    return part


def _three(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    return np.column_stack([x, np.zeros((len(x), 3 - x.shape[1]))]) if x.shape[1] < 3 else x


def _read_vtk_step(pvtu: Path):
    """Reference and current node positions and the cells of a VTK step (all its pieces;
    ghost cells dropped, nodes merged by their original index)."""
    root = ET.parse(pvtu).getroot()
    pieces = [pvtu.parent / p.get("Source") for p in root.iter("Piece")]
    X, U, ids, cells, types = [], [], [], [], []
    for piece in pieces:
        grid = ET.parse(piece).getroot().find("./UnstructuredGrid/Piece")

        def array(node, name=None):
            for a in node.iter("DataArray"):
                if name is None or a.get("Name") == name:
                    return np.array(a.text.split(), dtype=float)
            return None

        points = array(grid.find("Points")).reshape(-1, 3)
        point_data = grid.find("PointData")
        disp = array(point_data, "displacement").reshape(len(points), -1)
        original = array(point_data, "vtkOriginalPointIds")
        connectivity = array(grid.find("Cells"), "connectivity").astype(np.int64)
        offsets = array(grid.find("Cells"), "offsets").astype(np.int64)
        kinds = array(grid.find("Cells"), "types").astype(int)
        ghost = array(grid.find("CellData"), "vtkGhostType")
        keep = np.ones(len(offsets), dtype=bool) if ghost is None else ghost == 0
        starts = np.concatenate([[0], offsets[:-1]])
        base = sum(len(x) for x in X)
        for c in np.flatnonzero(keep):
            cells.append(connectivity[starts[c]:offsets[c]] + base)
            types.append(kinds[c])
        X.append(points)
        U.append(_three(disp))
        ids.append(original if original is not None else np.arange(len(points)) + base)
    kinds = set(types)
    if len(kinds) != 1 or next(iter(kinds)) not in VTK_CELLS:
        raise SceneError("RUN_DIR", str(pvtu), f"VTK cell types {sorted(kinds)}: one kind of "
                         "triangle or quadrilateral expected")
    cell_type, degree = VTK_CELLS[next(iter(kinds))]
    X, U, ids = np.concatenate(X), np.concatenate(U), np.concatenate(ids).astype(np.int64)
    unique, first, inverse = np.unique(ids, return_index=True, return_inverse=True)
    cells = inverse[np.array(cells)]
    if degree == 2 and cell_type == "quadrilateral":
        cells = cells[:, :8]                        # the centre node: not in S8R/CPS8
    return X[first], X[first] + U[first], cells, cell_type, degree


def _top_up(cells: np.ndarray, reference: np.ndarray, cell_type: str,
            degree: int) -> np.ndarray:
    """Cells turned where needed so that their normal points to the top ply's side: +z for a
    flat blank in a plane z = const (module doc)."""
    x = reference[cells[:, :CORNERS[cell_type]]]
    n = np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0])
    if np.ptp(reference[:, 2]) > 1e-9 * max(float(np.ptp(reference, axis=0).max()), 1.0):
        return cells                               # a curved blank: its own orientation
    flip = n[:, 2] < 0.0
    if not np.any(flip):
        return cells
    # the same cell the other way round: corners reversed from the first, and the mid-edge
    # nodes with them (edge 1-2 becomes 1-3, ...)
    if cell_type == "triangle":
        order = [0, 2, 1] + ([5, 4, 3] if degree == 2 else [])
    else:
        order = [0, 3, 2, 1] + ([7, 6, 5, 4] if degree == 2 else [])
    cells = cells.copy()
    cells[flip] = cells[flip][:, order]
    return cells


def _plies(values: dict[str, np.ndarray], selected: list[int] | None) -> list[Ply]:
    """The plies' data from the cell fields (module doc)."""
    numbers = sorted({int(m.group(1)) for name in values
                      if (m := re.fullmatch(r"thickness_ply(\d+)", name))})
    suffixes = [f"_ply{k}" for k in numbers] or [""]
    if "thickness" not in values and not numbers:
        raise SceneError("RUN_DIR", "thickness", "the run has no thickness field (a membrane, "
                         "a plane-stress sheet or a multi-layer element is exported)")
    if selected is not None:
        bad = [k for k in selected if not 1 <= k <= len(suffixes)]
        if bad:
            raise SceneError("--plies", selected, f"the run has {len(suffixes)} plies")
        suffixes = [suffixes[k - 1] for k in selected]

    def direction(family: int, suffix: str) -> np.ndarray | None:
        names = [f"fibre_direction_{family}{suffix}_{axis}" for axis in "xyz"]
        if names[0] not in values:
            return None
        d = np.column_stack([values.get(n, np.zeros(len(values[names[0]]))) for n in names])
        return d / np.linalg.norm(d, axis=1)[:, None]

    return [Ply(f"ply{suffix[4:] or 1}", values[f"thickness{suffix}"], direction(1, suffix),
                direction(2, suffix), values.get(f"shear_angle{suffix}")) for suffix in suffixes]
