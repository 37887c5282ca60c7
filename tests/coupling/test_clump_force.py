"""Fluid force on a resting gravel clump: hydrostatic buoyancy (exact) plus drag in a stream.

A tetrahedral clump of four spheres (radius 0.4 c at offsets 0.3 c from its centre, c = 20 mm,
the smallest gravel of the paper is 40 mm) held at rest (u_solid = 0), mapped with the same
exchange and force as the coupled loop.
"""
import math

import numpy as np
import pytest

from coupling import exchange
from fluid.boundary import DischargeInflow, FreeOutflow, FreeSlipWall, NoSlipWall
from fluid.grid import MacGrid
from fluid.solver import FluidSolver, PhaseProperties
from fluid.constants import GRAVITY_M_S2

SIZE_M = 0.02
OFFSETS = 0.3 * SIZE_M * np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]]) / math.sqrt(3)
RADII = np.full(4, 0.4 * SIZE_M)


def _clump_fields(grid, centre):
    xgrid = exchange.ExchangeGrid(grid.origin_m, grid.spacing_m, grid.shape)
    alpha, u_solid, shares = exchange.solid_fraction_and_velocity(
        xgrid, centre[None], np.array([[1.0, 0, 0, 0]]), np.zeros((1, 3)), np.zeros((1, 3)),
        np.zeros(4, dtype=int), OFFSETS, RADII)
    return xgrid, alpha, u_solid, shares


def _force(fluid, xgrid, alpha, u_solid, shares, centre, rho_s, steps=None, end_time_s=None):
    while (steps is not None and fluid.step_index < steps) or (end_time_s is not None and fluid.time_s < end_time_s):
        fluid.step(None, alpha, u_solid, rho_s)
    return exchange.body_forces_and_torques(fluid.solid_force_density, shares, xgrid.cell_volume_m3, centre[None])


def test_resting_clump_in_still_water_gets_hydrostatic_buoyancy():
    """Closed box of still water on a 1:20 slope (gravity tilted): the force is rho_w V_h g_vec
    upward-opposite to gravity, V_h the grid's volume of the clump, and no torque about its
    volume centroid.  Tolerance 1e-7: pressure-solve round-off."""
    h = SIZE_M / 6
    grid = MacGrid((0, 0, 0), (h, h, h), (16, 16, 16))
    gravity = GRAVITY_M_S2 * np.array([math.sin(math.atan(0.05)), 0.0, -math.cos(math.atan(0.05))])
    fluid = FluidSolver(grid, {f: NoSlipWall() for f in ("x-", "x+", "y-", "y+", "z-", "z+")}, gravity)
    fluid.set_phi(np.ones(grid.shape))
    centre = np.array([8 * h, 8 * h, 5 * h])
    xgrid, alpha, u_solid, shares = _clump_fields(grid, centre)
    volume = shares.body_volume_m3()[0]
    force, torque = _force(fluid, xgrid, alpha, u_solid, shares, shares.body_centroid_m()[0], 2650.0, steps=3)
    expected = -998.2 * volume * gravity
    np.testing.assert_allclose(force[0], expected, rtol=1e-7, atol=1e-9 * np.linalg.norm(expected))
    assert np.max(np.abs(torque)) < 1e-7 * np.linalg.norm(force) * SIZE_M


def test_clump_drag_in_a_stream_against_the_volume_equivalent_sphere():
    """Stream U = 0.01 m/s, Re = 20 on the volume-equivalent diameter d_v, 8 cells per clump
    size, box 6 x 3 x 3 sizes, free-slip walls, after 3 d_v/U.  Estimate: Schiller-Naumann drag
    of the sphere of equal volume.  A compact non-spherical body has more drag than that sphere
    (Haider & Levenspiel 1989: +10-30 % at Re 20 for sphericity 0.8-0.9), so the band is
    [0.9, 1.6] of the estimate; the 3-size-wide box adds confinement.  Measured 1.46.  About 40 s."""
    h = SIZE_M / 8
    shape = (48, 24, 24)
    grid = MacGrid((0, 0, 0), (h, h, h), shape)
    width = shape[1] * h
    u_m_s, rho = 0.01, 1000.0
    centre = np.array([2 * SIZE_M, 0.5 * width, 0.5 * width])
    xgrid, alpha, u_solid, shares = _clump_fields(grid, centre)
    volume = shares.body_volume_m3()[0]
    d_v = (6 * volume / math.pi) ** (1 / 3)
    mu = rho * u_m_s * d_v / 20.0
    boundaries = {"x-": DischargeInflow(u_m_s * width * width, width), "x+": FreeOutflow(),
                  "y-": FreeSlipWall(), "y+": FreeSlipWall(), "z-": FreeSlipWall(), "z+": FreeSlipWall()}
    fluid = FluidSolver(grid, boundaries, (0.0, 0.0, 0.0), PhaseProperties(rho_water_kg_m3=rho, mu_water_Pa_s=mu))
    fluid.set_phi(np.ones(shape))
    fluid.set_velocity(np.full(grid.public_shape(0), u_m_s), np.zeros(grid.public_shape(1)),
                       np.zeros(grid.public_shape(2)))
    force, _ = _force(fluid, xgrid, alpha, u_solid, shares, centre, rho, end_time_s=3 * d_v / u_m_s)
    cd_sn = 24 / 20.0 * (1 + 0.15 * 20.0 ** 0.687)
    estimate = cd_sn * 0.5 * rho * u_m_s ** 2 * math.pi * d_v ** 2 / 4
    ratio = force[0, 0] / estimate
    assert 0.9 <= ratio <= 1.6, f"drag {force[0, 0]:.4e} N = {ratio:.3f} x the equivalent sphere's {estimate:.4e} N"
