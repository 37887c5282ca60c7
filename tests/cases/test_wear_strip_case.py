"""cases/wear_strip.py end to end: its outputs, eq. 1 with nothing excluded, the energy budget closing
(at the defaults too), and (slow) the default run wearing through three sphere layers at the most-hit place."""
import json
import os
import subprocess
from pathlib import Path

import h5py
import numpy as np
import pytest

from yade_scripts.energy_budget import DISSIPATED_KEYS

REPO = Path(__file__).resolve().parents[2]
ENV = dict(os.environ, OMP_NUM_THREADS="1")


def _run(out_dir, *overrides):
    args = [a for o in overrides for a in ("--set", o)]
    done = subprocess.run(["/usr/bin/python3", "cases/wear_strip.py", *args, "--out", str(out_dir)], cwd=REPO,
                          env=ENV, capture_output=True, text=True, timeout=3600)   # a guard against a hang: the
    # default 1 s run books its energy budget every step, which about doubles its DEM time (measured
    # 32 min on the shared 2-core machine, load average 2.5-3)
    assert done.returncode == 0, done.stdout + done.stderr
    return json.loads((out_dir / "summary.json").read_text())


def _check_outputs(out_dir, summary):
    for key in ("sphere_diameter_m", "acceleration_beta", "abrasion_coeff_m3_per_j", "booked_energy_j", "excluded_energy_j", "worn_volume_m3",
                "fractured_volume_m3", "worn_through_spheres", "fractured_spheres", "max_depth_m", "centre_line_depth_m"):
        assert key in summary, key
    assert summary["excluded_energy_j"] == 0.0
    # eq. 1: the volume worn is C_w times the booked energy (round-off), and the booked energy is half
    # beta times what the contacts lost
    assert summary["worn_volume_m3"] == pytest.approx(summary["abrasion_coeff_m3_per_j"] * summary["booked_energy_j"], rel=1e-12)
    assert summary["booked_energy_j"] == pytest.approx(0.5 * summary["acceleration_beta"] * summary["lost_energy_j"], rel=1e-12)
    budget = summary["energy_budget_j"]
    assert budget["booked_on_concrete_j"] == summary["booked_energy_j"] and "yade_nonviscDamp" in budget
    with h5py.File(out_dir / "series.h5") as series:
        assert series["max_depth_m"].attrs["units"] == "m"
        assert series["time_s"][-1] == pytest.approx(summary["simulated_time_s"])
        assert series["max_depth_m"][-1] == pytest.approx(summary["max_depth_m"])
        x_edges, y_edges = series.attrs["map_x_edges_m"], series.attrs["map_y_edges_m"]
        area = np.outer(np.diff(x_edges), np.diff(y_edges))
        assert (series["depth_map_m"][-1] * area).sum() == pytest.approx(
            summary["worn_volume_m3"] + summary["fractured_volume_m3"], rel=1e-9)
    assert (out_dir / "concrete.pvd").exists() and (out_dir / "gravel.pvd").exists()
    _check_energy_budget(out_dir, summary)


def _check_energy_budget(out_dir, summary):
    """energy_budget.json has exactly the promised keys, and the budget closes to 1e-6 of the work in
    (the issue's bound; the accounting is exact for the leapfrog, so what is left is round-off,
    measured 1e-14 of the work in); series.h5 holds the same terms over time; the plot is there."""
    budget = json.loads((out_dir / "energy_budget.json").read_text())
    assert set(budget) == {"work_in_j", "kinetic_potential_change_j", "dissipated_j", "residual_j"}
    assert set(budget["dissipated_j"]) == set(DISSIPATED_KEYS)
    assert budget["work_in_j"] > 0
    assert abs(budget["residual_j"]) <= 1e-6 * budget["work_in_j"]
    assert budget["residual_j"] == pytest.approx(
        budget["work_in_j"] - budget["kinetic_potential_change_j"] - sum(budget["dissipated_j"].values()), abs=1e-12)
    terms = summary["energy_terms_j"]
    assert budget["work_in_j"] == pytest.approx(terms["gravity_j"] + terms["water_j"] + terms["imposed_j"], rel=1e-12)
    assert terms["gravity_j"] > 0 and terms["water_j"] != 0
    assert budget["dissipated_j"]["stone_concrete_j"] > 0 and budget["dissipated_j"]["lattice_damping_j"] > 0
    # the budget's model of the integrator (damping included) reproduces every dynamic concrete
    # sphere's velocity update to round-off (velocities here are below ~1 m/s; measured 3e-17 m/s)
    assert terms["max_velocity_mismatch_m_s"] < 1e-12
    with h5py.File(out_dir / "series.h5") as series:
        assert series["energy_residual_j"].attrs["units"] == "J"
        assert series["energy_work_in_j"][-1] == pytest.approx(budget["work_in_j"], rel=1e-12)
        assert series["energy_stone_concrete_j"][-1] == pytest.approx(budget["dissipated_j"]["stone_concrete_j"], rel=1e-12)
        assert np.all(np.abs(series["energy_residual_j"][:]) <= 1e-6 * np.abs(series["energy_work_in_j"][:]) + 1e-15)
    assert (out_dir / "energy_budget.png").stat().st_size > 0


SMALL_PATCH = ("strip.length_m=0.3", "strip.width_m=0.2", "run.end_time_s=0.25", "stream.stone_volume_per_bed_area_m=0.01")


def test_short_wear_strip_writes_what_it_promises(tmp_path):
    """A small patch and a short run (the stones land and slide; wear has begun)."""
    out_dir = tmp_path / "run"
    summary = _run(out_dir, *SMALL_PATCH, "strip.layers=5")   # measured: 4 of the 5 layers worn at 0.25 s
    _check_outputs(out_dir, summary)
    assert summary["booked_energy_j"] > 0
    assert summary["stopped"] == "end_time_s reached"
    assert 0.25 - 1e-12 <= summary["simulated_time_s"] < 0.25 + 3e-5    # passed by less than one DEM step (2.9e-5 s)


def test_wear_strip_stops_when_the_wear_reaches_the_lowest_layer(tmp_path):
    """The same patch only three layers deep: the wear reaches the lowest layer (measured: between the
    outputs at 0.10 and 0.15 s), and the run ends at the output time that sees it, long before 0.25 s."""
    out_dir = tmp_path / "run"
    summary = _run(out_dir, *SMALL_PATCH, "strip.layers=3")
    _check_outputs(out_dir, summary)
    assert summary["stopped"].startswith("the wear reached the bottom of the modelled concrete")
    assert summary["simulated_time_s"] < 0.2 and summary["max_layers_worn"] == 3


def test_energy_budget_closes_at_the_default_parameters(tmp_path):
    """The case at its defaults but only 0.15 s long (about 5100 DEM steps, 1-2 minutes on one
    core): the stones have landed and worn spheres through (measured: 66 worn through, none
    fractured: at the paper's strength the wear takes spheres through before bonds break), so the
    stone, lattice and outflow terms are at work, and the budget closes to 1e-6 of the work in.
    The fragments' terms are at work in the slow default run (measured over 1 s: 813 worn
    through, 1 fragment, 0.011 J lost at fragment-concrete contacts; residual 3.5e-15 of the work
    in)."""
    out_dir = tmp_path / "run"
    summary = _run(out_dir, "run.end_time_s=0.15")
    _check_outputs(out_dir, summary)
    assert summary["worn_through_spheres"] > 0
    dissipated = json.loads((out_dir / "energy_budget.json").read_text())["dissipated_j"]
    assert dissipated["stone_concrete_j"] > 0 and dissipated["carried_out_j"] > 0
    assert dissipated["concrete_concrete_j"] != 0 and dissipated["clump_rotation_integrator_j"] != 0


@pytest.mark.slow
def test_default_wear_strip_wears_through_three_layers(tmp_path):
    """The case as users run it, at the paper's C_w, sigma_t0 and beta: at the most-hit place at least
    three sphere layers are gone (the issue's goal for this case), and the energy budget closes."""
    out_dir = tmp_path / "run"
    summary = _run(out_dir)
    _check_outputs(out_dir, summary)
    assert summary["acceleration_beta"] == 4800.0 and summary["abrasion_coeff_m3_per_j"] == 1.1e-7 and summary["sigma_t0_pa"] == 2.7e6
    assert summary["max_layers_worn"] >= 3
    assert summary["worn_through_spheres"] > 0
