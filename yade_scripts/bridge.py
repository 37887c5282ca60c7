"""The one small bridge between YADE and numpy: body state out, fluid loads in.

The coupling sees rigid bodies as arrays (coupling never imports YADE):
    centre_m (B,3), orientation_wxyz (B,4), velocity_m_s (B,3), angular_velocity_rad_s (B,3)
and their member spheres as
    member_body (M,) index into the bodies, member_offset_m (M,3) in the body's principal frame,
    member_radius_m (M,).
A body is a gravel clump (its members) or a lone sphere (a concrete sphere, a free fragment:
one member at offset 0).

Reading uses cached `State` wrappers (they hold shared pointers, so they stay valid) and
`__getinitargs__`, the fastest way out of minieigen (about 1.1 ms per 1000
bodies).  Loads are written with `O.forces.setPermF/setPermT`, held over the DEM substeps at no
measurable cost per step; they are not saved by `O.save` and are lost by `O.forces.reset()`, so
the coupled loop writes them every coupling step.
"""
from dataclasses import dataclass

import numpy as np

import yade_scripts  # noqa: F401  (OMP_NUM_THREADS before yade)
from yade import O


@dataclass
class BodyArrays:
    centre_m: np.ndarray
    orientation_wxyz: np.ndarray
    velocity_m_s: np.ndarray
    angular_velocity_rad_s: np.ndarray


class BodyBridge:
    """The bodies the fluid sees, in a fixed order (`body_ids`), with their member spheres."""

    def __init__(self, body_ids=()):
        self.body_ids = []
        self._states = []
        self.member_body = np.zeros(0, dtype=np.int64)
        self.member_offset_m = np.zeros((0, 3))
        self.member_radius_m = np.zeros(0)
        self.add(body_ids)

    @property
    def count(self):
        return len(self.body_ids)

    def add(self, body_ids):
        """Append bodies (clump ids or lone sphere ids); member geometry is read once here."""
        bodies, offsets, radii = [], [], []
        for body_id in body_ids:
            body = O.bodies[body_id]
            index = len(self.body_ids)
            if body.isClump:
                for member_id, (rel_pos, _rel_ori) in sorted(body.shape.members.items()):
                    bodies.append(index)
                    offsets.append(rel_pos.__getinitargs__())
                    radii.append(O.bodies[member_id].shape.radius)
            else:
                bodies.append(index)
                offsets.append((0.0, 0.0, 0.0))
                radii.append(body.shape.radius)
            self.body_ids.append(body_id)
            self._states.append(body.state)
        if bodies:
            self.member_body = np.concatenate([self.member_body, np.array(bodies, dtype=np.int64)])
            self.member_offset_m = np.concatenate([self.member_offset_m, np.array(offsets, dtype=float)])
            self.member_radius_m = np.concatenate([self.member_radius_m, np.array(radii, dtype=float)])

    def remove(self, body_ids):
        """Drop bodies (e.g. gravel that left the reach); the order of the others is kept."""
        gone = set(body_ids)
        keep = np.array([b not in gone for b in self.body_ids], dtype=bool)
        new_index = np.cumsum(keep) - 1
        member_keep = keep[self.member_body]
        self.member_body = new_index[self.member_body[member_keep]]
        self.member_offset_m = self.member_offset_m[member_keep]
        self.member_radius_m = self.member_radius_m[member_keep]
        self.body_ids = [b for b, k in zip(self.body_ids, keep) if k]
        self._states = [s for s, k in zip(self._states, keep) if k]

    def read(self):
        """Current state of every body, as arrays in `body_ids` order."""
        flat = []
        for state in self._states:
            flat += state.pos.__getinitargs__()
            flat += state.ori.__getinitargs__()          # (w, x, y, z)
            flat += state.vel.__getinitargs__()
            flat += state.angVel.__getinitargs__()
        table = np.array(flat, dtype=float).reshape(-1, 13)
        return BodyArrays(table[:, 0:3], table[:, 3:7], table[:, 7:10], table[:, 10:13])

    def apply_loads(self, force_n, torque_nm):
        """Hold these fluid loads on the bodies over the coming DEM substeps."""
        forces = O.forces
        for body_id, force, torque in zip(self.body_ids, np.asarray(force_n).tolist(),
                                          np.asarray(torque_nm).tolist()):
            forces.setPermF(body_id, force)
            forces.setPermT(body_id, torque)
