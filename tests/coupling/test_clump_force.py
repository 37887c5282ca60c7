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


def _sphericity_and_volume_equivalent_diameter():
    """Wadell's sphericity of the clump (surface of the sphere of equal volume over the clump's
    surface) and that sphere's diameter, from the exact union of the four spheres: each sphere's
    surface outside the other three by 2e5 Fibonacci points (area to 1e-5), the volume by the
    divergence theorem over the same surface, V = (1/3) sum_k r^2 integral (o_k . n + r) dOmega."""
    n = 200_000
    i = np.arange(n) + 0.5
    polar, azimuth = np.arccos(1 - 2 * i / n), math.pi * (1 + 5 ** 0.5) * i
    normals = np.stack([np.cos(azimuth) * np.sin(polar), np.sin(azimuth) * np.sin(polar), np.cos(polar)], axis=1)
    area = volume = 0.0
    for k, (offset, radius) in enumerate(zip(OFFSETS, RADII)):
        points = offset + radius * normals
        exposed = np.ones(n, dtype=bool)
        for j, (other, other_radius) in enumerate(zip(OFFSETS, RADII)):
            if j != k:
                exposed &= np.sum((points - other) ** 2, axis=1) >= other_radius ** 2
        solid_angle = 4 * math.pi / n
        area += radius ** 2 * solid_angle * np.count_nonzero(exposed)
        volume += radius ** 2 * solid_angle * np.sum(normals[exposed] @ offset + radius) / 3
    d_v = (6 * volume / math.pi) ** (1 / 3)
    return math.pi * d_v ** 2 / area, d_v


def haider_levenspiel_cd(reynolds, sphericity):
    """Haider & Levenspiel (1989), Powder Technol. 58, 63-70, eq. 10: Cd of an isometric
    particle of the given sphericity, Re on the volume-equivalent diameter."""
    f = sphericity
    a = math.exp(2.3288 - 6.4581 * f + 2.4486 * f ** 2)
    b = 0.0964 + 0.5565 * f
    c = math.exp(4.905 - 13.8944 * f + 18.4222 * f ** 2 - 10.2599 * f ** 3)
    d = math.exp(1.4681 + 12.2584 * f - 20.7322 * f ** 2 + 15.8855 * f ** 3)
    return 24 / reynolds * (1 + a * reynolds ** b) + c / (1 + d / reynolds)


def _drag_in_the_box(body, cells_per_size=8):
    """Drag on a body held at rest in the stream of the test below (Re = 20 on the clump's
    volume-equivalent diameter d_v, box 6 x 3 x 3 clump sizes, free-slip walls, after 3 d_v/U):
    body 'clump' or 'sphere' (the sphere of the clump's grid volume, at the same centre)."""
    h = SIZE_M / cells_per_size
    shape = (6 * cells_per_size, 3 * cells_per_size, 3 * cells_per_size)
    grid = MacGrid((0, 0, 0), (h, h, h), shape)
    width = shape[1] * h
    u_m_s, rho = 0.01, 1000.0
    centre = np.array([2 * SIZE_M, 0.5 * width, 0.5 * width])
    xgrid, alpha, u_solid, shares = _clump_fields(grid, centre)
    d_v = (6 * shares.body_volume_m3()[0] / math.pi) ** (1 / 3)
    if body == "sphere":
        alpha, u_solid, shares = exchange.solid_fraction_and_velocity(
            xgrid, centre[None], np.array([[1.0, 0, 0, 0]]), np.zeros((1, 3)), np.zeros((1, 3)),
            np.zeros(1, dtype=int), np.zeros((1, 3)), np.array([d_v / 2]))
    mu = rho * u_m_s * d_v / 20.0
    boundaries = {"x-": DischargeInflow(u_m_s * width * width, width), "x+": FreeOutflow(),
                  "y-": FreeSlipWall(), "y+": FreeSlipWall(), "z-": FreeSlipWall(), "z+": FreeSlipWall()}
    fluid = FluidSolver(grid, boundaries, (0.0, 0.0, 0.0), PhaseProperties(rho_water_kg_m3=rho, mu_water_pa_s=mu))
    fluid.set_phi(np.ones(shape))
    fluid.set_velocity(np.full(grid.public_shape(0), u_m_s), np.zeros(grid.public_shape(1)),
                       np.zeros(grid.public_shape(2)))
    force, _ = _force(fluid, xgrid, alpha, u_solid, shares, centre, rho, end_time_s=3 * d_v / u_m_s)
    return force[0, 0]


def test_clump_drag_against_the_volume_equivalent_sphere_in_the_same_box():
    """The clump's shape effect on drag, Re = 20: its drag over that of the sphere of equal
    volume held in the same box on the same grid.  The ratio takes out what the box and the
    grid do to both (the confinement of a 3-size-wide box, 2.6 d_v, and the diffuse surface:
    the sphere alone reads 1.36 x Schiller-Naumann here), leaving the shape.
    Reference: Haider & Levenspiel (1989) for the clump's sphericity, 0.898 (computed here from
    the exact union of its spheres): Cd(0.898) / Cd(1) = 1.012 against their own sphere law,
    Cd(0.898) / Cd_Schiller-Naumann = 1.079 against the sphere law the code uses; the published
    estimate of the ratio is thus [1.012, 1.079].  Measured: 1.061, 1.073, 1.076 at 6, 8, 12
    cells per clump size (this test runs 8).  Band: [1.012 - 0.012, 1.079 + 0.012], the
    published range widened by the ratio's change from 6 to 8 cells per size (the grid error
    left at 8 is smaller: 0.003 from 8 to 12).  About 20 s."""
    sphericity, _ = _sphericity_and_volume_equivalent_diameter()
    assert sphericity == pytest.approx(0.898, abs=1e-3)
    own_sphere = haider_levenspiel_cd(20.0, sphericity) / haider_levenspiel_cd(20.0, 1.0)
    schiller_naumann = haider_levenspiel_cd(20.0, sphericity) / (24 / 20.0 * (1 + 0.15 * 20.0 ** 0.687))
    ratio = _drag_in_the_box("clump") / _drag_in_the_box("sphere")
    assert own_sphere - 0.012 <= ratio <= schiller_naumann + 0.012, (ratio, own_sphere, schiller_naumann)
