"""Throughput of the one-fluid solver on a 3D dam break (water/air, density ratio 829).

Prints cell-steps per second on 1 and 2 threads, the share of the step spent in the pressure
solve, and the peak memory per cell.  Each thread count runs in its own process (numba's
thread count is fixed at import), a few warm-up steps first (numba compiles).

    /usr/bin/python3 bench/bench_dam_break.py                 # about 1 M cells (100 x 100 x 100)
    /usr/bin/python3 bench/bench_dam_break.py --cells 48 --steps 3

Timings on a shared machine are noisy; run it alone for numbers worth quoting.
"""
import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def time_pressure_solves(solver):
    """Wrap the solver's pressure solve so that it adds its wall seconds to the returned one-item
    list (reset it to [0.0] to start counting)."""
    pressure_s = [0.0]
    solve = solver._pressure.solve

    def timed_solve(*args, **kwargs):
        start = time.perf_counter()
        try:
            return solve(*args, **kwargs)
        finally:
            pressure_s[0] += time.perf_counter() - start
    solver._pressure.solve = timed_solve
    return pressure_s


def dam_break_solver(cells):
    """The benchmark's case: a unit box of cells^3 with free-slip walls, a water column of
    0.3 x 0.5 x 0.6 in its corner.  (Imports here: the children set their thread count first.)"""
    sys.path.insert(0, str(ROOT))
    import numpy as np
    from fluid.boundary import FreeSlipWall
    from fluid.constants import GRAVITY_M_S2
    from fluid.grid import MacGrid
    from fluid.solver import FluidSolver

    h = 1.0 / cells
    grid = MacGrid((0, 0, 0), (h, h, h), (cells, cells, cells))
    solver = FluidSolver(grid, {f: FreeSlipWall() for f in ("x-", "x+", "y-", "y+", "z-", "z+")},
                         (0.0, 0.0, -GRAVITY_M_S2))
    x = grid.cell_centres_m(0)[:, None, None]
    y = grid.cell_centres_m(1)[None, :, None]
    z = grid.cell_centres_m(2)[None, None, :]
    solver.set_phi(((x < 0.3) & (y < 0.5) & (z < 0.6)) + np.zeros(grid.shape))
    return solver


def measure(cells, steps):
    solver = dam_break_solver(cells)
    pressure_s = time_pressure_solves(solver)
    for _ in range(2):  # warm-up: numba compilation, first pressure solves
        solver.step()
    pressure_s[0] = 0.0
    start = time.perf_counter()
    for _ in range(steps):
        solver.step()
    elapsed = time.perf_counter() - start
    peak_bytes = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    n_cells = cells**3
    return {"cells": n_cells, "steps": steps, "cell_steps_per_s": n_cells * steps / elapsed,
            "pressure_share": pressure_s[0] / elapsed, "bytes_per_cell": peak_bytes / n_cells}


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cells", type=int, default=100, help="cells per side (default 100: 1 M cells)")
    parser.add_argument("--steps", type=int, default=3)
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(measure(args.cells, args.steps)))
        return
    for threads in (1, 2):
        # numba's OpenMP threads spin while idle unless told otherwise; on a shared machine
        # that starves the other thread (fluid/pressure.py, PressureSolver).
        env = dict(os.environ, OMP_NUM_THREADS=str(threads), NUMBA_NUM_THREADS=str(threads),
                   OMP_WAIT_POLICY="PASSIVE")
        out = subprocess.run([sys.executable, __file__, "--child", "--cells", str(args.cells),
                              "--steps", str(args.steps)], env=env, capture_output=True, text=True, check=True)
        r = json.loads(out.stdout.strip().splitlines()[-1])
        print(f"{threads} thread(s): {r['cells']} cells, {r['cell_steps_per_s']:.3e} cell-steps/s, "
              f"pressure solve {100 * r['pressure_share']:.0f} % of the step, "
              f"peak memory {r['bytes_per_cell']:.0f} B/cell")


if __name__ == "__main__":
    main()
