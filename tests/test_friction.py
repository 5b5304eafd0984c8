"""Tool-ply friction (fibre_dolfinx.friction through contact.ToolFriction): a sheet sliding on a
plane tool against the closed forms of the viscous film (eq. 4.4, 4.5, 4.11, table 4.2) and of
regularised Coulomb friction; a tool sliding under a held sheet; the rate dependence."""

import copy

import pytest
from util import run_raw

AREA = 100.0                    # the 10 x 10 mm sheet [mm²]
PRESSURE = 0.02                 # the normal pressure [MPa] (table 4.2's tests: 20 kPa)
FILM = {"law": "viscous_film"}  # table 4.2's defaults: 0.02 mm, 750 Pa·s, 0.833 s, n = 0.75

SLIDE = {
    "mesh": {"geometry": "rectangle", "gdim": 3,
             "params": {"width": 10.0, "height": 10.0, "nx": 2, "ny": 2, "pattern": "crossed"}},
    "kinematics": {"kind": "membrane", "thickness": 1.0},
    "material": [{"law": "elastic_isotropic", "volume_fraction": 1.0, "modulus": 10.0,
                  "poisson": 0.3}],
    # every node pulled along x by 1 mm over the duration; y held; z pressed onto the plane
    "bc": [{"where": "x > -1", "fix": ["y"], "displacement": {"x": 1.0}}],
    "load": [{"type": "pressure", "pressure": -PRESSURE}],
    "tool": [{"name": "table", "shape": "plane", "position": [0.0, 0.0, -0.5],
              "penalty": 100.0}],
    "steps": {"count": 2},
    "probe": [{"name": "pull", "type": "reaction", "where": "x > -1", "component": "x"},
              {"name": "drag", "type": "tool_force", "tool": "table", "component": "x"}],
}


def film_traction(speed: float) -> float:
    """Eq. 4.4, 4.5, 4.11 with table 4.2: γ̇ = v/h, τ = η0 γ̇ / (1 + (C γ̇)^n) [MPa]."""
    h, eta0, C, n = 0.02, 750.0e-6, 0.833, 0.75
    rate = speed / h
    return eta0 * rate / (1.0 + (C * rate) ** n)


def coulomb_traction(speed: float, mu: float, slip_velocity: float) -> float:
    return mu * PRESSURE * speed / (speed ** 2 + slip_velocity ** 2) ** 0.5


def slide(shared_tmp, name: str, friction: dict, duration: float) -> dict:
    raw = copy.deepcopy(SLIDE)
    raw["tool"][0]["friction"] = friction
    raw["steps"]["duration"] = duration
    return run_raw(raw, shared_tmp / name)["steps"][-1]["probes"]


@pytest.mark.parametrize("speed", [1.0, 10.0, 100.0])
def test_viscous_film_sliding_block(shared_tmp, speed):
    """The sheet slides as a rigid body at v = 1 mm / duration: the pull on it is A·τ(v) of
    the film law, the drag on the tool the same (to the solver's tolerance: both are sums of
    nodal forces converged to ε_u ≤ 1e-9; the backward-Euler slip velocity of a constant
    speed is exact)."""
    probes = slide(shared_tmp, f"film_{speed}", FILM, 1.0 / speed)
    expected = AREA * film_traction(speed)
    assert probes["pull"] == pytest.approx(expected, rel=1e-8)
    assert probes["drag"] == pytest.approx(expected, rel=1e-8)


def test_film_rate_dependence_follows_the_cross_law(shared_tmp):
    """Shear thinning: ten times the speed gives 10 / (1 + (Cγ̇)^n)·(1 + (Cγ̇0)^n) times the
    force, well below ten times (n = 0.75 and C = 0.833 s: at 1 → 10 mm/s the factor is 1.8)."""
    slow, fast = (slide(shared_tmp, f"rate_{v}", FILM, 1.0 / v)["pull"] for v in (1.0, 10.0))
    assert fast / slow == pytest.approx(film_traction(10.0) / film_traction(1.0), rel=1e-8)
    assert 1.5 < fast / slow < 2.5


@pytest.mark.parametrize("speed", [0.05, 2.0])
def test_coulomb_sliding_block(shared_tmp, speed):
    """Regularised Coulomb friction: A μ p v/√(v² + v_ε²), the pressure p being the penalty's
    (κ times the penetration, which balances the applied 0.02 MPa exactly: test_contact);
    below the slip velocity v_ε = 0.1 mm/s it sticks softly, above it tends to μ p A."""
    friction = {"law": "coulomb", "mu": 0.3, "slip_velocity": 0.1}
    probes = slide(shared_tmp, f"coulomb_{speed}", friction, 1.0 / speed)
    expected = AREA * coulomb_traction(speed, 0.3, 0.1)
    assert probes["pull"] == pytest.approx(expected, rel=1e-8)


def test_tool_sliding_under_a_held_sheet(shared_tmp):
    """The plane slides along x at 10 mm/s under a sheet held in x and y: the slip of the
    sheet relative to the tool is −10 mm/s, the film drags the sheet along +x (the held
    sheet's reaction is −A τ) and the sheet holds the tool back (drag −A τ)."""
    raw = copy.deepcopy(SLIDE)
    raw["bc"] = [{"where": "x > -1", "fix": ["x", "y"]}]
    raw["tool"][0].update(friction=FILM, direction=[1.0, 0.0, 0.0],
                          stroke=[[0.0, 0.0], [1.0, 10.0]])
    probes = run_raw(raw, shared_tmp)["steps"][-1]["probes"]
    expected = AREA * film_traction(10.0)
    assert probes["pull"] == pytest.approx(-expected, rel=1e-8)
    assert probes["drag"] == pytest.approx(-expected, rel=1e-8)
