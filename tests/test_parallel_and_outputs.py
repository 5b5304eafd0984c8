"""The same scene on 1 and 2 ranks; outputs that keep their data; the CLI end to end."""

import json
import subprocess
import sys

import numpy as np
from util import COMM, clean_env, cli, run_raw

from fibre_dolfinx.scene import DEFAULT_SCENE, read_toml
from fibre_dolfinx.step_files import read_steps


def test_same_probes_on_one_and_two_ranks(shared_tmp):
    """The default scene (shortened to 3 steps) in this communicator and in a child MPI job of
    the other size: probes agree to the solver tolerance (ε_u ≤ 1e-8 gives forces to ~1e-8
    relative; 1e-7 leaves a margin for the different summation orders)."""
    here = run_raw(read_toml(DEFAULT_SCENE), shared_tmp / "here",
                   ["steps.count=3", "output.fields=false", "output.plots=false"])
    other = 1 if COMM.size > 1 else 2
    result = cli(["run", "--out", str(shared_tmp / "other"), "--set", "steps.count=3",
                  "--set", "output.fields=false", "--set", "output.plots=false"], ranks=other)
    assert result.returncode == 0, result.stderr[-2000:]
    there = json.loads((shared_tmp / "other" / "summary.json").read_text())
    assert there["ranks"] == other and here["ranks"] == COMM.size
    for mine, theirs in zip(here["steps"], there["steps"], strict=True):
        for name, value in mine["probes"].items():
            assert abs(value - theirs["probes"][name]) <= 1e-7 * max(1.0, abs(value)), name


def test_outputs_keep_their_data(shared_tmp):
    """P1 displacement → XDMF/HDF5 with every dof; the cell fields hold the values the probes
    see (LTR: one quadrature point = the midpoint); plots and JSON are written."""
    summary = run_raw(read_toml(DEFAULT_SCENE), shared_tmp, ["steps.count=2"])
    files = summary["outputs"]
    for key in ("displacement", "fields", "convergence_plot", "probe_plot", "shear_angle_map",
                "json"):
        assert key in files
    steps = read_steps(shared_tmp / "displacement.xdmf")       # one h5 file per step
    assert [s["time"] for s in steps] == [0.5, 1.0]
    u, nodes = steps[-1]["fields"]["displacement"], steps[-1]["geometry"].shape[0]
    assert u.shape[0] == nodes == summary["mesh"]["vertices"]
    last = read_steps(shared_tmp / "fields.xdmf")[-1]["fields"]
    strain, shear = last["fibre_strain_1"], last["shear_angle"]
    probes = summary["steps"][-1]["probes"]
    # every field, the fibre directions' components too, has one value per cell
    assert {"fibre_direction_1_x", "fibre_direction_1_y"} <= set(last)
    assert all(values.shape == (summary["mesh"]["cells"], 1) for values in last.values())
    assert "Center=\"Node\"" not in (shared_tmp / "fields.xdmf").read_text()
    unit = np.hypot(last["fibre_direction_2_x"], last["fibre_direction_2_y"])
    assert np.allclose(unit, 1.0, atol=1e-12, rtol=0)           # a unit vector, to round-off
    assert abs(strain.max() - probes["max_fibre_strain"]) < 1e-14
    assert abs(shear.max() - probes["max_shear_angle_deg"]) < 1e-10


def test_quadratic_displacement_goes_to_vtk(shared_tmp):
    """A P2 displacement is written to VTK with all its nodes (XDMF would keep the vertices)."""
    summary = run_raw(read_toml(DEFAULT_SCENE), shared_tmp,
                      ["element.type=QTR", "steps.count=1", "bc.1.displacement.y=2.0"])
    assert summary["outputs"]["displacement"].endswith(".pvd")
    points = 0
    if COMM.rank == 0:
        for piece in (shared_tmp / "displacement.steps").glob("step_000001_p*_000000.vtu"):
            text = piece.read_text()
            points += int(text.split('NumberOfPoints="')[1].split('"')[0])
    points = COMM.bcast(points, root=0)
    nodes = summary["dofs"] // 2
    assert points >= nodes > summary["mesh"]["vertices"]     # pieces may repeat shared nodes


def test_cli_run_writes_summary_and_progress(shared_tmp):
    """`python3 -m fibre_dolfinx run` prints one progress line per step and the output folder."""
    out = shared_tmp / "cli"
    result = cli(["run", "demos/appendix_c3_one_element.toml", "--out", str(out),
                  "--json", str(shared_tmp / "c3.json")], ranks=1)
    assert result.returncode == 0, result.stderr[-2000:]
    lines = [line for line in result.stdout.splitlines() if line.strip()]
    assert lines[0].startswith("step 1 of 1  load factor 1.0000  10 Newton its")
    assert "elapsed" in lines[0] and "left" in lines[0]
    assert lines[-1].startswith("done in") and str(out) in lines[-1]
    summary = json.loads((shared_tmp / "c3.json").read_text())
    assert summary["status"] == "completed"
    assert abs(summary["steps"][0]["probes"]["u_top"] - 1.088627323651718) < 1e-14
    for key in ("total_s", "jit_s", "assemble_s", "solve_s"):
        assert summary["timing"][key] >= 0.0
    record = summary["steps"][0]["iterations"][3]
    assert {"eps_u", "eps_d", "power_d", "probes"} <= set(record)
    assert np.isclose(record["power_d"], 1.598, atol=1e-3)


ONE_RANK_FAILS = """
from mpi4py import MPI
from fibre_dolfinx.runner import Simulation
from fibre_dolfinx.scene import load_scene

simulation = Simulation(load_scene(None, ["steps.count=1", "output.fields=false"]))
original = simulation.problem.before_assembly

def before_assembly():
    if MPI.COMM_WORLD.rank == 1:
        raise RuntimeError("deliberate failure inside a SNES callback on rank 1")
    original()

simulation.problem.before_assembly = before_assembly
simulation.run("{out}", quiet=True)
"""


def test_an_exception_inside_snes_on_one_rank_aborts_all(shared_tmp):
    """A Python exception in a SNES callback on one rank aborts the MPI job: the other rank
    would otherwise wait forever in the next collective call (the timeout would fire)."""
    script = shared_tmp / "one_rank_fails.py"
    if COMM.rank == 0:
        script.write_text(ONE_RANK_FAILS.format(out=shared_tmp / "out"))
    COMM.barrier()
    result = None
    if COMM.rank == 0:
        proc = subprocess.run(["mpirun", "--oversubscribe", "-n", "2", sys.executable,
                               str(script)], capture_output=True, text=True, timeout=240,
                              env=clean_env())
        result = (proc.returncode, proc.stderr)
    returncode, stderr = COMM.bcast(result, root=0)
    assert returncode != 0
    assert "deliberate failure inside a SNES callback on rank 1" in stderr


def test_schema_lists_every_table_law_and_geometry():
    """`fibre-dolfinx schema` documents every law's and every mesh builder's parameters with
    their defaults (the cylinder's pattern among them)."""
    from fibre_dolfinx.materials import LAWS
    from fibre_dolfinx.mesh import MESH_DIR

    result = cli(["schema"], ranks=1)
    assert result.returncode == 0, result.stderr[-2000:]
    text = result.stdout
    for law in LAWS:
        assert f'[material] law = "{law}"' in text, law
    for file in MESH_DIR.glob("[!_]*.py"):
        assert f'geometry = "{file.stem}"' in text, file.stem
    cylinder = text.split('geometry = "cylinder"]')[1].split("\n\n")[0]
    assert "pattern            default 'alternating'" in cylinder
