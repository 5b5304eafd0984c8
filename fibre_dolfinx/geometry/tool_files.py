"""Tool surfaces from files: triangle meshes read by gmsh (.msh, .stl) and CAD models (.step,
.stp, .iges, .igs, .brep) meshed by gmsh's OpenCASCADE kernel.

A CAD tool is meshed on every rank alike (the same file and options give the same triangles)
with Frontal-Delaunay triangles no longer than `size` [mm] and, with `curvature_points` = N,
about N triangle edges per full turn of a curved face (gmsh's Mesh.MeshSizeFromCurvature): a
face of radius ρ meshed so has a chordal deviation of about ρ (1 − cos(π/N)), 0.85 % of ρ for
N = 24. The deviation of the meshed surface from the CAD is measured, not estimated: the
centroid and the edge midpoints of every triangle on a curved face are projected onto it
(``gmsh.model.getClosestPoint``, OpenCASCADE's exact projection, about 70 µs a point) and the
largest and the RMS distance are reported (``CadMesh``); the vertices lie on the CAD by
construction, and triangles on planar faces lie in them. A
`max_deviation` refuses a mesh that is coarser than that. Lengths: STEP and IGES carry their
unit and OpenCASCADE converts them to its default, millimetres (gmsh 4.8's
Geometry.OCCTargetUnit cannot be set for IGES: "Could not set OpenCASCADE target unit"); BREP
has none and is taken as mm.

Every way a file can fail to be a tool is a :class:`SceneError` naming the field and the file
(not found, unreadable, empty, not in the format its suffix says, cut short, holding no
surface, or random bytes on which gmsh fails to decode its own message), raised where the
scene is read, before anything is compiled; OpenCASCADE's own chatter, which it writes to the
process's standard output, is silenced while a file is read.

``merge_file`` is the one reader of gmsh mesh files: the blank's ``[mesh] file`` uses it too.
"""

from __future__ import annotations

import contextlib
import functools
import math
import os
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from ..core.errors import SceneError
from ..core.gmsh_sigint import keep_sigint_from_gmsh
from .triangulated import TriangulatedSurface, gmsh_triangles, orient_triangles

CAD_FORMATS = {".step": "STEP", ".stp": "STEP", ".iges": "IGES", ".igs": "IGES",
               ".brep": "BREP"}
MESH_FORMATS = {".msh": "gmsh mesh", ".stl": "STL"}
TOOL_FILE_SUFFIXES = (*CAD_FORMATS, *MESH_FORMATS)
MESH_FILE_STARTS = (b"$MeshFormat", b"$NOD", b"$Comments")   # gmsh's MSH 2/4, and MSH 1
STEP_START = b"ISO-10303-21"                                  # the first line of a STEP file
DEFAULT_SIZE_FRACTION = 1.0 / 50.0       # default size: this fraction of the CAD's diagonal
DEFAULT_CURVATURE_POINTS = 24


@dataclass(frozen=True)
class CadMesh:
    """What meshing a CAD tool gave: its faces, triangles, the size asked for and the measured
    distance of the triangles from the CAD faces [mm]."""

    file: str
    faces: int
    triangles: int
    size_mm: float
    curvature_points: int
    deviation_max_mm: float
    deviation_rms_mm: float

    def line(self) -> str:
        """One line for the run's report."""
        return (f"{Path(self.file).name}: {self.faces} CAD faces meshed into "
                f"{self.triangles} triangles (size {self.size_mm:.3g} mm, "
                f"{self.curvature_points} per turn); deviation from the CAD "
                f"{self.deviation_max_mm:.3g} mm max, {self.deviation_rms_mm:.3g} mm RMS")

    def as_dict(self) -> dict:
        return asdict(self)


@contextlib.contextmanager
def quiet_stdout():
    """OpenCASCADE prints its reader's and writer's statistics and errors with C++ iostreams
    to file descriptor 1, past gmsh's General.Terminal = 0: point it at /dev/null meanwhile."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


@contextlib.contextmanager
def gmsh_session():
    """A gmsh session of its own (initialised and finalised here), silent."""
    import gmsh
    keep_sigint_from_gmsh()

    gmsh.initialize()
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        yield gmsh
    finally:
        gmsh.finalize()


def _head(path: str, field: str, size: int = 64) -> bytes:
    try:
        with open(path, "rb") as f:
            head = f.read(size)
    except OSError as exc:
        raise SceneError(field, path, f"cannot be read ({exc.strerror})") from None
    if not head.strip():
        raise SceneError(field, path, "the file is empty")
    return head


def _gmsh_reason(exc: Exception) -> str:
    """The last line of gmsh's message (gmsh raises Exception(its last error); on random bytes
    it fails to decode that message as UTF-8)."""
    if isinstance(exc, UnicodeDecodeError):
        return "not a text or mesh file gmsh understands (undecodable bytes)"
    text = str(exc).strip().splitlines()
    last = text[-1] if text else type(exc).__name__
    # gmsh quotes what it could not parse, bytes of the file included: keep it printable
    return "".join(c if c.isprintable() else "?" for c in last)[:120]


def merge_file(gmsh, path: str, field: str = "mesh.file") -> None:
    """gmsh.merge(path), with every way a file can fail to be a mesh (unreadable, empty, not in
    gmsh's format, cut short, ...) as a SceneError naming the file; gmsh would otherwise raise
    a bare Exception, or fail on decoding its own error message (random bytes)."""
    head = _head(path, field)
    if path.lower().endswith(".msh") and not head.lstrip().startswith(MESH_FILE_STARTS):
        raise SceneError(field, path, f"not a gmsh .msh file (it starts with {head[:16]!r}, "
                         "not $MeshFormat)")
    try:
        gmsh.merge(path)
    except Exception as exc:         # gmsh raises Exception(its last error) or worse
        raise SceneError(field, path, f"gmsh cannot read it: {_gmsh_reason(exc)}") from None


def tool_surface(path: str | Path, outside: ArrayLike | None = None, size: float | None = None,
                 curvature_points: int | None = None, max_deviation: float | None = None,
                 field: str = "file") -> TriangulatedSurface:
    """The triangulated surface of a tool file: a mesh (.msh, .stl) as it is, a CAD model
    (.step, .stp, .iges, .igs, .brep) meshed here (module doc); its ``cad`` attribute is the
    CadMesh report (None for a mesh file). `outside` [mm]: a point outside the body, needed to
    orient open surfaces. Results are cached per file version and options (a scene is
    validated, then built, on every rank)."""
    path = str(Path(path).resolve())
    suffix = Path(path).suffix.lower()
    if suffix not in CAD_FORMATS and suffix not in MESH_FORMATS:
        raise SceneError(field, path, "a tool file is a mesh (" + ", ".join(MESH_FORMATS)
                         + ") or CAD (" + ", ".join(CAD_FORMATS) + ")")
    cad = suffix in CAD_FORMATS
    if not cad:
        for name, value in (("size", size), ("curvature_points", curvature_points),
                            ("max_deviation", max_deviation)):
            if value is not None:
                raise SceneError(name, value, "meshes CAD files only ("
                                 f"{', '.join(CAD_FORMATS)}); {Path(path).name} is a "
                                 f"{MESH_FORMATS[suffix]} already")
    try:
        stat = os.stat(path)
    except OSError as exc:
        raise SceneError(field, path, f"cannot be read ({exc.strerror})") from None
    key = (path, stat.st_mtime_ns, stat.st_size, None if outside is None else
           tuple(float(v) for v in np.ravel(outside)), size,
           DEFAULT_CURVATURE_POINTS if curvature_points is None else int(curvature_points),
           field)
    surface = _cached_surface(*key)
    if cad and max_deviation is not None and surface.cad.deviation_max_mm > max_deviation:
        raise SceneError(field, path, "the meshed surface deviates "
                         f"{surface.cad.deviation_max_mm:.3g} mm from the CAD, more than "
                         f"max_deviation = {max_deviation:g} mm: "
                         f"give a smaller size (now {surface.cad.size_mm:.3g} mm) or more "
                         "curvature_points")
    return surface


@functools.lru_cache(maxsize=16)
def _cached_surface(path: str, _mtime: int, _bytes: int, outside: tuple | None,
                    size: float | None, curvature_points: int, field: str
                    ) -> TriangulatedSurface:
    suffix = Path(path).suffix.lower()
    with gmsh_session() as gmsh:
        if suffix in CAD_FORMATS:
            report = _mesh_cad(gmsh, path, size, curvature_points, field)
        else:
            merge_file(gmsh, path, field)
            report = None
        try:
            points, triangles = gmsh_triangles(gmsh.model, None)
        except SceneError:
            raise SceneError(field, path, "holds no surface triangles" if report is None
                             else "meshing gave no triangles") from None
    try:
        surface = TriangulatedSurface(points, orient_triangles(points, triangles, outside))
    except SceneError as exc:           # not a manifold, open without `outside`, ...
        what = "outside" if exc.field == "outside" else field
        raise SceneError(what, path if what == field else None,
                         f"{Path(path).name}: {exc.message}") from None
    surface.cad = report
    return surface


def _mesh_cad(gmsh, path: str, size: float | None, curvature_points: int,
              field: str) -> CadMesh:
    """Import a CAD file into gmsh's OpenCASCADE model and mesh its faces with triangles."""
    kind = CAD_FORMATS[Path(path).suffix.lower()]
    head = _head(path, field)
    if kind == "STEP" and STEP_START not in head:
        raise SceneError(field, path, f"not a STEP file (it starts with {head[:16]!r}, not "
                         "ISO-10303-21)")
    try:
        with quiet_stdout():
            gmsh.model.occ.importShapes(path)
            gmsh.model.occ.synchronize()
    except Exception as exc:
        raise SceneError(field, path, f"OpenCASCADE cannot read it as {kind}: "
                         f"{_gmsh_reason(exc)}") from None
    faces = [tag for _, tag in gmsh.model.getEntities(2)]
    if not faces:
        raise SceneError(field, path, f"the {kind} model holds no surface (no face: "
                         "points, curves or an empty model)")
    box = np.array(gmsh.model.getBoundingBox(-1, -1))
    diagonal = float(np.linalg.norm(box[3:] - box[:3]))
    if size is None:
        size = DEFAULT_SIZE_FRACTION * diagonal
    gmsh.option.setNumber("Mesh.MeshSizeMax", size)
    gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", curvature_points)
    gmsh.option.setNumber("Mesh.Algorithm", 6)     # Frontal-Delaunay (8 segfaults in 4.8)
    try:
        with quiet_stdout():
            gmsh.model.mesh.generate(2)
    except Exception as exc:
        raise SceneError(field, path, f"gmsh cannot mesh it: {_gmsh_reason(exc)}") from None
    deviations, count = [], 0
    tags, coords, _ = gmsh.model.mesh.getNodes()
    lookup = np.full(int(np.max(tags, initial=0)) + 1, -1, dtype=np.int64)
    lookup[np.asarray(tags, dtype=np.int64)] = np.arange(len(tags))
    coords = np.asarray(coords, dtype=float).reshape(-1, 3)
    for face in faces:
        _, nodes = gmsh.model.mesh.getElementsByType(2, face)
        count += len(nodes) // 3
        if len(nodes) and gmsh.model.getType(2, face) != "Plane":
            # (a flat triangle with its corners on a plane lies in it: no deviation)
            deviations.append(_deviations(gmsh, face, np.asarray(nodes, dtype=np.int64),
                                          lookup, coords))
    if count == 0:
        raise SceneError(field, path, "meshing gave no triangles")
    d = np.concatenate(deviations) if deviations else np.zeros(1)
    return CadMesh(path, len(faces), count, float(size), int(curvature_points),
                   float(d.max()), float(math.sqrt(np.mean(d ** 2))))


ANALYTIC_FACES = ("Plane", "Sphere", "Cylinder", "Cone", "Torus")   # fast exact projection


def _deviations(gmsh, face: int, nodes: np.ndarray, lookup: np.ndarray,
                coords: np.ndarray) -> np.ndarray:
    """Distances [mm] from the centroid and the edge midpoints of a face's triangles (gmsh
    node tags, 3 a triangle) to the CAD face: where a flat triangle is farthest from a smooth
    face, about its centroid, and the edge midpoints for faces curved along one edge only.
    Analytic faces: OpenCASCADE's projection (a few µs a point). Spline faces (blends, 0.7 ms
    a point there): Gauss–Newton on |S(u, v) − p|² from the parametric mean of the corners
    (measured: the same distances to 1e-13 mm, 15 times faster), OpenCASCADE's projection
    where that does not converge to a plausible foot."""
    corners = lookup[nodes].reshape(-1, 3)
    ends = corners[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    _, first = np.unique(np.sort(ends, axis=1), axis=0, return_index=True)    # each edge once
    probes = np.concatenate([coords[corners].mean(axis=1), coords[ends[first]].mean(axis=1)])

    def projected(points: np.ndarray) -> np.ndarray:
        foot, _ = gmsh.model.getClosestPoint(2, face, points.ravel())
        return np.linalg.norm(points - np.reshape(foot, (-1, 3)), axis=1)

    if gmsh.model.getType(2, face) in ANALYTIC_FACES:
        return projected(probes)
    tags, _, parametric = gmsh.model.mesh.getNodes(2, face, includeBoundary=True)
    uv_of = np.zeros((int(np.max(tags)) + 1, 2))
    uv_of[np.asarray(tags, dtype=np.int64)] = np.reshape(parametric, (-1, 2))
    tag_ends = nodes.reshape(-1, 3)[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)[first]
    uv = np.concatenate([uv_of[nodes].reshape(-1, 3, 2).mean(axis=1),
                         uv_of[tag_ends].mean(axis=1)])
    low, high = (np.asarray(b, dtype=float)
                 for b in gmsh.model.getParametrizationBounds(2, face))
    for _ in range(12):
        S = np.reshape(gmsh.model.getValue(2, face, uv.ravel()), (-1, 3))
        D = np.reshape(gmsh.model.getDerivative(2, face, uv.ravel()), (-1, 2, 3))
        normal = np.einsum("nai,nbi->nab", D, D)
        with np.errstate(all="ignore"):
            step = np.linalg.solve(normal, np.einsum("nai,ni->na", D, probes - S)[..., None])
        uv = np.clip(uv + np.nan_to_num(step[..., 0]), low, high)
    S = np.reshape(gmsh.model.getValue(2, face, uv.ravel()), (-1, 3))
    D = np.reshape(gmsh.model.getDerivative(2, face, uv.ravel()), (-1, 2, 3))
    r = probes - S
    distance = np.linalg.norm(r, axis=1)
    # a foot is the projection where r is normal to the face (|r·S_u|, |r·S_v| ≤ 1e-9 |r||S_,|)
    # and it lies within an element's size of the probe; else ask OpenCASCADE
    scale = np.linalg.norm(D, axis=2)
    square = np.abs(np.einsum("ni,nai->na", r, D)) <= 1e-9 * (distance[:, None] + 1e-12) * scale
    size = np.linalg.norm(coords[corners] - coords[corners].mean(axis=1)[:, None], axis=2).max()
    good = np.all(square, axis=1) & (distance <= size)
    if not np.all(good):
        distance[~good] = projected(probes[~good])
    return distance
