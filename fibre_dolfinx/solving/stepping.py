"""Load stepping with automatic cut-back, optional adaptive increments, and re-solves when a
converged state is not admissible.

The load factor λ goes from 0 to 1, nominally in `count` equal steps. A step whose Newton
solve fails is undone (the problem returns to its last converged state) and retried with half
the increment; the increment is never cut below nominal / 2**max_cutbacks: a failure at that
size raises StepFailure, and the problem then holds the last converged state, whose outputs
were written when it converged. After a success the increment grows back (doubling) to the
nominal one; with `adaptive`, it follows the Newton iterations instead: times
target_iterations / iterations, between ½ and 2 per step, up to max_increment — a stroke then
runs without hand-tuned step counts. A converged state the problem does not admit (a tool's
penetration beyond its tolerance: its penalty was raised) is solved again at the same λ; one
out of a part's reach (a laminate's slips beyond its re-map's Courant limit) is cut back as a
failed solve is, and a part may bound the next increment (the re-map: below its limit at the
last step's slip rate).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

from ..core.errors import NonConvergence, StepFailure
from ..core.spec import Key, Spec, boolean, choice, integer, positive

LAMBDA_TOL = 1e-12
MAX_RESOLVES = 5            # re-solves of one step for admissibility before giving up on it
TAIL = 0.25                 # a remainder below this fraction of the increment joins the step

STEPS_SPEC: Spec = {
    "count": Key(integer(1), 1, "number of equal load steps (adaptive: the first increment "
                 "is 1/count)"),
    "max_cutbacks": Key(integer(0), 6, "a failed step is halved, down to 1/2**max_cutbacks of "
                        "the nominal step; failing there ends the run"),
    "duration": Key(positive, 1.0, "duration of the whole load path [s] (rate-dependent laws, "
                    "inertia, tool strokes: time = load factor x duration)"),
    "predictor": Key(choice("none", "rigid_rotation", "extrapolate"), "none",
                     "initial guess of a step: the last converged state (none), that state "
                     "turned rigidly by the step's rotation of the rotating clamps (they must "
                     "share centre, axis and angle), or the secant extrapolation of the last "
                     "two converged states (extrapolate)"),
    "adaptive": Key(boolean, False, "grow the increment after easy steps and cut it after hard "
                    "ones (target_iterations / iterations, within 1/2 and 2 per step)"),
    "target_iterations": Key(integer(1), 6, "adaptive: the Newton iterations a step aims at"),
    "max_increment": Key(positive, 1.0, "adaptive: the largest load-factor increment"),
}


def next_increment(increment: float, iterations: int, nominal: float, spec: dict) -> float:
    """The increment after a converged step of `iterations` Newton iterations."""
    if not spec.get("adaptive"):
        return min(nominal, 2.0 * increment)
    factor = min(2.0, max(0.5, spec["target_iterations"] / max(iterations, 1)))
    return min(spec["max_increment"], factor * increment)


@dataclass
class LoadPath:
    """Where the load path stands after its last converged step: all a restart needs to take
    the increments the uninterrupted run would have taken (re-solves for admissibility are
    counted within a step, so there are none pending after a converged one)."""

    load_factor: float = 0.0
    increment: float | None = None     # the next increment (None: the nominal 1/count)
    converged: int = 0                 # converged steps so far

    def get_state(self) -> dict[str, float]:
        return {"load_factor": self.load_factor, "converged": float(self.converged),
                "increment": -1.0 if self.increment is None else self.increment}

    def set_state(self, values: dict[str, float]) -> None:
        self.load_factor = float(values["load_factor"])
        self.converged = int(values["converged"])
        self.increment = None if values["increment"] < 0 else float(values["increment"])


def run_load_path(problem, solver, spec: dict, on_step: Callable[[dict], None],
                  probes: Callable[[], dict] | None = None,
                  path: LoadPath | None = None) -> list[dict]:
    """Solve the load path of the [steps] table `spec` from `path` (default: λ = 0) and keep
    `path` up to date; every attempt (converged or not) becomes a step record."""
    path = path if path is not None else LoadPath()
    nominal = 1.0 / spec["count"]
    smallest = nominal / 2 ** spec["max_cutbacks"]
    lam = path.load_factor
    increment = nominal if path.increment is None else path.increment
    steps: list[dict] = []
    resolves = 0
    while lam < 1.0 - LAMBDA_TOL:
        target = lam + increment
        # no sliver of a last step: within a quarter increment of the end, go to the end (a
        # tiny Δt makes inertia dominate and ε_u stall at round-off)
        if target > 1.0 - LAMBDA_TOL - TAIL * increment:
            target = 1.0
        problem.set_load_factor(target)
        problem.predict()
        t0 = time.perf_counter()
        record = {"step": path.converged + 1, "load_factor": target, "increment": target - lam}
        try:
            iterations = solver.solve()
            # a part may also find the converged state out of its reach (a laminate's re-map
            # beyond its Courant limit): a NonConvergence too, and the step is cut back
            admitted = resolves >= MAX_RESOLVES or problem.admit()
        except NonConvergence as exc:
            record.update(converged=False, reason=exc.reason_name,
                          iterations=solver.history, probes={},
                          time_s=time.perf_counter() - t0)
            steps.append(record)
            on_step(record)
            problem.restore()
            problem.set_load_factor(lam)
            if target - lam <= smallest * (1.0 + 1e-9):
                raise StepFailure(lam, target - lam, exc) from None
            increment = max(0.5 * (target - lam), smallest)
            continue
        if not admitted:
            resolves += 1
            record.update(converged=False, reason="PENALTY_RAISED", iterations=iterations,
                          probes={}, time_s=time.perf_counter() - t0)
            steps.append(record)
            on_step(record)
            problem.restore()
            continue
        resolves = 0
        # probes first: rates (friction, inertia) are measured against the last converged state
        t1 = time.perf_counter()
        record.update(converged=True, reason=solver.reason_name, iterations=iterations,
                      probes=probes() if probes is not None else {})
        t2 = time.perf_counter()
        problem.commit()
        solver.timing["step_probes_s"] += t2 - t1
        solver.timing["commit_s"] += time.perf_counter() - t2
        lam = target
        increment = next_increment(record["increment"], len(iterations) - 1, nominal, spec)
        limit = problem.increment_limit(record["increment"])   # a part's own (a re-map's)
        if limit is not None:
            increment = min(increment, max(limit, smallest))
        path.load_factor, path.increment, path.converged = lam, increment, path.converged + 1
        record["time_s"] = time.perf_counter() - t0
        steps.append(record)
        on_step(record)
    return steps
