"""Chapter 4's material tables as scene values: the glass/PPS ply of table 4.1, the resin film
of table 4.2 and its traction (eq. 4.4, 4.5, 4.11), shared by the laminate demos; and the
re-map's sliding ply (section 4.2.2), the scene of demos/laminate_remap.py and its tests."""

from __future__ import annotations

import numpy as np

from ..core import _compat
from ..physics.friction import cross_viscosity

# table 4.1: 8H satin glass/PPS at 300 °C (two fibre families, a Cross matrix) [MPa, s]
GLASS_PPS = [
    {"name": "glass 0", "law": "elastic_fibre", "volume_fraction": 0.25, "modulus": 72400.0,
     "angle": 0.0},
    {"name": "glass 90", "law": "elastic_fibre", "volume_fraction": 0.25, "modulus": 72400.0,
     "angle": 90.0},
    {"name": "PPS", "law": "viscous_cross", "volume_fraction": 0.5, "eta0": 1.55, "C": 0.0062,
     "n": 0.2}]
# table 4.2: the inter-ply resin film (h [mm], η0 [MPa·s], C [s], n)
FILM = {"law": "viscous_film", "film": 0.02, "eta0": 7.5e-4, "C": 0.833, "n": 0.75}
# table 4.4: the ply angles of the lay-ups A-D, [0/90, a/a - 90]s
LAYUPS = {"A": [0, 90, 90, 0], "B": [0, 75, 75, 0], "C": [0, 60, 60, 0], "D": [0, 45, 45, 0]}


def film_traction(v: float, film: dict = FILM) -> float:
    """τ = η(γ̇)·γ̇, γ̇ = v/h [MPa] at the slip velocity v [mm/s] (eq. 4.4, 4.5, 4.11)."""
    rate = v / film["film"]
    return cross_viscosity(rate, film["eta0"], film["C"], film["n"]) * rate


def sliding_ply_scene(nx: int = 8, ny: int = 2, steps: int = 15, slide: float = 15.0,
                      duration: float = 15.0, partial: dict | None = None,
                      probes: tuple = ()) -> dict:
    """Two glass/PPS plies through the film on a 40 x 10 mm strip of nx x ny rectangles
    (halved), the top ply held, ply 2 slid rigidly by `slide` [mm] along x in `steps` equal
    steps over `duration` [s], re-mapped after every step; `partial`: ply 2's extra keys (a
    partial ply's where, residual_thickness); probe `force` the pull on ply 2 [N] (the film's
    A·τ(slide/duration) in closed form), then `probes`. A raw scene (no outputs)."""
    return {"mesh": {"geometry": "rectangle", "params": {"width": 40.0, "height": 10.0,
                                                         "nx": nx, "ny": ny}},
            "kinematics": {"kind": "membrane", "thickness": 0.2375},
            "element": {"type": "ML_QTR_SRI"}, "material": GLASS_PPS,
            "ply": [{}, dict(partial or {})],
            "laminate": {"friction": FILM, "remap": True},
            "bc": [{"where": "z < 1", "fix": ["x", "y", "z"]},
                   {"where": "z < 1", "ply": 2, "fix": ["y"], "displacement": {"x": slide}}],
            "steps": {"count": steps, "duration": duration},
            "solver": {"eps_u": 1e-12, "eps_d": 1e-12},
            "output": {"fields": False, "plots": False},
            "probe": [{"name": "force", "type": "reaction", "component": "x", "ply": 2,
                       "where": "z < 1"}, *probes]}


def bump_angle(X: np.ndarray) -> np.ndarray:
    """The sliding ply's bump of misaligned fibres θ(X) = 0.3 exp(−r²/2σ²) [rad], σ = 3 mm,
    about (10, 5) mm (X [..., 3] in mm)."""
    return 0.3 * np.exp(-((X[..., 0] - 10.0) ** 2 + (X[..., 1] - 5.0) ** 2) / 18.0)


def misalign_ply(problem, angle=bump_angle) -> None:
    """Ply 2 of a re-mapped laminate starts with its fibres turned by −angle(X): its material
    reference map Ĝ = R(angle) (stress free), at the vertices of every cell."""
    ply, remapper = problem.sheet.plies[1], problem.sheet.remapper
    vertices = problem.mesh.geometry.x[_compat.geometry_dofmap(problem.mesh)]
    c, s = np.cos(angle(vertices)), np.sin(angle(vertices))
    G = np.zeros(vertices.shape[:2] + (3, 3))
    G[..., 0, 0], G[..., 0, 1], G[..., 1, 0], G[..., 1, 1] = c, -s, s, c
    ply.G.x.array.reshape(-1, 9)[remapper.dg1] = G.reshape(-1, 3, 9)
