"""Particles-to-grid and grid-to-particles maps of the volume-fraction immersed boundary.

Bodies reach the fluid as two cell-centred fields, the solid volume fraction `alpha_s`
and the rigid-body velocity `u_solid`; the fluid's force on the solid comes back as a
force and a torque per body.  Both directions go through one sparse list of *shares*:
for every (cell, body) pair the volume of the body inside the cell and the centroid of
that part.  A body is a union of member spheres (a gravel clump) or a single sphere (a
concrete element, or a detached fragment); the static concrete may instead be given as
axis-aligned cubes, whose shares are exact (cube_shares, StaticSolid.cubes).

Method (chosen by measured accuracy and cost, see tests/coupling/test_maps.py and
bench/bench_exchange.py): in each cell, an n x n midpoint rule in the x-y plane, and
along z at each sample column the *exact* length of the union of the member chords:

    V_bc = (dx dy / n^2) * sum_{a,c} | U_m [z_m - s_m, z_m + s_m]  intersect  [z_k, z_k+1) |,
    s_m = sqrt(r_m^2 - (x_a - x_m)^2 - (y_c - y_m)^2),

with the first moments of the same integral for the centroid (z moment exact,
(z_hi^2 - z_lo^2) / 2 per piece).  Overlapping members of one clump are counted once
because the chords are merged before they are cut into cells.  Only the x-y rule
carries error.  The count of sample columns across a member's radius sets it (not
D/h): the default, 8 columns per radius of the body's smallest member (at least 2 per
cell), keeps a sphere's volume within 0.8 % at D/h from 1 to 12 (worst of 50 random
placements; rms 0.3 %), and the rms error falls about x4 per doubling of the sampling
(16 per radius: 0.15 % worst).  The static concrete set, computed once, uses 16.
Cells fully inside a body get their exact volume and centroid (the midpoint rule
integrates a constant and a linear function exactly).

Velocity in a cell (volume-weighted over every body part in it; exact for rigid
motion because the velocity is linear in x):
    u_solid_c = sum_b V_bc (v_b + omega_b x (C_bc - x_b)) / sum_b V_bc.
`alpha_s_c = min(1, sum_b V_bc / V_cell)`: two bodies that overlap slightly at a
contact are clipped at 1.

Forces (shared convention: `solid_force_density` is the force per unit CELL volume on
the solid material of the cell): the cell's force f_c V_cell is split among the bodies
in the cell by volume share, and its torque arm is the centroid of the body's part of
the cell (not the cell centre: this makes a force field uniform per unit solid volume
give zero torque about the body's centroid, as it must):
    F_b = sum_c f_c V_cell V_bc / V_c,     T_b = sum_c (C_bc - x_b) x f_c V_cell V_bc / V_c,
with V_c = total solid volume in cell c over all bodies (dynamic and static).

The share kernel is parallel over bodies (numba prange), the scatters are serial (the cost of
an exchange: bench/bench_exchange.py, figures in bench/README.md).

Parts of a body outside the grid block are dropped (the block is clipped), so the same
kernels serve one slab of an x-decomposed grid; the owner of the decomposition sums the
per-body forces over ranks.
"""
from dataclasses import dataclass

import numba
import numpy as np


@dataclass(frozen=True)
class ExchangeGrid:
    """Cell-centred uniform grid: cell (i, j, k) spans origin + [i, i+1) * dx etc."""

    origin_m: tuple
    spacing_m: tuple
    shape: tuple

    def __post_init__(self):
        origin = np.asarray(self.origin_m, dtype=float)
        spacing = np.asarray(self.spacing_m, dtype=float)
        if origin.shape != (3,) or not np.all(np.isfinite(origin)):
            raise ValueError(f"origin_m must be 3 finite numbers, got {self.origin_m!r}")
        if spacing.shape != (3,) or not np.all(spacing > 0) or not np.all(np.isfinite(spacing)):
            raise ValueError(f"spacing_m must be 3 positive numbers, got {self.spacing_m!r}")
        if len(self.shape) != 3 or any(int(n) != n or n < 1 for n in self.shape):
            raise ValueError(f"shape must be 3 positive integers, got {self.shape!r}")
        object.__setattr__(self, "origin_m", tuple(float(v) for v in origin))
        object.__setattr__(self, "spacing_m", tuple(float(v) for v in spacing))
        object.__setattr__(self, "shape", tuple(int(n) for n in self.shape))

    @property
    def cell_volume_m3(self):
        return self.spacing_m[0] * self.spacing_m[1] * self.spacing_m[2]

    @property
    def n_cells(self):
        return self.shape[0] * self.shape[1] * self.shape[2]

    def cell_centres_m(self):
        """(3, nx, ny, nz) coordinates of the cell centres."""
        axes = [self.origin_m[d] + (np.arange(self.shape[d]) + 0.5) * self.spacing_m[d]
                for d in range(3)]
        return np.stack(np.meshgrid(*axes, indexing="ij"))


@dataclass
class CellShares:
    """Sparse (cell, body) list: the part of body `body[s]` inside cell `cell_flat[s]`
    (C-order flat index) has volume `volume_m3[s]` and centroid `centroid_m[s]`.
    Entries are grouped by body: those of body b are `body_start[b]:body_start[b+1]`."""

    cell_flat: np.ndarray
    body: np.ndarray
    volume_m3: np.ndarray
    centroid_m: np.ndarray
    body_start: np.ndarray

    @property
    def n_body(self):
        return len(self.body_start) - 1

    def cell_volume_field_m3(self, grid):
        """Solid volume per cell summed over the bodies, (nx, ny, nz), unclipped."""
        return np.bincount(self.cell_flat, weights=self.volume_m3,
                           minlength=grid.n_cells).reshape(grid.shape)

    def body_volume_m3(self):
        """Discrete volume of each body inside the grid, (B,)."""
        return np.bincount(self.body, weights=self.volume_m3, minlength=self.n_body)

    def body_centroid_m(self):
        """Centroid of each body's discrete volume, (B, 3); NaN for a body outside the grid."""
        vol = self.body_volume_m3()
        moment = np.stack([np.bincount(self.body, weights=self.volume_m3 * self.centroid_m[:, d],
                                       minlength=self.n_body) for d in range(3)], axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            return moment / vol[:, None]


def rotation_matrices(quat_wxyz):
    """(B, 3, 3) rotation matrices of unit quaternions (w, x, y, z) (YADE's
    `Quaternion.__getinitargs__()` order); R(q) maps the body frame to the world."""
    q = np.asarray(quat_wxyz, dtype=float)
    if q.ndim != 2 or q.shape[1] != 4:
        raise ValueError(f"body_quat_wxyz must have shape (B, 4), got {q.shape}")
    norm = np.linalg.norm(q, axis=1)
    if np.any(np.abs(norm - 1.0) > 1e-6):
        worst = int(np.argmax(np.abs(norm - 1.0)))
        raise ValueError(f"body_quat_wxyz must be unit quaternions; body {worst} has norm {norm[worst]!r}")
    w, x, y, z = (q / norm[:, None]).T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], axis=-1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], axis=-1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=-1),
    ], axis=1)


def member_world_positions(body_centre_m, body_quat_wxyz, member_body, member_offset_m):
    """World centres of the member spheres: x_m = x_c[body] + R(q[body]) offset, (M, 3)."""
    rot = rotation_matrices(body_quat_wxyz)
    centre = np.asarray(body_centre_m, dtype=float)
    return centre[member_body] + np.einsum("mij,mj->mi", rot[member_body],
                                           np.asarray(member_offset_m, dtype=float))


def _check_array(name, value, shape):
    """Float array of the given shape (None = any length), finite, or a ValueError naming it."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim != len(shape) or any(n is not None and n != m for n, m in zip(shape, arr.shape)):
        want = tuple("*" if n is None else n for n in shape)
        raise ValueError(f"{name} must have shape {want}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    return arr


def _body_n_sub(grid, radius, start, n_sub, samples_per_radius):
    """Sample columns per cell edge for each body: `n_sub` when given, else enough for
    `samples_per_radius` columns across the radius of the body's smallest member (the
    volume error depends on that count, not on D/h: see the module docstring), at least 2."""
    n_body = len(start) - 1
    if n_sub is not None:
        if int(n_sub) != n_sub or n_sub < 1:
            raise ValueError(f"n_sub must be a positive integer or None, got {n_sub!r}")
        return np.full(n_body, int(n_sub), dtype=np.int64)
    if not samples_per_radius > 0:
        raise ValueError(f"samples_per_radius must be positive, got {samples_per_radius!r}")
    r_min = np.full(n_body, np.inf)
    has = start[1:] > start[:-1]
    if radius.size:
        r_min[has] = np.minimum.reduceat(radius, start[:-1][has])
    column_m = max(grid.spacing_m[0], grid.spacing_m[1])
    n = np.ones(n_body)
    n[has] = np.ceil(samples_per_radius * column_m / r_min[has])
    return np.maximum(n, 2).astype(np.int64)


def _member_csr(member_body, n_body):
    """Members sorted by body (stable) and each body's range in that order."""
    member_body = np.asarray(member_body)
    if member_body.ndim != 1 or not np.issubdtype(member_body.dtype, np.integer):
        raise ValueError("member_body must be a 1-D integer array")
    if member_body.size and (member_body.min() < 0 or member_body.max() >= n_body):
        raise ValueError(f"member_body must lie in [0, {n_body}), got range "
                         f"[{member_body.min()}, {member_body.max()}]")
    order = np.argsort(member_body, kind="stable")
    start = np.zeros(n_body + 1, dtype=np.int64)
    np.cumsum(np.bincount(member_body, minlength=n_body), out=start[1:])
    return order, start


def _body_index_boxes(grid, centre_m, radius_m, start):
    """Per body the inclusive cell-index box covering its members, clipped to the grid,
    and the box's cell count (0 for a body outside the grid or without members)."""
    n_body = len(start) - 1
    origin = np.asarray(grid.origin_m)
    spacing = np.asarray(grid.spacing_m)
    lo = np.zeros((n_body, 3), dtype=np.int64)
    hi = np.full((n_body, 3), -1, dtype=np.int64)
    has = start[1:] > start[:-1]
    if centre_m.shape[0]:
        seg = start[:-1][has]
        low_m = np.minimum.reduceat(centre_m - radius_m[:, None], seg, axis=0)
        high_m = np.maximum.reduceat(centre_m + radius_m[:, None], seg, axis=0)
        lo[has] = np.maximum(np.floor((low_m - origin) / spacing), 0).astype(np.int64)
        hi[has] = np.minimum(np.floor((high_m - origin) / spacing),
                             np.asarray(grid.shape) - 1).astype(np.int64)
    count = np.prod(np.maximum(hi - lo + 1, 0), axis=1)
    return lo, hi, count


@numba.njit(cache=True)
def _deposit_chord(z_lo, z_hi, x, y, weight, iz_lo, n_z, origin_z, dz, ii, jj,
                   vol, mom_x, mom_y, mom_z):
    """Cut one merged chord [z_lo, z_hi) at column (x, y) into the box's z cells.
    Box z cell k spans origin_z + (iz_lo + k) dz + [0, dz)."""
    k_first = max(int(np.floor((z_lo - origin_z) / dz)) - iz_lo, 0)
    k_last = min(int(np.floor((z_hi - origin_z) / dz)) - iz_lo, n_z - 1)
    for k in range(k_first, k_last + 1):
        cell_lo = origin_z + (iz_lo + k) * dz
        a = max(z_lo, cell_lo)
        b = min(z_hi, cell_lo + dz)
        if b > a:
            piece = weight * (b - a)
            vol[ii, jj, k] += piece
            mom_x[ii, jj, k] += piece * x
            mom_y[ii, jj, k] += piece * y
            mom_z[ii, jj, k] += piece * 0.5 * (a + b)


@numba.njit(cache=True, parallel=True)
def _shares_kernel(origin, spacing, shape, centre, radius, start, box_lo, box_hi, box_offset,
                   body_n_sub, out_cell, out_body, out_vol, out_centroid, out_count):
    """Fill each body's shares into its slot box_offset[b]:box_offset[b+1] (sized by its
    index box); out_count[b] says how many of them are used."""
    n_body = len(start) - 1
    for b in numba.prange(n_body):
        n_sub = body_n_sub[b]
        weight = spacing[0] * spacing[1] / (n_sub * n_sub)
        n_x = box_hi[b, 0] - box_lo[b, 0] + 1
        n_y = box_hi[b, 1] - box_lo[b, 1] + 1
        n_z = box_hi[b, 2] - box_lo[b, 2] + 1
        out_count[b] = 0
        if n_x <= 0 or n_y <= 0 or n_z <= 0:
            continue
        m0 = start[b]
        n_mem = start[b + 1] - m0
        vol = np.zeros((n_x, n_y, n_z))
        mom_x = np.zeros((n_x, n_y, n_z))
        mom_y = np.zeros((n_x, n_y, n_z))
        mom_z = np.zeros((n_x, n_y, n_z))
        chord_lo = np.empty(n_mem)
        chord_hi = np.empty(n_mem)
        for ii in range(n_x):
            for sa in range(n_sub):
                x = origin[0] + (box_lo[b, 0] + ii + (sa + 0.5) / n_sub) * spacing[0]
                for jj in range(n_y):
                    for sc in range(n_sub):
                        y = origin[1] + (box_lo[b, 1] + jj + (sc + 0.5) / n_sub) * spacing[1]
                        # chords of the members through this column, kept sorted by z_lo
                        n_chord = 0
                        for m in range(m0, m0 + n_mem):
                            d2 = (x - centre[m, 0]) ** 2 + (y - centre[m, 1]) ** 2
                            r2 = radius[m] * radius[m]
                            if d2 >= r2:
                                continue
                            half = np.sqrt(r2 - d2)
                            lo_z = centre[m, 2] - half
                            hi_z = centre[m, 2] + half
                            pos = n_chord
                            while pos > 0 and chord_lo[pos - 1] > lo_z:
                                chord_lo[pos] = chord_lo[pos - 1]
                                chord_hi[pos] = chord_hi[pos - 1]
                                pos -= 1
                            chord_lo[pos] = lo_z
                            chord_hi[pos] = hi_z
                            n_chord += 1
                        if n_chord == 0:
                            continue
                        # merge overlapping chords so that the union is counted once
                        run_lo = chord_lo[0]
                        run_hi = chord_hi[0]
                        for c in range(1, n_chord):
                            if chord_lo[c] <= run_hi:
                                run_hi = max(run_hi, chord_hi[c])
                            else:
                                _deposit_chord(run_lo, run_hi, x, y, weight, box_lo[b, 2], n_z,
                                               origin[2], spacing[2], ii, jj,
                                               vol, mom_x, mom_y, mom_z)
                                run_lo = chord_lo[c]
                                run_hi = chord_hi[c]
                        _deposit_chord(run_lo, run_hi, x, y, weight, box_lo[b, 2], n_z,
                                       origin[2], spacing[2], ii, jj, vol, mom_x, mom_y, mom_z)
        slot = box_offset[b]
        for ii in range(n_x):
            for jj in range(n_y):
                for k in range(n_z):
                    v = vol[ii, jj, k]
                    if v > 0.0:
                        out_cell[slot] = ((box_lo[b, 0] + ii) * shape[1]
                                          + box_lo[b, 1] + jj) * shape[2] + box_lo[b, 2] + k
                        out_body[slot] = b
                        out_vol[slot] = v
                        out_centroid[slot, 0] = mom_x[ii, jj, k] / v
                        out_centroid[slot, 1] = mom_y[ii, jj, k] / v
                        out_centroid[slot, 2] = mom_z[ii, jj, k] / v
                        slot += 1
        out_count[b] = slot - box_offset[b]


@numba.njit(cache=True)
def _fields_kernel(cell, body, volume, centroid, centre, velocity, omega, cell_volume,
                   solid_m3, alpha_s, u_solid):
    """alpha_s = min(1, V_c / V_cell), u_solid = sum_b V_bc u_b(C_bc) / V_c with
    u_b(x) = v_b + omega_b x (x - x_b); solid_m3 enters holding the static volume (zero
    velocity) and leaves holding V_c.  Serial: the scatter into cells would race."""
    n_cells = solid_m3.shape[0]
    u_solid[:, :] = 0.0
    for s in range(cell.shape[0]):
        c = cell[s]
        b = body[s]
        v = volume[s]
        rx = centroid[s, 0] - centre[b, 0]
        ry = centroid[s, 1] - centre[b, 1]
        rz = centroid[s, 2] - centre[b, 2]
        solid_m3[c] += v
        u_solid[0, c] += v * (velocity[b, 0] + omega[b, 1] * rz - omega[b, 2] * ry)
        u_solid[1, c] += v * (velocity[b, 1] + omega[b, 2] * rx - omega[b, 0] * rz)
        u_solid[2, c] += v * (velocity[b, 2] + omega[b, 0] * ry - omega[b, 1] * rx)
    for c in range(n_cells):
        if solid_m3[c] > 0.0:
            for d in range(3):
                u_solid[d, c] /= solid_m3[c]
        alpha_s[c] = min(solid_m3[c] / cell_volume, 1.0)


@numba.njit(cache=True)
def _forces_kernel(force, cell, body, volume, centroid, centre, cell_volume, solid_m3,
                   f_body, t_body):
    """F_bc = f_c V_cell V_bc / V_c, T_bc = (C_bc - x_b) x F_bc, summed per body;
    solid_m3 enters holding the other bodies' volume and leaves holding V_c."""
    for s in range(cell.shape[0]):
        solid_m3[cell[s]] += volume[s]
    for s in range(cell.shape[0]):
        v = volume[s]
        if v <= 0.0:
            continue
        c = cell[s]
        b = body[s]
        scale = cell_volume * v / solid_m3[c]
        fx = force[0, c] * scale
        fy = force[1, c] * scale
        fz = force[2, c] * scale
        rx = centroid[s, 0] - centre[b, 0]
        ry = centroid[s, 1] - centre[b, 1]
        rz = centroid[s, 2] - centre[b, 2]
        f_body[b, 0] += fx
        f_body[b, 1] += fy
        f_body[b, 2] += fz
        t_body[b, 0] += ry * fz - rz * fy
        t_body[b, 1] += rz * fx - rx * fz
        t_body[b, 2] += rx * fy - ry * fx


@numba.njit(cache=True)
def _compact_kernel(slot_start, body_start, cell, body, volume, centroid,
                    out_cell, out_body, out_volume, out_centroid):
    """Copy the used part of each body's slot, slot_start[b] + [0, n_b), to body_start[b]."""
    for b in range(len(body_start) - 1):
        src = slot_start[b]
        for dst in range(body_start[b], body_start[b + 1]):
            out_cell[dst] = cell[src]
            out_body[dst] = body[src]
            out_volume[dst] = volume[src]
            for d in range(3):
                out_centroid[dst, d] = centroid[src, d]
            src += 1


def sphere_union_shares(grid, member_centre_m, member_radius_m, member_body, n_body,
                        n_sub=None, samples_per_radius=8.0):
    """Shares of `n_body` bodies, each the union of its member spheres.

    member_centre_m (M, 3) world centres, member_radius_m (M,), member_body (M,) body index
    of each member.  n_sub: sample columns per cell edge in x and y for every body; None
    chooses it per body from samples_per_radius (see _body_n_sub).
    """
    if int(n_body) != n_body or n_body < 0:
        raise ValueError(f"n_body must be a non-negative integer, got {n_body!r}")
    centre = _check_array("member_centre_m", member_centre_m, (None, 3))
    radius = _check_array("member_radius_m", member_radius_m, (centre.shape[0],))
    if np.any(radius <= 0):
        raise ValueError("member_radius_m must be positive")
    if np.asarray(member_body).shape != (centre.shape[0],):
        raise ValueError(f"member_body must have shape ({centre.shape[0]},), "
                         f"got {np.asarray(member_body).shape}")
    order, start = _member_csr(member_body, int(n_body))
    centre = np.ascontiguousarray(centre[order])
    radius = np.ascontiguousarray(radius[order])
    body_n_sub = _body_n_sub(grid, radius, start, n_sub, samples_per_radius)
    box_lo, box_hi, box_count = _body_index_boxes(grid, centre, radius, start)
    box_offset = np.zeros(len(box_count) + 1, dtype=np.int64)
    np.cumsum(box_count, out=box_offset[1:])
    bound = int(box_offset[-1])
    out_cell = np.empty(bound, dtype=np.int64)
    out_body = np.empty(bound, dtype=np.int64)
    out_vol = np.empty(bound)
    out_centroid = np.empty((bound, 3))
    out_count = np.zeros(len(box_count), dtype=np.int64)
    _shares_kernel(np.asarray(grid.origin_m), np.asarray(grid.spacing_m),
                   np.asarray(grid.shape, dtype=np.int64), centre, radius, start,
                   box_lo, box_hi, box_offset, body_n_sub,
                   out_cell, out_body, out_vol, out_centroid, out_count)
    body_start = np.zeros(len(box_count) + 1, dtype=np.int64)
    np.cumsum(out_count, out=body_start[1:])
    n_share = int(body_start[-1])
    shares = CellShares(np.empty(n_share, dtype=np.int64), np.empty(n_share, dtype=np.int64),
                        np.empty(n_share), np.empty((n_share, 3)), body_start)
    _compact_kernel(box_offset, body_start, out_cell, out_body, out_vol, out_centroid,
                    shares.cell_flat, shares.body, shares.volume_m3, shares.centroid_m)
    return shares


# A cube face this close to a cell face, relative to the size of the coordinates that give
# it, is taken to lie on it: the positions carry a few ulps of round-off, and without this an
# aligned lattice (its faces on the cell faces up to round-off) would leave alpha_s = 1 - 1e-16
# and slivers of 1e-16 in the neighbouring cells.  It moves a face by at most 1e-12 (|x| + |origin|).
_FACE_SNAP_REL = 1e-12


def _cell_units(x_m, origin_m, spacing_m):
    """Positions x_m in cell units along one axis, snapped onto a cell face within round-off."""
    t = (x_m - origin_m) / spacing_m
    nearest = np.rint(t)
    tolerance = _FACE_SNAP_REL * (np.abs(x_m) + abs(origin_m)) / spacing_m
    return np.where(np.abs(t - nearest) <= tolerance, nearest, t)


def _interval_overlaps(low, high, n_cells, n_span):
    """The 1D overlaps of intervals [low, high) (cell units, (N,)) with the cells i..i+1 they
    touch: per interval `n_span` candidate cells from floor(low), their index (N, n_span), the
    overlap length in cells and its midpoint; length 0 for a candidate outside [0, n_cells)."""
    first = np.floor(low).astype(np.int64)
    index = first[:, None] + np.arange(n_span)[None, :]
    lo = np.maximum(low[:, None], index)
    hi = np.minimum(high[:, None], index + 1)
    length = np.where((index >= 0) & (index < n_cells), np.maximum(hi - lo, 0.0), 0.0)
    return index, length, 0.5 * (lo + hi)


def cube_shares(grid, centre_m, half_size_m, chunk_cells=4_000_000):
    """Shares of axis-aligned cubes, each its own body: [c - a, c + a) along every axis for
    centre c (N, 3) and half size a (a scalar, one for all).

    Exact: the volume in cell (i, j, k) is the product of the three 1D overlaps of the cube's
    intervals with the cell's, and the part's centroid the centre of that overlap box.  Parts
    outside the grid are dropped.  Entries are grouped by cube in cube order, each cube's cells
    in C order (as sphere_union_shares).  Vectorised over the cubes, in chunks of at most
    `chunk_cells` candidate cells to bound the scratch."""
    centre = _check_array("centre_m", centre_m, (None, 3))
    try:
        a = float(half_size_m) if np.ndim(half_size_m) == 0 else np.nan
    except (TypeError, ValueError):
        a = np.nan
    if not (np.isfinite(a) and a > 0):
        raise ValueError(f"half_size_m must be one finite number > 0, got {half_size_m!r}")
    origin, spacing, shape = np.asarray(grid.origin_m), np.asarray(grid.spacing_m), grid.shape
    # clipped to one cell beyond the grid, which changes no overlap inside it and bounds the
    # candidate count below for cubes far outside
    low = [np.clip(_cell_units(centre[:, d] - a, origin[d], spacing[d]), -1, shape[d] + 1) for d in range(3)]
    high = [np.clip(_cell_units(centre[:, d] + a, origin[d], spacing[d]), -1, shape[d] + 1) for d in range(3)]
    # candidate cells per axis: enough for the widest cube (the same a, up to round-off)
    n_span = [max(int(np.max(np.ceil(high[d]) - np.floor(low[d]), initial=1)), 1) for d in range(3)]
    per_cube = n_span[0] * n_span[1] * n_span[2]
    step = max(1, chunk_cells // per_cube)
    parts = []
    for first in range(0, centre.shape[0], step):
        part = slice(first, first + step)
        (ix, lx, mx), (iy, ly, my), (iz, lz, mz) = (
            _interval_overlaps(low[d][part], high[d][part], shape[d], n_span[d]) for d in range(3))
        # volume in cells (products of 1D lengths in cell units: an aligned cube gives exactly 1)
        fraction = lx[:, :, None, None] * ly[:, None, :, None] * lz[:, None, None, :]
        cube, jx, jy, jz = np.nonzero(fraction > 0.0)
        parts.append((
            (ix[cube, jx] * shape[1] + iy[cube, jy]) * shape[2] + iz[cube, jz],
            first + cube,
            fraction[cube, jx, jy, jz] * grid.cell_volume_m3,
            np.stack([origin[0] + mx[cube, jx] * spacing[0], origin[1] + my[cube, jy] * spacing[1],
                      origin[2] + mz[cube, jz] * spacing[2]], axis=1),
            np.bincount(cube, minlength=ix.shape[0])))
    if not parts:
        parts = [(np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros(0),
                  np.zeros((0, 3)), np.zeros(0, dtype=np.int64))]
    body_start = np.zeros(centre.shape[0] + 1, dtype=np.int64)
    np.cumsum(np.concatenate([p[4] for p in parts]), out=body_start[1:])
    return CellShares(np.concatenate([p[0] for p in parts]).astype(np.int64),
                      np.concatenate([p[1] for p in parts]).astype(np.int64),
                      np.concatenate([p[2] for p in parts]),
                      np.concatenate([p[3] for p in parts]), body_start)


class StaticSolid:
    """Solid elements that do not move (the concrete invert): their shares are computed once;
    `remove` takes an element out (it detached and becomes a dynamic fragment).  Their velocity
    is zero, but their volume counts in every cell's weighting.

    Two constructors, one element per body of `shares` (its index is the element's):
    - `StaticSolid(grid, centre_m, radius_m)`: each element is its sphere, its volume sampled as
      for the dynamic bodies (module doc) with twice their sampling;
    - `StaticSolid.cubes(grid, centre_m, half_size_m)`: each element is the axis-aligned cube of
      side 2 half_size_m around its centre, exact (cube_shares).  For the bonded spheres of a
      simple cubic lattice of spacing 2 half_size_m, the cubes tile the lattice's volume without
      gap: the concrete the spheres stand for, which is impermeable; the spheres' packing pores
      (1 - pi/6 = 48 % of the volume where neighbours touch) are an artefact of the DEM."""

    def __init__(self, grid, centre_m, radius_m, n_sub=None, samples_per_radius=16.0,
                 chunk=50_000):
        centre = _check_array("centre_m", centre_m, (None, 3))
        radius = _check_array("radius_m", radius_m, (centre.shape[0],))
        # computed once, so it affords twice the dynamic bodies' sampling; in chunks, so
        # that the kernel's per-sphere scratch (its index box) stays bounded
        parts = [sphere_union_shares(grid, centre[first:first + chunk], radius[first:first + chunk],
                                     np.arange(len(radius[first:first + chunk])),
                                     len(radius[first:first + chunk]), n_sub, samples_per_radius)
                 for first in range(0, max(centre.shape[0], 1), chunk)]
        body_start = np.zeros(centre.shape[0] + 1, dtype=np.int64)
        np.cumsum(np.concatenate([np.diff(p.body_start) for p in parts]), out=body_start[1:])
        self._take(grid, CellShares(np.concatenate([p.cell_flat for p in parts]),
                                    np.concatenate([p.body + n * chunk for n, p in enumerate(parts)]),
                                    np.concatenate([p.volume_m3 for p in parts]),
                                    np.concatenate([p.centroid_m for p in parts]), body_start))

    @classmethod
    def cubes(cls, grid, centre_m, half_size_m):
        """Axis-aligned cubes [c - a, c + a)^3 around the centres (N, 3), a = half_size_m for
        all (class doc); their cell volumes are exact."""
        solid = cls.__new__(cls)
        solid._take(grid, cube_shares(grid, centre_m, half_size_m))
        return solid

    def _take(self, grid, shares):
        """Hold the elements' shares, all active, and their solid volume per cell."""
        self.grid = grid
        self.shares = shares
        self.active = np.ones(shares.n_body, dtype=bool)
        self.volume_field_m3 = shares.cell_volume_field_m3(grid)

    def remove(self, sphere_index):
        """Take elements (spheres or cubes) out of the static set (index or array of indices)."""
        index = np.atleast_1d(np.asarray(sphere_index))
        if index.size and (not np.issubdtype(index.dtype, np.integer)
                           or index.min() < 0 or index.max() >= len(self.active)):
            raise ValueError(f"sphere_index must be integers in [0, {len(self.active)})")
        if np.any(~self.active[index]):
            raise ValueError(f"sphere_index {index[~self.active[index]].tolist()} already removed")
        flat = self.volume_field_m3.reshape(-1)
        sh = self.shares
        for s in np.unique(index):
            part = slice(sh.body_start[s], sh.body_start[s + 1])
            np.subtract.at(flat, sh.cell_flat[part], sh.volume_m3[part])
            sh.volume_m3[part] = 0.0
        self.active[index] = False
        # what is left in a cell the removed spheres filled alone is round-off
        np.maximum(flat, 0.0, out=flat)


def solid_fraction_and_velocity(grid, body_centre_m, body_quat_wxyz, body_velocity_m_s,
                                body_omega_rad_s, member_body, member_offset_m, member_radius_m,
                                n_sub=None, samples_per_radius=8.0, static=None):
    """Particles to grid.

    Bodies: centre (B, 3) m, orientation (B, 4) unit quaternion (w, x, y, z), velocity (B, 3)
    m/s, angular velocity (B, 3) rad/s; members: body index (M,), offset in the body frame
    (M, 3) m, radius (M,) m.  n_sub, samples_per_radius: the x-y sampling (see
    sphere_union_shares).  `static`: an optional StaticSolid whose volume enters alpha_s
    and the velocity weighting with zero velocity.

    Returns alpha_s (nx, ny, nz) in [0, 1], u_solid (3, nx, ny, nz) m/s (zero where there
    is no solid), and the bodies' CellShares for the way back.
    """
    centre = _check_array("body_centre_m", body_centre_m, (None, 3))
    n_body = centre.shape[0]
    quat = _check_array("body_quat_wxyz", body_quat_wxyz, (n_body, 4))
    vel = _check_array("body_velocity_m_s", body_velocity_m_s, (n_body, 3))
    omega = _check_array("body_omega_rad_s", body_omega_rad_s, (n_body, 3))
    member_body = np.asarray(member_body)
    offset = _check_array("member_offset_m", member_offset_m, (member_body.shape[0], 3))
    _member_csr(member_body, n_body)
    member_centre = member_world_positions(centre, quat, member_body, offset)
    shares = sphere_union_shares(grid, member_centre, member_radius_m, member_body, n_body,
                                 n_sub, samples_per_radius)

    if static is not None:
        if static.grid != grid:
            raise ValueError("static was built on a different grid")
        solid_m3 = static.volume_field_m3.reshape(-1).copy()
    else:
        solid_m3 = np.zeros(grid.n_cells)
    alpha_s = np.empty(grid.n_cells)
    u_solid = np.empty((3, grid.n_cells))
    _fields_kernel(shares.cell_flat, shares.body, shares.volume_m3, shares.centroid_m,
                   centre, vel, omega, grid.cell_volume_m3, solid_m3, alpha_s, u_solid)
    return alpha_s.reshape(grid.shape), u_solid.reshape((3,) + grid.shape), shares


def body_forces_and_torques(solid_force_density_n_m3, shares, cell_volume_m3, body_centre_m,
                            other_solid_volume_m3=None):
    """Grid to particles.

    solid_force_density_n_m3 (3, nx, ny, nz): fluid force per unit cell volume on the solid
    in each cell.  shares: CellShares of the bodies; body_centre_m (B, 3): the point the
    torque is taken about.  other_solid_volume_m3 (nx, ny, nz): solid volume per cell that
    belongs to bodies *not* in `shares` (e.g. StaticSolid.volume_field_m3 when mapping to
    the dynamic bodies); it takes its volume share of the cell's force.

    Returns F (B, 3) in N and T (B, 3) in N m.
    """
    force = np.asarray(solid_force_density_n_m3, dtype=float)
    if force.ndim != 4 or force.shape[0] != 3:
        raise ValueError(f"solid_force_density_n_m3 must have shape (3, nx, ny, nz), got {force.shape}")
    n_cells = int(np.prod(force.shape[1:]))
    if shares.cell_flat.size and shares.cell_flat.max() >= n_cells:
        raise ValueError("solid_force_density_n_m3 is smaller than the grid the shares were made on")
    if not cell_volume_m3 > 0:
        raise ValueError(f"cell_volume_m3 must be positive, got {cell_volume_m3!r}")
    centre = _check_array("body_centre_m", body_centre_m, (shares.n_body, 3))
    if other_solid_volume_m3 is not None:
        other = np.asarray(other_solid_volume_m3, dtype=float)
        if other.shape != force.shape[1:]:
            raise ValueError(f"other_solid_volume_m3 must have shape {force.shape[1:]}, got {other.shape}")
        solid_m3 = other.reshape(-1).copy()
    else:
        solid_m3 = np.zeros(n_cells)
    f_body = np.zeros((shares.n_body, 3))
    t_body = np.zeros((shares.n_body, 3))
    _forces_kernel(np.ascontiguousarray(force.reshape(3, -1)), shares.cell_flat, shares.body,
                   shares.volume_m3, shares.centroid_m, centre, float(cell_volume_m3), solid_m3,
                   f_body, t_body)
    return f_body, t_body
