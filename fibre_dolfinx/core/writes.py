"""Output writes that fail (a full disk, a quota, a file system gone) as one clear error that
every rank raises together (ground floor: MPI and the C library's HDF5 error stack, no dolfinx).

A write that fails on one rank (rank 0 writes the JSON, the journal and the checkpoint) must not
leave the others waiting in the next collective: ``agreed(comm, path)`` catches the failure
where it happens and then, on every rank, compares notes (one allgather) and raises
``OutputError`` naming the file and why, e.g. ``no space left on device``. HDF5 (the field
files, through dolfinx) reports a full disk as ``RuntimeError: Failed to close HDF5 dataset``
after printing its whole error stack (some 60 lines) to stderr: ``hdf5_quiet()`` switches that
printing off around the field writes, and a failure with (almost) no free space left on the
file's device is reported as what it is.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import os
import shutil
from collections.abc import Iterator
from pathlib import Path

from mpi4py import MPI

from .errors import OutputError

NO_SPACE = "no space left on device"
NEARLY_FULL = 1 << 20          # bytes: a write that fails with less than this free ran out of it


def reason(exc: BaseException, path: Path) -> str:
    """Why writing `path` failed, in a few words."""
    if isinstance(exc, OSError):
        if exc.errno in (errno.ENOSPC, errno.EDQUOT):
            detail = exc.strerror or ""
            return detail if detail.startswith(NO_SPACE) else NO_SPACE
        return exc.strerror or str(exc)
    folder = Path(path)
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    try:
        if shutil.disk_usage(folder).free < NEARLY_FULL:
            return f"{NO_SPACE} ({exc})"
    except OSError:
        pass
    return str(exc)


@contextlib.contextmanager
def agreed(comm: MPI.Comm, path: Path | str) -> Iterator[None]:
    """Run the block (a write of `path`, on any ranks; it must hold no collective that a
    failing rank would skip); if it fails on any rank, raise OutputError on every rank."""
    failure = None
    try:
        yield
    except (OSError, RuntimeError) as exc:
        if isinstance(exc, OutputError):
            raise
        failure = reason(exc, Path(path))
    failures = comm.allgather(failure)
    first = next((f for f in failures if f is not None), None)
    if first is not None:
        raise OutputError(str(path), first)


_LOADED: list = []            # the HDF5 library once found: a process loads it once


def _hdf5():
    """The HDF5 library this process has loaded (dolfinx's), or None. Found once: reading
    /proc/self/maps (thousands of lines in a dolfinx process) and opening the library took
    4 ms a field write, 0.37 of the drape's 0.95 s of field output (cProfile)."""
    if _LOADED:
        return _LOADED[0]
    try:
        maps = Path("/proc/self/maps").read_text()
    except OSError:
        return None
    paths = {line.split()[-1] for line in maps.splitlines()
             if "libhdf5" in line and "_hl" not in line and line.split()[-1].startswith("/")}
    for path in sorted(paths, key=lambda p: "openmpi" not in p):   # dolfinx's: the MPI one
        try:
            _LOADED.append(ctypes.CDLL(path))
        except OSError:
            continue
        return _LOADED[0]
    return None                  # not loaded yet (no field written so far): looked for again


@contextlib.contextmanager
def hdf5_quiet() -> Iterator[None]:
    """HDF5's automatic error printing off for the block (the errors still raise)."""
    lib = _hdf5() if os.name == "posix" else None
    if lib is None:
        yield
        return
    func, data = ctypes.c_void_p(), ctypes.c_void_p()
    default = ctypes.c_int64(0)                      # H5E_DEFAULT
    lib.H5Eget_auto2(default, ctypes.byref(func), ctypes.byref(data))
    lib.H5Eset_auto2(default, None, None)
    try:
        yield
    finally:
        lib.H5Eset_auto2(default, func, data)
