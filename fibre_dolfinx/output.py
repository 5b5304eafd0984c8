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
        if _compat.xdmf_writes_all_dofs(V):
            path = out_dir / "displacement.xdmf"
            self.displacement = _compat.xdmf_file(self.comm, str(path))
            self.displacement.write_mesh(msh)
        else:
            path = out_dir / "displacement.pvd"
            self.displacement = _compat.vtk_file(self.comm, str(path))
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
        self.cell_file = _compat.xdmf_file(self.comm, str(path))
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
    """Rank 0 writes atomically (tmp file + rename): a reader never sees half a file."""
    if comm.rank == 0:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(path.suffix + ".tmp")
        with open(tmp, "w") as f:
            json.dump(data, f, indent=1, default=_json_default)
        os.replace(tmp, path)
    comm.barrier()


class StepJournal:
    """``steps.jsonl``: every step record appended as one JSON line and flushed as it ends
    (rank 0), so that no step is lost whatever stops the run, at a cost proportional to the
    step, while the whole summary (which grows with the run: rewriting it after every step is
    quadratic in the number of steps) is rewritten at most every `interval` seconds."""

    def __init__(self, path: Path, comm: MPI.Comm, interval: float = 5.0):
        self.path, self.comm, self.interval = path, comm, interval
        self.last = -float("inf")
        if comm.rank == 0:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text("")

    def append(self, record: dict) -> None:
        if self.comm.rank == 0:
            with open(self.path, "a") as f:
                f.write(json.dumps(record, default=_json_default) + "\n")

    def due(self) -> bool:
        """Whether the summary should be rewritten now (the same answer on every rank)."""
        now = time.perf_counter()
        due = self.comm.bcast(now - self.last >= self.interval, root=0)
        if due:
            self.last = now
        return due


def read_snapshot(out_dir: Path, field: str, load_factor: float | None,
                  comm: MPI.Comm = MPI.COMM_WORLD) -> tuple[np.ndarray, np.ndarray] | None:
    """Read a written step of a run back from its FieldOutput files (displacement.h5 and
    fields.h5 in `out_dir`; vertex displacements, i.e. the XDMF case): the deformed cells'
    corners (cells, corners, 3) [mm] and the cell values of `field` at the written step nearest
    to `load_factor`; for None the undeformed mesh with the field's first written values. On
    rank 0; None on the others (the files are whole, one read is enough)."""
    if comm.rank != 0:
        return None
    import h5py

    with h5py.File(out_dir / "displacement.h5", "r") as d, \
            h5py.File(out_dir / "fields.h5", "r") as f:
        X, cells = d["Mesh/mesh/geometry"][:], d["Mesh/mesh/topology"][:]
        # 0.5.2 names a step by its time with "_" for the decimal point ("0_5")
        keys = sorted(d["Function/displacement"], key=lambda k: float(k.replace("_", ".")))
        key = keys[0] if load_factor is None else min(
            keys, key=lambda k: abs(float(k.replace("_", ".")) - load_factor))
        x = X if load_factor is None else X + d[f"Function/displacement/{key}"][:]
        values = f[f"Function/{field}/{key}"][:, 0]
    return x[cells], values


def _json_default(value):
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {type(value)}")


# -- plots (rank 0) ----------------------------------------------------------------------------

def pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_convergence(steps: list[dict], path: Path, title: str) -> None:
    """log ε_u and log ε_d against the iteration, one line per step (as fig. C.3)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    converged = [s for s in steps if s["converged"]]
    many = len(converged) > 8
    for k, step in enumerate(converged):
        its = [r for r in step["iterations"] if r["iteration"] > 0]
        n = [r["iteration"] for r in its]
        eu = [max(r["eps_u"], 1e-17) for r in its]
        ed = [max(r["eps_d"], 1e-17) for r in its]
        label = None if many and k else f"step {step['step']}"
        ax.semilogy(n, eu, "o-", color="C0", alpha=0.4 if many else 1.0,
                    label=(r"$\epsilon_u$ " + label) if label else None)
        ax.semilogy(n, ed, "s--", color="C1", alpha=0.4 if many else 1.0,
                    label=(r"$\epsilon_d$ " + label) if label else None)
    ax.set_xlabel("iteration")
    ax.set_ylabel("error norm")
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    if converged:
        ax.legend(fontsize=8)
    fig.tight_layout()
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
    polys, vals = gathered
    plt = pyplot()
    from matplotlib.collections import PolyCollection

    fig, ax = plt.subplots(figsize=(5.5, 6.0))
    coll = PolyCollection(polys, array=vals, cmap="viridis", edgecolors="k", linewidths=0.2)
    ax.add_collection(coll)
    ax.autoscale_view()
    ax.set_aspect("equal")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    fig.colorbar(coll, ax=ax, label=name)
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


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
