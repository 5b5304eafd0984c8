"""What every part of a mechanical problem provides, as ``physics/materials/base.py`` is for the
laws: one spelling per verb, each a no-op unless the part has something to do.

A problem (``forms/problem.py``) is its sheet (the material: one sheet of fractions, or a
laminate of plies) and a list of parts: supports, point loads, pressures, the bordered scalar
(volume control, a force-controlled tool), inertia, the tools' contact, the kinematic drape
baseline. It loops over them in that order, verb by verb:

=====================  ======================================================================
``residual(w)``        terms of block 0's residual on the internal side: f_int − f_ext = 0
                       with ``residual`` in f_int (inertia's d'Alembert force, contact)
``tangent(w, v)``      the thesis-tangent path's linearisation of ``residual`` (UFL's derivative
                       is the default, ``solver.tangent = "ufl"`` always takes it)
``external(w)``        the external virtual work (follower pressures), and
``external_tangent``   its hand-derived linearisation (eq. G.5–G.11)
``go_to(step)``        the loads, supports, tools and time at the end of a load step
``before_assembly()``  local updates at a new Newton iterate (return mappings, contact gaps)
``admit()``            is the converged state admissible (else the step is solved again, or
                       cut back when the part raises NonConvergence)
``increment_limit(Δλ)`` the largest next increment the part admits after a converged step of
                       Δλ (None: no limit; a laminate's re-map: its Courant number)
``commit()``           the converged state becomes the one cut-backs return to
``restore()``          back to the committed state (a cut-back)
``get_state()``        the committed state for a checkpoint (names relative to
``set_state(values)``  ``state_prefix``; None: the part has no state of its own)
``fields()``           named output fields → (UFL expression, quadrature degree)
=====================  ======================================================================

A new load or constraint is a new file in ``parts/`` with a class keeping this contract and one
line in ``forms/problem.py`` that builds it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import ufl

if TYPE_CHECKING:            # annotations only
    import numpy as np
    from dolfinx import fem


@dataclass(frozen=True)
class LoadStep:
    """Where the load path goes: the load factor λ at the end of the step, its time t = λ·T
    [s] (T = steps.duration), the time t_n of the last converged state and Δt = (λ − λ_n)·T
    [s] (0: back at the converged state)."""

    load_factor: float
    time: float
    committed_time: float
    dt: float


class Part:
    """A part of the mechanical problem (module doc): every verb has a default that does
    nothing, so a part implements only what it has."""

    state_prefix: str | None = None

    def residual(self, w) -> ufl.Form | None:
        """Block 0's residual terms on the internal side, for the test function w."""
        return None

    def tangent(self, w, v) -> ufl.Form | None:
        """The linearisation of ``residual`` in the direction v for the thesis' tangent (None:
        UFL's derivative of it)."""
        return None

    def external(self, w) -> ufl.Form | None:
        """The external virtual work (subtracted from the residual)."""
        return None

    def external_tangent(self, w, v) -> ufl.Form | None:
        """The hand-derived linearisation of ``external`` (None: UFL's derivative)."""
        return None

    def go_to(self, step: LoadStep) -> None:
        """Loads, supports, tools and time at the end of a load step."""

    def before_assembly(self) -> None:
        """Local updates at a new Newton iterate, before any residual or Jacobian assembly."""

    def admit(self) -> bool:
        """Is the converged state admissible? (False: the part changed itself, e.g. raised a
        penalty, and the step must be solved again. NonConvergence raised: the state is out of
        the part's reach, e.g. a laminate's re-map beyond its Courant limit, and the step is
        cut back.)"""
        return True

    def increment_limit(self, increment: float) -> float | None:
        """The largest load-factor increment the part admits for the next step, after a
        converged (and admitted) step of `increment` (None: no limit of its own)."""
        return None

    def commit(self) -> None:
        """The converged state becomes the committed one."""

    def relabelled(self) -> list[tuple[fem.Function, np.ndarray]]:
        """Unknowns that this commit expressed in new labels, each with the amount δ (a local
        array) it took off them: a laminate's re-map sets its slips back to zero. The state
        before is then written in the new labels too (less δ), so that the extrapolating
        predictor continues the last step's rates instead of restarting them from zero."""
        return []

    def restore(self) -> None:
        """Back to the committed state (a cut-back)."""

    def get_state(self) -> dict:
        """The committed state for a checkpoint, read right after a commit: name → fem.Function,
        (space, local array) or number (``outputs/checkpoint.py`` keys them by mesh entity)."""
        return {}

    def set_state(self, values: dict) -> None:
        """Become the committed state of a checkpoint (local arrays and numbers)."""

    def fields(self) -> dict[str, tuple[ufl.core.expr.Expr, int]]:
        """Named output fields → (UFL expression, quadrature degree)."""
        return {}


class Sheet(Part):
    """The material of a problem: a single sheet of fractions (``forms/sheet.py``) or a laminate
    of plies (``laminate/element.py``). Besides the part's verbs, a sheet gives the unknowns
    beyond the displacement (block 0) and the residual and Jacobian of every block, given the
    other parts' terms of block 0. The verbs' defaults here serve the sheet's laws: their time,
    commit, restore and history (checkpoint names ``material[i].NAME``, in the order of
    ``laws``)."""

    laws: list       # (ν, law) of every fraction the sheet holds (a laminate: of every ply)
    unknowns: list   # the Functions of blocks 1, 2, ... (assumed strains, slips)
    bcs: list        # its own Dirichlet conditions (a laminate's supported slips)
    condensed: list[int] = []   # blocks of Newton's vector eliminated cell by cell (condense)
    relative: list = []         # blocks of the forms after the unknowns' (a laminate's
    #                             relative slips: variables the layout derives, not unknowns)
    state_prefix = ""

    def condense(self) -> None:
        """The condensed blocks' unknowns from the others at the current iterate (their
        equations are local and linear in them: solved exactly, cell by cell)."""

    def residuals(self, extra: ufl.Form | None) -> list:
        """The residual of every block; `extra`: the parts' terms of block 0."""
        raise NotImplementedError

    def jacobian(self, residuals: list, extra: ufl.Form | None, external: ufl.Form | None,
                 parts_tangent: ufl.Form | None) -> list:
        """The Jacobian blocks: of the residuals, less the external work's linearisation when
        `external` is given (solver.load_stiffness); `parts_tangent`, the parts' hand-derived
        linearisation (the thesis' tangent: the sheet's own material terms beside it)."""
        raise NotImplementedError

    def prolongation(self, top):
        """The prolongation of Newton's vector onto the unknowns (the top space's, or None)."""
        return top

    def stiffness_scale(self) -> float:
        """The sheet's membrane stiffness Σ h Σ_i ν_i E_i [N/mm] (a solid: per unit
        thickness), the scale of the tools' default penalty."""
        raise NotImplementedError

    def internal_work(self, w) -> ufl.Form | None:
        """The linear form of the material's internal forces, whose work inertia's energy
        balance reports (None: not available)."""
        return None

    def current_thickness(self) -> ufl.core.expr.Expr | None:
        """The sheet's current thickness h(u) [mm], which the tools' contact faces follow
        (None: the reference thickness stays)."""
        return None

    def present_cells(self, field: str, cells: np.ndarray) -> np.ndarray:
        """Of the local `cells`, those that hold the material an output field describes (a
        field probe's extremes and medians are over them): every cell of a single sheet."""
        return cells

    def go_to(self, step: LoadStep) -> None:
        for _, law in self.laws:
            law.set_time(step.time, step.dt)

    def commit(self) -> None:
        for _, law in self.laws:
            law.commit()

    def restore(self) -> None:
        for _, law in self.laws:
            law.restore()

    def get_state(self) -> dict:
        state = {}
        for i, (_, law) in enumerate(self.laws):
            state.update({f"material[{i}].{k}": v for k, v in law.get_state().items()})
        return state

    def set_state(self, values: dict) -> None:
        for i, (_, law) in enumerate(self.laws):
            prefix = f"material[{i}]."
            law.set_state({k[len(prefix):]: v for k, v in values.items()
                           if k.startswith(prefix)})
