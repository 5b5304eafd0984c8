"""Issue 10, restarts: a run stopped after a converged step and continued from its checkpoint
ends in the state of the uninterrupted run, every history variable included, with the same
summary, on 1 and 2 ranks; and what a restart refuses.

Each scene is run three times in this MPI job: through (the reference), stopped after step 2
(a stop request as a signal handler makes it, see fibre_dolfinx.interrupt) and restarted. The
final states are compared through the runs' last checkpoints (every state entry, keyed by mesh
entity), the displacements through the step files, the summaries record by record.
"""

from __future__ import annotations

import copy
import json
import math
import signal
from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI
from test_contact import holder_scene
from util import COMM, DEMOS, demo_raw

from fibre_dolfinx.core.errors import Interrupted, SceneError
from fibre_dolfinx.core.interrupt import StopRequests
from fibre_dolfinx.outputs import checkpoint as checkpoints_module
from fibre_dolfinx.outputs.checkpoint import FILE, Checkpoints
from fibre_dolfinx.outputs.records import finite
from fibre_dolfinx.outputs.step_files import read_steps
from fibre_dolfinx.runner import Simulation
from fibre_dolfinx.scene import BIAS_EXTENSION_SCENE, load_scene, read_toml
from fibre_dolfinx.studies.laminate_tables import FILM, GLASS_PPS

QUIET = ["output.plots=false"]
ISOTROPIC = {"law": "elastic_isotropic", "modulus": 100.0, "poisson": 0.3}
RECTANGLE = {"geometry": "rectangle", "params": {"width": 10.0, "height": 20.0, "nx": 2,
                                                 "ny": 2, "pattern": "crossed"}}


def _history_scene() -> dict:
    """Plane stress with an elasto-plastic fibre that yields (ε ≈ 5 % ≫ σ0/E = 0.3 %) and is
    unloaded after the stop (under monotone loading ℓ* follows the strain alone and would
    not need restoring), a viscous matrix, inertia and the extrapolating predictor (it
    uses the state before)."""
    return {
        "mesh": copy.deepcopy(RECTANGLE),
        "kinematics": {"kind": "plane_stress", "thickness": 1.0},
        "material": [
            {**ISOTROPIC, "volume_fraction": 0.5},
            {"law": "elastoplastic_fibre", "volume_fraction": 0.25, "modulus": 1.0e4,
             "angle": 80.0, "hardening": {"type": "linear", "sigma0": 30.0, "H": 500.0}},
            {"law": "viscous_cross", "volume_fraction": 0.25, "eta0": 1.55, "C": 0.0062,
             "n": 0.2}],
        "bc": [{"tag": "bottom", "fix": ["x", "y"]},
               {"tag": "top", "fix": ["x"], "displacement": {"y": 1.0},
                "ramp": [[0.0, 0.0], [0.5, 1.0], [1.0, 0.4]]}],
        "steps": {"count": 4, "predictor": "extrapolate", "duration": 2.0},
        "dynamics": {"density": 1500.0},
        "probe": [{"name": "force", "type": "reaction", "tag": "top", "component": "y"}],
    }


def _sqtr_cmf_scene() -> dict:
    """The bias extension on a small mesh with the semi-quadratic multi-field element: the
    mid-edge normals follow the deformation and the assumed fibre strains are unknowns."""
    raw = read_toml(BIAS_EXTENSION_SCENE)
    raw["mesh"]["params"].update(nx=2, ny=4)
    raw["element"] = {"type": "SQTR_CMF"}
    raw["bc"][1]["displacement"] = {"y": 20.0}
    raw["steps"] = {"count": 4}
    return raw


def _volume_scene() -> dict:
    """The rubber ball's octant on 9 triangles, volume control: the pressure is an unknown and
    the ramp refers to the initial volume; adaptive increments (the next one is state)."""
    raw = demo_raw("rubber_ball_inflation.toml")
    raw["mesh"]["params"]["n"] = 3
    raw["load"][0]["volume_ratio"] = 1.6
    raw["steps"] = {"count": 8, "adaptive": True, "target_iterations": 5}
    return raw


def _contact_scene() -> dict:
    """A block pressed by a rigid plane with Coulomb friction that slides sideways: the
    penalty rule raises κ when the penetration exceeds its tolerance, and the friction's
    reference displacement is history."""
    raw = {
        "mesh": {"geometry": "rectangle", "params": {"width": 10.0, "height": 5.0, "nx": 2,
                                                     "ny": 1, "pattern": "crossed"}},
        "kinematics": {"kind": "plane_stress", "thickness": 1.0},
        "material": [{**ISOTROPIC, "volume_fraction": 1.0}],
        "bc": [{"tag": "bottom", "fix": ["x", "y"]}],
        "tool": [{"name": "plate", "shape": "plane", "position": [0.0, 5.0, 0.0],
                  "axis": [0.0, -1.0, 0.0], "direction": [1.0, -1.0, 0.0],
                  "stroke": [[0.0, 0.0], [1.0, 0.3]], "tag": "top",
                  "penetration_tolerance": 0.001,
                  "friction": {"law": "coulomb", "mu": 0.3}}],
        "steps": {"count": 4},
        "probe": [{"name": "press", "type": "tool_force", "tool": "plate", "component": "y"}],
    }
    return raw


def _force_control_scene() -> dict:
    """tests/test_contact.py's blank holder under a prescribed force, over 4 steps: its extra
    stroke is the bordered unknown (each step starts from the last one's)."""
    raw = holder_scene()
    raw.update(
        probe=[{"name": "holder", "type": "tool_force", "tool": "holder",
                "component": "stroke"}],
        steps={"count": 4})
    return raw


def _laminate_scene() -> dict:
    """Two plies of table 4.1 on a 20 x 10 mm strip (ML_QTR_SRI), the top ply held, ply 2 slid
    by 6 mm in 5 steps through the film and re-mapped after each: the plies' slips and their
    reference maps Ĝ (which the re-map rebuilds), the Cross matrix's history, convected."""
    return {"mesh": {"geometry": "rectangle", "params": {"width": 20.0, "height": 10.0,
                                                         "nx": 4, "ny": 2}},
            "kinematics": {"kind": "membrane", "thickness": 0.2375},
            "element": {"type": "ML_QTR_SRI"}, "material": copy.deepcopy(GLASS_PPS),
            "ply": [{}, {}], "laminate": {"friction": FILM, "remap": True},
            "bc": [{"where": "z < 1", "fix": ["x", "y", "z"]},
                   {"tag": "right", "ply": 2, "fix": ["y"], "displacement": {"x": 6.0}}],
            "steps": {"count": 5, "duration": 5.0},
            "probe": [{"name": "force", "type": "reaction", "component": "x", "ply": 2,
                       "tag": "right"}]}


def _laminate_turning_scene() -> dict:
    """The same two plies without re-map, the strip's right edge lifted by 4 mm and pulled by
    0.5 mm while ply 2 slides 2 mm: the sheet turns out of its plane, and the top ply's
    mid-edge frames and the slip frames (T1, history) turn with it (inertia regularises the
    flat start)."""
    raw = _laminate_scene()
    raw["laminate"] = {"friction": FILM}
    raw["bc"] = [{"tag": "left", "fix": ["x", "y", "z"]},
                 {"tag": "right", "fix": ["y"], "displacement": {"x": 0.5, "z": 4.0}},
                 {"tag": "right", "ply": 2, "fix": ["y"], "displacement": {"x": 2.0}}]
    raw["dynamics"] = {"density": 1900.0, "mass_scaling": 1.0e4}
    return raw


def _laminate_partial_scene() -> dict:
    """The re-mapped slide with ply 2 a partial ply (h where x < 10, 1e-3 h beyond): its
    thickness is convected with it (laminate/remap.py), so it is state a restart must keep."""
    raw = _laminate_scene()
    raw["ply"] = [{}, {"where": "x < 10", "residual_thickness": 1e-3}]
    # 1.5 mm, not 6: every step at its nominal size (no cut-back), so no increment is set by the
    # re-map's Courant limit, whose value carries the slips' round-off (on 2 ranks a restart
    # then stepped to a load factor one ulp off)
    raw["bc"][1]["displacement"] = {"x": 1.5}
    return raw


SCENES = {"plastic_viscous_inertia": _history_scene, "sqtr_cmf": _sqtr_cmf_scene,
          "volume_control": _volume_scene, "contact_friction": _contact_scene,
          "force_control": _force_control_scene, "laminate_remap": _laminate_scene,
          "laminate_turning": _laminate_turning_scene,
          "laminate_remap_partial": _laminate_partial_scene}
# the step files are checked for these only (parallel HDF5 writes are the slow part); SQTR's
# quadratic displacement goes to VTK, the tools write contact.xdmf and a VTU of the tool per
# step: every kind of series is continued
FIELDS = ("plastic_viscous_inertia", "sqtr_cmf", "contact_friction")
# the history each scene must have checkpointed (besides the unknowns and the state before)
EXPECTED = {
    "plastic_viscous_inertia": ["material[1].stress_free_length_sq",
                                "material[2].displacement_last_converged",
                                "dynamics.displacement_previous", "dynamics.velocity",
                                "dynamics.acceleration", "dynamics.internal_work",
                                "previous[0]", "previous_load_factor"],
    "sqtr_cmf": ["element.edge_normals", "unknown[1]", "unknown[2]"],
    "volume_control": ["scalar.pressure", "scalar.reference_volume", "committed_scalar"],
    "contact_friction": ["tool[0].contact.penalty",
                         "tool[0].friction.displacement_previous"],
    "force_control": ["scalar.stroke", "committed_scalar", "tool[1].contact.penalty"],
    "laminate_turning": ["element.block0.edge_normals", "element.block0.edge_tangents",
                         "element.block1.frame_T1", "laminate.ply2.slip_previous"],
    "laminate_remap_partial": ["laminate.ply2.thickness", "laminate.ply2.reference_map"],
    "laminate_remap": ["laminate.committed_factor", "laminate.ply2.reference_map",
                       "laminate.ply2.slip_previous", "unknown[1]",
                       "material[5].displacement_last_converged"],
}


def _scene(raw: dict, overrides: list[str] | None = None) -> dict:
    return load_scene(DEMOS / "scene.toml", QUIET + (overrides or []), raw=copy.deepcopy(raw))


def stopped_run(raw: dict, out: Path, after: int) -> Simulation:
    """Run until `after` steps have converged, then stop as SIGTERM would (collectively)."""
    simulation = Simulation(_scene(raw), COMM)
    stop = StopRequests(COMM)
    commit, done = simulation.problem.commit, []

    def commit_then_stop():
        commit()
        done.append(1)
        if len(done) == after:
            stop.request(signal.SIGTERM)
    simulation.problem.commit = commit_then_stop
    with pytest.raises(Interrupted) as caught:
        simulation.run(out, quiet=True, stop=stop)
    assert caught.value.exit_status == 143 and caught.value.steps == after
    return simulation


def _records(summary: dict) -> list[dict]:
    """The step records without timings, as summary.json has them (non-finite as null)."""
    return [{k: v for k, v in r.items() if k not in ("time_s", "initial_probes")}
            for r in finite(summary["steps"])]


# What round-off can do to two runs' Newton records (restart vs uninterrupted, 1 vs 2 ranks,
# another BLAS), and so the bounds below:
# - each step starts from states that agree to round-off: bitwise on one rank with the same
#   operations; otherwise the sums run in another order (another partition of the mesh, a
#   threaded BLAS's reductions). Iteration 0's residual is assembled from that state: it
#   agrees to a few ulps of the element forces, which for the laminate's glass fibres
#   (72.4 GPa) are ~1e3 times the out-of-balance force they sum to: ~1e-12 of the step's
#   largest residual (1.4e-10 measured on 2 ranks). Bound: RESIDUAL_0 of that largest one;
#   the restored state of a restart is checked there, before Newton has touched it.
# - the iterations after carry the difference on. A line-searched Newton far from the
#   solution (laminate_remap: the film's friction, 10-25 iterations a step, residuals going
#   up and down by 30x) amplifies it by ~100 per iteration: 1.5e-8 of the step's largest
#   residual on an AMD EPYC with OpenBLAS, 2.3e-6 (0.02 of 8812, iteration 4) on 2 ranks here
#   under load. There round-off sets no useful bound (in principle it can grow to O(1)):
#   these values are held to AMPLIFIED = 1e-2 of the step's largest (400 x the worst
#   measured), a check against gross differences only; the real checks stay exact (the same
#   steps, load factors, reasons and iteration counts) or tight where round-off is bounded:
#   iteration 0, and the last, converged iteration (Newton's quadratic phase contracts the
#   difference again), to RESIDUAL_0 of the scale.
# - ε_u and ε_d are normalised; below ~1e-12 they are round-off themselves (ROUNDOFF = 1e-13
#   is where the solver's stop calls increments round-off): an absolute floor of 1e-12.
RESIDUAL_0 = {"laminate_remap": 1e-9, "laminate_turning": 1e-9, "laminate_remap_partial": 1e-9}
AMPLIFIED = 1e-2
EPS_FLOOR = 1e-12


def _power_bound(n: float, previous: float | None, relative: float) -> float:
    """What relative perturbations `relative` of ε_i and ε_(i-1) do to n = ln ε_i / ln ε_(i-1):
    δn ≈ (δε_i/ε_i + |n| δε_(i-1)/ε_(i-1)) / |ln ε_(i-1)|."""
    if previous is None or previous <= 0.0 or previous == 1.0:
        return math.inf
    return relative * (1.0 + abs(n)) / abs(math.log(previous)) + 1e-12


def same_to_roundoff(a, b, path: str = "") -> None:
    """Two summaries' step records: the same steps, load factors, reasons and iteration
    counts exactly; numbers to what round-off can do (the comment above): residual norms at
    iteration 0 and at the last, converged one to RESIDUAL_0 (1e-12 by default) of the step's
    largest, those between to AMPLIFIED of it; ε_u, ε_d to EPS_FLOOR + 1e-9 relative there,
    AMPLIFIED between; the powers n = log ε_i/log ε_(i-1) to what those perturbations give,
    while ε > 1e-8 (below, they are powers of round-off); the converged probes (forces ~1e3 N,
    Newton converged to ε_u ~1e-13, a converged state does not remember the path's
    round-off) to 1e-9 relative."""
    assert len(a) == len(b), path
    for i, (x, y) in enumerate(zip(a, b, strict=True)):
        assert x.keys() == y.keys(), (path, i)
        for key in ("step", "load_factor", "increment", "converged", "reason"):
            assert x[key] == y[key], (path, i, key)
        assert len(x["iterations"]) == len(y["iterations"]), (path, i)
        scale = max(abs(r["residual_norm"] or 0.0) for r in x["iterations"]) or 1.0
        previous = None
        last = len(x["iterations"]) - 1
        for k, (p, q) in enumerate(zip(x["iterations"], y["iterations"], strict=True)):
            bounded = k == 0 or (k == last and x["converged"])     # round-off bounds it
            relative = 1e-9 if bounded else AMPLIFIED
            for key in ("eps_u", "eps_d"):
                if p[key] is None or q[key] is None:
                    assert p[key] == q[key]       # ε_d at iteration 0, ε_u = inf there
                else:
                    assert abs(p[key] - q[key]) <= EPS_FLOOR + relative * abs(p[key]), \
                        (path, i, p["iteration"], key, p[key], q[key])
            for key, eps in (("power_u", "eps_u"), ("power_d", "eps_d")):
                big = all(v is not None and v > 1e-8 for v in (p["eps_u"], p["eps_d"]))
                if big and p[key] is not None:
                    bound = _power_bound(p[key], (previous or {}).get(eps), relative)
                    assert abs(p[key] - q[key]) <= bound, (path, i, key, p[key], q[key])
            bound = (RESIDUAL_0.get(path, 1e-12) if bounded else AMPLIFIED) * scale
            assert abs(p["residual_norm"] - q["residual_norm"]) <= bound, \
                (path, i, p["iteration"], p["residual_norm"], q["residual_norm"], scale)
            previous = p
        for name, value in x["probes"].items():
            assert abs(value - y["probes"][name]) <= 1e-9 * max(1.0, abs(value)), (i, name)


def _checkpoint(path: Path) -> tuple[dict, dict, dict]:
    """(meta, scalar state entries, arrays) of a run's checkpoint file."""
    with np.load(path / FILE) as data:
        arrays = {k: data[k] for k in data.files}
    document = json.loads(arrays.pop("meta").tobytes().decode())
    return document["meta"], document["scalars"], arrays


@pytest.mark.parametrize("name", sorted(SCENES))
def test_restart_continues_as_the_uninterrupted_run(name, shared_tmp):
    raw = SCENES[name]()
    raw.setdefault("output", {})["fields"] = name in FIELDS
    full_dir, cut_dir = shared_tmp / "full", shared_tmp / "cut"
    full = Simulation(_scene(raw), COMM).run(full_dir, quiet=True)
    assert full["status"] == "completed"

    stopped = stopped_run(raw, cut_dir, after=2)
    on_disk = json.loads((cut_dir / "summary.json").read_text())
    assert on_disk["status"] == "interrupted"
    assert on_disk["message"].startswith("interrupted by SIGTERM after 2 converged steps")
    series = Path(on_disk["outputs"].get("displacement", "-")).name
    if name in FIELDS:
        assert len(read_steps(cut_dir / series)) == 2
    assert stopped.checkpoints.step == 2

    again = Simulation(_scene(raw), COMM).run(cut_dir, quiet=True, restart=cut_dir)
    assert again["status"] == "completed"
    second = [s for s in full["steps"] if s["converged"]][1]
    assert again["restarts"] == [{"step": 2, "load_factor": second["load_factor"]}]
    same_to_roundoff(_records(full), _records(again), name)
    # the written summary as well (strict JSON, non-finite values as null)
    a = json.loads((full_dir / "summary.json").read_text())
    b = json.loads((cut_dir / "summary.json").read_text())
    same_to_roundoff(_records(a), _records(b), name)

    # every state entry of the final checkpoints: identical keys; values bitwise equal on one
    # rank (the same partition, the same operations), to round-off on 2 (the solution of
    # Newton converged to ε_d ≤ 1e-10 from states equal to round-off: 1e-9 of the largest)
    meta_a, scalars_a, saved_a = _checkpoint(full_dir)
    meta_b, scalars_b, saved_b = _checkpoint(cut_dir)
    assert meta_a["load_path"] == meta_b["load_path"]
    assert scalars_a.keys() == scalars_b.keys() and saved_a.keys() == saved_b.keys()
    for key, value in scalars_a.items():          # load factors, penalties, pressure, V0
        other = scalars_b[key]
        if value != value or other != other:      # NaN: no state before, no bordered scalar
            assert value != value and other != other, key
        elif isinstance(value, float) and COMM.size > 1:
            assert abs(value - other) <= 1e-9 * max(1.0, abs(value)), key
        else:
            assert value == other, key
    for key in saved_a:
        a_values, b_values = saved_a[key], saved_b[key]
        if key.endswith("/keys") or COMM.size == 1:
            assert np.array_equal(a_values, b_values), key
        else:
            scale = max(1.0, float(np.abs(a_values).max()))
            assert np.allclose(a_values, b_values, rtol=0, atol=1e-9 * scale), key
    assert set(EXPECTED[name]) <= set(scalars_a) | {k.removeprefix("values/")
                                                  for k in saved_a}
    # the displacement of every step in the step files, matched by node position
    if name not in FIELDS:
        return
    if name == "contact_friction":                   # the tools' series, continued too
        times = [r["load_factor"] for r in full["steps"] if r["converged"]]
        assert [s["time"] for s in read_steps(cut_dir / "contact.xdmf")] == times
        for folder in (full_dir, cut_dir):
            pvd = (folder / "tools" / "plate.pvd").read_text()
            assert pvd.count("<DataSet") == len(times)
    for p, q in zip(read_steps(full_dir / series), read_steps(cut_dir / series), strict=True):
        assert p["time"] == q["time"]
        if series.endswith(".pvd"):
            assert p["text"].count("<Piece") == q["text"].count("<Piece")
            continue                                  # VTK pieces: compared in the state
        order_p = np.lexsort(np.round(p["geometry"], 9).T)
        order_q = np.lexsort(np.round(q["geometry"], 9).T)
        u, v = p["fields"]["displacement"][order_p], q["fields"]["displacement"][order_q]
        scale = max(1.0, float(np.abs(u).max()))
        assert np.allclose(u, v, rtol=0, atol=(0 if COMM.size == 1 else 1e-9) * scale)


def test_restart_refuses_another_scene_and_a_broken_checkpoint(shared_tmp):
    """A restart must continue the same scene (outputs aside) from a readable checkpoint."""
    raw = read_toml(BIAS_EXTENSION_SCENE)
    short = ["steps.count=3", "output.fields=false"]
    Simulation(_scene(raw, short), COMM).run(shared_tmp, quiet=True)
    with pytest.raises(SceneError) as caught:
        Simulation(_scene(raw, ["steps.count=4", "output.fields=false"]), COMM).run(
            shared_tmp, quiet=True, restart=shared_tmp)
    assert caught.value.field == "--restart"
    assert "the scene differs from the checkpointed run's at steps.count: 4 (the run had 3)" \
        in caught.value.message
    if COMM.rank == 0:
        (shared_tmp / FILE).write_bytes(np.random.default_rng(1).bytes(500))
    COMM.barrier()
    with pytest.raises(SceneError) as caught:
        Simulation(_scene(raw, short), COMM).run(shared_tmp, quiet=True, restart=shared_tmp)
    assert caught.value.field == "--restart" and "not a readable checkpoint" in str(caught.value)


class _Scalars:
    """A problem whose state is one number (the checkpoint's step records are the point)."""

    def get_state(self) -> dict:
        return {"lam": 0.5}


def _normal(value) -> str:
    return json.dumps(value, sort_keys=True)        # NaN as NaN: the summary as it was


def test_a_checkpoint_names_its_step_records_and_appends_each_once(tmp_path):
    """The step records go once each into the checkpoint's steps file (a checkpoint that held
    them all grew with the run: the drape's reached 2.9 MB, its cost quadratic in the run's
    length); read back, the meta is the one written, checkpoint after checkpoint: with
    records appended (the npz itself does not grow), NaN kept (the checkpoint restores the
    summary as it was), after a stop during an append (bytes beyond the named length are
    ignored, then cut off), with a record replaced (a new file, the old one gone), and for a
    restart that goes on appending (each record once in the file). A steps file cut short
    is an unreadable checkpoint."""
    checkpoints = Checkpoints(tmp_path, MPI.COMM_SELF, 1)
    steps = [{"step": 1, "probes": {"f": [1.0, math.nan]}}, {"step": 2, "reason": None}]
    meta = {"scene": {"a": 1}, "steps": steps, "written": 2}

    def round_trip() -> checkpoints_module.Saved:
        checkpoints.write(_Scalars(), meta, len(steps))
        saved = checkpoints_module.read(tmp_path, MPI.COMM_SELF)
        assert _normal(saved.meta) == _normal(meta) and saved.scalars == {"lam": 0.5}
        return saved

    def files() -> list[str]:
        return sorted(f.name for f in tmp_path.glob("checkpoint.steps.*"))

    sizes = []
    for k in range(3):
        round_trip()
        sizes.append((tmp_path / FILE).stat().st_size)
        steps.append({"step": 3 + k, "load_factor": 0.1 * k, "pad": "x" * 1000})
    # the records (1 kB each) are not in the npz: it changes by the digits of their count
    # and length only
    assert max(sizes) - min(sizes) < 50, sizes
    steps_file = tmp_path / files()[0]
    lines = steps_file.read_text().splitlines()
    assert files() == ["checkpoint.steps.0.jsonl"] and len(lines) == 4   # each once
    with open(steps_file, "a") as f:                  # a stop during the next append
        f.write('{"step": 9, "cut sh')
    round_trip()
    assert len(steps_file.read_text().splitlines()) == 5    # the rest cut off, one appended
    steps[1] = {"step": 2, "reason": "replaced"}
    round_trip()
    assert files() == ["checkpoint.steps.1.jsonl"]
    # a restart: a new writer goes on in the saved file, from the saved records
    saved = checkpoints_module.read(tmp_path, MPI.COMM_SELF)
    checkpoints = Checkpoints(tmp_path, MPI.COMM_SELF, 1)
    checkpoints.resume(saved)
    meta["steps"] = steps = saved.meta["steps"]       # as RunReport.resume holds them
    steps.append({"step": 8})
    round_trip()
    assert files() == ["checkpoint.steps.1.jsonl"]
    assert len((tmp_path / files()[0]).read_text().splitlines()) == len(steps) == 6
    # a steps file shorter than its checkpoint says
    text = (tmp_path / files()[0]).read_text()
    (tmp_path / files()[0]).write_text(text[:-40])
    with pytest.raises(SceneError) as caught:
        checkpoints_module.read(tmp_path, MPI.COMM_SELF)
    assert caught.value.field == "--restart" and "not a readable checkpoint" in str(caught.value)
    meta = {"written": 0}                             # a meta without steps
    checkpoints.write(_Scalars(), meta, 0)
    assert _normal(checkpoints_module.read(tmp_path, MPI.COMM_SELF).meta) == _normal(meta)


def test_probes_at_converged_steps_only(shared_tmp):
    """`output.iteration_probes = false` leaves the probes out of the iteration records and
    changes nothing else: the same Newton records and step probes as the default run (the
    probes read the state, they do not change it: equal bit for bit on the same ranks)."""
    raw = _contact_scene()
    every = Simulation(_scene(raw), COMM).run(shared_tmp / "every", quiet=True)
    steps = Simulation(_scene(raw, ["output.iteration_probes=false"]), COMM).run(
        shared_tmp / "steps", quiet=True)
    assert every["status"] == steps["status"] == "completed"
    assert len(every["steps"]) == len(steps["steps"]) >= 2
    for a, b in zip(every["steps"], steps["steps"], strict=True):
        assert a["probes"] == b["probes"] and (a["probes"] or not a["converged"])
        assert all(it["probes"] for it in a["iterations"])
        assert not any("probes" in it for it in b["iterations"])
        assert [{k: v for k, v in it.items() if k != "probes"} for it in a["iterations"]] \
            == b["iterations"]
