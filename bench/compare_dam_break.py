"""Our one-fluid solver and OpenFOAM's interFoam on the same 3D dam break, in one run.

Both codes run the case of bench/interfoam_dam_break.py: a box of 160 x 40 x 120 cells of
4 mm, a water column 0.16 m long and 0.32 m high over the full width, water/air of
1000 / 1 kg/m^3 (mu 1e-3 / 1.48e-5 Pa s), no-slip walls, the top open to the atmosphere
(ours: FreeOutflow, p = 0; interFoam: the damBreak tutorial's atmosphere patch), the same
fixed time step.  Ours is timed on 1 core, and on 2 cores both as 2 numba threads and as 2
MPI ranks of 1 thread (`mpirun`, slabs along x, as a coupled run cuts the grid); interFoam
with 1 and 2 MPI ranks; one after the other, and the ratios are printed for each core count.  Then, in the
same run:

* a STREAM-like copy and triad (numpy, and numba with 1 thread) on arrays far larger than
  the caches, the same copy on arrays of one field's size, and, for the main kernels of our
  step on the benchmark grid, the bytes each must move per call (its array arguments read
  and written once) over its measured time, as a fraction of both copy bandwidths (the
  fields fit in this machine's 480 MB last-level cache, so the field-size copy is the
  kernels' roofline);
* with --front, both codes on Martin & Moyce's small column (a = 2.25 in, 40 x 10 x 30
  cells) to T = 3, the front along the floor beside the experiment.

    /usr/bin/python3 bench/compare_dam_break.py                   # about 10 min idle
    /usr/bin/python3 bench/compare_dam_break.py --steps 8 --front

Timings on a shared machine are noisy: the load average is printed beside each, CPU
seconds beside wall seconds (interFoam's ExecutionTime; ours time.process_time, which with
2 threads counts both).  interFoam must be installed (bench/README.md).
"""
import argparse
import json
import math
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

import interfoam_dam_break as foam  # noqa: E402
from bench_dam_break import time_pressure_solves  # noqa: E402

CELLS = (160, 40, 120)
SIZE_M = (0.64, 0.16, 0.48)
COLUMN_M = (0.16, None, 0.32)
DT_S = 1e-3
RHO_WATER, RHO_AIR, MU_WATER, MU_AIR = 1000.0, 1.0, 1e-3, 1.48e-5
STREAM_DOUBLES = 1 << 25   # 256 MiB per array: far beyond the caches


def _load():
    return "load average %.2f %.2f %.2f" % os.getloadavg()


def _our_solver(cells, size_m, column_m, comm=None):
    """Our solver on the case; with an MPI communicator, this rank's slab of it."""
    from fluid.boundary import FreeOutflow, NoSlipWall
    from fluid.grid import MacGrid
    from fluid.parallel import SlabDecomposition
    from fluid.solver import FluidSolver, PhaseProperties

    h = [length / n for length, n in zip(size_m, cells)]
    grid = MacGrid((0, 0, 0), h, cells)
    boundaries = {face: NoSlipWall() for face in ("x-", "x+", "y-", "y+", "z-")}
    boundaries["z+"] = FreeOutflow()
    solver = FluidSolver(grid, boundaries, (0.0, 0.0, -foam.GRAVITY_M_S2),
                         PhaseProperties(rho_water_kg_m3=RHO_WATER, rho_air_kg_m3=RHO_AIR,
                                         mu_water_pa_s=MU_WATER, mu_air_pa_s=MU_AIR),
                         decomposition=None if comm is None else SlabDecomposition(grid, comm))
    a_m, b_m, c_m = column_m
    b_m = size_m[1] if b_m is None else b_m
    block = solver.grid
    x = block.cell_centres_m(0)[:, None, None]
    y = block.cell_centres_m(1)[None, :, None]
    z = block.cell_centres_m(2)[None, None, :]
    solver.set_phi(((x < a_m) & (y < b_m) & (z < c_m)) + np.zeros(block.shape))
    return solver


def child_speed(steps, warmup):
    """Our solver on the benchmark grid: per-step wall and CPU seconds, pressure share, peak
    memory per cell (run in its own process: numba's thread count is fixed at import).  Under
    mpirun each rank runs its slab; the figures are rank 0's wall time (the ranks meet at every
    step's reductions), the CPU seconds and peak memory summed over the ranks."""
    from fluid.parallel import world
    comm = world()
    solver = _our_solver(CELLS, SIZE_M, COLUMN_M, comm if comm.size > 1 else None)
    pressure_s = time_pressure_solves(solver)
    for _ in range(warmup):  # numba compilation (or cache load), first pressure solves
        solver.step(dt_s=DT_S)
    pressure_s[0] = 0.0
    iterations = []
    start, start_cpu = time.perf_counter(), time.process_time()
    for _ in range(steps):
        iterations.append(solver.step(dt_s=DT_S).pressure_iterations)
    wall_s = (time.perf_counter() - start) / steps
    cpu_s = sum(comm.allgather((time.process_time() - start_cpu) / steps))
    peak_bytes = sum(comm.allgather(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024))
    cells = int(np.prod(CELLS))
    return {"cells": cells, "wall_s_per_step": wall_s, "cpu_s_per_step": cpu_s,
            "pressure_share": pressure_s[0] / (wall_s * steps),
            "pressure_iterations": iterations, "bytes_per_cell": peak_bytes / cells}


def child_front():
    """Our solver on Martin & Moyce's small column to T = 3 (the interFoam --small case)."""
    from interfoam_dam_break import front_position_m
    a_m = 2.25 * foam.INCH_M
    n_a = 8
    cells = (5 * n_a, 5 * n_a // 4, 15 * n_a // 4)
    solver = _our_solver(cells, (5 * a_m, 1.25 * a_m, 3.75 * a_m), (a_m, None, 2 * a_m))
    t_end_s = 3.0 / math.sqrt(2 * foam.GRAVITY_M_S2 / a_m)
    dt_s = 8e-3 / n_a
    n_steps = int(math.ceil(t_end_s / dt_s))
    every = max(1, n_steps // 16)
    x_m = solver.grid.cell_centres_m(0)
    rows = []
    for n in range(1, n_steps + 1):
        solver.step(dt_s=dt_s)
        if n % every == 0:
            floor_row = solver.phi[:, cells[1] // 2, 0]
            x_front = front_position_m(x_m, floor_row)
            rows.append((solver.time_s, x_front, solver.time_s * math.sqrt(2 * foam.GRAVITY_M_S2 / a_m),
                         x_front / a_m))
    return {"front": rows}


def _best_s(function, repeats=5):
    """Shortest CPU time (one thread: time.process_time) of a few calls.  CPU time, not wall:
    on a shared machine a call longer than the scheduler's time slice is nearly always
    interrupted, which would bias longer kernels against shorter ones."""
    best = np.inf
    for _ in range(repeats):
        start = time.process_time()
        function()
        best = min(best, time.process_time() - start)
    return best


def child_bandwidth():
    """STREAM-like copy/triad and the main kernels' bandwidth, 1 thread."""
    import numba
    from fluid import _pressure_kernels as pk
    from fluid import _step_kernels as sk

    @numba.njit(cache=True)
    def copy(a, b):
        for i in range(a.size):
            a[i] = b[i]

    @numba.njit(cache=True)
    def triad(a, b, c, s):
        for i in range(a.size):
            a[i] = b[i] + s * c[i]

    a = np.zeros(STREAM_DOUBLES)
    b = np.ones(STREAM_DOUBLES)
    c = np.full(STREAM_DOUBLES, 2.0)
    copy(a, b)
    triad(a, b, c, 3.0)
    n_bytes = 8 * STREAM_DOUBLES
    stream = {
        "numpy copy": 2 * n_bytes / _best_s(lambda: np.copyto(a, b)),
        # numpy's triad is two passes (a = 3 c, then a = b + a): five arrays moved.
        "numpy triad": 5 * n_bytes / _best_s(lambda: np.add(b, np.multiply(c, 3.0, out=a), out=a)),
        "numba copy": 2 * n_bytes / _best_s(lambda: copy(a, b)),
        "numba triad": 3 * n_bytes / _best_s(lambda: triad(a, b, c, 3.0)),
    }
    del a, b, c
    # The same copy on arrays of one padded field of the benchmark grid (9 MB): the kernels'
    # working sets fit in this machine's last-level cache, so this is their roofline, the
    # large-array figures the memory's.
    field_doubles = int(np.prod([n + 5 for n in CELLS]))
    a, b = np.zeros(field_doubles), np.ones(field_doubles)
    copy(a, b)
    stream["numba copy, one field"] = 16 * field_doubles / _best_s(lambda: copy(a, b), repeats=20)
    stream["numpy copy, one field"] = 16 * field_doubles / _best_s(lambda: np.copyto(a, b), repeats=20)
    del a, b

    solver = _our_solver(CELLS, SIZE_M, COLUMN_M)
    for _ in range(3):
        solver.step(dt_s=DT_S)
    k = sk.SERIAL
    shape = solver.grid.padded_shape
    rng = np.random.default_rng(0)
    vel = [np.ascontiguousarray(q) for q in solver._velocity]
    rho = [np.full(shape, 500.0) + rng.uniform(size=shape) for _ in range(3)]
    mu = np.full(shape, 5e-4)
    inv_mu = 1.0 / mu
    taus = [np.empty(shape) for _ in range(3)]
    p = solver._pressure_field
    grav = np.zeros(shape)
    out = [np.empty(shape) for _ in range(3)]
    inv_h = tuple(1.0 / h for h in solver.grid.spacing_m)
    phi = solver._phi
    full = (phi > 0.5).astype(float)
    nodes = float(np.prod(shape))
    rows = []

    def measure(name, arrays_moved, call):
        call()
        seconds = _best_s(call)
        rows.append((name, arrays_moved * 8, seconds, arrays_moved * 8 * nodes / seconds))

    measure("edge_stresses (4 in, 3 out)", 7,
            lambda: k.edge_stresses(*vel, inv_mu, inv_h, *taus))
    measure("momentum_stage, x (9 in, 2 out)", 11,
            lambda: k.momentum_stage(*vel, vel[0], rho[0], (1, 0, 0), taus[0], (0, 1, 0), taus[1], (0, 0, 1), mu, p,
                                     grav, DT_S, inv_h, True, 1, out[0], out[1]))
    measure("vof_sweep, x (3 in, 3 out, +1 flux re-read)", 7,
            lambda: k.vof_sweep(phi, full, vel[0], 0, DT_S * 0.5, solver.grid.spacing_m[0], out[0], out[1], out[2]))
    measure("cell_properties (3 in, 3 out)", 6,
            lambda: k.cell_properties(phi, solver._alpha_s, solver._rho_solid, RHO_WATER, RHO_AIR, MU_WATER, MU_AIR,
                                      MU_WATER, out[0], out[1], mu.copy()))
    level = solver._pressure.levels[0]
    cells_fine = float(np.prod(level.shape))
    colours = np.array((0, 1, 0, 1), dtype=np.int64)
    d_pad = solver._pressure._d_pad  # the CG's operator: float64 d and weights
    kd_pad = np.zeros(d_pad.shape)
    cycle_bytes, cg_bytes = level.p_pad.itemsize, d_pad.itemsize
    planes = (level.p_pad, level.f_plane, *level.weight_planes, level.diagonal)
    measure_cells = [
        ("pressure smoother, 2 sweeps pipelined (p in/out, f, 3 weights, diagonal)", 7 * cycle_bytes,
         lambda: pk.smooth_pipelined(*planes, colours)),
        ("pressure smoother, 1 colour pass (p in/out, f, 3 weights, diagonal)", 7 * cycle_bytes,
         lambda: pk.SERIAL.smooth_colour(*planes, 0)),
        ("pressure K d and <d, K d> (d, 3 weights in, Kd out)", 5 * cg_bytes,
         lambda: pk.SERIAL.neg_laplacian_dot(d_pad, *level.exact_weight_planes, kd_pad)),
    ]
    for name, moved_bytes, call in measure_cells:
        call()
        seconds = _best_s(call)
        rows.append((name, moved_bytes, seconds, moved_bytes * cells_fine / seconds))
    return {"stream": stream, "kernels": rows}


def _child(kind, threads, extra=(), ranks=1):
    """Run this script's `--child kind` with `threads` numba threads, under `mpirun -n ranks`
    when ranks > 1 (rank 0's JSON line is the result)."""
    env = dict(os.environ, OMP_NUM_THREADS=str(threads), NUMBA_NUM_THREADS=str(threads), OMP_WAIT_POLICY="PASSIVE",
               OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    command = [sys.executable, __file__, "--child", kind, *extra]
    if ranks > 1:
        command = ["mpirun", "-n", str(ranks), "-x", "OMP_NUM_THREADS", "-x", "NUMBA_NUM_THREADS",
                   "-x", "OMP_WAIT_POLICY"] + command
    out = subprocess.run(command, env=env, capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"child {kind} with {threads} thread(s), {ranks} rank(s) failed:\n{out.stderr[-3000:]}")
    return json.loads([line for line in out.stdout.splitlines() if line.startswith("{")][0])


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=10, help="timed steps of each code (default 10)")
    parser.add_argument("--cores", type=int, nargs="+", choices=(1, 2), default=(1, 2))
    parser.add_argument("--front", action="store_true", help="also the small case against Martin & Moyce")
    parser.add_argument("--child", choices=("speed", "front", "bandwidth"), help=argparse.SUPPRESS)
    parser.add_argument("--child-steps", type=int, default=10, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child == "speed":
        result = child_speed(args.child_steps, warmup=2)
        if int(os.environ.get("OMPI_COMM_WORLD_RANK", 0)) == 0:
            print(json.dumps(result))
        return 0
    if args.child == "front":
        print(json.dumps(child_front()))
        return 0
    if args.child == "bandwidth":
        print(json.dumps(child_bandwidth()))
        return 0
    if args.steps < 2:
        parser.error(f"--steps must be >= 2, got {args.steps}")
    try:
        foam.openfoam_environment()
    except foam.OpenFOAMMissing as missing:
        print(missing, file=sys.stderr)
        return 2

    cells = int(np.prod(CELLS))
    print(f"dam break {CELLS[0]}x{CELLS[1]}x{CELLS[2]} = {cells} cells, dt {DT_S} s fixed, "
          f"{args.steps} timed steps each")
    with tempfile.TemporaryDirectory(suffix="_compare") as work:
        for cores in args.cores:
            print(f"\n--- {cores} core(s) ---")
            ours_runs = []
            for threads, ranks in ((cores, 1),) + (((1, cores),) if cores > 1 else ()):
                print(f"ours, {threads} thread(s) x {ranks} rank(s), before: {_load()}")
                ours = _child("speed", threads, ("--child-steps", str(args.steps)), ranks=ranks)
                print(f"  wall {ours['wall_s_per_step']:.3f} s/step -> {cells / ours['wall_s_per_step'] / 1e6:.3f} M "
                      f"cell-steps/s; CPU {ours['cpu_s_per_step']:.3f} s/step; pressure solve "
                      f"{100 * ours['pressure_share']:.0f} % of the step (PCG iterations per step "
                      f"{ours['pressure_iterations'][0]} .. {ours['pressure_iterations'][-1]}); peak memory "
                      f"{ours['bytes_per_cell']:.0f} B/cell")
                ours_runs.append((f"{threads} thread(s) x {ranks} rank(s)", ours))
            print(f"interFoam, {cores} rank(s), before: {_load()}")
            rusage_before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
            theirs = foam.run_interfoam_dam_break(
                Path(work) / f"ranks{cores}", CELLS, SIZE_M, COLUMN_M, DT_S, n_steps=args.steps + 4,
                ranks=cores, n_warmup=2, sample_every_steps=args.steps + 4)
            rss = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
            memory = (f"; peak memory {rss * 1024 / cells:.0f} B/cell (largest child process)"
                      if cores == 1 and rss > rusage_before else "")
            print(f"  wall {theirs['wall_s_per_step']:.3f} s/step -> {theirs['cell_steps_per_s_wall'] / 1e6:.3f} M "
                  f"cell-steps/s; CPU (rank 0) {theirs['cpu_s_per_step']:.3f} s/step; GAMG p_rgh "
                  f"{100 * theirs['pressure']['solver_share']:.0f} % of the loop{memory}")
            print(f"  after: {_load()}")
            for label, ours in ours_runs:
                print(f"RATIO ours ({label}) / interFoam on {cores} core(s): wall "
                      f"{theirs['wall_s_per_step'] / ours['wall_s_per_step']:.2f}x, CPU "
                      f"{theirs['cpu_s_per_step'] / (ours['cpu_s_per_step'] / cores):.2f}x "
                      f"(ours' CPU seconds over its threads and ranks)")

        print(f"\n--- memory bandwidth, 1 thread, {_load()} ---")
        bw = _child("bandwidth", 1)
        memory_bw = bw["stream"]["numba copy"]
        field_bw = bw["stream"]["numba copy, one field"]
        for name, value in bw["stream"].items():
            print(f"  {name:22s} {value / 1e9:6.2f} GB/s")
        print(f"  {'kernel (arrays moved)':62s} B/node  ms/call   GB/s  of copy: 256 MiB  one field")
        for name, per_node, seconds, rate in bw["kernels"]:
            print(f"  {name:62s} {per_node:5d} {seconds * 1e3:8.2f} {rate / 1e9:6.2f} {100 * rate / memory_bw:12.1f} % "
                  f"{100 * rate / field_bw:8.1f} %")

        if args.front:
            print(f"\n--- front along the floor, a = 2.25 in, 40x10x30 cells, {_load()} ---")
            ours = _child("front", 1)
            a_m = 2.25 * foam.INCH_M
            n_a = 8
            t_end_s = 3.0 / math.sqrt(2 * foam.GRAVITY_M_S2 / a_m)
            n_steps = int(math.ceil(t_end_s / (8e-3 / n_a)))
            theirs = foam.run_interfoam_dam_break(
                Path(work) / "small", cells=(5 * n_a, 5 * n_a // 4, 15 * n_a // 4),
                size_m=(5 * a_m, 1.25 * a_m, 3.75 * a_m), water_column_m=(a_m, None, 2 * a_m),
                dt_s=8e-3 / n_a, n_steps=n_steps, sample_every_steps=max(1, n_steps // 16))
            print("       T   Z ours  Z interFoam  Z Martin & Moyce 1952")
            foam_front = np.array(theirs["front"])
            for _, _, t_nondim, z_ours in ours["front"]:
                z_foam = np.interp(t_nondim, foam_front[:, 2], foam_front[:, 3])
                print(f"  {t_nondim:6.3f} {z_ours:7.3f} {z_foam:12.3f} {foam._martin_moyce_at(t_nondim):10.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
