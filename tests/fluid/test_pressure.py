"""Tests of the variable-density pressure solver (fluid/pressure.py).

Ladder: kernels against their numpy twins; the discrete operator converging at second
order to a manufactured solution with variable beta and every boundary kind; exact
discrete hydrostatics across a water/air surface; MG-PCG reaching rel_tol in a bounded,
grid-independent iteration count at density ratios 833 and 2650 : 1000 : 1.2; grids that
are not powers of two; the singular (all wall / periodic) case; the failure mode.
"""

import numba
import numpy as np
import pytest

from fluid import _pressure_kernels as kernels
from fluid import pressure
from fluid.pressure import PressureNotConverged, PressureSolveInfo, PressureSolver
from fluid.constants import GRAVITY_M_S2

RHO_SOLID = 2650.0
RHO_WATER = 1000.0
RHO_AIR = 1.2

ALL_WALL = dict.fromkeys(("x-", "x+", "y-", "y+", "z-", "z+"), "wall")
TANK = {**ALL_WALL, "z+": "open"}  # closed tank open to the atmosphere at the top


def cell_centres(shape, spacing):
    return np.meshgrid(*[(np.arange(n) + 0.5) * h for n, h in zip(shape, spacing)], indexing="ij")


def face_beta_from_cells(rho_cell, boundary):
    """beta = 1/rho on faces, rho arithmetic-averaged from the two cells (boundary faces take
    the adjacent cell; on a periodic axis face 0 = face n averages the two seam cells): the
    usual sharp one-fluid choice."""
    betas = []
    for axis, side in enumerate("xyz"):
        r = np.moveaxis(rho_cell, axis, 0)
        face = np.empty((r.shape[0] + 1,) + r.shape[1:])
        face[1:-1] = 0.5 * (r[1:] + r[:-1])
        if boundary[side + "-"] == "periodic":
            face[0] = face[-1] = 0.5 * (r[0] + r[-1])
        else:
            face[0] = r[0]
            face[-1] = r[-1]
        betas.append(1.0 / np.moveaxis(face, 0, axis))
    return betas


def stencil_residual(p, rhs, betas, spacing, boundary):
    """||rhs - A p|| / ||rhs|| evaluated independently of the solver: plain numpy stencil
    with explicit boundary treatment (wall: no flux; open: p = 0 on the face; periodic: wrap)."""
    a_p = np.zeros_like(p)
    for axis, side in enumerate("xyz"):
        h = spacing[axis]
        beta = np.moveaxis(betas[axis], axis, 0)
        q = np.moveaxis(p, axis, 0)
        n = q.shape[0]
        flux = np.zeros((n + 1,) + q.shape[1:])  # beta dp/dn on each face, +axis direction
        flux[1:n] = beta[1:n] * (q[1:] - q[:-1]) / h
        if boundary[side + "-"] == "periodic":
            flux[0] = beta[0] * (q[0] - q[-1]) / h
            flux[n] = flux[0]
        else:
            if boundary[side + "-"] == "open":
                flux[0] = beta[0] * (q[0] - 0.0) / (0.5 * h)
            if boundary[side + "+"] == "open":
                flux[n] = beta[n] * (0.0 - q[-1]) / (0.5 * h)
        a_p += np.moveaxis((flux[1:] - flux[:-1]) / h, 0, axis)
    return np.linalg.norm(rhs - a_p) / np.linalg.norm(rhs)


# ---- kernels against their numpy twins ---------------------------------------------------


@pytest.fixture
def small_block():
    """A seeded 5 x 4 x 6 block with ghosts and positive face weights."""
    rng = np.random.default_rng(20261212)
    shape = (5, 4, 6)
    p_pad = rng.standard_normal(tuple(n + 2 for n in shape))
    f = rng.standard_normal(shape)
    wx = rng.uniform(0.1, 3.0, (6, 4, 6))
    wy = rng.uniform(0.1, 3.0, (5, 5, 6))
    wz = rng.uniform(0.1, 3.0, (5, 4, 7))
    return p_pad, f, wx, wy, wz


BUILDS = pytest.mark.parametrize("compiled", [kernels.SERIAL, kernels.PARALLEL], ids=["serial", "parallel"])


def _operator(compiled, p_pad, f, wx, wy, wz):
    """K p by the kernel (plane-layout weights), as (interior, <p, K p>, padded result)."""
    _, *weight_planes, _ = kernels.plane_layout(f, wx, wy, wz)
    kd_pad = np.zeros(p_pad.shape)
    kd_pad[1:-1, 1:-1, :] = np.nan  # what the kernel writes: rows 1..ny of each x-plane, ghost columns included
    dot = compiled.neg_laplacian_dot(p_pad, *weight_planes, kd_pad)
    return kd_pad[1:-1, 1:-1, 1:-1], dot, kd_pad


@BUILDS
def test_operator_kernel_matches_numpy_twin(small_block, compiled):
    p_pad, f, wx, wy, wz = small_block
    out, dot, kd_pad = _operator(compiled, p_pad, f, wx, wy, wz)
    expected = kernels.neg_laplacian_numpy(p_pad, wx, wy, wz)
    # The same terms in the same order: bit for bit.  The dot product is summed in another
    # order (vectorised): round-off, 1e-13 relative.
    assert np.array_equal(out, expected)
    assert dot == pytest.approx(np.vdot(p_pad[1:-1, 1:-1, 1:-1], expected), rel=1e-13)
    ghosts = kd_pad.copy()
    ghosts[1:-1, 1:-1, 1:-1] = 0.0
    assert not ghosts.any(), "K d must stay 0 on the ghosts (the CG's vectors are summed over them)"


def test_kernels_pinned_on_the_seeded_block(small_block):
    """Regression pins (values of this commit) that catch a change to kernel and twin alike:
    <p, K p> and sum(K p) on the seeded block, and the sum of p after one red-black sweep."""
    p_pad, f, wx, wy, wz = small_block
    out, dot, _ = _operator(kernels.SERIAL, p_pad, f, wx, wy, wz)
    assert dot == pytest.approx(1110.8105756745376, rel=1e-12)
    assert out.sum() == pytest.approx(9.543089958548492, rel=1e-12)
    planes = kernels.plane_layout(f, wx, wy, wz)
    kernels.SERIAL.smooth_colour(p_pad, *planes, 0)
    kernels.SERIAL.smooth_colour(p_pad, *planes, 1)
    assert p_pad[1:-1, 1:-1, 1:-1].sum() == pytest.approx(10.417818842802765, rel=1e-12)


@BUILDS
def test_residual_kernel_is_f_minus_operator(small_block, compiled):
    p_pad, f, wx, wy, wz = small_block
    out = np.empty_like(f)
    compiled.residual(p_pad, f, wx, wy, wz, out)
    np.testing.assert_allclose(out, f - kernels.neg_laplacian_numpy(p_pad, wx, wy, wz), rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("colour", [0, 1])
@BUILDS
def test_smoother_kernel_matches_numpy_twin(small_block, compiled, colour):
    p_pad, f, wx, wy, wz = small_block
    expected = p_pad.copy()
    kernels.smooth_colour_numpy(expected, f, wx, wy, wz, colour)
    got = p_pad.copy()
    compiled.smooth_colour(got, *kernels.plane_layout(f, wx, wy, wz), colour)
    # The kernel adds the terms in the numpy twin's order and divides by the same sum: bit for bit.
    assert np.array_equal(got, expected)
    # Cells of the other colour and the ghosts are untouched.
    changed = got != p_pad
    assert changed.sum() > 0
    idx = np.argwhere(changed) - 1
    assert np.all((idx.sum(axis=1) % 2) == colour)


def test_smoother_pass_solves_its_rows(small_block):
    """After a pass, the updated rows of K p = f hold exactly (Gauss-Seidel definition)."""
    p_pad, f, wx, wy, wz = small_block
    kernels.SERIAL.smooth_colour(p_pad, *kernels.plane_layout(f, wx, wy, wz), 0)
    residual = f - kernels.neg_laplacian_numpy(p_pad, wx, wy, wz)
    i, j, k = np.meshgrid(*[np.arange(n) for n in f.shape], indexing="ij")
    red = (i + j + k) % 2 == 0
    assert np.max(np.abs(residual[red])) < 1e-12
    assert np.max(np.abs(residual[~red])) > 1e-3


def pair_blocks(n, coarsened):
    """Fine-to-coarse map: pairs, the last block a triple when n is odd; identity if not
    coarsened (written out here independently of the solver's helper)."""
    if not coarsened:
        return np.arange(n)
    block = np.arange(n) // 2
    if n % 2:
        block[-1] = block[-2]
    return block


@pytest.mark.parametrize(
    "shape, coarsened",
    [((4, 6, 8), (True, True, True)), ((5, 6, 7), (True, False, True)), ((4, 7, 5), (False, True, False))],
)
@BUILDS
def test_transfer_kernels_match_numpy_twins(compiled, shape, coarsened):
    rng = np.random.default_rng(7)
    nx, ny, nz = shape
    p_pad = rng.standard_normal((nx + 2, ny + 2, nz + 2))
    f = rng.standard_normal(shape)
    wx = rng.uniform(0.1, 3.0, (nx + 1, ny, nz))
    wy = rng.uniform(0.1, 3.0, (nx, ny + 1, nz))
    wz = rng.uniform(0.1, 3.0, (nx, ny, nz + 1))
    blocks = tuple(pair_blocks(n, c) for n, c in zip(shape, coarsened))
    coarse_shape = tuple(int(b[-1]) + 1 for b in blocks)
    start_x = np.append(np.flatnonzero(np.diff(blocks[0], prepend=-1)), nx)
    coarse = np.empty(coarse_shape)
    f_plane, *weight_planes, _ = kernels.plane_layout(f, wx, wy, wz)
    compiled.residual_restrict(p_pad, f_plane, *weight_planes, coarse, start_x, blocks[1], blocks[2])
    residual = f - kernels.neg_laplacian_numpy(p_pad, wx, wy, wz)
    np.testing.assert_allclose(coarse, kernels.restrict_sum_numpy(residual, blocks), rtol=1e-12, atol=1e-12)
    # Independent check of the twin itself: a triple block sums three cells.
    assert kernels.restrict_sum_numpy(np.ones(shape), blocks).sum() == pytest.approx(np.prod(shape))
    coarse_pad = rng.standard_normal(tuple(n + 2 for n in coarse_shape))
    fine_pad = rng.standard_normal((nx + 2, ny + 2, nz + 2))
    expected = fine_pad.copy()
    expected[1:-1, 1:-1, 1:-1] += kernels.prolong_numpy(coarse_pad[1:-1, 1:-1, 1:-1], blocks)
    compiled.prolong_add(coarse_pad, fine_pad, *blocks)
    np.testing.assert_allclose(fine_pad, expected, rtol=1e-14)
    # Restriction is the adjoint of prolongation: <R f, c> = <f, P c>.
    c = rng.standard_normal(coarse_shape)
    lhs = np.vdot(kernels.restrict_sum_numpy(f, blocks), c)
    rhs = np.vdot(f, kernels.prolong_numpy(c, blocks))
    assert lhs == pytest.approx(rhs, rel=1e-12)


@pytest.mark.parametrize("axis", [0, 1, 2])
@pytest.mark.parametrize("coarsened", [(True, True, True), (True, False, True), (False, True, False)])
@BUILDS
def test_coarse_face_beta_is_the_mean_of_its_fine_faces(compiled, axis, coarsened):
    """Coarse beta on the faces normal to `axis`: along the normal the faces at block boundaries
    are kept, across it the fine faces of each block are averaged (module doc of
    fluid/pressure.py).  Expected values by explicit loops over the blocks."""
    shape = (5, 6, 7)
    rng = np.random.default_rng(5)
    face_shape = tuple(n + (a == axis) for a, n in enumerate(shape))
    beta = rng.uniform(0.001, 1.0, face_shape)
    blocks = [pair_blocks(n, c) if c else None for n, c in zip(shape, coarsened)]
    per_axis = []  # for each axis, the list of fine index groups, one per coarse index
    for a, n in enumerate(face_shape):
        if blocks[a] is None:
            per_axis.append([[i] for i in range(n)])
        elif a == axis:  # faces at the start of each block, and the last face
            starts = np.flatnonzero(np.diff(blocks[a], prepend=-1)).tolist()
            per_axis.append([[i] for i in starts + [n - 1]])
        else:
            per_axis.append([np.flatnonzero(blocks[a] == b).tolist() for b in range(blocks[a][-1] + 1)])
    expected = np.empty(tuple(len(g) for g in per_axis))
    for index in np.ndindex(expected.shape):
        groups = [per_axis[a][index[a]] for a in range(3)]
        expected[index] = beta[np.ix_(*groups)].mean()
    got = pressure._coarsen_beta(beta, axis, blocks, compiled)
    np.testing.assert_allclose(got, expected, rtol=1e-14)


@BUILDS
def test_face_weight_kernel_is_beta_times_area_over_distance(compiled):
    rng = np.random.default_rng(9)
    beta = rng.uniform(0.001, 1.0, (6, 4, 5))
    fx, fy, fz = (rng.uniform(0.5, 2.0, n) for n in beta.shape)
    out = np.empty(beta.shape, dtype=np.float32)
    compiled.face_weights(beta, fx, fy, fz, out)
    expected = beta * fx[:, None, None] * fy[None, :, None] * fz[None, None, :]
    np.testing.assert_allclose(out, expected, rtol=2e-7)  # one rounding to float32 (6e-8) and three products


@BUILDS
def test_cg_vector_kernels_match_numpy(compiled):
    """The CG's kernels run over whole padded arrays, with r and K d zero on the ghosts."""
    rng = np.random.default_rng(11)
    padded = (7, 6, 8)
    inner = (slice(1, -1),) * 3
    x_pad, d_pad, z_pad = (rng.standard_normal(padded) for _ in range(3))
    r_pad, kd_pad = np.zeros(padded), np.zeros(padded)
    r_pad[inner], kd_pad[inner] = rng.standard_normal((5, 4, 6)), rng.standard_normal((5, 4, 6))
    x_expected = x_pad[inner] + 0.37 * d_pad[inner]
    r_expected = r_pad[inner] - 0.37 * kd_pad[inner]
    rr = compiled.cg_update(x_pad, r_pad, d_pad, kd_pad, 0.37)
    np.testing.assert_allclose(x_pad[inner], x_expected, rtol=1e-14)
    np.testing.assert_allclose(r_pad[inner], r_expected, rtol=1e-14)
    r_ghosts = r_pad.copy()
    r_ghosts[inner] = 0.0
    assert not r_ghosts.any(), "r must stay 0 on the ghosts (the dot products sum over them)"
    # Sums in another order (vectorised): round-off, 1e-13 relative.
    assert rr == pytest.approx(np.vdot(r_expected, r_expected), rel=1e-13)
    assert compiled.dot_interior(r_pad, z_pad) == pytest.approx(np.vdot(r_pad[inner], z_pad[inner]), rel=1e-13)
    d_expected = z_pad + 0.8 * d_pad
    compiled.cg_direction(z_pad, d_pad, 0.8)
    np.testing.assert_allclose(d_pad, d_expected, rtol=1e-14)


# ---- discretisation: manufactured solution, second order --------------------------------

# p = cos(2 pi x + 0.3) cos(pi y) sin(pi z / 2) on the unit cube satisfies: periodic in x,
# zero normal gradient at y = 0, 1 (wall), p = 0 at z = 0 (open), zero gradient at z = 1 (wall).
MIXED = {"x-": "periodic", "x+": "periodic", "y-": "wall", "y+": "wall", "z-": "open", "z+": "wall"}


def manufactured(x, y, z):
    """Exact p, beta and rhs = div(beta grad p), beta smooth, periodic in x, > 0."""
    two_pi = 2.0 * np.pi
    px = np.cos(two_pi * x + 0.3)
    py = np.cos(np.pi * y)
    pz = np.sin(0.5 * np.pi * z)
    p = px * py * pz
    dp = (
        -two_pi * np.sin(two_pi * x + 0.3) * py * pz,
        -np.pi * px * np.sin(np.pi * y) * pz,
        0.5 * np.pi * px * py * np.cos(0.5 * np.pi * z),
    )
    laplacian_p = -(two_pi**2 + np.pi**2 + 0.25 * np.pi**2) * p
    beta = 1.5 + 0.5 * np.sin(two_pi * x) * np.cos(np.pi * y) + 0.3 * z
    dbeta = (
        np.pi * np.cos(two_pi * x) * np.cos(np.pi * y),
        -0.5 * np.pi * np.sin(two_pi * x) * np.sin(np.pi * y),
        0.3 * np.ones_like(x),
    )
    rhs = beta * laplacian_p + sum(db * d for db, d in zip(dbeta, dp))
    return p, beta, rhs


def manufactured_beta_faces(shape, spacing):
    betas = []
    for axis in range(3):
        coords = []
        for a, (n, h) in enumerate(zip(shape, spacing)):
            coords.append(np.arange(n + 1) * h if a == axis else (np.arange(n) + 0.5) * h)
        xf, yf, zf = np.meshgrid(*coords, indexing="ij")
        betas.append(manufactured(xf, yf, zf)[1])
    return betas


def manufactured_error(n):
    shape = (n, n, n)
    spacing = (1.0 / n,) * 3
    p_exact, _, rhs = manufactured(*cell_centres(shape, spacing))
    solver = PressureSolver(shape, spacing, MIXED, rel_tol=1e-11)
    p, info = solver.solve(rhs, *manufactured_beta_faces(shape, spacing))
    return np.max(np.abs(p - p_exact)), info


def test_manufactured_solution_converges_at_second_order():
    errors = [manufactured_error(n)[0] for n in (8, 16, 32, 64)]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    # The stencil is second-order accurate (the open boundary's ghost p_g = -p_c is second
    # order globally although first order locally); 1.9 leaves room for the pre-asymptotic
    # 8-cell grid. Measured max errors 4.26e-2, 1.06e-2, 2.66e-3, 6.63e-4 at n = 8 .. 64.
    assert np.all(orders > 1.9), (errors, orders)


# ---- physics: hydrostatics across a sharp free surface ----------------------------------


def test_hydrostatic_pressure_of_water_under_air_is_exact():
    """A projection of u* = g dt in a closed tank open at the top must return the discrete
    hydrostatic pressure: beta_f (p_k+1 - p_k)/dz = g_z on every inner z-face and
    beta_top (0 - p_top)/(dz/2) = g_z at the open top, so that u = 0 everywhere.
    rhs = div(g) is nonzero only in the bottom cells (the wall face carries no g)."""
    shape = (12, 10, 40)
    dz = 0.025
    spacing = (0.03, 0.03, dz)
    g_z = -GRAVITY_M_S2
    z = cell_centres(shape, spacing)[2]
    surface_m = 0.6137  # inside a cell: a sharp, unaligned interface
    rho = np.where(z < surface_m, RHO_WATER, RHO_AIR)
    betas = face_beta_from_cells(rho, TANK)
    rhs = np.zeros(shape)
    rhs[:, :, 0] = g_z / dz
    p, info = PressureSolver(shape, spacing, TANK, rel_tol=1e-12).solve(rhs, *betas)

    rho_face_z = 1.0 / betas[2][0, 0, :]
    expected = np.empty(shape[2])
    expected[-1] = -g_z * rho_face_z[-1] * 0.5 * dz
    for k in range(shape[2] - 2, -1, -1):
        expected[k] = expected[k + 1] - g_z * rho_face_z[k + 1] * dz
    # rel_tol 1e-12 on the residual; the condition number (~ (n/pi)^2 times 833) amplifies it
    # to ~1e-8 in p at most.
    np.testing.assert_allclose(p, np.broadcast_to(expected, shape), rtol=1e-8)
    # The solver's column against the continuous hydrostatic pressure, p(z) = rho_w g (s - z)
    # + rho_a g (H - s) under a sharp surface at s, with nothing from the recursion above.  The
    # cells hold water or air whole (by their centres), and the mixed face between the last
    # water cell and the first air cell carries the mean density over the dz between their
    # centres: the column is that of a surface on that face, s_h = 0.625 m here, to the solve's
    # 1e-8.  Against the true surface the difference is (rho_w - rho_a) g (s_h - s) (110.7 Pa of
    # the bottom's 5.9 kPa), at most (rho_w - rho_a) g dz / 2.
    def continuous(surface):
        top_m = shape[2] * dz
        return np.where(z < surface, RHO_WATER * GRAVITY_M_S2 * (surface - z) + RHO_AIR * GRAVITY_M_S2 * (top_m - surface),
                        RHO_AIR * GRAVITY_M_S2 * (top_m - z))
    surface_on_face_m = (np.count_nonzero(z[0, 0, :] < surface_m)) * dz
    np.testing.assert_allclose(p, continuous(surface_on_face_m), rtol=1e-8)
    offset = np.max(np.abs(p - continuous(surface_m)))
    assert offset == pytest.approx((RHO_WATER - RHO_AIR) * GRAVITY_M_S2 * (surface_on_face_m - surface_m), rel=1e-6)
    assert offset <= (RHO_WATER - RHO_AIR) * GRAVITY_M_S2 * dz / 2


@pytest.mark.parametrize("boundary", [TANK, MIXED, {**ALL_WALL, "x+": "open", "y-": "periodic", "y+": "periodic"}])
def test_face_gradient_projects_to_zero_divergence(boundary):
    """u = u* - beta grad_f p with the solver's face gradient leaves div u = 0 to the solve
    tolerance, and wall-face u* unchanged: the identity the projection step relies on."""
    shape = (12, 10, 14)
    spacing = (0.1, 0.12, 0.08)
    rng = np.random.default_rng(5)
    betas = face_beta_from_cells(three_phase_rho(shape, spacing), boundary)
    u_star = [rng.standard_normal(b.shape) for b in betas]
    for axis, side in enumerate("xyz"):
        view = np.moveaxis(u_star[axis], axis, 0)
        if boundary[side + "-"] == "periodic":
            view[-1] = view[0]
        for end, kind in ((0, boundary[side + "-"]), (-1, boundary[side + "+"])):
            if kind == "wall":
                view[end] = 0.0

    def divergence(faces):
        return sum(np.diff(u, axis=a) / spacing[a] for a, u in enumerate(faces))

    solver = PressureSolver(shape, spacing, boundary, rel_tol=1e-12)
    p, _ = solver.solve(divergence(u_star), *betas)
    gradient = solver.face_gradient(p)
    u = [us - b * g for us, b, g in zip(u_star, betas, gradient)]
    # rel_tol 1e-12 on the residual = div u / ||div u*||.
    assert np.linalg.norm(divergence(u)) < 1e-11 * np.linalg.norm(divergence(u_star))
    for axis, side in enumerate("xyz"):
        for end, kind in ((0, boundary[side + "-"]), (-1, boundary[side + "+"])):
            if kind == "wall":
                assert not np.any(np.moveaxis(gradient[axis], axis, 0)[end])


# ---- MG-PCG: robustness and grid independence -------------------------------------------


def free_surface_rho(shape, spacing):
    x, y, z = cell_centres(shape, spacing)
    length = np.array(shape) * np.array(spacing)
    surface = length[2] * (0.55 + 0.08 * np.sin(2 * np.pi * x / length[0]) * np.cos(np.pi * y / length[1]))
    return np.where(z < surface, RHO_WATER, RHO_AIR)


def three_phase_rho(shape, spacing):
    """Water under air with a gravel-density blob in the water, sharp interfaces."""
    rho = free_surface_rho(shape, spacing)
    x, y, z = cell_centres(shape, spacing)
    length = np.array(shape) * np.array(spacing)
    r2 = ((x / length[0] - 0.45) ** 2 + (y / length[1] - 0.5) ** 2 + (z / length[2] - 0.3) ** 2)
    rho[r2 < 0.18**2] = RHO_SOLID
    return rho


def seeded_rhs(shape, seed=3):
    """A divergence with all scales (white noise): the hardest right-hand side for the
    iteration count."""
    return np.random.default_rng(seed).standard_normal(shape)


def solve_case(shape, rho_builder, boundary, rel_tol=1e-8):
    spacing = (1.0 / shape[0],) * 3
    betas = face_beta_from_cells(rho_builder(shape, spacing), boundary)
    rhs = seeded_rhs(shape)
    solver = PressureSolver(shape, spacing, boundary, rel_tol=rel_tol)
    p, info = solver.solve(rhs, *betas)
    return p, info, rhs, betas, spacing


@pytest.mark.parametrize("rho_builder", [free_surface_rho, three_phase_rho], ids=["water-air", "three-phase"])
def test_sharp_density_jumps_converge_in_bounded_grid_independent_iterations(rho_builder):
    counts = {}
    for n in (16, 32, 64):
        p, info, rhs, betas, spacing = solve_case((n, n, n), rho_builder, TANK)
        assert info.relative_residual <= 1e-8
        # The reported residual is the true one (checked by an independent stencil).
        assert stencil_residual(p, rhs, betas, spacing, TANK) < 2e-8
        counts[n] = info.iterations
    # Measured: 7, 8, 8 for both fields (and 8 at 128^3, see the slow test). 16^3 has a
    # single coarse level (8^3, solved exactly), so grid independence is judged from 32^3 on:
    # a doubling of n may add at most one iteration, and no grid needs more than 10.
    assert max(counts.values()) <= 10, counts
    assert counts[64] - counts[32] <= 1, counts


@pytest.mark.slow
@pytest.mark.parametrize("rho_builder", [free_surface_rho, three_phase_rho], ids=["water-air", "three-phase"])
def test_iteration_count_at_128_cubed(rho_builder):
    """Measured: 8 iterations at 64^3 and at 128^3 for both fields (~1.3 s CPU serial)."""
    _, info64, *_ = solve_case((64, 64, 64), rho_builder, TANK)
    _, info128, *_ = solve_case((128, 128, 128), rho_builder, TANK)
    assert info128.relative_residual <= 1e-8
    assert info128.iterations - info64.iterations <= 1, (info64, info128)


CHANNEL = {"x-": "periodic", "x+": "periodic", "y-": "wall", "y+": "wall", "z-": "wall", "z+": "open"}


@pytest.mark.parametrize(
    "shape, boundary, levels, max_iterations",
    [
        # Measured 7 and 11 iterations. Odd axes end in a block of three cells, a coarser
        # approximation than pairs, hence the larger bound for the all-odd grid.
        ((96, 40, 24), CHANNEL, [(96, 40, 24), (48, 20, 12), (24, 10, 6), (12, 5, 3)], 10),
        ((97, 41, 23), TANK, [(97, 41, 23), (48, 20, 11), (24, 10, 5), (12, 5, 2)], 14),
    ],
)
def test_grid_that_is_not_a_power_of_two(shape, boundary, levels, max_iterations):
    spacing = (0.01, 0.01, 0.01)
    solver = PressureSolver(shape, spacing, boundary)
    assert solver.level_shapes == levels
    betas = face_beta_from_cells(three_phase_rho(shape, spacing), boundary)
    rhs = seeded_rhs(shape)
    p, info = solver.solve(rhs, *betas)
    assert stencil_residual(p, rhs, betas, spacing, boundary) < 2e-8
    assert info.iterations <= max_iterations, info


def test_anisotropic_spacing_semi_coarsens_and_converges():
    """dz = dx/4 (a bed-normal refinement): z is coarsened first until cells are near-cubic."""
    shape = (16, 16, 64)
    spacing = (0.04, 0.04, 0.01)
    solver = PressureSolver(shape, spacing, TANK)
    assert solver.level_shapes[:3] == [(16, 16, 64), (16, 16, 32), (16, 16, 16)]
    betas = face_beta_from_cells(free_surface_rho(shape, spacing), TANK)
    rhs = seeded_rhs(shape)
    p, info = solver.solve(rhs, *betas)
    assert stencil_residual(p, rhs, betas, spacing, TANK) < 2e-8
    assert info.iterations <= 12, info  # measured 9


def test_odd_periodic_axis_keeps_the_preconditioner_symmetric():
    """An odd periodic length puts two same-coloured cells across the seam; CG must still
    converge (it would stall or diverge with a non-symmetric preconditioner)."""
    shape = (15, 16, 16)
    spacing = (1 / 16,) * 3
    boundary = {"x-": "periodic", "x+": "periodic", "y-": "wall", "y+": "wall", "z-": "wall", "z+": "open"}
    betas = face_beta_from_cells(three_phase_rho(shape, spacing), boundary)
    rhs = seeded_rhs(shape)
    p, info = PressureSolver(shape, spacing, boundary).solve(rhs, *betas)
    assert stencil_residual(p, rhs, betas, spacing, boundary) < 2e-8
    assert info.iterations <= 11, info  # measured 8


def test_threaded_solver_agrees_with_serial():
    """parallel=True changes only the order of the dot-product sums (per-thread partial
    sums), so p agrees to round-off amplified by ~10 iterations: 1e-10 relative."""
    shape = (32, 32, 32)
    spacing = (1 / 32,) * 3
    betas = face_beta_from_cells(three_phase_rho(shape, spacing), TANK)
    rhs = seeded_rhs(shape)
    p_serial, info_serial = PressureSolver(shape, spacing, TANK).solve(rhs, *betas)
    threads_before = numba.get_num_threads()
    numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
    try:
        p_threaded, info_threaded = PressureSolver(shape, spacing, TANK, parallel=True).solve(rhs, *betas)
    finally:
        numba.set_num_threads(threads_before)
    assert info_threaded.iterations == info_serial.iterations
    np.testing.assert_allclose(p_threaded, p_serial, rtol=0, atol=1e-10 * np.abs(p_serial).max())


# ---- boundary kinds and the singular problem --------------------------------------------


@pytest.mark.parametrize(
    "boundary",
    [
        ALL_WALL,
        dict.fromkeys(("x-", "x+", "y-", "y+", "z-", "z+"), "periodic"),
        {**ALL_WALL, "x-": "periodic", "x+": "periodic"},
    ],
    ids=["all-wall", "all-periodic", "periodic-x-walls"],
)
def test_singular_problem_projects_the_mean(boundary):
    shape = (16, 12, 20)
    spacing = (1 / 16,) * 3
    betas = face_beta_from_cells(three_phase_rho(shape, spacing), boundary)
    rhs = seeded_rhs(shape) + 5.0  # incompatible: the mean must be projected out
    p, info = PressureSolver(shape, spacing, boundary).solve(rhs, *betas)
    assert abs(p.mean()) < 1e-12 * np.abs(p).max()
    compatible = rhs - rhs.mean()
    assert stencil_residual(p, compatible, betas, spacing, boundary) < 2e-8
    assert info.iterations <= 10, info  # measured 7 for each boundary set


@pytest.mark.parametrize(
    "boundary",
    [MIXED, TANK, dict.fromkeys(("x-", "x+", "y-", "y+", "z-", "z+"), "periodic")],
    ids=["mixed", "tank", "all-periodic"],
)
def test_small_grid_is_solved_directly_in_one_iteration(boundary):
    """A grid of <= 1000 cells is its own coarsest level: the preconditioner is the exact
    inverse (sparse LU of the assembled matrix), so CG must converge in one iteration. This
    checks the assembled matrix against the kernels' operator, boundaries included."""
    shape = (9, 8, 7)
    spacing = (0.1, 0.1, 0.1)
    betas = face_beta_from_cells(three_phase_rho(shape, spacing), boundary)
    rhs = seeded_rhs(shape)
    solver = PressureSolver(shape, spacing, boundary, rel_tol=1e-10)
    assert solver.level_shapes == [shape]
    p, info = solver.solve(rhs, *betas)
    assert info.iterations == 1, info
    compatible = rhs - rhs.mean() if boundary["z-"] == "periodic" else rhs
    assert stencil_residual(p, compatible, betas, spacing, boundary) < 1e-10


def test_all_open_box_and_zero_rhs():
    shape = (8, 8, 8)
    spacing = (0.1,) * 3
    open_box = dict.fromkeys(("x-", "x+", "y-", "y+", "z-", "z+"), "open")
    betas = face_beta_from_cells(three_phase_rho(shape, spacing), open_box)
    solver = PressureSolver(shape, spacing, open_box)
    p, info = solver.solve(np.zeros(shape), *betas)
    assert info == PressureSolveInfo(iterations=0, relative_residual=0.0)
    assert not p.any()
    rhs = seeded_rhs(shape)
    p, info = solver.solve(rhs, *betas)
    assert stencil_residual(p, rhs, betas, spacing, open_box) < 2e-8


def test_wall_face_entries_are_ignored():
    shape = (8, 8, 8)
    spacing = (0.1,) * 3
    betas = face_beta_from_cells(free_surface_rho(shape, spacing), TANK)
    rhs = seeded_rhs(shape)
    solver = PressureSolver(shape, spacing, TANK, rel_tol=1e-10)
    p_ref, _ = solver.solve(rhs, *betas)
    for axis in range(3):
        view = np.moveaxis(betas[axis], axis, 0)
        view[0] = np.nan
        if axis < 2:
            view[-1] = -3.0
    p, _ = solver.solve(rhs, *betas)
    np.testing.assert_array_equal(p, p_ref)


def test_initial_guess_at_the_solution_needs_no_iteration():
    shape = (16, 16, 16)
    p, info, rhs, betas, spacing = solve_case(shape, three_phase_rho, TANK, rel_tol=1e-10)
    solver = PressureSolver(shape, spacing, TANK, rel_tol=1e-8)
    p_again, info_again = solver.solve(rhs, *betas, p_initial=p)
    assert info_again.iterations == 0
    assert info_again.relative_residual <= 1e-8
    np.testing.assert_array_equal(p_again, p)


# ---- failure modes ----------------------------------------------------------------------


def test_not_converging_raises_with_the_numbers():
    shape = (16, 16, 16)
    spacing = (1 / 16,) * 3
    betas = face_beta_from_cells(three_phase_rho(shape, spacing), TANK)
    solver = PressureSolver(shape, spacing, TANK, rel_tol=1e-14, max_iterations=2)
    with pytest.raises(PressureNotConverged) as caught:
        solver.solve(seeded_rhs(shape), *betas)
    error = caught.value
    assert error.iterations == 2
    assert error.rel_tol == 1e-14
    assert error.relative_residual > 1e-14
    message = str(error)
    assert "after 2 iterations" in message
    assert f"{error.relative_residual:.3e}" in message
    assert "1.000e-14" in message


@pytest.mark.parametrize(
    "kwargs, word",
    [
        (dict(shape=(8, 8), spacing_m=(1, 1, 1), boundary=TANK), "shape"),
        (dict(shape=(8, 8, 8), spacing_m=(1, 0, 1), boundary=TANK), "spacing_m"),
        (dict(shape=(8, 8, 8), spacing_m=(1, 1, 1), boundary={**TANK, "x-": "slip"}), "boundary['x-']"),
        (dict(shape=(8, 8, 8), spacing_m=(1, 1, 1), boundary={**TANK, "x-": "periodic"}), "boundary['x-']"),
        (dict(shape=(8, 8, 8), spacing_m=(1, 1, 1), boundary={"x-": "wall"}), "boundary"),
        (dict(shape=(8, 8, 8), spacing_m=(1, 1, 1), boundary=TANK, rel_tol=0.0), "rel_tol"),
        (dict(shape=(8, 8, 8), spacing_m=(1, 1, 1), boundary=TANK, max_iterations=0), "max_iterations"),
        (dict(shape=(8, 8, 8), spacing_m=(1, 1, 1), boundary=TANK, smoothing_sweeps=0), "smoothing_sweeps"),
        (dict(shape=(8, 8, 8), spacing_m=(1, 1, 1), boundary=TANK, coarse_smoothing_sweeps=1.5), "coarse_smoothing"),
    ],
)
def test_bad_construction_names_the_parameter(kwargs, word):
    with pytest.raises(ValueError, match=word.replace("[", r"\[").replace("]", r"\]")):
        PressureSolver(**kwargs)


def test_bad_solve_input_names_the_parameter():
    shape = (8, 8, 8)
    spacing = (0.1,) * 3
    boundary = {**TANK, "x-": "periodic", "x+": "periodic"}
    betas = face_beta_from_cells(free_surface_rho(shape, spacing), boundary)
    solver = PressureSolver(shape, spacing, boundary)
    rhs = seeded_rhs(shape)
    with pytest.raises(ValueError, match="rhs"):
        solver.solve(rhs[:-1], *betas)
    with pytest.raises(ValueError, match="beta_y"):
        solver.solve(rhs, betas[0], betas[1][:, :-1], betas[2])
    bad = betas[2].copy()
    bad[3, 3, 3] = 0.0
    with pytest.raises(ValueError, match="beta_z"):
        solver.solve(rhs, betas[0], betas[1], bad)
    unequal = betas[0].copy()
    unequal[-1] *= 1.01
    with pytest.raises(ValueError, match="beta_x.*periodic"):
        solver.solve(rhs, unequal, betas[1], betas[2])
    with pytest.raises(ValueError, match="p_initial"):
        solver.solve(rhs, *betas, p_initial=np.full(shape, np.nan))
