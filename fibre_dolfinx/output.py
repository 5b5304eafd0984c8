"""Outputs: fields for ParaView, the JSON summary, PNG plots.

Fields keep their data for every element technology: a displacement whose dofs are all at
vertices goes to XDMF (HDF5, parallel-safe); a higher-order one to VTK (.pvd, Lagrange cells),
because 0.5.2's XDMF silently keeps only vertex values (cookbook r09). Fibre and thickness fields
are cell values at the cell midpoint (DG0) in ``fields.xdmf``: for one-point rules (LTR, SRI
fibres) and constant assumed strains (CMF) this is exactly what the element uses. Fields of
state held at quadrature points (plasticity) exist only there: they are averaged over their
fraction's rule (the same as the midpoint value for one-point rules).
"""

from __future__ import annotations

import csv
import json
import os
import time
from pathlib import Path

import numpy as np
import ufl
from dolfinx import fem
from mpi4py import MPI

from . import _compat
from .spec import Key, Spec, boolean, integer, positive
from .step_files import StepSeries, read_steps
from .tool_output import ToolOutput

INDICATORS = ("principal_stress_2", "principal_stretch_2", "locking_ratio")
OUTPUT_SPEC: Spec = {
    "fields": Key(boolean, True, "write XDMF/VTK fields for ParaView"),
    "plots": Key(boolean, True, "write PNG plots"),
    "every": Key(integer(1), 1, "write fields every k-th converged step (and the last)"),
    "indicators": Key(boolean, False, "also write the wrinkling indicators principal_stress_2 "
                      "(S2, section 4.5), principal_stretch_2 and locking_ratio as fields "
                      "(probes can use them either way)"),
    "locking_angle": Key(positive, 60.0, "the fabric's locking angle [deg]: the field "
                         "locking_ratio = |shear angle| / locking angle (> 1: jammed yarns)"),
}


class FieldOutput:
    """Time series of the displacement and the cell fields, written at converged steps."""

    def __init__(self, problem, out_dir: Path, jit_options: dict | None = None):
        self.problem, self.comm = problem, problem.comm
        msh = problem.mesh
        self.files: dict[str, str] = {}
        V = problem.V
        # one file per step and an atomically replaced index: steps survive a kill (step_files)
        if _compat.xdmf_writes_all_dofs(V):
            path = out_dir / "displacement.xdmf"
            self.displacement = StepSeries(self.comm, path, [problem.u.name])
            self.displacement.write_mesh(msh)
        else:
            path = out_dir / "displacement.pvd"
            self.displacement = StepSeries(self.comm, path, [problem.u.name])
        self.files["displacement"] = str(path)
        self.tools = ToolOutput(problem, out_dir) if problem.contacts else None
        if self.tools is not None:
            self.files.update(self.tools.files)
        if problem.kinematic is not None:
            self.files["kinematic_drape"] = problem.kinematic.write(out_dir, self.comm)

        t0 = time.perf_counter()
        fields = {name: field for name, field in problem.fields().items()
                  if problem.scene["output"]["indicators"] or name not in INDICATORS}
        self.functions: list[fem.Function] = []
        if not fields:                           # e.g. a rubber solid: displacement only
            self.jit_s = 0.0
            return
        dim = problem.V.num_sub_spaces
        self.scalar_space = _compat.scalar_space(msh, "DG", 0)
        groups: dict = {}                        # rule (None: midpoint) → (functions, parts)
        for name, (expr, degree) in fields.items():
            # a vector goes out as one cell field per component, name_x, name_y (, name_z):
            # dolfinx 0.5.2's XDMF writes a blocked DG0 field at the vertices, losing the cells
            components = {name: expr} if expr.ufl_shape == () else {
                f"{name}_{axis}": expr[i] for i, axis in enumerate("xyz"[:dim])}
            rule = state_rule(expr, degree)
            functions, parts = groups.setdefault(rule, ([], []))
            for component, part in components.items():
                function = fem.Function(self.scalar_space, name=component)
                self.functions.append(function)
                functions.append(function)
                parts.append(part)
        self.groups = []          # (functions, compiled expression, points, values per point)
        for rule, (functions, parts) in groups.items():
            points = cell_value_points(problem, rule)
            self.groups.append((functions, _compat.expression(ufl.as_vector(parts), points,
                                                              jit_options),
                                len(points), len(parts)))
        self.jit_s = time.perf_counter() - t0
        tdim = msh.topology.dim
        imap = msh.topology.index_map(tdim)
        self.cells = np.arange(imap.size_local + imap.num_ghosts, dtype=np.int32)
        self.scalar_dofs = _compat.dofmap_array(self.scalar_space)[:, 0]
        path = out_dir / "fields.xdmf"
        self.cell_file = StepSeries(self.comm, path, [f.name for f in self.functions])
        self.cell_file.write_mesh(msh)
        self.files["fields"] = str(path)

    def update_fields(self) -> None:
        """Evaluate the cell fields: at the midpoint, or averaged over a state's rule."""
        for functions, expression, npoints, ncolumns in self.groups:
            values = expression.eval(self.cells)
            values = values.reshape(len(self.cells), npoints, ncolumns).mean(axis=1)
            for column, f in enumerate(functions):
                f.x.array[self.scalar_dofs] = values[:, column]

    def cell_values(self, name: str) -> np.ndarray | None:
        for f in self.functions:
            if f.name == name:
                return f.x.array[self.scalar_dofs][: self.problem.num_owned_cells]
        return None

    def write(self, t: float) -> None:
        self.displacement.write_function(self.problem.u, t)
        if self.tools is not None:
            self.tools.write(t)
        if self.functions:
            self.update_fields()
            for f in self.functions:
                self.cell_file.write_function(f, t)

    def close(self) -> None:
        self.displacement.close()
        if self.tools is not None:
            self.tools.close()
        if self.functions:
            self.cell_file.close()


def state_rule(expr, degree: int) -> int | None:
    """The quadrature degree where a field is known (it holds quadrature-point state), or None
    where it can be evaluated anywhere (then at the cell midpoint)."""
    return degree if has_quadrature_state(expr) else None


def cell_value_points(problem, rule: int | None) -> np.ndarray:
    """Where a cell value is taken: the midpoint, or (state) the points of its rule, averaged."""
    if rule is None:
        return problem.midpoint()
    return problem.quadrature_points(rule)


def has_quadrature_state(expr) -> bool:
    """Whether an expression holds a function of a quadrature space (known at its points only)."""
    return any(c.ufl_element().family() == "Quadrature"
               for c in ufl.algorithms.extract_coefficients(expr))


def write_json(path: Path, data: dict, comm: MPI.Comm) -> None:
    """Rank 0 writes strict JSON atomically (tmp file + rename): a reader never sees half a
    file, and non-finite numbers are null (ε_u of iteration 0 is infinite; JSON has no
    Infinity or NaN, and strict readers such as JavaScript's JSON.parse reject them)."""
    if comm.rank == 0:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(path.suffix + ".tmp")
        text = json.dumps(finite(data), indent=1, default=_json_default, allow_nan=False)
        try:
            tmp.write_text(text)
            os.replace(tmp, path)
        except OSError:
            tmp.unlink(missing_ok=True)         # no stray .tmp next to a path that failed
            raise
    comm.barrier()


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
    """A copy of nested dicts/lists/numbers with every non-finite float replaced by None."""
    if isinstance(value, dict):
        return {k: finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite(v) for v in value]
    if isinstance(value, np.ndarray):
        return finite(value.tolist())
    if isinstance(value, (float, np.floating)):
        return float(value) if np.isfinite(value) else None
    return value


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
        if comm.rank == 0:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text("")

    def append(self, record: dict) -> None:
        if self.comm.rank == 0:
            with open(self.path, "a") as f:
                f.write(json.dumps(finite(record), default=_json_default,
                                   allow_nan=False) + "\n")     # strict, as summary.json

    def due(self) -> bool:
        """Whether the summary should be rewritten now (the same answer on every rank)."""
        now = time.perf_counter()
        due = self.comm.bcast(now - self.last >= self.interval, root=0)
        if due:
            self.last = now
        return due


def read_snapshot(out_dir: Path, field: str, load_factor: float | None,
                  comm: MPI.Comm = MPI.COMM_WORLD) -> tuple[np.ndarray, np.ndarray] | None:
    """Read a written step of a run back from its FieldOutput files (displacement.xdmf and
    fields.xdmf in `out_dir`, one h5 file per step: step_files; vertex displacements, i.e. the
    XDMF case): the deformed cells' corners (cells, corners, 3) [mm] and the cell values of
    `field` at the written step nearest to `load_factor`; for None the undeformed mesh with the
    field's first written values. On rank 0; None on the others (one read is enough)."""
    if comm.rank != 0:
        return None
    displacements = read_steps(out_dir / "displacement.xdmf")
    fields = {s["time"]: s for s in read_steps(out_dir / "fields.xdmf")}
    step = displacements[0] if load_factor is None else min(
        displacements, key=lambda s: abs(s["time"] - load_factor))
    X, cells = step["geometry"], step["topology"]
    x = X if load_factor is None else X + step["fields"]["displacement"][:, :X.shape[1]]
    values = fields[step["time"]]["fields"][field][:, 0]
    return x[cells], values


def _json_default(value):
    if isinstance(value, np.integer):
        return value.item()
    raise TypeError(f"not JSON serialisable: {type(value)}")


# -- plots (rank 0) ----------------------------------------------------------------------------

def pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def convergence_figure(steps: list[dict], title: str):
    """log ε_u and log ε_d against the iteration (as fig. C.3), one panel each, one line per
    converged step coloured by the step number (a colour bar instead of a legend: readable
    from 1 to 1000 steps); integer iteration ticks. Non-finite values (null in JSON) are
    left out."""
    plt = pyplot()
    from matplotlib.ticker import MaxNLocator

    converged = [s for s in steps if s["converged"]]
    fig, axes = plt.subplots(1, 2, figsize=(9.0, 4.2), sharey=True)
    numbers = [s["step"] for s in converged]
    first, last = (min(numbers), max(numbers)) if numbers else (1, 1)
    cmap = plt.get_cmap("viridis")
    norm = plt.Normalize(first - 0.5, last + 0.5)
    few = len(converged) <= 12
    from matplotlib.collections import LineCollection

    for ax, key, label in ((axes[0], "eps_u", r"$\epsilon_u$"),
                           (axes[1], "eps_d", r"$\epsilon_d$")):
        lines, colours = [], []
        for step in converged:
            points = [(r["iteration"], max(r[key], 1e-17)) for r in step["iterations"]
                      if r["iteration"] > 0 and r.get(key) is not None
                      and np.isfinite(r[key])]
            if points:
                lines.append(np.array(points))
                colours.append(cmap(norm(step["step"])))
        ax.set_yscale("log")
        if few:                                  # lines with markers, one artist a step
            for line, colour in zip(lines, colours, strict=True):
                ax.plot(line[:, 0], line[:, 1], "o-", color=colour, linewidth=1.4,
                        markersize=4)
        elif lines:                              # many steps: one collection, fast to draw
            ax.add_collection(LineCollection(lines, colors=colours, linewidths=0.8),
                              autolim=False)
            every = np.concatenate(lines)
            ax.set_xlim(every[:, 0].min() - 0.3, every[:, 0].max() + 0.3)
            ax.set_ylim(every[:, 1].min() / 3.0, every[:, 1].max() * 3.0)
        ax.set_xlabel("Newton iteration")
        ax.set_title(label)
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("error norm")
    if len(converged) > 1:
        bar = fig.colorbar(plt.cm.ScalarMappable(norm=norm, cmap=cmap), ax=list(axes),
                           label="step", pad=0.02)
        bar.locator = MaxNLocator(integer=True)
        bar.update_ticks()
    elif converged:
        axes[1].text(0.98, 0.98, f"step {converged[0]['step']}", transform=axes[1].transAxes,
                     ha="right", va="top")
    fig.suptitle(title, fontsize=10)
    return fig


def plot_convergence(steps: list[dict], path: Path, title: str) -> None:
    """The convergence figure (convergence_figure) as a PNG."""
    plt = pyplot()
    fig = convergence_figure(steps, title)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_probes(steps: list[dict], path: Path, title: str) -> None:
    """Every probe against the load factor (force–displacement and the like)."""
    plt = pyplot()
    converged = [s for s in steps if s["converged"]]
    names = list(converged[0]["probes"]) if converged else []
    if not names:
        return
    cols = min(3, len(names))
    rows = -(-len(names) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.2 * rows), squeeze=False)
    lam = [0.0] + [s["load_factor"] for s in converged]
    for ax, name in zip(axes.ravel(), names, strict=False):
        start = converged[0].get("initial_probes", {}).get(name, 0.0)
        ax.plot(lam, [start] + [s["probes"][name] for s in converged], "o-")
        ax.set_xlabel("load factor")
        ax.set_title(name, fontsize=9)
        ax.grid(True, alpha=0.3)
    for ax in axes.ravel()[len(names):]:
        ax.axis("off")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def deformed_cell_corners(problem) -> np.ndarray:
    """Deformed vertex coordinates (owned cells, corners, 3) of the owned cells, in dolfinx's
    local vertex order (a polygon for triangles; quadrilaterals go 0, 1, 3, 2 around)."""
    msh = problem.mesh
    x = msh.geometry.x
    cells = _compat.geometry_dofmap(msh)[: problem.num_owned_cells]
    V1 = _compat.vector_space(msh, "Lagrange", 1, problem.V.num_sub_spaces)
    u1 = fem.Function(V1)
    u1.interpolate(problem.u)
    # geometry and P1 dofmaps number nodes differently but list a cell's vertices in the same
    # local order, so each cell's deformed corners are x[geometry dofs] + u1[P1 dofs]
    ncorner = {"triangle": 3, "quadrilateral": 4}.get(problem.mesh_data.cell_type, 3)
    bs = V1.dofmap.index_map_bs
    disp = u1.x.array.reshape(-1, bs)
    p1 = _compat.dofmap_array(V1)[: problem.num_owned_cells, :ncorner]
    moved = x[cells[:, :ncorner]].copy()
    moved[:, :, :bs] += disp[p1]
    return moved


def gather_deformed_cells(problem, values: np.ndarray) -> tuple | None:
    """Deformed polygons (projected on xy) of the owned cells and their values, on rank 0."""
    msh = problem.mesh
    polys = deformed_cell_corners(problem)[:, :, :2]
    if polys.shape[1] == 4:
        polys = polys[:, [0, 1, 3, 2]]           # dolfinx quad vertex order → polygon order
    parts = msh.comm.gather((polys, values), root=0)
    if msh.comm.rank != 0:
        return None
    return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])


def plot_field_map(problem, values: np.ndarray, name: str, path: Path, title: str) -> None:
    gathered = gather_deformed_cells(problem, values)
    if gathered is None:
        return
    plt = pyplot()
    fig = field_map_figure(*gathered, name, title)
    fig.savefig(path, dpi=120, bbox_inches="tight", pad_inches=0.05)
    plt.close(fig)


def field_map_figure(polys: np.ndarray, vals: np.ndarray, name: str, title: str):
    """Cell values on the deformed polygons, the axes fitted to the blank (equal scales, the
    figure shaped like the blank, so no empty margin around it)."""
    plt = pyplot()
    from matplotlib.collections import PolyCollection

    low, high = polys.reshape(-1, 2).min(axis=0), polys.reshape(-1, 2).max(axis=0)
    extent = np.maximum(high - low, 1e-12 * max(1.0, float(np.abs(high).max())))
    pad = 0.01 * extent.max()
    aspect = (extent[1] + 2 * pad) / (extent[0] + 2 * pad)
    height = float(np.clip(5.5 * aspect, 2.5, 8.0))          # inches, about 5.5 x 5.5
    width = float(np.clip(height / aspect, 2.5, 9.0)) + 1.2  # + the colour bar
    fig, ax = plt.subplots(figsize=(width, height))
    coll = PolyCollection(polys, array=vals, cmap="viridis", edgecolors="k", linewidths=0.2)
    ax.add_collection(coll)
    ax.set_xlim(low[0] - pad, high[0] + pad)
    ax.set_ylim(low[1] - pad, high[1] + pad)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    fig.colorbar(coll, ax=ax, label=name, fraction=0.05, pad=0.03)
    ax.set_title(title, fontsize=10)
    return fig


def mirrored(polys: np.ndarray, values: np.ndarray, planes: tuple[str, ...]):
    """A quarter (half) model's cells reflected in its symmetry planes x = 0 and/or y = 0."""
    for axis in planes:
        k = "xy".index(axis)
        reflected = polys.copy()
        reflected[..., k] *= -1.0
        polys = np.concatenate([polys, reflected])
        values = np.concatenate([values, values])
    return polys, values


def plot_top_views(panels: list[tuple[str, tuple]], label: str, path: Path, title: str,
                   symmetry: tuple[str, ...] = (), circles: tuple[float, ...] = (),
                   limits: tuple[float, float] | None = None) -> None:
    """Top views of formed parts side by side (fig. 3.9), one shared colour scale: each panel
    (label, (polygons projected on xy, cell values)) as gathered by gather_deformed_cells,
    reflected in its symmetry planes; `circles` are drawn as tool outlines (radii [mm])."""
    from matplotlib.collections import PolyCollection

    plt = pyplot()
    shown = [(name, mirrored(*data, symmetry)) for name, data in panels if data is not None]
    if not shown:
        return
    values = np.concatenate([v for _, (_, v) in shown])
    vmin, vmax = limits if limits is not None else (float(values.min()), float(values.max()))
    cols = min(4, len(shown))
    rows = -(-len(shown) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.3 * cols + 0.8, 3.3 * rows),
                             squeeze=False, constrained_layout=True)
    for ax, (name, (polys, vals)) in zip(axes.ravel(), shown, strict=False):
        coll = PolyCollection(polys, array=vals, cmap="viridis", edgecolors="k",
                              linewidths=0.15, clim=(vmin, vmax))
        ax.add_collection(coll)
        for radius in circles:
            t = np.linspace(0.0, 2.0 * np.pi, 200)
            ax.plot(radius * np.cos(t), radius * np.sin(t), "w--", lw=0.7)
        ax.autoscale_view()
        ax.set_aspect("equal")
        ax.set_title(name, fontsize=9)
        ax.tick_params(labelsize=7)
    for ax in axes.ravel()[len(shown):]:
        ax.axis("off")
    fig.colorbar(coll, ax=axes, label=label, shrink=0.8)
    fig.suptitle(title, fontsize=10)
    fig.savefig(path, dpi=130)
    plt.close(fig)
