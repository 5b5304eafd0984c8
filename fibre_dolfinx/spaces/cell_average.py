"""The weighted cell average of an expression into a DG0 Function, ∫_e v w dx / ∫_e w dx per
cell e: the exact solution of a cell-local constraint ∫_e q (v − ε̄) w dx = 0 for a DG0 unknown
ε̄ (the multi-field elements' condensed assumed fibre strain, eq. 3.3 and 3.5)."""

from __future__ import annotations

import ufl
from dolfinx import fem

from ..core import _compat


class CellAverage:
    """ε̄ ← ∫_e v w dx / ∫_e w dx in every cell (owned and ghost), for a scalar DG0 target;
    compiled at the first call. `like`: (another CellAverage, {id(x): y}) whose compiled forms
    this one's are, with the spaces, Functions and Constants of `substitute` replaced (a
    laminate's plies built alike: _compat.Instance); `value`, `weight` and `dx` are then its
    forms' only in name."""

    def __init__(self, target: fem.Function, value, weight, dx: ufl.Measure,
                 jit_options: dict | None = None, like: tuple | None = None):
        self.target, self.jit_options = target, jit_options
        if like is None:
            q = ufl.TestFunction(target.function_space)
            self.templates = (_compat.Template(q * value * weight * dx),
                              _compat.Template(q * weight * dx))
            self._instances = [_compat.Instance(t, {}) for t in self.templates]
        else:
            other, substitute = like
            self.templates = other.templates
            self._instances = [_compat.Instance(t, substitute) for t in self.templates]
        self._compiled = None
        self._sums = [fem.Function(target.function_space) for _ in range(2)]

    def __call__(self) -> None:
        if self._compiled is None:
            self._compiled = [form for instance in self._instances
                              for form in _compat.forms_by_rule(instance, self.jit_options)]
        for total, form in zip(self._sums, self._compiled, strict=True):
            total.x.array[:] = 0.0
            _compat.assemble_vector_array(total.x.array, form)
            _compat.scatter_reverse_add(total)       # each cell's integral, ghosts included
        numerator, denominator = (total.x.array for total in self._sums)
        self.target.x.array[:] = numerator / denominator
