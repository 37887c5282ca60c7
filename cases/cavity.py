"""Lid-driven cavity: the classic check of the viscous and advective terms (Ghia, Ghia & Shin 1982).

A square cavity of side L = 1 m, walls no-slip, the lid (y = L) sliding at U = 1 m/s along x;
one fluid of density 1 kg/m^3 and viscosity mu = rho U L / Re; 2D (one periodic cell in z).
The run goes until the flow is steady: max |du/dt| < steady_tol_per_s (in U^2/L units), or
until t_max_s.  It writes, in units of L and U:

    DIR/profiles.h5    y, u  (u on the vertical centreline x = L/2, walls included)
                       x, v  (v on the horizontal centreline y = L/2, walls included)
    DIR/params.json    the resolved parameters

Run:  /usr/bin/python3 cases/cavity.py --set reynolds=100 --set cells=64 --out runs/cavity100
      (under `mpirun -n N` the cavity is cut into N slabs along x; rank 0 writes)
Run time (1 thread, on a busy 2-core machine): Re 100 on 32^2 cells 1.3 min (1400 steps);
Re 400 on 48^2 about 17 min (3150 steps); Re 1000 on 40^2 about 7 min (3430 steps).
"""
import sys
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from coupling.case import parse_case_args, require, write_params  # noqa: E402
from fluid.advection import LIMITERS  # noqa: E402
from fluid.boundary import NoSlipWall, Periodic  # noqa: E402
from fluid.grid import MacGrid  # noqa: E402
from fluid.parallel import SlabDecomposition, world  # noqa: E402
from fluid.solver import FluidSolver, PhaseProperties, SolverSettings  # noqa: E402


@dataclass(frozen=True)
class Cavity:
    reynolds: float = 100.0
    cells: int = 64
    steady_tol_per_s: float = 1e-4
    t_max_s: float = 200.0
    limiter: str = "koren"

    def __post_init__(self):
        require(self.reynolds > 0, "reynolds", "must be > 0", self.reynolds)
        require(self.cells >= 8 and self.cells % 2 == 0, "cells", "must be an even integer >= 8", self.cells)
        require(self.steady_tol_per_s > 0, "steady_tol_per_s", "must be > 0", self.steady_tol_per_s)
        require(self.t_max_s > 0, "t_max_s", "must be > 0", self.t_max_s)
        require(self.limiter in LIMITERS, "limiter", f"must be one of {tuple(LIMITERS)}", self.limiter)


def run_cavity(params, comm=None):
    """Run to steady state; returns dict(y, u, x, v, time_s, steps, steady) on rank 0 of comm
    (None elsewhere; comm None: under mpirun all ranks, else one)."""
    comm = world() if comm is None else comm
    n = params.cells
    h = 1.0 / n
    grid = MacGrid((0.0, 0.0, 0.0), (h, h, h), (n, n, 1))
    boundaries = {"x-": NoSlipWall(), "x+": NoSlipWall(), "y-": NoSlipWall(),
                  "y+": NoSlipWall(velocity_m_s=(1.0, 0.0, 0.0)), "z-": Periodic(), "z+": Periodic()}
    fluid = PhaseProperties(rho_water_kg_m3=1.0, mu_water_Pa_s=1.0 / params.reynolds)
    solver = FluidSolver(grid, boundaries, (0.0, 0.0, 0.0), fluid, SolverSettings(limiter=params.limiter),
                         decomposition=SlabDecomposition(grid, comm))
    solver.set_phi(np.ones(solver.grid.shape))
    steady = False
    previous = solver.velocity
    while solver.time_s < params.t_max_s:
        report = solver.step()
        current = solver.velocity
        rate = solver.decomposition.max(max(np.max(np.abs(c - p)) for c, p in zip(current, previous))) / report.dt_s
        previous = current
        if rate < params.steady_tol_per_s:
            steady = True
            break
    whole = solver.gather_fields()
    if whole is None:
        return None
    u, v = whole["u"], whole["v"]
    y = np.concatenate([[0.0], grid.cell_centres_m(1), [1.0]])
    x = np.concatenate([[0.0], grid.cell_centres_m(0), [1.0]])
    u_centre = np.concatenate([[0.0], u[n // 2, :, 0], [1.0]])
    v_centre = np.concatenate([[0.0], v[:, n // 2, 0], [0.0]])
    return dict(y=y, u=u_centre, x=x, v=v_centre, time_s=solver.time_s, steps=solver.step_index, steady=steady)


def write_profiles(out_dir, result):
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with h5py.File(out_dir / "profiles.h5", "w") as f:
        for key in ("y", "u", "x", "v"):
            f.create_dataset(key, data=result[key])
        f.attrs["time_s"] = result["time_s"]
        f.attrs["steps"] = result["steps"]
        f.attrs["steady"] = result["steady"]


def main(argv):
    params, out_dir = parse_case_args(Cavity(), argv, __doc__, default_out="runs/cavity")
    result = run_cavity(params)
    if result is None:  # not rank 0
        return
    write_params(out_dir, params, "cavity")
    write_profiles(out_dir, result)
    state = "steady" if result["steady"] else "NOT steady (t_max_s reached)"
    print(f"cavity Re {params.reynolds:g}, {params.cells}^2 cells: {state} at t = {result['time_s']:.2f} s "
          f"after {result['steps']} steps; profiles in {out_dir / 'profiles.h5'}")


if __name__ == "__main__":
    main(sys.argv[1:])
