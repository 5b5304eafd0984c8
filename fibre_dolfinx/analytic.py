"""Closed-form reference solutions the tests and demos compare with.

Thin incompressible membranes follow σ = −p_h I + g1 B + g2 B⁻¹ (the deviatoric part of eq. F.1
at J = 1) with plane stress σ33 = 0; C10/C01 of eq. 2.50 are g1 = 2 C10, g2 = −2 C01.
"""

from __future__ import annotations

import math

import numpy as np


def sphere_pressure_mooney_rivlin(stretch, g1: float, g2: float, radius: float,
                                  thickness: float):
    """Pressure [MPa] that inflates a thin incompressible sphere uniformly by `stretch`.

    Equibiaxial stretch λ, thickness stretch λ⁻²: the membrane stress is
    σ = g1 (λ² − λ⁻⁴) + g2 (λ⁻² − λ⁴), and equilibrium of a sphere of radius λR and thickness
    h0 λ⁻² gives p = 2 σ h / r = 2 h0 σ / (R λ³)."""
    lam = np.asarray(stretch, dtype=float)
    sigma = g1 * (lam ** 2 - lam ** -4) + g2 * (lam ** -2 - lam ** 4)
    return 2.0 * thickness * sigma / (radius * lam ** 3)


def sphere_pressure_svk(stretch, modulus: float, poisson: float, radius: float,
                        thickness: float):
    """The same for St Venant–Kirchhoff with the plane-stress ⁴E and constant volume:
    S = E (λ² − 1) / (2 (1 − ν)) per unit reference thickness, p = E h0 (λ² − 1)/((1 − ν) R λ)."""
    lam = np.asarray(stretch, dtype=float)
    return modulus * thickness * (lam ** 2 - 1.0) / ((1.0 - poisson) * radius * lam)


def gaylord_force(pressure: float, radius: float, angle_deg: float, contraction):
    """Gaylord (1958): the axial force [N] of a McKibben actuator with inextensible fibres and
    no bladder, from the virtual work of the enclosed volume F = −p dV/dL.

    A fibre of length b makes n turns: L = b cos θ, r = b sin θ / (2πn), so
    V = b³ sin²θ cos θ / (4πn²) and −dV/dL = (b² / 4πn²)(3 cos²θ − 1). With the initial
    geometry, b/(2πn) = r0 / sin θ0 and cos θ = λ cos θ0 (λ = L/L0):
    F = p π r0² (3 λ² cos²θ0 − 1) / sin²θ0, zero at the 'magic' angle cos²θ = 1/3."""
    lam = np.asarray(contraction, dtype=float)
    theta0 = math.radians(angle_deg)
    return (pressure * math.pi * radius ** 2 * (3.0 * lam ** 2 * math.cos(theta0) ** 2 - 1.0)
            / math.sin(theta0) ** 2)


def mckibben_membrane_force(pressure: float, radius: float, angle_deg: float, length: float,
                            thickness: float, c10: float, c01: float, contraction):
    """A membrane model of the bladder in the spirit of Klute (2000): the bladder, an
    incompressible Mooney–Rivlin tube of the initial radius, thickness and length, follows the
    braid kinematics (axial stretch λ, hoop stretch sin θ / sin θ0, thickness stretch from
    incompressibility). Its stored energy W(λ) opposes the contraction:
    F = F_Gaylord + dW/dL ≤ F_Gaylord for λ ≤ 1."""
    lam = np.atleast_1d(np.asarray(contraction, dtype=float))
    theta0 = math.radians(angle_deg)
    volume = 2.0 * math.pi * radius * thickness * length

    def energy(l):
        hoop = np.sqrt(1.0 - (l * math.cos(theta0)) ** 2) / math.sin(theta0)
        normal = 1.0 / (l * hoop)
        i1 = l ** 2 + hoop ** 2 + normal ** 2
        i2 = l ** -2 + hoop ** -2 + normal ** -2
        return volume * (c10 * (i1 - 3.0) + c01 * (i2 - 3.0))

    step = 1e-6
    dW_dL = (energy(lam + step) - energy(lam - step)) / (2.0 * step * length)
    force = gaylord_force(pressure, radius, angle_deg, lam) + dW_dL
    return force if np.ndim(contraction) else float(force[0])


def magic_angle_deg() -> float:
    """The braid angle of zero Gaylord force, arccos(1/√3) = 54.7356°."""
    return math.degrees(math.acos(1.0 / math.sqrt(3.0)))
