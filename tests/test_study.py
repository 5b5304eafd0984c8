"""Parameter studies (fibre-dolfinx study, fibre_dolfinx.study): a grid of cases into one table,
failed cases as rows, and a study that resumes after one case is removed from its output."""

import json
import shutil

import pytest
from util import COMM, cli

from fibre_dolfinx.core.errors import SceneError
from fibre_dolfinx.scene import BIAS_EXTENSION_SCENE
from fibre_dolfinx.study import read_study, validate_cases

STUDY = f'''
base = "{BIAS_EXTENSION_SCENE}"
probes = ["clamp_force_N"]
set = ["output.fields=false", "output.plots=false"]

[grid]
"steps.count" = [2, 4]

[[case]]
name = "too few cut-backs"        # a case that fails: 1 step to 40 mm, no cut-back allowed
set = {{ "steps.count" = 1, "steps.max_cutbacks" = 0, "solver.max_it" = 3 }}

[[plot]]
x = "steps.count"
y = "iterations"
'''


def table(folder) -> dict:
    data = json.loads((folder / "study.json").read_text())
    return {r["case"]: r for r in data["rows"]}


def test_a_study_runs_resumes_and_keeps_failures(shared_tmp):
    """Three cases: the bias extension to 40 mm in 2 and 4 steps (elastic, so the same final
    clamp force to the solver's tolerance, 1e-7 relative, with more Newton iterations for
    fewer steps) and one that fails (a row with its reason). Removing one case's folder and
    running again runs that case only; the others are kept."""
    study = shared_tmp / "steps.toml"
    if COMM.rank == 0:
        study.write_text(STUDY)
    COMM.barrier()
    out = shared_tmp / "out"
    first = cli(["study", str(study), "--out", str(out)], ranks=1)
    assert first.returncode == 0, first.stderr[-2000:]
    rows = table(out)
    assert [rows[c]["status"] for c in ("count_2", "count_4", "too_few_cut-backs")] == [
        "completed", "completed", "failed"]
    assert "gave up" in rows["too_few_cut-backs"]["reason"]
    assert rows["count_2"]["clamp_force_N"] == pytest.approx(rows["count_4"]["clamp_force_N"],
                                                            rel=1e-7)
    assert rows["count_2"]["iterations"] > 0 and rows["count_4"]["steps"] == 4
    assert (out / "study.csv").is_file()
    assert (out / "study_0_iterations_vs_steps.count.png").is_file()
    if COMM.rank == 0:
        shutil.rmtree(out / "count_4")
    COMM.barrier()
    again = cli(["study", str(study), "--out", str(out)], ranks=1)
    assert again.returncode == 0, again.stderr[-2000:]
    resumed = table(out)
    assert resumed["count_2"]["resumed"] and not resumed["count_4"]["resumed"]
    # the recomputed case is the same computation in another process: bitwise with the same
    # BLAS and threads, else its last bits; Newton converged to ε_u ≤ 1e-9 leaves the force
    # to ~1e-9 relative, a wrong case or scene moves it by O(1)
    assert resumed["count_4"]["clamp_force_N"] == pytest.approx(rows["count_4"]["clamp_force_N"],
                                                               rel=1e-9)


def test_a_bad_case_is_named_before_anything_runs(shared_tmp):
    study = shared_tmp / "bad.toml"
    if COMM.rank == 0:
        study.write_text(STUDY.replace('"steps.count" = [2, 4]', '"steps.count" = [2, -4]'))
    COMM.barrier()
    with pytest.raises(SceneError, match="case count_-4: steps.count"):
        validate_cases(read_study(study))


def test_study_command_line_errors_are_scene_errors(shared_tmp):
    """`study --out FILE`, an unknown `--case`, a `--set` of a varied path or without `=`, a
    bad value for every case: exit 2 and the one line `fibre-dolfinx: scene error: FIELD =
    VALUE: why` of `run`, before any case runs (two through the command line, in child
    processes; the rest in process, cheaper)."""
    from fibre_dolfinx.study import select
    study, a_file = shared_tmp / "study.toml", shared_tmp / "a_file"
    if COMM.rank == 0:
        study.write_text(STUDY)
        a_file.write_text("")
    COMM.barrier()
    cases = [(["--out", str(a_file)], "--out = "),
             (["--out", str(shared_tmp / "out"), "--set", "solver.eps_u=-1"],
              "case count_2: solver.eps_u = -1")]
    for extra, start in cases:
        result = cli(["study", str(study), *extra])
        lines = result.stderr.strip().splitlines()
        assert result.returncode == 2 and len(lines) == 1, (extra, result.stderr[-2000:])
        assert lines[0].startswith("fibre-dolfinx: scene error: " + start), lines
    assert not (shared_tmp / "out" / "count_2").exists()
    read = read_study(study)
    for overrides, names, message in (
            ([], ["nope"], "--case = 'nope': no such case; the study's cases: count_2, "),
            (["steps.count=3"], [], "--set = 'steps.count=3': the study varies"),
            (["steps.count"], [], "--set = 'steps.count': expected KEY=VALUE")):
        with pytest.raises(SceneError) as caught:
            select(read, overrides, names)
        assert str(caught.value).startswith(message), caught.value


def test_study_set_and_case_filter(shared_tmp, monkeypatch):
    """`--case` runs the named cases only and `--set` reaches every one of them (after the
    study's own set): in process, with the case runner replaced by a recorder."""
    import fibre_dolfinx.study as study_module
    path = shared_tmp / "study.toml"
    if COMM.rank == 0:
        path.write_text(STUDY)
    COMM.barrier()
    ran = []

    def record(study, name, values, folder):
        ran.append((name, study_module.case_overrides(study, values)))
        return {"status": "failed", "reason": "not run", "wall_s": 0.0, "summary": None}
    monkeypatch.setattr(study_module, "run_case", record)
    monkeypatch.setattr(study_module, "plot_study", lambda *args: None)
    out = shared_tmp / f"filtered{COMM.rank}"
    rows = study_module.run_study(path, out, say=lambda text: None,
                                  overrides=["solver.eps_d=1e-7"], cases=["count_4"])
    assert [r["case"] for r in rows] == ["count_4"]
    assert ran == [("count_4", ["output.fields=false", "output.plots=false",
                                "solver.eps_d=1e-7", "steps.count=4"])]
