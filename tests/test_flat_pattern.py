"""The flat pattern (geometry/kinematic_drape.py flat_pattern, outputs/flat_pattern.py,
`fibre-dolfinx pattern`): the blank outline that forms a part trimmed by a plane.

Closed form: a hemisphere trimmed at a polar angle θt, draped by the pin-jointed net from its
pole with the yarns along x and y. The generators are great circles, their nodes chords a
apart: node k at the polar angle k·2 asin(a/2R); the trim plane z = R cos θt crosses the
chord from node k to k + 1 at t = (cos φk − cos θt)/(cos φk − cos φk+1), so the pattern
meets the flat yarn line at a (k + t) from the centre, exactly (the yarns are inextensible
and the cut is linear along them), and R θt in the limit a → 0 (the chord's error, O(a²)).
The net of the sphere has the square's symmetries: the pattern too. The FE's inverse map is
checked on the trellis frame's homogeneous shear (exact), and the files (CSV, DXF) against
each other."""

from __future__ import annotations

import copy
import csv
import math
from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI
from util import COMM, ROLLER_SCENE, demo_raw, run_raw

from fibre_dolfinx.cli import main
from fibre_dolfinx.core.errors import SceneError
from fibre_dolfinx.geometry.kinematic_drape import drape, flat_pattern
from fibre_dolfinx.geometry.primitives import Sphere
from fibre_dolfinx.outputs.flat_pattern import parse_plane
from fibre_dolfinx.parts.supports import PictureFrame

R, THETA = 50.0, math.radians(40.0)


def generator_crossing(a: float, radius: float, theta: float) -> float:
    """a (k + t): where the trim plane at polar angle θ crosses a generator (module doc)."""
    step = 2.0 * math.asin(a / (2.0 * radius))
    k = int(theta // step)
    c0, c1 = math.cos(k * step), math.cos((k + 1) * step)
    return a * (k + (c0 - math.cos(theta)) / (c0 - c1))


def crossing_of(flat: np.ndarray, direction: np.ndarray, centre: np.ndarray) -> float:
    """The distance from `centre` at which the closed polyline `flat` crosses the ray
    centre + r·direction (flat coordinates)."""
    normal = np.array([-direction[1], direction[0]])
    d = (flat - centre) @ normal
    for i in range(len(flat) - 1):
        if d[i] == 0.0 or d[i] * d[i + 1] < 0.0:
            t = d[i] / (d[i] - d[i + 1])
            p = flat[i] + t * (flat[i + 1] - flat[i])
            if (p - centre) @ direction > 0.0:
                return float((p - centre) @ direction)
    raise AssertionError("no crossing")


def sphere_pattern(a: float) -> np.ndarray:
    net = drape(Sphere([0.0, 0.0, 0.0], R), [0.0, 0.0, R], (0.0, 90.0), a,
                math.ceil(1.2 * R * THETA / a), locking_angle=80.0)
    pieces = flat_pattern(net, [0.0, 0.0, R * math.cos(THETA)], [0.0, 0.0, 1.0])
    assert len(pieces) == 1 and pieces[0][2]                       # one closed loop
    formed, flat, _ = pieces[0]
    assert np.allclose(formed[:, 2], R * math.cos(THETA), atol=1e-9)   # on the trim line
    return flat


def test_the_hemisphere_trimmed_at_a_polar_angle_against_the_nets_closed_form():
    """Where the outline meets the four yarns through the pole: a (k + t) to 1e-9 of a (the
    net's Newton tolerance is 1e-12 a); the outline symmetric (x ↔ y, and a half turn) to
    1e-9 mm; towards R θt as a² (below the chords' and the sagitta's bound, and shrinking).
    """
    gaps = []
    for a in (2.5, 1.25):
        flat = sphere_pattern(a)
        exact = generator_crossing(a, R, THETA)
        for direction in ([1, 0], [0, 1], [-1, 0], [0, -1]):
            r = crossing_of(flat, np.array(direction, dtype=float), np.zeros(2))
            assert abs(r - exact) < 1e-9 * a, (direction, r, exact)
        # towards R θt: each chord is shorter than its arc by a³/(24 R²), θt R/a of them, and
        # the last one's linear cut is off by less than its sagitta a²/(8R)
        gap = R * THETA - exact
        assert 0.0 < gap < (THETA / 24.0 + 1.0 / 8.0) * a * a / R, (a, gap)
        gaps.append(gap)
        # symmetric: every vertex mirrored about x = y, or turned by 180°, lies on the outline
        # (the cells' triangles share those symmetries; a mirror about x = 0 would swap
        # their diagonals: a chord-size difference, 5e-3 mm here)
        for mirror in (flat[:, ::-1], -flat):
            assert _distances(mirror, flat).max() < 1e-9
    assert gaps[1] < gaps[0]


def _distances(points: np.ndarray, polyline: np.ndarray) -> np.ndarray:
    """Each point's distance from the polyline (its segments)."""
    a, b = polyline[:-1], polyline[1:]
    d = b - a
    t = np.clip(np.einsum("pij,ij->pi", points[:, None] - a, d) / np.einsum("ij,ij->i", d, d),
                0.0, 1.0)
    foot = a + t[..., None] * d
    return np.linalg.norm(points[:, None] - foot, axis=2).min(axis=1)


def read_csv(path: Path) -> np.ndarray:
    with open(path) as f:
        return np.array([[float(r["x_flat_mm"]), float(r["y_flat_mm"]), float(r["x_formed_mm"]),
                          float(r["y_formed_mm"]), float(r["z_formed_mm"])]
                         for r in csv.DictReader(f)])


def read_dxf(path: Path) -> list[tuple[np.ndarray, bool]]:
    import ezdxf

    doc = ezdxf.readfile(path)
    assert doc.header["$INSUNITS"] == 4                          # mm
    return [(np.array(e.get_points("xy")), bool(e.closed))
            for e in doc.modelspace().query("LWPOLYLINE")]


def test_the_fe_pattern_of_a_sheared_part_and_its_files(tmp_path_factory, capsys):
    """The trellis frame sheared to 60° (x = F·X), trimmed by the plane x = x0: the FE's
    inverse map puts the outline on the reference line c X + s Y = x0 (1e-10 mm), from Y = 0
    to 100; the DXF's polyline is the CSV's points (1e-12 mm); the run has no net, so only
    the FE's pattern is written. A plane that cuts nothing is one line, exit 2."""
    raw = demo_raw("trellis_frame_cross.toml")
    raw["mesh"]["params"].update(nx=4, ny=4)
    raw["steps"]["count"] = 3
    out = tmp_path_factory.mktemp("pattern") if COMM.rank == 0 else None
    out = Path(COMM.bcast(str(out) if out else None, root=0))
    run_raw(raw, out / "run", ["output.plots=false"])
    frame = PictureFrame({"hinge": [0.0, 0.0], **raw["bc"][0]["picture_frame"]})
    F = frame.deformation_gradient(frame.shear_angle(frame.d_final))
    x0 = float((F @ [50.0, 50.0])[0])
    status = main(["pattern", str(out / "run"), "--plane", f"{x0!r},0,0,1,0,0", "--out",
                   str(out / "trim")])
    printed = capsys.readouterr().out
    assert COMM.allreduce(status) == 0
    result = None
    if COMM.rank == 0:
        points = read_csv(out / "trim_fe.csv")
        polylines = read_dxf(out / "trim_fe.dxf")
        result = (points, polylines, (out / "trim_kinematic.csv").exists())
    points, polylines, kinematic = COMM.bcast(result, root=0)
    c, s = F[0, 0], F[0, 1]
    assert np.allclose(c * points[:, 0] + s * points[:, 1], x0, atol=1e-10)
    assert np.allclose(points[:, 2], x0, atol=1e-10)
    assert abs(points[:, 1].min()) < 1e-10 and abs(points[:, 1].max() - 100.0) < 1e-10
    assert len(polylines) == 1 and not polylines[0][1]
    assert np.allclose(polylines[0][0], points[:, :2], atol=1e-12) and not kinematic
    assert COMM.rank != 0 or "fe: 1 pieces" in printed
    status = main(["pattern", str(out / "run"), "--plane", "0,0,50,0,0,1"])
    error = capsys.readouterr().err
    assert COMM.allreduce(status, op=MPI.MAX) == 2
    assert COMM.rank != 0 or (error.count("scene error") == 1 and "--plane" in error)


@pytest.mark.parametrize("plane", ["0,0,1", "a,b,c,d,e,f", "0,0,0,0,0,0"])
def test_a_bad_plane_is_a_scene_error(plane):
    with pytest.raises(SceneError, match="--plane"):
        parse_plane(plane)


def test_the_kinematic_pattern_of_a_run_with_a_net(tmp_path_factory, capsys):
    """A run with [kinematic_drape] of a sphere (R = 30 mm + half the 1 mm sheet, the net at
    the sheet's mid-surface, ±45° yarns from the pole above the blank's centre): the run writes
    its net with its flat coordinates, and `pattern` trims it at a polar angle of 25°: where
    the outline meets the two yarns through the pole (the flat ±45° lines through the start),
    a (k + t) of the closed form (1e-9 of a); the formed blank is flat and held, so the FE's
    outline is empty ("cuts nothing")."""
    raw = copy.deepcopy(ROLLER_SCENE)
    raw["tool"][0].update(shape="sphere", params={"radius": 30.0},
                          position=[20.0, 20.0, -30.5])
    del raw["tool"][0]["axis"]
    out = tmp_path_factory.mktemp("net") if COMM.rank == 0 else None
    out = Path(COMM.bcast(str(out) if out else None, root=0))
    run_raw(raw, out / "run", ["output.plots=false"])
    radius, theta, a = 30.5, math.radians(25.0), 2.5     # a: a quarter of the 10 mm cells
    z = -30.5 + radius * math.cos(theta)
    status = main(["pattern", str(out / "run"), "--plane", f"0,0,{z!r},0,0,1"])
    printed = capsys.readouterr().out
    assert COMM.allreduce(status) == 0
    flat = None
    if COMM.rank == 0:
        flat = read_csv(out / "run" / "pattern" / "flat_pattern_kinematic.csv")[:, :2]
    flat = COMM.bcast(flat, root=0)
    flat = np.vstack([flat, flat[:1]])                   # the closed loop's end
    exact = generator_crossing(a, radius, theta)
    for angle in (45.0, 135.0, 225.0, 315.0):
        direction = np.array([math.cos(math.radians(angle)), math.sin(math.radians(angle))])
        assert abs(crossing_of(flat, direction, np.array([20.0, 20.0])) - exact) < 1e-9 * a
    assert COMM.rank != 0 or "fe: the plane cuts nothing" in printed
