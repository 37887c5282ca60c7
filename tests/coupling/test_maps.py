"""Particles-to-grid and grid-to-particles maps (coupling/exchange.py) against exact answers.

Volumes: sphere, spherical cap, two-sphere lens (union of clump members).  Velocity:
rigid rotation at fully covered cells.  Forces: uniform and linear force fields with
analytic resultants, conservation over several bodies and a static bed.  A numba-free
numpy twin of the share kernel pins the kernel's numbers.

Tolerances come from the measured worst case of the x-y midpoint rule: at the default
8 sample columns per member radius, the volume of a sphere at any D/h from 1 to 12 is
within 7.7e-3 over 50 random placements (rms 3e-3), and the error falls ~ x4 per doubling
of the sampling.  Printed tables (pytest -s) show the errors by resolution.
"""
import numba
import numpy as np
import pytest

from coupling.exchange import (ExchangeGrid, StaticSolid, body_forces_and_torques,
                               member_world_positions, rotation_matrices,
                               solid_fraction_and_velocity, sphere_union_shares)

H_M = 0.01
# the x-y midpoint rule's measured worst volume error at 8 samples per radius is 7.7e-3
VOLUME_RTOL = 1e-2


def cube_grid(n_cells, spacing_m=H_M):
    return ExchangeGrid((0.0, 0.0, 0.0), (spacing_m,) * 3, (n_cells,) * 3)


def sphere_volume_m3(radius_m):
    return 4.0 / 3.0 * np.pi * radius_m ** 3


def single_sphere(grid, centre_m, radius_m, velocity_m_s=(0, 0, 0), omega_rad_s=(0, 0, 0), **kw):
    return solid_fraction_and_velocity(grid, [centre_m], [[1, 0, 0, 0]], [velocity_m_s],
                                       [omega_rad_s], np.array([0]), [[0, 0, 0]], [radius_m], **kw)


def centred_positions(rng, n_cells, count):
    """Sphere centres near the middle of the grid, at random sub-cell offsets."""
    return np.full(3, 0.5 * n_cells * H_M) + rng.uniform(-0.5 * H_M, 0.5 * H_M, (count, 3))


# ---------------------------------------------------------------- volumes

@pytest.mark.parametrize("diameter_cells", [1, 2, 6, 12])
def test_sphere_volume_at_any_resolution(diameter_cells):
    radius = 0.5 * diameter_cells * H_M
    grid = cube_grid(diameter_cells + 4)
    rng = np.random.default_rng(diameter_cells)
    errors = []
    for centre in centred_positions(rng, diameter_cells + 4, 20):
        shares = sphere_union_shares(grid, centre[None], [radius], np.array([0]), 1)
        errors.append(shares.volume_m3.sum() / sphere_volume_m3(radius) - 1.0)
    print(f"D/h = {diameter_cells}: sphere volume error max {np.max(np.abs(errors)):.2e}")
    assert np.max(np.abs(errors)) < VOLUME_RTOL


def test_sphere_volume_error_falls_with_sampling():
    """rms error over placements at D/h = 2 for 4, 8, 16, 32 samples per radius: the x-y
    rule with a square-root rim converges at about (h/n)^1.5..2; require a factor 2.5
    per doubling (measured 3.9-4.4)."""
    radius = H_M
    grid = cube_grid(6)
    centres = centred_positions(np.random.default_rng(3), 6, 40)
    rms = []
    for samples in (4, 8, 16, 32):
        err = [sphere_union_shares(grid, c[None], [radius], np.array([0]), 1,
                                   samples_per_radius=samples).volume_m3.sum()
               / sphere_volume_m3(radius) - 1.0 for c in centres]
        rms.append(np.sqrt(np.mean(np.square(err))))
    print("samples per radius 4, 8, 16, 32: rms volume error", ", ".join(f"{e:.2e}" for e in rms))
    assert all(coarse / fine > 2.5 for coarse, fine in zip(rms[:-1], rms[1:]))


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_cap_cut_by_a_grid_plane(axis):
    """Solid in the cells beyond the plane x_axis = 0.10 m equals the cap volume
    pi a^2 (3R - a) / 3, a = cap height.  Along z the chords are exact and only the rim
    is sampled; across x and y the plane cuts the sampled direction: measured worst
    3.1e-3 (x), 6.4e-3 (y), 7.9e-4 (z) over 20 placements."""
    radius, plane_m, plane_index = 0.06, 0.10, 10
    grid = cube_grid(16)
    errors = []
    for centre in np.full(3, 0.08) + np.random.default_rng(11 + axis).uniform(-H_M / 2, H_M / 2, (20, 3)):
        shares = sphere_union_shares(grid, centre[None], [radius], np.array([0]), 1)
        beyond = np.unravel_index(shares.cell_flat, grid.shape)[axis] >= plane_index
        height = centre[axis] + radius - plane_m
        cap = np.pi * height ** 2 * (3 * radius - height) / 3
        errors.append(shares.volume_m3[beyond].sum() / cap - 1.0)
    print(f"cap across axis {axis}: error max {np.max(np.abs(errors)):.2e}")
    assert np.max(np.abs(errors)) < VOLUME_RTOL


def test_sphere_clipped_by_the_grid_boundary():
    """A sphere poking out of the grid's bottom face keeps only the part inside:
    V - cap, with the cap below z = 0 (height 0.03 m of R = 0.05 m)."""
    radius = 0.05
    grid = cube_grid(14)
    alpha, _, shares = single_sphere(grid, [0.071, 0.069, 0.02], radius)
    cap = np.pi * 0.03 ** 2 * (3 * radius - 0.03) / 3
    inside = sphere_volume_m3(radius) - cap
    assert alpha.sum() * grid.cell_volume_m3 == pytest.approx(inside, rel=VOLUME_RTOL)
    assert shares.volume_m3.sum() == pytest.approx(alpha.sum() * grid.cell_volume_m3, rel=1e-12)


def lens_volume_m3(r1, r2, d):
    """Intersection of two spheres of radii r1, r2 at distance d (|r1 - r2| < d < r1 + r2)."""
    return (np.pi * (r1 + r2 - d) ** 2
            * (d * d + 2 * d * r2 - 3 * r2 ** 2 + 2 * d * r1 + 6 * r2 * r1 - 3 * r1 ** 2) / (12 * d))


def test_overlapping_members_count_once():
    """Union of two members of one clump = V1 + V2 - lens (lens = 5.4 % of the union, so
    counting it twice would fail).  Measured worst 3.3e-3 over 20 placements and
    directions."""
    r1, r2, d = 0.03, 0.02, 0.035
    union = sphere_volume_m3(r1) + sphere_volume_m3(r2) - lens_volume_m3(r1, r2, d)
    grid = cube_grid(16)
    rng = np.random.default_rng(5)
    errors = []
    for centre in np.full(3, 0.08) + rng.uniform(-H_M / 2, H_M / 2, (20, 3)):
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        shares = sphere_union_shares(grid, np.array([centre, centre + d * direction]), [r1, r2],
                                     np.array([0, 0]), 1)
        errors.append(shares.volume_m3.sum() / union - 1.0)
    print(f"two-member union: error max {np.max(np.abs(errors)):.2e}")
    assert np.max(np.abs(errors)) < 5e-3


def test_two_bodies_overlapping_are_clipped_at_one():
    """The same two spheres as two bodies: each keeps its own volume, the cell fraction
    is clipped at 1 where both fill a cell, and the velocity is their volume mean."""
    r1, r2, d = 0.03, 0.02, 0.035
    grid = cube_grid(16)
    centre = np.array([[0.08, 0.08, 0.08], [0.08 + d, 0.08, 0.08]])
    alpha, u_solid, shares = solid_fraction_and_velocity(
        grid, centre, [[1, 0, 0, 0]] * 2, [[1.0, 0, 0], [-1.0, 0, 0]], np.zeros((2, 3)),
        np.array([0, 1]), np.zeros((2, 3)), [r1, r2])
    volumes = shares.body_volume_m3()
    assert volumes / sphere_volume_m3(np.array([r1, r2])) == pytest.approx([1, 1], abs=VOLUME_RTOL)
    raw = shares.cell_volume_field_m3(grid) / grid.cell_volume_m3
    assert raw.max() > 1.5 and alpha.max() == 1.0
    assert np.array_equal(alpha, np.minimum(raw, 1.0))
    both = raw > 1.5
    share0 = np.bincount(shares.cell_flat[shares.body == 0], weights=shares.volume_m3[shares.body == 0],
                         minlength=grid.n_cells).reshape(grid.shape)
    # +1 m/s on body 0's volume, -1 m/s on body 1's
    expected = (2 * share0[both] - raw[both] * grid.cell_volume_m3) / (raw[both] * grid.cell_volume_m3)
    assert u_solid[0][both] == pytest.approx(expected, abs=1e-12)


# ---------------------------------------------------------------- velocity

def test_member_positions_follow_the_rotation():
    """A 90 degree turn about z maps the body-frame x axis to world y."""
    quarter = [np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)]
    pos = member_world_positions([[1.0, 2.0, 3.0]], [quarter], np.array([0, 0]),
                                 [[0.1, 0.0, 0.0], [0.0, 0.0, 0.2]])
    assert pos == pytest.approx(np.array([[1.0, 2.1, 3.0], [1.0, 2.0, 3.2]]), abs=1e-15)
    quat = np.random.default_rng(0).normal(size=(5, 4))
    rot = rotation_matrices(quat / np.linalg.norm(quat, axis=1)[:, None])
    assert np.linalg.det(rot) == pytest.approx(np.ones(5))
    assert np.einsum("bij,bkj->bik", rot, rot) == pytest.approx(np.broadcast_to(np.eye(3), (5, 3, 3)))


def test_rotating_clump_velocity_at_full_cells():
    """u_solid = v + omega x (x_cell - x_c) exactly at cells the clump fills (the midpoint
    rule's centroid of a full cell is its centre), for a turned three-member clump."""
    grid = cube_grid(20)
    rng = np.random.default_rng(2)
    quat = rng.normal(size=4)
    quat /= np.linalg.norm(quat)
    centre = np.array([0.1, 0.1, 0.1])
    velocity = np.array([0.3, -1.2, 0.5])
    omega = np.array([4.0, -7.0, 11.0])
    offsets = np.array([[0.03, 0.0, 0.0], [-0.02, 0.01, 0.0], [0.0, -0.01, 0.03]])
    alpha, u_solid, shares = solid_fraction_and_velocity(
        grid, [centre], [quat], [velocity], [omega], np.zeros(3, dtype=int), offsets,
        [0.035, 0.03, 0.025])
    full = shares.cell_volume_field_m3(grid) > grid.cell_volume_m3 * (1 - 1e-12)
    assert full.sum() > 100
    r = grid.cell_centres_m()[:, full].T - centre
    assert u_solid[:, full].T == pytest.approx(velocity + np.cross(omega, r), abs=1e-12)
    partial = (alpha > 0.05) & ~full
    r = grid.cell_centres_m()[:, partial].T - centre
    # a partial cell's velocity is taken at its solid's centroid, within the cell:
    # it differs from the cell-centre value by at most |omega| * half the cell diagonal
    deviation = np.linalg.norm(u_solid[:, partial].T - velocity - np.cross(omega, r), axis=1)
    assert deviation.max() < np.linalg.norm(omega) * np.sqrt(3) * H_M / 2


# ---------------------------------------------------------------- forces

def test_uniform_force_per_solid_volume_gives_its_resultant():
    """A field uniform per unit SOLID volume, f_c = alpha_c g (the buoyancy of a body at
    rest has this form), gives F = g V and no torque about the centroid.  F equals g times
    the discrete volume to round-off and the analytic volume to VOLUME_RTOL; the torque
    about the discrete centroid is round-off, about the sphere centre it is the centroid
    offset times F (measured < 2e-3 g V R at D/h = 6)."""
    radius = 0.03
    grid = cube_grid(10)
    centre = np.array([0.0512, 0.0487, 0.0503])
    g = np.array([0.49, 0.0, -9.79])
    alpha, _, shares = single_sphere(grid, centre, radius)
    force = alpha[None] * g[:, None, None, None]
    F, T = body_forces_and_torques(force, shares, grid.cell_volume_m3, [centre])
    assert F[0] == pytest.approx(g * shares.volume_m3.sum(), rel=1e-12)
    assert F[0] == pytest.approx(g * sphere_volume_m3(radius), rel=VOLUME_RTOL)
    scale = np.linalg.norm(g) * sphere_volume_m3(radius) * radius
    assert np.abs(T).max() < 2e-3 * scale
    _, T_centroid = body_forces_and_torques(force, shares, grid.cell_volume_m3,
                                            shares.body_centroid_m())
    assert np.abs(T_centroid).max() < 1e-12 * scale


@pytest.mark.parametrize("diameter_cells", [6, 12])
def test_linear_shear_force_gives_the_analytic_torque(diameter_cells):
    """f_x = alpha_c s (z_c - z0) at cell centres: F_x = s V (z_b - z0) and, about the
    centre, T_y = s * integral r_z^2 dV = s 4 pi R^5 / 15, T_x = T_z = 0 (T_z up to the
    discrete centroid's offset, < 2e-3 R, times F_x).  Measured worst
    over 20 placements: F 4.7e-3 / 4.2e-3, T_y 9.0e-4 / 1.1e-4 (D/h = 6 / 12)."""
    radius = 0.5 * diameter_cells * H_M
    n_cells = diameter_cells + 4
    grid = cube_grid(n_cells)
    shear, z0 = 3.0, 0.0123
    z_cell = grid.cell_centres_m()[2]
    worst_force = worst_torque = 0.0
    for centre in centred_positions(np.random.default_rng(diameter_cells + 100), n_cells, 20):
        alpha, _, shares = single_sphere(grid, centre, radius)
        force = np.zeros((3,) + grid.shape)
        force[0] = alpha * shear * (z_cell - z0)
        F, T = body_forces_and_torques(force, shares, grid.cell_volume_m3, [centre])
        torque = shear * 4 * np.pi * radius ** 5 / 15
        resultant = shear * sphere_volume_m3(radius) * (centre[2] - z0)
        worst_force = max(worst_force, abs(F[0, 0] / resultant - 1))
        worst_torque = max(worst_torque, abs(T[0, 1] / torque - 1))
        assert abs(F[0, 1]) + abs(F[0, 2]) == 0.0
        # T_z = -(y_C - y_b) F_x: the discrete centroid's offset, as in the uniform case
        assert T[0, 0] == 0.0 and abs(T[0, 2]) < 2e-3 * abs(F[0, 0]) * radius
    print(f"D/h = {diameter_cells}: shear force error {worst_force:.2e}, torque error {worst_torque:.2e}")
    assert worst_force < VOLUME_RTOL and worst_torque < VOLUME_RTOL


def clumps_on_a_bed(rng, grid):
    """Four overlapping clumps resting on a layer of concrete spheres they overlap."""
    centre = np.array([[0.05, 0.05, 0.045], [0.085, 0.055, 0.05], [0.06, 0.09, 0.06], [0.1, 0.1, 0.1]])
    quat = rng.normal(size=(4, 4))
    quat /= np.linalg.norm(quat, axis=1)[:, None]
    member_body = np.repeat(np.arange(4), 3)
    offset = rng.uniform(-0.012, 0.012, (12, 3))
    radius = rng.uniform(0.012, 0.022, 12)
    xy = (np.stack(np.meshgrid(np.arange(7), np.arange(7), indexing="ij"), -1).reshape(-1, 2) + 0.5) * 0.02
    bed_centre = np.column_stack([xy, np.full(len(xy), 0.02)])
    static = StaticSolid(grid, bed_centre, np.full(len(xy), 0.0105))
    return centre, quat, member_body, offset, radius, static, bed_centre


def test_force_and_moment_are_conserved_over_bodies_and_bed():
    """Random force field: the dynamic bodies and the static bed together receive exactly
    the fluid force on all solid cells, sum_c f_c V_cell, and its moment about the origin,
    sum_c C_c x f_c V_cell with C_c the centroid of the cell's solid (round-off)."""
    grid = cube_grid(14)
    rng = np.random.default_rng(9)
    centre, quat, member_body, offset, radius, static, bed_centre = clumps_on_a_bed(rng, grid)
    alpha, _, shares = solid_fraction_and_velocity(
        grid, centre, quat, np.zeros((4, 3)), np.zeros((4, 3)), member_body, offset, radius,
        static=static)
    force = rng.normal(size=(3,) + grid.shape)
    F, T = body_forces_and_torques(force, shares, grid.cell_volume_m3, centre,
                                   other_solid_volume_m3=static.volume_field_m3)
    F_bed, T_bed = body_forces_and_torques(force, static.shares, grid.cell_volume_m3, bed_centre,
                                           other_solid_volume_m3=shares.cell_volume_field_m3(grid))
    solid = alpha.reshape(-1) > 0
    assert np.any(shares.cell_volume_field_m3(grid) * static.volume_field_m3 > 0)
    cell_force = force.reshape(3, -1)[:, solid].T * grid.cell_volume_m3
    assert F.sum(0) + F_bed.sum(0) == pytest.approx(cell_force.sum(0), rel=1e-12, abs=1e-12)
    volume = np.zeros(grid.n_cells)
    moment = np.zeros((grid.n_cells, 3))
    for part in (shares, static.shares):
        np.add.at(volume, part.cell_flat, part.volume_m3)
        np.add.at(moment, part.cell_flat, part.volume_m3[:, None] * part.centroid_m)
    cell_centroid = moment[solid] / volume[solid, None]
    total_moment = np.cross(cell_centroid, cell_force).sum(0)
    body_moment = (T + np.cross(centre, F)).sum(0) + (T_bed + np.cross(bed_centre, F_bed)).sum(0)
    assert body_moment == pytest.approx(total_moment, rel=1e-12, abs=1e-14)


def test_static_set_removal_equals_rebuilding_without():
    """Removing bed spheres leaves the field of a bed built without them; the static set
    counts with zero velocity in a cell it shares with a moving clump."""
    grid = cube_grid(14)
    rng = np.random.default_rng(4)
    centre, quat, member_body, offset, radius, static, bed_centre = clumps_on_a_bed(rng, grid)
    static.remove([3, 17])
    static.remove(20)
    keep = np.setdiff1d(np.arange(len(bed_centre)), [3, 17, 20])
    rebuilt = StaticSolid(grid, bed_centre[keep], np.full(len(keep), 0.0105))
    assert static.volume_field_m3 == pytest.approx(rebuilt.volume_field_m3, abs=1e-12 * grid.cell_volume_m3)
    with pytest.raises(ValueError, match="already removed"):
        static.remove(17)
    velocity = np.tile([0.7, 0.0, 0.0], (4, 1))
    _, u_solid, shares = solid_fraction_and_velocity(
        grid, centre, quat, velocity, np.zeros((4, 3)), member_body, offset, radius, static=static)
    moving = shares.cell_volume_field_m3(grid)
    total = moving + static.volume_field_m3
    mixed = (moving > 0) & (static.volume_field_m3 > 0)
    assert mixed.sum() > 10
    assert u_solid[0][mixed] == pytest.approx(0.7 * moving[mixed] / total[mixed], rel=1e-12)


def test_static_set_built_in_chunks_is_the_same():
    """Chunking the static set (to bound the kernel's scratch) changes nothing; an empty
    set and an empty body list are valid."""
    grid = cube_grid(14)
    *_, static, bed_centre = clumps_on_a_bed(np.random.default_rng(4), grid)
    chunked = StaticSolid(grid, bed_centre, np.full(len(bed_centre), 0.0105), chunk=10)
    for field in ("cell_flat", "body", "volume_m3", "centroid_m", "body_start"):
        assert np.array_equal(getattr(chunked.shares, field), getattr(static.shares, field))
    empty = StaticSolid(grid, np.zeros((0, 3)), np.zeros(0))
    assert empty.shares.n_body == 0 and not empty.volume_field_m3.any()
    alpha, u_solid, shares = solid_fraction_and_velocity(
        grid, np.zeros((0, 3)), np.zeros((0, 4)), np.zeros((0, 3)), np.zeros((0, 3)),
        np.zeros(0, dtype=int), np.zeros((0, 3)), np.zeros(0), static=static)
    assert np.array_equal(alpha, np.minimum(static.volume_field_m3 / grid.cell_volume_m3, 1))
    assert not u_solid.any() and shares.n_body == 0


# ---------------------------------------------------------------- numba kernel vs numpy twin

def shares_numpy_twin(grid, centre_m, radius_m, member_body, n_body, n_sub):
    """The share kernel's quadrature written with numpy, column by column: chords
    merged with a running maximum, cut into the z cells by clipping."""
    origin, spacing, shape = map(np.asarray, (grid.origin_m, grid.spacing_m, grid.shape))
    result = {}
    for b in range(n_body):
        mine = member_body == b
        c, r = centre_m[mine], radius_m[mine]
        lo = np.maximum(np.floor(((c - r[:, None]).min(0) - origin) / spacing), 0).astype(int)
        hi = np.minimum(np.floor(((c + r[:, None]).max(0) - origin) / spacing), shape - 1).astype(int)
        sample = [origin[d] + (np.repeat(np.arange(lo[d], hi[d] + 1), n_sub)
                               + np.tile((np.arange(n_sub) + 0.5) / n_sub, hi[d] - lo[d] + 1)) * spacing[d]
                  for d in (0, 1)]
        z_edge = origin[2] + np.arange(lo[2], hi[2] + 2) * spacing[2]
        weight = spacing[0] * spacing[1] / n_sub ** 2
        for x in sample[0]:
            for y in sample[1]:
                d2 = (x - c[:, 0]) ** 2 + (y - c[:, 1]) ** 2
                cut = d2 < r ** 2
                if not cut.any():
                    continue
                half = np.sqrt(r[cut] ** 2 - d2[cut])
                order = np.argsort(c[cut, 2] - half, kind="stable")
                z_lo, z_hi = (c[cut, 2] - half)[order], (c[cut, 2] + half)[order]
                reach = np.maximum.accumulate(z_hi)
                new_run = np.concatenate([[True], z_lo[1:] > reach[:-1]])
                run = np.cumsum(new_run) - 1
                run_lo = z_lo[new_run]
                run_hi = np.array([reach[run == k].max() for k in range(run[-1] + 1)])
                a = np.maximum(run_lo[:, None], z_edge[None, :-1])
                top = np.minimum(run_hi[:, None], z_edge[None, 1:])
                piece = np.where(top > a, weight * (top - a), 0.0)
                i = int(np.floor((x - origin[0]) / spacing[0]))
                j = int(np.floor((y - origin[1]) / spacing[1]))
                for k in np.nonzero(piece.sum(0))[0]:
                    key = ((i * shape[1] + j) * shape[2] + lo[2] + k, b)
                    acc = result.setdefault(key, np.zeros(4))
                    acc += [piece[:, k].sum(), piece[:, k].sum() * x, piece[:, k].sum() * y,
                            (piece[:, k] * 0.5 * (a[:, k] + top[:, k])).sum()]
    return result


def small_case():
    grid = ExchangeGrid((-0.013, 0.002, 0.0), (0.01, 0.012, 0.009), (6, 5, 7))
    centre = np.array([[0.01, 0.03, 0.03], [0.018, 0.026, 0.036], [0.004, 0.03, 0.021],
                       [0.04, 0.02, 0.02]])
    radius = np.array([0.012, 0.009, 0.007, 0.011])
    return grid, centre, radius, np.array([0, 0, 0, 1])


def test_share_kernel_matches_numpy_twin_and_pinned_numbers():
    grid, centre, radius, member_body = small_case()
    shares = sphere_union_shares(grid, centre, radius, member_body, 2, n_sub=3)
    twin = shares_numpy_twin(grid, centre, radius, member_body, 2, 3)
    assert len(twin) == shares.volume_m3.size
    for s in range(shares.volume_m3.size):
        acc = twin[(shares.cell_flat[s], shares.body[s])]
        assert shares.volume_m3[s] == pytest.approx(acc[0], rel=1e-12, abs=0)
        assert shares.centroid_m[s] == pytest.approx(acc[1:] / acc[0], rel=1e-12, abs=1e-15)
    # regression pins of this exact case (grid clips body 1 at x_max, unequal spacing)
    assert shares.volume_m3.size == PINNED_SHARE_COUNT
    assert shares.body_volume_m3() == pytest.approx(PINNED_BODY_VOLUME_M3, rel=1e-12)
    assert shares.body_centroid_m() == pytest.approx(np.array(PINNED_BODY_CENTROID_M), rel=1e-12)


# body 1 alone, unclipped, would be 5.575e-6 m3; the cap beyond x = 0.047 m is 4.86e-7 m3
PINNED_SHARE_COUNT = 42
PINNED_BODY_VOLUME_M3 = [9.876980062534563e-06, 5.061781490052154e-06]
PINNED_BODY_CENTROID_M = [[0.011106534858821595, 0.029135227571069695, 0.030441517532599497],
                          [0.03937442012094813, 0.020000000000000007, 0.02]]


def fields_and_forces_numpy_twin(grid, shares, centre, velocity, omega, static_m3, force):
    """alpha_s, u_solid, F, T of the numba scatters, written with np.bincount."""
    b, cell, vol = shares.body, shares.cell_flat, shares.volume_m3
    r = shares.centroid_m - centre[b]
    solid = np.bincount(cell, weights=vol, minlength=grid.n_cells) + static_m3.reshape(-1)
    u_part = velocity[b] + np.cross(omega[b], r)
    momentum = np.stack([np.bincount(cell, weights=vol * u_part[:, d], minlength=grid.n_cells)
                         for d in range(3)])
    u_solid = np.divide(momentum, solid, out=np.zeros_like(momentum), where=solid > 0)
    alpha = np.minimum(solid / grid.cell_volume_m3, 1.0)
    f_part = force.reshape(3, -1)[:, cell].T * (grid.cell_volume_m3 * vol / solid[cell])[:, None]
    t_part = np.cross(r, f_part)
    F = np.stack([np.bincount(b, weights=f_part[:, d], minlength=shares.n_body) for d in range(3)], 1)
    T = np.stack([np.bincount(b, weights=t_part[:, d], minlength=shares.n_body) for d in range(3)], 1)
    return alpha.reshape(grid.shape), u_solid.reshape((3,) + grid.shape), F, T


def test_field_and_force_kernels_match_numpy_twin():
    grid = cube_grid(14)
    rng = np.random.default_rng(12)
    centre, quat, member_body, offset, radius, static, _ = clumps_on_a_bed(rng, grid)
    velocity, omega = rng.normal(size=(4, 3)), rng.normal(0, 10, (4, 3))
    alpha, u_solid, shares = solid_fraction_and_velocity(
        grid, centre, quat, velocity, omega, member_body, offset, radius, static=static)
    force = rng.normal(size=(3,) + grid.shape)
    F, T = body_forces_and_torques(force, shares, grid.cell_volume_m3, centre,
                                   other_solid_volume_m3=static.volume_field_m3)
    twin = fields_and_forces_numpy_twin(grid, shares, centre, velocity, omega,
                                        static.volume_field_m3, force)
    for ours, theirs in zip((alpha, u_solid, F, T), twin):
        assert ours == pytest.approx(theirs, rel=1e-12, abs=1e-15)


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs NUMBA_NUM_THREADS >= 2")
def test_share_kernel_is_thread_count_independent():
    grid = cube_grid(14)
    rng = np.random.default_rng(1)
    centre = rng.uniform(0.02, 0.12, (40, 3))
    radius = rng.uniform(0.005, 0.03, 40)
    body = rng.integers(0, 12, 40)
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = sphere_union_shares(grid, centre, radius, body, 12)
        numba.set_num_threads(2)
        two = sphere_union_shares(grid, centre, radius, body, 12)
    finally:
        numba.set_num_threads(before)
    for field in ("cell_flat", "body", "volume_m3", "centroid_m", "body_start"):
        assert np.array_equal(getattr(one, field), getattr(two, field))


# ---------------------------------------------------------------- bad input

def test_bad_input_names_the_parameter():
    grid = cube_grid(4)
    ok = dict(body_centre_m=[[0.02] * 3], body_quat_wxyz=[[1, 0, 0, 0]], body_velocity_m_s=[[0, 0, 0]],
              body_omega_rad_s=[[0, 0, 0]], member_body=np.array([0]), member_offset_m=[[0, 0, 0]],
              member_radius_m=[0.01])
    bad = [("body_quat_wxyz", [[1, 1, 0, 0]]), ("body_velocity_m_s", [[0, 0]]),
           ("member_radius_m", [-0.01]), ("member_body", np.array([1])),
           ("member_offset_m", [[0, 0, np.nan]]), ("body_centre_m", [0.02, 0.02, 0.02])]
    for name, value in bad:
        with pytest.raises(ValueError, match=name):
            solid_fraction_and_velocity(grid, **{**ok, name: value})
    with pytest.raises(ValueError, match="n_sub"):
        solid_fraction_and_velocity(grid, **ok, n_sub=0)
    with pytest.raises(ValueError, match="spacing_m"):
        ExchangeGrid((0, 0, 0), (0.01, 0.0, 0.01), (4, 4, 4))
    _, _, shares = solid_fraction_and_velocity(grid, **ok)
    with pytest.raises(ValueError, match="solid_force_density_n_m3"):
        body_forces_and_torques(np.zeros((4, 4, 4)), shares, grid.cell_volume_m3, [[0.02] * 3])
    with pytest.raises(ValueError, match="other_solid_volume_m3"):
        body_forces_and_torques(np.zeros((3, 4, 4, 4)), shares, grid.cell_volume_m3, [[0.02] * 3],
                                other_solid_volume_m3=np.zeros((4, 4)))
