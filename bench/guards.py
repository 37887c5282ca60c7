"""Cost of the run's guards per coupling step of the default invert case, against the step itself.

    OMP_NUM_THREADS=1 /usr/bin/python3 bench/guards.py

Builds the default case's parts (cases/invert.py: the invert in YADE, the fluid on its grid, a
first batch of stones) and times, each as the median of repeated calls:
- the fluid's guards in one step: the finiteness of the velocity divergence before each of the
  two projections and of u, phi and p after the step (`all_finite`, one pass each); the CFL limit
  is the time step's own computation, not an extra cost;
- the bodies' guard, `Traffic.update` (every body's position read and tested, with the passed
  volumes it books on the way);
- the water balance (at every record, not every step): the water volume summed;
- the bond-integrity guard, which runs only when the full bond check finds a broken bond, with a
  realistic loaded set (the spheres of the default run's most-worn metre);
and one coupled step (fluid step, exchange, the DEM substeps and the abrasion engine) for scale.
Prints each cost in microseconds and as a share of the coupled step, with the copy bandwidth.
"""
import math
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "cases"))
sys.path.insert(0, str(ROOT / "bench"))

import invert  # noqa: E402  (cases/invert.py)
from invert_coupled import copy_bandwidth_gb_s  # noqa: E402


def median_us(action, repeats):
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        action()
        times.append(time.perf_counter() - started)
    return 1e6 * statistics.median(times)


def main():
    from fluid._step_kernels import all_finite
    from fluid.parallel import world
    from yade import O

    p = invert.InvertCase()
    rng = np.random.default_rng(p.run.seed)
    engine, plan, gravel_id = invert.build_dem(p, rng)
    centres, radius = engine.invert.centres_m, engine.invert.radius_m
    grid = invert.fluid_grid(p, centres, radius)
    blocked = invert.inflow_blocked_fraction(grid, centres, radius)
    depth_m, _, _ = invert.FlowSection(p.channel, grid, blocked).uniform_flow(p.flow.discharge_m3_s, p.flow.manning_n)
    fluid = invert.build_fluid(p, grid, blocked, depth_m, world())
    for _ in range(3):
        fluid.step()
    fields = [fluid._velocity[0], fluid._velocity[1], fluid._velocity[2], fluid.phi, fluid.pressure_pa]
    fluid_guards_us = median_us(lambda: [all_finite(f) for f in fields + fields[:2]], 200)
    fluid_step_us = median_us(fluid.step, 10)
    fluid_dt_s = fluid.step().dt_s

    from yade_scripts.dem_driver import YadeDem
    dem = YadeDem([], engine.stable_time_step_s, after_step=[engine.step])
    traffic = invert.Traffic(p, dem, engine, [p.channel.reach_length_m])
    feeder = invert.Feeder(p, plan, gravel_id, 3.9, rng)
    while len(traffic.stones) < 14:                   # the default run holds about 14 stones in the reach
        fed = feeder.feed(list(traffic.stones))
        traffic.enter(fed)
        for clump_id in fed:                          # spread along the reach, out of the feed zone
            x, y, z = O.bodies[clump_id].state.pos
            O.bodies[clump_id].state.pos = (x + 0.05 * len(traffic.stones), y, z)
        O.step()
    body_ids = list(dem.body_ids)

    bodies_us = median_us(traffic.update, 2000)    # the check with the traffic's own bookkeeping
    water_us = median_us(lambda: float(fluid.phi.sum()) * grid.cell_volume_m3, 200)
    top = centres[:, 2] > centres[:, 2].max() - 2.5 * radius
    engine.booked_energy_j[top] = 1.0                  # the top layers loaded, as after the default run
    some_bonds = np.arange(min(40, len(engine.invert.bond_pairs)))
    integrity_us = median_us(lambda: engine._unexplained_breaks(some_bonds), 50)
    engine.booked_energy_j[top] = 0.0

    for _ in range(200):                               # the moved stones settle into their contacts first
        O.step()
        engine.step()
    dem_step_us = median_us(lambda: O.step() or engine.step(), 100)
    # the DEM substeps of one coupling step, as the loop takes them
    dem_steps_per_coupling_step = math.ceil(fluid_dt_s / engine.stable_time_step_s())
    dem_us = dem_steps_per_coupling_step * dem_step_us
    coupled_us = fluid_step_us + dem_us

    print(f"load average {os.getloadavg()[0]:.2f}, one-core copy bandwidth {copy_bandwidth_gb_s():.1f} GB/s; "
          f"grid {grid.shape}, {len(body_ids)} bodies ({len(traffic.stones)} stones)")
    print(f"coupled step: {coupled_us / 1e3:.0f} ms (fluid {fluid_step_us / 1e3:.0f} ms of dt {1e3 * fluid_dt_s:.2f} ms, "
          f"{dem_steps_per_coupling_step} DEM steps with the abrasion engine {dem_us / 1e3:.0f} ms)")
    print("| guard | when | us | share of a coupled step |")
    print("| --- | --- | --- | --- |")
    for name, when, us in (("fluid: finite divergence (x2), u, phi, p", "every step", fluid_guards_us),
                           ("bodies: finite, inside the domain (Traffic.update)", "every step", bodies_us),
                           ("water balance", "every record", water_us),
                           ("bond integrity (40 broken bonds)", "full check with a break", integrity_us)):
        print(f"| {name} | {when} | {us:.1f} | {100 * us / coupled_us:.3f} % |")


if __name__ == "__main__":
    main()
