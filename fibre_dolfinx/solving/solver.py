"""One thin wrapper over PETSc SNES (newtonls) for lists of residual forms and unknowns.

The wrapper composes three pieces and adds only what SNES needs from them:
  :class:`~fibre_dolfinx.assembly.Assembly`  the compiled forms (residual F_i − ext_i − nodal
      loads, Jacobian blocks) and their assembly;
  a layout of :mod:`~fibre_dolfinx.layouts`  what Newton's vector is — the full blocks, a
      prolongation of reduced unknowns (u = u_n + T·Δq), or the blocks bordered by a global
      scalar — with the supports acting on the Newton increment;
  :mod:`~fibre_dolfinx.convergence`  ε_u = ||R − F|| / ||R||, ε_d = ||Δu|| / ||u|| (eq. 2.48), the
      power n = log ε_i / log ε_{i−1} (eq. C.23) after every iteration, and the stopping rule: a
      step converges when ε_u ≤ eps_u and ε_d ≤ eps_d for every unknown, or, with
      roundoff_stop, when ε_d has stagnated at round-off level; anything else raises
      NonConvergence.
The internal-force vector of the displacement is kept from the residual assembly, so ε_u and
reactions cost nothing extra. PETSc options live under a per-solver prefix and are removed
again by close(). A Python exception inside a callback aborts all ranks in parallel.
"""

from __future__ import annotations

import itertools
import sys
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Protocol

import numpy as np
from petsc4py import PETSc

from ..core import _compat
from ..core.errors import NonConvergence, SceneError
from ..core.spec import Key, Spec, boolean, choice, integer, non_negative, petsc_options
from . import convergence, nullspace
from .assembly import Assembly
from .layouts import Blocks, Bordered, Prolonged
from .petsc_options import base_options, unused

REASONS = {v: k for k, v in vars(PETSc.SNES.ConvergedReason).items() if isinstance(v, int)}
KSP_REASONS = {v: k for k, v in vars(PETSc.KSP.ConvergedReason).items() if isinstance(v, int)}
VERDICTS = {"converged": PETSc.SNES.ConvergedReason.CONVERGED_FNORM_RELATIVE,
            "roundoff": PETSc.SNES.ConvergedReason.CONVERGED_SNORM_RELATIVE,
            "at_rest": PETSc.SNES.ConvergedReason.CONVERGED_FNORM_ABS,
            "diverged": PETSc.SNES.ConvergedReason.DIVERGED_FNORM_NAN,
            "exploded": PETSc.SNES.ConvergedReason.DIVERGED_DTOL,
            None: PETSc.SNES.ConvergedReason.ITERATING}
_instances = itertools.count()

SOLVER_SPEC: Spec = {
    "tangent": Key(choice("ufl", "thesis", "symmetric"), "ufl",
                   "ufl: ufl.derivative of the residual; thesis: the hand-derived tangents; "
                   "symmetric: eq. C.20 without the density-change term of C.26 (inconsistent "
                   "when the density change is neglected: appendix C.4's slow case)"),
    "line_search": Key(choice("basic", "bt", "l2", "cp"), "basic", "SNES line search"),
    "eps_u": Key(non_negative, 1e-9, "unbalance norm tolerance, eq. 2.48"),
    "eps_d": Key(non_negative, 1e-9, "displacement norm tolerance, eq. 2.48"),
    "max_it": Key(integer(1), 25, "Newton iterations per step"),
    "divergence": Key(non_negative, 0.0, "give a step up as diverged (cut back at once) when "
                      "its residual norm exceeds this multiple of the norm at iteration 0, "
                      "e.g. 1e4 (0: run to max_it)"),
    "load_stiffness": Key(boolean, True, "include the linearisation of follower loads "
                          "(eq. G.5-G.11); false: the material tangent only (table G.1)"),
    "roundoff_stop": Key(boolean, True, "accept a step whose increments stagnate at round-off "
                         "(eps_d < 1e-13 and no longer decreasing) while its unbalance is "
                         "small (eps_u <= 1e-6, or 1e-6 of the step's first residual)"),
    "linear_solver": Key(choice("mumps", "superlu_dist", "petsc"), "mumps", "LU package"),
    "petsc_options": Key(petsc_options, {}, "extra PETSc options, e.g. { ksp_type = 'gmres' }"),
    "near_null_space": Key(choice(*nullspace.NEAR_NULL_SPACES), "none",
                           "rigid_body: the displacement's rigid-body modes on the Jacobian, "
                           "for algebraic multigrid (pc_type = 'gamg'); not with a prolongation"),
}


@dataclass(frozen=True)
class SolverSettings:
    """How Newton solves a problem: the ``[solver]`` table's values (SOLVER_SPEC: tolerances of
    eq. 2.48, iterations, the divergence and round-off rules, line search, LU package, the
    near-null space) and the PETSc options of the scene and the command line, frozen."""

    eps_u: float = 1e-9
    eps_d: float = 1e-9
    max_it: int = 25
    divergence: float = 0.0
    roundoff_stop: bool = True
    line_search: str = "basic"
    linear_solver: str = "mumps"
    petsc_options: Any = field(default_factory=lambda: MappingProxyType({}))
    near_null_space: str = "none"
    timing_split: bool = True     # PETSc's event log splits factorisation from solves

    def __post_init__(self):
        object.__setattr__(self, "petsc_options", MappingProxyType(dict(self.petsc_options)))

    @classmethod
    def of(cls, spec: dict, options: dict | None = None) -> SolverSettings:
        """From a validated [solver] table; `options`: PETSc options added to its own."""
        return cls(eps_u=spec["eps_u"], eps_d=spec["eps_d"], max_it=spec["max_it"],
                   divergence=spec["divergence"], roundoff_stop=spec["roundoff_stop"],
                   line_search=spec["line_search"], linear_solver=spec["linear_solver"],
                   petsc_options={**spec["petsc_options"], **(options or {})},
                   near_null_space=spec["near_null_space"])


class NewtonProblem(Protocol):
    """What the solver takes from a problem (forms/problem.py's MechanicsProblem keeps it)."""

    residuals: list                 # block residual forms (internal side)
    external: list                  # block external-work forms (or None), subtracted
    unknowns: list                  # the block Functions [u, ...]
    variables: list                 # the forms' blocks: the unknowns, then derived ones
    jacobian: list                  # block Jacobian forms
    bcs: list                       # Dirichlet conditions
    prolongation: Any               # u = u_n + T·Δq (or None)
    scalar: Any                     # a bordered global scalar unknown (or None)
    jit_options: dict
    condensed: list[int]            # blocks eliminated cell by cell at every iterate

    def before_assembly(self) -> None: ...
    def nodal_loads(self, residual_owned: np.ndarray) -> None: ...
    def condense(self) -> None: ...


class SNESSolver:
    """Newton's method on the blocks [u_0, u_1, ...] of a problem; block 0 is the
    displacement. `bcs`: other Dirichlet conditions than the problem's (a patch test's)."""

    def __init__(self, problem: NewtonProblem, settings: SolverSettings = SolverSettings(), *,
                 on_iteration: Callable[[dict], None] | None = None,
                 should_stop: Callable[[], bool] | None = None, bcs: list | None = None):
        unknowns, prolongation, scalar = problem.unknowns, problem.prolongation, problem.scalar
        jit_options = problem.jit_options
        self.settings = settings
        self.unknowns = unknowns
        self.comm = unknowns[0].function_space.mesh.comm
        self.eps_u, self.eps_d = settings.eps_u, settings.eps_d
        self.roundoff_stop, self.divergence = settings.roundoff_stop, settings.divergence
        self.on_iteration, self.before_assembly = on_iteration, problem.before_assembly
        self.condensed, self.condense = problem.condensed, problem.condense
        self.should_stop = should_stop      # collective: True ends the solve as not converged
        self.timing = {"jit_s": 0.0, "assemble_s": 0.0, "solve_s": 0.0}
        # the overheads around Newton's assembly and solve (issue 26 item 3), each measured:
        # local_updates_s (inside assemble_s: the parts' before_assembly, the tools' gaps and
        # the laws' return mappings), monitor_s (per iteration: ε_u, ε_d and the probes of the
        # journal; outside solve_s), and per converged step step_probes_s, commit_s (the parts'
        # commit: frames, re-map, contact state), output_s (field files) and journal_s (the
        # journal line and the summary), filled in by solving.stepping and the runner
        self.timing.update(local_updates_s=0.0, monitor_s=0.0, step_probes_s=0.0,
                           commit_s=0.0, output_s=0.0, journal_s=0.0)
        # inside solve_s, from PETSc's log: factor_s (PCSetUp: LU analysis + factorisation, or
        # an AMG set-up) and linear_solve_s (KSPSolve: triangular solves, Krylov iterations)
        self.timing_split = timing_split = settings.timing_split
        self.linear = {"pc_setups": 0, "symbolic_factorisations": 0,
                       "numeric_factorisations": 0, "linear_solves": 0, "krylov_iterations": 0,
                       "ksp_reason": ""}
        if timing_split:
            _compat.petsc_log_begin()
            self.timing.update(factor_s=0.0, linear_solve_s=0.0)

        t0 = time.perf_counter()
        self.assembly = Assembly(problem.residuals, unknowns, problem.jacobian,
                                 problem.bcs if bcs is None else bcs, problem.external,
                                 problem.nodal_loads, jit_options, problem.variables)
        if scalar is not None and prolongation is not None:
            raise ValueError("a scalar unknown cannot be combined with a prolongation")
        if scalar is not None:
            self.layout = Bordered(self.assembly, scalar, jit_options)
        elif prolongation is not None:
            self.layout = Prolonged(self.assembly, prolongation)
        else:
            self.layout = Blocks(self.assembly)
        self.timing["jit_s"] = time.perf_counter() - t0
        self.x, self.A = self.layout.x, self.layout.A
        self.near_null_space = None
        if settings.near_null_space == "rigid_body":
            if prolongation is not None:
                raise SceneError("solver.near_null_space", settings.near_null_space,
                                 "the element's reduced unknowns (a prolongation) have no "
                                 "rigid-body modes here")
            self.near_null_space = nullspace.attach(self.A, unknowns[0].function_space, self.x)
        self.x_prev = self.x.duplicate()
        self.reaction = self.layout.reaction      # owned nodal forces of block 0: reactions
        self.history: list[dict] = []

        self.prefix = f"fibre{next(_instances)}_"
        self.user_options = dict(settings.petsc_options)
        self.options = base_options(settings.line_search, settings.max_it,
                                    settings.linear_solver)
        self.options.update(self.user_options)
        db = PETSc.Options()
        for key, value in self.options.items():
            db[self.prefix + key] = value
        snes = PETSc.SNES().create(self.comm)
        snes.setOptionsPrefix(self.prefix)
        snes.setFunction(self._collective(self._residual), self.layout.b)
        snes.setJacobian(self._collective(self._jacobian), self.A)
        snes.setMonitor(self._collective(self._monitor))
        snes.setConvergenceTest(self._collective(self._converged))
        if self.condensed:
            self._trial = self.x.duplicate()
            snes.setLineSearchPreCheck(self._collective(self._precheck))
        snes.setFromOptions()
        snes.getKSP().setFromOptions()
        self.snes = snes
        self._field_split()

    def _field_split(self) -> None:
        """pc_type = fieldsplit: the fields are the displacement ("0") and the assumed fibre
        strains ("1"), so that fieldsplit_0_* and fieldsplit_1_* options address them."""
        pc = self.snes.getKSP().getPC()
        if pc.getType() != "fieldsplit":
            return
        u, strains = self.layout.split_index_sets()
        pc.setFieldSplitIS(("0", u), ("1", strains))

    def _collective(self, callback: Callable) -> Callable:
        """Callbacks run collectively inside SNES: an exception on one rank would leave the
        others waiting in their next collective call, so in parallel it aborts the MPI job
        (after printing the traceback); in serial it propagates as usual."""
        if self.comm.size == 1:
            return callback

        def guarded(*args):
            try:
                return callback(*args)
            except Exception:
                traceback.print_exc()
                sys.stderr.flush()
                self.comm.Abort(1)
        return guarded

    # -- SNES callbacks ---------------------------------------------------------------------------
    def _residual(self, snes, x, b) -> None:
        t0 = time.perf_counter()
        x_local = self.layout.to_functions(x)
        if self.before_assembly is not None:
            t1 = time.perf_counter()
            self.before_assembly()
            self.timing["local_updates_s"] += time.perf_counter() - t1
        self.layout.residual(x, b, x_local)
        self.timing["assemble_s"] += time.perf_counter() - t0

    def _jacobian(self, snes, x, A, P) -> None:
        t0 = time.perf_counter()
        self.layout.to_functions(x)
        self.layout.jacobian(A)
        self.timing["assemble_s"] += time.perf_counter() - t0

    def _monitor(self, snes, it: int, fnorm: float) -> None:
        t0 = time.perf_counter()
        layout, x = self.layout, snes.getSolution()
        unbalance, bc_residual = layout.unbalance(snes.getFunction()[0])
        eps_u = convergence.ratio(unbalance, layout.internal_norm())
        eps_d = []
        if it > 0:
            self.x_prev.aypx(-1.0, x)            # x_prev ← x − x_prev
            # (a condensed block is a function of the others, not an unknown of the condensed
            # system: its relative increment, of a field that may be near zero, is left out)
            eps_d = [convergence.ratio(layout.norm(delta), layout.norm(total))
                     for k, (delta, total) in enumerate(layout.increments(self.x_prev, x))
                     if k not in self.condensed]
        x.copy(self.x_prev)
        record = convergence.record(it, eps_u, eps_d, fnorm, bc_residual,
                                    self.history[-1] if self.history else None)
        if self.on_iteration is not None:
            self.on_iteration(record)
        self.history.append(record)
        spent = time.perf_counter() - t0
        self.timing["solve_s"] -= spent                       # bookkeeping is not solving
        self.timing["monitor_s"] += spent

    def _condense_into(self, x: PETSc.Vec) -> None:
        """The condensed blocks of x from the rest of x: the problem's cell-local solve at the
        iterate x stands for, written into x."""
        self.layout.to_functions(x)
        self.condense()
        blocks = self.layout.blocks(x)
        for k in self.condensed:
            blocks[k][:] = self.unknowns[k].x.array[:blocks[k].size]

    def _precheck(self, x: PETSc.Vec, y: PETSc.Vec) -> bool:
        """Newton's step y (the iterate x − y) with its condensed blocks replaced by their
        exact cell-local solution at x − y's other blocks: the step of the condensed system,
        whose tangent the block Jacobian's Schur complement is (quadratic convergence kept)."""
        x.copy(self._trial)
        self._trial.axpy(-1.0, y)
        self._condense_into(self._trial)
        x.copy(y)
        y.axpy(-1.0, self._trial)
        return True

    def _converged(self, snes, it: int, norms) -> int:
        if self.should_stop is not None and self.should_stop():
            return VERDICTS["diverged"]       # a stop was requested (interrupt.py)
        return VERDICTS[convergence.verdict(self.history, self.eps_u, self.eps_d,
                                            self.roundoff_stop, self.divergence)]

    # -- public ---------------------------------------------------------------------------------
    def solve(self) -> list[dict]:
        """Newton from the current unknowns; returns the per-iteration records."""
        self.history = []
        self.layout.begin()
        self.layout.from_functions(self.x)
        if self.condensed:                       # the start (a predictor) condensed, too
            self._condense_into(self.x)
        events = _compat.petsc_event_totals() if self.timing_split else None
        t0 = time.perf_counter()
        assemble_before = self.timing["assemble_s"]
        try:
            self.snes.solve(None, self.x)
        finally:
            self.timing["solve_s"] += (time.perf_counter() - t0
                                       - (self.timing["assemble_s"] - assemble_before))
            self.linear["krylov_iterations"] += self.snes.getLinearSolveIterations()
            self.linear["ksp_reason"] = KSP_REASONS.get(
                self.snes.getKSP().getConvergedReason(), "")
            if events is not None:
                self._add_events(events)
                self.linear.update({f"mumps_{k}": v for k, v in
                                    _compat.mumps_facts(self.snes.getKSP()).items()})
        self.layout.to_functions(self.x)
        reason = self.snes.getConvergedReason()
        if reason <= 0:
            if reason == PETSc.SNES.ConvergedReason.DIVERGED_LINEAR_SOLVE:
                # a failed factorisation leaves the PC marked failed, and every later solve
                # (the cut-back's too) would fail at once: start the linear solver afresh
                self.snes.getKSP().reset()
                self._field_split()
            raise NonConvergence(reason, REASONS.get(reason, str(reason)),
                                 self.snes.getIterationNumber())
        return self.history

    def _add_events(self, before: dict) -> None:
        """What PETSc logged during one solve (this rank's counts and seconds)."""
        after = _compat.petsc_event_totals()
        delta = {name: (after[name][0] - before[name][0], after[name][1] - before[name][1])
                 for name in after}
        self.timing["factor_s"] += delta["PCSetUp"][1]
        self.timing["linear_solve_s"] += delta["KSPSolve"][1]
        self.linear["pc_setups"] += delta["PCSetUp"][0]
        self.linear["linear_solves"] += delta["KSPSolve"][0]
        self.linear["symbolic_factorisations"] += delta["MatLUFactorSym"][0]
        self.linear["numeric_factorisations"] += delta["MatLUFactorNum"][0]

    def unused_options(self) -> list[str] | None:
        """The user's PETSc options that nothing has read so far (None: cannot tell)."""
        return unused(self.prefix, list(self.user_options))

    @property
    def reason_name(self) -> str:
        return REASONS.get(self.snes.getConvergedReason(), "")

    def close(self) -> None:
        """Destroy PETSc objects and remove this solver's options from the global database."""
        db = PETSc.Options()
        for key in self.options:
            db.delValue(self.prefix + key)
        for obj in (self.snes, self.x_prev, self.near_null_space, getattr(self, "_trial", None)):
            if obj is not None:
                obj.destroy()
        self.layout.destroy()
