"""The committed state of a problem over the load path: the unknowns of the last converged
step and of the one before (the extrapolating predictor's), the bordered scalar, their load
factors, and their names in a checkpoint."""

from __future__ import annotations

import math

import numpy as np


class CommittedState:
    """The converged unknowns the load path returns to (cut-backs) and extrapolates from."""

    def __init__(self, unknowns: list, scalar):
        self.unknowns, self.scalar = unknowns, scalar
        self.load_factor = 0.0
        self.values = [u.x.array.copy() for u in unknowns]
        self.scalar_value = self._scalar()
        self.previous = None          # (load factor, values) before the last committed state

    def _scalar(self) -> float | None:
        return None if self.scalar is None else float(self.scalar.constant.value)

    def keep_scalar(self) -> None:
        """The bordered scalar at the converged iterate (before the parts commit)."""
        self.scalar_value = self._scalar()

    def keep(self, load_factor: float, relabelled: list | None = None) -> None:
        """The current unknowns become the committed state at `load_factor` (after the parts
        commit). `relabelled`: (unknown, δ) pairs that the commit took δ off (a laminate's
        re-map sets its slips back to zero, Part.relabelled): the state before is kept in the
        new labels, less δ too, so that the secant of `extrapolate` is the step's own (the
        last step's slip again), not that of two zeros (every re-mapped step's slips were
        predicted zero)."""
        before = list(self.values)
        for unknown, delta in relabelled or ():
            k = next(i for i, u in enumerate(self.unknowns) if u is unknown)
            before[k] = before[k] - delta
        self.previous = (self.load_factor, before)
        self.load_factor = load_factor
        self.values = [u.x.array.copy() for u in self.unknowns]

    def restore(self) -> None:
        for u, saved in zip(self.unknowns, self.values, strict=True):
            u.x.array[:] = saved
        if self.scalar is not None:
            self.scalar.constant.value = self.scalar_value

    def extrapolate(self, load_factor: float) -> bool:
        """The secant through the last two converged states at `load_factor` into the
        unknowns; False (nothing done) before there are two."""
        if self.previous is None:
            return False
        (lam_p, previous), lam_c = self.previous, self.load_factor
        ratio = (load_factor - lam_c) / (lam_c - lam_p)
        for u, now, before in zip(self.unknowns, self.values, previous, strict=True):
            u.x.array[:] = now + ratio * (now - before)
        return True

    def start_at(self, displacement: np.ndarray) -> None:
        """The displacement's local array becomes the committed one (load factor 0)."""
        self.values[0] = displacement.copy()
        self.previous = None

    def get_state(self) -> dict:
        """Checkpoint names: the unknowns and the state before (NaN load factor: none yet;
        always present, so that every state of a problem has the same names)."""
        state = {"committed_load_factor": self.load_factor,
                 "committed_scalar": math.nan if self.scalar_value is None else self.scalar_value}
        for k, (u, values) in enumerate(zip(self.unknowns, self.values, strict=True)):
            state[f"unknown[{k}]"] = (u.function_space, values)
        lam_p, previous = self.previous or (math.nan, self.values)
        state["previous_load_factor"] = lam_p
        for k, (u, values) in enumerate(zip(self.unknowns, previous, strict=True)):
            state[f"previous[{k}]"] = (u.function_space, values)
        return state

    def set_state(self, values: dict) -> None:
        n = len(self.unknowns)
        self.load_factor = float(values["committed_load_factor"])
        self.values = [np.array(values[f"unknown[{k}]"], dtype=float) for k in range(n)]
        lam_p = float(values["previous_load_factor"])
        self.previous = None if math.isnan(lam_p) else (
            lam_p, [np.array(values[f"previous[{k}]"], dtype=float) for k in range(n)])
        scalar = float(values["committed_scalar"])
        self.scalar_value = None if math.isnan(scalar) else scalar
        for u, saved in zip(self.unknowns, self.values, strict=True):
            u.x.array[:] = saved
