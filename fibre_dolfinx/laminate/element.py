"""The multi-layer element (chapter 4, section 4.2): n plies in one element through the
thickness, viscous (or dry) inter-ply friction, per-ply materials and lay-up angles, and the
re-map and convection of the ply state (section 4.2.2).

This module: the plies and the laminate's forms. The slips' frames: ``frames``; the re-map:
``remap``; the scene tables: ``spec``.

Forms (eq. 4.1–4.6)
-------------------
  R_k^ℓ   = Σ_i ν_i ∫ σ_k,i : grad_x w_k h_k dA0                     (4.2), w_k = δu + δs_k
  v_k     = ((s_{k+1} − s_k) − (s_{k+1} − s_k)_n)/Δt                 (4.3), backward Euler
  τ_k     = friction law of v_k (viscous film: η(γ̇) v/h, γ̇ = |v|/h, eq. 4.4, 4.5, 4.11;
            or Coulomb at the interface pressure), from :mod:`fibre_dolfinx.friction`
  R_k^IF  = ∫ τ_k · (w_{k+1} − w_k) dA                                (4.6), the top ply's
            current area, on the 7-point rule of fig. 4.4 (degree 5)
with v projected on the top ply's current tangent plane. Materials are integrated as the
element technology says (3 points, SRI: fibres at 1 point, CMF: a DG0 assumed fibre strain per
ply and stiff family). Tangents: ufl.derivative of every part (the thesis gives none for the
friction); tests/test_laminate.py checks all blocks by central differences.

Compile cost. Every ply's displacement u + s_k is a Function of its own (kept equal to it
before every assembly), its fibre directions are Constants and its thickness a DG0 Function
(a coefficient, like the Constants, not a literal: partial plies, below): a ply's Jacobian
is the derivative by that one Function (ply variables, below), and plies of one structure
(Ply.structure: the same laws and fractions) have the same integrands of their own
coefficients. The residual and Jacobian are a `_compat.FormSum` of one part per ply and
interface, and only the first unit of every kind (ply 1, ply 2, the interface from ply 1, the
first interface between plies k > 1, their stacked pairs and condensations) is built and
compiled: every later ply's or interface's part is a `_compat.Instance` of that one's compiled
form, a dolfinx Form of the same ufcx kernels with its own coefficients (Ply.coefficients, in
the same order), with no UFL processing, FFCx signature or JIT lookup of its own. The set-up
compiles as many forms for 32 plies as for 4 (tests/test_laminate_plies.py; the 40-cell dome's
set-up with 16 plies 1.3 s against 8.3 s with a ply's share of UFL and FFCx work each,
docs/performance.md). Measured cold:
two plies compile in 18 s, as one; one kernel of the whole laminate took 79 s for two plies and
187 s for four. `FUSED_PLIES = False`: every ply's forms of their own (the reference path).

Ply variables. Newton's unknowns are z = [u, s_2, ..., s_n, ε̄]; the forms are assembled in
y = [u, d_2, ..., d_n, ε̄, w_1, ..., w_{n−1}], y = T·z, with every ply's displacement d_k = u +
s_k (ply 1's d_1 is u) and every interface's relative slip w_k = s_{k+1} − s_k (w_1 = s_2): a
ply's material work depends on its own d_k alone, one Jacobian block per rule where the
slips' variables give four (u-u, u-s, s-u, s-s: one element matrix four times), and one
residual vector where they give two; an interface's film (or a stacked pair's contact)
depends on its w_k and on u (the top ply's normal and area) alone, its residual −∫ τ·δw_k dA
one row, two blocks (∂/∂u at fixed slips, ∂/∂w_k) where the slips' variables give six (rows
s_{k+1}, s_k; columns u, s_{k+1}, s_k: the same two element matrices with signs). The relative
slips are variables of the assembly only (`relative`, blocks after the unknowns). The solver's
layout takes R_z = Tᵀ·R_y and K_z = Tᵀ·K_y·T through its prolongation (Prolongations.variables:
every y block as a signed sum of z blocks; layouts.Prolonged's P' = T·P): the same equations
to round-off (tests/test_laminate_plies.py, against the Newton residuals of the forms in z).

Stacked plies (``stacked = true``): the reference the element is measured against. Every ply
k ≥ 2 is a membrane of its own (3D slip, the top ply's element), held to its neighbours by a
normal penalty κ ((s_{k+1} − s_k)·n) (penalty contact of stacked plies on coincident meshes),
with the same friction.
"""

from __future__ import annotations

import numpy as np
import ufl
from dolfinx import fem

from ..core import _compat
from ..core.collective import agree
from ..core.curves import amplitude
from ..core.errors import NonConvergence, SceneError
from ..core.expressions import CoordinatePredicate
from ..core.spec import COMPONENTS
from ..mesh.locations import locate_dofs
from ..parts.base import LoadStep, Sheet
from ..physics import friction, indicators
from ..physics.kinematics import Kinematics, enclosed_angle, kinematics
from ..physics.materials import Setting, create_laws
from ..spaces.cell_average import CellAverage
from ..spaces.semi_quadratic import SemiQuadratic
from .frames import Prolongations, SlipFrames
from .remap import COURANT_LIMIT, COURANT_MARGIN, Remapper, ghost_cells
from .spec import PLY_SUFFIX

INTERFACE_DEGREE = 5          # the 7-point rule of fig. 4.4 (basix's degree-5 rule)
RATE_FLOOR = 1e-50            # film shear rate floor [1/s], as friction.RATE_FLOOR
FUSED_PLIES = True            # plies built alike share compiled forms (module doc)

UNMASKED_FIELDS = ("slip_", "interface_", "thickness_")   # present_cells: all cells


# -- the laminate -----------------------------------------------------------------------------

class Ply:
    """One ply: its displacement u + s, kinematics, laws and (CMF) assumed strains.

    The forms see the ply's displacement as a Function of its own, `displacement` = u + s,
    kept equal to it before every assembly (Laminate.before_assembly): the ply's material
    block is the derivative by that one Function, the block of the ply's displacement among
    the assembly's variables (module doc: ply variables; derivatives by u and by s of an
    expression in u + s sign differently in FFCx's cache: two plies compiled in twice the
    time of one, measured)."""

    def __init__(self, index: int, spec: dict, laminate: Laminate, slip: fem.Function):
        self.index, self.spec, self.slip = index, spec, slip
        msh = laminate.mesh
        self.label = spec["name"] or f"ply{index}"
        self.thickness = laminate.thickness_field(index, spec)     # DG0 (module doc)
        self.slip_n = fem.Function(slip.function_space, name=f"slip_previous_ply{index}")
        W = slip.function_space
        self.displacement = fem.Function(W, name=f"displacement_ply{index}")        # u + s
        self.displacement_n = fem.Function(W, name=f"displacement_previous_ply{index}")
        # re-mapped plies: G = ∂Y/∂X, where the material now at mesh point X came from (its
        # own reference Y), linear per cell; the mesh itself (P0) until the first re-map
        self.G = None
        # w = s_k − s_{k−1}, the relative slip to the ply above: a variable of the assembly
        # (Laminate: ply variables), set by the laminate where a film or contact acts
        self.relative: fem.Function | None = None
        if laminate.spec["remap"] and index > 1:
            self.G = fem.Function(laminate.remapper.DG1, name=f"reference_map_ply{index}")
            laminate.remapper.reset(self.G)
        self.laws = create_laws(spec["materials"], laminate.setting)
        for _, law in self.laws:
            if law.kind == "fibre" and isinstance(getattr(law, "a0", None), np.ndarray):
                # a Constant direction: every ply's forms share one kernel (module doc)
                law.a0 = fem.Constant(msh, _compat.ScalarType(law.a0))
        self.kin: Kinematics = kinematics(self.displacement, "membrane", self.thickness,
                                          mesh=msh, G=self.G)
        self.kin.E_previous = kinematics(self.displacement_n, "membrane", 1.0, mesh=msh,
                                         G=self.G).E
        self.stiff = [(nu, law) for nu, law in self.laws if nu > 0.0]
        self.assumed_strain = {}
        if laminate.technology.assumed_fibre_strain:
            W = _compat.space_like(laminate.DG0)        # a space (blocks) of its own
            self.assumed_strain = {
                law: fem.Function(W, name=f"assumed_fibre_strain_{law.family}_ply{index}")
                for _, law in self.stiff if law.kind == "fibre"}

    def coefficients(self) -> list:
        """Every Function and Constant this ply holds (its own and its laws'), in the order of
        a walk of its attributes: two plies built alike (structure) list theirs alike. Walked
        once, when the laminate's forms are built (its laws bound)."""
        if getattr(self, "_coefficients", None) is not None:
            return self._coefficients
        found, seen = [], set()

        def walk(x) -> None:
            if id(x) in seen:
                return
            seen.add(id(x))
            if isinstance(x, (fem.Function, fem.Constant)):
                found.append(x)
            elif isinstance(x, dict):
                for key, value in x.items():
                    walk(key)
                    walk(value)
            elif isinstance(x, (list, tuple)):
                for value in x:
                    walk(value)
            elif type(x).__module__.startswith("fibre_dolfinx") and hasattr(x, "__dict__"):
                for value in vars(x).values():
                    walk(value)
        walk(self)
        self._coefficients = found
        return found

    def structure(self) -> tuple:
        """What the forms of a ply take as literals: two plies of equal structure have the same
        integrands of their own coefficients (the angle is a Constant, the thickness a DG0
        field, so neither counts)."""
        def literal(law) -> str:
            params = dict(law.params)
            if isinstance(getattr(law, "a0", None), fem.Constant):
                params.pop("angle", None)
                params.pop("direction", None)
            return repr((type(law).__name__, law.family, params))
        return (self.G is None, tuple((nu, literal(law)) for nu, law in self.laws),
                tuple(law.family for law in self.assumed_strain))

    def sync(self, u: fem.Function) -> None:
        """displacement = u + s (local arrays: owned and ghost entries are current)."""
        self.displacement.x.array[:] = u.x.array + self.slip.x.array

    def cauchy(self, law) -> ufl.core.expr.Expr:
        if law in self.assumed_strain:
            return law.cauchy(self.kin, strain=self.assumed_strain[law])
        return law.cauchy(self.kin)

    def stress(self) -> ufl.core.expr.Expr:
        """σ_k = Σ_i ν_i σ_k,i (eq. 4.9)."""
        return sum(nu * self.cauchy(law) for nu, law in self.laws)


class Laminate(Sheet):
    """The plies, their slips and the forms of the multi-layer element (module doc)."""

    def __init__(self, scene: dict, u: fem.Function, mesh_data, technology, measures):
        self.scene, self.u, self.mesh_data = scene, u, mesh_data
        self.technology, self.measure = technology, measures
        msh = self.mesh = mesh_data.mesh
        self.comm = msh.comm
        self.spec = scene["laminate"]
        self.setting = Setting.of(scene)
        self.top_kin = kinematics(u, "membrane", 1.0, mesh=msh)   # the interfaces' normal, area
        self.dt = fem.Constant(msh, _compat.ScalarType(1.0))
        self.pressure = fem.Constant(msh, _compat.ScalarType(self.spec["pressure"]))
        # every ply's space of its own (its own blocks and supports), of one element and dofmap
        first = _compat.vector_space(msh, "Lagrange", 2, 3)
        self.spaces = [first] + [_compat.space_like(first) for _ in scene["ply"][1:]]
        self.DG0 = _compat.scalar_space(msh, "DG", 0)       # the plies' thickness (module doc)
        self.remapper = Remapper(self) if self.spec["remap"] else None
        self.step_courant = 0.0              # the last admitted step's re-map Courant number
        self._relabelled: list = []          # what the last commit's re-map took off the slips
        # the slips' Courant number left by the last commit (0 after a re-map: always, with
        # remap_courant 0) and how much its step added (increment_limit reads both)
        self._courant_left, self._courant_grown = 0.0, 0.0
        slips = [fem.Function(W, name=f"slip_ply{k}") for k, W in enumerate(self.spaces, 1)]
        self.plies = [Ply(k, spec, self, slip)
                      for k, (spec, slip) in enumerate(zip(scene["ply"], slips, strict=True), 1)]
        self.laws = [pair for ply in self.plies for pair in ply.laws]
        for _, law in self.laws:
            law.bind(u, measures.degree_of(law))
        self.slips = slips[1:]                  # the unknowns (ply 1 has none: a zero field)
        self.assumed = [(ply, law, e) for ply in self.plies for law, e in
                        ply.assumed_strain.items()]
        self.unknowns = [*self.slips, *(e for _, _, e in self.assumed)]
        self.top: SemiQuadratic | None = None       # the top ply's prolongation (see below)
        self.frames = []
        self.bcs, self._ramped = self._supports()
        self.load_factor = self.committed_factor = 0.0
        self.tractions = [self._traction(k) for k in range(1, len(self.plies))]
        # the relative slips w_k = s_{k+1} − s_k of the pairs with a film or a stacked contact:
        # variables of the assembly, not unknowns (module doc: ply variables), each held by
        # its lower ply (so that plies built alike substitute theirs: Ply.coefficients)
        for lower, tau in zip(self.plies[1:], self.tractions, strict=True):
            if tau is not None or self.spec["stacked"]:
                lower.relative = fem.Function(_compat.space_like(first),
                                              name=f"relative_slip_ply{lower.index}")
        self.relative = [ply.relative for ply in self.plies if ply.relative is not None]
        # the parts of plies built alike as instances of the first's compiled forms (module
        # doc: compile cost); False: every ply's forms of their own (the reference path)
        self.fused = FUSED_PLIES
        self._parts = None
        self._template_depends: dict[int, list] = {}
        # condensed CMF (element.assumed_strain): every ply's ε̄ = the cell average of its
        # fibre strain at every iterate, the constraint's own measure (_constraint)
        self._averages = []
        if self.assumed and measures.condensed(scene):
            dx = technology.measure(msh, "bulk", technology.quadrature)
            self._averages = self._cell_averages(dx)
            self.condensed = [self.block(e) for _, _, e in self.assumed]

    def _cell_averages(self, dx: ufl.Measure) -> list[CellAverage]:
        """Every ply's and family's condensed ε̄ (CellAverage): those of a ply built alike to an
        earlier one (ply k > 1 like ply 2, module doc) as that one's compiled forms."""
        averages, first = [], {}
        for ply, law, e in self.assumed:
            key = (ply.index > 1, law.family)
            like = None
            if self.fused and key in first:
                template_ply, template = first[key]
                substitute = _substitution((template_ply,), (ply,))
                like = None if substitute is None else (template, substitute)
            average = (CellAverage(e, None, None, dx, like=like) if like is not None else
                       CellAverage(e, law.kinematics(ply.kin).strain, ply.kin.dV(), dx))
            first.setdefault(key, (ply, average))
            averages.append(average)
        return averages

    def thickness_field(self, index: int, spec: dict) -> fem.Function:
        """Ply `index`'s thickness per cell: h where spec["where"] holds at the cell's midpoint
        (everywhere without it), residual_thickness × h elsewhere."""
        h = spec["thickness"]
        field = fem.Function(self.DG0, name=f"reference_thickness_ply{index}")
        field.x.array[:] = h
        if spec["where"] is not None:
            path = f"ply[{index - 1}].where"
            inside = CoordinatePredicate(spec["where"], path)
            factor = spec["residual_thickness"]
            agree(self.comm, lambda: field.interpolate(
                lambda x: np.where(inside(x), h, factor * h)))
            owned = self.DG0.dofmap.index_map.size_local
            found = self.comm.allreduce(int(np.count_nonzero(field.x.array[:owned] == h)))
            if found == 0:
                raise SceneError(path, spec["where"], "selects no cell (midpoints)")
        return field

    # -- unknowns and supports --------------------------------------------------------------
    def variable(self, ply: Ply) -> fem.Function:
        """The unknown whose block of the assembly is ply k's displacement d_k = u + s_k
        (module doc: ply variables): the block of s_k (of u for ply 1)."""
        return self.u if ply.index == 1 else ply.slip

    def block(self, unknown: fem.Function) -> int:
        """The block of an unknown in Newton's vector (0: the top ply's displacement), or of a
        relative slip among the assembly's variables (after the unknowns)."""
        if unknown is self.u:
            return 0
        return 1 + next(i for i, f in enumerate([*self.unknowns, *self.relative])
                        if f is unknown)

    def variables(self) -> list[fem.Function]:
        """The assembly's blocks (module doc: ply variables): u, the unknowns, the relative
        slips."""
        return [self.u, *self.unknowns, *self.relative]

    def _combinations(self) -> list[list[tuple[int, float]]]:
        """Every assembly block as a signed sum of Newton's blocks (y = T·z, module doc):
        d_k = u + s_k, ε̄ = ε̄, w_k = s_{k+1} − s_k."""
        slips = {self.block(s) for s in self.slips}
        rows = [[(b, 1.0)] + ([(0, 1.0)] if b in slips else [])
                for b in range(1 + len(self.unknowns))]
        for upper, lower in zip(self.plies[:-1], self.plies[1:], strict=True):
            if lower.relative is not None:             # w = s_k − s_{k−1} (s_1 = 0)
                rows.append([(self.block(lower.slip), 1.0)] + (
                    [(self.block(upper.slip), -1.0)] if upper.index > 1 else []))
        return rows

    def prolongation(self, top: SemiQuadratic) -> Prolongations:
        """The prolongations of blocks 0..n−1: the top ply's and the plies' slip frames (semi-
        quadratic slips with a semi-quadratic top ply, ML_SQTR)."""
        self.top = top
        if self.spec["stacked"]:        # every ply the top ply's element, 3D, of its own
            self.frames = [SemiQuadratic(W, top.tangential, top.free)
                           for W in self.spaces[1:]]
            for frames in self.frames:
                frames.norm_with_block0 = True
            return Prolongations([top, *self.frames], self._combinations())
        sq = None if top.tangential else top
        self.frames = [SlipFrames(W, s, self.u, self.spec["reference_direction"], sq)
                       for W, s in zip(self.spaces[1:], self.slips, strict=True)]
        return Prolongations([top, *self.frames], self._combinations())

    def _supports(self) -> tuple[list, list]:
        """Dirichlet conditions of the [[bc]] entries with `ply`: on that ply's slip."""
        bcs, ramped = [], []
        for i, spec in enumerate(self.scene["bc"]):
            for k in spec.get("ply") or []:    # every ply of the list, alike
                path, W = f"bc[{i}]", self.spaces[k - 1]
                for c in spec["fix"] or []:
                    dofs = locate_dofs(path, spec, W, self.mesh_data, COMPONENTS.index(c))
                    zero = fem.Constant(self.mesh, _compat.ScalarType(0.0))
                    bcs.append(_compat.dirichletbc(zero, dofs, W, COMPONENTS.index(c)))
                for c, value in (spec["displacement"] or {}).items():
                    dofs = locate_dofs(path, spec, W, self.mesh_data, COMPONENTS.index(c))
                    g = fem.Constant(self.mesh, _compat.ScalarType(0.0))
                    bcs.append(_compat.dirichletbc(g, dofs, W, COMPONENTS.index(c)))
                    ramped.append((g, value, spec["ramp"]))
        return bcs, ramped

    def go_to(self, step: LoadStep) -> None:
        """The laws' time; prescribed slips at λ; Δt of the step (friction rates). With remap
        a prescribed slip is that of the step, g(λ) − g(λ_n): each re-map starts the slips
        from zero."""
        super().go_to(step)
        lam, dt = step.load_factor, step.dt
        self.load_factor = lam
        for constant, value, curve in self._ramped:
            start = amplitude(curve, self.committed_factor) if self.remapper else 0.0
            constant.value = (amplitude(curve, lam) - start) * value
        if dt > 0.0:            # dt = 0 only when the problem returns to a converged state
            self.dt.value = dt

    # -- forms ------------------------------------------------------------------------------
    def _traction(self, k: int) -> ufl.core.expr.Expr:
        """τ on ply k + 1 from ply k (eq. 4.3–4.5), from the slip rate over the step."""
        upper, lower = self.plies[k - 1], self.plies[k]
        rate = ((lower.slip - upper.slip) - (lower.slip_n - upper.slip_n)) / self.dt
        n = self.top_kin.n
        rate = rate - ufl.dot(rate, n) * n               # in the top ply's tangent plane
        if self.spec["friction"] == "none":
            return None
        return friction.traction(self.spec["friction"], rate, self.pressure)

    def interface_measure(self) -> ufl.Measure:
        return ufl.dx(domain=self.mesh, metadata={"quadrature_degree": INTERFACE_DEGREE})

    def _material_work(self, ply: Ply, test) -> ufl.Form:
        """Σ_i ν_i ∫ σ_k,i : grad_x w h_k dA0 (eq. 4.2) for a virtual displacement of ply k
        (with the multi-field element's stabilisation, if any: spaces/elements.py)."""
        grad_w = ply.kin.grad_x(test)
        work = sum(nu * ufl.inner(ply.cauchy(law), grad_w) * ply.kin.dV() * self.measure(law)
                   for nu, law in ply.stiff)
        alpha = self.scene["element"]["stabilisation"]
        if alpha > 0.0 and ply.assumed_strain:
            dx = self.technology.measure(self.mesh, "bulk", self.technology.quadrature)
            energy = sum(0.5 * alpha * nu * law.modulus()
                         * (law.kinematics(ply.kin).strain - ply.assumed_strain[law]) ** 2
                         * ply.kin.dV() * dx
                         for nu, law in ply.stiff if law in ply.assumed_strain)
            work += ufl.derivative(energy, ply.displacement, test)
        return work

    def condense(self) -> None:
        """Every ply's ε̄_f ← ∫_e ε_f(u + s_k) dV / ∫_e dV at the current iterate (the
        constraint of _constraint solved exactly, cell by cell)."""
        if self._averages:
            for ply in self.plies:
                ply.sync(self.u)
            for average in self._averages:
                average()

    def _constraint(self, ply: Ply, law, e: fem.Function) -> ufl.Form:
        """∫ q (ε_f(u_k) − ε̄_f) dV per CMF family of a ply (eq. 3.3, 3.5)."""
        dx = self.technology.measure(self.mesh, "bulk", self.technology.quadrature)
        strain = law.kinematics(ply.kin).strain
        return ufl.TestFunction(e.function_space) * (strain - e) * ply.kin.dV() * dx

    def residual_parts(self) -> list[list[tuple]]:
        """Per block of Newton's vector, the parts of its residual with their dependencies:
        (form, [(coefficient, unknown)]): the form's derivative by `coefficient` in the
        direction of `unknown`'s trial function is its Jacobian block in that unknown's
        column (a ply's displacement u + s stands for u and for s alike). A part of a ply,
        interface or stacked pair built alike to an earlier one (module doc: compile cost) is
        that one's `_compat.Instance` with this one's coefficients; the parts of every block
        in the order of the plies, then the interfaces, then the stacked pairs."""
        if self._parts is None:
            blocks: list[list] = [[] for _ in self.variables()]
            for row, form, depends in self._all_parts():
                blocks[self.block(row)].append((form, depends))
            self._parts = blocks
        return self._parts

    def _units(self) -> list[tuple]:
        """(kind, plies, builder) of every ply, interface and stacked pair: the builder's parts
        of two units of one kind are alike when their plies are (Ply.structure)."""
        units = [(("ply", ply.index > 1), (ply,), self._ply_parts) for ply in self.plies]
        for k, tau in enumerate(self.tractions, start=1):
            if tau is not None:
                upper, lower = self.plies[k - 1], self.plies[k]
                units.append((("interface", upper.index > 1), (upper, lower),
                              lambda a, b, tau=tau: self._interface_parts(a, b, tau)))
        if self.spec["stacked"]:
            units += [(("stacked", upper.index > 1), (upper, lower), self._stacked_parts)
                      for upper, lower in zip(self.plies[:-1], self.plies[1:], strict=True)]
        return units

    def _all_parts(self) -> list[tuple]:
        """[(row unknown, form or Instance, depends)] of every unit (residual_parts)."""
        parts, templates = [], {}
        for kind, plies, build in self._units():
            template = templates.get(kind) if self.fused else None
            substitute = template and _substitution(template[0], plies)
            if not self.fused:
                parts += build(*plies)
            elif substitute is None:          # the first of its kind (or not alike): compiled
                built = [(row, _compat.Template(form), depends)
                         for row, form, depends in build(*plies)]
                self._template_depends.update((id(t), depends) for _, t, depends in built)
                templates.setdefault(kind, (plies, built))
                parts += [(row, _compat.Instance(t, {}), depends) for row, t, depends in built]
            else:
                for _, t, _ in template[1]:
                    _check_substitution(t, template[0], substitute)

                def get(x, s=substitute):
                    return s.get(id(x), x)
                parts += [(get(row), _compat.Instance(t, substitute),
                           [(get(c), get(unknown)) for c, unknown in depends])
                          for row, t, depends in template[1]]
        return parts

    def _ply_parts(self, ply: Ply) -> list[tuple]:
        """The material work of a ply (eq. 4.2) and its CMF constraints, on its displacement's
        block (module doc: ply variables)."""
        d, row = ply.displacement, self.variable(ply)
        depends = [(d, row)] + [(e, e) for e in ply.assumed_strain.values()]
        parts = [(row, self._material_work(ply, ufl.TestFunction(row.function_space)), depends)]
        parts += [(e, self._constraint(ply, law, e), [(d, row), (e, e)])
                  for law, e in ply.assumed_strain.items()]
        return parts

    def _pair_parts(self, lower: Ply, work) -> list[tuple]:
        """The part of a form that acts between ply k and ply k + 1 = `lower` through their
        relative slip w = s_{k+1} − s_k and the top ply's u (an interface's film, a stacked
        pair's contact): work(v) is its residual for the test v of w (module doc: ply
        variables), in the columns of u (at fixed slips) and w."""
        w = lower.relative
        return [(w, work(ufl.TestFunction(w.function_space)),
                 [(self.u, self.u), (lower.slip, w)])]

    def _interface_parts(self, upper: Ply, lower: Ply, tau) -> list[tuple]:
        """The film's traction τ on ply k + 1 and −τ on ply k (eq. 4.6): the residual
        −∫ τ·(δs_{k+1} − δs_k) dA = −∫ τ·δw dA."""
        area = 1.0 / self.top_kin.thickness_ratio           # dA/dA0 of the top ply
        dA = self.interface_measure()
        return self._pair_parts(lower, lambda v: -ufl.dot(tau, v) * area * dA)

    def _stacked_parts(self, upper: Ply, lower: Ply) -> list[tuple]:
        """The normal penalty contact of neighbouring stacked plies: κ g n on ply k + 1, −κ g n
        on ply k, g = (s_{k+1} − s_k)·n."""
        area = 1.0 / self.top_kin.thickness_ratio
        dA = self.interface_measure()
        n, kappa = self.top_kin.n, self.contact_penalty()
        gap = ufl.dot(lower.slip - upper.slip, n)
        return self._pair_parts(lower, lambda v: kappa * gap * ufl.dot(v, n) * area * dA)

    def contact_penalty(self) -> float:
        """κ [N/mm³] of stacked plies: the factor times E h / h_e² of the stiffest ply."""
        size = self.mesh_data.element_size()
        stiffness = max(ply.spec["thickness"] * sum(nu * law.modulus() for nu, law in ply.laws)
                        for ply in self.plies)
        return self.spec["contact_penalty"] * stiffness / size ** 2

    def residuals(self, extra: ufl.Form | None) -> list[_compat.FormSum]:
        """The residual of every block; `extra`: block 0's other terms (inertia, contact)."""
        parts = self.residual_parts()
        out = []
        for i, block in enumerate(parts):
            forms = [form for form, _ in block]
            if i == 0 and extra is not None:
                forms.append(extra)
            out.append(_compat.FormSum(forms))
        return out

    def jacobian(self, residuals: list, extra: ufl.Form | None, external: ufl.Form | None,
                 parts_tangent: ufl.Form | None) -> _compat.BlockSum:
        """ufl.derivative of every residual part by every unknown it depends on, one block
        array per part (module doc: compile cost); block 0's other terms (`extra`, less
        `external` with the load stiffness) are forms in u only. The thesis' tangent is
        refused for laminates (scene validation), so `parts_tangent` is not used."""
        if external is not None:
            extra = -external if extra is None else extra - external
        n = len(self.variables())
        arrays = []
        derivatives: dict[tuple, _compat.Template] = {}      # of a template, by (d, unknown)
        for i, block in enumerate(self.residual_parts()):
            for form, depends in block:
                if not isinstance(form, _compat.Instance):
                    arrays.append({(i, self.block(unknown)): ufl.derivative(
                        form, coefficient, ufl.TrialFunction(unknown.function_space))
                        for coefficient, unknown in depends})
                    continue
                template, array = form.template, {}
                for (_, unknown), (c0, unknown0) in zip(
                        depends, self._template_depends[id(template)], strict=True):
                    key = (id(template), id(c0), id(unknown0))
                    if key not in derivatives:
                        derivatives[key] = _compat.Template(ufl.derivative(
                            template.expr, c0, ufl.TrialFunction(unknown0.function_space)))
                    array[i, self.block(unknown)] = _compat.Instance(derivatives[key],
                                                                     form.substitute)
                arrays.append(array)
        if extra is not None:
            arrays.append({(0, 0): ufl.derivative(extra, self.u,
                                                  ufl.TrialFunction(self.u.function_space))})
        return _compat.BlockSum(arrays, n)

    # -- state over the load path -----------------------------------------------------------
    def before_assembly(self) -> None:
        """The plies' displacements and laws at the new iterate (return mappings), with each
        ply's kinematics."""
        for ply in self.plies:
            ply.sync(self.u)
            for _, law in ply.laws:
                law.update(ply.kin)

    def admit(self) -> bool:
        """With remap, the slips since the last re-map must stay within the convection's reach
        (COURANT_LIMIT, section 4.2.2): a step that takes them beyond it fails and is cut back,
        on every rank (the Courant number is reduced over the ranks)."""
        if self.remapper is not None:
            for ply in self.plies[1:]:
                ply.sync(self.u)
            courant = self.remapper.step_courant(self.plies[1:])
            if courant > COURANT_LIMIT:
                raise NonConvergence(-101, f"REMAP_COURANT ({courant:.2f} > {COURANT_LIMIT}: "
                                     "the plies slid too far for one re-map)", 0)
            self.step_courant = courant
        return super().admit()

    def _remaps_now(self) -> bool:
        """Whether this commit re-maps: after every step (remap_courant 0, section 4.2.2), or
        once the slips since the last re-map reach remap_courant (their Courant number, the
        one admit() measured)."""
        return self.remapper is not None and self.step_courant >= self.spec["remap_courant"]

    def increment_limit(self, increment: float) -> float | None:
        """With remap: the next increment that keeps its re-map within COURANT_LIMIT if the
        plies slide as fast as in the step just converged (the Courant number grows with the
        increment), with COURANT_MARGIN: a run whose nominal step is too large for the re-map
        then steps below it instead of being refused every other step."""
        if self.remapper is None or not self._courant_grown > 0.0:
            return None
        headroom = COURANT_MARGIN * COURANT_LIMIT - self._courant_left
        return increment * headroom / self._courant_grown

    def commit(self) -> None:
        """A converged step: the laws' state committed; the state the next step's rates start
        from; with remap, the plies re-mapped onto the mesh first (their state convected, their
        slips zero), at every step or once their slips reach remap_courant. After the frames'
        update (forms/problem.py: the parts' order)."""
        super().commit()
        self._relabelled = []
        remaps = self._remaps_now()
        if self.remapper is not None:    # the step's growth of the slips' Courant number, and
            # what is left after this commit (increment_limit: the next step's headroom)
            self._courant_grown = self.step_courant - self._courant_left
            self._courant_left = 0.0 if remaps else self.step_courant
        if remaps:
            for ply in self.plies[1:]:
                ply.sync(self.u)
                self._relabelled.append((ply.slip, ply.slip.x.array.copy()))
                self.remapper.remap(ply)
            self.committed_factor = self.load_factor
        for ply in self.plies:
            ply.sync(self.u)
            ply.slip_n.x.array[:] = ply.slip.x.array
            ply.displacement_n.x.array[:] = ply.displacement.x.array

    def relabelled(self) -> list[tuple[fem.Function, np.ndarray]]:
        """The re-map of the last commit set every ply's slip s_k back to zero: the material
        now at a mesh label came from s_k behind it, so the state before is −s_k in the new
        labels (parts/base.py). A ply slipping steadily then starts the next step from the
        last step's slip (with the extrapolating predictor), not from rest."""
        pairs, self._relabelled = self._relabelled, []
        return pairs

    def get_state(self) -> dict:
        """The committed state beside the unknowns (parts/base.py's protocol): the plies' laws'
        history (material[i].NAME, as a sheet's), and as laminate.NAME per ply its slip and
        displacement at the last commit and, re-mapped, its reference map Ĝ (and a partial
        ply's convected thickness, the labels of followed material points); the slips' Courant
        number since the last re-map and its last step's growth; the load factor
        the re-mapped slips count from. (The slips and CMF strains are the problem's
        unknowns.)"""
        state = {"laminate.committed_factor": self.committed_factor,
                 "laminate.courant_left": self._courant_left,
                 "laminate.courant_grown": self._courant_grown}
        for ply in self.plies:
            state[f"laminate.ply{ply.index}.slip_previous"] = ply.slip_n
            state[f"laminate.ply{ply.index}.displacement_previous"] = ply.displacement_n
            if ply.G is not None:
                state[f"laminate.ply{ply.index}.reference_map"] = ply.G
                if ply.spec["where"] is not None:     # convected with the ply (remap.py)
                    state[f"laminate.ply{ply.index}.thickness"] = ply.thickness
        if self.remapper is not None:                 # material points followed (contours)
            for (index, name), labels in self.remapper.tracers.items():
                state[f"laminate.ply{index}.tracers.{name}"] = labels
        return {**super().get_state(), **state}

    def set_state(self, values: dict) -> None:
        super().set_state(values)
        values = {k[len("laminate."):]: v for k, v in values.items() if k.startswith("laminate.")}
        self.committed_factor = self.load_factor = float(values["committed_factor"])
        self._courant_left = float(values["courant_left"])
        self._courant_grown = float(values["courant_grown"])
        for ply in self.plies:
            pairs = [("slip_previous", ply.slip_n), ("displacement_previous", ply.displacement_n)]
            if ply.G is not None:
                pairs.append(("reference_map", ply.G))
                if ply.spec["where"] is not None:
                    pairs.append(("thickness", ply.thickness))
            for name, function in pairs:
                function.x.array[:] = values[f"ply{ply.index}.{name}"]
                function.x.scatter_forward()
        if self.remapper is not None:
            for (index, name), labels in self.remapper.tracers.items():
                labels[:] = np.asarray(values[f"ply{index}.tracers.{name}"]).reshape(-1, 3)

    def current_thickness(self) -> ufl.core.expr.Expr:
        """Σ_k h_k · h/h0 of ply k: the laminate's current thickness [mm] (a ghost ply's
        residual part included)."""
        return sum(ply.kin.h0 * ply.kin.thickness_ratio for ply in self.plies)

    def present_cells(self, field: str, cells: np.ndarray) -> np.ndarray:
        """A field of partial ply k (suffix _ply<k>, ply.where): the cells that hold more of the
        ply than of its ghost (remap.ghost_cells: the re-maps move the ply's edge over the
        mesh, so a probe's `where` in mesh coordinates no longer finds the blank; outside it the
        ghost, 1e-6 of the ply, is strained by what holds it, at stresses that carry no
        force); every other field (an interface's slip_ and interface_ fields, and the ply's
        thickness, which tells where ply and ghost are): all `cells`."""
        match = PLY_SUFFIX.search(field)
        if match is None or field.startswith(UNMASKED_FIELDS):
            return cells
        ply = self.plies[int(match.group(1)) - 1]
        if ply.spec["where"] is None:
            return cells
        return cells[~ghost_cells(ply)[cells]]

    def stiffness_scale(self) -> float:
        """Σ_k h_k Σ_i ν_i E_i [N/mm]: the laminate's membrane stiffness scale."""
        return sum(ply.spec["thickness"] * sum(nu * law.modulus() for nu, law in ply.laws)
                   for ply in self.plies)

    # -- outputs ----------------------------------------------------------------------------
    def fields(self) -> dict[str, tuple[ufl.core.expr.Expr, int]]:
        """Per ply (suffix _ply<k>): the laws' fields (fibre directions, strains, stresses),
        thickness, fibre and shear angle (fig. 4.16), S2 and the smaller principal stretch
        (section 4.5); per interface k (to ply k + 1): the slip s_{k+1} − s_k and the
        traction on ply k + 1."""
        out, quadrature = {}, self.measure.degree
        for ply in self.plies:
            k, kin = ply.index, ply.kin
            out[f"thickness_ply{k}"] = (kin.h0 * kin.thickness_ratio, quadrature)
            directions = []
            for _, law in ply.laws:
                degree = self.measure.degree_of(law)
                for name, expr in law.fields(kin).items():
                    out[f"{name}_ply{k}"] = (expr, degree)
                if law.kind == "fibre":
                    directions.append((law, degree))
                if law in ply.assumed_strain:     # CMF: the element's strain and stress
                    f, strain = law.family, ply.assumed_strain[law]
                    out[f"fibre_strain_{f}_ply{k}"] = (strain, degree)
                    out[f"fibre_stress_{f}_ply{k}"] = (law.element_fibre_stress(
                        kin, ply.cauchy(law), strain), degree)
            if len(directions) >= 2:
                (law1, degree), (law2, _) = directions[:2]
                angle = enclosed_angle(out[f"fibre_direction_{law1.family}_ply{k}"][0],
                                       out[f"fibre_direction_{law2.family}_ply{k}"][0])
                initial = enclosed_angle(law1.reference_direction(kin),
                                         law2.reference_direction(kin))
                out[f"fibre_angle_ply{k}"] = (angle, degree)
                out[f"shear_angle_ply{k}"] = (angle - initial, degree)
            # the wrinkling indicators of section 4.5 per ply (fibre_dolfinx.indicators)
            out[f"principal_stress_2_ply{k}"] = (
                indicators.second_principal_stress(ply.stress()), quadrature)
            out[f"principal_stretch_2_ply{k}"] = (
                indicators.second_principal_stretch(kin.F), quadrature)
        for k, tau in enumerate(self.tractions, start=1):
            slip = self.plies[k].slip - self.plies[k - 1].slip
            out[f"slip_ply{k}"] = (slip, INTERFACE_DEGREE)
            out[f"slip_magnitude_ply{k}"] = (ufl.sqrt(ufl.dot(slip, slip)), INTERFACE_DEGREE)
            if tau is None:           # friction = "none": a zero field, not a folded float
                tau = fem.Function(_compat.vector_space(self.mesh, "DG", 0, 3),
                                   name=f"no_interface_traction_ply{k}")
            out[f"interface_traction_ply{k}"] = (tau, INTERFACE_DEGREE)
            out[f"interface_traction_magnitude_ply{k}"] = (
                ufl.sqrt(ufl.dot(tau, tau) + RATE_FLOOR ** 2), INTERFACE_DEGREE)
        return out


def _substitution(template: tuple[Ply, ...], plies: tuple[Ply, ...]) -> dict | None:
    """{id(x): y} from the template's plies' Functions, Constants and spaces to those of
    `plies`, ply by ply (Ply.coefficients); None when a pair is not alike (another structure,
    another element or shape)."""
    substitute: dict[int, object] = {}
    for a, b in zip(template, plies, strict=True):
        if a is b:
            continue
        if a.structure() != b.structure():
            return None
        ours, theirs = a.coefficients(), b.coefficients()
        if len(ours) != len(theirs):
            return None
        for x, y in zip(ours, theirs, strict=True):
            if x is y:
                continue
            if type(x) is not type(y):
                return None
            if isinstance(x, fem.Function):
                if x.ufl_element() != y.ufl_element():
                    return None
                substitute[id(x.function_space)] = y.function_space
            elif x.value.shape != y.value.shape:
                return None
            substitute[id(x)] = y
    return substitute


def _check_substitution(template: _compat.Template, plies: tuple[Ply, ...],
                        substitute: dict) -> None:
    """Every Function of the template's plies in its form (named ..._ply<k>) has a substitute:
    a ply's Function that Ply.coefficients does not reach would be shared silently."""
    own = {f"ply{ply.index}" for ply in plies}
    for c in template.coefficients():
        if (isinstance(c, fem.Function) and c.name.rsplit("_", 1)[-1] in own
                and id(c) not in substitute):
            raise RuntimeError(f"{c.name} of a laminate's template form has no substitute")
