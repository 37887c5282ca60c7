"""cases/static_vs_moving.py end to end: stones at rest book nothing that grows, the same
stones moving book a lot (about 10 s of CPU)."""
import json
import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def test_case_writes_a_summary_where_only_moving_gravel_abrades(tmp_path):
    env = dict(os.environ, PYTHONPATH=ROOT, OMP_NUM_THREADS="1")
    subprocess.run([sys.executable, os.path.join(ROOT, "cases", "static_vs_moving.py"), "--out", str(tmp_path)],
                   check=True, env=env, cwd=ROOT, capture_output=True, timeout=600)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["abrasion_coeff_m3_per_j"] == 1.1e-7 and summary["acceleration_beta"] == 4800.0
    settle, static, moving = summary["settle"], summary["static"], summary["moving"]
    assert static["simulated_time_s"] == pytest.approx(moving["simulated_time_s"], rel=1e-9) and static["simulated_time_s"] > 0
    # Measured: the landing books 75 J; at rest -1.1e-6 J (the lattice's residual ringing, of
    # either sign) and -1.2e-13 m3; moving 509 J and 5.6e-5 m3: ratios 2e-9.  1e-4 leaves room
    # for another settling history without letting a growing static booking pass.
    assert settle["booked_energy_j"] > 0
    assert moving["booked_energy_j"] > 10.0
    assert moving["booked_energy_j"] == 0.5 * summary["acceleration_beta"] * moving["lost_energy_j"] or \
        abs(moving["booked_energy_j"] / (0.5 * summary["acceleration_beta"] * moving["lost_energy_j"]) - 1) < 1e-12
    assert abs(static["booked_energy_j"]) < 1e-4 * moving["booked_energy_j"]
    assert abs(static["abraded_volume_m3"]) < 1e-4 * moving["abraded_volume_m3"]
    assert summary["stopped"] == "settle, static and moving phases done" and summary["dem_steps"] == 3 * 4000
    assert json.loads((tmp_path / "params.json").read_text())["provenance"] == summary["provenance"]
    # the energy budget of the whole run closes to 1e-6 of the work in (the bound; measured
    # 1e-13: round-off), with the moving phase's launch counted as work in
    budget = json.loads((tmp_path / "energy_budget.json").read_text())
    assert set(budget) == {"work_in_j", "kinetic_potential_change_j", "dissipated_j", "residual_j"}
    assert abs(budget["residual_j"]) <= 1e-6 * abs(budget["work_in_j"]) and budget["work_in_j"] > 0
    assert budget["dissipated_j"]["stone_concrete_j"] > 0 and summary["energy_terms_j"]["imposed_j"] != 0
    assert (tmp_path / "energy_budget.png").exists() and (tmp_path / "series.h5").exists()


def test_under_mpirun_rank_0_runs_it_alone(tmp_path):
    """DEM only: under mpirun -n 2 rank 0 runs the case (the other waits), with the serial run's figures."""
    env = dict(os.environ, PYTHONPATH=ROOT, OMP_NUM_THREADS="1", OMPI_ALLOW_RUN_AS_ROOT="1",
               OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    short = ["--set", "run.settle_steps=300", "--set", "run.phase_steps=300"]
    case = os.path.join(ROOT, "cases", "static_vs_moving.py")
    summaries = {}
    for name, launcher in (("serial", []), ("ranks2", ["mpirun", "--oversubscribe", "-n", "2"])):
        done = subprocess.run([*launcher, "/usr/bin/python3", case, *short, "--out", str(tmp_path / name)], env=env,
                              cwd=ROOT, capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stdout + done.stderr
        assert done.stdout.count('"settle"') == 1          # one rank printed the summary
        summaries[name] = json.loads((tmp_path / name / "summary.json").read_text())
    for phase in ("settle", "static", "moving"):
        assert summaries["ranks2"][phase] == summaries["serial"][phase]


def test_case_rejects_an_unknown_parameter(tmp_path):
    env = dict(os.environ, PYTHONPATH=ROOT, OMP_NUM_THREADS="1")
    done = subprocess.run([sys.executable, os.path.join(ROOT, "cases", "static_vs_moving.py"), "--out", str(tmp_path),
                           "--set", "run.phase_stepz=3"], env=env, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert "run.phase_stepz" in done.stderr
