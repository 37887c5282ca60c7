"""Published-data and exact-solution validations that take minutes (pytest -m slow).

- Lid-driven cavity: Re 100 centreline profiles against Ghia, Ghia & Shin (1982), J. Comput.
  Phys. 48, 387-411, Tables I (u on x = 0.5) and II (v on y = 0.5), run through the user-facing
  case cases/cavity.py; Re 400 and 1000 as three-grid series (bench/validation_series.py)
  converging to Ghia's and to Botella & Peyret's (1998) spectral values.
- Uniform laminar film on the 1:20 slope: the exact Nusselt film, u(z) = g sin(theta) (2 H z - z^2) / (2 nu),
  mean velocity U = g sin(theta) H^2 / (3 nu).  Laminar film flow is chosen over a Manning or
  log-law check because it has an exact solution with no roughness parameter to tune; it
  tests gravity on the slope, the free surface and the bed's no-slip together (the film and
  the still-water tank are built in test_free_surface.py, which runs their default guards).
- Still water for 60 s, the surface at a quarter, half and three quarters of its cell.
"""
import importlib.util
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from test_free_surface import film_mean_velocity_error, still_water_max_speed

ROOT = Path(__file__).resolve().parents[2]

GHIA_Y = np.array([1.0000, 0.9766, 0.9688, 0.9609, 0.9531, 0.8516, 0.7344, 0.6172, 0.5000,
                   0.4531, 0.2813, 0.1719, 0.1016, 0.0703, 0.0625, 0.0547, 0.0000])
# Ghia, Ghia & Shin (1982) Table I, u on x = 0.5, Re 100
GHIA_U = [1.0, 0.84123, 0.78871, 0.73722, 0.68717, 0.23151, 0.00332, -0.13641, -0.20581,
          -0.21090, -0.15662, -0.10150, -0.06434, -0.04775, -0.04192, -0.03717, 0.0]
GHIA_X = np.array([1.0000, 0.9688, 0.9609, 0.9531, 0.9453, 0.9063, 0.8594, 0.8047, 0.5000,
                   0.2344, 0.2266, 0.1563, 0.0938, 0.0781, 0.0703, 0.0625, 0.0000])
# Table II, v on y = 0.5, Re 100
GHIA_V = [0.0, -0.05906, -0.07391, -0.08864, -0.10313, -0.16914, -0.22445, -0.24533, 0.05454,
          0.17527, 0.17507, 0.16077, 0.12317, 0.10890, 0.10091, 0.09233, 0.0]


@pytest.mark.slow
def test_cavity_against_ghia_at_re_100(tmp_path):
    """The user-facing case end to end: Re 100 on 32^2 cells, both centreline profiles within
    0.01 U of Ghia's at every tabulated station (their 129^2 second-order solution; the series
    of bench/validation_series.py converges to within 0.004 U of it).  Measured maxima (u, v):
    0.0048, 0.0069 (1400 steps)."""
    out = tmp_path / "cavity100"
    subprocess.run([sys.executable, str(ROOT / "cases" / "cavity.py"), "--set", "flow.reynolds=100",
                    "--set", "grid.cells=32", "--out", str(out)], check=True, cwd=ROOT)
    with h5py.File(out / "profiles.h5", "r") as f:
        assert f.attrs["steady"]
        y, u, x, v = (f[k][...] for k in ("y", "u", "x", "v"))
    u_error = np.max(np.abs(np.interp(GHIA_Y, y, u) - GHIA_U))
    v_error = np.max(np.abs(np.interp(GHIA_X, x, v) - np.array(GHIA_V)))
    assert u_error < 0.01 and v_error < 0.01, (u_error, v_error)


def _validation_series():
    spec = importlib.util.spec_from_file_location("validation_series", ROOT / "bench" / "validation_series.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# (Re, grids): three grids of bench/validation_series.py's series, the finest that fit the slow set.
CAVITY_SERIES = [(400, (24, 32, 48)), (1000, (32, 48, 64))]


@pytest.mark.slow
@pytest.mark.parametrize("reynolds, grids", CAVITY_SERIES, ids=["re400", "re1000"])
def test_cavity_converges_to_the_reference(reynolds, grids):
    """Three grids at Re 400 (Ghia et al. 1982) and Re 1000 (Botella & Peyret 1998, spectral),
    the gauges of bench/validation_series.py (the centreline velocities at the tabulated stations
    next to each extremum), steady to 1e-5 U^2/L.  For every gauge: the error falls with each
    refinement, the observed order lies in [1.5, 4] (the scheme is second order), and the
    reference lies within the Richardson estimate's grid convergence index (Roache's three-grid
    uncertainty, safety factor 1.25).  Measured (u, v near the left extremum, v near the right):
    Re 400 on 24/32/48: orders 1.92, 1.99, 2.32, |estimate - reference| 0.0079, 0.0045, 0.0017
    against GCIs 0.015, 0.013, 0.015; Re 1000 on 32/48/64: orders 1.96, 2.26, 2.69, 0.0048,
    0.0002, 0.0095 against 0.021, 0.013, 0.014.  The GCI, not the 0.01 U band of
    docs/validation.md, is the criterion here: on these grids the estimate's own uncertainty is
    that large; the docs' four-grid series show where each gauge lands.  About 3 and 9 min."""
    series = _validation_series()
    for row in series.cavity(reynolds, grids):
        values, reference, spacings = row["values"], row["reference_value"], row["spacings"]
        errors = [abs(value - reference) for value in values]
        assert all(fine < coarse for coarse, fine in zip(errors, errors[1:])), (row["case"], values)
        p, estimate, why = series.observed_order(spacings, values)
        assert p is not None and 1.5 <= p <= 4.0, (row["case"], values, p, why)
        gci = series.grid_convergence_index(spacings, values, p)
        assert abs(estimate - reference) <= gci, (row["case"], values, estimate, gci)


@pytest.mark.slow
def test_laminar_film_on_the_slope():
    """Measured: mean velocity +3.2 % at 4 cells, +0.8 % at 8 cells over the film (second
    order; the error is the O(h^2) of the no-slip ghost and the surface cell).  Required: 2 % at 8."""
    assert abs(film_mean_velocity_error(8)) < 0.02


@pytest.mark.slow
@pytest.mark.parametrize("surface_in_cell", [0.25, 0.5, 0.75])
def test_still_water_round_off_does_not_grow(surface_in_cell):
    """Still water for 60 s: round-off must not grow into a current (max |u| below 1e-10 m/s
    throughout).  Round-off alone adds about 3e-14 m/s per second here (1e-15 m/s at 1 s,
    6e-13 at 31 s, 1.9e-12 at 71 s, measured for the mid-cell surface); an exponential mode
    growing faster than about 0.2 /s from the 1e-15 level would pass 1e-10 within 60 s.
    About 12 s a case.

    The VOF fluxes had two such modes (measured 2026-12-12; neither depended on the time
    step: +0.88, +0.95, +0.96 /s at dt = 0.030 (the stable limit), 0.010, 0.003 s):
    * water "mist" (phi ~1e-11) in the air above the interface cell: THINC's smooth profile
      let water through its upper face before the interface reached it, and heavy mist over
      light air drives air currents that lift more (mid-cell surface +0.88 /s; clipping
      phi < 1e-6 after every step stopped it, a sharper THINC, beta 7 / 14, only slowed it to
      +0.52 / +0.40 /s).  Cured by the donor-acceptor bound into an empty or full cell.
    * THINC applied along the surface: a monotone test passed by 1e-11 differences between
      neighbouring interface cells switched the horizontal fluxes to THINC, an anti-diffusion
      of the surface height (a surface a quarter up its cell: 9e-14 m/s at 1 s, 4e-4 at 17 s,
      0.29 m/s at 29 s).  Cured by weighting the THINC flux with the interface normal (WLIC).
    With the surface on a cell face (no interface cell) max |u| levels off near 2e-9 m/s (1.1e-9
    at 31 s, 2.1e-9 at 71 s), before and after both cures; not tested here."""
    assert still_water_max_speed(surface_in_cell, 60.0) < 1e-10
