"""Issue 10, bad input: every case is exit status 2 on every rank, one line on rank 0 naming
the field (or file) and its value, and nothing compiled; `check` finds the same.

Most cases call the command line's main() in this MPI job (1 or 2 ranks: the collective
behaviour is what is tested) with dolfinx's JIT entry point counted; a few run the real
command in a child job of 2 ranks with a fresh JIT cache, for the process exit statuses.
"""

from __future__ import annotations

import copy
import json
import math
import tempfile
from pathlib import Path

import dolfinx.jit
import numpy as np
import pytest
from util import COMM, ROLLER_SCENE, cli_per_rank, demo_raw

from fibre_dolfinx.cli import main
from fibre_dolfinx.scene import BIAS_EXTENSION_SCENE, DEFAULT_SCENE, read_toml

C3 = "appendix_c3_one_element.toml"


# -- scenes as files ------------------------------------------------------------------------------

def _value(value) -> str:
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {_value(v)}" for k, v in value.items()) + " }"
    if isinstance(value, list):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    return json.dumps(value)          # numbers, booleans and strings as TOML reads them


def toml_text(raw: dict) -> str:
    """A scene dict as TOML: scalars, tables (one level, inline below) and arrays of tables."""
    tables = {k: v for k, v in raw.items() if isinstance(v, dict)}
    arrays = {k: v for k, v in raw.items() if isinstance(v, list) and v
              and isinstance(v[0], dict)}
    lines = [f"{k} = {_value(v)}" for k, v in raw.items() if k not in tables and k not in arrays]
    for key, table in tables.items():
        lines += [f"[{key}]"] + [f"{k} = {_value(v)}" for k, v in table.items()]
    for key, entries in arrays.items():
        for table in entries:
            lines += [f"[[{key}]]"] + [f"{k} = {_value(v)}" for k, v in table.items()]
    return "\n".join(lines) + "\n"


@pytest.fixture(scope="module")
def folder():
    """A folder shared by the ranks for this module's files (and a good .msh file in it)."""
    path = Path(tempfile.mkdtemp(prefix="fibre_dolfinx_bad_")) if COMM.rank == 0 else None
    path = COMM.bcast(path, root=0)
    if COMM.rank == 0:
        _write_meshes(path)
    COMM.barrier()
    return path


def _write_meshes(path: Path) -> None:
    """Mesh files: a good one, cut short, random bytes, text, empty, without physical
    groups, out of the plane z = 0, and one mixing triangles and quadrilaterals."""
    import gmsh

    gmsh.initialize()
    gmsh.option.setNumber("General.Terminal", 0)

    def rectangle(name, tilt=0.0, groups=True, mixed=False):
        gmsh.model.add(name)
        occ = gmsh.model.occ
        surfaces = [occ.addRectangle(0, 0, 0, 10, 5)]
        if mixed:
            surfaces.append(occ.addRectangle(10, 0, 0, 10, 5))
        if tilt:
            occ.rotate([(2, s) for s in surfaces], 0, 0, 0, 1, 0, 0, tilt)
        occ.synchronize()
        if mixed:
            gmsh.model.mesh.setRecombine(2, surfaces[1])
        if groups:
            gmsh.model.addPhysicalGroup(2, surfaces, 1)
            bottom = [c for _, c in gmsh.model.getBoundary([(2, surfaces[0])], oriented=False)
                      if abs(gmsh.model.occ.getCenterOfMass(1, c)[1]) < 1e-9][:1]
            gmsh.model.addPhysicalGroup(1, bottom, 2)
            gmsh.model.setPhysicalName(1, 2, "bottom")
        gmsh.option.setNumber("Mesh.MeshSizeMax", 2.5)
        gmsh.model.mesh.generate(2)
        gmsh.write(str(path / f"{name}.msh"))
        gmsh.model.remove()

    rectangle("good")
    rectangle("tilted", tilt=0.3)
    rectangle("nogroups", groups=False)
    rectangle("mixed", mixed=True)
    gmsh.finalize()
    good = (path / "good.msh").read_bytes()
    (path / "truncated.msh").write_bytes(good[: len(good) * 3 // 4])
    (path / "random.msh").write_bytes(np.random.default_rng(7).bytes(4000))
    (path / "text.msh").write_text("hello, this is not a mesh\n")
    (path / "empty.msh").write_bytes(b"")
    (path / "not_utf8.toml").write_bytes(b'title = "\xff\xfe"\n')
    (path / "a_directory.toml").mkdir()
    (path / "a_file").write_text("x")


def _file_scene(mesh: str, **kinematics) -> dict:
    return {"mesh": {"file": mesh}, "kinematics": {"kind": "plane_stress", "thickness": 1.0,
                                                  **kinematics},
            "material": [{"law": "elastic_isotropic", "volume_fraction": 1.0,
                          "modulus": 1000.0, "poisson": 0.3}],
            "bc": [{"tag": "bottom", "fix": ["x", "y"]}]}


def _c3(mutate) -> dict:
    raw = copy.deepcopy(demo_raw(C3))
    mutate(raw)
    return raw


def _where(text: str):
    """The first support located by a predicate instead of a point."""
    def mutate(raw):
        del raw["bc"][0]["point"]
        raw["bc"][0]["where"] = text
    return mutate


def _set(*path_value):
    *path, value = path_value

    def mutate(raw):
        node = raw
        for key in path[:-1]:
            node = node.setdefault(key, {}) if isinstance(node, dict) else node[key]
        node[path[-1]] = value
    return mutate


def _quad(nodes):
    return _set("mesh", {"nodes": nodes, "cells": [[0, 1, 2, 3]]})


# name: (scene dict or a file name in the folder, extra arguments, the field, text in the line);
# the field is what the line names first ("fibre-dolfinx: scene error: FIELD = VALUE: ...")
CASES = {
    # the scene path
    "scene_is_a_directory": ("a_directory.toml", [], "scene", "is a directory"),
    "scene_not_utf8": ("not_utf8.toml", [], "scene", "not a UTF-8 text file"),
    # coordinate predicates and formulas
    "predicate_divides_by_zero": (_c3(_where("x < 1/0")), [], "bc[0].where",
                                  "'1 / 0' cannot be evaluated: division by zero"),
    "predicate_overflows": (_c3(_where("x < 9**9**9")), [], "bc[0].where", "overflow"),
    # depth: the comparison, 1499 additions, the first x and its Load context
    "predicate_chain_1500_terms": (_c3(_where("+".join(["x"] * 1500) + " < 1")), [],
                                   "bc[0].where", "nested 1502 levels deep (at most 100)"),
    "predicate_nests_300_deep": (_c3(_where("(" * 300 + "x" + ")" * 300 + " < 1")), [],
                                 "bc[0].where", "not a valid predicate"),
    "predicate_unary_chain": (_c3(_where("-" * 3000 + "x < 1")), [], "bc[0].where",
                              "nested too deeply"),
    "predicate_zero_at_a_node": (_c3(_where("1/x > 2")), [], "bc[0].where",
                                 "cannot be evaluated: divide by zero"),
    "predicate_sqrt_negative_at_a_node": (_c3(_where("sqrt(x - 0.5) > 2")), [], "bc[0].where",
                                          "invalid value encountered in sqrt"),
    "hardening_divides_by_zero": (
        _c3(lambda raw: raw["material"][0].update(law="elastoplastic_fibre", hardening={
            "type": "expression", "sigma_y": "30 + 1/0*ep"})), [],
        "material[0].hardening.sigma_y", "division by zero"),
    # mesh files
    "mesh_random_bytes": (_file_scene("random.msh"), [], "mesh.file", "not a gmsh .msh file"),
    "mesh_truncated": (_file_scene("truncated.msh"), [], "mesh.file", "gmsh cannot read it"),
    "mesh_text": (_file_scene("text.msh"), [], "mesh.file", "not a gmsh .msh file"),
    "mesh_empty": (_file_scene("empty.msh"), [], "mesh.file", "the file is empty"),
    "mesh_without_groups": (_file_scene("nogroups.msh"), [], "mesh.file",
                            "not a usable mesh: it has no physical groups"),
    "mesh_mixed_cells": (_file_scene("mixed.msh"), [], "mesh.file",
                         "its cells mix types (quadrilateral, triangle)"),
    "mesh_not_in_plane": (_file_scene("tilted.msh"), [], "kinematics.kind",
                          "plane kinematics need a mesh in the plane z = 0"),
    "mesh_is_a_directory": (_file_scene("a_directory.toml"), [], "mesh.file",
                            "mesh file not found"),
    # --set below a value
    "set_below_a_string": (_c3(lambda raw: None), ["--set", "title.x=1"], "--set",
                           "'title' is a value"),
    "set_below_a_number": (_c3(lambda raw: None), ["--set", "solver.max_it.x=1"], "--set",
                           "'max_it' is a value ('12')"),
    # kinematics against the mesh
    "membrane_on_a_flat_mesh": (_c3(_set("kinematics", "kind", "membrane")), [],
                                "kinematics.kind", "the mesh is flat"),
    "membrane_in_2d": (str(BIAS_EXTENSION_SCENE), ["--set", "kinematics.kind=membrane", "--set",
                                            "mesh.gdim=2"],
                       "mesh.gdim", "membrane kinematics need a mesh in 3D"),
    "solid_on_triangles": (str(BIAS_EXTENSION_SCENE), ["--set", "kinematics.kind=solid"],
                           "kinematics.kind", "needs volume cells, but the mesh "
                           "(mesh.geometry = 'rectangle') has triangles"),
    # cells
    "cell_repeated_node": (_c3(_set("mesh", "cells", [[0, 1, 1]])), [], "mesh.cells[0]",
                           "cell 0 at (0.666667, 0) is degenerate (a repeated node)"),
    "cell_zero_area": (_c3(_set("mesh", "nodes", [[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])), [],
                       "mesh.cells[0]", "cell 0 at (1, 0) is degenerate (zero area)"),
    "cell_bow_tie": (_c3(_quad([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])), [],
                     "mesh.cells[0]", "is not convex (a bow tie: its edges cross)"),
    "cell_re_entrant": (_c3(_quad([[0.0, 0.0], [1.0, 0.0], [0.2, 0.2], [0.0, 1.0]])), [],
                        "mesh.cells[0]", "is not convex (a re-entrant corner"),
    "cell_inverted": (_c3(_set("mesh", {"nodes": [[0, 0], [1, 0], [2, 0], [0, 1], [2.5, 0.5],
                                                  [2, 1]],
                                        "cells": [[0, 1, 4], [0, 4, 3], [1, 2, 5], [1, 5, 4]]})),
                      [], "mesh.cells[3]", "cell 3 at (1.83333, 0.5) is inverted"),
    # points far from the mesh
    "bc_point_far": (_c3(lambda raw: raw["bc"][1].update(point=[1e6, 0.0])), [], "bc[1].point",
                     "the nearest mesh node is 999999 mm away"),
    "load_point_far": (_c3(lambda raw: raw["load"][0].update(at=[0.5, 3.0])), [],
                       "load[0].at", "the nearest mesh node is 2 mm away"),
    "probe_point_far": (_c3(lambda raw: raw["probe"][0].update(at=[-5.0, 0.0])), [],
                        "probe[0].at", "more than the tolerance"),
    # PETSc
    "petsc_unknown_type": (_c3(lambda raw: None), ["--petsc", "ksp_type=nonsense"], "--petsc",
                           "'ksp_type=nonsense': PETSc rejects it: Unable to find requested "
                           "KSP type nonsense"),
    "petsc_not_a_number": (_c3(_set("solver", "petsc_options", {"snes_max_it": "many"})), [],
                           "solver.petsc_options.snes_max_it", "has no integer value"),
    "petsc_missing_package": (_c3(lambda raw: None), ["--petsc",
                                                       "pc_factor_mat_solver_type=nothing"],
                              "--petsc", "Could not locate solver type nothing"),
    # outputs
    "out_under_a_file": (_c3(lambda raw: None), ["--out", "{folder}/a_file/out"], "--out",
                         "cannot be created: {folder}/a_file is a file"),
    "out_is_a_file": (_c3(lambda raw: None), ["--out", "{folder}/a_file"], "--out",
                      "exists and is not a directory"),
    "json_is_a_directory": (_c3(lambda raw: None), ["--out", "{folder}/out_j",
                                                    "--json", "{folder}/a_directory.toml"],
                            "--json", "is a directory, not a file"),
    "json_under_a_file": (_c3(lambda raw: None), ["--out", "{folder}/out_k",
                                                  "--json", "{folder}/a_file/s.json"],
                          "--json", "cannot be created: {folder}/a_file is a file"),
    # restarts
    "restart_without_checkpoint": (_c3(lambda raw: None), ["--restart", "{folder}"],
                                   "--restart", "no checkpoint.npz in it"),
    "restart_missing_directory": (_c3(lambda raw: None), ["--restart", "{folder}/nowhere"],
                                  "--restart", "not a directory"),
    "restart_and_other_out": (_c3(lambda raw: None), ["--restart", "{folder}", "--out",
                                                      "{folder}/other"],
                              "--out", "a restart writes on into its own directory"),
}
# accepted silently or found late (after the JIT) before: a membrane over a roller with its
# kinematic net (util.ROLLER_SCENE), the dome's laminate, the bias extension's fabric

def _roller(mutate) -> dict:
    raw = copy.deepcopy(ROLLER_SCENE)
    mutate(raw)
    return raw


def _profile(points) -> dict:
    raw = read_toml(BIAS_EXTENSION_SCENE)
    raw["probe"] = [{"name": "line", "type": "profile", "field": "shear_angle",
                     "points": points}]
    return raw


def _dome_ply_where(text: str) -> dict:
    raw = read_toml(DEFAULT_SCENE)
    raw["ply"][1]["where"] = text
    return raw


CASES.update({
    "profile_one_point": (_profile([[10.0, 50.0]]), [], "probe[0].points",
                          "two or more distinct points"),
    "profile_two_equal_points": (_profile([[10.0, 50.0], [10.0, 50.0]]), [], "probe[0].points",
                                 "two or more distinct points"),
    "kinematic_at_far_outside": (_roller(_set("kinematic_drape", "at", [5000.0, 20.0])), [],
                                 "kinematic_drape.at", "outside the blank"),
    "kinematic_parallel_directions": (_roller(_set("kinematic_drape", "directions",
                                                   [0.0, 0.0])), [],
                                      "kinematic_drape.directions", "parallel"),
    "force_ramp_without_force": (_roller(lambda raw: raw["tool"][0].update(
        force_ramp=[[0.0, 0.0], [1.0, 1.0]])), [], "tool[0].force_ramp", "give force"),
    # the roller's top 20 mm above the sheet (the drape's punch at z = -30 once compiled, cut
    # back seven times and ended in exit 3 without naming the tool)
    "tool_through_the_sheet": (_roller(_set("tool", 0, "position", [20.0, 20.0, -10.0])), [],
                               "tool[0].position", "tool roller starts through the sheet: "
                               "node"),
    "set_ply_counted_from_1": (read_toml(DEFAULT_SCENE), ["--set", "ply.4.angle=5"], "--set",
                               "no entry 4 of ply (it has 4: ply.0 to ply.3); arrays count "
                               "from 0"),
    "set_negative_index": (read_toml(DEFAULT_SCENE), ["--set", "tool.-1.position=[0, 0, 1]"],
                           "--set", "no entry -1 of tool"),
    "ply_where_selects_no_cell": (_dome_ply_where("x > 1e6"), [], "ply[1].where",
                                  "selects no cell"),
})
RUN_ONLY = ("petsc_unknown_type", "petsc_missing_package", "out_", "json_", "restart_")


@pytest.fixture
def jit_calls(monkeypatch):
    """Counts dolfinx's JIT compilations (elements, forms, expressions) in this process."""
    calls = []
    original = dolfinx.jit.ffcx_jit

    def counting(*args, **kwargs):
        calls.append(args[1] if len(args) > 1 else None)
        return original(*args, **kwargs)
    monkeypatch.setattr(dolfinx.jit, "ffcx_jit", counting)
    return calls


def _scene_file(folder: Path, name: str, scene) -> str:
    if isinstance(scene, str):
        return str(folder / scene)
    path = folder / f"{name}.toml"
    if COMM.rank == 0:
        raw = copy.deepcopy(scene)
        if "file" in raw.get("mesh", {}):
            raw["mesh"]["file"] = str(folder / raw["mesh"]["file"])
        path.write_text(toml_text(raw))
    COMM.barrier()
    return str(path)


def call_main(argv: list[str], capsys) -> tuple[dict, list[str], list[str]]:
    """main(argv) on every rank: ({rank: status}, rank 0's stderr lines, the other ranks')."""
    status = main(argv)
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line and not line.startswith("INFO")]
    statuses = dict(enumerate(COMM.allgather(status)))
    everyone = COMM.allgather(lines)
    return statuses, everyone[0], [line for other in everyone[1:] for line in other]


@pytest.mark.parametrize("name", sorted(CASES))
def test_bad_input_is_one_line_and_status_2(name, folder, capsys, jit_calls):
    scene, extra, field, text = CASES[name]
    file = _scene_file(folder, name, scene)
    extra = [a.replace("{folder}", str(folder)) for a in extra]
    text = text.replace("{folder}", str(folder))
    out = ["--out", str(folder / f"out_{name}")] if "--out" not in extra and \
        "--restart" not in extra else []
    commands = [["run", file, *out, *extra]]
    if not name.startswith(RUN_ONLY):                # check takes no outputs or --petsc
        sets = [x for i, a in enumerate(extra) if a == "--set" for x in (a, extra[i + 1])]
        commands.append(["check", file, *sets])
    for argv in commands:
        statuses, lines, others = call_main(argv, capsys)
        assert statuses == {r: 2 for r in range(COMM.size)}, (argv, statuses, lines)
        assert len(lines) == 1 and others == [], (argv, lines, others)
        assert lines[0].startswith(f"fibre-dolfinx: scene error: {field} = "), lines[0]
        assert text in lines[0], lines[0]
    assert jit_calls == []                              # nothing was compiled
    assert not (folder / f"out_{name}").exists()        # nor written
    assert not list(folder.glob("*.tmp"))               # no stray temporary file


def test_flat_cells_are_a_warning(folder, capsys):
    """A sliver (quality 0.0035 < 0.01) is one warning line naming the cell; the check passes
    and the threshold is a scene option."""
    raw = _c3(_set("mesh", "nodes", [[0.0, 0.0], [1.0, 0.0], [0.5, 0.002]]))
    raw["bc"][1]["point"], raw["load"][0]["at"] = [1.0, 0.0], [0.5, 0.002]
    raw["probe"][0]["at"] = [0.5, 0.002]
    file = _scene_file(folder, "sliver", raw)
    statuses, lines, others = call_main(["check", file], capsys)
    assert statuses == {r: 0 for r in range(COMM.size)} and others == []
    quality = 2 * math.sqrt(3) * 0.002 / (1.0 + 2 * (0.25 + 0.002 ** 2))
    assert lines == [f"fibre-dolfinx: warning: mesh.cells = 'inline': 1 very flat cells (shape "
                     f"quality below 0.01; 1 = equilateral): the flattest, cell 0 at (0.5, "
                     f"0.000666667), has {quality:.3g}"]
    statuses, lines, _ = call_main(["check", file, "--set", "mesh.flat_cell_quality=0.001"],
                                   capsys)
    assert statuses == {r: 0 for r in range(COMM.size)} and len(lines) == 0


def test_point_tolerance_is_a_scene_option(folder, capsys):
    """A point 2 mm from the nearest node passes with mesh.point_tolerance = 2.5 mm."""
    raw = _c3(lambda raw: raw["load"][0].update(at=[0.5, 3.0]))
    file = _scene_file(folder, "tolerant", raw)
    statuses, lines, _ = call_main(["check", file, "--set", "mesh.point_tolerance=2.5"], capsys)
    assert statuses == {r: 0 for r in range(COMM.size)} and lines == []


def test_unknown_petsc_option_is_a_warning(folder, capsys):
    """PETSc's unused-option check after the first solve: one warning line, the run goes on
    (status 0) and the summary lists it."""
    file = _scene_file(folder, "c3", demo_raw(C3))
    out = folder / "unused"
    statuses, lines, others = call_main(["run", file, "--out", str(out), "--petsc",
                                         "no_such_option=1", "--petsc", "ksp_view_x=2"], capsys)
    assert statuses == {r: 0 for r in range(COMM.size)} and others == []
    expected = ("fibre-dolfinx: warning: PETSc options never used (misspelt, or for another "
                "solver): no_such_option=1, ksp_view_x=2")
    assert lines == [expected]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["warnings"] == [expected.removeprefix("fibre-dolfinx: warning: ")]


def test_child_jobs_exit_2_on_every_rank_before_any_jit(folder):
    """The real command on 2 ranks with a fresh JIT cache: a scene path that is a directory
    (found before meshing) and a mesh of random bytes (found on rank 0 while meshing): every
    rank exits with 2, rank 0 prints one line, nothing is compiled."""
    cache = folder / "jit_cache"
    for scene, field in (("a_directory.toml", "scene"), ("mesh_random_bytes.toml", "mesh.file")):
        if scene == "mesh_random_bytes.toml":
            _scene_file(folder, "mesh_random_bytes", CASES["mesh_random_bytes"][0])
        status, errors, _ = cli_per_rank(["run", str(folder / scene), "--out",
                                          str(folder / "child_out")], ranks=2,
                                         XDG_CACHE_HOME=str(cache))
        assert status == {0: 2, 1: 2}, (scene, status, errors)
        assert len(errors[0]) == 1 and errors[1] == [], errors
        assert errors[0][0].startswith(f"fibre-dolfinx: scene error: {field} = ")
    compiled = list(cache.rglob("*.so")) if cache.exists() else []
    assert compiled == [] and not (folder / "child_out").exists()


def test_default_scene_is_still_fine(capsys):
    """The checks add no error or warning to the built-in scene."""
    statuses, lines, _ = call_main(["check"], capsys)
    assert statuses == {r: 0 for r in range(COMM.size)} and lines == []
    assert read_toml(BIAS_EXTENSION_SCENE)["title"]


def test_set_paths_count_from_0_in_either_spelling():
    """`--set ply[3].angle=5` (as the errors name the field) is `--set ply.3.angle=5`: the
    fourth [[ply]]."""
    from fibre_dolfinx.scene import apply_overrides
    raw = read_toml(DEFAULT_SCENE)
    dotted, bracketed = (apply_overrides(raw, [item]) for item in ("ply.3.angle=5",
                                                                   "ply[3].angle=5"))
    assert dotted == bracketed and dotted["ply"][3]["angle"] == 5
    assert [p["angle"] for p in dotted["ply"][:3]] == [p["angle"] for p in raw["ply"][:3]]
