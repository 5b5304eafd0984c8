"""Bending stiffness ([bending], C0-IP Kirchhoff–Love on QTR membranes) against closed forms and
the numpy elastica of tests/reference/elastica.py.

The strip: L x b in z = 0, clamped at x = 0 (position by [[bc]], slope by bending.clamped),
a stiff membrane (E h = 1e3 N/mm against D = 1 N·mm: the mid-surface's stretch under these
loads is below 3e-5, which is how far the membrane is from the inextensible elastica).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from dolfinx import fem
from mpi4py import MPI
from reference import elastica
from util import COMM, DEMOS

from fibre_dolfinx.runner import Simulation
from fibre_dolfinx.scene import load_scene

D = 1.0          # bending rigidity per unit width [N·mm]


def strip(length: float, width: float, nx: int, ny: int, pattern: str = "right",
          loads: list | None = None, steps: int = 4, **bending) -> dict:
    """The raw scene of a clamped strip with bending (module doc)."""
    params = {"width": length, "height": width, "pattern": pattern}
    params.update({"nx": nx, "ny": ny} if pattern != "unstructured" else
                  {"size": length / nx})
    return {
        "mesh": {"geometry": "rectangle", "params": params, "gdim": 3},
        "kinematics": {"kind": "membrane", "thickness": 0.1},
        "element": {"type": "QTR"},
        "material": [{"law": "elastic_isotropic", "volume_fraction": 1.0, "modulus": 1.0e4,
                      "poisson": 0.0}],
        "bending": {"rigidity": D, "clamped": ["left"], **bending},
        "bc": [{"tag": "left", "fix": ["x", "y", "z"]}],
        "load": loads or [],
        "steps": {"count": steps},
        "output": {"fields": False, "plots": False},
    }


def solve(raw: dict, out) -> tuple[Simulation, dict]:
    sim = Simulation(load_scene(DEMOS / "scene.toml", [], raw=raw), COMM)
    return sim, sim.run(out, quiet=True)


def deformed_nodes(sim: Simulation) -> tuple[np.ndarray, np.ndarray]:
    """Reference and current positions of the owned displacement nodes."""
    u = sim.problem.u
    n = u.function_space.dofmap.index_map.size_local
    X = u.function_space.tabulate_dof_coordinates()[:n]
    return X, X + u.x.array.reshape(-1, 3)[:n]


def tip_mean(sim: Simulation, length: float) -> np.ndarray:
    """The mean displacement of the nodes at x = L (on all ranks)."""
    X, x = deformed_nodes(sim)
    at = np.isclose(X[:, 0], length)
    total = COMM.allreduce((x - X)[at].sum(axis=0), op=MPI.SUM)
    return total / COMM.allreduce(int(at.sum()), op=MPI.SUM)


def quadratic_constants(iterations: list[dict]) -> list[float]:
    """C_k = ε_k+1 / ε_k² over the iterations between 1e-2 and the round-off floor 1e-10: about
    constant when Newton converges quadratically (it grows like 1/ε_k when linearly)."""
    eps = [it["eps_u"] for it in iterations if it["eps_u"] is not None]
    return [b / a ** 2 for a, b in zip(eps, eps[1:], strict=False) if b > 1e-10 and a < 1e-2]


@pytest.mark.parametrize("pattern", ["right", "unstructured"])
def test_pure_bending_is_a_circle_of_radius_d_over_m(shared_tmp, pattern):
    """An end moment m per unit width bends the strip into a circle of radius R = D/m, its end
    turned by φ = L/R (M = D/R). Small rotation (φ = 1e-3, 10 x 2 cells): the deflection is
    nearly the parabola κ x²/2 that P2 holds exactly, with no slope jump (the patch test): the
    nodes lie on the circle and the end's rotation is φ to 1e-7 of the deflection (measured
    5.8e-9 on the aligned mesh: the ε_u = 1e-9 stop, measured against the membrane's force
    scale, and the circle's φ²-small departure from a parabola). A quarter circle (φ = π/2) is a
    large rotation P2 cannot hold exactly: on 10 x 2 / 20 x 2 / 40 x 2 aligned cells the nodes'
    distance from the centre is off by 1.4e-2 / 7.9e-4 / 3.7e-5 R (order 4); the check is 1e-4
    at 40 x 2, aligned and unstructured. Newton: quadratic, ε_k+1 / ε_k² about constant (50–130
    measured) in every step."""
    length, width = 10.0, 1.0
    for phi, nx, tol in ((1e-3, 10, 1e-7), (math.pi / 2, 40, 1e-4)):
        raw = strip(length, width, nx, 2, pattern,
                    [{"type": "edge_moment", "tag": "right", "moment": D * phi / length}])
        sim, summary = solve(raw, shared_tmp / f"cyl_{pattern}_{phi:.3f}")
        R = length / phi
        deflection = R * (1.0 - math.cos(phi))          # of the end, on the circle
        X, x = deformed_nodes(sim)
        r = np.hypot(x[:, 0], x[:, 2] - R)        # distance from the circle's centre (0, R)
        error = COMM.allreduce(float(np.max(np.abs(r - R), initial=0.0)), op=MPI.MAX)
        tip = tip_mean(sim, length) + [length, 0.0, 0.0]
        # the end's position on the circle gives its rotation: the chord angle is φ/2
        turned = 2.0 * math.atan2(tip[2], tip[0])
        assert error < tol * deflection, (phi, error / deflection)
        assert abs(turned - phi) < tol * phi, (phi, turned)
        if phi > 1.0:
            for step in summary["steps"]:
                constants = quadratic_constants(step["iterations"])
                assert step["iterations"][-1]["eps_u"] < 1e-9 and len(constants) >= 2
                assert max(constants) < 10 * min(constants) and max(constants) < 1e3, constants


def bending_energy(raw: dict, displacement) -> float:
    """Π_b [N·mm] of the scene's [bending] at the displacement given as a function of the
    reference points (3, n) -> (3, n), interpolated into the P2 space (no solve: the energy is
    a scalar form, a small kernel)."""
    sim = Simulation(load_scene(DEMOS / "scene.toml", [], raw=raw), COMM)
    u = sim.problem.u
    u.interpolate(displacement)
    u.x.scatter_forward()
    value = fem.assemble_scalar(fem.form(sim.problem.bending.energy))
    return COMM.allreduce(value, op=MPI.SUM)


def test_per_direction_rigidity():
    """rigidity_1/_2/_twist along `direction`: W = ½ (D_1 κ_11² + D_2 κ_22² + 2 D_t κ_12²) per
    reference area. The strip (L x b = 10 x 1, 10 x 2 cells) rolled onto a cylinder of
    R = 100 mm about y (κ along x = 1/R) stores ½ D_i b L / R² with D_i = D_1 when direction 1
    is x and D_2 when it is y; twisted as z = c x y (κ_12 = c, κ_11 = κ_22 = 0) it stores
    D_t c² b L. The energy is checked rather than a Newton solve: the anisotropic Jacobian is a
    kernel of minutes of cold compile, the energy a small one; the Jacobian is UFL's derivative
    of this same energy, whose Newton convergence the isotropic tests show. Tolerance 1e-3
    relative: the P2 interpolant of the cylinder measures its curvature to O((h/R)²) = 1e-4
    (h = 1 mm) and its slope jumps are O(h³/R²); the twist's n departs from N by c x ≤ 1e-3
    (c = 1e-4), an O(c² x²) = 1e-6 change of κ_12. The three cases differ by factors 4 and
    more, so the check tells which rigidity acts."""
    length, width, R, c = 10.0, 1.0, 100.0, 1e-4
    area = length * width

    def rolled(x):
        return np.vstack([R * np.sin(x[0] / R) - x[0], 0.0 * x[1], R * (1.0 - np.cos(x[0] / R))])

    def twisted(x):
        return np.vstack([0.0 * x[0], 0.0 * x[1], c * x[0] * x[1]])

    cases = ((rolled, [1.0, 0.0, 0.0], 0.5 * 2.0 * area / R ** 2),
             (rolled, [0.0, 1.0, 0.0], 0.5 * 0.5 * area / R ** 2),
             (twisted, [1.0, 0.0, 0.0], 0.8 * c ** 2 * area))
    for displacement, direction, expected in cases:
        raw = strip(length, width, 10, 2, "right")
        del raw["bending"]["rigidity"]
        # no clamp: the twisted strip's slope at x = 0 is c y, which a clamp would penalise
        raw["bending"].update(rigidity_1=2.0, rigidity_2=0.5, rigidity_twist=0.8,
                              direction=direction, clamped=[])
        energy = bending_energy(raw, displacement)
        assert abs(energy - expected) < 1e-3 * expected, (direction, energy, expected)


def test_cantilever_tip_load_against_the_elastica(shared_tmp):
    """A dead tip load P = k EI/L² (k = 3: a tip deflection of 0.6 L) against the shooting
    solution of the inextensible elastica (tests/reference/elastica.py, itself Mattiasson's
    0.30172 L at k = 1): within 1 % on the finest of the demo's three meshes, 24 x 1 (the demo
    bending_checks.py shows the series and its order)."""
    length, width, k = 10.0, 1.0, 3.0
    P = k * D * width / length ** 2
    loads = [{"type": "point_force", "at": [length, y, 0.0], "force": [0.0, 0.0, -P * share]}
             for y, share in ((0.0, 1 / 6), (width / 2, 2 / 3), (width, 1 / 6))]
    sim, summary = solve(strip(length, width, 24, 1, loads=loads, steps=6),
                         shared_tmp / "elastica")
    ref = elastica.tip_load(k, length, D * width)
    tip = tip_mean(sim, length)
    assert abs(-tip[2] - (-ref["z"])) < 0.01 * -ref["z"], (tip, ref)
    assert abs(-tip[0] - (length - ref["x"])) < 0.01 * (length - ref["x"]), (tip, ref)


def test_peirce_cantilever_bending_length(shared_tmp):
    """Peirce's cantilever (ASTM D1388): a strip of weight w per area overhanging by l = 2c,
    c = (D/w)^(1/3), droops so that its chord makes θ ≈ 41.5° with the horizontal; Peirce's
    c = l (cos(θ/2)/(8 tan θ))^(1/3) from the FE's θ is within 2 % of the true c (Peirce's
    formula itself is 1.9 % off the exact elastica at this l, tests/reference/elastica.py: so
    the FE must be good to 0.1 %), and the FE's tip is within 0.5 % of the numpy elastica's.
    Measured on 40 x 1 cells: θ = 41.481° (elastica 41.487°), Peirce's c = 1.0189 c, the tip's
    deflection 1.3e-4 off the elastica's (on 16 x 1: θ = 41.28°, c = 1.0215 c: too coarse)."""
    c, width = 10.0, 1.0
    weight = D / c ** 3                          # w [N/mm²]
    length = 2.0 * c
    loads = [{"type": "gravity", "force_per_area": [0.0, 0.0, -weight]}]
    sim, _ = solve(strip(length, width, 40, 1, loads=loads), shared_tmp / "peirce")
    tip = tip_mean(sim, length) + [length, 0.0, 0.0]
    chord = math.atan2(-tip[2], tip[0])
    ref = elastica.self_weight(weight * width, length, D * width)
    assert abs(math.degrees(chord) - 41.5) < 0.5, math.degrees(chord)
    assert abs(elastica.peirce_bending_length(length, chord) - c) < 0.02 * c
    assert abs(tip[2] - ref["z"]) < 0.005 * -ref["z"], (tip, ref)


STRIP_TOML = """
[mesh]
geometry = "rectangle"
params = { width = 10.0, height = 1.0, nx = 4, ny = 1 }
gdim = 3
[kinematics]
kind = "membrane"
[element]
type = "QTR"
[[material]]
law = "elastic_isotropic"
volume_fraction = 1.0
modulus = 1.0e5
poisson = 0.0
[bending]
rigidity = 1.0
clamped = ["left"]
[[bc]]
tag = "left"
fix = ["x", "y", "z"]
[[load]]
type = "gravity"
force_per_area = [0.0, 0.0, -1e-3]
"""

# --set overrides of STRIP_TOML → (the field the one-line error names, text of the value)
BAD = {
    "negative_rigidity": (["bending.rigidity=-2.5"], "bending.rigidity", "-2.5"),
    "negative_rigidity_2": (["bending.rigidity_2=-1.0"], "bending.rigidity_2", "-1.0"),
    "rigidity_not_finite": (["bending.rigidity=nan"], "bending.rigidity", "nan"),
    "zero_rigidity": (["bending.rigidity=0.0"], "bending.rigidity", "0.0"),
    "small_penalty": (["bending.penalty=2.0"], "bending.penalty", "2.0"),
    "linear_triangles": (["element.type=LTR"], "element.type", "'LTR'"),
    "semi_quadratic": (["element.type=SQTR"], "element.type", "'SQTR'"),
    "plane_stress": (["kinematics.kind=plane_stress", "mesh.gdim=2"], "kinematics.kind",
                     "'plane_stress'"),
    "clamped_tag_unknown": (['bending.clamped=["nowhere"]'], "bending.clamped[0]", "'nowhere'"),
}


@pytest.fixture
def no_jit(monkeypatch):
    """Counts dolfinx's JIT compilations in this process (none may happen)."""
    import dolfinx.jit
    calls = []
    original = dolfinx.jit.ffcx_jit

    def counting(*args, **kwargs):
        calls.append(1)
        return original(*args, **kwargs)
    monkeypatch.setattr(dolfinx.jit, "ffcx_jit", counting)
    return calls


@pytest.mark.parametrize("name", sorted(BAD))
def test_bad_bending_input_is_one_line_and_status_2(name, shared_tmp, capsys, no_jit):
    """Exit 2 on every rank, one line naming field and value, before any JIT (1 and 2 ranks:
    the same test under mpirun -n 2)."""
    from fibre_dolfinx.cli import main
    sets, field, text = BAD[name]
    path = shared_tmp / "strip_bad.toml"
    if COMM.rank == 0:
        path.write_text(STRIP_TOML)
    COMM.barrier()
    argv = ["check", str(path)] + [x for s in sets for x in ("--set", s)]
    status = main(argv)
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln and not ln.startswith("INFO")]
    statuses = COMM.allgather(status)
    everyone = COMM.allgather(lines)
    assert statuses == [2] * COMM.size, (statuses, everyone)
    assert len(everyone[0]) == 1 and not any(everyone[1:]), everyone
    assert everyone[0][0].startswith(f"fibre-dolfinx: scene error: {field} = "), everyone[0]
    assert text in everyone[0][0], everyone[0]
    assert no_jit == []


def test_bending_on_a_top_ply_linear_out_of_its_plane_is_refused():
    """ML_QTR's and ML_SQTR's top ply is linear out of its plane (and QUAD has no second
    derivatives): no curvature inside a cell, so bending is refused naming the element (the
    laminate's bending element is ML_P2)."""
    from fibre_dolfinx.core.errors import SceneError
    from fibre_dolfinx.parts.bending import check_bending_element
    for name in ("ML_QTR", "ML_SQTR", "QUAD"):
        scene = {"bending": {"rigidity": 1.0}, "kinematics": {"kind": "membrane"},
                 "element": {"type": name}, "load": []}
        with pytest.raises(SceneError, match="ML_P2, ML_P2_SRI, ML_P2_CMF carry it") as err:
            check_bending_element(scene)
        assert err.value.field == "element.type" and err.value.value == name
    scene = {"kinematics": {"kind": "membrane"}, "element": {"type": "QTR"},
             "load": [{"type": "edge_moment"}]}
    with pytest.raises(SceneError, match="add \\[bending\\]"):
        check_bending_element(scene)


# -- a laminate's bending (ML_P2: the plies' rigidities on the top ply's curvature) ------------

def laminate_strip(length: float, width: float, nx: int, plies: int, loads: list,
                   steps: int = 4) -> dict:
    """The clamped strip of `strip` as an ML_P2 laminate of `plies` plies of h/plies,
    frictionless (laminate.friction = "none"), every ply's slip held at the clamp."""
    raw = strip(length, width, nx, 2, loads=loads, steps=steps)
    raw["element"] = {"type": "ML_P2"}
    raw["ply"] = [{"thickness": 0.1 / plies} for _ in range(plies)]
    raw["laminate"] = {"friction": "none"}
    if plies > 1:
        raw["bc"].append({"tag": "left", "ply": list(range(2, plies + 1)),
                          "fix": ["x", "y", "z"]})
    return raw


def test_a_laminate_bends_as_its_plies_together(shared_tmp):
    """ML_P2 (the top ply fully quadratic) with [bending]: n plies of D bend about their own
    mid-surfaces with the top ply's curvature, n D in all (parts/bending.py).

    * One ply is QTR's sheet (the same P2 space, through the free variant of the
      prolongation): rolled by an end moment to a quarter circle (40 x 2 cells) every node
      where QTR's is, to 1e-7 of the deflection (both stop at ε_u 1e-9; measured 2e-9).
    * Two frictionless plies under m = 2 D φ/L, small rotation φ = 1e-3: the circle of
      R = 2 D/m, nodes and end rotation to 1e-7 of the deflection as the one-ply patch test
      above (measured 2.9e-9): the two rigidities act, and together.
    * Two plies to the quarter circle (40 x 2): Newton converges quadratically in every
      step: from ε_u < 1e-2 to below 1e-9 in at most 5 iterations (a linear rate would have
      to be 0.04 or less; measured 3, 3, 3, 4). Its constants ε_k+1/ε_k² are not as steady
      as one ply's (0.7–4800: the frictionless slip, driven by the top ply's stretch, settles
      an iteration after it, so ε_u may rise once, 3.1e-3 → 9.8e-3 → 7.6e-5 in the last
      step); the Jacobian agrees with central differences of the residual to O(h²) (4.3e-8
      at h = 1e-5, measured at a random state of this strip). On the circle to 1e-3 R (measured
      2.8e-4: the bending energy's pull D κ²/(E h) on the mid-surface is the top ply's
      membrane's alone, so the frictionless second ply slips by 8.1e-4 mm and the top ply
      stretches; one QTR ply: 3.7e-5; docs/bending.md, "Laminates")."""
    length, width = 10.0, 1.0
    phi = math.pi / 2
    moment = [{"type": "edge_moment", "tag": "right", "moment": D * phi / length}]
    qtr, _ = solve(strip(length, width, 40, 2, loads=moment), shared_tmp / "lam_qtr")
    ml, _ = solve(laminate_strip(length, width, 40, 1, moment), shared_tmp / "lam_one")
    R = length / phi
    deflection = R * (1.0 - math.cos(phi))
    # the two runs' nodes (all ranks' owned ones), matched by their reference positions
    nodes = []
    for sim in (qtr, ml):
        X, x = (np.concatenate(COMM.allgather(a)) for a in deformed_nodes(sim))
        order = np.lexsort(np.round(X, 9).T[::-1])
        nodes.append((X[order], x[order]))
    assert np.allclose(nodes[0][0], nodes[1][0], rtol=0.0, atol=1e-12)
    apart = float(np.max(np.abs(nodes[0][1] - nodes[1][1])))
    assert apart < 1e-7 * deflection, apart / deflection

    for phi, tol in ((1e-3, 1e-7), (math.pi / 2, 1e-3)):
        moment = [{"type": "edge_moment", "tag": "right", "moment": 2 * D * phi / length}]
        nx = 10 if phi < 1.0 else 40
        sim, summary = solve(laminate_strip(length, width, nx, 2, moment),
                             shared_tmp / f"lam_two_{phi:.3f}")
        R = length / phi
        deflection = R * (1.0 - math.cos(phi))
        X, x = deformed_nodes(sim)
        r = np.hypot(x[:, 0], x[:, 2] - R)
        error = COMM.allreduce(float(np.max(np.abs(r - R), initial=0.0)), op=MPI.MAX)
        tip = tip_mean(sim, length) + [length, 0.0, 0.0]
        turned = 2.0 * math.atan2(tip[2], tip[0])
        assert error < tol * deflection, (phi, error / deflection)
        assert abs(turned - phi) < tol * phi, (phi, turned)
        for step in summary["steps"] if phi > 1.0 else []:    # (φ = 1e-3: nearly linear)
            eps = [it["eps_u"] for it in step["iterations"] if it["eps_u"] is not None]
            close = next(k for k, e in enumerate(eps) if e < 1e-2)
            converged = next(k for k, e in enumerate(eps) if e < 1e-9)
            assert converged - close <= 5, eps


LAMINATE_TOML = STRIP_TOML.replace('type = "QTR"', 'type = "ML_P2"') + """
[[ply]]
thickness = 0.05
[[ply]]
thickness = 0.05
[laminate]
friction = "none"
"""

# --set overrides of LAMINATE_TOML → (the field named, text of the value)
BAD_LAMINATE = {
    "top_ply_linear_out_of_plane": (["element.type=ML_QTR"], "element.type", "'ML_QTR'"),
    "per_direction_on_plies": (['bending={rigidity_1 = 1.0, rigidity_2 = 0.5}'],
                               "bending.rigidity_1", "1.0"),
    "partial_ply": (['ply=[{thickness = 0.05}, {thickness = 0.05, where = "x < 5"}]'],
                    "ply[1].where", "'x < 5'"),
    "stacked": (["laminate.stacked=true"], "laminate.stacked", "True"),
}


@pytest.mark.parametrize("name", sorted(BAD_LAMINATE))
def test_bad_laminate_bending_is_one_line_and_status_2(name, shared_tmp, capsys, no_jit):
    """A laminate's bending outside its model (parts/bending.py: one isotropic rigidity,
    whole plies, not stacked; a top ply quadratic out of its plane): exit 2 on every rank,
    one line naming the field and value, before any JIT."""
    from fibre_dolfinx.cli import main
    sets, field, text = BAD_LAMINATE[name]
    path = shared_tmp / "laminate_bad.toml"
    if COMM.rank == 0:
        path.write_text(LAMINATE_TOML)
    COMM.barrier()
    status = main(["check", str(path)] + [x for s in sets for x in ("--set", s)])
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln and not ln.startswith("INFO")]
    everyone = COMM.allgather(lines)
    assert COMM.allgather(status) == [2] * COMM.size, everyone
    assert len(everyone[0]) == 1 and not any(everyone[1:]), everyone
    assert everyone[0][0].startswith(f"fibre-dolfinx: scene error: {field} = "), everyone[0]
    assert text in everyone[0][0], everyone[0]
    assert no_jit == []
