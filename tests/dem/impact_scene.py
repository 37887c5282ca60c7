"""A stone dropped on the bonded invert: restitution and the load the hit sphere's bonds carry.

Used by tests/dem/test_invert_impact.py (the chosen design) and bench/invert_impact.py (the
designs compared).  The slab is 0.4 m x 0.4 m x 0.08 m of 0.02 m spheres, gravity off (so the
bonds carry only the impact), the stone a sphere dropped straight onto a top sphere near the middle.
Bonds are made unbreakable (sigma_t0 = 1e12 Pa) so the demand on them is seen whole.
"""
import math
from dataclasses import dataclass

import numpy as np

import yade_scripts  # noqa: F401  (OMP_NUM_THREADS before yade)
from yade import O
from yade_scripts import abrasion, invert_builder, materials

GRAVEL = materials.ContactMaterial(young_pa=1e8, poisson=0.25, friction_angle_rad=math.radians(30),
                                   density_kg_m3=2650.0, restitution=0.5)


@dataclass(frozen=True)
class Design:
    """How the invert is built: the concrete's Young's modulus (bond stiffness kn = E r), the inertia
    factor of its dynamic spheres, how many layers move, whether the stone-concrete dashpot is sized on
    the stone's mass (the abrasion engine does it), or a rigid bed (every sphere fixed)."""
    concrete_young_pa: float = 3e10
    inertia_factor: float = invert_builder.DEFAULT_INERTIA_FACTOR
    dynamic_layers: int = invert_builder.DEFAULT_DYNAMIC_LAYERS
    dashpot_on_stone_mass: bool = True
    rigid: bool = False


def drop(design, stone_diameter_m, speed_m_s):
    """Returns dict(e, bond_share, peak_contact_n, dt_s): e the normal restitution of the stone,
    bond_share the component of the vector sum of the hit sphere's bond forces that opposes the contact
    force, over the contact force, at the peak of the contact force."""
    O.reset()
    concrete = materials.ContactMaterial(young_pa=design.concrete_young_pa, poisson=0.2,
                                         friction_angle_rad=math.radians(35), density_kg_m3=2300.0)
    gravel_id = materials.add_gravel_material(GRAVEL)
    concrete_id = materials.add_concrete_material(concrete)
    materials.assemble_engines((0.0, 0.0, 0.0))
    section = invert_builder.InvertSection(bottom_width_m=0.4, depth_m=0.08, reach_length_m=0.4)
    inv = invert_builder.build_invert(section, 0.01, concrete_id, 1e12, concrete.friction_angle_rad,
                                      inertia_factor=design.inertia_factor,
                                      dynamic_layers=1 if design.rigid else design.dynamic_layers)
    if design.rigid:
        for k in np.flatnonzero(inv.dynamic).tolist():
            O.bodies[int(inv.ids[k])].dynamic = False
    top = np.flatnonzero(np.isclose(inv.centres_m[:, 2], inv.centres_m[:, 2].max()))
    hit = int(top[np.argmin(np.sum((inv.centres_m[top, :2] - [0.2, 0.0]) ** 2, axis=1))])
    hit_id = int(inv.ids[hit])
    r = 0.5 * stone_diameter_m
    c = inv.centres_m[hit]
    stone = materials.gravel_sphere((c[0], c[1], c[2] + 0.01 + r + 1e-9), r, gravel_id)
    O.bodies[stone].state.vel = (0.0, 0.0, -speed_m_s)
    O.dt = materials.dem_time_step_s(O.bodies[stone].state.mass, r, GRAVEL.young_pa, concrete.young_pa, 0.01,
                                     concrete.density_kg_m3, design.inertia_factor)
    engine = None
    if design.dashpot_on_stone_mass:
        engine = abrasion.AbrasionEngine(inv, abrasion.AbrasionParams(abrasion_coeff_m3_per_j=1e-30), gravel_id)
    bonds = [inv.bond_interactions[b] for b in inv.bonds_of([hit]).tolist()]
    touched, peak, share = False, 0.0, 0.0
    for _ in range(1_000_000):
        O.step()
        if engine is not None:
            engine.step()
        contact = O.interactions[hit_id, stone] if O.interactions.has(hit_id, stone) else None
        if contact is not None and contact.isReal:
            touched = True
            force_on_hit = -np.array(contact.phys.normalForce + contact.phys.shearForce)   # the hit sphere is id1
            size = np.linalg.norm(force_on_hit)
            if size > peak:
                peak = size
                on_hit = np.zeros(3)
                for bond in bonds:
                    f = np.array(bond.phys.normalForce + bond.phys.shearForce)
                    on_hit += f if bond.id2 == hit_id else -f
                share = -float(on_hit @ force_on_hit) / size ** 2
        elif touched and not any(i.isReal for i in O.interactions.withBody(stone)):
            break
    return dict(e=O.bodies[stone].state.vel[2] / speed_m_s, bond_share=share, peak_contact_n=peak, dt_s=O.dt)
