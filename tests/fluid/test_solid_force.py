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


def _moving_block_momentum_imbalance(dt_s, rho_solid, cover_term=True):
    """A 4 x 4 x 4 cell block (4 cm, cut by the cell faces at x) pushed at U = 0.05 m/s along x
    for 0.8 s (4 cells) through water at rest, in a periodic box of 20 x 10 x 10 cells of 1 cm,
    no gravity, at the fixed step dt_s.  Returns (impulse the fluid gave the block, the
    momentum of the fluid outside the block at the end, their relative imbalance):
    impulse = sum over steps of sum_c solid_force_density_x V_cell dt, outside momentum =
    sum_f rho_w (1 - b_f) u_f V_cell over the x-faces, b_f the block's face share.  The box is
    periodic and the water starts at rest, so the block is the only thing that gives the water
    momentum: what the fluid outside gained is what the block lost to it.  cover_term False
    runs the same without the covered/uncovered-share term (the solver told at every step that
    there was no previous step)."""
    from fluid.boundary import Periodic
    h, speed_m_s, length_m = 0.01, 0.05, 0.04
    grid = MacGrid((0, 0, 0), (h, h, h), (20, 10, 10))
    fluid = FluidSolver(grid, {f: Periodic() for f in ("x-", "x+", "y-", "y+", "z-", "z+")}, (0.0, 0.0, 0.0))
    fluid.set_phi(np.ones(grid.shape))
    faces_x = grid.face_positions_m(0)

    def block(x0_m):
        overlap = np.minimum(faces_x[1:], x0_m + length_m) - np.maximum(faces_x[:-1], x0_m)
        alpha = np.zeros(grid.shape)
        alpha[:, 3:7, 3:7] = np.clip(overlap / h, 0.0, 1.0)[:, None, None]
        return alpha

    impulse = 0.0
    while fluid.time_s < 0.8 - 1e-9:
        alpha = block(0.043 + speed_m_s * fluid.time_s)
        u_solid = np.zeros((3,) + grid.shape)
        u_solid[0][alpha > 0] = speed_m_s
        if not cover_term:
            fluid._alpha_face_before = None
        fluid.step(dt_s, alpha, u_solid, rho_solid)
        impulse += fluid.solid_force_density[0].sum() * grid.cell_volume_m3 * dt_s
    share = 0.5 * (alpha + np.roll(alpha, 1, axis=0))   # x-face m between cells m-1 and m (periodic)
    outside = 998.2 * grid.cell_volume_m3 * np.sum((1.0 - share) * fluid.velocity[0][:-1])
    return impulse, outside, (impulse + outside) / abs(impulse)


@pytest.mark.parametrize("rho_solid", [998.2, 2650.0], ids=["neutral", "gravel"])
def test_moving_body_momentum_balances_the_fluid_over_a_run(rho_solid):
    """A block pushed through still water (_moving_block_momentum_imbalance), as dense as the
    water and as gravel: over the whole run the impulse on the block must equal minus the
    momentum the outside water gained.  The imbalance left is the time error of the split
    forcing: the forced velocity is not divergence-free, so the momentum stage's face density
    departs from the cells' by O(dt div u) and the next step takes the cells' again.  It is
    first order in dt; a missing or wrong exchange term is not (it does not shrink with dt).
    Measured imbalance at dt = 0.02, 0.01, 0.005, 0.0025 s (U dt / h = 0.1 .. 0.0125):
    neutral 7.6e-3, 3.4e-3, 1.8e-3, 7.8e-4; gravel 7.4e-3, 3.4e-3, 1.8e-3, 8.0e-4.  Without the
    solid share's term or with the solid's excess advected (fluid/solid_force.py,
    fluid/solver.py) the gravel block's does not fall with dt.  Without the covered/uncovered-
    share term the neutral block's is -3.1e-2 at 0.01 s and +2.4e-2 at 0.005 s.  Required: at
    dt = 0.005 s below 2.5e-3 (1.4 x the measured), the ratio of the imbalances at 0.01 and
    0.005 s in [1.6, 2.4] (first order: 2), and, for the neutral block, without the share term
    an imbalance above 1e-2 at 0.005 s, which shows the check sees the term.  About 7 s each."""
    impulse, outside, coarse = _moving_block_momentum_imbalance(0.01, rho_solid)
    _, _, fine = _moving_block_momentum_imbalance(0.005, rho_solid)
    assert impulse < 0 and outside > 0                       # the water is pushed along +x
    assert abs(fine) < 2.5e-3, (coarse, fine)
    assert 1.6 <= coarse / fine <= 2.4, (coarse, fine)
    if rho_solid == 998.2:
        _, _, without = _moving_block_momentum_imbalance(0.005, rho_solid, cover_term=False)
        assert abs(without) > 1e-2, without


def test_water_pushed_by_a_body_does_not_see_its_density():
    """The block of the test above moved at the same prescribed speed at 998.2 and at 2650
    kg/m^3: the water's equations do not contain the body's density, only its motion, so the
    water outside must gain the same momentum.  What is left is the solid share's inertia in
    the projection's 1 / rho weighting on partly solid faces, first order in dt like the
    forcing split.  Measured difference of the outside momenta (gravel / neutral - 1): +0.92 %
    at dt = 0.01 s, +0.52 % at 0.005 s; advecting the solid's excess with the water smears its
    mass onto the faces ahead of it, about +9 %.  Required: below 1 % at
    0.005 s (2 x the measured), and smaller than at 0.01 s."""
    differences = []
    for dt_s in (0.01, 0.005):
        _, neutral, _ = _moving_block_momentum_imbalance(dt_s, 998.2)
        _, gravel, _ = _moving_block_momentum_imbalance(dt_s, 2650.0)
        differences.append(gravel / neutral - 1.0)
    assert abs(differences[1]) < 0.01 and abs(differences[1]) < abs(differences[0]), differences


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
    """The momentum-exchange force on a fixed sphere, Re = 10, 4 cells per diameter, in the
    domain where neither box nor inlet changes the answer by more than 1 % (8 D square box,
    inlet 8 D upstream, 5.5 D to the outflow; docs/validation.md: a 12 D box changes Cd by
    -0.3 %, inlet 10 D against 7.5 D by 0), after 4 D/U: Cd against Schiller-Naumann 4.15.
    Measured 0.936 x.  Tolerance 10 %: at 4 cells per diameter the diffuse surface puts the
    effective diameter uncertain by about h/4 (drag ~ D^1.3 at this Re: +-8 %).  This is the
    coarse rung of a series that does not converge to the correlation: 0.936, 0.991, 1.019 at
    4, 6, 8 cells/D (docs/validation.md), so the guard pins the coarse grid's value, not the
    method's converged drag.  About 6 s."""
    params = apply_overrides(drag_case.Params(), ["flow.reynolds=10", "geometry.cells_per_diameter=4",
                                                  "geometry.width_diameters=8", "geometry.length_diameters=13.5",
                                                  "geometry.upstream_diameters=8", "run.end_time_s=4"])
    fluid, xgrid, alpha_s, u_solid, alpha_forced, shares, centre = drag_case.build(params)
    end_time_s = 4 * params.geometry.diameter_m / params.flow.velocity_m_s
    while fluid.time_s < end_time_s - 1e-12:
        fluid.step(None, alpha_s, u_solid, 1000.0, alpha_forced=alpha_forced)
    force, _ = exchange.body_forces_and_torques(fluid.solid_force_density, shares, xgrid.cell_volume_m3, centre)
    q = 0.5 * 1000.0 * 0.01 ** 2 * math.pi * 0.01 ** 2 / 4
    cd = force[0, 0] / q
    assert cd == pytest.approx(drag_case.schiller_naumann_cd(10.0), rel=0.10)
    assert abs(force[0, 1]) < 1e-6 * force[0, 0] and abs(force[0, 2]) < 1e-6 * force[0, 0]   # symmetry
