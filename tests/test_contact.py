"""Rigid tools and node-wise penalty contact (fibre_dolfinx.contact, tools): closed forms, the
consistent tangent, force balance, the penetration rule, and the same answer on 2 ranks."""

import copy
import json
import math

import gmsh
import numpy as np
import pytest
from mpi4py import MPI
from scipy.optimize import brentq
from util import COMM, DEMOS, cli, demo_raw, make_problem, run_raw

from fibre_dolfinx.core import _compat
from fibre_dolfinx.mesh.build import build_mesh
from fibre_dolfinx.scene import load_scene
from fibre_dolfinx.studies.analysis import jacobian_error

SHEET = {
    "mesh": {"geometry": "rectangle", "gdim": 3,
             "params": {"width": 10.0, "height": 10.0, "nx": 2, "ny": 2, "pattern": "crossed"}},
    "kinematics": {"kind": "membrane", "thickness": 1.0},
    "material": [{"law": "elastic_isotropic", "volume_fraction": 1.0, "modulus": 10.0,
                  "poisson": 0.3}],
}


def test_membrane_pressed_on_a_plane(shared_tmp):
    """A pressure p pushes a flat membrane (in-plane fixed) onto a plane tool: with the
    node-wise penalty every node penetrates p/κ exactly (the lumped contact and the pressure's
    nodal loads share the weights), and the tool carries p·A. The sheet's contact face is
    half the thickness below its mid-surface: the plane at z = −0.5 touches it at the start."""
    raw = copy.deepcopy(SHEET)
    raw.update(
        bc=[{"where": "x > -1", "fix": ["x", "y"]}],
        load=[{"type": "pressure", "pressure": -0.01}],
        tool=[{"name": "table", "shape": "plane", "position": [0.0, 0.0, -0.5],
               "penalty": 100.0}],
        probe=[{"name": "force", "type": "tool_force", "tool": "table", "component": "z"},
               {"name": "penetration", "type": "penetration", "tool": "table"}])
    probes = run_raw(raw, shared_tmp)["steps"][-1]["probes"]
    # round-off of a 2-iteration Newton solve on O(1) numbers
    assert probes["penetration"] == pytest.approx(0.01 / 100.0, rel=1e-10)
    assert probes["force"] == pytest.approx(-0.01 * 100.0, rel=1e-10)


# demos/contact_strip_cylinder.toml: a strip (200 x 10 mm, ν = 0) clamped at both ends,
# stretched by 0.2 mm, then pushed up in its middle by a cylinder of radius R = 100 mm (axis
# along the width) by 20 mm, frictionless.
STRIP = "contact_strip_cylinder.toml"
STRIP_E, STRIP_R, STRIP_LIFT, STRETCH = 1000.0, 100.0, 20.0, 0.2


def strip_closed_form() -> float:
    """The strip wraps the cylinder between two tangent points at ±θ and is straight (and
    uniformly stretched: frictionless) beyond: L sin θ − z_c cos θ = R' for the half span L,
    the centre height z_c and R' = R + h/2 (the mid-surface rides half a thickness out: the
    current one, h = h0/λ, as the membrane keeps its volume and ν = 0 keeps its width; the
    contact faces follow it, parts/contact.py); length ℓ = 2(R'θ + √(L² + z_c² − R'²)),
    stretch λ = ℓ/200 (a fixed point in λ), SVK with ν = 0: the force per reference width
    T = λ E (λ² − 1)/2 · h0 (first Piola–Kirchhoff), and the cylinder carries 2 T b sin θ."""
    L, zc = 100.0 + 0.5 * STRETCH, -0.5 - STRIP_R + STRIP_LIFT
    stretch = 1.0
    for _ in range(50):
        Rp = STRIP_R + 0.5 / stretch
        theta = brentq(lambda t, r=Rp: L * math.sin(t) - zc * math.cos(t) - r, 0.0, 1.5)
        stretch = 2.0 * (Rp * theta + math.sqrt(L ** 2 + zc ** 2 - Rp ** 2)) / 200.0
    tension = stretch * STRIP_E * (stretch ** 2 - 1.0) / 2.0
    return 2.0 * tension * 10.0 * math.sin(theta)


def test_strip_over_a_cylinder(shared_tmp):
    """Against the closed form, to the discretisation error: the wrapped arc is a polygon of
    nodes 2.5 mm apart on R = 100 mm (about 0.1 % of the force, measured: 0.05 % at 80
    elements, 0.5 % at 40, so 0.2 % bounds the 80-element run); the tool force balances the
    clamps' reactions to solver tolerance; the default penalty rule keeps the penetration
    below 1 % of the thickness."""
    probes = run_raw(demo_raw(STRIP), shared_tmp)["steps"][-1]["probes"]
    exact = strip_closed_form()
    assert -probes["force"] == pytest.approx(exact, rel=2e-3)
    assert probes["force"] == pytest.approx(probes["clamps"], rel=1e-8)
    assert 0.0 < probes["penetration"] <= 0.01


def test_contact_tangent_is_consistent(monkeypatch):
    """The Taylor form of the gap makes ufl.derivative the exact tangent, curvature included:
    central differences of the residual match K·v to O(h²) on a membrane pushed 0.25–0.9 mm
    into a cylinder of radius 20 mm (every node in contact, away from the kink at g = 0).
    The check has teeth: without the curvature term K the error stays at 4e-2 (measured),
    whatever h."""
    raw = copy.deepcopy(SHEET)
    raw["tool"] = [{"name": "roller", "shape": "cylinder", "params": {"radius": 20.0},
                    "axis": [0.0, 1.0, 0.0], "position": [5.0, 0.0, -19.6], "penalty": 50.0}]
    problem = make_problem(raw)
    problem.set_load_factor(0.0)
    problem.u.interpolate(lambda x: np.array([0.01 * x[1], -0.02 * x[0], 0.0 * x[0]]))
    direction = problem.u.copy()
    direction.interpolate(lambda x: np.array([np.sin(x[0]), np.cos(x[1]), 0.3 + 0.1 * x[0]]))
    contact = problem.contacts.contacts[0]
    problem.before_assembly()
    assert COMM.allreduce(float(contact.gap_k.x.array.max()), op=MPI.MAX) < -0.2
    errors = [jacobian_error(problem, direction, h) for h in (1e-3, 5e-4)]
    # O(h²): halving h divides the error by 4 (3 allows for round-off), and it is small
    assert errors[0] / errors[1] > 3.0, errors
    assert errors[1] < 1e-6, errors

    update = type(contact).update

    def without_curvature(self):
        update(self)
        self.hessian_k.x.array[:] = 0.0

    monkeypatch.setattr(type(contact), "update", without_curvature)
    inconsistent = jacobian_error(problem, direction, 5e-4)
    assert inconsistent > 1e-2, inconsistent


def test_strip_on_one_and_two_ranks(shared_tmp):
    """The strip in this communicator and in a child MPI job of the other size: the probes
    agree to the solver tolerance (ε_u ≤ 1e-9; 1e-8 relative allows for summation order)."""
    overrides = ["output.fields=false", "output.plots=false", "mesh.params.nx=40"]
    here = run_raw(demo_raw(STRIP), shared_tmp / "here", overrides)
    other = 1 if COMM.size > 1 else 2
    args = ["run", str(DEMOS / STRIP), "--out", str(shared_tmp / "other")]
    for item in overrides:
        args += ["--set", item]
    result = cli(args, ranks=other)
    assert result.returncode == 0, result.stderr[-2000:]
    there = json.loads((shared_tmp / "other" / "summary.json").read_text())
    mine, theirs = here["steps"][-1]["probes"], there["steps"][-1]["probes"]
    for name in ("force", "clamps"):
        assert mine[name] == pytest.approx(theirs[name], rel=1e-8), name


def test_a_tool_meshed_by_gmsh(shared_tmp):
    """A tool from a surface mesh file (shape = "mesh"): a flat square meshed by gmsh into
    triangles, under the membrane of test_membrane_pressed_on_a_plane: the same answer as the
    analytic plane (the closest-point search on flat facets is exact: penetration p/κ and the
    force p·A to round-off)."""
    path = shared_tmp / "table.msh"
    if COMM.rank == 0:
        gmsh.initialize()
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("table")
        gmsh.model.occ.addRectangle(-5.0, -5.0, -0.5, 20.0, 20.0)
        gmsh.model.occ.synchronize()
        gmsh.model.addPhysicalGroup(2, [1], 1)
        gmsh.option.setNumber("Mesh.MeshSizeMax", 4.0)
        gmsh.model.mesh.generate(2)
        gmsh.write(str(path))
        gmsh.finalize()
    COMM.barrier()
    raw = copy.deepcopy(SHEET)
    raw.update(
        bc=[{"where": "x > -1", "fix": ["x", "y"]}],
        load=[{"type": "pressure", "pressure": -0.01}],
        tool=[{"name": "table", "shape": "mesh", "penalty": 100.0,
               "params": {"file": str(path), "outside": [5.0, 5.0, 10.0]}}],
        probe=[{"name": "force", "type": "tool_force", "tool": "table", "component": "z"},
               {"name": "penetration", "type": "penetration", "tool": "table"}])
    probes = run_raw(raw, shared_tmp / "run")["steps"][-1]["probes"]
    assert probes["penetration"] == pytest.approx(0.01 / 100.0, rel=1e-10)
    assert probes["force"] == pytest.approx(-0.01 * 100.0, rel=1e-10)


def holder_scene() -> dict:
    """SHEET held in its plane on a table (a plane below it), a blank holder (a plane above it,
    facing down) pressing with a prescribed force of 1 N; both penalties 100 N/mm³."""
    raw = copy.deepcopy(SHEET)
    raw.update(
        bc=[{"where": "x > -1", "fix": ["x", "y"]}],
        tool=[{"name": "table", "shape": "plane", "position": [0.0, 0.0, -0.5],
               "penalty": 100.0},
              {"name": "holder", "shape": "plane", "position": [0.0, 0.0, 0.5],
               "axis": [0.0, 0.0, -1.0], "direction": [0.0, 0.0, -1.0], "force": 1.0,
               "penalty": 100.0}])
    return raw


def test_force_controlled_blank_holder(shared_tmp):
    """A holder (a plane facing down, above the sheet) under a prescribed force F = 1 N squeezes
    the in-plane-held membrane onto a table: its stroke is a bordered unknown. Both penalties
    κ = 100 N/mm³ over A = 100 mm²: each face penetrates F/(κA) = 1e-4 mm, the sheet resists
    the holder with F and pushes the table down with F (round-off of a 2–3 iteration solve)."""
    raw = holder_scene()
    raw.update(
        probe=[{"name": "holder", "type": "tool_force", "tool": "holder", "component": "stroke"},
               {"name": "table", "type": "tool_force", "tool": "table", "component": "z"},
               {"name": "pen_table", "type": "penetration", "tool": "table"},
               {"name": "pen_holder", "type": "penetration", "tool": "holder"}])
    probes = run_raw(raw, shared_tmp)["steps"][-1]["probes"]
    assert probes["holder"] == pytest.approx(1.0, rel=1e-10)
    assert probes["table"] == pytest.approx(-1.0, rel=1e-10)
    assert probes["pen_table"] == pytest.approx(1e-4, rel=1e-9)
    assert probes["pen_holder"] == pytest.approx(1e-4, rel=1e-9)


@pytest.mark.parametrize("mesh, size", [
    ({"geometry": "rectangle", "params": {"width": 200.0, "height": 100.0, "nx": 10, "ny": 5,
                                          "pattern": "right"}}, 20.0),
    ({"geometry": "rectangle", "params": {"width": 200.0, "height": 100.0, "nx": 10, "ny": 5,
                                          "pattern": "quad"}}, 20.0),
    ({"geometry": "box", "params": {"nx": 2, "ny": 2, "nz": 2, "pattern": "hex"}}, 0.5),
])
def test_element_size_of_the_penalty_rule(mesh, size):
    """h_e: the side of the square (cube) of the mean cell area (volume), the leg of the right
    triangle for triangles: 20 mm for 20 mm grid squares, split or not, and 0.5 for a unit
    box in 2 x 2 x 2 hexahedra: exact (round-off)."""
    kind = "solid" if mesh["geometry"] == "box" else "plane_stress"
    raw = {"mesh": mesh, "kinematics": {"kind": kind},
           "material": [{"law": "elastic_isotropic", "volume_fraction": 1.0, "modulus": 1.0}]}
    scene = load_scene(None, None, raw=raw)
    assert build_mesh(scene, COMM).element_size() == pytest.approx(size, rel=1e-12)


@pytest.mark.parametrize("inner", [None, 60.0])
def test_whole_disc_has_its_rim(inner):
    """The whole disc (mesh.params.sector = "full") names its circumference "rim" (and an
    embedded circle "inner_rim") and has no symmetry edges: the tagged facets' chords sum to 2πR
    less the chords' own shortfall. (A whole circle's centre of mass lies on both axes, and the
    builder named it x_axis before.)"""
    params = {"radius": 100.0, "sector": "full", "elements": 200}
    if inner is not None:
        params["inner_radius"] = inner
    raw = {"mesh": {"geometry": "disc", "params": params},
           "kinematics": {"kind": "membrane", "thickness": 1.0},
           "material": [{"law": "elastic_isotropic", "volume_fraction": 1.0, "modulus": 1.0}]}
    mesh_data = build_mesh(load_scene(None, None, raw=raw), COMM)
    assert "x_axis" not in mesh_data.names and "y_axis" not in mesh_data.names
    msh, tags = mesh_data.mesh, mesh_data.facet_tags
    msh.topology.create_connectivity(1, 2)
    msh.topology.create_connectivity(2, 1)
    f2c, c2f = msh.topology.connectivity(1, 2), msh.topology.connectivity(2, 1)
    owned = msh.topology.index_map(1).size_local
    nodes = _compat.geometry_dofmap(msh)
    for name, radius in (("rim", 100.0), ("inner_rim", inner)):
        if radius is None:
            assert name not in mesh_data.names
            continue
        facets = tags.indices[(tags.values == mesh_data.names[name]) & (tags.indices < owned)]
        chords = []
        for facet in facets:      # facet i of a triangle is opposite its (P1 geometry) node i
            cell = f2c.links(facet)[0]
            ends = np.delete(nodes[cell], int(np.flatnonzero(c2f.links(cell) == facet)[0]))
            chords.append(float(np.linalg.norm(np.diff(msh.geometry.x[ends], axis=0))))
        chords = np.array(chords)
        length = COMM.allreduce(float(chords.sum()))
        # each chord l of an arc of the circle falls short of it by l³/(24 R²) (+ O(l⁵): 1 % of
        # it at these l/R ≈ 0.2): the tagged facets are the whole circle, each once
        deficit = COMM.allreduce(float(np.sum(chords ** 3)) / (24.0 * radius ** 2))
        assert abs(2.0 * math.pi * radius - length - deficit) < 0.02 * deficit, (name, length)
