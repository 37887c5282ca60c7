"""Driver for tests/parallel/test_mpi_runs.py: a sphere that crosses the cuts between slabs.

A periodic channel (x) of still water, free-slip walls across, no gravity; a gravel sphere (2650
kg/m3, 4 cells across) launched along x at U from 30 % of the length.  The water's drag slows it
while it travels about 40 % of the length, so on 2 and 4 ranks it crosses a cut, and while it
straddles one its force is the sum of two slabs' parts.
Run under mpirun (or alone): crossing_sphere.py OUT.h5 [steps]; rank 0 writes t, x, u (sphere
centre and velocity along x), force_x_n, and the slab starts.
"""
import sys

import h5py
import numpy as np

import yade_scripts  # noqa: F401  (OMP_NUM_THREADS before yade)
from yade import O, utils
from yade.wrapper import ForceResetter, FrictMat, NewtonIntegrator

from coupling.loop import CoupledLoop, DemOnFirstRank
from fluid.boundary import FreeSlipWall, Periodic
from fluid.grid import MacGrid
from fluid.parallel import SlabDecomposition, world
from fluid.solver import FluidSolver, PhaseProperties
from yade_scripts.dem_driver import YadeDem

CELLS = (32, 12, 12)
H_M = 0.0025
DIAMETER_M = 4 * H_M
SPEED_M_S = 0.05
RHO_WATER_KG_M3 = 1000.0
RHO_GRAVEL_KG_M3 = 2650.0


def main(out_path, n_steps):
    comm = world()
    grid = MacGrid((0.0, 0.0, 0.0), (H_M,) * 3, CELLS)
    walls = {face: FreeSlipWall() for face in ("y-", "y+", "z-", "z+")}
    walls["x-"] = walls["x+"] = Periodic()
    properties = PhaseProperties(rho_water_kg_m3=RHO_WATER_KG_M3, mu_water_pa_s=1e-3, rho_solid_kg_m3=RHO_GRAVEL_KG_M3)
    decomposition = SlabDecomposition(grid, comm, periodic_x=True)
    fluid = FluidSolver(grid, walls, (0.0, 0.0, 0.0), properties, decomposition=decomposition)
    fluid.set_phi(np.ones(fluid.grid.shape))
    dem = None
    if comm.rank == 0:
        O.reset()
        material = O.materials.append(FrictMat(young=1e7, poisson=0.3, density=RHO_GRAVEL_KG_M3))
        length_m = CELLS[0] * H_M
        sphere = O.bodies.append(utils.sphere((0.3 * length_m, 6 * H_M, 6 * H_M), 0.5 * DIAMETER_M,
                                              material=material))
        O.bodies[sphere].state.vel = (SPEED_M_S, 0.0, 0.0)
        O.engines = [ForceResetter(), NewtonIntegrator(gravity=(0.0, 0.0, 0.0), damping=0.0)]
        dem = YadeDem([sphere], dt_max_s=1e-3)
    loop = CoupledLoop(fluid, DemOnFirstRank(dem, comm))
    rows = []
    for _ in range(n_steps):
        report = loop.step()
        state = loop.dem.read()
        rows.append((report.time_s, state.centre_m[0, 0], state.velocity_m_s[0, 0], report.force_n[0, 0]))
    if comm.rank == 0:
        table = np.array(rows)
        with h5py.File(out_path, "w") as f:
            for column, name in enumerate(("t", "x", "u", "force_x_n")):
                f.create_dataset(name, data=table[:, column])
            f.attrs["slab_starts"] = decomposition.starts
            f.attrs["h_m"] = H_M
            f.attrs["diameter_m"] = DIAMETER_M
            f.attrs["speed_m_s"] = SPEED_M_S


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]) if len(sys.argv) > 2 else 40)
