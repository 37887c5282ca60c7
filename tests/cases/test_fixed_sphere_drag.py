"""Drag on a fixed sphere (cases/fixed_sphere_drag.py) against Schiller-Naumann at Re 1, 10, 100.

Box 8 D long, 8 D square cross-section (free-slip walls; blockage 1.2 % of the area), inflow U,
free outflow, 8 cells per diameter (6 at Re 1, where the boundary layer is ~D thick), the forcing
on the full sphere (the loop's default).  The 8 D box is the blockage correction: measured with this solver, Cd in a 4 D box is 1.061 x
(Re 10) and 1.041 x (Re 100) the 8 D box's at 8 cells/D, and a 12 D box changes the 8 D value
by 0.3 % (Re 10, 4 cells/D); see the case's module doc.  Tolerance 10 %: the correlation itself
is within ~5 % of the standard drag curve (Clift, Grace & Weber 1978), and the diffuse surface
shifts the effective diameter by a fraction of a cell.
Measured Cd / SN at 8 cells/D:
    force                                              Re 10    Re 100
    stress on the solid volume (old), 4 D box          0.698    0.710
    momentum exchange, full sphere, 4 D box            1.122    1.284
    momentum exchange, full sphere, 8 D box            1.058    1.233
    forcing on r - 0.15 h, 4 D box                     1.065    1.224
    forcing on r - 0.3 h, 4 D box                      1.006    1.160
    forcing on r - 0.3 h, 8 D box                      0.956    1.120
At Re 100 in the 4 D box, 4 / 8 / 12 cells/D: 1.570 / 1.284 / 1.177 (converging from above); in
the 8 D box, 4 / 6 / 8 cells/D: 1.500 / 1.305 / 1.233, and a 12 D box at 6 cells/D 1.304: the
Re 100 excess is resolution, not blockage.  It falls about as 1/N (excess x N: 1.83, 1.86 at 6, 8
cells/D in the 8 D box; 2.27, 2.12 at 8, 12 in the 4 D box), so the 10 % tolerance needs about
19-21 cells per diameter at Re 100 (8 cells/D suffice at Re 10, 6 at Re 1).
At Re 1 in the 8 D box, 4 / 6 cells/D: 1.007 / 1.074 (the 4 cells/D figure is fortuitous: the
diffuse body's excess diameter counts most where the drag goes as D); 12 D box at 4 cells/D 0.995.
(r - 0.3 h, Breugem 2012, is not the default: it makes the moving-body checks worse,
coupling/loop.py.)
"""
import importlib.util
from pathlib import Path

import pytest

from coupling.case import apply_overrides

CASE = Path(__file__).resolve().parents[2] / "cases" / "fixed_sphere_drag.py"
_spec = importlib.util.spec_from_file_location("fixed_sphere_drag_case", CASE)
drag_case = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(drag_case)


@pytest.mark.slow
@pytest.mark.parametrize("reynolds, cells_per_diameter, flow_units", [
    # measured Cd 29.63 = 1.074 x SN 27.60 at 6 cells/D (1.074 already at 4 D/U, 1.0735 at 6 D/U); about
    # 7 min on one core.  4 cells/D gives 1.007, so 6 cells/D is not yet converged: the diffuse body's excess of about
    # 0.4 h on the diameter shows at Re 1, where the drag goes as D; 12 D box at 4 cells/D: 0.995 (-1.2 %)
    pytest.param(1.0, 6, 4.0),
    pytest.param(10.0, 8, 4.0),      # measured Cd 4.393 = 1.058 x SN 4.151, 4 D/U, about 3 min
    pytest.param(100.0, 8, 6.0, marks=pytest.mark.xfail(
        reason="resolution: measured Cd / SN 1.233 at 8 cells/D, 8 D box, 6 D/U; the same box at 4 / 6 / 8 "
               "cells/D gives 1.500 / 1.305 / 1.233, while a 12 D box changes the 6 cells/D value by -0.1 % "
               "(1.304) and Cd still falls ~0.6 % per D/U at 6 D/U (about 1 % left); the forcing on r - 0.3 h "
               "gives 1.120: the diffuse body acts larger by a fraction of a cell, and the boundary layer "
               "(~D / sqrt(Re) = 0.8 h) is not resolved",
        strict=True)),
])
def test_drag_coefficient(tmp_path, reynolds, cells_per_diameter, flow_units):
    defaults = drag_case.Params()
    end_time_s = flow_units * defaults.geometry.diameter_m / defaults.flow.velocity_m_s    # flow_units in D/U
    params = apply_overrides(defaults, [f"flow.reynolds={reynolds}",
                                        f"geometry.cells_per_diameter={cells_per_diameter}",
                                        "geometry.width_diameters=8", f"run.end_time_s={end_time_s!r}"])
    summary = drag_case.run(params, tmp_path)
    assert summary["cd"] == pytest.approx(summary["cd_schiller_naumann"], rel=0.10)
