"""Scene + mesh → spaces → forms: the mechanical problem, independent of how it is solved.

A problem is its sheet (``forms/sheet.py``: one sheet of fractions; ``laminate/element.py``:
the multi-layer element) and its parts (``parts/base.py``: supports, point loads, pressures,
the bordered scalar, inertia, the tools' contact, the kinematic drape baseline, the space's
frames), as the scene asks. Block 0's residual: the sheet's internal work with the parts'
terms less the external work, the Jacobian likewise; it loops over its parts verb by verb.
"""

from __future__ import annotations

import math

import ufl
from dolfinx import fem

from ..core import _compat
from ..laminate.element import Laminate
from ..mesh.build import MeshData
from ..parts.base import LoadStep, Part
from ..parts.bending import Bending, bending_plies
from ..parts.contact import ToolContacts
from ..parts.drape_baseline import KinematicBaseline
from ..parts.dynamics import Inertia
from ..parts.loads import PointLoads, Pressures, VolumeControl
from ..parts.sheet_loads import SheetLoads
from ..parts.space_frames import SpaceFrames
from ..parts.supports import Supports
from ..physics.kinematics import Kinematics, kinematics
from ..spaces.constraints import RigidLinks
from ..spaces.elements import FractionMeasures, quadrature_points, resolve
from ..spaces.semi_quadratic import SemiQuadratic
from .committed import CommittedState
from .sheet import SingleSheet


def _sum(forms: list) -> ufl.Form | None:
    forms = [f for f in forms if f is not None]
    return sum(forms[1:], forms[0]) if forms else None


class MechanicsProblem:
    """Forms, unknowns, supports and loads of a scene (solved by :class:`SNESSolver`)."""

    def __init__(self, scene: dict, mesh_data: MeshData, jit_options: dict | None = None):
        self.scene, self.mesh_data = scene, mesh_data
        self.jit_options = jit_options or {}
        msh = self.mesh = mesh_data.mesh
        self.comm = msh.comm
        kin_spec = scene["kinematics"]
        self.kind = kin_spec["kind"]
        self.technology = resolve(scene["element"]["type"], mesh_data.cell_type)
        measures = FractionMeasures(self.technology, msh, scene)
        self.quadrature = measures.degree
        self.V = _compat.vector_space(msh, "Lagrange", self.technology.degree, scene["dim"])
        self.u = fem.Function(self.V, name="displacement")
        # a laminate: all plies (mass, tool offsets); fsum: n plies of h/n compile h's kernels
        thickness = (math.fsum(ply["thickness"] for ply in scene["ply"]) if scene.get("ply")
                     else kin_spec["thickness"])
        self.kin: Kinematics = kinematics(self.u, self.kind, thickness,
                                          kin_spec["density_change"], msh)
        self.sheet = (Laminate(scene, self.u, mesh_data, self.technology, measures)
                      if self.technology.multi_layer
                      else SingleSheet(scene, self.u, self.kin, self.technology, measures))
        # SQTR: Newton works on increments in the semi-quadratic space, u = u_n + T·Δq
        self.prolongation = self.sheet.prolongation(SemiQuadratic(
            self.V, self.technology.mid_edge_tangential, self.technology.mid_edge_free)
            if self.technology.semi_quadratic else None)
        self.supports = Supports(scene["bc"], self.V, mesh_data)
        if self.supports.rigid_links:        # (not with SQTR or volume control: validated)
            self.prolongation = RigidLinks(self.V, self.supports.rigid_links)
        self.point_loads = PointLoads(scene["load"], self.V)
        self.nodal_loads = self.point_loads.subtract_from      # (the solver's NewtonProblem)
        self.pressures = Pressures(scene["load"], self.kin, mesh_data)
        # the ply's bending stiffness (C0-IP; a laminate's: every ply's on the top ply's
        # displacement), and the dead loads of bending tests
        self.bending = (Bending(scene["bending"], self.u, mesh_data, bending_plies(scene))
                        if scene.get("bending") else None)
        self.sheet_loads = SheetLoads(scene["load"], self.u, mesh_data,
                                      self.bending.model if self.bending else None) or None
        # the consistent mass needs a rule exact for products of shape functions (2p)
        self.inertia = (Inertia(scene["dynamics"], self.V, self.u, self.kin,
                                self.technology.measure(msh, "bulk", 2 * self.technology.degree))
                        if scene["dynamics"] else None)
        size = mesh_data.element_size()
        self.contacts = ToolContacts(scene["tool"], self.u, self.kind == "membrane", thickness,
                                     mesh_data, self.penalty_scale() if scene["tool"] else 0.0,
                                     size if scene["tool"] else 0.0, self.technology.contact_nodes,
                                     self.sheet.current_thickness())
        self.kinematic = (KinematicBaseline(scene["kinematic_drape"], self.contacts.tools,
                                            mesh_data, thickness, scene["steps"]["duration"])
                          if scene["kinematic_drape"] else None)
        # a global scalar unknown (the bordered system): the pressure under volume control or
        # a force-controlled tool's stroke (one per scene: validated)
        self.scalar = (VolumeControl(self.pressures, self.u, self.V)
                       if self.pressures.controlled else self.contacts.force_control)
        frames = SpaceFrames(self.prolongation, self.u) if self.prolongation else None
        # the order of the verbs: inertia's commit before the laws' (it assembles f_int at the
        # converged iterate), the frames' before the sheet's (a laminate re-maps in them)
        self.parts: list[Part] = [p for p in (
            self.supports, self.point_loads, self.pressures, self.sheet_loads, self.bending,
            self.scalar, self.inertia,
            self.contacts, self.kinematic, frames, self.sheet) if p is not None]
        self._build_forms()
        self.load_factor = 0.0
        self.committed = CommittedState(self.unknowns, self.scalar)
        self.num_owned_cells = msh.topology.index_map(msh.topology.dim).size_local

    def _build_forms(self) -> None:
        """Unknowns, residuals, external work and Jacobian blocks [u, sheet's unknowns...]."""
        w = ufl.TestFunction(self.V)
        # bending is compiled apart (its own kernels, shared by every scene with bending)
        others = [p for p in self.parts if p is not self.sheet and p is not self.bending]
        extra = _sum([p.residual(w) for p in others])
        self.unknowns = [self.u, *self.sheet.unknowns]
        # the forms' blocks: the unknowns and a laminate's relative slips (laminate/element.py)
        self.variables = [*self.unknowns, *self.sheet.relative]
        self.condensed, self.condense = self.sheet.condensed, self.sheet.condense
        self.residuals = self.sheet.residuals(extra)
        if self.inertia:                  # the internal work of its energy balance (a
            internal = self.sheet.internal_work(w)      # laminate's: none, W = 0)
            if internal is not None:
                self.inertia.track_internal_work(internal)
        external = _sum([p.external(w) for p in others])
        self.external = [external] + [None] * (len(self.residuals) - 1)
        # the external work whose linearisation the Jacobian carries (solver.load_stiffness)
        self._stiff_load = external if self.scene["solver"]["load_stiffness"] else None
        self.jacobian = self.sheet.jacobian(self.residuals, extra, self._stiff_load,
                                            self._parts_tangent(w, self.scene["solver"]["tangent"]))
        if self.bending is not None:
            self._add_bending(w)

    def _add_bending(self, w) -> None:
        """The bending energy's residual and tangent as parts of their own (a FormSum: the
        C0-IP Jacobian kernel is large, minutes to compile cold; apart from the membrane's it
        is one kernel for every scene with bending, whatever its laws and loads)."""
        dv = ufl.TrialFunction(self.V)
        n = len(self.residuals)
        self.residuals[0] = _compat.FormSum([self.residuals[0], self.bending.residual(w)])
        tangent = self.bending.tangent(w, dv)
        if isinstance(self.jacobian, _compat.BlockSum):     # a laminate's sparse block parts
            self.jacobian = _compat.BlockSum([*self.jacobian, {(0, 0): tangent}],
                                             self.jacobian.n)
            return
        block = [[None] * n for _ in range(n)]
        block[0][0] = tangent
        self.jacobian = _compat.FormSum([self.jacobian, block])

    def _parts_tangent(self, w, tangent: str) -> ufl.Form | None:
        """The parts' share of a hand-derived tangent (None for "ufl"): −(the follower loads'
        linearisation) with the load stiffness, then each part's tangent of its residual."""
        if tangent == "ufl":
            return None
        dv = ufl.TrialFunction(self.V)
        form = 0
        if self.scene["solver"]["load_stiffness"]:
            loads = _sum([p.external_tangent(w, dv) for p in self.parts])
            form = 0 if loads is None else -loads
        for part in self.parts:
            if part not in (self.sheet, self.bending) and part.residual(w) is not None:
                own = part.tangent(w, dv)
                form += ufl.derivative(part.residual(w), self.u, dv) if own is None else own
        return form

    def tangent_form(self, tangent: str) -> ufl.Form:
        """The displacement block's Jacobian by the given tangent ("ufl", "thesis", ...): the
        tangent studies compare them (a single sheet)."""
        return self.sheet.tangent_form(self.residuals[0], self._stiff_load,
                                       self._parts_tangent(ufl.TestFunction(self.V), tangent),
                                       tangent)

    def penalty_scale(self) -> float:
        """E_t / h_e² [N/mm³]: the membrane stiffness E_t = h0 Σ ν_i E_i [N/mm] (h_e Σ ν_i E_i
        for a solid) over the element size squared; the default penalty is a factor times it
        (docs/forming.md, "Tools and contact": the rule and its study)."""
        size = self.mesh_data.element_size()
        scale = self.sheet.stiffness_scale() * (size if self.kind == "solid" else 1.0)
        return scale / size ** 2

    @property
    def bcs(self) -> list:
        return self.supports.bcs + self.sheet.bcs

    committed_load_factor = property(lambda self: self.committed.load_factor)

    # -- load path and state -------------------------------------------------------------------
    def set_load_factor(self, lam: float) -> None:
        """Every part at λ; time t = λ·duration, Δt from the last converged state."""
        self.load_factor = lam
        duration = self.scene["steps"]["duration"]
        step = LoadStep(lam, lam * duration, self.committed_load_factor * duration,
                        (lam - self.committed_load_factor) * duration)
        for part in self.parts:
            part.go_to(step)

    def predict(self) -> None:
        """Initial guess of the step to the current load factor (steps.predictor): the last
        converged state (none), that state turned rigidly with the rotating clamps (so that
        Newton's first iteration does not linearise a finite rotation, which would stretch
        stiff fibres), or the secant extrapolation of the last two converged states."""
        predictor = self.scene["steps"]["predictor"]
        if predictor == "extrapolate":
            self.committed.extrapolate(self.load_factor)
        elif predictor == "rigid_rotation":
            motion = self.supports.rigid_rotation(self.committed_load_factor, self.load_factor)
            bs = self.V.dofmap.index_map_bs
            X = self.V.tabulate_dof_coordinates()[:, :bs]
            x = X + self.committed.values[0].reshape(-1, bs)
            self.u.x.array[:] = (motion(x) - X).ravel()

    def before_assembly(self) -> None:
        """Local updates at the new iterate: the laws' return mappings, the tools' gaps."""
        for part in self.parts:
            part.before_assembly()

    def admit(self) -> bool:
        """Is the converged state admissible (else a part adapted, e.g. raised a penalty)?"""
        return all([part.admit() for part in self.parts])    # every part adapts (no short cut)

    def increment_limit(self, increment: float) -> float | None:
        """The smallest of the parts' limits on the next increment after a converged step of
        `increment` (None: none of them limits it)."""
        limits = [v for v in (part.increment_limit(increment) for part in self.parts)
                  if v is not None]
        return min(limits) if limits else None

    def commit(self) -> None:
        """The current state is converged: keep it (and the parts' state) for cut-backs."""
        self.committed.keep_scalar()
        for part in self.parts:
            part.commit()
        # after the parts: a laminate's re-map, which relabels its slips
        self.committed.keep(self.load_factor, [pair for part in self.parts
                                               for pair in part.relabelled()])

    def start_from(self, displacement) -> None:
        """An initial state at rest other than the reference configuration: the displacement
        (a callable x → u, as for Function.interpolate) becomes the committed state of load
        factor 0, with zero velocity. For example a guess on another solution branch."""
        self.u.interpolate(displacement)
        self.u.x.scatter_forward()
        self.committed.start_at(self.u.x.array)
        if self.inertia:                      # at rest; the laws at u for its internal force
            self.before_assembly()
            self.inertia.start_at_rest()
        if self.prolongation is not None:
            self.prolongation.update(self.u)

    def restore(self) -> None:
        """Back to the committed state (the unknowns, the bordered scalar, every part)."""
        self.committed.restore()
        for part in self.parts:
            part.restore()

    def get_state(self) -> dict:
        """The committed state, read right after a commit: the unknowns and the state before
        (forms/committed.py) and every part's (its names behind its state_prefix). Values:
        (space, local array), a fem.Function or a number."""
        state = self.committed.get_state()
        for part in self.parts:
            if part.state_prefix is not None:
                state.update({part.state_prefix + name: value
                              for name, value in part.get_state().items()})
        return state

    def set_state(self, values: dict) -> None:
        """Become the committed state of a checkpoint (values: local arrays and numbers, as
        get_state named them), ready for the next step."""
        self.committed.set_state(values)
        for part in self.parts:
            prefix = part.state_prefix
            if prefix is not None:
                part.set_state({name[len(prefix):]: value for name, value in values.items()
                                if name.startswith(prefix)})
        self.set_load_factor(self.committed_load_factor)

    # -- output fields ---------------------------------------------------------------------------
    def fields(self) -> dict[str, tuple[ufl.core.expr.Expr, int]]:
        """Named output fields → (UFL expression, quadrature degree): every part's."""
        out = {}
        for part in self.parts:
            out.update(part.fields())
        return out

    def field_expression(self, name: str) -> fem.Expression:
        expr, degree = self.fields()[name]
        return _compat.expression(expr, quadrature_points(self.mesh_data.cell_type, degree),
                                  self.jit_options)
