"""Numba kernels of the pressure solver, each with a plain-numpy twin.

All kernels work on one block of cells with ONE ghost layer around it: a padded array
``p_pad`` of shape (nx+2, ny+2, nz+2) holds cell (i, j, k) at ``p_pad[i+1, j+1, k+1]``.
The ghosts are filled by the caller (one ``fill_ghosts`` call, which MPI can replace by a
halo exchange); a kernel never looks at boundary conditions.

The operator is the positive semi-definite matrix K = -(cell volume) div(beta grad),
the 7-point finite-volume stencil in flux form (e.g. Trottenberg, Oosterlee & Schueller,
*Multigrid*, 2001, sec. 5.7):

    (K p)_c = sum over the 6 faces f of c:  w_f (p_c - p_nb(f)),   w_f = beta_f A_f / d_f

with A_f the face area and d_f the distance between the two cell centres (a symmetric
weight, also on coarse levels whose cells are not all the same size). Boundary conditions
live only in the weights and ghosts: a wall face has w = 0; an open face (p = 0 on the
face, half a cell from the centre) has d_f = h/2 and a zero ghost; a periodic face has
the wrapped neighbour in its ghost.

Each kernel is written once, with ``prange`` over x-planes; ``SERIAL`` and ``PARALLEL``
hold it compiled without and with numba's threading (``prange`` is plain ``range`` in
the serial build). Kernels that the solver uses back to back on the same data are fused
(residual with restriction, operator with its dot product, the CG updates with their
norm) so that each pass over a fine-grid array is made once.
"""

import numba
import numpy as np
from numba import prange

from fluid._builds import KernelSet


@numba.njit(cache=True, inline="always")
def _k_row(p_pad, wx, wy, wz, i, j, k):
    """(K p) at interior cell (i, j, k): sum_f w_f (p_c - p_nb(f))."""
    pc = p_pad[i + 1, j + 1, k + 1]
    return (
        wx[i + 1, j, k] * (pc - p_pad[i + 2, j + 1, k + 1])
        + wx[i, j, k] * (pc - p_pad[i, j + 1, k + 1])
        + wy[i, j + 1, k] * (pc - p_pad[i + 1, j + 2, k + 1])
        + wy[i, j, k] * (pc - p_pad[i + 1, j, k + 1])
        + wz[i, j, k + 1] * (pc - p_pad[i + 1, j + 1, k + 2])
        + wz[i, j, k] * (pc - p_pad[i + 1, j + 1, k])
    )


def _neg_laplacian_dot(d_pad, wx_plane, wy_plane, wz_plane, kd_pad):
    """kd_pad = K d on the interior cells and 0 on its ghosts (ghosts of d_pad filled, weights
    in the plane layout); returns <d, K d>."""
    nx = d_pad.shape[0] - 2
    ny = d_pad.shape[1] - 2
    s = d_pad.shape[2]
    n = ny * s
    plane = (ny + 2) * s
    dot = 0.0
    for i in prange(nx):
        out = kd_pad[i + 1].reshape(plane)[s:s + n]
        _plane_operator(out, d_pad, wx_plane, wy_plane, wz_plane, i)
        for j in range(ny):  # the ghost columns the plane loops wrote
            out[j * s] = 0.0
            out[j * s + s - 1] = 0.0
        dot += _flat_dot(out, d_pad[i + 1].reshape(plane)[s:s + n])
    return dot


@numba.njit(cache=True, inline="always")
def _plane_operator(out, p_pad, wx_plane, wy_plane, wz_plane, i):
    """out = K p over x-plane i in the plane layout (flat index c - S, ghost columns included):
    vectorised plane loops adding the terms in _k_row's order."""
    ny = p_pad.shape[1] - 2
    s = p_pad.shape[2]
    n = ny * s
    plane = (ny + 2) * s
    pc = p_pad[i + 1].reshape(plane)
    wy = wy_plane[i].reshape(plane)
    wz = wz_plane[i].reshape(plane)
    _plane_flux_x(out, wx_plane[i + 1].reshape(plane)[s:s + n], pc[s:s + n],
                  p_pad[i + 2].reshape(plane)[s:s + n], wx_plane[i].reshape(plane)[s:s + n],
                  p_pad[i].reshape(plane)[s:s + n])
    _plane_flux_add(out, wy[2 * s:2 * s + n], pc[s:s + n], pc[2 * s:2 * s + n], wy[s:s + n], pc[:n])
    _plane_flux_add(out, wz[s + 1:s + 1 + n], pc[s:s + n], pc[s + 1:s + 1 + n], wz[s:s + n],
                    pc[s - 1:s - 1 + n])


@numba.njit(cache=True, fastmath={"reassoc"})
def _flat_dot(a, b):
    """<a, b> of two 1-D arrays, summed in any order (so that LLVM vectorises it)."""
    total = 0.0
    for m in range(a.size):
        total += a[m] * b[m]
    return total


def _residual(p_pad, f, wx, wy, wz, out):
    """out = f - K p on the interior cells (ghosts of p_pad filled)."""
    nx, ny, nz = out.shape
    for i in prange(nx):
        for j in range(ny):
            for k in range(nz):
                out[i, j, k] = f[i, j, k] - _k_row(p_pad, wx, wy, wz, i, j, k)


def _smooth_colour(p_pad, f_plane, wx_plane, wy_plane, wz_plane, diagonal, colour):
    """One Gauss-Seidel pass over the cells with (i + j + k) % 2 == colour, in place.

    p_c <- (sum_f w_f p_nb(f) + f_c) / sum_f w_f, i.e. row c of K p = f solved for p_c.
    No two cells of one colour are neighbours inside the block, so the update order
    within the pass does not matter (and the x-planes can run in parallel). Across a
    periodic seam of odd length two same-coloured cells do touch, but each reads the
    other through a ghost filled before the pass: the pass is then a Jacobi step on
    that colour, which is still self-adjoint in the K inner product, so the symmetric
    sweep order (red, black, ..., black, red) keeps the V-cycle an SPD preconditioner.

    The arrays are in the plane layout (``plane_layout``), which lets the sums run as
    SIMD loops over whole x-planes.
    """
    nx = f_plane.shape[0]
    for i in prange(nx):
        row = np.empty((p_pad.shape[1] - 2) * p_pad.shape[2], dtype=p_pad.dtype)
        _smooth_plane(p_pad[i], p_pad[i + 1], p_pad[i + 2], f_plane, wx_plane, wy_plane, wz_plane, diagonal, colour,
                      i, row)


@numba.njit(cache=True, error_model="numpy")
def _plane_sum_x_y(out, f, w_xp, p_xp, w_xm, p_xm, w_yp, p_yp):
    """out = f + the x+, x- and y+ terms, over a whole plane (a loop LLVM vectorises: one
    store stream and seven loads; more streams and it gives up on its overlap checks)."""
    for m in range(out.size):
        out[m] = f[m] + w_xp[m] * p_xp[m] + w_xm[m] * p_xm[m] + w_yp[m] * p_yp[m]


@numba.njit(cache=True, error_model="numpy")
def _plane_sum_y_z(out, w_ym, p_ym, w_zp, p_zp, w_zm, p_zm, diagonal):
    """out = (out + the y-, z+ and z- terms) / diagonal, over a whole plane; error_model numpy:
    no zero check in the division, which would keep the loop scalar (ghost columns hold 1)."""
    for m in range(out.size):
        out[m] = (out[m] + w_ym[m] * p_ym[m] + w_zp[m] * p_zp[m] + w_zm[m] * p_zm[m]) / diagonal[m]


@numba.njit(cache=True, inline="always")
def _smooth_plane(p_below, p_here, p_above, f_plane, wx_plane, wy_plane, wz_plane, diagonal, colour, i, row):
    """The cells of x-plane i with (i + j + k) % 2 == colour: the body of _smooth_colour.
    p_below, p_here, p_above: the padded planes i - 1, i, i + 1 of p (p_pad[i], p_pad[i + 1],
    p_pad[i + 2], or copies of them), p_here updated in place.

    The update of every cell of the plane (both colours, and the ghost columns, whose values
    are dropped) is summed in `row` by two vectorised loops over the plane's flat index
    c = (j + 1) S + k + 1 (S = nz + 2) from row j = 0 to ny - 1; then only this colour's cells
    are written back.  The terms are added in the order of the one-cell formula (x+, x-, y+,
    y-, z+, z-) and divided by the same sum of weights, so the result is bit for bit what a
    loop over the colour's cells gives (smooth_colour_numpy)."""
    ny = p_here.shape[0] - 2
    s = p_here.shape[1]
    n = ny * s
    plane = (ny + 2) * s
    pc = p_here.reshape(plane)
    wy = wy_plane[i].reshape(plane)
    wz = wz_plane[i].reshape(plane)
    _plane_sum_x_y(row, f_plane[i].reshape(plane)[s:s + n],
                   wx_plane[i + 1].reshape(plane)[s:s + n], p_above.reshape(plane)[s:s + n],
                   wx_plane[i].reshape(plane)[s:s + n], p_below.reshape(plane)[s:s + n],
                   wy[2 * s:2 * s + n], pc[2 * s:2 * s + n])
    _plane_sum_y_z(row, wy[s:s + n], pc[:n], wz[s + 1:s + 1 + n], pc[s + 1:s + 1 + n], wz[s:s + n],
                   pc[s - 1:s - 1 + n], diagonal[i].reshape(plane)[s:s + n])
    nz = s - 2
    for j in range(ny):
        first = j * s + 1  # cell (j, 0) in row's index (= c - S)
        for k in range((colour + i + j) % 2, nz, 2):
            pc[first + s + k] = row[first + k]


@numba.njit(cache=True)
def smooth_pipelined(p_pad, f_plane, wx_plane, wy_plane, wz_plane, diagonal, colours):
    """The colour passes colours[0], colours[1], ... (alternating) in ONE pass over the
    x-planes, bit for bit what the separate _smooth_colour passes give when the ghosts stay
    fixed between them (no periodic seam and no halo exchange to refresh).

    Pass q is applied to plane t - q at step t, the passes in order within a step.  Pass q
    on plane p reads only the other colour on planes p-1, p, p+1; those hold pass q-1
    (plane p+1 got it earlier in the same step, planes p and p-1 in earlier steps) and not
    yet pass q+1 (plane p-1 gets it later in this step, p and p+1 in later steps), exactly
    as after the separate passes.  The planes in flight (a few per pass) stay in cache, so
    a V-cycle smoothing reads the fine arrays once instead of once per colour pass."""
    nx = f_plane.shape[0]
    stages = len(colours)
    row = np.empty((p_pad.shape[1] - 2) * p_pad.shape[2], dtype=p_pad.dtype)
    for t in range(nx + stages - 1):
        for q in range(stages):
            plane = t - q
            if 0 <= plane < nx:
                _smooth_plane(p_pad[plane], p_pad[plane + 1], p_pad[plane + 2], f_plane, wx_plane, wy_plane, wz_plane,
                              diagonal, colours[q], plane, row)


@numba.njit(cache=True, inline="always")
def _slab_plane(p_pad, halo, margin, first, end, plane):
    """Padded plane `plane` of p as slab [first, end) of _smooth_pipelined_slabs sees it: its
    own planes and the domain's ghost planes in p_pad, the `margin` planes beyond each end in
    the slab's private copy `halo` (lower ones first)."""
    if plane < first and plane >= 0:
        return halo[plane - (first - margin)]
    if plane >= end and plane < p_pad.shape[0] - 2:
        return halo[margin + plane - end]
    return p_pad[plane + 1]


def _smooth_pipelined_slabs(p_pad, f_plane, wx_plane, wy_plane, wz_plane, diagonal, colours, n_slabs):
    """smooth_pipelined on n_slabs x-slabs at once (one per thread), bit for bit the same.

    Pass q on a plane depends on the planes within q + 1 of it at the start, so a slab runs
    the pipeline on itself and on the len(colours) - 1 - q planes beyond each end for pass q,
    reading the planes beyond its ends from a private copy of their starting values (taken by
    every slab before any slab writes) and writing its own planes only: after the last pass
    its own planes hold exactly what the one-slab pipeline leaves there.  The extra work is
    about len(colours)^2 / 2 planes per slab end (6 plane passes for 4 passes)."""
    nx = f_plane.shape[0]
    stages = len(colours)
    margin = stages
    n_slabs = max(1, min(n_slabs, nx))
    halos = np.empty((n_slabs, 2 * margin, p_pad.shape[1], p_pad.shape[2]), dtype=p_pad.dtype)
    for slab in prange(n_slabs):
        first, end = nx * slab // n_slabs, nx * (slab + 1) // n_slabs
        for h in range(margin):
            if first - margin + h >= 0:
                halos[slab, h] = p_pad[first - margin + h + 1]
            if end + h < nx:
                halos[slab, margin + h] = p_pad[end + h + 1]
    for slab in prange(n_slabs):
        first, end = nx * slab // n_slabs, nx * (slab + 1) // n_slabs
        halo = halos[slab]
        row = np.empty((p_pad.shape[1] - 2) * p_pad.shape[2], dtype=p_pad.dtype)
        for t in range(max(0, first - stages + 1), min(nx, end + stages - 1) + stages - 1):
            for q in range(stages):
                plane = t - q
                reach = stages - 1 - q
                if max(0, first - reach) <= plane < min(nx, end + reach):
                    _smooth_plane(_slab_plane(p_pad, halo, margin, first, end, plane - 1),
                                  _slab_plane(p_pad, halo, margin, first, end, plane),
                                  _slab_plane(p_pad, halo, margin, first, end, plane + 1),
                                  f_plane, wx_plane, wy_plane, wz_plane, diagonal, colours[q], plane, row)


def _diagonal(wx_plane, wy_plane, wz_plane, diagonal):
    """diagonal = sum of the six face weights of each cell (in the smoother's order), 1 in the
    ghost columns and rows (plane layout)."""
    nx = diagonal.shape[0]
    ny = diagonal.shape[1] - 2
    nz = diagonal.shape[2] - 2
    for i in prange(nx):
        for j in range(ny + 2):
            for k in range(nz + 2):
                if 1 <= j <= ny and 1 <= k <= nz:
                    diagonal[i, j, k] = (wx_plane[i + 1, j, k] + wx_plane[i, j, k] + wy_plane[i, j + 1, k]
                                         + wy_plane[i, j, k] + wz_plane[i, j, k + 1] + wz_plane[i, j, k])
                else:
                    diagonal[i, j, k] = 1.0


def plane_layout(f, wx, wy, wz):
    """The smoother's arrays from f (nx, ny, nz) and the face weights wx (nx+1, ny, nz),
    wy (nx, ny+1, nz), wz (nx, ny, nz+1): each x-plane padded to (ny+2, nz+2) like p_pad's, so
    that cell (i, j, k) and its faces share one flat index c = (j+1)(nz+2) + k+1 of a plane:
    f_plane[i, j+1, k+1] = f; wx_plane[i, j+1, k+1] = the x-face below cell i; wy_plane and
    wz_plane hold a cell's y- and z- faces at its own index and its + faces at the next cell's
    (the last + face in the ghost row/column).  Zeros elsewhere; also returns the diagonal.
    (The solver's levels hold their arrays this way and see the plain ones as views.)"""
    nx, ny, nz = f.shape
    dtype = np.result_type(f, wx)
    f_plane = np.zeros((nx, ny + 2, nz + 2), dtype=dtype)
    f_plane[:, 1:-1, 1:-1] = f
    weight_planes = weight_planes_of_shape((nx, ny, nz), dtype)
    for view, w in zip(plain_weights(weight_planes), (wx, wy, wz)):
        view[...] = w
    diagonal = np.empty_like(f_plane)
    SERIAL.diagonal(*weight_planes, diagonal)
    return (f_plane, *weight_planes, diagonal)


def weight_planes_of_shape(shape, dtype):
    """Zeroed face-weight arrays in the plane layout for a block of `shape` cells."""
    nx, ny, nz = shape
    return [np.zeros((nx + 1, ny + 2, nz + 2), dtype=dtype), np.zeros((nx, ny + 2, nz + 2), dtype=dtype),
            np.zeros((nx, ny + 2, nz + 2), dtype=dtype)]


def plain_weights(weight_planes):
    """The plain weights wx (nx+1, ny, nz), wy (nx, ny+1, nz), wz (nx, ny, nz+1) as views of the
    plane-layout ones (plane_layout)."""
    wx_plane, wy_plane, wz_plane = weight_planes
    return [wx_plane[:, 1:-1, 1:-1], wy_plane[:, 1:, 1:-1], wz_plane[:, 1:-1, 1:]]


def _residual_restrict(p_pad, f_plane, wx_plane, wy_plane, wz_plane, coarse, start_x, block_y, block_z):
    """coarse = sum of the residual f - K p over the fine cells of each coarse cell (the
    residual itself is never stored).

    Coarse cell ic covers fine x-planes start_x[ic] .. start_x[ic+1]-1; fine row j and
    column k belong to coarse block_y[j], block_z[k]. The block sum is P^T for the
    piecewise-constant prolongation P, so the coarse correction P K_c^-1 P^T is symmetric.
    The residual of each fine plane is summed in vectorised plane loops (plane layout, as in
    the smoother; the terms in _k_row's order), then added into its coarse cells; one coarse
    x-plane per thread.
    """
    ncx, ncy, ncz = coarse.shape
    ny = p_pad.shape[1] - 2
    s = p_pad.shape[2]
    nz = s - 2
    n = ny * s
    plane = (ny + 2) * s
    for ic in prange(ncx):
        row = np.empty(n, dtype=p_pad.dtype)
        for jc in range(ncy):
            for kc in range(ncz):
                coarse[ic, jc, kc] = 0.0
        for i in range(start_x[ic], start_x[ic + 1]):
            _plane_operator(row, p_pad, wx_plane, wy_plane, wz_plane, i)
            f = f_plane[i].reshape(plane)[s:s + n]
            for m in range(n):
                row[m] = f[m] - row[m]
            for j in range(ny):
                jc = block_y[j]
                first = j * s + 1
                for k in range(nz):
                    coarse[ic, jc, block_z[k]] += row[first + k]


@numba.njit(cache=True)
def _plane_flux_x(out, w_xp, p_c, p_xp, w_xm, p_xm):
    """out = the x+ and x- terms of K p over a plane (vectorised loop, like _plane_sum_x_y)."""
    for m in range(out.size):
        out[m] = w_xp[m] * (p_c[m] - p_xp[m]) + w_xm[m] * (p_c[m] - p_xm[m])


@numba.njit(cache=True)
def _plane_flux_add(out, w_yp, p_c, p_yp, w_ym, p_ym):
    """out += the y+ and y- terms of K p over a plane."""
    for m in range(out.size):
        out[m] = out[m] + w_yp[m] * (p_c[m] - p_yp[m]) + w_ym[m] * (p_c[m] - p_ym[m])


def _prolong_add(coarse_pad, fine_pad, block_x, block_y, block_z):
    """fine += P coarse on the interiors, P the piecewise-constant prolongation: fine cell
    (i, j, k) takes the value of coarse cell (block_x[i], block_y[j], block_z[k])."""
    nx = fine_pad.shape[0] - 2
    ny = fine_pad.shape[1] - 2
    nz = fine_pad.shape[2] - 2
    for i in prange(nx):
        ic = block_x[i] + 1
        for j in range(ny):
            jc = block_y[j] + 1
            for k in range(nz):
                fine_pad[i + 1, j + 1, k + 1] += coarse_pad[ic, jc, block_z[k] + 1]


def _cg_update(x_pad, r_pad, d_pad, kd_pad, alpha):
    """x += alpha d, r -= alpha K d over the whole padded arrays (r and K d are 0 on the ghosts,
    x's ghosts are never read); returns <r, r> of the updated residual."""
    x, r = x_pad.reshape(x_pad.size), r_pad.reshape(r_pad.size)
    d, kd = d_pad.reshape(d_pad.size), kd_pad.reshape(kd_pad.size)
    rr = 0.0
    for m in prange(x.size):
        x[m] += alpha * d[m]
        value = r[m] - alpha * kd[m]
        r[m] = value
        rr += value * value
    return rr


def _cg_direction(z_pad, d_pad, beta):
    """d = z + beta d over the whole padded arrays (d's ghosts are refilled before K d)."""
    z, d = z_pad.reshape(z_pad.size), d_pad.reshape(d_pad.size)
    for m in prange(d.size):
        d[m] = z[m] + beta * d[m]


def _dot_interior(r_pad, z_pad):
    """<r, z> over the interior cells: r is 0 on its ghosts, so over the whole padded arrays."""
    r, z = r_pad.reshape(r_pad.size), z_pad.reshape(z_pad.size)
    dot = 0.0
    for m in prange(r.size):
        dot += r[m] * z[m]
    return dot


def _face_weights(beta, fx, fy, fz, out):
    """out = beta * fx[i] fy[j] fz[k] on every face: the flux-form weight w_f = beta_f A_f / d_f
    as one product of 1-D factors (the face area's two widths and 1/d_f, zero at walls)."""
    nx, ny, nz = out.shape
    for i in prange(nx):
        for j in range(ny):
            a = fx[i] * fy[j]
            for k in range(nz):
                out[i, j, k] = beta[i, j, k] * (a * fz[k])


def _coarsen_faces(beta, first_x, end_x, block_y, block_z, scale_x, scale_y, scale_z, coarse):
    """coarse[I, J, K] = scale_x[I] scale_y[J] scale_z[K] * sum of beta over the fine faces that
    make up coarse face (I, J, K): x-indices first_x[I] .. end_x[I]-1, and the y and z indices
    j, k with block_y[j] == J, block_z[k] == K (-1: a fine face that is in no coarse face, the
    inner faces of a block along the faces' normal)."""
    ncx, ncy, ncz = coarse.shape
    ny = beta.shape[1]
    nz = beta.shape[2]
    for ic in prange(ncx):
        plane = coarse[ic]
        for jc in range(ncy):
            for kc in range(ncz):
                plane[jc, kc] = 0.0
        for i in range(first_x[ic], end_x[ic]):
            for j in range(ny):
                jc = block_y[j]
                if jc < 0:
                    continue
                for k in range(nz):
                    kc = block_z[k]
                    if kc >= 0:
                        plane[jc, kc] += beta[i, j, k]
        for jc in range(ncy):
            s = scale_x[ic] * scale_y[jc]
            for kc in range(ncz):
                plane[jc, kc] *= s * scale_z[kc]


_KERNELS = (
    "diagonal",
    "face_weights",
    "coarsen_faces",
    "neg_laplacian_dot",
    "residual",
    "smooth_colour",
    "smooth_pipelined_slabs",
    "residual_restrict",
    "prolong_add",
    "cg_update",
    "cg_direction",
    "dot_interior",
)


# The CG's reductions: scalar without it (measured).
_REASSOCIATING = ("cg_update", "dot_interior")
SERIAL = KernelSet(globals(), _KERNELS, parallel=False, reassociating=_REASSOCIATING)
PARALLEL = KernelSet(globals(), _KERNELS, parallel=True, reassociating=_REASSOCIATING)


# ---- plain-numpy twins (reference implementations; the tests compare against them) ----


def neg_laplacian_numpy(p_pad, wx, wy, wz):
    """K p by array slicing: the same sum over six faces as the numba kernels."""
    pc = p_pad[1:-1, 1:-1, 1:-1]
    return (
        wx[1:] * (pc - p_pad[2:, 1:-1, 1:-1])
        + wx[:-1] * (pc - p_pad[:-2, 1:-1, 1:-1])
        + wy[:, 1:] * (pc - p_pad[1:-1, 2:, 1:-1])
        + wy[:, :-1] * (pc - p_pad[1:-1, :-2, 1:-1])
        + wz[:, :, 1:] * (pc - p_pad[1:-1, 1:-1, 2:])
        + wz[:, :, :-1] * (pc - p_pad[1:-1, 1:-1, :-2])
    )


def smooth_colour_numpy(p_pad, f, wx, wy, wz, colour):
    """One colour pass by array operations: all cells of the colour at once (Jacobi on
    that colour, which equals Gauss-Seidel because same-coloured cells do not touch)."""
    nx, ny, nz = f.shape
    i, j, k = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij")
    mask = (i + j + k) % 2 == colour
    acc = (
        f
        + wx[1:] * p_pad[2:, 1:-1, 1:-1]
        + wx[:-1] * p_pad[:-2, 1:-1, 1:-1]
        + wy[:, 1:] * p_pad[1:-1, 2:, 1:-1]
        + wy[:, :-1] * p_pad[1:-1, :-2, 1:-1]
        + wz[:, :, 1:] * p_pad[1:-1, 1:-1, 2:]
        + wz[:, :, :-1] * p_pad[1:-1, 1:-1, :-2]
    )
    diagonal = wx[1:] + wx[:-1] + wy[:, 1:] + wy[:, :-1] + wz[:, :, 1:] + wz[:, :, :-1]
    interior = p_pad[1:-1, 1:-1, 1:-1]
    interior[mask] = (acc / diagonal)[mask]


def restrict_sum_numpy(fine, blocks):
    """Sum over the fine cells of each coarse cell; ``blocks`` = (block_x, block_y, block_z)
    maps each fine index to its coarse index (nondecreasing)."""
    out = fine
    for axis, block in enumerate(blocks):
        starts = np.flatnonzero(np.diff(block, prepend=-1))
        out = np.add.reduceat(out, starts, axis=axis)
    return out


def prolong_numpy(coarse, blocks):
    """Piecewise-constant prolongation: each coarse value copied to its fine cells."""
    return coarse[np.ix_(*blocks)]
