"""Dead loads on a membrane that a bending test needs (scene table ``[[load]]``):

  gravity      a dead force per reference area f [N/mm²] (the weight ρ g h of a fabric, Peirce's
               w of the cantilever test, ASTM D1388): external work ∫_A0 f·w dA0
  edge_moment  a moment per unit length m [N·mm/mm] on a tagged boundary edge, the work
               conjugate of the edge's rotation φ (physics/bending.py, ``edge_rotation``):
               external work ∫_e m δφ ds0 (needs [bending]: a membrane has no moments)

Both are ramped by the load factor (or a load curve) and conservative: UFL's derivative of the
external work is their exact load stiffness.
"""

from __future__ import annotations

import ufl
from dolfinx import fem

from ..core import _compat
from ..core.curves import amplitude, ramp
from ..core.errors import SceneError
from ..core.spec import REQUIRED, Key, Spec, number, string, tag, vector
from ..mesh.build import MeshData
from ..physics.bending import BendingEnergy
from .base import LoadStep, Part

SHEET_LOAD_SPECS: dict[str, Spec] = {
    "gravity": {
        "type": Key(string, REQUIRED, "gravity: a dead force per reference area (the weight)"),
        "force_per_area": Key(vector((3,)), REQUIRED, "final force per reference area [N/mm²] "
                              "(weight per area ρ g h0 with its direction), ramped"),
        "ramp": Key(ramp, None, "load curve: [[load factor, amplitude], ...]"),
    },
    "edge_moment": {
        "type": Key(string, REQUIRED, "edge_moment: a moment per unit length on a boundary "
                    "edge (needs [bending])"),
        "tag": Key(tag, REQUIRED, "facet tag (number or name) of the edge"),
        "moment": Key(number, REQUIRED, "final moment per unit length [N·mm/mm], ramped; "
                      "positive turns the edge's outward conormal towards the reference "
                      "normal N"),
        "ramp": Key(ramp, None, "load curve: [[load factor, amplitude], ...]"),
    },
}


def check_sheet_load(path: str, load: dict, kind: str) -> None:
    """Both loads act on membranes only."""
    if kind != "membrane":
        raise SceneError(f"{path}.type", load["type"], "needs membrane kinematics")


class SheetLoads(Part):
    """Gravity and edge moments of a scene (module doc), as external work."""

    def __init__(self, specs: list[dict], u: fem.Function, mesh_data: MeshData,
                 bending: BendingEnergy | None):
        msh = mesh_data.mesh
        self.u = u
        self.terms = []            # (constant, final value, curve, work density, measure)
        for i, spec in enumerate(specs):
            if spec["type"] not in SHEET_LOAD_SPECS:
                continue
            constant = fem.Constant(msh, _compat.ScalarType(0.0))
            if spec["type"] == "gravity":
                f = ufl.as_vector([float(c) for c in spec["force_per_area"]])
                self.terms.append((constant, 1.0, spec["ramp"], lambda w, f=f: ufl.dot(f, w),
                                   ufl.dx(domain=msh, metadata={"quadrature_degree": 2})))
                continue
            if bending is None:
                raise SceneError(f"load[{i}].type", "edge_moment", "a membrane carries no "
                                 "moment: add [bending]")
            number_ = mesh_data.facet_tag_number(f"load[{i}].tag", spec["tag"])
            ds = ufl.ds(domain=msh, subdomain_data=mesh_data.facet_tags, subdomain_id=number_,
                        metadata={"quadrature_degree": 2})
            phi = bending.edge_rotation()
            self.terms.append((constant, spec["moment"], spec["ramp"],
                               lambda w, phi=phi: ufl.derivative(phi, u, w), ds))

    def __bool__(self) -> bool:
        return bool(self.terms)

    def external(self, w) -> ufl.Form | None:
        if not self.terms:
            return None
        return sum(c * work(w) * measure for c, _, _, work, measure in self.terms)

    def external_tangent(self, w, v) -> ufl.Form | None:
        """Dead loads: the gravity's is zero, the edge moment's UFL's derivative."""
        moments = [(c, work, measure) for c, _, _, work, measure in self.terms
                   if measure.integral_type() == "exterior_facet"]
        if not moments:
            return None
        return ufl.derivative(sum(c * work(w) * measure for c, work, measure in moments),
                              self.u, v)

    def go_to(self, step: LoadStep) -> None:
        for constant, value, curve, _, _ in self.terms:
            constant.value = amplitude(curve, step.load_factor) * value
