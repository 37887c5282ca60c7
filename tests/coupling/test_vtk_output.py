"""Particle frames are read back by VTK's own XML readers (the ones ParaView uses).

VTK is imported in a child process: importing `vtk` after YADE in one process segfaults on
this build (docs/yade.md), and the test session may already hold YADE.
"""
import json
import subprocess
import sys

import numpy as np

from coupling.vtk_output import VtuSeries

READER = r"""
import json, sys, vtk
from vtk.util.numpy_support import vtk_to_numpy
r = vtk.vtkXMLUnstructuredGridReader(); r.SetFileName(sys.argv[1]); r.Update()
g = r.GetOutput(); pd = g.GetPointData()
print(json.dumps({"n": g.GetNumberOfPoints(), "cells": g.GetNumberOfCells(),
    "points": vtk_to_numpy(g.GetPoints().GetData()).tolist(),
    "radius": vtk_to_numpy(pd.GetArray("radius_m")).tolist(),
    "vel": vtk_to_numpy(pd.GetArray("velocity_m_s")).tolist(),
    "clump": vtk_to_numpy(pd.GetArray("clump_id")).tolist()}))
"""


def test_frames_round_trip_through_vtk(tmp_path):
    rng = np.random.default_rng(1)
    centres = rng.random((7, 3))
    radius = rng.random(7) * 0.01
    velocity = rng.normal(size=(7, 3))
    clump = np.array([0, 0, 1, 1, 1, 2, -1], dtype=np.int32)
    series = VtuSeries(tmp_path, "gravel")
    series.write(0.0, centres[:3], radius[:3], {"velocity_m_s": velocity[:3], "clump_id": clump[:3]})
    series.write(0.25, centres, radius, {"velocity_m_s": velocity, "clump_id": clump})

    out = subprocess.run([sys.executable, "-c", READER, str(tmp_path / "gravel_00001.vtu")],
                         capture_output=True, text=True, check=True)
    frame = json.loads(out.stdout)
    assert frame["n"] == 7 and frame["cells"] == 7
    np.testing.assert_array_equal(frame["points"], centres)      # binary float64: exact
    np.testing.assert_array_equal(frame["radius"], radius)
    np.testing.assert_array_equal(frame["vel"], velocity)
    np.testing.assert_array_equal(frame["clump"], clump)

    pvd = (tmp_path / "gravel.pvd").read_text()
    assert 'timestep="0.25"' in pvd and "gravel_00001.vtu" in pvd
    assert not list(tmp_path.glob("*.tmp"))
