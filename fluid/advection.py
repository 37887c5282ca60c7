"""Advection: mass-consistent momentum transport and the VOF water fraction.

Momentum.  Each velocity component lives on its own faces; around each such face is a
staggered control volume (CV).  Following Rudman (1998, IJNMF 28) and Nangia, Patankar &
Bhalla (2019, JCP 390, "consistent mass and momentum transport"), the density on the same
faces is advected with the SAME limited fluxes as the momentum:

    rho_f^*      = rho_f      - dt * sum_a D_a( U_a * R[rho_f] )
    (rho u)_f^*  = (rho u)_f  - dt * sum_a D_a( U_a * R[rho_f] * R[u] )

with U_a the advecting velocity on the CV faces (averages of the divergence-free MAC
velocity, so the CV fluxes are divergence-free too), R[.] a limited upwind-biased
reconstruction and D_a the difference over the CV divided by the spacing.  u^* = (rho u)^*/rho^*
then carries a uniform velocity through a density jump of 1000 unchanged: the heavy side
cannot lend momentum to the light side, which is what keeps a free surface stable.

Reconstruction R: Koren's limiter (Koren 1993; kappa = 1/3 upwind-biased, third order where
smooth, TVD, so no new extrema) by default; 'central' (the unlimited average, second order)
for single-phase smooth-flow checks.

Water fraction.  Operator-split, one direction per sweep, after Weymouth & Yue (2010, JCP
229, 2853): with c = 1 where phi > 0.5 at the start of the step (held through the sweeps),

    phi <- phi - (F[m] - F[m-1]) + c * (nu[m] - nu[m-1]),    nu = u dt / h,

which keeps sum(phi) exact (the c-terms cancel against div u = 0 over the three sweeps)
and 0 <= phi <= 1 when every face flux F lies in [max(0, |nu| - (1 - phi_up)), min(|nu|, phi_up)]
and |nu| <= 1/2.  Where the upwind cell holds an interface that is monotone along the sweep,
the face flux is the WLIC blend (Yokoi 2007, JCP 226) F = w F_across + (1 - w) phi_up |nu|,
w = |n_a| / (|n_x| + |n_y| + |n_z|) from the central-difference normal n of phi in the upwind
cell: the flux across an interface facing the sweep, F_across, weighted by how much the
interface faces it, and the donor-cell flux (exact for an interface along the sweep) for the
rest.  F_across is THINC (Xiao, Honma & Kono 2005, IJNMF 48): inside the upwind cell phi is
the hyperbolic tangent 0.5 (1 + g tanh(beta (x - x_j))) whose mean is the cell value, and
F_across its integral over the part of the cell that crosses the face; except into an empty
(full) downwind cell, where it is the lower (upper) flux bound above, the donor-acceptor rule
of Hirt & Nichols (1981): no water enters an empty cell, and no air a full one, before the
interface reaches the face.  Every blend stays within the bounds.  Both corrections remove
spurious currents that the plain THINC flux drove in still water: water leaking into the air
above the interface (THINC's smooth profile reaches the upper face), and THINC switched on
along a flat surface by round-off differences between its cells (an anti-diffusion of the
surface height); tests/fluid/test_validation_slow.py has the measurements.  THINC was chosen
over directional PLIC because it is one closed-form 1D flux per face (no plane-cube volume
inversion), has exactly the flux bounds above, and keeps an interface within about two cells
with beta = 3.5.  The sweep order cycles x-y-z, y-z-x, z-x-y over steps to avoid a
directional bias.
"""
from dataclasses import dataclass

import numba
import numpy as np

from . import _step_kernels
from ._advection_kernels import koren_face_values
from .grid import CENTRE
from .registry import Registry
from .stencils import shift_up, shift_down, avg_fwd, avg_bwd, diff_bwd



@dataclass(frozen=True)
class Limiter:
    """A reconstruction R of the momentum transport: `face_values(q, u_cv, axis)` gives q on the CV
    faces (entry m between nodes m and m+1); `koren` selects the fused kernel's Koren branch
    (_step_kernels.momentum_stage), False its central average.  `order`: the spatial order the
    transport keeps with it on smooth fields (tests/fluid/test_convergence.py checks it)."""
    name: str
    order: int
    koren: bool
    face_values: object
    source: str


def _central_face_values(q, u_cv, axis):
    return 0.5 * (q + shift_up(q, axis))


LIMITERS = Registry("limiter", (
    Limiter("koren", 2, True, koren_face_values,
            "Koren (1993), 'A robust upwind discretization method for advection, diffusion and source "
            "terms', in Vreugdenhil & Koren (eds.), Numerical Methods for Advection-Diffusion Problems, "
            "Vieweg, 117-138: kappa = 1/3, TVD"),
    Limiter("central", 2, False, _central_face_values,
            "the unlimited mean of the two nodes (second-order central differencing; not TVD, for "
            "single-phase smooth-flow checks)"),
))


THINC_BETA = _step_kernels.THINC_BETA
THINC_EPS = _step_kernels.THINC_EPS


def face_velocity_on_cv(velocity, location, axis):
    """Velocity component `axis` on the CV faces of a field at `location`, indexed so that
    entry m sits between nodes m and m+1 along `axis`."""
    u_axis = velocity[axis]
    if location == axis:
        return avg_fwd(u_axis, axis)
    on_faces = u_axis if location is CENTRE else avg_bwd(u_axis, location)
    return shift_up(on_faces, axis)


def reconstruct(q, u_cv, axis, limiter_name):
    """Upwind-biased value of q on the CV faces (entry m between nodes m and m+1) by the
    registered limiter `limiter_name` (LIMITERS; Koren's is the numba kernel, twin of
    `koren_numpy`)."""
    return LIMITERS.entry(limiter_name).face_values(q, u_cv, axis)


def koren_numpy(q, u_cv, axis):
    """Koren: q_f = q_U + 0.5 * psi(r) * (q_D - q_U), r = (q_U - q_UU) / (q_D - q_U),
    psi = max(0, min(2r, (1 + 2r)/3, 2)); written without the division as
    s * max(0, min(2 a s, (|b| + 2 a s)/3, 2|b|)) with a = q_U - q_UU, b = q_D - q_U, s = sign(b).
    """
    q_next = shift_up(q, axis)
    positive = u_cv >= 0.0
    q_up = np.where(positive, q, q_next)
    q_upup = np.where(positive, shift_down(q, axis), shift_up(q_next, axis))
    q_down = np.where(positive, q_next, q)
    a = q_up - q_upup
    b = q_down - q_up
    s = np.sign(b)
    a_s = a * s
    psi_b = s * np.maximum(0.0, np.minimum(np.minimum(2.0 * a_s, (np.abs(b) + 2.0 * a_s) / 3.0),
                                           2.0 * np.abs(b)))
    return q_up + 0.5 * psi_b


def momentum_stage(velocity, rho_face, pressure, mu_cell, body_force, dt_s, spacing_m, limiter_name):
    """One forward-Euler momentum stage for the three components, fused in one numba kernel
    per component (_step_kernels.momentum_stage): the advection of (rho_f, rho_f u) below,
    plus dt times the viscous force (viscous.viscous_force with mu_cell), body_force (per
    component, N/m^3 on its faces) and -grad p.  Returns (rho_face_new, momentum_new), lists over components, padded arrays
    (only the interior is meaningful).  Numpy twin: transport_momentum + viscous_force."""
    koren = LIMITERS.entry(limiter_name).koren
    kernels = _step_kernels.kernels()
    inv_h = tuple(1.0 / float(h) for h in spacing_m)
    tau = {(0, 1): np.empty_like(mu_cell), (0, 2): np.empty_like(mu_cell), (1, 2): np.empty_like(mu_cell)}
    kernels.edge_stresses(*velocity, 1.0 / mu_cell, inv_h, tau[0, 1], tau[0, 2], tau[1, 2])
    units = [tuple(int(a == b) for b in range(3)) for a in range(3)]
    rho_new, momentum_new = [], []
    for c in range(3):
        b1, b2 = [b for b in range(3) if b != c]
        rho = np.empty_like(rho_face[c])
        momentum = np.empty_like(rho)
        kernels.momentum_stage(*velocity, velocity[c], rho_face[c], units[c],
                               tau[min(b1, c), max(b1, c)], units[b1], tau[min(b2, c), max(b2, c)], units[b2],
                               mu_cell, pressure, body_force[c], float(dt_s), inv_h, koren,
                               numba.get_num_threads() if kernels.parallel else 1, rho, momentum)
        rho_new.append(rho)
        momentum_new.append(momentum)
    return rho_new, momentum_new


def transport_momentum(velocity, rho_face, dt_s, spacing_m, limiter_name):
    """One forward-Euler advection of (rho_f, rho_f u) for the three components (the numpy
    twin of the advection part of momentum_stage).

    Returns (rho_face_new, momentum_new), lists over components, padded arrays (only the
    interior is meaningful)."""
    rho_new, momentum_new = [], []
    for component in range(3):
        rho = rho_face[component]
        u = velocity[component]
        d_rho = np.zeros_like(rho)
        d_mom = np.zeros_like(rho)
        for axis in range(3):
            u_cv = face_velocity_on_cv(velocity, component, axis)
            mass_flux = u_cv * reconstruct(rho, u_cv, axis, limiter_name)
            momentum_flux = mass_flux * reconstruct(u, u_cv, axis, limiter_name)
            d_rho += diff_bwd(mass_flux, axis) / spacing_m[axis]
            d_mom += diff_bwd(momentum_flux, axis) / spacing_m[axis]
        rho_new.append(rho - dt_s * d_rho)
        momentum_new.append(rho * u - dt_s * d_mom)
    return rho_new, momentum_new


def _log_cosh(z):
    z = np.abs(z)
    return z + np.log1p(np.exp(-2.0 * z)) - np.log(2.0)


def thinc_flux(phi_up, gamma, courant):
    """Fraction of a cell volume of water carried across a face by THINC (see module doc).

    phi_up: upwind cell value; gamma: +1 if phi rises in the flow direction through the
    upwind cell, -1 if it falls; courant: |u| dt / h in [0, 1/2].  Coordinates are in the
    flow direction, the face at x = 1, so the fluxed slab is [1 - courant, 1].
    """
    beta = THINC_BETA
    c = np.clip(phi_up, THINC_EPS, 1.0 - THINC_EPS)
    big_a = beta * gamma * (2.0 * c - 1.0)
    # x_j from mean(0.5 (1 + g tanh(beta (x - x_j)))) = c:  e^{2 beta x_j} = (e^b - e^A)/(e^A - e^-b)
    x_jump = np.log((np.exp(beta) - np.exp(big_a)) / (np.exp(big_a) - np.exp(-beta))) / (2.0 * beta)
    integral = 0.5 * (courant + gamma / beta * (_log_cosh(beta * (1.0 - x_jump))
                                                - _log_cosh(beta * (1.0 - courant - x_jump))))
    lower = np.maximum(0.0, courant - (1.0 - phi_up))
    upper = np.minimum(courant, phi_up)
    return np.clip(integral, lower, upper)


def vof_sweep(phi, full_indicator, u_axis, axis, dt_s, spacing_m):
    """One Weymouth-Yue directional sweep (the numba kernel _step_kernels.vof_sweep, twin
    of vof_sweep_numpy).  Returns (phi_new, water_flux, clipped) where water_flux[m] is the
    water volume fraction (of a cell) crossing face m+1 upwards (entries 1 .. n-3 along `axis`
    of the padded array; the outer ones are ghosts, set 0) and clipped the fraction of a cell
    that the clip to [0, 1] took away (negative: added), per cell (0 in the cells the sweep
    does not update)."""
    phi_new = np.empty_like(phi)
    flux = np.empty_like(phi)
    clipped = np.empty_like(phi)
    _step_kernels.kernels().vof_sweep(phi, full_indicator, u_axis, axis, float(dt_s), float(spacing_m[axis]),
                                      phi_new, flux, clipped)
    return phi_new, flux, clipped


def vof_sweep_numpy(phi, full_indicator, u_axis, axis, dt_s, spacing_m):
    """One Weymouth-Yue directional sweep by array operations (the twin of vof_sweep; returns
    the same three arrays)."""
    h = spacing_m[axis]
    courant_signed = shift_up(u_axis, axis) * dt_s / h  # entry m: face between cells m and m+1
    phi_next = shift_up(phi, axis)
    positive = courant_signed >= 0.0
    phi_up = np.where(positive, phi, phi_next)
    phi_before = np.where(positive, shift_down(phi, axis), shift_up(phi_next, axis))
    phi_after = np.where(positive, phi_next, phi)
    rising = (phi_after - phi_before)
    gamma = np.where(rising >= 0.0, 1.0, -1.0)
    monotone = (phi_after - phi_up) * (phi_up - phi_before) > 0.0
    interface = monotone & (phi_up > THINC_EPS) & (phi_up < 1.0 - THINC_EPS)
    courant = np.abs(courant_signed)
    into_empty = phi_after <= THINC_EPS
    into_full = phi_after >= 1.0 - THINC_EPS
    bounded = np.where(into_empty, np.maximum(0.0, courant - (1.0 - phi_up)), np.minimum(courant, phi_up))
    across = np.where(into_empty | into_full, bounded, thinc_flux(phi_up, gamma, courant))
    weight_here = normal_weight_numpy(phi, axis)
    weight = np.where(positive, weight_here, shift_up(weight_here, axis))
    donor = phi_up * courant
    flux = np.where(interface, weight * across + (1.0 - weight) * donor, donor)
    flux = np.sign(courant_signed) * flux
    phi_new = phi - diff_bwd(flux, axis) + full_indicator * diff_bwd(courant_signed, axis)
    bounded = np.clip(phi_new, 0.0, 1.0)
    return bounded, flux, phi_new - bounded


def normal_weight_numpy(phi, axis):
    """WLIC weight |n_axis| / (|n_x| + |n_y| + |n_z|) per cell, n the central-difference
    gradient of phi, the cells beyond the padded box taken as the cell itself (the twin of
    _step_kernels._normal_weight; NaN where phi is uniform around the cell, never used there)."""
    padded = np.pad(phi, 1, mode="edge")
    inner = tuple(slice(1, -1) for _ in range(3))
    gradients = []
    for a in range(3):
        up, down = list(inner), list(inner)
        up[a], down[a] = slice(2, None), slice(None, -2)
        gradients.append(np.abs(padded[tuple(up)] - padded[tuple(down)]))
    with np.errstate(invalid="ignore"):
        return gradients[axis] / (gradients[0] + gradients[1] + gradients[2])


def sweep_order(step_index):
    """Axis order of the split VOF sweeps at a step (cycled, Weymouth & Yue 2010)."""
    start = step_index % 3
    return [(start + k) % 3 for k in range(3)]
