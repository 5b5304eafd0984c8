"""Load stepping with automatic cut-back.

The load factor λ goes from 0 to 1 in `count` equal steps. A step whose Newton solve fails is
undone (the problem returns to its last converged state) and retried with half the increment;
after a success the increment grows back (doubling) to the nominal one. The increment is never
cut below nominal / 2**max_cutbacks: a failure at that size raises StepFailure, and the problem
then holds the last converged state, whose outputs were written when it converged.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from .errors import NonConvergence, StepFailure
from .spec import Key, Spec, choice, integer, positive

LAMBDA_TOL = 1e-12

STEPS_SPEC: Spec = {
    "count": Key(integer(1), 1, "number of equal load steps"),
    "max_cutbacks": Key(integer(0), 6, "a failed step is halved, down to 1/2**max_cutbacks of "
                        "the nominal step; failing there ends the run"),
    "duration": Key(positive, 1.0, "duration of the whole load path [s] (rate-dependent laws)"),
    "predictor": Key(choice("none", "rigid_rotation", "extrapolate"), "none",
                     "initial guess of a step: the last converged state (none), that state "
                     "turned rigidly by the step's rotation of the rotating clamps (they must "
                     "share centre, axis and angle), or the secant extrapolation of the last "
                     "two converged states (extrapolate)"),
}


def run_load_path(problem, solver, count: int, max_cutbacks: int,
                  on_step: Callable[[dict], None],
                  probes: Callable[[], dict] | None = None) -> list[dict]:
    """Solve the load path; every attempt (converged or not) becomes a step record."""
    nominal = 1.0 / count
    smallest = nominal / 2 ** max_cutbacks
    lam, increment = 0.0, nominal
    steps: list[dict] = []
    while lam < 1.0 - LAMBDA_TOL:
        target = lam + increment
        if target > 1.0 - LAMBDA_TOL:
            target = 1.0
        problem.set_load_factor(target)
        problem.predict()
        t0 = time.perf_counter()
        record = {"step": len([s for s in steps if s["converged"]]) + 1,
                  "load_factor": target, "increment": target - lam}
        try:
            iterations = solver.solve()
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
        problem.commit()
        lam = target
        increment = min(nominal, 2.0 * increment)
        record.update(converged=True, reason=solver.reason_name, iterations=iterations,
                      probes=probes() if probes is not None else {},
                      time_s=time.perf_counter() - t0)
        steps.append(record)
        on_step(record)
    return steps
