"""The chapter-3 study demos run in --short mode on the test's ranks and write their JSON and
PNG; a few of their figures are checked (the full studies' figures are in the demos' output)."""

import json
import runpy
import sys

import pytest
from util import COMM, DEMOS

from fibre_dolfinx.locking import pin_jointed_shear_angle


def run_demo(name: str, out) -> dict:
    argv = sys.argv
    sys.argv = [str(DEMOS / name), "--short", "--out", str(out)]
    try:
        runpy.run_path(str(DEMOS / name), run_name="__main__")
    finally:
        sys.argv = argv
    COMM.barrier()
    stem = name.removeprefix("locking_").removesuffix(".py")
    assert (out / f"{stem}.png").is_file()
    return json.loads((out / f"{stem}.json").read_text())


def test_fig34_demo(shared_tmp):
    """Every case of fig. 3.4 is there; the constraint ratios of the thesis' text."""
    data = run_demo("locking_fig34.py", shared_tmp / "fig34")
    assert len(data["cases"]) == 14
    assert data["constraint_ratios"]["LTR"] == pytest.approx(0.5)
    assert data["constraint_ratios"]["SQTR_SRI"] == pytest.approx(1.25)


def test_refinement_demo(shared_tmp):
    """The short reference (crossed 8x16 … 32x64) is within 0.2 % of the full study's
    F_∞ = 1.00608 N (levels 32 … 128: order 0.99, stable to 0.002 % when the coarsest level
    is dropped); QTR_SRI approaches it from below."""
    data = run_demo("locking_refinement.py", shared_tmp / "refinement")
    assert abs(data["reference"]["limit"] / 1.00608 - 1.0) < 2e-3
    errors = [r["error"] for r in data["rows"] if r["element"] == "QTR_SRI"]
    assert all(e < 0 for e in errors) and errors == sorted(errors)


def test_large_elongation_demo(shared_tmp):
    """Locking unaligned LTR stays far above the aligned force up to 15 mm; the aligned
    central shear follows the pin-jointed net closer for stiffer fibres."""
    data = run_demo("locking_large_elongation.py", shared_tmp / "large")
    assert min(data["curves"]["LTR right 2x4"]["normalised_at_1_5_10_15mm"]) > 50.0
    gamma = pin_jointed_shear_angle(50.0, 100.0, 15.0)
    deviations = [gamma - row["central_shear_deg"] for row in data["shear"]]
    assert deviations[0] > deviations[-1] > 0.0


def test_step_size_demo(shared_tmp):
    """Fig. 3.6 ordering on mesh A: CMF > fully integrated > SRI."""
    data = run_demo("locking_step_size.py", shared_tmp / "step")
    steps = {r["element"]: r["largest_step_mm"] for r in data["rows"]}
    assert steps["QTR_CMF"] > steps["QTR"] > steps["QTR_SRI"]


def test_speed_error_demo(shared_tmp):
    """CSV, JSON and the Pareto plot are written; the SRI quadrilateral, the thesis' best 2D
    element, is on the Pareto front."""
    data = run_demo("locking_speed_error.py", shared_tmp / "speed")
    assert (shared_tmp / "speed" / "speed_error.csv").is_file()
    assert any(r["element"] == "QUAD_SRI" for r in data["pareto_front"])
    assert all(set(r) >= {"setup_s", "jit_s", "assemble_s", "solve_s", "total_s"}
               for r in data["rows"])
