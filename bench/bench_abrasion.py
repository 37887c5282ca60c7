"""Cost of the abrasion engine per DEM step on a 20,000-sphere invert with about 1,000 sliding
stone-concrete contacts.

    OMP_NUM_THREADS=1 /usr/bin/python3 bench/bench_abrasion.py
    OMP_NUM_THREADS=2 /usr/bin/python3 bench/bench_abrasion.py

Scene: the project's invert (invert_builder: stiff bonds, the inertia factor, the two-layer dynamic
skin over fixed spheres), a block 100 x 40 x 5 of 0.02 m spheres, and 250 kinematic stones
(r = 1.5 cm), each pressed into a pocket of 4 top spheres and spinning there at 10 rad/s (1,000
sliding contacts).  Blocks of 100 steps alternate, the YADE step alone and the step followed by
engine.step(), 7 pairs, so that the drifts of a shared machine hit both.  beta = 1: the bench
measures bookkeeping on an intact invert, not an invert wearing away.  Prints ms/step of both, the
overhead as the ratio of medians and as the median of the paired ratios, the load average, and where
the engine's time goes (its parts timed in place, main-thread CPU).
"""
import math
import os
import time

import numpy as np

import yade_scripts  # noqa: F401  (OMP_NUM_THREADS before yade)
from yade import O, utils
from fluid.constants import GRAVITY_M_S2
from yade_scripts import abrasion, materials
from yade_scripts.invert_builder import InvertSection, build_invert

N_STEPS = 100        # steps per timed block
N_REPEATS = 7        # alternating baseline / engine blocks


def build():
    r_c, r_g = 0.01, 0.015
    concrete = materials.add_concrete_material(materials.ContactMaterial(
        young_pa=3e10, poisson=0.2, friction_angle_rad=math.radians(35), density_kg_m3=2300.0))
    stone = materials.add_gravel_material(materials.ContactMaterial(
        young_pa=1e8, poisson=0.25, friction_angle_rad=math.radians(30), density_kg_m3=2650.0, restitution=0.5))
    materials.assemble_engines((0.0, 0.0, -GRAVITY_M_S2))
    section = InvertSection(bottom_width_m=40 * 2 * r_c, depth_m=5 * 2 * r_c, reach_length_m=100 * 2 * r_c)
    invert = build_invert(section, r_c, concrete, 2.7e6, math.radians(35))
    top = invert.centres_m[np.isclose(invert.centres_m[:, 2], -r_c)]
    xs, ys = np.unique(top[:, 0]), np.unique(top[:, 1])
    z = math.sqrt((r_c + r_g) ** 2 - 2 * r_c**2) - r_c - 2e-5   # pressed into the 4 spheres of a pocket
    for x in xs[:-1:4]:
        for y in ys[:-1:4]:
            g = materials.gravel_sphere((x + r_c, y + r_c, z), r_g, stone)
            # Kinematic, spinning in place: its 4 contacts slide (friction) and stay.
            O.bodies[g].state.blockedDOFs = "xyzXYZ"
            O.bodies[g].state.angVel = (0.0, 10.0, 0.0)
    mass = 2650 * 4 / 3 * math.pi * r_g**3
    O.dt = materials.dem_time_step_s(mass, r_g, 1e8, 3e10, r_c, 2300.0, invert.inertia_factor)
    return abrasion.AbrasionEngine(invert, abrasion.AbrasionParams(acceleration_beta=1.0), stone)


def block_ms(n, engine=None):
    w0 = time.perf_counter()
    for _ in range(n):
        O.step()
        if engine is not None:
            engine.step()
    return 1e3 * (time.perf_counter() - w0) / n


def time_parts(engine, names):
    """Wrap the engine's methods `names` (on the instance) to add up their main-thread CPU time."""
    spent = dict.fromkeys(names, 0.0)
    for name in names:
        method = getattr(engine, name)

        def timed(*args, _method=method, _name=name, **kwargs):
            t0 = time.thread_time()
            try:
                return _method(*args, **kwargs)
            finally:
                spent[_name] += time.thread_time() - t0
        setattr(engine, name, timed)
    return spent


def main():
    t0 = time.perf_counter()
    engine = build()
    block_ms(5, engine)
    print(f"threads={os.environ.get('OMP_NUM_THREADS')}  bodies={len(O.bodies)}  "
          f"dynamic concrete={int(engine.invert.dynamic.sum())}  real interactions={O.interactions.countReal()}  "
          f"build {time.perf_counter() - t0:.0f} s  load average {' '.join(f'{x:.1f}' for x in os.getloadavg())}")
    parts = time_parts(engine, ["_rebuild_contacts", "_contact_work", "_wear_through", "_release_fragments",
                                "_apply_strength"])
    base, with_engine = [], []
    for _ in range(N_REPEATS):
        base.append(block_ms(N_STEPS))
        with_engine.append(block_ms(N_STEPS, engine))
    base, with_engine = np.array(base), np.array(with_engine)
    print(f"YADE step {np.median(base):.2f} ms (range {base.min():.2f}-{base.max():.2f}); "
          f"with the engine {np.median(with_engine):.2f} ms (range {with_engine.min():.2f}-{with_engine.max():.2f})")
    print(f"overhead: ratio of medians {100 * (np.median(with_engine) / np.median(base) - 1):.1f} %, "
          f"median of paired ratios {100 * (np.median(with_engine / base) - 1):.1f} %")
    steps = N_REPEATS * N_STEPS
    print("engine parts, ms per step (CPU): " + ", ".join(f"{k.strip('_')} {1e3 * v / steps:.3f}" for k, v in parts.items()))
    print(f"listed contacts {len(engine._row_inters)}, booked {engine.booked_energy_total_j():.3g} J; "
          f"load average {' '.join(f'{x:.1f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
