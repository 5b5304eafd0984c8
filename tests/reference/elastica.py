"""The inextensible elastica of a cantilever (plain numpy): a tip load and the self-weight.

The strip is clamped horizontally at s = 0; θ(s) is the angle of its tangent below the
horizontal, m(s) the bending moment, EI the bending stiffness of the strip [N·mm²] (= D·b):

    EI θ' = m,   m' = −V(s) cos θ,   x' = cos θ,   z' = −sin θ,   θ(0) = 0,  m(L) = 0

with V(s) the vertical load beyond s: P (a dead tip load) or q (L − s) (a weight q per unit
length). Shooting on m(0) (secant: the end moment is smooth and monotonic in it), classical RK4 with
1000 steps (the tip deflection agrees with 8000 steps to 1e-12 L: checked in __main__).

Checks: Mattiasson (1981, table 1), P L²/EI = 1: tip deflection 0.30172 L, shortening 0.05643 L;
Peirce's cantilever (1930, ASTM D1388): the chord to the tip droops by θ = 41.5° when the
overhang is l ≈ 2 c, c = (EI / q)^(1/3) the bending length, and c = l (cos(θ/2) / (8 tan θ))^(1/3)
approximates the elastica there to well under 1 %.
"""

from __future__ import annotations

import math

import numpy as np


def _shoot(m0: float, load, length: float, ei: float, steps: int) -> np.ndarray:
    """[θ, m, x, z] at s = L from m(0) = m0 (RK4)."""
    def rhs(s: float, y: np.ndarray) -> np.ndarray:
        return np.array([y[1] / ei, -load(s) * math.cos(y[0]), math.cos(y[0]), -math.sin(y[0])])

    y, ds = np.array([0.0, m0, 0.0, 0.0]), length / steps
    for k in range(steps):
        s = k * ds
        k1 = rhs(s, y)
        k2 = rhs(s + ds / 2, y + ds / 2 * k1)
        k3 = rhs(s + ds / 2, y + ds / 2 * k2)
        k4 = rhs(s + ds, y + ds * k3)
        y = y + ds / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return y


def cantilever(load, length: float, ei: float, m_max: float, steps: int = 1000) -> dict:
    """The clamped elastica under the vertical shear V(s) = load(s): tip angle [rad], tip
    position (x, z) [mm] from the clamp, clamp moment [N·mm]. m(0) by the secant method on
    the end moment, from the bracket [0, m_max] (monotonic, smooth: converges in ~8 steps)."""
    a, b = 0.0, m_max
    fa, fb = (_shoot(m, load, length, ei, steps)[1] for m in (a, b))
    for _ in range(50):
        c = b - fb * (b - a) / (fb - fa)
        fc = _shoot(c, load, length, ei, steps)[1]
        a, fa, b, fb = b, fb, c, fc
        if abs(fc) < 1e-14 * m_max or a == b:
            break
    theta, _, x, z = _shoot(b, load, length, ei, steps)
    return {"tip_angle": theta, "x": x, "z": z, "clamp_moment": b}


def tip_load(k: float, length: float = 1.0, ei: float = 1.0, steps: int = 1000) -> dict:
    """A dead tip load P = k EI / L² downwards."""
    p = k * ei / length ** 2
    return cantilever(lambda s: p, length, ei, p * length * 1.001, steps)


def self_weight(q: float, length: float, ei: float, steps: int = 1000) -> dict:
    """A weight q [N/mm] per unit length downwards."""
    return cantilever(lambda s: q * (length - s), length, ei, 0.5 * q * length ** 2 * 1.001,
                      steps)


def peirce_bending_length(overhang: float, chord_angle: float) -> float:
    """Peirce's bending length c = l (cos(θ/2) / (8 tan θ))^(1/3) [mm] from the overhang l and the
    chord's droop θ [rad] (ASTM D1388)."""
    return overhang * (math.cos(chord_angle / 2) / (8 * math.tan(chord_angle))) ** (1 / 3)


if __name__ == "__main__":
    r = tip_load(1.0)
    print(f"tip load, PL^2/EI = 1: deflection {-r['z']:.6f} L (Mattiasson 0.30172), "
          f"shortening {1 - r['x']:.6f} L (0.05643); 8000 steps: "
          f"{-tip_load(1.0, steps=8000)['z']:.14f} vs {-r['z']:.14f}")
    w = self_weight(1.0, 2.0, 1.0)
    chord = math.atan2(-w["z"], w["x"])
    print(f"self-weight, l = 2c: chord angle {math.degrees(chord):.3f} deg (Peirce 41.5), "
          f"Peirce's c {peirce_bending_length(2.0, chord):.5f} (exact 1)")
