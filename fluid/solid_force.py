"""The fluid's force on the solid: the momentum the fluid step exchanged with the solid's faces.

Functions over padded arrays (grid.py index space): the numpy form of the solver's
solid-force stage, which runs their fused numba twin _step_kernels.solid_force_axis
(tests/fluid/test_step_kernels.py pins the two together).

The solver forces every face once, at the start of the step, to u_forced = (1 - b_f) u^n
+ b_f u_s,f, then lets advection, stress, gravity and pressure act (solver.py); b_f is the face
share of the hydrodynamic body (alpha_forced, at most the solid's share alpha_f; see below).
The body's momentum is the one-fluid momentum of its region (Kajishima et al. 2001).  Counting
the step from the rigid start u_s,f, the fluid gives the solid of each face

    g_f = b_f [ rho_f (u^{n+1} - u_s,f) / dt - rho_fluid,f g ] - (alpha_f - b_f) rho_fluid,f g
          + (s_f - b_f rho_f) (u^{n+1} - u^n) / dt
          + (b_f^n - b_f^{n-1}) rho_fluid,f (u^n - u_s,f) / dt,

s_f = rho_f - (1 - alpha_f) rho_fluid,f the solid's share of the face's density.

First term: the stress on the forced volume plus b_f rho_f (1 - b_f)(u^n - u_s,f) / dt, the
share of the forcing jump that the fluid part of a partly forced face gave up (the drag the
direct forcing exerts; Uhlmann 2005, eq. 12).  Its gravity part takes out the fluid's weight,
which the solver applies inside solid faces as well; the second term is the buoyancy of the
solid outside the forced body (the fluid's momentum there is not exchanged with the body: its
drag reaches the body through the forcing).  At rest in still water (u^{n+1} = u_s = 0)
g_f = -alpha_f rho_w g, the full solid's buoyancy, exactly.  For a fixed body in a steady stream
the sum is sum_f rho_f b_f u^n / dt, the momentum the forcing removes per step: the drag.

Third term: the fluid's momentum on a face is (1 - alpha_f) rho_fluid,f u, so the rest of the
face's momentum change over the step, s_f (u^{n+1} - u^n), is the solid's; the first term
books b_f rho_f of it.  The two differ only on partly solid faces of a body whose density
differs from the fluid's, in unsteady flow (tests/fluid/test_solid_force.py: a gravel block
pushed through water balances the water's momentum with it, not without).

Fourth term (moving bodies): between two steps the body's share of a face changes; the fluid it
newly covers had the face's velocity u^n, not the body's, and the forcing sets it to u_s,f
without that momentum reaching the body; the share it uncovers leaves with u^n, which the body
had given it.  Counting both as exchanged with the body is the discrete form of the rate of
change of the fluid momentum inside the body (Kempe & Froehlich 2012, J. Comput. Phys. 231,
3663: there rho_f d/dt of the integral of u over the particle, here the covered and uncovered
shares of each face).  It vanishes for a fixed body, for rigid co-motion (u^n = u_s) and at rest.
Without it ten Cate's E4 settling sphere (tests/cases/test_settling.py) settles too fast, by the
order of 10 % at 4 cells per diameter (forcing on the full sphere).

Hydrodynamic body: forcing every face the body touches, with the face mean of the cells'
fractions, makes it act larger than it is (at 8 cells per diameter, Cd 1.12 x and 1.28 x
Schiller-Naumann at Re 10 and 100 on the full sphere).  The coupling passes as alpha_forced the
fraction of the body with radius r - 0.3 h (Breugem 2012, J. Comput. Phys. 231, 4469: the same
retraction of the forcing for the same reason): 1.006 x and 1.160 x (tests/cases).

On cells: f_c = alpha_c (G_{f-} + G_{f+}) / 2 with G_f = g_f / alpha_f, whose sum over cells
equals sum_f g_f (summation by parts, alpha_f the face mean of alpha_c).  A face the body has
just left entirely (alpha_f^n = 0) has no cell to carry its uncovered share; it is dropped.
"""
import numpy as np

from .stencils import avg_fwd


def solid_face_force(velocity_end, velocity_start, dt_s, alpha_face, forced_face, forced_face_before,
                     u_solid_face, rho_face, rho_fluid_face, gravity_m_s2_component):
    """G_f = g_f / alpha_f (N/m^3 of solid on the face; 0 where alpha_f = 0) on one axis's faces.

    velocity_end: u^{n+1}; velocity_start: u^n before the forcing; alpha_face: the solid's
    share; forced_face: the share the forcing acted on (the hydrodynamic body, <= alpha_face);
    forced_face_before: that of the previous step (None: as now); rho_face: the mixture face
    density the step used; rho_fluid_face: the fluid phases' face density."""
    if not dt_s > 0:
        raise ValueError(f"dt_s must be > 0 (got {dt_s!r})")
    solid = alpha_face > 0
    solid_share_density = rho_face - (1.0 - alpha_face) * rho_fluid_face
    g_face = (forced_face * (rho_face * (velocity_end - u_solid_face) / dt_s - rho_fluid_face * gravity_m_s2_component)
              - (alpha_face - forced_face) * rho_fluid_face * gravity_m_s2_component
              + (solid_share_density - forced_face * rho_face) * (velocity_end - velocity_start) / dt_s)
    if forced_face_before is not None:
        g_face = g_face + (forced_face - forced_face_before) * rho_fluid_face * (velocity_start - u_solid_face) / dt_s
    return np.where(solid, g_face / np.where(solid, alpha_face, 1.0), 0.0)


def cell_force_density(alpha_cell, face_force, axis):
    """f_c = alpha_c (G_{f-} + G_{f+}) / 2 on the cells (padded), from G_f on `axis`'s faces."""
    return alpha_cell * avg_fwd(face_force, axis)
