"""Circular blank of radius `radius` in z = 0, whole or one quarter (x, y >= 0), unstructured.

Physical groups: surface 1 "blank"; edges 1 "rim" (the circumference), and for the quarter 2
"x_axis" (y = 0) and 3 "y_axis" (x = 0), where symmetry conditions go; with `inner_radius`
the circle of that radius is embedded (edges 4 "inner_rim": cell edges on it, so that a ply
of the multi-layer element that exists within it, `[[ply]] where`, ends on element edges;
diaphragm forming: the frame's disc with the blank inside). Frontal-Delaunay
triangles (or blossom-recombined quadrilaterals with cell = "quadrilateral") of target size
`size`, or about `elements` cells (the thesis' dome forming, section 4.4.2: one quarter of the
217.5 mm blank in 392 elements).
"""

import math

from ...core.errors import SceneError
from ...core.spec import Key, choice, integer, positive
from ..gmsh_model import generate_unstructured

PARAMS = {
    "radius": Key(positive, 108.75, "blank radius [mm] (thesis 4.4: 217.5 mm diameter)"),
    "sector": Key(choice("quarter", "full"), "quarter", "the whole disc or one quarter"),
    "cell": Key(choice("triangle", "quadrilateral"), "triangle", "cell type"),
    "size": Key(positive, None, "target element size [mm]"),
    "elements": Key(integer(1), None, "target number of cells (instead of size)"),
    "inner_radius": Key(positive, None, "an embedded circle of this radius (edges "
                        "\"inner_rim\"): a blank inside a larger disc (diaphragm forming)"),
}
EDGES = {"rim": 1, "x_axis": 2, "y_axis": 3, "inner_rim": 4}


def cell_type(params: dict, kind: str) -> str:
    return params["cell"]


def build(gmsh, params: dict, gdim: int) -> None:
    if (params["size"] is None) == (params["elements"] is None):
        raise SceneError("mesh.params", {k: params[k] for k in ("size", "elements")},
                         "the disc needs exactly one of size, elements")
    R = params["radius"]
    occ = gmsh.model.occ
    quarter = params["sector"] == "quarter"
    inner = params["inner_radius"]
    if inner is not None and not inner < R:
        raise SceneError("mesh.params.inner_radius", inner, f"must be below the radius {R:g}")

    def disc(radius: float) -> int:
        """The disc of `radius` about the origin, cut to the quarter x, y >= 0 if asked."""
        surface = occ.addDisk(0.0, 0.0, 0.0, radius, radius)
        if quarter:
            box = occ.addRectangle(0.0, 0.0, 0.0, 2.0 * R, 2.0 * R)
            surface = occ.intersect([(2, surface)], [(2, box)])[0][0][1]
        return surface

    surface = disc(R)
    surfaces = [surface]
    if inner is not None:           # the inner disc (quarter) fragments the outer one
        surfaces = [tag for _, tag in occ.fragment([(2, surface)], [(2, disc(inner))])[0]]
    occ.synchronize()
    gmsh.model.addPhysicalGroup(2, surfaces, 1)
    gmsh.model.setPhysicalName(2, 1, "blank")
    groups: dict[str, list[int]] = {name: [] for name in EDGES}
    for _, curve in gmsh.model.getEntities(1):
        cx, cy, _ = occ.getCenterOfMass(1, curve)
        low, high = gmsh.model.getParametrizationBounds(1, curve)
        px, py, _ = gmsh.model.getValue(1, curve, [0.5 * (low[0] + high[0])])
        reach = math.hypot(px, py)                       # of a point half-way along it
        # an axis edge lies on its axis (the quarter's straight edges); a whole circle's
        # centre of mass is on both axes, so the test is the quarter's only
        on_axis = quarter and max(abs(cx), abs(cy)) > 1e-9 * R
        name = ("x_axis" if on_axis and abs(cy) < 1e-9 * R
                else "y_axis" if on_axis and abs(cx) < 1e-9 * R
                else "rim" if reach > R * (1.0 - 1e-6) else "inner_rim")
        groups[name].append(curve)
    for name, curves in groups.items():
        if curves:
            gmsh.model.addPhysicalGroup(1, curves, EDGES[name])
            gmsh.model.setPhysicalName(1, EDGES[name], name)
    area = math.pi * R * R * (0.25 if quarter else 1.0)
    generate_unstructured(gmsh, surfaces, area, params)
