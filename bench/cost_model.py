"""Cost model of a coupled run: memory and wall time on P cores, from measured per-part costs.

    /usr/bin/python3 bench/cost_model.py                          # the paper's preset on 64, 256, 1024 cores
    /usr/bin/python3 bench/cost_model.py --check runs/bench_parallel.json   # against bench_parallel.py's runs
    /usr/bin/python3 bench/cost_model.py --check-invert runs/invert          # against a cases/invert.py run

One coupling step is sequential (coupling/loop.py): particles to grid and the fluid step on all
ranks, the force reduction, then the DEM substeps on rank 0 while the others wait.  So

    T_step(P) = T_fluid(P) + T_comm(P) + T_exchange(P) + n_sub * T_dem_step

    T_fluid   = c N [ (1 - s_p) I / P + s_p (w_cut I / P + w_whole) ]
                c: s per cell-step on one core; s_p: the pressure solve's share of a serial step;
                I: largest slab over the mean slab; w_cut, w_whole: the shares of the multigrid's
                work (cells over all levels) on the levels kept cut and on those every rank holds
                whole (fluid/pressure.py: multigrid_plan, cut_level_starts, the same rule as the code)
    T_comm    = m_h alpha + b_h A / beta            halo: m_h messages of b_h bytes per cross-section
                                                    cell A = ny nz, per rank per step (measured)
              + r ceil(log2 P) alpha                 r global reductions per step (measured)
              + v (L_whole 8 B / beta + ceil(log2 P) alpha)   v gathers per step of the first whole
                                                    level (L_whole cells; 2 per pressure iteration)
    T_exchange = e B_dyn / P                        maps of the moving bodies (e per body)
    T_dem_step = N_bodies / (rate_1 S(threads))     YADE on rank 0, S from Amdahl's law fitted to the
                                                    measured 1- and 2-thread rates

Memory: fluid bytes per cell x N I / P per rank, plus on rank 0 the DEM (bytes per body, measured
with bonded concrete spheres) and the gathered output and checkpoint fields (16 whole-grid arrays).

Every measured constant below says where it was measured; the network figures for a cluster are
assumptions (an InfiniBand-class interconnect), printed with the results.
"""
import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fluid.parallel import slab_starts  # noqa: E402
from fluid.pressure import cut_level_starts, multigrid_plan  # noqa: E402

MEASURED = {
    # bench/bench_dam_break.py, 1 M cells, one core, idle machine, 2026-12-12 10:42
    "fluid_s_per_cell_step": 1.0 / 5.975e5,
    "pressure_share": 0.55,
    "fluid_bytes_per_cell": 955.0,
    # bench/bench_parallel.py, 2 ranks, 192 x 80 x 80 cells, per rank per coupling step (counted)
    "halo_messages_per_step": 1144.0,
    "halo_bytes_per_section_cell_step": 32963552.0 / (80 * 80),
    "reductions_per_step": 114.0,         # global sums, maxima and small gathers
    "pressure_iterations": 8,             # 6-8 on the bench and the dam breaks
    # bench/bench_exchange.py: both directions for 1,000 clumps on 1e6 cells, one core
    "exchange_s_per_body": 0.09 / 1000,
    # cases/invert.py, the default coupled run (10,950 concrete spheres, 4,700 of them dynamic, and up to
    # 14 stones; abrasion engine on): 12,914 DEM steps x 10,960 bodies in 356.6 s of YADE and engine,
    # one core, 2026-12-18 (copy bandwidth 30 GB/s)
    "dem_body_steps_per_s_1_thread": 12914 * 10960 / 356.6,
    # two threads: 1.17 x one (bench/dem_invert.py, the lattice of an earlier invert design)
    "dem_body_steps_per_s_2_threads": 1.17 * 12914 * 10960 / 356.6,
    # RSS of bonded concrete scenes of 7,500 and 30,000 spheres (YADE 2023.02a)
    "dem_bytes_per_body": (502.8e6 - 317.3e6) / 22500,
    "dem_base_bytes": 317.3e6,
}

CLUSTER = {"latency_s": 2e-6, "bandwidth_Bps": 5e9, "cores_per_node": 64}


# The default invert run (cases/invert.py, 1 m reach, h = 20 mm): its grid, bodies and mean steps.
DEFAULT_INVERT = {"reach_m": 1.0, "shape": (50, 47, 19), "concrete_spheres": 10950, "fluid_dt_s": 0.301 / 155,
                  "dem_dt_s": 0.301 / 12914}


def invert_preset(reach_m, cell_m, end_time_s=25.0, stones=1000):
    """cases/invert.py's grid and scene over `reach_m`: the grid's cross-section (0.94 x 0.38 m at 20 mm
    cells) and the concrete per metre of the default, the default's mean fluid step (CFL at the
    uniform flow's ~4 m/s; scaled with the cell) and DEM step (2.9e-5 s, 2.1e-5 s with fragments)."""
    ny, nz = DEFAULT_INVERT["shape"][1:]
    scale = 0.02 / cell_m
    shape = (round(reach_m / cell_m), round(ny * scale), round(nz * scale))
    return {"name": f"invert, {reach_m:g} m, h = {cell_m * 1000:.0f} mm", "shape": shape, "cell_m": cell_m,
            "end_time_s": end_time_s, "fluid_dt_s": DEFAULT_INVERT["fluid_dt_s"] / scale,
            "dem_dt_s": DEFAULT_INVERT["dem_dt_s"], "dem_bodies": DEFAULT_INVERT["concrete_spheres"] * reach_m + stones,
            "moving_bodies": stones, "periodic_x": False}


def paper_preset(cell_m):
    """The paper's 45 m channel for 25 s (cases/invert_paper.py); ~1,000 stones in the reach."""
    return invert_preset(45.0, cell_m)


def amdahl_speedup(threads, measured):
    s2 = measured["dem_body_steps_per_s_2_threads"] / measured["dem_body_steps_per_s_1_thread"]
    serial = 2.0 / s2 - 1.0
    return 1.0 / (serial + (1.0 - serial) / threads)


def multigrid_shares(shape, starts):
    """(w_cut, w_whole, cells of the first whole level): multigrid work on the cut and the whole
    levels, as fractions of the work over all levels."""
    widths, plans = multigrid_plan(shape, (1.0, 1.0, 1.0))
    cells = [math.prod(len(w) for w in level) for level in widths]
    n_cut = len(cut_level_starts(widths, plans, starts)) - 1 if len(starts) > 2 else len(widths)
    total = sum(cells)
    whole_cells = cells[n_cut] if n_cut < len(cells) else 0
    return sum(cells[:n_cut]) / total, sum(cells[n_cut:]) / total, whole_cells


def step_time(case, ranks, measured, network, dem_threads):
    """Seconds per coupling step and its parts, on `ranks` ranks."""
    nx, ny, nz = case["shape"]
    n_cells = nx * ny * nz
    starts = slab_starts(nx, ranks)
    imbalance = np.diff(starts).max() / (nx / ranks)
    w_cut, w_whole, whole_cells = multigrid_shares(case["shape"], starts)
    c, s_p = measured["fluid_s_per_cell_step"], measured["pressure_share"]
    fluid = c * n_cells * ((1 - s_p) * imbalance / ranks + s_p * (w_cut * imbalance / ranks + w_whole))
    alpha, beta = network["latency_s"], network["bandwidth_Bps"]
    log_p = math.ceil(math.log2(ranks)) if ranks > 1 else 0
    comm = 0.0
    if ranks > 1:
        gathers = 2 * (measured["pressure_iterations"] + 1)
        comm = (measured["halo_messages_per_step"] * alpha
                + measured["halo_bytes_per_section_cell_step"] * ny * nz / beta
                + measured["reductions_per_step"] * log_p * alpha
                + gathers * (whole_cells * 8.0 / beta + log_p * alpha))
    exchange = measured["exchange_s_per_body"] * case["moving_bodies"] / ranks
    substeps = case["fluid_dt_s"] / case["dem_dt_s"]
    dem_rate = measured["dem_body_steps_per_s_1_thread"] * amdahl_speedup(dem_threads, measured)
    dem = substeps * case["dem_bodies"] / dem_rate
    return {"fluid_s": fluid, "comm_s": comm, "exchange_s": exchange, "dem_s": dem,
            "total_s": fluid + comm + exchange + dem, "imbalance": imbalance, "w_whole": w_whole,
            "substeps": substeps}


def memory_bytes(case, ranks, measured):
    """(per fluid rank, rank 0) bytes."""
    nx, ny, nz = case["shape"]
    n_cells = nx * ny * nz
    imbalance = np.diff(slab_starts(nx, ranks)).max() / (nx / ranks)
    per_rank = measured["fluid_bytes_per_cell"] * n_cells * imbalance / ranks
    rank0 = per_rank + measured["dem_base_bytes"] + measured["dem_bytes_per_body"] * case["dem_bodies"] \
        + 16 * 8.0 * n_cells
    return per_rank, rank0


def report_paper(cores_list, cell_m, measured, network):
    case = paper_preset(cell_m)
    nx, ny, nz = case["shape"]
    steps = math.ceil(case["end_time_s"] / case["fluid_dt_s"])
    print(f"{case['name']}: {nx} x {ny} x {nz} = {nx * ny * nz / 1e6:.2f} M cells, {case['dem_bodies']:.3g} DEM "
          f"bodies, {steps} coupling steps of {case['fluid_dt_s'] * 1e3:.2f} ms "
          f"({math.ceil(case['fluid_dt_s'] / case['dem_dt_s'])} DEM substeps each)")
    print(f"network assumed: latency {network['latency_s'] * 1e6:.1f} us, {network['bandwidth_Bps'] / 1e9:.0f} GB/s; "
          f"DEM on rank 0 with the {network['cores_per_node']} threads of one node")
    print("| cores | fluid ranks | slab cells | fluid h | comm h | exchange h | DEM h | total h | "
          "GB per rank | GB rank 0 |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for cores in cores_list:
        ranks = min(cores, nx // 3)
        parts = step_time(case, ranks, measured, network, network["cores_per_node"])
        per_rank, rank0 = memory_bytes(case, ranks, measured)
        hours = {k: v * steps / 3600 for k, v in parts.items() if k.endswith("_s")}
        note = "" if ranks == cores else f" (slab limit nx/3 = {ranks})"
        print(f"| {cores} | {ranks}{note} | {nx / ranks:.1f} | {hours['fluid_s']:.2f} | {hours['comm_s']:.2f} | "
              f"{hours['exchange_s']:.3f} | {hours['dem_s']:.1f} | {hours['total_s']:.1f} | "
              f"{per_rank / 1e9:.2f} | {rank0 / 1e9:.2f} |")


def check(path, measured):
    """The model against bench_parallel.py's measured runs (its JSON lines): the 1-rank run fixes c
    (its fluid part), the 2-rank run is predicted with this machine's ping-pong latency/bandwidth."""
    runs = {r["ranks"]: r for r in (json.loads(line) for line in Path(path).read_text().splitlines()
                                   if line.startswith("{"))}
    one, two = runs[1], runs[2]
    shape = tuple(one["level_shapes"][0])
    case = {"shape": shape, "fluid_dt_s": 1.0, "dem_dt_s": 1.0, "dem_bodies": 0, "moving_bodies": one["bodies"]}
    n_cells = math.prod(shape)
    fitted = dict(measured, fluid_s_per_cell_step=(one["s_per_step"] - measured["exchange_s_per_body"]
                                                   * one["bodies"]) / n_cells,
                  halo_messages_per_step=max(two["halo_messages_per_step"]),
                  halo_bytes_per_section_cell_step=max(two["halo_bytes_per_step"]) / (shape[1] * shape[2]),
                  reductions_per_step=two["reductions_per_step"],
                  pressure_iterations=max(two["pressure_iterations"]))
    network = {"latency_s": two["latency_s"], "bandwidth_Bps": two["bandwidth_Bps"]}
    predicted = step_time(case, 2, fitted, network, 1)
    print(f"bench case {shape}: measured 1 rank {one['s_per_step']:.2f} s/step, 2 ranks {two['s_per_step']:.2f} "
          f"s/step; model for 2 ranks {predicted['total_s']:.2f} s/step (fluid {predicted['fluid_s']:.2f}, comm "
          f"{predicted['comm_s']:.3f}, exchange {predicted['exchange_s']:.3f}); model/measured "
          f"{predicted['total_s'] / two['s_per_step']:.2f}; this machine: latency {two['latency_s'] * 1e6:.2f} us, "
          f"bandwidth {two['bandwidth_Bps'] / 1e9:.2f} GB/s")


def check_invert(run_dir, measured):
    """The model against a finished cases/invert.py run on one core: its predicted wall time from its own
    counts (steps, grid, bodies) against the measured stepping time (the setup left out)."""
    s = json.loads((Path(run_dir) / "summary.json").read_text())
    params = json.loads((Path(run_dir) / "params.json").read_text())["parameters"]
    reach_m = params["channel"]["reach_length_m"]
    cell_m = params["concrete"]["sphere_diameter_m"] / params["fluid"]["cells_per_concrete_sphere"]
    case = invert_preset(reach_m, cell_m, stones=s["stones_in_reach"])
    case.update(fluid_dt_s=s["simulated_time_s"] / s["coupling_steps"], dem_dt_s=s["simulated_time_s"] / s["dem_steps"])
    parts = step_time(case, 1, measured, CLUSTER, 1)
    split = s["wall_time_split_s"]
    measured_s = sum(v for k, v in split.items() if k != "setup")
    predicted_s = parts["total_s"] * s["coupling_steps"]
    print(f"{run_dir}: {s['coupling_steps']} coupling steps, {s['dem_steps']} DEM steps on {case['shape']} cells; "
          f"measured {measured_s:.0f} s (fluid {split['fluid']:.0f}, YADE and engine "
          f"{split['dem'] + split['abrasion']:.0f}), model {predicted_s:.0f} s (fluid "
          f"{parts['fluid_s'] * s['coupling_steps']:.0f}, DEM {parts['dem_s'] * s['coupling_steps']:.0f}); "
          f"model/measured {predicted_s / measured_s:.2f}")


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cores", default="64,256,1024")
    parser.add_argument("--cell-mm", type=float, default=20.0, help="fluid cell size of the paper preset")
    parser.add_argument("--check", help="bench_parallel.py output (JSON lines) to check the model against")
    parser.add_argument("--check-invert", help="a cases/invert.py output folder to check the model against")
    args = parser.parse_args()
    if args.check:
        check(args.check, MEASURED)
        print()
    if args.check_invert:
        check_invert(args.check_invert, MEASURED)
        print()
    report_paper([int(c) for c in args.cores.split(",")], args.cell_mm / 1000.0, MEASURED, CLUSTER)


if __name__ == "__main__":
    main()
