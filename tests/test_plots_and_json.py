"""Issue 10, readable outputs: the convergence plot for 1 to 1000 steps (a colour bar over the
steps, no legend, integer iteration ticks), the field map without an empty margin, strict JSON
(non-finite numbers as null) written atomically."""

from __future__ import annotations

import io
import json
import math

import numpy as np
import pytest
from mpi4py import MPI
from util import COMM

from fibre_dolfinx.outputs.plots import convergence_figure, field_map_figure, pyplot
from fibre_dolfinx.outputs.records import write_json


def synthetic_steps(count: int) -> list[dict]:
    """Converged steps with quadratically converging ε_u, ε_d (3 to 7 iterations), every
    third step preceded by a failed attempt (not plotted); ε_u of iteration 0 is infinite as
    in the solver's records, and a null stands for a value read back from JSON."""
    steps = []
    for k in range(1, count + 1):
        if k % 3 == 0:
            steps.append({"step": k, "converged": False, "iterations": []})
        n = 3 + k % 5
        its = [{"iteration": 0, "eps_u": math.inf, "eps_d": None}]
        its += [{"iteration": i, "eps_u": 10.0 ** (-2 ** i), "eps_d": 10.0 ** (1 - 2 ** i)}
                for i in range(1, n + 1)]
        steps.append({"step": k, "converged": True, "iterations": its})
    return steps


@pytest.mark.parametrize("count", [1, 8, 1000])
def test_convergence_plot_is_readable_for_any_step_count(count):
    plt = pyplot()
    fig = convergence_figure(synthetic_steps(count), "title")
    fig.canvas.draw()
    panels, bars = fig.axes[:2], fig.axes[2:]
    for ax in panels:                                        # one line per converged step
        segments = [len(c.get_segments()) for c in ax.collections]
        assert len(ax.get_lines()) + sum(segments) == count
        assert ax.get_legend() is None                       # a legend would hide the data
        low, high = ax.get_xlim()
        ticks = [t for t in ax.get_xticks() if low <= t <= high]
        assert ticks and all(float(t).is_integer() for t in ticks)   # iterations are whole
    if count == 1:
        assert bars == [] and panels[1].texts[0].get_text() == "step 1"
    else:
        (bar,) = bars                                        # the steps as a colour scale
        assert bar.get_ylabel() == "step"
        assert bar.get_ylim() == (0.5, count + 0.5)
        shown = [t for t in bar.get_yticks() if 0.5 <= t <= count + 0.5]
        assert shown and all(float(t).is_integer() for t in shown)
        colours = ([line.get_color() for line in panels[0].get_lines()]
                   or [tuple(c) for c in panels[0].collections[0].get_colors()])
        assert colours[0] != colours[-1]                     # steps are told apart
    plt.close(fig)


@pytest.mark.parametrize("width, height", [(70.0, 210.0), (210.0, 70.0)])
def test_field_map_has_no_empty_margin(width, height):
    """Rendered as saved (tight box), the drawing reaches the image's edges: the non-white
    pixels span both sides but for the padding of 0.05 inch at 120 dpi (6 px each side, 1 px
    of anti-aliasing), and the axes show the blank with a 1 % pad only."""
    plt = pyplot()
    nx, ny = 3, 9 if height > width else 3
    xs, ys = np.linspace(0, width, nx + 1), np.linspace(0, height, ny + 1)
    polys = np.array([[[xs[i], ys[j]], [xs[i + 1], ys[j]], [xs[i + 1], ys[j + 1]],
                       [xs[i], ys[j + 1]]] for i in range(nx) for j in range(ny)])
    fig = field_map_figure(polys, np.arange(len(polys), dtype=float), "shear angle", "t")
    ax = fig.axes[0]
    pad = 0.01 * max(width, height)
    assert np.allclose(ax.get_xlim(), (-pad, width + pad)) and np.allclose(
        ax.get_ylim(), (-pad, height + pad))
    buffer = io.BytesIO()
    fig.savefig(buffer, dpi=120, bbox_inches="tight", pad_inches=0.05)
    plt.close(fig)
    buffer.seek(0)
    image = plt.imread(buffer)[..., :3]
    ink = np.argwhere(image.min(axis=2) < 0.99)
    rows, cols = np.ptp(ink[:, 0]) + 1, np.ptp(ink[:, 1]) + 1
    assert rows >= image.shape[0] - 14 and cols >= image.shape[1] - 14
    # and the drawing is shaped like the blank: the axes box has its aspect (equal scales)
    fig = field_map_figure(polys, np.arange(len(polys), dtype=float), "shear angle", "t")
    fig.canvas.draw()
    box = fig.axes[0].get_window_extent()
    assert abs(box.height / box.width - (height + 2 * pad) / (width + 2 * pad)) < 0.01 * (
        height / width)
    plt.close(fig)


def test_json_is_strict_and_atomic(shared_tmp):
    """Infinity and NaN become null (JSON has neither); numpy numbers are plain numbers; a
    path that cannot be replaced (a directory) raises and leaves no temporary file."""
    folder = shared_tmp / f"rank{COMM.rank}"             # each rank on its own (COMM_SELF)
    folder.mkdir()
    data = {"eps_u": math.inf, "nan": math.nan, "np": np.float64(2.5), "int": np.int64(3),
            "list": [1.0, -math.inf, np.array([1.0, np.nan])], "nested": {"x": np.inf}}
    write_json(folder / "s.json", data, MPI.COMM_SELF)

    def reject(name):
        raise ValueError(name)
    back = json.loads((folder / "s.json").read_text(), parse_constant=reject)
    assert back == {"eps_u": None, "nan": None, "np": 2.5, "int": 3,
                    "list": [1.0, None, [1.0, None]], "nested": {"x": None}}
    (folder / "taken").mkdir()
    with pytest.raises(OSError):
        write_json(folder / "taken", data, MPI.COMM_SELF)
    assert sorted(p.name for p in folder.iterdir()) == ["s.json", "taken"]


def test_probes_are_plotted_against_the_stroke_or_the_time_with_units(shared_tmp):
    """probes.png's abscissa: the stroke of the tool moved by a curve, here [[0, 0], [1, 0.3]]
    mm over [0, 1] s, so λ = 0.5 is 0.15 mm (the curve's closed form); without a moving
    tool, with inertia, the time λ·duration [s]; else the load factor. Each probe kind knows
    its unit (a reaction in N, a displacement in mm, a shear-angle field in deg)."""
    from types import SimpleNamespace

    from test_restart import _contact_scene, _scene

    from fibre_dolfinx.outputs.plots import plot_probes
    from fibre_dolfinx.outputs.probes import probe_unit
    from fibre_dolfinx.parts.tools import Tool
    from fibre_dolfinx.reporting import probe_axis

    scene = _scene(_contact_scene())
    problem = SimpleNamespace(contacts=SimpleNamespace(
        tools=[Tool(f"tool[{i}]", t) for i, t in enumerate(scene["tool"])]))
    label, of = probe_axis(scene, problem)
    assert label == "stroke of plate [mm]" and abs(of(0.5) - 0.15) < 1e-15
    still = SimpleNamespace(contacts=SimpleNamespace(tools=[]))
    assert probe_axis(scene, still)[0] == "load factor [-]"
    timed = {**scene, "dynamics": {"density": 1.0},
             "steps": {**scene["steps"], "duration": 2.0}}
    label, of = probe_axis(timed, still)
    assert label == "time [s]" and of(0.25) == 0.5
    assert probe_unit({"type": "reaction"}) == "N"
    assert probe_unit({"type": "displacement"}) == "mm"
    assert probe_unit({"type": "field_max", "field": "shear_angle_ply2"}) == "deg"
    assert probe_unit({"type": "field_min", "field": "fibre_strain_1"}) == "-"
    steps = [{"converged": True, "load_factor": lam, "probes": {"press": 10.0 * lam}}
             for lam in (0.5, 1.0)]
    path = shared_tmp / f"probes{COMM.rank}.png"
    plot_probes(steps, path, "t", (label, of), {"press": "N"})
    assert path.stat().st_size > 1000
