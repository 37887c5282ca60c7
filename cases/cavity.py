"""Lid-driven cavity: the classic check of the viscous and advective terms (Ghia, Ghia & Shin 1982).

A square cavity of side L = 1 m, walls no-slip, the lid (y = L) sliding at U = 1 m/s along x;
one fluid of density 1 kg/m^3 and viscosity mu = rho U L / Re; 2D (one periodic cell in z).
The run goes until the flow is steady: max |du/dt| < run.steady_tol_per_s (in U^2/L units), or
until run.end_time_s.  It writes, in units of L and U:

    DIR/profiles.h5    y, u  (u on the vertical centreline x = L/2, walls included)
                       x, v  (v on the horizontal centreline y = L/2, walls included)
    DIR/params.json    the resolved parameters, with the run's provenance
    DIR/summary.json   steady or not, simulated time, steps, wall time

Run:  /usr/bin/python3 cases/cavity.py --set flow.reynolds=100 --set grid.cells=64 --out runs/cavity100
      (under `mpirun -n N` the cavity is cut into N slabs along x; rank 0 writes)
Run time (1 thread, the 2-core machine half loaded, one-core copy bandwidth 17 GB/s), to the
default steady_tol: Re 400 on 48^2 cells 72 s (3152 steps); Re 1000 on 64^2 186 s (5641 steps).
"""
import sys
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from coupling.case import parse_case_args, require, require_positive  # noqa: E402
from coupling.simulation import Simulation  # noqa: E402
from fluid.advection import LIMITERS  # noqa: E402
from fluid.boundary import NoSlipWall, Periodic  # noqa: E402
from fluid.grid import MacGrid  # noqa: E402
from fluid.parallel import SlabDecomposition, world  # noqa: E402
from fluid.solver import FluidSolver, PhaseProperties, SolverSettings  # noqa: E402


# ----------------------------------------------------------------------------------------------
# Parameters
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Flow:
    reynolds: float = 100.0              # Re = rho U L / mu (rho = 1 kg/m3, U = 1 m/s, L = 1 m)

    def __post_init__(self):
        require_positive(self, "reynolds")


@dataclass(frozen=True)
class Grid:
    cells: int = 64                      # per side (even: the centrelines fall on cell faces)

    def __post_init__(self):
        require(self.cells >= 8 and self.cells % 2 == 0, "cells", "must be an even integer >= 8", self.cells)


@dataclass(frozen=True)
class Scheme:
    limiter: str = "koren"               # the advection limiter (fluid.advection.LIMITERS)

    def __post_init__(self):
        require(self.limiter in LIMITERS, "limiter", f"must be one of {tuple(LIMITERS)}", self.limiter)


@dataclass(frozen=True)
class Run:
    end_time_s: float = 200.0            # the run stops here if the flow is not steady before
    steady_tol_per_s: float = 1e-4       # steady: max |du/dt| below this (U^2 / L units)

    def __post_init__(self):
        require_positive(self, "end_time_s", "steady_tol_per_s")


@dataclass(frozen=True)
class Params:
    flow: Flow = field(default_factory=Flow)
    grid: Grid = field(default_factory=Grid)
    scheme: Scheme = field(default_factory=Scheme)
    run: Run = field(default_factory=Run)


# ----------------------------------------------------------------------------------------------
# Scene
# ----------------------------------------------------------------------------------------------
def build(params, comm):
    """The cavity full of fluid at rest, the lid moving, cut over comm's ranks."""
    n = params.grid.cells
    h = 1.0 / n
    grid = MacGrid((0.0, 0.0, 0.0), (h, h, h), (n, n, 1))
    boundaries = {"x-": NoSlipWall(), "x+": NoSlipWall(), "y-": NoSlipWall(),
                  "y+": NoSlipWall(velocity_m_s=(1.0, 0.0, 0.0)), "z-": Periodic(), "z+": Periodic()}
    fluid = PhaseProperties(rho_water_kg_m3=1.0, mu_water_pa_s=1.0 / params.flow.reynolds)
    solver = FluidSolver(grid, boundaries, (0.0, 0.0, 0.0), fluid, SolverSettings(limiter=params.scheme.limiter),
                         decomposition=SlabDecomposition(grid, comm))
    solver.set_phi(np.ones(solver.grid.shape))
    return solver


# ----------------------------------------------------------------------------------------------
# Gauges
# ----------------------------------------------------------------------------------------------
def centreline_profiles(solver):
    """dict(y, u, x, v): u on x = L/2 and v on y = L/2, walls included, on rank 0 (None elsewhere).
    Collective."""
    whole = solver.gather_fields()
    if whole is None:
        return None
    grid, n = solver.global_grid, solver.global_grid.shape[0]
    u, v = whole["u"], whole["v"]
    return dict(y=np.concatenate([[0.0], grid.cell_centres_m(1), [1.0]]),
                u=np.concatenate([[0.0], u[n // 2, :, 0], [1.0]]),
                x=np.concatenate([[0.0], grid.cell_centres_m(0), [1.0]]),
                v=np.concatenate([[0.0], v[:, n // 2, 0], [0.0]]))


def write_profiles(out_dir, profiles, time_s, steps, steady):
    with h5py.File(Path(out_dir) / "profiles.h5", "w") as f:
        for key in ("y", "u", "x", "v"):
            f.create_dataset(key, data=profiles[key])
        f.attrs["time_s"] = time_s
        f.attrs["steps"] = steps
        f.attrs["steady"] = steady


# ----------------------------------------------------------------------------------------------
# Run
# ----------------------------------------------------------------------------------------------
def step_to_steady(solver, params):
    """Step the solver until max |du/dt| < run.steady_tol_per_s or run.end_time_s; returns
    (steady, the last max |du/dt| in 1/s).  For scripts that take the case's steady flow without
    its outputs; `run` does the same step by step under the driver."""
    previous = solver.velocity
    while solver.time_s <= params.run.end_time_s:
        report = solver.step()
        current = solver.velocity
        rate_per_s = solver.decomposition.max(max(np.max(np.abs(c - p)) for c, p in zip(current, previous))) \
            / report.dt_s
        previous = current
        if rate_per_s < params.run.steady_tol_per_s:
            return True, rate_per_s
    return False, rate_per_s


def run(params, out_dir, comm=None, quiet=False):
    """Run to steady state (or run.end_time_s); the summary (summary.json, written by rank 0).
    comm: None, under mpirun all ranks, else one."""
    comm = world() if comm is None else comm
    sim = Simulation("cavity", params, out_dir, comm=comm, quiet=quiet)
    with sim.timed("setup"), sim.aborting_all_ranks():
        solver = build(params, comm)
    previous, rate_per_s, steady = solver.velocity, np.inf, False

    def step():
        nonlocal previous, rate_per_s, steady
        with sim.timed("fluid"):
            report = solver.step()
        current = solver.velocity
        change = max(np.max(np.abs(c - p)) for c, p in zip(current, previous))
        rate_per_s = solver.decomposition.max(change) / report.dt_s
        previous = current
        if rate_per_s < params.run.steady_tol_per_s:     # the same on every rank (a global max)
            steady = True
            sim.stop(f"steady: max |du/dt| below run.steady_tol_per_s = {params.run.steady_tol_per_s:g} /s")
        return solver.time_s

    sim.run(step, params.run.end_time_s, progress=lambda: {"max_du_dt_per_s": f"{rate_per_s:.3g}"})
    with sim.timed("output"), sim.aborting_all_ranks():
        profiles = centreline_profiles(solver)
        if profiles is not None:
            write_profiles(out_dir, profiles, solver.time_s, solver.step_index, steady)
    return sim.finish({"reynolds": params.flow.reynolds, "cells": params.grid.cells, "steady": steady,
                       "max_du_dt_per_s": rate_per_s})


def main(argv):
    params, out_dir, _ = parse_case_args(Params(), argv, __doc__, default_out="runs/cavity")
    summary = run(params, out_dir)
    if world().rank == 0:
        state = "steady" if summary["steady"] else "NOT steady (run.end_time_s reached)"
        print(f"cavity Re {params.flow.reynolds:g}, {params.grid.cells}^2 cells: {state} at "
              f"t = {summary['simulated_time_s']:.2f} s after {summary['steps']} steps; "
              f"profiles in {out_dir / 'profiles.h5'}")


if __name__ == "__main__":
    main(sys.argv[1:])
