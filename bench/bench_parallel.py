"""Strong scaling of a coupled run on 1 and 2 MPI ranks, with the share of time in communication.

The case: a periodic reach of open channel on the 1:20 slope (tilted gravity), 0.96 x 0.40 x 0.40 m
on 192 x 80 x 80 cells (1.23 M, h = 5 mm), half full of water with `--bodies` gravel spheres of
20 mm (4 cells across) falling into it from rest: the fluid is cut into slabs along x
(fluid/parallel.py), the DEM (YADE) runs on rank 0 (coupling/loop.py, DemOnFirstRank).  Each rank
count runs in its own `mpirun`; a warm-up step first (numba compilation), then `--steps` timed
coupling steps.  Printed per rank count: wall seconds per coupling step, speed-up, the share of the
step in communication (halo exchanges, reductions, gathers; it includes waiting for a slower rank),
the bytes each rank sends in halos per step, and the sizes of the particle broadcast and the force
reduction per step.

    /usr/bin/python3 bench/bench_parallel.py                  # 1.23 M cells, 200 spheres, 3 steps
    /usr/bin/python3 bench/bench_parallel.py --bodies 50 --steps 1    # a quick look

Timings on a shared machine are noisy (the load average is printed); run it alone for numbers.
"""
import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def measure(scale, n_bodies, steps):
    sys.path.insert(0, str(ROOT))
    import numpy as np

    import yade_scripts  # noqa: F401
    from yade import O, utils
    from yade.wrapper import (Bo1_Sphere_Aabb, Bo1_Wall_Aabb, ForceResetter, FrictMat, InsertionSortCollider,
                              InteractionLoop, Ig2_Sphere_Sphere_ScGeom, Ig2_Wall_Sphere_ScGeom,
                              Ip2_FrictMat_FrictMat_FrictPhys, Law2_ScGeom_FrictPhys_CundallStrack,
                              NewtonIntegrator)

    from coupling.loop import CoupledLoop, DemOnFirstRank
    from fluid.constants import GRAVITY_M_S2
    from fluid.boundary import FreeSlipWall, NoSlipWall, Periodic
    from fluid.grid import MacGrid
    from fluid.parallel import SlabDecomposition, world
    from fluid.solver import FluidSolver
    from yade_scripts.dem_driver import YadeDem

    comm = world()
    h = 0.005 / scale
    shape = (192, 80, 80)
    size = [n * h for n in shape]
    slope = 1.0 / 20.0
    gravity = (GRAVITY_M_S2 * slope / np.sqrt(1 + slope ** 2), 0.0, -GRAVITY_M_S2 / np.sqrt(1 + slope ** 2))
    grid = MacGrid((0.0, 0.0, 0.0), (h, h, h), shape)
    walls = {"x-": Periodic(), "x+": Periodic(), "y-": FreeSlipWall(), "y+": FreeSlipWall(),
             "z-": NoSlipWall(), "z+": FreeSlipWall()}
    decomposition = SlabDecomposition(grid, comm, periodic_x=True)
    fluid = FluidSolver(grid, walls, gravity, decomposition=decomposition)
    z = fluid.grid.cell_centres_m(2)[None, None, :]
    fluid.set_phi((z < 0.5 * size[2]) + np.zeros(fluid.grid.shape))
    dem = None
    if comm.rank == 0:
        O.reset()
        material = O.materials.append(FrictMat(young=1e7, poisson=0.3, density=2650.0, frictionAngle=0.5))
        rng = np.random.default_rng(3)
        radius = 0.01 / scale
        ids = []
        for _ in range(n_bodies):
            centre = (rng.uniform(radius, size[0] - radius), rng.uniform(2 * radius, size[1] - 2 * radius),
                      rng.uniform(2 * radius, 0.45 * size[2]))
            ids.append(O.bodies.append(utils.sphere(centre, radius, material=material)))
        O.bodies.append(utils.wall(0.0, axis=2, sense=1, material=material))
        O.engines = [ForceResetter(), InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Wall_Aabb()]),
                     InteractionLoop([Ig2_Sphere_Sphere_ScGeom(), Ig2_Wall_Sphere_ScGeom()],
                                     [Ip2_FrictMat_FrictMat_FrictPhys()], [Law2_ScGeom_FrictPhys_CundallStrack()]),
                     NewtonIntegrator(gravity=gravity, damping=0.0)]
        dem = YadeDem(ids, 0.5 * utils.PWaveTimeStep())
    loop = CoupledLoop(fluid, DemOnFirstRank(dem, comm), dt_max_s=2e-3)
    loop.step()  # warm-up: numba compilation
    comm.Barrier()
    decomposition.communication_s, decomposition.halo_bytes_sent, decomposition.halo_messages_sent = 0.0, 0, 0
    decomposition.reductions, fluid._pressure.gathered_bytes = 0, 0
    start = time.perf_counter()
    for _ in range(steps):
        report = loop.step()
    comm.Barrier()
    elapsed = time.perf_counter() - start
    shares = decomposition.allgather(decomposition.communication_s / elapsed)
    halo = decomposition.allgather(decomposition.halo_bytes_sent / steps)
    messages = decomposition.allgather(decomposition.halo_messages_sent / steps)
    reductions = decomposition.reductions / steps
    gathered = fluid._pressure.gathered_bytes / steps
    latency_s, bandwidth_bps = ping_pong(comm) if comm.size == 2 else (None, None)
    if comm.rank == 0:
        print(json.dumps({"ranks": comm.size, "cells": int(np.prod(shape)), "bodies": n_bodies,
                          "s_per_step": elapsed / steps, "communication_share": shares,
                          "halo_bytes_per_step": halo, "halo_messages_per_step": messages,
                          "reductions_per_step": reductions, "gathered_bytes_per_step": gathered,
                          "latency_s": latency_s, "bandwidth_Bps": bandwidth_bps,
                          "cut_levels": fluid._pressure.n_cut_levels,
                          "level_shapes": fluid._pressure.level_shapes, "dem_substeps": report.dem_substeps,
                          "broadcast_bytes_per_read": loop.dem.broadcast_bytes,
                          "force_reduce_bytes": n_bodies * 6 * 8,
                          "pressure_iterations": report.fluid.pressure_iterations,
                          "slabs": list(decomposition.starts)}), flush=True)


def ping_pong(comm):
    """(one-way latency s, bandwidth B/s) between ranks 0 and 1: round trips of 8 B and of 8 MB."""
    import numpy as np

    def round_trips(nbytes, count):
        buffer = np.zeros(nbytes // 8)
        comm.Barrier()
        start = time.perf_counter()
        for _ in range(count):
            if comm.rank == 0:
                comm.Send(buffer, dest=1)
                comm.Recv(buffer, source=1)
            else:
                comm.Recv(buffer, source=0)
                comm.Send(buffer, dest=0)
        return (time.perf_counter() - start) / (2 * count)
    latency = round_trips(8, 2000)
    return latency, 8e6 / max(round_trips(8_000_000, 20) - latency, 1e-12)


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scale", type=float, default=1.0, help="the cell size is 5 mm / scale (the grid "
                        "stays 192 x 80 x 80 cells: the box shrinks)")
    parser.add_argument("--bodies", type=int, default=200)
    parser.add_argument("--steps", type=int, default=3)
    parser.add_argument("--measure", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.measure:
        measure(args.scale, args.bodies, args.steps)
        return
    env = dict(os.environ, OMP_NUM_THREADS="1", NUMBA_NUM_THREADS="1", OMPI_ALLOW_RUN_AS_ROOT="1",
               OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    results = []
    for n_ranks in (1, 2):
        load = os.getloadavg()[0]
        done = subprocess.run(["mpirun", "-n", str(n_ranks), sys.executable, __file__, "--measure",
                               "--scale", str(args.scale), "--bodies", str(args.bodies), "--steps", str(args.steps)],
                              env=env, capture_output=True, text=True)
        if done.returncode != 0:
            sys.exit(f"{n_ranks} ranks failed:\n{done.stdout[-2000:]}\n{done.stderr[-2000:]}")
        result = json.loads([line for line in done.stdout.splitlines() if line.startswith("{")][-1])
        result["load_before"] = load
        results.append(result)
        print(json.dumps(result))
    one, two = results
    print(f"\n{one['cells']:,} cells, {one['bodies']} bodies, {args.steps} coupling steps "
          f"({one['dem_substeps']} DEM substeps each)")
    for r in results:
        print(f"  {r['ranks']} rank(s): {r['s_per_step']:.2f} s/step, communication "
              + ", ".join(f"{100 * s:.1f} %" for s in r["communication_share"])
              + f" of the step per rank; halo sent per rank per step "
              + ", ".join(f"{b / 1e6:.1f} MB in {m:.0f} messages" for b, m in zip(r["halo_bytes_per_step"],
                                                                           r["halo_messages_per_step"]))
              + f" (load average before: {r['load_before']:.1f})")
    print(f"  speed-up on 2 ranks: {one['s_per_step'] / two['s_per_step']:.2f}; particle broadcast "
          f"{two['broadcast_bytes_per_read']} B per read (one per coupling step), force reduction "
          f"{two['force_reduce_bytes']} B per step")


if __name__ == "__main__":
    main()
