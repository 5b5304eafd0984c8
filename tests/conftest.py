"""MPI-safe pytest: run as `mpirun -n 2 python3 -m mpi4py -m pytest tests`.

* Asserts are collective by convention: tests assert on values that are identical on every rank
  (allreduced, or computed redundantly), so an AssertionError happens on all ranks at once and is
  reported normally. Any other exception on one rank would leave the others waiting in their next
  collective call, so it is printed and the whole MPI job is aborted (no hang). This holds for
  the test call and for its fixtures (set-up and tear-down: a module fixture may run many
  simulations).
* After every test: garbage collection (PETSc objects are destroyed collectively) and a barrier.
  What survives a test's collection is then frozen (gc.freeze: moved out of the collector's
  generations), so that the next test's collection traverses only what that test made: a full
  collection of the session's objects after every test cost 49 ms a test on three test files
  and about 0.16 s a test over the suite (102 s of rank 0's 555 in a profiled warm run;
  the three files 16.7-19.3 s before, 12.8 s after). At the end of every test file the
  frozen objects are unfrozen and collected with the rest (its module fixtures' objects, a
  cache a test emptied): cyclic garbage of frozen objects waits for its file's end, not for
  the session's.
* `@pytest.mark.serial` tests run only on a single rank. With more ranks they are skipped, and
  rank 0 writes their node ids to the file named by $FIBRE_DOLFINX_SERIAL_IDS (if set), for
  .ci/setup's serial pass to run exactly those on one rank.
* Every temporary directory the tests make (tempfile's, shared_tmp's) lies in one root,
  `fibre_dolfinx_suite_*` in the system's temporary directory, removed when the session
  passes (kept, and named, when it fails): a suite run wrote some 240 MB of outputs there and
  left them behind.
* tests/reference (independent numpy models of the thesis' examples) is importable as
  `reference` (tests/ is on sys.path).
* The suite compiles its kernels at -O1 (tests/jit/dolfinx/dolfinx_jit_parameters.json, found
  through XDG_CONFIG_HOME, which child processes inherit) instead of dolfinx's -O2: a sixth less
  JIT time on a cold cache, with results identical to -O2 where compared bitwise (the Newton
  histories of C.4 and of the rubber ball; every test passes with either). Not -O0 (a third
  less): it calls libm's pow where -O1 folds products, which moved table C.1's last iterate by
  an ulp and C.20's run by an iteration.
"""

import gc
import os
import shutil
import sys
import tempfile
import traceback
from pathlib import Path

import pytest
from comm import COMM, wait_for_all

# before anything is compiled (dolfinx reads its JIT parameters once, at the first compile)
os.environ["XDG_CONFIG_HOME"] = str(Path(__file__).resolve().parent / "jit")

# the session's temporary root, the same on every rank (rank 0 makes it; a child session a
# test starts may be given its parent's, $FIBRE_DOLFINX_TEST_TMP, which it then leaves alone).
# pytest's own tmp_path directories stay where pytest keeps them (its retention of the last
# three runs, and its clean-up at exit, expect them there)
os.environ.setdefault("PYTEST_DEBUG_TEMPROOT", tempfile.gettempdir())
GIVEN_TMP = os.environ.get("FIBRE_DOLFINX_TEST_TMP")
SESSION_TMP = GIVEN_TMP or COMM.bcast(
    tempfile.mkdtemp(prefix="fibre_dolfinx_suite_") if COMM.rank == 0 else None, root=0)
tempfile.tempdir = SESSION_TMP


def pytest_sessionfinish(session, exitstatus):
    wait_for_all()                          # every rank done with its files
    if COMM.rank != 0 or GIVEN_TMP:
        return
    if exitstatus == 0:
        shutil.rmtree(SESSION_TMP, ignore_errors=True)
    else:
        sys.stderr.write(f"\nthe tests' temporary files are kept in {SESSION_TMP}\n")


def pytest_configure(config):
    if COMM.rank > 0:                       # rank 0 reports in full; the others briefly
        config.option.verbose = -1


def pytest_collection_modifyitems(config, items):
    skip = pytest.mark.skip(reason=f"serial-only test, {COMM.size} ranks")
    for item in items:
        if "serial" in item.keywords and COMM.size > 1:
            item.add_marker(skip)


def pytest_collection_finish(session):
    path = os.environ.get("FIBRE_DOLFINX_SERIAL_IDS")
    if path and COMM.size > 1 and COMM.rank == 0:
        ids = [item.nodeid for item in session.items if "serial" in item.keywords]
        Path(path).write_text("".join(f"{nodeid}\n" for nodeid in ids))


def _abort_unless_collective(item, outcome, phase: str) -> None:
    """Abort the MPI job on an exception that need not have happened on every rank."""
    excinfo = outcome.excinfo
    if excinfo is None or COMM.size == 1:
        return
    error = excinfo[1]
    if isinstance(error, (AssertionError, pytest.skip.Exception, pytest.fail.Exception)):
        return
    sys.stderr.write(f"\n[rank {COMM.rank}] {item.nodeid} raised on this rank ({phase}); "
                     "aborting all ranks so that none waits forever:\n")
    traceback.print_exception(*excinfo, file=sys.stderr)
    sys.stderr.flush()
    COMM.Abort(1)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_setup(item):
    outcome = yield
    _abort_unless_collective(item, outcome, "fixture set-up")


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_call(item):
    outcome = yield
    _abort_unless_collective(item, outcome, "test call")


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_teardown(item):
    outcome = yield
    _abort_unless_collective(item, outcome, "fixture tear-down")


@pytest.fixture(autouse=True)
def _collect_and_synchronise():
    yield
    gc.collect()
    gc.freeze()
    wait_for_all()


@pytest.fixture(autouse=True, scope="module")
def _collect_everything_after_each_file():
    # set up before, so torn down after, the file's other module fixtures (autouse first)
    yield
    gc.unfreeze()
    gc.collect()
    gc.freeze()
    wait_for_all()


@pytest.fixture
def comm():
    return COMM


@pytest.fixture
def shared_tmp():
    """A temporary directory shared by all ranks (created on rank 0)."""
    path = tempfile.mkdtemp(prefix="fibre_dolfinx_test_") if COMM.rank == 0 else None
    return Path(COMM.bcast(path, root=0))
