"""Fused numba kernels of the fluid step (everything but the pressure solve).

Each kernel is one pass over padded arrays (grid.py index space, GHOST_LAYERS = 2) in place of
a chain of numpy shifts and temporaries; its numpy twin is kept where
tests/fluid/test_step_kernels.py compares the two.  Kernels read neighbours only from
the ghost layers (filled by GhostFiller: a halo exchange under MPI) and never look at
boundary conditions.  Entries a stencil cannot reach (the outer ghost layers) are written
as the numpy twin leaves them or with a finite placeholder; the ghost filler overwrites
them before anything reads them.

``SERIAL`` and ``PARALLEL`` hold every kernel compiled without and with numba threads
(``prange`` over the first axis); ``kernels()`` picks one by the thread count.
"""
import math

import numba
import numpy as np
from numba import prange

from ._advection_kernels import koren_value
from ._builds import KernelSet, threaded

THINC_BETA = 3.5
THINC_EPS = 1e-6  # cells closer than this to empty/full are donor-cell (THINC degenerates)
_LOG_2 = math.log(2.0)


@numba.njit(cache=True)
def _unit(axis):
    return (1 if axis == 0 else 0), (1 if axis == 1 else 0), (1 if axis == 2 else 0)


def _edge_stresses(u, v, w, inv_mu, inv_h, tau_xy, tau_xz, tau_yz):
    """Shear stress on the three families of cell edges (viscous.viscous_force), once per
    stage for the three components that use them:

        tau_ab[m] = mu_e (du_a/dx_b + du_b/dx_a),  a < b,
        mu_e = 4 / (1/mu[m] + 1/mu[m - e_a] + 1/mu[m - e_b] + 1/mu[m - e_a - e_b])

    (the harmonic mean of the four cells around the edge; the numpy twin's
    1 / avg_bwd(avg_bwd(1/mu, a), b) is the same number, its halvings being exact).  Nodes
    the stencil cannot reach (padded index 0 and the last one) are left 0."""
    n0, n1, n2 = inv_mu.shape
    ihx, ihy, ihz = inv_h
    for i in prange(n0):
        for j in range(n1):
            for k in range(n2):
                tau_xy[i, j, k] = 0.0
                tau_xz[i, j, k] = 0.0
                tau_yz[i, j, k] = 0.0
    for i in prange(1, n0 - 1):
        for j in range(1, n1 - 1):
            for k in range(1, n2 - 1):
                here = inv_mu[i, j, k]
                mu_xy = 4.0 / ((here + inv_mu[i - 1, j, k]) + (inv_mu[i, j - 1, k] + inv_mu[i - 1, j - 1, k]))
                mu_xz = 4.0 / ((here + inv_mu[i - 1, j, k]) + (inv_mu[i, j, k - 1] + inv_mu[i - 1, j, k - 1]))
                mu_yz = 4.0 / ((here + inv_mu[i, j - 1, k]) + (inv_mu[i, j, k - 1] + inv_mu[i, j - 1, k - 1]))
                tau_xy[i, j, k] = mu_xy * ((u[i, j, k] - u[i, j - 1, k]) * ihy + (v[i, j, k] - v[i - 1, j, k]) * ihx)
                tau_xz[i, j, k] = mu_xz * ((u[i, j, k] - u[i, j, k - 1]) * ihz + (w[i, j, k] - w[i - 1, j, k]) * ihx)
                tau_yz[i, j, k] = mu_yz * ((v[i, j, k] - v[i, j, k - 1]) * ihz + (w[i, j, k] - w[i, j - 1, k]) * ihy)


@numba.njit(cache=True)
def _cv_velocity_plane(out, u_a, u_a_back):
    """U_a = (u_a[m + e_a] + u_a[m + e_a - e_c]) / 2 over a flat run of nodes: the velocity
    on the CV face of component c between nodes m and m + e_a (advection.face_velocity_on_cv;
    for a = c the two terms are the same pair in the other order, the same sum).  The two
    views come offset by the caller."""
    for m in range(out.size):
        out[m] = 0.5 * (u_a[m] + u_a_back[m])


@numba.njit(cache=True, error_model="numpy")
def _flux_plane(out, carrier, u_cv, q_before, q0, q1, q_after, koren):
    """out = carrier * R[q] over a flat run of faces, R the upwind-biased value between nodes
    0 and 1 (upwind by the sign of u_cv; Koren, or the central mean): the mass flux with
    carrier u_cv and q = rho, the momentum flux with carrier the mass flux and q = u_c.  One
    store and six loads, all four nodes loaded and the upwind ones then selected: a loop LLVM
    vectorises (it does not when a load depends on the flow direction; error_model numpy: no
    zero check on the limiter's division by 3)."""
    if not koren:
        for m in range(out.size):
            out[m] = carrier[m] * (0.5 * (q0[m] + q1[m]))
        return
    for m in range(out.size):
        positive = u_cv[m] >= 0.0
        node_before, node_0, node_1, node_after = q_before[m], q0[m], q1[m], q_after[m]
        up = node_0 if positive else node_1
        upup = node_before if positive else node_after
        down = node_1 if positive else node_0
        out[m] = carrier[m] * koren_value(up, upup, down)


@numba.njit(cache=True)
def _flux_divergence_plane(out, x_up, x_low, y_up, y_low, z_up, z_low, ihx, ihy, ihz):
    """out = sum_a (flux_a on the node's upper CV face - on its lower one) / h_a."""
    for m in range(out.size):
        out[m] = ((x_up[m] - x_low[m]) * ihx + (y_up[m] - y_low[m]) * ihy) + (z_up[m] - z_low[m]) * ihz


@numba.njit(cache=True)
def _density_update_plane(out, rho, d_rho, dt_s):
    """out = rho - dt D(mass flux)."""
    for m in range(out.size):
        out[m] = rho[m] - dt_s * d_rho[m]


@numba.njit(cache=True)
def _normal_viscous_plane(out, mu_here, mu_down, u_up, u_here, u_down, ih_c):
    """out = D_c(2 mu du_c/dx_c): the normal-stress part of f_visc."""
    for m in range(out.size):
        normal_here = 2.0 * mu_here[m] * (u_up[m] - u_here[m]) * ih_c
        normal_down = 2.0 * mu_down[m] * (u_here[m] - u_down[m]) * ih_c
        out[m] = (normal_here - normal_down) * ih_c


@numba.njit(cache=True)
def _shear_viscous_plane(out, tau_1_up, tau_1, ih_b1, tau_2_up, tau_2, ih_b2):
    """out += D_b1(tau_c,b1) + D_b2(tau_c,b2): the shear-stress part of f_visc."""
    for m in range(out.size):
        out[m] = (out[m] + (tau_1_up[m] - tau_1[m]) * ih_b1) + (tau_2_up[m] - tau_2[m]) * ih_b2


@numba.njit(cache=True)
def _momentum_update_plane(out, rho, u_c, d_mom, f_visc, body_force, p_here, p_down, ih_c, dt_s):
    """out = rho u - dt D(momentum flux) + dt (f_visc + f_body - D_c p / h_c)."""
    for m in range(out.size):
        grad_p = (p_here[m] - p_down[m]) * ih_c
        out[m] = rho[m] * u_c[m] - dt_s * d_mom[m] + dt_s * (f_visc[m] + body_force[m] - grad_p)


@numba.njit(cache=True)
def _face_fluxes_plane(mass, mom, u_cv, rho, u_c, u_a, i, start, n, s, di, dj, dk, ci, cj, ck, koren):
    """Mass and momentum fluxes U_a R[rho] and U_a R[rho] R[u_c] (advection.transport_momentum)
    of the CV faces between node (i, c) and the node one step along axis a (offsets d = e_a),
    for the run of flat plane indices c = start .. start + n - 1, c = j S + k with S = the
    padded z-size s."""
    plane = rho.shape[1] * s
    shift = dj * s + dk          # flat offset of e_a within a plane
    back = cj * s + ck           # flat offset of e_c within a plane
    u_a_up = u_a[i + di].reshape(plane)
    u_a_back = u_a[i + di - ci].reshape(plane)
    _cv_velocity_plane(u_cv[:n], u_a_up[start + shift:start + shift + n],
                       u_a_back[start + shift - back:start + shift - back + n])
    _flux_plane(mass[:n], u_cv[:n], u_cv[:n], *_stencil_runs(rho, i, di, plane, start, shift, n), koren)
    _flux_plane(mom[:n], mass[:n], u_cv[:n], *_stencil_runs(u_c, i, di, plane, start, shift, n), koren)


@numba.njit(cache=True)
def _stencil_runs(q, i, di, plane, start, shift, n):
    """The runs of q at the nodes m - e_a, m, m + e_a, m + 2 e_a for the flat run
    start .. start + n - 1 of x-plane i (shift: the flat offset of e_a within a plane)."""
    return (q[i - di].reshape(plane)[start - shift:start - shift + n], q[i].reshape(plane)[start:start + n],
            q[i + di].reshape(plane)[start + shift:start + shift + n],
            q[i + 2 * di].reshape(plane)[start + 2 * shift:start + 2 * shift + n])


def _momentum_stage(u, v, w, u_c, rho, e_c, tau_1, e_b1, tau_2, e_b2, mu, pressure, body_force, dt_s,
                    inv_h, koren, chunks, rho_new, momentum_new):
    """One forward-Euler momentum stage of one component c (solver._stage_momentum):

        rho*     = rho - dt sum_a D_a(U_a R[rho])
        (rho u)* = rho u - dt sum_a D_a(U_a R[rho] R[u]) + dt (f_visc + f_body - D_c p / h_c)

    with f_visc = D_c(2 mu du_c/dx_c) + sum_{b != c} D_b(tau_cb) (viscous.viscous_force), on
    every node two layers inside the padded box; the outer layers get rho and rho u.  u_c is
    the component's velocity and e_c its unit offsets; tau_1, tau_2 the edge stresses
    (_edge_stresses) tau_cb of the two other axes b, whose unit offsets are e_b1, e_b2;
    inv_h the inverse spacings (differences are multiplied by them: the same to round-off
    as the numpy twin's division); chunks the number of x-slabs the nodes are split into
    (one per thread).  The array arguments come chosen by the caller: selecting arrays
    inside a kernel costs reference counting in its loops.

    Layout of the work: an x-plane at a time, each quantity summed over the plane's flat
    index c = j S + k (S the padded z-size) from node (2, 2) to node (n1 - 3, n2 - 3) in
    loops of one store and at most seven loads, which LLVM vectorises (the per-node form,
    with ~40 loads a node, stayed scalar: 5 % of the memory roofline).  The run includes the
    ghost columns k < 2 and k > n2 - 3 of the inner rows; their values are dropped and those
    entries rewritten with rho and rho u.  Each CV-face flux is computed once: the y and z
    fluxes of a plane as one run started a row (a node) early, so that the lower face of a
    node is the upper face of the run entry S (1) before; the x fluxes of the plane's upper
    faces are kept for the next plane."""
    ihx, ihy, ihz = inv_h
    ci, cj, ck = e_c
    ih_c = ihx * ci + ihy * cj + ihz * ck
    b1i, b1j, b1k = e_b1
    b2i, b2j, b2k = e_b2
    ih_b1 = ihx * b1i + ihy * b1j + ihz * b1k
    ih_b2 = ihx * b2i + ihy * b2j + ihz * b2k
    n0, n1, n2 = rho.shape
    s = n2
    plane = n1 * s
    start = 2 * s + 2                       # node (2, 2)
    n = (n1 - 3) * s + (n2 - 2) - start     # up to node (n1 - 3, n2 - 3)
    back_c = cj * s + ck
    back_1 = b1j * s + b1k
    back_2 = b2j * s + b2k
    # The outer planes and rows (and, below, the ghost columns of the inner rows): rho and rho u.
    for i in prange(n0):
        inner_plane = 2 <= i < n0 - 2
        for j in range(n1):
            if not (inner_plane and 2 <= j < n1 - 2):
                for k in range(n2):
                    rho_new[i, j, k] = rho[i, j, k]
                    momentum_new[i, j, k] = rho[i, j, k] * u_c[i, j, k]
    lo, hi = 2, n0 - 2
    n_chunks = max(1, min(chunks, hi - lo))
    for chunk in prange(n_chunks):
        i_start = lo + (hi - lo) * chunk // n_chunks
        i_end = lo + (hi - lo) * (chunk + 1) // n_chunks
        u_cv = np.empty(n + s)
        mass_x_low, mom_x_low = np.empty(n), np.empty(n)
        mass_x_up, mom_x_up = np.empty(n), np.empty(n)
        mass_y, mom_y = np.empty(n + s), np.empty(n + s)
        mass_z, mom_z = np.empty(n + 1), np.empty(n + 1)
        d_rho, d_mom, f_visc = np.empty(n), np.empty(n), np.empty(n)
        _face_fluxes_plane(mass_x_low, mom_x_low, u_cv, rho, u_c, u, i_start - 1, start, n, s, 1, 0, 0,
                           ci, cj, ck, koren)
        for i in range(i_start, i_end):
            _face_fluxes_plane(mass_x_up, mom_x_up, u_cv, rho, u_c, u, i, start, n, s, 1, 0, 0, ci, cj, ck, koren)
            _face_fluxes_plane(mass_y, mom_y, u_cv, rho, u_c, v, i, start - s, n + s, s, 0, 1, 0, ci, cj, ck, koren)
            _face_fluxes_plane(mass_z, mom_z, u_cv, rho, u_c, w, i, start - 1, n + 1, s, 0, 0, 1, ci, cj, ck, koren)
            rho_here = rho[i].reshape(plane)[start:start + n]
            u_here = u_c[i].reshape(plane)[start:start + n]
            _flux_divergence_plane(d_rho, mass_x_up, mass_x_low, mass_y[s:], mass_y[:n], mass_z[1:], mass_z[:n],
                                   ihx, ihy, ihz)
            _density_update_plane(rho_new[i].reshape(plane)[start:start + n], rho_here, d_rho, dt_s)
            _flux_divergence_plane(d_mom, mom_x_up, mom_x_low, mom_y[s:], mom_y[:n], mom_z[1:], mom_z[:n],
                                   ihx, ihy, ihz)
            u_down = u_c[i - ci].reshape(plane)
            mu_down = mu[i - ci].reshape(plane)
            _normal_viscous_plane(f_visc, mu[i].reshape(plane)[start:start + n],
                                  mu_down[start - back_c:start - back_c + n],
                                  u_c[i + ci].reshape(plane)[start + back_c:start + back_c + n], u_here,
                                  u_down[start - back_c:start - back_c + n], ih_c)
            tau_1_up = tau_1[i + b1i].reshape(plane)
            tau_2_up = tau_2[i + b2i].reshape(plane)
            _shear_viscous_plane(f_visc, tau_1_up[start + back_1:start + back_1 + n],
                                 tau_1[i].reshape(plane)[start:start + n], ih_b1,
                                 tau_2_up[start + back_2:start + back_2 + n],
                                 tau_2[i].reshape(plane)[start:start + n], ih_b2)
            p_down = pressure[i - ci].reshape(plane)
            _momentum_update_plane(momentum_new[i].reshape(plane)[start:start + n], rho_here, u_here, d_mom, f_visc,
                                   body_force[i].reshape(plane)[start:start + n],
                                   pressure[i].reshape(plane)[start:start + n],
                                   p_down[start - back_c:start - back_c + n], ih_c, dt_s)
            for j in range(2, n1 - 2):
                for k in (0, 1, n2 - 2, n2 - 1):
                    rho_new[i, j, k] = rho[i, j, k]
                    momentum_new[i, j, k] = rho[i, j, k] * u_c[i, j, k]
            mass_x_low, mass_x_up = mass_x_up, mass_x_low
            mom_x_low, mom_x_up = mom_x_up, mom_x_low


@numba.njit(cache=True)
def _log_cosh(z):
    z = abs(z)
    return z + math.log1p(math.exp(-2.0 * z)) - _LOG_2


@numba.njit(cache=True)
def thinc_value(phi_up, gamma, courant):
    """advection.thinc_flux for one face."""
    beta = THINC_BETA
    c = min(max(phi_up, THINC_EPS), 1.0 - THINC_EPS)
    big_a = beta * gamma * (2.0 * c - 1.0)
    x_jump = math.log((math.exp(beta) - math.exp(big_a)) / (math.exp(big_a) - math.exp(-beta))) / (2.0 * beta)
    integral = 0.5 * (courant + gamma / beta * (_log_cosh(beta * (1.0 - x_jump))
                                                - _log_cosh(beta * (1.0 - courant - x_jump))))
    lower = max(0.0, courant - (1.0 - phi_up))
    upper = min(courant, phi_up)
    return min(max(integral, lower), upper)


@numba.njit(cache=True)
def _normal_weight(phi, i, j, k, axis):
    """WLIC weight of `axis` in cell (i, j, k): |n_axis| / (|n_x| + |n_y| + |n_z|), n the
    central-difference gradient of phi (Yokoi 2007, JCP 226, 1985).  Neighbours beyond the
    padded box are taken from the cell itself (those cells are ghosts, refilled)."""
    n0, n1, n2 = phi.shape
    gx = abs(phi[min(i + 1, n0 - 1), j, k] - phi[max(i - 1, 0), j, k])
    gy = abs(phi[i, min(j + 1, n1 - 1), k] - phi[i, max(j - 1, 0), k])
    gz = abs(phi[i, j, min(k + 1, n2 - 1)] - phi[i, j, max(k - 1, 0)])
    g_axis = gx if axis == 0 else (gy if axis == 1 else gz)
    return g_axis / (gx + gy + gz)


def _vof_sweep(phi, full_indicator, u_axis, axis, dt_s, h, phi_new, flux, clipped):
    """One Weymouth-Yue sweep (advection.vof_sweep): flux[m] across the face between cells
    m and m+1 (where the upwind cell holds a monotone interface along the axis: the WLIC
    blend of the flux across that interface (THINC, or the donor-acceptor bound when the
    downwind cell is empty or full) with the donor-cell flux; donor cell elsewhere), then
    phi_new = clip(phi - D(flux) + c D(nu), 0, 1) and clipped = the unclipped value minus
    phi_new (> 0 where the clip removed water, < 0 where it added some, 0 elsewhere)."""
    n0, n1, n2 = phi.shape
    di, dj, dk = _unit(axis)
    n_axis = phi.shape[axis]
    for i in prange(n0):
        for j in range(n1):
            for k in range(n2):
                m = i if axis == 0 else (j if axis == 1 else k)
                if m < 1 or m > n_axis - 3:
                    flux[i, j, k] = 0.0
                    continue
                courant_signed = u_axis[i + di, j + dj, k + dk] * dt_s / h
                here = phi[i, j, k]
                after_face = phi[i + di, j + dj, k + dk]
                if courant_signed >= 0.0:
                    up, before, after = here, phi[i - di, j - dj, k - dk], after_face
                else:
                    up, before, after = after_face, phi[i + 2 * di, j + 2 * dj, k + 2 * dk], here
                courant = abs(courant_signed)
                donor = up * courant
                interface = (after - up) * (up - before) > 0.0 and THINC_EPS < up < 1.0 - THINC_EPS
                if not interface:
                    value = donor
                else:
                    if after <= THINC_EPS:          # into an empty cell: the donor-acceptor bound
                        across = max(0.0, courant - (1.0 - up))
                    elif after >= 1.0 - THINC_EPS:  # into a full cell
                        across = min(courant, up)
                    else:
                        gamma = 1.0 if after - before >= 0.0 else -1.0
                        across = thinc_value(up, gamma, courant)
                    if courant_signed >= 0.0:
                        weight = _normal_weight(phi, i, j, k, axis)
                    else:
                        weight = _normal_weight(phi, i + di, j + dj, k + dk, axis)
                    value = weight * across + (1.0 - weight) * donor
                if courant_signed > 0.0:
                    flux[i, j, k] = value
                elif courant_signed < 0.0:
                    flux[i, j, k] = -value
                else:
                    flux[i, j, k] = 0.0
    for i in prange(n0):
        for j in range(n1):
            for k in range(n2):
                m = i if axis == 0 else (j if axis == 1 else k)
                if m < 2 or m > n_axis - 3:
                    phi_new[i, j, k] = phi[i, j, k]
                    clipped[i, j, k] = 0.0
                    continue
                courant_jump = (u_axis[i + di, j + dj, k + dk] * dt_s / h - u_axis[i, j, k] * dt_s / h)
                value = (phi[i, j, k] - (flux[i, j, k] - flux[i - di, j - dj, k - dk])
                         + full_indicator[i, j, k] * courant_jump)
                bounded = min(max(value, 0.0), 1.0)
                phi_new[i, j, k] = bounded
                clipped[i, j, k] = value - bounded


def _face_means(rho, rho_fluid, axis, rho_face, rho_fluid_face):
    """The cell densities averaged onto the faces normal to `axis` (stencils.avg_bwd: padded
    index 0 along the axis, which has no lower cell, gets half its own cell's value, a ghost
    refilled before use)."""
    n0, n1, n2 = rho.shape
    di, dj, dk = _unit(axis)
    for i in prange(n0):
        for j in range(n1):
            for k in range(n2):
                if i - di < 0 or j - dj < 0 or k - dk < 0:
                    low, low_fluid = 0.0, 0.0
                else:
                    low, low_fluid = rho[i - di, j - dj, k - dk], rho_fluid[i - di, j - dj, k - dk]
                rho_face[i, j, k] = 0.5 * (rho[i, j, k] + low)
                rho_fluid_face[i, j, k] = 0.5 * (rho_fluid[i, j, k] + low_fluid)


def _stage_mean(rho_start, rho_stage, a, b_over_a, out):
    """out = a (rho_start + (b / a) rho_stage): the face density of a Shu-Osher stage
    a q^n + b q* (fluid/integrators.py); for a = b = 1/2 the Heun mean (rho^n + rho*) / 2."""
    n0, n1, n2 = out.shape
    for i in prange(n0):
        for j in range(n1):
            for k in range(n2):
                out[i, j, k] = a * (rho_start[i, j, k] + b_over_a * rho_stage[i, j, k])


def _stage_velocity(rho_start, u_start, momentum_stage, rho_end, a, b_over_a, out):
    """out = a (rho_start u_start + (b / a) (rho u)*) / rho_end: the velocity of a Shu-Osher
    stage, before its projection (rho_end from _stage_mean)."""
    n0, n1, n2 = out.shape
    for i in prange(n0):
        for j in range(n1):
            for k in range(n2):
                out[i, j, k] = (a * (rho_start[i, j, k] * u_start[i, j, k] + b_over_a * momentum_stage[i, j, k])
                                / rho_end[i, j, k])


def _non_finite_sum(q):
    """0 when every entry of q is finite, NaN otherwise (an inf or NaN times 0 is NaN): a
    reduction LLVM vectorises, unlike a test per entry with an early exit."""
    n0, n1, n2 = q.shape
    total = 0.0
    for i in prange(n0):
        for j in range(n1):
            for k in range(n2):
                total += 0.0 * q[i, j, k]
    return total


def _minimum(q):
    """The smallest entry of q (+inf for an empty array; NaN entries are skipped)."""
    n0, n1, n2 = q.shape
    smallest = math.inf
    for i in prange(n0):
        for j in range(n1):
            for k in range(n2):
                smallest = min(smallest, q[i, j, k])
    return smallest


def all_finite(q):
    """True when every entry of the 3-D array q is finite (one pass, no temporaries)."""
    return kernels().non_finite_sum(q) == 0.0


def _cell_properties(phi, alpha, rho_solid, rho_water, rho_air, mu_water, mu_air, mu_solid, rho, rho_fluid, mu):
    """Mixture rho, fluid-phase rho and mu per cell (solver module doc)."""
    n0, n1, n2 = phi.shape
    for i in prange(n0):
        for j in range(n1):
            for k in range(n2):
                p = phi[i, j, k]
                a = alpha[i, j, k]
                fluid = p * rho_water + (1.0 - p) * rho_air
                rho_fluid[i, j, k] = fluid
                rho[i, j, k] = a * rho_solid[i, j, k] + (1.0 - a) * fluid
                mu[i, j, k] = a * mu_solid + (1.0 - a) * (p * mu_water + (1.0 - p) * mu_air)


def _solid_on_faces(alpha, u_solid_axis, alpha_forced, axis, alpha_face, u_solid_face, forced_face):
    """Face means along axis of the cells' solid fractions and the alpha-weighted face mean
    of u_solid (solver._solid_on_faces); padded index 0 takes the last index as its lower
    neighbour, as np.roll did (a ghost, refilled before use)."""
    n0, n1, n2 = alpha.shape
    di, dj, dk = _unit(axis)
    for i in prange(n0):
        il = i - di if i - di >= 0 else n0 - 1
        for j in range(n1):
            jl = j - dj if j - dj >= 0 else n1 - 1
            for k in range(n2):
                kl = k - dk if k - dk >= 0 else n2 - 1
                alpha_low = alpha[il, jl, kl]
                alpha_here = alpha[i, j, k]
                weight = alpha_low + alpha_here
                alpha_face[i, j, k] = 0.5 * weight
                if weight > 0.0:
                    weighted = alpha_low * u_solid_axis[il, jl, kl] + alpha_here * u_solid_axis[i, j, k]
                    u_solid_face[i, j, k] = weighted / weight
                else:
                    u_solid_face[i, j, k] = 0.0
                forced_face[i, j, k] = 0.5 * (alpha_forced[il, jl, kl] + alpha_forced[i, j, k])


def _forcing(u_axis, forced_face, u_solid_face, out):
    """Direct forcing on one axis's faces: out = (1 - b_f) u + b_f u_s,f (solver._stage_forcing)."""
    n0, n1, n2 = u_axis.shape
    for i in prange(n0):
        for j in range(n1):
            for k in range(n2):
                b = forced_face[i, j, k]
                out[i, j, k] = (1.0 - b) * u_axis[i, j, k] + b * u_solid_face[i, j, k]


def _solid_force_axis(alpha_cell, velocity_end, velocity_start, dt_s, alpha_face, forced_face, forced_before,
                      has_before, u_solid_face, rho_face, rho_fluid_face, gravity, axis, out):
    """solid_force.cell_force_density of solid_force.solid_face_force on one axis, in one
    pass: out[cell] = alpha_c (G[m] + G[m + e_axis]) / 2 for the cells two layers inside
    the padded box (the outer layers are 0), G the face force per solid volume."""
    n0, n1, n2 = alpha_cell.shape
    di, dj, dk = _unit(axis)
    for i in prange(n0):
        for j in range(n1):
            for k in range(n2):
                out[i, j, k] = 0.0
    for i in prange(2, n0 - 2):
        for j in range(2, n1 - 2):
            for k in range(2, n2 - 2):
                here = _face_force(velocity_end, velocity_start, dt_s, alpha_face, forced_face, forced_before,
                                   has_before, u_solid_face, rho_face, rho_fluid_face, gravity, i, j, k)
                up = _face_force(velocity_end, velocity_start, dt_s, alpha_face, forced_face, forced_before,
                                 has_before, u_solid_face, rho_face, rho_fluid_face, gravity, i + di, j + dj, k + dk)
                out[i, j, k] = alpha_cell[i, j, k] * (0.5 * (here + up))


@numba.njit(cache=True)
def _face_force(velocity_end, velocity_start, dt_s, alpha_face, forced_face, forced_before, has_before,
                u_solid_face, rho_face, rho_fluid_face, gravity, i, j, k):
    """G_f = g_f / alpha_f at face m (solid_force.solid_face_force), 0 where alpha_f = 0."""
    alpha = alpha_face[i, j, k]
    if not alpha > 0.0:
        return 0.0
    forced = forced_face[i, j, k]
    u_s = u_solid_face[i, j, k]
    rho_fluid = rho_fluid_face[i, j, k]
    rho = rho_face[i, j, k]
    g_face = (forced * (rho * (velocity_end[i, j, k] - u_s) / dt_s - rho_fluid * gravity)
              - (alpha - forced) * rho_fluid * gravity
              + (rho - (1.0 - alpha) * rho_fluid - forced * rho) * (velocity_end[i, j, k] - velocity_start[i, j, k]) / dt_s)
    if has_before:
        g_face = g_face + (forced - forced_before[i, j, k]) * rho_fluid * (velocity_start[i, j, k] - u_s) / dt_s
    return g_face / alpha


def _divergence(u, v, w, hx, hy, hz, out):
    """out[m] = sum_a (u_a[m + e_a] - u_a[m]) / h_a on the cells below the last padded
    layer (which is left 0), as solver._divergence."""
    n0, n1, n2 = u.shape
    for i in prange(n0):
        for j in range(n1):
            for k in range(n2):
                out[i, j, k] = 0.0
    for i in prange(n0 - 1):
        for j in range(n1 - 1):
            for k in range(n2 - 1):
                out[i, j, k] = ((u[i + 1, j, k] - u[i, j, k]) / hx + (v[i, j + 1, k] - v[i, j, k]) / hy
                                + (w[i, j, k + 1] - w[i, j, k]) / hz)


def _project_axis(u_axis, rho_face, dp, dt_s, h, axis, out):
    """out = u - dt / rho_f * (dp[m] - dp[m - e_axis]) / h (solver._stage_projection); padded
    index 0 along the axis has no lower cell and keeps u (a ghost, refilled)."""
    n0, n1, n2 = u_axis.shape
    di, dj, dk = _unit(axis)
    for i in prange(n0):
        for j in range(n1):
            for k in range(n2):
                if i - di < 0 or j - dj < 0 or k - dk < 0:
                    out[i, j, k] = u_axis[i, j, k] - dt_s / rho_face[i, j, k] * dp[i, j, k] / h
                else:
                    out[i, j, k] = (u_axis[i, j, k]
                                    - dt_s / rho_face[i, j, k] * (dp[i, j, k] - dp[i - di, j - dj, k - dk]) / h)


def _stable_dt_rates(u, v, w, forced_x, forced_y, forced_z, solid_x, solid_y, solid_z, mu, rho, hx, hy, hz,
                     rate, nu):
    """Per interior cell (rate, nu are (nx, ny, nz)): the advective rate sum_a max(|U_a| at
    the lower face, at the upper face) / h_a with U the face velocity after the step-start
    forcing, and the largest kinematic viscosity its momentum sees: mu/rho of the cell and,
    over its three lower faces, max(mu of the two cells) / (mean rho of the two cells)
    (solver.stable_dt_s)."""
    nx, ny, nz = rate.shape
    for i in prange(nx):
        for j in range(ny):
            for k in range(nz):
                a, b, c = i + 2, j + 2, k + 2
                total = 0.0
                low = abs((1.0 - forced_x[a, b, c]) * u[a, b, c] + forced_x[a, b, c] * solid_x[a, b, c])
                high = abs((1.0 - forced_x[a + 1, b, c]) * u[a + 1, b, c] + forced_x[a + 1, b, c] * solid_x[a + 1, b, c])
                total += max(low, high) / hx
                low = abs((1.0 - forced_y[a, b, c]) * v[a, b, c] + forced_y[a, b, c] * solid_y[a, b, c])
                high = abs((1.0 - forced_y[a, b + 1, c]) * v[a, b + 1, c] + forced_y[a, b + 1, c] * solid_y[a, b + 1, c])
                total += max(low, high) / hy
                low = abs((1.0 - forced_z[a, b, c]) * w[a, b, c] + forced_z[a, b, c] * solid_z[a, b, c])
                high = abs((1.0 - forced_z[a, b, c + 1]) * w[a, b, c + 1] + forced_z[a, b, c + 1] * solid_z[a, b, c + 1])
                total += max(low, high) / hz
                rate[i, j, k] = total
                mu_here = mu[a, b, c]
                rho_here = rho[a, b, c]
                value = mu_here / rho_here
                value = max(value, max(mu_here, mu[a - 1, b, c]) / (0.5 * (rho_here + rho[a - 1, b, c])))
                value = max(value, max(mu_here, mu[a, b - 1, c]) / (0.5 * (rho_here + rho[a, b - 1, c])))
                value = max(value, max(mu_here, mu[a, b, c - 1]) / (0.5 * (rho_here + rho[a, b, c - 1])))
                nu[i, j, k] = value


_KERNELS = ("edge_stresses", "momentum_stage", "vof_sweep", "face_means", "stage_mean", "stage_velocity",
            "non_finite_sum", "minimum", "cell_properties", "solid_on_faces", "forcing", "solid_force_axis",
            "divergence", "project_axis", "stable_dt_rates")
_REASSOCIATING = ("non_finite_sum",)
SERIAL = KernelSet(globals(), _KERNELS, parallel=False, reassociating=_REASSOCIATING)
PARALLEL = KernelSet(globals(), _KERNELS, parallel=True, reassociating=_REASSOCIATING)


def kernels():
    """The build for the current numba thread count."""
    return PARALLEL if threaded() else SERIAL
