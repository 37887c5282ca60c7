"""Stones carried by water in the DEM-only cases, and what the cases write of them.

`WaterPull` stands in for the water where the fluid is not computed: on every free body (a
stone's clump, a lone stone, a fragment) a quadratic drag towards the water's velocity and the
buoyancy of its volume,
    F = 1/2 rho_w C_d A |u_w - v| (u_w - v)  -  rho_w V g,
with A the frontal area of the sphere of the body's volume and C_d = 0.4 (the standard drag curve of
a sphere is near 0.4-0.5 over Re 1e3-2e5, where gravel in a torrent lies).
It is held as a permanent force (the body's only one) and refreshed every `update_every_steps`.
"""
import math

import numpy as np

from yade import O

DRAG_COEFFICIENT_SPHERE = 0.4


class WaterPull:
    """Drag towards water_velocity_m_s and buoyancy on the bodies `body_ids` (add and drop them as
    they come and go).  gravity_m_s2: the scene's gravity vector."""

    def __init__(self, water_velocity_m_s, water_density_kg_m3, gravity_m_s2, update_every_steps=20,
                 drag_coefficient=DRAG_COEFFICIENT_SPHERE):
        self.water_velocity_m_s = np.asarray(water_velocity_m_s, dtype=float)
        self.water_density_kg_m3 = float(water_density_kg_m3)
        self.gravity_m_s2 = np.asarray(gravity_m_s2, dtype=float)
        self.update_every_steps = int(update_every_steps)
        self.drag_coefficient = float(drag_coefficient)
        self._bodies = {}           # body id -> (state, frontal area m2, volume m3)
        self._steps = 0

    def add(self, body_id, solid_density_kg_m3):
        # A body appended since the last step has no slot in YADE's force container yet, and a
        # permanent force set on it then fails the container's size assertion (2023.02a): a zero force
        # and a sync make the slot.
        O.forces.addF(body_id, (0.0, 0.0, 0.0))
        O.forces.f(body_id, sync=True)
        state = O.bodies[body_id].state
        volume = state.mass / solid_density_kg_m3
        diameter = (6.0 * volume / math.pi) ** (1.0 / 3.0)
        self._bodies[body_id] = (state, 0.25 * math.pi * diameter ** 2, volume)
        self._apply([body_id])

    def drop(self, body_ids):
        for body_id in body_ids:
            self._bodies.pop(body_id, None)

    def step(self):
        """Call after every DEM step."""
        self._steps += 1
        if self._steps % self.update_every_steps == 0:
            self._apply(list(self._bodies))

    def _apply(self, body_ids):
        rho, cd = self.water_density_kg_m3, self.drag_coefficient
        for body_id in body_ids:
            state, area, volume = self._bodies[body_id]
            relative = self.water_velocity_m_s - np.array(state.vel.__getinitargs__())
            force = 0.5 * rho * cd * area * np.linalg.norm(relative) * relative - rho * volume * self.gravity_m_s2
            O.forces.setPermF(body_id, tuple(force.tolist()))


def stone_frame(clump_ids):
    """Member spheres of the stones: centres, radii, and per member its stone's velocity and id."""
    centres, radii, velocity, clump = [], [], [], []
    for clump_id in clump_ids:
        body = O.bodies[clump_id]
        members = body.shape.members if body.isClump else {clump_id: None}
        for member_id in members:
            member = O.bodies[member_id]
            centres.append(member.state.pos.__getinitargs__())
            radii.append(member.shape.radius)
            velocity.append(body.state.vel.__getinitargs__())
            clump.append(clump_id)
    return (np.array(centres).reshape(-1, 3), np.array(radii),
            {"velocity_m_s": np.array(velocity).reshape(-1, 3), "clump_id": np.array(clump, dtype=np.int64)})


def concrete_frame(engine):
    """The concrete spheres still in the invert, with their fracture rate and booked energy."""
    inv = engine.invert
    here = np.flatnonzero(inv.present)
    centres = np.array([O.bodies[int(i)].state.pos.__getinitargs__() for i in inv.ids[here]]).reshape(-1, 3)
    return centres, np.full(len(here), inv.radius_m), {
        "gamma_f": engine.gamma_f()[here], "booked_energy_j": engine.booked_energy_j[here],
        "dynamic": inv.dynamic[here].astype(np.int64)}


def kinetic_energy_j(body_ids):
    """Translational plus rotational kinetic energy of the given bodies."""
    energy = 0.0
    for body_id in body_ids:
        s = O.bodies[body_id].state
        w_local = s.ori.conjugate() * s.angVel
        energy += 0.5 * s.mass * s.vel.squaredNorm() + 0.5 * sum(s.inertia[i] * w_local[i] ** 2 for i in range(3))
    return energy
