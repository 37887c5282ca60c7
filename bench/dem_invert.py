"""Build time, sphere / bond counts and DEM cost of a 1 m x 0.6 m x 0.06 m invert with ~50 clumps on it.

Run:  OMP_NUM_THREADS=1 PYTHONPATH=$PWD /usr/bin/python3 bench/dem_invert.py   (about a minute)
Prints figures only; the numbers depend on the machine and its load (the 2-core box is shared).
"""
import math
import time

import numpy as np

from yade_scripts import gravel, invert_builder, materials
from yade import O
from fluid.constants import GRAVITY_M_S2

CONCRETE = materials.ContactMaterial(young_pa=3e10, poisson=0.2, friction_angle_rad=math.radians(35),
                                     density_kg_m3=2400.0)
GRAVEL = materials.ContactMaterial(young_pa=3e10, poisson=0.2, friction_angle_rad=math.radians(35),
                                   density_kg_m3=2650.0, restitution=0.5)
RADIUS_M = 0.01
N_CLUMPS = 50
N_STEPS = 2000   # warm-up, then as many timed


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


def main():
    slope = math.atan(1 / 20)
    labels = materials.assemble_engines(GRAVITY_M_S2 * np.array([math.sin(slope), 0.0, -math.cos(slope)]))
    cm = materials.add_concrete_material(CONCRETE)
    gm = materials.add_gravel_material(GRAVEL)
    section = invert_builder.InvertSection(bottom_width_m=0.6, depth_m=0.06, reach_length_m=1.0)
    t0 = time.perf_counter()
    inv = invert_builder.build_invert(section, RADIUS_M, cm, 2.7e6, CONCRETE.friction_angle_rad,
                                      origin_m=(0.0, 0.0, 0.0))
    build_s = time.perf_counter() - t0
    print(f"engines: {labels}")
    print(f"invert 1 m x 0.6 m x 0.06 m, r = {RADIUS_M} m: {len(inv.ids)} spheres ({inv.fixed.sum()} fixed), "
          f"{len(inv.bonds.pairs)} bonds, built in {build_s:.3f} s")

    rng = np.random.default_rng(1)
    plan = gravel.plan_gravel(200.0, (0.04, 0.05, 0.075), (0.3, 0.4, 0.3), GRAVEL.density_kg_m3, rng)
    t0 = time.perf_counter()
    created = gravel.feed_clumps(plan, np.arange(N_CLUMPS), (0.0, -0.3, 0.0), (1.0, 0.3, 0.12), (0, 0, 0), gm, rng)
    feed_s = time.perf_counter() - t0
    n_members = sum(len(m) for _, m in created)
    print(f"fed {N_CLUMPS} clumps ({n_members} member spheres) in {feed_s:.3f} s")
    lowered = lower_onto_bed(created, inv.centres_m, RADIUS_M, gap_m=1e-6)
    print(f"{lowered} clumps lowered to rest on the bed (the others stay where the feeder put them)")
    members = [m for _, ms in created for m in ms]
    masses = [O.bodies[c].state.mass for c, _ in created]
    radii = [O.bodies[m].shape.radius for m in members]
    O.dt = materials.dem_time_step_s(GRAVEL.young_pa, min(radii), max(radii), min(masses), CONCRETE.young_pa,
                                     RADIUS_M, CONCRETE.density_kg_m3)
    print(f"dt = {O.dt:.3e} s")
    concrete = set(inv.ids.tolist())
    for _ in range(N_STEPS):
        O.step()
    t0 = time.perf_counter()
    for _ in range(N_STEPS):
        O.step()
    per_step_ms = 1e3 * (time.perf_counter() - t0) / N_STEPS
    gc = sum(1 for i in O.interactions if i.isReal and ((i.id1 in concrete) != (i.id2 in concrete)))
    on_bed = {O.bodies[i.id1 if i.id1 not in concrete else i.id2].clumpId for i in O.interactions
              if i.isReal and ((i.id1 in concrete) != (i.id2 in concrete))}
    print(f"after {2 * N_STEPS} steps: {len(on_bed)} clumps touch the invert, "
          f"{gc} gravel-concrete contacts, {O.interactions.countReal()} real interactions")
    print(f"DEM step: {per_step_ms:.2f} ms/step over {N_STEPS} steps (OMP threads: {O.numThreads})")
    print(f"intact bonds: {invert_builder.intact_bond_mask(inv).sum()} of {len(inv.bonds.pairs)}")
    O.pause()


if __name__ == "__main__":
    main()
