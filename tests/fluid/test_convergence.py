"""Convergence against analytic solutions of the Navier-Stokes equations.

- Taylor-Green vortex (2D, periodic): u = -cos x sin y e^{-2 nu t}, v = sin x cos y e^{-2 nu t},
  an exact decaying solution; run on 16^2, 32^2, 64^2 cells with dt proportional to h, so the
  error order shows space and time together; and on one grid with dt halved three times for
  the time order alone.
- Plane Poiseuille flow driven by a body force g along x between no-slip walls at y = 0, H:
  u(y) = g y (H - y) / (2 nu), reached as the steady state.
"""
import numpy as np
import pytest

from fluid.advection import LIMITERS
from fluid.boundary import NoSlipWall, Periodic
from fluid.grid import MacGrid
from fluid.integrators import TIME_INTEGRATORS
from fluid.solver import FluidSolver, PhaseProperties, SolverSettings

PERIODIC = {f: Periodic() for f in ("x-", "x+", "y-", "y+", "z-", "z+")}


def taylor_green_error(cells, dt_over_h, limiter, nu=0.01, t_end=1.0):
    """RMS velocity error at t_end of the Taylor-Green vortex on a 2 pi square."""
    h = 2 * np.pi / cells
    grid = MacGrid((0, 0, 0), (h, h, h), (cells, cells, 1))
    solver = FluidSolver(grid, PERIODIC, (0, 0, 0),
                         PhaseProperties(rho_water_kg_m3=1.0, mu_water_pa_s=nu),
                         SolverSettings(cfl=0.5, limiter=limiter))
    solver.set_phi(np.ones(grid.shape))
    x_face, y_cell = grid.face_positions_m(0)[:, None, None], grid.cell_centres_m(1)[None, :, None]
    x_cell, y_face = grid.cell_centres_m(0)[:, None, None], grid.face_positions_m(1)[None, :, None]
    u0 = -np.cos(x_face) * np.sin(y_cell) + np.zeros(grid.public_shape(0))
    v0 = np.sin(x_cell) * np.cos(y_face) + np.zeros(grid.public_shape(1))
    solver.set_velocity(u0, v0, np.zeros(grid.public_shape(2)))
    steps = int(round(t_end / (dt_over_h * h)))
    for _ in range(steps):
        solver.step(t_end / steps)
    decay = np.exp(-2 * nu * t_end)
    u, v, _ = solver.velocity
    return np.sqrt(np.mean((u[:-1] - decay * u0[:-1]) ** 2) + np.mean((v[:, :-1] - decay * v0[:, :-1]) ** 2))


@pytest.mark.parametrize("limiter", list(LIMITERS))
def test_taylor_green_second_order_in_space_and_time(limiter):
    """Every registered limiter reaches its order (SSP-RK2 in time).  Measured (2 cores, this
    build): koren 5.65e-3, 9.16e-4, 1.20e-4 (orders 2.6, 2.9: the kappa = 1/3 reconstruction is
    third order where the limiter is idle); central 1.77e-4, 4.45e-5, 1.11e-5 (orders 1.99,
    2.00).  Required: order >= the registered order - 0.1 between each pair, i.e. for order 2
    a 5 % allowance for the pre-asymptotic coarse grid."""
    errors = [taylor_green_error(n, 0.1, limiter) for n in (16, 32, 64)]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(orders >= LIMITERS[limiter].order - 0.1), (errors, orders)


@pytest.mark.parametrize("integrator", list(TIME_INTEGRATORS))
def test_taylor_green_order_in_time(integrator):
    """Same vortex on 16^2 cells, fixed dt = c h with c = 0.4, 0.2, 0.1 and the reference
    0.025 (the CFL limit is not what is tested).  The error against the reference run isolates
    the time error; every registered integrator must reach its order less 0.2 (SSP-RK2: >= 1.8;
    the finest pair is the least clean because the reference carries its own error)."""
    def final_u(c):
        h = 2 * np.pi / 16
        solver = _taylor_green_16(SolverSettings(cfl=0.5, limiter="central", time_integrator=integrator))
        steps = int(round(1.0 / (c * h)))
        for _ in range(steps):
            solver.step(1.0 / steps)
        return solver.velocity[0]
    runs = [final_u(c) for c in (0.4, 0.2, 0.1, 0.025)]
    errors = [np.sqrt(np.mean((r - runs[-1]) ** 2)) for r in runs[:-1]]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(orders >= TIME_INTEGRATORS[integrator].order - 0.2), (errors, orders)


def poiseuille_error(cells, t_end_s):
    """Max error of the channel profile at t_end_s, relative to the centreline speed."""
    height, nu, g = 1.0, 1.0, 1.0
    h = height / cells
    grid = MacGrid((0, 0, 0), (h, h, h), (1, cells, 1))
    walls = {**PERIODIC, "y-": NoSlipWall(), "y+": NoSlipWall()}
    solver = FluidSolver(grid, walls, (g, 0, 0), PhaseProperties(rho_water_kg_m3=1.0, mu_water_pa_s=nu),
                         SolverSettings(viscous_safety=1.0))
    solver.set_phi(np.ones(grid.shape))
    while solver.time_s < t_end_s:
        solver.step()
    y = grid.cell_centres_m(1)
    exact = g * y * (height - y) / (2 * nu)
    return np.max(np.abs(solver.velocity[0][0, :, 0] - exact)) / (g * height ** 2 / (8 * nu))


def test_poiseuille_profile():
    """The steady discrete profile is the exact parabola shifted by g h^2 / (8 nu) (the O(h^2)
    of the mirrored wall ghost: the 3-point Laplacian is exact on the parabola, the ghost
    is off by that constant), i.e. a relative error of exactly (h/H)^2.  Run to t = 1.5 H^2/nu,
    where e^{-pi^2 t} = 4e-7 of the start-up transient is left; measured 1.5625e-2 at 8 cells.
    Required: (h/H)^2 within 0.1 %."""
    assert poiseuille_error(8, 1.5) == pytest.approx(1 / 64, rel=1e-3)


@pytest.mark.slow
def test_poiseuille_second_order():
    """Measured: 8 cells 1.5625e-2, 16 cells 3.906e-3 (order 2.00).  Required: order >= 1.95."""
    coarse, fine = poiseuille_error(8, 1.5), poiseuille_error(16, 1.5)
    assert np.log2(coarse / fine) >= 1.95, (coarse, fine)


def test_les_switch_adds_dissipation():
    """With the Smagorinsky model on, the Taylor-Green vortex loses more kinetic energy than
    with molecular viscosity alone; the extra decay rate is of the order of nu_t k^2 with
    nu_t = (C_s h)^2 |S| (|S| ~ 2 here).  Checked as: less energy, and no more than a factor
    (1 + 10 nu_t/nu) more loss (a loose upper bound against a runaway model)."""
    def energy_loss(les):
        solver = _taylor_green_16(SolverSettings(les=les, limiter="central"))
        u0, v0, _ = solver.velocity
        for _ in range(10):
            solver.step(0.02)
        u, v, _ = solver.velocity
        return 1.0 - (np.sum(u[:-1] ** 2) + np.sum(v[:, :-1] ** 2)) / (np.sum(u0[:-1] ** 2) + np.sum(v0[:, :-1] ** 2))
    plain, les = energy_loss(False), energy_loss(True)
    nu_t = (0.17 * 2 * np.pi / 16) ** 2 * 2.0
    assert plain < les < plain * (1 + 10 * nu_t / 0.01), (plain, les)


def _taylor_green_16(settings):
    """A 16 x 16 periodic Taylor-Green vortex (unit density, mu = 0.01) at t = 0."""
    h = 2 * np.pi / 16
    grid = MacGrid((0, 0, 0), (h, h, h), (16, 16, 1))
    solver = FluidSolver(grid, PERIODIC, (0, 0, 0), PhaseProperties(rho_water_kg_m3=1.0, mu_water_pa_s=0.01), settings)
    solver.set_phi(np.ones(grid.shape))
    xf, yc = grid.face_positions_m(0)[:, None, None], grid.cell_centres_m(1)[None, :, None]
    xc, yf = grid.cell_centres_m(0)[:, None, None], grid.face_positions_m(1)[None, :, None]
    solver.set_velocity(-np.cos(xf) * np.sin(yc) + np.zeros(grid.public_shape(0)),
                        np.sin(xc) * np.cos(yf) + np.zeros(grid.public_shape(1)),
                        np.zeros(grid.public_shape(2)))
    return solver
