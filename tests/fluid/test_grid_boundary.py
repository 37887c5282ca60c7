"""Grid and boundary-condition unit tests: bad input is refused with the parameter named, the
discharge inflow carries exactly its discharge, and wall ghosts put the wall velocity on the wall."""
import numpy as np
import pytest

from fluid.boundary import (DischargeInflow, FreeOutflow, FreeSlipWall, GhostFiller, NoSlipWall,
                            Periodic)
from fluid.grid import GHOST_LAYERS, MacGrid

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
