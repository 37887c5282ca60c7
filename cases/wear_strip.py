"""A patch of the invert's flat bottom under a steady stream of gravel, worn through layer after layer.

What is simulated.  A slab of the paper's concrete (bonded 0.02 m spheres, sigma_t0 = 2.7e6 Pa,
C_w = 1.1e-7 m3/J; yade_scripts/invert_builder.py and invert_scene.py) in a cell that is periodic
along the flow and across it: a patch of the channel's bottom away from its sides, with gravel of
the paper's five sizes circulating over it.  DEM only: the water is not computed.  Its pull stands
in as a quadratic drag towards the water's velocity plus buoyancy on every stone and fragment
(yade_scripts/stream.py, C_d = 0.4), on the paper's 1:20 slope.  The stones' solid volume per bed
area is that of the paper's stream, q_s / (b U) = 0.0083 / (0.6 x 3.3) = 4.2e-3 m (0.6 m bottom
width assumed, U the Manning velocity of cases/invert.py).

The abrasion model runs as everywhere (yade_scripts/abrasion.py): only what the stones and fragments
lose at contacts with the concrete is booked, nothing is capped; spheres wear through and leave,
the ones under them are exposed; bonds break under load against the lowered strengths and spheres
with no bond left leave as fragments, carried off (taken out of the patch after one strip length).
The acceleration factor is the paper's 4800 (33.3 h of the experiment in 25 s); at it the most-hit
place loses three sphere layers in well under the default run.  The run stops early, saying so, if
the wear reaches the lowest layer (the bottom of the concrete modelled).

Run (about 7 minutes on one core of this 2-core machine, the energy budget included; it stops once
the wear reaches the lowest layer):
    yade -x cases/wear_strip.py [--set key=value ...] [--out DIR]
    /usr/bin/python3 cases/wear_strip.py --help            (every parameter and its default)
    mpirun -n N /usr/bin/python3 cases/wear_strip.py ...   (DEM only: rank 0 runs it, the others wait asleep)
It runs under the driver (coupling/simulation.py): the step is a block of DEM steps up to the next
output time.  Output in DIR: params.json (with the run's provenance); series.h5 (time series with
units: maximum and centre-line depth, worn and fractured volume, the plan-view depth map on
map_cell_m cells and the depth along the centre line); gravel.pvd and concrete.pvd (ParaView:
Point Gaussian scaled by radius_m; the concrete carries gamma_f); summary.json (`stopped` says
whether the end time or the lowest layer ended the run); energy_budget.json and energy_budget.png,
the mechanical energy budget of the run, exact for the leapfrog (yade_scripts/energy_budget.py,
docs/energy.md), whose terms series.h5 also holds at every output time.  The budget about doubles
the cost of a DEM step (bench/energy_budget_cost.py).
"""
from yade_scripts.launcher import leave_yade_launcher

leave_yade_launcher()   # `yade -x` opens network servers; continue under /usr/bin/python3

import sys
from dataclasses import asdict, dataclass, field

import numpy as np

import yade_scripts  # noqa: F401  (OMP_NUM_THREADS before yade)
from yade import O

from coupling.case import parse_case_args, require, require_positive
from coupling.simulation import GuardError, Simulation, run_on_first_rank
from coupling.timeseries import TimeSeriesFile
from coupling.vtk_output import VtuSeries
from yade_scripts import gravel as gravel_lib
from yade_scripts import energy_budget, invert_scene, materials
from yade_scripts.invert_builder import InvertSection, retire
from yade_scripts.stream import WaterPull, concrete_frame, stone_frame


# ----------------------------------------------------------------------------------------------
# Parameters
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Strip:
    length_m: float = 0.6                # along the flow, periodic
    width_m: float = 0.4                 # across it, periodic
    layers: int = 6                      # concrete thickness in sphere layers (the lowest is the foundation)
    bed_slope: float = 1.0 / 20.0        # paper

    def __post_init__(self):
        require_positive(self, "length_m", "width_m", "bed_slope")
        require(self.layers >= 2, "layers", "must be >= 2", self.layers)


@dataclass(frozen=True)
class Stream:
    stone_volume_per_bed_area_m: float = 4.2e-3    # the paper's stream (module docstring)
    water_velocity_m_s: float = 3.3                # Manning velocity of the paper's flow (cases/invert.py)
    water_density_kg_m3: float = 1000.0

    def __post_init__(self):
        require_positive(self, "stone_volume_per_bed_area_m", "water_velocity_m_s", "water_density_kg_m3")


@dataclass(frozen=True)
class WearStripCase:
    strip: Strip = field(default_factory=Strip)
    concrete: invert_scene.Concrete = field(default_factory=invert_scene.Concrete)
    gravel: invert_scene.Gravel = field(default_factory=invert_scene.Gravel)
    stream: Stream = field(default_factory=Stream)
    abrasion: invert_scene.Abrasion = field(default_factory=invert_scene.Abrasion)
    run: invert_scene.Run = field(default_factory=invert_scene.Run)


# ----------------------------------------------------------------------------------------------
# The scene
# ----------------------------------------------------------------------------------------------
def build_scene(p, rng):
    """Periodic cell, materials, engines, the slab, the stones above it; returns (engine, stone ids, pull)."""
    O.reset()
    d = p.concrete.sphere_diameter_m
    length = d * round(p.strip.length_m / d)       # whole lattice cells, so the lattice closes across the seams
    width = d * round(p.strip.width_m / d)
    O.periodic = True
    O.cell.setBox(length, width, 100.0)
    gravel_id, concrete_id = invert_scene.add_materials(p.concrete, p.gravel)
    gravity = invert_scene.gravity_in_channel_frame(p.strip.bed_slope)
    materials.assemble_engines(gravity, concrete_damping=p.concrete.lattice_damping)
    O.trackEnergy = True
    section = InvertSection(bottom_width_m=width, depth_m=p.strip.layers * d, reach_length_m=length)
    invert = invert_scene.build_concrete(section, p.concrete, concrete_id, origin_m=(0.0, 0.5 * width, 0.0))
    volume = p.stream.stone_volume_per_bed_area_m * length * width
    plan = gravel_lib.plan_gravel(volume * p.gravel.density_kg_m3, p.gravel.sizes_m, p.gravel.mass_fractions,
                                  p.gravel.density_kg_m3, rng)
    engine = invert_scene.abrasion_engine(invert, p, gravel_id,
                                          invert_scene.time_steps_s(plan, p.gravel, p.concrete, p.run.time_step_safety))
    # the stones start just above the bed, moving at half the water's velocity: a stream already
    # under way, not a drop from a height
    height = 2.0 * float(gravel_lib.bounding_radius_m(plan).max()) + 0.02
    created = gravel_lib.feed_clumps(plan, np.arange(len(plan.mass_kg)), (0.0, 0.0, 0.0), (length, width, height),
                                     (0.5 * p.stream.water_velocity_m_s, 0.0, 0.0), gravel_id, rng)
    stones = [clump_id for clump_id, _ in created]
    pull = WaterPull((p.stream.water_velocity_m_s, 0.0, 0.0), p.stream.water_density_kg_m3, gravity)
    for clump_id in stones:
        pull.add(clump_id, p.gravel.density_kg_m3)
    return engine, stones, pull, length, width


class Fragments:
    """Fragments drift with the water; each leaves the patch once it has travelled one strip length."""

    def __init__(self, engine, pull, length_m, density_kg_m3):
        self.engine, self.pull, self.length_m, self.density_kg_m3 = engine, pull, length_m, density_kg_m3
        self.start_x = {}
        self.carried_off = 0

    def update(self):
        engine = self.engine
        for body_id in engine.fragment_body_id[engine.fragment_alive].tolist():
            if body_id not in self.start_x:
                self.start_x[body_id] = O.bodies[body_id].state.pos[0]
                self.pull.add(body_id, self.density_kg_m3)
        gone = [b for b, x0 in self.start_x.items() if O.bodies[b].state.pos[0] - x0 > self.length_m]
        for body_id in gone:
            retire(body_id)
            del self.start_x[body_id]
        if gone:
            self.pull.drop(gone)
            engine.bodies_erased(gone)
            self.carried_off += len(gone)


# ----------------------------------------------------------------------------------------------
# Gauges
# ----------------------------------------------------------------------------------------------
SERIES_UNITS = {
    "time_s": "s", "max_depth_m": "m", "centre_line_depth_m": "m", "max_layers_worn": "-",
    "worn_volume_m3": "m3", "fractured_volume_m3": "m3", "booked_energy_j": "J",
    "worn_through_spheres": "-", "fractured_spheres": "-", "depth_map_m": "m", "centre_line_depth_profile_m": "m",
    **energy_budget.SERIES_UNITS}


class Gauges:
    """What the patch records at each output time: the depth map and its centre line, the worn and
    fractured totals (series.h5), the stones and the concrete (gravel.pvd, concrete.pvd)."""

    def __init__(self, p, engine, stones, budget, length_m, width_m, out_dir):
        self.engine, self.stones, self.budget = engine, stones, budget
        self.energy_times_s, self.energy_records = [], []     # for energy_budget.png
        cell = p.abrasion.map_cell_m
        self.x_edges = np.linspace(0.0, length_m, max(1, round(length_m / cell)) + 1)
        self.y_edges = np.linspace(0.0, width_m, max(1, round(width_m / cell)) + 1)
        self.centre_row = np.argmin(np.abs(0.5 * (self.y_edges[1:] + self.y_edges[:-1]) - 0.5 * width_m))
        self.series = TimeSeriesFile(out_dir / "series.h5", parameters=asdict(p), units=SERIES_UNITS,
                                     attributes={"map_x_edges_m": self.x_edges, "map_y_edges_m": self.y_edges})
        self.gravel_frames, self.concrete_frames = VtuSeries(out_dir, "gravel"), VtuSeries(out_dir, "concrete")
        self.time_s = None        # of the last record
        self.depth_m = None       # the last record's depth map

    def record(self, time_s):
        engine = self.engine
        depth = engine.abrasion_depth_m(self.x_edges, self.y_edges)
        s = engine.summary()
        energy = energy_budget.series_record(self.budget.budget()[0])
        self.energy_times_s.append(time_s)
        self.energy_records.append(energy)
        self.series.append(**energy, time_s=time_s, max_depth_m=depth.max(), centre_line_depth_m=depth[:, self.centre_row].mean(),
                           max_layers_worn=self.layers_worn(), worn_volume_m3=s["worn_volume_m3"],
                           fractured_volume_m3=s["fractured_volume_m3"], booked_energy_j=s["booked_energy_j"],
                           worn_through_spheres=s["worn_through_spheres"], fractured_spheres=s["fractured_spheres"],
                           depth_map_m=depth, centre_line_depth_profile_m=depth[:, self.centre_row])
        self.gravel_frames.write(time_s, *stone_frame(self.stones))
        self.concrete_frames.write(time_s, *concrete_frame(engine))
        self.time_s, self.depth_m = time_s, depth

    def layers_worn(self):
        return int(invert_scene.lattice_columns_worn(self.engine).max())

    def progress(self):
        """The progress line's quantities, from the last record (the steps end at output times)."""
        s = self.engine.summary()
        return dict(max_depth=f"{1e3 * self.depth_m.max():.1f} mm", layers_worn=self.layers_worn(),
                    worn=s["worn_through_spheres"], fractured=s["fractured_spheres"])

    def close(self):
        self.series.close()


# ----------------------------------------------------------------------------------------------
# Run
# ----------------------------------------------------------------------------------------------
class DemBlock:
    """The driver's step: DEM steps (YADE's, the energy budget's booking of it, then the abrasion
    engine's and the water's pull on the step just taken) up to the next output time or the end,
    the fragments' drift every 100 steps."""

    FRAGMENT_PERIOD_STEPS = 100

    def __init__(self, engine, pull, fragments, budget, output_interval_s, end_time_s):
        self.engine, self.pull, self.fragments, self.budget = engine, pull, fragments, budget
        self.output_interval_s, self.end_time_s = output_interval_s, end_time_s
        self.next_output_s = output_interval_s

    def __call__(self):
        # the block ends where the driver's schedule and end (both to 1e-12 relative) see it arrive
        target_s = min(self.next_output_s, self.end_time_s) * (1 - 1e-12)
        while O.time < target_s:
            O.step()
            self.budget.step()
            self.engine.step()
            self.pull.step()
            if O.iter % self.FRAGMENT_PERIOD_STEPS == 0:
                self.fragments.update()
            self.budget.after_changes()
            if self.engine.integrity_problem:
                raise GuardError(f"DEM step {O.iter}, t = {O.time:.6g} s: {self.engine.integrity_problem}")
        while self.next_output_s <= O.time * (1 + 1e-12) + 1e-15:
            self.next_output_s += self.output_interval_s
        return O.time


def main(argv):
    p, out_dir, _ = parse_case_args(WearStripCase(), argv, __doc__, default_out="runs/wear_strip")
    rng = np.random.default_rng(p.run.seed)
    sim = Simulation("wear_strip", p, out_dir, seeds={"run.seed": p.run.seed})
    with sim.timed("setup"):
        engine, stones, pull, length, width = build_scene(p, rng)
        fragments = Fragments(engine, pull, length, p.concrete.density_kg_m3)
        budget = energy_budget.EnergyBudget(engine, stones)
        gauges = Gauges(p, engine, stones, budget, length, width, out_dir)
    invert = engine.invert
    print(f"wear_strip: {length:g} m x {width:g} m patch, {len(invert.ids)} concrete spheres "
          f"({int(invert.dynamic.sum())} dynamic), {len(invert.bond_pairs)} bonds; {len(stones)} stones; "
          f"DEM dt = {O.dt:.3g} s ({engine.time_steps_s[1]:.3g} s with fragments); beta = {p.abrasion.acceleration_beta:g}; "
          f"OMP threads {O.numThreads}", flush=True)

    def record(time_s):
        with sim.timed("output"):
            gauges.record(time_s)

    def foundation_guard(time_s):
        """At each output time, after the record: once a sphere of the lowest layer is gone, the wear
        has gone through the concrete modelled, and the run ends there."""
        if engine.foundation_spheres_gone():
            sim.stop("the wear reached the bottom of the modelled concrete (raise strip.layers to go on)")
            print(f"wear_strip: stopping at {time_s:.3f} s: {sim.stopped}", flush=True)

    step = DemBlock(engine, pull, fragments, budget, p.run.output_interval_s, p.run.end_time_s)

    def timed_step():
        with sim.timed("dem"):
            return step()

    sim.every(p.run.output_interval_s, record, "output")
    sim.every(p.run.output_interval_s, foundation_guard, "foundation guard")
    sim.run(timed_step, p.run.end_time_s, progress=gauges.progress)
    if gauges.time_s != sim.time_s:      # an end between two output times
        record(sim.time_s)
    gauges.close()
    energy, energy_terms = budget.budget()
    energy_budget.write_budget(out_dir, energy)
    energy_budget.plot_budget(out_dir / "energy_budget.png", gauges.energy_times_s, gauges.energy_records)

    s = engine.summary()
    depth = gauges.depth_m
    summary = sim.finish({
        "dem_steps": O.iter,
        "sphere_diameter_m": p.concrete.sphere_diameter_m, "acceleration_beta": p.abrasion.acceleration_beta,
        "abrasion_coeff_m3_per_j": p.abrasion.abrasion_coeff_m3_per_j, "sigma_t0_pa": p.concrete.sigma_t0_pa,
        "stones": len(stones), "concrete_spheres": len(invert.ids),
        "lost_energy_j": s["lost_energy_j"], "booked_energy_j": s["booked_energy_j"],
        "excluded_energy_j": s["excluded_energy_j"],
        "worn_volume_m3": s["worn_volume_m3"], "fractured_volume_m3": s["fractured_volume_m3"],
        "abraded_volume_m3": s["abraded_volume_m3"],
        "worn_through_spheres": s["worn_through_spheres"], "fractured_spheres": s["fractured_spheres"],
        "fragments_carried_off": fragments.carried_off, "bonds_broken_by_load": s["bonds_broken_by_load"],
        "max_depth_m": float(depth.max()), "centre_line_depth_m": float(depth[:, gauges.centre_row].mean()),
        "centre_line_depth_profile_m": depth[:, gauges.centre_row].tolist(),
        "max_layers_worn": gauges.layers_worn(),
        "energy_budget_j": invert_scene.energy_budget_j(engine),
        "energy_terms_j": energy_terms,
        "energy_residual_over_work_in": energy["residual_j"] / energy["work_in_j"] if energy["work_in_j"] else None,
    })
    print(f"wear_strip: done. {sim.time_s:.3f} s simulated in {O.iter} DEM steps, wall {summary['wall_time_s']:.0f} s; "
          f"max depth {1e3 * summary['max_depth_m']:.1f} mm ({summary['max_layers_worn']} layers worn), "
          f"{summary['worn_through_spheres']} spheres worn through, {summary['fractured_spheres']} fractured; "
          f"worn {summary['worn_volume_m3']:.3g} m3 = C_w x booked {p.abrasion.abrasion_coeff_m3_per_j * summary['booked_energy_j']:.3g} m3. "
          f"Results in {out_dir}/", flush=True)
    return summary


if __name__ == "__main__":
    run_on_first_rank(main, sys.argv[1:])      # under mpirun: rank 0 runs the case, the others wait asleep
