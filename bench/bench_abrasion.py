"""Cost of the abrasion engine per DEM step on a 20,000-sphere bonded invert with about
1,000 gravel-concrete contacts.

    OMP_NUM_THREADS=1 PYTHONPATH=$PWD /usr/bin/python3 bench/bench_abrasion.py [SCAN_PERIOD ...]
    OMP_NUM_THREADS=2 PYTHONPATH=$PWD /usr/bin/python3 bench/bench_abrasion.py 100

Scene: the project's invert (invert_builder), a cubic block 100 x 40 x 5 of bonded spheres
(r = 1 cm, bottom layer fixed and skipped by the collider, 20,000 spheres), 250 kinematic
gravel spheres (r = 1.5 cm), each pressed into a pocket of 4 concrete spheres and spinning
there at 10 rad/s (1,000 sliding contacts).  Baseline and engine blocks alternate in the
same process (the engine's PyRunner is taken out of O.engines for the baseline), 7 pairs of
blocks of whole bond scan periods (so every engine block holds the same number of scans and
its mean cost includes them), so drifts of a shared machine hit both.  Prints, for the bond
scan periods given (default 100; beta = 1, so that the bench measures bookkeeping on an
intact invert rather than an invert breaking up): ms/step and overhead as wall-clock time
and as main-thread CPU time (at 1 thread the CPU figure does not count the time another
process holds the core, though that process still cools the caches: at load average 8-10 on
the 2 cores the baseline's CPU time per step doubled; at 2 threads it misses the OpenMP
worker, so there only the wall figure compares),
both as the ratio of medians and as the median of the paired block ratios; where the
engine's time goes while it steps (its parts timed in place: after a DEM step the caches are
cold, so they cost ~1.5-3 x what the same call costs repeated on its own, which is printed
next); the time Python's garbage collector took during the engine blocks; the load average;
and the cost of one brute-force pass over every contact.
"""
import gc
import math
import os
import sys
import time

import numpy as np

import yade_scripts  # noqa: F401,E402  (OMP_NUM_THREADS before yade)
from yade import O, utils  # noqa: E402
from yade_scripts import abrasion, materials  # noqa: E402
from yade_scripts.invert_builder import InvertSection, build_invert  # noqa: E402
from fluid.constants import GRAVITY_M_S2

N_STEPS = 100        # steps per timed block (rounded to whole scan periods)
N_REPEATS = 7        # alternating baseline / engine blocks


def build():
    """The project's invert (invert_builder: fixed bottom layer skipped by the collider,
    inertia factor, lattice damping) of 100 x 40 x 5 spheres, and kinematic stones."""
    r_c, r_g = 0.01, 0.015
    concrete = materials.add_concrete_material(materials.ContactMaterial(
        young_pa=1e8, poisson=0.3, friction_angle_rad=math.radians(35), density_kg_m3=2400.0))
    stone = materials.add_gravel_material(materials.ContactMaterial(
        young_pa=1e8, poisson=0.3, friction_angle_rad=math.radians(30), density_kg_m3=2650.0, restitution=0.5))
    materials.assemble_engines((0.0, 0.0, -GRAVITY_M_S2))
    section = InvertSection(bottom_width_m=40 * 2 * r_c, depth_m=5 * 2 * r_c, reach_length_m=100 * 2 * r_c)
    invert = build_invert(section, r_c, concrete, 2.7e6, math.radians(35))
    top = invert.centres_m[np.isclose(invert.centres_m[:, 2], -r_c)]
    xs, ys = np.unique(top[:, 0]), np.unique(top[:, 1])
    z = math.sqrt((r_c + r_g) ** 2 - 2 * r_c**2) - r_c - 2e-5   # pressed into the 4 spheres of a pocket
    for x in xs[:-1:4]:
        for y in ys[:-1:4]:
            g = O.bodies.append(utils.sphere((x + r_c, y + r_c, z), r_g, material=stone, mask=materials.INTERACT_BIT))
            materials.make_free_body(g)
            # Kinematic, spinning in place: its 4 contacts slide (friction) and stay; a stone
            # translating at a fixed height would plough through the lattice instead.
            O.bodies[g].state.blockedDOFs = "xyzXYZ"
            O.bodies[g].state.angVel = (0.0, 10.0, 0.0)
    O.dt = materials.dem_time_step_s(1e8, r_g, r_g, 2650 * 4 / 3 * math.pi * r_g**3, 1e8, r_c,
                                     2400.0 * invert.inertia_factor)
    return invert.ids


def ms_per_step(n):
    """Wall-clock and main-thread CPU ms per step over n steps.  At 1 thread the CPU figure is
    the step's own cost even when another process takes the core for a while; at 2 threads it
    misses the OpenMP worker's share, so only the wall figure compares."""
    w0, c0 = time.perf_counter(), time.thread_time()
    for _ in range(n):
        O.step()
    return 1e3 * (time.perf_counter() - w0) / n, 1e3 * (time.thread_time() - c0) / n


class GcClock:
    """Adds up the main-thread CPU time of Python's garbage collections while it is on."""

    def __init__(self):
        self.total_s = self.full_s = 0.0
        self._t0 = None
        gc.callbacks.append(self._callback)

    def _callback(self, phase, info):
        if phase == "start":
            self._t0 = time.thread_time()
        elif self._t0 is not None:
            spent = time.thread_time() - self._t0
            self.total_s += spent
            if info["generation"] == 2:
                self.full_s += spent
            self._t0 = None

    def stop(self, totals):
        gc.callbacks.remove(self._callback)
        totals[0] += self.total_s
        totals[1] += self.full_s


def time_parts(engine, names):
    """Wrap the engine's methods `names` (on the instance) to add up their main-thread CPU
    time, in s (CPU, not wall: a shared machine's preemptions would land in whichever part
    ran at the time)."""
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
    periods = [int(a) for a in sys.argv[1:]] or [100]
    t0 = time.perf_counter()
    ids = build()
    for _ in range(5):
        O.step()
    print(f"threads={os.environ.get('OMP_NUM_THREADS')}  bodies={len(O.bodies)}  "
          f"interactions={O.interactions.countReal()}  build {time.perf_counter() - t0:.0f} s  "
          f"load average {' '.join(f'{x:.1f}' for x in os.getloadavg())}")
    base_engines = list(O.engines)
    for period in periods:
        # Blocks of whole scan periods (at least N_STEPS steps), so that every engine block
        # holds the same number of bond scans and a median is the mean cost, scans included.
        n_block = period * max(1, round(N_STEPS / period))
        O.engines = base_engines
        engine = abrasion.install(ids, abrasion.AbrasionParams(bond_scan_period_steps=period, acceleration_beta=1.0,
                                                                  label=f"abr{period}"))
        with_engine = list(O.engines)
        spent = time_parts(engine, ("step", "_rebuild_contacts", "_contact_work", "_scan_bonds", "_sample_bonds",
                                    "_apply_strength"))
        base, eng = [], []
        gc_s = [0.0, 0.0]       # Python's garbage collections during the engine blocks: [total, full ones]
        for _ in range(N_REPEATS):
            O.engines = base_engines
            base.append(ms_per_step(n_block))
            O.engines = with_engine
            gc_clock = GcClock()
            eng.append(ms_per_step(n_block))
            gc_clock.stop(gc_s)
        base, eng = np.array(base), np.array(eng)
        n_contacts = sum(1 for I in engine._contact_inters if I.isReal)
        n_engine_steps = N_REPEATS * n_block
        parts = {name: 1e3 * t / n_engine_steps for name, t in spent.items()}
        for name in spent:
            delattr(engine, name)
        t0 = time.thread_time()
        engine._scan_bonds()
        scan_ms = 1e3 * (time.thread_time() - t0)
        t0 = time.thread_time()
        engine._contact_work()       # books nothing (the result is dropped); it only shows the hot cost
        contact_ms = 1e3 * (time.thread_time() - t0)
        for k, what in ((0, "wall"), (1, "CPU ")):
            b, e = float(np.median(base[:, k])), float(np.median(eng[:, k]))
            paired = np.median(eng[:, k] / base[:, k] - 1)
            print(f"scan period {period:4d}, {what}: baseline {b:7.2f} ms/step, with engine {e:7.2f} ms/step, "
                  f"overhead {100 * (e / b - 1):5.1f} % (median of paired blocks {100 * paired:5.1f} %)  "
                  f"[{N_REPEATS} x {n_block} steps; base {', '.join(f'{x:.1f}' for x in base[:, k])} / engine "
                  f"{', '.join(f'{x:.1f}' for x in eng[:, k])}]")
        watched = parts["_sample_bonds"] - parts["_scan_bonds"]
        rest = parts["step"] - parts["_rebuild_contacts"] - parts["_contact_work"] - parts["_sample_bonds"] \
            - parts["_apply_strength"]
        print(f"    inside the stepping (CPU ms/step): engine.step {parts['step']:.2f} = rebuilds "
              f"{parts['_rebuild_contacts']:.2f} + contact loop {parts['_contact_work']:.2f} + bond scans "
              f"{parts['_scan_bonds']:.2f} + watched bonds {watched:.2f} + strength {parts['_apply_strength']:.2f}"
              f" + booking and checks {rest:.2f}")
        print(f"    Python garbage collection during the engine blocks: {1e3 * gc_s[0] / n_engine_steps:.2f} ms/step "
              f"(full collections {1e3 * gc_s[1] / n_engine_steps:.2f})")
        print(f"    hot, once: moving contacts {n_contacts} real of {len(engine._contact_inters)} cached: {contact_ms:.2f} ms "
              f"per step; one scan of {engine.bond_pairs.shape[0]} bonds {scan_ms:.0f} ms "
              f"(= {scan_ms / period:.2f} ms/step at this period); watched bonds {engine._watch_list.size}")
    O.engines = base_engines
    t0 = time.perf_counter()
    total = 0.0
    for I in O.interactions:
        total += (I.phys.normalForce + I.phys.shearForce).dot(I.geom.incidentVel(I, False))
    brute_ms = 1e3 * (time.perf_counter() - t0)
    print(f"one brute-force pass over all {O.interactions.countReal()} contacts: {brute_ms:.0f} ms "
          f"({brute_ms / float(np.median(base[:, 0])):.1f} x the DEM step)")
    print(f"load average at the end {' '.join(f'{x:.1f}' for x in os.getloadavg())}")
    O.pause()


if __name__ == "__main__":
    main()
