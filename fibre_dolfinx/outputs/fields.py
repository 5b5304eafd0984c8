"""Field outputs for ParaView (``[output]``) and reading a written step back.

Fields keep their data for every element technology: a displacement whose dofs are all at vertices
goes to XDMF (HDF5, parallel-safe); a higher-order one to VTK (.pvd, Lagrange cells), because
0.5.2's XDMF silently keeps only vertex values (docs/dolfinx-0.5.2.md). Fibre and thickness fields
are cell values at the cell midpoint (DG0) in ``fields.xdmf``: for one-point rules (LTR, SRI fibres)
and constant assumed strains (CMF) this is exactly what the element uses. Fields of state held at
quadrature points (plasticity) exist only there: they are averaged over their fraction's rule (the
same as the midpoint value for one-point rules).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import ufl
from dolfinx import fem
from mpi4py import MPI

from ..core import _compat
from ..core.spec import Key, Spec, boolean, integer, positive
from ..laminate.spec import PLY_SUFFIX
from ..spaces.elements import quadrature_points, reference_midpoint
from .step_files import StepSeries, read_steps, step_times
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
    "iteration_probes": Key(boolean, True, "evaluate the probes at every Newton iterate too, "
                            "into the step's iteration records (the thesis' tables C.1, D.2, "
                            "E.1 follow a probe by iterate); false: at converged steps only "
                            "(a probe costs an assembly or an expression's evaluation: the "
                            "drape's 12 probes were a tenth of its run)"),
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
        # one expression per ply and rule (a laminate's fields end in _ply<k>): plies built alike
        # give equal expressions up to their coefficients, one signature, so one compiled
        # module serves them all; the groups are compiled side by side over the ranks. Measured
        # cold on 2 ranks (the default dome, 4 plies, 92 components): one expression of every
        # field 3.75 s, one a field 1.39 s (64 expressions), one a ply and rule 0.95 s (4)
        groups: dict = {}                        # (ply, rule) → (functions, parts)
        for name, (expr, degree) in fields.items():
            # a vector goes out as one cell field per component, name_x, name_y (, name_z):
            # dolfinx 0.5.2's XDMF writes a blocked DG0 field at the vertices, losing the cells
            components = {name: expr} if expr.ufl_shape == () else {
                f"{name}_{axis}": expr[i] for i, axis in enumerate("xyz"[:dim])}
            ply = PLY_SUFFIX.search(name)
            key = (ply and ply.group(1), state_rule(expr, degree))
            functions, parts = groups.setdefault(key, ([], []))
            for component, part in components.items():
                function = fem.Function(self.scalar_space, name=component)
                self.functions.append(function)
                functions.append(function)
                parts.append(part)
        pieces = [(functions, ufl.as_vector(parts), cell_value_points(problem, rule))
                  for (_, rule), (functions, parts) in groups.items()]
        _compat.compile_ahead(self.comm, [(expr, points) for _, expr, points in pieces],
                              jit_options)
        self.groups = []          # (functions, compiled expression, points, values per point)
        for functions, expr, points in pieces:
            self.groups.append((functions, _compat.expression(expr, points, jit_options),
                                len(points), len(functions)))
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

    def resume(self, t_last: float) -> None:
        """A restart: every series continues after the checkpoint's step (later step files
        are dropped from the indexes)."""
        self.displacement.resume(t_last)
        if self.tools is not None:
            self.tools.resume(t_last)
        if self.functions:
            self.cell_file.resume(t_last)

    def close(self) -> None:
        self.displacement.close()
        if self.tools is not None:
            self.tools.close()
        if self.functions:
            self.cell_file.close()


def compiled_cell_field(problem, name: str):
    """cells (local indices) → the field's cell values, as the field outputs write them (at
    the midpoint, or the mean over the rule of state known at quadrature points); compiled at
    the first call, so that a probe built before any JIT compiles only when it evaluates.
    The compilation is collective (dolfinx's JIT agrees on its status over the mesh's
    communicator): call it on every rank, with no cells where a rank has none."""
    compiled = []

    def values(cells: np.ndarray) -> np.ndarray:
        if not compiled:
            expr, degree = problem.fields()[name]
            points = cell_value_points(problem, state_rule(expr, degree))
            compiled.append((_compat.expression(expr, points, problem.jit_options),
                             len(points)))
        expression, npoints = compiled[0]
        if not len(cells):
            return np.zeros(0)
        return expression.eval(cells).reshape(len(cells), npoints).mean(axis=1)
    return values


def state_rule(expr, degree: int) -> int | None:
    """The quadrature degree where a field is known (it holds quadrature-point state), or None
    where it can be evaluated anywhere (then at the cell midpoint)."""
    return degree if has_quadrature_state(expr) else None


def cell_value_points(problem, rule: int | None) -> np.ndarray:
    """Where a cell value is taken: the midpoint, or (state) the points of its rule, averaged."""
    cell = problem.mesh_data.cell_type
    return reference_midpoint(cell) if rule is None else quadrature_points(cell, rule)


def has_quadrature_state(expr) -> bool:
    """Whether an expression holds a function of a quadrature space (known at its points only)."""
    return any(c.ufl_element().family() == "Quadrature"
               for c in ufl.algorithms.extract_coefficients(expr))


def read_snapshot(out_dir: Path, field: str, load_factor: float | None,
                  comm: MPI.Comm = MPI.COMM_WORLD) -> tuple[np.ndarray, np.ndarray] | None:
    """Read a written step of a run back from its FieldOutput files (displacement.xdmf and
    fields.xdmf in `out_dir`, one h5 file per step: step_files; vertex displacements, i.e. the
    XDMF case): the deformed cells' corners (cells, corners, 3) [mm] and the cell values of
    `field` at the written step nearest to `load_factor`; for None the undeformed mesh with the
    field's first written values. On rank 0; None on the others (one read is enough)."""
    if comm.rank != 0:
        return None
    times = step_times(out_dir / "displacement.xdmf")
    time = times[0] if load_factor is None else min(times, key=lambda t: abs(t - load_factor))
    step, = read_steps(out_dir / "displacement.xdmf", [time])
    X, cells = step["geometry"], step["topology"]
    x = X if load_factor is None else X + step["fields"]["displacement"][:, :X.shape[1]]
    values = read_steps(out_dir / "fields.xdmf", [time])[0]["fields"][field][:, 0]
    return x[cells], values
