"""The same scene on 1 and 2 ranks; outputs that keep their data; the CLI end to end."""

import copy
import json
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from util import COMM, REPO, clean_env, cli, cli_per_rank, run_raw

from fibre_dolfinx.outputs import step_files
from fibre_dolfinx.outputs.step_files import read_steps, step_times
from fibre_dolfinx.scene import BIAS_EXTENSION_SCENE, read_toml


def test_same_probes_on_one_and_two_ranks(shared_tmp):
    """The default scene (shortened to 3 steps) in this communicator and in a child MPI job of
    the other size: probes agree to the solver tolerance (ε_u ≤ 1e-8 gives forces to ~1e-8
    relative; 1e-7 leaves a margin for the different summation orders)."""
    here = run_raw(read_toml(BIAS_EXTENSION_SCENE), shared_tmp / "here",
                   ["steps.count=3", "output.fields=false", "output.plots=false"])
    other = 1 if COMM.size > 1 else 2
    result = cli(["run", str(BIAS_EXTENSION_SCENE), "--out", str(shared_tmp / "other"),
                  "--set", "steps.count=3",
                  "--set", "output.fields=false", "--set", "output.plots=false"], ranks=other)
    assert result.returncode == 0, result.stderr[-2000:]
    there = json.loads((shared_tmp / "other" / "summary.json").read_text())
    assert there["ranks"] == other and here["ranks"] == COMM.size
    for mine, theirs in zip(here["steps"], there["steps"], strict=True):
        for name, value in mine["probes"].items():
            assert abs(value - theirs["probes"][name]) <= 1e-7 * max(1.0, abs(value)), name


def test_outputs_keep_their_data(shared_tmp):
    """P1 displacement → XDMF/HDF5 with every dof; the cell fields hold the values the probes
    see (LTR: one quadrature point = the midpoint); plots and JSON are written, the plots as
    non-empty PNG files (rank 0 writes them: checked there, the verdict broadcast)."""
    summary = run_raw(read_toml(BIAS_EXTENSION_SCENE), shared_tmp, ["steps.count=2"])
    files = summary["outputs"]
    for key in ("displacement", "fields", "convergence_plot", "probe_plot", "shear_angle_map",
                "json"):
        assert key in files
    COMM.barrier()
    pngs = None
    if COMM.rank == 0:
        pngs = {}
        for key in ("convergence_plot", "probe_plot", "shear_angle_map"):
            path = Path(files[key])
            pngs[key] = (path.suffix == ".png" and path.is_file() and path.stat().st_size > 1000
                         and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n")
    pngs = COMM.bcast(pngs, root=0)
    assert all(pngs.values()), pngs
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
    summary = run_raw(read_toml(BIAS_EXTENSION_SCENE), shared_tmp,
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
    progress = re.match(r"step 1 of 1  load factor 1\.0000  (\d+) Newton its", lines[0])
    assert progress and "elapsed" in lines[0] and "left" in lines[0]
    assert lines[-1].startswith("done in") and str(out) in lines[-1]
    summary = json.loads((shared_tmp / "c3.json").read_text())
    assert summary["status"] == "completed"
    # the line counts the step's iterations; machine precision at iteration 9 (table C.1), the
    # round-off stop one or two later: 10 here before, 11 on an AMD EPYC (OpenBLAS' last bits)
    assert int(progress.group(1)) == len(summary["steps"][0]["iterations"]) - 1
    assert int(progress.group(1)) in (10, 11)
    assert abs(summary["steps"][0]["probes"]["u_top"] - 1.088627323651718) < 1e-14
    timing = summary["timing"]
    for key in ("total_s", "jit_s", "assemble_s", "solve_s", "local_updates_s", "monitor_s",
                "step_probes_s", "commit_s", "output_s", "journal_s", "checkpoint_s"):
        assert timing[key] >= 0.0
    # the ledger's parts are disjoint spans of the run (local updates inside the assembly;
    # the set-up before the first step, mesh and forms, is in the total only)
    assert timing["local_updates_s"] <= timing["assemble_s"]
    parts = sum(timing[k] for k in ("jit_s", "assemble_s", "solve_s", "monitor_s",
                                    "step_probes_s", "commit_s", "output_s", "journal_s",
                                    "checkpoint_s"))
    assert parts <= timing["total_s"], timing
    record = summary["steps"][0]["iterations"][3]
    assert {"eps_u", "eps_d", "power_d", "probes"} <= set(record)
    assert np.isclose(record["power_d"], 1.598, atol=1e-3)


ONE_RANK_FAILS = """
from mpi4py import MPI
from fibre_dolfinx.runner import Simulation
from fibre_dolfinx.scene import BIAS_EXTENSION_SCENE, load_scene

simulation = Simulation(load_scene(BIAS_EXTENSION_SCENE, ["steps.count=1",
                                                  "output.fields=false"]))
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
    from fibre_dolfinx.mesh.build import builder_names
    from fibre_dolfinx.physics.materials import LAWS

    result = cli(["schema"], ranks=1)
    assert result.returncode == 0, result.stderr[-2000:]
    text = result.stdout
    for law in LAWS:
        assert f'[material] law = "{law}"' in text, law
    assert len(builder_names()) >= 6              # the walk found the builders
    for name in builder_names():
        assert f'geometry = "{name}"' in text, name
    cylinder = text.split('geometry = "cylinder"]')[1].split("\n\n")[0]
    assert "pattern            default 'alternating'" in cylinder


def _console_script(args: list[str], **env: str):
    """The installed console script `fibre-dolfinx` (next to this interpreter: .venv/bin) on
    one rank, run from rank 0; the CompletedProcess on every rank."""
    script = Path(sys.executable).parent / "fibre-dolfinx"
    result = None
    if COMM.rank == 0:
        proc = subprocess.run([str(script), *args], capture_output=True, text=True,
                              timeout=300, env=clean_env(**env), cwd=REPO)
        result = subprocess.CompletedProcess(proc.args, proc.returncode, proc.stdout,
                                             proc.stderr)
    return COMM.bcast(result, root=0)


def test_console_script_check_validates_without_compiling(shared_tmp):
    """`fibre-dolfinx check SCENE`, through the console script pyproject.toml installs:
    validates scene, mesh and tags and says so in one line, exit status 0, without compiling
    a form (a fresh JIT cache holds no form kernel: only the elements of the function spaces,
    which 0.5.2 compiles when it creates them); a bad value is exit status 2 with the
    one-line error naming the field."""
    script = Path(sys.executable).parent / "fibre-dolfinx"
    assert script.is_file(), f"{script}: the console script is not installed (.ci/setup)"
    cache = shared_tmp / "jit_cache"
    good = _console_script(["check", "demos/appendix_c3_one_element.toml"],
                           XDG_CACHE_HOME=str(cache))
    assert good.returncode == 0, good.stderr[-2000:]
    title = read_toml(REPO / "demos" / "appendix_c3_one_element.toml")["title"]
    assert good.stdout.strip() == f"scene OK: {title}"
    compiled = COMM.bcast([p.name for p in cache.rglob("*.so")] if cache.exists() else [],
                          root=0)
    assert not [name for name in compiled if name.startswith("libffcx_forms")], compiled
    bad = _console_script(["check", "demos/appendix_c3_one_element.toml", "--set",
                           "kinematics.kind=shell"])
    assert bad.returncode == 2
    lines = [line for line in bad.stderr.splitlines() if not line.startswith("INFO:")]
    assert len(lines) == 1 and lines[0].startswith("fibre-dolfinx: scene error: kinematics.kind")


def test_cli_verbose_and_petsc_options(shared_tmp):
    """`run --verbose` prints one line per Newton iteration (iteration, ε_u, ε_d, power):
    on table C.1's run the printed powers are the thesis' (its row i shows n_{i+1}: 1.60,
    1.83, 1.84, 1.98, 2.03, 2.00 printed on iterations 3–8); `--petsc ksp_view=` reaches the
    solver's KSP (its view is printed, under the solver's prefix) without changing the answer
    (u = the
    thesis' 1.088627323651718 to 5e-15); a `--petsc` item without a key is exit status 2."""
    out = shared_tmp / "verbose"
    result = cli(["run", "demos/appendix_c3_one_element.toml", "--out", str(out), "--verbose",
                  "--petsc", "ksp_view="], ranks=1)
    assert result.returncode == 0, result.stderr[-2000:]
    iterations = [line.split() for line in result.stdout.splitlines()
                  if line.strip().startswith("it ")]
    summary = json.loads((out / "summary.json").read_text())
    records = summary["steps"][0]["iterations"]
    assert [int(words[1]) for words in iterations] == [r["iteration"] for r in records]
    powers = {int(words[1]): words[-1] for words in iterations}
    assert [powers[k] for k in range(3, 9)] == ["1.60", "1.83", "1.84", "1.98", "2.03", "2.00"]
    assert "KSP Object: (fibre0_)" in result.stdout
    assert abs(summary["steps"][0]["probes"]["u_top"] - 1.088627323651718) < 5e-15
    bad = cli(["run", "demos/appendix_c3_one_element.toml", "--out", str(shared_tmp / "bad"),
               "--petsc", "=1"], ranks=1)
    assert bad.returncode == 2 and "scene error: --petsc" in bad.stderr


FIXTURE_FAILS = """
import pytest
from mpi4py import MPI


@pytest.fixture
def broken():
    MPI.COMM_WORLD.barrier()          # both ranks are past their collection
    if MPI.COMM_WORLD.rank == 1:
        raise RuntimeError("deliberate failure in a fixture on rank 1")
    MPI.COMM_WORLD.barrier()          # rank 0 waits here: forever, without the abort
    return 1


@pytest.mark.serial
def test_serial_only():
    pass


def test_uses_it(broken):
    assert broken == 1
"""


def test_an_exception_in_a_fixture_on_one_rank_aborts_all(shared_tmp):
    """tests/conftest.py in a child pytest on 2 ranks: a fixture that raises on one rank
    aborts the MPI job (the other rank would wait forever in its next collective call), and
    rank 0 lists the serial-only tests it skipped in $FIBRE_DOLFINX_SERIAL_IDS for the serial
    pass of .ci/setup."""
    child = shared_tmp / "child"
    ids = shared_tmp / "serial_ids"
    if COMM.rank == 0:
        child.mkdir()
        for name in ("conftest.py", "comm.py"):
            (child / name).write_text((REPO / "tests" / name).read_text())
        (child / "test_fixture.py").write_text(FIXTURE_FAILS)
    COMM.barrier()
    result = None
    if COMM.rank == 0:
        proc = subprocess.run(
            ["mpirun", "--oversubscribe", "-n", "2", sys.executable, "-m", "mpi4py", "-m",
             "pytest", "-q", "-p", "no:cacheprovider", "test_fixture.py"],
            capture_output=True, text=True, timeout=120, cwd=child,
            env=clean_env(FIBRE_DOLFINX_SERIAL_IDS=str(ids),
                          FIBRE_DOLFINX_TEST_TMP=str(child)))
        result = (proc.returncode, proc.stderr, ids.read_text() if ids.exists() else None)
    returncode, stderr, listed = COMM.bcast(result, root=0)
    assert returncode != 0
    assert "deliberate failure in a fixture on rank 1" in stderr
    assert "(fixture set-up)" in stderr
    assert listed == "test_fixture.py::test_serial_only\n"


@pytest.mark.parametrize("ranks", [1, 2])
def test_a_full_disk_is_one_line_exit_4_and_the_run_restarts(shared_tmp, ranks):
    """`--out` on a 200 kB tmpfs (mounted here as root; skipped where mounting is refused):
    the bias extension's 6 steps need ~0.5 MB. Every rank exits with 4, rank 0 prints one line
    naming the step file and "no space left", every step the indexes list is readable, the
    summary says failed; with the file system grown (a remount) `--restart` completes all 6
    steps into the same directory, the indexes listing each once."""
    folder = shared_tmp / "small"
    mounted = None
    if COMM.rank == 0:
        folder.mkdir()
        mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=200k", "tmpfs",
                                  str(folder)], capture_output=True).returncode == 0
    if not COMM.bcast(mounted, root=0):
        pytest.skip("mounting a tmpfs is not permitted here")
    try:
        out = folder / "out"
        args = ["run", str(BIAS_EXTENSION_SCENE), "--out", str(out), "--set", "steps.count=6",
                "--set", "output.plots=false"]
        statuses, errors, _ = cli_per_rank(args, ranks=ranks)
        assert statuses == {r: 4 for r in range(ranks)}, (statuses, errors)
        lines = [line for rank_lines in errors.values() for line in rank_lines]
        assert len(lines) == 1 and errors[0] == lines, errors
        assert re.match(r"fibre-dolfinx: output error: \S+step_\d{6}\.h5: no space left on "
                        r"device", lines[0]), lines
        written = None
        if COMM.rank == 0:
            summary = json.loads((out / "summary.json").read_text())
            written = {"status": summary["status"], "message": summary["message"],
                       "steps": [len(read_steps(out / f"{name}.xdmf"))
                                 for name in ("displacement", "fields")]}
            subprocess.run(["mount", "-o", "remount,size=4m", str(folder)], check=True)
        written = COMM.bcast(written, root=0)
        assert written["status"] == "failed" and "no space left" in written["message"]
        assert 1 <= min(written["steps"]) < 6, written
        again = cli(["run", str(BIAS_EXTENSION_SCENE), "--restart", str(out), "--set",
                     "steps.count=6", "--set", "output.plots=false"], ranks=ranks)
        assert again.returncode == 0, again.stderr[-2000:]
        if COMM.rank == 0:
            assert json.loads((out / "summary.json").read_text())["status"] == "completed"
            for name in ("displacement", "fields"):
                times = [s["time"] for s in read_steps(out / f"{name}.xdmf")]
                assert np.allclose(times, np.arange(1, 7) / 6, rtol=0, atol=1e-12), times
    finally:
        COMM.barrier()
        if COMM.rank == 0:
            subprocess.run(["umount", str(folder)], check=False)


def test_read_steps_of_a_missing_index_raises(shared_tmp):
    """A misspelt index (or a run without fields) is an error, not an empty list of steps."""
    with pytest.raises(FileNotFoundError, match="no such step index"):
        read_steps(shared_tmp / "displacment.xdmf")


@pytest.mark.parametrize("kind", ["xdmf", "vtk"])
def test_the_index_is_elementtrees_whole_serialisation(kind):
    """The step index spells each entry once (step_files.index_text) instead of serialising
    every entry again at every step; its text must be, to the byte, what ElementTree's
    indentation and serialisation of the whole index gave (the code before, here the
    reference), for no entry, one, and several with nested items, attributes to escape
    (& < " in a name) and text."""
    entries = []
    for k in range(3):
        if kind == "vtk":
            entry = ET.Element("DataSet", timestep=repr(0.1 * k), file=f"d&<\"/s_{k}.pvtu")
        else:
            entry = ET.Element("Grid", Name=f"step_{k}", GridType="Uniform")
            topology = ET.SubElement(entry, "Topology", TopologyType="Triangle")
            ET.SubElement(topology, "DataItem", Format="HDF").text = f"a&b.steps/s_{k}.h5:/x"
            ET.SubElement(entry, "Time", Value=repr(0.1 * k))
        entries.append(entry)
    for count in range(len(entries) + 1):
        chosen = [copy.deepcopy(e) for e in entries[:count]]
        root = step_files._skeleton("dis<p&", kind, [copy.deepcopy(e) for e in chosen])
        ET.indent(root)
        whole = step_files._document(kind, ET.tostring(root, encoding="unicode"))
        texts = [step_files._entry_text(e, kind) for e in chosen]
        assert step_files.index_text("dis<p&", kind, texts) == whole
        assert len(ET.fromstring(whole.split("\n", 2 if kind == "xdmf" else 1)[-1])) > 0


def test_steps_are_read_by_time(shared_tmp):
    """read_steps(path, times) reads the steps at those times only, the same arrays as the
    whole series read gives; step_times lists them from the index alone."""
    run_raw(read_toml(BIAS_EXTENSION_SCENE), shared_tmp, ["steps.count=3"])
    index = shared_tmp / "fields.xdmf"
    every = read_steps(index)
    assert step_times(index) == [s["time"] for s in every] and len(every) == 3
    middle, = read_steps(index, [every[1]["time"]])
    assert middle["name"] == every[1]["name"]
    assert all(np.array_equal(middle["fields"][k], v) for k, v in every[1]["fields"].items())
    assert read_steps(index, [0.123]) == []
