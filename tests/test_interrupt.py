"""Issue 10, stops: real runs killed while they work (SIGTERM to every rank, to one rank, to
mpirun; SIGINT; SIGKILL of one rank and of the whole job). Afterwards every step that had
converged is readable through the index (ParaView's entry) with h5py, summary.json is strict
JSON (status "interrupted" wherever the process could still write it) and the run continues
from its checkpoint to the answer of the uninterrupted run.

The jobs are started from rank 0 of this job (a child MPI job of 2 ranks, or one process) and
stopped as soon as their summary shows two converged steps of 40; every process signalled is
one this test started, by its id.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from comm import bcast_from_rank0
from test_restart import _records, same_to_roundoff
from util import COMM, REPO, clean_env

from fibre_dolfinx.cli import main
from fibre_dolfinx.core.errors import SetUpInterrupted
from fibre_dolfinx.core.interrupt import StopRequests
from fibre_dolfinx.outputs.checkpoint import FILE
from fibre_dolfinx.outputs.step_files import read_steps
from fibre_dolfinx.runner import Simulation
from fibre_dolfinx.scene import DEFAULT_SCENE, load_scene

STEPS = 40
ARGS = ["--set", "output.plots=false"]
# a small plane-stress block pulled in STEPS steps: two fields per step (displacement and
# thickness), so that the stop, not the writing, is what the test times
SCENE = f"""
title = "interrupted block"
[mesh]
geometry = "rectangle"
params = {{ width = 10.0, height = 20.0, nx = 2, ny = 4, pattern = "crossed" }}
[kinematics]
kind = "plane_stress"
[[material]]
law = "elastic_isotropic"
volume_fraction = 1.0
modulus = 100.0
poisson = 0.3
[[bc]]
tag = "bottom"
fix = ["x", "y"]
[[bc]]
tag = "top"
fix = ["x"]
displacement = {{ y = 4.0 }}
[steps]
count = {STEPS}
[[probe]]
name = "force"
type = "reaction"
tag = "top"
component = "y"
"""


def strict_json(path: Path) -> dict:
    """JSON as a strict reader takes it: Infinity and NaN are errors."""
    def reject(name):
        raise ValueError(f"not strict JSON: {name}")
    return json.loads(path.read_text(), parse_constant=reject)


def journal(out: Path) -> list[dict]:
    """The step records of steps.jsonl, each line strict JSON; a last line that a SIGKILL cut
    short (no newline yet) is not a record."""
    try:
        text = (out / "steps.jsonl").read_text()
    except OSError:
        return []
    lines = text.split("\n")[:-1]                       # complete lines end with a newline

    def reject(name):
        raise ValueError(f"not strict JSON: {name}")
    return [json.loads(line, parse_constant=reject) for line in lines]


def _converged(out: Path) -> int:
    return sum(r["converged"] for r in journal(out))


def _children(pid: int) -> list[int]:
    try:
        return [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


def _python_of(pid: int) -> list[int]:
    """The fibre_dolfinx processes at or below pid (mpirun → sh → python)."""
    found, queue = [], [pid]
    while queue:
        p = queue.pop()
        try:
            argv = Path(f"/proc/{p}/cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if os.path.basename(argv[0]).startswith(b"python") and b"fibre_dolfinx" in argv:
            found.append(p)
        queue += _children(p)
    return sorted(found)


@pytest.fixture(scope="module")
def scene_file(tmp_path_factory) -> Path:
    path = None
    if COMM.rank == 0:
        path = tmp_path_factory.mktemp("scene") / "block.toml"
        path.write_text(SCENE)
    return Path(COMM.bcast(str(path) if path else None, root=0))


def stop_a_run(scene: Path, out: Path, ranks: int, how: str, after: int = 2,
               extra: tuple[str, ...] = ()) -> dict:
    """Start `fibre-dolfinx run` (the block, STEPS steps, or as `extra` --set says) on `ranks`
    ranks, wait until `after` steps converged, stop it `how`; rank 0 returns what happened,
    every rank gets it."""
    result = None
    if COMM.rank == 0:
        command = [sys.executable, "-m", "fibre_dolfinx", "run", str(scene), "--out",
                   str(out), *ARGS, *extra]
        if how == "sigterm_mpirun":
            # the ranks are mpirun's own children: mpirun forwards a signal to its children,
            # and a shell between (as below) would take it and leave the run going
            command = ["mpirun", "--oversubscribe", "-n", str(ranks), *command]
        elif ranks > 1:      # each rank reports its own exit status (as util.cli_per_rank)
            line = " ".join(command)
            command = ["mpirun", "--oversubscribe", "--tag-output", "-n", str(ranks), "sh",
                       "-c", f'{line}; echo "exit-status $?"']
        proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True, env=clean_env(), cwd=REPO, start_new_session=True)
        deadline = time.monotonic() + 240
        while _converged(out) < after and proc.poll() is None:
            assert time.monotonic() < deadline, "the run did not get going"
            time.sleep(0.01)
        status_before = _converged(out)
        ranks_python = _python_of(proc.pid)
        if how == "sigterm_every_rank":
            for pid in ranks_python:
                os.kill(pid, signal.SIGTERM)
        elif how == "sigterm_one_rank":
            os.kill(ranks_python[-1], signal.SIGTERM)
        elif how == "sigterm_mpirun":
            os.kill(proc.pid, signal.SIGTERM)
        elif how == "sigint":
            os.kill(proc.pid, signal.SIGINT)
        elif how == "sigkill_one_rank":
            os.kill(ranks_python[-1], signal.SIGKILL)
        elif how == "sigkill_job":                  # mpirun and every rank at once
            for pid in [proc.pid, *ranks_python]:
                os.kill(pid, signal.SIGKILL)
        try:
            stdout, stderr = proc.communicate(timeout=120)
        finally:
            for pid in _python_of(proc.pid) + ranks_python:   # nothing of ours may linger
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)
        statuses = {}
        for line in stdout.splitlines():
            tag, _, text = line.partition("<stdout>:")
            if text.startswith("exit-status"):
                statuses[int(tag.strip("[]").split(",")[1])] = int(text.split()[1])
        result = {"returncode": proc.returncode, "statuses": statuses, "stderr": stderr,
                  "before": status_before, "ranks": len(ranks_python)}
    return bcast_from_rank0(result)


def check_outputs(out: Path, status: str | None, steps: int = STEPS) -> int:
    """Every converged step readable through the indexes; summary.json and the journal strict
    JSON; the number of converged steps (the journal's: the summary is rewritten at most every
    5 s while running, and whenever a signal stops the run)."""
    summary = strict_json(out / "summary.json")
    if status is not None:
        assert summary["status"] == status, summary["status"]
    records = journal(out)
    n = sum(r["converged"] for r in records)
    assert 2 <= n < steps
    if status == "interrupted":                        # written at the stop: complete
        assert len(summary["steps"]) == len(records)
    times = [r["load_factor"] for r in records if r["converged"]]
    for index in ("displacement.xdmf", "fields.xdmf"):
        steps = read_steps(out / index)                    # opens every listed h5 file
        # a step's fields are written before its record: an index may be one step ahead
        assert n <= len(steps) <= n + 1, (index, n, len(steps))
        assert [s["time"] for s in steps][:n] == times
        for step in steps:
            assert all(len(values) == (summary["mesh"]["vertices"] if index[0] == "d"
                                       else summary["mesh"]["cells"])
                       for values in step["fields"].values())
    return n


def _scene(scene_file: Path, fields: bool = True) -> dict:
    """The block as the stopped job ran it (the outputs may differ in a restart)."""
    return load_scene(scene_file, [a for a in ARGS if a != "--set"]
                      + ([] if fields else ["output.fields=false"]))


@pytest.fixture(scope="module")
def reference(tmp_path_factory, scene_file):
    """The uninterrupted run in this job (its records; 1 or 2 ranks)."""
    folder = Path(COMM.bcast(str(tmp_path_factory.mktemp("reference")) if COMM.rank == 0
                             else None, root=0))
    return Simulation(_scene(scene_file, fields=False), COMM).run(folder, quiet=True)


def continue_here(scene_file: Path, out: Path, reference: dict, fields: bool) -> None:
    """The restart in this job (whatever the stopped job's rank count) ends as the reference;
    with fields, the step files go on where the checkpoint was (the index holds them all)."""
    summary = Simulation(_scene(scene_file, fields), COMM).run(out, quiet=True, restart=out)
    assert summary["status"] == "completed"
    same_to_roundoff(_records(reference), _records(summary), str(out))
    if fields:
        steps = read_steps(out / "displacement.xdmf")
        assert [s["time"] for s in steps] == [s["load_factor"] for s in reference["steps"]]


def test_sigterm_to_every_rank(shared_tmp, scene_file, reference):
    """A queue's SIGTERM to each process: every rank exits with 143 after the step it was in;
    the summary says interrupted; a restart here ends as the uninterrupted run."""
    out = shared_tmp / "out"
    stopped = stop_a_run(scene_file, out, 2, "sigterm_every_rank")
    assert stopped["statuses"] == {0: 143, 1: 143}, stopped
    assert "interrupted by SIGTERM" in stopped["stderr"]
    n = check_outputs(out, "interrupted")
    assert f"--restart {out}" in stopped["stderr"]
    saved = json.loads(__import__("numpy").load(out / FILE)["meta"].tobytes().decode())
    assert saved["meta"]["load_path"]["converged"] == n       # a checkpoint of the last step
    continue_here(scene_file, out, reference, fields=True)


def test_sigterm_to_one_rank_stops_both(shared_tmp, scene_file):
    """`kill -TERM` of rank 1 alone: the stop is agreed collectively, both ranks exit 143."""
    out = shared_tmp / "out"
    stopped = stop_a_run(scene_file, out, 2, "sigterm_one_rank")
    assert stopped["statuses"] == {0: 143, 1: 143}, stopped
    check_outputs(out, "interrupted")


def test_sigterm_to_mpirun(shared_tmp, scene_file):
    """mpirun forwards SIGTERM to the ranks and kills them 1 s later: the steps are kept and
    the summary is valid (interrupted when the ranks made it within that second)."""
    out = shared_tmp / "out"
    # mpirun takes its time to pass the signal on: 40 steps once ran to the end before it did
    # (with OpenBLAS the run is faster), so this run has 10 x the steps
    steps = 10 * STEPS
    stopped = stop_a_run(scene_file, out, 2, "sigterm_mpirun",
                         extra=("--set", f"steps.count={steps}"))
    assert stopped["returncode"] != 0
    check_outputs(out, None, steps)


def test_sigint_single_process(shared_tmp, scene_file, reference):
    """Ctrl-C of a serial run: exit status 130, the steps kept, the summary interrupted; the
    restart in this job (2 ranks in CI: another rank count than the stopped run's) ends as the
    uninterrupted run."""
    out = shared_tmp / "out"
    stopped = stop_a_run(scene_file, out, 1, "sigint")
    assert stopped["returncode"] == 130, stopped
    check_outputs(out, "interrupted")
    continue_here(scene_file, out, reference, fields=False)


def test_sigkill_of_one_rank(shared_tmp, scene_file, reference):
    """SIGKILL of rank 1 (nothing can be handled): mpirun ends the job; the summary is the
    last one written (valid, status running) and the run continues from the checkpoint."""
    out = shared_tmp / "out"
    stopped = stop_a_run(scene_file, out, 2, "sigkill_one_rank")
    assert stopped["returncode"] != 0
    check_outputs(out, "running")
    continue_here(scene_file, out, reference, fields=False)


def test_sigkill_of_the_whole_job(shared_tmp, scene_file, reference):
    """SIGKILL of mpirun and every rank at once; then the command line's `run --restart`
    (its main(), in this job) goes on from the checkpoint to the uninterrupted answer."""
    out = shared_tmp / "out"
    stopped = stop_a_run(scene_file, out, 2, "sigkill_job")
    assert stopped["returncode"] == -signal.SIGKILL
    check_outputs(out, "running")
    status = main(["run", str(scene_file), "--restart", str(out), *ARGS, "--set",
                   "output.fields=false", "--set", "output.plots=false"])
    assert COMM.allgather(status) == [0] * COMM.size
    summary = strict_json(out / "summary.json")
    assert summary["status"] == "completed" and len(summary["restarts"]) == 1
    same_to_roundoff(_records(reference), _records(summary), "cli restart")


# -- signals during set-up ------------------------------------------------------------------------
def _many_plies_scene(folder: Path) -> Path:
    """The built-in dome with 50 plies of 0.019 mm: minutes of set-up with a cold JIT cache
    (the laminate's 50 blocks, their forms), the case where a signal once went unheard."""
    text = DEFAULT_SCENE.read_text()
    plies = ", ".join(f"{{ angle = {0.0 if k % 2 == 0 else 90.0} }}" for k in range(50))
    start = text.index("ply = [")
    text = text[:start] + f"ply = [{plies}]" + text[text.index("\n", start):]
    path = folder / "plies50.toml"
    path.write_text(text.replace("thickness = 0.2375 ", "thickness = 0.019 "))
    return path


def _poisoned(cache: Path) -> list[str]:
    """FFCx's C files without their `.c.cached` mark (a compile that will time out later)."""
    names = {p.name for p in cache.rglob("*")}
    return [n for n in names if n.endswith(".c") and n + ".cached" not in names]


# On 2 ranks the same run exits 143 (measured by hand), but not as a test: mpirun ends the job
# as soon as one rank has exited non-zero, so the other rank's line and status are lost or not
# depending on which rank the signal reaches first (the suite saw both).
@pytest.mark.parametrize("ranks,phase,after", [(1, "plies", 0.5), (1, "forms", 2.0)])
def test_sigterm_during_set_up(shared_tmp, ranks, phase, after):
    """SIGTERM to every rank while a 50-ply scene is set up (a cold JIT cache of its own):
    soon after its first element is compiled (the plies' spaces) or after its run has begun
    compiling the forms: every rank exits with
    143 within 3 s (measured 0.2-0.9 s on one rank under load, where the old handler let it
    run on for minutes), one line on stderr that names the phase, no traceback, no step
    written, and FFCx's cache not poisoned (an interrupted compile leaves `.c.failed`)."""
    result = None
    if COMM.rank == 0:
        scene = _many_plies_scene(shared_tmp)
        cache, out = shared_tmp / "cache", shared_tmp / "out"
        command = [sys.executable, "-m", "fibre_dolfinx", "run", str(scene), "--out", str(out)]
        if ranks > 1:
            command = ["mpirun", "--oversubscribe", "--tag-output", "-n", str(ranks), "sh",
                       "-c", f'{" ".join(command)}; echo "exit-status $?"']
        proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True, env=clean_env(XDG_CACHE_HOME=str(cache)),
                                cwd=REPO, start_new_session=True)
        # the first element compiled (set-up has begun) or the journal opened (the run()
        # that compiles the forms has begun)
        marker = cache / "fenics" if phase == "plies" else out / "steps.jsonl"
        deadline = time.monotonic() + 120
        while proc.poll() is None and time.monotonic() < deadline and not marker.exists():
            time.sleep(0.02)
        time.sleep(after)
        pids = _python_of(proc.pid)
        t0 = time.monotonic()
        for pid in pids:
            os.kill(pid, signal.SIGTERM)
        try:
            while any(Path(f"/proc/{pid}").exists() and b"zombie" not in
                      Path(f"/proc/{pid}/status").read_bytes().lower() for pid in pids):
                if time.monotonic() - t0 > 30:
                    break
                time.sleep(0.02)
        except OSError:
            pass
        seconds = time.monotonic() - t0
        try:
            stdout, stderr = proc.communicate(timeout=60)
        finally:
            for pid in _python_of(proc.pid) + pids:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)
        statuses = [int(line.split()[-1]) for line in stdout.splitlines()
                    if "exit-status" in line] if ranks > 1 else [proc.returncode]
        lines = [line.partition("<stderr>:")[2] if ranks > 1 else line
                 for line in stderr.splitlines()]
        lines = [line for line in lines if line.strip()]
        result = {"seconds": seconds, "statuses": statuses, "lines": lines,
                  "pids": len(pids), "steps": (out / "displacement.xdmf").exists(),
                  "poisoned": _poisoned(cache)}
    result = COMM.bcast(result, root=0)
    assert result["pids"] == ranks, result
    assert result["seconds"] < 3.0, result
    assert result["statuses"] == [143] * ranks, result
    assert len(result["lines"]) == 1, result
    line = result["lines"][0]
    assert line.startswith("fibre-dolfinx: interrupted by SIGTERM while "), line
    assert ("setting up the mesh" if phase == "plies" else "compiling the forms") in line, line
    assert not result["steps"] and result["poisoned"] == [], result


def test_a_signal_in_set_up_raises_at_once_and_a_second_is_the_default():
    """In process, on every rank: inside setting_up() a SIGTERM raises SetUpInterrupted at the
    next instruction, naming the phase; after a first signal the handlers are the default
    ones (a second SIGINT or SIGTERM ends the process at once, even inside C); outside set-up
    a signal is only recorded and the previous handlers come back afterwards."""
    before = signal.getsignal(signal.SIGTERM)
    stop = StopRequests(COMM)
    with stop.handling():
        with pytest.raises(SetUpInterrupted) as caught, stop.setting_up("testing"):
            os.kill(os.getpid(), signal.SIGTERM)
            for _ in range(1000):            # the handler runs between these instructions
                time.sleep(0.001)
        assert caught.value.exit_status == 143 and "while testing" in str(caught.value)
        assert signal.getsignal(signal.SIGINT) == signal.SIG_DFL
        assert signal.getsignal(signal.SIGTERM) == signal.SIG_DFL
    assert signal.getsignal(signal.SIGTERM) == before
    recorded = StopRequests(COMM)
    with recorded.handling():
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.01)
        assert recorded.received == signal.SIGTERM
        assert recorded.pending() == signal.SIGTERM          # collective: every rank did
        with pytest.raises(SetUpInterrupted), recorded.setting_up("late"):
            pass                                            # recorded before set-up began


def test_gmsh_leaves_the_run_s_sigint_handler_alone():
    """gmsh 4.8 sets SIGINT to its default action on import and restores the handler of that
    moment at every finalize(): the run's handler (installed before the mesh is built) must
    survive a gmsh session (once it did not: Ctrl-C after the mesh ended the run as if it had
    not started, its summary left "running")."""
    import gmsh

    stop = StopRequests(COMM)
    with stop.handling():
        gmsh.initialize()
        gmsh.finalize()
        assert signal.getsignal(signal.SIGINT) == stop._handler
