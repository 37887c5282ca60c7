"""The step stays bit for bit: two short runs that touch every stage (tests/fluid/step_reference.py)
against the fields of tests/fluid/data/step_reference.npz (one numba thread).  A change that
alters any kernel's arithmetic fails here; one that is meant to must say so and rewrite the file
(`python3 tests/fluid/step_reference.py tests/fluid/data/step_reference.npz`)."""
from pathlib import Path

import numpy as np
import pytest

from fluid import FluidSolver, MacGrid, Periodic, SolverSettings
from fluid.contributions import SmagorinskyViscosity, UniformForceDensity

from step_reference import FACES, fields, host_cpu

REFERENCE = Path(__file__).parent / "data" / "step_reference.npz"


def test_step_is_bit_for_bit_the_reference():
    """Bit for bit on the CPU that wrote the reference (its name and features are stored with
    it); on another CPU the pressure solve's reassociated sums may differ in their last bits,
    and the fields must then agree to 1e-12 of their largest value."""
    reference = np.load(REFERENCE)
    now = fields()
    keys = [key for key in reference.files if key != "cpu"]
    assert sorted(now) == sorted(keys)
    same_cpu = str(reference["cpu"]) == host_cpu()
    for key in keys:
        if same_cpu:
            assert np.array_equal(now[key], reference[key]), key
        else:
            scale = max(float(np.max(np.abs(reference[key]))), 1e-300)
            np.testing.assert_allclose(now[key], reference[key], rtol=0, atol=1e-12 * scale, err_msg=key)


def _periodic_water(gravity_m_s2, settings=SolverSettings()):
    grid = MacGrid((0.0, 0.0, 0.0), (0.01, 0.01, 0.01), (6, 4, 5))
    solver = FluidSolver(grid, {f: Periodic() for f in FACES}, gravity_m_s2, settings=settings)
    solver.set_phi(np.ones(grid.shape))
    rng = np.random.default_rng(3)
    solver.set_velocity(*(0.01 * rng.normal(size=grid.public_shape(a)) for a in range(3)))
    return solver


def test_a_registered_body_force_acts_as_gravity_does_on_water():
    """In a box full of water, rho_fluid,f = rho_w on every face, so a uniform force density
    rho_w g added as a contribution must give the same step as gravity g, to the last bit.  (One
    step: the VOF sweeps leave phi = 1 - O(1e-16) in places, after which gravity's
    rho_fluid,f g and the constant differ at round-off, as they should.)"""
    g = np.array([0.3, 0.0, -2.0])
    by_gravity = _periodic_water(g)
    by_force = _periodic_water((0.0, 0.0, 0.0))
    by_force.add_body_force(UniformForceDensity(by_gravity.properties.rho_water_kg_m3 * g))
    by_gravity.step(1e-3)
    by_force.step(1e-3)
    assert not np.array_equal(by_gravity.velocity[2], _periodic_water(g).velocity[2])
    for a in range(3):
        assert np.array_equal(by_gravity.velocity[a], by_force.velocity[a])
    assert np.array_equal(by_gravity.pressure_pa, by_force.pressure_pa)


def test_les_is_the_registered_smagorinsky_contribution():
    """SolverSettings(les=True) and a Smagorinsky contribution registered by hand are one step."""
    by_setting = _periodic_water((0.0, 0.0, 0.0), SolverSettings(les=True))
    by_hand = _periodic_water((0.0, 0.0, 0.0))
    by_hand.add_viscosity(SmagorinskyViscosity(SolverSettings().smagorinsky_constant))
    plain = _periodic_water((0.0, 0.0, 0.0))
    for solver in (by_setting, by_hand, plain):
        solver.step(1e-3)
    assert np.array_equal(by_setting.velocity[0], by_hand.velocity[0])
    assert not np.array_equal(by_setting.velocity[0], plain.velocity[0])


def test_contributions_without_their_method_are_refused():
    solver = _periodic_water((0.0, 0.0, 0.0))
    with pytest.raises(TypeError, match="face_force_density"):
        solver.add_body_force(object())
    with pytest.raises(TypeError, match="cell_viscosity"):
        solver.add_viscosity(object())
    with pytest.raises(ValueError, match="force_density_n_m3"):
        UniformForceDensity((1.0, 2.0))
    with pytest.raises(ValueError, match="time_integrator"):
        SolverSettings(time_integrator="rk4")
    with pytest.raises(ValueError, match="limiter"):
        SolverSettings(limiter="minmod")
