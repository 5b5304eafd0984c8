"""Section 2.6.2, the McKibben actuator (figs. 2.10–2.12): the demo's short run — eighths of
the actuator on the thesis' mesh density (5 x 31 divisions of the 90° sector of half the
length, 310 triangles for the thesis' 2480) and one refinement, a uniform slice without caps —
against the closed forms of Gaylord and Klute and the uniform braided tube
(fibre_dolfinx.analytic.BraidedTube). The demo runs once; every test reads its results."""

import math

import numpy as np
from util import load_demo

from fibre_dolfinx import analytic

MAGIC = analytic.magic_angle_deg()
R0, H0, THETA0 = 8.7, 2.4, math.radians(17.69)
_RESULTS: dict = {}


def results(tmp) -> dict:
    """The demo's short run (about 20 s on 2 ranks with a warm JIT cache), made by the first
    test that asks, inside its call so that an error on one rank aborts all (conftest)."""
    if not _RESULTS:
        _RESULTS.update(load_demo("mckibben").main(tmp / "mckibben", short=True))
    return _RESULTS


def _isobaric(curve: dict) -> tuple[np.ndarray, np.ndarray]:
    return np.array(curve["lambda"]), np.array(curve["force_N"])


def test_uniform_slice_is_the_analytic_braided_tube(shared_tmp):
    """A slice without caps deforms uniformly, so the FE must be the analytic tube up to the
    chord error of its 80-gon: its enclosed area is short by 1 − sin(2π/n)/(2π/n) = 1.0e-3 of
    the circle's, the perimeter by 2.6e-4. Wall force within 2e-3 and radius within 1e-3 at
    every step (pressurising at L0, then contracting at 5 bar), for the bladder at full, 1/10
    and 1/100 stiffness; the same with plastic fibres, through yielding at L0 and elastic
    unloading about the stress-free length ℓ* while contracting. The yield onset agrees to
    0.01 bar (linear interpolation of the fibre stress over a 0.25 bar step)."""
    r = results(shared_tmp)
    curves = [*r["uniform_slice"].values(), r["plastic"]["uniform_slice"]]
    for curve in curves:
        for key, tol in (("wall_force_N", 2e-3), ("mid_radius_mm", 1e-3)):
            fe = np.array(curve[key])
            exact = np.array(curve["analytic_" + key.replace("mid_", "")])
            assert np.max(np.abs(fe / exact - 1.0)) < tol, key
    slice_onset = r["plastic"]["yield_onset_uniform_slice"]["pressure_bar"]
    assert abs(slice_onset - r["plastic"]["yield_onset_analytic_bar"]) < 0.01


def test_force_lies_below_gaylord_and_tends_to_it_as_the_bladder_softens(shared_tmp):
    """Fig. 2.11 at 5 bar, L/L0 from 1 to 0.8.
    * Gaylord's force is an upper bound: the uniform slice lies below it at every λ < 1 for
      every bladder stiffness, and the capped actuator below the slice (its caps hold the
      radius: the tube stays narrow near them and the middle contracts more than L/L0).
    * As C10, C01 go to zero (scale 1, 0.1, 0.01) the gap closes in proportion: the largest
      relative gap shrinks by at least 5x per decade and is below 1 % at 1/100 (what is left:
      1/100 of the bladder's 27 %, the 100 GPa fibres' extension ~0.2 %, the chord error 0.1 %).
    * At L0 the capped actuator is within 4 % of Gaylord (its 20-gon cross-section is 1.6 %
      short of the circle, the bladder carries 1.4 % of the hoop load).
    * Chapter 3: linear triangles lock with two stiff families the mesh does not follow; the
      semi-quadratic SQTR_SRI element on the same mesh gives the larger force at every λ."""
    r = results(shared_tmp)
    gaps = []
    for curve in r["uniform_slice"].values():
        lam, force = np.array(curve["lambda"]), np.array(curve["force_N"])
        gaylord = np.array(curve["gaylord_N"])
        contracted = (np.array(curve["pressure_MPa"]) == 0.5) & (lam < 1.0 - 1e-9)
        assert np.all(force[contracted] < gaylord[contracted])
        gaps.append(np.max((gaylord - force)[contracted] / gaylord[contracted]))
    assert gaps[1] < gaps[0] / 5 and gaps[2] < gaps[1] / 4 and gaps[2] < 0.01
    lam_slice, f_slice = _isobaric(r["force"]["uniform slice (no caps)"])
    for name in ("LTR, thesis mesh", "SQTR_SRI, thesis mesh"):
        lam, force = _isobaric(r["force"][name])
        gaylord = analytic.gaylord_force(0.5, R0, 17.69, lam)
        assert np.all(force < gaylord)
        assert np.all(force[1:] < np.interp(lam[1:], lam_slice[::-1], f_slice[::-1]))
        assert abs(force[0] / gaylord[0] - 1.0) < 0.04
    assert np.all(_isobaric(r["force"]["SQTR_SRI, thesis mesh"])[1][1:]
                  > _isobaric(r["force"]["LTR, thesis mesh"])[1][1:])


def test_free_actuator_has_a_length_minimum_and_approaches_the_magic_angle(shared_tmp):
    """Fig. 2.10, free length to 200 bar in steps of 2.5 bar.
    * The length has an interior minimum and grows beyond it (by more than 0.002 L0 up to
      200 bar) while the angle between the families changes by less than 0.3°.
    * That angle rises monotonically with the pressure, stays below 2 x 54.74° and ends
      within 0.5° of it; at 100 bar it is the uniform tube's to 0.3° (the caps hold the
      radius only near the ends; the largest angle is the middle's).
    * The minimum converges under refinement towards the uniform tube's (47.2 bar,
      L/L0 = 0.6159) from above: the thesis' mesh density (113 bar) and four times as many
      elements (73 bar) lie above it, the gap shrinking by a factor between 1.5 and 4 (first
      order or better: linear triangles lock near the caps, chapter 3). Not the thesis' 21.5
      bar: that needs a braid about five times more extensible than its data give."""
    r = results(shared_tmp)
    exact = r["free_analytic"]["length_minimum"]
    minima = []
    for curve in (r["free"], r["free_mesh_study"][0]):
        p, length = np.array(curve["pressure_bar"]), np.array(curve["length_ratio"])
        angle = np.array(curve["fibre_angle_max_deg"])
        m = curve["length_minimum"]
        k = int(np.argmin(length))
        assert m["interior"] and p[-1] == 200.0
        assert length[-1] - length[k] > 0.002 and angle[-1] - angle[k] < 0.3
        assert np.all(np.diff(angle) > 0.0) and np.all(angle < 2 * MAGIC)
        assert 2 * MAGIC - angle[-1] < 0.5
        exact_100 = np.interp(100.0, r["free_analytic"]["pressure_bar"],
                              r["free_analytic"]["fibre_angle_between_families_deg"])
        assert abs(np.interp(100.0, p, angle) - exact_100) < 0.3
        minima.append((m["at"], m["value"]))
    (p_coarse, l_coarse), (p_fine, l_fine) = minima
    assert exact["at"] < p_fine < p_coarse and exact["value"] < l_fine < l_coarse
    assert 1.5 < (p_coarse - exact["at"]) / (p_fine - exact["at"]) < 4.0
    nu_braid = 0.06826
    assert 0.1 < r["free_analytic"]["fibre_fraction_for_21.5_bar"] / nu_braid < 0.3


def test_plastic_fibres_yield_near_2_5_bar_and_lower_the_force(shared_tmp):
    """Figs. 2.11, 2.12 with the braid's polyester (Nadai: E = 3.5 GPa, σ0 = 70 MPa,
    C = 350 MPa, ε0 = 5e-5, n = 0.6) and its cross-section (24 g/m at 1340 kg/m³).
    * Elastic, this braid carries 142 MPa at 5 bar and L0: the thesis' "between 140 and
      150 MPa".
    * The thesis: yielding "when the pressure exceeds 2.5 bar". The braid alone would yield at
      p = 2 ν_f h0 sin²θ0 σ_y(0)/r0 = 2.46 bar; the bladder's hoop share delays the uniform
      tube to 2.91 bar; the capped actuator yields in between, within 2.25–2.75 bar.
    * At 5 bar, L0, ε_p peaks mid-length (fig. 2.12) below the uniform tube's (the caps hold
      the radius), above 4 %, and the rings at the caps have less than half of it.
    * The force at 5 bar and L0 drops by more than a quarter; with the locking-free SQTR_SRI
      element the plastic braid's force is lower at every contraction."""
    r = results(shared_tmp)
    plastic = r["plastic"]
    assert 140.0 < plastic["fibre_stress_5bar_elastic_analytic_MPa"] < 150.0
    sigma_y0 = plastic["initial_yield_stress_MPa"]
    braid_alone = 2 * 0.06826 * H0 * math.sin(THETA0) ** 2 * sigma_y0 / R0 / 0.1
    assert abs(braid_alone - 2.46) < 0.01
    onset = plastic["yield_onset"]["pressure_bar"]
    assert braid_alone < onset < plastic["yield_onset_analytic_bar"] and 2.25 < onset < 2.75
    eps_uniform = max(plastic["uniform_slice"]["plastic_strain_max"])
    assert 0.04 < plastic["plastic_strain_max_5bar"] < eps_uniform
    profile = np.array(plastic["profile_5bar"]["values"])
    k = int(np.argmax(profile))
    assert len(profile) / 3 < k < 2 * len(profile) / 3
    assert max(profile[0], profile[-1]) < 0.5 * profile[k]
    for element, drop in plastic["drop"].items():
        assert drop["plastic_N"][0] < 0.75 * drop["elastic_N"][0], element
    sqtr = plastic["drop"]["SQTR_SRI"]
    lam_plastic = np.array(r["force"]["plastic fibres, SQTR_SRI, thesis mesh"]["lambda"])
    assert np.all(np.interp(sqtr["lambda"], lam_plastic[::-1], np.array(sqtr["plastic_N"])[::-1])
                  < np.array(sqtr["elastic_N"]))


def test_newton_converges_quadratically_with_the_default_settings(shared_tmp):
    """Section 2.6.2: "robust and quadratic convergence", condition numbers near 1e7.
    * The tangent is poorly conditioned: κ₁ > 1e5 already for the eighth at 5 bar.
    * The force tests (elastic and plastic) need no cut-back and at most 6 iterations per
      step; the last iterations are quadratic, ε_{k+1} ≤ C ε_k² with C < 1e3.
    * The free run reaches 200 bar with the default solver (basic line search, eps 1e-9):
      at 2.5 bar the actuator is already 16 % shorter, and a ring of elements at the caps
      snaps near 30 bar, which costs at most 5 halved attempts; beyond 35 bar every step
      takes at most 5 iterations; C stays below 1e4."""
    r = results(shared_tmp)
    assert r["condition_number"] > 1e5
    for name in ("force", "plastic"):
        run = r["convergence"][name]
        assert run["iterations"]["failed_attempts"] == 0
        assert max(run["iterations"]["per_step"]) <= 6
        assert run["quadratic_constants"] and max(run["quadratic_constants"]) < 1e3
    free = r["convergence"]["free"]
    assert free["iterations"]["failed_attempts"] <= 5
    late = [n for n, p in zip(free["iterations"]["per_step"], r["free"]["pressure_bar"],
                              strict=True) if p > 35.0]
    assert max(late) <= 5 and max(free["quadratic_constants"]) < 1e4


def test_isobaric_load_curves(shared_tmp):
    """The ramps of mckibben_force.toml: the cap is held at L0 while the pressure rises in
    10 equal steps to 5 bar (load factor 0.5), then moves to 0.8 L0 in 10 equal steps at
    constant pressure (1e-12: round-off of the load factors)."""
    curve = results(shared_tmp)["force_runs"]["LTR, thesis mesh"]
    p, lam = np.array(curve["pressure_MPa"]), np.array(curve["lambda"])
    k = np.arange(1, 11)
    assert np.allclose(p[:10], 0.05 * k, atol=1e-12, rtol=0) and np.all(lam[:10] == 1.0)
    assert np.allclose(p[10:], 0.5, atol=1e-12, rtol=0)
    assert np.allclose(lam[10:], 1.0 - 0.02 * k, atol=1e-12, rtol=0)
