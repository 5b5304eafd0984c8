"""Rubber-press dome forming (section 4.4, demos/dome_forming.py --short): the cross-ply lay-up
A, four plies of table 4.1 with the film of table 4.2, on the coarse quarter (40 cells), pressed
to closure. Checked: closure, the z-balance of the tools and the d'Alembert force, the
penetrations, the contour's mirror symmetry about the diagonal and where it deviates from a
circle (fig. 4.14), S2 finite; the same with bending (closure, balance, the dynamic forces'
share, no rim fold at closure); the rim-fold measure against closed-form rims."""

import math

import numpy as np
import pytest
import structural
from util import COMM, load_demo

from fibre_dolfinx.outputs.export import export, read_materials
from fibre_dolfinx.outputs.formed_part import read_formed_part
from fibre_dolfinx.parts.tools import Motion
from fibre_dolfinx.scene import read_toml
from fibre_dolfinx.studies import dome


def test_dome_forming_cross_ply_to_closure(shared_tmp):
    results = load_demo("dome_forming").main(shared_tmp / "dome", short=True)
    assert "A" in results["layups"], results["failed"]      # closed, else why not
    r = results["layups"]["A"]
    raw = read_toml(load_demo("dome_forming").SCENE)
    mould = next(t for t in raw["tool"] if t["name"] == "mould")

    # closure: the last converged step is at the scene's duration, where the velocity curve
    # 100 mm/s for 0.45 s, then linearly down to 10 mm/s in 5/55 s, integrates to
    # 45 + 5 = 50 mm = the dome's height (closed form, to the 6 digits of the scene's times)
    assert r["closed"]
    travel = Motion([0, 0, -1], velocity=mould["velocity"]).displacement(
        raw["steps"]["duration"])
    assert math.isclose(travel, 45.0 + 0.5 * (100.0 + 10.0) * (0.540909 - 0.45), rel_tol=1e-12)
    assert abs(r["stroke_mm"] - dome.mould_stroke(raw)) < 1e-4
    assert abs(r["distance_to_closure_mm"][-1]) < 1e-4

    # the sheet has no z support (the symmetry planes fix x or y only): the z-forces of the
    # mould and the dome and the d'Alembert force balance the laminate's internal forces, which
    # sum to zero (translation invariance), at every converged step. What is left is Newton's
    # residual after quadratic convergence to ε_u ~ 1e-11, relative to the tool forces
    # (measured 6e-14)
    assert r["z_balance_relative"] < 1e-8

    # penetrations: the steel dome's penalty rule keeps it below penetration_tolerance (0.01)
    # of the laminate's 0.95 mm, re-solving with a stiffer κ where a step exceeds it; the
    # rubber's fixed κ = 1 N/mm³ (10 MPa over 10 mm) is compliant on purpose, and its
    # indentation stays below 5 % of the 10 mm rubber layer it stands for (linear rubber)
    assert r["dome_penetration_max_mm"] <= 0.01 * 0.95 * (1.0 + 1e-9)
    assert r["mould_penetration_max_mm"] < 0.5

    # lay-up A is mirror-symmetric about the diagonal (every ply a 0/90 fabric of equal
    # families, the dome axisymmetric); the unstructured mesh is not, so the contours agree
    # only to the discretisation error: below a quarter of the contour's own variation
    # r_max − r_min (measured 15 % on the coarse mesh: 2.5 mm of 17 mm)
    for asymmetry, deviation in zip(r["contour_diagonal_asymmetry_mm"], r["contour_deviation"],
                                    strict=True):
        assert asymmetry < 0.25 * deviation["range_mm"]
        # fig. 4.14: the cross-ply laminate deforms in the bias direction, the contour
        # furthest out near 45° (within the ~10° spacing of the coarse rim's vertices) and
        # nearest along the fibres (0° or 90°)
        assert 30.0 < deviation["angle_of_max_deg"] < 60.0
        assert min(abs(deviation["angle_of_min_deg"]), abs(deviation["angle_of_min_deg"] - 90)) \
            < 10.0
    # all plies of the cross-ply formed alike: the thesis' "both layers deformed equally"; the
    # top ply carries the tools' forces in the element (block 0), the others follow through
    # the film, so alike within the asymmetry above
    ranges = [d["range_mm"] for d in r["contour_deviation"]]
    assert max(ranges) - min(ranges) < 0.25 * max(ranges)

    # the wrinkling indicator exists and is finite on every ply at every step
    assert all(math.isfinite(v) for values in r["s2_min_MPa"].values() for v in values)
    assert all(0.0 <= f <= 1.0 for f in r["s2_negative_fraction"])
    assert math.isfinite(r["fibre_stress_max_MPa"])

    # exported for CalculiX (four plies, each element its section and orientations) and read
    # back (1e-9), solved by ccx under a uniform dilatation: every integration point used its
    # element's own ply orientation, and its largest principal stress lies along that ply's
    # exported 1-axis to within the element's normal spread + 0.01° (tests/structural.py;
    # measured: within the spread everywhere, the median 0.19°, on 37 coarse P2 elements that
    # curve by up to 45°, while the plies' axes range over 90°)
    if structural.CCX is not None:
        result = None
        if COMM.rank == 0:
            run = shared_tmp / "dome" / "layup_A"
            folder = run / "calculix"
            read_back = structural.check_read_back(run, folder / "read_back")
            part = read_formed_part(run)
            export(part, "calculix", folder / "model.inp", read_materials(
                structural.materials_file(folder / "ply.toml", structural.GLASS_PP), 4))
            result = (read_back, structural.orientations_in_ccx(folder / "model.inp", folder))
        read_back, solved = COMM.bcast(result, root=0)
        assert read_back["layers"] and read_back["plies"] == 4
        for key in ("calculix", "abaqus", "vtu", "thickness", "shear", "raw", "tangent"):
            assert read_back[key] < 1e-9, (key, read_back[key])
        assert solved["own_orientations"] and solved["points"] == 24 * solved["elements"]
        assert solved["worst_beyond_spread_deg"] < 0.01 and solved["median_deg"] < 0.5
        assert solved["axes_range_deg"] > 80.0
    COMM.barrier()


def test_default_scene_is_the_short_dome_forming():
    """`fibre-dolfinx run` (no scene) runs the dome forming of demos/dome_forming.toml on the
    coarse quarter: the two files agree in everything but the mesh size and the texts."""
    from fibre_dolfinx.scene import DEFAULT_SCENE, load_scene

    packaged, demo = read_toml(DEFAULT_SCENE), read_toml(load_demo("dome_forming").SCENE)
    assert packaged["mesh"]["params"].pop("elements") == dome.SHORT_MESH
    demo["mesh"]["params"].pop("elements")
    for raw in (packaged, demo):
        raw.pop("title"), raw.pop("description")
    assert packaged == demo
    assert load_scene(None)["mesh"]["params"]["elements"] == dome.SHORT_MESH


def test_dome_with_bending_closes_quasi_statically_and_fold_free(shared_tmp):
    """`demos/dome_forming.py --short --bending 0.5`: the cross-ply with every ply's bending
    (ML_P2_CMF, D = 0.5 N·mm) at a hundredth of the membrane's inertia, with mass-proportional
    damping, closes (50 mm, the closed form above); the z-forces of mould, dome, d'Alembert and
    damping balance to Newton's residual (1e-8, measured 7.9e-12); in the last 5 mm the dynamic
    forces are below 2 % of the mould's (issue 24's quasi-static bound; measured at most 0.92
    %); the rim has no fold at closure (the thesis' cross-ply, fig. 4.13: "formed without
    wrinkles"; measured: its largest waviness 0.026 mm against the 0.95 mm a fold must stand,
    where the membrane's short run leaves folds of up to 1.9 mm on 97 cells)."""
    results = load_demo("dome_forming").main(shared_tmp / "dome_bending", short=True,
                                             bending=0.5)
    assert "A" in results["layups"], results["failed"]
    r = results["layups"]["A"]
    assert r["closed"] and abs(r["distance_to_closure_mm"][-1]) < 1e-4
    assert r["z_balance_relative"] < 1e-8
    late = [v for v, d in zip(r["dynamic_share"], r["distance_to_closure_mm"], strict=True)
            if d <= 5.0]
    assert late and max(late) < 0.02, late
    assert r["rim_folds_end"]["count_blank"] == 0, r["rim_folds_end"]
    # and nowhere a fold stands on the dome: the lower face within less than the laminate's
    # thickness of it (measured 0.34 mm, one cell bridging the fillet), its map drawn
    assert r["height_above_dome_max_mm"] < 0.95, r["height_above_dome_max_mm"]
    assert (shared_tmp / "dome_bending" / "layup_A" / "height_above_dome_map.png").exists()
    assert r["dome_penetration_max_mm"] <= 0.01 * 0.95 * (1.0 + 1e-9)


def test_a_lay_up_that_stops_is_measured_to_where_it_stopped(shared_tmp):
    """A lay-up that gives up is a result: dome.run_layup returns where and why it stopped, and
    the measures of its converged steps (`measured`, read back from the summary the run wrote
    on giving up). Made to stop: the short cross-ply with at most 8 Newton iterations and no
    cut-back (measured: 31 increments, stopped at λ = 0.9457, 0.72 mm before closure; its
    failed attempt ends at ε_u = 7.4e-10, ε_d = 5.3e-9, five times the tolerance, far from
    round-off). Checked: the measured steps are the converged ones up to the stop, the stroke
    is the mould's at that load factor, and the z-forces balance there as in a closed run."""
    demo = load_demo("dome_forming")
    raw = read_toml(demo.SCENE)
    raw["solver"] = {**raw.get("solver", {}), "max_it": 8}
    raw["steps"]["max_cutbacks"] = 0
    r = dome.run_layup(raw, "A", shared_tmp / "stops", short=True, scene_path=demo.SCENE)
    assert not r["closed"] and "gave up at load factor" in r["failed"], r
    m = r["measured"]
    assert not m["closed"] and m["increments"] == len(m["load_factor"]) > 10
    assert m["load_factor"][-1] == pytest.approx(r["load_factor"], rel=1e-12)
    assert m["stroke_mm"] == pytest.approx(r["stroke_mm"], rel=1e-12)
    assert m["distance_to_closure_mm"][-1] == pytest.approx(dome.mould_stroke(raw)
                                                            - r["stroke_mm"], abs=1e-9)
    assert m["z_balance_relative"] < 1e-8


def test_rim_folds_count_and_height():
    """dome.rim_folds on rims of a closed form: z = z0 + 3 cos 4θ (the smooth, mirror-
    symmetric draw-in its fit removes) + a cos 4nθ, n folds per quarter (n − 1 inside, half a
    fold on each symmetry plane: 4 n in the blank), each a peak to valley of 2a (cos 4nθ, n ≥
    2, is orthogonal on a quarter to the fit's 1, cos 2θ, cos 4θ). Folds lower than the
    threshold do not count; a smooth rim has none."""
    theta = np.linspace(0.0, 0.5 * np.pi, 91)

    def rim(n: int, a: float) -> np.ndarray:
        z = -10.0 + 3.0 * np.cos(4 * theta) + a * np.cos(4 * n * theta)
        return np.column_stack([100.0 * np.cos(theta), 100.0 * np.sin(theta), z])

    for n, a in ((2, 0.8), (5, 1.5), (7, 0.6)):
        folds = dome.rim_folds(rim(n, a)[::-1], threshold=0.95)       # (any point order)
        assert folds["count_blank"] == 4 * n, (n, folds)
        # peak to valley 2a within 3 %: on the 91 samples the least-squares fit is not exactly
        # orthogonal to cos 4nθ (it takes 0.2–1.8 % of a fold's height, measured); the peaks
        # at multiples of 90°/n within the 1° sample spacing
        assert np.allclose(folds["heights_mm"], 2 * a, rtol=0.03), folds
        angles = sorted(folds["angles_deg"])
        assert np.allclose(angles, np.linspace(0.0, 90.0, n + 1), atol=1.0), angles
    assert dome.rim_folds(rim(5, 0.4), threshold=0.95)["count_blank"] == 0    # 0.8 mm < 0.95
    assert dome.rim_folds(rim(3, 0.0), threshold=0.95)["count_blank"] == 0
