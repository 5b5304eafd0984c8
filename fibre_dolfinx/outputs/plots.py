"""PNG plots a forming engineer reads: Newton's convergence (as fig. C.3), probes against the
load path, field maps on the deformed blank seen from above, top views of several runs.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path

import numpy as np
from dolfinx import fem

from ..core import _compat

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


_PLY = re.compile(r"_ply(\d+)")


def probe_panels(names: list[str]) -> dict[str, list[tuple[str, str]]]:
    """The probes grouped into panels by what they measure: the same name but for its ply
    (``contour_ply3_radius_mm`` → panel ``contour_radius_mm``, line ``ply 3``), one line per
    ply in one panel; a probe of no ply has a panel of its own."""
    panels: dict[str, list[tuple[str, str]]] = {}
    for name in names:
        ply = _PLY.search(name)
        key = _PLY.sub("", name) if ply else name
        panels.setdefault(key, []).append((name, f"ply {ply.group(1)}" if ply else ""))
    return panels


def plot_probes(steps: list[dict], path: Path, title: str,
                axis: tuple[str, Callable[[float], float]] | None = None,
                units: dict[str, str] | None = None) -> None:
    """Every probe against `axis` = (label with unit, load factor → value), e.g. the
    controlling tool's stroke [mm] or the time [s]; default the load factor [-]. `units`:
    each probe's unit, in its axis label. The plies' probes of one kind share a panel
    (probe_panels): a laminate's 45 probes are 15 panels a reader compares at a glance."""
    plt = pyplot()
    converged = [s for s in steps if s["converged"]]
    names = list(converged[0]["probes"]) if converged else []
    if not names:
        return
    label, of = axis if axis is not None else ("load factor [-]", float)
    units = units or {}
    panels = probe_panels(names)
    cols = min(3, len(panels))
    rows = -(-len(panels) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.2 * rows), squeeze=False)
    x = [of(lam) for lam in [0.0] + [s["load_factor"] for s in converged]]
    for ax, (key, lines) in zip(axes.ravel(), panels.items(), strict=False):
        for name, line in lines:
            start = converged[0].get("initial_probes", {}).get(name, 0.0)
            ax.plot(x, [start] + [s["probes"][name] for s in converged], "o-", markersize=3,
                    label=line or None)
        unit = units.get(lines[0][0])
        ax.set_xlabel(label)
        ax.set_ylabel(f"{key} [{unit}]" if unit else key, fontsize=8)
        ax.set_title(key, fontsize=9)
        ax.grid(True, alpha=0.3)
        if len(lines) > 1:
            ax.legend(fontsize=7)
    for ax in axes.ravel()[len(panels):]:
        ax.axis("off")
    width, height = fig.get_size_inches()
    fig.suptitle(title, fontsize=10, y=1.0 - 0.2 / height, va="top")
    # fixed margins in inches, not tight_layout: it draws the figure once more to measure it
    # (half the time this figure took, measured)
    fig.subplots_adjust(left=1.0 / width, right=1.0 - 0.2 / width, bottom=0.5 / height,
                        top=1.0 - 0.75 / height, wspace=0.45, hspace=0.55)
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
