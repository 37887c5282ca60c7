"""Dam break in a tank: the collapse of a water column, against Martin & Moyce (1952).

Martin & Moyce (1952), "An experimental study of the collapse of liquid columns on a rigid
horizontal plane", Phil. Trans. R. Soc. Lond. A 244, 312-324: a column of width a = 2.25 in
(0.05715 m) and height 2a released at the end wall of a tank; the surge front along the floor,
Z = x/a, against T = t sqrt(2 g / a).  Here the tank is 5a long and 2.5a high (free-slip walls,
a no-slip floor), water and air; `tank.cells_y` cells across (1: a 2D run, periodic across).

The front is the water length of the floor's cell row, h sum(phi) over it, which reads the front
to a fraction of a cell while the row behind it is full.

Run:  /usr/bin/python3 cases/dam_break.py --set grid.cells_per_a=8 --out runs/dam_break
      mpirun -n 2 /usr/bin/python3 cases/dam_break.py --out runs/dam_break   (the tank cut into 2 slabs along x)
Output in DIR: params.json; front.h5 (t_s, T, Z); fields.h5 + fields.xdmf (ParaView) every
`output.field_interval_T`; state.h5, the solver's whole state at the end (run.start_state takes
one: a run may continue another's on any rank count); summary.json.
"""
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from coupling.case import parse_case_args, require, write_params  # noqa: E402
from coupling.progress import ProgressLog  # noqa: E402
from coupling.timeseries import TimeSeriesFile  # noqa: E402
from fluid.boundary import FreeSlipWall, NoSlipWall, Periodic  # noqa: E402
from fluid.constants import GRAVITY_M_S2  # noqa: E402
from fluid.grid import MacGrid  # noqa: E402
from fluid.output import FieldWriter, load_state, save_state  # noqa: E402
from fluid.parallel import SlabDecomposition, world  # noqa: E402
from fluid.solver import FluidSolver  # noqa: E402


@dataclass(frozen=True)
class Column:
    width_m: float = 0.05715             # a, Martin & Moyce's 2.25 in
    height_over_width: float = 2.0       # their n^2 = 2 column

    def __post_init__(self):
        require(self.width_m > 0, "width_m", "must be > 0", self.width_m)
        require(self.height_over_width > 0, "height_over_width", "must be > 0", self.height_over_width)


@dataclass(frozen=True)
class Tank:
    length_over_width: float = 5.0
    height_over_width: float = 2.5
    cells_y: int = 1                     # 1: 2D (periodic across); more: a 3D tank of that many cells

    def __post_init__(self):
        require(self.length_over_width > 1, "length_over_width", "must be > 1 (the column must fit)",
                self.length_over_width)
        require(self.height_over_width > 0, "height_over_width", "must be > 0", self.height_over_width)
        require(self.cells_y >= 1, "cells_y", "must be >= 1", self.cells_y)


@dataclass(frozen=True)
class Grid:
    cells_per_a: int = 8

    def __post_init__(self):
        require(self.cells_per_a >= 2, "cells_per_a", "must be >= 2", self.cells_per_a)


@dataclass(frozen=True)
class Run:
    end_T: float = 3.4                   # in T = t sqrt(2 g / a)
    start_state: str = ""                # a state.h5 of an earlier run to continue from ("" = at rest)

    def __post_init__(self):
        require(self.end_T > 0, "end_T", "must be > 0", self.end_T)


@dataclass(frozen=True)
class Output:
    field_interval_T: float = 0.5        # fields.h5 every this much T (and at the end)

    def __post_init__(self):
        require(self.field_interval_T > 0, "field_interval_T", "must be > 0", self.field_interval_T)


@dataclass(frozen=True)
class Params:
    column: Column = field(default_factory=Column)
    tank: Tank = field(default_factory=Tank)
    grid: Grid = field(default_factory=Grid)
    run: Run = field(default_factory=Run)
    output: Output = field(default_factory=Output)

    def __post_init__(self):
        require(self.column.height_over_width < self.tank.height_over_width, "column.height_over_width",
                "must be below tank.height_over_width", self.column.height_over_width)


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


def front_over_a(solver, a):
    """Z: the water length of the floor row (mean over y) over a.  Collective."""
    floor_row = solver.phi[:, :, 0]
    return solver.decomposition.sum(float(np.sum(floor_row))) / floor_row.shape[1] * solver.grid.spacing_m[0] / a


def run(params, out_dir, comm=None, quiet=False):
    comm = world() if comm is None else comm
    writes = comm.rank == 0
    if writes:
        out_dir.mkdir(parents=True, exist_ok=True)
        write_params(out_dir, params, "dam_break")
    a = params.column.width_m
    solver = build(params, comm)
    if params.run.start_state:
        load_state(params.run.start_state, solver)
    scale = np.sqrt(2.0 * GRAVITY_M_S2 / a)         # T = t * scale
    end_time_s = params.run.end_T / scale
    fields = FieldWriter(out_dir / "fields.h5", solver.global_grid, rank=comm.rank)
    progress = ProgressLog(end_time_s) if writes and not quiet else None
    next_field_T = (np.floor(solver.time_s * scale / params.output.field_interval_T) + 1) * params.output.field_interval_T
    wall_start = time.time()
    series = TimeSeriesFile(out_dir / "front.h5", parameters={"case": "dam_break", "a_m": a},
                            units={"t_s": "s", "T": "1", "Z": "1"}) if writes else None
    try:
        fields.write_solver(solver)
        written_step = solver.step_index
        z_front = front_over_a(solver, a)
        if writes:
            series.append(t_s=solver.time_s, T=solver.time_s * scale, Z=z_front)
        while solver.time_s < end_time_s * (1 - 1e-12):
            report = solver.step(dt_max_s=end_time_s - solver.time_s)
            z_front = front_over_a(solver, a)
            if writes:
                series.append(t_s=solver.time_s, T=solver.time_s * scale, Z=z_front)
            if solver.time_s * scale >= next_field_T - 1e-12:
                fields.write_solver(solver)
                written_step = solver.step_index
                next_field_T += params.output.field_interval_T
            if progress is not None:
                progress.report(solver.time_s, T=solver.time_s * scale, Z=z_front, dt_s=report.dt_s,
                                pressure_iterations=report.pressure_iterations)
    finally:
        if series is not None:
            series.close()
    if written_step != solver.step_index:
        fields.write_solver(solver)
    save_state(out_dir / "state.h5", solver)
    summary = {"time_s": solver.time_s, "T": solver.time_s * scale, "Z": z_front, "steps": solver.step_index,
               "grid_shape": list(solver.global_grid.shape), "ranks": comm.size,
               "water_volume_m3": solver.water_volume_m3(), "wall_s": time.time() - wall_start}
    if writes:
        (out_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


def main(argv):
    params, out_dir = parse_case_args(Params(), argv, __doc__, default_out="runs/dam_break")
    summary = run(params, out_dir)
    if world().rank == 0:
        print(json.dumps(summary))


if __name__ == "__main__":
    main(sys.argv[1:])
