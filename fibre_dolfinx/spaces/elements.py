"""Element technology (scene ``element.type``): displacement space and quadrature per fraction.

A technology fixes the cell, the Lagrange degree of the displacement and the quadrature rule of
full integration (the thesis: one point for the linear triangle, three for the quadratic one,
2x2 Gauss for the bilinear quadrilateral), and one of the remedies against intra-ply shear
locking of chapter 3:

  full   every fraction fully integrated (LTR, QTR, QUAD, SQTR; locking-free only if aligned)
  _SRI   selective reduced integration (section 3.2.2): only the fibre fractions at one point,
         the bulk fully integrated (complete reduced integration would hourglass)
  _CMF   multi-field (section 3.2.3): per fibre family a constant (DG0) assumed fibre strain,
         tied to the displacement by the weighted constraint of eq. 3.3/3.5
  _TMF   multi-field with an assumed fibre strain per family and element that is constant along
         the fibre and linear across it, ε̄ = ε̄_0 + ε̄_1 b0·(X − X_c)/h (QTR only; not in the
         thesis): the constraint then keeps every fibre crossing the element at its length, to
         first order, not only the one through the centroid; r = 1 instead of 2
         (docs/elements.md, "Large shear in unaligned meshes")
  SQTR   the semi-quadratic triangle (section 3.3.3): vector P2 whose mid-edge nodes move only
         normal to their edge (in the element plane) relative to the edge's mean corner motion,
         built by a prolongation of vector P2 (:mod:`fibre_dolfinx.semi_quadratic`)
  ML_    the multi-layer element (section 4.2, :mod:`fibre_dolfinx.laminate`): the plies of
         [[ply]] in one element through the thickness. ML_QTR: the thesis' top ply, quadratic
         in-plane and linear out-of-plane (15 unknowns per triangle: the in-plane variant of
         the semi-quadratic prolongation); ML_SQTR: the top ply semi-quadratic (12); ML_P2:
         the top ply fully quadratic (18: its mid-edge nodes out of its plane too, as the
         laminate's [bending] needs; not in the thesis). Every other ply slides in the top
         ply's tangent plane (12 unknowns per triangle). _SRI and _CMF per ply, as above.
         Membranes only.

Quadrature degrees are always set through measure metadata: FFCx 0.5 ignores form-level
quadrature options. Degree 1 is the one-point rule on triangles (centroid) and on
quadrilaterals (centre).
"""

from __future__ import annotations

from dataclasses import dataclass

import basix
import numpy as np
import ufl

from ..core.errors import SceneError
from ..core.spec import Key, Spec, choice, integer, matrix, non_negative, row, string

PLANE_AND_MEMBRANE = ("plane_stress", "plane_strain", "membrane")

ELEMENT_SPEC: Spec = {
    "type": Key(string, "auto", "element technology (see fibre_dolfinx.elements); auto: LTR on "
                "triangles, QUAD on quadrilaterals, TET4/HEX8 in 3D"),
    "quadrature_degree": Key(integer(0), None, "override the full-integration degree"),
    "quadrature_points": Key(matrix, None, "a custom full-integration rule: its points in the "
                             "reference cell (with quadrature_weights)"),
    "quadrature_weights": Key(row, None, "weights of the custom "
                              "rule (they sum to the reference cell's size)"),
    "assumed_strain": Key(choice("auto", "condensed", "iterated"), "auto", "multi-field "
                          "(_CMF) elements: iterated, Newton unknowns like the displacement "
                          "(the constraint linearised: large in-plane steps, section 3.3.2); "
                          "condensed, set to the cell average of the displacement's fibre "
                          "strain at every iterate (the constraint exact: robust where tools "
                          "flip nodes in and out of contact); auto: condensed with tools, "
                          "else iterated (docs/elements.md, \"Multi-field elements\")"),
    "stabilisation": Key(non_negative, 0.0, "multi-field (_CMF) elements: α of the energy "
                         "½ α ν E ∫ (ε_f(u) − ε̄)² dV per fibre family, a stiffness α E for the "
                         "fibre strain's variation inside a cell (the element's modes that the "
                         "one constraint per family does not see; α = 1 is full integration's "
                         "locking); 0: none, the thesis' element"),
}


@dataclass(frozen=True)
class Technology:
    name: str
    cell: str           # triangle, quadrilateral, tetrahedron, hexahedron
    degree: int         # Lagrange degree of the displacement
    quadrature: int     # degree of the full-integration rule
    description: str
    fibre_quadrature: int | None = None   # SRI: degree of the fibre fractions' rule
    assumed_fibre_strain: bool = False    # CMF: a DG0 fibre-strain unknown per fibre family
    # the assumed strain within an element: "constant" (CMF) or "transverse" (TMF: constant
    # along the fibre, linear across it; two DG0 unknowns per family and element)
    assumed_strain_variation: str = "constant"
    # SQTR: mid-edge nodes move normal to the edge only; with mid_edge_tangential and
    # mid_edge_free the variants of the same prolongation (spaces/semi_quadratic.py)
    semi_quadratic: bool = False
    kinds: tuple[str, ...] = PLANE_AND_MEMBRANE
    multi_layer: bool = False             # ML_: the plies of [[ply]] in one element
    mid_edge_tangential: bool = False     # ML_QTR: mid-edge nodes also move along the edge
    mid_edge_free: bool = False           # ML_P2: mid-edge nodes move freely (vector P2)

    @property
    def contact_nodes(self) -> int:
        """The degree of the Lagrange nodes that are contact nodes: every node of the
        displacement, but a semi-quadratic element's mid-edge nodes, which lie on the chord of
        their corners out of the plane and would cut a convex tool by h²/8R
        (docs/forming.md, "Contact nodes"); ML_P2's carry the curved surface."""
        return 1 if self.semi_quadratic and not self.mid_edge_free else self.degree

    def measure(self, mesh, kind: str, degree: int | None = None, state: bool = False,
                rule: tuple | None = None):
        """dx for a fraction of the given kind ("fibre" or "bulk"); `state`: the form holds
        quadrature-point functions, which need the default scheme named explicitly (r06);
        `rule`: (points, weights) of a custom full-integration rule."""
        if kind == "fibre" and self.fibre_quadrature is not None:
            degree, rule = self.fibre_quadrature, None   # selective reduced integration
        metadata = {"quadrature_degree": self.quadrature if degree is None else degree}
        if state:
            metadata["quadrature_scheme"] = "default"
        elif rule is not None:
            metadata.update(quadrature_rule="custom", quadrature_points=rule[0],
                            quadrature_weights=rule[1])
        return ufl.dx(domain=mesh, metadata=metadata)


def _family(name: str, cell: str, degree: int, quadrature: int, description: str,
            semi_quadratic: bool = False, **options) -> list[Technology]:
    """The fully integrated element and its _SRI and _CMF variants."""
    return [
        Technology(name, cell, degree, quadrature, f"{description}, full integration",
                   semi_quadratic=semi_quadratic, **options),
        Technology(f"{name}_SRI", cell, degree, quadrature,
                   f"{description}, fibre fractions at one point (SRI)", fibre_quadrature=1,
                   semi_quadratic=semi_quadratic, **options),
        Technology(f"{name}_CMF", cell, degree, quadrature,
                   f"{description}, constant assumed fibre strain per family (CMF)",
                   assumed_fibre_strain=True, semi_quadratic=semi_quadratic, **options),
    ]


TECHNOLOGIES: dict[str, Technology] = {t.name: t for t in (
    Technology("LTR", "triangle", 1, 1, "linear (simplex) triangle, one point"),
    *_family("QTR", "triangle", 2, 2, "quadratic triangle, three points"),
    Technology("QTR_TMF", "triangle", 2, 2, "quadratic triangle, three points, assumed fibre "
               "strain per family constant along the fibre and linear across it (TMF)",
               assumed_fibre_strain=True, assumed_strain_variation="transverse"),
    *_family("QUAD", "quadrilateral", 1, 2, "bilinear quadrilateral, 2x2 Gauss"),
    *_family("SQTR", "triangle", 2, 2, "semi-quadratic triangle (P2 with normal-only mid-edge "
             "motion), three points", semi_quadratic=True),
    *_family("ML_QTR", "triangle", 2, 2, "multi-layer, top ply quadratic in-plane and linear "
             "out-of-plane (15 unknowns), the other plies in-plane slips (12 each), three "
             "points", semi_quadratic=True, multi_layer=True, mid_edge_tangential=True,
             kinds=("membrane",)),
    *_family("ML_SQTR", "triangle", 2, 2, "multi-layer, top ply semi-quadratic (12 unknowns), "
             "the other plies in-plane slips (12 each), three points", semi_quadratic=True,
             multi_layer=True, kinds=("membrane",)),
    *_family("ML_P2", "triangle", 2, 2, "multi-layer, top ply fully quadratic (18 unknowns: "
             "out of its plane too, for [bending]), the other plies in-plane slips (12 each), "
             "three points", semi_quadratic=True, multi_layer=True, mid_edge_tangential=True,
             mid_edge_free=True, kinds=("membrane",)),
    Technology("TET4", "tetrahedron", 1, 1, "linear tetrahedron, one point", kinds=("solid",)),
    Technology("TET10", "tetrahedron", 2, 2, "quadratic 10-node tetrahedron, four points",
               kinds=("solid",)),
    Technology("HEX8", "hexahedron", 1, 2, "trilinear hexahedron, 2x2x2 Gauss",
               kinds=("solid",)),
)}
AUTO = {"triangle": "LTR", "quadrilateral": "QUAD", "tetrahedron": "TET4", "hexahedron": "HEX8"}


def element_technology(scene: dict) -> str:
    """Check element.type against the kinematics and the cell type, and a custom rule."""
    name = scene["element"]["type"]
    if name != "auto" and name not in TECHNOLOGIES:
        raise SceneError("element.type", name, f"unknown element (known: auto, "
                         f"{', '.join(TECHNOLOGIES)})")
    kind = scene["kinematics"]["kind"]
    if name != "auto" and kind not in TECHNOLOGIES[name].kinds:
        raise SceneError("element.type", name, f"not available for {kind} kinematics (only "
                         f"{', '.join(TECHNOLOGIES[name].kinds)})")
    cell = scene["mesh"].get("cell_type")
    if cell is not None:
        resolve(name, cell)
    custom_rule(scene)
    return name


BASIX_CELL = {"triangle": basix.CellType.triangle, "quadrilateral": basix.CellType.quadrilateral,
              "tetrahedron": basix.CellType.tetrahedron,
              "hexahedron": basix.CellType.hexahedron}


def quadrature_points(cell: str, degree: int) -> np.ndarray:
    """The reference points of basix's default rule of `degree` on a cell ("triangle", ...)."""
    points, _ = basix.make_quadrature(BASIX_CELL[cell], degree)
    return points


def reference_midpoint(cell: str) -> np.ndarray:
    """The reference cell's midpoint (1, tdim): where cell values of fields are taken."""
    return basix.geometry(BASIX_CELL[cell]).mean(axis=0, keepdims=True)


REFERENCE_SIZE = {"triangle": 0.5, "quadrilateral": 1.0, "tetrahedron": 1.0 / 6.0,
                  "hexahedron": 1.0}


def custom_rule(scene: dict) -> tuple | None:
    """(points, weights) of element.quadrature_points/weights, checked, or None."""
    spec = scene["element"]
    points, weights = spec.get("quadrature_points"), spec.get("quadrature_weights")
    if points is None and weights is None:
        return None
    if points is None or weights is None or len(points) != len(weights):
        raise SceneError("element.quadrature_weights", weights, "give quadrature_points and "
                         "as many quadrature_weights")
    points, weights = np.array(points, dtype=float), np.array(weights, dtype=float)
    cell = scene["mesh"].get("cell_type")
    if cell is not None:
        tdim = 3 if cell in ("tetrahedron", "hexahedron") else 2
        if points.shape[1] != tdim:
            raise SceneError("element.quadrature_points", points.tolist()[0],
                             f"points of a {cell} have {tdim} coordinates")
        if abs(weights.sum() - REFERENCE_SIZE[cell]) > 1e-6:
            raise SceneError("element.quadrature_weights", float(weights.sum()),
                             f"must sum to the reference {cell}'s size {REFERENCE_SIZE[cell]}")
    # tuples, not arrays: UFL signs metadata with str(), which would round an array's entries
    return tuple(map(tuple, points.tolist())), tuple(weights.tolist())


def resolve(name: str, cell: str) -> Technology:
    if name == "auto":
        name = AUTO[cell]
    tech = TECHNOLOGIES[name]
    if tech.cell != cell:
        raise SceneError("element.type", name, f"needs {tech.cell} cells, the mesh has {cell}s")
    return tech


class FractionMeasures:
    """dx of every material fraction of a scene: the element technology's rule for the
    fraction's kind at the scene's quadrature degree (element.quadrature_degree, else the
    technology's), or the scene's custom rule (element.quadrature_points / _weights)."""

    def __init__(self, technology: Technology, mesh, scene: dict):
        self.technology, self.mesh = technology, mesh
        self.degree = scene["element"]["quadrature_degree"] or technology.quadrature
        self.rule = custom_rule(scene)

    def __call__(self, law) -> ufl.Measure:
        if law.has_state and self.rule is not None:
            raise SceneError("element.quadrature_points", "custom", "a law with quadrature-"
                             "point state needs the default rule")
        return self.technology.measure(self.mesh, law.kind, self.degree, law.has_state,
                                       self.rule)

    def condensed(self, scene: dict) -> bool:
        """Are the multi-field element's assumed strains condensed (element.assumed_strain)?"""
        mode = scene["element"]["assumed_strain"]
        return mode == "condensed" or (mode == "auto" and bool(scene["tool"]))

    def degree_of(self, law) -> int:
        """The quadrature degree of a fraction's rule (where its fields are evaluated)."""
        return self(law).metadata()["quadrature_degree"]
