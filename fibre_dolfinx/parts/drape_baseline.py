"""The kinematic drape baseline of a scene (``[kinematic_drape]``): the pin-jointed net of a
tool's surface (:mod:`fibre_dolfinx.kinematic_drape`) mapped onto the blank, so that the FE
drape and the kinematic one of the same part land in the same outputs side by side.

The net starts at the tool's origin (the pole of a punch or a dome) at the end of its stroke,
on the level set at the sheet's half thickness, with the two fibre directions of the blank;
the blank point `at` (default: the tool's position) is where the start sits in the flat blank.
Its shear angle becomes the cell field ``kinematic_shear_angle`` of the blank (the net's value
at each reference cell midpoint, NaN where the net does not reach), available to field probes,
line probes and the field outputs like any other field; the net itself is written for
ParaView (``kinematic_drape.vtu``: its quadrilaterals with their shear angle).
"""

from __future__ import annotations

import math
from pathlib import Path

import meshio
import numpy as np
from dolfinx import fem
from mpi4py import MPI

from ..core import _compat
from ..core.errors import SceneError
from ..core.spec import REQUIRED, Key, Spec, positive, string, vector
from ..geometry.kinematic_drape import Rectangle, drape
from .base import Part
from .tools import Tool

KINEMATIC_SPEC: Spec = {
    "tool": Key(string, REQUIRED, "the [[tool]] whose surface is draped (e.g. the punch)"),
    "directions": Key(vector((2,)), None, "the two fibre directions in the blank [deg from x] "
                      "(default: the angles of the scene's first two fibre fractions)"),
    "spacing": Key(positive, None, "the net's yarn segment length [mm] (default: a quarter of "
                   "the element size)"),
    "at": Key(vector((2,)), None, "the blank point at the start [mm] (default: the tool's "
              "position)"),
    "locking_angle": Key(positive, 60.0, "cells sheared beyond it are left out [deg]"),
}


def validate_kinematic(spec: dict | None, scene: dict) -> None:
    if spec is None:
        return
    if spec["tool"] not in [t["name"] for t in scene["tool"]]:
        raise SceneError("kinematic_drape.tool", spec["tool"], "no [[tool]] of that name")
    if scene["kinematics"]["kind"] != "membrane":
        raise SceneError("kinematic_drape", scene["kinematics"]["kind"], "drapes a membrane")
    if spec["directions"] is None:
        angles = [f.get("angle") for f in scene["material"] if f["law"].endswith("fibre")]
        if len(angles) < 2 or None in angles[:2]:
            raise SceneError("kinematic_drape.directions", None, "required: the scene has no "
                             "two fibre fractions given by angle")
        spec["directions"] = angles[:2]
    a, b = (math.radians(float(v)) for v in spec["directions"])
    if abs(math.sin(a - b)) < 1e-6:                  # as drape() would find, after the JIT
        raise SceneError("kinematic_drape.directions", spec["directions"],
                         "the two fibre directions are parallel: a net needs two")


class KinematicBaseline(Part):
    """The net of one tool, and its shear angle on the blank's cells (a DG0 Function)."""

    def __init__(self, spec: dict, tools: list[Tool], mesh_data, thickness: float,
                 duration: float):
        tool = next(t for t in tools if t.name == spec["tool"])
        msh = mesh_data.mesh
        size = mesh_data.element_size()
        surface = tool.surface(duration)
        start = tool.position + tool.motion.translation(duration)
        at = np.asarray(spec["at"] if spec["at"] is not None else tool.position[:2])
        x = msh.geometry.x
        lo, hi = np.empty(2), np.empty(2)
        msh.comm.Allreduce(x[:, :2].min(axis=0), lo, op=MPI.MIN)   # the blank's extent
        msh.comm.Allreduce(x[:, :2].max(axis=0), hi, op=MPI.MAX)
        width, height = 2.0 * np.max(np.abs(np.array([lo, hi]) - at), axis=0) + size
        self.net = drape(surface, start, tuple(spec["directions"]),
                         spec["spacing"] or 0.25 * size,
                         Rectangle(float(width), float(height), tuple(at)), offset=0.5 * thickness,
                         locking_angle=spec["locking_angle"], blank_origin=at)
        space = _compat.scalar_space(msh, "DG", 0)
        self.shear = fem.Function(space, name="kinematic_shear_angle")
        midpoints = _compat.cell_midpoints(msh)
        self.shear.x.array[_compat.dofmap_array(space)[:, 0]] = self.net.shear_at(midpoints[:, :2])

    def fields(self) -> dict:
        """The net's shear angle, beside the FE's (cell values: degree 0)."""
        return {"kinematic_shear_angle": (self.shear, 0)}

    def write(self, out_dir: Path, comm) -> str:
        """The net's quadrilaterals (valid cells) with their shear angle and its nodes' flat
        coordinates, on rank 0."""
        path = out_dir / "kinematic_drape.vtu"
        if comm.rank == 0:
            net = self.net
            n1, n2 = net.shear.shape
            index = np.arange(n1 * (n2 + 1) + n2 + 1).reshape(n1 + 1, n2 + 1)
            quads = np.stack([index[:-1, :-1], index[1:, :-1], index[1:, 1:], index[:-1, 1:]],
                             axis=-1).reshape(-1, 4)
            keep = np.isfinite(net.shear.ravel())
            points = np.nan_to_num(net.positions.reshape(-1, 3))
            # the nodes' flat (blank) coordinates: the flat pattern of a trim line
            # (outputs/flat_pattern.py)
            blank = np.column_stack([net.blank.reshape(-1, 2), np.zeros(len(points))])
            meshio.vtu.write(str(path), meshio.Mesh(points, [("quad", quads[keep])],
                                                    point_data={"blank": blank},
                                                    cell_data={"shear_angle": [
                                                        net.shear.ravel()[keep]]}),
                             binary=True, compression=None)
        return str(path)

