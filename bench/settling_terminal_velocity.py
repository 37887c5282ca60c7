"""Terminal velocity of the settling sphere (cases/settling_sphere.py) against ten Cate et al.
(2002) and against the drag-correlation estimate, for chosen runs and resolutions.

The estimate: the steady velocity u at which weight minus buoyancy balances the drag of
Schiller & Naumann (1933) in an unbounded liquid,
    (rho_s - rho_f) g pi D^3 / 6 = Cd(Re) rho_f u^2 pi D^2 / 8,   Cd = 24/Re (1 + 0.15 Re^0.687),
solved for u by bisection.  Wall effect (a note, not applied): in the 100 mm box (D/L = 0.15)
the Stokes-limit drag on a sphere on the axis of a tube of that diameter is 1.45 times the
unbounded one (Haberman & Sayre 1958 factor), and the factor falls towards 1 as Re grows, so
the box slows the low-Re runs (E1, E2) most; the experiments include it.

Prints, per (run, cells per diameter): the simulated largest |w| before the floor, ten Cate's
u_inf, the estimate, and the wall time.  Cost: roughly 1-3 min per run at 6 cells per diameter
on one core; 12 cells per diameter is 8x the cells and 2-4x the steps (bench/README.md).
Measured figures: bench/README.md (the table there, with the plateau judgement and wall times).
The run must last until the plateau: E3 and E4 reach it at 0.9-1.1 s (then the floor slows the
sphere), E1 still rises by 0.3 % per 0.1 s at 1 s; a shorter --end-time reports a rising w.
Run:  OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 PYTHONPATH=$PWD /usr/bin/python3 \
          bench/settling_terminal_velocity.py [--runs E1,E4] [--cells 6,12] [--end-time 1.2] [--dt-max 0.01]
"""
import argparse
import importlib.util
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np

from coupling.case import apply_overrides
from fluid.constants import GRAVITY_M_S2

ROOT = Path(__file__).resolve().parents[1]
# ten Cate et al. (2002), Phys. Fluids 14, 4012, their Table (liquid density, viscosity, u_inf)
TEN_CATE = {"E1": (970.0, 0.373, 0.038), "E2": (965.0, 0.212, 0.060),
            "E3": (962.0, 0.113, 0.091), "E4": (960.0, 0.058, 0.128)}
SPHERE_DIAMETER_M = 0.015
SPHERE_DENSITY_KG_M3 = 1120.0
G = GRAVITY_M_S2


def schiller_naumann_terminal_velocity(diameter_m, rho_s, rho_f, mu):
    """u with (rho_s - rho_f) g V = Cd(Re) rho_f u^2 A / 2 (unbounded liquid), by bisection."""
    def excess(u):
        re = rho_f * u * diameter_m / mu
        cd = 24.0 / re * (1.0 + 0.15 * re ** 0.687)
        return (rho_s - rho_f) * G * diameter_m / 6.0 - cd * rho_f * u ** 2 / 8.0
    low, high = 1e-9, 10.0
    for _ in range(200):
        mid = 0.5 * (low + high)
        low, high = (mid, high) if excess(mid) > 0 else (low, mid)
    return 0.5 * (low + high)


def load_case():
    spec = importlib.util.spec_from_file_location("settling_sphere_case", ROOT / "cases" / "settling_sphere.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def simulate(case, run_name, cells_per_diameter, end_time_s, dt_max_s):
    rho_f, mu, _ = TEN_CATE[run_name]
    params = apply_overrides(case.Params(), [
        f"liquid.density_kg_m3={rho_f}", f"liquid.viscosity_pa_s={mu}",
        f"grid.cells_per_diameter={cells_per_diameter}", f"run.end_time_s={end_time_s}",
        f"run.dt_max_s={dt_max_s}"])
    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        case.run(params, Path(out), quiet=True)
        wall = time.perf_counter() - start
        with h5py.File(Path(out) / "sphere.h5", "r") as series:
            w = series["w"][:]
    return float(np.max(-w)), wall


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", default="E1,E2,E3,E4")
    parser.add_argument("--cells", default="6")
    parser.add_argument("--end-time", type=float, default=1.2, help="simulated seconds per run")
    parser.add_argument("--dt-max", type=float, default=0.01, help="cap on the coupling step, s (the case's run.dt_max_s)")
    args = parser.parse_args()
    case = load_case()
    print(f"{'run':4} {'D/h':>4} {'max|w| sim':>11} {'u_inf exp':>10} {'SN est':>8} {'sim/exp':>8} {'wall s':>7}")
    for run_name in args.runs.split(","):
        rho_f, mu, u_exp = TEN_CATE[run_name]
        u_sn = schiller_naumann_terminal_velocity(SPHERE_DIAMETER_M, SPHERE_DENSITY_KG_M3, rho_f, mu)
        for cells in (float(c) for c in args.cells.split(",")):
            w_max, wall = simulate(case, run_name, cells, args.end_time, args.dt_max)
            print(f"{run_name:4} {cells:4.1f} {w_max:11.4f} {u_exp:10.3f} {u_sn:8.4f} {w_max / u_exp:8.3f} "
                  f"{wall:7.0f}", flush=True)


if __name__ == "__main__":
    main()
