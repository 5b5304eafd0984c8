"""The run's records: strict JSON (the summary, written atomically), CSV tables and the step
journal (one JSON line per step, appended and flushed as the step ends).
"""

from __future__ import annotations

import csv
import json
import math
import os
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

from ..core.writes import agreed


def write_json(path: Path, data: dict, comm: MPI.Comm) -> None:
    """Rank 0 writes strict JSON atomically (tmp file + rename): a reader never sees half a
    file, and non-finite numbers are null (ε_u of iteration 0 is infinite; JSON has no
    Infinity or NaN, and strict readers such as JavaScript's JSON.parse reject them)."""
    with agreed(comm, path):                    # a full disk: OutputError on every rank
        if comm.rank == 0:
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(path.suffix + ".tmp")
            text = strict_json(data) + "\n"
            try:
                tmp.write_text(text)
                os.replace(tmp, path)
            except OSError:
                tmp.unlink(missing_ok=True)         # no stray .tmp next to a path that failed
                raise


def write_csv(path: Path, rows: list[dict], comm: MPI.Comm | None = None,
              skip: tuple[str, ...] = ()) -> None:
    """Rank 0 (or the caller, without `comm`) writes a table atomically: one column per key of
    any row (first seen first) except `skip`, an empty cell for a missing or None value."""
    if comm is not None and comm.rank != 0:
        comm.barrier()
        return
    columns = [k for k in dict.fromkeys(k for r in rows for k in r) if k not in skip]
    tmp = path.with_suffix(path.suffix + ".tmp")
    with open(tmp, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore")
        writer.writeheader()
        for r in rows:
            writer.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in columns})
    os.replace(tmp, path)
    if comm is not None:
        comm.barrier()


def finite(value):
    """A copy of nested dicts/lists/numbers with every non-finite float replaced by None (the
    exact types first: the summary of a forming run is half a million values)."""
    kind = type(value)
    if kind is float:
        return value if math.isfinite(value) else None
    if kind is int or kind is str or kind is bool or value is None:
        return value
    if isinstance(value, dict):
        return {k: finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite(v) for v in value]
    if isinstance(value, np.ndarray):
        return finite(value.tolist())
    if isinstance(value, (float, np.floating)):
        return float(value) if np.isfinite(value) else None
    return value


def strict_json(data, levels: int = 2) -> str:
    """Strict JSON text of `data` (non-finite numbers as null), laid out for a reader: the
    dicts and lists of the first `levels` levels one entry per line, each entry below them on
    one line. json's indent= would do it with its pure-Python encoder: 0.57 s per summary of a
    38-step forming run against 0.05 s here (measured, the C encoder for the entries)."""
    return _layout(finite(data), levels, "")


def _encoded_key(key) -> str:
    """A dict key as json writes it, quotes included (a key may be a number, a boolean or
    None: json turns it into a string its own way)."""
    return _COMPACT.encode({key: None})[1:-len(": null}")]


def _layout(value, levels: int, indent: str) -> str:
    nested = isinstance(value, (dict, list)) and value and levels > 0
    if not nested or (isinstance(value, list)
                      and not any(isinstance(v, (dict, list)) for v in value)):
        return _COMPACT.encode(value)       # a leaf, or a list of numbers: one line
    inner = indent + " "
    if isinstance(value, dict):
        entries = [f"{inner}{_encoded_key(k)}: {_layout(v, levels - 1, inner)}"
                   for k, v in value.items()]
        return "{\n" + ",\n".join(entries) + "\n" + indent + "}"
    entries = [inner + _layout(v, levels - 1, inner) for v in value]
    return "[\n" + ",\n".join(entries) + "\n" + indent + "]"


class StepJournal:
    """``steps.jsonl``: every step record appended as one JSON line and flushed as it ends
    (rank 0), so that no step is lost whatever stops the run, at a cost proportional to the
    step, while the whole summary (which grows with the run: rewriting it after every step is
    quadratic in the number of steps) is rewritten at most every `interval` seconds. Strict
    JSON, non-finite numbers as null; a SIGKILL during an append may leave a last line cut
    short (a reader skips it)."""

    def __init__(self, path: Path, comm: MPI.Comm, interval: float = 5.0):
        self.path, self.comm, self.interval = path, comm, interval
        self.last = -float("inf")
        with agreed(comm, path):
            if comm.rank == 0:
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_text("")

    def append(self, record: dict) -> None:
        with agreed(self.comm, self.path):
            if self.comm.rank == 0:
                with open(self.path, "a") as f:
                    f.write(_COMPACT.encode(finite(record)) + "\n")   # strict, as summary.json

    def due(self) -> bool:
        """Whether the summary should be rewritten now (the same answer on every rank)."""
        now = time.perf_counter()
        due = self.comm.bcast(now - self.last >= self.interval, root=0)
        if due:
            self.last = now
        return due


def _json_default(value):
    if isinstance(value, np.integer):
        return value.item()
    raise TypeError(f"not JSON serialisable: {type(value)}")


_COMPACT = json.JSONEncoder(default=_json_default, allow_nan=False, separators=(", ", ": "))
