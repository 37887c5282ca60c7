"""The static solid as axis-aligned cubes (coupling/exchange.py: cube_shares, StaticSolid.cubes)
against exact answers.

A cube's share of a cell is the product of three 1D overlaps, so every check but one is exact
to round-off: aligned cubes fill their cells with alpha = 1 and leave 0 elsewhere, the volume in
the grid is N (2a)^3 (cut analytically where a cube straddles the grid's edge), a cube's parts
average to its centre.  The one approximate reference is brute-force midpoint sampling, whose
own error sets the tolerance (see that test).
"""
import time

import numpy as np
import pytest

from coupling.exchange import CellShares, ExchangeGrid, StaticSolid, cube_shares, solid_fraction_and_velocity

H_M = 0.01
# an origin off zero, so that the cube faces of an aligned lattice fall on the cell faces only
# up to round-off (as for a real lattice)
GRID = ExchangeGrid((-0.03, 0.01, 0.2), (H_M, H_M, H_M), (10, 8, 6))


def cell_corner_m(grid, index):
    return np.asarray(grid.origin_m) + np.asarray(index) * np.asarray(grid.spacing_m)


def alpha(solid):
    return solid.volume_field_m3 / solid.grid.cell_volume_m3


def check_csr(shares, n_body):
    """The CellShares layout: entries grouped by body in body order, offsets that match."""
    assert isinstance(shares, CellShares) and shares.n_body == n_body
    assert shares.body_start[0] == 0 and shares.body_start[-1] == len(shares.cell_flat)
    assert np.all(np.diff(shares.body) >= 0)
    np.testing.assert_array_equal(np.diff(shares.body_start), np.bincount(shares.body, minlength=n_body))
    assert shares.cell_flat.dtype == shares.body.dtype == shares.body_start.dtype == np.int64
    assert shares.centroid_m.shape == (len(shares.cell_flat), 3)


def test_aligned_cubes_fill_their_cells_exactly():
    """Cubes of one cell centred on cell centres, and one of 2 x 2 x 2 cells centred on a cell
    corner: alpha_s is exactly 1 in their cells and exactly 0 elsewhere (no slivers of
    round-off in the neighbours: one share per covered cell)."""
    cells = np.array([[0, 0, 0], [3, 2, 1], [9, 7, 5], [4, 4, 4]])
    centres = cell_corner_m(GRID, cells + 0.5)
    solid = StaticSolid.cubes(GRID, centres, 0.5 * H_M)
    expected = np.zeros(GRID.shape)
    expected[tuple(cells.T)] = 1.0
    np.testing.assert_array_equal(alpha(solid), expected)
    assert len(solid.shares.cell_flat) == len(cells)
    check_csr(solid.shares, len(cells))

    big = StaticSolid.cubes(GRID, cell_corner_m(GRID, [[6, 3, 2]]), H_M)
    expected = np.zeros(GRID.shape)
    expected[5:7, 2:4, 1:3] = 1.0
    np.testing.assert_array_equal(alpha(big), expected)
    assert len(big.shares.cell_flat) == 8


def test_volume_in_the_grid_is_exact():
    """Random cubes inside the grid hold (2a)^3 each and N (2a)^3 together; one straddling the
    x- edge, one straddling the y+ and z+ edges (a corner) and one outside are cut analytically:
    only the part inside the grid is kept."""
    a = 0.83 * H_M
    rng = np.random.default_rng(3)
    low = cell_corner_m(GRID, [0, 0, 0]) + a
    high = cell_corner_m(GRID, GRID.shape) - a
    inside = rng.uniform(low, high, (40, 3))
    shares = cube_shares(GRID, inside, a)
    check_csr(shares, len(inside))
    np.testing.assert_allclose(shares.body_volume_m3(), (2 * a) ** 3, rtol=1e-12)
    assert shares.volume_m3.sum() == pytest.approx(len(inside) * (2 * a) ** 3, rel=1e-12)

    x_lo, _, _ = GRID.origin_m
    _, y_hi, z_hi = cell_corner_m(GRID, GRID.shape)
    mid = cell_corner_m(GRID, np.asarray(GRID.shape) / 2)
    straddling = np.array([[x_lo + 0.3 * H_M, mid[1], mid[2]],           # 0.3 h + a of 2a inside
                           [mid[0], y_hi - 0.45 * H_M, z_hi + 0.2 * H_M],  # a + 0.45 h, a - 0.2 h
                           [x_lo - 2 * a, mid[1], mid[2]]])               # outside
    expected = [(0.3 * H_M + a) * (2 * a) ** 2, (2 * a) * (a + 0.45 * H_M) * (a - 0.2 * H_M), 0.0]
    shares = cube_shares(GRID, straddling, a)
    check_csr(shares, 3)
    np.testing.assert_allclose(shares.body_volume_m3(), expected, rtol=1e-12, atol=0)
    assert shares.body_start[3] == shares.body_start[2]  # the outside cube has no share
    assert np.all(shares.centroid_m >= np.asarray(GRID.origin_m))
    assert np.all(shares.centroid_m <= cell_corner_m(GRID, GRID.shape))


def test_non_aligned_cube_matches_midpoint_sampling():
    """Per-cell volumes of a cube (a = 0.83 h, random centre) against brute force: n^3 midpoints
    per cell, n = 64, counted inside the cube.

    Tolerance, from the sampling's own error: along one axis, the midpoints (k + 1/2) h / n in a
    cell that one face of the cube cuts (2a > h, so at most one face per cell and axis) measure
    the overlap length to within half a sample spacing, h / (2n), and a covered axis exactly.
    The sampled volume is the product of the three sampled lengths (the cube is a product of
    intervals and the sample set a product of point rows), each at most h, so it lies within
    h^3 ((1 + 1/(2n))^3 - 1) = 2.4 % of a cell of the exact volume."""
    a, n = 0.83 * H_M, 64
    grid = ExchangeGrid((0.0, 0.0, 0.0), (H_M,) * 3, (4, 4, 4))
    centre = np.random.default_rng(11).uniform(1.7 * H_M, 2.3 * H_M, 3)
    solid = StaticSolid.cubes(grid, centre[None], a)
    offsets = (np.arange(n) + 0.5) / n * H_M
    sampled = np.zeros(grid.shape)
    for index in np.ndindex(grid.shape):
        points = [cell_corner_m(grid, index)[d] + offsets for d in range(3)]
        inside = [(p >= centre[d] - a) & (p < centre[d] + a) for d, p in enumerate(points)]
        grid_inside = inside[0][:, None, None] & inside[1][None, :, None] & inside[2][None, None, :]
        sampled[index] = np.count_nonzero(grid_inside) * grid.cell_volume_m3 / n ** 3
    tolerance = grid.cell_volume_m3 * ((1 + 1 / (2 * n)) ** 3 - 1)
    error = np.abs(solid.volume_field_m3 - sampled)
    print(f"cube vs {n}^3 midpoints per cell: worst error {error.max() / grid.cell_volume_m3:.2e} of a "
          f"cell (bound {tolerance / grid.cell_volume_m3:.2e})")
    assert np.count_nonzero(solid.volume_field_m3) >= 8  # the cube is cut along every axis
    assert error.max() <= tolerance


def test_centroid_of_a_cube_is_its_centre():
    """The volume-weighted mean of a cube's part centroids is the cube's centre (round-off), and
    every part's centroid lies in its cell and in the cube."""
    a = 1.37 * H_M
    centre = np.array([[0.013, 0.047, 0.231], [0.021, 0.052, 0.24]])
    shares = cube_shares(GRID, centre, a)
    np.testing.assert_allclose(shares.body_centroid_m(), centre, rtol=1e-14, atol=0)
    cell = np.stack(np.unravel_index(shares.cell_flat, GRID.shape), axis=1)
    assert np.all(shares.centroid_m >= cell_corner_m(GRID, cell))
    assert np.all(shares.centroid_m <= cell_corner_m(GRID, cell + 1))
    assert np.all(np.abs(shares.centroid_m - centre[shares.body]) <= a)


def test_remove_brings_the_cells_back():
    """A lattice of touching cubes, not aligned with the cells: removing cubes leaves the field of
    a lattice built without them (round-off), and removing every cube that covers a cell brings
    it back to zero; an isolated cube's removal leaves exactly zero; the static field enters
    alpha_s of the particle map unchanged."""
    a = 0.6 * H_M
    lattice = np.stack(np.meshgrid(*[np.arange(3)] * 3, indexing="ij"), -1).reshape(-1, 3)
    centres = cell_corner_m(GRID, [2.3, 1.9, 1.45]) + lattice * 2 * a
    lone = cell_corner_m(GRID, [8.4, 6.3, 4.6])
    solid = StaticSolid.cubes(GRID, np.vstack([centres, lone]), a)
    gone = [4, 13, 14, 27]
    solid.remove(gone[:2])
    solid.remove(np.array(gone[2:]))
    keep = np.setdiff1d(np.arange(len(centres)), gone)
    rebuilt = StaticSolid.cubes(GRID, centres[keep], a)
    np.testing.assert_allclose(solid.volume_field_m3, rebuilt.volume_field_m3, rtol=0,
                               atol=1e-12 * GRID.cell_volume_m3)
    assert not solid.active[gone].any() and solid.active[keep].all()
    lone_cells = solid.shares.cell_flat[solid.shares.body_start[27]:solid.shares.body_start[28]]
    assert np.all(solid.volume_field_m3.reshape(-1)[lone_cells] == 0.0)
    with pytest.raises(ValueError, match="already removed"):
        solid.remove(13)
    solid.remove(keep)
    assert np.all(solid.volume_field_m3 <= 1e-12 * GRID.cell_volume_m3)

    solid = StaticSolid.cubes(GRID, centres, a)
    alpha_s, u_solid, _ = solid_fraction_and_velocity(
        GRID, np.zeros((0, 3)), np.zeros((0, 4)), np.zeros((0, 3)), np.zeros((0, 3)),
        np.zeros(0, dtype=int), np.zeros((0, 3)), np.zeros(0), static=solid)
    np.testing.assert_array_equal(alpha_s, np.minimum(alpha(solid), 1.0))
    assert not u_solid.any()


def test_bad_cubes_name_the_parameter():
    with pytest.raises(ValueError, match="half_size_m"):
        StaticSolid.cubes(GRID, np.zeros((2, 3)), -0.01)
    with pytest.raises(ValueError, match="half_size_m"):
        StaticSolid.cubes(GRID, np.zeros((2, 3)), [0.01, 0.01])
    with pytest.raises(ValueError, match="centre_m"):
        StaticSolid.cubes(GRID, np.zeros((2, 2)), 0.01)
    empty = StaticSolid.cubes(GRID, np.zeros((0, 3)), 0.01)
    assert empty.shares.n_body == 0 and not empty.volume_field_m3.any()


def test_an_invert_of_cubes_is_fast_and_fills_its_volume():
    """11,025 cubes of a simple cubic lattice (a bed of 105 x 21 x 5, a = 0.75 h, offset from the
    cells) in well under a second; inside the grid they fill exactly their own volume, and the
    cells inside the bed are full."""
    a = 0.0075
    grid = ExchangeGrid((0.0, 0.0, 0.0), (H_M,) * 3, (160, 33, 12))
    lattice = np.stack(np.meshgrid(np.arange(105), np.arange(21), np.arange(5), indexing="ij"), -1)
    centres = 0.0123 + lattice.reshape(-1, 3) * 2 * a
    StaticSolid.cubes(grid, centres[:8], a)
    start = time.perf_counter()
    solid = StaticSolid.cubes(grid, centres, a)
    elapsed_s = time.perf_counter() - start
    print(f"{len(centres)} cubes: {elapsed_s:.3f} s, {len(solid.shares.cell_flat)} shares")
    assert elapsed_s < 1.0
    assert solid.volume_field_m3.sum() == pytest.approx(len(centres) * (2 * a) ** 3, rel=1e-12)
    bed_low, bed_high = 0.0123 - a, 0.0123 + (np.array([105, 21, 5]) - 0.5) * 2 * a
    inner = [slice(int(np.ceil(bed_low / H_M)), int(np.floor(bed_high[d] / H_M))) for d in range(3)]
    np.testing.assert_allclose(alpha(solid)[tuple(inner)], 1.0, rtol=1e-13)
