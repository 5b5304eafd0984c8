"""The solver's PETSc options: checked before any JIT, and unused ones reported.

Check (before anything is compiled). The options the solver will set (its defaults and the
scene's and the command line's) are tried on a stand-in: a SNES and its KSP under a scratch
prefix take them with setFromOptions, and the KSP is set up on a 1x1-per-rank diagonal matrix,
so that the preconditioner and the LU package read theirs too. Whatever PETSc rejects there (an
unknown type, a value that is not a number, a package that is not installed) is a SceneError
naming the option, found by trying the user's options one at a time.

Unused options. PETSc marks an option used when an object reads it. After the real solver's
first solve, the user's options that nothing read are misspelt or meant for something else
(PETSc's own "unused options" check, asked per option through PetscOptionsUsed, which
petsc4py 3.18 does not wrap: the library is called through ctypes).
"""

from __future__ import annotations

import ctypes
import functools
import itertools

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from ..core.collective import agree
from ..core.errors import SceneError

_checks = itertools.count()


def base_options(line_search: str, max_it: int, linear_solver: str) -> dict[str, str]:
    """The options every solver starts from (Newton with a line search, LU)."""
    return {"snes_type": "newtonls", "snes_linesearch_type": line_search,
            "snes_max_it": str(max_it), "ksp_type": "preonly", "pc_type": "lu",
            "pc_factor_mat_solver_type": linear_solver}


DRY_RUN_ROWS = 64


def _dry_run(options: dict[str, str], comm: MPI.Comm) -> str | None:
    """Set the options on a stand-in SNES/KSP; PETSc's complaint (its last line) or None."""
    prefix = f"fibrecheck{next(_checks)}_"
    db = PETSc.Options()
    for key, value in options.items():
        db[prefix + key] = value
    objects = []
    try:
        snes = PETSc.SNES().create(comm)
        objects.append(snes)
        snes.setOptionsPrefix(prefix)
        snes.setFromOptions()
        ksp = snes.getKSP()
        ksp.setFromOptions()
        # an identity of DRY_RUN_ROWS rows per rank: options that depend on the size (e.g.
        # pc_bjacobi_blocks = 16: "Too many blocks given" on 1 row) are tried on a matrix that
        # can take them
        A = PETSc.Mat().createAIJ(((DRY_RUN_ROWS, None), (DRY_RUN_ROWS, None)), nnz=1,
                                  comm=comm)
        objects.append(A)
        start, end = A.getOwnershipRange()
        for row in range(start, end):
            A.setValue(row, row, 1.0)
        A.assemble()
        ksp.setOperators(A)
        if ksp.getPC().getType() == "fieldsplit":       # the solver's two fields, as there
            half = (start + end) // 2
            pc = ksp.getPC()
            pc.setFieldSplitIS(
                ("0", PETSc.IS().createGeneral(np.arange(start, half, dtype=PETSc.IntType),
                                               comm=comm)),
                ("1", PETSc.IS().createGeneral(np.arange(half, end, dtype=PETSc.IntType),
                                               comm=comm)))
        ksp.setUp()
        return None
    except PETSc.Error as exc:
        lines = [line.split("]", 1)[-1].strip() for line in str(exc).splitlines()]
        lines = [line for line in lines if line and not line.startswith(("error code",
                                                                           "See https"))]
        return lines[-1] if lines else f"PETSc error {exc.ierr}"
    finally:
        for obj in objects:
            obj.destroy()
        for key in options:
            db.delValue(prefix + key)


def check_options(base: dict[str, str], user: dict[str, str], fields: dict[str, str],
                  comm: MPI.Comm) -> None:
    """The user's options on top of `base` must be accepted by PETSc; `fields` names where
    each user option came from (e.g. "--petsc", "solver.petsc_options.ksp_type"). Without
    user options there is nothing to try (the defaults come from validated choices)."""
    if not user:
        return

    def check() -> None:
        problem = _dry_run({**base, **user}, comm)
        if problem is None:
            return
        for key, value in user.items():                 # which one: alone on the defaults
            alone = _dry_run({**base, key: value}, comm)
            if alone is not None:
                raise SceneError(fields.get(key, "--petsc"), f"{key}={value}",
                                 f"PETSc rejects it: {alone}")
        raise SceneError("--petsc", " ".join(f"{k}={v}" for k, v in user.items()),
                         f"PETSc rejects these options together: {problem}")
    agree(comm, check)


@functools.cache
def _library() -> ctypes.CDLL | None:
    """The PETSc library this process has loaded (petsc4py's), or None if not found. Looked
    up once a process: reading /proc/self/maps took 8 ms a call (3.1 s of rank 0's 555 s in a
    profiled warm suite, at every solver set-up)."""
    try:
        with open("/proc/self/maps") as maps:
            path = next((line.split()[-1] for line in maps if "libpetsc" in line), None)
    except OSError:
        return None
    return ctypes.CDLL(path) if path else None


def unused(prefix: str, keys: list[str]) -> list[str] | None:
    """The options prefix+key that PETSc has not used so far (None: cannot be asked here)."""
    library = _library()
    if library is None:
        return None
    names = []
    for key in keys:
        flag = ctypes.c_int(0)
        if library.PetscOptionsUsed(None, (prefix + key).encode(), ctypes.byref(flag)) != 0:
            return None
        if not flag.value:
            names.append(key)
    return names
