"""cases/plot_invert.py: the Fig. 10 abrasion speed against hand values, and the three figures from a
synthetic run.h5 written to the run-file layout (/grid, /frames/NNNNNN, /gauges)."""
import importlib.util
import subprocess
import sys
from pathlib import Path

import h5py
import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")
import matplotlib.image  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
SCRIPT = REPO / "cases" / "plot_invert.py"
_spec = importlib.util.spec_from_file_location("plot_invert_case", SCRIPT)
plot_invert = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(plot_invert)

BETA = 4800.0
FIGURES = ("fig08_snapshot.png", "fig09_abrasion_depth.png", "fig10_abrasion_speed.png")


# ----------------------------------------------------------------------------------------------
# abrasion_speed_mm_per_m3
# ----------------------------------------------------------------------------------------------
def test_speed_uniform_depth_and_volume():
    """1 mm everywhere, 2e-3 m3 passed at every section: 1 / (4800 * 2e-3) mm/m3 at every x."""
    x_edges, y_edges = np.linspace(0.0, 2.0, 9), np.linspace(-0.3, 0.3, 7)
    depth = np.full((8, 6), 1e-3)
    x_c, speed = plot_invert.abrasion_speed_mm_per_m3(depth, x_edges, y_edges, [0.0, 1.0, 2.0],
                                                      [2e-3, 2e-3, 2e-3], BETA, 0.1)
    np.testing.assert_allclose(x_c, np.arange(0.125, 2.0, 0.25))
    np.testing.assert_allclose(speed, 1.0 / (BETA * 2e-3), rtol=1e-12)


def test_speed_interpolates_between_sections_and_is_nan_where_nothing_passed():
    """Sections at 0, 1, 2, 3 m passed 3, 1, 0, 0 litres; map columns every 0.5 m; only the centre
    row (y = 0) is in the band |y| <= 0.1 m, the side rows' 10 mm must not count."""
    x_edges, y_edges = np.linspace(0.0, 3.0, 7), np.array([-0.3, -0.1, 0.1, 0.3])
    depth = np.full((6, 3), 10e-3)
    depth[:, 1] = 2e-3
    x_c, speed = plot_invert.abrasion_speed_mm_per_m3(depth, x_edges, y_edges, [0.0, 1.0, 2.0, 3.0],
                                                      [3e-3, 1e-3, 0.0, 0.0], BETA, 0.1)
    # V(x) by hand at x = 0.25, 0.75, 1.25, 1.75: 2.5, 1.5, 0.75, 0.25 litres; 0 at 2.25 and 2.75.
    passed = np.array([2.5e-3, 1.5e-3, 0.75e-3, 0.25e-3])
    np.testing.assert_allclose(x_c, [0.25, 0.75, 1.25, 1.75, 2.25, 2.75])
    np.testing.assert_allclose(speed[:4], 2.0 / (BETA * passed), rtol=1e-12)
    assert np.isnan(speed[4:]).all()


def test_speed_is_nan_outside_the_span_of_the_sections():
    x_edges, y_edges = np.linspace(0.0, 2.0, 5), np.array([-0.2, 0.0, 0.2])
    depth = np.full((4, 2), 1e-3)
    _, speed = plot_invert.abrasion_speed_mm_per_m3(depth, x_edges, y_edges, [0.5, 1.5], [1e-3, 1e-3], BETA, 0.15)
    np.testing.assert_allclose(speed[1:3], 1.0 / (BETA * 1e-3))    # x = 0.75 and 1.25 m
    assert np.isnan(speed[[0, 3]]).all()                            # x = 0.25 and 1.75 m


def test_speed_rejects_a_map_that_does_not_fit_its_edges():
    with pytest.raises(ValueError, match="shape"):
        plot_invert.abrasion_speed_mm_per_m3(np.zeros((3, 2)), np.linspace(0, 1, 5), [-0.1, 0.0, 0.1],
                                             [0.0, 1.0], [1e-3, 1e-3], BETA, 0.1)


# ----------------------------------------------------------------------------------------------
# A synthetic run.h5
# ----------------------------------------------------------------------------------------------
def _write_run(path, passed_volume_m3=None):
    """2 m of channel, 0.6 m wide: a 0.05 m fluid grid from 0.1 m below the bottom, water 0.12 m
    deep, three stones of two member spheres, two layers of 0.02 m concrete spheres with a band of
    fracture, a few of the top layer worn away.  Frame 000000 is complete, 000001 is not (and would
    break a plot that used it).  Three records of gauges."""
    origin_m, spacing_m, shape = np.array([0.0, -0.3, -0.1]), np.array([0.05, 0.05, 0.05]), (40, 12, 8)
    nx, ny, nz = shape
    x_c = origin_m[0] + spacing_m[0] * (np.arange(nx) + 0.5)
    z_c = origin_m[2] + spacing_m[2] * (np.arange(nz) + 0.5)
    surface_m = 0.12 + 0.02 * np.sin(2 * np.pi * x_c / 2.0)
    z_low, z_high = z_c - 0.5 * spacing_m[2], z_c + 0.5 * spacing_m[2]
    phi_ik = np.clip((surface_m[:, None] - np.maximum(z_low[None, :], 0.0))
                     / (z_high - np.maximum(z_low, 0.0))[None, :], 0.0, 1.0)
    phi_ik[:, z_high <= 0.0] = 0.0                                   # inside the concrete
    phi_ijk = np.repeat(phi_ik[:, None, :], ny, axis=1)
    alpha_s_ijk = np.broadcast_to((z_c < 0.0)[None, None, :], shape).astype(float)
    velocity_ijk = np.zeros(shape + (3,))
    velocity_ijk[..., 0] = 2.0 * phi_ijk

    xs, ys = np.arange(0.01, 2.0, 0.02), np.arange(-0.29, 0.3, 0.02)
    cx, cy, cz = np.meshgrid(xs, ys, [-0.03, -0.01], indexing="ij")
    c_pos = np.column_stack([cx.ravel(), cy.ravel(), cz.ravel()])
    gamma_f = np.clip(np.exp(-(c_pos[:, 1] / 0.1) ** 2) * (c_pos[:, 2] > -0.02), 0.0, 1.0)
    present = np.ones(len(c_pos), dtype=np.int64)
    present[(c_pos[:, 2] > -0.02) & (np.abs(c_pos[:, 1]) < 0.02) & (np.abs(c_pos[:, 0] - 1.0) < 0.1)] = 0

    g_pos = np.array([[0.4, 0.0, 0.05], [0.45, 0.02, 0.05], [1.0, -0.1, 0.04], [1.04, -0.1, 0.06],
                      [1.6, 0.15, 0.075], [1.62, 0.12, 0.05]])
    g_rad = np.array([0.025, 0.025, 0.02, 0.02, 0.05, 0.03])
    g_clump = np.array([0, 0, 1, 1, 2, 2], dtype=np.int64)
    g_vel = np.array([[1.0, 0, 0], [1.0, 0, 0], [2.0, 0.1, 0], [2.0, 0.1, 0], [0.5, 0, 0.1], [0.5, 0, 0.1]])

    map_x_edges, map_y_edges = np.linspace(0.0, 2.0, 9), np.linspace(-0.3, 0.3, 7)
    map_x_c, map_y_c = 0.5 * (map_x_edges[1:] + map_x_edges[:-1]), 0.5 * (map_y_edges[1:] + map_y_edges[:-1])
    depth_map = 1e-3 * np.exp(-(map_y_c[None, :] / 0.15) ** 2) * (1.0 + map_x_c[:, None])
    section_x = np.array([0.0, 1.0, 2.0])
    if passed_volume_m3 is None:
        passed_volume_m3 = np.array([[0.0, 0.0, 0.0], [1e-3, 5e-4, 0.0], [2e-3, 1.5e-3, 5e-4]])

    with h5py.File(path, "w") as run:
        run.attrs["case"] = "synthetic invert"
        run.attrs["parameters"] = '{"run": {"end_time_s": 1.5}}'
        run.attrs["provenance"] = '{"git": "test"}'
        grid = run.create_group("grid")
        grid.attrs["origin_m"], grid.attrs["spacing_m"], grid.attrs["shape"] = origin_m, spacing_m, np.array(shape)
        for name, time_s, complete in (("000000", 1.0, True), ("000001", 1.5, None)):
            frame = run.create_group(f"frames/{name}")
            frame.attrs["time_s"] = time_s
            if complete is not None:
                frame.attrs["complete"] = complete
            fluid = frame.create_group("fluid")
            if complete is None:                                      # half written: phi only, wrong shape
                fluid["phi"] = np.zeros((2, 2, 2))
                continue
            fluid["phi"] = phi_ijk.transpose(2, 1, 0)
            fluid["alpha_s"] = alpha_s_ijk.transpose(2, 1, 0)
            fluid["pressure_pa"] = (1000.0 * 9.81 * np.clip(surface_m[:, None, None] - z_c, 0, None)
                                    * np.ones(shape)).transpose(2, 1, 0)
            fluid["velocity_m_s"] = velocity_ijk.transpose(2, 1, 0, 3)
            gravel = frame.create_group("gravel")
            gravel["position_m"], gravel["radius_m"] = g_pos, g_rad
            gravel["clump_id"], gravel["velocity_m_s"] = g_clump, g_vel
            concrete = frame.create_group("concrete")
            concrete["position_m"], concrete["radius_m"] = c_pos, np.full(len(c_pos), 0.01)
            concrete["gamma_f"], concrete["present"] = gamma_f, present
            concrete["booked_energy_j"] = 10.0 * gamma_f
        gauges = run.create_group("gauges")
        records = (("time_s", np.array([0.5, 1.0, 1.5]), "s"),
                   ("abrasion_depth_m", np.stack([0.0 * depth_map, 0.5 * depth_map, depth_map]), "m"),
                   ("passed_volume_m3", np.asarray(passed_volume_m3, dtype=float), "m3"),
                   ("water_depth_m", np.tile(0.12 + 0.02 * np.sin(np.pi * section_x), (3, 1)), "m"))
        for name, values, units in records:
            gauges[name] = values
            gauges[name].attrs["units"] = units
        gauges.attrs["map_x_edges_m"], gauges.attrs["map_y_edges_m"] = map_x_edges, map_y_edges
        gauges.attrs["section_x_m"] = section_x
        gauges.attrs["acceleration_beta"] = BETA
        gauges.attrs["centre_band_half_width_m"] = 0.1


def _plot(run_dir):
    return subprocess.run([sys.executable, str(SCRIPT), str(run_dir)], cwd=REPO, capture_output=True,
                          text=True, timeout=300)


def _assert_figures(run_dir, stdout):
    for name in FIGURES:
        path = run_dir / name
        assert path.is_file(), name
        assert str(path) in stdout, f"{name} not printed"
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
        pixels = matplotlib.image.imread(path)
        assert pixels.ndim == 3 and min(pixels.shape[:2]) > 100, (name, pixels.shape)
        assert np.ptp(pixels[..., :3]) > 0.1, f"{name} is uniform"


def test_the_last_complete_frame_is_used(tmp_path):
    _write_run(tmp_path / "run.h5")
    run = plot_invert.read_run(tmp_path / "run.h5")
    assert run["frame"] == "/frames/000000" and run["frame_time_s"] == 1.0
    assert run["phi"].shape == (40, 12, 8)                             # back to (nx, ny, nz)


def test_script_writes_the_three_figures(tmp_path):
    _write_run(tmp_path / "run.h5")
    done = _plot(tmp_path)
    assert done.returncode == 0, done.stderr
    _assert_figures(tmp_path, done.stdout)


def test_script_draws_the_speed_axes_when_nothing_has_passed(tmp_path):
    _write_run(tmp_path / "run.h5", passed_volume_m3=np.zeros((3, 3)))
    done = _plot(tmp_path)
    assert done.returncode == 0, done.stderr
    _assert_figures(tmp_path, done.stdout)


def test_missing_run_file_exits_2_naming_it(tmp_path):
    done = _plot(tmp_path)
    assert done.returncode == 2
    assert str(tmp_path / "run.h5") in done.stderr
    assert not any((tmp_path / name).exists() for name in FIGURES)


def test_missing_dataset_exits_2_naming_it(tmp_path):
    _write_run(tmp_path / "run.h5")
    with h5py.File(tmp_path / "run.h5", "a") as run:
        del run["gauges/abrasion_depth_m"]
    done = _plot(tmp_path)
    assert done.returncode == 2
    assert "/gauges/abrasion_depth_m" in done.stderr


def test_script_draws_a_frame_without_stones(tmp_path):
    """N = 0: the frame's gravel group may be absent."""
    _write_run(tmp_path / "run.h5")
    with h5py.File(tmp_path / "run.h5", "a") as run:
        del run["frames/000000/gravel"]
    done = _plot(tmp_path)
    assert done.returncode == 0, done.stderr
    _assert_figures(tmp_path, done.stdout)
