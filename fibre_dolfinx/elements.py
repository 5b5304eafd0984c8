"""Element technology (scene ``element.type``): displacement space and quadrature per fraction.

A technology fixes the cell, the Lagrange degree of the displacement and the quadrature rule of
full integration (the thesis: one point for the linear triangle, three for the quadratic one,
2x2 Gauss for the bilinear quadrilateral). Quadrature degrees are always set through measure
metadata: FFCx 0.5 ignores form-level quadrature options (cookbook r04).
"""

from __future__ import annotations

from dataclasses import dataclass

import ufl

from .errors import SceneError


@dataclass(frozen=True)
class Technology:
    name: str
    cell: str           # triangle, quadrilateral, tetrahedron, hexahedron
    degree: int         # Lagrange degree of the displacement
    quadrature: int     # degree of the full-integration rule
    description: str
    fibre_quadrature: int | None = None   # SRI: degree of the fibre fractions' rule

    def measure(self, mesh, kind: str, degree: int | None = None, state: bool = False):
        """dx for a fraction of the given kind ("fibre" or "bulk"); `state`: the form holds
        quadrature-point functions, which need the default scheme named explicitly (r06)."""
        if kind == "fibre" and self.fibre_quadrature is not None:
            degree = self.fibre_quadrature              # selective reduced integration
        metadata = {"quadrature_degree": self.quadrature if degree is None else degree}
        if state:
            metadata["quadrature_scheme"] = "default"
        return ufl.dx(domain=mesh, metadata=metadata)


TECHNOLOGIES: dict[str, Technology] = {t.name: t for t in (
    Technology("LTR", "triangle", 1, 1, "linear (simplex) triangle, one point"),
    Technology("QTR", "triangle", 2, 2, "quadratic triangle, three points"),
    Technology("QUAD", "quadrilateral", 1, 2, "bilinear quadrilateral, 2x2 Gauss"),
    Technology("TET4", "tetrahedron", 1, 1, "linear tetrahedron, one point"),
    Technology("TET10", "tetrahedron", 2, 2, "quadratic 10-node tetrahedron, four points"),
    Technology("HEX8", "hexahedron", 1, 2, "trilinear hexahedron, 2x2x2 Gauss"),
)}
AUTO = {"triangle": "LTR", "quadrilateral": "QUAD", "tetrahedron": "TET4", "hexahedron": "HEX8"}


def element_technology(scene: dict) -> str:
    """Check element.type; resolved against the cell type once the mesh is known."""
    name = scene["element"]["type"]
    if name != "auto" and name not in TECHNOLOGIES:
        raise SceneError("element.type", name, f"unknown element (known: auto, "
                         f"{', '.join(TECHNOLOGIES)})")
    cell = scene["mesh"].get("cell_type")
    if cell is not None:
        resolve(name, cell)
    return name


def resolve(name: str, cell: str) -> Technology:
    if name == "auto":
        name = AUTO[cell]
    tech = TECHNOLOGIES[name]
    if tech.cell != cell:
        raise SceneError("element.type", name, f"needs {tech.cell} cells, the mesh has {cell}s")
    return tech
