"""The closed-form references against independent computations (energy, geometry)."""

import math

import numpy as np

from fibre_dolfinx import analytic


def _derivative(f, x, h=1e-6):
    return (f(x + h) - f(x - h)) / (2 * h)


def test_sphere_pressure_is_the_energy_derivative():
    """p = dW/dV for a thin incompressible MR sphere: W = 4πR²h0 w(λ), V = 4/3 πR³λ³,
    w = C10 (I1 − 3) + C01 (I2 − 3) with g1 = 2 C10, g2 = −2 C01 (relative 1e-8: the central
    difference of step 1e-6)."""
    R, h0, g1, g2 = 50.0, 3.0, 3.0, 1.0
    c10, c01 = g1 / 2.0, -g2 / 2.0

    def energy(lam):
        i1 = 2 * lam ** 2 + lam ** -4
        i2 = 2 * lam ** -2 + lam ** 4
        return 4 * math.pi * R ** 2 * h0 * (c10 * (i1 - 3) + c01 * (i2 - 3))

    for lam in (1.05, 1.2063, 1.5, 1.7):
        dW = _derivative(energy, lam)
        dV = 4 * math.pi * R ** 3 * lam ** 2
        p = analytic.sphere_pressure_mooney_rivlin(lam, g1, g2, R, h0)
        assert abs(p - dW / dV) < 1e-8 * abs(p)


def test_ball_of_appendix_g_has_a_pressure_maximum():
    """g1 = 3, g2 = 1 MPa, R = 50, h0 = 3 mm: p rises to 1.04 bar at λ ≈ 1.206 and 0.5 bar is
    reached again at r ≈ 76.0 mm, past the maximum (the thesis' ball: 77.1 mm)."""
    lam = np.linspace(1.0, 2.0, 200001)
    p = analytic.sphere_pressure_mooney_rivlin(lam, 3.0, 1.0, 50.0, 3.0)
    top = np.argmax(p)
    assert abs(p[top] - 0.10380) < 1e-4 and abs(lam[top] - 1.2063) < 1e-3
    beyond = lam[top:][np.argmin(np.abs(p[top:] - 0.05))]
    assert abs(50.0 * beyond - 76.0) < 0.05


def test_gaylord_force_is_minus_p_dV_dL():
    """F = −p dV/dL with the braid geometry (fibre length and turns fixed)."""
    p, r0, theta0, L0 = 0.5, 8.7, math.radians(17.69), 264.0
    b = L0 / math.cos(theta0)                      # fibre length
    turns = b * math.sin(theta0) / (2 * math.pi * r0)

    def volume(L):
        theta = math.acos(L / b)
        r = b * math.sin(theta) / (2 * math.pi * turns)
        return math.pi * r ** 2 * L

    for lam in (0.7, 0.85, 1.0):
        expected = -p * _derivative(volume, lam * L0, h=1e-4)
        assert abs(analytic.gaylord_force(p, r0, 17.69, lam) - expected) < 1e-6 * abs(expected)
    magic = math.cos(math.radians(analytic.magic_angle_deg())) / math.cos(theta0)
    assert abs(analytic.gaylord_force(p, r0, 17.69, magic)) < 1e-9


def test_bladder_lowers_the_force_and_vanishes_with_its_stiffness():
    """The membrane model lies below Gaylord for λ < 1 and tends to it as C10, C01 → 0."""
    args = (0.5, 8.7, 17.69, 264.0, 2.4)
    lam = np.linspace(0.75, 0.99, 7)
    gaylord = analytic.gaylord_force(0.5, 8.7, 17.69, lam)
    klute = analytic.mckibben_membrane_force(*args, 0.1184, 0.1057, lam)
    soft = analytic.mckibben_membrane_force(*args, 1e-6, 1e-6, lam)
    assert np.all(klute < gaylord)
    assert np.max(np.abs(soft - gaylord)) < 1e-4 * np.max(np.abs(gaylord))
