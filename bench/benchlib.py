"""What bench/run and bench/solvers share: the cases, one measured run, medians, the table.

A measurement is one `mpirun -n N python -m fibre_dolfinx run SCENE --out DIR` in a fresh
process (JIT cache as it is: the first repeat may compile, the median over repeats does not),
with one BLAS/OpenMP thread per rank (OMP_NUM_THREADS=1, OPENBLAS_NUM_THREADS=1: a rank per
core, so 1 and 2 ranks compare the same cores), field files and plots off (the solver is
measured, not the output), the rest of the scene as in demos/. The timings are rank 0's
summary.json "timing" (PETSc's event log splits the linear solver: factor_s = PCSetUp,
linear_solve_s = KSPSolve); peak memory is each rank's VmHWM, sampled from /proc every 0.1 s
while it runs (the last sample of a monotone peak), and the maximum resident set over mpirun
and its ranks from wait4 (getrusage of the children) as a check.
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
OFF = ["output.fields=false", "output.plots=false"]


@dataclass
class Case:
    name: str
    scene: str                      # relative to the repository
    sets: list[str] = field(default_factory=list)
    quick: list[str] = field(default_factory=list)  # --set overrides of --quick
    note: str = ""

    def path(self) -> Path:
        return REPO / self.scene


def bias(nx: int) -> list[str]:
    """The table 3.1 specimen as QTR_SRI on the unaligned "right" mesh, fibre/bulk 1e4."""
    return ["element.type=QTR_SRI", "mesh.params.pattern=right", f"mesh.params.nx={nx}",
            f"mesh.params.ny={2 * nx}", "material.0.modulus=0.4"]


CASES = [
    Case("mckibben", "demos/mckibben_force.toml", [],
         ["mesh.params.n_along=16", "steps.count=4"], "force test at 5 bar, LTR, 20 steps"),
    Case("rubber_ball", "demos/rubber_ball_inflation.toml",
         ["load.0.volume_ratio=2.5", "steps.count=10"], ["mesh.params.n=4"],
         "volume control to 2.5 V0 (λ = 1.36), through the pressure maximum at λ = 1.21 "
         "(the demo's refinement run; the scene's own 4 V0 ends past the bifurcation)"),
    Case("bias_10k", "demos/locking_bias_extension.toml", bias(20), bias(6),
         "QTR_SRI 20 x 40 right, fibre/bulk 1e4 (the Krylov study's size)"),
    Case("bias_40k", "demos/locking_bias_extension.toml", bias(50), bias(6),
         "QTR_SRI 50 x 100 right, fibre/bulk 1e4"),
    Case("bias_150k", "demos/locking_bias_extension.toml", bias(97), bias(10),
         "QTR_SRI 97 x 194 right, fibre/bulk 1e4"),
    Case("bias_600k", "demos/locking_bias_extension.toml", bias(194), bias(10),
         "QTR_SRI 194 x 388 right, fibre/bulk 1e4 (the Krylov study's largest)"),
    Case("drape", "demos/hemisphere_drape.toml", [],
         ["steps.count=20", "steps.max_increment=0.1", "mesh.params.nx=5",
          "mesh.params.ny=5"], "hemisphere, quarter, 10 x 10 LTR, inertia, contact"),
    Case("dome", "demos/dome_forming.toml", [], ["mesh.params.elements=98"],
         "dome forming, lay-up A, 97 cells, ML_QTR_CMF, to closure"),
    Case("dome_thesis", "demos/dome_forming.toml",
         ["mesh.params.elements=392", "tool.1.penalty=5.0", "steps.max_cutbacks=10",
          "solver.divergence=1e4"], ["mesh.params.elements=98"],
         "dome forming, lay-up A, the thesis' mesh (392 target cells, 359 made), the mould's "
         "kappa = 5 N/mm3 (docs/laminates.md, \"The thesis' mesh\"), to closure"),
]


def machine() -> dict:
    """Name, CPU, cores, memory, load and the software measured."""
    cpu = ""
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next((line.split(":", 1)[1].strip() for line in f
                        if line.startswith("model name")), "")
    except OSError:
        pass
    mem_gb = None
    try:
        with open("/proc/meminfo") as f:
            kb = next(int(line.split()[1]) for line in f if line.startswith("MemTotal"))
        mem_gb = round(kb / 2**20, 1)
    except (OSError, StopIteration):
        pass
    versions = subprocess.run(
        [sys.executable, "-c", "import dolfinx, petsc4py; from petsc4py import PETSc; "
         "print(dolfinx.__version__, '.'.join(map(str, PETSc.Sys.getVersion())))"],
        capture_output=True, text=True).stdout.split()
    return {"host": platform.node(), "cpu": cpu, "cores": os.cpu_count(), "memory_gb": mem_gb,
            "load_at_start": list(os.getloadavg()), "python": sys.executable,
            "dolfinx": versions[0] if versions else None,
            "petsc": versions[1] if len(versions) > 1 else None,
            "started": time.strftime("%Y-%m-%d %H:%M:%S %Z")}


def _children(pid: int) -> list[int]:
    """Direct children of pid (Linux /proc/PID/task/TID/children)."""
    found = []
    try:
        for tid in os.listdir(f"/proc/{pid}/task"):
            with open(f"/proc/{pid}/task/{tid}/children") as f:
                found += [int(c) for c in f.read().split()]
    except OSError:
        pass
    return found


def _hwm_mb(pid: int) -> float | None:
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        return None
    return None


def _watch(process: subprocess.Popen, peaks: dict, t0: float, timeout: float):
    """Wait for mpirun, sampling its ranks' VmHWM; (wait status, rusage of it + children)."""
    while True:
        pid, status, usage = os.wait4(process.pid, os.WNOHANG)
        if pid:
            process.returncode = os.waitstatus_to_exitcode(status)
            return status, usage
        for child in _children(process.pid):
            hwm = _hwm_mb(child)
            if hwm is not None:
                peaks[child] = max(peaks.get(child, 0.0), hwm)
        if time.perf_counter() - t0 > timeout:
            process.kill()
        time.sleep(0.1)


def run_once(case: Case, ranks: int, *, sets: list[str] = (), petsc: dict | None = None,
             timeout: float = 3600.0, code: Path = REPO) -> dict:
    """One run of the case on `ranks` ranks: its summary's numbers, wall time, memory.
    `code`: the tree whose fibre_dolfinx runs (another commit's, exported), the scene this
    one's."""
    with tempfile.TemporaryDirectory(prefix="fibre_bench_") as tmp:
        out = Path(tmp) / "out"
        command = ["mpirun", "-n", str(ranks), "--bind-to", "none", sys.executable, "-m",
                   "fibre_dolfinx", "run", str(case.path()), "--out", str(out)]
        for item in [*OFF, *case.sets, *sets]:
            command += ["--set", item]
        for key, value in (petsc or {}).items():
            command += ["--petsc", f"{key}={value}"]
        env = dict(os.environ, PYTHONPATH=str(code), OMP_NUM_THREADS="1",
                   OPENBLAS_NUM_THREADS="1", OMPI_ALLOW_RUN_AS_ROOT="1",
                   OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1", PYTHONDONTWRITEBYTECODE="1")
        load_before = os.getloadavg()[0]
        t0 = time.perf_counter()
        peaks: dict[int, float] = {}
        with open(Path(tmp) / "log", "w+") as log:
            # cwd: not this tree (python -m puts the working directory first on sys.path,
            # before PYTHONPATH: `code` would not be the one that runs)
            process = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT, env=env,
                                       cwd=tmp)
            status, usage = _watch(process, peaks, t0, timeout)
            wall = time.perf_counter() - t0
            log.seek(0)
            tail = log.read()[-2000:]
        record = {"case": case.name, "ranks": ranks, "exit": process.returncode,
                  "wall_s": wall, "load_before": load_before, "load_after": os.getloadavg()[0],
                  "peak_mb_per_rank": sorted(peaks.values(), reverse=True),
                  "maxrss_mb": usage.ru_maxrss / 1024, "sets": [*case.sets, *sets],
                  "petsc": dict(petsc or {})}
        summary_path = out / "summary.json"
        if not summary_path.exists():
            record["error"] = _last_words(tail, process.returncode)
            return record
        summary = json.loads(summary_path.read_text())
        record.update(_from_summary(summary))
        if process.returncode != 0:
            reason = summary.get("linear", {}).get("ksp_reason")
            record["error"] = (f"exit {process.returncode}, {summary.get('status')}: "
                               f"{str(summary.get('message', ''))[:160]}"
                               + (f" (last KSP: {reason})" if reason else ""))
        return record


def _last_words(log: str, status: int) -> str:
    """What a run that wrote no summary said last: its scene error or PETSc's complaint."""
    lines = [line.strip() for line in log.splitlines()
             if line.strip() and set(line.strip()) != {"-"}]
    said = next((line for line in lines if "error" in line.lower()), lines[-1] if lines else "")
    return f"exit {status}: {said[:200]}"


def _from_summary(summary: dict) -> dict:
    steps = summary.get("steps", [])
    converged = [s for s in steps if s.get("converged")]
    timing = summary.get("timing", {})
    linear = summary.get("linear", {})
    newton = linear.get("linear_solves")
    if newton is None:       # an older solver: count the iteration records after iteration 0
        newton = sum(max(len(s.get("iterations", [])) - 1, 0) for s in steps)
    per_step = [max(len(s.get("iterations", [])) - 1, 0) for s in converged]
    return {"dofs": summary.get("dofs"), "status": summary.get("status"),
            "steps": len(converged), "attempts": len(steps), "newton": newton,
            "max_step_newton": max(per_step, default=None),
            "timing": timing, "linear": linear,
            "load_factor": converged[-1]["load_factor"] if converged else None}


# -- medians and the table ----------------------------------------------------------------------

PARTS = ("jit_s", "assemble_s", "factor_s", "linear_solve_s", "other_s", "total_s")


def split(timing: dict) -> dict:
    """JIT / assembly / factorisation / solve / other (= total − the rest: SNES' vector work,
    stepping, probes, checkpoints, the summary), from one summary's timing."""
    t = {key: float(timing.get(key, 0.0) or 0.0) for key in
         ("jit_s", "assemble_s", "solve_s", "factor_s", "linear_solve_s", "checkpoint_s",
          "total_s")}
    other = t["total_s"] - t["jit_s"] - t["assemble_s"] - t["factor_s"] - t["linear_solve_s"]
    return {"jit_s": t["jit_s"], "assemble_s": t["assemble_s"], "factor_s": t["factor_s"],
            "linear_solve_s": t["linear_solve_s"], "other_s": max(other, 0.0),
            "total_s": t["total_s"], "newton_loop_s": t["assemble_s"] + t["solve_s"]}


def median_row(records: list[dict]) -> dict:
    """One table row from the repeats of one (case, ranks): medians of every time."""
    good = [r for r in records if "error" not in r and r.get("timing")]
    first = records[0]
    row = {"case": first["case"], "ranks": first["ranks"], "repeats": len(records),
           "good": len(good), "sets": first.get("sets", []), "petsc": first.get("petsc", {})}
    if not good:
        last = records[-1]
        row["error"] = last.get("error", "failed")
        row.update({k: last.get(k) for k in ("dofs", "steps", "newton", "linear")})
        if last.get("timing"):
            row.update(split(last["timing"]))
        row["load"] = [last["load_before"], last["load_after"]]
        return row
    splits = [split(r["timing"]) for r in good]
    for key in (*PARTS, "newton_loop_s"):
        row[key] = statistics.median(s[key] for s in splits)
    row["wall_s"] = statistics.median(r["wall_s"] for r in good)
    for key in ("dofs", "steps", "attempts", "newton", "max_step_newton", "load_factor",
                "status"):
        row[key] = good[-1].get(key)
    row["linear"] = good[-1].get("linear", {})
    newton = row["newton"] or 0
    row["per_iteration_s"] = row["newton_loop_s"] / newton if newton else None
    base = row["assemble_s"] + row["factor_s"]
    row["iteration_over_asm_factor"] = row["newton_loop_s"] / base if base > 0 else None
    row["peak_mb_per_rank"] = max((r["peak_mb_per_rank"] for r in good),
                                  key=lambda p: max(p, default=0.0))
    row["maxrss_mb"] = max(r["maxrss_mb"] for r in good)
    row["load"] = [min(r["load_before"] for r in good), max(r["load_after"] for r in good)]
    return row


def speedups(rows: list[dict]) -> None:
    """Adds to each 2-rank row its speed-up over the same case on 1 rank (medians): on the
    total and on the Newton loop (assembly + SNES solve, without JIT and start-up)."""
    one = {(r["case"], r.get("variant", "")): r for r in rows
           if r["ranks"] == 1 and "error" not in r}
    for row in rows:
        base = one.get((row["case"], row.get("variant", "")))
        if base is None or row["ranks"] == 1 or "error" in row:
            continue
        row["speedup_total"] = base["total_s"] / row["total_s"] if row["total_s"] else None
        row["speedup_newton"] = (base["newton_loop_s"] / row["newton_loop_s"]
                                 if row["newton_loop_s"] else None)
        row["speedup_factor"] = (base["factor_s"] / row["factor_s"]
                                 if row["factor_s"] else None)


def _f(value, digits: int = 2) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


COLUMNS = [("case", "case"), ("ranks", "ranks"), ("dofs", "dofs"), ("steps", "steps"),
           ("newton", "Newton its"), ("jit_s", "JIT s"), ("assemble_s", "assembly s"),
           ("factor_s", "factorisation s"), ("linear_solve_s", "solve s"),
           ("other_s", "other s"), ("total_s", "total s"), ("wall_s", "process wall s"),
           ("per_iteration_s", "s / Newton it"),
           ("iteration_over_asm_factor", "it / (asm + fact)"),
           ("speedup_total", "2-rank speed-up"), ("speedup_newton", "speed-up Newton loop"),
           ("speedup_factor", "speed-up factorisation"),
           ("peak_mb_per_rank", "peak MB per rank"), ("load", "load avg")]


def markdown(rows: list[dict], columns=COLUMNS) -> str:
    """The table, one row per (case, ranks[, variant]); failures say what they are."""
    lines = ["| " + " | ".join(title for _, title in columns) + " |",
             "|" + "---|" * len(columns)]
    for row in rows:
        cells = []
        for key, _ in columns:
            value = row.get(key)
            if key == "peak_mb_per_rank" and value is not None:
                value = " / ".join(f"{v:.0f}" for v in value)
            elif key == "load" and value is not None:
                value = f"{value[0]:.1f}–{value[1]:.1f}"
            elif key in ("speedup_total", "speedup_newton", "speedup_factor",
                         "iteration_over_asm_factor"):
                value = None if value is None else f"{value:.2f}×"
            elif key == "per_iteration_s":
                value = _f(value, 3)
            cells.append(_f(value))
        if "error" in row:
            cells[-1] = f"{cells[-1]}; **failed**: {row['error']}"
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def write(rows: list[dict], meta: dict, out: Path, stem: str, columns=COLUMNS) -> Path:
    """Markdown and JSON side by side: out/stem.md, out/stem.json."""
    out.mkdir(parents=True, exist_ok=True)
    meta = dict(meta, load_at_end=list(os.getloadavg()),
                finished=time.strftime("%Y-%m-%d %H:%M:%S %Z"))
    (out / f"{stem}.json").write_text(json.dumps({"machine": meta, "rows": rows}, indent=1))
    head = (f"Machine: {meta.get('host')}, {meta.get('cpu')}, {meta.get('cores')} cores, "
            f"{meta.get('memory_gb')} GB; dolfinx {meta.get('dolfinx')}, PETSc "
            f"{meta.get('petsc')}; load average {meta['load_at_start'][0]:.2f} at the start, "
            f"{meta['load_at_end'][0]:.2f} at the end ({meta.get('started')} to "
            f"{meta.get('finished')}). Medians of {meta.get('repeats')} repeats.\n\n")
    path = out / f"{stem}.md"
    path.write_text(head + markdown(rows, columns) + "\n")
    return path


def measure(cases: list[Case], ranks: list[int], repeats: int, quick: bool, *,
            variants: list[tuple] | None = None, say=print) -> list[dict]:
    """Every case × ranks (× variant: name, PETSc options, extra --set[, the code tree])
    `repeats` times, interleaved (repeat r of every configuration before repeat r + 1) so that
    a change of the machine's load spreads over all of them; one median row each."""
    variants = [(*v, REPO)[:4] for v in variants or [("", {}, [])]]
    configs = [(c, n, v) for c in cases for v in variants for n in ranks]
    records: dict[int, list[dict]] = {i: [] for i in range(len(configs))}
    for r in range(repeats):
        for i, (case, n, (vname, petsc, extra, code)) in enumerate(configs):
            sets = [*(case.quick if quick else []), *extra]
            record = run_once(case, n, sets=sets, petsc=petsc, code=code)
            record["variant"] = vname
            records[i].append(record)
            t = record.get("timing", {})
            say(f"{case.name:12s} {vname:18s} n={n} repeat {r + 1}/{repeats}: "
                f"{record.get('error') or 'ok'}  total {t.get('total_s', 0):.2f} s  "
                f"factor {t.get('factor_s', 0):.2f} s  its {record.get('newton')}  "
                f"load {record['load_before']:.2f}")
    rows = []
    for i, (case, _, (vname, *_)) in enumerate(configs):
        row = median_row(records[i])
        row["variant"] = vname
        row["case_note"] = case.note
        rows.append(row)
    speedups(rows)
    return rows
