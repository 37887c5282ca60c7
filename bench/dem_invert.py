"""Build time, sphere / bond counts and DEM cost of the default reach's invert (cases/invert.py's
section: 1 m long, 0.6 m bottom, 30 deg slopes rising 0.1 m, 0.1 m of concrete) with 50 clumps on it.

Run:  OMP_NUM_THREADS=1 /usr/bin/python3 bench/dem_invert.py [DYNAMIC_LAYERS ...]   (a minute each)
One block per number of dynamic layers (default: 2, the project's, and 99, every sphere above the
foundation dynamic: what the skin saves at equal depth).  Prints figures only.
"""
import math
import sys
import time

import numpy as np

from yade_scripts import abrasion, gravel, invert_builder, materials
from yade import O
from fluid.constants import GRAVITY_M_S2

CONCRETE = materials.ContactMaterial(young_pa=3e10, poisson=0.2, friction_angle_rad=math.radians(35),
                                     density_kg_m3=2300.0)
GRAVEL = materials.ContactMaterial(young_pa=1e8, poisson=0.25, friction_angle_rad=math.radians(30),
                                   density_kg_m3=2650.0, restitution=0.5)
RADIUS_M = 0.01
N_CLUMPS = 50
N_STEPS = 1000   # warm-up, then as many timed, twice


def lower_onto_bed(created, concrete_centres_m, concrete_radius_m, gap_m):
    """Move each clump straight down until one of its members is gap_m from touching a concrete sphere,
    unless that would make it overlap a clump already lowered; returns how many were lowered.

    Member (p, R) above concrete sphere c touches after a drop d = (p_z - c_z) - sqrt((R + r)^2 - h^2),
    h the horizontal distance (only spheres with h < R + r can be hit)."""
    placed = []
    count = 0
    for clump_id, member_ids in sorted(created, key=lambda c: min(O.bodies[m].state.pos[2] for m in c[1])):
        pos = np.array([list(O.bodies[m].state.pos) for m in member_ids])
        rad = np.array([O.bodies[m].shape.radius for m in member_ids])
        h2 = np.sum((pos[:, None, :2] - concrete_centres_m[None, :, :2]) ** 2, axis=2)
        reach2 = (rad[:, None] + concrete_radius_m) ** 2
        below = h2 < reach2
        drops = (pos[:, None, 2] - concrete_centres_m[None, :, 2]) - np.sqrt(np.where(below, reach2 - h2, 0.0))
        drop = np.min(np.where(below, drops, np.inf)) - gap_m
        moved = pos - np.array([0.0, 0.0, drop])
        clear = np.isfinite(drop) and all(
            np.all(np.linalg.norm(moved[:, None] - p[None], axis=2) >= rad[:, None] + r[None]) for p, r in placed)
        if clear:
            state = O.bodies[clump_id].state
            state.pos = (state.pos[0], state.pos[1], state.pos[2] - drop)
            pos = moved
            count += 1
        placed.append((pos, rad))
    return count


def run(dynamic_layers):
    O.reset()
    slope = math.atan(1 / 20)
    materials.assemble_engines(GRAVITY_M_S2 * np.array([math.sin(slope), 0.0, -math.cos(slope)]))
    cm = materials.add_concrete_material(CONCRETE)
    gm = materials.add_gravel_material(GRAVEL)
    section = invert_builder.InvertSection(bottom_width_m=0.6, depth_m=0.1, reach_length_m=1.0, side_slope_deg=30.0,
                                           side_height_m=0.1)
    t0 = time.perf_counter()
    inv = invert_builder.build_invert(section, RADIUS_M, cm, 2.7e6, CONCRETE.friction_angle_rad,
                                      dynamic_layers=dynamic_layers)
    build_s = time.perf_counter() - t0
    print(f"dynamic layers {dynamic_layers}: {len(inv.ids)} spheres ({int(inv.dynamic.sum())} dynamic), "
          f"{len(inv.bond_pairs)} bonds, built in {build_s:.2f} s")
    rng = np.random.default_rng(1)
    plan = gravel.plan_gravel(200.0, (0.04, 0.05, 0.075), (0.3, 0.4, 0.3), GRAVEL.density_kg_m3, rng)
    created = gravel.feed_clumps(plan, np.arange(N_CLUMPS), (0.0, -0.3, 0.0), (1.0, 0.3, 0.12), (0, 0, 0), gm, rng)
    lowered = lower_onto_bed(created, inv.centres_m, RADIUS_M, gap_m=1e-6)
    engine = abrasion.AbrasionEngine(inv, abrasion.AbrasionParams(), gm)
    largest = [max(O.bodies[m].shape.radius for m in ms) for _, ms in created]
    O.dt = materials.dem_time_step_s([O.bodies[c].state.mass for c, _ in created], largest, GRAVEL.young_pa,
                                     CONCRETE.young_pa, RADIUS_M, CONCRETE.density_kg_m3, inv.inertia_factor)
    for _ in range(N_STEPS):
        O.step()
        engine.step()
    t0 = time.perf_counter()
    for _ in range(N_STEPS):
        O.step()
    yade_ms = 1e3 * (time.perf_counter() - t0) / N_STEPS
    t0 = time.perf_counter()
    for _ in range(N_STEPS):
        O.step()
        engine.step()
    both_ms = 1e3 * (time.perf_counter() - t0) / N_STEPS
    moving = len(created) + int(inv.dynamic.sum())
    print(f"  {lowered} of {N_CLUMPS} clumps on the bed; dt = {O.dt:.3e} s; {O.interactions.countReal()} real interactions "
          f"computed per step; YADE step {yade_ms:.2f} ms, with the abrasion engine {both_ms:.2f} ms "
          f"({moving / both_ms * 1e3:.3g} moving body-steps/s); OMP threads {O.numThreads}")
    O.pause()


def main():
    for layers in [int(a) for a in sys.argv[1:]] or [2, 99]:
        run(layers)


if __name__ == "__main__":
    main()
