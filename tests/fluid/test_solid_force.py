"""The fluid's force on the solid (fluid/solid_force.py, the solver's solid-force stage)."""
import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

from coupling import exchange
from coupling.case import apply_overrides
from fluid.boundary import NoSlipWall
from fluid.grid import MacGrid
from fluid.solid_force import cell_force_density, solid_face_force
from fluid.solver import FluidSolver
from fluid.stencils import avg_bwd
from fluid.constants import GRAVITY_M_S2

CASE = Path(__file__).resolve().parents[2] / "cases" / "fixed_sphere_drag.py"
_spec = importlib.util.spec_from_file_location("fixed_sphere_drag_case", CASE)
drag_case = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(drag_case)


def _solid_block(seed, shape=(8, 7, 9)):
    """Random alpha inside a block with two empty layers around it (the kernels' padded space)."""
    rng = np.random.default_rng(seed)
    alpha = np.zeros(shape)
    alpha[2:-2, 2:-2, 2:-2] = rng.uniform(0, 1, tuple(n - 4 for n in shape))
    return alpha


def _total(alpha, face_forces):
    return np.array([cell_force_density(alpha, face_forces[a], a).sum() for a in range(3)])


def test_body_at_rest_in_still_water_gets_its_buoyancy():
    """u^n = u^{n+1} = u_s = 0: sum_c f_c = -rho_w g sum_c alpha_c (summation by parts, exact
    away from the boundary).  Round-off tolerance."""
    alpha = _solid_block(3)
    gravity = np.array([0.5, 0.0, -9.8])
    zero = np.zeros_like(alpha)
    forced = 0.6 * alpha        # a hydrodynamic body smaller than the solid: same buoyancy
    for share in (alpha, forced):
        faces = [solid_face_force(zero, zero, 1e-3, avg_bwd(alpha, a), avg_bwd(share, a), avg_bwd(share, a),
                                  zero, np.full_like(alpha, 1800.0), np.full_like(alpha, 1000.0), gravity[a])
                 for a in range(3)]
        np.testing.assert_allclose(_total(alpha, faces), -1000.0 * gravity * alpha.sum(), rtol=1e-13)
        assert np.all(cell_force_density(alpha, faces[2], 2)[alpha == 0] == 0)


def test_rigid_co_motion_of_a_moving_body_gives_no_force():
    """Fluid and solid moving together at u_s (u^n = u^{n+1} = u_s), the body shifted by one
    cell since the last step (covered and uncovered shares), no gravity: no exchange."""
    alpha = _solid_block(4)
    before = np.roll(alpha, -1, axis=0)
    u = np.full_like(alpha, 0.3)
    faces = [solid_face_force(u, u, 1e-3, avg_bwd(alpha, a), avg_bwd(alpha, a), avg_bwd(before, a), u,
                              np.full_like(alpha, 1500.0), np.full_like(alpha, 1000.0), 0.0)
             for a in range(3)]
    np.testing.assert_allclose(_total(alpha, faces), 0.0, atol=1e-9)


def test_covered_fluid_gives_its_momentum_to_the_body():
    """A body at u_s = U entering still fluid (u^n = u^{n+1} = 0 on the fluid, the body's share
    at u_s): every face with alpha_f > 0 contributes alpha_f rho (0 - U)/dt + (alpha_f -
    alpha_f^before) rho_fluid (0 - U)/dt.  Checked against that sum, face by face; round-off."""
    alpha = _solid_block(5)
    before = np.roll(alpha, -1, axis=0)
    rho, rho_fl, u_s, dt = 1500.0, 1000.0, 0.2, 1e-3
    zero = np.zeros_like(alpha)
    alpha_f, before_f = avg_bwd(alpha, 0), avg_bwd(before, 0)
    face = solid_face_force(zero, zero, dt, alpha_f, alpha_f, before_f, np.full_like(alpha, u_s),
                            np.full_like(alpha, rho), np.full_like(alpha, rho_fl), 0.0)
    solid = alpha_f > 0
    expected = np.sum((alpha_f * rho * (-u_s) + (alpha_f - before_f) * rho_fl * (-u_s))[solid]) / dt
    assert cell_force_density(alpha, face, 0).sum() == pytest.approx(expected, rel=1e-12)


def test_bad_dt_names_it():
    q = np.zeros((2, 2, 2))
    with pytest.raises(ValueError, match="dt_s"):
        solid_face_force(q, q, 0.0, q, q, None, q, q + 1, q + 1, 0.0)


def test_hydrodynamic_body_keeps_the_exact_buoyancy_and_is_checked():
    """A sphere held at rest in a closed tank of still water, forced on a retracted sphere
    (alpha_forced < alpha_s): the force is still rho_w V g (V from alpha_s), to round-off; an
    alpha_forced above alpha_s is refused by name."""
    h = 0.01
    grid = MacGrid((0, 0, 0), (h, h, h), (8, 8, 8))
    fluid = FluidSolver(grid, {f: NoSlipWall() for f in ("x-", "x+", "y-", "y+", "z-", "z+")}, (0, 0, -GRAVITY_M_S2))
    fluid.set_phi(np.ones(grid.shape))
    xgrid = exchange.ExchangeGrid(grid.origin_m, grid.spacing_m, grid.shape)

    def alpha_of(radius_m):
        return exchange.solid_fraction_and_velocity(
            xgrid, np.array([[0.041, 0.04, 0.039]]), np.array([[1.0, 0, 0, 0]]), np.zeros((1, 3)), np.zeros((1, 3)),
            np.array([0]), np.zeros((1, 3)), np.array([radius_m]))[0]
    alpha, forced = alpha_of(0.02), alpha_of(0.02 - 0.3 * h)
    for _ in range(5):
        fluid.step(None, alpha, np.zeros((3,) + grid.shape), 2650.0, alpha_forced=np.minimum(forced, alpha))
        total = fluid.solid_force_density.sum(axis=(1, 2, 3)) * grid.cell_volume_m3
        buoyancy = 998.2 * alpha.sum() * grid.cell_volume_m3 * GRAVITY_M_S2
        assert abs(total[2] / buoyancy - 1) < 1e-10 and np.all(np.abs(total[:2]) < 1e-10 * buoyancy)
    with pytest.raises(ValueError, match="alpha_forced"):
        fluid.step(None, alpha, np.zeros((3,) + grid.shape), 2650.0, alpha_forced=np.minimum(alpha + 0.1, 1.0))


def test_stable_dt_sees_the_imposed_solid_velocity():
    """Still liquid, a block set moving at 1 m/s: the step forces its faces to 1 m/s, so the
    advection limit must be at most cfl h / (1 m/s) (the liquid alone allows any dt)."""
    h = 0.01
    grid = MacGrid((0, 0, 0), (h, h, h), (8, 8, 8))
    fluid = FluidSolver(grid, {f: NoSlipWall() for f in ("x-", "x+", "y-", "y+", "z-", "z+")}, (0, 0, 0))
    fluid.set_phi(np.ones(grid.shape))
    alpha = np.zeros(grid.shape)
    alpha[3:5, 3:5, 3:5] = 1.0
    u_solid = np.zeros((3,) + grid.shape)
    u_solid[0][alpha > 0] = 1.0
    report = fluid.step(None, alpha, u_solid, 2650.0)
    assert report.dt_s <= fluid.settings.cfl * h / 1.0 * (1 + 1e-12)
    assert fluid.stable_dt_s()[1] == "advection (CFL)"


def test_fixed_sphere_drag_at_re_10_coarse():
    """The momentum-exchange force on a fixed sphere, Re = 10, 4 cells per diameter, 4 D box
    cross-section (blockage 4.9 %: Cd 4.24 here against 4.03 in an 8 D box), after 3 D/U:
    Cd against Schiller-Naumann 4.15.  Measured 4.235 (+2.0 %).  Tolerance 10 %: at 4 cells per
    diameter the diffuse surface puts the effective diameter uncertain by about h/4 (drag
    ~ D^1.3 at this Re: +-8 %).  (Forcing the retracted sphere r - 0.3 h instead: 3.33, 0.80 x.)
    About 10 s."""
    params = apply_overrides(drag_case.Params(), ["flow.reynolds=10", "geometry.cells_per_diameter=4",
                                                  "run.end_time_s=3"])
    fluid, xgrid, alpha_s, u_solid, alpha_forced, shares, centre = drag_case.build(params)
    end_time_s = 3 * params.geometry.diameter_m / params.flow.velocity_m_s
    while fluid.time_s < end_time_s:
        fluid.step(None, alpha_s, u_solid, 1000.0, alpha_forced=alpha_forced)
    force, _ = exchange.body_forces_and_torques(fluid.solid_force_density, shares, xgrid.cell_volume_m3, centre)
    q = 0.5 * 1000.0 * 0.01 ** 2 * math.pi * 0.01 ** 2 / 4
    cd = force[0, 0] / q
    assert cd == pytest.approx(drag_case.schiller_naumann_cd(10.0), rel=0.10)
    assert abs(force[0, 1]) < 1e-6 * force[0, 0] and abs(force[0, 2]) < 1e-6 * force[0, 0]   # symmetry
