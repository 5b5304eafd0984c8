"""The forming results a user reads, audited (docs/forming.md, "What the forming results mean"):
the fibre stress of a multi-field element is its assumed strain's, not the largest Gauss-point
value of a distorted cell; a laminate without inter-ply friction writes its fields; the
multi-field element's assumed strains condensed cell by cell converge quadratically, and the
diaphragm scene's element does in a laminate whose film drags a ply along."""

import copy
import math

import numpy as np
import pytest
from mpi4py import MPI
from util import COMM, make_problem, run_raw, set_displacement

from fibre_dolfinx.core import _compat
from fibre_dolfinx.outputs.step_files import read_steps
from fibre_dolfinx.spaces.elements import quadrature_points

E_FIBRE = 4.0e4          # MPa
QUIET = {"fields": False, "plots": False}


def cmf_sheet(element: str = "QTR_CMF", ply: bool = False) -> dict:
    """A 0/90 membrane on a 2 x 2 crossed mesh, fibres along x and y."""
    fibres = [{"law": "elastic_fibre", "volume_fraction": 0.25, "modulus": E_FIBRE,
               "angle": a} for a in (0.0, 90.0)]
    bulk = {"law": "elastic_isotropic", "volume_fraction": 0.5, "modulus": 10.0,
            "poisson": 0.0}
    raw = {"mesh": {"geometry": "rectangle",
                    "params": {"width": 10.0, "height": 10.0, "nx": 2, "ny": 2,
                               "pattern": "crossed"}},
           "kinematics": {"kind": "membrane", "thickness": 1.0},
           "element": {"type": element}, "material": [*fibres, bulk],
           "bc": [{"where": "z < 1", "fix": ["z"]}, {"tag": "left", "fix": ["x", "y"]}],
           "output": QUIET}
    if ply:
        raw["ply"] = [{"thickness": 1.0}]
    return raw


@pytest.mark.parametrize("element, field", [("QTR_CMF", "fibre_stress_1"),
                                            ("ML_QTR_CMF", "fibre_stress_1_ply1")])
def test_the_element_fibre_stress_is_its_assumed_strains(element, field):
    """A quadratic displacement whose fibre strain varies inside every cell (the element's
    modes that its one constraint per family does not see) and a given assumed strain ε̄: the
    fibre stress output is (ρ/ρ0) E ε̄ (1 + 2ε̄) at every quadrature point, as the closed form
    of the elastic fibre says; before, the local stretch ℓ² of the distortion multiplied it
    (dome diagnosis: +34 % at one Gauss point). Round-off of one expression: 1e-12."""
    problem = make_problem(cmf_sheet(element, ply=element.startswith("ML_")))
    set_displacement(problem, lambda x: np.stack([0.02 * x[1] ** 2 - 0.01 * x[0] * x[1],
                                                  0.015 * x[0] ** 2, 0 * x[0]]))
    sheet = problem.sheet
    strains = (sheet.assumed_strain if element == "QTR_CMF"
               else sheet.plies[0].assumed_strain)
    eps_bar = 1.5e-3
    for e in strains.values():
        e.x.array[:] = eps_bar
    if element.startswith("ML_"):
        sheet.before_assembly()                 # the ply's displacement u + s
    expr, degree = problem.fields()[field]
    points = quadrature_points(problem.mesh_data.cell_type, degree)
    values = _compat.expression(expr, points).eval(
        np.arange(problem.num_owned_cells, dtype=np.int32))
    # the membrane keeps its volume: ρ/ρ0 = 1 (kinematics.rho_ratio of a membrane)
    expected = E_FIBRE * eps_bar * (1.0 + 2.0 * eps_bar)
    error = COMM.allreduce(float(np.abs(values - expected).max()) if values.size else 0.0,
                           op=MPI.MAX)
    assert error < 1e-12 * expected
    # the local stretch does vary: the old output (â·σ·â) spread by more than 10 % here
    law = next(iter(strains))
    kin = problem.kin if element == "QTR_CMF" else sheet.plies[0].kin
    fibre = law.kinematics(kin)
    stretch = _compat.expression(fibre.ell ** 2, points).eval(
        np.arange(problem.num_owned_cells, dtype=np.int32))
    spread = COMM.allreduce(float(np.ptp(stretch)) if stretch.size else 0.0, op=MPI.MAX)
    assert spread > 0.1


def test_a_laminate_without_friction_writes_its_fields(tmp_path_factory):
    """laminate.friction = "none" with field output: the interface traction is a zero field
    (it was a Python float, which the field writer could not take: AttributeError)."""
    out = tmp_path_factory.mktemp("nofriction") if COMM.rank == 0 else None
    out = COMM.bcast(None if out is None else str(out), root=0)
    raw = cmf_sheet("ML_QTR_CMF")
    raw["ply"] = [{"thickness": 0.5}, {"thickness": 0.5, "angle": 45.0}]
    raw["laminate"] = {"friction": "none"}
    raw["bc"] += [{"tag": "left", "ply": 2, "fix": ["x", "y"]},
                  {"tag": "right", "displacement": {"x": 0.1}},
                  {"tag": "right", "ply": 2, "fix": ["x", "y"]}]
    raw["steps"] = {"count": 1}
    raw["output"] = {"fields": True, "plots": False}
    summary = run_raw(raw, out)
    assert summary["status"] == "completed"
    if COMM.rank == 0:
        fields = read_steps(f"{out}/fields.xdmf")[-1]["fields"]
        traction = fields["interface_traction_magnitude_ply1"]
        # sqrt(0 + RATE_FLOOR²) = 1e-50: nothing but the floor that keeps the root smooth
        assert np.max(np.abs(traction)) <= 1e-49 and traction.size > 0


def test_condensed_assumed_strains_converge_quadratically(tmp_path_factory):
    """QTR_CMF with the assumed strains condensed, one step of the 0/90 sheet clamped at its
    left edge, its right edge moved by (0.3, 2) mm (fibre stretch and a large rotation of the
    free fibres): Newton converges quadratically, the power n of eq. C.23 ≥ 1.8 once
    ε_u < 1e-3 (and above round-off)."""
    out = tmp_path_factory.mktemp("condensed") if COMM.rank == 0 else None
    out = COMM.bcast(None if out is None else str(out), root=0)
    raw = cmf_sheet("QTR_CMF")
    raw["element"]["assumed_strain"] = "condensed"
    raw["bc"] += [{"tag": "right", "displacement": {"x": 0.3, "y": 2.0}}]
    raw["steps"] = {"count": 1}
    raw["solver"] = {"eps_u": 1e-12, "eps_d": 1e-12}
    summary = run_raw(raw, out)
    iterations = summary["steps"][-1]["iterations"]
    eps = [it["eps_u"] for it in iterations if it["eps_u"] is not None]
    # the powers of the pairs above round-off (ε_u stops at ~2e-15 here: 1e-13 leaves a
    # factor 50, so that a pair that ends in round-off does not count as linear)
    powers = [math.log(b) / math.log(a) for a, b in zip(eps, eps[1:], strict=False)
              if a < 1e-3 and b > 1e-13]
    assert summary["status"] == "completed" and eps[-1] <= 1e-12
    assert powers and min(powers) >= 1.8, eps


def test_the_diaphragm_scenes_element_converges_quadratically_in_a_sliding_laminate(
        tmp_path_factory):
    """The element of demos/diaphragm_forming.toml, resolved as that scene resolves it (it has
    tools: `auto` condenses), on a 10 x 10 mm strip of two glass/PPS plies (0/45, table 4.1)
    with the film of table 4.2 between them: both clamped at y = 0, the top ply pulled 0.5 mm
    along y in one step, so that the film drags the second ply along and its slip takes
    large Newton steps. ε_u falls at every iterate and the power n of eq. C.23 is ≥ 1.8 once
    ε_u < 1e-3. With the strains condensed it was not (measured, 1 rank: ε_u 9.2e-3, 4.8e-4,
    2.9e-3, 2.3e-5, 1.0e-5, 4.2e-8, 2.0e-11, 7.4e-16; powers 0.77-1.47), the Newton that gave
    up on the default-size diaphragm near its end (docs/laminates.md, "Why the default-size
    diaphragm gave up"); iterated 2.9e-3, 3.5e-5, 4.3e-9, 2.1e-14."""
    from util import demo_raw

    from fibre_dolfinx.studies.laminate_tables import FILM, GLASS_PPS

    scene = demo_raw("diaphragm_forming.toml")
    assert scene["tool"], "the rule below is auto's with tools"
    element = dict(scene["element"])
    if element.get("assumed_strain", "auto") == "auto":
        element["assumed_strain"] = "condensed"           # auto with tools (spaces/elements)
    out = tmp_path_factory.mktemp("sliding") if COMM.rank == 0 else None
    out = COMM.bcast(None if out is None else str(out), root=0)
    raw = {"mesh": {"geometry": "rectangle", "params": {"width": 10.0, "height": 10.0,
                                                         "nx": 2, "ny": 2}},
           "kinematics": {"kind": "membrane", "thickness": 0.475},
           "element": element, "material": copy.deepcopy(GLASS_PPS),
           "laminate": {"friction": FILM}, "ply": [{"angle": 0.0}, {"angle": 45.0}],
           "bc": [{"where": "z < 1", "fix": ["z"]}, {"tag": "bottom", "fix": ["x", "y"]},
                  {"tag": "top", "fix": ["x"], "displacement": {"y": 0.5}},
                  {"tag": "bottom", "ply": [2], "fix": ["x", "y"]}],
           "steps": {"count": 1, "duration": 1.0},
           "solver": {"eps_u": 1e-13, "eps_d": 1e-13}, "output": QUIET}
    summary = run_raw(raw, out)
    assert summary["status"] == "completed"
    eps = [it["eps_u"] for it in summary["steps"][-1]["iterations"][1:]]
    # monotone down to 1e-12 (below it the 72 GPa fibres' forces cancel to round-off: the
    # floor is 2e-16 here, and ε_u ~1e-14 already sits in its reach)
    above = [e for e in eps if e > 1e-12]
    assert all(b < a for a, b in zip(above, above[1:], strict=False)), eps
    # the pairs that end above 1e-10 (a millionfold above the floor), once ε_u < 1e-3
    powers = [math.log(b) / math.log(a) for a, b in zip(eps, eps[1:], strict=False)
              if a < 1e-3 and b > 1e-10]
    assert powers and min(powers) >= 1.8, eps


@pytest.mark.parametrize("element", ["QTR", "SQTR"])
def test_contact_holds_every_node_that_carries_the_surface(element, tmp_path_factory):
    """The strip wrapped over the cylinder (demos/contact_strip_cylinder.toml) on 10 mm
    quadratic elements: the chord of two nodes on the R = 100 mm arc sags h²/8R = 0.125 mm
    (12.5 % of the thickness) into it. QTR's mid-edge nodes are contact nodes: every node's
    gap is within the penalty rule's 1 % of the thickness (before, the free mid-edge nodes
    followed the tension into the cylinder). SQTR's mid-edge nodes lie on their corners'
    chord out of the plane: they cannot be held, and are not (their sag is the chord's);
    its corners are held to the same 1 %."""
    from util import DEMOS, demo_raw

    from fibre_dolfinx.runner import Simulation
    from fibre_dolfinx.scene import load_scene

    out = tmp_path_factory.mktemp("nodes") if COMM.rank == 0 else None
    out = COMM.bcast(None if out is None else str(out), root=0)
    raw = demo_raw("contact_strip_cylinder.toml")
    raw["mesh"]["params"].update(nx=20, pattern="crossed")
    raw["element"] = {"type": element}
    raw["output"] = QUIET
    simulation = Simulation(load_scene(DEMOS / "scene.toml", raw=raw), COMM)
    summary = simulation.run(out, quiet=True)
    assert summary["status"] == "completed"
    problem = simulation.problem
    contact = problem.contacts.contacts[0]
    # the contact nodes' own gaps (the corners; every node of QTR), from the last update
    n_contact = contact.gap_k.function_space.dofmap.index_map.size_local
    worst_contact = COMM.allreduce(float(np.max(-contact.gap_k.x.array[:n_contact],
                                                initial=0.0)), op=MPI.MAX)
    # every node of the displacement, against the mean contact face offset (the strip's
    # thickness changes by 2 %, 0.01 mm: a tenth of the penalty's tolerance)
    V = problem.V
    n_owned = V.dofmap.index_map.size_local
    x = V.tabulate_dof_coordinates()[:n_owned] + problem.u.x.array.reshape(-1, 3)[:n_owned]
    offset = COMM.allreduce(float(np.sum(contact.offset[:n_contact])), op=MPI.SUM) / \
        COMM.allreduce(n_contact, op=MPI.SUM)
    gap = contact.tool.surface(contact.time).closest(x).gap - offset
    worst_all = COMM.allreduce(float(np.max(-gap, initial=0.0)), op=MPI.MAX)
    tolerance = 0.01 * 1.0 * (1 + 1e-9)          # penetration_tolerance × thickness
    assert worst_contact <= tolerance
    if element == "QTR":
        assert worst_all <= 1.5 * tolerance      # the mean offset: 0.1 % of t off at a node
    else:
        assert 0.5 * 0.125 < worst_all < 2 * 0.125       # the chord's sag, not held


@pytest.mark.parametrize("element, pattern, bound", [("LTR", "right", 1e-12),
                                                     ("QUAD", "quad", 1e-12),
                                                     ("QTR", "right", 1e-4)])
def test_aligned_elements_on_a_developable_surface(element, pattern, bound, tmp_path_factory):
    """A 0/90 strip (fibre/bulk 4000/0.2 MPa, the drape's fabric, bulk ν = 0) aligned with its
    mesh, wrapped over a cylinder and stretched along x (demos/contact_strip_cylinder.toml):
    the generators along y stay straight lines of their length, so the pin-jointed answer has
    no y-fibre strain, whatever the x-fibres carry. Flat facets (LTR, QUAD: the bilinear quad
    on a cylinder is planar) reproduce it to round-off, 1e-12 of the applied x-fibre strain
    (measured 1e-19). QTR's curved elements leave 4e-5 of it, the same on 20, 40 and 80
    elements along the strip (with corner-only contact its free mid-edge nodes sank into the
    cylinder: 0.27). So an aligned QUAD does not lock in single curvature: its drape fibre
    stresses come from double curvature (docs/forming.md, "The aligned QUAD")."""
    from util import DEMOS, demo_raw

    from fibre_dolfinx.runner import Simulation
    from fibre_dolfinx.scene import load_scene

    out = tmp_path_factory.mktemp("developable") if COMM.rank == 0 else None
    out = COMM.bcast(None if out is None else str(out), root=0)
    raw = demo_raw("contact_strip_cylinder.toml")
    raw["mesh"]["params"].update(nx=20, ny=2, pattern=pattern)
    raw["element"] = {"type": element}
    raw["material"] = [{"law": "elastic_isotropic", "volume_fraction": 0.5, "modulus": 0.2,
                        "poisson": 0.0},
                       *({"law": "elastic_fibre", "volume_fraction": 0.25, "modulus": 4000.0,
                          "angle": a} for a in (0.0, 90.0))]
    raw["probe"] = [{"name": f"{f}{k}", "type": f"field_{f}", "field": f"fibre_strain_{k}"}
                    for f in ("max", "min") for k in (1, 2)]
    raw["output"] = QUIET
    summary = Simulation(load_scene(DEMOS / "scene.toml", raw=raw), COMM).run(out, quiet=True)
    probes = summary["steps"][-1]["probes"]
    applied = probes["min1"]
    assert summary["status"] == "completed" and applied > 0.02
    assert max(abs(probes["max2"]), abs(probes["min2"])) <= bound * applied


def test_the_contour_probe_measures_an_ellipse():
    """The contour probe on a quarter disc (R = 50 mm, the dome's builder) moved by the affine
    map x → (1.1 x, 0.9 y): its rim is the ellipse r(θ)² = (1.1 R cos θ)² + (0.9 R sin θ)², so
    at the rim nodes the measures are numpy's of that closed form: the mean radius, the largest
    deviation from it, r_max − r_min at 0° and 90°, and against a given circle of 50 mm the
    largest |r − 50| = 5 mm. Round-off: 1e-12 mm."""
    from fibre_dolfinx.outputs.contour import Contour

    raw = {"mesh": {"geometry": "disc", "params": {"radius": 50.0, "elements": 30}},
           "kinematics": {"kind": "membrane", "thickness": 1.0},
           "material": [{"law": "elastic_isotropic", "volume_fraction": 1.0, "modulus": 1.0,
                         "poisson": 0.0}],
           "bc": [{"where": "z < 1", "fix": ["z"]}], "output": QUIET}
    problem = make_problem(raw)
    set_displacement(problem, lambda x: np.stack([0.1 * x[0], -0.1 * x[1], 0 * x[0]]))
    spec = {"name": "rim", "tag": "rim", "reference_radius": 50.0}
    measures = Contour("probe[0]", spec, problem).evaluate()
    X = np.concatenate(COMM.allgather(Contour("probe[0]", spec, problem).reference_points))
    theta = np.arctan2(X[:, 1], X[:, 0])
    r = np.hypot(1.1 * 50.0 * np.cos(theta), 0.9 * 50.0 * np.sin(theta))
    assert measures["rim_radius_mm"] == pytest.approx(r.mean(), abs=1e-12)
    assert measures["rim_deviation_mm"] == pytest.approx(np.abs(r - r.mean()).max(), abs=1e-12)
    assert measures["rim_range_mm"] == pytest.approx(10.0, abs=1e-12)     # 55 − 45 mm
    assert measures["rim_reference_deviation_mm"] == pytest.approx(5.0, abs=1e-12)
    assert measures["rim_angle_of_max_deg"] == pytest.approx(0.0, abs=1e-9)
    assert measures["rim_angle_of_min_deg"] == pytest.approx(90.0, abs=1e-9)


def test_the_stabilisation_stiffens_only_the_modes(tmp_path_factory):
    """element.stabilisation = α adds ½ α ν E ∫ (ε_f(u) − ε̄)² dV per multi-field family.
    Where the fibre strain is constant in every cell it is zero: the homogeneous biaxial
    stretch of the 0/90 sheet gives the same reaction with α = 0.1 as without (to Newton's
    tolerance, 1e-9 of the force); where the strain varies in a cell it stores energy: the quadratic
    field of the fibre-stress test above, whose cell means the constraint takes, gets a
    residual α ν E ∫ (ε − ε̄) δε that vanishes with α = 0 and grows linearly in α (the ratio of
    the norms for α = 0.2 and 0.1 is 2 to round-off)."""
    forces = []
    for alpha in (0.0, 0.1):
        out = tmp_path_factory.mktemp(f"stab{alpha}") if COMM.rank == 0 else None
        out = COMM.bcast(None if out is None else str(out), root=0)
        raw = cmf_sheet("QTR_CMF")
        raw["element"]["stabilisation"] = alpha
        # biaxial: both families strained (a family at zero strain has no relative ε_d)
        raw["bc"] = [{"where": "z < 1", "fix": ["z"]}, {"tag": "left", "fix": ["x"]},
                     {"tag": "bottom", "fix": ["y"]},
                     {"tag": "right", "displacement": {"x": 0.05}},
                     {"tag": "top", "displacement": {"y": 0.02}}]
        raw["steps"] = {"count": 1}
        raw["probe"] = [{"name": "f", "type": "reaction", "tag": "right", "component": "x"}]
        forces.append(run_raw(raw, out)["steps"][-1]["probes"]["f"])
    assert forces[1] == pytest.approx(forces[0], rel=1e-9) and abs(forces[0]) > 1.0

    norms = []
    for alpha in (0.0, 0.1, 0.2):
        raw = cmf_sheet("QTR_CMF")
        raw["element"]["stabilisation"] = alpha
        problem = make_problem(raw)
        set_displacement(problem, lambda x: np.stack([0.02 * x[1] ** 2 - 0.01 * x[0] * x[1],
                                                      0.015 * x[0] ** 2, 0 * x[0]]))
        problem.condense()                     # ε̄ = the cell means: the constraint holds
        b = np.zeros(problem.u.x.array.size)
        _compat.assemble_vector_array(b, _compat.form(problem.residuals[0]))
        norms.append(b)
    n_owned = problem.V.dofmap.index_map.size_local * 3
    d1, d2 = (COMM.allreduce(float(np.sum((b - norms[0])[:n_owned] ** 2)), op=MPI.SUM) ** 0.5
              for b in norms[1:])
    assert d1 > 1e-6 * COMM.allreduce(float(np.sum(norms[0][:n_owned] ** 2)), op=MPI.SUM) ** 0.5
    assert d2 / d1 == pytest.approx(2.0, rel=1e-9)
