"""The invert's mechanics on one impact (tests/dem/impact_scene.py), at the default design: stiff
bonds, the inertia factor, the dynamic skin and the stone-mass dashpot.

- Load transfer: at the peak of the contact force, the hit sphere's bonds carry at least half of it
  (the component of their vector sum that opposes it), as a stiff continuum under the surface would;
  a heavier sphere would take the impact in its own inertia instead (bench/invert_impact.py: 0.19
  at an inertia factor of 1000 for the 0.04 m stone).
- Restitution: the stone's normal restitution on the bonded invert is that on a rigid bed of the
  same contact law and DEM step within 10 % (the issue's bound: a stone must lose to the invert
  what it loses to concrete).
Measured (bench/invert_impact.py): share 0.75 (0.04 m) and 1.14 (0.15 m); e 0.491 / 0.536 and
0.527 / 0.503 (bonded / rigid) for the 0.04 m and the 0.15 m stone.
"""
import pytest

from impact_scene import Design, drop

CASES = [(0.04, 1.0), (0.04, 3.0), (0.15, 1.0), (0.15, 3.0)]


@pytest.fixture(scope="module")
def rigid_e():
    return {case: drop(Design(rigid=True), *case)["e"] for case in CASES}


@pytest.mark.parametrize("diameter_m, speed_m_s", CASES)
def test_bonds_carry_the_impact_and_the_stone_rebounds_as_from_concrete(rigid_e, diameter_m, speed_m_s):
    bonded = drop(Design(), diameter_m, speed_m_s)
    assert bonded["bond_share"] >= 0.5
    assert abs(bonded["e"] / rigid_e[(diameter_m, speed_m_s)] - 1) <= 0.10
