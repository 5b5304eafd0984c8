"""Parameter studies (``fibre-dolfinx study STUDY.toml``): one base scene run over a grid or a
list of parameter values, each case a run of its own, resumable, into one table and plots.

A study file names its base scene and the values to vary, by the same dotted paths as
``--set`` (any scene value: a geometry parameter of a ``meshes/`` builder or of a tool, a ply
angle, the blank's size, a speed, the mesh size, the element type)::

    base = "hemisphere_drape.toml"          # relative to the study file
    ranks = 1                               # each case under mpirun -n ranks (1: in-process)
    probes = ["punch_force_N"]              # final probe values in the table (default: all)
    set = ["output.fields=false"]           # overrides shared by every case

    [grid]                                  # every combination ...
    "tool.0.params.radius" = [85.0, 95.0]
    "element.type" = ["LTR", "SQTR_SRI"]

    [[case]]                                # ... and/or explicit cases
    name = "coarse"
    set = { "mesh.params.nx" = 5, "mesh.params.ny" = 5 }

    [[plot]]                                # a probe (or "wall_s", "iterations") against a value
    x = "tool.0.params.radius"
    y = "punch_force_N"

Each case runs in its own folder under the study's output folder; a case whose summary says
"completed" is kept and skipped when the study is run again (delete its folder to redo it), so
an interrupted study resumes. A case that fails is a row with its status and reason, never the
end of the study. Every case's scene is validated before the first one runs: a bad value is
the usual one-line error naming the case and the field. The table is written as ``study.csv``
and ``study.json`` (parameters, probes, status, reason, wall time, steps, Newton iterations),
the plots as PNG.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import shlex
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from mpi4py import MPI

from .core.errors import SceneError
from .core.paths import check_outputs
from .core.spec import (
    REQUIRED,
    Key,
    Spec,
    array_of_tables,
    free_table,
    integer,
    string,
    strings,
    validate_table,
)
from .outputs.plots import pyplot
from .outputs.records import write_csv
from .scene import apply_overrides, load_scene, read_toml

STUDY_SPEC: Spec = {
    "base": Key(string, REQUIRED, "the base scene (relative to the study file)"),
    "title": Key(string, "", "a title for the plots"),
    "ranks": Key(integer(1), 1, "each case under mpirun -n ranks (1: as a child process)"),
    "probes": Key(strings, None, "probes whose final values go in the table (default: all)"),
    "set": Key(strings, [], "--set overrides shared by every case"),
    "grid": Key(free_table, {}, "value lists by --set path: every combination is a case"),
    "case": Key(array_of_tables, [], "explicit cases: { name, set = { path = value } }"),
    "plot": Key(array_of_tables, [], "plots: { x = path, y = probe (or wall_s, iterations) }"),
}
CASE_SPEC: Spec = {
    "name": Key(string, REQUIRED, "the case's folder and row name"),
    "set": Key(free_table, {}, "its values by --set path"),
}
PLOT_SPEC: Spec = {
    "x": Key(string, REQUIRED, "a varied path"),
    "y": Key(string, REQUIRED, "a probe of the table, wall_s or iterations"),
}


def _toml_value(value: Any) -> str:
    """A value as --set writes it (parsed as TOML by apply_overrides)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return repr(value)


def _slug(text: str) -> str:
    keep = "".join(c if c.isalnum() or c in "-_." else "_" for c in text)
    return keep.strip("_")[:80] or "case"


def read_study(path: Path) -> dict:
    """The validated study: base scene, cases as {name: {path: value}}, plots."""
    raw = read_toml(path)
    study = validate_table("", raw, STUDY_SPEC)
    base = (path.parent / study["base"]).resolve()
    if not base.is_file():
        raise SceneError("base", study["base"], "scene file not found (relative to the study)")
    study["base"] = base
    cases: dict[str, dict] = {}
    grid = study["grid"]
    for key, values in grid.items():
        if not isinstance(values, list) or not values:
            raise SceneError(f"grid.{key}", values, "must be a non-empty list of values")
    if grid:
        keys = list(grid)
        for combination in itertools.product(*(grid[k] for k in keys)):
            values = dict(zip(keys, combination, strict=True))
            name = _slug("_".join(f"{k.rpartition('.')[2]}={v}" for k, v in values.items()))
            cases[name] = values
    for i, table in enumerate(study["case"]):
        case = validate_table(f"case[{i}]", table, CASE_SPEC)
        name = _slug(case["name"])
        if name in cases:
            raise SceneError(f"case[{i}].name", case["name"], "a case of that name exists")
        cases[name] = case["set"]
    if not cases:
        raise SceneError("grid", {}, "a study needs a [grid] or [[case]] tables")
    study["cases"] = cases
    study["plot"] = [validate_table(f"plot[{i}]", t, PLOT_SPEC)
                     for i, t in enumerate(study["plot"])]
    varied = {k for values in cases.values() for k in values}
    for i, plot in enumerate(study["plot"]):
        if plot["x"] not in varied:
            raise SceneError(f"plot[{i}].x", plot["x"], "not a varied path of the study")
    return study


def case_overrides(study: dict, values: dict) -> list[str]:
    return list(study["set"]) + [f"{k}={_toml_value(v)}" for k, v in values.items()]


def validate_cases(study: dict) -> None:
    """Every case's scene, before any case runs (a SceneError names the case)."""
    raw = read_toml(study["base"])
    for name, values in study["cases"].items():
        try:
            load_scene(study["base"], None, raw=apply_overrides(raw, case_overrides(study,
                                                                                     values)))
        except SceneError as exc:
            raise SceneError(f"case {name}: {exc.field}", exc.value, exc.message) from None


def _finished(folder: Path) -> dict | None:
    path = folder / "summary.json"
    if not path.is_file():
        return None
    try:
        summary = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return summary if summary.get("status") == "completed" else None


def run_case(study: dict, name: str, values: dict, folder: Path) -> dict:
    """Run one case as a child process (under mpirun with ranks > 1); its row."""
    command = [sys.executable, "-m", "fibre_dolfinx", "run", str(study["base"]), "--out",
               str(folder)]
    for item in case_overrides(study, values):
        command += ["--set", item]
    if study["ranks"] > 1:
        command = ["mpirun", "-n", str(study["ranks"]), *command]
    folder.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")
    with open(folder / "run.log", "w") as log:
        log.write(shlex.join(command) + "\n")
        log.flush()
        process = subprocess.run(command, stdout=log, stderr=subprocess.STDOUT, env=env)
    wall = time.perf_counter() - t0
    summary = _finished(folder)
    if summary is not None:
        return {"status": "completed", "reason": "", "wall_s": wall, "summary": summary}
    reason = _last_error(folder / "run.log") or f"exit status {process.returncode}"
    return {"status": "failed", "reason": reason, "wall_s": wall, "summary": None}


def _last_error(log: Path) -> str:
    lines = [line.strip() for line in log.read_text(errors="replace").splitlines()
             if line.startswith("fibre-dolfinx:") or "Error" in line]
    return lines[-1][:300] if lines else ""


def row(study: dict, name: str, values: dict, outcome: dict, resumed: bool) -> dict:
    """One table row: parameters, final probes, status, cost."""
    out = {"case": name, **{k: values.get(k) for k in _varied(study)},
           "status": outcome["status"], "reason": outcome["reason"], "resumed": resumed}
    summary = outcome["summary"]
    probes: dict = {}
    if summary is not None:
        converged = [s for s in summary["steps"] if s["converged"]]
        probes = converged[-1]["probes"] if converged else {}
        out["wall_s"] = summary.get("timing", {}).get("total_s", outcome["wall_s"])
        out["steps"] = len(converged)
        out["iterations"] = sum(max(len(s["iterations"]) - 1, 0) for s in summary["steps"])
    else:
        out.update(wall_s=outcome["wall_s"], steps=None, iterations=None)
    names = study["probes"] if study["probes"] is not None else sorted(probes)
    for probe in names:
        out[probe] = probes.get(probe)
    return out


def _varied(study: dict) -> list[str]:
    return list(dict.fromkeys(k for values in study["cases"].values() for k in values))


def select(study: dict, overrides: list[str] | tuple[str, ...] = (),
           names: list[str] | tuple[str, ...] = ()) -> dict:
    """The command line's `--set` items (after the study's own `set`, for every case; a path
    the study varies is refused: pick its cases with `--case`) and `--case` filter (the
    cases named, in the study's order; an unknown name is refused, naming the cases)."""
    varied = set(_varied(study))
    for item in overrides:
        key, equals, _ = item.partition("=")
        if not equals or not key.strip():
            raise SceneError("--set", item, "expected KEY=VALUE")
        if key.strip() in varied:
            raise SceneError("--set", item, "the study varies this path; choose its cases "
                             "with --case NAME")
    study = {**study, "set": list(study["set"]) + list(overrides)}
    for name in names:
        if name not in study["cases"]:
            raise SceneError("--case", name, "no such case; the study's cases: "
                             + ", ".join(study["cases"]))
    if names:
        study["cases"] = {k: v for k, v in study["cases"].items() if k in set(names)}
    return study


def run_study(path: Path, out: Path | None = None, say=print,
              overrides: list[str] | tuple[str, ...] = (),
              cases: list[str] | tuple[str, ...] = ()) -> list[dict]:
    """Run (or resume) a study (its cases `cases` only, when given; with the `overrides` of
    `--set` for every case); returns its table, also written to study.csv/json."""
    path = Path(path).resolve()
    study = select(read_study(path), overrides, cases)
    validate_cases(study)
    out = Path(out) if out is not None else Path("results") / path.stem
    check_outputs(out, None, MPI.COMM_SELF)      # a file, an unwritable place: exit 2
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for k, (name, values) in enumerate(study["cases"].items(), start=1):
        folder = out / name
        summary = _finished(folder)
        if summary is not None:
            outcome = {"status": "completed", "reason": "", "wall_s": math.nan,
                       "summary": summary}
        else:
            say(f"case {k} of {len(study['cases'])}: {name}")
            outcome = run_case(study, name, values, folder)
        rows.append(row(study, name, values, outcome, resumed=summary is not None))
        r = rows[-1]
        say(f"  {name}: {r['status']}{' (kept)' if r['resumed'] else ''}"
            f"{', ' + r['reason'] if r['reason'] else ''}")
        write_table(rows, out)            # after every case: a stopped study keeps its rows
    plot_study(study, rows, out)
    return rows


def write_table(rows: list[dict], out: Path) -> None:
    columns = list(dict.fromkeys(k for r in rows for k in r))
    write_csv(out / "study.csv", rows)
    clean = [{k: (None if isinstance(v, float) and not math.isfinite(v) else v)
              for k, v in r.items()} for r in rows]
    tmp = out / "study.json.tmp"
    tmp.write_text(json.dumps({"columns": columns, "rows": clean}, indent=1, allow_nan=False))
    tmp.replace(out / "study.json")


def plot_study(study: dict, rows: list[dict], out: Path) -> None:
    """One PNG per [[plot]]: y against x, a line per combination of the other varied values."""
    plt = pyplot()
    others = _varied(study)
    for i, spec in enumerate(study["plot"]):
        x, y = spec["x"], spec["y"]
        fig, ax = plt.subplots(figsize=(6.0, 4.2))
        groups: dict = {}
        for r in rows:
            if r["status"] != "completed" or r.get(y) is None:
                continue
            label = ", ".join(f"{k.rpartition('.')[2]}={r[k]}" for k in others if k != x)
            groups.setdefault(label, []).append((r[x], r[y]))
        for label, points in groups.items():
            points.sort(key=lambda p: (isinstance(p[0], str), p[0]))
            xs, ys = zip(*points, strict=True)
            ax.plot(range(len(xs)) if isinstance(xs[0], str) else xs, ys, "o-",
                    label=label or None)
            if isinstance(xs[0], str):
                ax.set_xticks(range(len(xs)), xs, rotation=30)
        ax.set(xlabel=x, ylabel=y, title=study["title"] or study["base"].stem)
        ax.grid(True, alpha=0.3)
        if any(groups):
            ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(out / f"study_{i}_{_slug(y)}_vs_{_slug(x)}.png", dpi=120)
        plt.close(fig)
