"""Share of the exchange in one coupled step, and the YADE bridge's cost per coupling step.

Case: a 128 x 64 x 128 grid (1,048,576 cells, h = 0.01 m; counts the pressure multigrid can
coarsen to 8 x 4 x 8) full of water, 1,000 gravel clumps of 4-8 members (bench_exchange.py's
random clumps, moving downstream at 1 m/s through still water) in the lower half.  Times, wall-clock, best of
`REPEATS`:
  - particles to grid (exchange.solid_fraction_and_velocity + the loop's per-cell density),
  - one fluid step at its stable dt (the solid force density, fluid/solid_force.py, included),
  - grid to particles (exchange.body_forces_and_torques),
and prints the exchange's share of the coupled step (goal < 10 %).  Then, in YADE, 1,000
clumps of 4 spheres: BodyBridge.read() and apply_loads() (setPermF/setPermT) per call.
Run:  OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 PYTHONPATH=$PWD /usr/bin/python3 bench/bench_coupled_step.py
The machine is shared (2 cores): figures are noisy; the CPU seconds of the process are printed
beside the wall time.
"""
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_exchange import gravel_clumps  # noqa: E402

import yade_scripts  # noqa: E402,F401  (OMP_NUM_THREADS before yade)
from coupling.exchange import body_forces_and_torques  # noqa: E402
from coupling.loop import CoupledLoop  # noqa: E402
from fluid.boundary import NoSlipWall  # noqa: E402
from fluid.grid import MacGrid  # noqa: E402
from fluid.solver import FluidSolver  # noqa: E402

REPEATS = 3
SHAPE = (128, 64, 128)
SPACING_M = 0.01
N_CLUMP = 1000
SPEED_MS = 1.0   # clump speed through still water


def best_of(func, repeats=REPEATS):
    best_wall = best_cpu = np.inf
    result = None
    for _ in range(repeats):
        wall, cpu = time.perf_counter(), time.process_time()
        result = func()
        best_wall = min(best_wall, time.perf_counter() - wall)
        best_cpu = min(best_cpu, time.process_time() - cpu)
    return best_wall, best_cpu, result


class FrozenDem:
    """The bodies as the loop reads them, without a DEM (the bench times the fluid side)."""

    def __init__(self, clumps):
        centre, quat, velocity, omega, member_body, offset, radius = clumps
        self.state = SimpleNamespace(centre_m=centre, orientation_wxyz=quat, velocity_m_s=velocity,
                                     angular_velocity_rad_s=omega)
        self.member_body, self.member_offset_m, self.member_radius_m = member_body, offset, radius
        self.body_density_kg_m3 = np.full(len(centre), 2650.0)
        self.dt_max_s = 1e-4
        self.gravity_m_s2 = np.array([0.49, 0.0, -9.80])

    def read(self):
        return self.state


def fluid_side():
    rng = np.random.default_rng(1)
    extent = np.array(SHAPE) * SPACING_M
    clumps = gravel_clumps(rng, N_CLUMP, [0.1, 0.1, 0.1], [extent[0] - 0.1, extent[1] - 0.1, 0.5 * extent[2]])
    # bench_exchange's clumps spin and fly at random (1 m/s, 10 rad/s in all directions), which
    # overlapping clumps cannot do; here they move together downstream as gravel in the flow does
    centre, quat, _, _, member_body, offset, radius = clumps
    velocity = np.array([SPEED_MS, 0.0, 0.0]) + rng.normal(0, 0.05 * SPEED_MS, (N_CLUMP, 3))
    omega = rng.normal(0, 10.0 * SPEED_MS, (N_CLUMP, 3))
    dem = FrozenDem((centre, quat, velocity, omega, member_body, offset, radius))
    grid = MacGrid((0.0, 0.0, 0.0), (SPACING_M,) * 3, SHAPE)
    fluid = FluidSolver(grid, {f: NoSlipWall() for f in ("x-", "x+", "y-", "y+", "z-", "z+")}, dem.gravity_m_s2)
    fluid.set_phi(np.ones(SHAPE))
    loop = CoupledLoop(fluid, dem)

    def to_grid():
        alpha, u_solid, shares = loop._particles_to_grid(dem.state)
        return alpha, u_solid, shares, loop._solid_density(shares)

    to_grid()                                  # numba compilation
    wall_p2g, cpu_p2g, (alpha, u_solid, shares, rho) = best_of(to_grid)
    fluid.step(None, alpha, u_solid, rho)   # compilation, hierarchy
    wall_fluid, cpu_fluid, _ = best_of(lambda: fluid.step(None, alpha, u_solid, rho))

    def to_bodies():
        return body_forces_and_torques(fluid.solid_force_density, shares, loop.grid.cell_volume_m3, dem.state.centre_m)

    to_bodies()
    wall_g2p, cpu_g2p, _ = best_of(to_bodies)
    exchange_wall = wall_p2g + wall_g2p
    total = exchange_wall + wall_fluid
    print(f"grid {SHAPE} = {np.prod(SHAPE):,} cells, {N_CLUMP} clumps, {len(dem.member_body)} members")
    print(f"  particles to grid: {wall_p2g * 1e3:8.1f} ms wall ({cpu_p2g * 1e3:.1f} ms CPU)")
    print(f"  fluid step:        {wall_fluid * 1e3:8.1f} ms wall ({cpu_fluid * 1e3:.1f} ms CPU)")
    print(f"  grid to particles: {wall_g2p * 1e3:8.1f} ms wall ({cpu_g2p * 1e3:.1f} ms CPU)")
    print(f"  exchange share of the coupled step: {100 * exchange_wall / total:.1f} % (goal < 10 %)")


def bridge_side():
    from yade import O, utils
    from yade_scripts.bridge import BodyBridge
    O.reset()
    ids = []
    for n in range(N_CLUMP):
        x = 0.2 * (n % 40)
        y = 0.2 * (n // 40)
        members = [utils.sphere((x + dx, y, 0.0), 0.02) for dx in (0.0, 0.025, 0.05, 0.075)]
        clump_id, _ = O.bodies.appendClumped(members)
        ids.append(clump_id)
    bridge = BodyBridge(ids)
    force = np.random.default_rng(2).normal(size=(N_CLUMP, 3))
    wall_read, cpu_read, _ = best_of(bridge.read, 10)
    wall_apply, cpu_apply, _ = best_of(lambda: bridge.apply_loads(force, force), 10)
    print(f"YADE bridge, {N_CLUMP} clumps of 4 spheres:")
    print(f"  read():        {wall_read * 1e3:6.2f} ms wall ({cpu_read * 1e3:.2f} ms CPU)")
    print(f"  apply_loads(): {wall_apply * 1e3:6.2f} ms wall ({cpu_apply * 1e3:.2f} ms CPU)")


if __name__ == "__main__":
    fluid_side()
    bridge_side()
