"""Free surface and the three-phase one-fluid step: invariants and a coarse dam break.

- Still water in a closed tank, surface in mid-cell: stays at rest (|u| < 1e-6 m/s after 1 s)
  and keeps its volume to round-off; surface a quarter up its cell: max |u| < 1e-10 m/s
  throughout 20 s (the guard of the still-water modes; the 60 s runs are in
  test_validation_slow.py).
- A water drop carried by a uniform velocity through air (ratio 829): the mass-consistent
  momentum transport keeps the velocity uniform (any momentum leak between the phases
  would show at once), the VOF keeps the volume to round-off and its clip to [0, 1] has
  nothing to remove.

The clip.  The VOF sweeps clip phi to [0, 1] (advection.py), so phi itself always lies there;
what shows whether the scheme keeps it bounded is what the clip took away, which every step
reports (StepReport.vof_clip_removed_m3 and vof_clip_added_m3).  With the Weymouth-Yue flux
bounds, |u| dt / h <= 1/2 and a divergence-free velocity the update stays in [0, 1] in exact
arithmetic (Weymouth & Yue 2010), so the clip may only take round-off and the share of the
projection's divergence residual (its tolerance 1e-8, times |u| dt / h <= 1/2, per interface
cell and sweep: 5e-9 of a cell at most, and only where a cell sits at 0 or 1 to that
precision): round-off is an ulp of a cell (2e-16) per interface cell and sweep, which over
these runs (at most 1e3 interface cells x 300 sweeps against at least 2e3 cells of water) is
below 1e-13 of the water volume.  Required: the clip's
gross volume, removed plus added over the whole run, below 1e-13 of the water volume, the
same bound as the volume balance.  Measured: 0 exactly in every run here.
- A fixed solid block at rest in still water receives exactly rho_w V g.
- Dam break (Martin & Moyce 1952), coarse: front speed within 10 %, lead 0-20 %.
- Laminar film on the 1:20 slope against the exact Nusselt film: second order at 4 and 8 cells
  (slow: about 80 s).
"""
import numpy as np
import pytest

from fluid.boundary import FreeSlipWall, NoSlipWall, Periodic
from fluid.grid import MacGrid
from fluid.solver import FluidSolver, PhaseProperties
from fluid.constants import GRAVITY_M_S2

FACES = ("x-", "x+", "y-", "y+", "z-", "z+")
WALLS = {f: NoSlipWall() for f in FACES}
GRAVITY = (0.0, 0.0, -GRAVITY_M_S2)


def layer(grid, depth_m):
    """phi of a flat water layer of depth_m over the grid's floor (exact cell fractions)."""
    z_low = grid.face_positions_m(2)[:-1] - grid.origin_m[2]
    fraction = np.clip((depth_m - z_low) / grid.spacing_m[2], 0.0, 1.0)
    return np.broadcast_to(fraction, grid.shape).copy()


CLIP_BOUND = 1e-13  # of the water volume, over a whole run (module doc)


class ClipCount:
    """The gross water volume the VOF clip took away or added over the steps passed to `add`."""

    def __init__(self):
        self.m3 = 0.0

    def add(self, report):
        self.m3 += report.vof_clip_removed_m3 + report.vof_clip_added_m3
        return report


def test_still_water_stays_at_rest():
    """Measured: max |u| 2e-13 m/s after 1 s (34 steps), volume change 0 m^3 (exactly, as the
    flux differences cancel).  Required: |u| < 1e-6 m/s (brief), |dV|/V < 1e-13."""
    grid = MacGrid((0, 0, 0), (0.02, 0.02, 0.02), (6, 4, 14))
    solver = FluidSolver(grid, WALLS, GRAVITY)
    solver.set_phi(layer(grid, 0.21))
    volume, clip = solver.water_volume_m3(), ClipCount()
    while solver.time_s < 1.0:
        report = clip.add(solver.step())
    assert report.max_velocity_m_s < 1e-6
    assert abs(solver.water_volume_m3() - volume) / volume < 1e-13
    assert clip.m3 < CLIP_BOUND * volume, clip.m3


def test_still_water_with_the_surface_a_quarter_up_its_cell_stays_still_for_20_s():
    """The tank above, the surface a quarter up its cell: max |u| below 1e-10 m/s at every step
    of 20 s.  Round-off alone adds about 3e-14 m/s per second (test_validation_slow.py), so
    20 s of it is 1e-12; the mode the WLIC weighting removed (THINC switched on along the flat
    surface) grew from 9e-14 m/s at 1 s to 4e-4 m/s at 17 s, past 1e-10 within about 6 s.
    Measured: 2.7e-13 m/s (largest over the run); about 5 s."""
    assert still_water_max_speed(0.25, 20.0) < 1e-10


def still_water_max_speed(surface_in_cell, duration_s):
    """Largest max |u| over a run of still water (the tank of test_still_water_stays_at_rest:
    6 x 4 x 14 cells of 2 cm, closed, water/air), the surface the given fraction up its cell."""
    grid = MacGrid((0, 0, 0), (0.02, 0.02, 0.02), (6, 4, 14))
    solver = FluidSolver(grid, {f: NoSlipWall() for f in ("x-", "x+", "y-", "y+", "z-", "z+")}, (0, 0, -GRAVITY_M_S2))
    z_low = grid.face_positions_m(2)[:-1]
    level_m = 0.20 + 0.02 * surface_in_cell
    solver.set_phi(np.broadcast_to(np.clip((level_m - z_low) / 0.02, 0, 1), grid.shape).copy())
    largest = 0.0
    while solver.time_s < duration_s:
        largest = max(largest, solver.step().max_velocity_m_s)
    return largest


def test_drop_in_uniform_flow_keeps_velocity_and_volume():
    """Periodic box, a sphere of water in air, all moving at (0.3, 0.2, 0.1) m/s, no gravity.
    Exact solution: translation with the velocity unchanged.  Measured after 12 steps: velocity
    deviation 1e-16 m/s, |dV|/V 3e-16, phi within [0, 1].  Required: velocity deviation < 1e-12 m/s
    (round-off: the face-density and momentum fluxes are the same fluxes, so u = m/rho stays
    exactly uniform), |dV|/V < 1e-13, 0 <= phi <= 1."""
    n, h = 16, 0.01
    grid = MacGrid((0, 0, 0), (h, h, h), (n, n, n))
    solver = FluidSolver(grid, {f: Periodic() for f in FACES}, (0, 0, 0))
    centres = np.meshgrid(*[grid.cell_centres_m(a) for a in range(3)], indexing="ij")
    # Cell fractions by 4^3 sub-samples of the sphere of radius 0.045 m at the box centre.
    sub = (np.arange(4) + 0.5) / 4 - 0.5
    phi = np.zeros(grid.shape)
    for sx in sub:
        for sy in sub:
            for sz in sub:
                r2 = sum((c + s * h - 0.08) ** 2 for c, s in zip(centres, (sx, sy, sz)))
                phi += (r2 < 0.045 ** 2) / 64.0
    solver.set_phi(phi)
    speed = (0.3, 0.2, 0.1)
    solver.set_velocity(*[np.full(grid.public_shape(a), speed[a]) for a in range(3)])
    volume, clip = solver.water_volume_m3(), ClipCount()
    for _ in range(12):  # t = 0.09 s: the drop stays clear of the periodic seam
        clip.add(solver.step())
    deviation = max(np.max(np.abs(q - s)) for q, s in zip(solver.velocity, speed))
    assert deviation < 1e-12, deviation
    assert abs(solver.water_volume_m3() - volume) / volume < 1e-13
    assert clip.m3 < CLIP_BOUND * volume, clip.m3
    # The drop moved as a body: its centroid advanced by speed * t (to a tenth of a cell).
    centroid = np.array([np.sum(c * solver.phi) / np.sum(solver.phi) for c in centres])
    travelled = np.array(speed) * solver.time_s
    assert np.all(np.abs(centroid - 0.08 - travelled) < 0.1 * h), (centroid, travelled)


def test_solid_block_at_rest_gets_exactly_its_buoyancy():
    """A block with fully and partly solid cells (alpha 1, 0.3, 0.5), held at rest under 0.27 m
    of water in a closed tank.  Exact: sum of solid_force_density * V_cell = -rho_w V_s g, with
    V_s = sum(alpha) V_cell.  Measured: relative error 1e-15 on every step, horizontal parts
    8e-15 (the pressure is the water's hydrostatic one inside the solid too).  Required: 1e-10
    (round-off, with room for the pressure solver's rel_tol 1e-8 on other builds)."""
    h = 0.02
    grid = MacGrid((0, 0, 0), (h, h, h), (10, 10, 14))
    solver = FluidSolver(grid, WALLS, GRAVITY)
    solver.set_phi(layer(grid, 0.27))
    alpha = np.zeros(grid.shape)
    alpha[3:7, 3:7, 3:7] = 1.0
    alpha[2, 3:7, 3:7] = 0.3
    alpha[3:7, 3:7, 7] = 0.5
    buoyancy = PhaseProperties().rho_water_kg_m3 * alpha.sum() * grid.cell_volume_m3 * GRAVITY_M_S2
    for step in range(20):
        solver.step(alpha_s=alpha, u_solid=np.zeros((3,) + grid.shape), rho_solid=2650.0)
        force = solver.solid_force_density.sum(axis=(1, 2, 3)) * grid.cell_volume_m3
        assert abs(force[2] / buoyancy - 1.0) < 1e-10, (step, force / buoyancy)
        assert np.all(np.abs(force[:2]) < 1e-10 * buoyancy), (step, force / buoyancy)


def test_fully_solid_region_moves_with_the_solid():
    """Everything solid (alpha = 1) and moving uniformly: the fluid velocity is the solid's,
    to round-off, after one step (the forcing resets it; pressure has nothing to correct)."""
    grid = MacGrid((0, 0, 0), (0.01, 0.01, 0.01), (6, 5, 4))
    solver = FluidSolver(grid, {f: Periodic() for f in FACES}, (0, 0, 0))
    solver.set_phi(np.ones(grid.shape))
    u_solid = np.zeros((3,) + grid.shape)
    u_solid[0], u_solid[2] = 0.2, -0.1
    solver.step(1e-3, alpha_s=np.ones(grid.shape), u_solid=u_solid)
    u, v, w = solver.velocity
    assert np.max(np.abs(u - 0.2)) < 1e-14 and np.max(np.abs(v)) < 1e-14 and np.max(np.abs(w + 0.1)) < 1e-14


# Martin & Moyce (1952), Phil. Trans. R. Soc. A 244, 312-324, Fig. 3, n^2 = 2, a = 2.25 in:
# T = t sqrt(2 g / a), Z = front position / a.  Points as digitised in PySPH's
# pysph/examples/db_exp_data.py (mm_data_2).
MARTIN_MOYCE_T = np.array([0.832, 1.219, 1.997, 2.547, 3.345, 4.034, 4.418, 5.091, 5.685])
MARTIN_MOYCE_Z = np.array([1.217, 1.474, 2.292, 2.995, 4.134, 4.944, 5.881, 6.980, 7.945])


def dam_break_front(cells_per_a, t_end_nondim):
    """2D dam break, column a x 2a at the left wall of a 5a x 2.5a box (free-slip walls).
    Returns (T, Z) of the front: the water length of the bottom cell row, h * sum(phi), which
    reads the front to a fraction of a cell while the bottom row behind it is full."""
    a = 0.05715  # 2.25 in
    h = a / cells_per_a
    grid = MacGrid((0, 0, 0), (h, h, h), (5 * cells_per_a, 1, int(2.5 * cells_per_a)))
    walls = {f: FreeSlipWall() for f in FACES}
    walls["y-"] = walls["y+"] = Periodic()
    walls["z-"] = NoSlipWall()  # the tank floor
    solver = FluidSolver(grid, walls, GRAVITY)
    x = grid.cell_centres_m(0)[:, None, None]
    z = grid.cell_centres_m(2)[None, None, :]
    solver.set_phi(((x < a) & (z < 2 * a)) + np.zeros(grid.shape))
    volume, clip = solver.water_volume_m3(), ClipCount()
    scale = np.sqrt(2 * GRAVITY_M_S2 / a)
    times, fronts = [], []
    while solver.time_s * scale < t_end_nondim:
        clip.add(solver.step())
        times.append(solver.time_s * scale)
        fronts.append(h * np.sum(solver.phi[:, 0, 0]) / a)
    assert abs(solver.water_volume_m3() - volume) / volume < 1e-12
    assert clip.m3 < CLIP_BOUND * volume, clip.m3   # the breaking front included (module doc)
    return np.array(times), np.array(fronts)


def check_dam_break(times, fronts):
    """Two checks against Martin & Moyce.
    Front speed dZ/dT between T = 2.5 and 3.3 (the surge after the collapse): within 10 %.
    Front position for T in 1.5 .. 3.3: ahead of the experiment by 0 to 20 %.  Numerical fronts
    lead Martin & Moyce's by about this much at every resolution (our 8, 16, 24 cells per a
    give the same lead), which is usually put down to the experiment's release not being
    instantaneous (e.g. Koshizuka & Oka 1996; Ubbink 1997); the speed, which a late release
    only shifts, is the sharper check."""
    def speed(t, z):
        return (np.interp(3.3, t, z) - np.interp(2.5, t, z)) / 0.8
    measured_speed = speed(MARTIN_MOYCE_T, MARTIN_MOYCE_Z)
    assert abs(speed(times, fronts) / measured_speed - 1.0) < 0.10, (speed(times, fronts), measured_speed)
    for t_check in (1.5, 2.0, 2.5, 3.0, 3.3):
        lead = np.interp(t_check, times, fronts) / np.interp(t_check, MARTIN_MOYCE_T, MARTIN_MOYCE_Z) - 1.0
        assert 0.0 <= lead < 0.20, (t_check, lead)


def test_dam_break_front_coarse():
    """8 cells per column width a.  Measured: speed 1.43 (experiment 1.42, +0.8 %); lead
    +15 % at T = 1.5 falling to +8 % at T = 3.3."""
    check_dam_break(*dam_break_front(8, 3.4))


@pytest.mark.slow
def test_dam_break_front_fine():
    """24 cells per a.  Measured: speed 1.50 (+5.8 %); lead +16 % at T = 1.5 to +10 % at 3.3."""
    check_dam_break(*dam_break_front(24, 3.4))


def test_open_channel_water_balance():
    """Inflow of 0.3 m/s x 0.03 m at x-, free outflow at x+, the 1:20 slope as tilted gravity,
    60 steps of the filling transient.  The change of water volume equals the net water that
    crossed the boundary (the VOF fluxes through the boundary faces) to round-off; measured
    1.3e-16 of the volume.  Required: 1e-13 of the volume, and the clip's gross volume below
    1e-13 of the volume (module doc)."""
    from fluid.boundary import DischargeInflow, FreeOutflow
    h = 0.01
    grid = MacGrid((0, 0, 0), (h, h, h), (24, 1, 10))
    theta = np.arctan(1 / 20)
    gravity = GRAVITY_M_S2 * np.array([np.sin(theta), 0.0, -np.cos(theta)])
    walls = {"x-": DischargeInflow(discharge_m3_s=0.3 * 0.03 * h, depth_m=0.03), "x+": FreeOutflow(),
             "y-": Periodic(), "y+": Periodic(), "z-": NoSlipWall(), "z+": FreeSlipWall()}
    solver = FluidSolver(grid, walls, gravity)
    phi = np.zeros(grid.shape)
    phi[:, :, :3] = 1.0
    solver.set_phi(phi)
    volume, clip = solver.water_volume_m3(), ClipCount()
    for _ in range(60):
        clip.add(solver.step())
    assert solver.water_inflow_total_m3 != 0.0
    imbalance = solver.water_volume_m3() - volume - solver.water_inflow_total_m3
    assert abs(imbalance) < 1e-13 * volume, imbalance
    assert clip.m3 < CLIP_BOUND * volume, clip.m3


def film_mean_velocity_error(cells_in_film):
    """Relative error of the steady mean velocity of a film of depth H = 0.01 m, nu = 1e-3 m^2/s
    (a glycerol-like liquid, so that the film is laminar and settles in 0.5 s) on the 1:20
    slope; periodic along x and y; two air cells and a no-slip lid above (an open air layer
    would be driven by its own weight along the slope and take seconds to settle)."""
    depth, nu, rho = 0.01, 1e-3, 1000.0
    theta = np.arctan(1 / 20)
    gravity = GRAVITY_M_S2 * np.array([np.sin(theta), 0.0, -np.cos(theta)])
    h = depth / cells_in_film
    grid = MacGrid((0, 0, 0), (h, h, h), (1, 1, cells_in_film + 2))
    walls = {"x-": Periodic(), "x+": Periodic(), "y-": Periodic(), "y+": Periodic(),
             "z-": NoSlipWall(), "z+": NoSlipWall()}
    solver = FluidSolver(grid, walls, gravity, PhaseProperties(rho_water_kg_m3=rho, mu_water_pa_s=rho * nu))
    phi = np.zeros(grid.shape)
    phi[..., :cells_in_film] = 1.0
    solver.set_phi(phi)
    while solver.time_s < 0.6:  # e^{-pi^2 nu t / (4 H^2)} = 4e-7 of the start-up left
        solver.step()
    u = solver.velocity[0][0, 0, :cells_in_film]
    exact_mean = GRAVITY_M_S2 * np.sin(theta) * depth ** 2 / (3 * nu)
    return np.mean(u) / exact_mean - 1.0


@pytest.mark.slow
def test_laminar_film_converges_at_second_order():
    """The film on 4 and 8 cells.  Measured +3.2 % and +0.8 %: the error is the O(h^2) of the
    no-slip ghost and the surface cell.  Required: the observed order log2(e4 / e8) in
    [1.8, 2.2] and e8 below 2 %.  About 80 s (the viscous limit sets the step): too long for
    the default set, which has no film guard."""
    coarse, fine = film_mean_velocity_error(4), film_mean_velocity_error(8)
    assert abs(fine) < 0.02, fine
    assert 1.8 <= np.log2(abs(coarse) / abs(fine)) <= 2.2, (coarse, fine)
