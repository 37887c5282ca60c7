"""Fluid force on a bed of gravel clumps resting on the floor: still water, and a steady stream.

The bed: four clumps of the gravel library (yade_scripts/gravel.py: round, angular, flat,
elongated; nominal size D = 20 mm, the paper's smallest gravel is 40 mm), lying with their long
axis along the stream and their lowest point on the floor, in two rows of two side by side.
Spanwise neighbours are 0.5 mm apart at their widest (they share cells), one cell across the
periodic side; the rows 0.8 mm apart at their longest.  The box is periodic in x and y, so
the bed is infinite; 24 x 16 x 16 cubic cells (D / h = 7.4), the bed tops at 12-20 mm, a
free-slip lid at H = 43.2 mm (a rigid-lid open channel) and a free-slip floor, so that the
clumps are the only resistance to the flow.  The clumps are held at rest (u_solid = 0) and mapped with the coupled loop's exchange and force.
"""
import math

import numpy as np
import pytest

import yade_scripts  # noqa: F401  (OMP_NUM_THREADS before yade)
from yade_scripts import gravel

from coupling import exchange
from fluid.boundary import FreeSlipWall, Periodic
from fluid.grid import MacGrid
from fluid.solver import FluidSolver, PhaseProperties
from fluid.constants import GRAVITY_M_S2

NOMINAL_SIZE_M = 0.02
SPANWISE_GAP_M = 0.5e-3
CELLS = (24, 16, 16)
H_M = 2.7e-3                     # D / h = 7.4
# the first column's offset across the stream: it centres the gap between the two columns on a
# cell centre (so that the sampling finds both clumps in those cells) and keeps the second column
# inside the box (the exchange does not wrap bodies across a periodic side)
FIRST_COLUMN_Y_M = 8.5 * H_M - NOMINAL_SIZE_M - 0.5 * SPANWISE_GAP_M
RHO_W = 1000.0
G = GRAVITY_M_S2
# rows along x, each (shape, shape) across y; long axes along x
ROWS = (("round", "angular"), ("flat", "elongated"))


def _bed():
    """Member world centres (M, 3), radii (M,), body index (M,), per-body shape names."""
    box_x = CELLS[0] * H_M
    shapes = [[gravel.shape(name) for name in row] for row in ROWS]
    row_length = [max(gravel.axis_extents(p, r)[0] for p, r in row) * NOMINAL_SIZE_M for row in shapes]
    row_gap = (box_x - sum(row_length)) / len(ROWS)
    centres, radii, body, names = [], [], [], []
    x_start = 0.5 * row_gap
    for row_names, row_shapes, length in zip(ROWS, shapes, row_length):
        for column, (name, (positions, rel_radii)) in enumerate(zip(row_names, row_shapes)):
            p = positions * NOMINAL_SIZE_M
            r = rel_radii * NOMINAL_SIZE_M
            low = (p - r[:, None]).min(axis=0)
            high = (p + r[:, None]).max(axis=0)
            shift = np.array([x_start + 0.5 * (length - (high[0] - low[0])) - low[0],
                              FIRST_COLUMN_Y_M + column * (NOMINAL_SIZE_M + SPANWISE_GAP_M) - low[1],
                              -low[2]])                                  # lowest point on the floor
            centres.append(p + shift)
            radii.append(r)
            body.append(np.full(len(r), len(names)))
            names.append(name)
        x_start += length + row_gap
    return np.concatenate(centres), np.concatenate(radii), np.concatenate(body), names


def _channel(gravity_m_s2, viscosity_pa_s):
    """The water-filled periodic channel at rest and the bed's exchange fields (held at rest)."""
    grid = MacGrid((0.0, 0.0, 0.0), (H_M, H_M, H_M), CELLS)
    boundaries = {"x-": Periodic(), "x+": Periodic(), "y-": Periodic(), "y+": Periodic(),
                  "z-": FreeSlipWall(), "z+": FreeSlipWall()}
    fluid = FluidSolver(grid, boundaries, gravity_m_s2,
                        PhaseProperties(rho_water_kg_m3=RHO_W, mu_water_pa_s=viscosity_pa_s))
    fluid.set_phi(np.ones(CELLS))
    centre, radius, body, names = _bed()
    xgrid = exchange.ExchangeGrid(grid.origin_m, grid.spacing_m, grid.shape)
    n_body = len(names)
    body_centre = np.stack([centre[body == b].mean(axis=0) for b in range(n_body)])
    alpha, u_solid, shares = exchange.solid_fraction_and_velocity(
        xgrid, body_centre, np.tile([1.0, 0.0, 0.0, 0.0], (n_body, 1)), np.zeros((n_body, 3)),
        np.zeros((n_body, 3)), body, centre - body_centre[body], radius)
    return fluid, xgrid, shares, alpha, u_solid, names


def _forces(fluid, xgrid, shares, about_m):
    return exchange.body_forces_and_torques(fluid.solid_force_density, shares, xgrid.cell_volume_m3, about_m)


def test_bed_layout_touches_nothing_twice():
    """The bed is as described: every clump on the floor, none overlapping another (so that no
    cell holds more than its volume and the per-clump buoyancy below can be exact), spanwise
    neighbours (and their periodic images) within about half a cell."""
    centre, radius, body, names = _bed()
    assert names == ["round", "angular", "flat", "elongated"]
    box = np.array(CELLS) * H_M
    lowest = np.array([np.min(centre[body == b, 2] - radius[body == b]) for b in range(len(names))])
    np.testing.assert_allclose(lowest, 0.0, atol=1e-15)
    gaps = np.full((len(names), len(names)), np.inf)
    for a in range(len(names)):
        for b in range(len(names)):
            if a == b:
                continue
            for shift in ((dx, dy, 0.0) for dx in (-box[0], 0.0, box[0]) for dy in (-box[1], 0.0, box[1])):
                d = np.linalg.norm(centre[body == a][:, None] - (centre[body == b] + shift)[None], axis=2)
                gaps[a, b] = min(gaps[a, b], np.min(d - radius[body == a][:, None] - radius[body == b][None]))
    assert np.all(gaps > 0)
    assert gaps[0, 1] < 0.6 * H_M and gaps[2, 3] < 0.6 * H_M
    _, xgrid, shares, _, _, _ = _channel((0.0, 0.0, -G), 1e-3)
    assert shares.cell_volume_field_m3(xgrid).max() <= xgrid.cell_volume_m3 * (1 + 1e-12)
    shared = np.bincount(shares.cell_flat, minlength=math.prod(CELLS)) > 1
    assert shared.sum() > 0                                     # cells holding two clumps exist


def test_bed_in_still_water_gets_exactly_its_buoyancy_per_clump():
    """Still water over the bed (gravity vertical): each clump gets rho_w V_b g upward, V_b its
    grid volume, and no torque about its volume centroid, though clumps share cells.
    Tolerance 1e-7 relative: round-off of the pressure solve (1e-8 relative residual)."""
    fluid, xgrid, shares, alpha, u_solid, _ = _channel((0.0, 0.0, -G), 1e-3)
    for _ in range(3):
        fluid.step(None, alpha, u_solid, 2650.0)
    centroid = shares.body_centroid_m()
    force, torque = _forces(fluid, xgrid, shares, centroid)
    expected = RHO_W * G * shares.body_volume_m3()
    np.testing.assert_allclose(force[:, 2], expected, rtol=1e-7)
    np.testing.assert_allclose(force[:, :2], 0.0, atol=1e-7 * expected.max())
    assert np.max(np.abs(torque)) < 1e-7 * expected.max() * NOMINAL_SIZE_M


def _plan_area_m2(centre, radius):
    """Area of the union of the members' discs seen from above (midpoint rule, 0.05 mm)."""
    step = 5e-5
    xs = np.arange((centre[:, 0] - radius).min(), (centre[:, 0] + radius).max(), step) + 0.5 * step
    ys = np.arange((centre[:, 1] - radius).min(), (centre[:, 1] + radius).max(), step) + 0.5 * step
    x, y = np.meshgrid(xs, ys, indexing="ij")
    inside = np.zeros(x.shape, dtype=bool)
    for c, r in zip(centre, radius):
        inside |= (x - c[0]) ** 2 + (y - c[1]) ** 2 < r * r
    return inside.sum() * step * step


@pytest.mark.slow
def test_bed_under_a_steady_stream():
    """Uniform flow down a slope S = 6.5e-4 over the bed (gravity tilted), mu = 0.066 Pa s:
    3000 steps of 11 ms (gravity-limited) from rest.  The stream reaches 0.038 m/s at the lid and
    0.013-0.023 m/s at the clump tops (Re on D 4-7: laminar, steady).  About 3 min on one core.

    Streamwise, the bed as a whole: with a free-slip floor and lid the clumps are the only
    resistance, so in steady uniform flow they take the streamwise weight of the water exactly
    (the momentum balance that defines the bed shear stress, tau_b A = rho_w g S V_water):
        sum_b F_x,b = rho_w g sin(theta) (V_box - sum_b V_b).
    Measured 0.9921 at 2000 steps and 0.9981 at 3000 (the transient decays as exp(-n / 700));
    tolerance 0.5 %: the 0.2 % of transient left, with margin.
    Per clump, the drag partition estimate: each clump takes tau_b over its share of the clumps'
    top-view (plan) area (Raupach 1992, Boundary-Layer Meteorol. 60, 375: a bed that covers the
    floor carries the whole stress).  It ignores how far each clump protrudes (tops 12 to 20 mm):
    measured F_x / estimate 1.46 (round), 0.62 (angular, low, behind the elongated one), 0.64
    (flat, the lowest), 1.24 (elongated, the tallest); band [0.5, 2]: protrusion moves a clump's
    share by up to a factor of about 1.5 here, and a factor of 2 keeps that honest without
    fitting it.  (Wiberg & Smith 1987, Water Resour. Res. 23, 1471: the standard-curve C_D with
    the double-averaged velocity over each frontal area gives 4 to 19 times too little here: it
    counts form drag only, while in laminar flow the shear on the clump tops dominates.)
    Vertical: buoyancy rho_w V_b g cos(theta) plus lift.  The lift is bounded by the drag:
    Leighton & Acrivos (1985, ZAMP 36, 174) give the lift 9.22 rho gamma^2 a^4 on an unsheltered
    sphere on a wall in shear, with O'Neill's (1968) drag 1.7009 6 pi mu gamma a^2 that is
    lift / drag = 0.29 Re_a, Re_a = gamma a^2 / nu ~ 3 at the bed top here; measured
    (F_z - B) / F_x = 0.05, -0.01, 0.07, 0.06."""
    theta = math.atan(6.5e-4)
    gravity = G * np.array([math.sin(theta), 0.0, -math.cos(theta)])
    fluid, xgrid, shares, alpha, u_solid, names = _channel(gravity, 0.066)
    for _ in range(3000):
        fluid.step(None, alpha, u_solid, 2650.0)
    force, _ = _forces(fluid, xgrid, shares, shares.body_centroid_m())
    volume = shares.body_volume_m3()
    water_volume = math.prod(CELLS) * xgrid.cell_volume_m3 - volume.sum()
    total_drag = RHO_W * gravity[0] * water_volume
    assert force[:, 0].sum() == pytest.approx(total_drag, rel=0.005)

    centre, radius, body, _ = _bed()
    plan = np.array([_plan_area_m2(centre[body == b], radius[body == b]) for b in range(len(names))])
    ratio = force[:, 0] / (total_drag * plan / plan.sum())
    assert np.all((0.5 <= ratio) & (ratio <= 2.0)), dict(zip(names, ratio.round(3)))

    buoyancy = RHO_W * volume * -gravity[2]
    assert np.all(np.abs(force[:, 2] - buoyancy) < np.abs(force[:, 0])), (force[:, 2] - buoyancy) / force[:, 0]
