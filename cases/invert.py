"""Gravel over the concrete invert of a steep flushing channel: a short reach of the paper's case.

Fukuda & Fukuoka simulate the invert-abrasion experiment of Fukuoka et al. (2004): a 45 m long
concrete channel on a 1:20 slope carrying 0.5 m3/s of water and 0.0083 m3/s of gravel of five sizes
(0.04-0.15 m); the invert is built of bonded 0.02 m concrete spheres (C_w = 1.1e-7 m3/J,
sigma_t0 = 2.7e6 Pa, acceleration factor beta = 4800).  This case is a short reach of that channel,
in the channel frame: x downstream along the bed, y across (centre line y = 0), z normal to the bed
(gravity tilted by the slope).  `cases/invert_paper.py` is the paper's full length and duration.

Stage reached: the DEM half with the abrasion model.  Gravel is fed at the upstream end at the
paper's volume rate; the water is not yet computed, so its pull on the stones stands in as a drag
towards the mean velocity of uniform flow (Manning, below) plus buoyancy (yade_scripts/stream.py).
Only what the stones lose at contacts with the concrete is booked on it (times beta); spheres wear
through and leave, the ones under them are exposed, and bonds break under load against the
lowered strengths (yade_scripts/abrasion.py).  The concrete, gravel and abrasion parameters and
their assumptions are yade_scripts/invert_scene.py's.

Assumptions the paper leaves open (each also in the parameters below):
- Cross-section: the paper shows it only as a figure (Fig. 6).  We take a flat bottom 0.6 m wide with
  side slopes of 30 deg rising 0.1 m, five sphere layers (0.1 m) of concrete, and smooth vertical
  walls above the slopes.
- Entry velocity and drag: Manning's formula with n = 0.014 s/m^(1/3) (finished concrete) for the
  discharge in the rectangle of the bottom width.

Run (about 6 minutes on one core with the defaults, 0.3 s simulated):
    yade -x cases/invert.py [--set key=value ...] [--out DIR]
    /usr/bin/python3 cases/invert.py --help            (every parameter and its default)
Output in DIR: params.json; gravel.pvd and concrete.pvd (ParaView: Point Gaussian scaled by
radius_m; the concrete carries gamma_f, booked_energy_j, dynamic); series.h5 (time series, with the
plan-view abrasion-depth map on map_cell_m cells); summary.json.
"""
from yade_scripts.launcher import leave_yade_launcher

leave_yade_launcher()   # `yade -x` opens network servers; continue under /usr/bin/python3

import math
import sys
import time
from dataclasses import asdict, dataclass, field

import numpy as np

import yade_scripts  # noqa: F401  (OMP_NUM_THREADS before yade)
from yade import O, utils

from coupling.case import FirstRankOnly, parse_case_args, require, require_positive, write_params, write_summary
from coupling.progress import ProgressLog
from coupling.timeseries import TimeSeriesFile
from coupling.vtk_output import VtuSeries
from yade_scripts import gravel as gravel_lib
from yade_scripts import invert_scene, materials
from yade_scripts.invert_builder import InvertSection, retire
from yade_scripts.stream import WaterPull, concrete_frame, kinetic_energy_j, stone_frame


# ----------------------------------------------------------------------------------------------
# Parameters
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Channel:
    reach_length_m: float = 1.0          # the paper's channel is 45 m; this is a short reach of it
    concrete_depth_m: float = 0.1        # assumed: five sphere layers
    bed_slope: float = 1.0 / 20.0        # tan of the bed angle (paper: 1:20)
    bottom_width_m: float = 0.6          # assumed (Fig. 6 only)
    side_slope_deg: float = 30.0         # assumed
    side_height_m: float = 0.1           # assumed: the slopes rise this much, then vertical walls
    wall_height_m: float = 0.6           # smooth side walls above the slopes, high enough for bouncing stones

    def __post_init__(self):
        require_positive(self, "reach_length_m", "concrete_depth_m", "bed_slope", "bottom_width_m", "wall_height_m")
        require(0 < self.side_slope_deg < 90, "side_slope_deg", "must lie in (0, 90)", self.side_slope_deg)
        require(self.side_height_m >= 0, "side_height_m", "must be >= 0", self.side_height_m)


@dataclass(frozen=True)
class Sediment:
    feed_rate_m3_s: float = 0.0083       # solid volume per second (paper)
    feed_interval_s: float = 0.05        # stones are released in batches this often
    feed_zone_length_m: float = 0.3      # batches appear over this length at the upstream end

    def __post_init__(self):
        require_positive(self, "feed_rate_m3_s", "feed_interval_s", "feed_zone_length_m")


@dataclass(frozen=True)
class Flow:
    discharge_m3_s: float = 0.5          # paper
    manning_n: float = 0.014             # finished concrete (assumed); gives the water's velocity
    water_density_kg_m3: float = 1000.0

    def __post_init__(self):
        require(self.discharge_m3_s > 0, "discharge_m3_s", "must be > 0", self.discharge_m3_s)
        require(self.manning_n > 0, "manning_n", "must be > 0", self.manning_n)
        require(self.water_density_kg_m3 > 0, "water_density_kg_m3", "must be > 0", self.water_density_kg_m3)


@dataclass(frozen=True)
class InvertCase:
    channel: Channel = field(default_factory=Channel)
    concrete: invert_scene.Concrete = field(default_factory=invert_scene.Concrete)
    gravel: invert_scene.Gravel = field(default_factory=invert_scene.Gravel)
    sediment: Sediment = field(default_factory=Sediment)
    flow: Flow = field(default_factory=Flow)
    abrasion: invert_scene.Abrasion = field(default_factory=invert_scene.Abrasion)
    run: invert_scene.Run = field(default_factory=lambda: invert_scene.Run(end_time_s=0.3))


# ----------------------------------------------------------------------------------------------
# Derived quantities
# ----------------------------------------------------------------------------------------------
def manning_uniform_flow(discharge_m3_s, width_m, slope, manning_n):
    """Depth h and mean velocity V of uniform flow in a wide-ish rectangle (SI Manning):
    Q = (1/n) A R^(2/3) S^(1/2), A = b h, R = b h / (b + 2 h); solved for h by bisection."""
    def discharge(h):
        area = width_m * h
        return area * (area / (width_m + 2 * h)) ** (2 / 3) * math.sqrt(slope) / manning_n
    low, high = 1e-6, 100.0
    for _ in range(200):
        mid = 0.5 * (low + high)
        low, high = (mid, high) if discharge(mid) < discharge_m3_s else (low, mid)
    depth = 0.5 * (low + high)
    return depth, discharge_m3_s / (width_m * depth)


# ----------------------------------------------------------------------------------------------
# The scene
# ----------------------------------------------------------------------------------------------
def build_scene(p, rng):
    """Materials, engines, invert, side walls, the abrasion engine and the gravel plan for the whole run."""
    O.reset()
    gravel_id, concrete_id = invert_scene.add_materials(p.concrete, p.gravel)
    gravity = invert_scene.gravity_in_channel_frame(p.channel.bed_slope)
    materials.assemble_engines(gravity, walls=True, concrete_damping=p.concrete.lattice_damping)
    section = InvertSection(bottom_width_m=p.channel.bottom_width_m, depth_m=p.channel.concrete_depth_m,
                            reach_length_m=p.channel.reach_length_m, side_slope_deg=p.channel.side_slope_deg,
                            side_height_m=p.channel.side_height_m)
    invert = invert_scene.build_concrete(section, p.concrete, concrete_id)
    half_width = section.outer_half_width_m()
    for side in (-1.0, 1.0):     # smooth walls above the slopes; they meet stones only (mask)
        O.bodies.append(utils.wall(side * half_width, axis=1, sense=-int(side), material=gravel_id,
                                   mask=materials.STONE_BIT))
    total_mass = p.sediment.feed_rate_m3_s * p.run.end_time_s * p.gravel.density_kg_m3
    plan = gravel_lib.plan_gravel(total_mass, p.gravel.sizes_m, p.gravel.mass_fractions, p.gravel.density_kg_m3, rng)
    engine = invert_scene.abrasion_engine(invert, p, gravel_id,
                                          invert_scene.time_steps_s(plan, p.gravel, p.concrete, p.run.time_step_safety))
    return engine, plan, gravel_id, half_width, gravity


class Feeder:
    """Releases the planned stones at the upstream end, batch by batch, at the volume rate."""

    def __init__(self, p, plan, material_id, entry_velocity_m_s, rng):
        self.plan, self.material_id, self.rng = plan, material_id, rng
        self.interval_s = p.sediment.feed_interval_s
        self.batch_volume_m3 = p.sediment.feed_rate_m3_s * self.interval_s
        self.volume_m3 = plan.mass_kg / p.gravel.density_kg_m3
        # Stones appear over the flat bottom's width, each just above it, as if carried in along the bed.
        self.half_bottom_m = 0.5 * p.channel.bottom_width_m
        self.feed_zone_length_m = p.sediment.feed_zone_length_m
        self.bounding_radius_m = gravel_lib.bounding_radius_m(plan)
        self.velocity = (entry_velocity_m_s, 0.0, 0.0)
        self.next_stone = 0
        self.next_time_s = 0.0
        self.fed_volume_m3 = 0.0

    def feed(self, time_s, clump_ids):
        if time_s + 1e-12 < self.next_time_s or self.next_stone >= len(self.volume_m3):
            return []
        self.next_time_s += self.interval_s
        owed = self.next_time_s / self.interval_s * self.batch_volume_m3 - self.fed_volume_m3
        cumulative = np.cumsum(self.volume_m3[self.next_stone:])
        count = int(np.searchsorted(cumulative, owed))
        if count == 0:
            return []
        indices = np.arange(self.next_stone, self.next_stone + count)
        fed = []
        for n in indices.tolist():      # one at a time, each in a box that just holds it above the bed
            top = 0.005 + 2.0 * self.bounding_radius_m[n] + 0.002
            created = gravel_lib.feed_clumps(self.plan, [n], (0.0, -self.half_bottom_m, 0.005),
                                             (self.feed_zone_length_m, self.half_bottom_m, top), self.velocity,
                                             self.material_id, self.rng, **_obstacles(clump_ids + fed))
            fed += [clump_id for clump_id, _ in created]
        self.next_stone += count
        self.fed_volume_m3 += float(self.volume_m3[indices].sum())
        return fed


def _obstacles(clump_ids):
    """The stones in the reach, as bounding spheres the new batch must not overlap."""
    centres, radii = [], []
    for clump_id in clump_ids:
        body = O.bodies[clump_id]
        centres.append(tuple(body.state.pos))
        radii.append(max(O.bodies[m].shape.radius + (O.bodies[m].state.pos - body.state.pos).norm()
                         for m in body.shape.members))
    return {"obstacle_centres_m": np.array(centres).reshape(-1, 3), "obstacle_radii_m": np.array(radii)}


def remove_passed_gravel(clump_ids, reach_length_m, density_kg_m3):
    """Take out the stones whose centre left the reach; returns (kept ids, gone ids, solid volume that passed)."""
    kept, gone, passed_volume = [], [], 0.0
    for clump_id in clump_ids:
        state = O.bodies[clump_id].state
        if state.pos[0] > reach_length_m or state.pos[2] < -1.0:
            passed_volume += state.mass / density_kg_m3
            gone.append(clump_id)
            retire(clump_id)
        else:
            kept.append(clump_id)
    return kept, gone, passed_volume


# ----------------------------------------------------------------------------------------------
# Run
# ----------------------------------------------------------------------------------------------
def main(argv, defaults=InvertCase(), case_name="invert", default_out="runs/invert", description=__doc__):
    p, out_dir = parse_case_args(defaults, argv, description, default_out=default_out)
    rng = np.random.default_rng(p.run.seed)
    depth_m, velocity_m_s = manning_uniform_flow(p.flow.discharge_m3_s, p.channel.bottom_width_m,
                                                 p.channel.bed_slope, p.flow.manning_n)
    wall_start = time.perf_counter()
    engine, plan, gravel_id, half_width, gravity = build_scene(p, rng)
    invert = engine.invert
    pull = WaterPull((velocity_m_s, 0.0, 0.0), p.flow.water_density_kg_m3, gravity)
    map_x_edges = np.arange(0.0, p.channel.reach_length_m + 0.5 * p.abrasion.map_cell_m, p.abrasion.map_cell_m)
    map_y_edges = np.linspace(-half_width, half_width, max(2, round(2 * half_width / p.abrasion.map_cell_m)) + 1)
    centre_band = np.abs(0.5 * (map_y_edges[1:] + map_y_edges[:-1])) < 0.1     # |y| < 0.1 m: the channel centre
    write_params(out_dir, p, case_name)
    print(f"{case_name}: reach {p.channel.reach_length_m:g} m, {len(invert.ids)} concrete spheres "
          f"({int(invert.dynamic.sum())} dynamic), {len(invert.bond_pairs)} bonds; {len(plan.mass_kg)} stones planned; "
          f"DEM dt = {O.dt:.3g} s; uniform flow depth {depth_m:.3f} m, velocity {velocity_m_s:.2f} m/s "
          f"(the stones enter at it and are dragged towards it); OMP threads {O.numThreads}", flush=True)

    feeder = Feeder(p, plan, gravel_id, velocity_m_s, rng)
    gravel_frames, concrete_frames = VtuSeries(out_dir, "gravel"), VtuSeries(out_dir, "concrete")
    series = TimeSeriesFile(out_dir / "series.h5", parameters=asdict(p), units={
        "time_s": "s", "stones_in_reach": "-", "fed_volume_m3": "m3", "passed_volume_m3": "m3",
        "gravel_kinetic_energy_j": "J", "intact_bonds": "-", "abraded_volume_m3": "m3",
        "booked_energy_j": "J", "abrasion_depth_m": "m"},
        attributes={"map_x_edges_m": map_x_edges, "map_y_edges_m": map_y_edges})
    progress = ProgressLog(p.run.end_time_s)
    clump_ids, passed_volume_m3 = [], 0.0
    body_steps, stepping_wall_s = 0, 0.0

    def record():
        s = engine.summary()
        series.append(time_s=O.time, stones_in_reach=len(clump_ids), fed_volume_m3=feeder.fed_volume_m3,
                      passed_volume_m3=passed_volume_m3, gravel_kinetic_energy_j=kinetic_energy_j(clump_ids),
                      intact_bonds=s["bonds_intact"], abraded_volume_m3=s["abraded_volume_m3"],
                      booked_energy_j=s["booked_energy_j"],
                      abrasion_depth_m=engine.abrasion_depth_m(map_x_edges, map_y_edges))
        gravel_frames.write(O.time, *stone_frame(clump_ids))
        concrete_frames.write(O.time, *concrete_frame(engine))
        progress.report(O.time, force=O.iter == 0, stones=len(clump_ids), passed=f"{passed_volume_m3:.4f} m3",
                        worn=s["worn_through_spheres"], fractured=s["fractured_spheres"],
                        abraded=f"{s['abraded_volume_m3']:.3g} m3")

    record()
    next_output_s = p.run.output_interval_s
    while O.time < p.run.end_time_s - 1e-12:
        for clump_id in feeder.feed(O.time, clump_ids):
            clump_ids.append(clump_id)
            pull.add(clump_id, p.gravel.density_kg_m3)
        started = time.perf_counter()
        steps = 0
        while O.time < min(next_output_s, p.run.end_time_s) - 1e-12:
            O.step()
            engine.step()
            pull.step()
            steps += 1
        stepping_wall_s += time.perf_counter() - started
        body_steps += steps * (len(clump_ids) + int(invert.dynamic.sum()))
        next_output_s += p.run.output_interval_s
        clump_ids, gone, passed = remove_passed_gravel(clump_ids, p.channel.reach_length_m, p.gravel.density_kg_m3)
        if gone:
            pull.drop(gone)
            engine.bodies_erased(gone)
        passed_volume_m3 += passed
        record()
    series.close()

    s = engine.summary()
    depth = engine.abrasion_depth_m(map_x_edges, map_y_edges)
    centre_depth_m = float(depth[:, centre_band].mean())
    summary = {
        "case": case_name, "simulated_time_s": O.time, "dem_steps": O.iter, "dem_dt_s": O.dt,
        "concrete_spheres": len(invert.ids), "bonds_intact": s["bonds_intact"], "dynamic_spheres": s["dynamic_spheres"],
        "stones_fed": feeder.next_stone, "fed_volume_m3": feeder.fed_volume_m3, "passed_volume_m3": passed_volume_m3,
        "stones_in_reach": len(clump_ids), "omp_threads": O.numThreads,
        "c_w_m3_per_j": p.abrasion.c_w_m3_per_j, "beta": p.abrasion.beta,
        "lost_energy_j": s["lost_energy_j"], "booked_energy_j": s["booked_energy_j"],
        "excluded_energy_j": s["excluded_energy_j"], "abraded_volume_m3": s["abraded_volume_m3"],
        "worn_volume_m3": s["worn_volume_m3"], "fractured_volume_m3": s["fractured_volume_m3"],
        "worn_through_spheres": s["worn_through_spheres"], "fractured_spheres": s["fractured_spheres"],
        "max_depth_m": float(depth.max()), "centre_abrasion_depth_m": centre_depth_m,
        # the paper's Fig. 10 measure: abrasion depth at the centre per experiment-equivalent passed sediment
        "centre_depth_per_passed_sediment_m_per_m3":
            centre_depth_m / (p.abrasion.beta * passed_volume_m3) if passed_volume_m3 > 0 else None,
        "wall_time_s": time.perf_counter() - wall_start, "dem_wall_time_s": stepping_wall_s,
        # moving bodies (stones and the dynamic concrete) times steps, per second of stepping
        "body_steps_per_s": body_steps / stepping_wall_s if stepping_wall_s > 0 else float("nan"),
    }
    write_summary(out_dir, summary)
    print(f"{case_name}: done. {summary['simulated_time_s']:.3f} s simulated in {summary['dem_steps']} DEM steps, "
          f"wall {summary['wall_time_s']:.0f} s; {summary['stones_fed']} stones fed ({summary['fed_volume_m3']:.4f} m3), "
          f"{summary['passed_volume_m3']:.4f} m3 passed the downstream end; {summary['worn_through_spheres']} spheres "
          f"worn through, {summary['fractured_spheres']} fractured; abraded {summary['abraded_volume_m3']:.3g} m3, "
          f"centre-line depth {1e3 * centre_depth_m:.3g} mm. Results in {out_dir}/", flush=True)
    return summary


if __name__ == "__main__":
    with FirstRankOnly() as this_rank_runs:     # under mpirun: the DEM half runs on rank 0
        if this_rank_runs:
            main(sys.argv[1:])
