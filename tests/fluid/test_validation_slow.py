"""Published-data and exact-solution validations that take minutes (pytest -m slow).

- Lid-driven cavity, Re 100, 400, 1000, centreline profiles against Ghia, Ghia & Shin (1982),
  J. Comput. Phys. 48, 387-411, Tables I (u on x = 0.5) and II (v on y = 0.5), run through
  the user-facing case cases/cavity.py.
- Uniform laminar film on the 1:20 slope: the exact Nusselt film, u(z) = g sin(theta) (2 H z - z^2) / (2 nu),
  mean velocity U = g sin(theta) H^2 / (3 nu).  Laminar film flow is chosen over a Manning or
  log-law check because it has an exact solution with no roughness parameter to tune; it
  tests gravity on the slope, the free surface and the bed's no-slip together (the film and
  the still-water tank are built in test_free_surface.py, which runs their default guards).
- Still water for 60 s, the surface at a quarter, half and three quarters of its cell.
"""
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
GHIA_U = {
    100: [1.0, 0.84123, 0.78871, 0.73722, 0.68717, 0.23151, 0.00332, -0.13641, -0.20581,
          -0.21090, -0.15662, -0.10150, -0.06434, -0.04775, -0.04192, -0.03717, 0.0],
    400: [1.0, 0.75837, 0.68439, 0.61756, 0.55892, 0.29093, 0.16256, 0.02135, -0.11477,
          -0.17119, -0.32726, -0.24299, -0.14612, -0.10338, -0.09266, -0.08186, 0.0],
    1000: [1.0, 0.65928, 0.57492, 0.51117, 0.46604, 0.33304, 0.18719, 0.05702, -0.06080,
           -0.10648, -0.27805, -0.38289, -0.29730, -0.22220, -0.20196, -0.18109, 0.0],
}
GHIA_X = np.array([1.0000, 0.9688, 0.9609, 0.9531, 0.9453, 0.9063, 0.8594, 0.8047, 0.5000,
                   0.2344, 0.2266, 0.1563, 0.0938, 0.0781, 0.0703, 0.0625, 0.0000])
GHIA_V = {
    100: [0.0, -0.05906, -0.07391, -0.08864, -0.10313, -0.16914, -0.22445, -0.24533, 0.05454,
          0.17527, 0.17507, 0.16077, 0.12317, 0.10890, 0.10091, 0.09233, 0.0],
    400: [0.0, -0.12146, -0.15663, -0.19254, -0.22847, -0.23827, -0.44993, -0.38598, 0.05186,
          0.30174, 0.30203, 0.28124, 0.22965, 0.20920, 0.19713, 0.18360, 0.0],
    1000: [0.0, -0.21388, -0.27669, -0.33714, -0.39188, -0.51550, -0.42665, -0.31966, 0.02526,
           0.32235, 0.33075, 0.37095, 0.32627, 0.30353, 0.29012, 0.27485, 0.0],
}
# Table II's Re 400 entry at x = 0.9063 (-0.23827) does not fit its neighbours (-0.22847 at
# 0.9453, -0.44993 at 0.8594); it is a known misprint of the table and is left out.
GHIA_V_SKIP = {400: [5]}

# (Re, cells, tolerance on max |u - u_Ghia| and |v - v_Ghia| in units of U).  Measured maxima
# (u, v) on this build: Re 100 / 32^2: 0.0048, 0.0069 (1400 steps); Re 400 / 48^2: 0.0117,
# 0.0102 (3150 steps); Re 1000 / 40^2: 0.049, 0.049 (3430 steps, the error sits in the
# under-resolved wall layers at y < 0.2 and x > 0.9).  Tolerances are about 1.5x the measured
# error, which is the grid's truncation error, so the check guards against regressions; the
# grids are chosen for a run time of minutes on 2 cores.
CAVITY_RUNS = [(100, 32, 0.01), (400, 48, 0.02), (1000, 40, 0.07)]


@pytest.mark.slow
@pytest.mark.parametrize("reynolds, cells, tolerance", CAVITY_RUNS)
def test_cavity_against_ghia(tmp_path, reynolds, cells, tolerance):
    out = tmp_path / f"cavity{reynolds}"
    subprocess.run([sys.executable, str(ROOT / "cases" / "cavity.py"), "--set", f"flow.reynolds={reynolds}",
                    "--set", f"grid.cells={cells}", "--out", str(out)], check=True, cwd=ROOT)
    with h5py.File(out / "profiles.h5", "r") as f:
        assert f.attrs["steady"]
        y, u, x, v = (f[k][...] for k in ("y", "u", "x", "v"))
    u_error = np.max(np.abs(np.interp(GHIA_Y, y, u) - GHIA_U[reynolds]))
    keep = np.setdiff1d(np.arange(len(GHIA_X)), GHIA_V_SKIP.get(reynolds, []))
    v_error = np.max(np.abs(np.interp(GHIA_X, x, v) - np.array(GHIA_V[reynolds]))[keep])
    assert u_error < tolerance and v_error < tolerance, (u_error, v_error)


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
