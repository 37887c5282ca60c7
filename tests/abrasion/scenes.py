"""Small YADE scenes for the abrasion tests, built with the project's own parts: the invert
(invert_builder: stiff bonds, inertia factor, dynamic skin), its materials and engine list
(materials), stones of the gravel law, and the abrasion engine (stepped after every O.step()).

A reference, `BruteForce`, evaluates the definition naively: after every step, every
interaction between a sphere still in the invert and any other sphere, dE_n =
-F_n . 1/2 (dv_{n-1/2} + dv_{n+1/2}) dt (dv = v2c - v1c; on a contact's first step
dv_{n+1/2} for both), 0.5 beta dE to the concrete end.
"""
import math

import numpy as np

import yade_scripts  # noqa: F401  (sets OMP_NUM_THREADS before yade)
from yade import O
from yade_scripts import abrasion, invert_builder, materials

R_C = 0.01
GRAVEL = materials.ContactMaterial(young_pa=1e8, poisson=0.25, friction_angle_rad=math.radians(30),
                                   density_kg_m3=2650.0, restitution=0.5)
CONCRETE = materials.ContactMaterial(young_pa=3e10, poisson=0.2, friction_angle_rad=math.radians(35),
                                     density_kg_m3=2300.0)
PAPER = abrasion.AbrasionParams()   # C_w = 1.1e-7 m3/J, sigma_t0 = 2.7e6 Pa, beta = 4800


def slab(nx=8, ny=6, layers=4, gravity_m_s2=0.0, sigma_t0_pa=PAPER.tensile_strength0_pa, rigid=False,
         gravel=GRAVEL):
    """Reset the scene; a flat slab of nx x ny x layers spheres (surface z = 0, x from 0, y centred).
    rigid: every sphere fixed.  Returns (invert, gravel material id)."""
    O.reset()
    gravel_id = materials.add_gravel_material(gravel)
    concrete_id = materials.add_concrete_material(CONCRETE)
    materials.assemble_engines((0.0, 0.0, -gravity_m_s2))
    section = invert_builder.InvertSection(bottom_width_m=2 * R_C * ny, depth_m=2 * R_C * layers,
                                           reach_length_m=2 * R_C * nx)
    inv = invert_builder.build_invert(section, R_C, concrete_id, sigma_t0_pa, CONCRETE.friction_angle_rad)
    if rigid:
        for k in np.flatnonzero(inv.dynamic).tolist():
            O.bodies[int(inv.ids[k])].dynamic = False
        inv.dynamic[:] = False
    return inv, gravel_id


def stone(centre_m, radius_m, gravel_id, velocity_m_s=(0.0, 0.0, 0.0)):
    body_id = materials.gravel_sphere(centre_m, radius_m, gravel_id)
    O.bodies[body_id].state.vel = velocity_m_s
    return body_id


def time_steps_s(min_stone_radius_m, max_stone_radius_m):
    """(dt, dt with fragments) for lone-sphere stones of these radii on the slab."""
    radius = np.array([min_stone_radius_m, max_stone_radius_m])
    args = (GRAVEL.density_kg_m3 * 4 / 3 * math.pi * radius ** 3, radius, GRAVEL.young_pa, CONCRETE.young_pa, R_C,
            CONCRETE.density_kg_m3, invert_builder.DEFAULT_INERTIA_FACTOR)
    return materials.dem_time_step_s(*args), materials.dem_time_step_s(*args, with_fragments=True)


def engine(inv, gravel_id, params=PAPER, stone_radii_m=(0.02, 0.02), **kwargs):
    """The abrasion engine on `inv`, managing O.dt for stones of the given radii."""
    return abrasion.AbrasionEngine(inv, params, gravel_id, time_steps_s=time_steps_s(*stone_radii_m), **kwargs)


def run(eng, n_steps, reference=None):
    for _ in range(n_steps):
        O.step()
        if reference is not None:
            reference.step()
        eng.step()


def top_sphere_near(inv, x_m, y_m):
    top = np.flatnonzero(np.isclose(inv.centres_m[:, 2], inv.centres_m[:, 2].max()) & inv.present)
    return int(top[np.argmin((inv.centres_m[top, 0] - x_m) ** 2 + (inv.centres_m[top, 1] - y_m) ** 2)])


class BruteForce:
    """The definition evaluated on every interaction, every step (call step() after O.step() and
    before the engine's step, which may take worn spheres out)."""

    def __init__(self, inv, beta):
        self.inv = inv
        self.beta = beta
        self.index = {int(bid): k for k, bid in enumerate(inv.ids)}
        self.booked_j = 0.0
        self.lost_j = 0.0
        self.prev = {}

    def step(self):
        seen = {}
        half_dt = 0.5 * O.dt
        for inter in O.interactions:
            if not inter.isReal:
                continue
            k1, k2 = self.index.get(inter.id1), self.index.get(inter.id2)
            ends = [k for k in (k1, k2) if k is not None and self.inv.present[k]]
            if len(ends) != 1 or (k1 is not None and k2 is not None):
                continue          # not a moving body on a sphere still in the invert
            f = np.array(inter.phys.normalForce + inter.phys.shearForce)
            dv = np.array(inter.geom.incidentVel(inter, False))
            key = (inter.id1, inter.id2, inter.iterMadeReal)
            dv_prev = self.prev.get(key, dv)
            de = -half_dt * float(f @ (dv_prev + dv))
            self.lost_j += de
            self.booked_j += 0.5 * self.beta * de
            seen[key] = dv
        self.prev = seen
