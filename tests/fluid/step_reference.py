"""Two short runs of FluidSolver.step that touch every stage, for the bit-for-bit check of
test_step_regression.py.  `python3 tests/fluid/step_reference.py OUT.npz` writes their fields;
tests/fluid/data/step_reference.npz was written so (one numba thread, this build), and the test
holds the solver to it.

A: a water column and a moving, partly forced sphere of solid in a closed box under tilted gravity,
   Koren transport, Smagorinsky viscosity, the stable dt;
B: a periodic box of water with a Taylor-Green velocity, central transport, fixed dt."""
import sys

import numba
import numpy as np

from fluid import FluidSolver, MacGrid, NoSlipWall, Periodic, SolverSettings

FACES = ("x-", "x+", "y-", "y+", "z-", "z+")


def run_a(steps=6):
    h = 0.01
    grid = MacGrid((0.0, 0.0, 0.0), (h, h, h), (16, 8, 12))
    solver = FluidSolver(grid, {f: NoSlipWall() for f in FACES}, (0.5, 0.0, -9.81), settings=SolverSettings(les=True))
    x, y, z = np.meshgrid(*(grid.cell_centres_m(a) for a in range(3)), indexing="ij")
    solver.set_phi(((x < 0.06) & (z < 0.06)).astype(float))
    reports = []
    for n in range(steps):
        centre = np.array([0.07 + 0.002 * n, 0.04, 0.05 - 0.001 * n])
        distance = np.sqrt((x - centre[0]) ** 2 + (y - centre[1]) ** 2 + (z - centre[2]) ** 2)
        alpha = np.clip((0.025 - distance) / h + 0.5, 0.0, 1.0)
        u_solid = np.zeros((3,) + grid.shape)
        u_solid[0], u_solid[2] = 0.2, -0.1
        reports.append(solver.step(None, alpha, u_solid, 2650.0, alpha_forced=0.8 * alpha))
    return solver, reports


def run_b(steps=3):
    n = 12
    h = 2 * np.pi / n
    grid = MacGrid((0.0, 0.0, 0.0), (h, h, h), (n, n, n))
    solver = FluidSolver(grid, {f: Periodic() for f in FACES}, (0.0, 0.0, 0.0),
                         settings=SolverSettings(limiter="central"))
    solver.set_phi(np.ones(grid.shape))
    xf, yc, zc = np.meshgrid(grid.face_positions_m(0), grid.cell_centres_m(1), grid.cell_centres_m(2),
                             indexing="ij")
    xc, yf, zv = np.meshgrid(grid.cell_centres_m(0), grid.face_positions_m(1), grid.cell_centres_m(2),
                             indexing="ij")
    u = 0.01 * np.sin(xf) * np.cos(yc) * np.cos(zc)
    v = -0.01 * np.cos(xc) * np.sin(yf) * np.cos(zv)
    solver.set_velocity(u, v, np.zeros(grid.public_shape(2)))
    reports = [solver.step(0.05) for _ in range(steps)]
    return solver, reports


def fields():
    """The two runs' end states and step scalars, on one numba thread."""
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        out = {}
        for name, run in (("a", run_a), ("b", run_b)):
            solver, reports = run()
            for axis, u in enumerate(solver.velocity):
                out[f"{name}_velocity_{axis}"] = u
            out[f"{name}_phi"] = solver.phi
            out[f"{name}_pressure"] = solver.pressure_pa
            out[f"{name}_solid_force"] = solver.solid_force_density
            out[f"{name}_dt"] = np.array([r.dt_s for r in reports])
            out[f"{name}_iterations"] = np.array([r.pressure_iterations for r in reports])
        return out
    finally:
        numba.set_num_threads(threads)


def host_cpu():
    """The CPU numba compiles for (name and features): the pressure solve's dot products may
    add in any order (fastmath 'reassoc'), so their last bits depend on the vector width."""
    import llvmlite.binding as llvm
    return f"{llvm.get_host_cpu_name()} {llvm.get_host_cpu_features().flatten()}"


if __name__ == "__main__":
    np.savez_compressed(sys.argv[1], cpu=np.array(host_cpu()), **fields())
