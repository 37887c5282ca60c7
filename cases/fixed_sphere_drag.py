"""Drag on a fixed sphere in a uniform stream, against the Schiller-Naumann correlation.

A sphere of diameter D held fixed (u_solid = 0) in a box: uniform inflow U at x- (the discharge
U Ly Lz), free outflow (p = 0) at x+, free-slip side walls.  The drag coefficient
    Cd = F_x / (rho U^2 pi D^2 / 8)
is compared with Schiller & Naumann (1933), Cd = 24/Re (1 + 0.15 Re^0.687) (Clift, Grace & Weber
1978, "Bubbles, drops and particles", Table 5.2: within about 5 % for Re < 800).
The force is the fluid's `solid_force_density` (fluid/solid_force.py, the momentum the step
exchanged with the solid's faces), mapped to the body as the coupled loop does
(coupling/exchange.py).  No DEM is involved (the sphere does not move), so this needs no YADE.

Hydrodynamic radius: the forcing acts on the sphere of radius r - `forcing_retraction_cells` h
(default the coupled loop's, 0: the full sphere; coupling/loop.py says why, Breugem 2012 uses
0.3 h); its volume and force mapping stay the full sphere's.

Blockage: the box cross-section is `geometry.width_diameters` D square; the sphere blocks
pi/4 / width^2 of it (4.9 % at 4 D, 1.2 % at 8 D).  With free-slip walls the confinement raises
the drag; measured with this solver (same cells per diameter, Cd in a 4 D box over Cd in an 8 D
box): 1.050 at Re 10 and 1.047 at Re 100 at 4 cells/D (4 D over 12 D at Re 10: 1.053, so an 8 D
box is within 0.3 % of unconfined there), 1.061 at Re 10 and 1.041 at Re 100 at 8 cells/D
(forcing on r - 0.3 h: 1.052 and 1.036); 8 D over 12 D: 1.012 at Re 1 (4 cells/D) and 1.001 at
Re 100 (6 cells/D).  Cd is reported as
computed, with the blockage ratio; the validation runs (tests/cases) use the 8 D box, which is
the blockage correction.

Inlet distance: the default 2.5 D is too short.  Moving the inflow from 2.5 D to 5 D upstream
lowers Cd by 3.2 % (Re 10), 4.2 % (Re 100) and 4.7 % (Re 1) on the coarse grids; beyond 7.5 D it
changes Cd by less than 0.5 %; the outflow distance (5.5 D against 10.5 D) by nothing measurable
(docs/validation.md, whose grid series run with the inlet 8 D upstream).

Times are in seconds (`run.end_time_s`); the flow time D/U is 1 s at the defaults (D = 0.01 m,
U = 0.01 m/s), and the summary gives the end in D/U as well (`time_flow_units`).

Run (Re = 10, 8 cells per diameter, 64 x 32 x 32 cells, 5 D/U: about 2 min on one core; 8 D box:
64 x 64 x 64 cells, about 3 min at Re 100 for 6 D/U, shared machine):
    /usr/bin/python3 cases/fixed_sphere_drag.py --set flow.reynolds=10 --out DIR
    mpirun -n 2 /usr/bin/python3 cases/fixed_sphere_drag.py --out DIR   (the box cut into 2 slabs along x)
Output in DIR: params.json; drag.h5 (t, cd, force_x_n) every `run.output_interval_s`; summary.json
(final Cd, the correlation's, their ratio).
"""
import contextlib
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from coupling import exchange
from coupling.case import parse_case_args, require, require_positive
from coupling.loop import FORCING_RETRACTION_CELLS
from coupling.simulation import Simulation
from coupling.timeseries import TimeSeriesFile
from fluid.boundary import DischargeInflow, FreeOutflow, FreeSlipWall
from fluid.grid import MacGrid
from fluid.parallel import SlabDecomposition, world
from fluid.solver import FluidSolver, PhaseProperties


def schiller_naumann_cd(reynolds):
    """Cd = 24/Re (1 + 0.15 Re^0.687) (Schiller & Naumann 1933)."""
    return 24.0 / reynolds * (1.0 + 0.15 * reynolds ** 0.687)


@dataclass(frozen=True)
class Flow:
    reynolds: float = 10.0               # Re = rho U D / mu; mu follows from it
    velocity_m_s: float = 0.01           # U
    density_kg_m3: float = 1000.0

    def __post_init__(self):
        require_positive(self, "reynolds", "velocity_m_s", "density_kg_m3")


@dataclass(frozen=True)
class Geometry:
    diameter_m: float = 0.01
    length_diameters: float = 8.0        # box length along the stream
    width_diameters: float = 4.0         # square cross-section side
    upstream_diameters: float = 2.5      # sphere centre behind the inflow
    cells_per_diameter: int = 8
    forcing_retraction_cells: float = FORCING_RETRACTION_CELLS   # hydrodynamic radius r - this x h

    def __post_init__(self):
        require_positive(self, "diameter_m")
        require(self.width_diameters > 1, "width_diameters", "must be > 1", self.width_diameters)
        require(0.5 < self.upstream_diameters < self.length_diameters - 0.5, "upstream_diameters",
                "must keep the sphere inside the box", self.upstream_diameters)
        require(self.cells_per_diameter >= 2, "cells_per_diameter", "must be >= 2", self.cells_per_diameter)
        require(0 <= self.forcing_retraction_cells < self.cells_per_diameter / 2, "forcing_retraction_cells",
                "must be >= 0 and below the radius in cells", self.forcing_retraction_cells)


@dataclass(frozen=True)
class Run:
    end_time_s: float = 5.0              # 5 D/U at the defaults
    output_interval_s: float = 0.1       # drag.h5 every this much (0.1 D/U at the defaults)

    def __post_init__(self):
        require_positive(self, "end_time_s", "output_interval_s")


@dataclass(frozen=True)
class Params:
    flow: Flow = field(default_factory=Flow)
    geometry: Geometry = field(default_factory=Geometry)
    run: Run = field(default_factory=Run)


def build(params, comm=None):
    """(fluid, exchange grid, alpha_s, u_solid, alpha_forced, shares, sphere centre), the fluid cut
    over the ranks of comm (None: one rank) and the rest on this rank's slab."""
    geo, flow = params.geometry, params.flow
    d, n_d = geo.diameter_m, geo.cells_per_diameter
    h = d / n_d
    shape = (round(geo.length_diameters * n_d), round(geo.width_diameters * n_d), round(geo.width_diameters * n_d))
    grid = MacGrid((0.0, 0.0, 0.0), (h, h, h), shape)
    width_m = shape[1] * h
    boundaries = {"x-": DischargeInflow(flow.velocity_m_s * width_m * width_m, width_m, vertical_axis=2),
                  "x+": FreeOutflow(), "y-": FreeSlipWall(), "y+": FreeSlipWall(),
                  "z-": FreeSlipWall(), "z+": FreeSlipWall()}
    mu = flow.density_kg_m3 * flow.velocity_m_s * d / flow.reynolds
    properties = PhaseProperties(rho_water_kg_m3=flow.density_kg_m3, mu_water_pa_s=mu)
    fluid = FluidSolver(grid, boundaries, (0.0, 0.0, 0.0), properties, decomposition=SlabDecomposition(grid, comm))
    block = fluid.grid
    fluid.set_phi(np.ones(block.shape))
    u0 = np.full(block.public_shape(0), flow.velocity_m_s)
    fluid.set_velocity(u0, np.zeros(block.public_shape(1)), np.zeros(block.public_shape(2)))
    xgrid = exchange.ExchangeGrid(block.origin_m, block.spacing_m, block.shape)
    centre = np.array([[geo.upstream_diameters * d, 0.5 * width_m, 0.5 * width_m]])
    alpha_s, u_solid, shares = exchange.solid_fraction_and_velocity(
        xgrid, centre, np.array([[1.0, 0.0, 0.0, 0.0]]), np.zeros((1, 3)), np.zeros((1, 3)),
        np.array([0]), np.zeros((1, 3)), np.array([0.5 * d]))
    alpha_forced, _, _ = exchange.solid_fraction_and_velocity(
        xgrid, centre, np.array([[1.0, 0.0, 0.0, 0.0]]), np.zeros((1, 3)), np.zeros((1, 3)),
        np.array([0]), np.zeros((1, 3)), np.array([0.5 * d - geo.forcing_retraction_cells * h]))
    return fluid, xgrid, alpha_s, u_solid, np.minimum(alpha_forced, alpha_s), shares, centre


def run(params, out_dir, comm=None, quiet=False):
    """Run to run.end_time_s; the summary (summary.json, written by rank 0).  comm: None, under
    mpirun all ranks, else one."""
    comm = world() if comm is None else comm
    sim = Simulation("fixed_sphere_drag", params, out_dir, comm=comm, quiet=quiet)
    with sim.timed("setup"), sim.aborting_all_ranks():
        fluid, xgrid, alpha_s, u_solid, alpha_forced, shares, centre = build(params, comm)
    flow, d = params.flow, params.geometry.diameter_m
    dynamic_pressure_area = 0.5 * flow.density_kg_m3 * flow.velocity_m_s ** 2 * math.pi * d ** 2 / 4
    force_x_n = cd = math.nan                      # nothing exchanged before the first step
    series = None

    def step():
        nonlocal force_x_n, cd
        with sim.timed("fluid"):
            fluid.step(None, alpha_s, u_solid, flow.density_kg_m3, alpha_forced=alpha_forced)
        with sim.timed("exchange"):
            slab_force, _ = exchange.body_forces_and_torques(fluid.solid_force_density, shares,
                                                             xgrid.cell_volume_m3, centre)
            force_x_n = fluid.decomposition.sum_array(slab_force)[0, 0]
        cd = force_x_n / dynamic_pressure_area
        return fluid.time_s

    def record(time_s):
        if series is not None and fluid.step_index > 0:    # t = 0: no force exchanged yet
            with sim.timed("output"):
                series.append(t=time_s, cd=cd, force_x_n=force_x_n)

    series_file = TimeSeriesFile(Path(out_dir) / "drag.h5", units={"t": "s", "cd": "1", "force_x_n": "N"}) \
        if sim.writes else contextlib.nullcontext()
    with series_file as series:
        sim.every(params.run.output_interval_s, record, "output")
        sim.run(step, params.run.end_time_s, progress=lambda: {"cd": f"{cd:.4g}"})
    reference = schiller_naumann_cd(flow.reynolds)
    width = params.geometry.width_diameters
    return sim.finish({"reynolds": flow.reynolds, "cells_per_diameter": params.geometry.cells_per_diameter,
                       "cd": cd, "cd_schiller_naumann": reference, "ratio": cd / reference,
                       "blockage_area_ratio": math.pi / 4 / width ** 2,
                       "time_flow_units": fluid.time_s * flow.velocity_m_s / d})


def main(argv):
    params, out_dir, _ = parse_case_args(Params(), argv, __doc__, default_out="runs/fixed_sphere_drag")
    summary = run(params, out_dir)
    if world().rank == 0:
        print(json.dumps({key: value for key, value in summary.items() if key != "provenance"}))


if __name__ == "__main__":
    main(sys.argv[1:])
