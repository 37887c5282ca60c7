"""Finite-difference one-fluid solver for water, air and solid on a staggered Cartesian grid.

Knows nothing of YADE: the solid reaches it as a volume fraction and a velocity per cell.

    grid = MacGrid(origin_m, spacing_m, shape)
    solver = FluidSolver(grid, {face: NoSlipWall() | FreeSlipWall() | Periodic()
                                      | DischargeInflow(...) | FreeOutflow()}, gravity_m_s2,
                         decomposition=SlabDecomposition(grid, world()))   # None: one rank
    solver.set_phi(phi)                 # arrays of this rank's slab, solver.grid
    solver.add_body_force(UniformForceDensity((dpdx, 0, 0)))   # optional contributions
    report = solver.step(dt_s=None, alpha_s=..., u_solid=..., rho_solid=...)
    solver.solid_force_density          # (3, nx, ny, nz) N/m^3 on the solid, this slab
    FieldWriter(path_h5, grid, rank).write_solver(solver)    # gathered, rank 0 writes
"""
from .boundary import DischargeInflow, FreeOutflow, FreeSlipWall, NoSlipWall, Periodic
from .constants import GRAVITY_M_S2
from .contributions import Gravity, SmagorinskyViscosity, UniformForceDensity
from .grid import MacGrid
from .output import FieldWriter, load_state, save_state
from .parallel import SlabDecomposition, world
from .solver import FluidSolver, FluidStepError, PhaseProperties, SolverSettings, StepReport

__all__ = ["DischargeInflow", "FreeOutflow", "FreeSlipWall", "NoSlipWall", "Periodic", "GRAVITY_M_S2", "Gravity",
           "SmagorinskyViscosity", "UniformForceDensity", "MacGrid", "FieldWriter", "load_state", "save_state",
           "SlabDecomposition", "world", "FluidSolver", "FluidStepError", "PhaseProperties", "SolverSettings",
           "StepReport"]
