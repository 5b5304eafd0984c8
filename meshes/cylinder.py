"""Cylindrical tube of radius R along z, from z = 0 to z = length (gdim 3), structured.

The surface is split into n_around x n_along rectangles, each into two triangles (diagonals
alternating between neighbours, so that no direction is preferred). `sector` = 360 gives the
closed tube; 90 a quarter with symmetry edges on the planes y = 0 and x = 0.
Physical groups: surface 1 "tube"; edges 1 "end0" (z = 0), 2 "end1" (z = length), and for a
sector 3 "y0" (the edge on y = 0), 4 "x0" (on x = 0). Normals point outwards.
"""

import numpy as np

from fibre_dolfinx.mesh import add_discrete_mesh
from fibre_dolfinx.scene import Key, choice, integer, positive

PARAMS = {
    "radius": Key(positive, 1.0, "R [mm]"),
    "length": Key(positive, 1.0, "length along z [mm]"),
    "n_around": Key(integer(3), 20, "divisions around (of the sector)"),
    "n_along": Key(integer(1), 62, "divisions along z"),
    "sector": Key(choice(360, 90), 360, "360: closed tube; 90: quarter (symmetry edges)"),
}


def cell_type(params: dict, kind: str) -> str:
    return "triangle"


def build(gmsh, params: dict, gdim: int) -> None:
    R, L = params["radius"], params["length"]
    m, n = params["n_around"], params["n_along"]
    closed = params["sector"] == 360
    columns = m if closed else m + 1
    angles = np.linspace(0.0, np.radians(params["sector"]), m + 1)[:columns]
    z = np.linspace(0.0, L, n + 1)
    theta, zz = np.meshgrid(angles, z, indexing="xy")                 # rows: z, columns: θ
    points = np.column_stack([R * np.cos(theta.ravel()), R * np.sin(theta.ravel()), zz.ravel()])
    vid = np.arange(len(points)).reshape(n + 1, columns)
    cells = []
    for j in range(n):
        for i in range(m):
            a, b = vid[j, i], vid[j, (i + 1) % columns]
            c, d = vid[j + 1, (i + 1) % columns], vid[j + 1, i]
            if (i + j) % 2 == 0:
                cells += [[a, b, c], [a, c, d]]
            else:
                cells += [[a, b, d], [b, c, d]]
    ring = [(vid[0, i], vid[0, (i + 1) % columns]) for i in range(m)]
    top = [(vid[n, i], vid[n, (i + 1) % columns]) for i in range(m)]
    groups = {"end0": (1, np.array(ring)), "end1": (2, np.array(top))}
    if not closed:
        groups["y0"] = (3, np.column_stack([vid[:-1, 0], vid[1:, 0]]))
        groups["x0"] = (4, np.column_stack([vid[:-1, -1], vid[1:, -1]]))
    # (a, b, c) runs counter-clockwise seen from outside: θ then z gives an outward normal
    add_discrete_mesh(gmsh.model, points, np.array(cells), "triangle", groups, cell_name="tube")
