"""The laminate's cost against its ply count (fibre_dolfinx/laminate/element.py, "Compile
cost"): the plies built alike share one compiled form per part (`_compat.Template`), so the set-up
compiles as many forms for six plies as for three, and the iterates are those of every ply's
forms compiled on their own (the reference path, `FUSED_PLIES = False`) and of the code before;
the forms in the plies' displacements u + s_k and the relative slips ("ply variables") add no
block to the displacement's row per ply."""

import copy

import dolfinx.jit
import numpy as np
import ufl
from util import COMM, run_raw

from fibre_dolfinx.core import _compat
from fibre_dolfinx.laminate import element
from fibre_dolfinx.runner import Simulation
from fibre_dolfinx.scene import load_scene
from fibre_dolfinx.solving.assembly import Assembly
from fibre_dolfinx.studies.laminate_tables import FILM, GLASS_PPS  # tables 4.1, 4.2 (inputs)

ANGLES = [0.0, 45.0, 90.0, 30.0, -45.0, 60.0]


def laminate(plies: int) -> dict:
    """A 10 x 10 mm strip of `plies` glass/PPS plies (ML_QTR_CMF, the film of table 4.2, the
    CMF strains condensed: the dome's element), every ply clamped at y = 0, the top ply pulled
    at y = 10 at a constant speed: the film shears the others along."""
    return {"mesh": {"geometry": "rectangle", "params": {"width": 10.0, "height": 10.0,
                                                         "nx": 2, "ny": 2}},
            "kinematics": {"kind": "membrane", "thickness": 0.95 / plies},
            "element": {"type": "ML_QTR_CMF", "assumed_strain": "condensed"},
            "material": copy.deepcopy(GLASS_PPS), "laminate": {"friction": FILM},
            "ply": [{"angle": a} for a in ANGLES[:plies]],
            "bc": [{"where": "z < 1", "fix": ["z"]}, {"tag": "bottom", "fix": ["x", "y"]},
                   {"tag": "top", "fix": ["x"], "displacement": {"y": 0.5}},
                   {"tag": "bottom", "ply": list(range(2, plies + 1)), "fix": ["x", "y"]}],
            "steps": {"count": 2, "duration": 1.0},
            "solver": {"eps_u": 1e-10, "eps_d": 1e-10},
            "output": {"fields": False, "plots": False},
            "probe": [{"name": "fy", "type": "reaction", "tag": "top", "component": "y"}]}


def compiled_forms(plies: int, monkeypatch, fused: bool = True) -> int:
    """The UFL forms handed to FFCx (JIT calls, cached or not) by a laminate's set-up: the
    problem, its compiled forms, one condensation and one assembly of residual and Jacobian."""
    calls = {"forms": 0}
    original = dolfinx.jit.ffcx_jit

    def counting(comm, ufl_object, *args, **kwargs):
        calls["forms"] += isinstance(ufl_object, ufl.Form)
        return original(comm, ufl_object, *args, **kwargs)

    monkeypatch.setattr(element, "FUSED_PLIES", fused)
    with monkeypatch.context() as patch:
        patch.setattr(dolfinx.jit, "ffcx_jit", counting)
        problem = Simulation(load_scene(None, raw=laminate(plies)), COMM).problem
        assembly = Assembly(problem.residuals, problem.unknowns, problem.jacobian, [],
                            variables=problem.variables)
        problem.before_assembly()
        problem.condense()
        b = _compat.create_vector_from_maps(assembly.maps)
        assembly.internal(b, assembly.maps)
        A = assembly.create_matrix()
        assembly.matrix(A, [])
        A.destroy()
        b.destroy()
    return calls["forms"]


def test_set_up_compiles_independent_of_ply_count(monkeypatch):
    """Three and six plies: the same number of compiled forms (ply 1, ply k > 1, the
    interfaces from ply 1 and between plies k > 1, their condensations, the zero blocks: counts,
    not times), where every ply's own forms (the reference path) compile more for four plies
    than for three (so the count sees a per-ply form)."""
    three, six = compiled_forms(3, monkeypatch), compiled_forms(6, monkeypatch)
    assert three == six and three > 0, (three, six)
    own_three = compiled_forms(3, monkeypatch, fused=False)
    own_four = compiled_forms(4, monkeypatch, fused=False)
    assert own_four > own_three > three, (own_three, own_four, three)


def jacobian_blocks(plies: int) -> list[tuple[int, int]]:
    """(row, column) of every compiled block the laminate's Jacobian assembles (per rule)."""
    problem = Simulation(load_scene(None, raw=laminate(plies)), COMM).problem
    assembly = Assembly(problem.residuals, problem.unknowns, problem.jacobian, [],
                        variables=problem.variables)
    return [(i, j) for i, j, _ in assembly.J_entries]


def test_a_ply_adds_its_own_blocks_and_none_to_the_displacement():
    """In the plies' displacements d_k = u + s_k and the interfaces' relative slips w_k
    (element.py, "ply variables") a ply k > 1 adds 9 blocks, counted from the forms: its
    material work in row d_k and columns d_k, ε̄_1, ε̄_2 (3), its two CMF constraints in rows ε̄
    and columns d_k, ε̄ (4), its interface to the ply above in row w_k and columns u, w_k (2);
    in the slips' variables it was 20 (the material in rows u and s_k, columns u, s_k, ε̄_1,
    ε̄_2: 8; the constraints with a column of u: 6; the film in rows s_k, s_{k−1} and columns
    u, s_k, s_{k−1}: 6). The displacement's row keeps ply 1's material blocks alone: 3 for 3
    plies as for 6 (in the slips' variables 4 more per ply)."""
    three, six = jacobian_blocks(3), jacobian_blocks(6)
    assert len(six) - len(three) == 3 * 9, (len(three), len(six))
    row_u = [sum(1 for i, _ in blocks if i == 0) for blocks in (three, six)]
    assert row_u == [3, 3], row_u


def histories(summary: dict) -> list[list[float]]:
    return [[it["residual_norm"] for it in step["iterations"]] for step in summary["steps"]]


#: the Newton residual norms of laminate(4), two steps, from the code before the plies shared
#: their compiled forms (every ply's forms compiled on their own, every rule's block array
#: assembled apart), computed on 2 ranks by this file's `laminate` and `histories`
BEFORE = [[0.4330127018922193, 8.81830207754571, 1.563440821528649, 0.3477100276622336,
           0.007296616888568937, 2.8720789258227973e-05, 4.122699726548573e-11,
           1.309509488318441e-12],
          [0.45400289945626376, 5.689091158939153, 1.22265286651429, 0.4471167916264373,
           0.010158526628443364, 6.557658917828339e-05, 1.7369547194973195e-10,
           1.9714389642248874e-12]]


def test_iterates_are_those_of_every_ply_on_its_own(monkeypatch, shared_tmp):
    """Four plies (two of them instances of ply 2's compiled forms, two interfaces instances of
    the second's): every Newton residual norm of two steps equals that of every ply's forms
    compiled on their own, and that of the code before (BEFORE), to round-off.

    Round-off bound: the shared and the own forms are the same FFCx kernels (one signature, one
    compiled module) called on the same coefficients in the same order, so the two runs here
    are equal but for the order of the summation of off-rank entries in the matrix (one flush
    per Jacobian now, one per rule's array before; on 1 rank they are bitwise equal). BEFORE
    was assembled in the slips' variables, these runs in the plies' displacements u + s_k and
    the relative slips (element.py, "ply variables"): the same element matrices, each summed
    into Newton's Jacobian by the PtAP with T·P instead of assembled into four or six blocks
    (signs exact), and u + s_k formed once more in floating point (its round-off ≤ 2.2e-16 |u|,
    below the slips' own): in every
    case each entry is a sum of at most ~100 element contributions of magnitude ≤ the step's
    largest residual r_max, so its round-off is ≤ 100 · 2.2e-16 · r_max ≈ 2e-14 r_max, and Newton's
    quadratic convergence damps what an iteration carries over (measured against BEFORE on 2
    ranks: 6e-13 r_max at most); 1e-10 r_max is far above that and far below the change a
    wrong coefficient makes (another ply's angle or thickness changes the second norm in its
    leading digits)."""
    fused = histories(run_raw(laminate(4), shared_tmp / "fused"))
    monkeypatch.setattr(element, "FUSED_PLIES", False)
    own = histories(run_raw(laminate(4), shared_tmp / "own"))
    for reference in (own, BEFORE):
        assert [len(h) for h in fused] == [len(h) for h in reference], (fused, reference)
        for ours, theirs in zip(fused, reference, strict=True):
            assert np.allclose(ours, theirs, rtol=0.0, atol=1e-10 * max(theirs)), (ours, theirs)
