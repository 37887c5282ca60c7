"""Output, checkpoint and failure behaviour of the fluid solver.

- state_dict / load_state_dict resume bitwise (a dam break, 4 + 4 steps against 8).
- The HDF5 + XDMF series: one file per run, every listed step complete and readable, arrays
  in XDMF's (z, y, x) order; an interrupted write is not listed.
- Bad input and failures stop the run with a message naming cause, step and cell, and leave
  the state as it was.
"""
import xml.etree.ElementTree as ET

import h5py
import numpy as np
import pytest

from fluid.boundary import FreeSlipWall, NoSlipWall, Periodic
from fluid.grid import MacGrid
from fluid.output import FieldWriter
from fluid.solver import FluidSolver, FluidStepError, SolverSettings
from fluid.constants import GRAVITY_M_S2

FACES = ("x-", "x+", "y-", "y+", "z-", "z+")


def small_dam_break(settings=SolverSettings()):
    grid = MacGrid((0, 0, 0), (0.01, 0.01, 0.01), (12, 3, 8))
    walls = {f: FreeSlipWall() for f in FACES}
    solver = FluidSolver(grid, walls, (0, 0, -GRAVITY_M_S2), settings=settings)
    x = grid.cell_centres_m(0)[:, None, None]
    z = grid.cell_centres_m(2)[None, None, :]
    solver.set_phi(((x < 0.04) & (z < 0.06)) + np.zeros(grid.shape))
    return grid, solver


def test_checkpoint_resumes_bitwise():
    _, straight = small_dam_break()
    for _ in range(8):
        straight.step()
    _, first = small_dam_break()
    for _ in range(4):
        first.step()
    state = {k: np.copy(v) for k, v in first.state_dict().items()}
    _, resumed = small_dam_break()
    resumed.load_state_dict(state)
    for _ in range(4):
        resumed.step()
    for a, b in zip(straight.velocity, resumed.velocity):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(straight.phi, resumed.phi)
    np.testing.assert_array_equal(straight.pressure_pa, resumed.pressure_pa)
    assert straight.time_s == resumed.time_s and straight.step_index == resumed.step_index == 8


def test_field_series_is_complete_and_readable(tmp_path):
    grid, solver = small_dam_break()
    writer = FieldWriter(tmp_path / "fluid.h5", grid)
    for _ in range(3):
        solver.step()
        writer.write_solver(solver)
    tree = ET.parse(tmp_path / "fluid.xdmf")
    steps = tree.getroot().findall("./Domain/Grid/Grid")
    assert len(steps) == 3
    topology = steps[-1].find("Topology")
    assert topology.get("TopologyType") == "3DCoRectMesh"
    assert topology.get("Dimensions") == "9 4 13"  # nodes, z y x
    times = [float(s.find("Time").get("Value")) for s in steps]
    assert times[-1] == solver.time_s and np.all(np.diff(times) > 0)
    with h5py.File(tmp_path / "fluid.h5", "r") as f:
        for step in steps:
            for attribute in step.findall("Attribute"):
                path = attribute.find("DataItem").text.split(":", 1)[1]
                assert f[path].shape[:3] == (8, 3, 12)
        np.testing.assert_array_equal(f["steps/000002/phi"][...], solver.phi.transpose(2, 1, 0))
        assert f["steps/000002"].attrs["complete"]


def test_interrupted_write_is_not_listed(tmp_path, monkeypatch):
    grid, solver = small_dam_break()
    writer = FieldWriter(tmp_path / "fluid.h5", grid)
    solver.step()
    writer.write_solver(solver)
    bad = {"phi": solver.phi, "broken": np.zeros(5)}
    with pytest.raises(ValueError, match="broken"):
        writer.write(solver.time_s, bad)
    original = h5py.Group.create_dataset

    def crash_on_pressure(self, name, *args, **kwargs):
        if name == "pressure_pa":
            raise OSError("disk full (simulated)")
        return original(self, name, *args, **kwargs)
    monkeypatch.setattr(h5py.Group, "create_dataset", crash_on_pressure)
    solver.step()
    with pytest.raises(OSError, match="simulated"):
        writer.write_solver(solver)
    steps = ET.parse(tmp_path / "fluid.xdmf").getroot().findall("./Domain/Grid/Grid")
    assert len(steps) == 1
    with h5py.File(tmp_path / "fluid.h5", "r") as f:
        assert f["steps/000000"].attrs["complete"]
        assert "complete" not in f["steps/000001"].attrs


def test_too_large_dt_names_step_limit_and_cell():
    _, solver = small_dam_break()
    solver.step()
    limit, reason, cell = solver.stable_dt_s()
    phi_before = solver.phi
    with pytest.raises(FluidStepError, match=r"step 1: dt_s .* exceeds the .* limit .* cell \("):
        solver.step(2 * limit)
    assert solver.step_index == 1
    np.testing.assert_array_equal(solver.phi, phi_before)


def test_unmeetable_cfl_limit():
    _, solver = small_dam_break(SolverSettings(dt_min_s=1e-3))
    u = np.zeros(solver.grid.public_shape(0))
    u[5, 1, 2] = 50.0
    solver.set_velocity(u, np.zeros(solver.grid.public_shape(1)), np.zeros(solver.grid.public_shape(2)))
    with pytest.raises(FluidStepError, match=r"step 0: the advection \(CFL\) limit .* cell \((4|5), 1, 2\).*cannot be met"):
        solver.step()


def test_nan_stops_with_field_and_cell():
    _, solver = small_dam_break()
    v = np.zeros(solver.grid.public_shape(1))
    v[3, 2, 4] = np.nan
    solver.set_velocity(np.zeros(solver.grid.public_shape(0)), v, np.zeros(solver.grid.public_shape(2)))
    phi_before = solver.phi
    with pytest.raises(FluidStepError, match=r"step 0, projection 1: .* not finite at cell \("):
        solver.step(1e-4)
    assert solver.time_s == 0.0
    np.testing.assert_array_equal(solver.phi, phi_before)


def test_pressure_failure_names_step_and_cell():
    _, solver = small_dam_break(SolverSettings(pressure_rel_tol=1e-15, pressure_max_iterations=1))
    with pytest.raises(FluidStepError, match=r"step 0, projection 1: pressure solve did not converge.*cell \("):
        solver.step()
    assert solver.step_index == 0


def test_bad_solid_input_names_the_parameter():
    grid, solver = small_dam_break()
    alpha = np.zeros(grid.shape)
    alpha[1, 2, 3] = 1.5
    with pytest.raises(ValueError, match=r"alpha_s .* cell \(1, 2, 3\)"):
        solver.step(alpha_s=alpha)
    with pytest.raises(ValueError, match="u_solid"):
        solver.step(u_solid=np.zeros((3, 2, 2, 2)))
    with pytest.raises(ValueError, match="gravity_m_s2"):
        FluidSolver(grid, {f: Periodic() for f in FACES}, (0, -GRAVITY_M_S2))
    with pytest.raises(ValueError, match="phi"):
        solver.set_phi(np.zeros((2, 2, 2)))
