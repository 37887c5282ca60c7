"""Resolution series of the validation cases toward their references; prints the table of
docs/validation.md and how long it took.

    OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 /usr/bin/python3 bench/validation_series.py [CASE ...]

CASE (default: all): dam_break, cavity100, cavity400, cavity1000, drag10, drag100, drag1, drag_domain,
drag_step.
Each case runs the user-facing case's own scene (cases/*.py `build`) in this process on one core,
on at least three grids, and reports the gauge on each, the observed order of convergence, the
Richardson estimate of the grid-converged value, and where that lies against the reference band.

Observed order and Richardson estimate from the three finest grids h1 > h2 > h3 (values f1, f2, f3):
p solves (f1 - f2) / (f2 - f3) = (h1^p - h2^p) / (h2^p - h3^p), and f_inf = f3 + (f3 - f2) / ((h2/h3)^p - 1).
Where the differences change sign (the series is not monotone) or p falls outside (0.5, 6), no order
and no estimate are given: the series is not in its asymptotic range and says so.  Beside the
estimate, its grid convergence index (GCI, Roache 1998): 1.25 |f3 - f2| / ((h2/h3)^p - 1).  With four
grids or more the order is also taken on the coarser triplet; where the two differ by more than a
factor 1.5, an estimate outside the band is reported as not yet asymptotic, not as a method that
converges elsewhere; so is one whose GCI reaches the reference.

Not run here (see docs/validation.md): the settling sphere (ten Cate E1/E4, coupled with YADE:
bench/settling_terminal_velocity.py gives its series).
"""
import argparse
import importlib.util
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from coupling import exchange  # noqa: E402
from coupling.case import apply_overrides  # noqa: E402
from fluid.constants import GRAVITY_M_S2  # noqa: E402
from invert_coupled import copy_bandwidth_gb_s  # noqa: E402


def _case(name):
    spec = importlib.util.spec_from_file_location(f"{name}_case", ROOT / "cases" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# ----------------------------------------------------------------------------------------------
# Richardson
# ----------------------------------------------------------------------------------------------
def observed_order(spacings, values):
    """(p, f_inf, None) from the three finest grids, or (None, None, why) when the series is not
    monotone or its order lies outside (0.5, 6) (module doc)."""
    (h1, h2, h3), (f1, f2, f3) = spacings[-3:], values[-3:]
    d12, d23 = f1 - f2, f2 - f3
    if d12 == 0 or d23 == 0 or (d12 > 0) != (d23 > 0):
        return None, None, "not monotone"
    target = d12 / d23

    def mismatch(p):
        return (h1 ** p - h2 ** p) / (h2 ** p - h3 ** p) - target

    low, high = 0.5, 6.0
    if mismatch(low) * mismatch(high) > 0:
        return None, None, ("the steps grow with refinement (order below 0.5): not in the asymptotic range"
                            if mismatch(low) > 0 else "order above 6")
    for _ in range(100):
        mid = 0.5 * (low + high)
        if mismatch(low) * mismatch(mid) <= 0:
            high = mid
        else:
            low = mid
    p = 0.5 * (low + high)
    return p, f3 + (f3 - f2) / ((h2 / h3) ** p - 1.0), None


def grid_convergence_index(spacings, values, p):
    """Roache's grid convergence index of the finest value, 1.25 |f3 - f2| / ((h2/h3)^p - 1): the
    three-grid uncertainty band of the Richardson estimate (P. J. Roache, Verification and
    Validation in Computational Science and Engineering, 1998; safety factor 1.25 for three grids)."""
    (h2, h3), (f2, f3) = spacings[-2:], values[-2:]
    return 1.25 * abs(f3 - f2) / ((h2 / h3) ** p - 1.0)


# ----------------------------------------------------------------------------------------------
# Cases: each returns a row (dict) for the table
# ----------------------------------------------------------------------------------------------
# Martin & Moyce (1952), Fig. 3, n^2 = 2, as digitised in PySPH's pysph/examples/db_exp_data.py
# (the points tests/fluid/test_free_surface.py uses).
MARTIN_MOYCE_T = np.array([0.832, 1.219, 1.997, 2.547, 3.345, 4.034, 4.418, 5.091, 5.685])
MARTIN_MOYCE_Z = np.array([1.217, 1.474, 2.292, 2.995, 4.134, 4.944, 5.881, 6.980, 7.945])


def _front_speed(times, fronts):
    return (np.interp(3.3, times, fronts) - np.interp(2.5, times, fronts)) / 0.8


def dam_break(grids=(8, 12, 16, 24, 32)):
    """Front speed dZ/dT over T = 2.5 .. 3.3 (the surge), the gauge of tests/fluid/test_free_surface.py."""
    case = _case("dam_break")
    values = []
    for n in grids:
        params = apply_overrides(case.Params(), [f"grid.cells_per_a={n}"])
        solver = case.build(params, None)
        a = params.column.width_m
        scale = case.time_scale_per_s(a)
        times, fronts = [0.0], [case.front_over_a(solver, a)]
        while solver.time_s * scale < 3.4:
            solver.step()
            times.append(solver.time_s * scale)
            fronts.append(case.front_over_a(solver, a))
        values.append(_front_speed(np.array(times), np.array(fronts)))
        print(f"  dam break {n} cells/a: speed {values[-1]:.4f}", flush=True)
    reference = _front_speed(MARTIN_MOYCE_T, MARTIN_MOYCE_Z)
    return dict(case="dam-break front speed dZ/dT, T 2.5-3.3", reference=f"Martin & Moyce (1952) {reference:.3f}",
                reference_value=reference, tolerance=0.10, relative=True,
                tolerance_reason="the test's 10 %: the speed from two digitised points 0.8 apart in T",
                grid_label="cells/a", grids=list(grids), spacings=[1.0 / n for n in grids], values=values)


# Gauges of the cavity series: (label, profile, station, reference value, reference name, Ghia's
# value where the reference is another) at the
# tabulated stations of Ghia, Ghia & Shin (1982) Tables I and II (u on x = 0.5 at y, v on y = 0.5
# at x), near each profile's extremum.  At Re 1000 the reference is the spectral solution of
# Botella & Peyret (1998), Comput. Fluids 27, 421-433, Tables 2 and 4, at the same stations
# (converged to 7 digits); Ghia's values there differ from it by 0.0057, 0.0060 and 0.0109 U.
CAVITY_GAUGES = {
    100: [("u(x=0.5, y=0.4531)", "u", 0.4531, -0.21090, "Ghia et al. (1982)", None),
          ("v(x=0.8047, y=0.5)", "v", 0.8047, -0.24533, "Ghia et al. (1982)", None)],
    400: [("u(x=0.5, y=0.2813)", "u", 0.2813, -0.32726, "Ghia et al. (1982)", None),
          ("v(x=0.2266, y=0.5)", "v", 0.2266, 0.30203, "Ghia et al. (1982)", None),
          ("v(x=0.8594, y=0.5)", "v", 0.8594, -0.44993, "Ghia et al. (1982)", None)],
    1000: [("u(x=0.5, y=0.1719)", "u", 0.1719, -0.3885690, "Botella & Peyret (1998)", -0.38289),
           ("v(x=0.1563, y=0.5)", "v", 0.1563, 0.3769189, "Botella & Peyret (1998)", 0.37095),
           ("v(x=0.9063, y=0.5)", "v", 0.9063, -0.5264392, "Botella & Peyret (1998)", -0.51550)],
}
CAVITY_TOLERANCE_REASON = {
    100: "0.01 U, the slow test's band at Re 100 (Ghia's 129^2 second-order solution)",
    400: "0.01 U: Ghia's 129^2 solution itself differs from the spectral one by up to 0.011 U at these stations at Re 1000",
    1000: "0.01 U, the band of the other cavity rows (the spectral reference is exact to 1e-6 U)",
}


# Steady: max |du/dt| below this (U^2 / L).  The case's 1e-4 stops the Re 1000 cavity on 64^2
# 5e-4 U short of its steady gauges (1e-5 against 1e-4), which is 4 % of the step to 96^2.
CAVITY_STEADY_TOL_PER_S = 1e-5


def cavity(reynolds, grids):
    """The gauges of CAVITY_GAUGES at steady state on each grid, one row per gauge."""
    case = _case("cavity")
    gauges = CAVITY_GAUGES[reynolds]
    values = [[] for _ in gauges]
    for n in grids:
        started = time.perf_counter()
        params = apply_overrides(case.Params(), [f"flow.reynolds={reynolds}", f"grid.cells={n}",
                                                 f"run.steady_tol_per_s={CAVITY_STEADY_TOL_PER_S}"])
        solver = case.build(params, None)
        steady, _ = case.step_to_steady(solver, params)
        if not steady:
            raise RuntimeError(f"cavity Re {reynolds} on {n}^2 not steady by run.end_time_s")
        profiles = case.centreline_profiles(solver)
        coordinate = dict(u="y", v="x")
        for column, (_, profile, station, _, _, _) in zip(values, gauges):
            column.append(float(np.interp(station, profiles[coordinate[profile]], profiles[profile])))
        print(f"  cavity Re {reynolds} {n}^2: " + ", ".join(f"{g[0]} {c[-1]:.5f}" for g, c in zip(gauges, values))
              + f"; {solver.step_index} steps, {time.perf_counter() - started:.0f} s", flush=True)
    return [dict(case=f"cavity Re {reynolds}, {label} / U",
                 reference=f"{source} {reference}" + ("" if ghia is None else f" (Ghia {ghia})"),
                 reference_value=reference, values=column, tolerance=0.01, relative=False, grid_label="cells",
                 grids=list(grids), spacings=[1.0 / n for n in grids],
                 tolerance_reason=CAVITY_TOLERANCE_REASON[reynolds])
            for (label, _, _, reference, source, ghia), column in zip(gauges, values)]


def _drag(reynolds, cells_per_diameter, width_diameters=8.0, upstream_diameters=2.5, flow_units=4.0,
          downstream_diameters=5.5, dt_fraction=1.0):
    """Cd / Schiller-Naumann of the fixed sphere (cases/fixed_sphere_drag.py) after flow_units D/U,
    the sphere upstream_diameters behind the inflow and downstream_diameters before the outflow,
    every step dt_fraction of the stable one."""
    case = _case("fixed_sphere_drag")
    params = apply_overrides(case.Params(), [
        f"flow.reynolds={reynolds}", f"geometry.cells_per_diameter={cells_per_diameter}",
        f"geometry.width_diameters={width_diameters}",
        f"geometry.length_diameters={upstream_diameters + downstream_diameters}",
        f"geometry.upstream_diameters={upstream_diameters}"])
    fluid, xgrid, alpha_s, u_solid, alpha_forced, shares, centre = case.build(params)
    flow, d = params.flow, params.geometry.diameter_m
    end_time_s = flow_units * d / flow.velocity_m_s
    fluid.step(None, alpha_s, u_solid, flow.density_kg_m3, alpha_forced=alpha_forced)
    while fluid.time_s < end_time_s - 1e-12:
        dt_max_s = np.inf if dt_fraction == 1.0 else dt_fraction * fluid.stable_dt_s()[0]
        fluid.step(None, alpha_s, u_solid, flow.density_kg_m3, dt_max_s=dt_max_s, alpha_forced=alpha_forced)
    force, _ = exchange.body_forces_and_torques(fluid.solid_force_density, shares, xgrid.cell_volume_m3, centre)
    cd = force[0, 0] / (0.5 * flow.density_kg_m3 * flow.velocity_m_s ** 2 * math.pi * d ** 2 / 4)
    return cd / case.schiller_naumann_cd(reynolds)


def drag(reynolds, grids, flow_units, upstream_diameters):
    values = []
    for n in grids:
        started = time.perf_counter()
        values.append(_drag(reynolds, n, upstream_diameters=upstream_diameters, flow_units=flow_units))
        print(f"  drag Re {reynolds:g}, {n} cells/D, 8 D box, inlet {upstream_diameters:g} D: Cd/SN {values[-1]:.4f} "
              f"({time.perf_counter() - started:.0f} s)", flush=True)
    return dict(case=f"fixed sphere Re {reynolds:g}, Cd / Schiller-Naumann (8 D box, inlet {upstream_diameters:g} D, "
                     f"outflow 5.5 D behind, {flow_units:g} D/U)",
                reference="Schiller & Naumann (1933) 1", reference_value=1.0, tolerance=0.05, relative=False,
                tolerance_reason="the correlation's own 5 % from the standard drag curve (Clift, Grace & Weber 1978)",
                grid_label="cells/D", grids=list(grids), spacings=[1.0 / n for n in grids], values=values)


def drag_domain(reynolds=10.0, cells_per_diameter=4, flow_units=4.0):
    """Box width and inlet distance at a coarse grid: how much each changes Cd."""
    lines = []
    for width, upstream, downstream in DOMAINS:
        started = time.perf_counter()
        ratio = _drag(reynolds, cells_per_diameter, width, upstream, flow_units, downstream)
        lines.append((width, upstream, downstream, ratio))
        print(f"  drag Re {reynolds:g}, {cells_per_diameter} cells/D, box {width:g} D, inlet {upstream:g} D, "
              f"outflow {downstream:g} D: Cd/SN {ratio:.4f} ({time.perf_counter() - started:.0f} s)", flush=True)
    return lines


def drag_step(reynolds=10.0, cells_per_diameter=4, fractions=(1.0, 0.5, 0.25), flow_units=4.0):
    """Cd / Schiller-Naumann in the converged domain with every step a fraction of the stable one."""
    lines = []
    for fraction in fractions:
        started = time.perf_counter()
        ratio = _drag(reynolds, cells_per_diameter, upstream_diameters=SERIES_INLET_D, flow_units=flow_units,
                      dt_fraction=fraction)
        lines.append((fraction, ratio))
        print(f"  drag Re {reynolds:g}, {cells_per_diameter} cells/D, step {fraction:g} x the stable one: "
              f"Cd/SN {ratio:.4f} ({time.perf_counter() - started:.0f} s)", flush=True)
    return lines


# (box width, inlet distance, outflow distance) in D: the case's defaults first, then one at a time
DOMAINS = ((4.0, 2.5, 5.5), (8.0, 2.5, 5.5), (12.0, 2.5, 5.5), (8.0, 5.0, 5.5), (8.0, 7.5, 5.5), (8.0, 10.0, 5.5),
           (8.0, 2.5, 10.5))
SERIES_INLET_D = 8.0   # the grid series: past the 7.5 D where the inlet stops mattering, the sphere centre on a cell face at 3, 4, 6, 8 cells/D


# ----------------------------------------------------------------------------------------------
# Table
# ----------------------------------------------------------------------------------------------
def verdict(row):
    """(observed order, converged estimate, against the data) as the table writes them."""
    p, estimate, why = observed_order(row["spacings"], row["values"])
    p_coarser = observed_order(row["spacings"][:-1], row["values"][:-1])[0] if len(row["values"]) >= 4 else None
    settled = p is None or p_coarser is None or max(p, p_coarser) / min(p, p_coarser) <= 1.5
    reference, tolerance = row["reference_value"], row["tolerance"]
    band = tolerance * abs(reference) if row["relative"] else tolerance
    values = row["values"]
    finest = values[-1]
    errors = [abs(v - reference) for v in values]
    sides = {v > reference for v in values}
    if len(sides) > 1:
        path = "the series crosses the reference"
    elif all(e2 < e1 for e1, e2 in zip(errors, errors[1:])):
        path = "the error falls with refinement"
    elif all(e2 > e1 for e1, e2 in zip(errors, errors[1:])):
        path = "the error grows with refinement"
    else:
        path = "the error is not monotone"
    if estimate is None:
        converged = f"none ({why})"
        against = f"finest {finest:.4g} {'inside' if abs(finest - reference) <= band else 'OUTSIDE'} the band; {path}"
    else:
        gci = grid_convergence_index(row["spacings"], values, p)
        converged = f"{estimate:.4g} +- {gci:.2g} (GCI)"
        inside = abs(estimate - reference) <= band
        against = (f"converged value {'inside' if inside else 'OUTSIDE'} the band ({estimate - reference:+.3g}"
                   f"{' = ' + format(100 * (estimate - reference) / abs(reference), '+.1f') + ' %' if row['relative'] else ''}); "
                   f"{path}")
        within_gci = abs(estimate - reference) <= gci
        if not inside and within_gci:
            against += "; the reference lies within the estimate's GCI"
        if not settled:
            against += (f"; the two finest triplets' orders differ ({p:.2f} against {p_coarser:.2f}): "
                        f"not yet in the asymptotic range; finest {finest:.4g} "
                        f"{'inside' if abs(finest - reference) <= band else 'OUTSIDE'} the band")
        elif not inside and not within_gci:
            against += ": the method converges to something other than the reference"
    order = "-" if p is None else f"{p:.2f}" + ("" if p_coarser is None else f" (coarser triplet {p_coarser:.2f})")
    return order, converged, against


def print_table(rows, domain, steps, elapsed_s):
    if rows:
        print()
        print("| case | reference | grid series | observed order | converged (Richardson) | against data | tolerance and its reason |")
        print("| --- | --- | --- | --- | --- | --- | --- |")
    for row in rows:
        order, converged, against = verdict(row)
        series = ", ".join(f"{g}: {v:.4g}" for g, v in zip(row["grids"], row["values"]))
        band = f"{100 * row['tolerance']:g} %" if row["relative"] else f"+-{row['tolerance']:g}"
        print(f"| {row['case']} | {row['reference']} | {row['grid_label']} {series} | {order} | {converged} | "
              f"{against} | {band}: {row['tolerance_reason']} |")
    if domain:
        print()
        print("| Re | cells/D | box width | inlet distance | outflow distance | Cd / SN |")
        print("| --- | --- | --- | --- | --- | --- |")
        for reynolds, n, lines in domain:
            for width, upstream, downstream, ratio in lines:
                print(f"| {reynolds:g} | {n} | {width:g} D | {upstream:g} D | {downstream:g} D | {ratio:.4f} |")
    if steps:
        print()
        print("| Re | cells/D | step / the stable step | Cd / SN |")
        print("| --- | --- | --- | --- |")
        for fraction, ratio in steps:
            print(f"| 10 | 4 | {fraction:g} | {ratio:.4f} |")
    print()
    print(f"took {elapsed_s / 60:.1f} min; load average {os.getloadavg()[0]:.2f}; "
          f"one-core copy bandwidth {copy_bandwidth_gb_s():.1f} GB/s")


CAVITY_GRIDS = {100: (16, 24, 36), 400: (24, 32, 48, 64), 1000: (32, 48, 64, 96, 128)}
CASES = ("dam_break", "cavity100", "cavity400", "cavity1000", "drag10", "drag100", "drag1", "drag_domain",
         "drag_step")


def main(argv):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("cases", nargs="*", help=f"any of {', '.join(CASES)} (default: all)")
    args = parser.parse_args(argv)
    unknown = [name for name in args.cases if name not in CASES]
    if unknown:
        parser.error(f"unknown case {unknown[0]!r}: choose from {', '.join(CASES)}")
    args.cases = args.cases or list(CASES)
    started = time.perf_counter()
    rows, domain, steps = [], [], []
    for name in args.cases:
        print(f"{name} ...", flush=True)
        if name == "dam_break":
            rows.append(dam_break())
        elif name.startswith("cavity"):
            reynolds = int(name[len("cavity"):])
            rows.extend(cavity(reynolds, CAVITY_GRIDS[reynolds]))
        elif name == "drag10":
            rows.append(drag(10.0, (4, 6, 8, 12), 4.0, SERIES_INLET_D))
        elif name == "drag100":
            rows.append(drag(100.0, (4, 6, 8), 6.0, SERIES_INLET_D))
        elif name == "drag1":
            rows.append(drag(1.0, (3, 4, 6), 4.0, SERIES_INLET_D))
        elif name == "drag_domain":
            domain.append((10.0, 4, drag_domain(10.0, 4, 4.0)))
            domain.append((100.0, 4, drag_domain(100.0, 4, 6.0)))
            domain.append((1.0, 3, drag_domain(1.0, 3, 4.0)))
        elif name == "drag_step":
            steps = drag_step()
    print_table(rows, domain, steps, time.perf_counter() - started)


if __name__ == "__main__":
    main(sys.argv[1:])
