"""The cavity case as users run it: command line, outputs, units (short runs), and the default
set's guard of the Ghia rung (Re 100 on 24^2; the full profiles at Re 100, 400 and 1000 are in
test_validation_slow.py, the resolution series in docs/validation.md)."""
import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np

from coupling.case import apply_overrides

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("cavity_case", ROOT / "cases" / "cavity.py")
cavity = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(cavity)


def test_cavity_case_writes_centreline_profiles(tmp_path):
    out = tmp_path / "cav"
    done = subprocess.run([sys.executable, str(ROOT / "cases" / "cavity.py"), "--set", "flow.reynolds=10",
                           "--set", "grid.cells=8", "--set", "run.end_time_s=0.3", "--out", str(out)],
                          cwd=ROOT, capture_output=True, text=True, check=True)
    assert "NOT steady" in done.stdout  # 0.3 s is too short, and the case says so
    with h5py.File(out / "profiles.h5", "r") as f:
        y, u, x, v = (f[k][...] for k in ("y", "u", "x", "v"))
        steps = int(f.attrs["steps"])
    assert json.loads((out / "params.json").read_text())["parameters"]["flow"]["reynolds"] == 10.0
    # The written profiles against the solver itself: the same cavity built and stepped here as
    # many steps as the file says (one thread, the same arithmetic: bit for bit), its u on the
    # x-faces at x = L/2 and v on the y-faces at y = L/2, at their cell centres in y and x.
    solver = cavity.build(apply_overrides(cavity.Params(), ["flow.reynolds=10", "grid.cells=8"]), None)
    for _ in range(steps):
        solver.step()
    u_solver, v_solver = solver.velocity[0], solver.velocity[1]
    centres = (np.arange(8) + 0.5) / 8
    assert len(y) == len(u) == len(x) == len(v) == 10
    np.testing.assert_array_equal(y[1:-1], centres)
    np.testing.assert_array_equal(x[1:-1], centres)
    np.testing.assert_array_equal(u[1:-1], u_solver[4, :, 0])
    np.testing.assert_array_equal(v[1:-1], v_solver[:, 4, 0])
    # (The end points are the walls' values, which the case appends: inputs, not checked.)
    assert u[-2] > 0.0  # the lid drags the fluid below it along


def test_cavity_case_refuses_bad_parameter(tmp_path):
    done = subprocess.run([sys.executable, str(ROOT / "cases" / "cavity.py"), "--set", "grid.cells=7",
                           "--out", str(tmp_path / "x")], cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 2 and "cells" in done.stderr
    assert not (tmp_path / "x").exists()


def test_cavity_case_stops_once_steady(tmp_path):
    """A loose steady tolerance (1 /s) is met within 0.3 s: the run stops there, before run.end_time_s,
    and the profiles and the summary say it is steady."""
    out = tmp_path / "cav"
    subprocess.run([sys.executable, str(ROOT / "cases" / "cavity.py"), "--set", "flow.reynolds=10",
                    "--set", "grid.cells=8", "--set", "run.end_time_s=10", "--set", "run.steady_tol_per_s=1",
                    "--out", str(out)], cwd=ROOT, capture_output=True, text=True, check=True)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["steady"] and summary["stopped"].startswith("steady")
    assert summary["max_du_dt_per_s"] < 1.0 and summary["simulated_time_s"] < 0.3
    with h5py.File(out / "profiles.h5", "r") as f:
        assert f.attrs["steady"] and f.attrs["steps"] == summary["steps"]


def test_cavity_re_100_on_24_cells_against_ghia():
    """Re 100 on 24^2 to steady state: u on x = 0.5 at y = 0.4531 and v on y = 0.5 at x = 0.8047
    (Ghia, Ghia & Shin 1982, Tables I and II: -0.21090 and -0.24533), linear between the cell
    centres.  The series 16^2, 24^2, 36^2 converges to -0.2146 and -0.2520 at observed orders
    2.3 and 2.8 (docs/validation.md); measured here -0.20856 and -0.24418.  Required: within
    0.01 U of Ghia, the slow test's band at Re 100.  About 15 s."""
    params = apply_overrides(cavity.Params(), ["flow.reynolds=100", "grid.cells=24"])
    solver = cavity.build(params, None)
    steady, rate_per_s = cavity.step_to_steady(solver, params)
    assert steady, f"not steady by run.end_time_s (max |du/dt| {rate_per_s:.3g} /s)"
    current = solver.velocity
    centres = (np.arange(24) + 0.5) / 24
    u = np.interp(0.4531, centres, current[0][12, :, 0])
    v = np.interp(0.8047, centres, current[1][:, 12, 0])
    assert abs(u - (-0.21090)) < 0.01 and abs(v - (-0.24533)) < 0.01, (u, v)
