"""Every literate demo script runs (in its --short mode when it has one) and writes its JSON."""

import runpy
import sys
from pathlib import Path

import pytest
from util import COMM, DEMOS

SCRIPTS = sorted(p.name for p in DEMOS.glob("*.py"))


@pytest.mark.parametrize("name", SCRIPTS)
def test_demo_runs(name, shared_tmp, monkeypatch):
    script = DEMOS / name
    argv = [str(script), "--out", str(shared_tmp)]
    if "--short" in script.read_text():
        argv.append("--short")
    monkeypatch.setattr(sys, "argv", argv)
    runpy.run_path(str(script), run_name="__main__")
    COMM.barrier()
    written = sorted(Path(shared_tmp).glob("*.json"))
    assert written, f"{name} wrote no JSON summary into its output folder"
