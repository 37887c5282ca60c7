"""Dam break in a tank: the collapse of a water column, against Martin & Moyce (1952).

Martin & Moyce (1952), "An experimental study of the collapse of liquid columns on a rigid
horizontal plane", Phil. Trans. R. Soc. Lond. A 244, 312-324: a column of width a = 2.25 in
(0.05715 m) and height 2a released at the end wall of a tank; the surge front along the floor,
Z = x/a, against T = t sqrt(2 g / a).  Here the tank is 5a long and 2.5a high (free-slip walls,
a no-slip floor), water and air; `tank.cells_y` cells across (1: a 2D run, periodic across).
Times are set in seconds (`run.end_time_s`, `run.output_interval_s`); the defaults are their
T = 3.4 and T = 0.5 at a = 0.05715 m (0.1835 s and 0.0270 s), and the records carry T beside t.

The front is the water length of the floor's cell row, h sum(phi) over it, which reads the front
to a fraction of a cell while the row behind it is full.

Run:  /usr/bin/python3 cases/dam_break.py --set grid.cells_per_a=8 --out runs/dam_break
      mpirun -n 2 /usr/bin/python3 cases/dam_break.py --out runs/dam_break   (the tank cut into 2 slabs along x)
Output in DIR: params.json; front.h5 (t_s, T, Z) every step; fields.h5 + fields.xdmf (ParaView) every
`run.output_interval_s` and at the end; state.h5, the solver's whole state at the end (run.start_state
takes one: a run may continue another's on any rank count); summary.json (T and Z at the end).
"""
import contextlib
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from coupling.case import parse_case_args, require, require_positive  # noqa: E402
from coupling.simulation import Simulation  # noqa: E402
from coupling.timeseries import TimeSeriesFile  # noqa: E402
from fluid.boundary import FreeSlipWall, NoSlipWall, Periodic  # noqa: E402
from fluid.constants import GRAVITY_M_S2  # noqa: E402
from fluid.grid import MacGrid  # noqa: E402
from fluid.output import FieldWriter, load_state, save_state  # noqa: E402
from fluid.parallel import SlabDecomposition, world  # noqa: E402
from fluid.solver import FluidSolver  # noqa: E402

MARTIN_MOYCE_A_M = 0.05715                                   # their a = 2.25 in


def time_scale_per_s(width_m):
    """sqrt(2 g / a): Martin & Moyce's T = t sqrt(2 g / a) per second of t."""
    return math.sqrt(2.0 * GRAVITY_M_S2 / width_m)


# ----------------------------------------------------------------------------------------------
# Parameters
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Column:
    width_m: float = MARTIN_MOYCE_A_M    # a
    height_over_width: float = 2.0       # their n^2 = 2 column

    def __post_init__(self):
        require_positive(self, "width_m", "height_over_width")


@dataclass(frozen=True)
class Tank:
    length_over_width: float = 5.0
    height_over_width: float = 2.5
    cells_y: int = 1                     # 1: 2D (periodic across); more: a 3D tank of that many cells

    def __post_init__(self):
        require(self.length_over_width > 1, "length_over_width", "must be > 1 (the column must fit)",
                self.length_over_width)
        require_positive(self, "height_over_width")
        require(self.cells_y >= 1, "cells_y", "must be >= 1", self.cells_y)


@dataclass(frozen=True)
class Grid:
    cells_per_a: int = 8

    def __post_init__(self):
        require(self.cells_per_a >= 2, "cells_per_a", "must be >= 2", self.cells_per_a)


@dataclass(frozen=True)
class Run:
    end_time_s: float = 3.4 / time_scale_per_s(MARTIN_MOYCE_A_M)        # T = 3.4 at a = 2.25 in
    output_interval_s: float = 0.5 / time_scale_per_s(MARTIN_MOYCE_A_M)  # fields.h5 every T = 0.5 there
    start_state: str = ""                # a state.h5 of an earlier run to continue from ("" = at rest)

    def __post_init__(self):
        require_positive(self, "end_time_s", "output_interval_s")


@dataclass(frozen=True)
class Params:
    column: Column = field(default_factory=Column)
    tank: Tank = field(default_factory=Tank)
    grid: Grid = field(default_factory=Grid)
    run: Run = field(default_factory=Run)

    def __post_init__(self):
        require(self.column.height_over_width < self.tank.height_over_width, "column.height_over_width",
                "must be below tank.height_over_width", self.column.height_over_width)


# ----------------------------------------------------------------------------------------------
# Scene
# ----------------------------------------------------------------------------------------------
def build(params, comm):
    """The tank and its solver (cut over comm's ranks), the column of water at rest in it."""
    a = params.column.width_m
    n = params.grid.cells_per_a
    h = a / n
    shape = (round(params.tank.length_over_width * n), params.tank.cells_y,
             round(params.tank.height_over_width * n))
    grid = MacGrid((0.0, 0.0, 0.0), (h, h, h), shape)
    walls = {face: FreeSlipWall() for face in ("x-", "x+", "y-", "y+", "z+")}
    walls["z-"] = NoSlipWall()                     # the tank floor
    if params.tank.cells_y == 1:
        walls["y-"] = walls["y+"] = Periodic()
    solver = FluidSolver(grid, walls, (0.0, 0.0, -GRAVITY_M_S2), decomposition=SlabDecomposition(grid, comm))
    x = solver.grid.cell_centres_m(0)[:, None, None]
    z = solver.grid.cell_centres_m(2)[None, None, :]
    column = (x < a) & (z < params.column.height_over_width * a)
    solver.set_phi(column + np.zeros(solver.grid.shape))
    return solver


# ----------------------------------------------------------------------------------------------
# Gauges
# ----------------------------------------------------------------------------------------------
def front_over_a(solver, a):
    """Z: the water length of the floor row (mean over y) over a.  Collective."""
    floor_row = solver.phi[:, :, 0]
    return solver.decomposition.sum(float(np.sum(floor_row))) / floor_row.shape[1] * solver.grid.spacing_m[0] / a


# ----------------------------------------------------------------------------------------------
# Run
# ----------------------------------------------------------------------------------------------
def run(params, out_dir, comm=None, quiet=False):
    """Run to run.end_time_s; the summary (summary.json, written by rank 0).  comm: None, under
    mpirun all ranks, else one."""
    comm = world() if comm is None else comm
    out_dir = Path(out_dir)
    sim = Simulation("dam_break", params, out_dir, comm=comm, quiet=quiet)
    a = params.column.width_m
    scale = time_scale_per_s(a)                    # T = t * scale
    end_time_s = params.run.end_time_s
    with sim.timed("setup"), sim.aborting_all_ranks():
        solver = build(params, comm)
        if params.run.start_state:
            load_state(params.run.start_state, solver)
        # the driver's clock starts at 0 s; a continued run starts at its state's time, and so does
        # its schedule (fields at the start, then at the next multiples of the interval)
        sim.time_s = solver.time_s
        fields = FieldWriter(out_dir / "fields.h5", solver.global_grid, rank=comm.rank)
        z_front = front_over_a(solver, a)
    report = fields_step = series = None

    def step():
        nonlocal report, z_front
        with sim.timed("fluid"):
            report = solver.step(dt_max_s=end_time_s - solver.time_s)    # the last step ends on end_time_s
        with sim.timed("output"):
            z_front = front_over_a(solver, a)
            if series is not None:
                series.append(t_s=solver.time_s, T=solver.time_s * scale, Z=z_front)
        return solver.time_s

    def write_fields(_time_s):
        nonlocal fields_step
        with sim.timed("output"):
            fields.write_solver(solver)
            fields_step = solver.step_index

    def progress():
        if report is None:
            return {}
        return {"T": f"{solver.time_s * scale:.4f}", "Z": f"{z_front:.4f}", "dt_s": f"{report.dt_s:.3g}",
                "pressure_iterations": report.pressure_iterations}

    series_file = TimeSeriesFile(out_dir / "front.h5", parameters={"case": "dam_break", "a_m": a},
                                 units={"t_s": "s", "T": "1", "Z": "1"}) if sim.writes else contextlib.nullcontext()
    with series_file as series:
        if series is not None:
            series.append(t_s=solver.time_s, T=solver.time_s * scale, Z=z_front)
        sim.every(params.run.output_interval_s, write_fields, "fields")
        sim.run(step, end_time_s, progress=progress)
    with sim.timed("output"), sim.aborting_all_ranks():
        if fields_step != solver.step_index:
            fields.write_solver(solver)            # the end, where it fell between two intervals
        save_state(out_dir / "state.h5", solver)
        water_volume_m3 = solver.water_volume_m3()
    return sim.finish({"T": solver.time_s * scale, "Z": z_front, "grid_shape": list(solver.global_grid.shape),
                       "water_volume_m3": water_volume_m3})


def main(argv):
    params, out_dir, _ = parse_case_args(Params(), argv, __doc__, default_out="runs/dam_break")
    summary = run(params, out_dir)
    if world().rank == 0:
        print(json.dumps({key: value for key, value in summary.items() if key != "provenance"}))


if __name__ == "__main__":
    main(sys.argv[1:])
