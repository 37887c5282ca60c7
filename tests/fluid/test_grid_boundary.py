"""Grid and boundary-condition unit tests: bad input is refused with the parameter named, the
discharge inflow carries exactly its discharge (also through the open part of a face a solid bed
partly blocks, and then keeps the water balance of a run), and wall ghosts put the wall velocity
on the wall."""
from types import SimpleNamespace

import numpy as np
import pytest

from fluid.boundary import (DischargeInflow, FreeOutflow, FreeSlipWall, GhostFiller, NoSlipWall,
                            Periodic)
from fluid.constants import GRAVITY_M_S2
from fluid.grid import GHOST_LAYERS, MacGrid
from fluid.parallel import SlabDecomposition
from fluid.solver import FluidSolver

WALLS = {f: NoSlipWall() for f in ("x-", "x+", "y-", "y+", "z-", "z+")}


@pytest.mark.parametrize("kwargs, word", [
    (dict(origin_m=(0, 0), spacing_m=(1, 1, 1), shape=(2, 2, 2)), "origin_m"),
    (dict(origin_m=(0, 0, 0), spacing_m=(1, -1, 1), shape=(2, 2, 2)), "spacing_m"),
    (dict(origin_m=(0, 0, 0), spacing_m=(1, 1, 1), shape=(2, 0, 2)), "shape"),
    (dict(origin_m=(0, 0, 0), spacing_m=(1, 1, 1), shape=(2, 2.5, 2)), "shape"),
])
def test_bad_grid_names_the_parameter(kwargs, word):
    with pytest.raises(ValueError, match=word):
        MacGrid(**kwargs)


def test_bad_boundaries_name_the_face():
    grid = MacGrid((0, 0, 0), (1, 1, 1), (4, 4, 4))
    with pytest.raises(ValueError, match="missing"):
        GhostFiller(grid, {k: v for k, v in WALLS.items() if k != "z+"})
    with pytest.raises(ValueError, match="'x-'.*'x\\+'"):
        GhostFiller(grid, {**WALLS, "x-": Periodic()})
    with pytest.raises(ValueError, match="'y\\+'.*velocity_m_s"):
        GhostFiller(grid, {**WALLS, "y+": NoSlipWall(velocity_m_s=(1.0, 0.5, 0.0))})
    with pytest.raises(ValueError, match="discharge_m3_s"):
        DischargeInflow(discharge_m3_s=-1.0, depth_m=0.1)


def test_inflow_carries_exactly_the_discharge():
    """Water flux through the inflow face, sum(u * phi * area), equals Q to round-off, for a
    depth that ends inside a cell and a non-uniform profile."""
    grid = MacGrid((0, 0, 0), (0.1, 0.05, 0.04), (6, 5, 10))
    bc = DischargeInflow(discharge_m3_s=0.012, depth_m=0.17, profile=lambda s: s ** (1 / 7))
    filler = GhostFiller(grid, {**WALLS, "x-": bc, "x+": FreeOutflow()})
    velocity, phi = filler.inflow_profile("x-")
    assert velocity.shape == phi.shape == (5, 10)
    area = grid.spacing_m[1] * grid.spacing_m[2]
    assert np.sum(velocity * phi) * area == pytest.approx(0.012, rel=1e-12)
    np.testing.assert_allclose(phi[0, :5], [1, 1, 1, 1, 0.25])
    assert np.all(phi[:, 5:] == 0) and np.all(velocity[:, 5:] == 0)
    assert np.all(np.diff(velocity[0, :5]) > 0)  # the 1/7-power profile rises with height


def test_wall_ghosts_put_the_wall_velocity_on_the_wall():
    """Moving lid: the mean of ghost and first interior tangential velocity is the lid speed;
    free slip mirrors; the normal velocity on a wall face is zero."""
    grid = MacGrid((0, 0, 0), (1, 1, 1), (4, 3, 2))
    bcs = {**WALLS, "y+": NoSlipWall(velocity_m_s=(2.5, 0.0, 0.0)), "y-": FreeSlipWall()}
    filler = GhostFiller(grid, bcs)
    rng = np.random.default_rng(1)
    velocity = [rng.normal(size=grid.padded_shape) for _ in range(3)]
    filler.fill_velocity(velocity)
    g, (nx, ny, nz) = GHOST_LAYERS, grid.shape
    x_faces, z_cells = slice(g, g + nx + 1), slice(g, g + nz)  # corners are not checked
    u = velocity[0][x_faces, :, z_cells]
    np.testing.assert_allclose(0.5 * (u[:, g + ny - 1] + u[:, g + ny]), 2.5, rtol=1e-14)
    np.testing.assert_array_equal(u[:, g - 1], u[:, g])
    v = velocity[1][g:g + nx, :, z_cells]
    assert np.all(v[:, g] == 0) and np.all(v[:, g + ny] == 0)
    np.testing.assert_array_equal(v[:, g - 1], -v[:, g + 1])


def blocked_bed(face_shape, solid_rows, half_row):
    """blocked_fraction of a face over a bed: the lowest `solid_rows` rows along the second
    tangential axis (the vertical) fully solid, row `half_row` half solid, the rest open."""
    blocked = np.zeros(face_shape)
    blocked[:, :solid_rows] = 1.0
    blocked[:, half_row] = 0.5
    return blocked


def test_blocked_inflow_carries_exactly_the_discharge():
    """Bottom 3 rows of the x- face solid, row 3 half solid, water up to mid-row 7 with the
    1/7-power profile: sum(u * phi * area) over the face equals Q to round-off, u = 0 where the
    face is fully blocked, and elsewhere u is the open face's profile times (1 - blocked) with
    one common scale (the open part alone carries Q, so that scale exceeds 1)."""
    grid = MacGrid((0, 0, 0), (0.1, 0.05, 0.04), (6, 5, 10))
    profile = lambda s: s ** (1 / 7)
    blocked = blocked_bed((5, 10), 3, 3)
    bc = DischargeInflow(discharge_m3_s=0.012, depth_m=0.30, profile=profile, blocked_fraction=blocked)

    def inflow(condition):
        return GhostFiller(grid, {**WALLS, "x-": condition, "x+": FreeOutflow()}).inflow_profile("x-")

    velocity, phi = inflow(bc)
    area = grid.spacing_m[1] * grid.spacing_m[2]
    assert np.sum(velocity * phi) * area == pytest.approx(0.012, rel=1e-12)
    assert np.all(velocity[blocked == 1.0] == 0.0)
    open_bc = DischargeInflow(discharge_m3_s=0.012, depth_m=0.30, profile=profile)
    open_velocity, open_phi = inflow(open_bc)
    np.testing.assert_array_equal(phi, open_phi)
    carrying = (blocked < 1.0) & (open_velocity > 0)
    scale = velocity[carrying] / (open_velocity[carrying] * (1.0 - blocked[carrying]))
    np.testing.assert_allclose(scale, scale[0], rtol=1e-14)
    assert scale[0] > 1.0


def test_blocked_inflow_on_a_slab_is_its_part_of_the_whole_face():
    """A y- face runs along x: on the second of two slabs the inflow (with a blocked bed over the
    whole grid's face) is the whole grid's profile cut to the slab's x-range."""
    grid = MacGrid((0, 0, 0), (0.1, 0.05, 0.04), (8, 5, 10))
    bc = DischargeInflow(discharge_m3_s=0.02, depth_m=0.30, blocked_fraction=blocked_bed((8, 10), 3, 3))
    bcs = {**WALLS, "y-": bc, "y+": FreeOutflow()}
    whole_velocity, whole_phi = GhostFiller(grid, bcs).inflow_profile("y-")
    slab = SlabDecomposition(grid, comm=SimpleNamespace(rank=1, size=2))
    velocity, phi = GhostFiller(grid, bcs, slab).inflow_profile("y-")
    keep = slice(slab.x_start, slab.x_start + slab.nx_local)
    np.testing.assert_array_equal(velocity, whole_velocity[keep])
    np.testing.assert_array_equal(phi, whole_phi[keep])


@pytest.mark.parametrize("blocked, word", [
    (np.zeros((5, 9)), "'x-'.*blocked_fraction.*\\(5, 10\\).*\\(5, 9\\)"),
    (np.zeros(5), "blocked_fraction.*2D"),
    (np.full((5, 10), 1.5), "blocked_fraction.*\\[0, 1\\]"),
    (np.full((5, 10), -0.1), "blocked_fraction.*\\[0, 1\\]"),
    (np.full((5, 10), np.nan), "blocked_fraction.*\\[0, 1\\]"),
    (np.ones((5, 10)), "'x-'.*blocked_fraction blocks every wetted"),
], ids=["shape", "not-2d", "above-1", "below-0", "nan", "all-blocked"])
def test_bad_blocked_fraction_names_the_parameter(blocked, word):
    grid = MacGrid((0, 0, 0), (0.1, 0.05, 0.04), (6, 5, 10))
    with pytest.raises(ValueError, match=word):
        bc = DischargeInflow(discharge_m3_s=0.012, depth_m=0.30, blocked_fraction=blocked)
        GhostFiller(grid, {**WALLS, "x-": bc, "x+": FreeOutflow()})


def test_blocked_inflow_over_a_solid_step_keeps_the_water_balance():
    """Inflow at x- over a solid step (alpha_s = 1 in the 2 lowest cells for the first 4 x-cells,
    blocked_fraction the same 2 rows of the face), free outflow at x+, walls elsewhere, 20 steps:
    the change of water volume equals the net water that crossed the boundary
    (`water_inflow_total_m3`, in minus out) to round-off.  Measured 2e-16 of the volume (the
    free outflow drains more than the inflow brings in this transient).  Required: 1e-12."""
    h = 0.01
    grid = MacGrid((0, 0, 0), (h, h, h), (12, 3, 8))
    step_cells = 2
    blocked = np.zeros((3, 8))
    blocked[:, :step_cells] = 1.0
    bcs = {**WALLS, "x-": DischargeInflow(discharge_m3_s=0.2 * 0.03 * 3 * h, depth_m=0.05,
                                          blocked_fraction=blocked),
           "x+": FreeOutflow(), "z+": FreeSlipWall()}
    solver = FluidSolver(grid, bcs, (0.0, 0.0, -GRAVITY_M_S2))
    alpha_s = np.zeros(grid.shape)
    alpha_s[:4, :, :step_cells] = 1.0
    phi = np.zeros(grid.shape)
    phi[:, :, :5] = 1.0
    solver.set_phi(phi)
    volume = solver.water_volume_m3()
    solver.step(alpha_s=alpha_s, u_solid=np.zeros((3,) + grid.shape))
    for _ in range(19):
        solver.step()
    assert solver.water_inflow_total_m3 != 0.0
    imbalance = solver.water_volume_m3() - volume - solver.water_inflow_total_m3
    assert abs(imbalance) < 1e-12 * volume, imbalance
