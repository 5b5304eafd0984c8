"""The multi-layer element (section 4.2, fibre_dolfinx/laminate.py): patch tests against
single-layer elements, the ply pull-out of section 4.3.2 against the film's closed form, a
trellis frame of the four lay-ups of table 4.4, the tangent of every block by central
differences, and the scene's errors."""

import copy
import math
import tempfile
import tomllib
from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI
from petsc4py import PETSc
from util import COMM, load_demo, run_raw

from fibre_dolfinx.core import _compat
from fibre_dolfinx.core.errors import SceneError
from fibre_dolfinx.geometry import convection as cv
from fibre_dolfinx.laminate.ply_remap import serial_copy
from fibre_dolfinx.laminate.remap import COURANT_LIMIT, GHOST_FRACTION
from fibre_dolfinx.laminate.spec import field_names
from fibre_dolfinx.runner import Simulation
from fibre_dolfinx.scene import load_scene
from fibre_dolfinx.solving.assembly import Assembly
from fibre_dolfinx.studies.laminate_tables import (  # tables 4.1, 4.2 (inputs)
    FILM,
    GLASS_PPS,
    bump_angle,
    misalign_ply,
    sliding_ply_scene,
)

QUIET = {"fields": False, "plots": False}


def film_traction(v: float) -> float:
    """τ = η(γ̇) γ̇ with γ̇ = v/h and the Cross viscosity of table 4.2 (eq. 4.4, 4.5, 4.11)."""
    rate = v / FILM["film"]
    return FILM["eta0"] / (1.0 + (FILM["C"] * rate) ** FILM["n"]) * rate


def probes(summary: dict) -> list[dict]:
    return [s["probes"] for s in summary["steps"] if s["converged"]]


# -- a. patch tests ---------------------------------------------------------------------------

def strip(element: str, thickness: float) -> dict:
    """A 10 x 10 mm square, clamped at y = 0, pulled at y = 10 (x held) at a constant speed:
    a non-homogeneous state (free edges at x = 0, 10), fibres at 30/-60 deg, a Cross matrix."""
    materials = copy.deepcopy(GLASS_PPS)      # (as elsewhere here: the kernels are shared)
    materials[0]["angle"], materials[1]["angle"] = 30.0, -60.0
    return {"mesh": {"geometry": "rectangle", "params": {"width": 10.0, "height": 10.0,
                                                         "nx": 2, "ny": 2}},
            "kinematics": {"kind": "membrane", "thickness": thickness},
            "element": {"type": element}, "material": materials,
            "bc": [{"where": "z < 1", "fix": ["z"]}, {"tag": "bottom", "fix": ["x", "y"]},
                   {"tag": "top", "fix": ["x"], "displacement": {"y": 0.5}}],
            "steps": {"count": 2, "duration": 1.0},
            "solver": {"eps_u": 1e-12, "eps_d": 1e-12}, "output": QUIET,
            "probe": [{"name": f"f{c}", "type": "reaction", "tag": "top", "component": c}
                      for c in ("x", "y")]
            + [{"name": f"u{c}", "type": "displacement", "at": [5.0, 5.0], "component": c}
               for c in ("x", "y")]}


@pytest.mark.parametrize(("element", "single"), [("ML_SQTR_SRI", "SQTR_SRI"),
                                                  ("ML_QTR_SRI", "QTR_SRI"),
                                                  ("ML_P2_SRI", "QTR_SRI")])
def test_equal_bonded_plies_are_one_ply(element, single, shared_tmp):
    """Two equal plies of 0.5 mm, held together at the clamps (their slip fixed there), under
    the film of table 4.2, give the single-layer element of 1 mm (an independent element:
    SQTR_SRI, and QTR_SRI, which equals the top ply's quadratic in-plane / linear out-of-plane
    space on a flat sheet held in its plane, and ML_P2's fully quadratic one): the slip stays
    zero and the clamp forces and displacements agree to round-off (1e-12 relative: Newton
    converged to 1e-12, and the two runs assemble the same sums in a different order). With
    the semi-quadratic top ply the slips are semi-quadratic too (laminate.SlipFrames): with
    full mid-edge slips the bonded plies relax into the richer space, measured 21 % softer."""
    one = run_raw(strip(single, 1.0), shared_tmp / "single")
    raw = strip(element, 0.5)
    raw["ply"] = [{}, {}]
    raw["laminate"] = {"friction": FILM}
    raw["bc"] += [{"tag": t, "ply": 2, "fix": ["x", "y"]} for t in ("bottom", "top")]
    raw["probe"].append({"name": "slip", "type": "field_max", "field": "slip_magnitude_ply1"})
    two = run_raw(raw, shared_tmp / "two")
    for a, b in zip(probes(one), probes(two), strict=True):
        for name, value in a.items():
            assert abs(b[name] - value) <= 1e-12 * max(1.0, abs(a["fy"])), (name, value, b[name])
        assert b["slip"] < 1e-13 * 0.5
    assert abs(probes(one)[-1]["fy"]) > 1.0         # the clamps carry a real force


def test_film_off_plies_independent(shared_tmp):
    """Without the film the plies act independently: a 0/90 top ply pulled by 0.5 mm and a
    +-45 ply (the same fabric at 45 deg) pulled by 0.3 mm, each held by its own clamps, carry
    the forces of the two plies computed alone (one-ply ML_QTR_SRI, 0.5 mm each) to
    round-off; the top
    clamp holds both (ply 2's slip is fixed relative to it), so the top ply's own force is the
    top reaction less ply 2's."""
    alone = []
    for angle, pull in ((0.0, 0.5), (45.0, 0.3)):
        raw = strip("ML_QTR_SRI", 0.5)               # one ply: the single-layer element
        for m in raw["material"][:2]:
            m["angle"] -= 30.0
        raw["ply"] = [{"angle": angle}]
        raw["bc"][2]["displacement"]["y"] = pull
        alone.append(probes(run_raw(raw, shared_tmp / f"alone{angle:g}")))
    raw = strip("ML_QTR_SRI", 0.5)
    for m in raw["material"][:2]:
        m["angle"] -= 30.0
    raw["ply"] = [{}, {"angle": 45.0}]
    raw["laminate"] = {"friction": "none"}
    raw["bc"] += [{"tag": "bottom", "ply": 2, "fix": ["x", "y"]},
                  {"tag": "top", "ply": 2, "fix": ["x"], "displacement": {"y": 0.3 - 0.5}}]
    raw["probe"] += [{"name": f"f{c}2", "type": "reaction", "tag": "top", "component": c,
                      "ply": 2} for c in ("x", "y")]
    both = probes(run_raw(raw, shared_tmp / "both"))
    for top, second, step in zip(alone[0], alone[1], both, strict=True):
        scale = max(abs(top["fy"]), abs(second["fy"]))
        for c in ("x", "y"):
            assert abs(step[f"f{c}"] - step[f"f{c}2"] - top[f"f{c}"]) < 1e-11 * scale
            assert abs(step[f"f{c}2"] - second[f"f{c}"]) < 1e-11 * scale
            assert abs(step[f"u{c}"] - top[f"u{c}"]) < 1e-12
    assert abs(alone[0][-1]["fy"] / alone[1][-1]["fy"] - 1.0) > 0.1   # two different plies


# -- b. ply pull-out (section 4.3.2, fig. 4.11) ------------------------------------------------

W, H = 20.0, 10.0                      # the pulled ply's area A = W H [mm²] (both faces)
# the pulled ply's slip against the load factor: four decades of velocity, each for 1/4 of
# the 4 s: 0.001, 0.01, 0.1, 1 mm/s
SPEEDS = [0.001, 0.01, 0.1, 1.0]
RAMP = [[0.0, 0.0]] + [[0.25 * (i + 1), sum(SPEEDS[:i + 1]) / sum(SPEEDS)]
                       for i in range(len(SPEEDS))]


def pull_out(element: str, friction: dict, rigid: bool) -> dict:
    """Three plies of table 4.1; plies 1 and 3 held, ply 2 pulled along x at the velocities
    of SPEEDS (2 steps each): as a rigid ply (its slip prescribed everywhere) or by a clamp at
    its end x = W (then its own compliance enters)."""
    pulled = ({"where": "z < 1"} if rigid else {"tag": "right"}) | {"ply": 2, "fix": ["y"]}
    pulled |= {"displacement": {"x": sum(SPEEDS)}, "ramp": RAMP}
    return {"mesh": {"geometry": "rectangle", "params": {"width": W, "height": H, "nx": 2,
                                                         "ny": 1}},
            "kinematics": {"kind": "membrane", "thickness": 0.2375},
            "element": {"type": element}, "material": GLASS_PPS, "ply": [{}, {}, {}],
            "laminate": {"friction": friction, "pressure": 0.02},       # 20 kPa
            "bc": [{"where": "z < 1", "fix": ["x", "y", "z"]},
                   {"where": "z < 1", "ply": 3, "fix": ["x", "y"]}, pulled],
            "steps": {"count": 8, "duration": 4.0},
            "solver": {"eps_u": 1e-12, "eps_d": 1e-12}, "output": QUIET,
            "probe": [{"name": "force", "type": "reaction", "component": "x", "ply": 2}
                      | ({"where": "z < 1"} if rigid else {"tag": "right"})]}


@pytest.mark.parametrize("law", ["viscous_film", "coulomb"])
def test_pull_out_rigid_ply(law, shared_tmp):
    """The middle ply pulled rigidly between two held plies: at every step the pull force is
    the closed form 2 A τ(v) (two faces), τ = η(γ̇) v/h for the film of table 4.2 and μ p
    v/√(v² + v_ε²) for Coulomb at 20 kPa, to solver tolerance (1e-9 relative: eps_u = 1e-12
    of the internal forces, which are the film forces themselves). The film's rate dependence
    is the Cross law's: from 0.001 to 1 mm/s (γ̇ = 0.05..50 1/s) the force per decade of
    velocity grows by 7.2 near the Newtonian limit (10) and by 2.25 at the top, on its way to
    the power law's 10^(1−n) = 1.8."""
    friction = FILM if law == "viscous_film" else {"law": "coulomb", "mu": 0.3,
                                                   "slip_velocity": 0.01}
    summary = run_raw(pull_out("ML_QTR_SRI", friction, rigid=True), shared_tmp / law)
    forces = [p["force"] for p in probes(summary)]
    velocities = np.repeat(SPEEDS, 2)
    if law == "viscous_film":
        exact = [2.0 * W * H * film_traction(v) for v in velocities]
    else:
        exact = [2.0 * W * H * 0.3 * 0.02 * v / math.hypot(v, 0.01) for v in velocities]
    assert np.allclose(forces, exact, rtol=1e-9, atol=0.0), (forces, exact)
    if law == "viscous_film":
        decade = np.array(forces[2::2]) / np.array(forces[0:-2:2])
        assert 7.0 < decade[0] < 7.5 and 2.0 < decade[-1] < 2.5, decade


def test_ply_list_support(shared_tmp):
    """`ply = [2, 3]`: one [[bc]] on several plies' slips is those supports one by one. Four
    plies, 1 and 4 held, the middle two pulled rigidly together by one list support: the pull
    force of the pair is the closed form of its two outer faces, 2 A τ(v) (the pair moves as
    one, so the film between them does not shear), to the solver tolerance (1e-9)."""
    raw = pull_out("ML_QTR_SRI", FILM, rigid=True)
    raw["ply"] = [{}, {}, {}, {}]
    raw["bc"][1]["ply"] = 4
    raw["bc"][2]["ply"] = [2, 3]
    raw["probe"] = [{"name": f"force{k}", "type": "reaction", "component": "x", "ply": k,
                     "where": "z < 1"} for k in (2, 3)]
    summary = run_raw(raw, shared_tmp)
    forces = [p["force2"] + p["force3"] for p in probes(summary)]
    exact = [2.0 * W * H * film_traction(v) for v in np.repeat(SPEEDS, 2)]
    assert np.allclose(forces, exact, rtol=1e-9, atol=0.0), (forces, exact)


# -- d, e: the demo's trellis lay-ups and stacked plies (demos/laminate_interfaces.py) ----------

@pytest.fixture(scope="module")
def studies():
    """demos/laminate_interfaces.py --short, once for the tests below (its trellis scenes: the
    100 mm frame of demos/trellis_frame_cross.toml, 2 x 2 cells, 2 steps to 20 deg)."""
    path = tempfile.mkdtemp(prefix="fibre_dolfinx_laminate_") if COMM.rank == 0 else None
    return load_demo("laminate_interfaces").main(Path(COMM.bcast(path, root=0)), short=True)


def test_trellis_frame_layups(studies):
    """Four plies of table 4.1 under the film of table 4.2 in the trellis frame; the frame
    clamps the plies whose fibres run along its arms (all four of the cross-ply A, the outer
    0/90 plies of B-D, whose inner plies are carried by the film alone).
    * A, the cross-ply, shears freely: no slip (1e-13 mm), and the force is four times the
      single ply's analytic time-discrete pure-shear response (demos/trellis_frame_cross.py)
      to 1e-10 relative (a homogeneous state converged to 1e-12), at 10 and at 1 mm/s;
    * B, C, D: the inner plies cannot follow the frame's shear without stretching their
      fibres, slip against the outer plies (up to a fifth of the 50 mm element at 20 deg)
      and resist through the film: the force exceeds the two clamped plies' 2F1 at every
      step and grows with the offset of the lay-up angle, B < C < D, at every step (at 10
      deg: 1.08, 1.33, 1.44 times A's at 10 mm/s);
    * rate dependence: A's F(10)/F(1) is the single ply's Cross-law ratio (9.3: the matrix's
      rates stay below 1/C = 160 1/s, nearly Newtonian), D's is far below it (3.5): the film
      (C = 0.833 s, n = 0.75) thins out over this decade; at 1 mm/s D carries 3.9 times A's
      force at 10 deg: inter-ply friction dominates, as section 4.4 found in forming."""
    runs = {k: {key: np.array(v) for key, v in r.items()} for k, r in studies["trellis"].items()}
    for speed in ("10", "1"):
        a = runs[f"A {speed} mm/s"]
        assert np.allclose(a["force_N"], a["four_single_plies_N"], rtol=1e-10, atol=0.0)
        assert a["max_slip_mm"].max() < 1e-13
    force = {k: r["force_N"] for k, r in runs.items()}
    for layup in "BCD":
        r = runs[f"{layup} 10 mm/s"]
        assert np.all(r["force_N"] > r["two_single_plies_N"])
        assert 0.5 < r["max_slip_mm"].max() < 0.25 * 50.0
    assert np.all(force["B 10 mm/s"] < force["C 10 mm/s"])
    assert np.all(force["C 10 mm/s"] < force["D 10 mm/s"])
    assert force["D 10 mm/s"][0] > 1.3 * force["A 10 mm/s"][0]
    assert force["D 1 mm/s"][0] > 3.0 * force["A 1 mm/s"][0]
    matrix = force["A 10 mm/s"] / force["A 1 mm/s"]
    a10, a1 = runs["A 10 mm/s"], runs["A 1 mm/s"]
    assert np.allclose(matrix, a10["four_single_plies_N"] / a1["four_single_plies_N"],
                       rtol=1e-10)
    assert np.all(force["D 10 mm/s"] / force["D 1 mm/s"] < 0.5 * matrix)


def test_stacked_plies_agree(studies):
    """e. The two-ply trellis problem (0/90 top ply in the frame, a 45/-45 ply carried by
    the film) with each ply a membrane of its own, held to the other by a normal penalty
    (stacked = true, 15 unknowns per triangle and ply), against the multi-layer element (12
    for the second ply): on this flat sheet the normal gap stays zero, so the forces agree to
    round-off (1e-10) with the same Newton path: in every step the same iteration is the first
    below ε_u = 1e-8. The iterations after it are at round-off: the scene's tolerance ε_u =
    1e-12 is met at 1e-12–2e-12 by both models' last iterates, so one more or one less
    iteration a step is a matter of the last bits (measured: 28 against 27 in one cold suite,
    equal in others), and the totals may differ by one a step. The stacked model has one
    more unknown per corner node of the second ply (the out-of-plane motion the multi-layer
    element does not need). The time ratio is measured in the demo's full run."""
    a, b = studies["stacked"]["multi-layer"], studies["stacked"]["stacked"]
    assert studies["stacked"]["force_difference"] < 1e-10
    assert a["newton_to_1e-8"] == b["newton_to_1e-8"], (a, b)
    assert None not in a["newton_to_1e-8"], a
    steps = len(a["newton_to_1e-8"])
    assert abs(a["newton_iterations"] - b["newton_iterations"]) <= steps, (a, b)
    corners = 3 * 3               # the 2 x 2 mesh's vertices
    assert b["unknowns"] - a["unknowns"] == corners


# -- f. the tangent of every block -----------------------------------------------------------

def test_tangent_by_central_differences():
    """Three plies (0/90, 45/-45, 30/-60) with CMF assumed strains, the Cross matrix and the
    viscous film, after a converged-like step: the Jacobian of all blocks (displacement, the
    slips, the assumed strains) times a random direction equals the central difference of the
    residual, (R(x + h d) − R(x − h d))/2h, to O(h²): the error falls by 100 (±20 %) from h =
    1e-4 to 1e-5 and is below 1e-7 at 1e-5 (the consistent tangent; a missing term such as
    the frame of the film's area or the matrix's E_n shows as an O(1) error)."""
    raw = strip("ML_QTR_CMF", 0.2375)
    raw["material"] = copy.deepcopy(GLASS_PPS)
    raw["ply"] = [{}, {"angle": 45.0}, {"angle": 30.0}]        # (the kernels of two plies)
    raw["laminate"] = {"friction": FILM}
    problem = Simulation(load_scene(None, raw=raw), COMM).problem
    rng = np.random.default_rng(7 + COMM.rank)
    for u in problem.unknowns:                     # a converged state ...
        u.x.array[:] = 0.05 * rng.standard_normal(len(u.x.array))
    for slip in problem.sheet.slips:            # (slips in the plane, z held)
        slip.x.array.reshape(-1, 3)[:, 2] = 0.0
    problem.u.x.array.reshape(-1, 3)[:, 2] *= 0.1
    for u in problem.unknowns:
        u.x.scatter_forward()
    problem.commit()
    problem.set_load_factor(0.5)                   # ... and a step of Δt = 0.5 s from it
    for u in problem.unknowns:
        u.x.array[:] += 0.02 * rng.standard_normal(len(u.x.array))
        u.x.scatter_forward()
    start = [u.x.array.copy() for u in problem.unknowns]
    direction = [rng.standard_normal(len(a)) for a in start]
    assembly = Assembly(problem.residuals, problem.unknowns, problem.jacobian, [],
                        variables=problem.variables)
    b = _compat.create_vector_from_maps(assembly.maps)
    # the forms are assembled in the plies' displacements and relative slips y = T·z
    # (laminate/element.py, "ply variables": every block of y a signed sum of blocks of z):
    # Newton's residual is Tᵀ·R_y, its tangent Tᵀ·K_y·T, checked here in the unknowns z
    combinations = problem.prolongation.variables
    assert len(combinations) == len(problem.unknowns) + 2, combinations     # w_1, w_2
    offsets = np.cumsum([0, *assembly.owned_sizes])
    z_size = offsets[len(problem.unknowns)]

    def transpose_T(owned: np.ndarray) -> np.ndarray:        # Tᵀ·r (owned entries)
        out = np.zeros(z_size)
        for b_y, terms in enumerate(combinations):
            for b_z, sign in terms:
                out[offsets[b_z]:offsets[b_z + 1]] += sign * owned[offsets[b_y]:offsets[b_y + 1]]
        return out

    def residual(h: float) -> np.ndarray:
        for u, x0, d in zip(problem.unknowns, start, direction, strict=True):
            u.x.array[:] = x0 + h * d
            u.x.scatter_forward()
        problem.before_assembly()
        assembly.internal(b, assembly.maps)
        return transpose_T(b.array)

    A = assembly.create_matrix()
    residual(0.0)
    assembly.matrix(A, [])
    d_vec = b.duplicate()
    direction_y = [sum(sign * direction[b_z] for b_z, sign in terms) for terms in combinations]
    _compat.scatter_local_vectors(d_vec, direction_y, assembly.maps)       # T·d
    d_vec.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
    Kd_y = b.duplicate()
    A.mult(d_vec, Kd_y)
    Kd = transpose_T(Kd_y.array)
    reference = math.sqrt(COMM.allreduce(float(Kd @ Kd), op=MPI.SUM))
    errors = []
    for h in (1e-4, 1e-5):
        difference = (residual(h) - residual(-h)) / (2.0 * h) - Kd
        errors.append(math.sqrt(COMM.allreduce(float(difference @ difference), op=MPI.SUM))
                      / reference)
    assert errors[1] < 1e-7, errors
    assert 80.0 < errors[0] / errors[1] < 120.0, errors


# -- scene errors ------------------------------------------------------------------------------

def _bad(mutate):
    raw = strip("ML_QTR_SRI", 0.5)
    raw["ply"] = [{}, {}]
    mutate(raw)
    return raw


BAD = {
    "ply_without_ml_element": (lambda r: r["element"].update(type="QTR_SRI"), "element.type"),
    "ml_in_plane_stress": (lambda r: r["kinematics"].update(kind="plane_stress"),
                           "element.type"),
    "no_plies": (lambda r: r.update(ply=[]), "ply"),
    "ply_fractions": (lambda r: r["ply"][1].update(materials=GLASS_PPS[:2]),
                      "ply[1].materials[*].volume_fraction"),
    "ply_thickness": (lambda r: r["ply"][0].update(thickness=0.0), "ply[0].thickness"),
    "ply_unknown_key": (lambda r: r["ply"][0].update(orientation=45), "ply[0].orientation"),
    "bc_ply_out_of_range": (lambda r: r["bc"].append({"tag": "top", "ply": 3, "fix": ["x"]}),
                            "bc[3].ply"),
    "bc_ply_one": (lambda r: r["bc"].append({"tag": "top", "ply": 1, "fix": ["x"]}),
                   "bc[3].ply"),
    "bc_ply_rigid": (lambda r: r["bc"].append({"tag": "top", "ply": 2, "rigid": True}),
                     "bc[3].rigid"),
    "bc_ply_list_twice": (lambda r: r["bc"].append({"tag": "top", "ply": [2, 2], "fix": ["x"]}),
                          "bc[3].ply"),
    "bc_ply_list_one": (lambda r: r["bc"].append({"tag": "top", "ply": [2, 1], "fix": ["x"]}),
                        "bc[3].ply[1]"),
    "bc_ply_list_empty": (lambda r: r["bc"].append({"tag": "top", "ply": [], "fix": ["x"]}),
                          "bc[3].ply"),
    "friction_law": (lambda r: r.update(laminate={"friction": {"law": "glue"}}),
                     "laminate.friction.law"),
    "friction_text": (lambda r: r.update(laminate={"friction": "off"}), "laminate.friction"),
    "laminate_key": (lambda r: r.update(laminate={"remapping": True}), "laminate.remapping"),
    "thesis_tangent": (lambda r: r.update(solver={"tangent": "thesis"}), "solver.tangent"),
    "probe_ply": (lambda r: r["probe"].append({"name": "r", "type": "reaction", "tag": "top",
                                               "component": "x", "ply": 4}), "probe[4].ply"),
    "probe_field": (lambda r: r["probe"].append({"name": "s", "type": "field_max",
                                                 "field": "shear_angle"}), "probe[4].field"),
    "partial_ply_predicate": (lambda r: r["ply"][1].update(where="y <"), "ply[1].where"),
    "residual_thickness": (lambda r: r["ply"][1].update(where="y < 5", residual_thickness=2.0),
                           "ply[1].residual_thickness"),
    "probe_remap_courant": (lambda r: r["probe"].append({"name": "c", "type": "remap_courant"}),
                            "probe[4].type"),
    "probe_where_predicate": (lambda r: r["probe"].append({
        "name": "s", "type": "field_max", "field": "thickness_ply2", "where": "q > 1"}),
        "probe[4].where"),
    "helix_turned": (lambda r: r["ply"][1].update(angle=10.0, materials=[
        {"law": "elastic_fibre", "volume_fraction": 1.0, "modulus": 1.0,
         "helix": {"axis": [0, 0, 1], "angle": 30.0}}]), "ply[1].angle"),
}


@pytest.mark.parametrize("name", sorted(BAD))
def test_scene_errors(name):
    """A bad laminate scene is one SceneError naming the field, before any mesh or JIT."""
    mutate, field = BAD[name]
    with pytest.raises(SceneError) as caught:
        load_scene(None, raw=_bad(mutate))
    assert caught.value.field == field, str(caught.value)
    assert "\n" not in str(caught.value)


def test_four_short_lines():
    """[0/90, 45/-45]s of the [[material]] fabric in four short lines, turned per ply."""
    text = """
ply = [{ angle = 0 },
       { angle = 45 },
       { angle = 45 },
       { angle = 0 }]
"""
    raw = strip("ML_QTR_SRI", 0.2375) | tomllib.loads(text)
    raw["material"] = copy.deepcopy(GLASS_PPS)
    scene = load_scene(None, raw=raw)
    angles = [[f["angle"] for f in ply["materials"][:2]] for ply in scene["ply"]]
    assert angles == [[0.0, 90.0], [45.0, 135.0], [45.0, 135.0], [0.0, 90.0]]
    assert all(ply["thickness"] == 0.2375 for ply in scene["ply"])


# -- c. re-map and convection of the ply state (section 4.2.2) ------------------------------

def rotation(angle: np.ndarray) -> np.ndarray:
    """In-plane rotations (..., 3, 3) by `angle` [rad] about z, zero in the z row and column."""
    c, s = np.cos(angle), np.sin(angle)
    R = np.zeros(angle.shape + (3, 3))
    R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1] = c, -s, s, c
    return R


SLIDE, SLIDE_DURATION = 15.0, 15.0         # mm, s: the film's shear rate 1 mm/s


def sliding_bump(nx: int, ny: int, steps: int):
    """Two plies on a 40 x 10 mm strip of nx x ny rectangles (halved), the top ply held, ply 2
    slid rigidly by SLIDE in `steps` re-mapped steps; ply 2 starts with a bump of misaligned
    fibres θ = 0.3 exp(−r²/2σ²), σ = 3 mm, around (10, 5) (Ĝ = R(θ)). The simulation (not
    run yet) and θ(X)."""
    raw = sliding_ply_scene(nx, ny, steps, SLIDE, SLIDE_DURATION,
                            probes=({"name": "courant", "type": "remap_courant"},))
    simulation = Simulation(load_scene(None, raw=raw), COMM)
    misalign_ply(simulation.problem, bump_angle)
    return simulation, bump_angle


def bump_peak(simulation) -> float:
    """The largest fibre misalignment of ply 2 [rad] over the mesh's vertices (every rank)."""
    problem = simulation.problem
    remapper, n = problem.sheet.remapper, problem.sheet.remapper.num_owned_cells
    G = problem.sheet.plies[1].G.x.array.reshape(-1, 9)[remapper.dg1].reshape(-1, 3, 3, 3)[:n]
    angle = np.arctan2(G[..., 1, 0], G[..., 0, 0])
    return COMM.allreduce(float(angle.max()) if n else -1.0, op=MPI.MAX)


def bump_position(simulation) -> float:
    """The distance [mm] of ply 2's largest misalignment from (25, 5), where a slide of 15 mm
    takes the bump's centre (every rank)."""
    problem = simulation.problem
    remapper, n = problem.sheet.remapper, problem.sheet.remapper.num_owned_cells
    vertices = problem.mesh.geometry.x[_compat.geometry_dofmap(problem.mesh)][:n]
    G = problem.sheet.plies[1].G.x.array.reshape(-1, 9)[remapper.dg1].reshape(-1, 3, 3, 3)[:n]
    angle = np.arctan2(G[..., 1, 0], G[..., 0, 0])
    local = (float(angle.max()), *vertices.reshape(-1, 3)[np.argmax(angle)]) if n else (
        -1.0, 0.0, 0.0, 0.0)
    _, x, y, _ = max(COMM.allgather(local))
    return math.hypot(x - 25.0, y - 5.0)


def test_remapped_ply_slides_several_elements(shared_tmp):
    """Two plies on a 40 x 10 mm strip of 5 mm elements, the top ply held, ply 2 slid rigidly
    by 15 mm (three elements) in 15 steps, re-mapped onto the mesh after each (Courant 0.68).
    Ply 2 starts with a bump of misaligned fibres: its material reference is turned by
    θ = 0.3 exp(−r²/2σ²), σ = 3 mm, around (10, 5) (Ĝ = R(θ): the fibres at −θ, stress-free).
    * The element's re-map is the convection kernel's: the ply's deformation F_k = F(u)·Ĝ⁻¹
      after the last re-map equals the serial kernel (fibre_dolfinx.convection) applied to the
      same initial data with the same slips, to 1e-12 (round-off of sums in another order on
      a distributed mesh: tests/test_convection.py, RENUMBERED);
    * conservative: every re-map's integrals balance to 1e-12 (its ledger: old + inflow);
    * the bump moved with the ply: its peak is within an element of (25, 5), at 0.27 of 0.3
      (peak loss 11 %, as the kernel gives for a bump of 0.6 elements' width);
    * the mechanics do not notice: the pull force stays the closed form A τ(v) (one face) to
      1e-9 at every step, though the ply has slid three elements."""
    slide, steps, duration = SLIDE, 15, SLIDE_DURATION
    simulation, theta = sliding_bump(8, 2, steps)
    problem = simulation.problem
    ply, remapper, msh = problem.sheet.plies[1], problem.sheet.remapper, problem.mesh
    vertices = msh.geometry.x[_compat.geometry_dofmap(msh)]         # (cells, 3, 3)
    summary = simulation.run(shared_tmp / "slide", quiet=True)

    forces = [p["force"] for p in probes(summary)]
    assert np.allclose(forces, 40.0 * 10.0 * film_traction(slide / duration), rtol=1e-9)
    for record in remapper.history:
        for totals in record["totals"].values():
            balance = totals.new_integral - totals.old_integral - totals.inflow
            assert np.abs(balance).max() < 1e-12 * max(1.0, np.abs(totals.old_integral).max())
    assert abs(max(r["courant"] for r in remapper.history) - 0.68) < 0.01

    # the serial kernel on the same data and slips
    points, triangles, index = serial_copy(msh)
    neighbours = cv.build_neighbours(triangles)
    data = rotation(-theta(points[triangles])).reshape(len(triangles), 3, 9)
    slip = np.tile([slide / steps, 0.0, 0.0], (len(points), 1))
    for _ in range(steps):
        data = cv.corners_from_gauss(cv.remap(points, triangles, cv.gauss_from_corners(data),
                                              slip, neighbours).data)
    n = remapper.num_owned_cells
    mine = remapper.F.x.array.reshape(-1, 9)[remapper.dg1][:n]
    difference = np.abs(mine - data[index]).max() if n else 0.0
    assert COMM.allreduce(difference, op=MPI.MAX) < 1e-12

    G = ply.G.x.array.reshape(-1, 9)[remapper.dg1].reshape(-1, 3, 3, 3)[:n]
    angle = np.arctan2(G[..., 1, 0], G[..., 0, 0])
    local = (float(angle.max()), *vertices[:n].reshape(-1, 3)[np.argmax(angle)]) if n else (
        -1.0, 0.0, 0.0, 0.0)
    peak, x, y, _ = max(COMM.allgather(local))
    assert abs(peak - 0.268) < 0.005 and math.hypot(x - 25.0, y - 5.0) <= 5.0, (peak, x, y)


def test_a_step_beyond_the_remaps_courant_limit_is_cut_back(shared_tmp):
    """The slide above on 2.5 mm elements (16 x 4) in 15 steps: a nominal Courant number of
    1.37, beyond the convection's 0.95 (section 4.2.2). Before the limit was enforced the
    re-maps ran anyway and the bump came out at 0.428 of its 0.3 rad (an overshoot of 43 %:
    the local scheme reaches past its cells' neighbours). Now such a step fails with its
    reason and is cut back, and the next increments stay below COURANT_MARGIN of the limit
    at the last step's slip rate: two refusals only (the first step, before any rate is
    known, and the last, which the stepping stretches to the end), every re-map within the
    limit, and the peak within 0.015 of 0.3 (a stable remap of this bump, σ = 1.2 cells,
    keeps 0.289–0.301 over 60–25 re-maps: a few per cent of diffusion, or of overshoot near
    the limit; past it, tens of per cent). The pull force is the film's A τ(v) to 1e-9 at
    every converged step (the mechanics of the test above). The probe remap_courant tells a
    user how close a step came: the Courant number of the re-map that followed each
    converged step (the same computation: to round-off)."""
    simulation, _ = sliding_bump(16, 4, 15)
    summary = simulation.run(shared_tmp / "courant", quiet=True)
    remapper = simulation.problem.sheet.remapper
    refused = [s for s in summary["steps"] if str(s["reason"]).startswith("REMAP_COURANT")]
    assert summary["status"] == "completed" and 1 <= len(refused) <= 2, len(refused)
    remapped = [r["courant"] for r in remapper.history]
    assert max(remapped) <= COURANT_LIMIT
    assert np.allclose([p["courant"] for p in probes(summary)], remapped, rtol=1e-12)
    peak = bump_peak(simulation)
    assert abs(peak - 0.3) < 0.015, peak
    forces = [p["force"] for p in probes(summary)]
    assert np.allclose(forces, 40.0 * 10.0 * film_traction(SLIDE / SLIDE_DURATION), rtol=1e-9)


def test_a_remapped_partial_ply_carries_its_edge(shared_tmp):
    """The slide above with ply 2 a partial ply, h where x < 20 and 1e-3 h beyond (a blank's
    edge inside a diaphragm), re-mapped after every step: its thickness is convected with its
    state. The ply's volume ∫ h dA changes by what the ledger says flowed in through the mesh
    boundary (the ghost ply's 1e-3 h) to round-off, 1e-12 relative; the edge moved with the
    material: the thickness is half-way (h/2) at x = 35 ± 2.5 mm (20 + the 15 mm slide, to
    half an element: the remap smears a jump over about one element); and the film's pull
    force is still A τ(v) (the film acts on the whole interface, ghost or not) to 1e-9."""
    slide, steps, duration, h = SLIDE, 15, SLIDE_DURATION, 0.2375
    raw = sliding_ply_scene(8, 2, steps, slide, duration,
                            partial={"where": "x < 20", "residual_thickness": 1e-3})
    simulation = Simulation(load_scene(None, raw=raw), COMM)
    summary = simulation.run(shared_tmp / "partial_slide", quiet=True)
    problem = simulation.problem
    ply, remapper = problem.sheet.plies[1], problem.sheet.remapper
    forces = [p["force"] for p in probes(summary)]
    assert np.allclose(forces, 40.0 * 10.0 * film_traction(slide / duration), rtol=1e-9)
    volumes = [record["totals"]["thickness"] for record in remapper.history]
    assert len(volumes) == steps
    for totals in volumes:
        balance = totals.new_integral - totals.old_integral - totals.inflow
        assert abs(balance[0]) < 1e-12 * abs(totals.old_integral[0])
    # the cell values by their midpoints' x (the two cells of a column alike)
    n = problem.num_owned_cells
    middle = _compat.cell_midpoints(problem.mesh)[:n]
    values = ply.thickness.x.array[_compat.dofmap_array(ply.thickness.function_space)[:n, 0]]
    pairs = sorted(p for rank in COMM.allgather(list(zip(middle[:, 0], values, strict=True)))
                   for p in rank)
    x, thickness = np.array(pairs).T / np.array([[1.0], [h]])
    # where the profile crosses h/2: rising where the ghost's inflow meets the slid ply (its
    # left end, 0 + 15 mm), falling at its edge (20 + 15 mm); measured 14.0 and 34.1 mm
    peak = int(np.argmax(thickness))
    rising = np.interp(0.5, thickness[:peak + 1], x[:peak + 1])
    falling = np.interp(-0.5, -thickness[peak:], x[peak:])
    assert abs(rising - 15.0) < 2.5 and abs(falling - 35.0) < 2.5, (rising, falling)
    assert thickness.max() > 0.9 and thickness[x > 37.0].max() < 0.25


def test_a_remapped_partial_ply_slides_against_its_held_ghost(shared_tmp):
    """The diaphragm's situation in the strip: ply 2 is partial (h where x < 20, 1e-3 h
    beyond), pulled by 2 mm in 2 steps where x < 10 and its ghost held where x > 30 (as the
    diaphragm holds its ghost plies to the upper diaphragm outside the blank), re-mapped after
    every step. The held ghost's slips against the sliding ply's strain the cells between, and
    the convection used to mix that strain into them re-map after re-map: the run gave up at
    λ = 0.26 (Newton's residual NaN). Now the cells that hold more ghost than ply are reset
    stress free in their current orientation at every re-map (remap.GHOST_FRACTION) and the
    slide completes. After it (s = 0, the top ply held: F(u) = P0) the ply's deformation is
    F_k = Ĝ⁻¹: in the ghost's cells Ĝ is the identity to round-off (the polar decomposition
    of the identity, 1e-12), in the pulled part (moved rigidly, x < 10) too (sums of exact
    identities and the convection's fluxes of them)."""
    slide, steps = 2.0, 2
    raw = sliding_ply_scene(8, 2, steps, slide, float(steps),
                            partial={"where": "x < 20", "residual_thickness": 1e-3})
    raw["bc"] = [raw["bc"][0],
                 {"where": "x < 10.01", "ply": 2, "fix": ["y"], "displacement": {"x": slide}},
                 {"where": "x > 29.99", "ply": 2, "fix": ["x", "y"]}]
    raw["probe"] = []
    simulation = Simulation(load_scene(None, raw=raw), COMM)
    summary = simulation.run(shared_tmp / "partial_held_ghost", quiet=True)
    assert summary["status"] == "completed"
    problem = simulation.problem
    ply, remapper = problem.sheet.plies[1], problem.sheet.remapper
    n = problem.num_owned_cells
    G = ply.G.x.array.reshape(-1, 9)[remapper.dg1].reshape(-1, 3, 3, 3)[:n, :, :2, :2]
    strain = np.abs(np.einsum("cvki,cvkj->cvij", G, G) - np.eye(2)).max(axis=(1, 2, 3))
    thickness = ply.thickness.x.array[_compat.dofmap_array(ply.thickness.function_space)[:n, 0]]
    ghost = thickness < GHOST_FRACTION * ply.spec["thickness"]
    pulled = _compat.cell_midpoints(problem.mesh)[:n, 0] < 10.0

    def largest(mask) -> float:
        return COMM.allreduce(float(strain[mask].max()) if mask.any() else 0.0, op=MPI.MAX)

    assert COMM.allreduce(int(ghost.sum()), op=MPI.SUM) >= 4     # x > 25: the ghost's cells
    assert largest(ghost) < 1e-12 and largest(pulled) < 1e-12, (largest(ghost),
                                                                 largest(pulled))


def test_a_partial_plys_field_probes_read_the_cells_its_material_holds():
    """A re-map moves a partial ply's edge over the mesh (its thickness is convected), so a
    probe's `where` in mesh coordinates no longer finds the ply: the re-mapped diaphragm's
    largest fibre stress "within the blank" was its ghost's, 520 MPa on the 200-cell blank
    at λ = 0.8, where the laminate's own cells held 18 MPa. The strip's ply 2 (partial:
    x < 20) is given the thickness of a ply whose edge has drawn in to x = 12 (as a re-map
    leaves it: h beyond, 1e-3 h) and a slip s_x = α x² (fibre strain 2αx, largest in the
    ghost); its fibre stress probes (all cells, and where x < 20) are the largest over the
    cells whose midpoint lies at x < 12, evaluated here directly (the same expression: to
    round-off, equal), and below the largest over all cells (the ghost's)."""
    probes = ({"name": "all", "type": "field_max", "field": "fibre_stress_1_ply2"},
              {"name": "blank", "type": "field_max", "field": "fibre_stress_1_ply2",
               "where": "x < 20"},
              {"name": "median", "type": "field_median", "field": "fibre_stress_1_ply2"})
    raw = sliding_ply_scene(8, 2, 1, 0.0, 1.0, probes=probes,
                            partial={"where": "x < 20", "residual_thickness": 1e-3})
    raw["probe"] = list(probes)             # (the scene's pull force needs a solved step)
    simulation = Simulation(load_scene(None, raw=raw), COMM)
    problem = simulation.problem
    ply = problem.sheet.plies[1]
    n = problem.num_owned_cells
    middle = _compat.cell_midpoints(problem.mesh)
    dofs = _compat.dofmap_array(ply.thickness.function_space)[:, 0]
    h = ply.spec["thickness"]
    ply.thickness.x.array[dofs] = np.where(middle[:len(dofs), 0] < 12.0, h, 1e-3 * h)
    x = ply.slip.function_space.tabulate_dof_coordinates()[:, 0]
    slip = ply.slip.x.array.reshape(len(x), -1)
    slip[:, 0] = 1e-5 * x ** 2
    problem.sheet.before_assembly()                     # the plies' displacements u + s
    values = simulation.probes.evaluate()
    expression = problem.field_expression("fibre_stress_1_ply2")
    cells = np.arange(n, dtype=np.int32)
    held = cells[middle[:n, 0] < 12.0]

    def largest(chosen) -> float:
        local = float(expression.eval(chosen).max()) if len(chosen) else -np.inf
        return COMM.allreduce(local, op=MPI.MAX)

    expected, everywhere = largest(held), largest(cells)
    assert everywhere > 1.5 * expected > 0.0, (everywhere, expected)
    assert values["all"] == pytest.approx(expected, rel=1e-12), (values, expected)
    assert values["blank"] == pytest.approx(expected, rel=1e-12), (values, expected)
    assert values["median"] <= expected


def test_a_remapped_plys_contour_follows_its_material(shared_tmp):
    """The slide with a contour probe on the strip's right edge (x = 40): ply 2 slides by
    −6 mm in 3 steps, re-mapped after each, so its material from the edge is at x = 34 and
    its slip is zero after every re-map. The contour of the top ply (held) stays at x = 40;
    ply 2's follows the edge's material through the re-maps (Remapper.follow): x = 34 and
    the edge's y unchanged, to round-off (the slide is uniform: every re-map moves the
    labels by exactly the step's 2 mm; 1e-12). Before, it reported the labels' x = 40."""
    raw = sliding_ply_scene(8, 2, 3, -6.0, 3.0,
                            probes=({"name": "edge", "type": "contour", "tag": "right"},))
    summary = Simulation(load_scene(None, raw=raw), COMM).run(shared_tmp / "contour_slide",
                                                              quiet=True)
    assert summary["status"] == "completed"
    last = [s for s in summary["steps"] if s["converged"]][-1]["profiles"]["edge"]
    top, ply2 = np.array(last["points_ply1"]), np.array(last["points_ply2"])
    assert np.allclose(top[:, 0], 40.0, atol=1e-12)
    assert np.allclose(ply2[:, 0], 34.0, atol=1e-12), ply2[:, 0]
    assert np.allclose(np.sort(ply2[:, 1]), np.sort(top[:, 1]), atol=1e-12)


def test_followed_points_stay_on_the_mesh():
    """A re-map moves followed material points by its slip d, tangentially: on the strip (flat,
    normal z) d = (−1, −1e-9, 1e-3) mm moves a point on the bottom edge (20, 0) and one inside
    (20, 5) by −1 mm along x; d's normal part is left out (it would lift them off the mesh)
    and the edge point, which the −1e-9 would push off the mesh, is put back on the edge:
    (19, 0, 0), and (19, 5 − 1e-9, 0) inside, to round-off (1e-12: sums of a uniform d)."""
    raw = sliding_ply_scene(8, 2, 1, 1.0, 1.0)
    problem = Simulation(load_scene(None, raw=raw), COMM).problem
    remapper, ply = problem.sheet.remapper, problem.sheet.plies[1]
    labels = remapper.follow(ply.index, "test", np.array([[20.0, 0.0, 0.0], [20.0, 5.0, 0.0]]))
    remapper.d.x.array.reshape(-1, 3)[:] = [-1.0, -1e-9, 1e-3]
    remapper._move_tracers(ply)                         # noqa: SLF001 (the re-map's step)
    expected = [[19.0, 0.0, 0.0], [19.0, 5.0 - 1e-9, 0.0]]     # inside, d's y part is its own
    assert np.allclose(labels, expected, rtol=0, atol=1e-12), labels - expected


def test_per_ply_fields_and_probe_names():
    """The fields a laminate writes (per ply _ply<k>, per interface) are exactly the names
    the probes accept as scalars, plus the vectors (fibre directions, slip, traction) that
    outputs split into components: checked on the forms, without compiling them."""
    raw = strip("ML_QTR_SRI", 0.5)
    raw["ply"] = [{}, {"angle": 45.0}, {}]
    scene = load_scene(None, raw=raw)
    fields = Simulation(scene, COMM).problem.fields()
    scalars = {name for name, (expr, _) in fields.items() if expr.ufl_shape == ()}
    vectors = {name for name, (expr, _) in fields.items() if expr.ufl_shape == (3,)}
    assert scalars == set(field_names(scene))
    assert vectors == {f"fibre_direction_{f}_ply{k}" for f in (1, 2) for k in (1, 2, 3)} | {
        f"{v}_ply{k}" for v in ("slip", "interface_traction") for k in (1, 2)}
    assert {"principal_stress_2_ply3", "shear_angle_ply2", "slip_magnitude_ply2"} <= scalars


# -- g. partial plies (diaphragm forming, demos/diaphragm_forming.py) -----------------------------

def test_partial_ply_in_planar_tension(shared_tmp):
    """A partial ply carries its residual thickness factor f outside `where`: a 10 x 4 mm strip
    of two Mooney–Rivlin plies (the diaphragm rubber of demos/diaphragm_forming.toml, so that
    the kernels are the demo's), ply 1 of 1 mm everywhere, ply 2 of 0.5 mm in y < 2 and
    f = 0.25 of it in y > 2, stretched to λ = 1.2 in x, the long edges free (uniaxial tension;
    ply 2's slip held at the ends). Both halves are of the same incompressible law, so they
    contract alike whatever their thickness, λ2 = λ3 = λ^-1/2: the state is homogeneous and
    the membrane stress σ11 = g1 (λ² − 1/λ) + g2 (1/λ² − λ) (g1 = 2 C10, g2 = −2 C01); the
    clamp force is σ11 (h λ3)(W λ2) = σ11 h W/λ summed over the parts, ply 2's own force (its
    slip's reaction) σ11 (0.5/λ)(2 + 2 f)."""
    rubber = tomllib.loads((Path(load_demo("dome_forming").SCENE).parent
                            / "diaphragm_forming.toml").read_text())["ply"][0]["materials"]
    f, stretch = 0.25, 1.2
    raw = {"mesh": {"geometry": "rectangle", "params": {"width": 10.0, "height": 4.0,
                                                        "nx": 2, "ny": 2}},
           "kinematics": {"kind": "membrane", "thickness": 1.0},
           "element": {"type": "ML_QTR_CMF"}, "material": rubber,
           "ply": [{"materials": rubber, "thickness": 1.0},
                   {"materials": rubber, "thickness": 0.5, "where": "y < 2",
                    "residual_thickness": f}],
           "laminate": {"friction": "none"},
           "bc": [{"where": "z < 1", "fix": ["z"]}, {"tag": "left", "fix": ["x"]},
                  {"tag": "right", "displacement": {"x": 10.0 * (stretch - 1)}},
                  {"point": [0.0, 0.0], "fix": ["y"]},
                  {"point": [0.0, 0.0], "ply": 2, "fix": ["x", "y"]},
                  *({"tag": t, "ply": 2, "fix": ["x"]} for t in ("left", "right"))],
           "steps": {"count": 2, "duration": 1.0},
           "solver": {"eps_u": 1e-12, "eps_d": 1e-12}, "output": QUIET,
           "probe": [{"name": "f", "type": "reaction", "tag": "right", "component": "x"},
                     {"name": "f2", "type": "reaction", "tag": "right", "component": "x",
                      "ply": 2},
                     {"name": "h2", "type": "field_max", "field": "thickness_ply2",
                      "where": "y > 2"}]}
    last = probes(run_raw(raw, shared_tmp / "partial"))[-1]
    C10, C01 = rubber[0]["C10"], rubber[0]["C01"]
    g1, g2 = 2.0 * C10, -2.0 * C01
    sigma = g1 * (stretch ** 2 - 1.0 / stretch) + g2 * (stretch ** -2 - stretch)
    total = sigma / stretch * (1.0 * 4.0 + 0.5 * (2.0 + 2.0 * f))
    ply2 = sigma / stretch * 0.5 * (2.0 + 2.0 * f)
    # the P2 plies represent the homogeneous state exactly: what is left is Newton's tolerance
    # (1e-12) and round-off in the sums over the clamp's nodes, so 1e-9 relative
    assert last["f"] == pytest.approx(total, rel=1e-9)
    assert last["f2"] == pytest.approx(ply2, rel=1e-9)
    # the ghost part's current thickness: f h λ3 = f h λ^-1/2 (homogeneous: round-off and
    # Newton's tolerance)
    assert last["h2"] == pytest.approx(f * 0.5 / math.sqrt(stretch), rel=1e-9)


def test_the_extrapolating_predictor_continues_a_remapped_slip(shared_tmp):
    """A re-map sets the slips back to zero (the material moved on by s_k); the state before
    is then −s_k in the new labels (Laminate.relabelled, CommittedState.keep), so that the
    extrapolating predictor starts the next step from the last step's slip. Ply 2 of the
    sliding strip is slid 15 mm in 3 equal steps: the prediction of a fourth equal step is
    the 5 mm a step along x at every node (the converged slip, prescribed: round-off of the
    secant's two subtractions, 1e-12 of 5 mm); with the slips predicted zero, as before, the
    prediction was 0 and every step of a steadily sliding ply started from rest."""
    raw = sliding_ply_scene(8, 2, 3, SLIDE, SLIDE_DURATION)
    raw["steps"]["predictor"] = "extrapolate"
    simulation = Simulation(load_scene(None, raw=raw), COMM)
    assert simulation.run(shared_tmp, quiet=True)["status"] == "completed"
    problem = simulation.problem
    slip = problem.sheet.plies[1].slip
    assert np.all(slip.x.array == 0.0)                   # re-mapped: zero after the commit
    problem.set_load_factor(problem.committed_load_factor + 1.0 / 3.0)
    problem.predict()
    predicted = slip.x.array.reshape(-1, 3)
    error = np.abs(predicted - [SLIDE / 3.0, 0.0, 0.0]).max(initial=0.0)
    assert COMM.allreduce(float(error), op=MPI.MAX) <= 1e-12 * SLIDE, error


def test_a_ply_remapped_once_its_slips_reach_a_courant_number(shared_tmp):
    """`laminate.remap_courant = 0.5`: the slips accumulate until their Courant number reaches
    0.5, then the ply is re-mapped. The bump slid 15 mm in 60 steps (0.17 a step) is re-mapped
    at every third step: 20 re-maps of 0.51, each within the limit, not 60; the film's pull
    force stays A τ(v) to 1e-9 at every step (the rate is the step's own slip, whatever has
    accumulated before it); the bump arrives where the ply took it (within an element of (25,
    5)) with a higher peak than the every-step re-map's (fewer re-maps diffuse less). A value
    beyond 0.85 is a scene error naming the field."""
    def slide(threshold: float):
        raw = sliding_ply_scene(8, 2, 60, SLIDE, SLIDE_DURATION)
        raw["laminate"]["remap_courant"] = threshold
        simulation = Simulation(load_scene(None, raw=raw), COMM)
        misalign_ply(simulation.problem, bump_angle)
        summary = simulation.run(shared_tmp / f"slide{threshold}", quiet=True)
        assert summary["status"] == "completed"
        return simulation, summary

    every, _ = slide(0.0)
    sparse, summary = slide(0.5)
    remapped = [r["courant"] for r in sparse.problem.sheet.remapper.history]
    assert len(every.problem.sheet.remapper.history) == 60 and len(remapped) == 20, \
        len(remapped)
    assert all(0.5 <= c <= COURANT_LIMIT for c in remapped), remapped
    forces = [p["force"] for p in probes(summary)]
    assert np.allclose(forces, 40.0 * 10.0 * film_traction(SLIDE / SLIDE_DURATION), rtol=1e-9)
    # fewer re-maps, less diffusion (measured: 0.257 against 0.241 of the bump's 0.3; at a
    # Courant number of 0.17 the second-order scheme smears more per distance than at 0.51),
    # and no overshoot
    peaks = bump_peak(sparse), bump_peak(every)
    assert peaks[1] < peaks[0] <= 0.3, peaks
    assert bump_position(sparse) <= 5.0 and bump_position(every) <= 5.0
    raw = sliding_ply_scene(8, 2, 60, SLIDE, SLIDE_DURATION)
    raw["laminate"]["remap_courant"] = 0.9
    with pytest.raises(SceneError) as caught:
        load_scene(None, raw=raw)
    assert caught.value.field == "laminate.remap_courant"
