"""The DEM as the coupled loop sees it (coupling/loop.py): read, hold loads, advance.

`YadeDem` wraps a BodyBridge and the current YADE scene.  It advances YADE with a Python loop of
`O.step()`: `O.run(n, True)` polls with 40 ms sleeps (docs/yade.md), which would cost
more than the DEM steps themselves for small scenes.  The step size is set to exactly
duration_s / n_steps, so the DEM clock ends where the fluid's does.
"""
import math

import numpy as np

import yade_scripts  # noqa: F401  (OMP_NUM_THREADS before yade)
from yade import O
from yade.wrapper import NewtonIntegrator

from .bridge import BodyBridge


class YadeDem:
    """The bodies in `body_ids` (clumps or lone spheres) of the current scene.

    dt_max_s: the largest stable DEM step (e.g. a fraction of utils.PWaveTimeStep()); the
    loop takes ceil(dt_f / dt_max_s) substeps per fluid step.  after_step: callables run after
    every DEM step, in order (the abrasion engine's `step`).
    """

    def __init__(self, body_ids, dt_max_s, after_step=()):
        self.after_step = list(after_step)
        if not (dt_max_s > 0 and math.isfinite(dt_max_s)):
            raise ValueError(f"dt_max_s must be finite and > 0 (got {dt_max_s!r})")
        self.bridge = BodyBridge(body_ids)
        self.dt_max_s = float(dt_max_s)
        self.body_density_kg_m3 = np.array([_body_density(b) for b in self.bridge.body_ids])
        newton = [e for e in O.engines if isinstance(e, NewtonIntegrator)]
        if len(newton) != 1:
            raise ValueError(f"the scene must have exactly one NewtonIntegrator (found {len(newton)})")
        self.gravity_m_s2 = np.array(newton[0].gravity.__getinitargs__())

    @property
    def member_body(self):
        return self.bridge.member_body

    @property
    def member_offset_m(self):
        return self.bridge.member_offset_m

    @property
    def member_radius_m(self):
        return self.bridge.member_radius_m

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
        step, hooks = O.step, self.after_step
        for _ in range(int(n_steps)):
            step()
            for hook in hooks:
                hook()


def _body_density(body_id):
    """Material density of a lone sphere, or of a clump's members (which must agree: the clump's
    mass is then density times its member volume, as appendClumped without discretization sums it)."""
    body = O.bodies[body_id]
    if not body.isClump:
        return float(body.material.density)
    densities = {float(O.bodies[m].material.density) for m in body.shape.members}
    if len(densities) != 1:
        raise ValueError(f"clump {body_id} has members of several densities {sorted(densities)}")
    return densities.pop()
