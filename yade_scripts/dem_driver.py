"""The DEM as the coupled loop sees it (coupling/loop.py): read, hold loads, advance, grow, shrink.

`YadeDem` wraps a BodyBridge and the current YADE scene.  It advances YADE with a Python loop of
`O.step()`: `O.run(n, True)` polls with 40 ms sleeps (docs/yade.md), which would cost
more than the DEM steps themselves for small scenes.  The step size is set to exactly
duration_s / n_steps, so the DEM clock ends where the fluid's does.

Bodies enter (stones fed, fragments released) and leave (the outflow) between coupling steps with
`add_bodies` / `remove_bodies`; `geometry_version` is new after each change (unique in the
process), so that the loop and the ranks re-read the member geometry only when it changed.
"""
import itertools
import math
import time

import numpy as np

import yade_scripts  # noqa: F401  (OMP_NUM_THREADS before yade)
from yade import O
from yade.wrapper import NewtonIntegrator

from .bridge import BodyBridge

# Geometry versions are unique in the process, not per driver: a driver made anew (a scene
# reloaded at a checkpoint) must never repeat a version the loop has already seen, or the loop
# would keep the member geometry of the old driver's bodies.
_GEOMETRY_VERSIONS = itertools.count(1)


class YadeDem:
    """The bodies in `body_ids` (clumps or lone spheres) of the current scene.

    dt_max_s: the largest stable DEM step, a number or a callable giving it now (the invert's
    step is shorter while fragments are in the scene: abrasion.AbrasionEngine.stable_time_step_s);
    the loop takes ceil(dt_f / dt_max_s) substeps per fluid step.  after_step: callables run after
    every DEM step, in order (the abrasion engine's `step`).
    """

    def __init__(self, body_ids, dt_max_s, after_step=()):
        self.after_step = list(after_step)
        self._dt_limit = dt_max_s if callable(dt_max_s) else (lambda: dt_max_s)
        self.dt_max_s  # noqa: B018  (checks the limit now)
        self.bridge = BodyBridge()
        self.body_density_kg_m3 = np.zeros(0)
        self.geometry_version = next(_GEOMETRY_VERSIONS)
        self.after_step_wall_s = 0.0     # wall time spent in the after_step hooks
        self.add_bodies(body_ids)
        newton = [e for e in O.engines if isinstance(e, NewtonIntegrator)]
        if len(newton) != 1:
            raise ValueError(f"the scene must have exactly one NewtonIntegrator (found {len(newton)})")
        self.gravity_m_s2 = np.array(newton[0].gravity.__getinitargs__())

    @property
    def dt_max_s(self):
        dt = float(self._dt_limit())
        if not (dt > 0 and math.isfinite(dt)):
            raise ValueError(f"dt_max_s must be finite and > 0 (got {dt!r})")
        return dt

    @property
    def body_ids(self):
        return self.bridge.body_ids

    @property
    def member_body(self):
        return self.bridge.member_body

    @property
    def member_offset_m(self):
        return self.bridge.member_offset_m

    @property
    def member_radius_m(self):
        return self.bridge.member_radius_m

    def add_bodies(self, body_ids):
        """Bodies appended to the scene that the fluid must see from the next coupling step on."""
        body_ids = [int(b) for b in body_ids]
        if not body_ids:
            return
        known = set(self.bridge.body_ids)
        repeated = [b for b in body_ids if b in known]
        if repeated or len(set(body_ids)) != len(body_ids):
            raise ValueError(f"bodies {sorted(set(repeated) or body_ids)} are already coupled or repeated")
        for body_id in body_ids:
            # A body appended since the last step has no slot in YADE's force container yet, and a
            # permanent force set on it then fails the container's size assertion (2023.02a): a zero
            # force and a sync make the slot.
            O.forces.addF(body_id, (0.0, 0.0, 0.0))
            O.forces.f(body_id, sync=True)
        self.bridge.add(body_ids)
        self.body_density_kg_m3 = np.concatenate([self.body_density_kg_m3,
                                                  [_body_density(b) for b in body_ids]])
        self.geometry_version = next(_GEOMETRY_VERSIONS)

    def remove_bodies(self, body_ids):
        """Bodies that left (outflow, retired): the fluid no longer sees them; their held loads go."""
        gone = {int(b) for b in body_ids}
        if not gone:
            return
        unknown = gone.difference(self.bridge.body_ids)
        if unknown:
            raise ValueError(f"bodies {sorted(unknown)} are not coupled")
        keep = np.array([b not in gone for b in self.bridge.body_ids], dtype=bool)
        for body_id in gone:
            O.forces.setPermF(body_id, (0.0, 0.0, 0.0))
            O.forces.setPermT(body_id, (0.0, 0.0, 0.0))
        self.bridge.remove(gone)
        self.body_density_kg_m3 = self.body_density_kg_m3[keep]
        self.geometry_version = next(_GEOMETRY_VERSIONS)

    def read(self):
        return self.bridge.read()

    def apply_loads(self, force_n, torque_nm):
        self.bridge.apply_loads(force_n, torque_nm)

    def advance(self, duration_s, n_steps):
        """n_steps DEM steps of exactly duration_s / n_steps."""
        if int(n_steps) != n_steps or n_steps < 1:
            raise ValueError(f"n_steps must be an integer >= 1 (got {n_steps!r})")
        if not duration_s / n_steps <= self.dt_max_s * (1.0 + 1e-9):
            raise ValueError(f"duration_s / n_steps = {duration_s / n_steps:.3e} s exceeds dt_max_s {self.dt_max_s:.3e} s")
        O.dt = duration_s / n_steps
        step, hooks, clock = O.step, self.after_step, time.perf_counter
        hook_s = 0.0
        for _ in range(int(n_steps)):
            step()
            if hooks:
                started = clock()
                for hook in hooks:
                    hook()
                hook_s += clock() - started
        self.after_step_wall_s += hook_s


def _body_density(body_id):
    """Mass over volume of a lone sphere (a fragment keeps the concrete's mass under a stone's
    material), or the material density of a clump's members (which must agree: the clump's mass is
    then density times its member volume, as appendClumped without discretization sums it)."""
    body = O.bodies[body_id]
    if not body.isClump:
        return float(body.state.mass / (4.0 / 3.0 * math.pi * body.shape.radius ** 3))
    densities = {float(O.bodies[m].material.density) for m in body.shape.members}
    if len(densities) != 1:
        raise ValueError(f"clump {body_id} has members of several densities {sorted(densities)}")
    return densities.pop()
