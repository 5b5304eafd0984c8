"""The errors fibre_dolfinx raises on purpose, each mapped to a CLI exit status."""

from __future__ import annotations


class SceneError(ValueError):
    """Bad input in a scene: names the offending field and value (exit status 2)."""

    exit_status = 2

    def __init__(self, field: str, value: object, message: str):
        self.field, self.value, self.message = field, value, message
        super().__init__(f"{field} = {value!r}: {message}")

    def __reduce__(self):
        """Pickle with all three fields (errors found on rank 0 are broadcast to the others)."""
        return (type(self), (self.field, self.value, self.message))


class NonConvergence(RuntimeError):
    """One Newton solve failed; the stepping logic turns this into a cut-back."""

    def __init__(self, reason: int, reason_name: str, iterations: int):
        self.reason, self.reason_name, self.iterations = reason, reason_name, iterations
        super().__init__(f"Newton solve failed after {iterations} iterations: {reason_name} "
                         f"(SNES reason {reason})")


class StepFailure(RuntimeError):
    """The stepping gave up after the allowed cut-backs (exit status 3).

    The problem keeps the last converged state; outputs up to that state are written."""

    exit_status = 3

    def __init__(self, load_factor: float, increment: float, cause: NonConvergence):
        self.load_factor, self.increment, self.cause = load_factor, increment, cause
        super().__init__(f"gave up at load factor {load_factor:.6g}: the increment was cut back "
                         f"to {increment:.3g} and still {cause}")


class Interrupted(RuntimeError):
    """The run was stopped by a signal (SIGINT, SIGTERM) between Newton iterations; the outputs
    and the checkpoint hold the last converged step. Exit status 128 + the signal's number, the
    shell's convention (130 for SIGINT, 143 for SIGTERM)."""

    def __init__(self, signal_number: int, signal_name: str, load_factor: float, steps: int):
        self.signal_number, self.signal_name = signal_number, signal_name
        self.load_factor, self.steps = load_factor, steps
        self.exit_status = 128 + signal_number
        super().__init__(f"interrupted by {signal_name} after {steps} converged steps (load "
                         f"factor {load_factor:.6g})")

    def __reduce__(self):
        return (type(self), (self.signal_number, self.signal_name, self.load_factor,
                             self.steps))


class SetUpInterrupted(Interrupted):
    """A signal stopped the run while it was being set up (building the mesh or the
    laminate, compiling the forms): nothing was solved, no step or checkpoint written."""

    def __init__(self, signal_number: int, signal_name: str, phase: str):
        self.phase = phase
        super().__init__(signal_number, signal_name, 0.0, 0)
        RuntimeError.__init__(self, f"interrupted by {signal_name} while {phase}: no step "
                              "was solved or written")

    def __reduce__(self):
        return (type(self), (self.signal_number, self.signal_name, self.phase))


class OutputError(OSError):
    """An output file could not be written (a full disk: "no space left on device"); exit
    status 4. The steps written before are kept, and so is the last checkpoint."""

    exit_status = 4

    def __init__(self, path: str, reason: str):
        self.path, self.reason = path, reason
        super().__init__(f"{path}: {reason}")

    def __reduce__(self):
        return (type(self), (self.path, self.reason))
